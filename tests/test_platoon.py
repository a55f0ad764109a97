"""platoon_v0: PettingZoo conformance, car-following safety, drafting, IDM baseline, CLI."""

from __future__ import annotations

import json
import pickle
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

from evgym.agents.platoon import IDMController, IDMParams, PlatoonController, idm_accel, rollout
from evgym.cli import main
from evgym.controllers.volt import volt_supervisor
from evgym.cycles import cycle_from_arrays, load_cycle
from evgym.envs.bev_env import Bolt2SpeedEnv
from evgym.envs.volt_env import VoltPHEVEnv
from evgym.multiagent import platoon_v0
from evgym.multiagent.drafting import DEFAULT_DRAFTING, DraftingModel
from evgym.vehicles.volt import LER

MIXED = ("volt", "bolt2", "bolt")
# short random segments of two cycles: every reset draws, so seeding matters
API_KW = dict(vehicles=MIXED, cycles=("udds", "us06"), random_segment=True,
              min_segment_s=60.0, max_segment_s=150.0, init_gap_m=(3.0, 60.0))


def short_cycle(seconds=60, top_kph=50.0, name="short"):
    t = np.arange(seconds + 1, dtype=float)
    v = np.minimum(t * 2.0, top_kph) * (t < seconds - 15) + np.maximum(
        top_kph - (t - (seconds - 15)) * 4.0, 0.0) * (t >= seconds - 15)
    return cycle_from_arrays(t, v / 3.6, name=name)


