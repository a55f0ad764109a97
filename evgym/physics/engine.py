"""Spark-ignition engine (Chevrolet Volt Gen II 1.5 L I-4 DI): WOT envelope, a
physically synthesized fuel map, the optimal operating line, lumped rotational
dynamics and a transient fuel-penalty map from a mean-value engine model.

Published data (volt_gen2_energy_thesis Table 3.7 and Appendix A.2, GM spec
sheet): 4 cylinders, 1490 cm^3, bore x stroke 74 x 86.6 mm, compression 12.5:1,
140 N*m @ 4300 rpm, 75 kW @ 5600 rpm, maximum engine speed 5600 rpm, direct
injection, intake and exhaust cam phasing, cooled EGR. GM's measured BSFC map
and regression coefficients are not published, so everything below them is
synthesized and every such number is marked ASSUMPTION beside its value.

Fuel map (Willans form, Guzzella & Sciarretta, *Vehicle Propulsion Systems*,
ch. 4 "affine" engine model). With c_m = 2 S N the mean piston speed
(S stroke, N in rev/s), p_mf = 4 pi mdot_f H_l / (V_d w) the fuel mean effective
pressure and p_me = 4 pi T / V_d the brake mean effective pressure:

    p_me = e(c_m, p_mf) p_mf - fmep(c_m) - pmep(c_m, p_mf)
    e    = e00 + e01 c_m + e02 c_m^2 + (e10 + e11 c_m) p_mf     indicated efficiency
    fmep = a + b c_m + c c_m^2                                  Chen-Flynn friction
    pmep = pmep0 (1 - p_mf / p_mf,wot(c_m))                     throttling loss

- e(c_m) peaks at mid speed: heat loss per cycle rises at low speed, combustion
  duration in crank angle at high speed; e10 < 0 is the knock-limited spark
  retard of a 12.5:1 engine on regular fuel at high load, weaker at high speed
  (e11 > 0) where end gas has less time to auto-ignite.
- pmep: pumping work ~ (p_amb - p_man) and p_man ~ charge ~ p_mf at lambda = 1,
  so it falls linearly from pmep0 (closed throttle) to zero at wide-open
  throttle, where p_mf,wot(c_m) solves the model with the WOT torque.

p_me is quadratic in p_mf, so both directions are explicit: fuel from torque
(the stable root of the quadratic, as the battery current is solved) and torque
from fuel (used by the mean-value model). Fuel is zero when the engine is off and
when the requested torque is at or below the motoring (fuel cut-off) torque.

Optimal operating line: for each power on a grid, the speed of minimum fuel rate
within the WOT envelope on a fine speed grid (computed once per parameter set and
cached); ``ool_point`` interpolates speed over power and returns T = P / w.

Rotational dynamics (thesis eq. 3.7): J dw/dt = T_br - T_L with constant inertia.

Transient fuel penalty (thesis section 4.2): a mean-value engine model (MVEM,
thesis eqs. 3.1-3.7 and Fig. 3.3) is simulated for changes in torque request and
engine speed; the penalty of a change is the fuel burnt beyond the steady-state
fuel for the brake torque actually delivered,

    m_pen = integral of [ mdot_f(t) - mdot_f,ss(T_delivered(t), w(t)) ] dt   >= 0,

which arises where the air path overshoots the request and the ECU holds the
torque down by retarding the spark (fuel follows air at lambda = 1 but the
retarded combustion converts it less efficiently). The map's entries are linear
ramps over ``map_ramp_time_s`` (1 s, the simulation step: a 1 Hz run's operating
points are samples of a continuous path), from steady state, then held for
``sim_duration_s``; ``simulate_transient`` with ramp time 0 is the thesis's step.
Entries are averaged over several start torques per (delta torque, delta speed,
lower speed of the change), like the thesis's "average fuel penalty map"
(Fig. 4.12); the lower speed is an axis because the fuel of a surplus burnt at
retarded spark grows with speed (a 1 s ramp 40 -> 65 N*m costs 0.022 g at 1000 rpm,
0.049 g at 3000 rpm). ``transient_penalty_g`` interpolates it. ``simulate_trajectory``
runs the same MVEM continuously along a sampled trajectory (ramps between the
samples), the check of the map (``benchmarks/transient_check.py``). The rigid-body
kinetic energy J (w1^2 - w0^2) / 2 is not in the penalty: the drive unit books it
through J dw/dt (``inertia_torque_nm``), so nothing is counted twice. MVEM pieces:

- throttle: mdot_at = C_D A_T p0 / sqrt(R T0) Psi(p_m / p0), Psi the
  compressible-flow function, choked below the critical pressure ratio (0.528)
  (thesis eqs. 3.1-3.2; written here in the standard form of Heywood, *Internal
  Combustion Engine Fundamentals*, App. C, with p_r^(1/gamma) where the thesis
  prints p_r; this is the form that is continuous at the critical ratio),
  regularized linearly for p_r > 0.98 (Guzzella & Onder, *Introduction to
  Modeling and Control of IC Engine Systems*, sec. 2.3);
- manifold filling: dp_m/dt = R T_m / V_m (mdot_at - mdot_ac) (eq. 3.3, no EGR:
  GM's EGR map is not published), speed-density mdot_ac = eta_vol rho_m V_d N / 2
  (eq. 3.4) with eta_vol = ev0 + ev1 w + ev3 w^3 + evp p_m (eq. 3.5 form);
- torque from in-cylinder air (eq. 3.6): fuel = air / AFR_stoich, torque at best
  spark from the fuel map's inverse; the spark path may retard down to
  ``spark_efficiency_min`` of the indicated torque;
- ECU (Fig. 3.3): feed-forward throttle from the steady-state inverse (the
  "3-D throttle map") of the torque set-point T_req + Kp e + Ki int(e), e the
  error between request and air-path torque; anti-windup at the throttle stops;
  first-order electronic throttle actuator;
- speed: the drive unit (MGA speed control) moves the speed to its new target as
  a first-order response, so the load torque is whatever eq. 3.7 then needs;
- torque reserve (ECU strategy of torque-structured ECUs): the air path aims at
  T_req + R and the spark path removes R, so that fast corrections stay possible
  while the air path settles; R decays with tau_r and grows, per integration step
  h, by r max(|dT_req| - a_thr h, 0): only the part of a request change faster
  than the rate a_thr (``torque_reserve_rate_threshold_nm_per_s``, 20 N*m/s) builds
  it. Slower rises the air path follows within a tau_man of lag (a few N*m, which
  the Volt's motors cover); a step of |dT| gets r (|dT| - a_thr h) ~ r |dT| as before.
  Its fuel is burnt at retarded spark and is most of a step's penalty.

Where the penalty comes from, and what is assumed: with the reserve off
(``torque_reserve_per_nm = 0``) the model still has a penalty, because an integral
controller on top of an exact feed-forward repays the torque deficit of the
manifold lag with an equal air surplus, which the spark path must burn off; that
part is ~0.007 g for the 50 -> 60 N*m step at 1000 rpm. The thesis reports
0.054 g for that step (section 4.2) without publishing its ECU. The reserve
(r = 0.5, tau_r = 1 s, ASSUMPTION) was chosen so that this step lands near the
published value (0.037 g); all other MVEM numbers are physical assumptions, not
fitted. A 1 Hz simulation applies the map to the change between consecutive steps.

How well a per-step map can do (``benchmarks/transient_check.py``, the rule-based
supervisor's UDDS CS cold run): summed over the run's changes the map gives 4.65 g,
the MVEM of each change alone from steady state at the run's own points 4.51 g,
and the MVEM along the whole trajectory 4.21 g (map / MVEM 1.11; HWFET 1.22, US06
1.13; 2026-12-24; on the supervisor before issue 24's charge-sustaining rules,
UDDS gave 1.84 / 1.81 / 1.45 g, 1.26). The reserve part adds up (it is
linear in the fast part of the request); the integrator part does not (reserve
off: changes alone 1.17 g, trajectory 0.80 g): it repays a ramp's lag when the
ramp stops, so its cost follows the changes of the request's slope, in a linear
picture half their total variation, not the changes themselves. The map is exact
for changes that settle before the next one (test: 0.99) and for a zig-zag,
charges a ramp that goes on over n steps n times instead of once (five steps:
MVEM 0.24 x the map sum), and independent wobbles about sqrt 2 times. Charging
the slope change instead needs the torque two steps back, a state the Volt's
step does not carry.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from evgym.config import param
from evgym.physics.compiled import clip, fmax, fmin, inline_kernel, interp, kernel
from evgym.physics.disk_cache import cached_arrays
from evgym.physics.road_load import KELVIN_OFFSET

RPM_TO_RADPS = 2.0 * np.pi / 60.0
GASOLINE_LHV_J_PER_KG = 42.6e6
"""Lower heating value of US pump gasoline (ASSUMPTION within the published range:
Heywood, Internal Combustion Engine Fundamentals, App. D lists 42-44 MJ/kg for
gasolines; ethanol-blended E10 pump fuel sits at the low end)."""
AIR_GAS_CONSTANT_J_PER_KGK = 287.0
AIR_GAMMA = 1.4
_BAR = 1.0e5


def _rpm(x: float) -> float:
    return x * RPM_TO_RADPS


# WOT torque curve synthesized from the two published rated points (ASSUMPTION on
# the shape): below the torque peak T = 140 (1 - 0.35 ((4300 - n) / 3500)^2), the
# shape of a naturally aspirated engine whose volumetric efficiency peaks at the
# tuned speed (BMEP 7.7 bar at 800 rpm, 11.8 bar at the peak); above it
# T = 140 - 12.108 ((n - 4300) / 1300)^2, a zero-slope peak at 4300 rpm that ends at
# 75 kW / 5600 rpm = 127.89 N*m with power still rising, so the peak power is the
# rated 75 kW at the published maximum speed.
_WOT_RPM = (800.0, 1000.0, 1250.0, 1500.0, 2000.0, 2500.0, 3000.0, 3500.0, 4000.0,
            4300.0, 4600.0, 5000.0, 5300.0, 5600.0)
_WOT_NM = (91.0, 96.44, 102.79, 108.64, 118.84, 127.04, 133.24, 137.44, 139.64,
           140.0, 139.36, 136.49, 132.84, 127.892)


@dataclass(frozen=True, kw_only=True)
class EngineDynamicsParams:
    """Mean-value engine model used to build the transient fuel-penalty map.

    GM's intake, volumetric-efficiency and ECU data are not published: every value
    here is an ASSUMPTION for a 1.5 L naturally aspirated DI engine, stated beside it.
    """

    manifold_volume_m3: float = param(
        2.0e-3, unit="m^3", lo=1e-4, hi=0.02,
        doc="intake plenum + runners; ASSUMPTION ~1.3 x displacement, usual 1-2 x")
    manifold_temp_c: float = param(
        30.0, unit="degC", lo=-40.0, hi=120.0,
        doc="intake manifold air temperature; ASSUMPTION warm engine, 25 degC ambient")
    ambient_pressure_pa: float = param(101325.0, unit="Pa", lo=5e4, hi=1.1e5,
                                       doc="upstream throttle pressure (sea level)")
    ambient_temp_c: float = param(25.0, unit="degC", lo=-40.0, hi=60.0,
                                  doc="upstream throttle temperature")
    throttle_cda_max_m2: float = param(
        1.2e-3, unit="m^2", lo=1e-5, hi=0.01,
        doc="C_D A_T at full opening; ASSUMPTION 45 mm bore x C_D 0.75")
    throttle_time_constant_s: float = param(
        0.03, unit="s", lo=0.001, hi=1.0,
        doc="electronic throttle actuator lag; ASSUMPTION, ETC bodies 20-50 ms")
    vol_eff_0: float = param(
        0.72, unit="-", lo=0.0, hi=1.5,
        doc="eta_vol regression constant (eq. 3.5); ASSUMPTION: eta_vol 0.89 at "
            "1000 rpm WOT rising to ~1.08 at 4300-5000 rpm (tuned runners, DI charge "
            "cooling), so that the fuel map's WOT air is reached at p_man <= 0.96 p_amb")
    vol_eff_speed_per_radps: float = param(
        8.0e-4, unit="1/(rad/s)", lo=-1e-2, hi=1e-2,
        doc="eta_vol linear speed term (eq. 3.5); ASSUMPTION")
    vol_eff_speed3_per_radps3: float = param(
        -1.055e-9, unit="1/(rad/s)^3", lo=-1e-6, hi=1e-6,
        doc="eta_vol cubic speed term (eq. 3.5); ASSUMPTION = -ev1 / (3 w_pk^2), "
            "speed-term peak at 4800 rpm")
    vol_eff_pressure_per_pa: float = param(
        1.0e-6, unit="1/Pa", lo=-1e-5, hi=1e-5,
        doc="eta_vol manifold-pressure term (eq. 3.5): less residual gas at high "
            "p_man; ASSUMPTION +0.1 per bar")
    stoich_afr: float = param(14.7, unit="-", lo=5.0, hi=20.0,
                              doc="stoichiometric air/fuel ratio of gasoline (Heywood)")
    ecu_kp: float = param(0.5, unit="-", lo=0.0, hi=20.0,
                          doc="ECU torque PI proportional gain (on the set-point); ASSUMPTION")
    ecu_ki_per_s: float = param(4.0, unit="1/s", lo=0.0, hi=200.0,
                                doc="ECU torque PI integral gain; ASSUMPTION")
    torque_reserve_per_nm: float = param(
        0.5, unit="-", lo=0.0, hi=5.0,
        doc="transient torque reserve right after a request change, per N*m of change; "
            "ASSUMPTION (see module doc)")
    torque_reserve_time_constant_s: float = param(
        1.0, unit="s", lo=0.01, hi=10.0,
        doc="decay time constant of the transient torque reserve; ASSUMPTION")
    torque_reserve_rate_threshold_nm_per_s: float = param(
        20.0, unit="N*m/s", lo=0.0, hi=1e4,
        doc="request rise rate up to which no reserve is built: only the part of a "
            "request change faster than this rate adds to the reserve; ASSUMPTION: the "
            "air path follows a ramp of rate a with a lag of a tau_man (manifold filling "
            "0.06-0.18 s at 3000-1000 rpm + 0.03 s throttle), so at 20 N*m/s it trails by "
            "<= ~4 N*m, which the Volt's motors cover; faster rises get the reserve")
    spark_efficiency_min: float = param(
        0.7, unit="-", lo=0.1, hi=1.0,
        doc="lowest torque ratio reachable by spark retard; ASSUMPTION (combustion "
            "stability limits retard to ~30 % torque reduction)")
    speed_time_constant_s: float = param(
        0.3, unit="s", lo=0.01, hi=5.0,
        doc="first-order time constant of the drive unit's engine-speed control; "
            "ASSUMPTION")
    sim_step_s: float = param(0.002, unit="s", lo=1e-4, hi=0.02,
                              doc="MVEM integration step")
    sim_duration_s: float = param(3.0, unit="s", lo=0.5, hi=20.0,
                                  doc="simulated time after each step (settled by then)")
    map_ramp_time_s: float = param(
        1.0, unit="s", lo=0.0, hi=10.0,
        doc="each map entry moves the operating point as a linear ramp over this time "
            "(0: a step); ASSUMPTION = the 1 Hz simulation step: its operating points "
            "are samples of a continuous path, not steps")
    map_d_torque_nm: tuple[float, ...] = param(
        (0.0, 5.0, 10.0, 20.0, 40.0, 70.0, 100.0), unit="N*m", lo=0.0, hi=500.0,
        doc="|delta torque| breakpoints of the penalty map (mirrored for decreases)")
    map_d_speed_radps: tuple[float, ...] = param(
        tuple(_rpm(x) for x in (0.0, 250.0, 500.0, 1000.0, 2000.0, 3000.0, 4000.0)),
        unit="rad/s", lo=0.0, hi=1000.0,
        doc="|delta speed| breakpoints of the penalty map (mirrored for decreases)")
    map_speed_radps: tuple[float, ...] = param(
        tuple(_rpm(x) for x in (1000.0, 1500.0, 2000.0, 3000.0, 4500.0)),
        unit="rad/s", lo=0.0, hi=2000.0,
        doc="breakpoints of the map's third axis, the lower speed of a change: the "
            "fuel of a torque surplus burnt at retarded spark grows with speed (the "
            "+25 N*m ramp costs 2.2x more at 3000 rpm than at 1000 rpm)")
    map_min_torque_nm: float = param(10.0, unit="N*m", lo=0.0, hi=500.0,
                                     doc="lowest start/end torque of the map's steps")
    map_wot_fraction: float = param(0.9, unit="-", lo=0.1, hi=1.0,
                                    doc="highest start/end torque as a fraction of WOT")
    map_starts_per_axis: int = param(3, unit="-", lo=1, hi=10,
                                     doc="start torques averaged per cell")

    def __post_init__(self):
        for name in ("map_d_torque_nm", "map_d_speed_radps", "map_speed_radps"):
            # tuples keep the params hashable (the penalty map is cached per params)
            object.__setattr__(self, name, tuple(float(x) for x in getattr(self, name)))
        for name in ("map_d_torque_nm", "map_d_speed_radps"):
            g = np.asarray(getattr(self, name))
            if g.size < 2 or g[0] != 0.0 or np.any(np.diff(g) <= 0):
                raise ValueError(f"{name} must start at 0 and increase strictly (>= 2 values)")
        g = np.asarray(self.map_speed_radps)
        if g.size < 2 or g[0] <= 0.0 or np.any(np.diff(g) <= 0):
            raise ValueError("map_speed_radps must be positive and increase strictly "
                             "(>= 2 values)")

    @property
    def manifold_temp_k(self) -> float:
        return self.manifold_temp_c + KELVIN_OFFSET

    @property
    def ambient_temp_k(self) -> float:
        return self.ambient_temp_c + KELVIN_OFFSET


@dataclass(frozen=True, kw_only=True)
class EngineParams:
    """Ratings, friction and fuel-map coefficients of a spark-ignition engine."""

    displacement_m3: float = param(1.490e-3, unit="m^3", lo=1e-4, hi=0.02,
                                   doc="swept volume (thesis Table 3.7: 1490 cc)")
    stroke_m: float = param(0.0866, unit="m", lo=0.02, hi=0.3,
                            doc="piston stroke (thesis Table 3.7: 86.6 mm)")
    compression_ratio: float = param(12.5, unit="-", lo=5.0, hi=20.0,
                                     doc="thesis Table 3.7 (informative; in e00)")
    wot_speed_radps: tuple[float, ...] = param(
        tuple(_rpm(x) for x in _WOT_RPM), unit="rad/s", lo=0.0, hi=2000.0,
        doc="speed breakpoints of the WOT torque curve")
    wot_torque_nm: tuple[float, ...] = param(
        _WOT_NM, unit="N*m", lo=0.0, hi=2000.0,
        doc="WOT brake torque at wot_speed_radps; ASSUMPTION on the shape through "
            "the published 140 N*m @ 4300 rpm and 75 kW @ 5600 rpm (see module)")
    idle_speed_radps: float = param(
        _rpm(1000.0), unit="rad/s", lo=10.0, hi=500.0,
        doc="idle = lowest running speed, also the low end of the optimal line; "
            "ASSUMPTION (thesis: cranking ends at 600-700 rpm; the drive-unit config "
            "uses 1000 rpm as the engine's lowest speed)")
    max_speed_radps: float = param(
        _rpm(5600.0), unit="rad/s", lo=50.0, hi=2000.0,
        doc="maximum engine speed (thesis App. A.2 GM spec sheet: 5600 rpm)")
    inertia_kgm2: float = param(
        0.15, unit="kg*m^2", lo=0.0, hi=5.0,
        doc="lumped crank train + damper inertia J_eff (thesis eq. 3.7; GM's number "
            "is not published); ASSUMPTION, 1.5 L I-4 without flywheel 0.1-0.2")
    fuel_lhv_j_per_kg: float = param(GASOLINE_LHV_J_PER_KG, unit="J/kg", lo=1e7, hi=1.5e8,
                                     doc="lower heating value of the fuel")
    # Chen-Flynn style mechanical friction, fmep = a + b c_m + c c_m^2 (ASSUMPTION:
    # a modern low-friction 1.5 L I-4, about 70 % of Heywood's eq. 13.15 1980s
    # SI-engine fmep: 0.46 bar at 800 rpm, 0.75 bar at 2500 rpm, 1.47 bar at 5600 rpm).
    fmep_a_pa: float = param(0.35e5, unit="Pa", lo=0.0, hi=5e5, doc="friction MEP constant")
    fmep_b_pa_per_mps: float = param(0.045e5, unit="Pa/(m/s)", lo=0.0, hi=1e5,
                                     doc="friction MEP term in mean piston speed")
    fmep_c_pa_per_mps2: float = param(0.0015e5, unit="Pa/(m/s)^2", lo=0.0, hi=1e4,
                                      doc="friction MEP term in mean piston speed squared")
    pmep0_pa: float = param(
        0.6e5, unit="Pa", lo=0.0, hi=1e5,
        doc="pumping MEP at closed throttle (zero fuel), falling linearly to 0 at WOT; "
            "ASSUMPTION ~0.9 bar throttled, reduced by intake cam phasing (late IVC)")
    # Indicated efficiency e = e00 + e01 c_m + e02 c_m^2 + (e10 + e11 c_m) p_mf.
    # ASSUMPTION: the fuel-air-cycle efficiency of 12.5:1 is ~0.47; real combustion,
    # heat transfer and blow-by leave ~0.40 at best (DI, Atkinson-capable cam
    # phasing). The four coefficients are a least-squares fit to BSFC targets typical
    # of published maps of this engine class (ASSUMPTION, g/kWh at rpm / N*m):
    # 234 @ 2500/95, 240 @ 2500/WOT, 268 @ 2500/47, 245 @ 1500/81, 258 @ 1000/WOT,
    # 237 @ 2000/90, 237 @ 3000/110, 241 @ 3500/100, 245 @ 4300/100, 250 @ 4300/WOT,
    # 270 @ 5600/WOT; result: best 237 g/kWh near 2900 rpm, 9.6 bar BMEP (~85 % of
    # WOT), indicated efficiency 0.40 there.
    e00: float = param(0.3599, unit="-", lo=0.0, hi=0.7, doc="indicated efficiency constant")
    e01_s_per_m: float = param(0.01657, unit="s/m", lo=-0.1, hi=0.1,
                               doc="indicated efficiency term in c_m")
    e02_s2_per_m2: float = param(-7.866e-4, unit="s^2/m^2", lo=-0.01, hi=0.01,
                                 doc="indicated efficiency term in c_m^2 (peak near 10.5 m/s)")
    e10_per_pa: float = param(-1.975e-8, unit="1/Pa", lo=-1e-6, hi=0.0,
                              doc="knock-limited efficiency loss per fuel MEP (at c_m = 0)")
    e11_s_per_m_pa: float = param(0.0, unit="s/(m*Pa)", lo=-1e-7, hi=1e-7,
                                  doc="speed dependence of the high-load loss (0: none fitted)")
    dynamics: EngineDynamicsParams = param(
        default_factory=EngineDynamicsParams, unit="-",
        doc="mean-value model for the transient fuel penalty")

    def __post_init__(self):
        for name in ("wot_speed_radps", "wot_torque_nm"):
            object.__setattr__(self, name, tuple(float(x) for x in getattr(self, name)))
        w, t = np.asarray(self.wot_speed_radps), np.asarray(self.wot_torque_nm)
        if w.size != t.size or w.size < 2:
            raise ValueError("wot_speed_radps and wot_torque_nm must have the same length (>= 2)")
        if np.any(np.diff(w) <= 0):
            raise ValueError("wot_speed_radps must be strictly increasing")
        if not self.idle_speed_radps < self.max_speed_radps:
            raise ValueError("idle_speed_radps must be below max_speed_radps")
        if self.max_speed_radps > w[-1] + 1e-9:
            raise ValueError("wot_speed_radps must reach max_speed_radps")
        d = self.dynamics
        if d.map_wot_fraction * float(t.max()) <= d.map_min_torque_nm:
            raise ValueError(
                f"wot_torque_nm peaks at {float(t.max()):g} N*m: x dynamics.map_wot_fraction "
                f"({d.map_wot_fraction:g}) it must exceed dynamics.map_min_torque_nm "
                f"({d.map_min_torque_nm:g} N*m), or the transient penalty map has no cells")

    @property
    def torque_per_mep_m3(self) -> float:
        """T = mep * V_d / (4 pi) for a four-stroke engine."""
        return self.displacement_m3 / (4.0 * np.pi)

    @property
    def rated_power_w(self) -> float:
        w = np.linspace(self.idle_speed_radps, self.max_speed_radps, 2001)
        return float(np.max(max_torque_nm(self, w) * w))


class OperatingLine(NamedTuple):
    power_w: np.ndarray
    speed_radps: np.ndarray
    torque_nm: np.ndarray
    fuel_gps: np.ndarray


class TransientPenaltyMap(NamedTuple):
    d_torque_nm: np.ndarray  # signed breakpoints
    d_speed_radps: np.ndarray  # signed breakpoints
    speed_radps: np.ndarray  # breakpoints of the lower speed of the change
    penalty_g: np.ndarray  # [len(speed), len(d_torque), len(d_speed)], grams per change


class TransientResult(NamedTuple):
    penalty_g: np.ndarray  # extra fuel vs steady state for the delivered torque
    fuel_g: np.ndarray  # fuel burnt over the simulated window
    torque_error_nm_s: np.ndarray  # integral of |T_req - T_delivered|


class TrajectoryResult(NamedTuple):
    excess_g: np.ndarray  # extra fuel vs steady state for the delivered torque
    fuel_g: np.ndarray  # fuel burnt along the trajectory (and its settle tail)
    torque_error_nm_s: np.ndarray  # integral of |T_req - T_delivered|
    interval_excess_g: np.ndarray  # excess per sample interval, same shape as the input


# --------------------------------------------------------------------------- envelope


def max_torque_nm(p: EngineParams, speed_radps) -> np.ndarray:
    """WOT brake torque; held at the first breakpoint below it, zero above max speed."""
    return _engine_apply(0, p, speed_radps)[0]


def mean_piston_speed_mps(p: EngineParams, speed_radps) -> np.ndarray:
    """c_m = 2 S N = S w / pi."""
    return p.stroke_m * np.abs(np.asarray(speed_radps, dtype=float)) / np.pi


def friction_torque_nm(p: EngineParams, speed_radps) -> np.ndarray:
    """Mechanical friction torque (Chen-Flynn fmep), >= 0."""
    cm = mean_piston_speed_mps(p, speed_radps)
    fmep = p.fmep_a_pa + p.fmep_b_pa_per_mps * cm + p.fmep_c_pa_per_mps2 * cm * cm
    return fmep * p.torque_per_mep_m3


def motoring_torque_nm(p: EngineParams, speed_radps) -> np.ndarray:
    """Drag torque of the unfuelled engine at closed throttle (friction + pumping), >= 0."""
    return _engine_apply(1, p, speed_radps)[0]


def clip_torque_nm(p: EngineParams, speed_radps, torque_nm) -> np.ndarray:
    """Torque clipped to [-motoring torque, WOT torque] at ``speed_radps``."""
    t = np.asarray(torque_nm, dtype=float)
    return np.clip(t, -motoring_torque_nm(p, speed_radps), max_torque_nm(p, speed_radps))


# --------------------------------------------------------------------------- fuel map


def _willans(p: EngineParams, speed_radps):
    """Coefficients of p_me = A p_mf + B p_mf^2 - C at each speed (all in Pa)."""
    return _engine_apply(2, p, speed_radps)


def fuel_mep_pa(p: EngineParams, speed_radps, torque_nm) -> np.ndarray:
    """Fuel mean effective pressure p_mf for brake torque ``torque_nm`` (>= 0)."""
    return _engine_apply(3, p, speed_radps, torque_nm)[0]


def torque_from_fuel_nm(p: EngineParams, speed_radps, fuel_gps) -> np.ndarray:
    """Brake torque at best spark produced by ``fuel_gps`` at ``speed_radps`` (inverse map).

    Zero fuel gives minus the motoring torque; zero speed gives zero fuel MEP.
    """
    w = np.abs(np.asarray(speed_radps, dtype=float))
    mf = np.maximum(np.asarray(fuel_gps, dtype=float), 0.0) * 1e-3
    q = 4.0 * np.pi * mf * p.fuel_lhv_j_per_kg / (p.displacement_m3 * np.maximum(w, 1e-6))
    a, b, c = _willans(p, w)
    q = np.minimum(q, a / np.maximum(-2.0 * b, 1e-30))  # vertex of the parabola
    return (a * q + b * q * q - c) * p.torque_per_mep_m3


def fuel_rate_gps(p: EngineParams, speed_radps, torque_nm, on=True) -> np.ndarray:
    """Steady-state fuel rate (g/s) at (speed, brake torque); 0 where ``on`` is False.

    Torque is clipped to the envelope (WOT above, fuel cut-off below), speed to
    [0, max speed].
    """
    return _engine_apply(4, p, speed_radps, torque_nm, np.asarray(on, dtype=bool))[0]


def fuel_power_w(p: EngineParams, fuel_gps) -> np.ndarray:
    """Chemical power of a fuel flow, mdot_f * LHV."""
    return np.asarray(fuel_gps, dtype=float) * 1e-3 * p.fuel_lhv_j_per_kg


def idle_fuel_rate_gps(p: EngineParams) -> float:
    """Fuel rate at idle speed and zero brake torque."""
    return float(fuel_rate_gps(p, p.idle_speed_radps, 0.0))


def brake_efficiency(p: EngineParams, speed_radps, torque_nm) -> np.ndarray:
    """Brake power / fuel power (0 where no positive power)."""
    w = np.asarray(speed_radps, dtype=float)
    t = np.asarray(torque_nm, dtype=float)
    fuel_w = fuel_power_w(p, fuel_rate_gps(p, w, t))
    pb = t * w
    return np.where((pb > 0) & (fuel_w > 0), pb / np.maximum(fuel_w, 1e-12), 0.0)


def bsfc_g_per_kwh(p: EngineParams, speed_radps, torque_nm) -> np.ndarray:
    """Brake-specific fuel consumption (g/kWh); inf where brake power <= 0."""
    w = np.asarray(speed_radps, dtype=float)
    t = np.asarray(torque_nm, dtype=float)
    pb = t * w
    f = fuel_rate_gps(p, w, t)
    return np.where(pb > 1e-9, f * 3.6e6 / np.where(pb > 1e-9, pb, 1.0), np.inf)


def bsfc_map(p: EngineParams, n_speed: int = 60, n_torque: int = 50):
    """Grid (speed_radps, torque_nm, bsfc g/kWh) over the envelope, NaN above WOT (plots)."""
    w = np.linspace(p.idle_speed_radps, p.max_speed_radps, n_speed)
    t = np.linspace(max(p.wot_torque_nm) / n_torque, max(p.wot_torque_nm), n_torque)
    ww, tt = np.meshgrid(w, t)
    b = bsfc_g_per_kwh(p, ww, tt)
    return ww, tt, np.where(tt <= max_torque_nm(p, ww) + 1e-9, b, np.nan)


# --------------------------------------------------------------- optimal operating line


def _readonly(*arrays):
    for a in arrays:
        a.flags.writeable = False
    return arrays


@functools.lru_cache(maxsize=32)
def _ool_cached(p: EngineParams, n: int, n_speed: int) -> OperatingLine:
    w = np.linspace(p.idle_speed_radps, p.max_speed_radps, n_speed)
    p_max = float(np.max(max_torque_nm(p, w) * w))
    power = np.linspace(0.0, p_max, n)
    tt = power[:, None] / w[None, :]
    feasible = tt <= max_torque_nm(p, w)[None, :] * (1.0 + 1e-12)
    fuel = np.where(feasible, fuel_rate_gps(p, w[None, :], tt), np.inf)
    j = np.argmin(fuel, axis=1)
    speed = w[j]
    torque = power / speed
    f = fuel[np.arange(n), j]
    return OperatingLine(*_readonly(power, speed, torque, f))


def optimal_operating_line(p: EngineParams, n: int = 151, n_speed: int = 800) -> OperatingLine:
    """Minimum-fuel (speed, torque) for ``n`` powers from 0 to rated power.

    Brute force over ``n_speed`` speeds from idle to max speed within the WOT
    envelope; computed once per (params, n, n_speed) and cached (arrays read-only).
    """
    return _ool_cached(p, int(n), int(n_speed))


def ool_point(p: EngineParams, power_w, n: int = 151, n_speed: int = 800):
    """(speed_radps, torque_nm) on the optimal operating line for ``power_w`` (batched).

    Power is clipped to [0, rated power]; speed is interpolated over power and the
    torque is P / w, clipped to the WOT torque at that speed.
    """
    line = optimal_operating_line(p, n, n_speed)
    w, t, _ = _engine_apply(5, p, power_w, tables=(line.power_w, line.speed_radps, _NO_TABLE))
    return w, t


# ----------------------------------------------------------------- rotational dynamics


def engine_speed_step(p: EngineParams, speed_radps, engine_torque_nm, load_torque_nm,
                      dt_s: float) -> np.ndarray:
    """Speed after ``dt_s`` with constant torques: J dw/dt = T_engine - T_load (eq. 3.7).

    Clipped to [0, max speed]; with zero inertia the speed is unchanged.
    """
    w = np.asarray(speed_radps, dtype=float)
    net = np.asarray(engine_torque_nm, dtype=float) - np.asarray(load_torque_nm, dtype=float)
    if p.inertia_kgm2 <= 0.0:
        return np.broadcast_to(w, np.broadcast(w, net).shape).copy()
    return np.clip(w + dt_s * net / p.inertia_kgm2, 0.0, p.max_speed_radps)


def inertia_torque_nm(p: EngineParams, speed_prev_radps, speed_next_radps,
                      dt_s: float) -> np.ndarray:
    """J (w_next - w_prev) / dt: the torque that changes the engine's speed over a step.

    Times the mean speed and dt it equals the change of J w^2 / 2 exactly.
    """
    w0 = np.asarray(speed_prev_radps, dtype=float)
    w1 = np.asarray(speed_next_radps, dtype=float)
    return p.inertia_kgm2 * (w1 - w0) / dt_s


# --------------------------------------------------------- mean-value engine model


def _flow_function(pr):
    """Psi(p_r) of the isentropic throttle flow, choked below the critical ratio."""
    g = AIR_GAMMA
    pr_crit = (2.0 / (g + 1.0)) ** (g / (g - 1.0))
    pr_lin = 0.98

    def psi(x):
        x = np.clip(x, pr_crit, 1.0)
        return np.sqrt(np.maximum(2.0 * g / (g - 1.0)
                                  * (x ** (2.0 / g) - x ** ((g + 1.0) / g)), 0.0))

    pr = np.asarray(pr, dtype=float)
    psi_lin = psi(pr_lin) * (1.0 - pr) / (1.0 - pr_lin)
    return np.where(pr > pr_lin, np.maximum(psi_lin, 0.0), psi(pr))


def _throttle_flow_kgps(d: EngineDynamicsParams, u, p_man):
    k = d.throttle_cda_max_m2 * d.ambient_pressure_pa / np.sqrt(
        AIR_GAS_CONSTANT_J_PER_KGK * d.ambient_temp_k)
    return k * u * _flow_function(p_man / d.ambient_pressure_pa)


def volumetric_efficiency(d: EngineDynamicsParams, speed_radps, p_man_pa) -> np.ndarray:
    """eta_vol(N, p_man) = ev0 + ev1 w + ev3 w^3 + evp p_man (thesis eq. 3.5 form)."""
    w = np.asarray(speed_radps, dtype=float)
    return (d.vol_eff_0 + d.vol_eff_speed_per_radps * w + d.vol_eff_speed3_per_radps3 * w**3
            + d.vol_eff_pressure_per_pa * np.asarray(p_man_pa, dtype=float))


def _cylinder_air_kgps(p: EngineParams, speed_radps, p_man):
    """Speed-density in-cylinder air flow (eq. 3.4): eta_vol rho_m V_d w / (4 pi)."""
    d = p.dynamics
    rho = p_man / (AIR_GAS_CONSTANT_J_PER_KGK * d.manifold_temp_k)
    return volumetric_efficiency(d, speed_radps, p_man) * rho * p.displacement_m3 * (
        speed_radps / (4.0 * np.pi))


def steady_manifold_pressure_pa(p: EngineParams, speed_radps, torque_nm) -> np.ndarray:
    """Manifold pressure at which speed-density delivers the air of (speed, torque)."""
    d = p.dynamics
    w = np.maximum(np.asarray(speed_radps, dtype=float), 1e-3)
    air = fuel_rate_gps(p, w, torque_nm) * 1e-3 * d.stoich_afr
    k = p.displacement_m3 * w / (4.0 * np.pi * AIR_GAS_CONSTANT_J_PER_KGK * d.manifold_temp_k)
    ea = d.vol_eff_0 + d.vol_eff_speed_per_radps * w + d.vol_eff_speed3_per_radps3 * w**3
    e3 = d.vol_eff_pressure_per_pa
    # e3 p^2 + ea p = air / k
    rhs = air / k
    disc = np.maximum(ea * ea + 4.0 * e3 * rhs, 0.0)
    return 2.0 * rhs / np.maximum(ea + np.sqrt(disc), 1e-12)


def _feedforward_throttle(p: EngineParams, speed_radps, torque_nm):
    """Steady-state throttle opening (0..1) for (speed, torque): the ECU's 3-D map."""
    d = p.dynamics
    pm = steady_manifold_pressure_pa(p, speed_radps, torque_nm)
    air = _cylinder_air_kgps(p, speed_radps, pm)
    full = _throttle_flow_kgps(d, 1.0, pm)
    u = air / np.maximum(full, 1e-12)
    return np.where(pm >= 0.999 * d.ambient_pressure_pa, 1.0, np.clip(u, 0.0, 1.0))


