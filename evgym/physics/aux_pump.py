"""Drive-unit auxiliary (electric) oil pump of the Volt Gen II: electrical load.

The pump supplies transmission fluid that applies the clutches, lubricates gears
and bearings and cools MGA/MGB (volt_gen2_energy_thesis 3.2.5). The thesis found
from ANL test data that its power depends on axle torque, vehicle speed and the
powertrain mode, and fitted an empirical (linear regression) model to it (3.2.5.1,
Fig. 3.36); the battery load is then (eq. 3.23)

    P_load = P_aux / (eta_motor * eta_inverter).

At every mode transition the measured pump power shows a spike lasting a few
seconds (thesis 4.3: clutch fill and apply), the auxiliary-pump part of the
mode-switch penalty (Fig. 4.14).

The regression's coefficients and GM's motor/inverter efficiencies are not
published, so this module keeps the structure and takes documented values from
the vehicle YAML:

    P_aux = base[mode] + c_T |T_axle| + c_v |v|
            + [0 <= t_sw < t_spike] * A_spike exp(-t_sw / tau_spike)

with t_sw the time since the last mode switch. Clutch apply pressure (and so pump
flow x pressure) scales with the torque the clutches must hold, hence the axle
torque term; lubrication and cooling flow scale with shaft speeds, hence the
speed term; the number of applied clutches differs by mode, hence a per-mode base.
The electrical load is capped at the pump motor rating.

For a time step of length dt the spike can be averaged over the step
(``dt_s=...``), so that the energy of a spike is the same at any step length:

    E_spike = A tau (1 - exp(-t_spike / tau)) / (eta_motor eta_inverter).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evgym.config import param
from evgym.physics.compiled import broadcast_kernel, clip, fmax, fmin, kernel

N_MODES = 5  # EV1, EV2, LER, FER, HER (evgym.physics.planetary)


@dataclass(frozen=True, kw_only=True)
class AuxPumpParams:
    mode_base_w: tuple[float, ...] = param(unit="W", lo=0.0, hi=2000.0,
                                           doc="pump shaft power at rest, per mode "
                                               "(EV1, EV2, LER, FER, HER)")
    torque_w_per_nm: float = param(unit="W/(N*m)", lo=0.0, hi=5.0,
                                   doc="shaft power per N*m of |axle torque|")
    speed_w_per_mps: float = param(unit="W/(m/s)", lo=0.0, hi=100.0,
                                   doc="shaft power per m/s of vehicle speed")
    motor_efficiency: float = param(unit="-", lo=0.1, hi=1.0, doc="pump motor efficiency")
    inverter_efficiency: float = param(unit="-", lo=0.1, hi=1.0,
                                       doc="oil-pump inverter efficiency (inside the TPIM)")
    switch_spike_w: float = param(unit="W", lo=0.0, hi=5000.0,
                                  doc="extra shaft power right after a mode switch")
    switch_spike_tau_s: float = param(unit="s", lo=0.01, hi=30.0,
                                      doc="decay time constant of the spike")
    switch_spike_duration_s: float = param(unit="s", lo=0.0, hi=60.0,
                                           doc="spike ends this long after the switch")
    max_electrical_w: float = param(unit="W", lo=10.0, hi=10000.0,
                                    doc="pump motor electrical rating (cap)")

    def __post_init__(self):
        if len(self.mode_base_w) != N_MODES:
            raise ValueError(f"mode_base_w must have {N_MODES} values (EV1, EV2, LER, FER, "
                             f"HER), got {len(self.mode_base_w)}")

    @property
    def efficiency(self) -> float:
        return self.motor_efficiency * self.inverter_efficiency

    @property
    def switch_energy_j(self) -> float:
        """Electrical energy of one mode-switch spike (J)."""
        a, tau, d = self.switch_spike_w, self.switch_spike_tau_s, self.switch_spike_duration_s
        return a * tau * (1.0 - np.exp(-d / tau)) / self.efficiency


def aux_pump_power_w(p: AuxPumpParams, mode, axle_torque_nm, speed_mps, time_since_switch_s,
                     dt_s: float | None = None) -> np.ndarray:
    """Electrical load of the auxiliary pump on the HV bus (W >= 0), batched.

    ``time_since_switch_s`` is the time since the last mode transition (use a large
    value, e.g. ``np.inf``, if there has been none). With ``dt_s`` the spike is the
    mean over the step [t, t + dt] instead of its value at t.
    """
    m = np.asarray(mode)
    if m.dtype.kind not in "iub" or np.any((m < 0) | (m >= N_MODES)):
        raise ValueError(f"mode must be integers in 0..{N_MODES - 1} (EV1, EV2, LER, FER, "
                         f"HER), got {mode!r}")
    t = np.asarray(axle_torque_nm, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    t_sw = np.asarray(time_since_switch_s, dtype=float)
    for name, a in (("axle_torque_nm", t), ("speed_mps", v)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite")
    if np.any(np.isnan(t_sw)):
        raise ValueError("time_since_switch_s must not be NaN (use np.inf for no switch)")
    if dt_s is not None:
        dt = float(dt_s)
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f"dt_s must be a positive number, got {dt_s!r}")
    return _AUX_PUMP(*aux_pump_row(p), m, t, v, t_sw, 0.0 if dt_s is None else float(dt_s))


def advance_switch_timer(prev_mode, mode, time_since_switch_s, dt_s: float) -> np.ndarray:
    """Time since the last switch at the start of this step: 0 where the mode changed,
    else the previous value + ``dt_s``."""
    changed = np.asarray(prev_mode) != np.asarray(mode)
    return np.where(changed, 0.0, np.asarray(time_since_switch_s, dtype=float) + dt_s)


# ----------------------------------------------------------------- compiled kernel
#
# Scalar parameters as one float64 row (AUX_PUMP_ROW: the five per-mode base powers,
# then the fields and the derived efficiency).

AUX_PUMP_ROW = tuple(f"mode_base_w[{k}]" for k in range(N_MODES)) + (
    "torque_w_per_nm", "speed_w_per_mps", "efficiency", "switch_spike_w", "switch_spike_tau_s",
    "switch_spike_duration_s", "max_electrical_w")


def aux_pump_row(p: AuxPumpParams) -> list:
    """The values of :data:`AUX_PUMP_ROW` (floats, or arrays over a batch)."""
    return [*(float(x) for x in p.mode_base_w), p.torque_w_per_nm, p.speed_w_per_mps,
            p.efficiency, p.switch_spike_w, p.switch_spike_tau_s, p.switch_spike_duration_s,
            p.max_electrical_w]


@kernel
def aux_pump_power_w_k(ar, mode: int, axle_torque_nm: float, speed_mps: float,
                       time_since_switch_s: float, dt_s: float) -> float:
    """Scalar kernel of :func:`aux_pump_power_w`: ``dt_s`` > 0 the spike's mean over the
    step, else its value at ``time_since_switch_s``."""
    k = N_MODES
    shaft = ar[mode] + ar[k] * np.abs(axle_torque_nm) + ar[k + 1] * np.abs(speed_mps)
    a, tau, d = ar[k + 3], ar[k + 4], ar[k + 5]
    t0 = time_since_switch_s
    if dt_s > 0.0:
        lo = clip(t0, 0.0, d)
        hi = clip(t0 + dt_s, 0.0, d)
        energy = a * tau * (np.exp(-lo / tau) - np.exp(-hi / tau))
        spike = energy / dt_s
    else:
        spike = a * np.exp(-fmax(t0, 0.0) / tau) if t0 >= 0.0 and t0 < d else 0.0
    shaft = shaft + spike
    return fmin(shaft / ar[k + 2], ar[k + 6])


def _aux_pump_e(b0, b1, b2, b3, b4, torque_w_per_nm, speed_w_per_mps, efficiency, spike_w,
                tau_s, duration_s, max_electrical_w, mode, axle_torque_nm, speed_mps,
                time_since_switch_s, dt_s):
    ar = np.array((b0, b1, b2, b3, b4, torque_w_per_nm, speed_w_per_mps, efficiency, spike_w,
                   tau_s, duration_s, max_electrical_w))
    return aux_pump_power_w_k(ar, np.int64(mode), axle_torque_nm, speed_mps,
                              time_since_switch_s, dt_s)


_AUX_PUMP = broadcast_kernel(_aux_pump_e, 17)