def quiet(fn, *args, **kwargs):
    """Run a PettingZoo test with its (expected) reset-option warning silenced."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="platoon_v0 ignores reset option")
        return fn(*args, **kwargs)


# --------------------------------------------------------------------------- conformance


@pytest.mark.parametrize("powertrain", ["rule", "agent", "agent+power"])
def test_parallel_api(powertrain):
    quiet(parallel_api_test, platoon_v0.parallel_env(powertrain=powertrain, **API_KW),
          num_cycles=200)


def test_parallel_seed():
    quiet(parallel_seed_test, lambda: platoon_v0.parallel_env(**API_KW), num_cycles=200)


def test_aec_api_and_seed():
    quiet(api_test, platoon_v0.env(**API_KW), num_cycles=200)
    quiet(seed_test, lambda: platoon_v0.env(**API_KW), num_cycles=100)


def test_spaces_are_shared_layout():
    env = platoon_v0.parallel_env(vehicles=MIXED, powertrain="agent")
    spaces_ = {(env.observation_space(a).shape, env.action_space(a).shape)
               for a in env.possible_agents}
    assert spaces_ == {((len(env.observation_names),), (3,))}
    assert [env.vehicle_of(a) for a in env.possible_agents] == [
        "volt_gen2", "bolt_2speed", "bolt"]


def test_same_seed_same_rollout_under_idm():
    reports = [rollout(e, IDMController(e), seed=3) for e in
               (platoon_v0.parallel_env(**API_KW), platoon_v0.parallel_env(**API_KW))]
    assert reports[0] == reports[1]


def test_pickle_round_trip_continues_identically():
    from gymnasium.utils.env_checker import data_equivalence

    env = platoon_v0.parallel_env(**API_KW)
    env.reset(seed=1)
    hold = {a: np.zeros(1, np.float32) for a in env.agents}
    for _ in range(5):
        env.step(hold)
    clone = pickle.loads(pickle.dumps(env))
    for k in range(20):
        acts = {a: np.array([0.05 * (k % 3)], np.float32) for a in env.agents}
        assert data_equivalence(env.step(acts), clone.step(acts))


def test_bad_actions_raise():
    env = platoon_v0.parallel_env(vehicles=("bolt", "bolt"), cycles=[short_cycle()])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="no action"):
        env.step({"follower_1": np.zeros(1, np.float32)})
    # the message names the follower whose action is wrong
    with pytest.raises(ValueError, match="agent 'follower_2'.*outside the bounds"):
        env.step({"follower_1": np.zeros(1, np.float32),
                  "follower_2": np.array([2.0], np.float32)})
    with pytest.raises(ValueError, match="agent 'follower_1'.*NaN"):
        env.step({"follower_1": np.array([np.nan], np.float32),
                  "follower_2": np.zeros(1, np.float32)})
    with pytest.raises(KeyError, match="did you mean"):
        env.action_space("follower_9")
    with pytest.raises(ValueError, match="powertrain must be one of"):
        platoon_v0.parallel_env(powertrain="gear")


def test_vehicle_string_and_init_soc_checks():
    # a comma-separated vehicles string drops empty entries, as the CLI does
    env = platoon_v0.parallel_env(vehicles="bolt,,bolt2,", cycles=[short_cycle()])
    assert env.possible_agents == ["follower_1", "follower_2"]
    for empty in ("", " , "):
        with pytest.raises(ValueError, match="at least one follower"):
            platoon_v0.parallel_env(vehicles=empty, cycles=[short_cycle()])
    for bad in (True, "0.5", [0.5]):
        with pytest.raises(ValueError, match="init_soc must be a number or one value per"):
            platoon_v0.parallel_env(vehicles="bolt,bolt", cycles=[short_cycle()],
                                    init_soc=bad)


# --------------------------------------------------------------------------- car following


class Hold(PlatoonController):
    """Each follower keeps a fixed normalised acceleration command."""

    def __init__(self, env, commands):
        super().__init__(env)
        self.commands = commands

    def act(self, observations, infos):
        return {a: np.array([self.commands[a]], np.float32) for a in self.env.agents}


def test_collision_terminates_both_vehicles_with_penalty():
    # leader stands still 20 s; follower_1 brakes (stays put), follower_2 drives into it
    t = np.arange(41.0)
    cyc = cycle_from_arrays(t, np.where(t < 20, 0.0, 5.0), name="wait")
    env = platoon_v0.parallel_env(vehicles=("bolt", "volt", "bolt"), cycles=[cyc])
    env.reset(seed=0)
    acts = {"follower_1": -1.0, "follower_2": -1.0, "follower_3": 1.0}
    for _ in range(10):
        obs, rew, term, trunc, info = env.step(
            {a: np.array([acts[a]], np.float32) for a in env.agents})
        if any(term.values()):
            break
    assert term == {"follower_1": False, "follower_2": True, "follower_3": True}
    assert info["follower_3"]["collided_with"] == ["follower_2"]
    assert info["follower_2"]["collided_with"] == ["follower_3"]
    assert info["follower_3"]["min_gap_m"] <= 0.0
    assert info["follower_3"]["rewards"]["collision"] == -env.collision_penalty
    assert env.agents == ["follower_1"]
    assert rew["follower_3"] == pytest.approx(sum(info["follower_3"]["rewards"].values()))


def test_max_gap_and_headway_penalties():
    t = np.arange(121.0)
    cyc = cycle_from_arrays(t, np.minimum(t, 20.0), name="away")  # leader drives off
    env = platoon_v0.parallel_env(vehicles=("bolt",), cycles=[cyc], init_gap_m=2.5)
    env.reset(seed=0)
    terms = []
    while env.agents:
        _, _, _, _, info = env.step({"follower_1": np.array([-1.0], np.float32)})
        terms.append(info["follower_1"]["rewards"])
        assert info["follower_1"]["speed_mps"] == 0.0  # speed never below zero
    assert terms[-1]["max_gap"] < 0.0  # far behind the leader at the end
    assert all(t["headway"] == 0.0 for t in terms)  # standing, 2.5 m > 2 m safe gap
    env = platoon_v0.parallel_env(vehicles=("bolt",), cycles=[cyc], init_gap_m=1.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step({"follower_1": np.array([-1.0], np.float32)})
    assert info["follower_1"]["rewards"]["headway"] < 0.0  # 1 m < 2 m safe


def test_idm_formula_free_road_and_standstill():
    p = IDMParams()
    assert idm_accel(p, 0.0, 0.0, 1e6) == pytest.approx(p.accel_mps2)
    assert idm_accel(p, 0.0, 0.0, p.standstill_gap_m) == pytest.approx(0.0)
    assert idm_accel(p, 20.0, 0.0, 10.0) < -p.comfort_decel_mps2


def test_residual_shield_keeps_gap_bounds():
    from evgym.agents.platoon import residual_accel

    env = platoon_v0.parallel_env(vehicles=("bolt", "bolt", "bolt"), cycles=[short_cycle()])
    env.reset(seed=0)
    idm = IDMController(env)
    infos = {"follower_1": {"speed_mps": 20.0, "pred_speed_mps": 20.0, "gap_m": 95.0,
                            "safe_gap_m": 22.0},
             "follower_2": {"speed_mps": 20.0, "pred_speed_mps": 20.0, "gap_m": 15.0,
                            "safe_gap_m": 22.0},
             "follower_3": {"speed_mps": 20.0, "pred_speed_mps": 20.0, "gap_m": 50.0,
                            "safe_gap_m": 22.0}}
    agents = list(infos)
    base = idm.normalised(infos, agents)
    down = residual_accel(idm, infos, agents, np.full(3, -1.0), 0.5)
    up = residual_accel(idm, infos, agents, np.full(3, 1.0), 0.5)
    assert down[0] == pytest.approx(base[0])  # far back: may not fall further behind
    assert up[1] == pytest.approx(base[1])  # too close: may not close in
    assert down[2] == pytest.approx(base[2] - 0.5) and up[2] == pytest.approx(base[2] + 0.5)


@pytest.fixture(scope="module")
def idm_reports():
    out = {}
    for cycle in ("udds", "hwfet", "us06"):
        env = platoon_v0.parallel_env(vehicles=MIXED, cycles=[cycle])
        out[cycle] = (env, rollout(env, IDMController(env), seed=0))
    return out


@pytest.mark.parametrize("cycle", ["udds", "hwfet", "us06"])
def test_idm_baseline_completes_cycles_safely(idm_reports, cycle):
    env, r = idm_reports[cycle]
    n_steps = load_cycle(cycle).time_s.size - 1
    assert r["steps"] == n_steps  # nobody dropped out
    assert r["collisions"] == 0
    assert 1.0 < r["min_gap_m"]  # never closer than 1 m, bumper to bumper
    assert r["max_gap_m"] < env.max_gap_m
    for v in r["vehicles"].values():
        assert not v["collided"]
        assert v["time_below_safe_gap_s"] == 0.0  # never inside the safe gap (2 m + 1 s x v)
        assert v["time_above_max_gap_s"] == 0.0
        assert v["unmet_kwh"] < 1e-3
        assert v["final_gap_m"] < 10.0  # caught up with the leader at the end
        assert 0.0 < v["energy_kwh"]
    volt = r["vehicles"]["follower_1"]
    assert volt["vehicle"] == "volt_gen2" and volt["fuel_g"] > 0.0
    assert r["fleet_energy_kwh"] == pytest.approx(
        sum(v["energy_kwh"] for v in r["vehicles"].values()))


# --------------------------------------------------------------------------- drafting


def test_drafting_table():
    m = DEFAULT_DRAFTING
    L = 4.5
    gaps = np.linspace(0.0, 60.0, 121)
    r = m.ratio(gaps, L)
    assert np.all(np.diff(r) >= 0.0)  # less drag the closer
    assert m.ratio(0.5 * L, L) == pytest.approx(0.57)
    assert m.ratio(3.0 * L, L) == pytest.approx(0.80)
    assert m.ratio(20.0 * L, L) == 1.0
    with pytest.raises(ValueError, match="strictly increasing"):
        DraftingModel(gap_over_length=(1.0, 0.5), drag_ratio=(0.6, 0.7))
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        DraftingModel(gap_over_length=(1.0,), drag_ratio=(1.2,))


class CopyLeader(PlatoonController):
    """follower_1 copies the leader's speed trace exactly: its gap never changes."""

    def act(self, observations, infos):
        e = self.env
        v_next = e._speed[min(e._k + 1, e._end)]
        acc = (v_next - e._v[1]) / e.dt_s
        a0 = acc / e.accel_max_mps2 if acc >= 0 else acc / e.decel_max_mps2
        return {"follower_1": np.array([a0], np.float64)}


