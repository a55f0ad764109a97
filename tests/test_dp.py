"""Tests of the dynamic-programming optimum (agents/dp.py).

- the backward recursion against brute-force enumeration of every action sequence
  on a tiny synthetic cycle: exactly, on the DP's own quantised model (SOC snapped
  to the nearest node), and closely, on the exact physics;
- the DP's actions replayed through the physics and through the envs reproduce the
  DP cost (within 1 %; the forward pass exactly);
- DP beats the rule-based supervisor / best-gear rule on short cycles;
- the value converges as the SOC grid is refined.

Coarse grids and short cycles keep the whole file well under a minute and a half.
"""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest

import evgym  # noqa: F401  (registers the ids)
from evgym.agents.dp import (
    BIG_G,
    CycleDemands,
    DPAgent,
    VoltControlSet,
    VoltDPPolicy,
    _nearest_index,
    clear_cache,
    dp_bev,
    dp_bolt2,
    dp_settings,
    dp_volt_cs,
)
from evgym.agents.protocol import make_agent, registered_agents
from evgym.cycles import cycle_from_arrays, load_cycle
from evgym.simulate import simulate_bev, simulate_volt
from evgym.vehicles.bev import BEVControls, bev_step, feasible_gear
from evgym.vehicles.bev import initial_state as bev_initial_state
from evgym.vehicles.loader import load_vehicle
from evgym.vehicles.volt import VoltControls, VoltState, volt_step, warm_state

VOLT = load_vehicle("volt")
BOLT2 = load_vehicle("bolt2")
# 6 steps: pull away hard, then cruise at 15 m/s (the engine is worth starting)
TINY = cycle_from_arrays(np.arange(7.0), [0.0, 4.0, 8.0, 12.0, 15.0, 15.0, 15.0],
                         name="tiny")
# 80 s: accelerate to 20 m/s, cruise, brake (engine use, regen, a gear choice)
SHORT = cycle_from_arrays(
    np.arange(81.0), np.interp(np.arange(81.0), [0, 15, 60, 80], [0, 20, 20, 0]),
    name="short")
SEGMENT = load_cycle("udds").segment(160.0, 320.0)  # the first UDDS hill, 160 s


def _tile(state, reps):
    def rep(a):
        return np.repeat(np.asarray(a), reps, axis=0)

    return type(state)(type(state.battery)(*[rep(a) for a in state.battery]),
                       *[rep(a) for a in state[1:]])


def _take(state, idx):
    return type(state)(type(state.battery)(*[np.asarray(a)[idx] for a in state.battery]),
                       *[np.asarray(a)[idx] for a in state[1:]])


# --------------------------------------------------------------------------- Volt vs brute force


def test_volt_dp_equals_brute_force_on_its_quantised_model():
    """With SOC snapped to the nearest node the DP is the exact optimum of a finite
    system; enumerating all 8^6 action sequences of that system finds the same cost,
    and the DP's greedy path through it attains it."""
    grid = np.linspace(0.166, 0.174, 17)
    r = dp_volt_cs(VOLT, TINY, soc_grid=grid, n_power_levels=2, interpolation="nearest",
                   terminal="constraint", passes=1, keep_tables=True)
    ctrl = VoltControlSet.build(VOLT, 2)
    c = ctrl.size
    assert c == 8
    g = r.soc_grid
    j_end = r.terminal_cost(g)
    s0 = int(np.flatnonzero(np.isclose(g, r.initial_soc))[0])
    # brute force over every sequence, prefix by prefix (the last step: 8^6 = 262144)
    s_idx, cls, cost = np.array([s0]), np.array([0]), np.array([0.0])
    for st in r.stages:
        s_idx = np.repeat(s_idx, c)
        prev = np.repeat(cls, c)
        cost = np.repeat(cost, c)
        cur = np.tile(np.arange(c), cls.size)
        bad = st.bad_st[s_idx, cur] | st.bad_pair[prev, cur]
        cost = cost + st.cost_st[s_idx, cur] + st.dcost[prev, cur] + BIG_G * bad
        s_idx = _nearest_index(g, st.socn_st[s_idx, cur] + st.dsoc[prev, cur])
        cls = cur
    total = cost + j_end[s_idx]
    assert total.size == c ** TINY.n_steps
    best = float(total.min())
    assert best < BIG_G  # a feasible optimum
    assert r.cost_g == pytest.approx(best, rel=1e-12, abs=1e-9)
    # the DP's own policy through the quantised model reaches the same cost
    s, prev, acc = s0, 0, 0.0
    tables = r.cost_to_go
    for k, st in enumerate(r.stages):
        bad = st.bad_st[s] | st.bad_pair[prev]
        stage = st.cost_st[s] + st.dcost[prev] + BIG_G * bad
        nxt = _nearest_index(g, st.socn_st[s] + st.dsoc[prev])
        q = stage + tables[k + 1][nxt, np.arange(c)]
        u = int(np.argmin(q))
        acc += stage[u]
        s, prev = int(nxt[u]), u
    assert acc + j_end[s] == pytest.approx(best, rel=1e-12, abs=1e-9)


