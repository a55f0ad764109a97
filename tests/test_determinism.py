"""Determinism across processes (issue 26).

The same seed must give bit-identical episodes in a fresh interpreter. Each test
runs the same worker in two subprocesses (``sys.executable -c``) with different
``PYTHONHASHSEED`` values, so neither the interpreter state of the test session
nor set/dict hash order can hide a difference, and compares SHA-256 digests of
everything an episode returns:

- single envs from ``gymnasium.make`` (Bolt in its one action mode, the
  two-speed Bolt in ``gear`` and ``gear+regen``, the Volt in ``mode``,
  ``mode+power`` and ``continuous``): the observations,
  rewards, terminated/truncated flags and every numeric value in the infos
  (nested dicts flattened, keys sorted) of two episodes (the second after an
  unseeded reset) with random actions drawn from ``action_space.seed(seed)``, on
  random segments of a bundled cycle;
- vector envs (``gymnasium.make_vec`` with the native ``vector_entry_point`` and
  gymnasium's ``SyncVectorEnv``), stepped past their autoresets;
- ``evgym evaluate --json`` on a short cycle, whose output is compared as parsed
  JSON without its one wall-clock field, ``wall_s`` (and its ``std.wall_s``).

A digest that ignored its input would pass the comparison, so the first process
also runs each case with the next seed, and the tests require a different digest.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from evgym.cycles import cycle_from_arrays, load_cycle

WORKER = r'''
import hashlib, json, sys
import numpy as np
import gymnasium as gym
import evgym.envs  # noqa: F401  (registers the ids)


def feed(h, value, key=""):
    """Hash ``value`` (arrays, numbers, bools, nested dicts/lists); text is skipped."""
    if isinstance(value, dict):
        for k in sorted(value, key=str):
            feed(h, value[k], f"{key}.{k}")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            feed(h, v, f"{key}[{i}]")
    elif isinstance(value, (bool, int, float, np.generic, np.ndarray)):
        arr = np.asarray(value)
        if arr.dtype.kind in "biuf":
            h.update(key.encode())
            h.update(str(arr.dtype).encode() + str(arr.shape).encode())
            h.update(np.ascontiguousarray(arr).tobytes())


def single(case, seed):
    env = gym.make(case["id"], **case["kwargs"])
    env.action_space.seed(seed)
    h = hashlib.sha256()
    lengths = []
    for episode in range(2):  # the second reset is unseeded: the env's own generator
        obs, info = env.reset(seed=seed if episode == 0 else None)
        feed(h, obs, "obs0")
        feed(h, info, "info0")
        steps = 0
        while True:
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            steps += 1
            for name, v in (("obs", obs), ("reward", reward), ("terminated", terminated),
                            ("truncated", truncated), ("info", info)):
                feed(h, v, name)
            if terminated or truncated or steps >= case["max_steps"]:
                break
        lengths.append(steps)
    env.close()
    return h.hexdigest(), lengths


def vector(case, seed):
    envs = gym.make_vec(case["id"], num_envs=case["num_envs"],
                        vectorization_mode=case["mode"], **case["kwargs"])
    envs.action_space.seed(seed)
    h = hashlib.sha256()
    obs, info = envs.reset(seed=seed)
    feed(h, obs, "obs0")
    feed(h, info, "info0")
    done = 0
    for _ in range(case["max_steps"]):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        for name, v in (("obs", obs), ("reward", reward), ("terminated", terminated),
                        ("truncated", truncated), ("info", info)):
            feed(h, v, name)
        done += int(np.sum(terminated | truncated))
    envs.close()
    return h.hexdigest(), done


cases, with_next = json.loads(sys.argv[1]), sys.argv[2] == "next"
out = {}
for name, case in cases.items():
    run = vector if "num_envs" in case else single
    out[name] = {"seed": run(case, case["seed"])}
    if with_next:
        out[name]["next_seed"] = run(case, case["seed"] + 1)
print(json.dumps(out))
'''

HASH_SEEDS = ("0", "4242")  # PYTHONHASHSEED of the two processes


def _env(hash_seed: str) -> dict:
    env = dict(os.environ)
    env["PYTHONHASHSEED"] = hash_seed
    return env


def _run(argv: list[str], cwd, hash_seed: str, timeout: float) -> str:
    done = subprocess.run(argv, capture_output=True, text=True, cwd=cwd, env=_env(hash_seed),
                          timeout=timeout, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def _twice(argv: list[str], cwd, timeout: float) -> list[str]:
    """stdout of ``argv`` run in two fresh processes with different PYTHONHASHSEED."""
    return [_run(argv, cwd, hash_seed, timeout) for hash_seed in HASH_SEEDS]


# A random segment of 100-150 s of UDDS at the default 1 s step: the segment start
# is drawn from the seeded generator too. Two episodes per env, the second after an
# unseeded reset. The Volt runs 40 steps of each (a step costs several times a
# Bolt's, and its first step in a process builds the engine's transient-penalty map,
# 4-13 s measured here, hence one pair of processes for all cases).
SEGMENT = {"cycles": ["udds"], "random_segment": True, "min_segment_s": 100.0,
           "max_segment_s": 150.0}

SINGLE_CASES = {
    "bolt_regen": ("evgym/BoltBEV-v0", "regen", 400),
    "bolt2_gear": ("evgym/Bolt2Speed-v0", "gear", 400),
    "bolt2_gear_regen": ("evgym/Bolt2Speed-v0", "gear+regen", 400),
    "volt_mode": ("evgym/VoltPHEV-v0", "mode", 40),
    "volt_mode_power": ("evgym/VoltPHEV-v0", "mode+power", 40),
    "volt_continuous": ("evgym/VoltPHEV-v0", "continuous", 40),
}

# Segments of 20-30 s: every env of a vector is autoreset at least once.
SHORT = {**SEGMENT, "min_segment_s": 20.0, "max_segment_s": 30.0}
VECTOR_CASES = {
    f"{name}_{mode}": {"id": env_id, "kwargs": {**SHORT, "action_mode": action_mode},
                       "num_envs": num_envs, "mode": mode, "max_steps": steps}
    for name, env_id, action_mode, num_envs, steps in (
        ("bolt2", "evgym/Bolt2Speed-v0", "gear+regen", 3, 80),
        ("volt", "evgym/VoltPHEV-v0", "continuous", 2, 50),
    )
    for mode in ("vector_entry_point", "sync")
}


def _single_cases() -> dict:
    return {name: {"id": env_id, "kwargs": {**SEGMENT, "action_mode": mode}, "seed": 7,
                   "max_steps": steps}
            for name, (env_id, mode, steps) in SINGLE_CASES.items()}


def _vector_cases() -> dict:
    return {name: {**case, "seed": 11} for name, case in VECTOR_CASES.items()}


@pytest.fixture(scope="module")
def digests(tmp_path_factory) -> tuple[dict, dict]:
    """The worker's digests of every case in two processes (one pair for all cases, see
    SEGMENT); the first process also runs each case with seed + 1."""
    cwd = tmp_path_factory.mktemp("determinism")
    argv = [sys.executable, "-c", WORKER, json.dumps({**_single_cases(), **_vector_cases()})]
    first = json.loads(_run([*argv, "next"], cwd, HASH_SEEDS[0], timeout=400))
    second = json.loads(_run([*argv, "once"], cwd, HASH_SEEDS[1], timeout=400))
    return first, second


def _check_same_and_seed_sensitive(digests: tuple[dict, dict], cases: dict) -> None:
    first, second = digests
    for name in cases:
        assert first[name]["seed"] == second[name]["seed"], f"{name}: the two processes differ"
        assert first[name]["seed"][0] != first[name]["next_seed"][0], (
            f"{name}: seed and seed + 1 give the same digest; the digest sees nothing")


def test_single_envs_are_bit_identical_across_processes(digests):
    cases = _single_cases()
    _check_same_and_seed_sensitive(digests, cases)
    for name, case in cases.items():  # to the segment's end (100-150 steps) or max_steps
        lengths = digests[0][name]["seed"][1]
        assert len(lengths) == 2, (name, lengths)
        assert all(100 <= n <= 150 or n == case["max_steps"] for n in lengths), (name, lengths)


def test_vector_envs_are_bit_identical_across_processes(digests):
    cases = _vector_cases()
    _check_same_and_seed_sensitive(digests, cases)
    for name, case in cases.items():  # every env's first episode (<= 31 steps) ended
        assert digests[0][name]["seed"][1] >= case["num_envs"], (name, digests[0][name])


TIMING_FIELDS = ("wall_s",)  # run time of each episode (agents/harness.py): not data


def _without_timing(value):
    if isinstance(value, dict):
        return {k: _without_timing(v) for k, v in value.items() if k not in TIMING_FIELDS}
    if isinstance(value, list):
        return [_without_timing(v) for v in value]
    return value


def test_evaluate_json_is_identical_across_processes(tmp_path):
    udds = load_cycle("udds").segment(0.0, 150.0)
    cycle_from_arrays(udds.time_s, udds.speed_mps, grade=udds.grade).to_csv(
        tmp_path / "short.csv")
    argv = [sys.executable, "-c", "import sys; from evgym.cli import main; sys.exit(main())",
            "evaluate", "--vehicle", "bolt2", "--agents", "best-gear,max-regen",
            "--cycles", "short.csv", "--seeds", "2", "--json"]
    first, second = (json.loads(out) for out in _twice(argv, tmp_path, timeout=300))
    assert len(first["results"]) == 2
    for result in first["results"]:
        assert "wall_s" in result  # the excluded field exists; a rename must update this test
        assert result["distance_km"] > 0.5
    assert _without_timing(first) == _without_timing(second)
    # bit-identical: floats compared exactly, not within a tolerance
    a = np.array([r["battery_kwh"] for r in first["results"]])
    b = np.array([r["battery_kwh"] for r in second["results"]])
    assert a.tobytes() == b.tobytes()


def test_the_two_processes_have_different_hash_order():
    code = "print(hash('evgym'), list({'a', 'b', 'c', 'd', 'e', 'f'}))"
    first, second = _twice([sys.executable, "-c", code], None, timeout=60)
    assert first != second
