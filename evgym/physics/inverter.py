"""Traction inverter loss: IGBT/diode conduction and switching.

For a three-phase bridge with sinusoidal PWM the losses per phase current I (rms)
are, to first order,

    conduction = 3 (V_0 * I_avg_factor * I + R_on I^2)    (threshold + on-resistance)
    switching  = 3 E_sw(I, V_dc) f_sw ~ k_sw * (V_dc / V_ref) * I

so P_inv = p_const + k_lin (V_dc / V_ref) I + k_quad I^2, with I the machine phase
current. k_lin lumps the device threshold voltage and the switching energy per amp
(reference DC voltage V_ref), k_quad the on-resistance of the devices. This is the
method of bolt_bev_model_validated ("High-Voltage DC-AC Inverter Motor Controller
Model": loss from an IGBT module sized for the machine at 350 V DC), reduced to
three coefficients; their values per vehicle are in its YAML.

The current the devices carry is bounded below by the voltage the bridge can
apply. A two-level bridge on V_dc gives at most the six-step fundamental, phase
amplitude 2 V_dc / pi (rms sqrt(2) V_dc / pi), so an AC power P_ac = 3 V I cos(phi)
needs I >= |P_ac| / (3 sqrt(2) V_dc / pi). :func:`inverter_phase_current_a` applies
that bound to the machine model's current (torque / k_t plus the field-weakening
part), which by itself can fall below it at high speed: for the Bolt machine it
gives up to ~760 W of AC power per amp at 8810 rpm, where 350 V allows at most
~470 W/A. The machine's own loss map keeps its current model (its coefficients
are set against the published map with it); only the inverter sees the bound.

At zero torque a production controller does not keep a PWM bridge switching
(:func:`zero_torque_losses_w_k`, shared by the Volt's step and its EV2 split
search). With the gates off, the six diodes of the bridge form a rectifier that
conducts only once the machine's peak line-to-line back-EMF, sqrt(6) E (E the
phase rms), exceeds V_dc. E is the magnet's no-load EMF, k_t w / 3 (from
3 E I = T w at i_d = 0 with k_t = peak torque / rated current; for a machine that
makes part of its torque by reluctance this is an upper bound, so the test is
conservative). Below E = V_dc / sqrt(6) the bridge is gated off: no switching, no
conduction, no "enabled" loss, no current, and the machine has its open-circuit
loss only (:func:`~evgym.physics.machine.open_circuit_loss_w_k`). (The six-step
limit sqrt(2) V_dc / pi is the highest fundamental the *switching* bridge can
apply, 10 % above the diodes' threshold; an uncontrolled diode bridge starts
conducting at the line-to-line peak, hence V_dc / sqrt(6).) Above it the bridge
stays on and holds zero torque with the d-axis current that brings the terminal
voltage back to the six-step limit, I_d = I_ch (1 - E_max / E), E_max =
sqrt(2) V_dc / pi, I_ch = ``field_weakening_current_a`` (the characteristic
current psi_m / L_d, the machine's d-axis current at infinite speed): the
current of w (psi_m - L_d I_d) = E_max, resistance neglected. For the Volt's MGA
(k_t 0.393 N*m/A) the gate-off limit is 1260 rad/s at 406 V, above its 1100 rad/s
top speed (it lies below that only for V_dc < 353 V); for MGB (k_t 0.667) it is
750 rad/s at 410 V. The open-circuit loss of a gated-off machine is drag on its
shaft, paid by the drive unit; the vehicle books it at the bus as the loss of an
enabled machine is (the difference, the efficiency of the path through the other
machine, is not modelled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evgym.config import param
from evgym.physics.compiled import broadcast_kernel, fmax, inline_kernel, kernel
from evgym.physics.machine import (
    MachineParams,
    machine_loss_w,
    machine_loss_w_k,
    open_circuit_loss_w_k,
    phase_current_a_k,
)


@dataclass(frozen=True, kw_only=True)
class InverterParams:
    constant_loss_w: float = param(unit="W", lo=0.0, hi=2000.0,
                                   doc="gate drive, control and capacitor loss while enabled")
    linear_loss_w_per_a: float = param(unit="W/A", lo=0.0, hi=50.0,
                                       doc="threshold-voltage conduction + switching, per A rms")
    quadratic_loss_w_per_a2: float = param(unit="W/A^2", lo=0.0, hi=1.0,
                                           doc="on-resistance conduction, per A^2")
    reference_voltage_v: float = param(350.0, unit="V", lo=10.0, hi=2000.0,
                                       doc="DC voltage at which the switching term was set")


SIX_STEP_PHASE_RMS_PER_VDC = np.sqrt(2.0) / np.pi  # highest fundamental phase rms / V_dc
MEAN_ABS_PER_RMS = 2.0 * np.sqrt(2.0) / np.pi  # mean |i| / rms of a sine, 0.900
# highest back-EMF phase rms / V_dc at which a gated-off bridge's diodes stay blocked
# (line-to-line peak sqrt(3) sqrt(2) E = V_dc)
GATE_OFF_PHASE_RMS_PER_VDC = 1.0 / np.sqrt(6.0)


def coefficients_from_datasheet(*, threshold_v: float, resistance_ohm: float,
                                switching_energy_j: float, energy_current_a: float,
                                energy_voltage_v: float, switching_hz: float,
                                reference_voltage_v: float) -> tuple[float, float]:
    """(linear W/A, quadratic W/A^2) of a three-phase bridge from device data.

    Per leg the phase current flows through one device at a time (an IGBT or the
    opposite diode), so with sinusoidal currents of rms I (mean |i| = 0.900 I):

    - conduction: 3 (V0 0.900 I + r I^2), with ``threshold_v`` V0 and
      ``resistance_ohm`` r the mean of the IGBT's and the diode's;
    - switching: each leg turns on, turns off and recovers a diode once per
      period, E_on + E_off + E_rr = ``switching_energy_j`` measured at
      ``energy_current_a`` and ``energy_voltage_v``, taken proportional to the
      current and the DC voltage: 3 f_sw (E / I_E) 0.900 I (V_dc / V_E).

    The linear coefficient is given at ``reference_voltage_v``, as
    :class:`InverterParams` wants it (the model scales all of it with V_dc, the
    threshold part too: a small error, for the Bolt 2.3 of 6.7 W/A).
    """
    for name, value in (("threshold_v", threshold_v), ("resistance_ohm", resistance_ohm),
                        ("switching_energy_j", switching_energy_j),
                        ("switching_hz", switching_hz)):
        if not (np.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    for name, value in (("energy_current_a", energy_current_a),
                        ("energy_voltage_v", energy_voltage_v),
                        ("reference_voltage_v", reference_voltage_v)):
        if not (np.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    conduction = 3.0 * MEAN_ABS_PER_RMS * threshold_v
    switching = (3.0 * switching_hz * switching_energy_j / energy_current_a * MEAN_ABS_PER_RMS
                 * reference_voltage_v / energy_voltage_v)
    return conduction + switching, 3.0 * resistance_ohm


# scalar parameters of an inverter as one float64 row, in this order
INVERTER_ROW = ("constant_loss_w", "linear_loss_w_per_a", "quadratic_loss_w_per_a2",
                "reference_voltage_v")


@kernel
def inverter_phase_current_a_k(torque_constant_nm_per_a: float,
                               field_weakening_speed_radps: float,
                               field_weakening_current_a: float, speed_radps: float,
                               torque_nm: float, dc_voltage_v: float,
                               machine_loss_w: float) -> float:
    """Scalar kernel of :func:`inverter_phase_current_a` (the machine loss given)."""
    ac_w = torque_nm * speed_radps + machine_loss_w
    v_max = 3.0 * SIX_STEP_PHASE_RMS_PER_VDC * fmax(dc_voltage_v, 1e-9)
    return fmax(phase_current_a_k(torque_constant_nm_per_a, field_weakening_speed_radps,
                                  field_weakening_current_a, speed_radps, torque_nm),
                np.abs(ac_w) / v_max)


@kernel
def inverter_loss_w_k(constant_loss_w: float, linear_loss_w_per_a: float,
                      quadratic_loss_w_per_a2: float, reference_voltage_v: float,
                      phase_current_a: float, dc_voltage_v: float, enabled: bool) -> float:
    """Scalar kernel of :func:`inverter_loss_w`."""
    if not enabled:
        return 0.0
    i = np.abs(phase_current_a)
    v_ratio = dc_voltage_v / reference_voltage_v
    return constant_loss_w + linear_loss_w_per_a * v_ratio * i + quadratic_loss_w_per_a2 * i * i


@kernel
def zero_torque_operation_k(torque_constant_nm_per_a: float, field_weakening_current_a: float,
                            speed_radps: float, dc_voltage_v: float):
    """(gated off, d-axis current A rms) of a machine held at zero torque (module doc)."""
    e = torque_constant_nm_per_a * np.abs(speed_radps) / 3.0
    v = fmax(dc_voltage_v, 0.0)
    gated_off = e <= GATE_OFF_PHASE_RMS_PER_VDC * v
    e_max = SIX_STEP_PHASE_RMS_PER_VDC * v
    i_d = 0.0
    if not gated_off and e > e_max:
        i_d = field_weakening_current_a * (1.0 - e_max / fmax(e, 1e-12))
    return gated_off, i_d


@inline_kernel
def zero_torque_losses_w_k(mr, ir, speed_radps: float, dc_voltage_v: float):
    """(machine loss, inverter loss) W of a machine (MACHINE_ROW ``mr``) and its
    inverter (INVERTER_ROW ``ir``) spinning at zero torque: open-circuit loss with the
    bridge gated off, or plus the copper loss of the zero-torque d-axis current and
    the enabled bridge's loss (module doc). Zero at standstill."""
    w = np.abs(speed_radps)
    if not w > 1e-6:
        return 0.0, 0.0
    gated_off, i_d = zero_torque_operation_k(mr[0], mr[2], w, dc_voltage_v)
    loss = (open_circuit_loss_w_k(mr[4], mr[5], mr[6], mr[7], w)
            + 3.0 * mr[3] * i_d * i_d) * mr[8]
    if gated_off:
        return loss, 0.0
    v_max = 3.0 * SIX_STEP_PHASE_RMS_PER_VDC * fmax(dc_voltage_v, 1e-9)
    i_ph = fmax(i_d, loss / v_max)
    return loss, inverter_loss_w_k(ir[0], ir[1], ir[2], ir[3], i_ph, dc_voltage_v, True)


