"""``evgym simulate``: drive one vehicle over one cycle with a built-in controller.

Usage::

    evgym simulate --vehicle bolt --cycle udds [--agent best-gear] [--json] [--plot run.png]
    evgym simulate --config my_bev.yaml --cycle my_trace.csv --init-soc 0.8 --ambient-c -5
    evgym simulate --vehicle volt --cycle udds [--agent rule-based] [--mode cs|cd]
                   [--cold-start|--warm-start] [--ambient-c 22] [--init-soc X] [--json]

The text summary is the run's figures and its energy breakdown (BEV) or energy
flow (Volt) table; ``--json`` prints the summary as one JSON object. A warning
goes to stderr where the vehicle could not follow the trace.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from evgym.commands import PROG, UserError, ambient_arg, clean, float_arg, fmt, print_json, progress
from evgym.commands.vehicle_args import (
    add_vehicle_options,
    bev_controller,
    default_agent,
    is_volt,
    load_params,
    volt_controller,
)
from evgym.tables import text_table

# Volt defaults of ``evgym simulate`` (DESIGN: the thesis's 22 degC test condition).
VOLT_DEFAULT_AMBIENT_C = 22.0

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


def soc_arg(text: str) -> float:
    """argparse ``type=`` of ``--init-soc``: a fraction in [0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise argparse.ArgumentTypeError(
            f"SOC is a fraction in [0, 1], got {text!r} (was percent passed?)")
    return value


def breakdown_rows(summary: dict) -> list[tuple[str, float, float | None]]:
    """(label, Wh, % of net battery energy) per breakdown entry."""
    bd = summary["breakdown"]
    total = summary["battery_energy_wh"]
    rows = []
    for label, key in BREAKDOWN_ROWS:
        if key not in bd:
            continue
        wh = clean(float(bd[key]))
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
        ("consumption", f"{fmt(s['wh_per_km'])} Wh/km"),
        ("SOC", f"{s['initial_soc']:.4f} -> {s['final_soc']:.4f}"),
        ("shifts", str(s["shifts"])),
        ("unmet energy", f"{clean(s['unmet_energy_wh']):.2f} Wh" + _unmet_seconds(s)),
        ("energy audit error", f"{s['energy_audit_error']:.2e} (relative)"),
    ]
    width = max(len(k) for k, _ in kv)
    lines = [title, *(f"  {k.ljust(width)}  {v}" for k, v in kv), ""]
    rows = [(label, f"{wh:.1f}", fmt(pct, ".1f")) for label, wh, pct in breakdown_rows(s)]
    lines.append(text_table(["energy breakdown", "Wh", "% of battery"], rows, indent="  "))
    unmet = clean(s["unmet_energy_wh"])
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
        ("fuel", f"{s['fuel_g']:.1f} g ({s['fuel_mj']:.2f} MJ, {fmt(s['fuel_g_per_km'])} g/km)"),
        ("SOC-corrected fuel",
         f"{s['soc_corrected_fuel_g']:.1f} g ({corr['fuel_equivalent_g']:+.1f} g for "
         f"{corr['battery_energy_delta_wh']:+.1f} Wh of battery, engine-to-battery "
         f"efficiency {corr['engine_to_battery_efficiency']:.2f}"
         + ("" if nec is None else f"; NEC {100 * nec:+.2f} % of fuel energy") + ")"),
        ("battery energy", f"{s['battery_energy_wh']:.1f} Wh ({fmt(s['wh_per_km'])} Wh/km)"),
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
        ("unmet energy", f"{clean(s['unmet_energy_wh']):.2f} Wh" + _unmet_seconds(s)),
        ("energy audit error", f"{s['energy_audit_error']:.2e} (relative)"),
    ]
    width = max(len(k) for k, _ in kv)
    lines = [title, *(f"  {k.ljust(width)}  {v}" for k, v in kv), ""]
    bd = s["breakdown"]
    total_in = sum(max(bd[k], 0.0) for _, k in VOLT_SOURCE_ROWS)

    def rows_of(spec):
        out = []
        for label, key in spec:
            wh = clean(float(bd[key]))
            pct = 100.0 * wh / total_in if total_in > 1e-9 else None
            out.append((label, f"{wh:.1f}", fmt(pct, ".1f")))
        return out

    rows = ([("sources", "", "")] + [("  " + a, b, c) for a, b, c in rows_of(VOLT_SOURCE_ROWS)]
            + [("sinks", "", "")] + [("  " + a, b, c) for a, b, c in rows_of(VOLT_SINK_ROWS)]
            + [("for information", "", "")]
            + [("  " + a, b, c) for a, b, c in rows_of(VOLT_INFO_ROWS)])
    lines.append(text_table(["energy flow", "Wh", "% of inputs"], rows, indent="  "))
    lines.append("  (% of fuel + net cell energy + unmet; the sinks add up to the sources)")
    return "\n".join(lines)


PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def _check_plot_path(path: str) -> None:
    """Fail before simulating if the plot cannot be written."""
    p = Path(path)
    if p.suffix.lower() not in PLOT_SUFFIXES:
        raise UserError(f"--plot {path}: file name must end in one of {', '.join(PLOT_SUFFIXES)}")
    if not p.parent.is_dir():
        raise UserError(f"--plot {path}: folder {p.parent} does not exist")


def run(args) -> int:
    """Run ``evgym simulate``; returns the exit status."""
    from evgym.cycles import load_cycle
    from evgym.simulate import simulate_bev

    if args.plot:
        _check_plot_path(args.plot)
    params = load_params(args.vehicle, args.config, allow_volt=True)
    if is_volt(params):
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
    controller = bev_controller(agent)
    init_soc = 0.9 if args.init_soc is None else args.init_soc
    sim = simulate_bev(params, cycle, controller, init_soc=init_soc,
                       ambient_c=args.ambient_c)
    return _emit_run(args, sim, agent, params, "plot_bev_run", format_summary)


def _simulate_volt(args, params) -> int:
    from evgym.cycles import load_cycle
    from evgym.simulate import simulate_volt

    agent = args.agent or default_agent(params)
    controller = volt_controller(agent)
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
    progress(f"{PROG} simulate: warning: {summary['vehicle']} could not follow the trace "
             f"{summary['cycle']} for {miss['seconds']:g} s of {sim.cycle.duration_s:g} s "
             f"({miss['steps']} steps from t = {miss['first_s']:g} s; unmet demand "
             f"{summary['unmet_energy_wh']:.1f} Wh, at most {miss['peak_kw']:.1f} kW): the "
             "figures are for the trace as demanded, which this vehicle cannot drive")


def _emit_run(args, sim, agent: str, params, plot: str, format_text) -> int:
    """Plot (``--plot``, with ``evgym.report.<plot>``) and print one simulated run;
    warn on stderr where the vehicle could not follow the trace."""
    sim.meta["agent"] = agent
    summary = sim.summary()
    summary["unmet_demand"] = unmet_demand(sim)
    _warn_unmet(sim, summary)
    if args.plot:
        from evgym import report

        path = getattr(report, plot)(sim, args.plot, params=params)
        progress(f"{PROG}: wrote {path}")
    if args.json:
        print_json(summary)
    else:
        print(format_text(summary))
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``simulate`` sub-parser to ``subparsers`` and return it."""
    p = subparsers.add_parser("simulate", help="drive one vehicle over one cycle")
    add_vehicle_options(p, volt=True)
    p.add_argument("--cycle", required=True, metavar="NAME|CSV",
                   help="bundled cycle (udds, hwfet, us06, wltc3b) or a CSV file")
    p.add_argument("--init-soc", type=soc_arg, default=None, metavar="X",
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
    p.set_defaults(func=run)
    return p
