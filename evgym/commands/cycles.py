"""``evgym cycles``: list the bundled drive cycles.

Usage::

    evgym cycles [--json]
"""

from __future__ import annotations

import argparse

from evgym.commands import print_json
from evgym.tables import text_table


def run(args) -> int:
    """Run ``evgym cycles``; returns the exit status."""
    from evgym.cycles import bundled_cycle_info

    info = bundled_cycle_info()
    if args.json:
        print_json({"cycles": info})
        return 0
    rows = [(c["name"], f"{c['duration_s']:.0f}", f"{c['distance_km']:.3f}",
             f"{c['max_speed_kph']:.1f}", f"{c['mean_speed_kph']:.1f}") for c in info]
    print(text_table(["cycle", "duration s", "distance km", "max km/h", "mean km/h"], rows))
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``cycles`` sub-parser to ``subparsers`` and return it."""
    p = subparsers.add_parser("cycles", help="list the bundled drive cycles")
    p.add_argument("--json", action="store_true", help="print the list as one JSON object")
    p.set_defaults(func=run)
    return p