@pytest.mark.parametrize("vehicle", ["bolt", "volt"])
def test_drafting_lowers_energy_at_close_gap_only_through_aero(vehicle):
    t = np.arange(201.0)  # 0 -> 25 m/s in 25 s, 150 s cruise, 25 s to a stop
    cruise = cycle_from_arrays(t, np.clip(np.minimum(t, 200.0 - t), 0.0, 25.0), name="cruise")

    def run(gap_m, drafting):
        env = platoon_v0.parallel_env(vehicles=(vehicle,), cycles=[cruise], init_gap_m=gap_m,
                                      init_time_gap_s=0.0, drafting=drafting,
                                      soc_correction=False)
        return rollout(env, CopyLeader(env), seed=0)["vehicles"]["follower_1"]

    close, far = run(3.0, True), run(80.0, True)
    close_off, far_off = run(3.0, False), run(80.0, False)
    assert close["min_gap_m"] == pytest.approx(3.0, abs=0.05)  # the gap was held
    assert far["min_gap_m"] == pytest.approx(80.0, abs=0.05)
    assert close["distance_km"] == pytest.approx(far["distance_km"], rel=1e-9)
    assert close["mean_drag_ratio"] < 0.65 and far["mean_drag_ratio"] == 1.0
    # without drafting the gap changes nothing: only aero differs between the runs
    assert close_off["energy_kwh"] == pytest.approx(far_off["energy_kwh"], rel=1e-9)
    assert far["energy_kwh"] == pytest.approx(far_off["energy_kwh"], rel=1e-9)
    saving = 1.0 - close["energy_kwh"] / far["energy_kwh"]
    assert 0.05 < saving < 0.4, saving


