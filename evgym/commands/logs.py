"""``evgym logs``: foreign logger exports -> schema logs.

Usage::

    evgym logs convert --log-format NAME|YAML PATHS... --out DIR [--overwrite] [--json]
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
"""

from __future__ import annotations

import json
import sys


def add_parser(subparsers):
    p = subparsers.add_parser("logs", help="convert foreign logger exports to schema logs")
    sub = p.add_subparsers(dest="logs_command", metavar="{convert,formats}", required=True)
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
            raise ValueError(f"{conv.source} and {targets[target]} would both be written to "
                             f"{target}; convert them into different folders")
        if target.resolve() == Path(conv.source).resolve():
            raise ValueError(f"{target} is the input file {conv.source}; the input is never "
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
