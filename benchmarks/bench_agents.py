"""Wall time of the Volt's DP and A-ECMS, and of `evgym benchmark` (issue 23's targets).

Run from the repository root::

    python benchmarks/bench_agents.py                # DP fine grid + ECMS on UDDS
    python benchmarks/bench_agents.py --quick        # coarse DP on a UDDS slice
    python benchmarks/bench_agents.py --benchmark    # also `evgym benchmark` (minutes)
    python benchmarks/bench_agents.py --json agents.json

What it measures, in this process (a first call compiles evgym's kernels or loads
them from numba's disk cache; it is made before anything is timed):

- DP: ``dp_volt_cs(volt, udds, **dp_settings("fine"))`` (the ``dp`` agent's default
  grid, the one `evgym benchmark` solves), with the DP cache cleared first; wall
  time of the solve (backward passes and forward run);
- A-ECMS: ``run_episode("volt", "ecms", "udds")`` (its default 20 s look-ahead);
  wall time over the cycle's steps (ms per step);
- with ``--benchmark``: `evgym benchmark --out DIR` as a subprocess, wall time.

Issue 23's targets: DP and the A-ECMS step each at least 5x faster than before the
compiled physics, `evgym benchmark` at least 3x. A ratio needs a before: copy this
script into an older checkout and run it there, on the same machine, back to back.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def time_dp(preset: str, cycle) -> tuple[float, float]:
    from evgym.agents.dp import clear_cache, dp_settings, dp_volt_cs
    from evgym.vehicles.loader import load_vehicle

    p = load_vehicle("volt")
    clear_cache()
    t0 = time.perf_counter()
    res = dp_volt_cs(p, cycle, **dp_settings(preset, "volt"))
    return time.perf_counter() - t0, float(res.fuel_g)


def time_ecms(cycle) -> tuple[float, int, float]:
    from evgym.agents.harness import run_episode

    t0 = time.perf_counter()
    summary, trace = run_episode("volt", "ecms", cycle)
    el = time.perf_counter() - t0
    n = int(summary.get("steps", len(next(iter(trace.values())))))
    return el, n, float(summary.get("fuel_g", float("nan")))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="coarse DP and ECMS on the first 300 s of UDDS (a smoke run)")
    ap.add_argument("--benchmark", action="store_true", help="also time `evgym benchmark`")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    import evgym
    from evgym.cycles import load_cycle

    udds = load_cycle("udds")
    cycle = udds.segment(0.0, 300.0) if args.quick else udds
    preset = "coarse" if args.quick else "fine"
    load = os.getloadavg()
    print(f"evgym from {Path(evgym.__file__).parent}; load average {load[0]:.2f} "
          f"{load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs")
    # warm-up: compile or load the kernels the DP and the ECMS step use
    time_dp("coarse", udds.segment(0.0, 30.0))
    time_ecms(udds.segment(0.0, 30.0))
    out: dict = {"load": load, "cycle": cycle.name}
    dp_s, dp_fuel = time_dp(preset, cycle)
    out["dp"] = {"preset": preset, "wall_s": dp_s, "fuel_g": dp_fuel}
    name = f"{cycle.name} ({cycle.duration_s:.0f} s)"
    print(f"DP ({preset} grid) on {name}: {dp_s:.1f} s wall, {dp_fuel:.2f} g")
    ecms_s, n, ecms_fuel = time_ecms(cycle)
    out["ecms"] = {"wall_s": ecms_s, "steps": n, "ms_per_step": 1e3 * ecms_s / n,
                   "fuel_g": ecms_fuel}
    print(f"A-ECMS on {name}: {ecms_s:.1f} s wall over {n} steps, "
          f"{1e3 * ecms_s / n:.2f} ms per step, {ecms_fuel:.2f} g")
    if args.benchmark:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "evgym.cli", "benchmark", "--out",
                            str(Path(tmp) / "report")], check=True, cwd=ROOT,
                           stdout=subprocess.DEVNULL)
            el = time.perf_counter() - t0
        out["benchmark_wall_s"] = el
        print(f"evgym benchmark: {el:.0f} s wall")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