@inline_kernel
def drive_losses_w_k(mr, ir, speed_radps: float, torque_nm: float, dc_voltage_v: float):
    """(machine loss, inverter loss) W of a machine and its inverter at (speed,
    torque): the loss map with the bridge enabled under torque, else
    :func:`zero_torque_losses_w_k`."""
    if np.abs(torque_nm) > 1e-9:
        loss = machine_loss_w_k(mr[0], mr[1], mr[2], mr[3], mr[4], mr[5], mr[6], mr[7], mr[8],
                                speed_radps, torque_nm)
        i_ph = inverter_phase_current_a_k(mr[0], mr[1], mr[2], speed_radps, torque_nm,
                                          dc_voltage_v, loss)
        return loss, inverter_loss_w_k(ir[0], ir[1], ir[2], ir[3], i_ph, dc_voltage_v, True)
    return zero_torque_losses_w_k(mr, ir, speed_radps, dc_voltage_v)


def _inverter_phase_current_a_e(kt, fw_speed, fw_current, speed_radps, torque_nm,
                                dc_voltage_v, machine_loss_w):
    return inverter_phase_current_a_k(kt, fw_speed, fw_current, speed_radps, torque_nm,
                                      dc_voltage_v, machine_loss_w)


def _inverter_loss_w_e(constant_loss_w, linear, quadratic, reference_v, phase_current_a,
                       dc_voltage_v, enabled):
    return inverter_loss_w_k(constant_loss_w, linear, quadratic, reference_v,
                             phase_current_a, dc_voltage_v, enabled != 0.0)