class _Run(NamedTuple):
    penalty_g: np.ndarray
    fuel_g: np.ndarray
    torque_error_nm_s: np.ndarray
    interval_penalty_g: np.ndarray | None


def _mvem_integrate(p: EngineParams, w_start, t_start, target, n_steps: int, h: float,
                    interval_steps: int = 0) -> _Run:
    """The MVEM (module doc) from steady state at (``w_start``, ``t_start``).

    ``target(k)`` gives the (speed target, torque request) at the midpoint of
    integration step k, (k + 1/2) h. The speed follows its target as a first-order
    lag; the torque reserve grows by r max(|dT_req| - a_thr h, 0) per step and decays
    with tau_r. With ``interval_steps`` > 0 the excess fuel is also summed per block of
    that many steps (last axis).
    """
    d = p.dynamics
    w_start = np.asarray(w_start, dtype=float)
    t_start = np.asarray(t_start, dtype=float)
    rt_v = AIR_GAS_CONSTANT_J_PER_KGK * d.manifold_temp_k / d.manifold_volume_m3
    p_amb = d.ambient_pressure_pa
    a_th = -np.expm1(-h / d.throttle_time_constant_s)
    decay_w = np.exp(-h / d.speed_time_constant_s)
    decay_r = np.exp(-h / d.torque_reserve_time_constant_s)
    ramp_free = d.torque_reserve_rate_threshold_nm_per_s * h
    w_tgt, t_req = target(0)
    shape = np.broadcast_shapes(w_start.shape, t_start.shape, np.shape(w_tgt), np.shape(t_req))
    w_start, t_start = (np.broadcast_to(x, shape) for x in (w_start, t_start))
    # speed at the first midpoint: the first-order response over h / 2
    w = w_tgt + (w_start - w_tgt) * np.exp(-0.5 * h / d.speed_time_constant_s)
    t_prev = t_start
    reserve = np.zeros(shape)
    pm = np.minimum(steady_manifold_pressure_pa(p, w_start, t_start), p_amb)
    u = _feedforward_throttle(p, w_start, t_start)
    integ = np.zeros(shape)
    penalty = np.zeros(shape)
    fuel = np.zeros(shape)
    err_int = np.zeros(shape)
    blocks = None
    if interval_steps > 0:
        blocks = np.zeros(shape + (-(-n_steps // interval_steps),))
    dp = 10.0
    for k in range(n_steps):
        if k > 0:
            w_tgt, t_req = target(k)
            w = w_tgt + (w - w_tgt) * decay_w
        # reserve: only the part of the request change faster than the threshold rate
        reserve = reserve * decay_r + d.torque_reserve_per_nm * np.maximum(
            np.abs(t_req - t_prev) - ramp_free, 0.0)
        t_prev = t_req
        air = _cylinder_air_kgps(p, w, pm)
        mf_gps = air / d.stoich_afr * 1e3
        t_air = torque_from_fuel_nm(p, w, mf_gps)
        # spark path: retard to hold the request, down to spark_efficiency_min of
        # the indicated torque (indicated = brake + friction + pumping losses)
        loss = motoring_torque_nm(p, w)
        t_floor = d.spark_efficiency_min * (t_air + loss) - loss
        t_del = np.where(t_air > t_req, np.maximum(t_req, t_floor), t_air)
        ss = fuel_rate_gps(p, w, t_del)
        step_pen = np.maximum(mf_gps - ss, 0.0) * h
        penalty += step_pen
        if blocks is not None:
            blocks[..., k // interval_steps] += step_pen
        fuel += mf_gps * h
        err_int += np.abs(t_req - t_del) * h
        # ECU air path: PI on the set-point (request + reserve) through the
        # feed-forward map; the spark path above removes the reserve
        t_set = t_req + reserve
        e = t_set - t_air
        t_cmd = t_set + d.ecu_kp * e + integ
        u_cmd_raw = _feedforward_throttle(p, w, t_cmd)
        sat_hi = (u_cmd_raw >= 1.0) & (e > 0)
        sat_lo = (u_cmd_raw <= 0.0) & (e < 0)
        integ = np.where(sat_hi | sat_lo, integ, integ + d.ecu_ki_per_s * e * h)
        u = u + (u_cmd_raw - u) * a_th
        # manifold filling, linearly implicit Euler (stable at high speed)
        f0 = rt_v * (_throttle_flow_kgps(d, u, pm) - _cylinder_air_kgps(p, w, pm))
        f1 = rt_v * (_throttle_flow_kgps(d, u, pm + dp) - _cylinder_air_kgps(p, w, pm + dp))
        jac = np.minimum((f1 - f0) / dp, 0.0)
        pm = np.clip(pm + h * f0 / (1.0 - h * jac), 1e3, p_amb)
    return _Run(penalty, fuel, err_int, blocks)


def simulate_transient(p: EngineParams, speed0_radps, torque0_nm, speed1_radps,
                       torque1_nm, ramp_time_s: float = 0.0) -> TransientResult:
    """Simulate the MVEM from steady state at (speed0, torque0) after a change of the
    torque request to ``torque1_nm`` and of the speed target to ``speed1_radps``.

    ``ramp_time_s`` = 0 is a step (the thesis's test); > 0 moves both linearly over
    that time. The simulation runs ``ramp_time_s + sim_duration_s``. Batched over the
    broadcast shape of the inputs. Returns the transient fuel penalty (g, >= 0), the
    fuel burnt (g) and the integrated torque error (N*m*s).
    """
    d = p.dynamics
    if not (np.isfinite(ramp_time_s) and ramp_time_s >= 0.0):
        raise ValueError(f"ramp_time_s must be finite and >= 0, got {ramp_time_s!r}")
    w0, t0, w1, t1 = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (
        speed0_radps, torque0_nm, speed1_radps, torque1_nm)))
    h = d.sim_step_s
    n_steps = int(round((ramp_time_s + d.sim_duration_s) / h))

    def target(k):
        if ramp_time_s <= 0.0:
            return w1, t1
        f = min((k + 0.5) * h / ramp_time_s, 1.0)
        return w0 + f * (w1 - w0), t0 + f * (t1 - t0)

    r = _mvem_integrate(p, w0, t0, target, n_steps, h)
    return TransientResult(penalty_g=r.penalty_g, fuel_g=r.fuel_g,
                           torque_error_nm_s=r.torque_error_nm_s)


def simulate_trajectory(p: EngineParams, dt_s: float, speed_radps, torque_nm,
                        step_s: float | None = None,
                        settle_s: float | None = None) -> TrajectoryResult:
    """Run the MVEM continuously along a sampled engine operating-point trajectory.

    ``speed_radps`` and ``torque_nm`` are samples every ``dt_s`` seconds (last axis
    time, leading axes a batch). Between samples the speed target and the torque
    request move as linear ramps; after the last sample they are held for
    ``settle_s`` (default ``sim_duration_s``) so that the last change settles, as a
    map entry does. The run starts in steady state at the first sample. ``step_s``:
    integration step (default ``sim_step_s``), rounded so that a whole number of steps
    fits in ``dt_s``. Returns the excess fuel (g, the penalty of the module doc), the
    fuel burnt, the torque error and the excess per sample interval (last axis: the
    interval ending at sample i, i >= 1, the settle tail added to the last one).
    """
    d = p.dynamics
    w = np.asarray(speed_radps, dtype=float)
    t = np.asarray(torque_nm, dtype=float)
    if w.shape != t.shape or w.ndim < 1 or w.shape[-1] < 1:
        raise ValueError(f"speed_radps and torque_nm must have one shape with a time axis, "
                         f"got {w.shape} and {t.shape}")
    if not (np.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(t))):
        raise ValueError("speed_radps and torque_nm must be finite")
    settle = d.sim_duration_s if settle_s is None else float(settle_s)
    if not (np.isfinite(settle) and settle >= 0.0):
        raise ValueError(f"settle_s must be finite and >= 0, got {settle_s!r}")
    h_want = d.sim_step_s if step_s is None else float(step_s)
    if not (np.isfinite(h_want) and h_want > 0.0):
        raise ValueError(f"step_s must be finite and > 0, got {step_s!r}")
    per = max(1, int(round(dt_s / h_want)))
    h = dt_s / per
    n = w.shape[-1]
    n_steps = (n - 1) * per + int(round(settle / h))

    def target(k):
        x = (k + 0.5) / per  # in samples
        i = min(int(x), n - 1)
        if i >= n - 1:
            return w[..., -1], t[..., -1]
        f = x - i
        return (w[..., i] + f * (w[..., i + 1] - w[..., i]),
                t[..., i] + f * (t[..., i + 1] - t[..., i]))

    r = _mvem_integrate(p, w[..., 0], t[..., 0], target, n_steps, h, interval_steps=per)
    blocks = r.interval_penalty_g
    interval = np.zeros(w.shape)
    if n > 1:
        interval[..., 1:] = blocks[..., :n - 1]
        interval[..., -1] += blocks[..., n - 1:].sum(axis=-1)
    else:
        interval[..., 0] = blocks.sum(axis=-1)
    return TrajectoryResult(excess_g=r.penalty_g, fuel_g=r.fuel_g,
                            torque_error_nm_s=r.torque_error_nm_s,
                            interval_excess_g=interval)


def _signed_grid(g) -> np.ndarray:
    g = np.asarray(g, dtype=float)
    return np.concatenate([-g[:0:-1], g])


@functools.lru_cache(maxsize=8)
def _penalty_map_cached(p: EngineParams) -> TransientPenaltyMap:
    # about 5 s of MVEM runs: kept on disk per (params, physics code) as well
    arrays = cached_arrays("transient_penalty_map", p,
                           lambda: _build_penalty_map(p)._asdict())
    return TransientPenaltyMap(*_readonly(*(np.array(arrays[f], dtype=float)
                                            for f in TransientPenaltyMap._fields)))


def _build_penalty_map(p: EngineParams) -> TransientPenaltyMap:
    d = p.dynamics
    dts = _signed_grid(d.map_d_torque_nm)
    dws = _signed_grid(d.map_d_speed_radps)
    wls = np.asarray(d.map_speed_radps)
    n = d.map_starts_per_axis
    frac = np.linspace(0.0, 1.0, n) if n > 1 else np.array([0.5])
    rows = []  # (cell index, w0, t0, w1, t1)
    for s, w_low in enumerate(wls):
        for i, dt_nm in enumerate(dts):
            for j, dw in enumerate(dws):
                if w_low + abs(dw) > p.max_speed_radps:
                    continue
                # the lower speed is w_low for an increase and the matching decrease
                w0 = w_low if dw >= 0 else w_low + abs(dw)
                w1 = w0 + dw
                t_hi = d.map_wot_fraction * min(float(max_torque_nm(p, w0)),
                                                float(max_torque_nm(p, w1)))
                tb = t_hi - abs(dt_nm)
                if d.map_min_torque_nm > tb:
                    continue
                for t_low in d.map_min_torque_nm + frac * (tb - d.map_min_torque_nm):
                    t0 = t_low if dt_nm >= 0 else t_low + abs(dt_nm)
                    rows.append(((s * dts.size + i) * dws.size + j, w0, t0, w1, t0 + dt_nm))
    arr = np.array(rows, dtype=float)
    res = simulate_transient(p, arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4],
                             ramp_time_s=d.map_ramp_time_s)
    cell = arr[:, 0].astype(int)
    size = wls.size * dts.size * dws.size
    total = np.bincount(cell, weights=res.penalty_g, minlength=size)
    count = np.bincount(cell, minlength=size)
    table = np.where(count > 0, total / np.maximum(count, 1), np.nan).reshape(
        wls.size, dts.size, dws.size)
    ci, cj = dts.size // 2, dws.size // 2
    for s in range(wls.size):
        tab = table[s]
        # cells without a feasible start (|dT| too large at that |dw|): nearest along dT,
        # then (|dw| beyond the speed range) nearest along dw
        for j in range(dws.size):
            col = tab[:, j]
            ok = np.isfinite(col)
            if ok.any() and not ok.all():
                idx = np.arange(col.size)
                col[~ok] = col[ok][np.abs(idx[~ok, None] - idx[None, ok]).argmin(axis=1)]
        ok = np.isfinite(tab[ci])
        idx = np.arange(dws.size)
        near = np.flatnonzero(ok)[np.abs(idx[:, None] - np.flatnonzero(ok)[None, :]).argmin(
            axis=1)]
        tab[:, ~ok] = tab[:, near[~ok]]
        tab[ci, cj] = 0.0  # no change, no penalty
        tab = np.maximum(tab, 0.0)
        # non-decreasing in |dT| and |dw| away from the centre: a larger change never
        # costs less (this also lifts cells that took a neighbour's value above)
        for si in (slice(ci, None), slice(ci, None, -1)):
            for sj in (slice(cj, None), slice(cj, None, -1)):
                q = tab[si, sj]
                tab[si, sj] = np.maximum.accumulate(np.maximum.accumulate(q, axis=0), axis=1)
        table[s] = tab
    return TransientPenaltyMap(dts, dws, wls.copy(), table)