def _volt_exact_brute_force(cycle, n_power_levels, terminal_cost):
    """Least fuel + terminal cost over every action sequence, exact physics."""
    ctrl = VoltControlSet.build(VOLT, n_power_levels)
    c = ctrl.size
    d = CycleDemands.from_cycle(cycle, 22.0)
    state = warm_state(VOLT, 1, soc=VOLT.charge_sustaining.target_soc, temp_c=22.0)
    cost = np.zeros(1)
    first = np.zeros(1, dtype=np.int64)
    for k in range(d.n_steps):
        m = cost.size
        state = _tile(state, c)
        cur = np.tile(np.arange(c), m)
        res, state = volt_step(VOLT, state, d.at([k], m * c),
                               VoltControls(ctrl.mode[cur], ctrl.power_w[cur], np.ones(m * c)))
        bad = (np.maximum(res.unmet_power_w, 0.0) > 1.0) | (res.soc <= VOLT.battery.soc_min)
        cost = np.repeat(cost, c) + res.fuel_g + BIG_G * bad
        first = cur if k == 0 else np.repeat(first, c)
    total = cost + terminal_cost(state.battery.soc)
    return float(total.min())


def test_volt_dp_close_to_brute_force_on_exact_physics():
    """Linear interpolation, fine grid: the DP's replayed cost lies within 0.5 % of the
    best of all 8^6 sequences through the exact physics (and never below it: it is
    one of them); its value within 2 %. (The value's error here is the class model's:
    the engine is started straight into 75 kW, cannot reach it within the step, and
    the next step's transient starts from the reduced torque, while the class assumes
    the held point; with the env's 11 levels such starts are rare.) The grid: 161
    nodes over 0.01 of SOC. A switch's clutch-sync energy (tens of kJ here) moves SOC
    by several spacings of a 41-node grid, where the replay came out 1.7 % above the
    best (81 nodes: 1.2 %, 161 and 321: 0.18 %)."""
    r = dp_volt_cs(VOLT, TINY, soc_grid=np.linspace(0.165, 0.175, 161), n_power_levels=2,
                   terminal="constraint", passes=1)
    best = _volt_exact_brute_force(TINY, 2, r.terminal_cost)
    assert r.forward_cost_g >= best - 1e-9
    assert r.forward_cost_g == pytest.approx(best, rel=5e-3)
    assert r.cost_g == pytest.approx(best, rel=0.02)


# --------------------------------------------------------------------------- Volt replay


def _replay_volt_physics(r, cycle):
    d = CycleDemands.from_cycle(cycle, 22.0)
    state = warm_state(VOLT, 1, soc=r.initial_soc, temp_c=22.0)
    ctrl = VoltControlSet.build(VOLT, r.n_power_levels)
    fuel = 0.0
    for k in range(d.n_steps):
        idx = ctrl.index(*r.actions[k])
        res, state = volt_step(VOLT, state, d.at([k], 1),
                               VoltControls(ctrl.mode[idx:idx + 1], ctrl.power_w[idx:idx + 1],
                                            np.ones(1)))
        fuel += float(res.fuel_g[0])
    return fuel, float(state.battery.soc[0])


