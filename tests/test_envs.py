"""Tests for evgym.envs: the shipped conformance suite over every registered id and
action mode, plus env-specific behaviour (errors, reward terms, episode ends,
render, seeding, vector autoreset)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import evgym  # noqa: F401  (registers the ids)
from evgym.cycles import cycle_from_arrays
from evgym.envs import (
    ENV_IDS,
    Bolt2SpeedEnv,
    Bolt2SpeedVectorEnv,
    BoltBEVEnv,
    BoltBEVVectorEnv,
    register_envs,
)
from evgym.envs.bev_env import ENERGY_UNIT_J
from evgym.testing import (
    check_determinism,
    check_gymnasium,
    check_pickle,
    check_sb3,
    check_vector_matches_single,
    env_variants,
    registered_ids,
)

# Short episodes keep the suite fast: UDDS segments of 30..120 s.
FAST = {"cycles": ["udds"], "random_segment": True, "min_segment_s": 30.0,
        "max_segment_s": 120.0}
BEV_IDS = ("evgym/BoltBEV-v0", "evgym/Bolt2Speed-v0")  # the Volt has tests/test_volt_env.py
VARIANTS = [(env_id, kw) for env_id, kw in env_variants(**FAST) if env_id in BEV_IDS]
VARIANT_IDS = [f"{env_id.split('/')[1]}-{kw['action_mode']}" for env_id, kw in VARIANTS]


def _rollout(env, seed, n, action=None):
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    steps = []
    for _ in range(n):
        a = env.action_space.sample() if action is None else action
        step = env.step(a)
        steps.append(step)
        if step[2] or step[3]:
            break
    return obs, info, steps


# --------------------------------------------------------------------------- registration


def test_registered_ids_and_variants():
    assert set(ENV_IDS) <= set(registered_ids())
    modes = {(env_id, kw["action_mode"]) for env_id, kw in VARIANTS}
    assert modes == {("evgym/BoltBEV-v0", "regen"), ("evgym/Bolt2Speed-v0", "gear"),
                     ("evgym/Bolt2Speed-v0", "regen"), ("evgym/Bolt2Speed-v0", "gear+regen")}


def test_registration_is_idempotent():
    before = {i: gym.spec(i) for i in ENV_IDS}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # re-registering would warn "Overriding environment"
        register_envs()
        register_envs()
    for env_id, spec in before.items():
        assert gym.spec(env_id) is spec
        assert spec.max_episode_steps is None
        assert spec.vector_entry_point is not None


def test_make_and_make_vec():
    env = gym.make("evgym/BoltBEV-v0")
    assert isinstance(env.unwrapped, BoltBEVEnv)
    assert env.action_space == gym.spaces.Box(0.0, 1.0, (1,), np.float32)
    env.close()
    venv = gym.make_vec("evgym/Bolt2Speed-v0", num_envs=8,
                        vectorization_mode="vector_entry_point")
    assert isinstance(venv, Bolt2SpeedVectorEnv)
    assert venv.num_envs == 8
    assert venv.single_action_space == gym.spaces.Discrete(2)
    assert venv.action_space == gym.spaces.MultiDiscrete([2] * 8)
    assert venv.observation_space.shape == (8,) + venv.single_observation_space.shape
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, info = venv.reset(seed=0)
    assert obs.shape == venv.observation_space.shape and obs.dtype == np.float32
    assert info["soc"].shape == (8,) and info["_soc"].all()
    venv.close()
    venv = gym.make_vec("evgym/BoltBEV-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert isinstance(venv, BoltBEVVectorEnv)
    venv.close()


# --------------------------------------------------------------------------- conformance


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=VARIANT_IDS)
def test_gymnasium_check_env(env_id, kwargs):
    check_gymnasium(env_id, **kwargs)


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=VARIANT_IDS)
def test_sb3_check_env(env_id, kwargs):
    pytest.importorskip("stable_baselines3")
    check_sb3(env_id, **kwargs)


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=VARIANT_IDS)
def test_determinism(env_id, kwargs):
    check_determinism(env_id, seed=3, n_steps=300,
                      **{**kwargs, "init_soc": (0.3, 0.9), "ambient_c": (-10.0, 35.0)})


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=VARIANT_IDS)
def test_pickle_round_trip(env_id, kwargs):
    check_pickle(env_id, seed=5, n_steps=100, **kwargs)


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=VARIANT_IDS)
def test_vector_matches_single(env_id, kwargs):
    # 30..120 s segments over 250 steps: every env autoresets at least twice.
    check_vector_matches_single(env_id, num_envs=4, seed=11, n_steps=250,
                                **{**kwargs, "cycles": ["udds", "us06"],
                                   "init_soc": (0.5, 0.95)})


def test_vector_matches_single_through_battery_empty():
    # Start just above soc_min (0.05) on US06: episodes terminate, then autoreset.
    kwargs = {"cycles": ["us06"], "random_segment": True, "min_segment_s": 100.0,
              "init_soc": (0.0502, 0.0508), "action_mode": "regen"}
    check_vector_matches_single("evgym/Bolt2Speed-v0", num_envs=3, seed=2, n_steps=120,
                                **kwargs)


def test_conformance_failure_names_the_difference(monkeypatch):
    # A vector env that seeds env i with seed + i + 1 must be caught, with a hint.
    from evgym.envs import bev_vector

    def wrong(self, seed):
        return [None if seed is None else seed + i + 1 for i in range(self.num_envs)]

    monkeypatch.setattr(bev_vector._BEVVectorEnv, "_seeds", wrong)
    with pytest.raises(AssertionError, match=r"env 0 differs .* step 0: observation.*seed"):
        check_vector_matches_single("evgym/BoltBEV-v0", num_envs=2, n_steps=5, **FAST)


class _UserEnv(gym.Env):
    """A user's env for the conformance suite: observation x in [0, 1], one step per
    action; ``escape_at`` makes x leave its space from that step on."""

    observation_space = gym.spaces.Box(0.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, escape_at=None):
        self.escape_at = escape_at

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.5], np.float32), {}

    def step(self, action):
        self.t += 1
        x = 2.0 if self.escape_at is not None and self.t >= self.escape_at else 0.5
        return np.array([x], np.float32), 0.0, False, self.t >= 50, {}


@pytest.fixture
def user_env_ids():
    ids = {"ok": "user/Fine-v0", "escapes": "user/Escapes-v0"}
    gym.register(ids["ok"], entry_point=_UserEnv)
    gym.register(ids["escapes"], entry_point=_UserEnv, kwargs={"escape_at": 20})
    yield ids
    for i in ids.values():
        gym.registry.pop(i, None)


def test_conformance_suite_on_user_envs(user_env_ids):
    from evgym.testing import check_all, check_determinism

    check_all(user_env_ids["ok"], sb3=False, vector=False)  # no vector entry point: skipped
    with pytest.raises(AssertionError, match="no vector_entry_point is registered"):
        check_vector_matches_single(user_env_ids["ok"], num_envs=2, n_steps=5)
    with pytest.raises(AssertionError, match=r"observation at transition 20 .* not in the "
                                             r"observation space: feature 0 = 2\.0 outside"):
        check_determinism(user_env_ids["escapes"], n_steps=40)


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=VARIANT_IDS)
def test_bad_action_raises(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    space = env.action_space
    if isinstance(space, gym.spaces.Discrete):
        bad = [2, -1, 0.5, np.nan, np.array([1])]
    else:
        shape = space.shape
        bad = [np.full(shape, 1.5, np.float32), np.full(shape, -1.5, np.float32),
               np.full(shape, np.nan, np.float32), np.zeros(shape[0] + 1, np.float32)]
    for action in bad:
        with pytest.raises(ValueError, match=r"action .* is not in the action space") as exc:
            env.step(action)
        assert str(space) in str(exc.value)
    # A valid action still works after the errors, and the caller's array is untouched.
    action = space.sample()
    before = np.copy(action)
    env.step(action)
    np.testing.assert_array_equal(action, before)
    env.close()


@pytest.mark.parametrize("space", [
    gym.spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32),
    gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32),
    gym.spaces.Box(np.array([-np.inf, 0.0]), np.array([np.inf, 5.0]), dtype=np.float64),
])
def test_single_box_action_check_agrees_with_the_batch_check(space):
    """One Box action is checked on Python floats; the result (or the error) is the
    batch check's of the same action as a batch of one."""
    from evgym.envs.core import check_action, check_batch_actions

    n = space.shape[0]
    specials = [0.0, -0.0, 1.0, -1.0, 1.0000001, 5.0, 0.5, np.nan, np.inf, -np.inf, 1e300]
    rng = np.random.default_rng(0)
    with np.errstate(over="ignore"):  # 1e300 as float32 is inf, as meant
        cases = [np.array(rng.choice(specials, n), dtype=dt)
                 for dt in (np.float32, np.float64) for _ in range(60)]
    cases += [np.ones(n, dtype=np.int64), np.zeros(n, dtype=bool), np.ones(n + 1)]
    for action in cases:
        try:
            want = check_batch_actions(space, action[None], 1)[0]
        except ValueError:
            with pytest.raises(ValueError, match="is not in the action space"):
                check_action(space, action)
            continue
        got = check_action(space, action)
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, want)