def transient_penalty_map(p: EngineParams) -> TransientPenaltyMap:
    """The signed (delta torque, delta speed) -> grams map from the MVEM (cached)."""
    return _penalty_map_cached(p)


def transient_penalty_g(p: EngineParams, d_speed_radps, d_torque_nm,
                        low_speed_radps) -> np.ndarray:
    """Transient fuel penalty (g, >= 0) of one change in engine operating point.

    Trilinear lookup in the MVEM's penalty map over the signed changes (increases and
    decreases have their own values) and the lower of the two speeds of the change
    (see ``transient_penalty_map``); values beyond the map are clipped to its edge.
    Zero change gives zero.
    """
    return _engine_apply(6, p, d_speed_radps, d_torque_nm, low_speed_radps,
                         tables=_penalty_tables(transient_penalty_map(p)))[0]


def _penalty_tables(m: TransientPenaltyMap):
    """The map as the kernels take it: (dT grid, dw grid followed by the speed grid,
    the table as [speed x dT, dw])."""
    return (np.ascontiguousarray(m.d_torque_nm),
            np.concatenate([m.d_speed_radps, m.speed_radps]),
            np.ascontiguousarray(m.penalty_g.reshape(-1, m.d_speed_radps.size)))



# ----------------------------------------------------------------- compiled kernels
#
# The kernels take the engine's scalar parameters as one float64 row ``er`` (the
# values of ENGINE_ROW, in order: fields and the derived torque per MEP) and its
# tables (WOT curve, optimal operating line, transient penalty map) as arrays.