# --------------------------------------------------------------------------- single-agent cores

# a follower is the single-agent env driven on the follower's own speed trace: UDDS's
# first 200 s (three stop-and-go hills) behind the leader, IDM car following, no drafting
# (the single-agent envs drive alone on the road)
UDDS_HEAD = 200


def _idm_a0(env, infos):
    agents = list(env.agents)
    a = idm_accel(IDMParams(), np.array([infos[x]["speed_mps"] for x in agents]),
                  np.array([infos[x]["pred_speed_mps"] for x in agents]),
                  np.array([infos[x]["gap_m"] for x in agents]))
    a0 = np.clip(np.where(a >= 0.0, a / env.accel_max_mps2, a / env.decel_max_mps2), -1, 1)
    return dict(zip(agents, a0, strict=True))


def _platoon_trace(powertrain, ambient_c, init_soc, tail, **kwargs):
    """(speed trace, per-step infos) of each follower of a Volt (SOC ``init_soc``, None: its
    CS target) + two-speed Bolt (SOC 0.9) platoon;
    ``tail``: the powertrain part of every action (a[1:])."""
    udds = load_cycle("udds")
    head = cycle_from_arrays(udds.time_s[:UDDS_HEAD + 1], udds.speed_mps[:UDDS_HEAD + 1],
                             name="udds_head")
    env = platoon_v0.parallel_env(vehicles=("volt", "bolt2"), cycles=[head],
                                  powertrain=powertrain, ambient_c=ambient_c,
                                  init_soc=None if init_soc is None else (init_soc, 0.9),
                                  drafting=False, **kwargs)
    _, infos = env.reset(seed=0)
    speeds = {a: [infos[a]["speed_mps"]] for a in env.agents}
    steps = {a: [] for a in env.agents}
    while env.agents:
        a0 = _idm_a0(env, infos)
        _, _, term, _, infos = env.step(
            {a: np.array([a0[a], *tail], dtype=np.float32) for a in env.agents})
        assert not any(term.values())
        for a, info in infos.items():
            speeds[a].append(info["speed_mps"])
            steps[a].append(info)
    return speeds, steps


