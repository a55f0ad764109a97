"""The vehicle and controller options of ``simulate``, ``range`` and ``benchmark``:
``--vehicle`` / ``--config`` / ``--agent``, the vehicle they load and the built-in
controller (:mod:`evgym.controllers`) that drives it."""

from __future__ import annotations

from pathlib import Path

from evgym.commands import UserError

VOLT_AGENTS = ("rule-based",)


def load_params(vehicle: str | None, config: str | None, *, allow_volt: bool = False):
    """Vehicle parameters from ``--vehicle NAME`` or ``--config YAML``.

    BEVs always; the Volt PHEV only where the command supports it (``allow_volt``).
    """
    from evgym.vehicles.bev import BEVParams
    from evgym.vehicles.loader import load_vehicle
    from evgym.vehicles.volt import VoltParams

    if vehicle and config:
        raise UserError("give either --vehicle or --config, not both")
    source = config or vehicle
    if not source:
        names = "bolt, bolt2, volt" if allow_volt else "bolt, bolt2"
        raise UserError(f"a vehicle is required: --vehicle NAME ({names}) or --config YAML")
    if config and not Path(config).is_file():
        raise UserError(f"{config}: vehicle config file not found")
    params = load_vehicle(source)
    if allow_volt and isinstance(params, VoltParams):
        return params
    if not isinstance(params, BEVParams):
        raise UserError(f"vehicle '{source}' is a {type(params).__name__}; "
                        "this command supports battery-electric vehicles (bolt, bolt2) only")
    return params


def is_volt(params) -> bool:
    from evgym.vehicles.volt import VoltParams

    return isinstance(params, VoltParams)


def default_agent(params) -> str:
    """rule-based for the Volt; best-gear for multi-speed BEVs, max-regen otherwise."""
    if is_volt(params):
        return VOLT_AGENTS[0]
    return "best-gear" if params.n_gears > 1 else "max-regen"


def bev_controller(name: str):
    """The BEV controller ``--agent NAME`` names (:data:`evgym.controllers.bev.CONTROLLERS`)."""
    from evgym.controllers.bev import CONTROLLERS

    if name not in CONTROLLERS:
        raise UserError(f"unknown agent '{name}' (one of: {', '.join(CONTROLLERS)})")
    return CONTROLLERS[name]


def volt_controller(name: str):
    """The Volt controller ``--agent NAME`` names (one of :data:`VOLT_AGENTS`)."""
    if name not in VOLT_AGENTS:
        raise UserError(f"agent '{name}' does not drive the volt (one of: "
                        f"{', '.join(VOLT_AGENTS)})")
    from evgym.controllers.volt import volt_supervisor

    return volt_supervisor


def agent_names() -> list[str]:
    """The BEV controllers' names, for ``--agent``'s choices."""
    # Kept literal so that building the parser imports nothing; checked against
    # evgym.controllers.bev.CONTROLLERS in tests/test_cli.py.
    return ["max-regen", "best-gear"]


def add_vehicle_options(p, with_config=True, volt=False) -> None:
    """``--vehicle`` (and ``--config`` where ``with_config``) and ``--agent``."""
    p.add_argument("--vehicle", metavar="NAME",
                   help="bundled vehicle: bolt, bolt2 (two-speed Bolt)"
                        + (", volt (Volt Gen II PHEV)" if volt else ""))
    if with_config:
        p.add_argument("--config", metavar="YAML",
                       help="vehicle YAML file (alternative to --vehicle)")
    p.add_argument("--agent", choices=agent_names() + (list(VOLT_AGENTS) if volt else []),
                   help="controller (default: best-gear for multi-speed vehicles, "
                        "max-regen otherwise" + ("; rule-based for the volt)" if volt
                                                 else ")"))