def _terminal(r, soc):
    return float(r.terminal_cost(soc))


# 121 SOC nodes, one pass: the replay within 1 % on this segment. Coarser grids are
# pessimistic on a segment this short (docs/dp.md): one pass gives value - replay
# +1.9 % at 61 nodes, +0.3 % at 121, -0.2 % at 241 (a switch's clutch-sync energy
# moves SOC by up to a few 61-node spacings; before it was booked, 61 nodes gave 0.5 %)
SEGMENT_SETTINGS = {"n_soc": 121, "passes": 1}


@pytest.fixture(scope="module")
def segment_dp():
    return dp_volt_cs(VOLT, SEGMENT, **SEGMENT_SETTINGS)


def test_volt_replay_through_physics_reproduces_dp_cost(segment_dp):
    r = segment_dp
    fuel, soc = _replay_volt_physics(r, SEGMENT)
    assert fuel == pytest.approx(r.fuel_g, rel=1e-12)  # the forward pass, exactly
    assert soc == pytest.approx(r.final_soc, abs=1e-12)
    assert fuel + _terminal(r, soc) == pytest.approx(r.cost_g, rel=0.01)
    assert r.infeasible_steps == 0
    assert r.fuel_g > 10.0  # the engine runs on this hill


def test_volt_replay_through_env_reproduces_dp_cost(segment_dp):
    clear_cache()
    env = gym.make("evgym/VoltPHEV-v0", action_mode="mode+power", cycles=[SEGMENT])
    agent = make_agent("dp", env, **SEGMENT_SETTINGS)
    assert isinstance(agent, DPAgent)
    agent.reset(seed=0)
    obs, info = env.reset(seed=0)
    fuel, n = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs, info))
        fuel += info["fuel_g"]
        n += 1
        if terminated or truncated:
            break
    r = agent.plan
    assert n == SEGMENT.n_steps and not terminated
    assert fuel == pytest.approx(r.fuel_g, rel=1e-12)
    assert info["soc"] == pytest.approx(r.final_soc, abs=1e-12)
    assert fuel + _terminal(r, info["soc"]) == pytest.approx(r.cost_g, rel=0.01)
    # the same plan as the stand-alone DP on the same cycle (the env's demands agree)
    assert r.fuel_g == pytest.approx(segment_dp.fuel_g, rel=1e-9)
    # a second episode reuses the cached plan
    agent.reset(seed=1)
    env.reset(seed=1)
    first = agent.act(None, {})
    assert agent.plan is r
    assert np.array_equal(first, r.actions[0])


def test_volt_dp_policy_is_the_plan_on_its_trajectory_and_answers_off_it():
    env = gym.make("evgym/VoltPHEV-v0", action_mode="mode+power", cycles=[SHORT])
    env.reset(seed=0)
    core = env.unwrapped.core
    r = dp_volt_cs(VOLT, CycleDemands.from_core(core), initial_state=core.state, n_soc=21,
                   passes=1, keep_tables=True)
    policy = VoltDPPolicy(VOLT, r)
    for k in range(SHORT.n_steps):  # along the plan: the plan's action, step by step
        a = policy(core.state, core.demand_at(), k)
        assert a.shape == (1, 2) and np.array_equal(a[0], r.actions[k]), k
        env.step(a[0])
    assert core.state.battery.soc[0] == pytest.approx(r.final_soc, abs=1e-12)
    # a batch of states off the plan, each at its own step: finite costs, one action
    # per state, and from the SOC floor it does not drive EV up the hill
    states = _tile(warm_state(VOLT, 1, soc=0.17), 3)
    states = states._replace(battery=states.battery._replace(
        soc=np.array([0.151, 0.17, 0.2])))
    steps = [10, 20, 30]
    demand = CycleDemands.from_cycle(SHORT).at(steps, 1)
    costs = policy.control_costs(states, demand, steps)
    assert costs.shape == (3, policy.ctrl.size) and np.isfinite(costs).all()
    a = policy(states, demand, steps)
    assert a.shape == (3, 2) and a[0, 0] >= 2  # engine on at the floor (LER/FER/HER)
    # each state is priced with its own step's cost-to-go: the rows are those of
    # the states one at a time
    for j, k in enumerate(steps):
        one = _take(states, [j])
        np.testing.assert_allclose(
            policy.control_costs(one, CycleDemands.from_cycle(SHORT).at([k], 1), k)[0],
            costs[j], rtol=1e-12)
    with pytest.raises(ValueError, match="step k"):
        policy(states, demand, SHORT.n_steps)
    with pytest.raises(ValueError, match="keep_tables=True"):
        VoltDPPolicy(VOLT, dp_volt_cs(VOLT, TINY, n_soc=11, passes=1))