def test_nan_action_message():
    env = gym.make("evgym/BoltBEV-v0", **FAST)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan], np.float32))


def test_vector_bad_action_names_env():
    venv = gym.make_vec("evgym/BoltBEV-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        **FAST)
    venv.reset(seed=0)
    actions = np.array([[0.5], [1.2], [0.1]], np.float32)
    with pytest.raises(ValueError, match=r"\(env 1\).*outside the bounds"):
        venv.step(actions)
    with pytest.raises(ValueError, match="expected shape"):
        venv.step(np.zeros((2, 1), np.float32))


@pytest.mark.parametrize("cls", [BoltBEVEnv, Bolt2SpeedEnv, Bolt2SpeedVectorEnv])
def test_unknown_action_mode_raises(cls):
    with pytest.raises(ValueError, match=r"action_mode must be one of \[.*\], got 'nope'"):
        cls(action_mode="nope")


def test_boltbev_has_only_regen_mode():
    with pytest.raises(ValueError, match=r"action_mode must be one of \['regen'\]"):
        gym.make("evgym/BoltBEV-v0", action_mode="gear")


def test_gear_mode_needs_gears():
    with pytest.raises(ValueError, match="needs a vehicle with 2 or more gears"):
        Bolt2SpeedEnv(vehicle="bolt", action_mode="gear")


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"render_mode": "human"}, "render_mode must be one of"),
    ({"init_soc": 0.02}, "init_soc must lie above"),
    ({"init_soc": (0.9, 0.5)}, "low <= high"),
    ({"ambient_c": 300.0}, "ambient_c must lie within"),
    ({"cycles": []}, "at least one cycle"),
    ({"cycles": ["udsd"]}, "did you mean 'udds'"),
    ({"preview_s": -1.0}, "preview_s"),
    ({"route_preview_s": 60.0}, "route_preview_s must be a list"),
    ({"route_preview_s": [60.0, 0.0]}, "route_preview_s entry must be a positive"),
    ({"route_preview_s": [60.0, 60.0]}, "repeated horizons"),
    ({"route_preview_s": [0.2]}, "shorter than one step"),
    ({"shift_penalty": -1.0}, "shift_penalty"),
    ({"min_segment_s": 100.0, "max_segment_s": 50.0}, "max_segment_s must be >="),
    # booleans are not numbers; a sub-step preview is an error, not silently none
    ({"init_soc": True}, "init_soc must be a number or a"),
    ({"ambient_c": True}, "ambient_c must be a number or a"),
    ({"dt_s": True}, "dt_s must be a positive"),
    ({"route_preview_s": [True]}, "route_preview_s entry must be a positive"),
    ({"shift_penalty": True}, "shift_penalty must be a non-negative"),
    ({"preview_s": 0.4}, "preview_s 0.4 is shorter than one step"),
])
def test_bad_constructor_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Bolt2SpeedEnv(**kwargs)


