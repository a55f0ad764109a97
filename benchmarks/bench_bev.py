"""Speed of the evgym envs (BEVs and the Volt PHEV) and of the batched physics, with
CartPole as a yardstick.

Run from the repository root::

    python benchmarks/bench_bev.py           # about a minute
    python benchmarks/bench_bev.py --quick   # a few seconds, smaller counts

It prints, in one run (see benchmarks/README.md for what each figure means):

1. CartPole-v1 steps/s (``gymnasium.make``, random actions): the yardstick.
2. Single-env steps/s of ``evgym/BoltBEV-v0``, ``evgym/Bolt2Speed-v0`` and
   ``evgym/VoltPHEV-v0``.
3. Vector-env env-steps/s at batch 1, 64 and 256 via ``gymnasium.make_vec(...,
   vectorization_mode="vector_entry_point")`` (the native batched VectorEnv).
4. Wall time of ``simulate_bev`` over each bundled cycle (bolt with max-regen,
   bolt2 with best-gear), and the batched physics alone (``simulate_bev`` with
   ``batch=`` 1, 64, 256) as the ceiling the vector env can reach.
5. The ratio of each figure to CartPole.

Rows whose env id is not registered (or cannot be built) are skipped with a
message saying why; the script still exits 0. Figures depend on the machine:
compare them only between runs on the same one.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

# Make ``agents`` importable when the script is run from anywhere.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

ENV_IDS = ("evgym/BoltBEV-v0", "evgym/Bolt2Speed-v0", "evgym/VoltPHEV-v0")
VECTOR_BATCHES = (1, 64, 256)
SIM_RUNS = (("bolt", "max-regen"), ("bolt2", "best-gear"))

# (quick, full) step counts
CARTPOLE_STEPS = (5_000, 50_000)
ENV_STEPS = (500, 5_000)
VECTOR_STEPS = (100, 1_000)  # vector steps (each advances num_envs envs)


class Skip(Exception):
    """A row that cannot be measured; the message says why."""


def _registered(env_id: str) -> bool:
    return env_id in gym.registry


def time_env(env_id: str, n_steps: int, seed: int = 0) -> float:
    """Steps/s of ``gymnasium.make(env_id)`` with random actions (resets included)."""
    try:
        env = gym.make(env_id)
    except Exception as exc:  # report any construction failure as a skipped row
        raise Skip(f"gymnasium.make({env_id!r}) failed: {type(exc).__name__}: {exc}") from exc
    try:
        env.action_space.seed(seed)
        env.reset(seed=seed)
        for _ in range(10):  # warm-up
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        t0 = time.perf_counter()
        for _ in range(n_steps):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        elapsed = time.perf_counter() - t0
    finally:
        env.close()
    return n_steps / elapsed


def time_vector_env(env_id: str, num_envs: int, n_steps: int, seed: int = 0) -> float:
    """Env-steps/s (num_envs x vector steps per second) of the native VectorEnv."""
    try:
        envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    except Exception as exc:
        raise Skip(f"make_vec({env_id!r}, num_envs={num_envs}, "
                   f"vectorization_mode='vector_entry_point') failed: "
                   f"{type(exc).__name__}: {exc}") from exc
    try:
        envs.action_space.seed(seed)
        envs.reset(seed=seed)
        for _ in range(5):  # warm-up
            envs.step(envs.action_space.sample())
        t0 = time.perf_counter()
        for _ in range(n_steps):
            envs.step(envs.action_space.sample())  # autoreset is the VectorEnv's job
        elapsed = time.perf_counter() - t0
    finally:
        envs.close()
    return num_envs * n_steps / elapsed


def time_simulations(repeats: int) -> list[tuple[str, str, str, int, float]]:
    """(vehicle, agent, cycle, n_steps, best wall time s) of simulate_bev per cycle."""
    from evgym.controllers.bev import CONTROLLERS
    from evgym.cycles import bundled_cycle_names, load_cycle
    from evgym.simulate import simulate_bev
    from evgym.vehicles.loader import load_vehicle

    rows = []
    for vehicle, agent in SIM_RUNS:
        params = load_vehicle(vehicle)
        for name in bundled_cycle_names():
            cycle = load_cycle(name)
            best = float("inf")
            for _ in range(repeats):
                t0 = time.perf_counter()
                simulate_bev(params, cycle, CONTROLLERS[agent])
                best = min(best, time.perf_counter() - t0)
            rows.append((vehicle, agent, name, cycle.n_steps, best))
    return rows


def time_batched_physics(n_steps: int) -> tuple[int, list[tuple[int, float]]]:
    """Steps run, and (batch, vehicle-steps/s) of simulate_bev for bolt on UDDS.

    Runs the first ``n_steps`` steps of UDDS (at most the whole cycle).

    The physics-only counterpart of the vector-env rows: one batched bev_step
    call per time step, no env wrapper.
    """
    from evgym.controllers.bev import CONTROLLERS
    from evgym.cycles import load_cycle
    from evgym.simulate import simulate_bev
    from evgym.vehicles.loader import load_vehicle

    params = load_vehicle("bolt")
    udds = load_cycle("udds")
    n_steps = min(n_steps, udds.n_steps)
    t0_s = float(udds.time_s[0])
    cycle = udds if n_steps == udds.n_steps else udds.segment(t0_s, t0_s + n_steps)
    out = []
    for batch in VECTOR_BATCHES:
        t0 = time.perf_counter()
        simulate_bev(params, cycle, CONTROLLERS["max-regen"], batch=batch)
        out.append((batch, batch * cycle.n_steps / (time.perf_counter() - t0)))
    return cycle.n_steps, out


def _table(headers, rows) -> str:
    cells = [[str(c) for c in r] for r in rows]
    widths = [max([len(h)] + [len(r[i]) for r in cells]) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(w) if i == 0 else h.rjust(w)
                       for i, (h, w) in enumerate(zip(headers, widths, strict=True)))]
    lines.append("  ".join("-" * w for w in widths))
    for r in cells:
        lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths, strict=True))))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small step counts (smoke run)")
    args = ap.parse_args(argv)
    q = 0 if args.quick else 1

    import evgym  # registers the evgym/ env ids

    print(f"evgym {evgym.__version__}, gymnasium {gym.__version__}, numpy {np.__version__}, "
          f"Python {platform.python_version()}, {platform.machine()}"
          f"{' (quick)' if args.quick else ''}")
    print()

    cart = time_env("CartPole-v1", CARTPOLE_STEPS[q])
    rows = [("CartPole-v1 (gymnasium.make)", "1", f"{cart:,.0f}", "1.000")]
    skipped: list[str] = []

    def add(label: str, batch: int, fn) -> None:
        try:
            rate = fn()
        except Skip as why:
            skipped.append(f"{label}, batch {batch}: skipped: {why}")
            return
        rows.append((label, str(batch), f"{rate:,.0f}", f"{rate / cart:.3f}"))

    for env_id in ENV_IDS:
        if not _registered(env_id):
            skipped.append(f"{env_id}: skipped (single and vector rows): {env_id} is not "
                           "registered after `import evgym` (check evgym/envs/__init__.py)")
            continue
        add(f"{env_id} (gymnasium.make)", 1, lambda e=env_id: time_env(e, ENV_STEPS[q]))
        for n in VECTOR_BATCHES:
            add(f"{env_id} (make_vec)", n,
                lambda e=env_id, n=n: time_vector_env(e, n, VECTOR_STEPS[q]))

    print("Env throughput (random actions; env-steps/s = batch x vector steps/s)")
    print(_table(["env", "batch", "env-steps/s", "ratio to CartPole"], rows))
    for line in skipped:
        print(f"  {line}")
    print()

    sims = time_simulations(repeats=1 if args.quick else 3)
    sim_rows = [(f"{v} / {a}", c, str(n), f"{t:.3f}", f"{n / t:,.0f}",
                 f"{(n / t) / cart:.3f}") for v, a, c, n, t in sims]
    print("simulate_bev, one full cycle, batch 1 (best of "
          f"{1 if args.quick else 3})")
    print(_table(["vehicle / agent", "cycle", "steps", "time s", "steps/s",
                  "ratio to CartPole"], sim_rows))
    print()

    n_phys, phys = time_batched_physics(VECTOR_STEPS[q] * 3)
    print(f"simulate_bev batched, bolt / max-regen, first {n_phys} steps of UDDS "
          "(physics only, no env)")
    print(_table(["batch", "vehicle-steps/s", "ratio to CartPole"],
                 [(str(b), f"{r:,.0f}", f"{r / cart:.3f}") for b, r in phys]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
