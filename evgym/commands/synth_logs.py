"""``evgym synth-logs``: measured-like logs from the model with hidden effects.

Usage::

    evgym synth-logs --vehicle bolt --effect hvac_load --effect headwind:wind_mps=4 \\
        --cycles udds,hwfet --ambient-c=-8,5,20,32 --seed 1 --out logs/

(write ``--ambient-c=LIST`` with ``=`` when the list starts with a minus sign).

One log per (cycle, ambient) combination, with the sensor traits of a CAN
logger (evgym/discrepancy/sensors.py). An effect named without values takes its
typical magnitude (``evgym effects``). What was hidden goes to ``OUT/truth.json``.
"""

from __future__ import annotations


def add_parser(subparsers):
    p = subparsers.add_parser("synth-logs",
                              help="make synthetic measured logs with hidden effects")
    p.add_argument("--vehicle", default=None, metavar="NAME",
                   help="bundled vehicle (bolt, bolt2, volt)")
    p.add_argument("--config", default=None, metavar="YAML", help="vehicle YAML instead")
    p.add_argument("--effect", action="append", default=[], metavar="NAME[:p=v,...]",
                   help="hide this effect (repeatable); without values: typical magnitude")
    p.add_argument("--remove", action="append", default=[], metavar="NAME",
                   help="switch this effect off in the truth model (e.g. a penalty the "
                        "vehicle config has), repeatable")
    p.add_argument("--cycles", default="udds", metavar="LIST",
                   help="comma list of bundled cycles or CSV paths (default udds)")
    p.add_argument("--ambient-c", default="20", metavar="LIST",
                   help="comma list of ambient temperatures, degC (default 20); write "
                        "--ambient-c=-8,5 when it starts with a minus sign")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--format", choices=("csv", "parquet"), default="csv",
                   help="log file format (default csv)")
    p.add_argument("--exact", action="store_true",
                   help="no noise, quantisation or delays (pipeline checks)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the logs")
    p.set_defaults(func=run)
    return p


def _floats(text: str, flag: str) -> list[float]:
    out = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            out.append(float(item))
        except ValueError:
            raise ValueError(f"{flag}: {item!r} is not a number") from None
    if not out:
        raise ValueError(f"{flag} needs at least one value")
    return out


def vehicle_mapping(vehicle: str | None, config: str | None):
    """(mapping, name) from --vehicle or --config, 'extends' resolved."""
    from evgym.vehicles.loader import read_vehicle_mapping, resolve_vehicle_path

    if bool(vehicle) == bool(config):
        raise ValueError("give exactly one of --vehicle NAME or --config YAML")
    path = resolve_vehicle_path(vehicle or config)
    return read_vehicle_mapping(path), (vehicle or str(path))


def run(args) -> int:
    import sys

    from evgym.discrepancy.effects import remove_effects
    from evgym.discrepancy.synth import parse_effect_spec, synth_logs
    from evgym.vehicles.loader import vehicle_from_mapping

    mapping, name = vehicle_mapping(args.vehicle, args.config)
    if args.remove:
        mapping = remove_effects(mapping, vehicle_from_mapping(mapping), args.remove)
    hidden = dict(parse_effect_spec(s) for s in args.effect)
    cycles = [c.strip() for c in args.cycles.split(",") if c.strip()]
    if not cycles:
        raise ValueError("--cycles needs at least one cycle")
    ambients = _floats(args.ambient_c, "--ambient-c")
    logs = synth_logs(mapping, hidden=hidden, cycles=cycles, ambients_c=ambients,
                      seed=args.seed, out=args.out, exact=args.exact, fmt=args.format,
                      vehicle_name=name)
    print(f"wrote {len(logs)} logs to {args.out} (hidden: "
          f"{', '.join(hidden) or 'nothing'}; truth in {args.out}/truth.json)",
          file=sys.stderr)
    return 0