def test_volt_dp_beats_rule_based_supervisor(segment_dp):
    rule = simulate_volt(VOLT, SEGMENT, mode="cs", cold_start=False).summary()
    assert segment_dp.soc_corrected_fuel_g < rule["soc_corrected_fuel_g"]
    assert segment_dp.final_soc >= segment_dp.target_soc - 1e-3


def test_volt_grid_refinement_converges():
    """Cost vs SOC nodes (one pass): the value falls towards the replayed cost as the
    grid is refined (linear interpolation of a convex cost-to-go is pessimistic),
    successive changes shrink, and the value-replay gap closes."""
    results = [dp_volt_cs(VOLT, SHORT, n_soc=n, passes=1) for n in (21, 41, 81)]
    values = [r.cost_g for r in results]
    assert values[0] > values[1] > values[2]
    assert abs(values[2] - values[1]) < abs(values[1] - values[0])
    gaps = [abs(r.replay_gap) for r in results]
    assert gaps[0] > gaps[1] > gaps[2]
    for r in results:  # the replay (forward pass) is never above the value by much
        assert r.forward_cost_g <= r.cost_g * 1.01


def test_volt_terminal_soc_corrected_and_errors():
    r = dp_volt_cs(VOLT, SHORT, n_soc=11, terminal="soc-corrected")
    assert np.isfinite(r.cost_g) and r.actions.shape == (SHORT.n_steps, 2)
    with pytest.raises(ValueError, match="terminal must be one of"):
        dp_volt_cs(VOLT, TINY, terminal="hard")
    with pytest.raises(TypeError, match="VoltParams"):
        dp_volt_cs(BOLT2, TINY)
    with pytest.raises(ValueError, match="preset must be one of"):
        dp_settings("ultra")


def test_volt_default_grid_refuses_a_charge_depleting_start():
    # the default grid keeps its node count; stretched from SOC 0.9 it is 0.013 SOC
    # apart, no optimum: dp_volt_cs and the DP agent on such an env refuse it
    with pytest.raises(ValueError, match="far above the charge-sustaining target"):
        dp_volt_cs(VOLT, TINY, init_soc=0.9)
    env = gym.make("evgym/VoltPHEV-v0", action_mode="mode+power", cycles=[TINY])
    obs, info = env.reset(seed=0, options={"init_soc": 0.9})
    agent = make_agent("dp", env)
    agent.reset(0)
    with pytest.raises(ValueError, match="soc_grid="):
        agent.act(obs, info)
    # up to twice the charge-sustaining width, and with a grid of one's own, it runs
    assert np.isfinite(dp_volt_cs(VOLT, TINY, n_soc=11, init_soc=0.24).cost_g)
    r = dp_volt_cs(VOLT, TINY, init_soc=0.9, soc_grid=np.linspace(0.15, 0.92, 41))
    assert r.actions.shape == (TINY.n_steps, 2) and np.isfinite(r.cost_g)


# --------------------------------------------------------------------------- BEV


