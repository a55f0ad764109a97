"""The heater's cabin warm-up (evgym.physics.auxiliaries): its energy, its limits,
and that the BEV step, the simulation and the env all book it the same way."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import yaml

import evgym  # noqa: F401  (registers the envs)
from evgym.controllers.bev import max_regen
from evgym.cycles import load_cycle
from evgym.physics.auxiliaries import cabin_warmup_power_w, hvac_power_w
from evgym.simulate import simulate_bev
from evgym.vehicles.bev import StepDemand, bev_step, initial_state
from evgym.vehicles.loader import ConfigError, load_vehicle, vehicle_from_mapping

C_J_PER_K = 80000.0
TAU_S = 120.0


def _warm(p, capacity=C_J_PER_K, tau=TAU_S):
    aux = dataclasses.replace(p.aux, cabin_heat_capacity_j_per_k=capacity,
                              cabin_warmup_tau_s=tau)
    return dataclasses.replace(p, aux=aux)


def test_warmup_delivers_the_heat_the_cabin_stores():
    """Unclipped, the step means over a long trip add up to C (T_set - T0), for any
    step length; the first step's mean is below the power at t = 0."""
    aux = _warm(load_vehicle("bolt")).aux
    for dt in (0.1, 1.0, 7.0):
        t = np.arange(0.0, 40 * TAU_S, dt)
        energy = float(np.sum(cabin_warmup_power_w(aux, 0.0, t, dt, 6.0)) * dt)
        assert energy == pytest.approx(C_J_PER_K * (aux.cabin_setpoint_c - 6.0), rel=1e-9)
    at0 = float(cabin_warmup_power_w(aux, 0.0, 0.0, 0.0, 6.0))
    assert at0 == pytest.approx(C_J_PER_K * (aux.cabin_setpoint_c - 6.0) / TAU_S)
    assert float(cabin_warmup_power_w(aux, 0.0, 0.0, 1.0, 6.0)) < at0


def test_warmup_off_for_a_warm_cabin_unknown_time_and_zero_capacity():
    aux = _warm(load_vehicle("bolt")).aux
    assert float(cabin_warmup_power_w(aux, -5.0, 10.0, 1.0, aux.cabin_setpoint_c + 2)) == 0.0
    assert float(cabin_warmup_power_w(aux, -5.0, np.nan, 1.0, 0.0)) == 0.0
    cold = dataclasses.replace(aux, cabin_heat_capacity_j_per_k=0.0)
    assert float(cabin_warmup_power_w(cold, -5.0, 0.0, 1.0, 0.0)) == 0.0
    # no cabin temperature: a cabin soaked at the ambient
    assert float(cabin_warmup_power_w(aux, -5.0, 3.0, 1.0, np.nan)) == \
        float(cabin_warmup_power_w(aux, -5.0, 3.0, 1.0, -5.0))


def test_heater_rating_caps_steady_plus_warmup():
    """The warm-up adds to the steady heater only up to the rating; above the
    heater-off temperature the warm-up alone acts."""
    aux = _warm(load_vehicle("bolt"), capacity=5e5).aux
    total = hvac_power_w(aux, -10.0, 0.0, 1.0, -10.0)
    assert float(total) == pytest.approx(aux.heater_max_w)
    steady = float(hvac_power_w(aux, -10.0))
    assert steady < aux.heater_max_w
    late = float(hvac_power_w(aux, -10.0, 50 * TAU_S, 1.0, -10.0))
    assert late == pytest.approx(steady, abs=1e-6)


def test_bev_step_books_the_warmup_and_is_unchanged_without_it():
    p = load_vehicle("bolt")
    n = 3
    s = initial_state(p, n, soc=0.8, temp_c=0.0)
    v0, v1 = np.array([0.0, 5.0, 12.0]), np.array([1.0, 6.0, 12.0])
    plain = StepDemand(v0, v1, np.zeros(n), np.full(n, 0.0), 1.0)
    timed = plain._replace(trip_time_s=30.0, cabin0_c=np.array([2.0, np.nan, 25.0]))
    r_plain, s_plain = bev_step(p, s, plain, max_regen(p, s, plain))
    r_timed, s_timed = bev_step(p, s, timed, max_regen(p, s, timed))
    # capacity 0 (every bundled vehicle): the trip time changes nothing, bit for bit
    for a, b in zip(r_plain, r_timed, strict=True):
        np.testing.assert_array_equal(a, b)
    pw = _warm(p)
    r_warm, _ = bev_step(pw, s, timed, max_regen(pw, s, timed))
    expected = hvac_power_w(pw.aux, 0.0, 30.0, 1.0, np.array([2.0, np.nan, 25.0]))
    np.testing.assert_allclose(r_warm.hvac_w, expected, rtol=1e-12)
    assert r_warm.hvac_w[0] > r_plain.hvac_w[0] and r_warm.hvac_w[2] == r_plain.hvac_w[2]
    assert np.all(r_warm.batt_power_w[:2] > r_plain.batt_power_w[:2])


