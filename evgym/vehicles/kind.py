"""Which powertrain a vehicle is, and a vehicle's parameters from what a caller names:
one answer for the whole package (envs, platoon, harness, discrepancy workflow)."""

from __future__ import annotations

from evgym.errors import EvgymUserError
from evgym.vehicles.bev import BEVParams
from evgym.vehicles.loader import load_vehicle
from evgym.vehicles.volt import VoltParams

# kind -> (parameter class, how an error names it)
_KINDS = {
    "bev": (BEVParams, "battery-electric vehicle (BEVParams)"),
    "volt": (VoltParams, "Volt-type plug-in hybrid (VoltParams)"),
}


def vehicle_kind(vehicle) -> str:
    """``"bev"`` for :class:`~evgym.vehicles.bev.BEVParams`, ``"volt"`` for a Volt-type
    PHEV (:class:`~evgym.vehicles.volt.VoltParams`); TypeError for anything else."""
    for kind, (cls, _) in _KINDS.items():
        if isinstance(vehicle, cls):
            return kind
    raise TypeError(f"{type(vehicle).__name__} is not a vehicle of evgym "
                    "(expected BEVParams or VoltParams)")


def vehicle_params(vehicle, kinds: tuple[str, ...] = ("bev", "volt")):
    """Parameters of ``vehicle``: a parameter object (BEVParams, VoltParams) as it is,
    else a bundled vehicle name or a vehicle YAML path, loaded
    (:func:`~evgym.vehicles.loader.load_vehicle`); checked to be one of ``kinds``
    (:class:`~evgym.errors.EvgymUserError`, a ValueError, naming the vehicle and
    what it is otherwise)."""
    unknown = [k for k in kinds if k not in _KINDS]
    if not kinds or unknown:
        raise ValueError(f"kinds must name one or more of {', '.join(_KINDS)}, got {kinds!r}")
    if isinstance(vehicle, tuple(cls for cls, _ in _KINDS.values())):
        params, named = vehicle, vehicle.name
    else:
        params, named = load_vehicle(vehicle), vehicle
    if not isinstance(params, tuple(_KINDS[k][0] for k in kinds)):
        raise EvgymUserError(f"vehicle {named!r} is a {type(params).__name__}, not a "
                         + " or ".join(_KINDS[k][1] for k in kinds))
    return params