def _gated_off_e(kt, fw_current, speed_radps, dc_voltage_v):
    return 1.0 if zero_torque_operation_k(kt, fw_current, speed_radps, dc_voltage_v)[0] else 0.0


def _zero_torque_current_a_e(kt, fw_current, speed_radps, dc_voltage_v):
    return zero_torque_operation_k(kt, fw_current, speed_radps, dc_voltage_v)[1]


_INVERTER_CURRENT = broadcast_kernel(_inverter_phase_current_a_e, 7)
_INVERTER_LOSS = broadcast_kernel(_inverter_loss_w_e, 7)
_GATED_OFF = broadcast_kernel(_gated_off_e, 4)
_ZERO_TORQUE_CURRENT = broadcast_kernel(_zero_torque_current_a_e, 4)


def inverter_phase_current_a(machine: MachineParams, speed_radps, torque_nm, dc_voltage_v,
                             loss_w=None):
    """RMS phase current through the bridge at each (speed, torque, DC voltage).

    The machine model's current (:func:`~evgym.physics.machine.phase_current_a`), but
    never less than the AC power over the most the bridge can apply, 3 x the
    six-step phase rms sqrt(2) V_dc / pi (unity power factor): a physical lower bound.
    ``loss_w``: the machine loss at these points if the caller has it already
    (else computed here).
    """
    loss = machine_loss_w(machine, speed_radps, torque_nm) if loss_w is None else loss_w
    return _INVERTER_CURRENT(machine.torque_constant_nm_per_a,
                             machine.field_weakening_speed_radps,
                             machine.field_weakening_current_a, speed_radps, torque_nm,
                             dc_voltage_v, loss)


