"""Agents (rule-based, power-follower, ECMS, BEV rules, and every other registered
agent through the protocol), the evaluation harness and ``evgym evaluate``."""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np
import pytest

import evgym.envs  # noqa: F401  (registers the ids)
from evgym.agents import harness
from evgym.agents.ecms import ECMSAgent, candidate_controls
from evgym.agents.protocol import make_agent, registered_agents
from evgym.agents.rule_agents import shift_map
from evgym.cli import main as cli_main
from evgym.commands import evaluate as evaluate_cmd
from evgym.simulate import soc_fuel_equivalent_g
from evgym.vehicles.loader import load_vehicle
from evgym.vehicles.volt import ENGINE_TO_BATTERY_EFFICIENCY

OUR_AGENTS = ("rule-based", "power-follower", "ecms", "max-regen", "best-gear")
VEHICLE_KINDS = {"volt": "volt", "bolt": "bev", "bolt2": "bev"}
REQUIRED_KEYS = {
    "agent", "vehicle", "cycle", "mode", "fuel_g", "soc_corrected_fuel_g", "battery_kwh",
    "wh_per_km", "mpge", "initial_soc", "final_soc", "gap_to_dp", "mode_switches",
    "engine_starts", "penalties_g", "catalyst_lightoff_s", "seeds", "std",
    "soc_correction_method", "cost", "cost_metric", "completed",
}
VOLT_PENALTIES = {"catalyst", "cold_start", "cranking", "transient"}


@pytest.fixture(scope="module")
def short_cycle(tmp_path_factory):
    """150 s: 0 -> 100 km/h in 35 s, cruise, brake to a stop (engine and regen both)."""
    speeds = []
    for t in range(151):
        v = (t * 100.0 / 35.0 if t < 35 else 100.0 if t < 90
             else max(100.0 - (t - 90) * 2.5, 0.0))
        speeds.append(v)
    path = tmp_path_factory.mktemp("cycles") / "short.csv"
    path.write_text("time_s,speed_kph\n" + "".join(f"{t},{v:.3f}\n"
                                                    for t, v in enumerate(speeds)))
    return str(path)


def _episode(agent_spec, vehicle, cycle, **env_overrides):
    """Drive one episode; every action is checked against the action space."""
    _, params, env_id, kind = harness.resolve_vehicle(vehicle)
    kw = {"vehicle": vehicle, "cycles": [cycle]}
    kw.update(harness.agent_env_kwargs(agent_spec, kind, env_id))
    kw.update(env_overrides)
    if kind == "volt":
        kw.setdefault("init_soc", params.charge_sustaining.target_soc)
    env = gym.make(env_id, **kw)
    agent = make_agent(agent_spec, env)
    agent.reset(seed=0)
    obs, info = env.reset(seed=0)
    steps = 0
    while True:
        action = agent.act(obs, info)
        assert env.action_space.contains(action), (agent_spec, vehicle, action)
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    return env, steps, terminated


# --------------------------------------------------------------------------- protocol


def _protocol_cases():
    cases = []
    for name in registered_agents():
        from evgym.agents.protocol import agent_info

        _, _, kinds = agent_info(name)
        for vehicle, kind in VEHICLE_KINDS.items():
            if kind in kinds:
                cases.append((name, vehicle))
    return cases


def _has_preset(algo: str, vehicle: str) -> bool:
    """Whether a bundled preset defines ``algo``'s policy for ``vehicle``'s env."""
    from evgym.agents.training.config import presets

    env_id = harness.VEHICLE_ENVS.get(vehicle)
    return any(p["algo"] == algo and p["env"] == env_id for p in presets().values())


@pytest.mark.parametrize(("name", "vehicle"), _protocol_cases())
def test_protocol_every_registered_agent(name, vehicle, short_cycle):
    """reset/act gives a valid action every step of a short episode, for every
    registered agent on every vehicle it supports. Other modules' agents that cannot
    be built here (a trained policy for an env that no preset covers) are skipped,
    with the agent's own error as the reason; ours, and every SB3 agent whose preset
    names a bundled policy (ppo, sac), must always run."""
    try:
        env, steps, terminated = _episode(name, vehicle, short_cycle)
    except (ValueError, FileNotFoundError, ImportError) as exc:
        if name in OUR_AGENTS or _has_preset(name, vehicle):
            raise
        pytest.skip(f"{name} cannot be built here: {exc}")
    assert steps == 150 and not terminated


@pytest.mark.parametrize(("name", "vehicle", "action_mode"), [
    ("rule-based", "volt", "mode"), ("rule-based", "volt", "continuous"),
    ("ecms", "volt", "continuous"),
    ("best-gear", "bolt2", "regen"), ("best-gear", "bolt2", "gear+regen"),
    ("max-regen", "bolt2", "gear+regen"), ("rule-based", "bolt2", "gear+regen"),
])
def test_adaptive_agents_in_other_action_modes(name, vehicle, action_mode, short_cycle):
    _, steps, _ = _episode(name, vehicle, short_cycle, action_mode=action_mode)
    assert steps == 150


