"""``evgym synth-logs``: measured-like logs from the model with hidden effects.

Usage::

    evgym synth-logs --vehicle bolt --effect hvac_load --effect headwind:wind_mps=4 \\
        --cycles udds,hwfet --ambient-c -8,5,20,32 --seed 1 --out logs/

(``--ambient-c=-8,5,20,32`` works too).

One log per (cycle, ambient) combination, with the sensor traits of a CAN
logger (evgym/discrepancy/sensors.py). An effect named without values takes its
typical magnitude (``evgym effects``). What was hidden (``--effect``) and removed
(``--remove``) goes to ``OUT/truth.json``; an effect whose values are the model's
own hides nothing: a warning says so, and truth.json lists it under
``not_hidden`` (with a ``note``), not under ``hidden``. A folder that already holds logs is
refused; ``--overwrite`` replaces what an earlier synth-logs run wrote there (the
logs its truth.json lists, and truth.json), and nothing else.
"""

from __future__ import annotations

from evgym.commands import int_arg
from evgym.errors import EvgymUserError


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
                   help="comma list of distinct bundled cycles or CSV paths (default udds)")
    p.add_argument("--ambient-c", default="20", metavar="LIST",
                   help="comma list of distinct ambient temperatures, degC, within "
                        "[-60, 70] as the log loader accepts (default 20), e.g. "
                        "--ambient-c -8,5,20")
    p.add_argument("--seed", type=int_arg(0), default=0, help="noise seed (default 0)")
    p.add_argument("--format", choices=("csv", "parquet"), default="csv",
                   help="log file format (default csv)")
    p.add_argument("--exact", action="store_true",
                   help="no noise, quantisation or delays (pipeline checks)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the logs")
    p.add_argument("--overwrite", action="store_true",
                   help="OUT may hold an earlier synth-logs run: delete its logs (those its "
                        "truth.json lists) and truth.json first; other files are kept, and "
                        "other logs there are an error")
    p.set_defaults(func=run)
    return p


def _floats(text: str, flag: str, lo: float, hi: float, unit: str) -> list[float]:
    """Comma list of distinct numbers in [lo, hi]."""
    out = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            value = float(item)
        except ValueError:
            raise EvgymUserError(f"{flag}: {item!r} is not a number") from None
        if not lo <= value <= hi:  # NaN fails too
            raise EvgymUserError(f"{flag}: {item} is not a number in [{lo:g}, {hi:g}] {unit}")
        if value in out:
            raise EvgymUserError(f"{flag}: {item} is given twice")
        out.append(value)
    if not out:
        raise EvgymUserError(f"{flag} needs at least one value")
    return out


def vehicle_mapping(vehicle: str | None, config: str | None):
    """(mapping, name) from --vehicle or --config, 'extends' resolved."""
    from evgym.vehicles.loader import read_vehicle_mapping, resolve_vehicle_path

    if bool(vehicle) == bool(config):
        raise EvgymUserError("give exactly one of --vehicle NAME or --config YAML")
    path = resolve_vehicle_path(vehicle or config)
    return read_vehicle_mapping(path), (vehicle or str(path))


def run(args) -> int:
    import sys

    from evgym.discrepancy.effects import get_effect
    from evgym.discrepancy.logs import AMBIENT_RANGE_C
    from evgym.discrepancy.synth import inert_effects, parse_effect_spec, synth_logs

    hidden: dict[str, dict[str, float]] = {}
    for spec in args.effect:
        effect, values = parse_effect_spec(spec)
        if effect in hidden:
            raise EvgymUserError(f"--effect: {effect} is given twice; give each effect once, "
                                 "with all its values")
        hidden[effect] = values
    removed: list[str] = []
    for item in args.remove:
        effect = get_effect(item.strip()).name
        if effect in hidden:
            raise EvgymUserError(f"--effect {effect} and --remove {effect}: an effect is either "
                                 "hidden or removed; give one of them")
        if effect in removed:
            raise EvgymUserError(f"--remove: {effect} is given twice")
        removed.append(effect)
    cycles = []
    for c in args.cycles.split(","):
        c = c.strip()
        if c in cycles:
            raise EvgymUserError(f"--cycles: {c!r} is given twice")
        if c:
            cycles.append(c)
    if not cycles:
        raise EvgymUserError("--cycles needs at least one cycle")
    # the range the log loader accepts, so that every log written can be read back
    ambients = _floats(args.ambient_c, "--ambient-c", *AMBIENT_RANGE_C, "degC")
    mapping, name = vehicle_mapping(args.vehicle, args.config)
    inert = inert_effects(mapping, hidden, removed)
    for effect, values in inert.items():
        shown = ", ".join(f"{k}={v:g}" for k, v in values.items())
        print(f"evgym synth-logs: warning: --effect {effect} hides nothing: its values "
              f"({shown}) are the vehicle's own, so the logs match the nominal model there; "
              f"to test the diagnosis on {effect}, diagnose the model without it: evgym "
              f"diagnose --without {effect} ...", file=sys.stderr)
    hidden_now = [e for e in hidden if e not in inert]
    logs = synth_logs(mapping, hidden=hidden, removed=removed, cycles=cycles,
                      ambients_c=ambients, seed=args.seed, out=args.out, exact=args.exact,
                      fmt=args.format, vehicle_name=name, overwrite=args.overwrite)
    print(f"wrote {len(logs)} logs to {args.out} (hidden: "
          f"{', '.join(hidden_now) or 'nothing'}"
          + (f"; not hidden, as the model's own: {', '.join(inert)}" if inert else "")
          + (f"; removed: {', '.join(removed)}" if removed else "")
          + f"; truth in {args.out}/truth.json)",
          file=sys.stderr)
    return 0
