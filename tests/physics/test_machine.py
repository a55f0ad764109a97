"""Traction machine envelope, loss map and inverter loss (evgym.physics.machine/inverter).

References: bolt_bev_model_validated Table 3 (150 kW, 360 N*m, 8810 rpm), eq. 19-23
(electrical = mechanical + loss; motoring/generating efficiency), "peak efficiency of
97 %" (GM map, Fig. 4) and "peak inverter efficiency of 98 %" (Fig. 5).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from evgym.physics.inverter import (
    SIX_STEP_PHASE_RMS_PER_VDC,
    coefficients_from_datasheet,
    gated_off,
    inverter_loss_w,
    inverter_phase_current_a,
    sized_igbt_coefficients,
    zero_torque_current_a,
    zero_torque_losses_w,
)
from evgym.physics.machine import (
    RPM_TO_RADPS,
    efficiency_map,
    machine_efficiency,
    machine_electrical_power_w,
    machine_loss_w,
    max_torque_nm,
    phase_current_a,
)
from evgym.vehicles import load_vehicle


@pytest.fixture(scope="module")
def bolt():
    return load_vehicle("bolt")


@pytest.fixture(scope="module")
def machine(bolt):
    return bolt.machine


@pytest.fixture(scope="module")
def grid(machine):
    """Dense (speed, torque) grid over the motoring envelope, with its mask."""
    w = np.linspace(machine.max_speed_radps / 400, machine.max_speed_radps, 400)
    t = np.linspace(machine.peak_torque_nm / 300, machine.peak_torque_nm, 300)
    ww, tt = np.meshgrid(w, t)
    inside = tt <= max_torque_nm(machine, ww)
    return ww, tt, inside


def test_bolt_ratings_are_table_3(machine):
    assert machine.peak_power_w == 150e3
    assert machine.peak_torque_nm == 360.0
    assert machine.max_speed_radps / RPM_TO_RADPS == pytest.approx(8810.0, abs=0.5)
    assert machine.base_speed_radps == pytest.approx(150e3 / 360.0)


@pytest.mark.parametrize("rpm", [0.0, 500.0, 1000.0, 3979.0, 4000.0, 6000.0, 8000.0, "max"])
def test_envelope_is_min_of_torque_and_power(machine, rpm):
    w = machine.max_speed_radps if rpm == "max" else rpm * RPM_TO_RADPS
    expected = 360.0 if w == 0 else min(360.0, 150e3 / w)
    assert float(max_torque_nm(machine, w)) == pytest.approx(expected, rel=1e-12)
    # symmetric in the sign of the speed (reverse / generating quadrant)
    assert float(max_torque_nm(machine, -w)) == pytest.approx(expected, rel=1e-12)
    # never more than the peak power
    assert float(max_torque_nm(machine, w)) * w <= 150e3 * (1 + 1e-12)


def test_envelope_zero_beyond_max_speed(machine):
    w = machine.max_speed_radps * np.array([1.0 + 1e-6, 1.01, 1.5, 3.0])
    np.testing.assert_array_equal(max_torque_nm(machine, w), np.zeros(4))
    assert float(max_torque_nm(machine, machine.max_speed_radps)) > 0.0


def test_losses_nonnegative_and_symmetric(machine):
    w = np.linspace(-machine.max_speed_radps, machine.max_speed_radps, 81)
    t = np.linspace(-machine.peak_torque_nm, machine.peak_torque_nm, 61)
    ww, tt = np.meshgrid(w, t)
    loss = machine_loss_w(machine, ww, tt)
    assert np.all(np.isfinite(loss)) and np.all(loss >= 0.0)
    np.testing.assert_array_equal(loss, machine_loss_w(machine, ww, -tt))  # motoring/generating
    np.testing.assert_array_equal(loss, machine_loss_w(machine, -ww, tt))  # direction of spin
    assert float(machine_loss_w(machine, 0.0, 0.0)) == 0.0
    # loss grows with torque at fixed speed (copper) and with speed at fixed torque (iron)
    assert np.all(np.diff(machine_loss_w(machine, 300.0, np.linspace(0, 360, 20))) > 0)
    assert np.all(np.diff(machine_loss_w(machine, np.linspace(1, 900, 20), 50.0)) > 0)


def test_copper_loss_at_rated_current(machine):
    # config comment: 3 R I^2 = 10.6 kW at 400 A (below field weakening, no d current)
    i = float(phase_current_a(machine, 100.0, 360.0))
    assert i == pytest.approx(400.0, rel=1e-12)
    assert 3 * machine.stator_resistance_ohm * i**2 == pytest.approx(10560.0, rel=1e-9)


EQ23_POINTS = [(1000, 50), (2500, 300), (4500, 130), (7000, 100), (8500, 20)]


@pytest.mark.parametrize(("rpm", "torque"), EQ23_POINTS)
def test_eq23_motoring_efficiency(machine, rpm, torque):
    w = rpm * RPM_TO_RADPS
    loss = float(machine_loss_w(machine, w, torque))
    # motoring: P_loss = T w (1 - eta) / eta, eta = T w / (T w + P_loss)
    eta_m = float(machine_efficiency(machine, w, torque))
    assert 0.0 < eta_m < 1.0
    assert torque * w * (1.0 - eta_m) / eta_m == pytest.approx(loss, rel=1e-9)
    assert float(machine_electrical_power_w(machine, w, torque)) == pytest.approx(
        torque * w + loss, rel=1e-12)


@pytest.mark.parametrize(("rpm", "torque"), EQ23_POINTS)
def test_eq23_generating_electrical_power(machine, rpm, torque):
    w = rpm * RPM_TO_RADPS
    loss = float(machine_loss_w(machine, w, torque))
    elec_g = float(machine_electrical_power_w(machine, w, -torque))
    # generating: |P_elec| = |T w| - P_loss (same loss as motoring at |T|)
    assert elec_g < 0.0
    assert -elec_g == pytest.approx(torque * w - loss, rel=1e-12)


@pytest.mark.parametrize(("rpm", "torque"), EQ23_POINTS[2:3])
def test_eq23_generating_efficiency(machine, rpm, torque):
    w = rpm * RPM_TO_RADPS
    loss = float(machine_loss_w(machine, w, torque))
    eta_m = float(machine_efficiency(machine, w, torque))
    eta_g = float(machine_efficiency(machine, w, -torque))
    # generating: P_loss = |T w| (1 - eta)
    assert 0.0 < eta_g < 1.0
    assert torque * w * (1.0 - eta_g) == pytest.approx(loss, rel=1e-9)
    # same loss, so generating efficiency is the lower one: 1 - x < 1 / (1 + x)
    assert eta_g < eta_m


def test_efficiency_zero_without_mechanical_power(machine):
    assert float(machine_efficiency(machine, 0.0, 100.0)) == 0.0
    assert float(machine_efficiency(machine, 300.0, 0.0)) == 0.0


def test_bolt_peak_efficiency_and_location(machine, grid):
    ww, tt, inside = grid
    eta = np.where(inside, machine_efficiency(machine, ww, tt), 0.0)
    k = np.unravel_index(np.argmax(eta), eta.shape)
    peak, rpm, torque = eta[k], ww[k] / RPM_TO_RADPS, tt[k]
    assert 0.965 <= peak <= 0.975  # [Bolt]: 97 %
    assert 3000.0 <= rpm <= 6500.0  # mid-speed
    assert 60.0 <= torque <= 220.0  # part torque; YAML comment: ~100 N*m
    # YAML claim: 97.4 % near 5700 rpm / 100 N*m
    assert peak == pytest.approx(0.974, abs=0.002)
    assert float(machine_efficiency(machine, 5700 * RPM_TO_RADPS, 100.0)) > 0.97
    # "above 90 % over most of the operating area" (YAML comment on Fig. 4)
    assert np.mean(eta[inside] > 0.90) > 0.6
    # and it falls at low speed / high torque (copper) and at light load
    assert float(machine_efficiency(machine, 500 * RPM_TO_RADPS, 350.0)) < 0.85
    assert float(machine_efficiency(machine, 8000 * RPM_TO_RADPS, 5.0)) < 0.80


def test_efficiency_map_masks_outside_envelope(machine):
    ww, tt, eta = efficiency_map(machine, n_speed=30, n_torque=20)
    outside = tt > max_torque_nm(machine, ww) + 1e-9
    assert outside.any() and np.all(np.isnan(eta[outside]))
    assert np.all((eta[~outside] > 0.0) & (eta[~outside] < 1.0))


def test_inverter_loss_nonnegative_and_disabled_zero(bolt, machine):
    inv = bolt.inverter
    i = np.linspace(0.0, 600.0, 50)
    for v_dc in (250.0, 350.0, 400.0):
        loss = inverter_loss_w(inv, i, v_dc, True)
        assert np.all(loss >= 0.0) and np.all(np.diff(loss) > 0)
    np.testing.assert_array_equal(inverter_loss_w(inv, i, 350.0, False), np.zeros_like(i))
    # sign of the current does not matter (generating)
    np.testing.assert_array_equal(inverter_loss_w(inv, -i, 350.0, True),
                                  inverter_loss_w(inv, i, 350.0, True))
    # switching term scales with the DC voltage
    lo, hi = inverter_loss_w(inv, 200.0, np.array([175.0, 350.0]), True)
    assert hi - lo == pytest.approx(inv.linear_loss_w_per_a * 200.0 * 0.5, rel=1e-12)
    zero_lin = dataclasses.replace(inv, linear_loss_w_per_a=0.0)
    assert float(inverter_loss_w(zero_lin, 200.0, 175.0, True)) == pytest.approx(
        float(inverter_loss_w(zero_lin, 200.0, 350.0, True)))


def _bridge_efficiency(machine, inverter, grid, v_dc):
    """Inverter efficiency (AC out / DC in, motoring) on a (speed, torque, inside) grid."""
    ww, tt, inside = grid
    ac = tt * ww + machine_loss_w(machine, ww, tt)
    inv = inverter_loss_w(inverter, inverter_phase_current_a(machine, ww, tt, v_dc), v_dc, True)
    return np.where(inside, ac / (ac + inv), 0.0)


def _inverter_efficiency(bolt, grid, v_dc=350.0):
    return _bridge_efficiency(bolt.machine, bolt.inverter, grid, v_dc)


@pytest.mark.parametrize("v_dc", [300.0, 350.0, 400.0])
def test_inverter_current_respects_the_bridge_voltage_limit(bolt, grid, v_dc):
    machine = bolt.machine
    ww, tt, inside = grid
    ac = tt * ww + machine_loss_w(machine, ww, tt)
    i = inverter_phase_current_a(machine, ww, tt, v_dc)
    i_machine = phase_current_a(machine, ww, tt)
    # never below the machine model's current, and AC power per amp never above
    # 3 x the six-step phase rms (sqrt(2) V_dc / pi, unity power factor)
    assert np.all(i >= i_machine)
    v_max = 3.0 * np.sqrt(2.0) / np.pi * v_dc
    assert SIX_STEP_PHASE_RMS_PER_VDC == pytest.approx(np.sqrt(2.0) / np.pi)
    assert np.all(np.abs(ac[inside]) / i[inside] <= v_max * (1.0 + 1e-12))
    # the machine model alone exceeds it at top speed and full power (~760 W/A at
    # 350 V), so the bound binds there; at low speed it does not
    top = (ww > 0.95 * machine.max_speed_radps) & inside & (tt > 100.0)
    assert np.all(np.abs(ac[top]) / i_machine[top] > v_max)
    np.testing.assert_allclose(i[top], np.abs(ac[top]) / v_max, rtol=1e-12)
    low = inside & (ww < 200.0)
    np.testing.assert_array_equal(i[low], i_machine[low])
    # generating: the same bound on |P_ac|
    ig = inverter_phase_current_a(machine, ww[top], -tt[top], v_dc)
    ac_g = -tt[top] * ww[top] + machine_loss_w(machine, ww[top], -tt[top])
    np.testing.assert_allclose(ig, np.abs(ac_g) / v_max, rtol=1e-12)


def test_inverter_efficiency_plausible(bolt, grid):
    eff = _inverter_efficiency(bolt, grid)
    inside = grid[2]
    assert np.all(eff[inside] > 0.0) and np.all(eff[inside] < 1.0)
    assert eff.max() > 0.975
    # light load is dominated by the constant and threshold terms
    ww, tt, _ = grid
    light = inside & (tt < 10.0) & (ww < 110.0)  # below ~1000 rpm, 10 N*m
    assert eff[light].max() < 0.95
    assert eff[light].max() < eff.max() - 0.03


def test_inverter_peak_efficiency_about_98_percent(bolt, grid):
    eff = _inverter_efficiency(bolt, grid)
    peak = eff.max()
    assert 0.975 <= peak <= 0.99
    # YAML claim: 98.4 % near 5600 rpm / 119 N*m at 350 V
    ww, tt, _ = grid
    k = np.unravel_index(np.argmax(eff), eff.shape)
    assert peak == pytest.approx(0.984, abs=0.001)
    assert ww[k] / RPM_TO_RADPS == pytest.approx(5600.0, abs=150.0)
    assert tt[k] == pytest.approx(119.0, abs=5.0)


def test_coefficients_from_datasheet_by_hand():
    # one device type, V0 1 V, r 1 mOhm, 100 mJ at 500 A / 300 V, 10 kHz, given at 300 V:
    # linear 3 x 0.90032 x 1 + 3 x 1e4 x 0.1 / 500 x 0.90032 = 2.70095 + 5.40190 W/A
    k_lin, k_quad = coefficients_from_datasheet(
        threshold_v=1.0, resistance_ohm=1e-3, switching_energy_j=0.1, energy_current_a=500.0,
        energy_voltage_v=300.0, switching_hz=1e4, reference_voltage_v=300.0)
    mean_abs = 2.0 * np.sqrt(2.0) / np.pi
    assert k_lin == pytest.approx(3 * mean_abs + 3 * 1e4 * 0.1 / 500.0 * mean_abs, rel=1e-12)
    assert k_lin == pytest.approx(8.1028, abs=1e-4)
    assert k_quad == pytest.approx(3e-3, rel=1e-12)
    # the switching part scales with the reference voltage, the threshold part does not
    k_lin_600, _ = coefficients_from_datasheet(
        threshold_v=1.0, resistance_ohm=1e-3, switching_energy_j=0.1, energy_current_a=500.0,
        energy_voltage_v=300.0, switching_hz=1e4, reference_voltage_v=600.0)
    assert k_lin_600 - 3 * mean_abs == pytest.approx(2.0 * (k_lin - 3 * mean_abs), rel=1e-12)


@pytest.mark.parametrize(("key", "value"), [("threshold_v", -0.1), ("switching_hz", np.nan),
                                            ("energy_current_a", 0.0),
                                            ("reference_voltage_v", np.inf)])
def test_coefficients_from_datasheet_refuses_bad_numbers(key, value):
    args = dict(threshold_v=1.0, resistance_ohm=1e-3, switching_energy_j=0.1,
                energy_current_a=500.0, energy_voltage_v=300.0, switching_hz=1e4,
                reference_voltage_v=300.0)
    args[key] = value
    with pytest.raises(ValueError, match=key):
        coefficients_from_datasheet(**args)


@pytest.mark.parametrize(("vehicle", "machine_key", "inverter_key"), [
    ("bolt", "machine", "inverter"), ("volt", "mga", "tpim_a"), ("volt", "mgb", "tpim_b")])
def test_bundled_inverters_are_the_device_data_sizing(vehicle, machine_key, inverter_key):
    # configs/vehicles/*.yaml: every traction inverter is the same IGBT family sized
    # for its machine's rated current, rounded to 0.1 W/A and two significant figures
    p = load_vehicle(vehicle)
    machine, inv = getattr(p, machine_key), getattr(p, inverter_key)
    k_lin, k_quad = sized_igbt_coefficients(machine.rated_current_a, inv.reference_voltage_v)
    assert inv.linear_loss_w_per_a == round(float(k_lin), 1)
    assert inv.quadratic_loss_w_per_a2 == float(f"{k_quad:.2g}")


def test_sized_igbt_coefficients_scale_with_the_module():
    # the Bolt: 400 A machine -> 900 A module, 6.71 W/A at 350 V (bolt.yaml arithmetic)
    k_lin, k_quad = sized_igbt_coefficients(400.0, 350.0)
    assert k_lin == pytest.approx(2.2958 + 4.4116, abs=1e-3)
    assert k_quad == pytest.approx(3 * 1.3e-3 * 600.0 / 900.0, rel=1e-12)
    # twice the machine current: half the on-resistance, the same per-amp terms
    k_lin2, k_quad2 = sized_igbt_coefficients(800.0, 350.0)
    assert k_lin2 == pytest.approx(k_lin, rel=1e-12)
    assert k_quad2 == pytest.approx(k_quad / 2.0, rel=1e-12)
    # switching frequency and recovery energy move the switching part only
    k5, _ = sized_igbt_coefficients(400.0, 350.0, switching_hz=5e3)
    k0, _ = sized_igbt_coefficients(400.0, 350.0, recovery_energy_j=0.0)
    assert k_lin - k5 == pytest.approx(4.4116 / 2.0, abs=1e-3)
    assert k_lin - k0 == pytest.approx(4.4116 * 15.0 / 84.0, abs=1e-3)
    with pytest.raises(ValueError, match="rated_current_a"):
        sized_igbt_coefficients(0.0, 350.0)


@pytest.mark.parametrize(("machine_key", "inverter_key", "peak", "rpm", "median"), [
    ("mga", "tpim_a", 0.978, 10500.0, 0.948), ("mgb", "tpim_b", 0.984, 11800.0, 0.961)])
def test_volt_tpim_maps_as_the_yaml_states(machine_key, inverter_key, peak, rpm, median):
    # configs/vehicles/volt_gen2.yaml: peaks and medians over the motoring envelope
    p = load_vehicle("volt")
    m, inv = getattr(p, machine_key), getattr(p, inverter_key)
    w = np.linspace(m.max_speed_radps / 300, m.max_speed_radps, 300)
    t = np.linspace(m.peak_torque_nm / 200, m.peak_torque_nm, 200)
    ww, tt = np.meshgrid(w, t)
    inside = tt <= max_torque_nm(m, ww)
    eff = _bridge_efficiency(m, inv, (ww, tt, inside), inv.reference_voltage_v)
    k = np.unravel_index(np.argmax(eff), eff.shape)
    assert eff[k] == pytest.approx(peak, abs=0.001)
    assert ww[k] / RPM_TO_RADPS == pytest.approx(rpm, abs=200.0)
    assert float(np.median(eff[inside])) == pytest.approx(median, abs=0.001)


# ------------------------------------------------------------- zero torque (gate-off)

@pytest.mark.parametrize(("machine_key", "v_dc"), [("mga", 406.0), ("mgb", 410.0),
                                                  ("mga", 330.0)])
def test_gate_off_limit_is_the_diode_threshold(machine_key, v_dc):
    """The bridge can be gated off up to the speed where the peak line-to-line no-load
    EMF sqrt(6) k_t w / 3 reaches V_dc, and not above it."""
    m = getattr(load_vehicle("volt"), machine_key)
    w_lim = v_dc / np.sqrt(6.0) / (m.torque_constant_nm_per_a / 3.0)
    w = np.array([0.0, 0.5, 0.999, 1.001, 1.5]) * w_lim
    np.testing.assert_array_equal(gated_off(m, w, v_dc), [True, True, True, False, False])
    np.testing.assert_array_equal(gated_off(m, -w, v_dc), gated_off(m, w, v_dc))


def test_volt_mga_gates_off_up_to_its_top_speed_at_the_map_voltage():
    """The module doc's numbers: MGA's gate-off limit at 406 V lies above its top speed
    (so in EV1 it never needs zero-torque current there), MGB's at 410 V below its."""
    p = load_vehicle("volt")
    assert gated_off(p.mga, p.mga.max_speed_radps, 406.0)
    assert not gated_off(p.mga, p.mga.max_speed_radps, 340.0)
    assert not gated_off(p.mgb, 800.0, 410.0) and gated_off(p.mgb, 700.0, 410.0)


