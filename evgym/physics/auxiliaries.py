"""Auxiliary electrical loads: 12 V system and cabin heating / air conditioning.

The 12 V load is a constant (bolt_bev_model_validated Table 4: 200 W, from the
battery power measured at standstill). The HVAC load follows the trends of that
paper's Fig. 10: the resistive heater draws more as the outside air gets colder
and falls to zero near 18 degC; air conditioning runs above about 22 degC.
Both are linear in the temperature difference and capped at the unit's rating.
The slopes are read off the figure's trend (see the vehicle YAML) and are
assumptions, not fitted values.

On top of that steady law the heater can warm the cabin up at the start of a
trip (:func:`cabin_warmup_power_w`). A thermostat that brings the cabin (air,
trim, seats and the heater's coolant loop, heat capacity ``C``) from its
trip-start temperature ``T0`` to the set point ``T_set`` along a first-order
response of time constant ``tau`` needs, beyond the steady loss, the power
``P(t) = C (T_set - T0) / tau * exp(-t / tau)``: in all ``C (T_set - T0)``, the
heat stored in the cabin. ``T0`` is the log's cabin temperature at the start
where a log has one, else the ambient (a cabin soaked at the outside
temperature). The steady heater and the warm-up together stay within the
heater's rating; the energy the rating clips is not made up later (a
simplification: a clipped warm-up takes longer in a real car). ``C = 0``, every
bundled vehicle, leaves the steady law alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evgym.config import param
from evgym.physics.compiled import broadcast_kernel, clip, fmax, fmin, kernel


@dataclass(frozen=True, kw_only=True)
class AuxParams:
    accessory_w: float = param(unit="W", lo=0.0, hi=10000.0, doc="12 V / accessory load")
    hvac_enabled: bool = param(True, doc="include heater / AC load")
    heater_off_above_c: float = param(18.0, unit="degC", lo=-40.0, hi=40.0,
                                      doc="heater draws nothing above this ambient")
    heater_w_per_c: float = param(0.0, unit="W/K", lo=0.0, hi=2000.0,
                                  doc="heater power per degC below heater_off_above_c")
    heater_max_w: float = param(0.0, unit="W", lo=0.0, hi=20000.0, doc="heater rating")
    ac_on_above_c: float = param(22.0, unit="degC", lo=-40.0, hi=50.0,
                                 doc="AC draws nothing below this ambient")
    ac_w_per_c: float = param(0.0, unit="W/K", lo=0.0, hi=2000.0,
                              doc="AC power per degC above ac_on_above_c")
    ac_max_w: float = param(0.0, unit="W", lo=0.0, hi=20000.0, doc="AC compressor rating")
    # cabin warm-up at the start of a trip (0: the steady law alone)
    cabin_heat_capacity_j_per_k: float = param(
        0.0, unit="J/K", lo=0.0, hi=1000000.0,
        doc="heat capacity the heater warms from the trip-start cabin temperature to "
            "cabin_setpoint_c (cabin air, trim, seats, heater loop); 0: no warm-up")
    cabin_warmup_tau_s: float = param(
        300.0, unit="s", lo=10.0, hi=3600.0,
        doc="time constant of the warm-up. ASSUMPTION: 5 min, a thermostat's cabin "
            "warm-up (the diagnosis fits the heat capacity, not this)")
    cabin_setpoint_c: float = param(
        21.0, unit="degC", lo=10.0, hi=30.0,
        doc="cabin temperature the warm-up heats to. ASSUMPTION: a usual 21 degC setting")


@kernel
def hvac_power_w_k(hvac_enabled: float, heater_off_above_c: float, heater_w_per_c: float,
                   heater_max_w: float, ac_on_above_c: float, ac_w_per_c: float,
                   ac_max_w: float, ambient_c: float) -> float:
    """Scalar kernel of :func:`hvac_power_w` (``hvac_enabled`` 0 or 1)."""
    heat = clip(heater_w_per_c * (heater_off_above_c - ambient_c), 0.0, heater_max_w)
    cool = clip(ac_w_per_c * (ambient_c - ac_on_above_c), 0.0, ac_max_w)
    return heat + cool if hvac_enabled != 0.0 else 0.0


@kernel
def cabin_warmup_w_k(heat_capacity_j_per_k: float, tau_s: float, setpoint_c: float,
                     cabin0_c: float, ambient_c: float, trip_time_s: float,
                     dt_s: float) -> float:
    """Mean warm-up heater power (W) over ``[trip_time_s, trip_time_s + dt_s]`` (s since
    the trip started; NaN: unknown, no warm-up) from a cabin at ``cabin0_c`` at the
    start (NaN: soaked at ``ambient_c``). Unclipped, the steps of a trip add up to
    ``C * (setpoint - cabin0)``; a cabin at or above the set point needs none."""
    if not heat_capacity_j_per_k > 0.0 or trip_time_s != trip_time_s:
        return 0.0
    t0 = cabin0_c if cabin0_c == cabin0_c else ambient_c
    energy_j = heat_capacity_j_per_k * fmax(setpoint_c - t0, 0.0)
    decay = np.exp(-fmax(trip_time_s, 0.0) / tau_s)
    if dt_s > 0.0:
        # the exact mean of the exponential over the step
        return energy_j * decay * -np.expm1(-dt_s / tau_s) / dt_s
    return energy_j * decay / tau_s


@kernel
def hvac_with_warmup_w_k(hvac_enabled: float, heater_off_above_c: float,
                         heater_w_per_c: float, heater_max_w: float, ac_on_above_c: float,
                         ac_w_per_c: float, ac_max_w: float, heat_capacity_j_per_k: float,
                         tau_s: float, setpoint_c: float, cabin0_c: float, ambient_c: float,
                         trip_time_s: float, dt_s: float) -> float:
    """Heater + A/C power (W): the steady law, plus the cabin warm-up within what the
    heater's rating leaves (:func:`hvac_power_w_k` when there is no warm-up)."""
    hvac = hvac_power_w_k(hvac_enabled, heater_off_above_c, heater_w_per_c, heater_max_w,
                          ac_on_above_c, ac_w_per_c, ac_max_w, ambient_c)
    if hvac_enabled == 0.0 or not heat_capacity_j_per_k > 0.0:
        return hvac
    steady = clip(heater_w_per_c * (heater_off_above_c - ambient_c), 0.0, heater_max_w)
    warm = cabin_warmup_w_k(heat_capacity_j_per_k, tau_s, setpoint_c, cabin0_c, ambient_c,
                            trip_time_s, dt_s)
    return hvac + fmin(warm, heater_max_w - steady)


