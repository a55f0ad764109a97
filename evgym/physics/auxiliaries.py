"""Auxiliary electrical loads: 12 V system and cabin heating / air conditioning.

The 12 V load is a constant (bolt_bev_model_validated Table 4: 200 W, from the
battery power measured at standstill). The HVAC load follows the trends of that
paper's Fig. 10: the resistive heater draws more as the outside air gets colder
and falls to zero near 18 degC; air conditioning runs above about 22 degC.
Both are linear in the temperature difference and capped at the unit's rating.
The slopes are read off the figure's trend (see the vehicle YAML) and are
assumptions, not fitted values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evgym.config import param
from evgym.physics.compiled import broadcast_kernel, clip, kernel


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


@kernel
def hvac_power_w_k(hvac_enabled: float, heater_off_above_c: float, heater_w_per_c: float,
                   heater_max_w: float, ac_on_above_c: float, ac_w_per_c: float,
                   ac_max_w: float, ambient_c: float) -> float:
    """Scalar kernel of :func:`hvac_power_w` (``hvac_enabled`` 0 or 1)."""
    heat = clip(heater_w_per_c * (heater_off_above_c - ambient_c), 0.0, heater_max_w)
    cool = clip(ac_w_per_c * (ambient_c - ac_on_above_c), 0.0, ac_max_w)
    return heat + cool if hvac_enabled != 0.0 else 0.0


def _hvac_power_w_e(enabled, heater_off_above_c, heater_w_per_c, heater_max_w, ac_on_above_c,
                    ac_w_per_c, ac_max_w, ambient_c):
    return hvac_power_w_k(enabled, heater_off_above_c, heater_w_per_c, heater_max_w,
                          ac_on_above_c, ac_w_per_c, ac_max_w, ambient_c)


_HVAC = broadcast_kernel(_hvac_power_w_e, 8)


def hvac_power_w(p: AuxParams, ambient_c) -> np.ndarray:
    return _HVAC(p.hvac_enabled, p.heater_off_above_c, p.heater_w_per_c, p.heater_max_w,
                 p.ac_on_above_c, p.ac_w_per_c, p.ac_max_w, ambient_c)


def accessory_power_w(p: AuxParams, shape) -> np.ndarray:
    return np.full(shape, p.accessory_w, dtype=float)