def test_rule_based_mode_plus_power_is_the_supervisor_rounded(short_cycle):
    """In mode+power the rule-based agent takes the supervisor's mode and the power
    level nearest its engine power."""
    from evgym.controllers.volt import volt_supervisor

    env = gym.make("evgym/VoltPHEV-v0", action_mode="mode+power", cycles=[short_cycle])
    agent = make_agent("rule-based", env)
    obs, info = env.reset(seed=0)
    core = env.unwrapped.core
    seen_er = False
    for _ in range(60):
        c = volt_supervisor(core.params, core.state, core.demand_at())
        a = agent.act(obs, info)
        assert a[0] == c.mode[0]
        assert abs(core.power_levels_w[a[1]] - c.engine_power_w[0]) <= 3750.0 + 1e-6
        seen_er |= c.mode[0] >= 2
        obs, _, _, _, info = env.step(a)
    assert seen_er  # the launch to 100 km/h starts the engine in CS


# --------------------------------------------------------------------------- ECMS


@pytest.mark.parametrize("lookahead_s", [0.0, 5.0])
def test_ecms_one_batched_physics_call_per_step(short_cycle, monkeypatch, lookahead_s):
    import evgym.agents.ecms as ecms_module
    from evgym.agents.ecms import ECMSParams

    calls = []
    real = ecms_module.volt_step

    def counting(p, state, demand, controls):
        calls.append(np.asarray(controls.mode).shape[0])
        return real(p, state, demand, controls)

    monkeypatch.setattr(ecms_module, "volt_step", counting)
    env = gym.make("evgym/VoltPHEV-v0", action_mode="mode+power", cycles=[short_cycle])
    agent = ECMSAgent(env, params=ECMSParams(lookahead_s=lookahead_s))
    obs, info = env.reset(seed=0)
    for _ in range(5):
        obs, *_, info = env.step(agent.act(obs, info))
    modes, _ = candidate_controls(env.unwrapped.core.power_levels_w)
    assert modes.size == 2 + 3 * 11
    # this step's candidates; with the look-ahead also the ER candidates started in
    # the first future step and every candidate in each of the 5 future steps
    per_step = modes.size + (0 if lookahead_s == 0 else 3 * 11 + 5 * modes.size)
    assert calls == [per_step] * 5


def test_ecms_cost_to_go_matches_brute_force():
    import itertools

    from evgym.agents.ecms import cost_to_go

    rng = np.random.default_rng(3)
    k, m = 3, 4
    steady = rng.uniform(0.0, 10.0, (m, k))
    steady[2, 1] = np.inf  # a candidate that cannot run in one future step
    first = rng.uniform(0.0, 5.0, (k, k))
    between = [rng.uniform(0.0, 5.0, (k, k)) for _ in range(m - 1)]
    got = cost_to_go(first, steady, between)
    for j in range(k):
        best = np.inf
        for seq in itertools.product(range(k), repeat=m):
            total = first[j, seq[0]] + steady[0, seq[0]]
            for n in range(1, m):
                total += between[n - 1][seq[n - 1], seq[n]] + steady[n, seq[n]]
            best = min(best, total)
        assert got[j] == pytest.approx(best, rel=1e-12)
    with pytest.raises(ValueError, match="need 3 transition matrices"):
        cost_to_go(first, steady, between[:2])


def test_ecms_transition_costs_by_hand():
    from evgym.agents.ecms import ECMSParams, transition_costs
    from evgym.physics.engine import transient_penalty_g
    from evgym.vehicles.volt import EV1, FER, HER

    p = load_vehicle("volt")
    e = ECMSParams(switch_penalty_j=1e3, stop_penalty_j=500.0)
    s, dt = 3.0, 1.0
    modes = np.array([EV1, FER, HER])
    on = np.array([False, True, True])
    w = np.array([0.0, 200.0, 250.0])
    tq = np.array([0.0, 80.0, 100.0])
    ke_end = np.array([1000.0, 4000.0, 5000.0])
    ke_start = np.array([1100.0, 4200.0, 5300.0])
    overhead = np.array([np.inf, 7e3, 8e3])
    t = transition_costs(p, e, s, dt, modes, (on, w, tq, ke_end), (on, w, tq, ke_start),
                         overhead)
    lhv = p.engine.fuel_lhv_j_per_kg
    # EV -> EV: the rotating energy's change only; EV -> ER: the start overhead
    assert t[0, 0] == pytest.approx(s * 100.0)
    assert t[0, 1] == 7e3 and t[0, 2] == 8e3
    # ER -> EV: switch + stop + the rotating energy given back, priced at s
    assert t[1, 0] == pytest.approx(1e3 + 500.0 + s * (1100.0 - 4000.0))
    # ER -> ER: switch, rotating energy, transient fuel (none for the same point)
    assert t[1, 1] == pytest.approx(s * 200.0)
    g = float(transient_penalty_g(p.engine, 50.0, 20.0, 200.0)) * 1e-3 * lhv
    assert g > 0.0
    assert t[1, 2] == pytest.approx(1e3 + s * (5300.0 - 4000.0) + g)


