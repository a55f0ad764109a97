"""``evgym diagnose``: name the effect the model is missing, fit it, check it.

Usage::

    evgym diagnose --vehicle bolt --logs logs/ --out diag/ [--json]
    evgym diagnose --vehicle bolt --without hvac_load --logs logs/ --out diag/

PATHS (``--logs``, repeatable or comma separated) are log files or folders of
logs; with ``--log-format NAME|YAML`` they are a logger's own export, read
through that log format (``evgym logs convert`` writes the same as schema
logs). Writes ``OUT/report.md`` with its PNGs and ``OUT/vehicle_fitted.yaml``
(the model with the fitted effects: ``evgym simulate --config
OUT/vehicle_fitted.yaml``). JSON keys: ``gap_before`` and ``gap_after``
(RMS of the per-log relative cumulative energy error, fractions: battery energy
for a BEV, fuel + battery energy for the Volt; over the held-out logs, or in
sample over the fitting logs when none is held out),
``gap_reduction``, ``effects`` (ranked: ``name``, ``score`` (dBIC), ``params``,
``std``, ``explained``, ``ambiguous_with``, ``held_out_check``), ``selected``,
``logs`` (per log errors before/after, ``hvac_check``), ``unexplained`` (the
residual left: ``material``, ``verdict``, ``bins`` by speed, grade, ambient...,
``windows``), ``threshold``, ``holdout``, ``report``, ``config``.
"""

from __future__ import annotations

import json
import sys

from evgym.commands import add_model_and_logs_options, int_arg, json_safe, read_logs_arg


def add_parser(subparsers):
    p = subparsers.add_parser("diagnose",
                              help="find the missing effect behind model/log differences")
    add_model_and_logs_options(p)
    p.add_argument("--out", required=True, metavar="DIR", help="folder for report and config")
    p.add_argument("--without", default=None, metavar="LIST",
                   help="diagnose the vehicle with these effects switched off (comma list), "
                        "e.g. to see whether the logs bring them back")
    p.add_argument("--effects", default=None, metavar="LIST",
                   help="candidate effects, comma list (default: all that apply)")
    p.add_argument("--threshold", type=float, default=10.0,
                   help="dBIC an effect must exceed to be named (default 10)")
    p.add_argument("--max-effects", type=int_arg(1), default=3,
                   help="at most this many (default 3)")
    p.add_argument("--holdout", default="every-third", metavar="every-third|none|NAMES",
                   help="which logs measure the gap (default every-third)")
    p.add_argument("--controls", choices=("auto", "log", "model"), default="auto",
                   help="replay the logged mode/engine/gear commands (auto: when logged)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=run)
    return p




def run(args) -> int:
    from pathlib import Path

    import yaml

    from evgym.commands.synth_logs import vehicle_mapping
    from evgym.discrepancy.diagnose import ENERGY_LABEL, diagnose
    from evgym.discrepancy.report import write_report

    mapping, name = vehicle_mapping(args.vehicle, args.config)
    if args.without:
        from evgym.discrepancy.effects import remove_effects
        from evgym.vehicles.loader import vehicle_from_mapping

        removed = [s.strip() for s in args.without.split(",") if s.strip()]
        mapping = remove_effects(mapping, vehicle_from_mapping(mapping), removed)
        name = f"{name} without {', '.join(removed)}"
    paths, logs = read_logs_arg(args.logs, args.log_format)
    effects = None
    if args.effects:
        effects = [s.strip() for s in args.effects.split(",") if s.strip()]

    def progress(msg):
        if not args.quiet:
            print(f"evgym diagnose: {msg}", file=sys.stderr, flush=True)

    diag = diagnose(mapping, logs, effects=effects, threshold=args.threshold,
                    max_effects=args.max_effects, holdout=args.holdout,
                    controls=args.controls, progress=progress)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    config = out / "vehicle_fitted.yaml"
    fitted = dict(diag.mapping_after)
    fitted["description"] = (f"{fitted.get('description', '')} -- evgym diagnose fitted: "
                             + (", ".join(f"{e.name} {e.params}" for e in diag.selected)
                                or "nothing")).strip(" -")
    config.write_text("# written by evgym diagnose from the logs in "
                      f"{', '.join(paths)}\n" + yaml.safe_dump(fitted, sort_keys=False))
    report = write_report(diag, out, title=f"Discrepancy diagnosis: {name}")
    result = diag.to_dict()
    result.update(report=str(report), config=str(config))
    if args.json:
        print(json.dumps(json_safe(result)))
        return 0
    n_held = sum(1 for d in diag.per_log if d["held_out"])
    where = (f"held-out gap ({n_held} of {len(logs)} held out)" if n_held
             else "in-sample gap (nothing held out: on the fitting logs)")
    print(f"vehicle {name}: {len(logs)} logs, {where} of the {ENERGY_LABEL[diag.kind]} "
          f"error {100 * diag.gap_before:.2f} % -> {100 * diag.gap_after:.2f} %")
    if diag.selected:
        for e in diag.selected:
            vals = ", ".join(f"{k}={v:.4g}" for k, v in e.params.items())
            print(f"  named {e.name} ({vals}; dBIC {e.score:.1f})"
                  + (f", ambiguous with {', '.join(e.ambiguous_with)}"
                     if e.ambiguous_with else "")
                  + (", NOT confirmed on the held-out logs" if e.confirmed is False else ""))
    else:
        print("  nothing named: no effect explains the residual beyond noise")
    left = result["unexplained"]
    if left["material"]:
        most = [max(left["bins"][k], key=lambda r: r["share_abs_after"])
                for k in ("speed_mps", "grade", "ambient_c") if left["bins"].get(k)]
        print(f"  residual left: {left['verdict']} (gap {100 * left['gap_after']:.2f} % > "
              f"{100 * left['threshold']:g} %); most of it at "
              + ", ".join(f"{r['bin']} ({100 * r['share_abs_after']:.0f} %, mean "
                          f"{r['mean_after_w']:+.0f} W)" for r in most)
              + "; see the report's 'Residual left'")
    print(f"report: {report}\nfitted model: {config}")
    return 0