ENGINE_ROW = ("stroke_m", "displacement_m3", "torque_per_mep_m3", "fuel_lhv_j_per_kg",
              "max_speed_radps", "fmep_a_pa", "fmep_b_pa_per_mps", "fmep_c_pa_per_mps2",
              "pmep0_pa", "e00", "e01_s_per_m", "e02_s2_per_m2", "e10_per_pa",
              "e11_s_per_m_pa")
(_STROKE, _DISP, _TPM, _LHV, _WMAX, _FA, _FB, _FC, _PMEP0, _E00, _E01, _E02, _E10,
 _E11) = range(len(ENGINE_ROW))


def engine_row(p: EngineParams) -> list:
    """The values of :data:`ENGINE_ROW` (floats, or arrays over a batch)."""
    return [getattr(p, name) for name in ENGINE_ROW]


def engine_tables(p: EngineParams) -> tuple[np.ndarray, ...]:
    """(WOT speed, WOT torque, OOL power, OOL speed, penalty dT grid, penalty dw grid
    followed by its speed grid, penalty table as [speed x dT, dw]) as float64 arrays
    (the OOL of :func:`ool_point`'s defaults)."""
    line = optimal_operating_line(p)
    return tuple(_frozen_view(a) for a in (
        p.wot_speed_radps, p.wot_torque_nm, line.power_w, line.speed_radps,
        *_penalty_tables(transient_penalty_map(p))))


