"""``evgym`` command line: simulate, range, cycles, benchmark.

Usage::

    evgym simulate --vehicle bolt --cycle udds [--agent best-gear] [--json] [--plot run.png]
    evgym simulate --config my_bev.yaml --cycle my_trace.csv --init-soc 0.8 --ambient-c -5
    evgym simulate --vehicle volt --cycle udds [--agent rule-based] [--mode cs|cd]
                   [--cold-start|--warm-start] [--ambient-c 22] [--init-soc X] [--json]
    evgym range --vehicle bolt2 [--json]
    evgym cycles [--json]
    evgym benchmark [--out evgym-report] [--json] [--vehicle V] [--cycle C] [--skip-agents]

Conventions:

- ``--json`` prints exactly one JSON object on stdout and nothing else; progress
  messages always go to stderr.
- Bad user input (an unknown vehicle or cycle, a malformed cycle file or
  vehicle YAML, a value out of range: the :mod:`evgym.errors` family, and a
  file that cannot be read or written) prints ``evgym: error: <message>`` on
  stderr and returns exit status 2, without a traceback (``--debug`` adds it).
- Any other exception is a bug in evgym, never dressed as the user's mistake:
  ``evgym: internal error ...`` with the traceback on stderr, exit status 3.
- An option value may start with a minus sign (``--ambient-c -5,10,25``), as
  well as be glued with ``=`` (``--ambient-c=-5,10,25``).
- Units are converted here, at the edge: the library is SI (J, W, m/s); the
  CLI reports Wh, kWh, km, km/h.

Importing this module is cheap (standard library only); NumPy, the physics and
matplotlib are imported by the sub-command that needs them.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from evgym.errors import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_USER, REPORT_TO, EvgymUserError
from evgym.tables import text_table

PROG = "evgym"

# Vehicles and cycles of ``evgym benchmark`` (bundled names). Rows of the energy
# table are (vehicle, agent, cycle, run) runs: to benchmark more agents, extend
# ``benchmark_runs`` (or pass ``agents=``), the table and report follow.
BENCHMARK_VEHICLES = ("bolt", "bolt2", "volt")
DEFAULT_REPORT_DIR = "evgym-report"
# Volt runs of the benchmark, per cycle: (label, mode, cold start). CS warm and CS
# cold on every cycle; CD (from SOC 0.9, cold) on the cycles of VOLT_CD_CYCLES.
VOLT_BENCHMARK_RUNS = (("CS warm", "cs", False), ("CS cold", "cs", True))
VOLT_CD_RUN = ("CD cold", "cd", True)
VOLT_CD_CYCLES = ("udds",)
# Volt defaults of ``evgym simulate`` (DESIGN: the thesis's 22 degC test condition).
VOLT_DEFAULT_AMBIENT_C = 22.0
VOLT_AGENTS = ("rule-based",)
# Agents section of ``evgym benchmark``: every agent against the DP optimum on the
# cycles no bundled policy was trained on (they train on WLTC 3b segments),
# charge sustaining with a warm engine for the Volt, from SOC 0.9 for the BEVs.
# The bundled pretrained policies (``agents/pretrained``) join where they exist.
BENCHMARK_AGENT_CYCLES = ("udds", "hwfet", "us06")
BENCHMARK_AGENTS = {
    "bolt": ("max-regen", "dp"),
    "bolt2": ("best-gear", "max-regen", "dp"),
    "volt": ("rule-based", "power-follower", "ecms", "dp"),
}

# (label, breakdown key) of the energy-breakdown rows, in report order. The
# sinks add up to the net battery terminal energy over a cycle that ends at the
# speed it started (kinetic_net ~ 0); battery_loss is dissipated inside the
# cells (on top of the terminal energy) and "regenerated" is the gross energy
# returned to the battery while braking.
BREAKDOWN_ROWS = (
    ("rolling resistance", "road_rolling"),
    ("aerodynamic drag", "road_aero"),
    ("grade (net)", "grade_net"),
    ("kinetic (net)", "kinetic_net"),
    ("machine loss", "machine_loss"),
    ("inverter loss", "inverter_loss"),
    ("gearbox loss", "gearbox_loss"),
    ("shift synchronisation", "shift_sync"),
    ("accessories (12 V)", "accessories"),
    ("HVAC", "hvac"),
    ("friction braking", "friction_braking"),
    ("regenerated (gross)", "regenerated"),
    ("battery loss (in cells)", "battery_loss"),
)
# Breakdown keys that are not part of the terminal-energy sum.
BREAKDOWN_OUTSIDE_TERMINAL = ("regenerated", "battery_loss")


class UserError(EvgymUserError):
    """A problem with what the user asked for; reported as ``evgym: error: ...``."""


# A value that starts with a minus sign but is not an option: a negative number or a
# comma list that starts with one (-5, -.5, -5e1, -5,10,25). argparse alone takes
# "-5,10" for an unknown option ("expected one argument").
_NEGATIVE_VALUE = re.compile(r"-\.?\d")


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors read ``evgym: error: ...`` after the usage line,
    and whose options that take one value accept one that starts with a minus sign
    (``--ambient-c -5,10``): see :meth:`glue_negative_values`."""

    def __init__(self, *args, **kwargs):
        # set before super().__init__, which adds -h through add_argument
        self._value_options: set[str] = set()  # option strings that take one value
        self._all_options: set[str] = set()
        self._commands: dict[str, _Parser] = {}  # sub-command name -> its parser
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # noqa: D401 - argparse API
        self.print_usage(sys.stderr)
        self.exit(EXIT_USER, f"{PROG}: error: {message}\n")

    def add_argument(self, *args, **kwargs):
        action = super().add_argument(*args, **kwargs)
        self._all_options.update(action.option_strings)
        if action.option_strings and action.nargs is None:  # store / append: one value
            self._value_options.update(action.option_strings)
        return action

    def add_subparsers(self, **kwargs):
        action = super().add_subparsers(**kwargs)
        parser_of = action.add_parser

        def add_parser(name, **kw):
            p = parser_of(name, **kw)
            self._commands[name] = p
            for alias in kw.get("aliases", ()):
                self._commands[alias] = p
            return p

        action.add_parser = add_parser
        return action

    def _value_option(self, token: str) -> bool:
        """``token`` names an option that takes one value (exactly, or as the one
        option it abbreviates, as argparse allows)."""
        if token in self._value_options:
            return True
        if not token.startswith("--") or token in self._all_options:
            return False
        hits = [o for o in self._all_options if o.startswith(token)]
        return len(hits) == 1 and hits[0] in self._value_options

    def glue_negative_values(self, args: Sequence[str]) -> list[str]:
        """``--opt -5,10`` -> ``--opt=-5,10`` where ``--opt`` takes one value and the
        next token reads as a negative number or number list (not as an option of
        this parser); tokens after the sub-command follow its parser's options;
        nothing after ``--``."""
        out: list[str] = []
        parser, i, args = self, 0, list(args)
        while i < len(args):
            tok = args[i]
            if tok == "--":
                return out + args[i:]
            nxt = args[i + 1] if i + 1 < len(args) else None
            if (nxt is not None and parser._value_option(tok) and _NEGATIVE_VALUE.match(nxt)
                    and nxt not in parser._all_options):
                out.append(f"{tok}={nxt}")
                i += 2
                continue
            if tok in parser._commands:
                parser = parser._commands[tok]
            out.append(tok)
            i += 1
        return out

    def parse_known_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else args
        return super().parse_known_args(self.glue_negative_values(args), namespace)


