"""Blended braking: regenerative share and friction remainder.

The regenerative share of a braking demand is the agent's (or supervisor's)
fraction times a speed-dependent regeneration factor: zero below
``cutoff_speed_mps``, one above ``full_speed_mps`` and linear between
(generic_ev_energy_model: 5 and 17 km/h; bev_calibration_from_can finds the
i-MiEV's cut-off near 10 km/h). It is further limited by the machine's
generating torque, the battery's charge power and an SOC ceiling; friction
brakes take the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evgym.config import param
from evgym.physics.compiled import broadcast_kernel, clip, fmax, fmin, kernel


@dataclass(frozen=True, kw_only=True)
class RegenParams:
    cutoff_speed_mps: float = param(1.389, unit="m/s", lo=0.0, hi=10.0,
                                    doc="no regeneration below this speed (5 km/h)")
    full_speed_mps: float = param(4.722, unit="m/s", lo=0.0, hi=20.0,
                                  doc="full regeneration above this speed (17 km/h)")
    soc_max: float = param(0.95, unit="-", lo=0.0, hi=1.0,
                           doc="no regeneration at or above this SOC")

    def __post_init__(self):
        if self.full_speed_mps < self.cutoff_speed_mps:
            raise ValueError("full_speed_mps must be >= cutoff_speed_mps")


@kernel
def regen_factor_k(cutoff_speed_mps: float, full_speed_mps: float, v_mps: float) -> float:
    """Scalar kernel of :func:`regen_factor`."""
    span = fmax(full_speed_mps - cutoff_speed_mps, 1e-9)
    return clip((v_mps - cutoff_speed_mps) / span, 0.0, 1.0)


@kernel
def split_braking_w_k(cutoff_speed_mps: float, full_speed_mps: float, soc_max: float,
                      brake_power_w: float, v_mps: float, fraction: float,
                      soc: float) -> float:
    """Scalar kernel of :func:`split_braking`: regenerative target power (W <= 0)."""
    demand = fmin(brake_power_w, 0.0)
    frac = clip(fraction, 0.0, 1.0)
    allowed = 1.0 if soc < soc_max else 0.0
    return demand * frac * regen_factor_k(cutoff_speed_mps, full_speed_mps, v_mps) * allowed


def _regen_factor_e(cutoff_speed_mps, full_speed_mps, v_mps):
    return regen_factor_k(cutoff_speed_mps, full_speed_mps, v_mps)


def _split_braking_w_e(cutoff_speed_mps, full_speed_mps, soc_max, brake_power_w, v_mps,
                       fraction, soc):
    return split_braking_w_k(cutoff_speed_mps, full_speed_mps, soc_max, brake_power_w, v_mps,
                             fraction, soc)


_REGEN_FACTOR = broadcast_kernel(_regen_factor_e, 3)
_SPLIT_BRAKING = broadcast_kernel(_split_braking_w_e, 7)


def regen_factor(p: RegenParams, v_mps) -> np.ndarray:
    """Speed-dependent share of braking power that may be regenerated (0..1)."""
    return _REGEN_FACTOR(p.cutoff_speed_mps, p.full_speed_mps, v_mps)


def split_braking(p: RegenParams, brake_power_w, v_mps, fraction, soc):
    """Regenerative target power at the wheels (<= 0) for a braking demand (<= 0).

    Machine and battery limits are applied by the caller, which then books the
    difference to friction.
    """
    return _SPLIT_BRAKING(p.cutoff_speed_mps, p.full_speed_mps, p.soc_max, brake_power_w,
                          v_mps, fraction, soc)