def test_step_before_reset_and_after_end():
    env = BoltBEVEnv(cycles=["udds"])
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([1.0], np.float32))
    ramp = cycle_from_arrays(np.arange(6.0), [0.0, 1.0, 2.0, 3.0, 4.0, 5.0], name="ramp")
    env = BoltBEVEnv(cycles=[ramp])
    env.reset(seed=0)
    ends = [env.step(np.array([1.0], np.float32))[3] for _ in range(5)]
    assert ends == [False, False, False, False, True]
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.array([1.0], np.float32))


def test_last_step_physics_is_a_read_only_copy_of_the_step():
    """The core's hook returns the last step's physics records without changing them."""
    env = Bolt2SpeedVectorEnv(num_envs=3, action_mode="gear+regen", **FAST)
    core = env.core
    assert core.last_step_physics() is None  # no step yet
    env.reset(seed=3)
    action = np.array([[-1.0, 1.0], [1.0, 0.0], [0.5, -1.0]], dtype=np.float32)
    _, reward, _, _, info = env.step(action)
    demand, controls, result = core.last_step_physics()
    assert demand.dt_s == core.dt_s
    np.testing.assert_array_equal(controls.gear, info["gear_requested"])
    np.testing.assert_array_equal(result.batt_power_w, info["batt_power_w"])
    np.testing.assert_array_equal(result.mot_torque_nm, info["mot_torque_nm"])
    np.testing.assert_array_equal(result.soc, info["soc"])
    with pytest.raises(ValueError, match="read-only"):
        result.batt_power_w[0] = 0.0
    # the copies are the caller's: the core's own record is not the array handed out
    assert not np.shares_memory(result.batt_power_w, core._last_physics[2].batt_power_w)
    # calling the hook changes nothing: the same run without it gives the same rewards
    other = Bolt2SpeedVectorEnv(num_envs=3, action_mode="gear+regen", **FAST)
    other.reset(seed=3)
    _, reward_other, _, _, _ = other.step(action)
    np.testing.assert_array_equal(reward, reward_other)
    np.testing.assert_array_equal(env.step(action)[1], other.step(action)[1])


