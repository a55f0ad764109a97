"""``evgym sweep``: a search over ``evgym train`` runs as Ray Tune trials.

Usage::

    evgym sweep SPEC.yaml [--out DIR] [--address ADDR] [--json] [--verbose]

``SPEC.yaml`` names a train preset (or env and algorithm), overrides for every
trial, a search space over hyperparameters, env options and seeds, the search
(grid, random, Optuna), the metric (gap to DP, or train's cost), optional ASHA
early stopping and the resources of a trial; :mod:`evgym.agents.sweep` documents
the keys, docs/scaling.md shows examples. Without ``--address`` Ray starts on
this machine; with it the sweep joins that cluster. ``DIR`` (default
``runs/sweep-<spec name>``) receives the Tune experiment, the trials' training
folders, ``summary.csv``/``summary.md``/``summary.png`` and the best trial's
policy in ``DIR/best`` (``--agents ppo:DIR/best``). Run the same command again
and an interrupted sweep resumes. A failing trial is listed with its error; the
others go on, and the command returns 0 if at least one trial finished.

Bad input (an unknown key in the spec, a value a trial's config rejects, Ray not
installed: ``pip install 'evgym[ray]'``) prints ``evgym: error: ...`` and
returns 2, before Ray starts.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from evgym.commands import progress


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``sweep`` sub-parser to ``subparsers`` and return it."""
    p = subparsers.add_parser(
        "sweep", help="sweep evgym train runs on Ray Tune (grid, random, Optuna; ASHA)",
        description="Run the trials of a sweep spec (train runs over hyperparameters, env "
                    "options and seeds) as Ray Tune trials; write a summary table and "
                    "plot, and export the best trial's policy.")
    p.add_argument("spec", metavar="SPEC.yaml", help="the sweep spec (docs/scaling.md)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default runs/sweep-<spec name>); rerun into the "
                        "same folder to resume")
    p.add_argument("--address", metavar="ADDR", default=None,
                   help="join the Ray cluster at ADDR (auto, HOST:6379, ray://HOST:10001) "
                        "instead of starting Ray on this machine")
    p.add_argument("--verbose", action="store_true", help="print Ray Tune's progress tables")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run)
    return p


def print_summary(summary: dict, as_json: bool) -> int:
    """Print a sweep's summary (table or JSON); 0 if a trial finished, else 1."""
    from evgym.commands import print_json
    from evgym.tables import text_table

    if as_json:
        print_json(summary)
    else:
        metric = summary["metric"]
        trials = summary["trials"]
        keys = [k for k in (trials[0] if trials else {}) if k.startswith("param:")]
        rows = [[t["trial"], *[str(t[k]) for k in keys], t["status"],
                 "-" if t[metric] is None else f"{t[metric]:.6g}",
                 (t["error"] or "")[:60]] for t in trials]
        print(text_table(["trial", *[k[6:] for k in keys], "status", metric, "error"], rows,
                         left=1))
        best = summary["best"]
        if best is not None:
            print(f"\nbest: {best['trial']} ({metric} {best[metric]:.6g}); policy: "
                  f"{summary['best_dir']}")
        print(f"summary: {summary['summary_md']}, {summary['summary_csv']}, {summary['plot']}")
        if summary["errors"]:
            print(f"{summary['errors']} trial(s) failed (see the error column)")
        if summary["unfinished"]:
            print(f"{summary['unfinished']} trial(s) stopped early or did not run (ASHA, or "
                  "an interruption: rerun the same command to resume)")
    return 0 if summary["best"] is not None else 1


def run(args) -> int:
    from evgym.agents.sweep import load_spec, run_sweep
    from evgym.distributed import import_ray

    sweep = load_spec(args.spec)  # every trial's config checked before Ray starts
    import_ray("evgym sweep")
    out = args.out or str(Path("runs") / f"sweep-{Path(args.spec).stem}")
    # Ray Tune prints its tables and notes to stdout: progress, so they go to stderr
    # and stdout stays the command's result
    with contextlib.redirect_stdout(sys.stderr):
        summary = run_sweep(sweep, out, address=args.address, progress=progress,
                            verbose=1 if args.verbose else 0)
    return print_summary(summary, args.json)
