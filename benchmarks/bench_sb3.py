"""SB3 PPO training speed on evgym's envs beside CartPole-v1, in one process (issue 23).

Run from the repository root::

    python benchmarks/bench_sb3.py             # a few minutes
    python benchmarks/bench_sb3.py --quick     # under a minute
    python benchmarks/bench_sb3.py --json sb3.json

What it measures, as a stable-baselines3 user writes it: ``PPO("MlpPolicy",
make_vec_env(id, n_envs=8), n_steps=256, batch_size=512, device="cpu")`` (default
MLP and epochs), one ``learn`` call of one rollout first (the first call compiles
evgym's kernels or loads them from numba's disk cache, builds the network and
fills torch's caches), then ``learn(total_timesteps=N, reset_num_timesteps=False)``
timed. Training steps/s = N / wall time. CartPole-v1 is timed the same way right
before each env, in each repeat; the ratio is the env's steps/s over CartPole's in
that repeat, and the median over repeats is printed with the lowest and highest.

Issue 23's targets: the BEV envs at least 0.65 of CartPole's training speed, the
Volt at least 0.50.

torch runs on one thread (``torch.set_num_threads(1)``, as SB3 on a 2-core CPU
machine is best served), for the env and for CartPole alike; ``--threads`` changes it.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ENVS = (("evgym/BoltBEV-v0", {}), ("evgym/Bolt2Speed-v0", {"action_mode": "gear+regen"}),
        ("evgym/VoltPHEV-v0", {}))
TARGETS = {"evgym/BoltBEV-v0": 0.65, "evgym/Bolt2Speed-v0": 0.65, "evgym/VoltPHEV-v0": 0.50}
N_ENVS, N_STEPS, BATCH = 8, 256, 512


def train_steps_per_s(env_id: str, total: int, seed: int = 0, **env_kwargs) -> float:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(env_id, n_envs=N_ENVS, seed=seed, env_kwargs=env_kwargs or None)
    model = PPO("MlpPolicy", venv, n_steps=N_STEPS, batch_size=BATCH, device="cpu",
                seed=seed, verbose=0)
    model.learn(total_timesteps=N_ENVS * N_STEPS)  # warm-up: one rollout and update
    t0 = time.perf_counter()
    model.learn(total_timesteps=total, reset_num_timesteps=False)
    el = time.perf_counter() - t0
    venv.close()
    return total / el


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 rollouts per measurement")
    ap.add_argument("--repeats", type=int, default=None, help="repeats (default 3; quick 1)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    import torch

    import evgym  # registers the ids

    torch.set_num_threads(args.threads)
    reps = args.repeats or (1 if args.quick else 3)
    total = N_ENVS * N_STEPS * (4 if args.quick else 16)
    load = os.getloadavg()
    print(f"evgym from {Path(evgym.__file__).parent}; load average {load[0]:.2f} "
          f"{load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs; torch threads "
          f"{args.threads}; {reps} repeat(s) of {total} training steps")
    print(f"PPO MlpPolicy, make_vec_env(id, n_envs={N_ENVS}), n_steps={N_STEPS}, "
          f"batch_size={BATCH}\n")
    print(f"{'env':<22} {'options':<26} {'steps/s':>8} {'CartPole':>9} {'ratio':>6} "
          f"{'min':>6} {'max':>6}  target")
    rows = []
    for env_id, kw in ENVS:
        ours, cart, ratios = [], [], []
        for r in range(reps):
            c = train_steps_per_s("CartPole-v1", total, seed=r)
            e = train_steps_per_s(env_id, total, seed=r, **kw)
            cart.append(c)
            ours.append(e)
            ratios.append(e / c)
        row = {"env": env_id, "options": kw, "steps_per_s": statistics.median(ours),
               "cartpole_steps_per_s": statistics.median(cart),
               "ratio": statistics.median(ratios), "ratio_min": min(ratios),
               "ratio_max": max(ratios), "target": TARGETS[env_id]}
        rows.append(row)
        ok = "met" if row["ratio"] >= row["target"] else "missed"
        print(f"{env_id:<22} {json.dumps(kw):<26} {row['steps_per_s']:>8,.0f} "
              f"{row['cartpole_steps_per_s']:>9,.0f} {row['ratio']:>6.2f} "
              f"{row['ratio_min']:>6.2f} {row['ratio_max']:>6.2f}  >= {row['target']:.2f} "
              f"({ok})")
    if args.json:
        Path(args.json).write_text(json.dumps({"load": load, "threads": args.threads,
                                               "total_steps": total, "rows": rows},
                                              indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
