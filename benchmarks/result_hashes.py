"""SHA-256 hashes of env rollouts and simulate runs, to hold a change to bitwise-equal
results (issue 23: "results do not move").

Run from the repository root, on two checkouts (or before and after a change), then
compare::

    python benchmarks/result_hashes.py before.json      # about a minute
    python benchmarks/result_hashes.py after.json
    python benchmarks/result_hashes.py --compare before.json after.json

What it hashes: 400 steps of random actions in a single env and 150 vector steps of
300 envs (seeded resets, autoreset) in every action mode of BoltBEV-v0, Bolt2Speed-v0
and VoltPHEV-v0 (observations, rewards, flags and every numeric info entry), and the
traces of five ``simulate`` runs (bolt UDDS max-regen, bolt2 US06 best-gear with a
batch of 4, the Volt on UDDS cold, US06 warm and HWFET charge depleting).
``--compare`` exits 1 and names the entries that differ.
"""


from __future__ import annotations

import hashlib
import json
import sys

import gymnasium as gym
import numpy as np

import evgym  # noqa: F401  (registers the ids)
from evgym.controllers import CONTROLLERS
from evgym.cycles import load_cycle
from evgym.simulate import simulate_bev, simulate_volt
from evgym.vehicles.kind import vehicle_params

ENV_CASES = [("evgym/BoltBEV-v0", "regen"), ("evgym/Bolt2Speed-v0", "regen"),
             ("evgym/Bolt2Speed-v0", "gear"), ("evgym/Bolt2Speed-v0", "gear+regen")]
ENV_CASES += [("evgym/VoltPHEV-v0", m) for m in ("mode", "mode+power", "control", "continuous")]
# (vehicle, cycle, BEV controller, keyword arguments of simulate_bev / simulate_volt)
SIM_RUNS = [("bolt", "udds", "max-regen", {}), ("bolt2", "us06", "best-gear", {"batch": 4}),
            ("volt", "udds", None, {}), ("volt", "us06", None, {"cold_start": False}),
            ("volt", "hwfet", None, {"mode": "cd"})]
VECTOR_ENVS = 300  # above one row thread's minimum for the Volt, below it for the BEVs


def digest(arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(str(a.dtype).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def numeric_info(info: dict) -> list:
    """The numeric entries of an info dict (nested dicts included), in key order."""
    out = []
    for k in sorted(info):
        v = info[k]
        if isinstance(v, dict):
            out += numeric_info(v)
        elif isinstance(v, np.ndarray) and v.dtype != object:
            out.append(v)
        elif isinstance(v, (int, float, bool, np.number)):
            out.append(np.asarray(v))
    return out


def env_hashes(env_id: str, mode: str) -> dict:
    env = gym.make(env_id, action_mode=mode)
    env.action_space.seed(1)
    obs, _ = env.reset(seed=3)
    arrays = [obs]
    for _ in range(400):
        obs, r, te, tr, info = env.step(env.action_space.sample())
        arrays += [obs, np.asarray(r), *numeric_info(info)]
        if te or tr:
            obs, _ = env.reset()
    envs = gym.make_vec(env_id, num_envs=VECTOR_ENVS, vectorization_mode="vector_entry_point",
                        action_mode=mode)
    envs.action_space.seed(2)
    obs, _ = envs.reset(seed=5)
    vec = [obs]
    for _ in range(150):
        obs, r, te, tr, info = envs.step(envs.action_space.sample())
        vec += [obs, r, te, tr, *numeric_info(info)]
    return {f"single {env_id} {mode}": digest(arrays),
            f"vector {env_id} {mode}": digest(vec)}


def simulate_hash(vehicle: str, cycle: str, controller, kwargs: dict) -> str:
    p = vehicle_params(vehicle)
    c = load_cycle(cycle)
    res = (simulate_volt(p, c, **kwargs) if vehicle == "volt"
           else simulate_bev(p, c, CONTROLLERS[controller], **kwargs))
    tr = res.trace
    arrays = [np.asarray(tr[k]) for k in sorted(tr)]
    return digest(a for a in arrays if a.dtype != object)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) == 3 and argv[0] == "--compare":
        a, b = (json.loads(open(f, encoding="utf-8").read()) for f in argv[1:])
        differ = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        for k in differ:
            print(f"differs: {k}: {a.get(k)} vs {b.get(k)}")
        print(f"{len(set(a) | set(b)) - len(differ)} equal, {len(differ)} different")
        return 1 if differ else 0
    if len(argv) != 1:
        print(__doc__)
        return 2
    hashes: dict = {}
    for env_id, mode in ENV_CASES:
        hashes.update(env_hashes(env_id, mode))
        print(env_id, mode, flush=True)
    for vehicle, cycle, controller, kwargs in SIM_RUNS:
        key = f"simulate {vehicle} {cycle} {kwargs}"
        hashes[key] = simulate_hash(vehicle, cycle, controller, kwargs)
        print(key, flush=True)
    with open(argv[0], "w", encoding="utf-8") as fh:
        json.dump(hashes, fh, indent=1)
    print(f"{len(hashes)} hashes written to {argv[0]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
