"""The supervisor's EV1/EV2 choice (evgym.controllers.volt._ev_mode and the EV tail of
volt_supervisor_k): the physics picks the mode of lower battery power for the same
demand, EV2 where EV1 cannot meet it, with a hysteresis margin; the compiled kernel
chooses as the numpy supervisor does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from evgym.controllers.volt import (
    VoltSupervisorParams,
    _ev2_heavy,
    _ev_choice,
    _ev_choice_k,
    _wheel_power_w,
    supervisor_row,
    volt_supervisor,
    volt_supervisor_k,
)
from evgym.vehicles import volt as vk
from evgym.vehicles.bev import StepDemand
from evgym.vehicles.loader import load_vehicle
from evgym.vehicles.volt import EV1, EV2, LER, VoltControls, volt_step, warm_state

VOLT = load_vehicle("volt")
# the threshold off, so that the physics alone decides
NO_THRESHOLD = VoltSupervisorParams(ev2_torque_fraction=1e3, ev2_power_fraction=1e3)


def _demand(v0, v1, dt=1.0):
    v0 = np.asarray(v0, dtype=float)
    n = v0.shape[0]
    return StepDemand(v0_mps=v0, v1_mps=np.asarray(v1, dtype=float), grade=np.zeros(n),
                      ambient_c=np.full(n, 22.0), dt_s=dt)


def _state(prev_mode, n):
    return warm_state(VOLT, n, soc=0.8)._replace(mode=np.full(n, prev_mode, dtype=np.int64))


def _both(state, demand):
    """(battery power, unmet power) of EV1 and EV2 from ``state`` for ``demand``."""
    out = []
    for m in (EV1, EV2):
        n = state.mode.shape[0]
        res, _ = volt_step(VOLT, state, demand, VoltControls(
            mode=np.full(n, m), engine_power_w=np.zeros(n), regen_fraction=np.ones(n)))
        out.append((res.batt_power_w, res.unmet_power_w))
    return out


def test_choice_rules_by_hand():
    batt = np.array([[1000.0, 900.0], [1000.0, 900.0], [1000.0, 800.0], [900.0, 1000.0],
                     [5e4, 6e4], [5e4, 5e4], [1000.0, 999.0]])
    unmet = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [2e3, 0.0],
                      [0.0, 1e3], [0.0, 0.0]])
    prev = np.array([EV1, EV2, EV1, LER, EV1, EV2, LER])
    heavy = np.array([False, False, False, False, False, False, False])
    got = _ev_choice(prev, heavy, batt, unmet, 500.0, 150.0)
    # 100 W saving < margin: stay; in EV2 already: stay; 200 W > margin: switch;
    # from an ER mode: the lower; EV1 short of demand: EV2 whatever it draws; EV2
    # short: EV1; from an ER mode, 1 W less: EV2
    np.testing.assert_array_equal(got, [EV1, EV2, EV2, EV1, EV2, EV1, EV2])
    np.testing.assert_array_equal(_ev_choice(prev, np.ones(7, bool), batt, unmet, 500.0, 150.0),
                                  [EV2, EV2, EV2, EV2, EV2, EV1, EV2])


def test_compiled_choice_equals_numpy():
    rng = np.random.default_rng(3)
    n = 400
    batt = rng.uniform(-2e4, 6e4, (n, 2))
    batt[::3, 1] = batt[::3, 0] + rng.uniform(-300.0, 300.0, n)[::3]
    unmet = np.where(rng.random((n, 2)) < 0.2, rng.uniform(0.0, 3e3, (n, 2)), 0.0)
    prev = rng.integers(0, 5, n)
    heavy = rng.random(n) < 0.2
    want = _ev_choice(prev, heavy, batt, unmet, 500.0, 150.0)
    got = [_ev_choice_k(int(prev[i]), bool(heavy[i]), batt[i, 0], batt[i, 1], unmet[i, 0],
                        unmet[i, 1], 500.0, 150.0) for i in range(n)]
    np.testing.assert_array_equal(got, want)
    assert set(want) == {EV1, EV2}


def test_supervisor_takes_the_mode_of_lower_battery_power():
    """From an ER mode (no hysteresis), over cruise and acceleration at several
    speeds, the supervisor's EV mode is the one the step prices lower."""
    v = np.array([5.0, 10.0, 20.0, 30.0, 5.0, 10.0, 20.0, 30.0, 10.0])
    a = np.array([0.0, 0.3, 0.5, 0.5, 2.5, 3.0, 1.5, 1.0, -2.0])
    d = _demand(v - a / 2, v + a / 2)
    st = _state(LER, v.size)._replace(engine_on=np.zeros(v.size, bool))
    mode = volt_supervisor(VOLT, st, d, NO_THRESHOLD).mode
    (p1, u1), (p2, u2) = _both(st, d)
    assert np.all(u1 <= 1.0) and np.all(u2 <= 1.0)
    np.testing.assert_array_equal(mode, np.where(p2 < p1, EV2, EV1))
    assert {EV1, EV2} <= set(mode)  # both modes occur in this set of demands