def test_unknown_reset_option():
    env = Bolt2SpeedEnv(cycles=["udds", "hwfet"])
    with pytest.raises(ValueError, match="unknown reset option 'cylce'; did you mean 'cycle'"):
        env.reset(options={"cylce": "udds"})
    with pytest.raises(ValueError, match="not in this env's cycle set"):
        env.reset(options={"cycle": "us06"})
    _, info = env.reset(seed=0, options={"cycle": "hwfet", "init_soc": 0.6, "ambient_c": -5.0})
    assert info["cycle"] == "hwfet" and info["soc"] == 0.6 and info["ambient_c"] == -5.0
    assert info["batt_temp_c"] == -5.0  # the battery starts at ambient


# --------------------------------------------------------------------------- reward, info


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=VARIANT_IDS)
def test_info_reward_terms_sum_to_reward(env_id, kwargs):
    env = gym.make(env_id, **{**kwargs, "cycles": ["us06"], "shift_penalty": 0.3})
    _, _, steps = _rollout(env, 1, 150)
    regen_seen = False
    for _obs, reward, _term, _trunc, info in steps:
        terms = info["rewards"]
        assert set(terms) == {"energy", "shift", "unmet"}
        assert sum(terms.values()) == pytest.approx(reward, rel=1e-12, abs=1e-12)
        assert terms["energy"] == pytest.approx(-info["batt_energy_j"] / ENERGY_UNIT_J)
        assert info["batt_energy_j"] == pytest.approx(info["batt_power_w"] * 1.0)
        assert terms["shift"] == (-0.3 if info["shifted"] else 0.0)
        assert terms["unmet"] <= 0.0 and info["unmet_power_w"] >= 0.0
        for key in ("speed_mps", "soc", "gear", "batt_power_w", "unmet_power_w", "time_s"):
            assert key in info
        regen_seen |= terms["energy"] > 0.0
    assert regen_seen, "braking on US06 should regenerate (positive energy reward)"
    env.close()


