"""``evgym evaluate``: benchmark agents against each other on the same cycles.

Usage::

    evgym evaluate --vehicle volt --agents rule-based,ecms,dp,ppo:model.zip \\
                   --cycles udds,hwfet,us06,my_trace.csv [--mode cs|cd] [--seeds N]
                   [--cold-start] [--ambient-c T] [--workers N] [--address ADDR]
                   [--json] [--out DIR]
    evgym evaluate --vehicle bolt2 --agents dp,'ppo:runs/bolt2-ppo-s*' --cycles udds

Every agent drives every cycle on a fresh env (see :mod:`evgym.agents.harness` for
what is run and how each figure is defined). The table goes to stdout; with
``--json`` stdout is exactly one JSON object ``{"results": [...]}`` (plus
``"report"`` with ``--out``), one object per agent x cycle; ``--out DIR`` writes
``DIR/report.md`` with the table and the plots. Progress goes to stderr.

An agent given as a glob (``ppo:'runs/bolt2-ppo-s*'``) is one learned agent
trained with several seeds: every matching policy runs as its own row, and a
second table (``"seed_intervals"`` in the JSON) gives per cycle the interquartile
mean of the gap to DP over those seeds with its 95 % stratified-bootstrap
confidence interval and the number of seeds (:func:`evgym.agents.harness.seed_intervals`,
:mod:`evgym.stats`). ``--workers N`` / ``--address ADDR`` run the episodes as Ray
tasks (:mod:`evgym.distributed`); the results are the serial run's.

Unknown agents (including agents another module has not registered yet, such
as ``dp`` or ``ppo``), agents that do not drive the vehicle, and unknown cycles
are errors: ``evgym: error: ...`` on stderr, exit status 2, before any run.
"""

from __future__ import annotations

import argparse
import json
import sys

from evgym.commands import agent_spec_errors, ambient_arg, int_arg
from evgym.errors import EvgymUserError

VEHICLES = ("volt", "bolt", "bolt2")
DEFAULT_CYCLES = "udds,hwfet,us06"
DEFAULT_AGENTS = {
    "volt": "rule-based,power-follower,ecms",
    "bolt": "max-regen",
    "bolt2": "best-gear,max-regen",
}


def _split(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]






def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``evaluate`` sub-parser to ``subparsers`` and return it."""
    p = subparsers.add_parser(
        "evaluate", help="benchmark agents (rule-based, ECMS, DP, SB3 policies) on cycles",
        description="Run each agent on each cycle (whole cycle, fresh env) and report fuel, "
                    "SOC-corrected fuel, kWh, Wh/km, MPGe, gap to DP, switches, engine "
                    "starts, penalties and catalyst light-off.")
    p.add_argument("--vehicle", required=True, choices=VEHICLES,
                   help="bundled vehicle: volt (Volt Gen II PHEV), bolt, bolt2 (two-speed)")
    p.add_argument("--agents", metavar="A,B,...", default=None,
                   help="comma-separated agents, e.g. rule-based,ecms,dp,ppo:PATH (default: "
                        + "; ".join(f"{v}: {a}" for v, a in DEFAULT_AGENTS.items()) + "); "
                        "a glob, 'ppo:runs/bolt2-ppo-s*', is one learned agent over "
                        "several training seeds: each match runs, and a second table gives "
                        "per cycle the interquartile mean of the gap to DP over the seeds "
                        "with its 95%% stratified-bootstrap CI (add dp for the gap)")
    p.add_argument("--cycles", metavar="C,D,...", default=DEFAULT_CYCLES,
                   help="comma-separated bundled cycles or CSV paths "
                        f"(default {DEFAULT_CYCLES})")
    p.add_argument("--mode", choices=("cs", "cd"), default="cs",
                   help="charge sustaining from the target SOC (default) or charge "
                        "depleting from SOC 0.9 (volt; BEVs start at 0.9 either way)")
    p.add_argument("--seeds", type=int_arg(1), default=1, metavar="N",
                   help="episodes per agent and cycle, env seeds 0..N-1 (mean and std); "
                        "training seeds are the policies of a glob in --agents")
    p.add_argument("--cold-start", action="store_true",
                   help="volt: coolant and catalyst at ambient (default: warm engine)")
    p.add_argument("--ambient-c", type=ambient_arg(),
                   default=None, metavar="T",
                   help="ambient temperature in degC (default: the env's, volt 22)")
    p.add_argument("--workers", type=int_arg(1), default=None, metavar="N",
                   help="run the (agent x cycle x seed) episodes as Ray tasks, N at once "
                        "(needs pip install 'evgym[ray]'); the results equal the serial "
                        "run's, in the same order")
    p.add_argument("--address", metavar="ADDR", default=None,
                   help="join the Ray cluster at ADDR (auto, HOST:6379, ray://HOST:10001) "
                        "instead of starting Ray on this machine; implies Ray tasks")
    p.add_argument("--json", action="store_true",
                   help='print {"results": [...]} as one JSON object')
    p.add_argument("--out", metavar="DIR", default=None,
                   help="write DIR/report.md with the table and plots")
    p.set_defaults(func=run)
    return p


def _progress(message: str) -> None:
    print(f"evgym: {message}", file=sys.stderr, flush=True)


def run(args) -> int:
    """Run ``evgym evaluate``; returns the exit status (bad input raises the
    :class:`evgym.errors.EvgymUserError` family, which ``evgym`` reports with
    status 2)."""
    from evgym.agents import harness
    from evgym.cycles import load_cycle

    agents = _split(args.agents or DEFAULT_AGENTS[args.vehicle])
    cycles = _split(args.cycles)
    if not agents:
        raise EvgymUserError("--agents names no agent")
    if not cycles:
        raise EvgymUserError("--cycles names no cycle")
    _, params, env_id, kind = harness.resolve_vehicle(args.vehicle)
    with agent_spec_errors("--agents"):  # before any run
        agents, groups = harness.expand_seed_groups(agents)
        harness.check_agents(agents, kind, args.vehicle, env_id, mode=args.mode,
                             params=params)
    names = [load_cycle(c).name for c in cycles]  # unknown or malformed: a user error
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise EvgymUserError(f"--cycles: {', '.join(repr(n) for n in repeated)} more than "
                             "once (results and gaps to DP are keyed by cycle name); give "
                             "each cycle once, each with its own name")
    results = harness.evaluate(args.vehicle, agents, cycles, mode=args.mode,
                               seeds=args.seeds, warm=not args.cold_start,
                               ambient_c=args.ambient_c, progress=_progress,
                               workers=args.workers, address=args.address)
    intervals = harness.seed_intervals(results, groups) if groups else []
    report = None
    if args.out:
        report = harness.write_report(results, args.out)
        if intervals:
            with open(report, "a", encoding="utf-8") as fh:
                fh.write("\n## Learned agents over training seeds\n\n```\n"
                         + harness.format_seed_intervals(intervals) + "\n```\n")
        _progress(f"wrote {report}")
    if args.json:
        obj = {"results": harness.json_rows(results)}
        if groups:
            obj["seed_groups"] = groups
            obj["seed_intervals"] = harness.json_rows(intervals)
        if report is not None:
            obj["report"] = str(report)
        sys.stdout.write(json.dumps(obj, indent=2, allow_nan=False) + "\n")
    else:
        print(harness.format_table(results))
        if intervals:
            print("\n" + harness.format_seed_intervals(intervals))
        for note in harness.caveats(results):
            print("\n" + note.replace("**", ""))
        if report is not None:
            print(f"\nreport: {report}")
    return 0
