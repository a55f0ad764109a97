"""``evgym range``: the EPA two-cycle range of a battery-electric vehicle.

Usage::

    evgym range --vehicle bolt2 [--agent best-gear] [--json]
    evgym range --config my_bev.yaml

55 % UDDS + 45 % HWFET consumption, divided by 0.7 (:func:`evgym.simulate.epa_range`);
range = nominal pack energy / adjusted consumption.
"""

from __future__ import annotations

import argparse

from evgym.commands import fmt, print_json
from evgym.commands.vehicle_args import (
    add_vehicle_options,
    bev_controller,
    default_agent,
    load_params,
)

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
    rows = [(label, fmt(result.get(key), spec), unit)
            for label, key, unit, spec in RANGE_ROWS if key in result]
    width_l = max(len(r[0]) for r in rows)
    width_v = max(len(r[1]) for r in rows)
    return "\n".join([title] + [f"  {a.ljust(width_l)}  {b.rjust(width_v)} {c}"
                                for a, b, c in rows])


def run_range(params, agent: str | None = None) -> dict:
    """The EPA two-cycle range of ``params`` driven by ``agent`` (default: the
    vehicle's default agent), with the agent's name."""
    from evgym.simulate import epa_range

    agent = agent or default_agent(params)
    result = epa_range(params, bev_controller(agent))
    return {**result, "agent": agent}


def run(args) -> int:
    """Run ``evgym range``; returns the exit status."""
    params = load_params(args.vehicle, args.config)
    result = run_range(params, args.agent)
    if args.json:
        print_json(result)
    else:
        print(format_range(result))
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``range`` sub-parser to ``subparsers`` and return it."""
    p = subparsers.add_parser("range", help="EPA two-cycle range (55 %% UDDS, 45 %% HWFET, x0.7)")
    add_vehicle_options(p)
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=run)
    return p
