"""Permanent-magnet traction machine: torque/power envelope and a physical loss map.

No published loss map of the machines evgym models is available as data, so the
map is synthesized from a loss model whose terms each have a physical cause:

    P_loss = 3 R_s I^2                 copper (stator winding) loss
           + k_hyst w + k_eddy w^2     iron loss: hysteresis ~ f, eddy currents ~ f^2
           + k_wind w^3                windage (drag torque ~ w^2)
           + p_const                   constant (bearing seal, pump share)

    I^2 = (T / k_t)^2 + I_d^2,   I_d = i_fw_a * clip(1 - w_fw / w, 0, 1)

k_t is the torque constant of the machine below base speed (peak torque / rated
phase current), and I_d the field-weakening current that the inverter injects
above the speed w_fw where the back-EMF reaches the DC bus voltage, which holds
copper loss up at high speed and light load. The coefficients are chosen per
machine in its YAML so that the map reproduces the published characteristics
(peak efficiency, where it lies, efficiency at the corners); see the comments
there. Losses are the same for motoring and generating at the same (w, |T|),
which gives the two efficiency formulas of bolt_bev_model_validated eq. 23:

    motoring:   P_elec = T w + P_loss,   eta = T w / (T w + P_loss)
    generating: P_elec = T w + P_loss (T w < 0), eta = |P_elec| / |T w|

The torque envelope is T_max(w) = min(T_peak, P_peak / w), symmetric for
generating, and zero beyond the maximum speed.

At zero torque (:func:`open_circuit_loss_w_k`; the inverter decides between
gate-off and zero-torque current control, :mod:`evgym.physics.inverter`): with no
stator current the machine loses iron, windage and the constant term only. The
iron term is load-independent, and it is taken as it stands for the open-circuit
(magnet-flux) iron loss, for this reason: physically the stator flux under load is
psi^2 = psi_m^2 + (L_q i_q)^2 below field weakening, so the loaded iron loss rises
above the open-circuit one with torque and meets it as T -> 0. The map's iron
term, set against part-load efficiency targets, has no torque dependence, so the
loaded map at T -> 0+ charges exactly that term; an open-circuit iron loss set to
a fraction of it would make the loss jump at T = 0 (for the Volt's MGA the
parameters' own numbers, the loaded voltage limit at ``field_weakening_speed_radps``
~420 rad/s against the no-load limit ~1260-1390 rad/s, would put
(L_q I_rated / psi_m)^2 near 8-10 and the fraction near 1/3 at the calibration's
part load), and that jump would decide the Volt's EV1/EV2 choice (EV2 with a
small MGA torque would pay ~3x MGA's iron loss of EV1) by an artefact of where the
loaded map was calibrated. Splitting the iron term into a magnet part and an
armature-reaction part (a load-dependent iron loss) is a re-fit of the loaded map,
not done here. The present term therefore stands for the open-circuit iron loss;
the missing armature-reaction iron loss under load is inside the loaded map's
calibration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evgym.config import param
from evgym.physics.compiled import broadcast_kernel, clip, fmax, fmin, kernel

RPM_TO_RADPS = 2.0 * np.pi / 60.0


@dataclass(frozen=True, kw_only=True)
class MachineParams:
    """Ratings and loss coefficients of one electric machine."""

    peak_power_w: float = param(unit="W", lo=1e3, hi=1e6, doc="peak mechanical power")
    peak_torque_nm: float = param(unit="N*m", lo=1.0, hi=5000.0, doc="peak torque")
    max_speed_radps: float = param(unit="rad/s", lo=10.0, hi=5000.0, doc="maximum speed")
    rated_current_a: float = param(unit="A rms", lo=1.0, hi=5000.0,
                                   doc="phase current at peak torque")
    stator_resistance_ohm: float = param(unit="ohm", lo=0.0, hi=1.0,
                                         doc="phase resistance R_s (copper loss 3 R_s I^2)")
    hysteresis_w_per_radps: float = param(unit="W/(rad/s)", lo=0.0, hi=100.0,
                                          doc="iron hysteresis loss coefficient")
    eddy_w_per_radps2: float = param(unit="W/(rad/s)^2", lo=0.0, hi=1.0,
                                     doc="iron eddy-current loss coefficient")
    windage_w_per_radps3: float = param(unit="W/(rad/s)^3", lo=0.0, hi=1e-3,
                                        doc="windage loss coefficient")
    constant_loss_w: float = param(0.0, unit="W", lo=0.0, hi=5000.0,
                                   doc="speed- and torque-independent loss while spinning")
    field_weakening_speed_radps: float = param(unit="rad/s", lo=1.0, hi=5000.0,
                                               doc="speed above which field weakening starts")
    field_weakening_current_a: float = param(0.0, unit="A rms", lo=0.0, hi=5000.0,
                                             doc="d-axis current at infinite speed")
    rotor_inertia_kgm2: float = param(0.05, unit="kg*m^2", lo=0.0, hi=10.0,
                                      doc="rotor moment of inertia")
    loss_scale: float = param(1.0, unit="-", lo=0.0, hi=10.0,
                              doc="multiplies every loss term (1 = the loss model as given; "
                                  "fitted by the discrepancy workflow)")

    @property
    def torque_constant_nm_per_a(self) -> float:
        return self.peak_torque_nm / self.rated_current_a

    @property
    def base_speed_radps(self) -> float:
        return self.peak_power_w / self.peak_torque_nm


# scalar parameters of a machine as one float64 row, in this order (kernels that take a
# whole machine index it: 0-8 the loss model, 9-11 the envelope, 12 the rotor inertia)
MACHINE_ROW = ("torque_constant_nm_per_a", "field_weakening_speed_radps",
               "field_weakening_current_a", "stator_resistance_ohm", "hysteresis_w_per_radps",
               "eddy_w_per_radps2", "windage_w_per_radps3", "constant_loss_w", "loss_scale",
               "peak_torque_nm", "peak_power_w", "max_speed_radps", "rotor_inertia_kgm2")


@kernel
def max_torque_nm_k(peak_torque_nm: float, peak_power_w: float, max_speed_radps: float,
                    speed_radps: float) -> float:
    """Scalar kernel of :func:`max_torque_nm`."""
    w = np.abs(speed_radps)
    t = fmin(peak_torque_nm, peak_power_w / fmax(w, 1e-9))
    return t if w <= max_speed_radps * (1.0 + 1e-9) else 0.0


@kernel
def phase_current_a_k(torque_constant_nm_per_a: float, field_weakening_speed_radps: float,
                      field_weakening_current_a: float, speed_radps: float,
                      torque_nm: float) -> float:
    """Scalar kernel of :func:`phase_current_a`."""
    w = np.abs(speed_radps)
    i_q = np.abs(torque_nm) / torque_constant_nm_per_a
    fw = clip(1.0 - field_weakening_speed_radps / fmax(w, 1e-9), 0.0, 1.0)
    i_d = field_weakening_current_a * fw
    return np.sqrt(i_q * i_q + i_d * i_d)


@kernel
def machine_loss_w_k(torque_constant_nm_per_a: float, field_weakening_speed_radps: float,
                     field_weakening_current_a: float, stator_resistance_ohm: float,
                     hysteresis_w_per_radps: float, eddy_w_per_radps2: float,
                     windage_w_per_radps3: float, constant_loss_w: float, loss_scale: float,
                     speed_radps: float, torque_nm: float) -> float:
    """Scalar kernel of :func:`machine_loss_w`."""
    w = np.abs(speed_radps)
    i = phase_current_a_k(torque_constant_nm_per_a, field_weakening_speed_radps,
                          field_weakening_current_a, w, torque_nm)
    copper = 3.0 * stator_resistance_ohm * i * i
    iron = hysteresis_w_per_radps * w + eddy_w_per_radps2 * w * w
    windage = windage_w_per_radps3 * w ** 3.0
    spinning = (w > 1e-6) or (np.abs(torque_nm) > 1e-9)
    const = constant_loss_w if spinning else 0.0
    return (copper + iron + windage + const) * loss_scale


@kernel
def open_circuit_loss_w_k(hysteresis_w_per_radps: float, eddy_w_per_radps2: float,
                          windage_w_per_radps3: float, constant_loss_w: float,
                          speed_radps: float) -> float:
    """Loss of the machine spinning with no stator current (bridge gated off), before
    ``loss_scale``: iron at the magnet flux, windage and the constant term (module
    doc, "At zero torque"); zero at standstill."""
    w = np.abs(speed_radps)
    if not w > 1e-6:
        return 0.0
    return (hysteresis_w_per_radps * w + eddy_w_per_radps2 * w * w
            + windage_w_per_radps3 * w ** 3.0 + constant_loss_w)


def _max_torque_nm_e(peak_torque_nm, peak_power_w, max_speed_radps, speed_radps):
    return max_torque_nm_k(peak_torque_nm, peak_power_w, max_speed_radps, speed_radps)


def _phase_current_a_e(kt, fw_speed, fw_current, speed_radps, torque_nm):
    return phase_current_a_k(kt, fw_speed, fw_current, speed_radps, torque_nm)


def _machine_loss_w_e(kt, fw_speed, fw_current, r_s, hyst, eddy, windage, const, scale,
                      speed_radps, torque_nm):
    return machine_loss_w_k(kt, fw_speed, fw_current, r_s, hyst, eddy, windage, const, scale,
                            speed_radps, torque_nm)


_MAX_TORQUE = broadcast_kernel(_max_torque_nm_e, 4)
_PHASE_CURRENT = broadcast_kernel(_phase_current_a_e, 5)
_MACHINE_LOSS = broadcast_kernel(_machine_loss_w_e, 11)


def max_torque_nm(p: MachineParams, speed_radps: np.ndarray) -> np.ndarray:
    """Torque envelope magnitude at ``speed_radps`` (same for motoring and generating).

    A relative tolerance (1e-9) keeps speeds clipped to the limit elsewhere (e.g. an
    engine speed window edge) from reading as overspeed through rounding."""
    return _MAX_TORQUE(p.peak_torque_nm, p.peak_power_w, p.max_speed_radps, speed_radps)


def phase_current_a(p: MachineParams, speed_radps: np.ndarray, torque_nm: np.ndarray):
    """RMS phase current: torque-producing plus field-weakening components."""
    return _PHASE_CURRENT(p.torque_constant_nm_per_a, p.field_weakening_speed_radps,
                          p.field_weakening_current_a, speed_radps, torque_nm)


def machine_loss_w(p: MachineParams, speed_radps: np.ndarray, torque_nm: np.ndarray):
    """Total loss (W, >= 0) at each (speed, torque); zero at standstill with no torque."""
    return _MACHINE_LOSS(p.torque_constant_nm_per_a, p.field_weakening_speed_radps,
                         p.field_weakening_current_a, p.stator_resistance_ohm,
                         p.hysteresis_w_per_radps, p.eddy_w_per_radps2, p.windage_w_per_radps3,
                         p.constant_loss_w, p.loss_scale, speed_radps, torque_nm)


def machine_electrical_power_w(p: MachineParams, speed_radps, torque_nm):
    """Electrical power at the machine terminals (AC side), motoring positive."""
    w = np.asarray(speed_radps, dtype=float)
    t = np.asarray(torque_nm, dtype=float)
    return t * w + machine_loss_w(p, w, t)


def machine_efficiency(p: MachineParams, speed_radps, torque_nm):
    """Efficiency per bolt_bev_model_validated eq. 23 (motoring and generating)."""
    w = np.asarray(speed_radps, dtype=float)
    t = np.asarray(torque_nm, dtype=float)
    mech = t * w
    loss = machine_loss_w(p, w, t)
    elec = mech + loss
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = np.where(mech >= 0, mech / np.maximum(elec, 1e-12), elec / np.minimum(mech, -1e-12))
    return np.clip(np.where(np.abs(mech) < 1e-9, 0.0, eta), 0.0, 1.0)


def efficiency_map(p: MachineParams, n_speed: int = 60, n_torque: int = 50):
    """Grid (speed_radps, torque_nm, efficiency) over the motoring envelope, for plots."""
    w = np.linspace(p.max_speed_radps / n_speed, p.max_speed_radps, n_speed)
    t = np.linspace(p.peak_torque_nm / n_torque, p.peak_torque_nm, n_torque)
    ww, tt = np.meshgrid(w, t)
    eta = machine_efficiency(p, ww, tt)
    eta = np.where(tt <= max_torque_nm(p, ww) + 1e-9, eta, np.nan)
    return ww, tt, eta
