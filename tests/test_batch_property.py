"""Batch conformance (hypothesis): B rows stepped together equal B rows alone, bitwise.

The batch axis carries perturbed parameter sets in the discrepancy workflow, so
every vehicle step is checked with parameters that differ per row (loss scales,
masses, resistances, envelopes: evgym.testing.strategies.param_rows), mixing
modes, gears, engine on/off, regen and friction braking, SOC near both window
edges and power limits, on the bundled vehicles and on user YAML variants loaded
through the config system. The same for the Volt DP's stage evaluation (states
and steps priced together) and for the discrepancy replay (B parameter sets
together vs one at a time). Issue 26: the EV2 torque-split search of
planetary.solve_torques took the machine parameters of every row for the rows
of its sub-batch.
"""

from __future__ import annotations

import tempfile
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evgym.discrepancy.effects import stack_params
from evgym.discrepancy.replay import ReplayInputs
from evgym.physics.batching import map_param_leaves, take_param_rows
from evgym.testing.batch import (
    check_replay_rows,
    check_rows_independent,
    check_step_rows,
    float_leaf_paths,
    perturbed,
)
from evgym.testing.strategies import param_rows, step_rows
from evgym.vehicles import load_vehicle

FAST = settings(max_examples=15, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# user variants, as a user writes them: a YAML that extends a bundled vehicle
USER_YAML = {
    "user_bev3": """\
extends: bolt_2speed
name: user_bev3
gearbox:
  ratios: [13.0, 9.0, 6.2]
  efficiencies: [0.985, 0.99, 0.99]
  extra_mass_kg: 25.0
road:
  mass_kg: 1750.0
machine:
  loss_scale: 1.1
""",
    "user_volt": """\
extends: volt_gen2
name: user_volt
road:
  mass_kg: 1850.0
mgb:
  loss_scale: 1.2
battery:
  resistance_growth: 0.2
""",
}


@cache
def vehicle(name: str):
    if name in USER_YAML:
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / f"{name}.yaml"
            path.write_text(USER_YAML[name])
            return load_vehicle(path)
    return load_vehicle(name)


VEHICLES = ["bolt", "bolt_2speed", "volt_gen2", "user_bev3", "user_volt"]


# --------------------------------------------------------------------------- helper


def test_user_variants_come_through_the_config_system():
    bev3, volt = vehicle("user_bev3"), vehicle("user_volt")
    assert (bev3.name, bev3.n_gears, bev3.machine.loss_scale) == ("user_bev3", 3, 1.1)
    assert (volt.name, volt.mgb.loss_scale, volt.road.mass_kg) == ("user_volt", 1.2, 1850.0)


def test_take_param_rows_indexes_batched_leaves_only():
    p = vehicle("volt_gen2")
    rows = [perturbed(p, {"mga.loss_scale": f, "road.mass_kg": 1.0}) for f in (0.9, 1.0, 1.1)]
    stacked = stack_params(rows)
    assert stacked.mga.loss_scale.shape == (3,)
    sub = take_param_rows(stacked, np.array([2, 0]), 3)
    np.testing.assert_array_equal(sub.mga.loss_scale, [rows[2].mga.loss_scale,
                                                       rows[0].mga.loss_scale])
    assert sub.road.mass_kg == p.road.mass_kg  # shared leaf kept as it is
    assert sub.battery.ocv_soc is p.battery.ocv_soc  # tables kept
    mask = take_param_rows(stacked, np.array([False, True, True]), 3)
    np.testing.assert_array_equal(mask.mga.loss_scale, [rows[1].mga.loss_scale,
                                                        rows[2].mga.loss_scale])
    assert take_param_rows(p, np.array([0]), 1) is p  # nothing batched: no copy
    expanded = map_param_leaves(stacked, lambda a: a[:, None])
    assert expanded.mga.loss_scale.shape == (3, 1)
    with pytest.raises(ValueError, match="3 rows"):
        take_param_rows(stacked, np.array([0]), 5)


def test_perturbed_scales_clips_and_validates():
    p = vehicle("bolt")
    q = perturbed(p, {"machine.loss_scale": 1.05, "road.mass_kg": 0.9})
    assert q.machine.loss_scale == pytest.approx(1.05 * p.machine.loss_scale)
    assert q.road.mass_kg == pytest.approx(0.9 * p.road.mass_kg)
    assert q.battery is p.battery
    # clipped to the declared range (regen.soc_max <= 1)
    assert perturbed(p, {"regen.soc_max": 10.0}).regen.soc_max <= 1.0
    with pytest.raises(TypeError, match="gearbox.ratios"):
        perturbed(p, {"gearbox.ratios": 1.1})
    assert "machine.loss_scale" in float_leaf_paths(p)
    assert not any(s.startswith("engine.") for s in float_leaf_paths(vehicle("volt_gen2")))


def test_check_rows_independent_catches_a_cross_row_term():
    p = vehicle("bolt")

    def leaky(params, x):  # row i depends on the others through the mean
        return (x - np.mean(x),)

    xs = [np.array([1.0]), np.array([2.0])]
    with pytest.raises(AssertionError, match="row 0"):
        check_rows_independent(leaky, [p, p], xs)

    def fine(params, x):
        return (x * params.machine.loss_scale,)

    check_rows_independent(fine, [p, perturbed(p, {"machine.loss_scale": 1.1})], xs)


# --------------------------------------------------------------------------- vehicle steps


@pytest.mark.parametrize("name", VEHICLES)
@FAST
@given(data=st.data())
def test_step_batch_equals_rows(name, data):
    rows = data.draw(step_rows(vehicle(name)))
    check_step_rows(rows.step, rows.params, rows.states, rows.demands, rows.controls)


def _volt_ev2_rows():
    """A fixed batch that needs the EV2 search in some rows only, with mga/mgb loss
    scales perturbed per row: the issue 26 crash (shapes (k, 34) vs (B,))."""
    from evgym.physics.battery import BatteryState
    from evgym.vehicles.bev import StepDemand
    from evgym.vehicles.volt import EV1, EV2, HER, LER, VoltControls
    from evgym.vehicles.volt import initial_state as volt_initial_state

    p = vehicle("volt_gen2")
    params = [perturbed(p, {"mga.loss_scale": 1.0 + 0.05 * i, "mgb.loss_scale": 1.0 - 0.03 * i})
              for i in range(4)]
    modes = [EV2, EV1, EV2, HER]
    states, demands, controls = [], [], []
    for i, m in enumerate(modes):
        s = volt_initial_state(p, 1, soc=0.6, temp_c=25.0, mode=EV1)
        states.append(s._replace(battery=BatteryState(*(np.asarray(a) for a in s.battery))))
        v0 = 20.0 + 5.0 * i
        demands.append(StepDemand(np.array([v0]), np.array([v0 + 3.0]), np.array([0.02]),
                                  np.array([20.0]), 1.0))
        controls.append(VoltControls(np.array([m]), np.array([30e3 if m >= LER else 0.0]),
                                     np.array([1.0])))
    return params, states, demands, controls


def test_volt_ev2_sub_batch_with_perturbed_machines():
    from evgym.vehicles.volt import volt_step

    check_step_rows(volt_step, *_volt_ev2_rows())


@pytest.mark.parametrize("name", ["volt_gen2", "user_volt"])
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_volt_step_without_surplus_limit_batch_equals_rows(name, data):
    # the DP's evaluation mode (every request as given)
    rows = data.draw(step_rows(vehicle(name), limit_surplus=False))
    check_step_rows(rows.step, rows.params, rows.states, rows.demands, rows.controls)


# --------------------------------------------------------------------------- DP stage


@cache
def _dp_setup():
    from evgym.agents.dp import CycleDemands, VoltControlSet, VoltFill, _VoltStageModel

    p = vehicle("volt_gen2")
    rng = np.random.default_rng(26)
    v = np.concatenate([[0.0, 0.0], np.linspace(2.0, 30.0, 6), [26.0, 18.0, 8.0, 0.0]])
    n = v.size - 1
    d = CycleDemands(v[:-1], v[1:], np.full(n, 0.01), np.full(n, 22.0), 1.0, "test")
    ctrl = VoltControlSet.build(p, 3)
    grid = np.linspace(float(p.battery.soc_min), 0.25, 7)
    fill = VoltFill(np.zeros(n), np.zeros(n), np.full(n, 22.0), np.full(n, 90.0),
                    np.full(n, 500.0), np.full(n, 1e3))
    model = _VoltStageModel(p, d, grid, ctrl, fill, float(p.charge_sustaining.target_soc), 0.3)
    j_next = rng.uniform(0.0, 5.0, (grid.size, ctrl.size))
    return p, d, ctrl, grid, model, j_next


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_dp_price_controls_batch_equals_rows(data):
    """The forward pass / policy's pricing of every control from B states at once."""
    from evgym.agents.dp import _price_controls

    p, d, ctrl, grid, model, j_next = _dp_setup()
    rows = data.draw(step_rows(p, min_rows=2, max_rows=5))
    k = data.draw(st.integers(0, d.n_steps - 1))
    demand = d.at([k], 1)
    scale = data.draw(st.lists(st.floats(0.5, 2.0), min_size=len(rows.states),
                               max_size=len(rows.states)))
    tables = [(j_next * s)[None] for s in scale]

    def price(params, state, table):
        return _price_controls(params, ctrl, state, demand, table, grid, model.unmet_g_per_j,
                               model.soc_floor, model.switch_cost_g)

    check_rows_independent(price, [p] * len(rows.states), rows.states, tables,
                           label="Volt DP _price_controls")


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ks=st.lists(st.integers(0, 10), min_size=2, max_size=6))
def test_dp_stage_chunk_batch_equals_steps(ks):
    """The backward pass evaluates K steps in one physics call: each step as alone."""
    p, d, ctrl, grid, model, _ = _dp_setup()

    def chunk(params, k):
        return model.chunk(np.asarray(k))

    check_rows_independent(chunk, [p] * len(ks), [np.array([k]) for k in ks],
                           label="Volt DP stage chunk")