def test_zero_torque_current_holds_the_six_step_voltage():
    """Zero up to the six-step voltage; above it I_ch (1 - E_max / E), the current for
    which w (psi_m - L_d I_d) = E_max with L_d = psi_m / I_ch."""
    m = load_vehicle("volt").mgb
    v_dc = 410.0
    psi = m.torque_constant_nm_per_a / 3.0
    w_six = SIX_STEP_PHASE_RMS_PER_VDC * v_dc / psi
    w = np.array([0.5, 0.99, 1.01, 1.4]) * w_six
    i_d = zero_torque_current_a(m, w, v_dc)
    assert i_d[0] == 0.0 and i_d[1] == 0.0 and 0.0 < i_d[2] < 0.02 * m.field_weakening_current_a
    l_d = psi / m.field_weakening_current_a
    np.testing.assert_allclose(w[2:] * (psi - l_d * i_d[2:]), SIX_STEP_PHASE_RMS_PER_VDC * v_dc,
                               rtol=1e-12)


@pytest.mark.parametrize("machine_key", ["mga", "mgb"])
def test_zero_torque_losses_gated_off_are_the_open_circuit_loss(machine_key):
    """Gated off: no inverter loss, the machine's iron + windage + constant loss and no
    copper loss, below the loss map's zero-torque value wherever the map injects
    field-weakening current; at standstill nothing."""
    p = load_vehicle("volt")
    m = getattr(p, machine_key)
    inv = p.tpim_a if machine_key == "mga" else p.tpim_b
    w = np.linspace(0.0, 700.0, 15)
    loss, inv_loss = zero_torque_losses_w(m, inv, w, 406.0)
    assert np.all(gated_off(m, w, 406.0))
    np.testing.assert_array_equal(inv_loss, 0.0)
    open_circuit = np.where(w > 0, m.hysteresis_w_per_radps * w + m.eddy_w_per_radps2 * w ** 2
                            + m.windage_w_per_radps3 * w ** 3 + m.constant_loss_w, 0.0)
    np.testing.assert_allclose(loss, open_circuit, rtol=1e-12)
    mapped = machine_loss_w(m, w, 0.0)
    fw = w > m.field_weakening_speed_radps
    assert np.all(loss[fw] < mapped[fw]) and np.allclose(loss[~fw & (w > 0)],
                                                         mapped[~fw & (w > 0)], rtol=1e-12)


