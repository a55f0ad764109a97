"""What a first use costs: a fresh interpreter's ``gym.make`` + ``reset`` + ``step``.

Each run starts a new Python process that imports evgym, makes the env, resets and
steps it once, and reports its wall time from the start of the imports (the
interpreter's own start-up, about 20 ms, is left out) and its CPU time. Modes:

- ``cached`` (default): numba's kernels and evgym's tables from their disk caches, as
  every process after the first finds them;
- ``no-table-cache``: kernels cached, ``EVGYM_CACHE_DIR=off`` (the Volt's transient
  penalty map built in the process, as before the table cache existed);
- ``empty``: both caches in fresh temporary folders (``NUMBA_CACHE_DIR``,
  ``EVGYM_CACHE_DIR``): the first process after an install, compiling everything.

Runs of the modes alternate, so a change of machine load touches them alike.

    python benchmarks/bench_first_use.py                       # cached vs no-table-cache
    python benchmarks/bench_first_use.py --modes empty --repeats 1
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

ENVS = ("evgym/BoltBEV-v0", "evgym/Bolt2Speed-v0", "evgym/VoltPHEV-v0")
MODES = ("cached", "no-table-cache", "empty")

_CHILD = """
import json, sys, time
t0, c0 = time.perf_counter(), time.process_time()
import gymnasium as gym
import evgym  # noqa: F401
env = gym.make(sys.argv[1])
env.reset(seed=0)
env.step(env.action_space.sample())
print(json.dumps({"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}))
"""


def run_once(env_id: str, mode: str) -> dict:
    env = dict(os.environ)
    with tempfile.TemporaryDirectory(prefix="evgym-first-use-") as tmp:
        if mode == "no-table-cache":
            env["EVGYM_CACHE_DIR"] = "off"
        elif mode == "empty":
            env["NUMBA_CACHE_DIR"] = os.path.join(tmp, "numba")
            env["EVGYM_CACHE_DIR"] = os.path.join(tmp, "evgym")
        out = subprocess.run([sys.executable, "-c", _CHILD, env_id], env=env, check=True,
                             capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", default=",".join(ENVS), help="comma-separated env ids")
    ap.add_argument("--modes", default="cached,no-table-cache",
                    help=f"comma-separated, of {', '.join(MODES)}")
    ap.add_argument("--repeats", type=int, default=3, help="runs per env and mode")
    args = ap.parse_args(argv)
    envs = [e for e in args.envs.split(",") if e]
    modes = [m for m in args.modes.split(",") if m]
    bad = [m for m in modes if m not in MODES]
    if bad:
        ap.error(f"unknown mode(s) {', '.join(bad)}; use {', '.join(MODES)}")
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    # one warm-up run per env so that "cached" finds the caches filled
    for env_id in envs:
        run_once(env_id, "cached")
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    print("| env | mode | wall s (min-max) | CPU s (min-max) |")
    print("| --- | --- | --- | --- |")
    for env_id in envs:
        res = {m: [] for m in modes}
        for _ in range(args.repeats):
            for m in modes:
                res[m].append(run_once(env_id, m))
        for m in modes:
            w = [r["wall_s"] for r in res[m]]
            c = [r["cpu_s"] for r in res[m]]
            print(f"| {env_id} | {m} | {min(w):.2f}-{max(w):.2f} | {min(c):.2f}-{max(c):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
