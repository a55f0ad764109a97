"""``evgym effects``: list the discrepancy workflow's effect library.

Usage::

    evgym effects [--vehicle bolt|bolt2|volt] [--json]

Each effect is a named physical term (see evgym/discrepancy/effects.py) with its
parameters: unit, bounds, typical magnitude (what ``evgym synth-logs --effect
NAME`` hides by default) and the value at which the effect is absent.
"""

from __future__ import annotations

import json


def add_parser(subparsers):
    p = subparsers.add_parser("effects", help="list the discrepancy effect library")
    p.add_argument("--vehicle", default=None, metavar="NAME|YAML",
                   help="only the effects that apply to this vehicle")
    p.add_argument("--json", action="store_true", help="print the library as JSON")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from evgym.discrepancy.effects import EFFECTS

    effects = list(EFFECTS.values())
    if args.vehicle:
        from evgym.vehicles.loader import load_vehicle

        vehicle = load_vehicle(args.vehicle)
        effects = [e for e in effects if e.applies_to(vehicle)]
    if args.json:
        print(json.dumps([e.to_dict() for e in effects], indent=2))
        return 0
    for e in effects:
        print(f"{e.name}  [{', '.join(e.vehicles)}]  {e.summary}")
        for p in e.params:
            neutral = "model's own" if p.neutral is None else f"{p.neutral:g}"
            only = "" if p.vehicles is None else f", {'/'.join(p.vehicles)} only"
            print(f"    {p.name:22s} {p.unit:6s} bounds [{p.lo:g}, {p.hi:g}]  "
                  f"typical {p.typical:g}  absent at {neutral}  ({p.kind}{only})")
        if e.source:
            print(f"    typical from: {e.source}")
    return 0