def test_simulation_adds_the_stored_heat_once():
    """Over UDDS (1369 s, tau 120 s) the cold-soaked cabin takes C (T_set - T_amb)
    more heater energy than the steady law where the rating leaves room (here:
    2.2 kW steady + at most 2.1 kW warm-up against 7.5 kW); a warm-up the rating
    clips delivers less."""
    p = load_vehicle("bolt")
    cyc = load_cycle("udds")
    base = simulate_bev(p, cyc, max_regen, ambient_c=5.0)
    small = 16000.0
    warm = simulate_bev(_warm(p, capacity=small), cyc, max_regen, ambient_c=5.0)
    extra_j = (warm.total_wh("hvac_w")[0] - base.total_wh("hvac_w")[0]) * 3600.0
    assert extra_j == pytest.approx(small * (p.aux.cabin_setpoint_c - 5.0), rel=1e-4)
    big = simulate_bev(_warm(p, capacity=5 * small), cyc, max_regen, ambient_c=5.0)
    clipped_j = (big.total_wh("hvac_w")[0] - base.total_wh("hvac_w")[0]) * 3600.0
    assert clipped_j < 5 * small * (p.aux.cabin_setpoint_c - 5.0) - 1e4
    assert np.max(big.trace["hvac_w"]) == pytest.approx(p.aux.heater_max_w)


def test_env_step_books_the_warmup_from_reset(tmp_path):
    """The env's episode is the warm-up's trip: its first step's heater power is the
    steady law plus the warm-up of a cabin soaked at the ambient."""
    cfg = tmp_path / "bolt_warm.yaml"
    cfg.write_text(yaml.safe_dump({"extends": "bolt", "name": "bolt_warm",
                                   "aux": {"cabin_heat_capacity_j_per_k": C_J_PER_K,
                                           "cabin_warmup_tau_s": TAU_S}}))
    env = gym.make("evgym/BoltBEV-v0", vehicle=str(cfg), ambient_c=0.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    aux = load_vehicle(str(cfg)).aux
    assert info["hvac_w"] == pytest.approx(float(hvac_power_w(aux, 0.0, 0.0, 1.0, 0.0)))
    assert info["hvac_w"] > float(hvac_power_w(aux, 0.0)) + 100.0
    env.close()


def test_volt_rejects_a_cabin_warmup():
    from evgym.vehicles.loader import read_vehicle_mapping, resolve_vehicle_path

    mapping = read_vehicle_mapping(resolve_vehicle_path("volt"))
    mapping.setdefault("aux", {})["cabin_heat_capacity_j_per_k"] = 5e4
    with pytest.raises(ConfigError, match="cabin_heat_capacity_j_per_k"):
        vehicle_from_mapping(mapping)


def test_row_operations_carry_trip_time_and_cabin_temperature():
    from evgym.vehicles.rows import concat_rows, repeat_rows, take_rows

    z = np.zeros(2)
    a = StepDemand(z, z, z, z, 1.0, trip_time_s=5.0, cabin0_c=np.array([10.0, 12.0]))
    b = StepDemand(z, z, z, z, 1.0, trip_time_s=np.array([7.0, 8.0]),
                   cabin0_c=np.array([14.0, 16.0]))
    both = concat_rows(a, b)
    np.testing.assert_array_equal(both.trip_time_s, [5.0, 5.0, 7.0, 8.0])
    np.testing.assert_array_equal(both.cabin0_c, [10.0, 12.0, 14.0, 16.0])
    assert repeat_rows(a, 2).trip_time_s == 5.0
    np.testing.assert_array_equal(repeat_rows(a, 2).cabin0_c, [10.0, 10.0, 12.0, 12.0])
    np.testing.assert_array_equal(take_rows(b, [1]).trip_time_s, [8.0])
    with pytest.raises(ValueError, match="cabin0_c"):
        concat_rows(a, StepDemand(z, z, z, z, 1.0, trip_time_s=1.0))