def test_ecms_without_lookahead_is_the_instantaneous_minimum(short_cycle):
    from evgym.agents.ecms import ECMSParams, ecms_costs

    env = gym.make("evgym/VoltPHEV-v0", action_mode="mode+power", cycles=[short_cycle])
    agent = ECMSAgent(env, params=ECMSParams(lookahead_s=0.0))
    obs, info = env.reset(seed=0)
    core = env.unwrapped.core
    for _ in range(3):
        obs, *_, info = env.step(agent.act(obs, info))
    state, demand = core.state, core.demand_at()
    got = agent.step_costs(state, demand, 3.0)
    want, _ = ecms_costs(core.params, state, demand, agent.modes, agent.power, 3.0,
                         agent.ecms)
    np.testing.assert_array_equal(got, want)
    # with a look-ahead the same step's costs carry each candidate's cost to go
    ahead = ECMSAgent(env, params=ECMSParams(lookahead_s=10.0))
    with_la = ahead.step_costs(state, demand, 3.0)
    assert with_la.shape == want.shape and np.all(np.isfinite(with_la[:2]))
    ok = np.isfinite(want) & np.isfinite(with_la)
    to_go = with_la[ok] - want[ok]
    assert np.all(to_go > 0.0)  # 10 s of acceleration ahead: every future costs
    assert np.ptp(to_go) > 1e3  # and what comes after depends on this step's choice
    # per-step engine powers ahead (the mode-only ceiling's built-in request) give
    # the same costs when they are the candidates' own powers at every step ...
    same = ahead.step_costs(state, demand, 3.0, modes=ahead.modes, power=ahead.power,
                            power_ahead=lambda f: np.broadcast_to(ahead.power,
                                                                  (f.v0_mps.size, 35)))
    np.testing.assert_array_equal(same, with_la)
    # ... and a subset of candidates is priced on its own (five modes, one power)
    five = np.arange(5)
    power = np.where(five >= 2, 30e3, 0.0)
    sub = ahead.step_costs(state, demand, 3.0, modes=five, power=power)
    assert sub.shape == (5,) and np.all(np.isfinite(sub[:2]))


def _ecms_on(short_cycle, **params):
    from evgym.agents.ecms import ECMSParams

    env = gym.make("evgym/VoltPHEV-v0", action_mode="mode+power", cycles=[short_cycle])
    env.reset(seed=0)
    return ECMSAgent(env, params=ECMSParams(**params))


def test_ecms_soc_gain_grows_as_the_trip_end_nears(short_cycle):
    agent = _ecms_on(short_cycle, s0=3.0, kp=100.0, terminal_horizon_s=120.0)
    target = agent.core.target_soc
    soc = target - 0.003
    # k_p x (1 + 120 / t): 100 x 2 at 120 s to go, 100 x 13 at 10 s, x 121 at the end
    # (time to go taken as at least one 1 s step), clipped to [s_min, s_max] = [0.5, 8]
    assert agent.equivalence_factor(soc, 1.0, 120.0) == pytest.approx(3.0 + 0.6)
    assert agent.equivalence_factor(soc, 1.0, 10.0) == pytest.approx(3.0 + 3.9)
    assert agent.equivalence_factor(soc, 1.0, 0.0) == pytest.approx(8.0)
    assert agent.equivalence_factor(target + 0.001, 1.0, 10.0) == pytest.approx(3.0 - 1.3)
    assert agent.equivalence_factor(target + 0.003, 1.0, 10.0) == pytest.approx(0.5)
    constant = _ecms_on(short_cycle, s0=3.0, kp=100.0, terminal_horizon_s=0.0)
    for t_go in (1000.0, 10.0, None):
        assert constant.equivalence_factor(soc, 1.0, t_go) == pytest.approx(3.0 + 0.3)
    # the agent's own time to go: the 150 s cycle from its start
    assert agent.time_to_go_s() == pytest.approx(150.0)


def test_ecms_soc_reference_leaves_room_for_the_kinetic_energy(short_cycle):
    agent = _ecms_on(short_cycle, regen_reserve_fraction=0.3)
    p = agent.core.params
    target = agent.core.target_soc
    assert agent.soc_reference(0.0) == target
    ke = 0.5 * p.road.equivalent_mass_kg * 30.0 ** 2
    expected = target - 0.3 * ke / (p.battery.nominal_energy_wh * 3600.0)
    assert agent.soc_reference(30.0) == pytest.approx(expected)
    assert 0.003 < target - expected < 0.004  # 0.3 x ~0.8 MJ at 108 km/h, 66 MJ per unit SOC
    assert _ecms_on(short_cycle, regen_reserve_fraction=0.0).soc_reference(30.0) == target


@pytest.mark.parametrize(("name", "value"), [("lookahead_s", -1.0), ("kp", float("nan")),
                                           ("regen_reserve_fraction", -0.1)])
def test_ecms_params_reject_bad_weights(name, value):
    from evgym.agents.ecms import ECMSParams

    with pytest.raises(ValueError, match=f"ECMSParams.{name} must be a finite number"):
        ECMSParams(**{name: value})


def test_ecms_regen_reserve_is_the_share_a_stop_brings_back():
    from evgym.agents.ecms import ECMSParams, regen_share_of_kinetic_energy

    p = load_vehicle("volt")
    share = regen_share_of_kinetic_energy(p, np.array([50.0, 80.0, 110.0]) / 3.6, 1.0)
    assert np.all((share > 0.6) & (share < 0.8)), share
    # a gentler stop gives back less (more of it goes to the road load), from speed too
    gentle = regen_share_of_kinetic_energy(p, np.array([80.0]) / 3.6, 0.5)
    assert gentle[0] < share[1]
    # the A-ECMS's reserve is this share at 1 m/s^2 (module doc), to 0.05
    assert abs(ECMSParams().regen_reserve_fraction - share.mean()) < 0.05
    with pytest.raises(ValueError, match="deceleration > 0"):
        regen_share_of_kinetic_energy(p, 20.0, 0.0)