def _bev_cost(actions_gear, actions_frac, cycle, shift_j=1e3, unmet=10.0, soc=0.9):
    d = CycleDemands.from_cycle(cycle, None)
    gear0, _ = feasible_gear(BOLT2, np.zeros(1, dtype=np.int64), np.array([d.v0_mps[0]]))
    m = actions_gear.shape[0]
    state = bev_initial_state(BOLT2, m, soc=soc, temp_c=20.0, gear=gear0[0])
    cost = np.zeros(m)
    for k in range(d.n_steps):
        res, state = bev_step(BOLT2, state, d.at([k], m),
                              BEVControls(actions_gear[:, k], actions_frac[:, k]))
        cost += (res.batt_power_w * d.dt_s + shift_j * res.shifted
                 + unmet * np.maximum(res.unmet_power_w, 0.0) * d.dt_s)
    return cost


def test_bev_dp_equals_brute_force():
    """Every gear sequence of a 10-step window (full regen) through the exact physics:
    the DP's replayed cost is the least of them, and its value agrees."""
    cyc = SHORT.segment(8.0, 18.0)  # 10 steps around the 1st -> 2nd gear choice
    r = dp_bev(BOLT2, cyc, regen_levels=(1.0,))
    seqs = np.array(list(itertools.product([0, 1], repeat=cyc.n_steps)), dtype=np.int64)
    costs = _bev_cost(seqs, np.ones(seqs.shape, dtype=float), cyc)
    best = float(costs.min())
    assert r.forward_cost_j == pytest.approx(best, rel=1e-9, abs=1e-6)
    assert r.cost_j == pytest.approx(best, rel=1e-4)
    mine = _bev_cost(r.gear[None, :], r.regen_fraction[None, :], cyc)[0]
    assert mine == pytest.approx(r.forward_cost_j, rel=1e-12)


def test_bolt2_replay_through_env_and_beats_best_gear():
    clear_cache()
    env = gym.make("evgym/Bolt2Speed-v0", action_mode="gear+regen", cycles=[SEGMENT])
    agent = make_agent("dp", env)
    agent.reset(seed=0)
    obs, info = env.reset(seed=0)
    ret = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs, info))
        ret += reward
        if terminated or truncated:
            break
    r = agent.plan
    assert -ret * 1e4 == pytest.approx(r.forward_cost_j, rel=1e-9)
    assert -ret * 1e4 == pytest.approx(r.cost_j, rel=0.01)
    # the DP ranks below the best-gear rule (same cost: energy + 1 kJ per shift)
    from evgym.agents.rule_agents import shift_map_gear

    def rule(p, state, demand):
        return BEVControls(shift_map_gear(p, state, demand), np.ones(state.gear.shape[0]))

    sim = simulate_bev(BOLT2, SEGMENT, rule, init_soc=0.9)
    rule_j = float(sim.trace["batt_power_w"].sum() * sim.dt_s
                   + 1e3 * sim.trace["shifted"].sum())
    assert r.forward_cost_j <= rule_j
    assert dp_bolt2 is dp_bev


# --------------------------------------------------------------------------- agent


def test_dp_agent_registered_and_checks_action_mode():
    assert "dp" in registered_agents()
    env = gym.make("evgym/VoltPHEV-v0", action_mode="mode", cycles=[TINY])
    with pytest.raises(ValueError, match="mode\\+power"):
        make_agent("dp", env)
    env = gym.make("evgym/Bolt2Speed-v0", action_mode="regen", cycles=[TINY])
    with pytest.raises(ValueError, match="gear"):
        make_agent("dp", env)


def test_dp_agent_gear_mode_full_regen():
    env = gym.make("evgym/Bolt2Speed-v0", action_mode="gear", cycles=[SHORT])
    agent = make_agent("dp:coarse", env)
    agent.reset(seed=0)
    obs, info = env.reset(seed=0)
    a = agent.act(obs, info)
    assert env.action_space.contains(a)
    assert np.all(agent.plan.regen_fraction == 1.0)


def test_cycle_demands_from_core_match_cycle():
    env = gym.make("evgym/VoltPHEV-v0", action_mode="mode+power", cycles=[SEGMENT])
    env.reset(seed=0)
    a = CycleDemands.from_core(env.unwrapped.core)
    b = CycleDemands.from_cycle(SEGMENT, 22.0)
    for x, y in zip(a[:4], b[:4], strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)
    assert isinstance(warm_state(VOLT, 1, 0.17), VoltState)
