"""Spike: which compiler for evgym's physics? numba (scalar kernels + batch loop) vs
JAX (jit + vmap), on the BEV step (the Bolt, one batched ``bev_step``).

Run from the repository root (JAX is not a dependency: install it to compare,
``pip install jax jaxlib``; without it the JAX rows say so)::

    python benchmarks/compiler_spike.py           # about a minute
    python benchmarks/compiler_spike.py --quick   # fewer repeats

It prints one table, each figure measured in this run, beside CartPole-v1 in the
same process as a yardstick for the machine's speed and load:

- single step (us): one vehicle's step, the compiled call alone (inputs already in
  the compiler's arrays; numba: the batch kernel at B = 1, JAX: the jitted
  function at B = 1 with ``block_until_ready``), median of repeats;
- batch 1024 (vehicle-steps/s): the same call at B = 1024;
- first call (s): a fresh process with an empty compilation cache, from the start
  of the interpreter to the first step's result (imports and compilation);
- cached start (s): the same with the cache the first call left (numba
  ``cache=True``; JAX's persistent compilation cache);
- install (MB): ``du`` of the installed packages each needs beyond numpy
  (numba + llvmlite; jax + jaxlib + ml_dtypes + opt_einsum);
- max rel diff: the candidate's batch-1024 results against the numba kernel's
  (which equals the former numpy step bitwise, see docs/design.md).

The JAX version below is the same physics as :func:`evgym.vehicles.bev.bev_step_row`
written with ``jnp`` (branches as ``where``, the Newton loop always run); it reads
the same packed parameter rows. It exists only for this comparison.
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

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


# ----------------------------------------------------------------- inputs

def step_inputs(batch: int, seed: int = 0) -> dict:
    """A random but physical batch of Bolt steps (speeds, accelerations, SOC, temps)."""
    rng = np.random.default_rng(seed)
    v0 = rng.uniform(0.0, 35.0, batch)
    v1 = np.clip(v0 + rng.uniform(-3.0, 2.5, batch), 0.0, None)
    return {
        "v0": v0, "v1": v1, "grade": rng.uniform(-0.05, 0.05, batch),
        "amb": rng.uniform(-10.0, 35.0, batch), "soc": rng.uniform(0.1, 0.97, batch),
        "rc1": rng.uniform(-2.0, 2.0, batch), "rc2": rng.uniform(-2.0, 2.0, batch),
        "temp": rng.uniform(-5.0, 40.0, batch), "gear": np.zeros(batch, dtype=np.int64),
        "tig": rng.uniform(0.0, 50.0, batch), "req": np.zeros(batch, dtype=np.int64),
        "frac": rng.uniform(0.0, 1.0, batch),
    }


# ----------------------------------------------------------------- numba

def numba_runner(batch: int):
    """(call, outputs) for the compiled BEV batch kernel on ``batch`` Bolt steps."""
    from evgym.vehicles import bev
    from evgym.vehicles.kind import vehicle_params

    kp = bev.kernel_params(vehicle_params("bolt"))
    x = step_inputs(batch)
    out = np.empty((bev._N_OUT, batch))
    st = np.empty((bev._N_STATE, batch))
    g = np.empty(batch, dtype=np.int64)
    fl = np.empty((2, batch), dtype=bool)
    args = (kp.rows, kp.ratios, kp.efficiencies, kp.ocv_soc, kp.ocv_cell_v, kp.rc_soc,
            kp.r_soc_factor, kp.c_soc_factor, x["v0"], x["v1"], x["grade"], x["amb"], False,
            x["v0"], 1.0, x["soc"], x["rc1"], x["rc2"], x["temp"], x["gear"], x["tig"],
            x["req"], x["frac"], out, st, g, fl)
    fn = bev.bev_step_batch

    def call():
        fn(*args)
        return out

    return call


# ----------------------------------------------------------------- JAX

def jax_runner(batch: int):
    """(call) for a jit + vmap JAX version of the same step on ``batch`` Bolt steps."""
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from evgym.physics import battery as B
    from evgym.physics.road_load import GRAVITY_MPS2, KELVIN_OFFSET
    from evgym.vehicles import bev
    from evgym.vehicles.kind import vehicle_params

    kp = bev.kernel_params(vehicle_params("bolt"))
    q = jnp.asarray(kp.rows[0])
    ratios, effs = jnp.asarray(kp.ratios), jnp.asarray(kp.efficiencies)
    ocv_soc, ocv_v = jnp.asarray(kp.ocv_soc), jnp.asarray(kp.ocv_cell_v)
    rc_soc, r_f, c_f = (jnp.asarray(kp.rc_soc), jnp.asarray(kp.r_soc_factor),
                        jnp.asarray(kp.c_soc_factor))
    M, IV, RG, AX, GB, BT = bev._MC, bev._IV, bev._RG, bev._AX, bev._GB, bev._BT
    bp = q[BT:]
    six = np.sqrt(2.0) / np.pi

    def elec_w(w, t, vdc):
        wa = jnp.abs(w)
        iq = jnp.abs(t) / q[M]
        fw = jnp.clip(1.0 - q[M + 1] / jnp.maximum(wa, 1e-9), 0.0, 1.0)
        i = jnp.sqrt(iq * iq + (q[M + 2] * fw) ** 2)
        loss = (3.0 * q[M + 3] * i * i + q[M + 4] * wa + q[M + 5] * wa * wa
                + q[M + 6] * wa ** 3.0
                + jnp.where((wa > 1e-6) | (jnp.abs(t) > 1e-9), q[M + 7], 0.0)) * q[M + 8]
        on = jnp.abs(t) > 1e-9
        iph = jnp.maximum(i, jnp.abs(t * w + loss) / (3.0 * six * jnp.maximum(vdc, 1e-9)))
        inv = jnp.where(on, q[IV] + q[IV + 1] * (vdc / q[IV + 3]) * iph
                        + q[IV + 2] * iph * iph, 0.0)
        loss = jnp.where(on, loss, 0.0)
        return t * w + loss + inv, loss, inv

    def row(v0, v1, grade, amb, soc, rc1, rc2, temp, gear_old, tig, req, frac):
        dt = 1.0
        v = 0.5 * (v0 + v1)
        acc = (v1 - v0) / dt
        mv = v > 1e-6
        mass = q[4] + q[GB]
        a = q[0] * mass / q[4] * (1.0 + q[8] * (q[9] - amb))
        roll = jnp.where(mv, a + q[1] * v, 0.0)
        vair = v + q[10]
        c = jnp.where(q[6] != 0.0, q[2] * ((q[3] + KELVIN_OFFSET) / (amb + KELVIN_OFFSET))
                      ** q[7], q[2])
        aero = jnp.where(mv, c * vair * jnp.abs(vair), 0.0)
        gr = jnp.where(mv, mass * GRAVITY_MPS2 * jnp.sin(jnp.arctan(grade + q[11])), 0.0)
        wheel = (roll + aero + gr + mass * (1.0 + q[5]) * acc) * v
        radius = q[GB + 1]
        ok = jnp.maximum(v0, v1) / radius * ratios <= q[M + 11] * (1.0 + 1e-9)
        reqc = jnp.clip(req, 0, ratios.shape[0] - 1)
        idx = jnp.arange(ratios.shape[0])
        cand = ok & (idx >= reqc)
        gear = jnp.where(ok[reqc], reqc, jnp.where(cand.any(), jnp.argmax(cand),
                                                   ratios.shape[0] - 1))
        r_old, r_new = ratios[gear_old], ratios[gear]
        sync = 0.5 * q[M + 12] * (v0 / radius) ** 2 * (r_new ** 2 - r_old ** 2) / dt
        w = v / radius * r_new
        eta = effs[gear] * (1.0 - q[GB + 2])
        wa = jnp.abs(w)
        tmax = jnp.where(wa <= q[M + 11] * (1.0 + 1e-9),
                         jnp.minimum(q[M + 9], q[M + 10] / jnp.maximum(wa, 1e-9)), 0.0)
        ws = jnp.maximum(w, 1e-9)
        moving = w > 1e-6
        t_trac = jnp.clip(jnp.where(moving, jnp.maximum(wheel, 0.0) / eta / ws, 0.0),
                          -tmax, tmax)
        rf = jnp.clip((v - q[RG]) / jnp.maximum(q[RG + 1] - q[RG], 1e-9), 0.0, 1.0)
        target = (jnp.minimum(wheel, 0.0) * jnp.clip(frac, 0.0, 1.0) * rf
                  * jnp.where(soc < q[RG + 2], 1.0, 0.0))
        t_regen = jnp.maximum(jnp.where(moving, target * eta / ws, 0.0), -tmax)
        s = jnp.clip(soc, 0.0, 1.0)
        vdc = (jnp.interp(s, ocv_soc, ocv_v) + bp[B._OCV_TC] * (temp - bp[B._TREF])) * bp[B._NS]
        arr = jnp.exp(bp[B._THETA] * (1.0 / (temp + KELVIN_OFFSET)
                                      - 1.0 / (bp[B._TREF] + KELVIN_OFFSET)))
        rfac = jnp.interp(s, rc_soc, r_f) * arr * (1.0 + bp[B._RGROW])
        cfac = jnp.interp(s, rc_soc, c_f)
        rs, cs = bp[B._NS] / bp[B._NP], bp[B._NP] / bp[B._NS]
        r0, r1, c1 = bp[B._R0] * rs * rfac, bp[B._R1] * rs * rfac, bp[B._C1] * cs * cfac
        r2, c2 = bp[B._R2] * rs * rfac, bp[B._C2] * cs * cfac
        hy = bp[B._HYST] * bp[B._NS]
        r0s = jnp.maximum(r0, 1e-9)
        e_dis, e_ch = vdc - hy - rc1 - rc2, vdc + hy - rc1 - rc2
        i_dis = jnp.minimum(jnp.minimum(bp[B._IDIS], jnp.maximum(
            (e_dis - bp[B._VMIN] * bp[B._NS]) / r0s, 0.0)), jnp.maximum(e_dis / (2 * r0s), 0.0))
        i_ch = jnp.minimum(bp[B._ICH], jnp.maximum((bp[B._VMAX] * bp[B._NS] - e_ch) / r0s, 0.0))
        i_dis = jnp.minimum(i_dis, jnp.maximum(soc - bp[B._SOC_MIN], 0.0) * bp[B._CAP_C] / dt)
        i_ch = jnp.minimum(i_ch, jnp.maximum(bp[B._SOC_MAX] - soc, 0.0) * bp[B._CAP_C] / dt)
        p_dis = jnp.where(soc > bp[B._SOC_MIN], jnp.maximum(jnp.minimum(
            e_dis * i_dis - r0s * i_dis ** 2, bp[B._PDIS]), 0.0), 0.0)
        p_ch = jnp.where(soc < bp[B._SOC_MAX], jnp.maximum(jnp.minimum(
            e_ch * i_ch + r0s * i_ch ** 2, bp[B._PCH]), 0.0), 0.0)
        heat = jnp.clip(q[AX + 3] * (q[AX + 2] - amb), 0.0, q[AX + 4])
        cool = jnp.clip(q[AX + 6] * (amb - q[AX + 5]), 0.0, q[AX + 7])
        hvac = jnp.where(q[AX + 1] != 0.0, heat + cool, 0.0)
        loads = q[AX] + hvac
        floor = -(p_ch + loads + sync)
        el, _, _ = elec_w(w, t_regen, vdc)
        over = (el < floor) & (t_regen < 0.0)

        def bus(x):
            _, m_, i_ = elec_w(w, -x, vdc)
            return m_ + i_

        x = jnp.minimum(jnp.maximum((-floor + bus(0.0)) / ws, 0.0), -t_regen)
        for _ in range(4):
            res = bus(x) - x * w - floor
            sl = (bus(x + 1e-3) - bus(jnp.maximum(x - 1e-3, 0.0))) / (
                1e-3 + jnp.minimum(x, 1e-3)) - w
            x = jnp.clip(x + jnp.where(sl < -1e-9, -res / jnp.minimum(sl, -1e-9), 0.0), 0.0,
                         -t_regen)
        t_regen = jnp.where(over, -x, t_regen)
        braking = wheel < 0.0
        torque = jnp.where(braking, t_regen, t_trac)
        el, _, _ = elec_w(w, torque, vdc)
        sync_bus = jnp.maximum(sync, -jnp.maximum(p_ch + loads + el, 0.0))
        req_w = el + loads + sync_bus
        ap = jnp.clip(req_w, -p_ch, p_dis)
        e = vdc - hy * jnp.sign(ap) - rc1 - rc2
        cur = 2.0 * ap / (e + jnp.sqrt(jnp.maximum(e * e - 4.0 * r0 * ap, 0.0)))
        vt = e - r0 * cur
        loss = (vdc - vt) * cur

        def adv(vk, r, c):
            d = jnp.exp(-dt / jnp.maximum(r * c, 1e-12))
            return vk * d + r * cur * (1.0 - d)

        q_out = (bp[B._HCONV] * bp[B._AREA] * (temp - amb) + bp[B._EPS] * B.STEFAN_BOLTZMANN
                 * bp[B._AREA] * ((temp + KELVIN_OFFSET) ** 4.0 - (amb + KELVIN_OFFSET) ** 4.0))
        return jnp.stack([ap, cur, vt, soc - cur * dt / bp[B._CAP_C], adv(rc1, r1, c1),
                          adv(rc2, r2, c2), temp + dt * (loss - q_out) / bp[B._HEAT_C],
                          torque, hvac])

    step = jax.jit(jax.vmap(row))
    x = step_inputs(batch)
    args = [jnp.asarray(x[k]) for k in ("v0", "v1", "grade", "amb", "soc", "rc1", "rc2",
                                        "temp", "gear", "tig", "req", "frac")]

    def call():
        return step(*args).block_until_ready()

    return call


# which numba outputs the JAX rows are: battery power, current, voltage, next SOC,
# (V1, V2 are not in the numba float outputs), next temperature, torque, hvac
_JAX_VS_NUMBA = {0: 15, 1: 16, 2: 17, 3: 20, 6: 21, 7: 10, 8: 14}


# ----------------------------------------------------------------- timing helpers

def per_call_s(call, min_time: float, repeats: int) -> float:
    """Median over ``repeats`` of the mean time of one call, each repeat >= min_time."""
    call()
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            call()
        el = time.perf_counter() - t0
        if el >= min_time:
            break
        n *= 4
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            call()
        times.append((time.perf_counter() - t0) / n)
    return float(np.median(times))


def cartpole_step_s(n: int) -> float:
    import gymnasium as gym

    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    env.action_space.seed(0)
    t0 = time.perf_counter()
    for _ in range(n):
        _, _, te, tr, _ = env.step(env.action_space.sample())
        if te or tr:
            env.reset()
    return (time.perf_counter() - t0) / n


def du_mb(modules: list[str]) -> float | None:
    import importlib.util

    total = 0
    for name in modules:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            return None
        folder = Path(spec.origin).parent
        out = subprocess.run(["du", "-sk", str(folder)], capture_output=True, text=True)
        total += int(out.stdout.split()[0])
    return total / 1024.0


def child_start_s(which: str, cache: str) -> float:
    """Wall time of a fresh interpreter that imports, compiles (or loads) and steps once."""
    env = dict(os.environ)
    if which == "numba":
        env["NUMBA_CACHE_DIR"] = cache
    code = ("import time, sys; t0 = time.perf_counter(); "
            f"sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            "import compiler_spike as s; "
            f"s.{which}_runner(1)(); "
            "print(time.perf_counter() - t0)")
    if which == "jax":
        code = ("import jax; jax.config.update('jax_compilation_cache_dir', "
                f"{cache!r}); jax.config.update('jax_persistent_cache_min_compile_time_secs', 0); "
                "jax.config.update('jax_persistent_cache_min_entry_size_bytes', -1); " + code)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=ROOT)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    reps, min_t = (3, 0.05) if args.quick else (7, 0.2)
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, {os.cpu_count()} CPUs")
    cp = cartpole_step_s(20_000 if args.quick else 100_000)
    print(f"CartPole-v1 (gymnasium.make) step: {cp * 1e6:.1f} us")
    rows = []
    ref = numba_runner(1024)().copy()
    for name, runner, pkgs in (("numba", numba_runner, ["numba", "llvmlite"]),
                               ("jax", jax_runner, ["jax", "jaxlib", "ml_dtypes",
                                                    "opt_einsum"])):
        row = {"candidate": name}
        try:
            one = runner(1)
            big = runner(1024)
        except ImportError as exc:
            print(f"{name}: skipped ({exc})")
            continue
        row["single_us"] = per_call_s(one, min_t, reps) * 1e6
        row["single_vs_cartpole"] = row["single_us"] * 1e-6 / cp
        row["batch1024_steps_per_s"] = 1024 / per_call_s(big, min_t, reps)
        res = np.asarray(big())
        if name == "jax":
            res = res.T  # vmap stacks the outputs last
        if name == "numba":
            row["max_rel_diff"] = 0.0
        else:
            d = [np.max(np.abs(res[j] - ref[k]) / np.maximum(np.abs(ref[k]), 1e-9))
                 for j, k in _JAX_VS_NUMBA.items()]
            row["max_rel_diff"] = float(max(d))
        with tempfile.TemporaryDirectory() as cache:
            row["first_call_s"] = child_start_s(name, cache)
            row["cached_start_s"] = min(child_start_s(name, cache) for _ in range(2))
        row["install_mb"] = du_mb(pkgs)
        rows.append(row)
    print()
    head = ("candidate", "single step us", "x CartPole", "batch 1024 steps/s", "first call s",
            "cached start s", "install MB", "max rel diff")
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for r in rows:
        print(f"{r['candidate']} | {r['single_us']:.2f} | {r['single_vs_cartpole']:.2f} | "
              f"{r['batch1024_steps_per_s']:.3g} | {r['first_call_s']:.1f} | "
              f"{r['cached_start_s']:.2f} | {r['install_mb']:.0f} | {r['max_rel_diff']:.1e}")
    if args.json:
        Path(args.json).write_text(json.dumps({"cartpole_step_s": cp, "load": load,
                                               "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