# --------------------------------------------------------------------------- helpers


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _soc_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise argparse.ArgumentTypeError(
            f"SOC is a fraction in [0, 1], got {text!r} (was percent passed?)")
    return value


def _json_ready(obj):
    """Plain JSON types; NumPy scalars converted, non-finite floats -> null."""
    if isinstance(obj, dict):
        return {str(k): _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, int):
        return obj
    if hasattr(obj, "item"):  # NumPy scalar / 0-d array
        return _json_ready(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return str(obj)


def _print_json(obj) -> None:
    sys.stdout.write(json.dumps(_json_ready(obj), indent=2, allow_nan=False) + "\n")


def _clean(x: float, tol: float = 1e-9) -> float:
    """Round float noise (-1e-15) to 0 for display."""
    return 0.0 if abs(x) < tol else x


def _load_params(vehicle: str | None, config: str | None, *, allow_volt: bool = False):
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


def _is_volt(params) -> bool:
    from evgym.vehicles.volt import VoltParams

    return isinstance(params, VoltParams)


def default_agent(params) -> str:
    """rule-based for the Volt; best-gear for multi-speed BEVs, max-regen otherwise."""
    if _is_volt(params):
        return VOLT_AGENTS[0]
    return "best-gear" if params.n_gears > 1 else "max-regen"


def _controller(name: str):
    from evgym.controllers.bev import CONTROLLERS

    if name not in CONTROLLERS:
        raise UserError(f"unknown agent '{name}' (one of: {', '.join(CONTROLLERS)})")
    return CONTROLLERS[name]


def _volt_controller(name: str):
    if name not in VOLT_AGENTS:
        raise UserError(f"agent '{name}' does not drive the volt (one of: "
                        f"{', '.join(VOLT_AGENTS)})")
    from evgym.controllers.volt import volt_supervisor

    return volt_supervisor


def _agent_names() -> list[str]:
    # Kept literal so that building the parser imports nothing; checked against
    # evgym.controllers.bev.CONTROLLERS in tests/test_cli.py.
    return ["max-regen", "best-gear"]


# --------------------------------------------------------------------------- text tables


def _fmt(value, spec: str = ".2f") -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return format(value, spec)
    return str(value)


def breakdown_rows(summary: dict) -> list[tuple[str, float, float | None]]:
    """(label, Wh, % of net battery energy) per breakdown entry."""
    bd = summary["breakdown"]
    total = summary["battery_energy_wh"]
    rows = []
    for label, key in BREAKDOWN_ROWS:
        if key not in bd:
            continue
        wh = _clean(float(bd[key]))
        pct = 100.0 * wh / total if abs(total) > 1e-9 else None
        rows.append((label, wh, pct))
    return rows


def _unmet_seconds(summary: dict) -> str:
    miss = summary.get("unmet_demand")
    return f" over {miss['seconds']:g} s" if miss and miss["steps"] else ""


def format_summary(summary: dict) -> str:
    s = summary
    title = (f"{s['vehicle']} on {s['cycle']}"
             + (f" (agent {s['agent']})" if s.get("agent") else ""))
    kv = [
        ("distance", f"{s['distance_km']:.3f} km"),
        ("duration", f"{s['duration_s']:.0f} s"),
        ("battery energy", f"{s['battery_energy_wh']:.1f} Wh"),
        ("consumption", f"{_fmt(s['wh_per_km'])} Wh/km"),
        ("SOC", f"{s['initial_soc']:.4f} -> {s['final_soc']:.4f}"),
        ("shifts", str(s["shifts"])),
        ("unmet energy", f"{_clean(s['unmet_energy_wh']):.2f} Wh" + _unmet_seconds(s)),
        ("energy audit error", f"{s['energy_audit_error']:.2e} (relative)"),
    ]
    width = max(len(k) for k, _ in kv)
    lines = [title, *(f"  {k.ljust(width)}  {v}" for k, v in kv), ""]
    rows = [(label, f"{wh:.1f}", _fmt(pct, ".1f")) for label, wh, pct in breakdown_rows(s)]
    lines.append(text_table(["energy breakdown", "Wh", "% of battery"], rows, indent="  "))
    unmet = _clean(s["unmet_energy_wh"])
    total = (f"it plus the {unmet:.1f} Wh of unmet demand" if abs(unmet) >= 0.05
             else "it")
    lines.append(f"  (% of net battery energy; the sinks above 'regenerated' add up to "
                 f"{total}, battery loss is dissipated in the cells on top)")
    return "\n".join(lines)


# (label, breakdown key) of the Volt energy-flow table: sources, then sinks. The
# sinks add up to the sources (the energy audit).
VOLT_SOURCE_ROWS = (
    ("fuel (LHV)", "fuel_energy"),
    ("battery cells (net OCV x I)", "cells_net"),
    ("unmet demand", "unmet"),
)
VOLT_SINK_ROWS = (
    ("engine loss (heat, exhaust)", "engine_loss"),
    ("MGA loss", "mga_loss"),
    ("MGB loss", "mgb_loss"),
    ("inverter loss", "inverter_loss"),
    ("final drive loss", "final_drive_loss"),
    ("drive-unit inertia (net)", "drive_unit_inertia_net"),
    ("drive-unit clutch sync (net)", "drive_unit_sync_net"),
    ("auxiliary pump", "aux_pump"),
    ("accessories (12 V)", "accessories"),
    ("HVAC", "hvac"),
    ("battery loss (in cells)", "battery_loss"),
    ("rolling resistance", "road_rolling"),
    ("aerodynamic drag", "road_aero"),
    ("grade (net)", "grade_net"),
    ("kinetic (net)", "kinetic_net"),
    ("friction braking", "friction_braking"),
)
VOLT_INFO_ROWS = (
    ("engine brake work", "engine_brake_work"),
    ("penalty fuel (in fuel)", "penalty_fuel_energy"),
    ("regenerated while braking", "regenerated"),
    ("battery charged (gross)", "battery_charged"),
)


def format_volt_summary(summary: dict) -> str:
    s = summary
    run = (f"{s['mode'].upper()}, {'cold' if s['cold_start'] else 'warm'} start, "
           f"{s['ambient_c']:g} degC")
    title = (f"{s['vehicle']} on {s['cycle']}"
             + (f" (agent {s['agent']}, {run})" if s.get("agent") else f" ({run})"))
    corr = s["soc_correction"]
    pen = s["penalties_g"]
    lightoff = s["catalyst_lightoff_s"]
    lightoff_txt = ("never" if lightoff is None else
                    f"at {lightoff:.0f} s ({s['catalyst_lightoff_after_start_s']:.0f} s "
                    "after the first start)")
    nec = corr["net_energy_change_ratio"]
    kv = [
        ("distance", f"{s['distance_km']:.3f} km"),
        ("duration", f"{s['duration_s']:.0f} s"),
        ("fuel", f"{s['fuel_g']:.1f} g ({s['fuel_mj']:.2f} MJ, {_fmt(s['fuel_g_per_km'])} g/km)"),
        ("SOC-corrected fuel",
         f"{s['soc_corrected_fuel_g']:.1f} g ({corr['fuel_equivalent_g']:+.1f} g for "
         f"{corr['battery_energy_delta_wh']:+.1f} Wh of battery, engine-to-battery "
         f"efficiency {corr['engine_to_battery_efficiency']:.2f}"
         + ("" if nec is None else f"; NEC {100 * nec:+.2f} % of fuel energy") + ")"),
        ("battery energy", f"{s['battery_energy_wh']:.1f} Wh ({_fmt(s['wh_per_km'])} Wh/km)"),
        ("SOC", f"{s['initial_soc']:.4f} -> {s['final_soc']:.4f} "
                f"(CS target {s['target_soc']:.2f})"),
        ("engine", f"{s['engine_starts']} starts, on {s['engine_on_s']:.0f} s"),
        ("catalyst light-off", lightoff_txt),
        ("mode switches", str(s["mode_switches"])),
        ("mode time", "  ".join(f"{k} {v:.0f} s" for k, v in s["mode_time_s"].items())),
        ("fuel penalties", (f"catalyst {pen['catalyst']:.2f} g, cold start "
                            f"{pen['cold_start']:.2f} g, cranking {pen['cranking']:.2f} g, "
                            f"transient {pen['transient']:.2f} g")),
        ("steps at a limit", str(s["limit_steps"])),
        ("unmet energy", f"{_clean(s['unmet_energy_wh']):.2f} Wh" + _unmet_seconds(s)),
        ("energy audit error", f"{s['energy_audit_error']:.2e} (relative)"),
    ]
    width = max(len(k) for k, _ in kv)
    lines = [title, *(f"  {k.ljust(width)}  {v}" for k, v in kv), ""]
    bd = s["breakdown"]
    total_in = sum(max(bd[k], 0.0) for _, k in VOLT_SOURCE_ROWS)

    def rows_of(spec):
        out = []
        for label, key in spec:
            wh = _clean(float(bd[key]))
            pct = 100.0 * wh / total_in if total_in > 1e-9 else None
            out.append((label, f"{wh:.1f}", _fmt(pct, ".1f")))
        return out

    rows = ([("sources", "", "")] + [("  " + a, b, c) for a, b, c in rows_of(VOLT_SOURCE_ROWS)]
            + [("sinks", "", "")] + [("  " + a, b, c) for a, b, c in rows_of(VOLT_SINK_ROWS)]
            + [("for information", "", "")]
            + [("  " + a, b, c) for a, b, c in rows_of(VOLT_INFO_ROWS)])
    lines.append(text_table(["energy flow", "Wh", "% of inputs"], rows, indent="  "))
    lines.append("  (% of fuel + net cell energy + unmet; the sinks add up to the sources)")
    return "\n".join(lines)


RANGE_ROWS = (
    ("UDDS", "udds_wh_per_km", "Wh/km", ".2f"),
    ("HWFET", "hwfet_wh_per_km", "Wh/km", ".2f"),
    ("combined (55 % UDDS + 45 % HWFET)", "combined_wh_per_km", "Wh/km", ".2f"),
    ("adjusted (combined / 0.7)", "adjusted_wh_per_km", "Wh/km", ".2f"),
    ("nominal battery energy", "nominal_energy_kwh", "kWh", ".2f"),
    ("EPA range", "range_km", "km", ".1f"),
)


def format_range(result: dict) -> str:
    title = f"EPA two-cycle range, {result['vehicle']}"
    if result.get("agent"):
        title += f" (agent {result['agent']})"
    rows = [(label, _fmt(result.get(key), spec), unit)
            for label, key, unit, spec in RANGE_ROWS if key in result]
    width_l = max(len(r[0]) for r in rows)
    width_v = max(len(r[1]) for r in rows)
    return "\n".join([title] + [f"  {a.ljust(width_l)}  {b.rjust(width_v)} {c}"
                                for a, b, c in rows])


# --------------------------------------------------------------------------- commands


PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def _check_plot_path(path: str) -> None:
    """Fail before simulating if the plot cannot be written."""
    p = Path(path)
    if p.suffix.lower() not in PLOT_SUFFIXES:
        raise UserError(f"--plot {path}: file name must end in one of {', '.join(PLOT_SUFFIXES)}")
    if not p.parent.is_dir():
        raise UserError(f"--plot {path}: folder {p.parent} does not exist")


def cmd_simulate(args) -> int:
    from evgym.cycles import load_cycle
    from evgym.simulate import simulate_bev

    if args.plot:
        _check_plot_path(args.plot)
    params = _load_params(args.vehicle, args.config, allow_volt=True)
    if _is_volt(params):
        return _simulate_volt(args, params)
    volt_only = [flag for flag, value in (("--mode", args.mode),
                                          ("--cold-start/--warm-start", args.cold_start))
                 if value is not None]
    if volt_only:
        verb = "applies" if len(volt_only) == 1 else "apply"
        raise UserError(f"{' and '.join(volt_only)} only {verb} to the volt (a plug-in hybrid); "
                        f"vehicle '{params.name}' is battery-electric")
    cycle = load_cycle(args.cycle, dt_s=args.dt)
    agent = args.agent or default_agent(params)
    controller = _controller(agent)
    init_soc = 0.9 if args.init_soc is None else args.init_soc
    sim = simulate_bev(params, cycle, controller, init_soc=init_soc,
                       ambient_c=args.ambient_c)
    return _emit_run(args, sim, agent, params, "plot_bev_run", format_summary)


def _simulate_volt(args, params) -> int:
    from evgym.cycles import load_cycle
    from evgym.simulate import simulate_volt

    agent = args.agent or default_agent(params)
    controller = _volt_controller(agent)
    cycle = load_cycle(args.cycle, dt_s=args.dt)
    # no --ambient-c: the cycle's ambient_c column, else the thesis's 22 degC
    ambient = args.ambient_c if args.ambient_c is not None else (
        None if cycle.ambient_c is not None else VOLT_DEFAULT_AMBIENT_C)
    sim = simulate_volt(params, cycle, controller, mode=args.mode or "cs",
                        cold_start=True if args.cold_start is None else args.cold_start,
                        init_soc=args.init_soc, ambient_c=ambient)
    return _emit_run(args, sim, agent, params, "plot_volt_run", format_volt_summary)


# A step counts as unmet demand where the powertrain fell short of the trace (wheel
# traction or battery power it could not deliver) by more than this. ASSUMPTION (ours):
# 1 W, far above the float noise of the per-step power balance (about 1e-12 W at the
# 10 kW scale of driving) and far below any shortfall that matters.
UNMET_DEMAND_W = 1.0


def unmet_demand(sim) -> dict:
    """Where the vehicle could not follow the trace: ``seconds`` (steps whose unmet
    wheel or battery power exceeds :data:`UNMET_DEMAND_W`, times the step), ``steps``,
    ``first_s`` (start of the first such step, s from the cycle start, or None) and
    ``peak_kw`` (the largest shortfall)."""
    import numpy as np

    t = sim.trace
    short = (np.maximum(np.asarray(t["unmet_wheel_w"])[:, 0], 0.0)
             + np.maximum(np.asarray(t["unmet_batt_w"])[:, 0], 0.0))
    hit = np.flatnonzero(short > UNMET_DEMAND_W)
    return {"seconds": float(hit.size * sim.dt_s), "steps": int(hit.size),
            "first_s": float(sim.step_time_s[hit[0]]) if hit.size else None,
            "peak_kw": float(short.max() / 1000.0) if short.size else 0.0}


def _warn_unmet(sim, summary: dict) -> None:
    miss = summary["unmet_demand"]
    if not miss["steps"]:
        return
    _progress(f"{PROG} simulate: warning: {summary['vehicle']} could not follow the trace "
              f"{summary['cycle']} for {miss['seconds']:g} s of {sim.cycle.duration_s:g} s "
              f"({miss['steps']} steps from t = {miss['first_s']:g} s; unmet demand "
              f"{summary['unmet_energy_wh']:.1f} Wh, at most {miss['peak_kw']:.1f} kW): the "
              "figures are for the trace as demanded, which this vehicle cannot drive")


def _emit_run(args, sim, agent: str, params, plot: str, fmt) -> int:
    """Plot (``--plot``, with ``evgym.report.<plot>``) and print one simulated run;
    warn on stderr where the vehicle could not follow the trace."""
    sim.meta["agent"] = agent
    summary = sim.summary()
    summary["unmet_demand"] = unmet_demand(sim)
    _warn_unmet(sim, summary)
    if args.plot:
        from evgym import report

        path = getattr(report, plot)(sim, args.plot, params=params)
        _progress(f"{PROG}: wrote {path}")
    if args.json:
        _print_json(summary)
    else:
        print(fmt(summary))
    return 0


def run_range(params, agent: str | None = None) -> dict:
    from evgym.simulate import epa_range

    agent = agent or default_agent(params)
    result = epa_range(params, _controller(agent))
    return {**result, "agent": agent}


def cmd_range(args) -> int:
    params = _load_params(args.vehicle, args.config)
    result = run_range(params, args.agent)
    if args.json:
        _print_json(result)
    else:
        print(format_range(result))
    return 0


def cmd_cycles(args) -> int:
    from evgym.cycles import bundled_cycle_info

    info = bundled_cycle_info()
    if args.json:
        _print_json({"cycles": info})
        return 0
    rows = [(c["name"], f"{c['duration_s']:.0f}", f"{c['distance_km']:.3f}",
             f"{c['max_speed_kph']:.1f}", f"{c['mean_speed_kph']:.1f}") for c in info]
    print(text_table(["cycle", "duration s", "distance km", "max km/h", "mean km/h"], rows))
    return 0


def volt_benchmark_plan(cycles: Sequence[str]) -> list[tuple[str, str, str, bool]]:
    """(cycle, label, mode, cold start) of the Volt's benchmark runs."""
    plan = [(c, *run) for c in cycles for run in VOLT_BENCHMARK_RUNS]
    plan += [(c, *VOLT_CD_RUN) for c in cycles if c in VOLT_CD_CYCLES]
    return plan


def benchmark_runs(vehicles: Sequence[str], cycles: Sequence[str],
                   agents: Sequence[str] | None = None) -> list[dict]:
    """One row per (vehicle, agent, cycle, run): the simulation summary plus ``agent``
    and ``run`` (a label: "-" for BEVs, which start at SOC 0.9 and 20 degC; "CS warm",
    "CS cold", "CD cold" for the Volt, at 22 degC, see ``volt_benchmark_plan``).

    ``agents=None`` runs each vehicle with its default agent; otherwise every
    listed agent that can drive the vehicle (the table then gets one row per agent).
    """
    from evgym.cycles import load_cycle
    from evgym.simulate import simulate_bev, simulate_volt

    rows = []
    for vehicle in vehicles:
        params = _load_params(vehicle, None, allow_volt=True)
        volt = _is_volt(params)
        names = ([a for a in agents if (a in VOLT_AGENTS) == volt] if agents
                 else [default_agent(params)])
        for agent in names:
            if volt:
                controller = _volt_controller(agent)
                for cycle_name, label, mode, cold in volt_benchmark_plan(cycles):
                    _progress(f"{PROG}: simulating {vehicle} / {agent} on {cycle_name} "
                              f"({label}) ...")
                    sim = simulate_volt(params, load_cycle(cycle_name), controller, mode=mode,
                                        cold_start=cold, ambient_c=VOLT_DEFAULT_AMBIENT_C)
                    sim.meta["agent"] = agent
                    rows.append({"vehicle_key": vehicle, "run": label, **sim.summary()})
                continue
            controller = _controller(agent)
            for cycle_name in cycles:
                _progress(f"{PROG}: simulating {vehicle} / {agent} on {cycle_name} ...")
                sim = simulate_bev(params, load_cycle(cycle_name), controller)
                sim.meta["agent"] = agent
                rows.append({"vehicle_key": vehicle, "run": "-", **sim.summary()})
    return rows


ENERGY_COLUMNS = (
    # header, key, format
    ("vehicle", "vehicle", "s"),
    ("agent", "agent", "s"),
    ("cycle", "cycle", "s"),
    ("run", "run", "s"),
    ("Wh/km", "wh_per_km", ".1f"),
    ("kWh", "battery_energy_kwh", ".3f"),
    ("fuel g", "fuel_g", ".1f"),
    ("final SOC", "final_soc", ".4f"),
    ("shifts/switches", "shifts_or_switches", "d"),
    ("audit error", "energy_audit_error", ".1e"),
)
VOLT_COLUMNS = (
    ("cycle", "cycle", "s"),
    ("run", "run", "s"),
    ("fuel g", "fuel_g", ".1f"),
    ("SOC-corr. g", "soc_corrected_fuel_g", ".1f"),
    ("g/km", "fuel_g_per_km", ".2f"),
    ("final SOC", "final_soc", ".4f"),
    ("starts", "engine_starts", "d"),
    ("switches", "mode_switches", "d"),
    ("EV s", "ev_time_s", ".0f"),
    ("light-off s", "catalyst_lightoff_s", ".0f"),
    ("cat. g", "pen_catalyst", ".2f"),
    ("cold g", "pen_cold_start", ".2f"),
    ("crank g", "pen_cranking", ".2f"),
    ("trans. g", "pen_transient", ".2f"),
    ("unmet Wh", "unmet_energy_wh", ".1f"),
)
RANGE_COLUMNS = (
    ("vehicle", "vehicle", "s"),
    ("agent", "agent", "s"),
    ("UDDS Wh/km", "udds_wh_per_km", ".1f"),
    ("HWFET Wh/km", "hwfet_wh_per_km", ".1f"),
    ("combined Wh/km", "combined_wh_per_km", ".1f"),
    ("adjusted Wh/km", "adjusted_wh_per_km", ".1f"),
    ("range km", "range_km", ".1f"),
)


def _derived(row: dict, key: str):
    """Table values computed from a summary (None where they do not apply)."""
    if key == "battery_energy_kwh":
        return row["battery_energy_wh"] / 1000.0
    if key == "shifts_or_switches":
        return row.get("shifts", row.get("mode_switches"))
    if key == "ev_time_s" and "mode_time_s" in row:
        return row["mode_time_s"].get("EV1", 0.0) + row["mode_time_s"].get("EV2", 0.0)
    if key.startswith("pen_") and "penalties_g" in row:
        return row["penalties_g"].get(key[len("pen_"):])
    return None


def table_cells(rows: Sequence[dict], columns) -> tuple[list[str], list[list[str]]]:
    headers = [c[0] for c in columns]
    cells = []
    for row in rows:
        out = []
        for _, key, spec in columns:
            value = row.get(key)
            if value is None:
                value = _derived(row, key)
            if spec == "s":
                out.append("-" if value is None else str(value))
            else:
                out.append(_fmt(_clean(value) if isinstance(value, float) else value, spec))
        cells.append(out)
    return headers, cells


def pretrained_agents(vehicle: str) -> tuple[list[str], list[str]]:
    """(specs, notes): the bundled SB3 policies that can drive ``vehicle`` ("ppo",
    "sac"), and a note for each one that is defined but cannot run here."""
    from evgym.agents.harness import VEHICLE_ENVS
    from evgym.agents.training.config import presets

    env_id = VEHICLE_ENVS.get(vehicle)
    specs, notes = [], []
    for name, preset in presets().items():
        if preset["env"] != env_id:
            continue
        algo = preset["algo"]
        try:
            from evgym.agents.sb3_agents import resolve_model_path

            resolve_model_path(algo, None, env_id)
        except ValueError:
            notes.append(f"preset {name}: no bundled model (train it with "
                         f"`evgym train --preset {name}`)")
            continue
        try:
            import stable_baselines3  # noqa: F401
        except ImportError:
            notes.append(f"preset {name}: stable-baselines3 is not installed "
                         "(pip install -e \".[rl]\")")
            continue
        if algo not in specs:
            specs.append(algo)
    return specs, notes


def benchmark_agents(vehicles: Sequence[str], cycles: Sequence[str]) -> tuple[list, list]:
    """(results, notes): the evaluation harness for every benchmark agent of each
    vehicle (``BENCHMARK_AGENTS`` plus the bundled policies) on ``cycles``."""
    from evgym.agents import harness

    results, notes = [], []
    for vehicle in vehicles:
        if vehicle not in BENCHMARK_AGENTS:
            notes.append(f"{vehicle}: no agent list (agents run for "
                         f"{', '.join(BENCHMARK_AGENTS)})")
            continue
        extra, why = pretrained_agents(vehicle)
        notes += [f"{vehicle}: {w}" for w in why]
        results += harness.evaluate(vehicle, [*BENCHMARK_AGENTS[vehicle], *extra], cycles,
                                    mode="cs", warm=True,
                                    progress=lambda m: _progress(f"{PROG}: {m}"))
    return results, notes


def _vehicle_file(name: str):
    from evgym.vehicles.loader import resolve_vehicle_path

    try:
        return resolve_vehicle_path(name).resolve()
    except EvgymUserError:  # ConfigError
        return name  # unknown: reported by the run with its own message


def _refuse_repeats(flag: str, values, key) -> None:
    """An option given twice (or by two aliases of one thing) would run it twice."""
    seen: dict = {}
    for v in values:
        k = key(v)
        if k in seen:
            raise UserError(f"{flag} {v!r} repeats {flag} {seen[k]!r}; give each once")
        seen[k] = v


def cmd_benchmark(args) -> int:
    from evgym import report
    from evgym.cycles import bundled_cycle_names

    vehicles = args.vehicle or list(BENCHMARK_VEHICLES)
    cycles = args.cycle or bundled_cycle_names()
    _refuse_repeats("--vehicle", vehicles, _vehicle_file)
    _refuse_repeats("--cycle", cycles, str.lower)
    for name in cycles:
        if name not in bundled_cycle_names():
            raise UserError(f"--cycle {name!r}: benchmark runs bundled cycles only "
                            f"({', '.join(bundled_cycle_names())}); use `evgym evaluate "
                            "--cycles PATH` for your own trace")
    runs = benchmark_runs(vehicles, cycles)
    ranges = []
    volt_keys = set()
    for vehicle in vehicles:
        params = _load_params(vehicle, None, allow_volt=True)
        if _is_volt(params):
            volt_keys.add(vehicle)
            continue  # the EPA two-cycle range is a BEV figure
        _progress(f"{PROG}: EPA range of {vehicle} ...")
        ranges.append(run_range(params))

    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    removed = report.clear_previous_report(out_dir / "report.md")
    if removed:
        _progress(f"{PROG}: {out_dir}: removed the previous benchmark report and its "
                  f"{len(removed) - 1} plot(s)")
    plots = {}
    for vehicle in vehicles:
        vrows = [r for r in runs if r["vehicle_key"] == vehicle]
        name = vrows[0]["vehicle"] if vrows else vehicle
        draw = report.plot_volt_benchmark if vehicle in volt_keys else report.plot_benchmark
        plots[vehicle] = draw(vrows, out_dir / f"{name}.png", title=name)
    volt_runs = [r for r in runs if r["vehicle_key"] in volt_keys]
    e_head, e_cells = table_cells(runs, ENERGY_COLUMNS)
    r_head, r_cells = table_cells(ranges, RANGE_COLUMNS)
    v_head, v_cells = table_cells(volt_runs, VOLT_COLUMNS)
    sections = [
        ("Energy per cycle", report.markdown_table(e_head, e_cells),
         "Battery terminal energy (discharge positive) and fuel over each cycle run ("
         + ", ".join(cycles) + "). BEVs start at SOC 0.9 and 20 degC; the Volt at 22 degC, charge "
         "sustaining (CS) from its target SOC with a warm or a cold (coolant and "
         "catalyst at ambient) engine, and charge depleting (CD) from SOC 0.9. "
         "Shifts (BEV) or mode switches (Volt). The audit error is the relative "
         "residual of the energy balance."),
    ]
    if volt_runs:
        sections.append((
            "Volt PHEV: fuel, SOC correction and penalties",
            report.markdown_table(v_head, v_cells),
            "SOC-corrected fuel (SAE J1711 style) = fuel + nominal battery energy x "
            "(initial - final SOC) / (LHV x 0.30 engine-to-battery efficiency). "
            "Light-off: cycle time at which the catalyst first reaches light-off after "
            "the first engine start. Penalties: catalyst heating, cold start, cranking, "
            "transient fuel (g). For reference, volt_gen2_energy_thesis reports 405 g "
            "measured on UDDS CS (cold start, 22 degC) and 401 g / 367 g for its model "
            "with / without the penalties."))
    if ranges:
        sections.append((
            "EPA two-cycle range", report.markdown_table(r_head, r_cells),
            "55 % UDDS + 45 % HWFET consumption, divided by 0.7; range = nominal "
            "pack energy / adjusted consumption (bolt_bev_model_validated: 380 km "
            "modelled, 383 km EPA label for the single-speed Bolt)."))
    captions = {True: "fuel, SOC-corrected fuel and penalties",
                False: "consumption and energy breakdown"}
    images = [(f"{v}: {captions[v in volt_keys]}", p) for v, p in plots.items()]
    agent_results, agent_notes = [], []
    agent_cycles = [c for c in cycles if c in BENCHMARK_AGENT_CYCLES]
    if not args.skip_agents and agent_cycles:
        from evgym.agents import harness

        agent_results, agent_notes = benchmark_agents(vehicles, agent_cycles)
        for vehicle in dict.fromkeys(r["vehicle"] for r in agent_results):
            rows = [r for r in agent_results if r["vehicle"] == vehicle]
            head, cells = harness.table_rows(rows)
            volt = rows[0]["cost_metric"] == "soc_corrected_fuel_g"
            notes = [n for n in agent_notes if n.startswith(f"{vehicle}: ")]
            sections.append((
                f"Agents against the DP optimum: {vehicle}",
                report.markdown_table(head, cells, left=3),
                "Every agent on the same env instances (`evgym evaluate`, whole cycle, "
                + ("charge sustaining from SOC 0.17 with a warm engine" if volt else
                   "from SOC 0.9")
                + "); the cycles are held out from the bundled policies' training "
                "(WLTC 3b segments). Gap to DP: cost above the dynamic-programming "
                "optimum of the same cycle ("
                + ("SOC-corrected fuel, J1711 style; the costate gap prices the SOC "
                   "change at the DP's own marginal value of SOC instead)" if volt else
                   "battery kWh). `best-gear` here is the agents' shift map with "
                   "hysteresis; the energy table's `best-gear` takes the more efficient "
                   "gear every step")
                + "." + (" " + "; ".join(notes) + "." if notes else "")))
        images += harness.plots(agent_results, out_dir / "agents")
    command = " ".join(["evgym benchmark", *(f"--vehicle {v}" for v in args.vehicle or ()),
                        *(f"--cycle {c}" for c in args.cycle or ()),
                        *(["--skip-agents"] if args.skip_agents else [])])
    md_path = report.write_benchmark_report(out_dir / "report.md", sections=sections,
                                            images=images, command=command)
    _progress(f"{PROG}: wrote {md_path}")
    if args.json:
        from evgym.agents.harness import json_rows

        _print_json({"runs": [{k: v for k, v in r.items() if k != "vehicle_key"}
                              for r in runs],
                     "range": ranges, "report": str(md_path),
                     "plots": {v: str(p) for v, p in plots.items()},
                     "agents": json_rows(agent_results), "agent_notes": agent_notes})
    else:
        print("Energy per cycle")
        print(text_table(e_head, e_cells, left=4))
        if volt_runs:
            print()
            print("Volt PHEV: fuel, SOC correction and penalties")
            print(text_table(v_head, v_cells, left=2))
        if ranges:
            print()
            print("EPA two-cycle range")
            print(text_table(r_head, r_cells, left=2))
        if agent_results:
            from evgym.agents import harness

            print()
            print("Agents against the DP optimum (gap to DP: cost above DP's)")
            print(harness.format_table(agent_results))
            for note in agent_notes:
                print(f"  note: {note}")
        print()
        print(f"report: {md_path}")
    return 0


# --------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    from evgym.commands import ambient_arg, float_arg

    parser = _Parser(prog=PROG, description="evgym: vehicle energy simulation and benchmarks",
                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true",
                        help="print the traceback of user errors too (also after COMMAND)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def vehicle_options(p, with_config=True, volt=False):
        p.add_argument("--vehicle", metavar="NAME",
                       help="bundled vehicle: bolt, bolt2 (two-speed Bolt)"
                            + (", volt (Volt Gen II PHEV)" if volt else ""))
        if with_config:
            p.add_argument("--config", metavar="YAML",
                           help="vehicle YAML file (alternative to --vehicle)")
        p.add_argument("--agent", choices=_agent_names() + (list(VOLT_AGENTS) if volt else []),
                       help="controller (default: best-gear for multi-speed vehicles, "
                            "max-regen otherwise" + ("; rule-based for the volt)" if volt
                                                     else ")"))

    p = sub.add_parser("simulate", help="drive one vehicle over one cycle")
    vehicle_options(p, volt=True)
    p.add_argument("--cycle", required=True, metavar="NAME|CSV",
                   help="bundled cycle (udds, hwfet, us06, wltc3b) or a CSV file")
    p.add_argument("--init-soc", type=_soc_arg, default=None, metavar="X",
                   help="initial state of charge, fraction 0..1 (default 0.9; volt: the "
                        "charge-sustaining target in --mode cs, 0.9 in --mode cd)")
    p.add_argument("--ambient-c", type=ambient_arg(), default=None, metavar="T",
                   help="ambient temperature in degC (default: the cycle's ambient_c "
                        f"column, else 20; volt: else {VOLT_DEFAULT_AMBIENT_C:g})")
    p.add_argument("--dt", type=float_arg(0.0, 10.0, "a time step in s", open_lo=True),
                   default=None, metavar="S",
                   help="resample the cycle to a uniform step of S seconds (linear "
                        "interpolation; needed for an unevenly sampled trace)")
    p.add_argument("--mode", choices=("cs", "cd"), default=None,
                   help="volt only: charge sustaining (default) or charge depleting")
    start = p.add_mutually_exclusive_group()
    start.add_argument("--cold-start", dest="cold_start", action="store_const", const=True,
                       default=None,
                       help="volt only: coolant and catalyst at ambient (default)")
    start.add_argument("--warm-start", dest="cold_start", action="store_const", const=False,
                       help="volt only: coolant at the thermostat, catalyst lit off")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="write a PNG of the run")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("range", help="EPA two-cycle range (55 %% UDDS, 45 %% HWFET, x0.7)")
    vehicle_options(p)
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=cmd_range)

    p = sub.add_parser("cycles", help="list the bundled drive cycles")
    p.add_argument("--json", action="store_true", help="print the list as one JSON object")
    p.set_defaults(func=cmd_cycles)

    p = sub.add_parser("benchmark",
                       help="every bundled vehicle on every bundled cycle, every agent "
                            "against the DP optimum, + report")
    p.add_argument("--out", default=DEFAULT_REPORT_DIR, metavar="DIR",
                   help=f"report folder (default {DEFAULT_REPORT_DIR})")
    p.add_argument("--vehicle", action="append", metavar="NAME",
                   help="limit to this vehicle (repeatable; default: "
                        f"{', '.join(BENCHMARK_VEHICLES)})")
    p.add_argument("--cycle", action="append", metavar="NAME",
                   help="limit to this cycle (repeatable; default: every bundled cycle)")
    p.add_argument("--skip-agents", action="store_true",
                   help="physics rows only: skip the agents (rule-based, ECMS, DP, bundled "
                        "policies) on " + ", ".join(BENCHMARK_AGENT_CYCLES))
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    p.set_defaults(func=cmd_benchmark)
    _add_plugin_commands(sub)
    for command in set(parser._commands.values()):
        # SUPPRESS: a sub-command without --debug keeps the top level's value
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                             help="print the traceback of user errors too")
    return parser