def test_unmet_penalty_counts_unmet_energy():
    # A step no machine can deliver: 0 -> 30 m/s in one second.
    jump = cycle_from_arrays(np.arange(4.0), [0.0, 30.0, 30.0, 30.0], name="jump")
    env = BoltBEVEnv(cycles=[jump], unmet_penalty=2.0)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.array([1.0], np.float32))
    assert info["unmet_energy_j"] > 0.0
    assert info["rewards"]["unmet"] == pytest.approx(-2.0 * info["unmet_energy_j"] / 1e4)


def test_gear_regen_mapping():
    env = Bolt2SpeedEnv(action_mode="gear+regen", cycles=["hwfet"])
    env.reset(seed=0)
    for a0, gear in ((-1.0, 0), (-0.01, 0), (0.0, 1), (1.0, 1)):
        _, _, _, _, info = env.step(np.array([a0, 0.0], np.float32))
        assert info["gear_requested"] == gear
        assert info["regen_fraction"] == pytest.approx(0.5)
    _, _, _, _, info = env.step(np.array([0.5, -1.0], np.float32))
    assert info["regen_fraction"] == 0.0


def test_observation_layout_and_bounds():
    env = Bolt2SpeedEnv(cycles=["us06"], preview_s=5)
    names = env.observation_names
    assert names[:9] == ["speed", "accel", "wheel_power", "soc", "batt_temp", "gear_0",
                         "gear_1", "time_in_gear", "ambient"]
    assert names[9:] == [f"preview_speed_{j}" for j in range(1, 6)]
    assert env.observation_space.shape == (len(names),)
    assert np.all(np.isfinite(env.observation_space.low))
    assert np.all(np.isfinite(env.observation_space.high))
    obs, info = env.reset(seed=0)
    assert obs[names.index("soc")] == pytest.approx(0.9)
    for _ in range(300):
        obs, _, term, trunc, info = env.step(env.action_space.sample())
        assert obs in env.observation_space
        assert obs[0] == pytest.approx(info["speed_mps"] / 40.0, rel=1e-6)
        assert obs[names.index("gear_0") + info["gear"]] == 1.0


def test_route_preview_means_and_time_to_go():
    """Mean speed over each horizon ahead (0 past the episode's end) and the time to go,
    against slices of the cycle, in the single env and in the vector env."""
    speed = np.concatenate([np.linspace(0.0, 20.0, 40), np.full(40, 20.0),
                            np.linspace(20.0, 0.0, 21)])
    trip = cycle_from_arrays(np.arange(speed.size, dtype=float), speed, name="trip")
    env = BoltBEVEnv(cycles=[trip], route_preview_s=[10, 30])
    names = env.observation_names
    assert names[-3:] == ["mean_speed_next_10s", "mean_speed_next_30s", "time_to_go"]
    assert env.observation_space.shape == (len(names),)
    vec = BoltBEVVectorEnv(2, cycles=[trip], route_preview_s=[10, 30])
    obs, _ = env.reset(seed=0)
    vobs, _ = vec.reset(seed=0)
    end = speed.size - 1
    for k in range(end):
        for m, name in ((10, "mean_speed_next_10s"), (30, "mean_speed_next_30s")):
            ahead = speed[k + 1:k + 1 + m]  # what is left of the trip, then standing
            assert obs[names.index(name)] == pytest.approx(ahead.sum() / m / 40.0, abs=1e-6)
        assert obs[-1] == pytest.approx(min((end - k) / 30.0, 1.0), abs=1e-6)
        np.testing.assert_array_equal(vobs[0], obs)
        np.testing.assert_array_equal(vobs[1], obs)
        obs, _, term, trunc, _ = env.step(np.array([1.0], np.float32))
        vobs, *_ = vec.step(np.ones((2, 1), np.float32))
        assert not term and trunc == (k == end - 1)
    assert obs[-1] == 0.0 and obs[-3] == 0.0  # the final observation: the trip is over
    assert "time_to_go" not in BoltBEVEnv(cycles=[trip]).observation_names
    as_array = BoltBEVEnv(cycles=[trip], route_preview_s=np.array([10.0, 30.0]))
    assert as_array.observation_names == names


