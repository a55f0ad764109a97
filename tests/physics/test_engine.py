"""Engine: WOT envelope, synthesized fuel map, optimal line, dynamics, transient penalty."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evgym.config import from_mapping, to_mapping
from evgym.physics import engine as eng

RPM = eng.RPM_TO_RADPS
P = eng.EngineParams()


# ------------------------------------------------------------------------ envelope


def test_wot_passes_through_published_rated_points():
    assert float(eng.max_torque_nm(P, 4300 * RPM)) == pytest.approx(140.0, abs=1e-9)
    assert float(eng.max_torque_nm(P, 5600 * RPM)) * 5600 * RPM == pytest.approx(75e3, rel=1e-4)
    w = np.linspace(P.idle_speed_radps, P.max_speed_radps, 5001)
    t = eng.max_torque_nm(P, w)
    assert w[np.argmax(t)] / RPM == pytest.approx(4300, abs=2)
    assert np.max(t) == pytest.approx(140.0, abs=1e-3)
    assert w[np.argmax(t * w)] / RPM == pytest.approx(5600, abs=2)
    assert P.rated_power_w == pytest.approx(75e3, rel=1e-4)


def test_wot_zero_above_max_speed_and_published_geometry():
    assert float(eng.max_torque_nm(P, P.max_speed_radps * 1.01)) == 0.0
    assert P.max_speed_radps / RPM == pytest.approx(5600)  # GM spec sheet (thesis App. A.2)
    assert P.displacement_m3 == pytest.approx(1.490e-3)
    assert P.compression_ratio == 12.5


def test_friction_rises_with_speed_and_motoring_includes_pumping():
    w = np.array([800, 2000, 4000, 5600]) * RPM
    f = eng.friction_torque_nm(P, w)
    assert np.all(np.diff(f) > 0)
    assert 3.0 < f[0] < 10.0 and 10.0 < f[-1] < 30.0  # modern 1.5 L I-4 magnitudes
    assert np.all(eng.motoring_torque_nm(P, w) > f)


# ------------------------------------------------------------------------ fuel map


def _best_bsfc(p):
    ww, tt, b = eng.bsfc_map(p, 200, 200)
    i = np.nanargmin(b)
    return b.flat[i], ww.flat[i], tt.flat[i]


def test_best_bsfc_value_and_location():
    b, w, t = _best_bsfc(P)
    assert 230.0 <= b <= 240.0
    assert 1800.0 <= w / RPM <= 3200.0
    frac = t / float(eng.max_torque_nm(P, w))
    assert 0.5 <= frac <= 0.95  # mid-high load, not at WOT
    # brake efficiency at the optimum, from the LHV: 3.6e6 / (bsfc * LHV)
    eta = float(eng.brake_efficiency(P, w, t))
    assert eta == pytest.approx(3.6e9 / (b * P.fuel_lhv_j_per_kg), rel=1e-9)


def test_bsfc_map_shape_and_nan_only_above_wot():
    ww, tt, b = eng.bsfc_map(P, 30, 20)
    assert ww.shape == tt.shape == b.shape == (20, 30)
    above = tt > eng.max_torque_nm(P, ww) + 1e-9
    assert np.all(np.isnan(b[above])) and np.all(np.isfinite(b[~above]))


@pytest.mark.parametrize("rpm", [800, 1000, 2000, 3000, 4300, 5600])
def test_fuel_rate_monotone_in_torque(rpm):
    w = rpm * RPM
    t = np.linspace(-float(eng.motoring_torque_nm(P, w)), float(eng.max_torque_nm(P, w)), 400)
    f = eng.fuel_rate_gps(P, w, t)
    assert np.all(np.diff(f) >= 0.0)
    assert np.all(np.diff(f[t > -float(eng.motoring_torque_nm(P, w)) + 1.0]) > 0.0)


def test_fuel_zero_when_off_and_at_fuel_cut_idle_positive():
    assert float(eng.fuel_rate_gps(P, 2000 * RPM, 80.0, on=False)) == 0.0
    on = np.array([True, False, True])
    f = eng.fuel_rate_gps(P, 2000 * RPM, np.array([50.0, 50.0, 0.0]), on)
    assert f[1] == 0.0 and f[0] > f[2] > 0.0
    cut = -float(eng.motoring_torque_nm(P, 2000 * RPM))
    assert float(eng.fuel_rate_gps(P, 2000 * RPM, cut)) == 0.0
    assert float(eng.fuel_rate_gps(P, 2000 * RPM, cut - 50.0)) == 0.0
    idle = eng.idle_fuel_rate_gps(P)
    assert 0.03 < idle < 0.2  # warm idle of a 1.5 L engine, ~0.2-0.7 L/h


def test_fuel_clipped_to_wot():
    w = 2500 * RPM
    wot = float(eng.max_torque_nm(P, w))
    assert float(eng.fuel_rate_gps(P, w, wot + 50)) == pytest.approx(
        float(eng.fuel_rate_gps(P, w, wot)))


def test_torque_from_fuel_inverts_fuel_map():
    w = np.array([900, 1500, 2500, 4000, 5500]) * RPM
    for frac in (0.05, 0.3, 0.7, 1.0):
        t = frac * eng.max_torque_nm(P, w)
        f = eng.fuel_rate_gps(P, w, t)
        np.testing.assert_allclose(eng.torque_from_fuel_nm(P, w, f), t, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(eng.torque_from_fuel_nm(P, w, 0.0), -eng.motoring_torque_nm(P, w))


def test_fuel_power_uses_lhv():
    assert float(eng.fuel_power_w(P, 1.0)) == pytest.approx(42.6e3)


# ------------------------------------------------------------ optimal operating line


def test_ool_is_minimum_fuel_point_brute_force():
    rng = np.random.default_rng(7)
    powers = np.concatenate([rng.uniform(1e3, 74e3, 25), [5e3, 20e3, 40e3, 60e3]])
    w_fine = np.linspace(P.idle_speed_radps, P.max_speed_radps, 20001)
    w_ool, t_ool = eng.ool_point(P, powers)
    f_ool = eng.fuel_rate_gps(P, w_ool, t_ool)
    np.testing.assert_allclose(w_ool * t_ool, powers, rtol=1e-9)
    assert np.all(t_ool <= eng.max_torque_nm(P, w_ool) + 1e-9)
    for pw, f in zip(powers, f_ool, strict=True):
        t = pw / w_fine
        ok = t <= eng.max_torque_nm(P, w_fine)
        brute = np.min(eng.fuel_rate_gps(P, w_fine[ok], t[ok]))
        assert brute * (1 - 1e-9) <= f <= brute * (1 + 2e-3), pw


def test_ool_table_and_zero_and_rated_power():
    line = eng.optimal_operating_line(P)
    assert line.power_w[0] == 0.0 and line.power_w[-1] == pytest.approx(75e3, rel=1e-3)
    assert not line.speed_radps.flags.writeable  # cached tables cannot be corrupted
    w0, t0 = eng.ool_point(P, 0.0)
    assert float(t0) == 0.0 and float(w0) == pytest.approx(P.idle_speed_radps)
    w1, t1 = eng.ool_point(P, 1e6)  # beyond rated: clipped to rated power
    assert float(w1 * t1) == pytest.approx(line.power_w[-1], rel=1e-9)
    # the optimal line runs at high load: mid-range points use >= 60 % of WOT torque
    mid = (line.power_w > 10e3) & (line.power_w < 60e3)
    assert np.all(line.torque_nm[mid] >= 0.6 * eng.max_torque_nm(P, line.speed_radps[mid]))


def test_ool_batched_shape():
    w, t = eng.ool_point(P, np.full((3, 4), 20e3))
    assert w.shape == t.shape == (3, 4)


# ---------------------------------------------------------------- rotational dynamics


def test_engine_speed_step_newton_and_inertia_torque_energy():
    w0 = np.array([100.0, 200.0, 300.0])
    w1 = eng.engine_speed_step(P, w0, np.array([50.0, 0.0, 10.0]), np.array([20.0, 0.0, 40.0]),
                               0.1)
    np.testing.assert_allclose(w1, w0 + 0.1 * np.array([30.0, 0.0, -30.0]) / P.inertia_kgm2)
    ti = eng.inertia_torque_nm(P, w0, w1, 0.1)
    # torque x mean speed x dt = change of kinetic energy, exactly
    np.testing.assert_allclose(ti * 0.5 * (w0 + w1) * 0.1,
                               0.5 * P.inertia_kgm2 * (w1**2 - w0**2))
    assert float(eng.engine_speed_step(P, 10.0, 0.0, 1e6, 1.0)) == 0.0  # clipped at 0


# ------------------------------------------------------------------ transient penalty


def test_transient_50_to_60_nm_step_costs_about_0_05_g():
    r = eng.simulate_transient(P, 1000 * RPM, 50.0, 1000 * RPM, 60.0)
    assert 0.02 <= float(r.penalty_g) <= 0.1
    # a map of steps (ramp time 0) at +10 N*m, 1000 rpm, no speed change, is of the
    # same order; the Volt's map of 1 s ramps charges far less (no reserve below the
    # rise-rate threshold)
    steps = dataclasses.replace(P, dynamics=dataclasses.replace(P.dynamics,
                                                                map_ramp_time_s=0.0))
    assert 0.02 <= float(eng.transient_penalty_g(steps, 0.0, 10.0, 1000 * RPM)) <= 0.1
    assert float(eng.transient_penalty_g(P, 0.0, 10.0, 1000 * RPM)) < 0.3 * float(r.penalty_g)


def test_transient_zero_change_zero_penalty():
    r = eng.simulate_transient(P, 2000 * RPM, 70.0, 2000 * RPM, 70.0)
    assert float(r.penalty_g) == pytest.approx(0.0, abs=1e-9)
    assert float(r.torque_error_nm_s) == pytest.approx(0.0, abs=1e-6)
    assert float(eng.transient_penalty_g(P, 0.0, 0.0, 2000 * RPM)) == 0.0


def test_transient_decrease_documented_positive_and_comparable():
    # decreases also cost fuel: the manifold empties slowly and the spark path
    # holds the torque down meanwhile (module doc); same order as the increase
    up = float(eng.simulate_transient(P, 1000 * RPM, 50.0, 1000 * RPM, 60.0).penalty_g)
    down = float(eng.simulate_transient(P, 1000 * RPM, 60.0, 1000 * RPM, 50.0).penalty_g)
    assert down > 0.0 and 0.5 < down / up < 2.0
    m_up = float(eng.transient_penalty_g(P, 0.0, 20.0, 1000 * RPM))
    m_down = float(eng.transient_penalty_g(P, 0.0, -20.0, 1000 * RPM))
    assert m_down > 0.0 and 0.5 < m_down / m_up < 2.0


def test_transient_map_grows_with_change_and_is_nonnegative():
    m = eng.transient_penalty_map(P)
    assert np.all(m.penalty_g >= 0.0) and np.all(np.isfinite(m.penalty_g))
    assert not m.penalty_g.flags.writeable
    dts = np.array([0.0, 5.0, 10.0, 20.0, 40.0, 70.0])
    g = eng.transient_penalty_g(P, 0.0, dts, 1500 * RPM)
    assert np.all(np.diff(g) > 0)
    gw = eng.transient_penalty_g(P, np.array([0.0, 1000.0, 3000.0]) * RPM, 20.0, 1000 * RPM)
    assert np.all(np.diff(gw) > 0)
    assert float(eng.transient_penalty_g(P, 500 * RPM, 0.0, 1000 * RPM)) > 0.0
    # the fuel of a surplus burnt at retarded spark grows with speed
    gs = eng.transient_penalty_g(P, 0.0, 30.0, np.array([1000.0, 2000.0, 3000.0]) * RPM)
    assert np.all(np.diff(gs) > 0)


def test_transient_penalty_batched_and_clipped_beyond_map():
    g = eng.transient_penalty_g(P, np.zeros((3, 1)), np.array([0.0, 10.0, 20.0, 1e4]),
                                2000 * RPM)
    assert g.shape == (3, 4)
    assert g[0, 3] == pytest.approx(float(eng.transient_penalty_g(P, 0.0, 100.0, 2000 * RPM)))
    # below the lowest map speed: the lowest speed's value
    assert float(eng.transient_penalty_g(P, 0.0, 20.0, 10.0)) == pytest.approx(
        float(eng.transient_penalty_g(P, 0.0, 20.0, 1000 * RPM)))


def test_transient_simulation_batched():
    r = eng.simulate_transient(P, np.array([1000, 2000]) * RPM, 40.0, np.array([1000, 2500]) * RPM,
                               np.array([[50.0], [60.0]]))
    assert r.penalty_g.shape == (2, 2) and np.all(r.penalty_g > 0)


def test_no_reserve_leaves_the_air_path_penalty():
    p0 = dataclasses.replace(P, dynamics=dataclasses.replace(P.dynamics,
                                                             torque_reserve_per_nm=0.0))
    with_r = float(eng.simulate_transient(P, 1000 * RPM, 50.0, 1000 * RPM, 60.0).penalty_g)
    without = float(eng.simulate_transient(p0, 1000 * RPM, 50.0, 1000 * RPM, 60.0).penalty_g)
    assert 0.0 < without < with_r


def test_step_gets_the_reserve_a_slow_ramp_of_the_same_size_none():
    # only the request rise faster than the rate threshold builds a reserve
    p0 = dataclasses.replace(P, dynamics=dataclasses.replace(P.dynamics,
                                                             torque_reserve_per_nm=0.0))
    args = (1000 * RPM, 50.0, 1000 * RPM, 70.0)
    step, step0 = (float(eng.simulate_transient(q, *args).penalty_g) for q in (P, p0))
    ramp, ramp0 = (float(eng.simulate_transient(q, *args, ramp_time_s=2.0).penalty_g)
                   for q in (P, p0))
    assert step > 3.0 * step0  # the step's penalty is mostly its reserve
    assert ramp == pytest.approx(ramp0, rel=1e-9)  # 10 N*m/s < threshold: no reserve
    thr = P.dynamics.torque_reserve_rate_threshold_nm_per_s
    assert 10.0 < thr < 5000.0  # the test's ramp is below it, the step far above


def _coarse(p, h=0.005):
    # 5 ms instead of 2 ms: the UDDS trajectory's excess moves by 0.45 %
    return dataclasses.replace(p, dynamics=dataclasses.replace(p.dynamics, sim_step_s=h))


def test_trajectory_of_one_ramp_is_the_ramp_transient():
    p = _coarse(P)
    w = np.array([1500.0, 1700.0]) * RPM
    t = np.array([40.0, 65.0])
    traj = eng.simulate_trajectory(p, 1.0, w, t)
    ramp = eng.simulate_transient(p, w[0], t[0], w[1], t[1], ramp_time_s=1.0)
    assert float(traj.excess_g) == pytest.approx(float(ramp.penalty_g), rel=1e-6)
    assert float(traj.fuel_g) == pytest.approx(float(ramp.fuel_g), rel=1e-6)
    assert traj.interval_excess_g.shape == (2,) and traj.interval_excess_g[0] == 0.0
    assert traj.interval_excess_g.sum() == pytest.approx(float(traj.excess_g), rel=1e-9)
    # batched: rows are independent
    both = eng.simulate_trajectory(p, 1.0, np.stack([w, w]), np.stack([t, t[::-1]]))
    assert both.excess_g[0] == pytest.approx(float(traj.excess_g), rel=1e-9)
    assert both.excess_g[1] > 0.0


def test_trajectory_input_errors():
    with pytest.raises(ValueError, match="shape"):
        eng.simulate_trajectory(P, 1.0, np.ones(3), np.ones(4))
    with pytest.raises(ValueError, match="dt_s"):
        eng.simulate_trajectory(P, 0.0, np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match="finite"):
        eng.simulate_trajectory(P, 1.0, np.ones(3), np.array([1.0, np.nan, 1.0]))
    with pytest.raises(ValueError, match="settle_s"):
        eng.simulate_trajectory(P, 1.0, np.ones(3), np.ones(3), settle_s=-1.0)
    with pytest.raises(ValueError, match="step_s"):
        eng.simulate_trajectory(P, 1.0, np.ones(3), np.ones(3), step_s=0.0)
    with pytest.raises(ValueError, match="ramp_time_s"):
        eng.simulate_transient(P, 100.0, 40.0, 100.0, 50.0, ramp_time_s=-1.0)


def _settled_changes():
    """A trajectory of separate 1 s changes (each followed by 3 s at rest, as long as
    a map entry settles) at the Volt's usual points: a small wobble, torque swings at
    1000 rpm, speed changes."""
    pts = [(1000, 40), (1000, 44), (1000, 68), (1000, 40), (1300, 55), (2000, 75),
           (2000, 78), (1000, 38)]
    w, t = [], []
    for rpm, nm in pts:
        w += [rpm * RPM] * 4
        t += [float(nm)] * 4
    return np.array(w), np.array(t)


def test_map_sum_agrees_with_the_mvem_on_separate_changes():
    # the map is the MVEM's cost of one change from rest: summed over changes that
    # settle before the next one it must give the trajectory's excess fuel
    p = _coarse(P)
    w, t = _settled_changes()
    traj = eng.simulate_trajectory(p, 1.0, w, t)
    m = eng.transient_penalty_g(P, np.diff(w), np.diff(t), np.minimum(w[1:], w[:-1]))
    assert float(traj.excess_g) > 0.02
    assert m.sum() == pytest.approx(float(traj.excess_g), rel=0.2)


def test_map_charges_a_continuing_ramp_more_than_the_mvem():
    # the limit of a per-step map: the ECU integrator repays a ramp's lag when the
    # ramp stops, so a ramp that goes on over five steps repays once in the MVEM
    # but five times in the map sum (module doc)
    p = _coarse(P)
    t = np.array([40.0, 40.0, 45.0, 50.0, 55.0, 60.0, 65.0])
    w = np.full(t.shape, 1000 * RPM)
    traj = float(eng.simulate_trajectory(p, 1.0, w, t).excess_g)
    m = float(eng.transient_penalty_g(P, 0.0, np.diff(t), 1000 * RPM).sum())
    assert traj < 0.6 * m


def test_wot_air_reachable_by_the_mean_value_model():
    w = np.linspace(P.idle_speed_radps, P.max_speed_radps, 50)
    pm = eng.steady_manifold_pressure_pa(P, w, eng.max_torque_nm(P, w))
    assert np.all(pm < 0.99 * P.dynamics.ambient_pressure_pa)


# ---------------------------------------------------------------------------- config


def test_params_round_trip_through_mapping():
    data = to_mapping(P)
    assert from_mapping(eng.EngineParams, data) == P
    assert hash(P) == hash(from_mapping(eng.EngineParams, data))


def test_params_given_lists_stay_hashable():
    p = eng.EngineParams(wot_speed_radps=list(P.wot_speed_radps),
                         wot_torque_nm=list(P.wot_torque_nm))
    assert p == P and hash(p) == hash(P)


def test_params_validation():
    with pytest.raises(ValueError):
        eng.EngineParams(wot_speed_radps=(100.0, 50.0), wot_torque_nm=(1.0, 2.0))
    with pytest.raises(ValueError):
        eng.EngineDynamicsParams(map_d_torque_nm=(1.0, 2.0))


# ------------------------------------------------------------------------ invariants

finite = st.floats(min_value=-2000.0, max_value=2000.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(w=finite, t=st.floats(min_value=-1e4, max_value=1e4, allow_nan=False),
       on=st.booleans(), power=st.floats(min_value=-1e6, max_value=1e6, allow_nan=False),
       fuel=st.floats(min_value=-10.0, max_value=100.0, allow_nan=False))
def test_no_nan_or_inf_for_any_input(w, t, on, power, fuel):
    f = eng.fuel_rate_gps(P, w, t, on)
    assert np.isfinite(f) and f >= 0.0
    assert np.isfinite(eng.torque_from_fuel_nm(P, w, fuel))
    assert np.isfinite(eng.brake_efficiency(P, w, t))
    ws, ts = eng.ool_point(P, power)
    assert np.isfinite(ws) and np.isfinite(ts) and ts >= 0.0
    g = eng.transient_penalty_g(P, w, t, power)
    assert np.isfinite(g) and g >= 0.0
