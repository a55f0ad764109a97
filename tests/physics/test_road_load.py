"""Analytic checks of evgym.physics.road_load against the ABC coast-down model.

Reference: bolt_bev_model_validated eq. 15 (F = A + B v + C v^2), eq. 18 (C corrected
for dry-air density, 20 degC reference), "equivalent mass ... 3 % of the total
vehicle mass", and the Bolt's Table 2 coefficients (configs/vehicles/bolt.yaml).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from evgym.physics.road_load import (
    GRAVITY_MPS2,
    RoadLoadParams,
    c_coefficient,
    coast_down_decel_mps2,
    road_forces,
)
from evgym.vehicles import load_vehicle

# Table 2 of bolt_bev_model_validated (EPA test-car list), typed in independently of
# the YAML so that a wrong value in either place fails here.
A_N, B_NS_PER_M, C_NS2_PER_M2 = 126.3295, 2.0079, 0.4207
MASS_KG = 1705.0  # 1625 kg + 80 kg driver
M_EQ_KG = MASS_KG * 1.03


@pytest.fixture(scope="module")
def road() -> RoadLoadParams:
    return load_vehicle("bolt").road


def abc_force(v, c=C_NS2_PER_M2):
    return A_N + B_NS_PER_M * v + c * v * v


def test_bolt_coefficients_are_table_2(road):
    assert road.a_n == A_N
    assert road.b_n_per_mps == B_NS_PER_M
    assert road.c_n_per_mps2 == C_NS2_PER_M2
    assert road.c_ref_temp_c == 20.0
    assert road.mass_kg == MASS_KG
    assert road.equivalent_mass_kg == pytest.approx(M_EQ_KG, rel=1e-12)


@pytest.mark.parametrize("v", [0.5, 5.0, 13.4, 22.0, 30.0, 40.0])
def test_coast_down_decel_is_abc_polynomial_over_equivalent_mass(road, v):
    assert coast_down_decel_mps2(road, v) * M_EQ_KG == pytest.approx(abc_force(v), rel=1e-12)
    # road_forces at a = 0, flat, 20 degC: resistance is the same polynomial
    f = road_forces(road, np.array([v]), np.zeros(1), np.zeros(1), np.full(1, 20.0))
    assert f.rolling_n[0] + f.aero_n[0] == pytest.approx(abc_force(v), rel=1e-12)
    assert f.grade_n[0] == 0.0 and f.inertia_n[0] == 0.0
    # a vehicle decelerating at the coast-down rate needs no drive force at all
    a = -coast_down_decel_mps2(road, np.array([v]))
    f = road_forces(road, np.array([v]), a, np.zeros(1), np.full(1, 20.0))
    assert f.total_n[0] == pytest.approx(0.0, abs=1e-9)


def test_coast_down_decel_counts_the_fitted_road_terms(road):
    fitted = dataclasses.replace(road, headwind_mps=3.0, rolling_temp_coeff_per_c=0.008,
                                 grade_offset=0.01)
    v, temp_c = np.array([5.0, 25.0]), 0.0
    f = road_forces(fitted, v, np.zeros(2), np.zeros(2), np.full(2, temp_c))
    decel = coast_down_decel_mps2(fitted, v, ambient_c=temp_c)
    np.testing.assert_allclose(decel * M_EQ_KG, f.rolling_n + f.aero_n + f.grade_n, rtol=1e-12)
    # each term raises the deceleration above the stock polynomial's
    assert np.all(decel > coast_down_decel_mps2(road, v, ambient_c=temp_c))
    assert float(coast_down_decel_mps2(fitted, 0.0)) == 0.0  # at rest nothing decelerates


def _analytic_speed(t, v0, a=A_N, b=B_NS_PER_M, c=C_NS2_PER_M2, m=M_EQ_KG):
    """Closed-form coast-down m dv/dt = -(A + B v + C v^2) for 4AC > B^2."""
    s = math.sqrt(4.0 * a * c - b * b)
    phase = np.arctan((2.0 * c * v0 + b) / s) - t * s / (2.0 * m)
    return (s * np.tan(phase) - b) / (2.0 * c)


def _analytic_stop_time(v0, a=A_N, b=B_NS_PER_M, c=C_NS2_PER_M2, m=M_EQ_KG):
    s = math.sqrt(4.0 * a * c - b * b)
    return 2.0 * m / s * (math.atan((2.0 * c * v0 + b) / s) - math.atan(b / s))


def test_coast_down_integration_matches_closed_form(road):
    v0 = 30.0
    t_stop = _analytic_stop_time(v0)
    # the Bolt coasts from 108 km/h to rest in almost four minutes (~0.13 m/s^2 mean)
    assert 200.0 < t_stop < 260.0

    def rhs(_t, y):
        return [-float(coast_down_decel_mps2(road, y[0]))]

    t_eval = np.linspace(0.0, 0.98 * t_stop, 25)
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), [v0], t_eval=t_eval, rtol=1e-10, atol=1e-10)
    assert sol.success
    np.testing.assert_allclose(sol.y[0], _analytic_speed(t_eval, v0), rtol=1e-6, atol=1e-6)
    # and the force implied by the integrated deceleration is the ABC polynomial
    for v in sol.y[0][::6]:
        assert M_EQ_KG * float(rhs(0.0, [v])[0]) == pytest.approx(-abc_force(v), rel=1e-9)


def test_coast_down_with_plain_mass_would_be_wrong(road):
    # guard: the closed form above must be sensitive to the 3 % rotating mass
    t = 60.0
    assert abs(_analytic_speed(t, 30.0) - _analytic_speed(t, 30.0, m=MASS_KG)) > 0.2


@pytest.mark.parametrize("temp_c", [-10.0, 20.0, 35.0])
def test_air_density_correction(road, temp_c):
    expected = C_NS2_PER_M2 * 293.15 / (temp_c + 273.15)
    assert float(c_coefficient(road, np.array(temp_c))) == pytest.approx(expected, rel=1e-12)
    v = 25.0
    f = road_forces(road, np.array([v]), np.zeros(1), np.zeros(1), np.array([temp_c]))
    assert f.aero_n[0] == pytest.approx(expected * v * v, rel=1e-12)
    decel = coast_down_decel_mps2(road, v, ambient_c=temp_c)
    assert decel * M_EQ_KG == pytest.approx(abc_force(v, expected), rel=1e-12)


def test_air_density_direction_and_switch(road):
    cold, warm = c_coefficient(road, np.array([-10.0, 35.0]))
    assert cold > C_NS2_PER_M2 > warm  # denser cold air: more drag
    assert cold / C_NS2_PER_M2 == pytest.approx(293.15 / 263.15, rel=1e-12)
    off = dataclasses.replace(road, air_density_correction=False)
    np.testing.assert_array_equal(c_coefficient(off, np.array([-10.0, 20.0, 35.0])),
                                  np.full(3, C_NS2_PER_M2))


@pytest.mark.parametrize("grade", [-0.1, -0.02, 0.0, 0.05, 0.1, 0.3])
def test_grade_force(road, grade):
    expected = MASS_KG * GRAVITY_MPS2 * math.sin(math.atan(grade))
    f = road_forces(road, np.array([10.0]), np.zeros(1), np.array([grade]), np.full(1, 20.0))
    assert f.grade_n[0] == pytest.approx(expected, rel=1e-12, abs=1e-12)
    # sin(atan(g)), not g: differs measurably at 30 %
    if grade == 0.3:
        assert abs(f.grade_n[0] - MASS_KG * GRAVITY_MPS2 * grade) > 100.0
    # extra mass (two-speed gearbox) adds to the grade force too
    f15 = road_forces(road, np.array([10.0]), np.zeros(1), np.array([grade]),
                      np.full(1, 20.0), extra_mass_kg=15.0)
    assert f15.grade_n[0] == pytest.approx(expected * (MASS_KG + 15.0) / MASS_KG,
                                           rel=1e-12, abs=1e-12)


def test_gravity_is_standard():
    assert GRAVITY_MPS2 == pytest.approx(9.80665)


@pytest.mark.parametrize("accel", [-3.0, -0.5, 0.7, 2.5])
def test_inertia_uses_three_percent_rotating_mass(road, accel):
    f = road_forces(road, np.array([12.0]), np.array([accel]), np.zeros(1), np.full(1, 20.0))
    assert f.inertia_n[0] == pytest.approx(MASS_KG * 1.03 * accel, rel=1e-12)
    f15 = road_forces(road, np.array([12.0]), np.array([accel]), np.zeros(1),
                      np.full(1, 20.0), extra_mass_kg=15.0)
    assert f15.inertia_n[0] == pytest.approx((MASS_KG + 15.0) * 1.03 * accel, rel=1e-12)


def test_resistances_vanish_at_standstill(road):
    f = road_forces(road, np.zeros(2), np.zeros(2), np.array([0.1, -0.1]), np.full(2, 20.0))
    np.testing.assert_array_equal(f.total_n, np.zeros(2))


def test_kinetic_energy_exactness_of_step_scheme(road):
    rng = np.random.default_rng(12)
    n = 500
    v0 = rng.uniform(0.0, 40.0, n)
    dt = rng.choice([0.1, 0.5, 1.0, 2.0], n)
    v1 = np.clip(v0 + rng.uniform(-5.0, 5.0, n) * dt, 0.0, 40.0)
    v_mean = 0.5 * (v0 + v1)
    a = (v1 - v0) / dt
    extra = 15.0
    f = road_forces(road, v_mean, a, np.zeros(n), np.full(n, 20.0), extra_mass_kg=extra)
    m_eq = (MASS_KG + extra) * 1.03
    work = f.inertia_n * v_mean * dt
    np.testing.assert_allclose(work, 0.5 * m_eq * (v1**2 - v0**2), rtol=1e-11, atol=1e-6)
    # a cycle's accelerations and decelerations cancel to the net kinetic energy change
    v = np.concatenate(([0.0], rng.uniform(0.0, 30.0, 200), [0.0]))
    fv = road_forces(road, 0.5 * (v[1:] + v[:-1]), np.diff(v), np.zeros(v.size - 1),
                     np.full(v.size - 1, 20.0))
    assert abs(np.sum(fv.inertia_n * 0.5 * (v[1:] + v[:-1]))) < 1e-6


def test_forces_share_the_batch_shape_whichever_input_carries_it(road):
    v = np.array([0.0, 10.0, 20.0])
    f = road_forces(road, v, 0.5, 0.0, 20.0)  # scalar acceleration, grade, ambient
    forces = ("rolling_n", "aero_n", "grade_n", "inertia_n")
    assert {getattr(f, k).shape for k in forces} == {(3,)}
    g = road_forces(road, 10.0, np.array([0.0, 1.0]), 0.0, 20.0)  # only accel is batched
    assert {getattr(g, k).shape for k in forces} == {(2,)}
    np.testing.assert_allclose(g.aero_n, road_forces(road, 10.0, 0.0, 0.0, 20.0).aero_n)