def test_battery_empty_terminates():
    env = BoltBEVEnv(cycles=["us06"], init_soc=0.0502)
    env.reset(seed=0)
    for _ in range(600):
        _, _, term, trunc, info = env.step(np.array([1.0], np.float32))
        if term or trunc:
            break
    assert term and not trunc
    assert info["soc"] <= env.core.soc_min


# --------------------------------------------------------------------------- seeding


def test_reset_seed_reproducible():
    kwargs = {**FAST, "cycles": ["udds", "hwfet", "us06"], "init_soc": (0.4, 0.9),
              "ambient_c": (-5.0, 30.0)}
    env = Bolt2SpeedEnv(**kwargs)
    obs1, info1 = env.reset(seed=42)
    obs2, info2 = env.reset(seed=42)
    np.testing.assert_array_equal(obs1, obs2)
    assert info1 == info2
    firsts = {(i["cycle"], i["time_s"], i["soc"]) for i in
              (env.reset(seed=s)[1] for s in range(6))}
    assert len(firsts) == 6  # the seed picks cycle, segment and SOC
    # reset() without a seed continues the seeded generator reproducibly
    env.reset(seed=7)
    a = env.reset()[1]
    env.reset(seed=7)
    b = env.reset()[1]
    assert a == b


# --------------------------------------------------------------------------- vector specifics


def test_vector_autoreset_next_step_and_info_masks():
    ramp = cycle_from_arrays(np.arange(4.0), [0.0, 1.0, 2.0, 3.0], name="ramp")
    venv = BoltBEVVectorEnv(num_envs=2, cycles=[ramp])
    venv.reset(seed=0)
    a = np.ones((2, 1), np.float32)
    for _ in range(2):
        _, _, _, trunc, _ = venv.step(a)
        assert not trunc.any()
    _, reward, term, trunc, info = venv.step(a)
    assert trunc.all() and not term.any()
    assert info["_batt_power_w"].all() and info["rewards"]["_energy"].all()
    obs, reward, term, trunc, info = venv.step(a)  # the autoreset step
    assert not trunc.any() and not term.any()
    np.testing.assert_array_equal(reward, 0.0)
    assert not info["_batt_power_w"].any() and not info["_rewards"].any()
    assert info["_soc"].all() and np.all(info["episode_step"] == 0)
    np.testing.assert_array_equal(info["soc"], 0.9)
    np.testing.assert_array_equal(obs[:, 0], 0.0)


def test_zero_d_arrays_are_numbers():
    env = Bolt2SpeedEnv(init_soc=np.array(0.5), ambient_c=np.array(-5.0), **FAST)
    _, info = env.reset(seed=0, options={"init_soc": np.array(0.6)})
    assert info["soc"] == 0.6 and info["ambient_c"] == -5.0