def _frozen_view(a) -> np.ndarray:
    """A read-only C-contiguous float64 view of ``a`` (a copy where ``a`` is not one):
    every table reaches the kernels read-only, since numba compiles a kernel again
    (seconds) for each mix of read-only and writeable arguments."""
    view = np.ascontiguousarray(a, dtype=float).view()
    view.flags.writeable = False
    return view


@kernel
def max_torque_nm_k(er, wot_speed, wot_torque, speed_radps: float) -> float:
    """Scalar kernel of :func:`max_torque_nm`."""
    t = interp(speed_radps, wot_speed, wot_torque)
    ok = speed_radps >= 0.0 and speed_radps <= er[_WMAX] * (1.0 + 1e-12)
    return t if ok else 0.0


@inline_kernel
def _stable_root_k(a: float, b: float, rhs: float) -> float:
    rhs = fmax(rhs, 0.0)
    disc = fmax(a * a + 4.0 * b * rhs, 0.0)
    return 2.0 * rhs / fmax(a + np.sqrt(disc), 1e-12)


@kernel
def motoring_torque_nm_k(er, speed_radps: float) -> float:
    """Scalar kernel of :func:`motoring_torque_nm`."""
    cm = er[_STROKE] * np.abs(speed_radps) / np.pi
    fmep = er[_FA] + er[_FB] * cm + er[_FC] * cm * cm
    return fmep * er[_TPM] + er[_PMEP0] * er[_TPM]