def _single_env_trace(env, speeds, policy):
    """Per-step infos of a single-agent env on the cycle ``speeds`` (1 s samples)."""
    t = np.arange(len(speeds), dtype=float)
    cyc = cycle_from_arrays(t, np.asarray(speeds), name="follower")
    env = env(cycles=[cyc], preview_s=0.0)
    env.reset(seed=0)
    out, done = [], False
    while not done:
        _, _, term, trunc, info = env.step(policy(env.unwrapped.core))
        out.append(info)
        done = term or trunc
    return out


def _volt_rule(core):
    return int(volt_supervisor(core.params, core.state, core.demand_at()).mode[0])


@pytest.mark.parametrize("ambient_c", [22.0, -5.0])
@pytest.mark.parametrize("powertrain", ["rule", "agent"])
def test_follower_is_the_single_agent_env_on_its_speed_trace(powertrain, ambient_c):
    # "rule": the Volt supervisor and the best-gear rule, charge sustaining (engine
    # cycling); "agent": the Volt held in LER with a charged battery, so that its
    # engine power is the "mode" action's built-in request where the rule's engine is
    # off (wheels + 12 V + HVAC + charging; the HVAC heats at -5 degC), the two-speed
    # Bolt in second gear; full regeneration in both
    init_soc = None if powertrain == "rule" else 0.5
    tail = () if powertrain == "rule" else (1.0, 0.0)  # a[2] = 0: LER, second gear
    speeds, platoon = _platoon_trace(powertrain, ambient_c, init_soc, tail)
    volt_kw = dict(ambient_c=ambient_c, action_mode="mode")
    if init_soc is not None:
        volt_kw["init_soc"] = init_soc
    volt = _single_env_trace(lambda **kw: VoltPHEVEnv(**volt_kw, **kw), speeds["follower_1"],
                             _volt_rule if powertrain == "rule" else (lambda core: LER))
    bolt = _single_env_trace(
        lambda **kw: Bolt2SpeedEnv(ambient_c=ambient_c, init_soc=0.9,
                                   action_mode="regen" if powertrain == "rule" else "gear+regen",
                                   **kw),
        speeds["follower_2"],
        (lambda core: np.ones(1, np.float32)) if powertrain == "rule"
        else (lambda core: np.array([0.5, 1.0], np.float32)))
    for agent, single, keys in (
            ("follower_1", volt, ("fuel_g", "batt_energy_j", "soc", "mode", "engine_on",
                                  "coolant_c")),
            ("follower_2", bolt, ("batt_energy_j", "soc", "gear"))):
        steps = platoon[agent]
        assert len(steps) == len(single) == UDDS_HEAD
        for key in keys:
            np.testing.assert_allclose([s[key] for s in steps], [s[key] for s in single],
                                       rtol=1e-12, atol=1e-9, err_msg=f"{agent} {key}")
        for key in ("unmet_energy_j",):
            np.testing.assert_allclose(sum(s[key] for s in steps), sum(s[key] for s in single),
                                       rtol=1e-12, atol=1e-9)
    fuel = sum(s["fuel_g"] for s in volt)
    # the comparison is not empty: the Volt burns fuel, and heating costs fuel at -5 degC
    assert fuel > 5.0, fuel
    if powertrain == "agent":
        assert {s["mode"] for s in volt} == {LER}


def test_follower_engine_floor_is_the_volt_envs():
    # mode_engine_min_power_w reaches the platoon's built-in engine request as the env's
    speeds, platoon = _platoon_trace("agent", -5.0, 0.5, (1.0, 0.0),
                                     mode_engine_min_power_w=30e3)
    volt = _single_env_trace(
        lambda **kw: VoltPHEVEnv(ambient_c=-5.0, init_soc=0.5, mode_engine_min_power_w=30e3,
                                 **kw), speeds["follower_1"], lambda core: LER)
    steps = platoon["follower_1"]
    for key in ("fuel_g", "batt_energy_j", "soc"):
        np.testing.assert_allclose([s[key] for s in steps], [s[key] for s in volt],
                                   rtol=1e-12, atol=1e-9, err_msg=key)
    # the floor holds the engine at >= 30 kW where the demand asks for less
    assert min(s["engine_power_request_w"] for s in volt) >= 30e3
    with pytest.raises(ValueError, match="mode_engine_min_power_w"):
        platoon_v0.parallel_env(vehicles=("volt",), powertrain="agent+power",
                                mode_engine_min_power_w=30e3)