@pytest.mark.parametrize(("seed", "options"), [
    (1.5, None), ("abc", None), ([1, 2, -3], None), ([1, True, 3], None),
    (7, {"foo": 1}), (7, {"init_soc": True}),
])
def test_vector_reset_refuses_bad_seeds_and_options_changing_nothing(seed, options):
    venv = Bolt2SpeedVectorEnv(num_envs=3, **FAST)
    venv.reset(seed=5)
    draws = [rng.bit_generator.state["state"] for rng in venv.core.rngs]
    with pytest.raises(ValueError, match="seed must be a non-negative int|reset option|"
                                         "init_soc"):
        venv.reset(seed=seed, options=options)
    assert [rng.bit_generator.state["state"] for rng in venv.core.rngs] == draws


def test_single_env_bad_option_keeps_the_seed_state():
    env = Bolt2SpeedEnv(**FAST)
    env.reset(seed=5)
    state = env.np_random.bit_generator.state["state"]
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=9, options={"foo": 1})
    assert env.np_random.bit_generator.state["state"] == state


def test_vector_reset_mask_and_seed_list():
    venv = Bolt2SpeedVectorEnv(num_envs=3, **FAST)
    obs, _ = venv.reset(seed=[5, 6, 7])
    single = Bolt2SpeedEnv(**FAST)
    np.testing.assert_array_equal(single.reset(seed=6)[0], obs[1])
    for _ in range(3):
        venv.step(venv.action_space.sample())
    before = venv.core.episode_step.copy()
    obs, info = venv.reset(options={"reset_mask": np.array([False, True, False])})
    assert info["_soc"].tolist() == [False, True, False]
    assert venv.core.episode_step.tolist() == [before[0], 0, before[2]]


# --------------------------------------------------------------------------- render


@pytest.mark.parametrize("cls", [BoltBEVEnv, Bolt2SpeedEnv])
def test_render_rgb_array(cls):
    env = cls(render_mode="rgb_array", **FAST)
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.shape == (480, 640, 3)
    assert frame.std() > 0  # something was drawn


def test_vector_render_returns_one_frame_per_env():
    venv = Bolt2SpeedVectorEnv(num_envs=2, render_mode="rgb_array", **FAST)
    venv.reset(seed=0)
    venv.step(venv.action_space.sample())
    frames = venv.render()
    assert len(frames) == 2 and all(f.shape == (480, 640, 3) for f in frames)


# --------------------------------------------------------------------------- cycles, time step


def test_cycle_ambient_column_and_resampling():
    t = np.arange(0.0, 21.0)
    cold = cycle_from_arrays(t, np.minimum(t, 10.0), ambient_c=-10.0, name="cold")
    env = BoltBEVEnv(cycles=[cold], preview_s=4.0)
    obs, info = env.reset(seed=0)
    assert info["ambient_c"] == -10.0 and info["batt_temp_c"] == -10.0
    assert obs[env.observation_names.index("ambient")] == pytest.approx(-0.2)
    env = BoltBEVEnv(cycles=[cold], dt_s=0.5, preview_s=4.0)
    assert env.core.dt_s == 0.5 and env.core.preview_steps == 8
    env.reset(seed=0)
    n = 0
    while not any(env.step(np.array([1.0], np.float32))[2:4]):
        n += 1
    assert n + 1 == 40  # 20 s at 0.5 s


def test_nonuniform_cycle_needs_dt():
    odd = cycle_from_arrays([0.0, 1.0, 3.0, 4.0], [0.0, 1.0, 2.0, 0.0], name="odd")
    with pytest.raises(ValueError, match="not uniformly sampled.*dt_s"):
        BoltBEVEnv(cycles=[odd])
    BoltBEVEnv(cycles=[odd], dt_s=1.0).reset(seed=0)


# --------------------------------------------------------------------------- options