def test_ecms_keeps_soc_near_target_on_a_short_cycle(short_cycle):
    row, tr = harness.run_episode("volt", "ecms", short_cycle)
    assert row["completed"]
    assert abs(row["final_soc"] - 0.17) < 0.01
    assert tr["soc"].min() > 0.15 + 0.004  # above soc_min (where the env terminates)
    assert row["engine_starts"] >= 1  # the launch needs the engine in CS


@pytest.fixture(scope="module")
def udds_cs_warm():
    rows = harness.evaluate("volt", ["rule-based", "ecms"], ["udds"], mode="cs", warm=True)
    return {r["agent"]: r for r in rows}


def test_ecms_beats_rule_based_on_udds_cs_warm(udds_cs_warm):
    """Measured (`evgym benchmark`, 2026-12-14): rule-based 383.4 g, ECMS 338.7 g
    SOC-corrected (DP 332.4 g); both end within 1.5 % SOC of the target, so the
    comparison is fuel, not mostly SOC correction."""
    rule, ecms = udds_cs_warm["rule-based"], udds_cs_warm["ecms"]
    for r in (rule, ecms):
        assert r["completed"]
        assert abs(r["final_soc"] - 0.17) < 0.015
    assert ecms["soc_corrected_fuel_g"] <= 1.05 * rule["soc_corrected_fuel_g"]
    assert ecms["soc_corrected_fuel_g"] <= rule["soc_corrected_fuel_g"]


# --------------------------------------------------------------------------- SOC correction


def test_soc_correction_against_hand_calculation(udds_cs_warm):
    # 1 % of SOC on the Volt's 18.43 kWh: 184.3 Wh = 663 480 J; at 42.6 MJ/kg and 0.30
    # engine-to-battery efficiency, 663 480 / (42.6e6 x 0.30) kg = 51.9155 g of fuel
    assert ENGINE_TO_BATTERY_EFFICIENCY == 0.30
    assert soc_fuel_equivalent_g(0.01, 18430.0, 42.6e6) == pytest.approx(51.9155, abs=1e-3)
    p = load_vehicle("volt")
    for r in udds_cs_warm.values():
        hand = r["fuel_g"] + ((r["initial_soc"] - r["final_soc"])
                              * p.battery.nominal_energy_wh * 3600.0
                              / (p.engine.fuel_lhv_j_per_kg * 0.30) * 1000.0)
        assert r["soc_corrected_fuel_g"] == pytest.approx(hand, rel=1e-9)
        assert r["soc_corrected_fuel_g"] - r["fuel_g"] == pytest.approx(
            r["soc_correction_g"], rel=1e-9)
        assert "J1711" in r["soc_correction_method"]


def test_mpge_against_hand_calculation(short_cycle):
    row, _ = harness.run_episode("bolt", "max-regen", short_cycle)
    miles = row["distance_km"] / 1.609344
    assert row["mpge"] == pytest.approx(miles / (row["battery_kwh"] / 33.705), rel=1e-9)
    assert row["wh_per_km"] == pytest.approx(1000.0 * row["battery_kwh"] / row["distance_km"],
                                             rel=1e-9)


# --------------------------------------------------------------------------- harness


def test_harness_schema_volt(short_cycle):
    rows = harness.evaluate("volt", ["rule-based", "ecms"], [short_cycle], seeds=2)
    assert [r["agent"] for r in rows] == ["rule-based", "ecms"]
    for r in rows:
        assert REQUIRED_KEYS <= set(r)
        assert r["vehicle"] == "volt" and r["cycle"] == "short" and r["mode"] == "cs"
        assert r["seeds"] == 2 and r["seed_list"] == [0, 1]
        assert r["std"]["fuel_g"] == pytest.approx(0.0, abs=1e-9)  # deterministic agents
        assert set(r["penalties_g"]) == VOLT_PENALTIES
        assert r["gap_to_dp"] is None
        assert r["cost_metric"] == "soc_corrected_fuel_g"
        assert r["initial_soc"] == pytest.approx(0.17)
        assert r["trace"]["soc"].shape == (151,)
        assert abs(r["energy_audit_error"]) < 1e-6
    harness.add_gap_to_dp(rows, {"short": rows[0]["cost"]})
    assert rows[0]["gap_to_dp"] == pytest.approx(0.0)
    assert rows[1]["gap_to_dp"] == pytest.approx(rows[1]["cost"] / rows[0]["cost"] - 1.0)
    text = json.dumps({"results": harness.json_rows(rows)}, allow_nan=False)
    assert "trace" not in json.loads(text)["results"][0]


def test_harness_schema_bev_and_cd(short_cycle):
    rows = harness.evaluate("bolt2", ["best-gear"], [short_cycle], mode="cd")
    r = rows[0]
    assert REQUIRED_KEYS <= set(r)
    assert r["fuel_g"] == 0.0 and r["soc_corrected_fuel_g"] is None
    assert r["cost_metric"] == "battery_kwh" and r["cost"] == r["battery_kwh"]
    assert r["initial_soc"] == pytest.approx(0.9) and r["mode"] == "cd"
    volt_cd = harness.evaluate("volt", ["ecms"], [short_cycle], mode="cd")[0]
    assert volt_cd["initial_soc"] == pytest.approx(0.9)
    assert volt_cd["fuel_g"] == 0.0  # charge depleting: all electric


