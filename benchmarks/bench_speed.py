"""Step speed of the evgym envs beside CartPole-v1, in one process (issue 23's targets).

Run from the repository root::

    python benchmarks/bench_speed.py            # about a minute
    python benchmarks/bench_speed.py --quick    # a few seconds
    python benchmarks/bench_speed.py --repeats 5 --json speed.json
    python benchmarks/bench_speed.py --only Volt    # rows whose env id contains "Volt"

What it prints (each figure measured in this run, in this process):

- the load average and CPU count (figures from a loaded machine are slower, the
  ratios to CartPole much less so);
- single env: ``gymnasium.make(id, action_mode=...)`` stepped with actions drawn
  from its action space before the timed loop (``reset()`` at each episode end,
  inside the loop), for ``evgym/BoltBEV-v0`` (regen), ``evgym/Bolt2Speed-v0``
  (gear, regen, gear+regen) and ``evgym/VoltPHEV-v0`` (mode, mode+power, control,
  continuous). Each repeat times CartPole-v1 the same way right
  before the env; the ratio is the env's step time over CartPole's in that
  repeat. Printed: median step time, and the median, lowest and highest ratio;
- vector env: ``gymnasium.make_vec(id, num_envs=N,
  vectorization_mode="vector_entry_point")`` at N = 1, 64, 256, 1024 and 4096 with
  one fixed random batch of actions (autoreset is the env's), env-steps/s = N x
  vector steps per second, best of the repeats, with the row threads evgym uses
  (``evgym.physics.compiled.num_threads()``; ``--threads N`` sets it, as
  ``EVGYM_NUM_THREADS`` does);
- the issue's targets next to the figures: single BEV step <= 5x CartPole's
  (Volt <= 10x), vector env at 1024 >= 3,000,000 env-steps/s (Volt >= 300,000).

It uses only ``gymnasium.make`` / ``make_vec`` with the registered ids, so the same
script measures an older checkout for a before/after: copy it into that checkout's
``benchmarks/`` and run it from there (it imports evgym from the checkout it is in).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SINGLE = (("evgym/BoltBEV-v0", "regen"), ("evgym/Bolt2Speed-v0", "gear"),
          ("evgym/Bolt2Speed-v0", "regen"), ("evgym/Bolt2Speed-v0", "gear+regen"),
          ("evgym/VoltPHEV-v0", "mode"), ("evgym/VoltPHEV-v0", "mode+power"),
          ("evgym/VoltPHEV-v0", "control"), ("evgym/VoltPHEV-v0", "continuous"))
VECTOR = (("evgym/BoltBEV-v0", "regen"), ("evgym/Bolt2Speed-v0", "gear"),
          ("evgym/VoltPHEV-v0", "mode"), ("evgym/VoltPHEV-v0", "mode+power"))
BATCHES = (1, 64, 256, 1024, 4096)
# issue 23's targets, by env: (single-env step time / CartPole's, env-steps/s at 1024)
TARGETS = {"evgym/BoltBEV-v0": (5.0, 3.0e6), "evgym/Bolt2Speed-v0": (5.0, 3.0e6),
           "evgym/VoltPHEV-v0": (10.0, 3.0e5)}


def single_step_s(env_id: str, n: int, seed: int = 0, **kwargs) -> float:
    """Mean step time (s) of ``gym.make(env_id)`` over ``n`` pre-drawn actions."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(n)]
    for a in actions[:20]:  # warm-up (compiled code loaded, caches filled)
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    t0 = time.perf_counter()
    for a in actions:
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    el = time.perf_counter() - t0
    env.close()
    return el / n


