"""``evgym benchmark``: every bundled vehicle on every bundled cycle, every agent
against the DP optimum, and a report.

Usage::

    evgym benchmark [--out evgym-report] [--json] [--vehicle V] [--cycle C] [--skip-agents]

Writes ``DIR/report.md`` with the energy, Volt and range tables and the plots; the
agents section runs the evaluation harness (:mod:`evgym.agents.harness`) on the
held-out cycles. The tables go to stdout (``--json``: one JSON object).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from evgym.commands import PROG, UserError, clean, fmt, print_json, progress
from evgym.commands.range import run_range
from evgym.commands.simulate import VOLT_DEFAULT_AMBIENT_C
from evgym.commands.vehicle_args import (
    VOLT_AGENTS,
    bev_controller,
    default_agent,
    is_volt,
    load_params,
    volt_controller,
)
from evgym.errors import EvgymUserError
from evgym.tables import text_table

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


def volt_benchmark_plan(cycles: Sequence[str]) -> list[tuple[str, str, str, bool]]:
    """(cycle, label, mode, cold start) of the Volt's benchmark runs."""
    plan = [(c, *spec) for c in cycles for spec in VOLT_BENCHMARK_RUNS]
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
        params = load_params(vehicle, None, allow_volt=True)
        volt = is_volt(params)
        names = ([a for a in agents if (a in VOLT_AGENTS) == volt] if agents
                 else [default_agent(params)])
        for agent in names:
            if volt:
                controller = volt_controller(agent)
                for cycle_name, label, mode, cold in volt_benchmark_plan(cycles):
                    progress(f"{PROG}: simulating {vehicle} / {agent} on {cycle_name} "
                             f"({label}) ...")
                    sim = simulate_volt(params, load_cycle(cycle_name), controller, mode=mode,
                                        cold_start=cold, ambient_c=VOLT_DEFAULT_AMBIENT_C)
                    sim.meta["agent"] = agent
                    rows.append({"vehicle_key": vehicle, "run": label, **sim.summary()})
                continue
            controller = bev_controller(agent)
            for cycle_name in cycles:
                progress(f"{PROG}: simulating {vehicle} / {agent} on {cycle_name} ...")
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
                out.append(fmt(clean(value) if isinstance(value, float) else value, spec))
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
                                    progress=lambda m: progress(f"{PROG}: {m}"))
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


def run(args) -> int:
    """Run ``evgym benchmark``; returns the exit status."""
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
        params = load_params(vehicle, None, allow_volt=True)
        if is_volt(params):
            volt_keys.add(vehicle)
            continue  # the EPA two-cycle range is a BEV figure
        progress(f"{PROG}: EPA range of {vehicle} ...")
        ranges.append(run_range(params))

    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    removed = report.clear_previous_report(out_dir / "report.md")
    if removed:
        progress(f"{PROG}: {out_dir}: removed the previous benchmark report and its "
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
            "measured on UDDS CS (cold start, 29 degC test cell, no climate control) and "
            "401 g / 367 g for its model with / without the penalties; "
            "`python benchmarks/volt_thermal_calibration.py` runs that test."))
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
    progress(f"{PROG}: wrote {md_path}")
    if args.json:
        from evgym.agents.harness import json_rows

        print_json({"runs": [{k: v for k, v in r.items() if k != "vehicle_key"}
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


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``benchmark`` sub-parser to ``subparsers`` and return it."""
    p = subparsers.add_parser("benchmark",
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
    p.set_defaults(func=run)
    return p
