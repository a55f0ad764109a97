"""Longitudinal road load: EPA ABC coast-down polynomial, grade and inertia.

Force at the wheels, per step, for a trace that moves from v0 to v1 in dt:

    F_road    = A(T) + B v + C(T) (v + w)|v + w|           (SAE J1263 coast-down fit)
    C(T)      = C_ref [(T_ref + 273.15) / (T + 273.15)]^k  (air density of dry air, k = 1,
                                                           bolt_bev_model_validated eq. 16-18)
    A(T)      = A [1 + k_rr (T_rr - T)]                    (k_rr = 0 unless fitted)

w is a constant head wind (0 unless fitted); the aero force is zero at standstill.
    F_grade   = m g sin(atan(grade))
    F_inertia = m_eq a,  m_eq = m (1 + rotating_mass_fraction)

v is the step-mean speed (v0 + v1) / 2 and a = (v1 - v0) / dt, so that
F_inertia v dt equals the change in kinetic energy m_eq (v1^2 - v0^2) / 2 exactly,
which is what lets the energy audit close on a 1 Hz trace.

A includes rolling resistance, B bearing/gear friction, C aerodynamic drag; for a
vehicle coasted down in gear the drivetrain drag is inside A and B too
(bolt_bev_model_validated, "Mechanical Model").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evgym.config import param
from evgym.physics.compiled import broadcast_kernel, kernel

GRAVITY_MPS2 = 9.80665
KELVIN_OFFSET = 273.15


@dataclass(frozen=True, kw_only=True)
class RoadLoadParams:
    """Vehicle-level road-load parameters (SI)."""

    a_n: float = param(unit="N", lo=0.0, hi=5000.0, doc="coast-down A coefficient")
    b_n_per_mps: float = param(unit="N/(m/s)", lo=0.0, hi=500.0, doc="coast-down B")
    c_n_per_mps2: float = param(unit="N/(m/s)^2", lo=0.0, hi=20.0,
                                doc="coast-down C at c_ref_temp_c")
    c_ref_temp_c: float = param(20.0, unit="degC", lo=-50.0, hi=60.0,
                                doc="air temperature at which C was measured (SAE J1263: 20)")
    mass_kg: float = param(unit="kg", lo=100.0, hi=60000.0,
                           doc="test mass: curb + load (driver)")
    rotating_mass_fraction: float = param(0.03, unit="-", lo=0.0, hi=0.5,
                                          doc="equivalent mass of rotating parts / mass")
    air_density_correction: bool = param(True, doc="scale C with dry-air density vs T")
    # The terms below are neutral by default; the discrepancy workflow's effect library
    # (evgym.discrepancy.effects) fits them to measured logs and writes them here.
    air_density_exponent: float = param(
        1.0, unit="-", lo=0.0, hi=3.0,
        doc="C scales with (density ratio)^exponent when air_density_correction is on; "
            "1 is dry-air physics, 0 switches the temperature dependence off")
    rolling_temp_coeff_per_c: float = param(
        0.0, unit="1/K", lo=-0.05, hi=0.05,
        doc="relative rise of A per K below rolling_ref_temp_c (colder tyres, lower "
            "inflation pressure); 0 = A independent of temperature")
    rolling_ref_temp_c: float = param(20.0, unit="degC", lo=-50.0, hi=60.0,
                                      doc="ambient temperature at which A was measured")
    headwind_mps: float = param(0.0, unit="m/s", lo=-30.0, hi=30.0,
                                doc="constant head wind (tail wind negative)")
    grade_offset: float = param(0.0, unit="-", lo=-0.3, hi=0.3,
                                doc="grade (rise/run) added to the trace's grade")

    @property
    def equivalent_mass_kg(self) -> float:
        return self.mass_kg * (1.0 + self.rotating_mass_fraction)


@kernel
def c_coefficient_k(c_n_per_mps2: float, c_ref_temp_c: float, air_density_correction: float,
                    air_density_exponent: float, ambient_c: float) -> float:
    """Scalar kernel of :func:`c_coefficient` (``air_density_correction`` 0 or 1)."""
    if air_density_correction == 0.0:
        return c_n_per_mps2
    ratio = (c_ref_temp_c + KELVIN_OFFSET) / (ambient_c + KELVIN_OFFSET)
    return c_n_per_mps2 * ratio ** air_density_exponent


def _c_coefficient_e(c_n_per_mps2, c_ref_temp_c, air_density_correction, air_density_exponent,
                     ambient_c):
    return c_coefficient_k(c_n_per_mps2, c_ref_temp_c, air_density_correction,
                           air_density_exponent, ambient_c)


_C_COEFFICIENT = broadcast_kernel(_c_coefficient_e, 5)


def c_coefficient(params: RoadLoadParams, ambient_c: np.ndarray) -> np.ndarray:
    """Aerodynamic C corrected for air density at ``ambient_c`` (eq. 18)."""
    return _C_COEFFICIENT(params.c_n_per_mps2, params.c_ref_temp_c,
                          params.air_density_correction, params.air_density_exponent, ambient_c)


@dataclass(frozen=True, kw_only=True)
class RoadForces:
    """Wheel forces (N) for one step; all arrays share the batch shape."""

    rolling_n: np.ndarray  # A + B v
    aero_n: np.ndarray  # C(T) v^2
    grade_n: np.ndarray
    inertia_n: np.ndarray

    @property
    def total_n(self) -> np.ndarray:
        return self.rolling_n + self.aero_n + self.grade_n + self.inertia_n


@kernel
def road_forces_n(a_n: float, b_n_per_mps: float, c_n_per_mps2: float, c_ref_temp_c: float,
                  mass_kg: float, rotating_mass_fraction: float, air_density_correction: float,
                  air_density_exponent: float, rolling_temp_coeff_per_c: float,
                  rolling_ref_temp_c: float, headwind_mps: float, grade_offset: float,
                  extra_mass_kg: float, v_mean_mps: float, accel_mps2: float, grade: float,
                  ambient_c: float):
    """Scalar kernel of :func:`road_forces` (the parameters of :class:`RoadLoadParams`
    as floats, ``air_density_correction`` 0 or 1): (rolling, aero, grade, inertia) N."""
    v = v_mean_mps
    moving = v > 1e-6
    mass = mass_kg + extra_mass_kg
    a = a_n * mass / mass_kg
    a = a * (1.0 + rolling_temp_coeff_per_c * (rolling_ref_temp_c - ambient_c))
    rolling = a + b_n_per_mps * v if moving else 0.0
    v_air = v + headwind_mps
    c = c_coefficient_k(c_n_per_mps2, c_ref_temp_c, air_density_correction,
                        air_density_exponent, ambient_c)
    aero = c * v_air * np.abs(v_air) if moving else 0.0
    grade_n = mass * GRAVITY_MPS2 * np.sin(np.arctan(grade + grade_offset)) if moving else 0.0
    inertia = mass * (1.0 + rotating_mass_fraction) * accel_mps2
    return rolling, aero, grade_n, inertia


def _road_force_e(which, a_n, b_n_per_mps, c_n_per_mps2, c_ref_temp_c, mass_kg,
                  rotating_mass_fraction, air_density_correction, air_density_exponent,
                  rolling_temp_coeff_per_c, rolling_ref_temp_c, headwind_mps, grade_offset,
                  extra_mass_kg, v_mean_mps, accel_mps2, grade, ambient_c):
    """Force ``which`` (0 rolling, 1 aero, 2 grade, 3 inertia) of :func:`road_forces_n`."""
    f = road_forces_n(a_n, b_n_per_mps, c_n_per_mps2, c_ref_temp_c, mass_kg,
                      rotating_mass_fraction, air_density_correction, air_density_exponent,
                      rolling_temp_coeff_per_c, rolling_ref_temp_c, headwind_mps, grade_offset,
                      extra_mass_kg, v_mean_mps, accel_mps2, grade, ambient_c)
    return f[np.int64(which)]


_ROAD_FORCE = broadcast_kernel(_road_force_e, 18)


def road_forces(
    params: RoadLoadParams,
    v_mean_mps: np.ndarray,
    accel_mps2: np.ndarray,
    grade: np.ndarray,
    ambient_c: np.ndarray,
    extra_mass_kg: float | np.ndarray = 0.0,
) -> RoadForces:
    """Forces opposing motion at step-mean speed; resistances vanish at standstill.

    ``extra_mass_kg`` adds to the test mass (e.g. a two-speed gearbox's +15 kg); it
    raises the rolling term A in proportion (A is mostly tyre rolling resistance,
    proportional to the normal load; B, bearings and gears, is not), as well as grade
    and inertia forces. Every force has the broadcast shape of all the inputs
    (the kernel :func:`road_forces_n`, elementwise).
    """
    p = params
    args = (p.a_n, p.b_n_per_mps, p.c_n_per_mps2, p.c_ref_temp_c, p.mass_kg,
            p.rotating_mass_fraction, p.air_density_correction, p.air_density_exponent,
            p.rolling_temp_coeff_per_c, p.rolling_ref_temp_c, p.headwind_mps, p.grade_offset,
            extra_mass_kg, v_mean_mps, accel_mps2, grade, ambient_c)
    rolling, aero, grade_n, inertia = (np.asarray(_ROAD_FORCE(float(i), *args))
                                       for i in range(4))
    return RoadForces(rolling_n=rolling, aero_n=aero, grade_n=grade_n, inertia_n=inertia)


def coast_down_decel_mps2(params: RoadLoadParams, v_mps: np.ndarray,
                          ambient_c: float | None = None) -> np.ndarray:
    """Deceleration with no drive torque, on the trace's flat road: F_resist / m_eq.

    With the default parameters F_resist is the coast-down polynomial A + B v + C v^2
    (C at ``ambient_c``, default the temperature C was measured at); the fitted terms
    of :func:`road_forces` (rolling-resistance temperature coefficient, head wind,
    grade offset) count as they do there, and the deceleration is zero at standstill.
    """
    t = params.c_ref_temp_c if ambient_c is None else ambient_c
    v = np.asarray(v_mps, dtype=float)
    f = road_forces(params, v, np.zeros_like(v), np.zeros_like(v),
                    np.broadcast_to(np.asarray(t, dtype=float), v.shape))
    return (f.rolling_n + f.aero_n + f.grade_n) / params.equivalent_mass_kg