# --------------------------------------------------------------------------- SB3 adapter


def test_shared_policy_vecenv_resets_copy_on_collision():
    pytest.importorskip("stable_baselines3")
    from evgym.multiagent.sb3_vec import SharedPolicyVecEnv

    t = np.arange(41.0)
    cyc = cycle_from_arrays(t, np.zeros_like(t), name="stand")
    venv = SharedPolicyVecEnv(lambda: platoon_v0.parallel_env(vehicles=("bolt", "bolt"),
                                                               cycles=[cyc]), n_envs=2)
    assert venv.num_envs == 4
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (4, len(venv.envs[0].observation_names))
    # copy 0: follower_2 drives into follower_1; copy 1: everyone holds
    act = np.array([[-1.0], [1.0], [-1.0], [-1.0]], dtype=np.float32)
    for _ in range(10):
        obs, rew, dones, infos = venv.step(act)
        if dones.any():
            break
    assert dones.tolist() == [True, True, False, False]
    assert infos[1]["TimeLimit.truncated"] is False and infos[1]["collided"]
    assert infos[0]["TimeLimit.truncated"] is False  # hit from behind: terminated too
    assert "terminal_observation" in infos[0]
    assert venv.envs[0].agents == ["follower_1", "follower_2"]  # copy 0 was reset


def test_shared_policy_vecenv_options_and_env_method():
    pytest.importorskip("stable_baselines3")
    from evgym.multiagent.sb3_vec import SharedPolicyVecEnv

    cycles = [short_cycle(name="a"), short_cycle(50, name="b")]
    venv = SharedPolicyVecEnv(lambda: platoon_v0.parallel_env(vehicles=("bolt", "bolt"),
                                                               cycles=cycles), n_envs=2)
    for name in ("a", "b"):
        venv.seed(0)
        venv.set_options({"cycle": name})  # reaches every copy at the next reset
        venv.reset()
        assert [e._cycle.name for e in venv.envs] == [name, name]
    calls = []
    for c, env in enumerate(venv.envs):
        env.count_call = lambda c=c: calls.append(c) or c
    # once per copy, the copy's result given to each of its slots
    assert venv.env_method("count_call") == [0, 0, 1, 1]
    assert calls == [0, 1]
    assert venv.env_method("count_call", indices=[3]) == [1]


def test_shared_policy_goes_through_the_one_sb3_adapter():
    """SharedPolicyVecEnv is evgym.sb3_vec.SB3VecEnv on AgentSlots: the slots view
    resets a whole copy (a partial mask is refused) and, without a masked reset,
    resets an ended copy at its next step (NEXT_STEP: reward 0, not done)."""
    pytest.importorskip("stable_baselines3")
    from gymnasium.vector import AutoresetMode

    from evgym.multiagent.sb3_vec import AgentSlots, SharedPolicyVecEnv
    from evgym.sb3_vec import SB3VecEnv

    t = np.arange(41.0)
    cyc = cycle_from_arrays(t, np.zeros_like(t), name="stand")

    def make():
        return platoon_v0.parallel_env(vehicles=("bolt", "bolt"), cycles=[cyc])

    assert isinstance(SharedPolicyVecEnv(make, n_envs=1), SB3VecEnv)
    slots = AgentSlots(make, n_envs=2)
    assert slots.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, _ = slots.reset(seed=0)
    assert obs.shape == (4, len(slots.envs[0].observation_names))
    with pytest.raises(ValueError, match="all or none of an env copy's slots"):
        slots.reset(options={"reset_mask": np.array([True, False, False, False])})
    act = np.array([[-1.0], [1.0], [-1.0], [-1.0]], dtype=np.float32)  # copy 0 collides
    for _ in range(10):
        obs, rew, term, trunc, _ = slots.step(act)
        if (term | trunc).any():
            break
    assert ((term | trunc) == [True, True, False, False]).all()
    assert slots.envs[0].agents != ["follower_1", "follower_2"]  # the collided agents left
    obs, rew, term, trunc, infos = slots.step(act)  # no masked reset came: copy 0 resets
    assert not (term | trunc)[:2].any() and (rew[:2] == 0.0).all()
    assert slots.envs[0].agents == ["follower_1", "follower_2"]


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure

    from evgym.multiagent.sb3_vec import SharedPolicyVecEnv

    venv = SharedPolicyVecEnv(lambda: platoon_v0.parallel_env(
        vehicles=("bolt", "bolt2"), cycles=[short_cycle()]), n_envs=1)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0,
                device="cpu", policy_kwargs={"log_std_init": -2.0})
    folder = tmp_path_factory.mktemp("platoon")
    # a logger of our own: without one, learn() leaves an empty SB3-<date> folder in /tmp
    model.set_logger(configure(str(folder / "logs"), []))
    model.learn(128)
    path = folder / "tiny.zip"
    model.save(str(path))
    path.with_suffix(".json").write_text(json.dumps(
        {"env": {"vehicles": ["bolt", "bolt2"], "powertrain": "rule", "preview_s": 5.0},
         "residual": True}))
    return path