# Commands that live in their own modules (evgym/commands/NAME.py): each exposes
# add_parser(subparsers) and run(args) -> int. Imported when the parser is built,
# so `import evgym.cli` stays light.
PLUGIN_COMMANDS = ("evaluate", "train", "platoon", "effects", "synth-logs", "diagnose", "logs",
                   "validate")


def _add_plugin_commands(sub) -> None:
    import importlib

    for name in PLUGIN_COMMANDS:
        try:
            module_name = f"evgym.commands.{name.replace('-', '_')}"
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name and exc.name != "evgym.commands":
                raise
            continue
        p = module.add_parser(sub)
        if p is not None and p.get_default("func") is None:
            p.set_defaults(func=module.run)


EPILOG = f"""\
exit status:
  0    success
  {EXIT_USER}    bad input (an argument, a vehicle YAML, a cycle or log file, a file that
       cannot be read or written): one line "{PROG}: error: ..." on stderr
  {EXIT_INTERNAL}    internal error (a bug in evgym): "{PROG}: internal error ..." and the
       traceback on stderr; please report it to {REPORT_TO}
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C)

option values may start with a minus sign: --ambient-c -5,10,25 (or --ambient-c=-5,10,25)
"""


def _os_error_message(exc: OSError) -> str:
    """``PATH: reason`` for an error the OS raised about a file, else the message."""
    if exc.filename is None or not exc.strerror:
        return str(exc) or type(exc).__name__
    target = f" -> {exc.filename2}" if exc.filename2 is not None else ""
    return f"{exc.filename}{target}: {exc.strerror}"


def _report_internal_error(exc: BaseException) -> int:
    import traceback

    traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
    detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    print(f"{PROG}: internal error (a bug in evgym, not in your input), please report it "
          f"to {REPORT_TO} with the command and the traceback above: {detail}",
          file=sys.stderr)
    return EXIT_INTERNAL


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``evgym``; returns the exit status (see ``EPILOG``).

    User errors (the :class:`evgym.errors.EvgymUserError` family, and
    :class:`OSError` from a file) print one line; anything else is an internal
    error, printed with its traceback. ``--debug`` prints the traceback of user
    errors too.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return exc.code if isinstance(exc.code, int) else EXIT_USER
    debug = getattr(args, "debug", False)
    try:
        return args.func(args)
    except BrokenPipeError:  # the reader stopped early (`evgym ... | head`): not an error
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)  # no second error at interpreter exit
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (EvgymUserError, OSError) as exc:
        if debug:
            import traceback

            traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
        msg = (_os_error_message(exc) if isinstance(exc, OSError)
               else str(exc) or type(exc).__name__)
        print(f"{PROG}: error: {msg}", file=sys.stderr)
        return EXIT_USER
    except Exception as exc:  # a bug: never reported as the user's mistake
        return _report_internal_error(exc)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