@kernel
def willans_k(er, wot_speed, wot_torque, speed_radps: float):
    """Coefficients (A, B, C) of p_me = A p_mf + B p_mf^2 - C at ``speed_radps`` (Pa)."""
    cm = er[_STROKE] * np.abs(speed_radps) / np.pi
    e0 = er[_E00] + er[_E01] * cm + er[_E02] * cm * cm
    b = fmin(er[_E10] + er[_E11] * cm, 0.0)
    fmep = er[_FA] + er[_FB] * cm + er[_FC] * cm * cm
    # fuel MEP at WOT with no pumping loss: b q^2 + e0 q - (bmep_wot + fmep) = 0
    bmep_wot = max_torque_nm_k(er, wot_speed, wot_torque,
                               fmin(np.abs(speed_radps), er[_WMAX])) / er[_TPM]
    q_wot = _stable_root_k(e0, b, bmep_wot + fmep)
    return e0 + er[_PMEP0] / fmax(q_wot, 1.0), b, fmep + er[_PMEP0]


@kernel
def fuel_mep_pa_k(er, wot_speed, wot_torque, speed_radps: float, torque_nm: float) -> float:
    """Scalar kernel of :func:`fuel_mep_pa`."""
    a, b, c = willans_k(er, wot_speed, wot_torque, speed_radps)
    return _stable_root_k(a, b, torque_nm / er[_TPM] + c)


