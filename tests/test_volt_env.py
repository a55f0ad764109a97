"""Tests for the Volt PHEV env (evgym/VoltPHEV-v0): the shipped conformance suite for
its three action modes on short episodes, plus reward terms, the end-of-episode SOC
correction, action mappings and errors, cold/warm starts, and render."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import evgym  # noqa: F401  (registers the ids)
from evgym.cycles import cycle_from_arrays
from evgym.envs import VoltPHEVEnv, VoltPHEVVectorEnv
from evgym.envs.volt_env import ENERGY_UNIT_J
from evgym.testing import (
    check_determinism,
    check_gymnasium,
    check_pickle,
    check_sb3,
    check_vector_matches_single,
    env_variants,
)
from evgym.vehicles.loader import load_vehicle
from evgym.vehicles.volt import EV1, EV2, FER, HER, LER

ENV_ID = "evgym/VoltPHEV-v0"
MODES = ("mode", "mode+power", "continuous", "control")
# Short episodes: UDDS segments of 60..120 s.
FAST = {"cycles": ["udds"], "random_segment": True, "min_segment_s": 60.0,
        "max_segment_s": 120.0}
# A 40 s trapezoid: accelerate, cruise at 15 m/s, brake.
TRAPEZOID = cycle_from_arrays(
    np.arange(41.0), np.interp(np.arange(41.0), [0, 10, 30, 40], [0, 15, 15, 0]),
    name="trapezoid")


def _episode(env, action, seed=0, **reset_kw):
    env.reset(seed=seed, **reset_kw)
    steps = []
    while True:
        step = env.step(action)
        steps.append(step)
        if step[2] or step[3]:
            return steps


# --------------------------------------------------------------------------- registration


def test_registered_with_vector_entry_point():
    spec = gym.spec(ENV_ID)
    assert spec.max_episode_steps is None and spec.vector_entry_point is not None
    assert isinstance(gym.make(ENV_ID).unwrapped, VoltPHEVEnv)
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv, VoltPHEVVectorEnv)
    assert venv.action_space == gym.spaces.MultiDiscrete([5] * 3)
    venv.close()
    volt = {kw["action_mode"] for env_id, kw in env_variants() if env_id == ENV_ID}
    assert volt == set(MODES)


def test_spaces_and_defaults():
    env = VoltPHEVEnv()
    assert env.action_space == gym.spaces.Discrete(5)
    assert VoltPHEVEnv(action_mode="mode+power").action_space == gym.spaces.MultiDiscrete([5, 11])
    assert VoltPHEVEnv(action_mode="mode+power", n_power_levels=4).action_space == \
        gym.spaces.MultiDiscrete([5, 4])
    assert VoltPHEVEnv(action_mode="continuous").action_space == \
        gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert VoltPHEVEnv(action_mode="control").action_space == gym.spaces.Discrete(35)
    assert VoltPHEVEnv(action_mode="control", n_power_levels=4).action_space == \
        gym.spaces.Discrete(14)
    _, info = env.reset(seed=0)
    assert info["soc"] == pytest.approx(0.17)  # the charge-sustaining target
    assert info["ambient_c"] == 22.0 and info["batt_temp_c"] == 22.0
    assert info["coolant_c"] == 90.0 and info["catalyst_c"] >= 300.0  # warm engine
    assert info["mode"] == EV1 and not info["engine_on"]


# --------------------------------------------------------------------------- conformance


@pytest.mark.parametrize("mode", MODES)
def test_gymnasium_check_env(mode):
    check_gymnasium(ENV_ID, action_mode=mode, **FAST)


@pytest.mark.parametrize("mode", MODES)
def test_sb3_check_env(mode):
    pytest.importorskip("stable_baselines3")
    check_sb3(ENV_ID, action_mode=mode, **FAST)


@pytest.mark.parametrize("mode", MODES)
def test_determinism(mode):
    check_determinism(ENV_ID, seed=3, n_steps=200, action_mode=mode, cold_start=True,
                      **{**FAST, "init_soc": (0.16, 0.5), "ambient_c": (-10.0, 35.0)})


@pytest.mark.parametrize("mode", MODES)
def test_pickle_round_trip(mode):
    check_pickle(ENV_ID, seed=5, n_steps=100, action_mode=mode, **FAST)


@pytest.mark.parametrize("mode", MODES)
def test_vector_matches_single(mode):
    # 60..120 s segments over 200 steps: every env ends (truncates or runs the battery
    # empty) and autoresets at least once.
    check_vector_matches_single(ENV_ID, num_envs=3, seed=11, n_steps=200, action_mode=mode,
                                **{**FAST, "cycles": ["udds", "us06"],
                                   "init_soc": (0.16, 0.4), "ambient_c": (-5.0, 30.0)})


# --------------------------------------------------------------------------- reward, info


@pytest.mark.parametrize("mode", MODES)
def test_reward_terms_sum_to_reward(mode):
    env = gym.make(ENV_ID, action_mode=mode, cycles=["us06"], switch_penalty=0.3)
    env.reset(seed=1)
    env.action_space.seed(1)
    fuel_seen = False
    for _ in range(150):
        _, reward, term, trunc, info = env.step(env.action_space.sample())
        terms = info["rewards"]
        assert list(terms) == ["fuel", "battery", "switch", "unmet", "soc_correction"]
        assert sum(terms.values()) == pytest.approx(reward, rel=1e-12, abs=1e-12)
        assert terms["fuel"] == pytest.approx(-info["fuel_j"] / ENERGY_UNIT_J)
        assert info["fuel_j"] == pytest.approx(info["fuel_g"] * 42.6e3)
        assert terms["battery"] == pytest.approx(-info["batt_energy_j"] / ENERGY_UNIT_J)
        assert terms["switch"] == (-0.3 if info["switched"] else 0.0)
        assert terms["unmet"] == pytest.approx(-10.0 * info["unmet_energy_j"] / ENERGY_UNIT_J)
        assert info["penalty_g"] == pytest.approx(
            info["pen_catalyst_g"] + info["pen_cold_start_g"] + info["pen_cranking_g"]
            + info["pen_transient_g"])
        if info["mode"] >= LER and not info["engine_on"]:
            # a stall: FER ties the engine to the wheels, below its running window
            assert info["mode"] == FER and info["limit_hit"]
        else:
            assert info["engine_on"] == (info["mode"] >= LER)
        assert (info["fuel_g"] > 0.0) == info["engine_on"]
        fuel_seen |= info["fuel_g"] > 0.0
        if term or trunc:
            break
        assert terms["soc_correction"] == 0.0 and info["soc_correction_j"] == 0.0
    assert fuel_seen
    env.close()


def _correction(env, soc_end):
    core = env.unwrapped.core
    deficit_j = (0.17 - soc_end) * core.batt_nominal_energy_j
    # the per-step battery terms already charged the deficit once: 1/0.3 - 1 more
    return -deficit_j * (1.0 / 0.3 - 1.0) / ENERGY_UNIT_J


def test_soc_correction_only_on_last_step_with_its_sign():
    env = VoltPHEVEnv(action_mode="mode+power", cycles=[TRAPEZOID])
    # EV1 all the way: the battery pays, SOC ends below the target -> a cost.
    steps = _episode(env, np.array([EV1, 0]))
    assert len(steps) == 40 and steps[-1][3] and not steps[-1][2]
    assert all(s[4]["rewards"]["soc_correction"] == 0.0 for s in steps[:-1])
    last = steps[-1][4]
    assert last["soc"] < 0.17
    assert last["rewards"]["soc_correction"] < 0.0
    assert last["rewards"]["soc_correction"] == pytest.approx(_correction(env, last["soc"]))
    assert last["soc_correction_j"] == pytest.approx(
        -last["rewards"]["soc_correction"] * ENERGY_UNIT_J)
    # LER at 45 kW: the engine charges, SOC ends above the target -> a credit.
    steps = _episode(env, np.array([LER, 6]))
    last = steps[-1][4]
    assert last["soc"] > 0.17 and last["rewards"]["soc_correction"] > 0.0
    assert all(s[4]["rewards"]["soc_correction"] == 0.0 for s in steps[:-1])
    # switched off: the term is there and always 0
    env = VoltPHEVEnv(action_mode="mode+power", cycles=[TRAPEZOID], soc_correction=False)
    assert all(s[4]["rewards"]["soc_correction"] == 0.0 for s in _episode(env, np.array([0, 0])))


def test_soc_correction_on_battery_empty():
    env = VoltPHEVEnv(action_mode="mode", cycles=["us06"], init_soc=0.152)
    steps = _episode(env, EV2)
    *_, term, trunc, info = steps[-1]
    assert term and not trunc and info["soc"] <= 0.15
    assert info["rewards"]["soc_correction"] == pytest.approx(_correction(env, info["soc"]))
    assert info["rewards"]["soc_correction"] < 0.0
    assert all(s[4]["rewards"]["soc_correction"] == 0.0 for s in steps[:-1])


# --------------------------------------------------------------------------- action mappings


def test_continuous_mapping():
    env = VoltPHEVEnv(action_mode="continuous", cycles=["hwfet"])
    env.reset(seed=0)
    # bins of width 0.4: [-1, -0.6) EV1, [-0.6, -0.2) EV2, ..., [0.6, 1] HER
    for a0, mode in ((-1.0, EV1), (-0.61, EV1), (-0.59, EV2), (-0.19, LER), (0.0, LER),
                     (0.21, FER), (0.59, FER), (0.61, HER), (1.0, HER)):
        _, _, _, _, info = env.step(np.array([a0, 0.0], np.float32))
        assert info["mode_requested"] == mode
        expected = 37.5e3 if mode >= LER else 0.0  # EV modes ask no engine power
        assert info["engine_power_request_w"] == pytest.approx(expected)
    _, _, _, _, info = env.step(np.array([1.0, 1.0], np.float32))
    assert info["engine_power_request_w"] == pytest.approx(75e3)


def test_mode_power_levels():
    env = VoltPHEVEnv(action_mode="mode+power", n_power_levels=6, cycles=["hwfet"])
    env.reset(seed=0)
    for j in range(6):
        _, _, _, _, info = env.step(np.array([HER, j]))
        assert info["engine_power_request_w"] == pytest.approx(j * 15e3)
        assert info["mode"] == HER
    _, _, _, _, info = env.step(np.array([EV2, 5]))
    assert info["engine_power_request_w"] == 0.0 and not info["engine_on"]


def test_control_action_is_the_dp_control_set():
    """Each "control" index asks for the mode and engine power of the DP's control
    of that index, and the same as the "mode+power" action (mode, level) would."""
    from evgym.agents.dp import VoltControlSet

    ctrl = VoltControlSet.build(load_vehicle("volt"), 6)
    assert ctrl.size == 2 + 3 * 6
    joint = VoltPHEVEnv(action_mode="control", n_power_levels=6, cycles=["hwfet"])
    pair = VoltPHEVEnv(action_mode="mode+power", n_power_levels=6, cycles=["hwfet"])
    joint.reset(seed=0)
    pair.reset(seed=0)
    seen = set()
    for c in [*range(ctrl.size), 0, 7, 1, 19]:  # every control, then back and forth
        _, r_joint, _, _, a = joint.step(c)
        _, r_pair, _, _, b = pair.step(ctrl.mode_power_actions(np.array([c]))[0])
        assert a["mode_requested"] == ctrl.mode[c]
        assert a["engine_power_request_w"] == pytest.approx(ctrl.power_w[c])
        assert a["engine_power_request_w"] == b["engine_power_request_w"]
        assert r_joint == r_pair and a["fuel_g"] == b["fuel_g"] and a["soc"] == b["soc"]
        seen.add((int(a["mode_requested"]), a["engine_power_request_w"]))
    assert len(seen) == ctrl.size  # no two indices ask for the same thing
    pairs = ctrl.mode_power_actions(np.arange(ctrl.size))
    assert pairs.dtype == np.int64
    assert [ctrl.index(m, lv) for m, lv in pairs] == list(range(ctrl.size))


def test_mode_action_uses_supervisor_power():
    from evgym.controllers.volt import volt_supervisor

    env = VoltPHEVEnv(action_mode="mode", cycles=["us06"], init_soc=0.155)
    env.reset(seed=0)
    core = env.unwrapped.core
    rule_on = fallback = 0
    for _ in range(120):
        state, demand = core.state, core.demand_at()
        rule = volt_supervisor(core.params, state, demand)
        _, _, term, trunc, info = env.step(LER)
        if rule.engine_power_w[0] > 0.0:
            assert info["engine_power_request_w"] == rule.engine_power_w[0]
            rule_on += 1
        else:
            assert 4e3 <= info["engine_power_request_w"] <= 75e3
            fallback += 1
        if term or trunc:
            break
    assert rule_on > 0
    # charge depleting (SOC far above target): the rule's engine is off -> fallback
    env.reset(seed=0, options={"init_soc": 0.8})
    _, _, _, _, info = env.step(LER)
    assert info["engine_power_request_w"] >= 4e3


def test_mode_action_engine_power_floor():
    """``mode_engine_min_power_w`` lifts the built-in request of every ER step to the
    floor and leaves EV steps without engine power; the vector env matches."""
    plain = VoltPHEVEnv(action_mode="mode", cycles=["udds"])
    floored = VoltPHEVEnv(action_mode="mode", cycles=["udds"], mode_engine_min_power_w=20e3)
    plain.reset(seed=0)
    floored.reset(seed=0)
    lifted = 0
    for k in range(150):
        action = (LER, FER, HER, EV1)[(k // 30) % 4]
        before = float(floored.unwrapped.core.rule_engine_power_w(
            floored.unwrapped.core.state, floored.unwrapped.core.demand_at())[0])
        _, _, _, _, info = floored.step(action)
        _, _, _, _, info0 = plain.step(action)
        if action >= LER:
            assert info["engine_power_request_w"] == pytest.approx(max(before, 20e3))
            assert info["engine_power_request_w"] >= 20e3
            lifted += info0["engine_power_request_w"] < 20e3
        else:
            assert info["engine_power_request_w"] == 0.0
    assert lifted > 0  # the floor changed some requests
    check_vector_matches_single(ENV_ID, num_envs=3, seed=11, n_steps=120, action_mode="mode",
                                **{**FAST, "mode_engine_min_power_w": 20e3})


@pytest.mark.parametrize("mode", MODES)
def test_bad_action_raises(mode):
    env = gym.make(ENV_ID, action_mode=mode, **FAST)
    env.reset(seed=0)
    space = env.action_space
    if mode in ("mode", "control"):
        bad = [space.n, -1, 0.5, np.nan, np.array([1])]
    elif mode == "mode+power":
        bad = [np.array([5, 0]), np.array([0, 11]), np.array([-1, 0]), np.array([0.0, 1.0]),
               np.array([np.nan, 1.0]), np.array([0, 1, 2]), 3]
    else:
        bad = [np.array([1.5, 0.0], np.float32), np.array([0.0, -1.5], np.float32),
               np.array([np.nan, 0.0], np.float32), np.zeros(3, np.float32)]
    for action in bad:
        with pytest.raises(ValueError, match=r"action .* is not in the action space") as exc:
            env.step(action)
        assert str(space) in str(exc.value)
    action = space.sample()
    before = np.copy(action)
    env.step(action)
    np.testing.assert_array_equal(action, before)
    env.close()


def test_vector_bad_action_names_env():
    venv = VoltPHEVVectorEnv(num_envs=3, action_mode="mode+power", **FAST)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"\(env 2\).*outside"):
        venv.step(np.array([[0, 0], [4, 10], [0, 11]]))
    with pytest.raises(ValueError, match="expected shape"):
        venv.step(np.zeros((2, 2), np.int64))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"action_mode": "nope"}, r"action_mode must be one of \['mode', 'mode\+power', "),
    ({"vehicle": "bolt"}, "not a Volt-type plug-in hybrid"),
    ({"n_power_levels": 1}, "n_power_levels must be an integer >= 2"),
    ({"cs_efficiency": 0.0}, "cs_efficiency"),
    ({"switch_penalty": -1.0}, "switch_penalty"),
    ({"cold_start": "yes"}, "cold_start must be True or False"),
    ({"init_soc": 0.1}, "init_soc must lie above"),
    ({"render_mode": "human"}, "render_mode must be one of"),
    ({"mode_engine_min_power_w": -1.0}, "mode_engine_min_power_w"),
    ({"mode_engine_min_power_w": 80e3}, "at most the engine's 75000 W"),
    ({"mode_engine_min_power_w": float("nan")}, "mode_engine_min_power_w"),
    ({"action_mode": "control", "mode_engine_min_power_w": 20e3},
     "action_mode 'mode' only; action_mode is 'control'"),
])
def test_bad_constructor_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        VoltPHEVEnv(**kwargs)


# --------------------------------------------------------------------------- observation, starts


def test_observation_layout_matches_info():
    env = VoltPHEVEnv(action_mode="mode+power", cycles=["us06"], preview_s=3)
    names = env.observation_names
    assert names == ["speed", "accel", "wheel_power", "soc", "batt_temp", "engine_speed",
                     "engine_on", "coolant", "catalyst", "mode_EV1", "mode_EV2", "mode_LER",
                     "mode_FER", "mode_HER", "time_since_switch", "ambient",
                     "preview_speed_1", "preview_speed_2", "preview_speed_3"]
    assert env.observation_space.shape == (len(names),)
    env.reset(seed=0)
    env.action_space.seed(0)
    ix = {n: i for i, n in enumerate(names)}
    for _ in range(100):
        obs, _, term, trunc, info = env.step(env.action_space.sample())
        assert obs in env.observation_space
        assert obs[ix["engine_on"]] == float(info["engine_on"])
        assert obs[ix["mode_EV1"] + info["mode"]] == 1.0
        assert obs[ix["mode_EV1"]:ix["mode_HER"] + 1].sum() == 1.0
        assert obs[ix["engine_speed"]] == pytest.approx(info["engine_speed_radps"] / 600.0,
                                                        rel=1e-6)
        assert obs[ix["coolant"]] == pytest.approx(info["coolant_c"] / 100.0, rel=1e-6)
        assert obs[ix["catalyst"]] == pytest.approx(info["catalyst_c"] / 800.0, rel=1e-6)
        assert obs[ix["soc"]] == pytest.approx(info["soc"], rel=1e-6)
        if term or trunc:
            break


def test_cold_start_begins_at_ambient_and_pays_penalties():
    cold = VoltPHEVEnv(action_mode="mode+power", cycles=[TRAPEZOID], cold_start=True,
                       ambient_c=-7.0)
    _, info = cold.reset(seed=0)
    assert info["coolant_c"] == -7.0 and info["catalyst_c"] == -7.0
    warm = VoltPHEVEnv(action_mode="mode+power", cycles=[TRAPEZOID], ambient_c=-7.0)
    cold_steps = _episode(cold, np.array([LER, 2]))
    warm_steps = _episode(warm, np.array([LER, 2]))
    fuel_cold = sum(s[4]["fuel_g"] for s in cold_steps)
    fuel_warm = sum(s[4]["fuel_g"] for s in warm_steps)
    assert fuel_cold > fuel_warm
    assert sum(s[4]["pen_cold_start_g"] for s in cold_steps) > 0.0
    assert sum(s[4]["pen_cold_start_g"] for s in warm_steps) == 0.0
    assert cold_steps[0][4]["engine_started"] and cold_steps[0][4]["pen_cranking_g"] > 0.0


def test_cold_start_uses_cycle_ambient():
    t = np.arange(0.0, 21.0)
    chilly = cycle_from_arrays(t, np.minimum(t, 10.0), ambient_c=-12.0, name="chilly")
    env = VoltPHEVEnv(cycles=[chilly], ambient_c=None, cold_start=True)
    _, info = env.reset(seed=0)
    assert info["ambient_c"] == -12.0 and info["coolant_c"] == -12.0


# --------------------------------------------------------------------------- render


def test_render_rgb_array():
    env = VoltPHEVEnv(render_mode="rgb_array", action_mode="continuous", **FAST)
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.shape == (480, 640, 3)
    assert frame.std() > 0
    venv = VoltPHEVVectorEnv(num_envs=2, render_mode="rgb_array", **FAST)
    venv.reset(seed=0)
    venv.step(venv.action_space.sample())
    frames = venv.render()
    assert len(frames) == 2 and all(f.shape == (480, 640, 3) for f in frames)