def test_harness_gap_to_dp_row(short_cycle):
    rows = harness.evaluate("bolt2", ["max-regen", "dp"], [short_cycle])
    by = {r["agent"]: r for r in rows}
    assert by["dp"]["gap_to_dp"] == 0.0
    assert by["max-regen"]["gap_to_dp"] >= -1e-3


def test_gap_at_dp_costate_against_hand_calculation():
    """Both runs' SOC change priced at the DP row's costate (g per unit SOC)."""
    def row(agent, fuel, soc_end, **extra):
        return {"agent": agent, "vehicle": "volt", "cycle": "c", "mode": "cs",
                "fuel_g": fuel, "initial_soc": 0.17, "final_soc": soc_end,
                "cost": fuel + 5000.0 * (0.17 - soc_end),
                "cost_metric": "soc_corrected_fuel_g", **extra}

    rows = [row("dp", 300.0, 0.169, dp_costate_g_per_soc=4000.0),
            row("charger", 330.0, 0.19), row("drainer", 250.0, 0.16)]
    harness.add_gap_to_dp(rows)
    dp_c = 300.0 + 4000.0 * 0.001  # 304 g
    assert rows[0]["gap_to_dp_at_costate"] == pytest.approx(0.0)
    assert rows[1]["gap_to_dp_at_costate"] == pytest.approx((330.0 - 80.0) / dp_c - 1.0)
    assert rows[2]["gap_to_dp_at_costate"] == pytest.approx((250.0 + 40.0) / dp_c - 1.0)
    # J1711 (5000 g per unit SOC here) credits the charger more than the DP's marginal
    assert rows[1]["gap_to_dp"] == pytest.approx((330.0 - 100.0) / 305.0 - 1.0)
    assert rows[1]["gap_to_dp"] < rows[1]["gap_to_dp_at_costate"]
    # no DP costate on the cycle: None; BEV rows get no such field
    bev = {"agent": "max-regen", "vehicle": "bolt", "cycle": "c", "mode": "cs",
           "cost": 1.2, "cost_metric": "battery_kwh"}
    lone = [row("charger", 330.0, 0.19), bev]
    harness.add_gap_to_dp(lone)
    assert lone[0]["gap_to_dp_at_costate"] is None
    assert "gap_to_dp_at_costate" not in bev


def test_harness_errors():
    with pytest.raises(ValueError, match="unknown agent 'nosuch'.*known: .*ecms"):
        harness.evaluate("volt", ["nosuch"], ["udds"])
    with pytest.raises(ValueError, match="does not drive the bolt"):
        harness.evaluate("bolt", ["ecms"], ["udds"])
    with pytest.raises(ValueError, match="unknown cycle"):
        harness.evaluate("volt", ["ecms"], ["udsd"])
    with pytest.raises(ValueError, match="mode must be one of"):
        harness.evaluate("volt", ["ecms"], ["udds"], mode="xx")


@pytest.mark.parametrize(("vehicle", "spec"), [("volt", "ecms:s0=3"), ("volt", "rule-based:x"),
                                               ("bolt", "max-regen:fast")])
def test_an_argument_to_an_agent_that_takes_none_is_an_error(vehicle, spec):
    """Not silently dropped: the spec fails before any run, naming the agent."""
    name = spec.split(":")[0]
    with pytest.raises(ValueError, match=f"agent '{name}' takes no argument after ':', "
                                         f"got '{spec}'"):
        harness.evaluate(vehicle, ["dp", spec], ["udds"])
    _, _, env_id, kind = harness.resolve_vehicle(vehicle)
    env = gym.make(env_id, vehicle=vehicle, cycles=["udds"],
                   **harness.agent_env_kwargs(name, kind, env_id))
    try:
        with pytest.raises(ValueError, match="takes no argument"):
            make_agent(spec, env)
        assert make_agent(name, env).env is env  # the plain name builds
    finally:
        env.close()


def test_register_agent_names_are_case_insensitive_and_checked():
    from evgym.agents import protocol

    protocol.register_agent("Rule-Copy[X=1]", protocol._REGISTRY["rule-based"][0],
                            vehicles=("volt",))
    try:
        assert protocol.agent_info("rule-copy[x=1]")[0] == "rule-copy[x=1]"
        assert protocol.agent_info("RULE-COPY[X=1]")[0] == "rule-copy[x=1]"
    finally:
        del protocol._REGISTRY["rule-copy[x=1]"]
    for bad in ("", "  ", "ppo:mine", "a,b"):
        with pytest.raises(ValueError, match="agent name must be non-empty"):
            protocol.register_agent(bad, ECMSAgent)