@kernel
def fuel_rate_gps_k(er, wot_speed, wot_torque, speed_radps: float, torque_nm: float,
                    on: bool) -> float:
    """Scalar kernel of :func:`fuel_rate_gps`."""
    w = clip(np.abs(speed_radps), 0.0, er[_WMAX])
    t = clip(torque_nm, -motoring_torque_nm_k(er, w),
             max_torque_nm_k(er, wot_speed, wot_torque, w))
    q = fuel_mep_pa_k(er, wot_speed, wot_torque, w, t)
    mf = q * er[_DISP] * w / (4.0 * np.pi * er[_LHV])
    return mf * 1e3 if on else 0.0


@kernel
def ool_point_k(er, wot_speed, wot_torque, ool_power, ool_speed, power_w: float):
    """Scalar kernel of :func:`ool_point` (its default line): (speed, torque)."""
    pw = clip(power_w, 0.0, ool_power[ool_power.shape[0] - 1])
    w = interp(pw, ool_power, ool_speed)
    return w, fmin(pw / w, max_torque_nm_k(er, wot_speed, wot_torque, w))


@inline_kernel
def _cell_k(grid, x: float) -> int:
    """np.clip(np.searchsorted(grid, x, side="right") - 1, 0, grid.size - 2)."""
    n = grid.shape[0]
    k = 0
    while k < n and grid[k] <= x:
        k += 1
    return min(max(k - 1, 0), n - 2)


