"""Coolant and catalyst thermal models against closed forms; fuel penalties."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evgym.physics import engine as eng
from evgym.physics import engine_thermal as th

RPM = eng.RPM_TO_RADPS
ENG = eng.EngineParams()
COOL = th.CoolantParams()
CAT = th.CatalystParams()
PEN = th.FuelPenaltyParams()


def _closed_form(t0, q, k, c, amb, t):
    """T(t) = T_amb + Q/k + (T0 - T_amb - Q/k) exp(-k t / c), written independently."""
    t_eq = amb + q / k
    return t_eq + (t0 - t_eq) * np.exp(-k * t / c)


# ------------------------------------------------------------------------- coolant


@pytest.mark.parametrize("dt", [0.1, 1.0, 5.0, 60.0])
def test_coolant_matches_closed_form_below_thermostat(dt):
    fuel_w = 20e3  # ~0.47 g/s
    q = COOL.heat_fraction * fuel_w
    k, c = COOL.conductance_w_per_k, COOL.heat_capacity_j_per_k
    n = int(round(300.0 / dt))
    s = th.CoolantState(np.array([20.0, -7.0]))
    for _ in range(n):
        _, s = th.coolant_step(COOL, s, fuel_w, np.array([20.0, -7.0]), dt)
    expect = _closed_form(np.array([20.0, -7.0]), q, k, c, np.array([20.0, -7.0]), n * dt)
    assert np.all(expect < COOL.thermostat_c)
    np.testing.assert_allclose(s.temp_c, expect, rtol=1e-10)


def test_coolant_thermostat_caps_and_crossing_step_is_exact():
    fuel_w = 60e3
    s_big = th.CoolantState(np.array(80.0))
    res, s_big = th.coolant_step(COOL, s_big, fuel_w, 20.0, 600.0)
    assert float(s_big.temp_c) == COOL.thermostat_c
    s = th.CoolantState(np.array(80.0))
    for _ in range(600):
        _, s = th.coolant_step(COOL, s, fuel_w, 20.0, 1.0)
        assert float(s.temp_c) <= COOL.thermostat_c
    assert float(s.temp_c) == COOL.thermostat_c
    # energy closes: Q dt = C dT + convection + radiator
    q = COOL.heat_fraction * fuel_w
    assert float(res.radiator_w) > 0.0
    lhs = q * 600.0
    flows = float(res.convection_w) + float(res.radiator_w)
    rhs = COOL.heat_capacity_j_per_k * 10.0 + flows * 600.0
    assert lhs == pytest.approx(rhs, rel=1e-9)


def test_coolant_cools_toward_ambient_with_engine_off():
    s = th.CoolantState(np.array(88.0))
    temps = []
    for _ in range(200):
        _, s = th.coolant_step(COOL, s, 0.0, 10.0, 60.0)
        temps.append(float(s.temp_c))
    assert np.all(np.diff(temps) < 0) and temps[-1] > 10.0
    expect = _closed_form(88.0, 0.0, COOL.conductance_w_per_k, COOL.heat_capacity_j_per_k, 10.0,
                          200 * 60.0)
    assert temps[-1] == pytest.approx(expect, rel=1e-10)
    assert temps[-1] - 10.0 < 0.05 * (88.0 - 10.0)  # 3.4 time constants later


def test_coolant_above_thermostat_is_pulled_to_it():
    res, s = th.coolant_step(COOL, th.CoolantState(np.array(96.0)), 30e3, 20.0, 1.0)
    assert float(s.temp_c) == COOL.thermostat_c and float(res.radiator_w) > 0
    _, s = th.coolant_step(COOL, th.CoolantState(np.array(96.0)), 0.0, 20.0, 10.0)
    assert float(s.temp_c) < COOL.thermostat_c  # engine off: falls below the set point


def test_coolant_without_convection_heats_linearly():
    p = dataclasses.replace(COOL, convection_w_per_m2k=0.0)
    _, s = th.coolant_step(p, th.CoolantState(np.array(20.0)), 10e3, 20.0, 100.0)
    assert float(s.temp_c) == pytest.approx(20.0 + p.heat_fraction * 10e3 * 100 /
                                            p.heat_capacity_j_per_k, rel=1e-12)


# ------------------------------------------------------------------------ catalyst


def _exhaust(power_w):
    w, t = eng.ool_point(ENG, power_w)
    fuel = eng.fuel_rate_gps(ENG, w, t)
    return th.exhaust_gas(CAT, COOL, fuel, w * t, ENG.fuel_lhv_j_per_kg)


@pytest.mark.parametrize("dt", [0.1, 1.0, 10.0])
def test_catalyst_heating_matches_closed_form(dt):
    ex = _exhaust(10e3)
    v, amb = 15.0, 22.0
    k = float(ex.mass_flow_kgps) * CAT.exhaust_cp_j_per_kgk + float(
        th.catalyst_conductance_w_per_k(CAT, v, amb))
    s = th.CatalystState(np.array(22.0))
    n = int(round(120.0 / dt))
    for _ in range(n):
        _, s = th.catalyst_step(CAT, s, ex, v, amb, dt)
    expect = _closed_form(22.0, float(ex.enthalpy_w), k, CAT.heat_capacity_j_per_k, amb, n * dt)
    assert float(s.temp_c) == pytest.approx(expect, rel=1e-10)
    assert float(s.temp_c) > 300.0  # lit off within two minutes at 10 kW


@pytest.mark.parametrize("dt", [0.5, 1.0, 30.0])
def test_catalyst_cooling_engine_off_matches_closed_form(dt):
    off = th.ExhaustGas(enthalpy_w=np.array(0.0), mass_flow_kgps=np.array(0.0))
    for v in (0.0, 25.0):
        k = float(th.catalyst_conductance_w_per_k(CAT, v, 5.0))
        s = th.CatalystState(np.array(600.0))
        n = int(round(600.0 / dt))
        for _ in range(n):
            _, s = th.catalyst_step(CAT, s, off, v, 5.0, dt)
        expect = _closed_form(600.0, 0.0, k, CAT.heat_capacity_j_per_k, 5.0, n * dt)
        assert float(s.temp_c) == pytest.approx(expect, rel=1e-10)


def test_catalyst_exact_step_is_the_limit_of_thesis_euler_eq_3_12():
    off = th.ExhaustGas(enthalpy_w=np.array(0.0), mass_flow_kgps=np.array(0.0))
    k = float(th.catalyst_conductance_w_per_k(CAT, 20.0, 10.0))
    t_i = 500.0
    euler = t_i - k / CAT.heat_capacity_j_per_k * (t_i - 10.0) * 1.0  # eq. 3.12, dt = 1 s
    _, s = th.catalyst_step(CAT, th.CatalystState(np.array(t_i)), off, 20.0, 10.0, 1.0)
    x = k * 1.0 / CAT.heat_capacity_j_per_k
    # exact and explicit Euler differ by the second-order term x^2 / 2 (T_i - T_amb)
    assert float(s.temp_c) - euler == pytest.approx(0.5 * x * x * (t_i - 10.0), rel=0.01)


def test_catalyst_cooling_faster_with_speed_and_cold_air():
    h = th.catalyst_conductance_w_per_k
    assert float(h(CAT, 30.0, 20.0)) > float(h(CAT, 10.0, 20.0)) > float(h(CAT, 0.0, 20.0)) > 0
    assert float(h(CAT, 20.0, -10.0)) > float(h(CAT, 20.0, 35.0))  # denser air


def test_catalyst_steady_state_bounded_on_the_optimal_line():
    for pw in (5e3, 10e3, 20e3, 40e3, 75e3):
        for v in (0.0, 10.0, 30.0):
            t_eq = float(th.catalyst_equilibrium_c(CAT, _exhaust(pw), v, 22.0))
            assert 400.0 <= t_eq <= 800.0, (pw, v, t_eq)


def test_catalyst_heat_flows_close_energy():
    ex = _exhaust(20e3)
    s0 = th.CatalystState(np.array(150.0))
    res, s1 = th.catalyst_step(CAT, s0, ex, 12.0, 20.0, 2.0)
    stored = CAT.heat_capacity_j_per_k * (float(s1.temp_c) - 150.0)
    assert (float(res.gas_heat_w) - float(res.convection_w)) * 2.0 == pytest.approx(stored,
                                                                                    rel=1e-9)


def test_exhaust_energy_balance():
    ex = th.exhaust_gas(CAT, COOL, 1.0, 12e3, 42.6e6)
    share = 1 - COOL.heat_fraction - CAT.upstream_loss_fraction
    assert float(ex.enthalpy_w) == pytest.approx(share * 42.6e3 - 12e3)
    assert float(ex.mass_flow_kgps) == pytest.approx(1e-3 * (1 + CAT.air_fuel_ratio))
    off = th.exhaust_gas(CAT, COOL, 0.0, 0.0)
    assert float(off.enthalpy_w) == 0.0 and float(off.mass_flow_kgps) == 0.0


# ------------------------------------------------------------------- fuel penalties


def _pen(p=PEN, **kw):
    args = dict(base_fuel_gps=1.0, on=True, started=False, coolant_c=90.0, catalyst_c=500.0,
                start_speed_radps=None, d_speed_radps=0.0, d_torque_nm=0.0)
    args.update(kw)
    return th.fuel_penalties(p, ENG, **args)


def test_catalyst_heating_threshold_and_magnitude():
    below = _pen(catalyst_c=299.9)
    at = _pen(catalyst_c=300.0)
    assert float(below.catalyst_heating_gps) == pytest.approx(PEN.catalyst_heating_extra)
    assert 0.1 <= PEN.catalyst_heating_extra <= 0.3
    assert float(at.catalyst_heating_gps) == 0.0
    assert float(_pen(catalyst_c=20.0, on=False).catalyst_heating_gps) == 0.0


def test_cold_start_threshold_and_decreasing_magnitude():
    assert float(_pen(coolant_c=55.0).cold_start_gps) == 0.0
    assert float(_pen(coolant_c=54.9).cold_start_gps) > 0.0
    temps = np.array([-30.0, -7.0, 0.0, 20.0, 40.0, 54.0])
    extra = th.cold_start_extra(PEN, temps)
    assert np.all(np.diff(extra) <= 0) and np.all(np.diff(extra[1:]) < 0)
    assert float(th.cold_start_extra(PEN, 20.0)) == pytest.approx(PEN.cold_start_extra_at_ref)
    # lambda 0.8-0.9 at 20 degC coolant: 1/lambda - 1 = 0.11-0.25 extra fuel
    assert 0.11 <= float(th.cold_start_extra(PEN, 20.0)) <= 0.25
    assert float(_pen(coolant_c=20.0, base_fuel_gps=0.5).cold_start_gps) == pytest.approx(
        0.5 * PEN.cold_start_extra_at_ref)
    assert float(_pen(coolant_c=0.0, on=False).cold_start_gps) == 0.0


def test_cranking_every_start_trends_and_magnitude():
    assert float(_pen(started=True, coolant_c=20.0).cranking_g) > 0.0
    assert float(_pen(started=False, coolant_c=20.0).cranking_g) == 0.0
    assert float(_pen(started=True, on=False, coolant_c=20.0).cranking_g) == 0.0
    g_t = th.cranking_fuel_g(PEN, np.array([-7.0, 20.0, 55.0, 90.0]), 1200 * RPM)
    assert np.all(np.diff(g_t) < 0)  # colder coolant: more fuel (Fig. 4.16)
    assert np.all((g_t >= 0.2) & (g_t <= 1.0))
    g_w = th.cranking_fuel_g(PEN, 20.0, np.array([1000.0, 1500.0, 2500.0]) * RPM)
    assert np.all(np.diff(g_w) > 0)  # higher start speed: more fuel (Fig. 4.16)
    starts = _pen(started=np.array([True, False, True]), coolant_c=np.array([20.0, 20.0, 90.0]))
    assert starts.cranking_g[1] == 0.0 and starts.cranking_g[0] > starts.cranking_g[2] > 0


def test_transient_only_while_running_and_not_on_start():
    w = 1000 * RPM
    base = _pen(d_torque_nm=30.0, low_speed_radps=w)
    assert float(base.transient_g) == pytest.approx(float(eng.transient_penalty_g(ENG, 0, 30.0,
                                                                                  w)))
    assert float(base.transient_g) > 0.0
    assert float(_pen(d_torque_nm=30.0, low_speed_radps=w, started=True).transient_g) == 0.0
    assert float(_pen(d_torque_nm=30.0, low_speed_radps=w, on=False).transient_g) == 0.0
    assert float(_pen().transient_g) == 0.0
    with pytest.raises(ValueError, match="low_speed_radps"):
        _pen(d_torque_nm=30.0)


@pytest.mark.parametrize("flag, field", [
    ("catalyst_heating_enabled", "catalyst_heating_gps"),
    ("cold_start_enabled", "cold_start_gps"),
    ("cranking_enabled", "cranking_g"),
    ("transient_enabled", "transient_g"),
])
def test_enable_flags_switch_each_penalty_off(flag, field):
    kw = dict(coolant_c=20.0, catalyst_c=100.0, started=np.array([True, False]),
              d_torque_nm=10.0, low_speed_radps=1000 * RPM)
    on_all = _pen(**kw)
    off_one = _pen(dataclasses.replace(PEN, **{flag: False}), **kw)
    assert np.any(getattr(on_all, field) > 0)
    assert np.all(getattr(off_one, field) == 0)
    for other in th.FuelPenalties._fields:
        if other != field:
            np.testing.assert_array_equal(getattr(off_one, other), getattr(on_all, other))


def test_total_and_shapes():
    r = _pen(coolant_c=20.0, catalyst_c=100.0, started=np.array([[True], [False]]),
             base_fuel_gps=np.array([0.5, 1.0, 2.0]))
    assert all(getattr(r, f).shape == (2, 3) for f in th.FuelPenalties._fields)
    total = r.total_g(1.0)
    np.testing.assert_allclose(total, r.catalyst_heating_gps + r.cold_start_gps + r.cranking_g
                               + r.transient_g)


def test_penalty_params_validation():
    with pytest.raises(ValueError):
        th.FuelPenaltyParams(cold_start_ref_temp_c=60.0)


@settings(max_examples=100, deadline=None)
@given(t0=st.floats(-40, 1000), fuel=st.floats(0, 10), brake=st.floats(-1e5, 1e5),
       v=st.floats(-50, 60), amb=st.floats(-40, 50), dt=st.floats(0.01, 100))
def test_thermal_steps_finite(t0, fuel, brake, v, amb, dt):
    ex = th.exhaust_gas(CAT, COOL, fuel, brake)
    _, sc = th.catalyst_step(CAT, th.CatalystState(np.array(t0)), ex, v, amb, dt)
    _, sw = th.coolant_step(COOL, th.CoolantState(np.array(min(t0, 150.0))),
                            eng.fuel_power_w(ENG, fuel), amb, dt)
    assert np.isfinite(sc.temp_c) and np.isfinite(sw.temp_c)
    assert float(sw.temp_c) <= COOL.thermostat_c