def test_supervisor_takes_ev2_where_ev1_falls_short():
    """A launch harder than MGB alone gives: EV1 would leave demand unmet."""
    d = _demand([15.0], [19.0])
    st = _state(EV1, 1)
    (_, u1), (_, u2) = _both(st, d)
    assert u1[0] > 1e3 and u2[0] < u1[0] - 500.0
    assert volt_supervisor(VOLT, st, d, NO_THRESHOLD).mode[0] == EV2


def test_hysteresis_margin_keeps_the_present_ev_mode():
    """At 35 m/s EV1 draws several hundred W less than EV2 (MGA's field-weakening
    current under torque): from EV2 the supervisor switches with the default margin,
    stays with a margin above the saving."""
    d = _demand([34.75], [35.25])
    st = _state(EV2, 1)
    (p1, _), (p2, _) = _both(st, d)  # p1 includes the switch's pump spike
    saving = p2[0] - p1[0]
    assert VoltSupervisorParams().ev_switch_margin_w < saving < 2e3
    assert volt_supervisor(VOLT, st, d).mode[0] == EV1
    keep = dataclasses.replace(VoltSupervisorParams(), ev_switch_margin_w=saving + 1.0)
    assert volt_supervisor(VOLT, st, d, keep).mode[0] == EV2


@pytest.mark.parametrize("sup", [VoltSupervisorParams(), NO_THRESHOLD])
def test_compiled_supervisor_mode_equals_numpy(sup):
    rng = np.random.default_rng(7)
    n = 48
    v0 = rng.uniform(0.0, 36.0, n)
    v1 = np.clip(v0 + rng.uniform(-3.0, 4.0, n), 0.0, None)
    d = _demand(v0, v1)
    st = warm_state(VOLT, n, soc=rng.uniform(0.3, 0.9, n))._replace(
        mode=rng.choice([EV1, EV2, LER], n).astype(np.int64),
        time_since_switch_s=rng.choice([0.0, 1.0, 1e3], n))
    want = volt_supervisor(VOLT, st, d, sup).mode
    kp = vk.kernel_params(VOLT)
    row = supervisor_row(sup)
    cs = VOLT.charge_sustaining
    scratch = np.empty((vk._N_OUT, 1))
    scratch_state = np.empty((vk._N_STATE, 1))
    scratch_int = np.empty((vk._N_INT, 1), dtype=np.int64)
    b = st.battery

    def kernel_mode(i, *ev_choice):
        return volt_supervisor_k(
            kp.rows[0], kp.ev2_grid, kp.wot_speed, kp.wot_torque, kp.ool_power, kp.ool_speed,
            kp.pen_dt, kp.pen_dw, kp.pen_table, kp.ocv_soc, kp.ocv_cell_v, kp.rc_soc,
            kp.r_soc_factor, kp.c_soc_factor, row, cs.target_soc, cs.band_soc,
            VOLT.battery.nominal_energy_wh * 3600.0, v0[i], v1[i],
            0.0, 22.0, 1.0, b.soc[i], b.v1_v[i], b.v2_v[i], b.temp_c[i], int(st.mode[i]),
            bool(st.engine_on[i]), st.engine_speed_radps[i], st.engine_torque_nm[i],
            st.coolant_c[i], st.catalyst_c[i], st.time_since_switch_s[i], scratch,
            scratch_state, scratch_int, *ev_choice)[0]

    np.testing.assert_array_equal([kernel_mode(i) for i in range(n)], want)
    assert {EV1, EV2} <= set(want)
    # without the EV choice (the env's "mode" action, which uses only the power): the
    # threshold rule alone
    heavy = _ev2_heavy(VOLT, d, _wheel_power_w(VOLT, d), sup)
    np.testing.assert_array_equal([kernel_mode(i, False) for i in range(n)],
                                  np.where(heavy, EV2, EV1))