def inverter_loss_w(p: InverterParams, phase_current_a, dc_voltage_v, enabled):
    """Inverter loss (W >= 0); ``enabled`` False (machine idle) gives zero."""
    return _INVERTER_LOSS(p.constant_loss_w, p.linear_loss_w_per_a, p.quadratic_loss_w_per_a2,
                          p.reference_voltage_v, phase_current_a, dc_voltage_v, enabled)


def gated_off(machine: MachineParams, speed_radps, dc_voltage_v) -> np.ndarray:
    """Whether the bridge can be gated off with ``machine`` at zero torque: its no-load
    back-EMF k_t w / 3 below the diodes' threshold V_dc / sqrt(6) (module doc)."""
    return _GATED_OFF(machine.torque_constant_nm_per_a, machine.field_weakening_current_a,
                      speed_radps, dc_voltage_v) != 0.0


def zero_torque_current_a(machine: MachineParams, speed_radps, dc_voltage_v) -> np.ndarray:
    """d-axis current (A rms) that holds ``machine`` at zero torque where the bridge must
    stay on: zero up to the six-step voltage, then I_ch (1 - E_max / E) (module doc)."""
    return _ZERO_TORQUE_CURRENT(machine.torque_constant_nm_per_a,
                                machine.field_weakening_current_a, speed_radps, dc_voltage_v)