def _hvac_power_w_e(enabled, heater_off_above_c, heater_w_per_c, heater_max_w, ac_on_above_c,
                    ac_w_per_c, ac_max_w, ambient_c):
    return hvac_power_w_k(enabled, heater_off_above_c, heater_w_per_c, heater_max_w,
                          ac_on_above_c, ac_w_per_c, ac_max_w, ambient_c)


_HVAC = broadcast_kernel(_hvac_power_w_e, 8)


def _warm_w_e(capacity, tau, setpoint, cabin0_c, ambient_c, trip_time_s, dt_s):
    return cabin_warmup_w_k(capacity, tau, setpoint, cabin0_c, ambient_c, trip_time_s, dt_s)


_WARM = broadcast_kernel(_warm_w_e, 7)


def _hvac_warm_w_e(enabled, heater_off_above_c, heater_w_per_c, heater_max_w, ac_on_above_c,
                   ac_w_per_c, ac_max_w, capacity, tau, setpoint, cabin0_c, ambient_c,
                   trip_time_s, dt_s):
    return hvac_with_warmup_w_k(enabled, heater_off_above_c, heater_w_per_c, heater_max_w,
                                ac_on_above_c, ac_w_per_c, ac_max_w, capacity, tau, setpoint,
                                cabin0_c, ambient_c, trip_time_s, dt_s)


_HVAC_WARM = broadcast_kernel(_hvac_warm_w_e, 14)


def hvac_power_w(p: AuxParams, ambient_c, trip_time_s=None, dt_s: float = 0.0,
                 cabin0_c=np.nan) -> np.ndarray:
    """Heater + A/C electrical power (W) at ``ambient_c``. Given ``trip_time_s`` (s
    since the trip started; the mean over the next ``dt_s``), with the cabin warm-up
    from ``cabin0_c`` (NaN: a cabin soaked at the ambient) on top of the steady law."""
    if trip_time_s is None:
        return _HVAC(p.hvac_enabled, p.heater_off_above_c, p.heater_w_per_c, p.heater_max_w,
                     p.ac_on_above_c, p.ac_w_per_c, p.ac_max_w, ambient_c)
    return _HVAC_WARM(p.hvac_enabled, p.heater_off_above_c, p.heater_w_per_c, p.heater_max_w,
                      p.ac_on_above_c, p.ac_w_per_c, p.ac_max_w, p.cabin_heat_capacity_j_per_k,
                      p.cabin_warmup_tau_s, p.cabin_setpoint_c, cabin0_c, ambient_c,
                      trip_time_s, dt_s)


def cabin_warmup_power_w(p: AuxParams, ambient_c, trip_time_s, dt_s: float = 0.0,
                         cabin0_c=np.nan) -> np.ndarray:
    """The warm-up part alone (W, unclipped by the heater's rating): see the module."""
    return _WARM(p.cabin_heat_capacity_j_per_k, p.cabin_warmup_tau_s, p.cabin_setpoint_c,
                 cabin0_c, ambient_c, trip_time_s, dt_s)


def accessory_power_w(p: AuxParams, shape) -> np.ndarray:
    return np.full(shape, p.accessory_w, dtype=float)