@kernel
def transient_penalty_g_k(pen_dt, pen_dw, pen_table, d_speed_radps: float,
                          d_torque_nm: float, low_speed_radps: float) -> float:
    """Scalar kernel of :func:`transient_penalty_g` (tables of :func:`engine_tables`:
    ``pen_dw`` holds the dw grid, then the speed grid)."""
    ndt = pen_dt.shape[0]
    ndw = pen_table.shape[1]
    dw = pen_dw[:ndw]
    ws = pen_dw[ndw:]
    x = clip(d_torque_nm, pen_dt[0], pen_dt[ndt - 1])
    y = clip(d_speed_radps, dw[0], dw[ndw - 1])
    z = clip(low_speed_radps, ws[0], ws[ws.shape[0] - 1])
    i = _cell_k(pen_dt, x)
    j = _cell_k(dw, y)
    s = _cell_k(ws, z)
    fx = (x - pen_dt[i]) / (pen_dt[i + 1] - pen_dt[i])
    fy = (y - dw[j]) / (dw[j + 1] - dw[j])
    fz = (z - ws[s]) / (ws[s + 1] - ws[s])
    v = 0.0
    for ds in range(2):
        r = (s + ds) * ndt + i
        vs = ((1 - fx) * (1 - fy) * pen_table[r, j] + fx * (1 - fy) * pen_table[r + 1, j]
              + (1 - fx) * fy * pen_table[r, j + 1] + fx * fy * pen_table[r + 1, j + 1])
        v += (fz if ds == 1 else 1.0 - fz) * vs
    return fmax(v, 0.0)


@kernel
def _engine_batch(which: int, er, wot_speed, wot_torque, t0, t1, t2, x, y, z, out0, out1,
                  out2):
    """Elementwise engine kernels: ``which`` 0 WOT torque (x), 1 motoring torque (x),
    2 Willans coefficients (x), 3 fuel MEP (x, y), 4 fuel rate (x, y, on z), 5 OOL
    point (power x; line t0, t1), 6 transient penalty (dw x, dT y, lower speed z; map
    t0, t1, t2). ``t2`` is 2-D (the penalty table), t0 and t1 1-D."""
    for i in range(x.shape[0]):
        if which == 0:
            out0[i] = max_torque_nm_k(er, wot_speed, wot_torque, x[i])
        elif which == 1:
            out0[i] = motoring_torque_nm_k(er, x[i])
        elif which == 2:
            out0[i], out1[i], out2[i] = willans_k(er, wot_speed, wot_torque, x[i])
        elif which == 3:
            out0[i] = fuel_mep_pa_k(er, wot_speed, wot_torque, x[i], y[i])
        elif which == 4:
            out0[i] = fuel_rate_gps_k(er, wot_speed, wot_torque, x[i], y[i], z[i] != 0.0)
        elif which == 5:
            out0[i], out1[i] = ool_point_k(er, wot_speed, wot_torque, t0, t1, x[i])
        else:
            out0[i] = transient_penalty_g_k(t0, t1, t2, x[i], y[i], z[i])


_NO_TABLE = np.zeros(2)


def _engine_consts(p: EngineParams):
    """(row, WOT speed, WOT torque) of ``p`` as float64 arrays (cached per object)."""
    hit = _CONSTS.get(id(p))
    if hit is not None and hit[0] is p:
        return hit[1]
    row = [np.asarray(v, dtype=float) for v in engine_row(p)]
    if any(v.size != 1 for v in row):
        raise ValueError("batched engine parameters are not supported (the engine's "
                         "optimal operating line and maps are built per parameter set)")
    consts = (np.array([float(v) for v in row]), _frozen_view(p.wot_speed_radps),
              _frozen_view(p.wot_torque_nm))
    if len(_CONSTS) > 64:
        _CONSTS.clear()
    _CONSTS[id(p)] = (p, consts)
    return consts


_CONSTS: dict[int, tuple] = {}


def _engine_apply(which: int, p: EngineParams, x, y=0.0, z=0.0, tables=(_NO_TABLE,) * 3):
    """:func:`_engine_batch` over the broadcast ``x``, ``y``, ``z``: three arrays."""
    er, ws, wt = _engine_consts(p)
    shape = np.broadcast_shapes(np.shape(x), np.shape(y), np.shape(z))
    n = int(np.prod(shape))
    outs = [np.empty(n) for _ in range(3)]

    # numba compiles a kernel again (seconds) for each mix of read-only and writeable
    # arguments: the inputs are passed writeable (broadcast views are read-only), the
    # tables read-only, as the engine's frozen tables reach the vehicle kernels
    def flat(a):
        return np.require(np.broadcast_to(np.asarray(a, dtype=float), shape), dtype=float,
                          requirements=("C", "W")).reshape(-1)

    t0, t1 = (_frozen_view(np.asarray(t, dtype=float).reshape(-1)) for t in tables[:2])
    t2 = _frozen_view(np.atleast_2d(np.asarray(tables[2], dtype=float)))
    _engine_batch(which, er, ws, wt, t0, t1, t2, flat(x), flat(y), flat(z), *outs)
    return tuple(o.reshape(shape) for o in outs)

__all__ = [
    "AIR_GAMMA", "AIR_GAS_CONSTANT_J_PER_KGK", "GASOLINE_LHV_J_PER_KG", "RPM_TO_RADPS",
    "EngineDynamicsParams", "EngineParams", "OperatingLine", "TrajectoryResult",
    "TransientPenaltyMap", "TransientResult", "brake_efficiency", "bsfc_g_per_kwh",
    "bsfc_map", "clip_torque_nm", "engine_speed_step", "friction_torque_nm",
    "fuel_mep_pa", "fuel_power_w", "fuel_rate_gps", "idle_fuel_rate_gps",
    "inertia_torque_nm", "max_torque_nm", "mean_piston_speed_mps", "motoring_torque_nm",
    "ool_point", "optimal_operating_line", "simulate_trajectory", "simulate_transient",
    "steady_manifold_pressure_pa", "torque_from_fuel_nm", "transient_penalty_g",
    "transient_penalty_map", "volumetric_efficiency",
]