def zero_torque_losses_w(machine: MachineParams, inverter: InverterParams, speed_radps,
                         dc_voltage_v) -> tuple[np.ndarray, np.ndarray]:
    """(machine loss, inverter loss) W of ``machine`` and ``inverter`` at zero torque
    (:func:`zero_torque_losses_w_k`); a numpy reference over arrays."""
    w = np.abs(np.asarray(speed_radps, dtype=float))
    v = np.asarray(dc_voltage_v, dtype=float)
    off = gated_off(machine, w, v)
    i_d = zero_torque_current_a(machine, w, v)
    spinning = w > 1e-6
    m = machine
    loss = np.where(spinning, (m.hysteresis_w_per_radps * w + m.eddy_w_per_radps2 * w ** 2
                               + m.windage_w_per_radps3 * w ** 3 + m.constant_loss_w
                               + 3.0 * m.stator_resistance_ohm * i_d ** 2) * m.loss_scale, 0.0)
    i_ph = np.maximum(i_d, loss / (3.0 * SIX_STEP_PHASE_RMS_PER_VDC * np.maximum(v, 1e-9)))
    inv = np.where(spinning & ~off, inverter_loss_w(inverter, i_ph, v, True), 0.0)
    return loss, inv


# Device data (typical values at Tj = 150 degC) of Semikron's 600 V trench IGBT3
# six-packs, the family of the module bolt_bev_model_validated names for the Bolt
# (SKiM909GD066HD, 900 A), taken from its 600 A sibling SKiM606GD066HD (datasheet
# Rev. 2, 2009): IGBT V_CE0 0.85 V, r_CE 1.4 mOhm, E_on 16 + E_off 53 mJ at
# 300 V / 600 A; its diode forward data from SKiM406GD066HD (Rev. 4, 2011): V_F0
# 0.85 V, r_F 1.8 mOhm at its 400 A rating, i.e. 1.2 mOhm scaled to 600 A.
SEMIKRON_066HD_600A = {
    "module_current_a": 600.0,
    "threshold_v": 0.85,                        # IGBT V_CE0 = diode V_F0
    "resistance_ohm": (1.4e-3 + 1.2e-3) / 2.0,  # mean of IGBT and diode
    "switching_energy_j": (16.0 + 53.0) * 1e-3,  # E_on + E_off (diode E_rr added apart)
    "energy_current_a": 600.0,
    "energy_voltage_v": 300.0,
}
# ASSUMPTIONS of the sizing below, each a common value, not a published one for
# either vehicle: switching frequency, the diode's recovery energy at 300 V / 600 A
# (not in the datasheet excerpts; about a fifth of E_on + E_off), and the module
# rating per amp of the machine's rated current (bolt_bev_model_validated pairs
# its 400 A machine with a 900 A module).
DEFAULT_SWITCHING_HZ = 10e3
DEFAULT_RECOVERY_ENERGY_J = 15e-3
MODULE_CURRENT_PER_RATED_A = 900.0 / 400.0


def sized_igbt_coefficients(rated_current_a: float, reference_voltage_v: float, *,
                            switching_hz: float = DEFAULT_SWITCHING_HZ,
                            recovery_energy_j: float = DEFAULT_RECOVERY_ENERGY_J,
                            module_per_rated: float = MODULE_CURRENT_PER_RATED_A
                            ) -> tuple[float, float]:
    """(linear W/A, quadratic W/A^2) of a bridge of SEMIKRON_066HD_600A chips sized
    for a machine of ``rated_current_a``: a module of ``module_per_rated`` x that
    current, its on-resistance scaled by chip area (threshold voltages and
    switching energy per amp unchanged), through :func:`coefficients_from_datasheet`.
    """
    if not (np.isfinite(rated_current_a) and rated_current_a > 0.0):
        raise ValueError(f"rated_current_a must be a finite number > 0, got {rated_current_a!r}")
    if not (np.isfinite(module_per_rated) and module_per_rated > 0.0):
        raise ValueError(f"module_per_rated must be a finite number > 0, got {module_per_rated!r}")
    d = SEMIKRON_066HD_600A
    module_a = module_per_rated * rated_current_a
    return coefficients_from_datasheet(
        threshold_v=d["threshold_v"],
        resistance_ohm=d["resistance_ohm"] * d["module_current_a"] / module_a,
        switching_energy_j=d["switching_energy_j"] + recovery_energy_j,
        energy_current_a=d["energy_current_a"], energy_voltage_v=d["energy_voltage_v"],
        switching_hz=switching_hz, reference_voltage_v=reference_voltage_v)
