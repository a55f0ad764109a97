"""benchmarks/soak.py: its checks can fail (an injected NaN, limit excess, audit gap).

The soak itself is a benchmark (benchmarks/README.md), not part of the suite; this
only shows that its checking functions see what they are meant to see.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from evgym.envs import Bolt2SpeedVectorEnv, VoltPHEVVectorEnv

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "soak.py"
FAST = {"cycles": ["udds"], "random_segment": True, "min_segment_s": 30.0,
        "max_segment_s": 60.0}


@pytest.fixture(scope="module")
def soak():
    spec = importlib.util.spec_from_file_location("soak", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up while built
    try:
        spec.loader.exec_module(module)
    finally:
        sys.modules.pop(spec.name, None)
    return module


def _stepped(soak, env, n: int = 10):
    """(obs, reward, info, demand, result, audit) after ``n`` random steps of a vector
    env (episodes of 30 s or more: none ends); ``audit`` has booked all ``n``."""
    env.action_space.seed(1)
    env.reset(seed=1)
    audit = soak.EpisodeAudit(env.core.params, env.num_envs)
    for _ in range(n):
        obs, reward, _, _, info = env.step(env.action_space.sample())
        demand, _, result = env.core.last_step_physics()
        audit.add(result, demand.dt_s, np.ones(env.num_envs, dtype=bool))
    return obs, reward, info, demand, result, audit


@pytest.mark.parametrize("make", [
    lambda: Bolt2SpeedVectorEnv(num_envs=4, action_mode="gear+regen", **FAST),
    lambda: VoltPHEVVectorEnv(num_envs=4, action_mode="continuous", **FAST),
], ids=["bolt2", "volt"])
def test_checks_pass_a_clean_step_and_catch_injected_faults(soak, make):
    env = make()
    obs, reward, info, demand, result, audit = _stepped(soak, env)
    params = env.core.params
    rows = np.ones(4, dtype=bool)

    # clean: nothing flagged
    assert soak.nonfinite_fields({"obs": obs, "reward": reward, "info": info,
                                  "result": result}, rows) == []
    limits = soak.component_limits(params)
    assert not any(lim.violated(lim.values(result)).any() for lim in limits)

    # a NaN in one row of the observation, an inf in a physics field
    bad_obs = obs.copy()
    bad_obs[2, 1] = np.nan
    assert soak.nonfinite_fields({"obs": bad_obs}, rows) == [("obs", 2)]
    assert soak.nonfinite_fields({"obs": bad_obs}, np.array([1, 1, 0, 1], bool)) == []
    bad_result = result._replace(batt_loss_w=np.where(np.arange(4) == 3, np.inf,
                                                      result.batt_loss_w))
    assert soak.nonfinite_fields({"result": bad_result}, rows) == [("result.batt_loss_w", 3)]

    # battery current just beyond its discharge limit, by more than the tolerance
    i_max = params.battery.max_discharge_current_a
    over = result._replace(batt_current_a=np.array([0.0, i_max * (1 + 1e-6), i_max, 0.0]))
    (current,) = [lim for lim in limits if lim.name == "battery current"]
    v = current.values(over)
    np.testing.assert_array_equal(current.violated(v), [False, True, False, False])
    assert current.excess(v)[1] == pytest.approx(i_max * 1e-6)
    # within the stated tolerance it is not a violation
    edge = result._replace(batt_current_a=np.full(4, i_max * (1 + 0.5 * soak.LIMIT_RTOL)))
    assert not current.violated(current.values(edge)).any()
    # a machine's mechanical power (torque x speed) beyond its peak
    power = [lim for lim in limits if lim.name.endswith("power") and "battery" not in lim.name]
    lim = power[0]
    t_field, w_field = lim.fields
    w = np.full(4, 500.0)
    t = np.array([0.0, 0.0, -2.0 * lim.hi / 500.0, 0.0])
    v = lim.values(result._replace(**{t_field: t, w_field: w}))
    np.testing.assert_array_equal(lim.violated(v), [False, False, True, False])

    # the audit closes over the 10 real steps ...
    assert np.all(np.abs(audit.close(rows)) <= soak.AUDIT_TOL)
    # ... and sees a sink understated by 50 W in one step of rows 2 and 3
    _, _, _, demand, result, audit = _stepped(soak, make())
    sink = audit.sinks[0]
    leak = np.array([0.0, 0.0, 50.0, 50.0])
    audit.add(result._replace(**{sink: np.asarray(getattr(result, sink)) - leak}),
              demand.dt_s, rows)
    err = np.abs(audit.close(rows))
    assert np.all(err[:2] <= soak.AUDIT_TOL) and np.all(err[2:] > soak.AUDIT_TOL)


def test_trips_chain_cycles_back_to_back(soak):
    trips, ends = soak.chained_trips(("us06", "hwfet"), chain=3)
    assert [t.name for t in trips] == ["trip0:us06+hwfet+us06", "trip1:hwfet+us06+hwfet"]
    n06, nhw = 601, 766  # samples of the bundled cycles (600 and 765 steps)
    np.testing.assert_array_equal(ends[0], [n06 - 1, n06 + nhw - 1, 2 * n06 + nhw - 1])
    t = trips[0].time_s
    assert np.all(np.diff(t) == 1.0)  # one uniform step, across the boundaries too
    assert trips[0].speed_mps[ends[0][0]] == 0.0 == trips[0].speed_mps[ends[0][0] + 1]
