"""Reduction gearbox (single or multi speed) with mesh losses.

Efficiency is per gear, as a constant fraction of the power through it, applied
on the way to the wheels when motoring and on the way back when regenerating.
``mesh_efficiency`` gives the value a gear train with n meshing pairs has when
each pair loses the same fraction (bev_calibration_from_can: gearbox efficiency
from the number of gear pairs in mesh).

A shift changes the machine speed at constant road speed; the machine itself
synchronises its rotor during the shift's torque interruption, so the rotor's
change in kinetic energy J (w_new^2 - w_old^2) / 2 is drawn from (downshift) or
returned to (upshift) the electrical bus in the step of the shift; what the bus
cannot take (full battery) is dissipated in the synchroniser. It bypasses
the torque envelope of the step and its conversion loss is neglected
(ASSUMPTION: a few kJ per shift, ~1 % of that lost).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evgym.config import param


def mesh_efficiency(n_pairs: int, pair_efficiency: float = 0.985) -> float:
    """Efficiency of ``n_pairs`` meshing gear pairs in series."""
    if n_pairs < 0 or not 0.0 < pair_efficiency <= 1.0:
        raise ValueError("n_pairs must be >= 0 and pair_efficiency in (0, 1]")
    return float(pair_efficiency**n_pairs)


@dataclass(frozen=True, kw_only=True)
class GearboxParams:
    ratios: tuple[float, ...] = param(unit="-", lo=0.5, hi=50.0,
                                      doc="overall machine:wheel ratio per gear (final drive in)")
    efficiencies: tuple[float, ...] = param(unit="-", lo=0.5, hi=1.0,
                                            doc="power efficiency per gear beyond what the "
                                                "coast-down ABC already contain")
    extra_mass_kg: float = param(0.0, unit="kg", lo=0.0, hi=500.0,
                                 doc="mass added to the vehicle by this gearbox")
    wheel_radius_m: float = param(unit="m", lo=0.1, hi=1.0, doc="dynamic rolling radius")
    extra_loss_fraction: float = param(
        0.0, unit="-", lo=0.0, hi=0.3,
        doc="every gear's efficiency is multiplied by (1 - this); 0 unless fitted")

    def __post_init__(self):
        if len(self.ratios) != len(self.efficiencies) or not self.ratios:
            raise ValueError("ratios and efficiencies must have the same, non-zero length")

    @property
    def n_gears(self) -> int:
        return len(self.ratios)


def gear_ratio(p: GearboxParams, gear) -> np.ndarray:
    return np.asarray(p.ratios, dtype=float)[np.asarray(gear, dtype=int)]


def gear_efficiency(p: GearboxParams, gear) -> np.ndarray:
    eta = np.asarray(p.efficiencies, dtype=float)[np.asarray(gear, dtype=int)]
    return eta * (1.0 - np.asarray(p.extra_loss_fraction, dtype=float))


def machine_speed_radps(p: GearboxParams, v_mps, gear) -> np.ndarray:
    return np.asarray(v_mps, dtype=float) / p.wheel_radius_m * gear_ratio(p, gear)


def wheel_to_machine(p: GearboxParams, wheel_power_w, v_mps, gear):
    """Machine speed, mechanical power and gearbox loss for a wheel power (motoring +)."""
    eta = gear_efficiency(p, gear)
    pw = np.asarray(wheel_power_w, dtype=float)
    mech = np.where(pw >= 0.0, pw / eta, pw * eta)
    return machine_speed_radps(p, v_mps, gear), mech, np.abs(mech - pw)