def test_env_options_one_object_per_family():
    """The single env, its vector env and gym.make take the fields of one options
    dataclass per family; the signatures are the fields, defaults included."""
    import dataclasses
    import inspect

    from evgym.envs.bev_env import BEVEnvOptions
    from evgym.envs.volt_env import VoltEnvOptions, VoltPHEVEnv
    from evgym.envs.volt_vector import VoltPHEVVectorEnv

    for env_cls, vec_cls, opts in ((BoltBEVEnv, BoltBEVVectorEnv, BEVEnvOptions),
                                   (Bolt2SpeedEnv, Bolt2SpeedVectorEnv, BEVEnvOptions),
                                   (VoltPHEVEnv, VoltPHEVVectorEnv, VoltEnvOptions)):
        fields = {f.name: f.default for f in dataclasses.fields(opts)}
        single = inspect.signature(env_cls).parameters
        vector = inspect.signature(vec_cls).parameters
        assert {k: p.default for k, p in single.items()} == fields
        assert list(vector)[0] == "num_envs"
        assert {k: p.default for k, p in vector.items() if k != "num_envs"} == fields
        assert all(doc for _, _, doc in opts.docs())
    env = gym.make("evgym/VoltPHEV-v0", ambient_c=-5, cold_start=True)
    assert env.unwrapped.options == VoltEnvOptions(ambient_c=-5, cold_start=True)
    assert env.unwrapped.core.ambient_c == (-5.0, -5.0) and env.unwrapped.core.cold_start
    env.close()
    vec = gym.make_vec("evgym/VoltPHEV-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       ambient_c=-5)
    assert vec.unwrapped.options.ambient_c == -5 and vec.unwrapped.core.num_envs == 2
    vec.close()


@pytest.mark.parametrize(("env_id", "kwargs", "match"), [
    ("evgym/VoltPHEV-v0", {"ambiant_c": 5.0}, r"unknown env option 'ambiant_c'; did you mean "
                                               r"'ambient_c'\?"),
    ("evgym/VoltPHEV-v0", {"shift_penalty": 0.1}, r"unknown env option 'shift_penalty'; did "
                                                   r"you mean 'switch_penalty'\?"),
    ("evgym/Bolt2Speed-v0", {"zzzz": 1}, r"unknown env option 'zzzz' \(options: vehicle, "),
    ("evgym/VoltPHEV-v0", {"n_power_levels": 1}, "n_power_levels must be an integer >= 2"),
    ("evgym/VoltPHEV-v0", {"cs_efficiency": 1.5}, r"cs_efficiency must lie in \(0, 1\]"),
    ("evgym/VoltPHEV-v0", {"cold_start": 1}, "cold_start must be True or False"),
    ("evgym/VoltPHEV-v0", {"action_mode": "control", "mode_engine_min_power_w": 5e3},
     "mode_engine_min_power_w sets the built-in engine power of action_mode 'mode' only"),
])
def test_bad_env_options_name_the_option(env_id, kwargs, match):
    from evgym.envs.options import EnvOptionsError
    from evgym.errors import EvgymUserError

    with pytest.raises(ValueError, match=match) as info:
        gym.make(env_id, **kwargs)
    unknown = "unknown env option" in match
    assert isinstance(info.value, EnvOptionsError) == unknown
    assert not unknown or isinstance(info.value, EvgymUserError)


def test_env_options_are_checked_before_the_vehicle_loads():
    """A value check that needs no vehicle runs when the options are built."""
    from evgym.envs.bev_env import BEVEnvOptions
    from evgym.envs.volt_env import VoltEnvOptions

    with pytest.raises(ValueError, match="ambient_c must lie within"):
        VoltEnvOptions(ambient_c=300.0)
    with pytest.raises(ValueError, match="max_segment_s must be >= min_segment_s"):
        BEVEnvOptions(min_segment_s=100.0, max_segment_s=50.0)
    given = [30.0, 60.0]
    opts = BEVEnvOptions(route_preview_s=given)
    assert opts.route_preview_s is given and given == [30.0, 60.0]  # kept as given
    assert opts.core_kwargs()["record_history"] is False
    assert "render_mode" not in opts.core_kwargs()
