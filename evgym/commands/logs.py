"""``evgym logs``: foreign logger exports -> schema logs.

Usage::

    evgym logs convert --log-format NAME|YAML PATHS... --out DIR [--overwrite] [--json]
    evgym logs cycle [--log-format NAME|YAML] PATHS... --out DIR [--dt S] [--overwrite]
    evgym logs formats [--json]

``convert`` reads each file (a folder stands for its ``*.csv``/``*.txt``/``*.tsv``
files, without ``overview*``/``README*``) with the log format (a bundled NAME,
``configs/log_formats/NAME.yaml``, or a format YAML), checks it as the schema
loader and the plausibility check do, and writes ``DIR/<file stem>.csv``: a
schema log that ``evgym diagnose --logs DIR`` reads. Every file is converted and
checked before anything is written; a file that is already in DIR is refused
unless ``--overwrite``, and an input file is never written. It prints, per log,
the rows, the signals, the empty cells per signal, the optional signals the file
lacks and the columns left out (``--json``: the same as a list).

``cycle`` writes each log's route (speed, grade, ambient temperature) as a drive
cycle CSV, ``DIR/<log name>.csv``, for ``evgym simulate --cycle``, ``evaluate``
and the environments' ``cycles`` (see :mod:`evgym.discrepancy.log_cycles`);
without ``--log-format`` the PATHS are schema logs.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from evgym.errors import EvgymUserError


def add_parser(subparsers):
    p = subparsers.add_parser("logs", help="convert foreign logger exports to schema logs")
    sub = p.add_subparsers(dest="logs_command", metavar="{convert,cycle,formats}",
                           required=True)
    c = sub.add_parser("convert", help="write schema logs from a logger's export")
    c.add_argument("paths", nargs="+", metavar="PATHS", help="log files or folders")
    c.add_argument("--log-format", required=True, metavar="NAME|YAML",
                   help="bundled log format name or a format YAML")
    c.add_argument("--out", required=True, metavar="DIR", help="folder for the schema logs")
    c.add_argument("--overwrite", action="store_true",
                   help="replace schema logs of these names already in DIR")
    c.add_argument("--max-gap-s", type=float, default=5.0,
                   help="longest time a signal may go without a sample (default 5 s)")
    c.add_argument("--json", action="store_true", help="print the summary as JSON")
    c.set_defaults(logs_func=run_convert)
    y = sub.add_parser("cycle", help="write logs' routes as drive cycle CSVs")
    y.add_argument("paths", nargs="+", metavar="PATHS", help="log files or folders")
    y.add_argument("--log-format", default=None, metavar="NAME|YAML",
                   help="read the logs as this logger's export (default: schema logs)")
    y.add_argument("--out", required=True, metavar="DIR", help="folder for the cycle CSVs")
    y.add_argument("--dt", type=float, default=1.0, help="cycle time step in s (default 1)")
    y.add_argument("--overwrite", action="store_true",
                   help="replace cycle files of these names already in DIR")
    y.set_defaults(logs_func=run_cycle)
    f = sub.add_parser("formats", help="list the bundled log formats and the unit table")
    f.add_argument("--json", action="store_true", help="print as JSON")
    f.set_defaults(logs_func=run_formats)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    return args.logs_func(args)


def run_convert(args) -> int:
    from pathlib import Path

    from evgym.discrepancy.log_formats import convert_files, load_log_format, write_converted

    fmt = load_log_format(args.log_format)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"--out {out}: exists and is not a folder")
    results = convert_files(args.paths, fmt, max_gap_s=args.max_gap_s)
    targets = {}
    for conv, _log in results:
        target = out / f"{Path(conv.source).stem}.csv"
        if target in targets:
            raise EvgymUserError(f"{conv.source} and {targets[target]} would both be written to "
                                 f"{target}; convert them into different folders")
        if target.resolve() == Path(conv.source).resolve():
            raise EvgymUserError(f"{target} is the input file {conv.source}; the input is never "
                                 "written: choose another --out")
        if target.exists() and not args.overwrite:
            raise FileExistsError(f"{target} exists; pass --overwrite to replace it")
        targets[target] = conv.source
    out.mkdir(parents=True, exist_ok=True)
    summary = []
    for (conv, log), target in zip(results, targets, strict=True):
        write_converted(conv, target)
        row = conv.summary()
        row.update(out=str(target), duration_s=round(log.end_s - log.start_s, 3),
                   signals=list(log.signals))
        summary.append(row)
    if args.json:
        print(json.dumps({"log_format": fmt.name, "logs": summary}))
        return 0
    for row in summary:
        empty = ", ".join(f"{k} {v}" for k, v in row["empty_cells"].items()) or "none"
        print(f"{row['source']} -> {row['out']}: {row['rows']} rows, {row['duration_s']:g} s; "
              f"signals {', '.join(row['signals'])}; empty cells: {empty}")
        if row["check_columns"]:
            print(f"  for the plausibility check: {', '.join(row['check_columns'])}")
        if row["missing_optional"]:
            print(f"  optional signals not in this file: {', '.join(row['missing_optional'])}")
        if row["dropped_columns"]:
            print(f"  columns left out ({len(row['dropped_columns'])}): "
                  + ", ".join(row["dropped_columns"]))
    print(f"{len(summary)} logs converted with log format {fmt.name!r}", file=sys.stderr)
    return 0


def run_cycle(args) -> int:
    from pathlib import Path

    from evgym.discrepancy.log_cycles import cycle_from_log
    from evgym.discrepancy.logs import load_logs

    if not (args.dt > 0 and args.dt < float("inf")):
        raise EvgymUserError(f"--dt must be a positive number of seconds, got {args.dt!r}")
    if args.log_format:
        from evgym.discrepancy.log_formats import load_foreign_logs

        logs = load_foreign_logs(args.paths, args.log_format)
    else:
        logs = load_logs(args.paths)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"--out {out}: exists and is not a folder")
    cycles = [cycle_from_log(log, args.dt) for log in logs]
    targets = [out / f"{c.name}.csv" for c in cycles]
    if len(set(targets)) != len(targets):
        raise EvgymUserError("two logs have one name; their cycles would overwrite each other")
    sources = {Path(log.source).resolve() for log in logs}
    for target in targets:
        if target.resolve() in sources:
            raise EvgymUserError(f"{target} is an input log; choose another --out")
        if target.exists() and not args.overwrite:
            raise FileExistsError(f"{target} exists; pass --overwrite to replace it")
    out.mkdir(parents=True, exist_ok=True)
    for cycle, target in zip(cycles, targets, strict=True):
        cycle.to_csv(target)
        grade = cycle.grade
        rise = float(np.sum(0.5 * (grade[1:] + grade[:-1]) * np.diff(cycle.time_s)
                            * 0.5 * (cycle.speed_mps[1:] + cycle.speed_mps[:-1])))
        amb = ("no ambient" if cycle.ambient_c is None
               else f"ambient {cycle.ambient_c.min():.1f}..{cycle.ambient_c.max():.1f} degC")
        print(f"{target}: {cycle.duration_s:g} s, {cycle.distance_km:.2f} km, mean "
              f"{3.6 * cycle.mean_speed_mps:.1f} km/h, net rise {rise:+.0f} m, grade "
              f"{100 * grade.min():+.1f}..{100 * grade.max():+.1f} %, {amb}")
    return 0


def run_formats(args) -> int:
    from evgym.discrepancy.log_formats import (
        SIGNS,
        bundled_log_formats,
        known_units_table,
        load_log_format,
    )

    names = bundled_log_formats()
    units = known_units_table()
    if args.json:
        formats = [{"name": n, "description": load_log_format(n).description} for n in names]
        print(json.dumps({"formats": formats, "signals": units, "signs": list(SIGNS)}))
        return 0
    for n in names:
        print(f"{n}: {load_log_format(n).description}")
    print("\nsignals and the units each accepts:")
    for row in units:
        sign = f"  (sign: {' | '.join(SIGNS)})" if row["sign"] else ""
        print(f"  {row['signal']:13s} {', '.join(row['units'])}{sign}")
    return 0
