"""The Volt DP's tables in docs/dp.md: grid convergence and the per-cycle optimum.

    python benchmarks/volt_dp_tables.py [--quick] [--workers N [--address ADDR]]

Prints, as Markdown:

- UDDS, charge sustaining, warm: value, replayed cost, SOC-corrected cost, final
  SOC, replay gap and time for 1, 2 and 3 passes over several SOC grids;
- the 80 s trapezoid and the first UDDS hill (160-320 s) of ``tests/test_dp.py``
  for 1 and 2 passes, where the end effects dominate;
- the `dp` agent's DP (121 nodes, 3 passes) on UDDS, HWFET and US06 beside the
  rule-based supervisor (``simulate_volt``, continuous engine power).

``--quick`` runs the default grid only (the last table), about a minute.
Everything runs on one core; the times are this machine's. ``--workers N`` solves
the table's rows as Ray tasks, N at once (``--address``: on that Ray cluster;
``pip install 'evgym[ray]'``): the same costs, in the same order, but each row's
time is then that of a solve sharing the machine with the others.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from evgym.agents.dp import dp_settings, dp_volt_cs  # noqa: E402
from evgym.cycles import cycle_from_arrays, load_cycle  # noqa: E402
from evgym.simulate import simulate_volt  # noqa: E402
from evgym.vehicles import load_vehicle  # noqa: E402

# the short cycles of tests/test_dp.py
SHORT = cycle_from_arrays(
    np.arange(81.0), np.interp(np.arange(81.0), [0, 15, 60, 80], [0, 20, 20, 0]),
    name="short")
UDDS_GRIDS = [(1, 31), (1, 61), (1, 121), (2, 21), (2, 41), (2, 61), (2, 121), (3, 61),
              (3, 121)]
SHORT_GRIDS = [(1, 21), (1, 41), (1, 81), (1, 161), (2, 41), (2, 161)]
SEGMENT_GRIDS = [(1, 31), (1, 61), (1, 121), (1, 241), (2, 61), (2, 241)]


def _solve(p, cycle, passes, n_soc):
    t0 = time.perf_counter()
    r = dp_volt_cs(p, cycle, passes=passes, n_soc=n_soc)
    return r, time.perf_counter() - t0


def _map(fn, items, workers, address):
    """``[fn(*item) for item in items]``, serially or as Ray tasks (in order)."""
    if workers is None and address is None:
        return [fn(*item) for item in items]
    from evgym.distributed import ray_map

    return ray_map(fn, items, workers=workers, address=address,
                   what="volt_dp_tables.py --workers/--address")


def _cycle_row(p, name):
    settings = dp_settings("fine")
    r, wall = _solve(p, name, settings["passes"], settings["n_soc"])
    rule = simulate_volt(p, load_cycle(name), cold_start=False).summary(0)
    return r, wall, rule["soc_corrected_fuel_g"]


def convergence(p, cycle, grids, full: bool, workers=None, address=None) -> list[str]:
    if full:
        rows = ["| passes | SOC nodes | value g | replay g | SOC-corr. g | final SOC | gap "
                "| time s |", "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    else:
        rows = ["| passes | SOC nodes | value g | replay g | gap |", "|---:|---:|---:|---:|---:|"]
    solved = _map(_solve, [(p, cycle, passes, n_soc) for passes, n_soc in grids], workers,
                  address)
    for (passes, n_soc), (r, wall) in zip(grids, solved, strict=True):
        head = f"| {passes} | {n_soc} | {r.cost_g:.2f} | {r.forward_cost_g:.2f} |"
        if full:
            rows.append(f"{head} {r.soc_corrected_fuel_g:.2f} | {r.final_soc:.4f} | "
                        f"{100 * r.replay_gap:+.2f} % | {wall:.0f} |")
        else:
            rows.append(f"{head} {100 * r.replay_gap:+.1f} % |")
        print(rows[-1], file=sys.stderr)
    return rows


def per_cycle(p, workers=None, address=None) -> list[str]:
    rows = ["| cycle | value g | fuel g | final SOC | SOC-corr. g | replay gap | engine starts "
            "| mode switches | cranking / transient / catalyst g | time s | rule-based "
            "SOC-corr. g |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|"]
    names = ("udds", "hwfet", "us06")
    solved = _map(_cycle_row, [(p, name) for name in names], workers, address)
    for name, (r, wall, rule_g) in zip(names, solved, strict=True):
        pen = r.penalties_g
        rows.append(f"| {name.upper()} | {r.cost_g:.2f} | {r.fuel_g:.2f} | {r.final_soc:.4f} | "
                    f"**{r.soc_corrected_fuel_g:.2f}** | {100 * r.replay_gap:+.2f} % | "
                    f"{r.engine_starts} | {r.mode_switches} | {pen['cranking']:.2f} / "
                    f"{pen['transient']:.2f} / {pen['catalyst']:.2f} | {wall:.0f} | "
                    f"{rule_g:.2f} |")
        print(rows[-1], file=sys.stderr)
        print(f"{name}: costate {r.costate_g_per_soc:.0f} g per unit SOC", file=sys.stderr)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the per-cycle table only")
    ap.add_argument("--workers", type=int, default=None, metavar="N",
                    help="solve the rows as Ray tasks, N at once")
    ap.add_argument("--address", default=None, metavar="ADDR",
                    help="join the Ray cluster at ADDR (with or without --workers)")
    args = ap.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        ap.error(f"--workers must be >= 1, got {args.workers}")
    par = {"workers": args.workers, "address": args.address}
    p = load_vehicle("volt")
    out = []
    if not args.quick:
        out += ["### UDDS (1369 steps)", "",
                *convergence(p, load_cycle("udds"), UDDS_GRIDS, True, **par),
                "", "80 s trapezoid:", "", *convergence(p, SHORT, SHORT_GRIDS, False, **par),
                "", "UDDS 160-320 s:", "",
                *convergence(p, load_cycle("udds").segment(160.0, 320.0), SEGMENT_GRIDS,
                             False, **par), ""]
    out += ["## DP costs, Volt charge sustaining, warm "
            "(the dp agent: preset fine, 121 nodes, 3 passes)", "",
            *per_cycle(p, **par)]
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
