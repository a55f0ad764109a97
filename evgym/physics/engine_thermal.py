"""Engine thermal states and the fuel penalties they trigger (Volt Gen II).

Coolant (volt_gen2_energy_thesis eq. 3.9), one lumped mass:

    alpha mdot_f Q_LHV = M c dT/dt + hA (T - T_amb)

For inputs held over a step the solution is exact:
T(t) = T_eq + (T0 - T_eq) exp(-t / tau), T_eq = T_amb + Q / hA, tau = M c / hA.
Thermostat: at ``thermostat_c`` the thermostat opens and the radiator, sized for
full load, removes whatever would heat the coolant further, so the temperature is
held at the thermostat value while the engine puts in more heat than the
closed-loop convection removes, and falls freely below it otherwise. The step
solves the crossing time exactly, so a step that crosses the set point is exact.

Catalyst (thesis eqs. 3.10-3.13), one lumped three-way catalyst brick:

    M_c c_c dT/dt = H_exh - mdot_exh c_p,exh (T - T_amb) - h(T_amb, v) A (T - T_amb)

H_exh is the exhaust enthalpy flow above ambient that reaches the brick. By the
engine's energy balance it is the fuel power less brake power, heat to coolant and
the losses upstream of the catalyst (exhaust port/manifold, incomplete combustion):
H_exh = (1 - alpha - f_up) P_fuel - P_brake. The gas leaves the monolith at the
brick temperature (heat-exchanger effectiveness ~1 for a monolith), which gives the
second term. The thesis observes T_cat rising with engine speed (eq. 3.10, "as fuel
flow rate increases, both engine speed and TWC temperature increase"); here that
dependence comes from exhaust enthalpy and mass flow, both of which grow with
speed and load. With the engine off there is no exhaust flow and the brick cools
by convection, eq. 3.11-3.12 (an explicit-Euler step of this same balance; solved
exactly here), with h = f(T_amb, v) (eq. 3.13): natural convection plus forced
convection ~ v^0.8 scaled by the air properties at T_amb (turbulent-flow
correlation Nu ~ Re^0.8 Pr^(1/3): with rho ~ 1/T, mu ~ T^0.7, k ~ T^0.8 this gives
h ~ v^0.8 T^-0.56). The catalyst's own reaction heat is left out (a few % of fuel
power, and only once lit off).

Fuel penalties (thesis Fig. 3.4, section 3.2.1.6; thresholds from its vehicle tests
and GM: catalyst light-off 300 degC, cold start 55 degC coolant):

- catalyst heating: while the engine is on and the catalyst is below light-off,
  spark retard heats the exhaust and costs a fraction of the fuel rate;
- cold start: while the coolant is below 55 degC, enrichment (cold walls: poor
  mixture preparation) and high oil viscosity (friction) cost a fraction of the
  fuel rate that falls linearly to zero at 55 degC;
- cranking: each engine start costs grams that grow as the coolant is colder and
  as the start speed is higher (thesis Fig. 4.16 trends);
- transient: each change of operating point while running costs the grams of the
  engine's MVEM penalty map (:func:`evgym.physics.engine.transient_penalty_g`).

The penalties are independent extra fuel on top of the steady-state map fuel and
are returned separately (g/s for the rate terms, g per step for the events), so a
user can switch each one off (``*_enabled``) for ablation studies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from evgym.config import param
from evgym.physics.compiled import broadcast_kernel, clip, fmax, fmin, inline_kernel, kernel
from evgym.physics.engine import (
    GASOLINE_LHV_J_PER_KG,
    RPM_TO_RADPS,
    EngineParams,
    transient_penalty_g,
)
from evgym.physics.road_load import KELVIN_OFFSET

# ------------------------------------------------------------------------- coolant


@dataclass(frozen=True, kw_only=True)
class CoolantParams:
    """Lumped engine-coolant model (thesis eq. 3.9)."""

    heat_fraction: float = param(
        0.25, unit="-", lo=0.0, hi=1.0,
        doc="alpha, share of fuel energy into the coolant; ASSUMPTION, SI engines "
            "reject 17-26 % at rated power, more at part load (Heywood, ICE "
            "Fundamentals, sec. 12.1 energy balance)")
    coolant_mass_kg: float = param(
        12.0, unit="kg", lo=0.1, hi=500.0,
        doc="effective thermal mass as coolant: ~6 L DEX-COOL 50/50 (6.4 kg) plus "
            "the water-jacket metal that follows it (~25 kg Al x 0.9/3.5); "
            "ASSUMPTION (the thesis tunes M and c to ANL data, values not published)")
    specific_heat_j_per_kgk: float = param(
        3500.0, unit="J/(kg*K)", lo=500.0, hi=5000.0,
        doc="50/50 ethylene-glycol/water (DEX-COOL premix) near 50 degC, ~3.4-3.6 kJ/kgK")
    convection_w_per_m2k: float = param(
        12.0, unit="W/(m^2*K)", lo=0.0, hi=1000.0,
        doc="h to ambient with the thermostat closed; ASSUMPTION (with area 1 m^2: "
            "cool-down time constant M c / hA ~ 1 h, a soaked engine's observed scale)")
    area_m2: float = param(1.0, unit="m^2", lo=0.0, hi=50.0,
                           doc="A, coolant-side area exposed to air; ASSUMPTION")
    thermostat_c: float = param(
        90.0, unit="degC", lo=40.0, hi=130.0,
        doc="thermostat opening: the radiator holds the coolant here; ASSUMPTION, "
            "GM thermostats open at ~87-92 degC")

    @property
    def heat_capacity_j_per_k(self) -> float:
        return self.coolant_mass_kg * self.specific_heat_j_per_kgk

    @property
    def conductance_w_per_k(self) -> float:
        return self.convection_w_per_m2k * self.area_m2


class CoolantState(NamedTuple):
    temp_c: np.ndarray


class CoolantResult(NamedTuple):
    heat_in_w: np.ndarray  # alpha * fuel power
    convection_w: np.ndarray  # mean hA (T - T_amb) over the step
    radiator_w: np.ndarray  # mean heat removed by the open thermostat / radiator


def lumped_temperature_c(temp0_c, heat_w, conductance_w_per_k, heat_capacity_j_per_k,
                         ambient_c, t_s):
    """Exact solution of C dT/dt = Q - k (T - T_amb) after ``t_s`` at constant inputs."""
    return _LUMPED(temp0_c, heat_w, conductance_w_per_k, heat_capacity_j_per_k, ambient_c, t_s)


def coolant_step(p: CoolantParams, state: CoolantState, fuel_power_w, ambient_c,
                 dt_s: float) -> tuple[CoolantResult, CoolantState]:
    """Advance the coolant ``dt_s`` seconds with fuel power (mdot_f * LHV) held constant.

    ``fuel_power_w`` is the chemical power of all fuel burnt, penalties included
    (see :func:`evgym.physics.engine.fuel_power_w`). A state above the thermostat's
    set point is pulled down to it at once (radiator open).
    """
    args = (p.heat_capacity_j_per_k, p.conductance_w_per_k, p.heat_fraction, p.thermostat_c,
            state.temp_c, fuel_power_w, ambient_c, dt_s)
    q, conv, rad, temp = (_COOLANT(k, *args) for k in range(4))
    return CoolantResult(heat_in_w=q, convection_w=conv, radiator_w=rad), CoolantState(temp)


# ------------------------------------------------------------------------ catalyst


@dataclass(frozen=True, kw_only=True)
class CatalystParams:
    """Lumped close-coupled three-way catalyst (thesis eqs. 3.10-3.13)."""

    mass_kg: float = param(
        1.2, unit="kg", lo=0.05, hi=50.0,
        doc="M_TWC, effective mass of brick + can that heats with the gas; ASSUMPTION "
            "~1 L close-coupled cordierite monolith with washcoat and shell")
    specific_heat_j_per_kgk: float = param(
        1000.0, unit="J/(kg*K)", lo=100.0, hi=3000.0,
        doc="C_TWC; cordierite 0.8 (25 degC) to 1.1 kJ/kgK (500 degC), steel 0.5")
    area_m2: float = param(0.2, unit="m^2", lo=0.001, hi=10.0,
                           doc="A_TWC, outer shell area; ASSUMPTION")
    natural_convection_w_per_m2k: float = param(
        3.0, unit="W/(m^2*K)", lo=0.0, hi=200.0,
        doc="overall h (through mat, shell and heat shield) at standstill; ASSUMPTION: "
            "cool-down time constant M c / hA ~ 35 min parked")
    forced_convection_w_per_m2k: float = param(
        12.0, unit="W/(m^2*K)", lo=0.0, hi=1000.0,
        doc="added overall h at ref_speed_mps and ref_temp_c (underbody flow); "
            "ASSUMPTION: ~5 min from 600 to 300 degC in EV driving at 20 m/s")
    ref_speed_mps: float = param(20.0, unit="m/s", lo=0.1, hi=100.0,
                                 doc="vehicle speed of forced_convection_w_per_m2k")
    ref_temp_c: float = param(20.0, unit="degC", lo=-40.0, hi=60.0,
                              doc="ambient temperature of forced_convection_w_per_m2k")
    speed_exponent: float = param(0.8, unit="-", lo=0.0, hi=2.0,
                                  doc="h ~ v^n, turbulent forced convection (Re^0.8)")
    temp_exponent: float = param(-0.56, unit="-", lo=-3.0, hi=3.0,
                                 doc="h ~ T_amb[K]^m from air properties (module doc)")
    exhaust_cp_j_per_kgk: float = param(
        1100.0, unit="J/(kg*K)", lo=500.0, hi=2000.0,
        doc="exhaust gas c_p at 400-700 degC (stoichiometric burnt gas ~1.1-1.2 kJ/kgK)")
    air_fuel_ratio: float = param(14.7, unit="-", lo=5.0, hi=30.0,
                                  doc="exhaust mass flow = fuel flow x (1 + AFR)")
    upstream_loss_fraction: float = param(
        0.15, unit="-", lo=0.0, hi=1.0,
        doc="share of fuel power lost before the brick (port/manifold heat, "
            "incomplete combustion, oil); ASSUMPTION, Heywood sec. 12.1: exhaust "
            "sensible enthalpy ~30-40 % of fuel energy")

    @property
    def heat_capacity_j_per_k(self) -> float:
        return self.mass_kg * self.specific_heat_j_per_kgk


class CatalystState(NamedTuple):
    temp_c: np.ndarray


class ExhaustGas(NamedTuple):
    enthalpy_w: np.ndarray  # enthalpy flow above ambient reaching the catalyst
    mass_flow_kgps: np.ndarray


class CatalystResult(NamedTuple):
    gas_heat_w: np.ndarray  # mean heat from the exhaust gas into the brick
    convection_w: np.ndarray  # mean heat from the shell to ambient
    conductance_w_per_k: np.ndarray  # h(T_amb, v) A


def exhaust_gas(cat: CatalystParams, coolant: CoolantParams, fuel_gps, brake_power_w,
                lhv_j_per_kg: float = GASOLINE_LHV_J_PER_KG) -> ExhaustGas:
    """Exhaust enthalpy and mass flow from the engine energy balance (module doc)."""
    args = (cat.upstream_loss_fraction, cat.air_fuel_ratio, coolant.heat_fraction, fuel_gps,
            brake_power_w, lhv_j_per_kg)
    return ExhaustGas(enthalpy_w=_EXHAUST(0, *args), mass_flow_kgps=_EXHAUST(1, *args))


def _catalyst_args(p: CatalystParams):
    return tuple(getattr(p, n) for n in CATALYST_ROW)


def catalyst_conductance_w_per_k(p: CatalystParams, vehicle_speed_mps, ambient_c):
    """h(T_amb, v) A (thesis eq. 3.13)."""
    return _CATALYST(4, *_catalyst_args(p), 20.0, 0.0, 0.0, vehicle_speed_mps, ambient_c, 1.0)


def catalyst_equilibrium_c(p: CatalystParams, exhaust: ExhaustGas, vehicle_speed_mps,
                           ambient_c) -> np.ndarray:
    """Steady-state brick temperature for inputs held forever."""
    amb = np.asarray(ambient_c, dtype=float)
    k = exhaust.mass_flow_kgps * p.exhaust_cp_j_per_kgk + catalyst_conductance_w_per_k(
        p, vehicle_speed_mps, ambient_c)
    return amb + exhaust.enthalpy_w / np.maximum(k, 1e-12)


def catalyst_step(p: CatalystParams, state: CatalystState, exhaust: ExhaustGas,
                  vehicle_speed_mps, ambient_c, dt_s: float
                  ) -> tuple[CatalystResult, CatalystState]:
    """Advance the brick temperature ``dt_s`` seconds, exactly, with inputs held."""
    args = (*_catalyst_args(p), state.temp_c, exhaust.enthalpy_w, exhaust.mass_flow_kgps,
            vehicle_speed_mps, ambient_c, dt_s)
    gas, conv, ka, t1 = (_CATALYST(k, *args) for k in range(4))
    return (CatalystResult(gas_heat_w=gas, convection_w=conv, conductance_w_per_k=ka),
            CatalystState(temp_c=t1))


# ------------------------------------------------------------------ fuel penalties


@dataclass(frozen=True, kw_only=True)
class FuelPenaltyParams:
    """Thermal and event fuel penalties (thesis Fig. 3.4 and Fig. 4.16)."""

    catalyst_heating_enabled: bool = param(True, doc="catalyst-heating penalty on/off")
    cold_start_enabled: bool = param(True, doc="cold-start penalty on/off")
    cranking_enabled: bool = param(True, doc="cranking penalty on/off")
    transient_enabled: bool = param(True, doc="transient (MVEM map) penalty on/off")
    catalyst_light_off_c: float = param(
        300.0, unit="degC", lo=100.0, hi=600.0,
        doc="catalyst heating while below (thesis: 300 degC from vehicle tests and GM)")
    catalyst_heating_extra: float = param(
        0.20, unit="-", lo=0.0, hi=2.0,
        doc="extra fuel / map fuel while heating: spark retard lowers the torque per "
            "unit fuel; ASSUMPTION, published strategies cost 10-30 %")
    cold_start_threshold_c: float = param(
        55.0, unit="degC", lo=0.0, hi=120.0,
        doc="cold-start penalty while the coolant is below (thesis: 55 degC)")
    cold_start_extra_at_ref: float = param(
        0.15, unit="-", lo=0.0, hi=2.0,
        doc="extra fuel / map fuel at cold_start_ref_temp_c: enrichment to lambda ~0.9 "
            "plus cold-oil friction; ASSUMPTION, lambda 0.8-0.9 is typical at 20 degC")
    cold_start_ref_temp_c: float = param(20.0, unit="degC", lo=-40.0, hi=100.0,
                                         doc="coolant temperature of cold_start_extra_at_ref")
    cold_start_extra_max: float = param(
        0.35, unit="-", lo=0.0, hi=3.0,
        doc="cap of the cold-start extra at very low coolant temperature; ASSUMPTION")
    cranking_warm_g: float = param(
        0.25, unit="g", lo=0.0, hi=10.0,
        doc="fuel per start with warm coolant at the reference start speed "
            "(first-fire enrichment and run-up); ASSUMPTION, 0.2-1 g per start")
    cranking_warm_ref_c: float = param(90.0, unit="degC", lo=0.0, hi=130.0,
                                       doc="coolant temperature of cranking_warm_g")
    cranking_per_k: float = param(
        0.02, unit="1/K", lo=0.0, hi=1.0,
        doc="relative increase of the start fuel per K below cranking_warm_ref_c "
            "(Fig. 4.16 trend); ASSUMPTION: 0.6 g at 20 degC, 0.73 g at -7 degC")
    cranking_min_coolant_c: float = param(-40.0, unit="degC", lo=-60.0, hi=50.0,
                                          doc="coolant temperature below which it saturates")
    cranking_ref_speed_radps: float = param(
        1200.0 * RPM_TO_RADPS, unit="rad/s", lo=10.0, hi=1000.0,
        doc="start speed of cranking_warm_g; ASSUMPTION")
    cranking_speed_sensitivity: float = param(
        0.5, unit="-", lo=0.0, hi=5.0,
        doc="relative increase per relative increase of start speed (Fig. 4.16 "
            "trend: higher start speed, more fuel); ASSUMPTION")
    catalyst_heating_speed_radps: float = param(
        1400.0 * RPM_TO_RADPS, unit="rad/s", lo=0.0, hi=1000.0,
        doc="lowest engine speed while the catalyst is below light-off (the ECU's "
            "catalyst heating: the engine 'initially runs at higher speed to heat up "
            "TWC', thesis 3.2.1.8); at a given power a higher speed means lower BMEP, "
            "lower efficiency and more exhaust enthalpy and mass flow. 0: no such rule. "
            "ASSUMPTION: 1400 rpm, a usual cold fast-idle speed of a 1.5 L engine")

    # Magnitude scales of each penalty (1 = as parametrised above, 0 = none); the
    # discrepancy workflow fits them when a model lacks a penalty.
    catalyst_heating_scale: float = param(1.0, unit="-", lo=0.0, hi=10.0,
                                          doc="multiplies the catalyst-heating penalty")
    cold_start_scale: float = param(1.0, unit="-", lo=0.0, hi=10.0,
                                    doc="multiplies the cold-start penalty")
    cranking_scale: float = param(1.0, unit="-", lo=0.0, hi=10.0,
                                  doc="multiplies the cranking fuel")
    transient_scale: float = param(1.0, unit="-", lo=0.0, hi=10.0,
                                   doc="multiplies the transient penalty")

    def __post_init__(self):
        if self.cold_start_ref_temp_c >= self.cold_start_threshold_c:
            raise ValueError("cold_start_ref_temp_c must be below cold_start_threshold_c")


class FuelPenalties(NamedTuple):
    catalyst_heating_gps: np.ndarray
    cold_start_gps: np.ndarray
    cranking_g: np.ndarray  # grams in this step (engine started)
    transient_g: np.ndarray  # grams in this step (operating-point change)

    def total_g(self, dt_s: float) -> np.ndarray:
        """All penalty fuel of a step of ``dt_s`` seconds (g)."""
        return ((self.catalyst_heating_gps + self.cold_start_gps) * dt_s
                + self.cranking_g + self.transient_g)


def _penalty_args(p: FuelPenaltyParams):
    # the penalty kernels read the row up to the transient scale; the catalyst-heating
    # speed after it is the engine request's (evgym.vehicles.volt.engine_request_k)
    return tuple(getattr(p, n) for n in PENALTY_ROW[:_CAT_SPEED])


def cold_start_extra(p: FuelPenaltyParams, coolant_c) -> np.ndarray:
    """Extra fuel fraction at coolant temperature (0 at and above the threshold)."""
    return _PENALTY(4, *_penalty_args(p), 0.0, 0.0, 0.0, coolant_c, 0.0, 0.0, 0.0)


def cranking_fuel_g(p: FuelPenaltyParams, coolant_c, start_speed_radps) -> np.ndarray:
    """Fuel of one engine start (g) at coolant temperature and start speed (Fig. 4.16)."""
    return _PENALTY(5, *_penalty_args(p), 0.0, 0.0, 0.0, coolant_c, 0.0, start_speed_radps,
                    0.0)


def fuel_penalties(p: FuelPenaltyParams, engine: EngineParams, base_fuel_gps, on, started,
                   coolant_c, catalyst_c, start_speed_radps=None, d_speed_radps=0.0,
                   d_torque_nm=0.0, low_speed_radps=None) -> FuelPenalties:
    """Penalty fuel of one step (thesis Fig. 3.4), each term separately.

    base_fuel_gps: steady-state map fuel of the step; on: engine running;
    started: engine switched on in this step (a cranking event; no transient
    penalty then); coolant_c / catalyst_c: temperatures at the start of the step;
    start_speed_radps: engine speed reached by a start (defaults to the reference
    start speed); d_speed_radps / d_torque_nm: change of the engine operating
    point since the previous step while running; low_speed_radps: the lower of the
    two speeds of that change (the penalty map's third axis), needed when the
    transient penalty is on and a change is given.
    """
    pa = _penalty_args(p)
    w_start = p.cranking_ref_speed_radps if start_speed_radps is None else start_speed_radps
    on_f = np.asarray(on, dtype=bool).astype(float)
    started_f = np.asarray(started, dtype=bool).astype(float)
    cat, cold, crank = (_PENALTY(k, *pa, base_fuel_gps, on_f, started_f, coolant_c, catalyst_c,
                                 w_start, 0.0) for k in range(3))
    # the map is built only where the penalty is on
    tr = 0.0
    if p.transient_enabled:
        if low_speed_radps is None:
            if np.any(np.asarray(d_speed_radps) != 0.0) or np.any(np.asarray(d_torque_nm)
                                                                   != 0.0):
                raise ValueError("fuel_penalties: low_speed_radps (the lower speed of the "
                                 "operating-point change) is needed for a transient penalty")
            low_speed_radps = engine.idle_speed_radps  # no change: the map gives 0
        tr = transient_penalty_g(engine, d_speed_radps, d_torque_nm, low_speed_radps)
    trans = _PENALTY(3, *pa, 0.0, on_f, started_f, 0.0, 0.0, 0.0, tr)
    shape = np.broadcast_shapes(np.shape(cat), np.shape(trans), np.shape(d_speed_radps),
                                np.shape(d_torque_nm))
    cat, cold, crank, trans = (np.array(np.broadcast_to(x, shape), dtype=float)
                               for x in (cat, cold, crank, trans))
    return FuelPenalties(catalyst_heating_gps=cat, cold_start_gps=cold, cranking_g=crank,
                         transient_g=trans)



# ----------------------------------------------------------------- compiled kernels
#
# Scalar parameters as float64 rows (COOLANT_ROW, CATALYST_ROW, PENALTY_ROW: fields
# and derived values, in order; booleans as 0/1), as the battery's kernels take them.

COOLANT_ROW = ("heat_capacity_j_per_k", "conductance_w_per_k", "heat_fraction", "thermostat_c")
CATALYST_ROW = ("heat_capacity_j_per_k", "natural_convection_w_per_m2k",
                "forced_convection_w_per_m2k", "ref_speed_mps", "ref_temp_c", "speed_exponent",
                "temp_exponent", "exhaust_cp_j_per_kgk", "air_fuel_ratio",
                "upstream_loss_fraction", "area_m2")
PENALTY_ROW = ("catalyst_heating_enabled", "cold_start_enabled", "cranking_enabled",
               "transient_enabled", "catalyst_light_off_c", "catalyst_heating_extra",
               "cold_start_threshold_c", "cold_start_extra_at_ref", "cold_start_ref_temp_c",
               "cold_start_extra_max", "cranking_warm_g", "cranking_warm_ref_c",
               "cranking_per_k", "cranking_min_coolant_c", "cranking_ref_speed_radps",
               "cranking_speed_sensitivity", "catalyst_heating_scale", "cold_start_scale",
               "cranking_scale", "transient_scale", "catalyst_heating_speed_radps")
(_CAT_ON, _COLD_ON, _CRANK_ON, _TRANS_ON, _LIGHT_OFF, _CAT_EXTRA, _COLD_THR, _COLD_REF_EXTRA,
 _COLD_REF_T, _COLD_MAX, _CRANK_G, _CRANK_REF_T, _CRANK_PER_K, _CRANK_MIN_T, _CRANK_REF_W,
 _CRANK_SENS, _CAT_SCALE, _COLD_SCALE, _CRANK_SCALE, _TRANS_SCALE,
 _CAT_SPEED) = range(len(PENALTY_ROW))


def param_row(p, names) -> list:
    """The values of ``names`` of ``p`` (floats, or arrays over a batch)."""
    return [getattr(p, name) for name in names]


@kernel
def lumped_temperature_c_k(temp0_c: float, heat_w: float, conductance_w_per_k: float,
                           heat_capacity_j_per_k: float, ambient_c: float,
                           t_s: float) -> float:
    """Scalar kernel of :func:`lumped_temperature_c`."""
    x = conductance_w_per_k * t_s / heat_capacity_j_per_k
    if x > 1e-12:
        f = -np.expm1(-x) / x
    else:
        f = 1.0 - 0.5 * x
    frac = f * t_s / heat_capacity_j_per_k
    net = heat_w - conductance_w_per_k * (temp0_c - ambient_c)
    return temp0_c + net * frac


@kernel
def coolant_step_k(cr, temp_c: float, fuel_power_w: float, ambient_c: float, dt_s: float):
    """Scalar kernel of :func:`coolant_step`: (heat in W, convection W, radiator W,
    next temperature degC)."""
    c = cr[0]
    k = cr[1]
    q = cr[2] * fmax(fuel_power_w, 0.0)
    t_cap = cr[3]
    excess_j = c * fmax(temp_c - t_cap, 0.0)
    t0 = fmin(temp_c, t_cap)
    t_free = lumped_temperature_c_k(t0, q, k, c, ambient_c, dt_s)
    hold = q - k * (t_cap - ambient_c)
    crosses = t_free > t_cap
    k_safe = fmax(k, 1e-12)
    t_eq = ambient_c + q / k_safe
    ratio = (t_eq - t0) / fmax(t_eq - t_cap, 1e-12) if crosses else 1.0
    if k > 0.0:
        t_star = c / k_safe * np.log(fmax(ratio, 1.0))
    elif crosses:
        t_star = c * (t_cap - t0) / fmax(q, 1e-12)
    else:
        t_star = dt_s
    t_star = clip(t_star, 0.0, dt_s)
    temp = t_cap if crosses else t_free
    heat_in_j = q * dt_s
    radiator_j = (fmax(hold, 0.0) * (dt_s - t_star) if crosses else 0.0) + excess_j
    convection_j = heat_in_j + excess_j - c * (temp - t0) - radiator_j
    return q, convection_j / dt_s, radiator_j / dt_s, temp


@kernel
def exhaust_gas_k(kr, heat_fraction: float, fuel_gps: float, brake_power_w: float,
                  lhv_j_per_kg: float):
    """Scalar kernel of :func:`exhaust_gas` (``kr`` the catalyst row): (enthalpy W,
    mass flow kg/s)."""
    mf = fmax(fuel_gps, 0.0) * 1e-3
    fuel_w = mf * lhv_j_per_kg
    share = 1.0 - heat_fraction - kr[9]
    h = fmax(share * fuel_w - fmax(brake_power_w, 0.0), 0.0)
    return h, mf * (1.0 + kr[8])


@kernel
def catalyst_conductance_w_per_k_k(kr, vehicle_speed_mps: float, ambient_c: float) -> float:
    """Scalar kernel of :func:`catalyst_conductance_w_per_k`."""
    v = np.abs(vehicle_speed_mps)
    t_k = ambient_c + KELVIN_OFFSET
    prop = (t_k / (kr[4] + KELVIN_OFFSET)) ** kr[6]
    h = kr[1] + kr[2] * prop * (v / kr[3]) ** kr[5]
    return h * kr[10]


@kernel
def catalyst_step_k(kr, temp_c: float, enthalpy_w: float, mass_flow_kgps: float,
                    vehicle_speed_mps: float, ambient_c: float, dt_s: float):
    """Scalar kernel of :func:`catalyst_step`: (gas heat W, convection W, conductance
    W/K, next temperature degC)."""
    ka = catalyst_conductance_w_per_k_k(kr, vehicle_speed_mps, ambient_c)
    kg = mass_flow_kgps * kr[7]
    k = kg + ka
    c = kr[0]
    q = enthalpy_w
    t1 = lumped_temperature_c_k(temp_c, q, k, c, ambient_c, dt_s)
    x = k * dt_s / c
    if x > 1e-4:
        hx = (x - 1.0 + np.exp(-x)) / (x * x)
    else:
        hx = 0.5 - x / 6.0 + x * x / 24.0
    mean_dt = (temp_c - ambient_c) + (q - k * (temp_c - ambient_c)) * dt_s / c * hx
    return q - kg * mean_dt, ka * mean_dt, ka, t1


@inline_kernel
def cold_start_extra_k(pr, coolant_c: float) -> float:
    """Scalar kernel of :func:`cold_start_extra`."""
    slope = pr[_COLD_REF_EXTRA] / (pr[_COLD_THR] - pr[_COLD_REF_T])
    extra = clip(slope * (pr[_COLD_THR] - coolant_c), 0.0, pr[_COLD_MAX])
    return extra if coolant_c < pr[_COLD_THR] else 0.0


@inline_kernel
def cranking_fuel_g_k(pr, coolant_c: float, start_speed_radps: float) -> float:
    """Scalar kernel of :func:`cranking_fuel_g`."""
    t = fmax(coolant_c, pr[_CRANK_MIN_T])
    f_t = 1.0 + pr[_CRANK_PER_K] * fmax(pr[_CRANK_REF_T] - t, 0.0)
    w = np.abs(start_speed_radps)
    f_w = fmax(1.0 + pr[_CRANK_SENS] * (w / pr[_CRANK_REF_W] - 1.0), 0.25)
    return pr[_CRANK_G] * f_t * f_w


@kernel
def fuel_penalties_k(pr, base_fuel_gps: float, on: bool, started: bool, coolant_c: float,
                     catalyst_c: float, start_speed_radps: float, transient_map_g: float):
    """Scalar kernel of :func:`fuel_penalties` (``start_speed_radps`` given;
    ``transient_map_g`` the transient map's grams of the step's operating-point change,
    :func:`evgym.physics.engine.transient_penalty_g_k`, used where the engine runs on):
    (catalyst heating g/s, cold start g/s, cranking g, transient g)."""
    base = fmax(base_fuel_gps, 0.0)
    started = started and on
    cat = 0.0
    if pr[_CAT_ON] != 0.0:
        cat = (pr[_CAT_EXTRA] * base if on and catalyst_c < pr[_LIGHT_OFF] else 0.0) + 0.0
    cold = 0.0
    if pr[_COLD_ON] != 0.0:
        cold = (cold_start_extra_k(pr, coolant_c) * base if on else 0.0) + 0.0
    crank = 0.0
    if pr[_CRANK_ON] != 0.0:
        crank = (cranking_fuel_g_k(pr, coolant_c, start_speed_radps) if started else 0.0) + 0.0
    trans = 0.0
    if pr[_TRANS_ON] != 0.0:
        trans = (transient_map_g if on and not started else 0.0) + 0.0
    return (cat * pr[_CAT_SCALE], cold * pr[_COLD_SCALE], crank * pr[_CRANK_SCALE],
            trans * pr[_TRANS_SCALE])


def _lumped_e(temp0_c, heat_w, conductance_w_per_k, heat_capacity_j_per_k, ambient_c, t_s):
    return lumped_temperature_c_k(temp0_c, heat_w, conductance_w_per_k, heat_capacity_j_per_k,
                                  ambient_c, t_s)


def _coolant_e(which, c, k, heat_fraction, thermostat_c, temp_c, fuel_power_w, ambient_c,
               dt_s):
    out = coolant_step_k(np.array((c, k, heat_fraction, thermostat_c)), temp_c, fuel_power_w,
                         ambient_c, dt_s)
    return out[np.int64(which)]


def _exhaust_e(which, upstream_loss_fraction, air_fuel_ratio, heat_fraction, fuel_gps,
               brake_power_w, lhv_j_per_kg):
    kr = np.zeros(len(CATALYST_ROW))
    kr[8], kr[9] = air_fuel_ratio, upstream_loss_fraction
    out = exhaust_gas_k(kr, heat_fraction, fuel_gps, brake_power_w, lhv_j_per_kg)
    return out[np.int64(which)]


def _catalyst_e(which, c, nat, forced, ref_speed, ref_temp, speed_exp, temp_exp, cp, afr,
                upstream, area, temp_c, enthalpy_w, mass_flow_kgps, vehicle_speed_mps,
                ambient_c, dt_s):
    kr = np.array((c, nat, forced, ref_speed, ref_temp, speed_exp, temp_exp, cp, afr,
                   upstream, area))
    if which == 4.0:
        return catalyst_conductance_w_per_k_k(kr, vehicle_speed_mps, ambient_c)
    out = catalyst_step_k(kr, temp_c, enthalpy_w, mass_flow_kgps, vehicle_speed_mps,
                          ambient_c, dt_s)
    return out[np.int64(which)]


def _penalty_e(which, p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11, p12, p13, p14, p15,
               p16, p17, p18, p19, base_fuel_gps, on, started, coolant_c, catalyst_c,
               start_speed_radps, transient_g):
    pr = np.array((p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11, p12, p13, p14, p15, p16,
                   p17, p18, p19))
    if which == 4.0:
        return cold_start_extra_k(pr, coolant_c)
    if which == 5.0:
        return cranking_fuel_g_k(pr, coolant_c, start_speed_radps)
    out = fuel_penalties_k(pr, base_fuel_gps, on != 0.0, started != 0.0, coolant_c,
                           catalyst_c, start_speed_radps, transient_g)
    return out[np.int64(which)]


_LUMPED = broadcast_kernel(_lumped_e, 6)
_COOLANT = broadcast_kernel(_coolant_e, 9)
_EXHAUST = broadcast_kernel(_exhaust_e, 7)
_CATALYST = broadcast_kernel(_catalyst_e, 18)
_PENALTY = broadcast_kernel(_penalty_e, 28)

__all__ = [
    "CatalystParams", "CatalystResult", "CatalystState", "CoolantParams", "CoolantResult",
    "CoolantState", "ExhaustGas", "FuelPenalties", "FuelPenaltyParams",
    "catalyst_conductance_w_per_k", "catalyst_equilibrium_c", "catalyst_step",
    "cold_start_extra", "coolant_step", "cranking_fuel_g", "exhaust_gas", "fuel_penalties",
    "lumped_temperature_c",
]