def test_zero_torque_losses_above_the_gate_off_limit_keep_the_bridge_on():
    p = load_vehicle("volt")
    m, inv = p.mgb, p.tpim_b
    w = np.array([800.0, 1000.0, 1200.0])
    loss, inv_loss = zero_torque_losses_w(m, inv, w, 410.0)
    i_d = zero_torque_current_a(m, w, 410.0)
    assert np.all(inv_loss >= inv.constant_loss_w)
    copper = loss / m.loss_scale - (m.hysteresis_w_per_radps * w + m.eddy_w_per_radps2 * w ** 2
                                    + m.windage_w_per_radps3 * w ** 3 + m.constant_loss_w)
    np.testing.assert_allclose(copper, 3.0 * m.stator_resistance_ohm * i_d ** 2, rtol=1e-9,
                               atol=1e-9)


def test_volt_step_books_the_gated_off_mga_in_ev1():
    """In EV1 MGA spins at zero torque: the step books its open-circuit loss and no
    TPIM-A loss (the Volt's pack voltage keeps it below the gate-off limit)."""
    from evgym.vehicles.bev import StepDemand
    from evgym.vehicles.volt import EV1, VoltControls, volt_step, warm_state

    p = load_vehicle("volt")
    n = 4
    v = np.array([5.0, 15.0, 25.0, 40.0])
    st = warm_state(p, n, soc=0.6)
    d = StepDemand(v0_mps=v, v1_mps=v + 0.5, grade=np.zeros(n), ambient_c=np.full(n, 22.0),
                   dt_s=1.0)
    res, _ = volt_step(p, st, d, VoltControls(mode=np.full(n, EV1), engine_power_w=np.zeros(n),
                                              regen_fraction=np.ones(n)))
    assert np.all(res.mga_torque_nm == 0.0) and np.all(res.mga_speed_radps > 0.0)
    np.testing.assert_array_equal(res.tpim_a_loss_w, 0.0)
    w = res.mga_speed_radps
    m = p.mga
    np.testing.assert_allclose(res.mga_loss_w, m.hysteresis_w_per_radps * w
                               + m.eddy_w_per_radps2 * w ** 2 + m.windage_w_per_radps3 * w ** 3
                               + m.constant_loss_w, rtol=1e-12)
