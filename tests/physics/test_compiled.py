"""The compiled physics (evgym.physics.compiled and the kernels built on it).

- the scalar helpers keep numpy's semantics (interp, NaN-propagating max/min, clip,
  sign);
- the cache stamp of evgym's kernels covers every kernel source file, so a change
  in a callee's file invalidates its callers' cached code;
- parameter rows of batched parameter objects are the rows of their members;
- ``best_gear`` equals pricing every gear with ``bev_step`` and choosing by its rule;
- the BEV core's compiled env step equals the core's hook composition (the
  numpy-level definition of controls, reward, info and observation).
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from evgym.controllers.bev import DEFAULT_HYSTERESIS_W, INFEASIBLE_COST_W, UNMET_WEIGHT, best_gear
from evgym.discrepancy.effects import stack_params
from evgym.envs.bev_env import BEVCore
from evgym.envs.core import EpisodeCore, check_batch_actions
from evgym.physics import compiled
from evgym.physics.compiled import clip, fmax, fmin, interp, sign
from evgym.vehicles import BEVControls, StepDemand, bev_step, load_vehicle
from evgym.vehicles.bev import BEVState, initial_state, kernel_params
from evgym.vehicles.rows import repeat_rows

SPECIAL = [-np.inf, -2.5, -0.0, 0.0, 1e-300, 3.0, np.inf, np.nan]


def _same(a, b) -> bool:
    """Equal as floats, NaN equal to NaN, and the same sign of zero."""
    a, b = float(a), float(b)
    if np.isnan(a) or np.isnan(b):
        return np.isnan(a) and np.isnan(b)
    return a == b and np.signbit(a) == np.signbit(b)


@pytest.mark.parametrize("a", SPECIAL)
@pytest.mark.parametrize("b", SPECIAL)
def test_fmax_fmin_are_numpys(a, b):
    assert _same(fmax(a, b), np.maximum(a, b)) or (a == b == 0.0)  # +-0: either zero
    assert _same(fmin(a, b), np.minimum(a, b)) or (a == b == 0.0)


@pytest.mark.parametrize("x", SPECIAL)
def test_clip_and_sign_are_numpys(x):
    assert _same(clip(x, -1.0, 2.0), np.clip(x, -1.0, 2.0))
    assert _same(sign(x), np.sign(x))


def test_interp_is_numpys():
    rng = np.random.default_rng(3)
    xp = np.cumsum(rng.uniform(0.01, 0.3, 9))
    fp = rng.normal(size=9)
    x = np.concatenate([rng.uniform(xp[0] - 1, xp[-1] + 1, 500), xp, [-np.inf, np.inf]])
    got = np.array([interp(v, xp, fp) for v in x])
    np.testing.assert_array_equal(got, np.interp(x, xp, fp))
    assert np.isnan(interp(np.nan, xp, fp))


def test_kernel_cache_stamp_covers_every_kernel_file(tmp_path):
    (tmp_path / "physics").mkdir()
    (tmp_path / "physics" / "compiled.py").write_text("# the helpers\n")
    kernels = tmp_path / "physics" / "battery.py"
    kernels.write_text("from evgym.physics.compiled import kernel\n")
    other = tmp_path / "cli.py"
    other.write_text("print('no kernels here')\n")
    first = compiled._sources_digest(tmp_path)
    other.write_text("print('changed, still no kernels')\n")
    assert compiled._sources_digest(tmp_path) == first
    kernels.write_text("from evgym.physics.compiled import kernel\nX = 2\n")
    assert compiled._sources_digest(tmp_path) != first


def test_evgym_kernels_use_evgym_cache_stamp():
    from evgym.vehicles.bev import bev_step_batch

    locator = bev_step_batch._cache._impl._locator
    assert isinstance(locator, compiled._EvgymStampMixin)
    assert locator.get_source_stamp() == compiled.kernel_sources_digest()


def test_kernel_params_rows_of_batched_parameters():
    a = load_vehicle("bolt")
    b = copy.deepcopy(a)
    object.__setattr__(b.road, "mass_kg", a.road.mass_kg + 100.0)
    object.__setattr__(b.battery, "capacity_fade", 0.1)
    stacked = stack_params([a, b, a])
    rows = kernel_params(stacked).rows
    assert rows.shape[0] == 3
    np.testing.assert_array_equal(rows[0], kernel_params(a).rows[0])
    np.testing.assert_array_equal(rows[1], kernel_params(b).rows[0])
    np.testing.assert_array_equal(rows[2], kernel_params(a).rows[0])
    bad = copy.copy(stacked)
    object.__setattr__(bad, "road", copy.copy(stacked.road))
    object.__setattr__(bad.road, "a_n", np.array([1.0, 2.0]))  # 2 rows against 3
    with pytest.raises(ValueError, match="disagree on the batch size"):
        kernel_params(bad)


def _random_bolt2_batch(n: int, seed: int):
    p = load_vehicle("bolt2")
    rng = np.random.default_rng(seed)
    v0 = rng.uniform(0.0, 40.0, n)
    v1 = np.clip(v0 + rng.uniform(-3.0, 2.5, n), 0.0, None)
    st = initial_state(p, n, soc=rng.uniform(0.1, 0.97, n), temp_c=rng.uniform(-10, 40, n),
                       gear=rng.integers(0, 2, n))
    st = BEVState(battery=st.battery, gear=st.gear, time_in_gear_s=rng.uniform(0, 30, n))
    d = StepDemand(v0, v1, rng.uniform(-0.06, 0.06, n), rng.uniform(-15, 40, n), 1.0)
    return p, st, d


def test_best_gear_prices_every_gear_with_the_step():
    n = 300
    p, st, d = _random_bolt2_batch(n, seed=5)
    g = p.n_gears
    res, _ = bev_step(p, repeat_rows(st, g), repeat_rows(d, g),
                      BEVControls(gear=np.tile(np.arange(g), n), regen_fraction=np.ones(n * g)))
    # the rotor's synchronisation power is stored, not lost: it is left out
    cost = (res.batt_power_w - res.sync_power_w + UNMET_WEIGHT * res.unmet_power_w).reshape(n, g)
    cost = cost + np.where(res.gear_overridden.reshape(n, g), INFEASIBLE_COST_W, 0.0)
    keep = cost[np.arange(n), st.gear] <= cost.min(axis=1) + DEFAULT_HYSTERESIS_W
    expected = np.where(keep, st.gear, np.argmin(cost, axis=1))
    got = best_gear(p, st, d).gear
    np.testing.assert_array_equal(got, expected)
    assert 0 < got.sum() < n  # both gears chosen somewhere: the test can tell them apart


def test_best_gear_does_not_charge_the_rotor_energy_of_a_shift():
    # The rotor's kinetic energy is given back on the next upshift, so the gear
    # choice must not depend on the rotor's inertia where no battery limit binds
    # (mid SOC, mild temperatures, moderate demands): a rule that charged the
    # synchronisation energy as a loss would downshift less with a heavier rotor.
    n = 400
    p = load_vehicle("bolt2")
    rng = np.random.default_rng(11)
    v0 = rng.uniform(0.0, 20.0, n)
    v1 = np.clip(v0 + rng.uniform(-1.5, 1.5, n), 0.0, None)
    st = initial_state(p, n, soc=0.6, temp_c=25.0, gear=rng.integers(0, 2, n))
    d = StepDemand(v0, v1, np.zeros(n), np.full(n, 20.0), 1.0)
    heavy = dataclasses.replace(p, machine=dataclasses.replace(
        p.machine, rotor_inertia_kgm2=3.0 * p.machine.rotor_inertia_kgm2))
    light = best_gear(p, st, d).gear
    np.testing.assert_array_equal(best_gear(heavy, st, d).gear, light)
    # both gears' shifts occur, with rotor energies far above the 50 W hysteresis
    res, _ = bev_step(heavy, st, d, BEVControls(gear=light, regen_fraction=np.ones(n)))
    shifted = light != st.gear
    assert np.any(shifted & (light == 0)) and np.any(shifted & (light == 1))
    assert np.max(np.abs(res.sync_power_w[shifted])) > 10 * DEFAULT_HYSTERESIS_W


@pytest.mark.parametrize("vehicle,mode", [("bolt", "regen"), ("bolt2", "gear"),
                                          ("bolt2", "regen"), ("bolt2", "gear+regen")])
def test_compiled_env_step_equals_the_hooks(vehicle, mode):
    core = BEVCore(16, vehicle=vehicle, action_mode=mode, cycles=["udds", "us06"],
                   random_segment=True, min_segment_s=20.0, max_segment_s=60.0,
                   ambient_c=(-10.0, 35.0), route_preview_s=(10.0, 30.0))
    for i in range(core.num_envs):
        core.seed(i, 100 + i)
    core.reset_envs(np.arange(core.num_envs))
    space = core.single_action_space
    space.seed(7)
    for _ in range(40):
        ref = copy.deepcopy(core)
        # validated as the envs validate them (Box actions become float64)
        actions = check_batch_actions(space, np.array([space.sample() for _ in
                                                       range(core.num_envs)]), core.num_envs)
        r, term, trunc, terms, info = core.step(actions)
        r0, term0, trunc0, terms0, info0 = EpisodeCore.step(ref, actions)
        np.testing.assert_array_equal(r, r0)
        np.testing.assert_array_equal(term, term0)
        np.testing.assert_array_equal(trunc, trunc0)
        assert list(terms) == list(terms0)
        for k in terms0:
            np.testing.assert_array_equal(terms[k], terms0[k])
        assert set(info) == set(info0)
        for k in info0:
            np.testing.assert_array_equal(info[k], info0[k], err_msg=k)
        np.testing.assert_array_equal(core.observe(), EpisodeCore.observe(ref))
        now, now0 = core.info_now(), EpisodeCore.info_now(ref)
        for k in now0:
            np.testing.assert_array_equal(now[k], now0[k], err_msg=k)
        for part, part0 in zip(core.last_step_physics(), ref.last_step_physics(), strict=True):
            for a, b in zip(part, part0, strict=True):
                if isinstance(a, tuple):
                    for x, y in zip(a, b, strict=True):
                        np.testing.assert_array_equal(x, y)
                elif a is not None:
                    np.testing.assert_array_equal(a, b)
        done = term | trunc
        if done.any():
            core.reset_envs(np.flatnonzero(done))


def test_a_replaced_hook_is_used_by_the_step():
    core = BEVCore(2, vehicle="bolt2", action_mode="gear", cycles=["udds"])
    core.reset_envs([0, 1])
    seen = []
    physics_step = core.physics_step

    def recorded(state, demand, controls):
        out = physics_step(state, demand, controls)
        seen.append(out[0].batt_power_w.copy())
        return out

    core.physics_step = recorded  # on the instance, as agents.harness does
    _, _, _, _, info = core.step(np.array([0, 1]))
    assert len(seen) == 1
    np.testing.assert_array_equal(seen[0], info["batt_power_w"])
    del core.physics_step
    core.step(np.array([0, 1]))
    assert len(seen) == 1  # the compiled step again


# ------------------------------------------------------------------ row threads

def _vector_rollout(env_id: str, action_mode: str, n: int, steps: int):
    import gymnasium as gym

    envs = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        action_mode=action_mode)
    envs.action_space.seed(7)
    obs, _ = envs.reset(seed=11)
    out = [obs]
    for _ in range(steps):
        obs, reward, term, trunc, info = envs.step(envs.action_space.sample())
        out += [obs, reward, term, trunc, info["batt_power_w"], info["soc"]]
    envs.close()
    return out


@pytest.mark.parametrize(("env_id", "action_mode", "n"), [
    ("evgym/Bolt2Speed-v0", "gear+regen", 700),  # 2 chunks of the BEV's 256-row minimum
    ("evgym/VoltPHEV-v0", "mode", 200),  # 3 chunks of the Volt's 64
])
def test_row_threads_give_the_one_thread_results_bitwise(env_id, action_mode, n):
    compiled.set_num_threads(1)
    try:
        one = _vector_rollout(env_id, action_mode, n, 30)
        compiled.set_num_threads(3)
        assert compiled.num_threads() == 3
        three = _vector_rollout(env_id, action_mode, n, 30)
    finally:
        compiled.set_num_threads(None)
    assert len(one) == len(three)
    for a, b in zip(one, three, strict=True):
        np.testing.assert_array_equal(a, b)


def test_run_rows_splits_into_contiguous_chunks_of_at_least_min_rows():
    seen = []

    def record(tag, lo, hi):
        seen.append((tag, lo, hi))

    compiled.set_num_threads(4)
    try:
        compiled.run_rows(record, 1000, "a", min_rows=300)  # 3 chunks: 1000 // 300
        compiled.run_rows(record, 100, "b", min_rows=300)  # too few rows: the caller alone
    finally:
        compiled.set_num_threads(None)
    chunks = sorted(c for c in seen if c[0] == "a")
    assert [c[1:] for c in chunks] == [(0, 333), (333, 666), (666, 1000)]
    assert [c for c in seen if c[0] == "b"] == [("b", 0, 100)]


def test_num_threads_setting_and_its_errors(monkeypatch):
    monkeypatch.setenv("EVGYM_NUM_THREADS", "2")
    assert compiled.num_threads() == 2
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv("EVGYM_NUM_THREADS", bad)
        with pytest.raises(ValueError, match=f"EVGYM_NUM_THREADS must be an integer >= 1, "
                                             f"got '{bad}'"):
            compiled.num_threads()
    compiled.set_num_threads(5)  # the call wins over the environment
    try:
        assert compiled.num_threads() == 5
    finally:
        compiled.set_num_threads(None)
    for bad in (0, 1.5, True, "3"):
        with pytest.raises(ValueError, match="set_num_threads needs an integer >= 1"):
            compiled.set_num_threads(bad)


def test_row_threads_work_in_a_forked_child():
    """A child forked after the pool started gets a pool of its own (its parent's
    threads do not exist there: waiting on them would hang)."""
    import multiprocessing as mp

    if "fork" not in mp.get_all_start_methods():
        pytest.skip("no fork start method on this platform")
    compiled.set_num_threads(2)
    try:
        compiled.run_rows(lambda lo, hi: None, 1024)  # the parent's pool exists now
        ctx = mp.get_context("fork")
        with ctx.Pool(1) as pool:
            result = pool.apply_async(_child_run_rows)
            assert result.get(timeout=60) == [(0, 512), (512, 1024)]
    finally:
        compiled.set_num_threads(None)


def _child_run_rows():
    seen = []
    compiled.run_rows(lambda lo, hi: seen.append((lo, hi)), 1024)
    return sorted(seen)


def _row_sum(a, b):
    return a.sum() + b[0]


def test_kernels_run_without_reference_counting():
    """evgym's kernels compile with numba's ``_nrt=False`` (no atomic reference-count
    updates for the arrays they slice and pass on); the kernels that allocate keep the
    runtime."""
    import numba

    from evgym.envs import bev_kernels, volt_kernels
    from evgym.vehicles import bev as bev_step_module

    for k in (bev_step_module.bev_step_row, bev_kernels._bev_env_step_rows,
              volt_kernels._volt_env_step_rows, compiled.interp):
        assert k.targetoptions.get("_nrt") is False, k
    for k in (bev_kernels.bev_env_step_k, volt_kernels.volt_env_step_k):
        assert "_nrt" not in k.targetoptions, k
    # numba honours the flag: the same code compiled with kernel's options has no
    # reference counting left, with numba's defaults it has
    irs = {}
    for name, opts in (("kernel", dict(compiled.kernel(_row_sum).targetoptions)),
                       ("default", {})):
        opts["cache"] = False
        opts.pop("nopython", None)
        outer = _slicing_pair(numba, opts)
        rows = np.arange(12.0).reshape(3, 4)
        out = np.zeros(3)
        outer(rows, out)
        np.testing.assert_array_equal(out, rows[:, 1:].sum(axis=1) + rows[:, 0])
        irs[name] = "".join(outer.inspect_llvm().values())
    assert "NRT_incref" not in irs["kernel"]
    assert "NRT_incref" in irs["default"]


def _slicing_pair(numba, opts):
    """A kernel that slices rows and passes the views to another, both with ``opts``."""
    inner = numba.njit(**opts)(_row_sum)

    def outer(rows, out):
        for i in range(rows.shape[0]):
            q = rows[i]
            out[i] = inner(q[1:], q)

    return numba.njit(**opts)(outer)