def vector_steps_per_s(env_id: str, num_envs: int, n: int, seed: int = 0, **kwargs) -> float:
    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        **kwargs)
    envs.reset(seed=seed)
    envs.action_space.seed(seed)
    a = envs.action_space.sample()
    for _ in range(3):
        envs.step(a)
    t0 = time.perf_counter()
    for _ in range(n):
        envs.step(a)
    el = time.perf_counter() - t0
    envs.close()
    return num_envs * n / el


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small counts")
    ap.add_argument("--repeats", type=int, default=None, help="repeats (default 3; quick 1)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    ap.add_argument("--only", metavar="TEXT", default="",
                    help="only the rows whose env id contains TEXT (e.g. Volt)")
    ap.add_argument("--threads", type=int, default=None,
                    help="row threads per batched step (default: evgym's, the CPU count)")
    args = ap.parse_args(argv)
    single_rows = [r for r in SINGLE if args.only in r[0]]
    vector_rows = [r for r in VECTOR if args.only in r[0]]
    reps = args.repeats or (1 if args.quick else 3)
    n_single = 1_000 if args.quick else 5_000
    env_steps = 20_000 if args.quick else 200_000  # per vector row (env-steps), at most
    # 2,000 vector steps

    import evgym  # registers the ids

    try:  # checkouts from before the row threads have no such setting
        from evgym.physics import compiled
        if args.threads is not None:
            compiled.set_num_threads(args.threads)
        threads = f"{compiled.num_threads()} row thread(s)"
    except (ImportError, AttributeError):
        if args.threads not in (None, 1):
            raise SystemExit("--threads: this checkout has no row threads") from None
        threads = "no row threads"
    load = os.getloadavg()
    print(f"evgym from {Path(evgym.__file__).parent}; load average {load[0]:.2f} "
          f"{load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs; {reps} repeat(s); "
          f"{threads}")
    out: dict = {"load": load, "threads": threads, "single": [], "vector": []}
    print("\nsingle env (gymnasium.make), step time and ratio to CartPole-v1 in the same repeat")
    print(f"{'env':<22} {'action mode':<11} {'step us':>8} {'CartPole us':>11} "
          f"{'ratio':>6} {'min':>6} {'max':>6}  target")
    for env_id, mode in single_rows:
        target = TARGETS[env_id][0]
        ts, cs = [], []
        for r in range(reps):
            cs.append(single_step_s("CartPole-v1", n_single * 4, seed=r))
            ts.append(single_step_s(env_id, n_single, seed=r, action_mode=mode))
        ratios = [t / c for t, c in zip(ts, cs, strict=True)]
        med = statistics.median(ratios)
        print(f"{env_id:<22} {mode:<11} {statistics.median(ts) * 1e6:8.1f} "
              f"{statistics.median(cs) * 1e6:11.1f} {med:6.1f} {min(ratios):6.1f} "
              f"{max(ratios):6.1f}  <= {target:g}: {'met' if med <= target else 'not met'}")
        out["single"].append({"env": env_id, "mode": mode, "step_s": ts, "cartpole_s": cs,
                              "ratios": ratios})
    cart = max(1.0 / single_step_s("CartPole-v1", n_single * 4, seed=r) for r in range(reps))
    print(f"\nvector env (make_vec, vector_entry_point), env-steps/s, best of {reps}; "
          f"CartPole-v1 single env: {cart:,.0f} steps/s")
    print(f"{'env':<22} {'action mode':<11} " + " ".join(f"{b:>11}" for b in BATCHES)
          + "  target at 1024")
    for env_id, mode in vector_rows:
        target = TARGETS[env_id][1]
        rates = []
        for b in BATCHES:
            n = max(20, min(2_000, env_steps // b))  # vector steps
            rates.append(max(vector_steps_per_s(env_id, b, n, seed=r, action_mode=mode)
                             for r in range(reps)))
        r1024 = rates[BATCHES.index(1024)]
        print(f"{env_id:<22} {mode:<11} " + " ".join(f"{x:11,.0f}" for x in rates)
              + f"  >= {target:,.0f}: {'met' if r1024 >= target else 'not met'}")
        out["vector"].append({"env": env_id, "mode": mode,
                              "env_steps_per_s": dict(zip(BATCHES, rates, strict=True))})
    out["cartpole_steps_per_s"] = cart
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