# --------------------------------------------------------------------------- replay


@st.composite
def replay_case(draw, name):
    from evgym.discrepancy.effects import vehicle_kind

    p = vehicle(name)
    n_steps = draw(st.integers(8, 20))
    acc = draw(st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=n_steps,
                        max_size=n_steps))
    v = [draw(st.floats(0.0, 30.0, allow_nan=False))]
    for a in acc:
        v.append(float(np.clip(v[-1] + a, 0.0, 40.0)))
    grade = np.asarray(draw(st.lists(st.floats(-0.05, 0.05, allow_nan=False),
                                     min_size=n_steps, max_size=n_steps)))
    amb = np.full(n_steps, draw(st.floats(-10.0, 35.0, allow_nan=False)))
    soc_lo, soc_hi = float(p.battery.soc_min), float(p.battery.soc_max)
    initial = {"soc": draw(st.floats(soc_lo + 0.005, soc_hi - 0.005))}
    controls = {}
    if vehicle_kind(p) == "volt":
        controls["mode"] = np.asarray(draw(st.lists(st.integers(0, 4), min_size=n_steps,
                                                    max_size=n_steps)), dtype=np.int64)
        controls["eng_power_w"] = np.asarray(draw(st.lists(
            st.floats(0.0, 80e3, allow_nan=False), min_size=n_steps, max_size=n_steps)))
        initial["coolant_c"] = draw(st.floats(-10.0, 95.0))
        initial["catalyst_c"] = draw(st.floats(-10.0, 600.0))
    elif p.n_gears > 1:
        controls["gear"] = np.asarray(draw(st.lists(st.integers(0, p.n_gears - 1),
                                                    min_size=n_steps, max_size=n_steps)),
                                      dtype=np.int64)
    inputs = ReplayInputs(speed_mps=np.asarray(v), grade=grade, ambient_c=amb, dt_s=1.0,
                          initial=initial, controls=controls, name="drawn")
    members = draw(param_rows(p, draw(st.integers(2, 4))))
    return members, inputs


@pytest.mark.parametrize("name", ["bolt", "bolt_2speed", "volt_gen2", "user_volt"])
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_replay_batch_equals_members(name, data):
    members, inputs = data.draw(replay_case(name))
    # two logs of different length (the replay pads and cuts them)
    h = inputs.n_steps // 2
    short = ReplayInputs(speed_mps=inputs.speed_mps[:h + 1], grade=inputs.grade[:h],
                         ambient_c=inputs.ambient_c[:h] + 5.0, dt_s=inputs.dt_s,
                         initial=dict(inputs.initial),
                         controls={k: v[:h] for k, v in inputs.controls.items()}, name="short")
    check_replay_rows(members, [inputs, short])