# --------------------------------------------------------------------------- CLI

FOLLOWER_KEYS = {"vehicle", "energy_kwh", "fuel_kwh", "fuel_g", "battery_kwh",
                 "energy_soc_corrected_kwh", "distance_km", "kwh_per_100km", "min_gap_m",
                 "max_gap_m", "final_gap_m", "time_below_safe_gap_s", "time_above_max_gap_s",
                 "collided",
                 "unmet_kwh", "mean_drag_ratio", "reward"}
REPORT_KEYS = {"cycle", "agents", "drafting", "vehicles", "fleet_energy_kwh",
               "fleet_energy_soc_corrected_kwh", "fleet_distance_km", "min_gap_m",
               "max_gap_m", "collisions", "steps"}


@pytest.fixture
def short_csv(tmp_path):
    cyc = short_cycle(90)
    path = tmp_path / "short.csv"
    path.write_text("time_s,speed_mps\n" + "".join(
        f"{t:g},{v:.4f}\n" for t, v in zip(cyc.time_s, cyc.speed_mps, strict=True)))
    return path


def test_cli_json_schema(capsys, short_csv, tmp_path):
    png = tmp_path / "p.png"
    rc = main(["platoon", "--vehicles", "volt,bolt2,bolt", "--cycle", str(short_csv),
               "--agents", "idm", "--json", "--plot", str(png)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    r = json.loads(out)
    assert REPORT_KEYS <= set(r)
    assert list(r["vehicles"]) == ["follower_1", "follower_2", "follower_3"]
    for v in r["vehicles"].values():
        assert FOLLOWER_KEYS <= set(v)
    assert [v["vehicle"] for v in r["vehicles"].values()] == [
        "volt_gen2", "bolt_2speed", "bolt"]
    assert r["collisions"] == 0 and r["min_gap_m"] > 0.0
    assert r["fleet_energy_kwh"] == pytest.approx(
        sum(v["energy_kwh"] for v in r["vehicles"].values()))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_text_and_errors(capsys, short_csv):
    assert main(["platoon", "--vehicles", "bolt", "--cycle", str(short_csv)]) == 0
    out, _ = capsys.readouterr()
    assert "fleet:" in out and "follower_1" in out
    assert main(["platoon", "--vehicles", "bolt,boltt", "--cycle", str(short_csv)]) == 2
    _, err = capsys.readouterr()
    assert "unknown vehicle 'boltt'" in err
    assert main(["platoon", "--agents", "no/such/model.zip", "--cycle", str(short_csv)]) == 2
    _, err = capsys.readouterr()
    assert "no/such/model.zip: no such file" in err and "'idm' or the path" in err


def test_cli_runs_a_trained_policy(capsys, short_csv, tiny_model):
    rc = main(["platoon", "--cycle", str(short_csv), "--agents", str(tiny_model), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    r = json.loads(out)
    assert [v["vehicle"] for v in r["vehicles"].values()] == ["bolt", "bolt_2speed"]
    assert r["agents"] == str(tiny_model)