def test_register_agent_does_not_silently_replace_an_agent():
    from evgym.agents import protocol

    before = dict(protocol._REGISTRY)
    for taken in ("dp", "ECMS", " rule-based "):
        with pytest.raises(ValueError, match="already registered.*replace=True"):
            protocol.register_agent(taken, ECMSAgent)
    assert protocol._REGISTRY == before
    # a user's registration before the built-ins are loaded is refused too, not
    # overwritten when they load
    import subprocess
    import sys

    code = ("from evgym.agents.protocol import register_agent, make_agent\n"
            "try:\n    register_agent('dp', object)\n"
            "except ValueError as exc:\n    print('refused:', exc)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.startswith("refused: agent 'dp' is already registered"), out
    protocol.register_agent("ecms-copy", ECMSAgent)
    try:
        protocol.register_agent("ecms-copy", ECMSAgent, vehicles=("volt",), replace=True)
        assert protocol.agent_info("ecms-copy")[2] == ("volt",)
    finally:
        del protocol._REGISTRY["ecms-copy"]


def test_a_run_that_empties_the_battery_gets_no_gap_and_is_flagged(tmp_path):
    from evgym.agents import protocol
    from evgym.agents.protocol import Agent

    class ElectricOnly(Agent):
        """EV1 all the way: charge sustaining from SOC 0.17 it reaches soc_min."""

        name = "ev-only"
        action_mode = "mode"
        vehicles = ("volt",)

        def act(self, obs, info):
            return 0  # EV1

    protocol.register_agent("ev-only", ElectricOnly, action_mode="mode", vehicles=("volt",))
    try:
        rows = harness.evaluate("volt", ["ev-only", "rule-based"], ["udds"], mode="cs")
    finally:
        del protocol._REGISTRY["ev-only"]
    ev, rule = rows
    assert ev["completed"] is False and rule["completed"] is True
    assert ev["duration_s"] < ev["cycle_duration_s"] == rule["duration_s"]
    # no DP row here: give the gap a reference cost; the short run still gets none
    harness.add_gap_to_dp(rows, {"udds": 300.0})
    assert ev["gap_to_dp"] is None and rule["gap_to_dp"] is not None
    assert "incomplete" in harness.table_rows([ev])[1][0]
    notes = harness.caveats(rows)
    assert len(notes) == 1 and "Battery empty before the end" in notes[0]
    assert f"ev-only on udds after {ev['duration_s']:.0f} s of 1369 s" in notes[0]
    assert "Battery empty before the end" in harness.write_report(rows, tmp_path).read_text()


def test_report_writes_table_and_plots(short_cycle, tmp_path):
    rows = harness.evaluate("volt", ["rule-based", "ecms"], [short_cycle])
    rows += harness.evaluate("bolt2", ["best-gear"], [short_cycle])
    path = harness.write_report(rows, tmp_path / "rep")
    text = path.read_text()
    assert "| rule-based | short | cs |" in text and "best-gear" in text
    pngs = sorted(p.name for p in (tmp_path / "rep").glob("*.png"))
    assert pngs == ["energy_bolt2_cs.png", "energy_volt_cs.png", "engine_volt_cs.png",
                    "modes_bolt2_cs.png", "modes_volt_cs.png", "soc_bolt2_cs.png",
                    "soc_volt_cs.png"]
    for name in pngs:
        assert (tmp_path / "rep" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"({name})" in text


# --------------------------------------------------------------------------- CLI


def _parser():
    parser = argparse.ArgumentParser(prog="evgym")
    sub = parser.add_subparsers(dest="command")
    evaluate_cmd.add_parser(sub)
    return parser


def test_cli_evaluate_json(short_cycle, capsys):
    args = _parser().parse_args(["evaluate", "--vehicle", "volt", "--agents",
                                 "rule-based,ecms", "--cycles", short_cycle, "--json"])
    assert args.func is evaluate_cmd.run
    rc = evaluate_cmd.run(args)
    out, err = capsys.readouterr()
    assert rc == 0, err
    results = json.loads(out)["results"]  # stdout is exactly one JSON object
    assert [r["agent"] for r in results] == ["rule-based", "ecms"]
    for r in results:
        assert REQUIRED_KEYS <= set(r)


@pytest.mark.parametrize(("argv", "message"), [
    (["--vehicle", "volt", "--agents", "rule-based,nosuch"], "unknown agent 'nosuch'"),
    (["--vehicle", "bolt", "--agents", "ecms"], "does not drive the bolt"),
    (["--vehicle", "volt", "--agents", "ecms", "--cycles", "udds,nope"], "unknown cycle"),
    (["--vehicle", "volt", "--agents", "dp", "--mode", "cd"], "charge-sustaining optimum"),
    (["--vehicle", "volt", "--agents", "ecms:kp=60"], "agent 'ecms' takes no argument"),
])
def test_cli_evaluate_errors(argv, message, capsys):
    rc = cli_main(["evaluate", *argv])  # the command raises; the CLI reports
    _, err = capsys.readouterr()
    assert rc == 2
    assert message in err and err.startswith("evgym: error:")
    if "unknown agent" in message:
        assert "known:" in err and "ecms" in err and "rule-based" in err


# --------------------------------------------------------------------------- best-gear


def test_best_gear_shift_map_has_one_crossing_line():
    m = shift_map(load_vehicle("bolt2"))
    best = m.best_gear
    assert best.shape == (m.speed_mps.size, m.wheel_torque_nm.size)
    for j in range(best.shape[1]):  # along speed at every wheel torque (where feasible)
        row = best[:, j][best[:, j] >= 0]
        assert np.all(np.diff(row) >= 0), m.wheel_torque_nm[j]  # first gear, then second
    for i in range(best.shape[0]):  # along motoring torque at every speed
        col = best[i, m.wheel_torque_nm > 0]
        col = col[col >= 0]
        assert np.all(np.diff(col) <= 0), m.speed_mps[i]  # second gear, then first
    # where both gears can carry the torque over a speed range, the shift line crosses
    # it once, at a speed that rises with torque (41 km/h at 200 N m at the wheel, first
    # gear's top speed 97 km/h from ~1000 N m)
    band = (m.wheel_torque_nm > 100.0) & (m.wheel_torque_nm < 1600.0)
    for j in np.flatnonzero(band):
        row = best[:, j][best[:, j] >= 0]
        assert np.count_nonzero(np.diff(row)) == 1, m.wheel_torque_nm[j]
    line = m.shift_speed_mps()[band]
    assert np.all(np.isfinite(line)) and np.all(np.diff(line) >= 0)

    def at(v_kph, t_nm):
        i = int(np.argmin(np.abs(m.speed_mps - v_kph / 3.6)))
        j = int(np.argmin(np.abs(m.wheel_torque_nm - t_nm)))
        return int(best[i, j])

    assert at(20.0, 1500.0) == 0  # low speed, high torque: first gear
    assert at(110.0, 300.0) == 1  # high speed, light load: second gear
    assert at(110.0, 1500.0) == 1  # first gear would overspeed the machine


def test_best_gear_saves_energy_over_max_regen_on_udds():
    rows = {r["agent"]: r for r in harness.evaluate("bolt2", ["best-gear", "max-regen"],
                                                    ["udds"])}
    assert rows["best-gear"]["battery_kwh"] < rows["max-regen"]["battery_kwh"]
    assert rows["best-gear"]["mode_switches"] <= 20  # hysteresis: no toggling


def test_volt_dp_refused_in_charge_depleting_mode():
    with pytest.raises(ValueError, match="charge-sustaining optimum.*mode 'cs'"):
        harness.evaluate("volt", ["rule-based", "dp"], ["udds"], mode="cd")


def test_cold_start_dp_rows_carry_a_caveat(short_cycle, tmp_path):
    rows = harness.evaluate("volt", ["rule-based", "dp"], [short_cycle], warm=False)
    assert {r["kind"] for r in rows} == {"volt"}
    notes = harness.caveats(rows)
    assert len(notes) == 1 and "DP from a cold start" in notes[0]
    assert harness.caveats(harness.evaluate("volt", ["dp"], [short_cycle])) == []
    md = harness.write_report(rows, tmp_path).read_text()
    assert "DP from a cold start" in md


@pytest.mark.parametrize("policy, spec, message", [
    ("volt-ppo-mode", "ppo", "was trained on evgym/VoltPHEV-v0; it cannot drive "
                             "evgym/Bolt2Speed-v0"),
    ("bolt2-ppo", "sac", "was trained with PPO (its report.json); use 'ppo:"),
])
def test_policy_of_another_env_or_algorithm_is_refused_before_any_run(capsys, policy, spec,
                                                                       message):
    pytest.importorskip("stable_baselines3")
    from pathlib import Path

    import evgym.agents

    folder = Path(evgym.agents.__file__).parent / "pretrained" / policy
    rc = cli_main(["evaluate", "--vehicle", "bolt2", "--agents", f"best-gear,{spec}:{folder}",
                   "--cycles", "udds"])
    _, err = capsys.readouterr()
    assert rc == 2
    assert message in err
    assert "best-gear on udds" not in err  # refused before the first run


def test_a_file_that_is_not_a_model_is_refused(capsys, tmp_path):
    # a file that is not a saved model, beside a training report
    notes = tmp_path / "README.txt"
    notes.write_text("notes")
    (tmp_path / "report.json").write_text('{"algo": "ppo", "env_id": "evgym/BoltBEV-v0"}')
    rc = cli_main(["evaluate", "--vehicle", "bolt2", "--agents", f"ppo:{notes}", "--cycles",
                   "udds"])
    _, err = capsys.readouterr()
    assert rc == 2 and "is not a saved SB3 model (a .zip)" in err


def test_a_policy_saved_under_the_old_package_name_loads_from_evgym_agents():
    # volt-ppo-dp was saved when the agents layer was the top-level package `agents`:
    # its feature extractor is pickled as agents.imitation.Standardize. It must come
    # back as evgym.agents' class (not a second copy imported from a checkout's
    # agents/ folder, nor an error where no top-level agents exists)
    pytest.importorskip("stable_baselines3")
    import sys
    import zipfile
    from pathlib import Path

    from stable_baselines3 import PPO

    import evgym.agents
    from evgym.agents.imitation import Standardize
    from evgym.agents.sb3_agents import load_sb3_model

    path = Path(evgym.agents.__file__).parent / "pretrained" / "volt-ppo-dp" / "model.zip"
    with zipfile.ZipFile(path) as zf:
        assert b"agents.imitation" in zf.read("data")  # the old name is what is stored
    model = load_sb3_model(PPO, path)
    assert type(model.policy.features_extractor) is Standardize
    assert "agents" not in sys.modules and "agents.imitation" not in sys.modules


def test_make_agent_refuses_an_agent_of_another_vehicle():
    volt = gym.make("evgym/VoltPHEV-v0")
    bolt2 = gym.make("evgym/Bolt2Speed-v0")
    with pytest.raises(ValueError, match="agent 'max-regen' does not drive a VOLT env"):
        make_agent("max-regen", volt)
    with pytest.raises(ValueError, match="agent 'ecms' does not drive a BEV env"):
        make_agent("ecms", bolt2)


def test_register_agent_takes_the_class_attributes_and_dp_presets_ignore_case():
    from evgym.agents import protocol
    from evgym.agents.dp import DPAgent

    class Coast(protocol.Agent):
        name, action_mode, vehicles = "coast", "regen", ("bev",)

        def act(self, obs, info):
            return np.zeros(1, np.float32)

    protocol.register_agent("coast", Coast)
    try:
        assert protocol.agent_info("coast") == ("coast", "regen", ("bev",))
        with pytest.raises(ValueError, match="does not drive"):
            harness.check_agents(["coast"], "volt", "volt")
    finally:
        del protocol._REGISTRY["coast"]
    env = gym.make("evgym/Bolt2Speed-v0")
    agent = make_agent("dp: Coarse", env)
    assert isinstance(agent, DPAgent) and agent.dp_kwargs["passes"] == 1
    with pytest.raises(ValueError, match="disagree"):
        make_agent("dp:coarse", env, preset="fine")


def test_two_cycles_of_one_name_are_refused():
    from evgym.cycles import cycle_from_arrays

    t = np.arange(31.0)
    v = np.minimum(t, 30.0 - t).clip(0.0) * 0.8
    a, b = cycle_from_arrays(t, v), cycle_from_arrays(t, 1.5 * v)  # both "custom"
    with pytest.raises(ValueError, match="cycles must have distinct names.*'custom'"):
        harness.evaluate("bolt", ["max-regen", "dp"], [a, b])


def _plugin_dist(tmp_path, entry_points: str) -> dict:
    """A made-up installed package (a module and its dist-info) on PYTHONPATH."""
    (tmp_path / "evgym_plugin_demo.py").write_text(
        "from evgym.agents.protocol import Agent\n\n\n"
        "class FullRegen(Agent):\n"
        "    name = 'full-regen-demo'\n"
        "    action_mode = 'regen'\n"
        "    vehicles = ('bev',)\n\n"
        "    def act(self, obs, info):\n"
        "        return self.env.action_space.high\n", encoding="utf-8")
    dist = tmp_path / "evgym_plugin_demo-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: evgym-plugin-demo\n"
                                   "Version: 0.1\n", encoding="utf-8")
    (dist / "entry_points.txt").write_text(entry_points, encoding="utf-8")
    import os

    return {**os.environ, "PYTHONPATH": str(tmp_path)}


def test_an_installed_package_contributes_agents_through_entry_points(tmp_path):
    import subprocess
    import sys

    env = _plugin_dist(tmp_path, "[evgym.agents]\n"
                                 "full-regen-demo = evgym_plugin_demo:FullRegen\n"
                                 "broken-demo = evgym_plugin_demo:NoSuchThing\n"
                                 "dp = evgym_plugin_demo:FullRegen\n")
    code = ("import warnings, gymnasium as gym, evgym\n"
            "from evgym.agents.protocol import make_agent, registered_agents\n"
            "with warnings.catch_warnings(record=True) as caught:\n"
            "    warnings.simplefilter('always')\n"
            "    names = registered_agents()\n"
            "print('full-regen-demo' in names, 'broken-demo' in names)\n"
            "for w in caught:\n    print('warning:', w.message)\n"
            "env = gym.make('evgym/BoltBEV-v0')\n"
            "agent = make_agent('full-regen-demo', env)\n"
            "obs, info = env.reset(seed=0)\n"
            "print(type(agent).__name__, float(agent.act(obs, info)[0]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "True False"
    warned = "\n".join(lines[1:-1])
    # the broken entry point is named with its error; the one that would take a
    # built-in's name is refused, and the built-in dp stays
    assert "broken-demo = 'evgym_plugin_demo:NoSuchThing'" in warned and "AttributeError" in warned
    assert "entry point dp = " in warned and "already registered" in warned
    assert lines[-1] == "FullRegen 1.0"


def test_the_cli_finds_a_plugin_agent_without_an_import(tmp_path):
    import subprocess
    import sys

    env = _plugin_dist(tmp_path, "[evgym.agents]\nfull-regen-demo = evgym_plugin_demo:FullRegen\n")
    cycle = tmp_path / "short.csv"
    cycle.write_text("time_s,speed_kph\n" + "".join(
        f"{t},{min(t, 20) * 2.5 if t < 40 else max(0, 50 - (t - 40) * 2.5)}\n"
        for t in range(61)), encoding="utf-8")
    out = subprocess.run([sys.executable, "-m", "evgym.cli", "evaluate", "--vehicle", "bolt",
                          "--agents", "full-regen-demo,max-regen", "--cycles", str(cycle),
                          "--json"], capture_output=True, text=True, env=env, cwd=tmp_path,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    import json

    rows = {r["agent"]: r for r in json.loads(out.stdout)["results"]}
    # full regeneration on the BEV is what max-regen does: the same energy
    assert rows["full-regen-demo"]["battery_kwh"] == pytest.approx(rows["max-regen"]["battery_kwh"],
                                                                   rel=1e-12)
