"""The compiled Volt step (evgym.vehicles.volt.volt_step_batch and its kernels).

- on 256 random rows (every mode, engine on and off, starts, cold and warm
  coolant and catalyst, traction and braking, surplus-limited requests), at two
  step lengths, with shared and with batched (per-row) parameters, the step equals
  the values in tests/data/volt_step/reference.npz bit for bit: recorded by
  tests/data/volt_step/make_reference.py from the numpy implementation the
  compiled step replaced (commit 1a6693f), and re-recorded where the physics
  changed since (its docstring says when and which fields moved);
- a batched parameter object steps each row as its own parameter set does;
- parameter rows of batched parameters are the rows of their members;
- non-finite demands and controls are refused with the input's name.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from evgym.vehicles.loader import load_vehicle
from evgym.vehicles.volt import VOLT_ROW, VoltControls, kernel_params, volt_step, warm_state

DATA = Path(__file__).parent / "data" / "volt_step"
sys.path.insert(0, str(DATA))
import make_reference  # noqa: E402

VOLT = load_vehicle("volt")


def _same_bits(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if a.dtype.kind != "f":
        return a == b
    both_nan = np.isnan(a) & np.isnan(b)
    return both_nan | ((a == b) & (np.signbit(a) == np.signbit(b)))


@pytest.fixture(scope="module")
def outputs():
    return make_reference.outputs(VOLT)


@pytest.fixture(scope="module")
def reference():
    with np.load(DATA / "reference.npz") as ref:
        return {k: ref[k] for k in ref.files}


def test_reference_covers_the_step(reference):
    """The recorded rows reach every mode, starts, limits and the surplus limiter."""
    res = "shared/1.0/res/"
    assert set(np.unique(reference[res + "mode"])) == {0, 1, 2, 3, 4}
    assert reference[res + "engine_started"].any() and reference[res + "engine_on"].any()
    assert reference[res + "limit_hit"].any() and (reference[res + "friction_brake_w"] > 0).any()
    assert (reference[res + "pen_transient_g"] > 0).any()
    assert (reference[res + "pen_cold_start_g"] > 0).any()
    # some requests were lowered by the surplus limiter
    x = make_reference.cases()
    raw, _ = volt_step(VOLT, *make_reference.inputs(x)[:3], limit_surplus=False)
    lowered = raw.engine_power_w - reference[res + "engine_power_w"] > 1.0
    assert lowered.sum() >= 2


def test_compiled_step_equals_the_recorded_numpy_step(outputs, reference):
    assert set(outputs) == set(reference)
    diff = {k: int((~_same_bits(reference[k], np.asarray(outputs[k]))).sum())
            for k in reference
            if reference[k].shape != np.shape(outputs[k]) or not np.all(
                _same_bits(reference[k], np.asarray(outputs[k])))}
    assert not diff, f"fields that differ (count of rows): {diff}"
    for k in reference:
        assert np.asarray(outputs[k]).dtype == reference[k].dtype, k


def test_batched_parameters_step_each_row_as_its_own_set():
    x = make_reference.cases(seed=5)
    stacked = make_reference.batched_params(VOLT)
    res, nxt = make_reference.run(stacked, x)
    per = make_reference.N // make_reference.N_SETS
    for k in range(make_reference.N_SETS):
        rows = slice(k * per, (k + 1) * per)
        one = make_reference.batched_params(VOLT)
        single = dataclasses.replace(
            VOLT, **{g: type(getattr(VOLT, g))(**{
                f.name: (np.asarray(getattr(getattr(one, g), f.name))[k * per].item()
                         if isinstance(getattr(getattr(one, g), f.name), np.ndarray)
                         else getattr(getattr(one, g), f.name))
                for f in dataclasses.fields(getattr(VOLT, g))})
                for g in ("road", "battery", "mga", "penalties", "aux_pump")})
        xs = {name: v[rows] for name, v in x.items()}
        r1, n1 = make_reference.run(single, xs)
        for field in res._fields:
            np.testing.assert_array_equal(getattr(res, field)[rows], getattr(r1, field),
                                          err_msg=field)
        np.testing.assert_array_equal(nxt.battery.soc[rows], n1.battery.soc)


def test_kernel_params_rows_of_batched_parameters():
    stacked = make_reference.batched_params(VOLT)
    kp = kernel_params(stacked)
    assert kp.rows.shape == (make_reference.N, len(VOLT_ROW))
    shared = kernel_params(VOLT).rows
    assert shared.shape == (1, len(VOLT_ROW))
    col = VOLT_ROW.index("road.mass_kg")
    per = make_reference.N // make_reference.N_SETS
    np.testing.assert_array_equal(kp.rows[::per, col],
                                  VOLT.road.mass_kg * (1 + 0.04 * np.arange(4)))
    untouched = [i for i, name in enumerate(VOLT_ROW) if not name.startswith(
        ("road.mass_kg", "battery.capacity_c", "mga.loss_scale", "penalties.transient_scale",
         "aux_pump.switch_spike_w"))]
    np.testing.assert_array_equal(kp.rows[:, untouched],
                                  np.broadcast_to(shared[:, untouched], (kp.rows.shape[0],
                                                                         len(untouched))))


@pytest.mark.parametrize("field", ["engine_power_w", "regen_fraction"])
def test_non_finite_controls_are_refused(field):
    from evgym.vehicles.bev import StepDemand

    state = warm_state(VOLT, 2, soc=0.3)
    controls = VoltControls(mode=np.array([2, 2]), engine_power_w=np.array([1e4, 1e4]),
                            regen_fraction=np.array([1.0, 1.0]))
    controls = controls._replace(**{field: np.array([1.0, np.nan])})
    demand = StepDemand(np.full(2, 10.0), np.full(2, 11.0), np.zeros(2), np.full(2, 20.0), 1.0)
    with pytest.raises(ValueError, match=f"controls.{field} must be finite"):
        volt_step(VOLT, state, demand, controls)


# --------------------------------------------------------------------------- env step

CORE_CASES = [
    ("mode", {"mode_engine_min_power_w": 5e3}),
    ("mode", {"cold_start": True, "init_soc": (0.16, 0.3)}),
    ("mode+power", {"soc_correction": False}),
    ("control", {"cold_start": True}),
    ("continuous", {"switch_penalty": 0.3, "unmet_penalty": 2.0}),
]


def _assert_same(a, b, what):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=what)
    assert np.asarray(a).dtype == np.asarray(b).dtype, what


@pytest.mark.parametrize(("mode", "extra"), CORE_CASES)
def test_compiled_env_step_equals_the_hooks(mode, extra):
    """VoltCore's compiled step gives what the hooks' composition (EpisodeCore.step,
    the numpy definition of controls, reward, info and observation) gives."""
    import copy

    from evgym.envs.core import EpisodeCore, check_batch_actions
    from evgym.envs.volt_env import VoltCore

    kwargs = {"init_soc": (0.16, 0.9), **extra}
    core = VoltCore(8, action_mode=mode, cycles=["udds", "us06"], random_segment=True,
                    min_segment_s=20.0, max_segment_s=60.0, ambient_c=(-10.0, 35.0),
                    route_preview_s=(10.0, 30.0), **kwargs)
    for i in range(core.num_envs):
        core.seed(i, 200 + i)
    core.reset_envs(np.arange(core.num_envs))
    space = core.single_action_space
    space.seed(11)
    for _ in range(40):
        ref = copy.deepcopy(core)
        actions = check_batch_actions(space, np.array([space.sample() for _ in
                                                       range(core.num_envs)]), core.num_envs)
        r, term, trunc, terms, info = core.step(actions)
        r0, term0, trunc0, terms0, info0 = EpisodeCore.step(ref, actions)
        _assert_same(r, r0, "reward")
        _assert_same(term, term0, "terminated")
        _assert_same(trunc, trunc0, "truncated")
        assert list(terms) == list(terms0)
        for k in terms0:
            _assert_same(terms[k], terms0[k], k)
        assert list(info) == list(info0)
        for k in info0:
            _assert_same(info[k], info0[k], k)
        _assert_same(core.observe(), EpisodeCore.observe(ref), "observation")
        now, now0 = core.info_now(), EpisodeCore.info_now(ref)
        for k in now0:
            _assert_same(now[k], now0[k], k)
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
    from evgym.envs.volt_env import VoltCore

    core = VoltCore(2, action_mode="mode+power", cycles=["udds"])
    core.reset_envs([0, 1])
    seen = []
    physics_step = core.physics_step

    def recorded(state, demand, controls):
        out = physics_step(state, demand, controls)
        seen.append(out[0].fuel_g.copy())
        return out

    core.physics_step = recorded  # on the instance, as agents.harness does
    _, _, _, _, info = core.step(np.array([[2, 5], [4, 10]]))
    assert len(seen) == 1
    np.testing.assert_array_equal(seen[0], info["fuel_g"])
    del core.physics_step
    core.step(np.array([[2, 5], [4, 10]]))
    assert len(seen) == 1  # the compiled step again
