"""Rule-based supervisor of the Volt Gen II, at the physics level (batched).

Behaviour reproduced from the thesis's mode analysis (volt_gen2_energy_thesis
ch. 4.1, its ref. [17]):

- charge depleting while SOC is above the charge-sustaining target (+ band): EV
  only, no fuel. Between EV1 (MGB alone; MGA spins unloaded, its inverter gated
  off) and EV2 (both machines, the loss-minimising torque split) the supervisor
  takes what a production controller takes: the mode that draws less battery
  power for the same wheel demand, both evaluated with the vehicle's own step
  (:func:`_ev_mode`; one batched physics call over the two), with a hysteresis
  margin (``ev_switch_margin_w``) so that it does not chatter; EV2 wherever EV1
  would leave demand unmet or the axle torque or power asked for is more than
  MGB alone gives comfortably (the torque/power threshold, now the fallback);
- charge sustaining at the bottom of the window, as a production CS strategy holds
  the battery in a band (issue 24): the rules regulate the SOC plus the kinetic
  energy that regeneration returns when the car stops (``regen_recovery``, a
  speed-dependent target), so a cycle ends at the target and not above it by its
  last stop. The engine starts when the wheel power is high (a threshold that
  rises as the SOC is above target: the battery covers more of the peaks) or the
  SOC falls ``start_soc_margin`` below target, and stops when the power is low and
  the SOC is back at target (start/stop hysteresis, with a minimum on time, and
  never before the catalyst has lit off);
  while it runs it delivers the power the vehicle needs (wheels / an efficiency
  estimate, 12 V accessories and HVAC) plus a charging term proportional to the SOC
  error, corrected once by the physics of the chosen mode, so that the battery
  gives only the charging term (no SOC offset from a wrong efficiency estimate);
  its power rises at most ``engine_power_rate_w_per_s`` and falls at most
  ``engine_power_fall_rate_w_per_s`` (a torque decrease needs no air-path lead),
  and it idles instead of charging while the car brakes with the SOC at target;
- catalyst heating after a cold start: until light-off the engine's load is capped
  at ``catalyst_heating_power_w`` (low engine-out emissions while the catalyst
  does not convert) and the ECU holds its speed up
  (``penalties.catalyst_heating_speed_radps`` in the engine request, thesis
  3.2.1.8); the battery covers the rest of the demand;
- extended-range mode by speed and load: LER (input split) at low to mid speed,
  FER (fixed ratio) at mid speed for moderate loads where its fixed engine speed is
  in range, HER (compound split) at high cruising speed; where that mode would
  leave demand unmet (a machine at its torque or speed limit), the ER mode that
  meets it best, found with one batched physics call over the three ER modes.

Every threshold below is an ASSUMPTION (the supervisory calibration is GM's and not
published); the mode bands are set from the speed bands the thesis's mode
timelines show, not fitted to any fuel result. The charge-sustaining gains
(``soc_gain_w``, ``start_soc_margin``, the power rate limits) are a supervisory
calibration, chosen from a small grid so that the supervisor ends UDDS, HWFET,
US06 and WLTC 3b, warm and cold, within SAE J1711's 1 % net-energy-change window
(what a production calibration must meet), not fitted to any fuel result;
``regen_recovery`` is a physical estimate (wheel-to-pack regeneration ~0.7-0.8
times the share of kinetic energy not spent on road load in a stop).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from evgym.physics import battery as batt
from evgym.physics import engine as eng
from evgym.physics import machine
from evgym.physics import planetary as du
from evgym.physics.auxiliaries import hvac_power_w, hvac_power_w_k
from evgym.physics.batching import map_param_leaves
from evgym.physics.compiled import SCRATCH_COLUMN, clip, fmax, fmin, kernel
from evgym.physics.engine_thermal import _LIGHT_OFF as PEN_LIGHT_OFF
from evgym.physics.machine import max_torque_nm_k as machine_max_torque_nm_k
from evgym.physics.road_load import road_forces_n
from evgym.vehicles import volt as vk
from evgym.vehicles.bev import StepDemand
from evgym.vehicles.rows import repeat_rows
from evgym.vehicles.volt import (
    EV1,
    EV2,
    FER,
    HER,
    LER,
    VoltControls,
    VoltParams,
    VoltState,
    volt_step,
)


@dataclass(frozen=True)
class VoltSupervisorParams:
    ev2_torque_fraction: float = 0.8  # EV2 above 80 % of MGB-alone axle torque
    ev2_power_fraction: float = 0.8  # ... or 80 % of MGB's peak power
    engine_on_power_w: float = 20e3  # CS: start the engine above this wheel power
    engine_off_power_w: float = 6e3  # CS: allow a stop below this wheel power
    min_on_time_s: float = 10.0  # CS: minimum engine run time once started
    soc_gain_w: float = 1e6  # CS: charging power per unit SOC below target (10 kW per %)
    engine_min_power_w: float = 4e3  # CS: lowest power asked of a running engine
    ler_max_speed_mps: float = 11.1  # LER below 40 km/h
    her_min_speed_mps: float = 19.4  # HER above 70 km/h
    fer_max_power_w: float = 35e3  # FER for moderate engine power only
    powertrain_efficiency: float = 0.88  # ASSUMPTION: wheel -> bus, to size the engine request
    engine_power_rate_w_per_s: float = 3e3  # ASSUMPTION: engine power slew limit
    unmet_tolerance_w: float = 500.0  # leave the preferred ER mode if it misses more than this
    soc_floor_margin: float = 0.01  # start the engine at least this far above soc_min
    engine_power_fall_rate_w_per_s: float = 15e3  # ASSUMPTION: engine power fall limit
    engine_on_power_per_soc_w: float = 1e6  # CS: start threshold +10 kW per % SOC above target
    catalyst_heating_power_w: float = 8e3  # ASSUMPTION: engine power cap until light-off
    regen_recovery: float = 0.6  # ASSUMPTION: share of kinetic energy regen returns to the pack
    start_soc_margin: float = 0.003  # CS: start the engine this far below the target SOC
    # EV1 <-> EV2 only where the other EV mode draws at least this much less battery
    # power (W) than the present one. ASSUMPTION: a switch costs the drive unit's
    # aux-pump spike (~440 J electrical, evgym/physics/aux_pump.py), of which the
    # candidates' own steps already price the switching step's share (~290 J at 1 s
    # steps); the margin spreads the rest (~150 J, in the 2 s after) over a dwell of
    # ~3 s, so that a switch is made only for a saving that pays for the whole spike,
    # and keeps the choice from flipping on demand noise. Not calibrated against
    # GM's controller.
    ev_switch_margin_w: float = 50.0


_EV_MODES = np.array([EV1, EV2])


def _ev2_heavy(p: VoltParams, demand: StepDemand, wheel_w, s: VoltSupervisorParams):
    """The torque/power threshold: the axle torque or power asked for is more than
    MGB alone gives comfortably."""
    r = p.drive_unit.wheel_radius_m
    w_ax = demand.v_mean_mps / r
    w_b = p.drive_unit.mgb_ratio_ev * w_ax
    t_axle = np.where(w_ax > 1e-6, wheel_w / np.maximum(w_ax, 1e-6), 0.0)
    ev1_axle_max = machine.max_torque_nm(p.mgb, w_b) * p.drive_unit.mgb_ratio_ev
    return (t_axle > s.ev2_torque_fraction * ev1_axle_max) | (
        wheel_w > s.ev2_power_fraction * p.mgb.peak_power_w)


def _ev_choice(prev_mode, heavy, batt_w, unmet_w, tol_w, margin_w):
    """EV1 or EV2 from the candidates' battery power and unmet power (columns EV1,
    EV2): the one that meets demand where only one does (by more than ``tol_w``);
    EV2 where the threshold says heavy; else the lower battery power, leaving the
    present EV mode only for a saving above ``margin_w``. Elementwise over arrays."""
    p1, p2 = batt_w[..., 0], batt_w[..., 1]
    u1, u2 = unmet_w[..., 0], unmet_w[..., 1]
    by_power = np.where(prev_mode == EV2, np.where(p1 < p2 - margin_w, EV1, EV2),
                        np.where(prev_mode == EV1, np.where(p2 < p1 - margin_w, EV2, EV1),
                                 np.where(p2 < p1, EV2, EV1)))
    return np.where(u1 > u2 + tol_w, EV2,
                    np.where(u2 > u1 + tol_w, EV1, np.where(heavy, EV2, by_power)))


def _ev_mode(p: VoltParams, state: VoltState, demand: StepDemand, wheel_w,
             s: VoltSupervisorParams):
    """EV1 or EV2 for every vehicle (module doc): both evaluated for the same demand
    with the vehicle's step, in one batched physics call, then :func:`_ev_choice`."""
    n, k = wheel_w.shape[0], len(_EV_MODES)
    controls = VoltControls(mode=np.tile(_EV_MODES, n), engine_power_w=np.zeros(n * k),
                            regen_fraction=np.ones(n * k))
    res, _ = volt_step(map_param_leaves(p, lambda a: np.repeat(a, k, axis=0)),
                       repeat_rows(state, k), repeat_rows(demand, k), controls)
    return _ev_choice(state.mode, _ev2_heavy(p, demand, wheel_w, s),
                      res.batt_power_w.reshape(n, k), res.unmet_power_w.reshape(n, k),
                      s.unmet_tolerance_w, s.ev_switch_margin_w)


def _wheel_power_w(p: VoltParams, demand: StepDemand):
    from evgym.physics.road_load import road_forces

    f = road_forces(p.road, demand.v_mean_mps, demand.accel_mps2, demand.grade,
                    demand.ambient_c)
    return f.total_n * demand.v_mean_mps


def bus_loads_w(p: VoltParams, ambient_c):
    """Bus loads the engine must cover besides traction: the 12 V accessories and the
    HVAC (the heater draws ~4 kW at -7 degC; zero between 18 and 22 degC)."""
    return p.aux.accessory_w + hvac_power_w(p.aux, ambient_c)


def mode_engine_power_w(params: VoltParams, state: VoltState, demand: StepDemand,
                        sup: VoltSupervisorParams | None = None,
                        min_power_w: float = 0.0,
                        rule: VoltControls | None = None) -> np.ndarray:
    """Engine power of the Volt env's ``"mode"`` action, where the agent picks only
    the mode: the supervisor's charge-sustaining request where it runs the engine,
    else the power the demand needs (wheels / ``powertrain_efficiency`` + bus loads
    + the charging term below target SOC) within [``engine_min_power_w``, the
    engine's maximum], and at least ``min_power_w`` (the env's
    ``mode_engine_min_power_w``). ``rule``: the supervisor's controls for this
    state and demand, where the caller has them already (not computed again)."""
    s = sup or VoltSupervisorParams()
    p = params
    rule = (volt_supervisor(p, state, demand, s) if rule is None else rule).engine_power_w
    target_soc = float(p.charge_sustaining.target_soc)
    need = (np.maximum(_wheel_power_w(p, demand), 0.0) / s.powertrain_efficiency
            + bus_loads_w(p, demand.ambient_c)
            + s.soc_gain_w * np.maximum(target_soc - state.battery.soc, 0.0))
    need = np.clip(need, s.engine_min_power_w, float(p.drive_unit.engine_max_power_w))
    return np.maximum(np.where(rule > 0.0, rule, need), min_power_w)


def volt_supervisor(params: VoltParams, state: VoltState, demand: StepDemand,
                    sup: VoltSupervisorParams | None = None) -> VoltControls:
    """Mode and engine power for a batch (see the module doc)."""
    s = sup or VoltSupervisorParams()
    p = params
    wheel = _wheel_power_w(p, demand)
    soc = state.battery.soc
    cs = p.charge_sustaining
    in_cs = soc < cs.target_soc + cs.band_soc
    on_time = np.where(state.engine_on, state.time_since_switch_s, 0.0)
    # the SOC the rules regulate: the stored charge plus the kinetic energy that
    # regeneration returns when the car stops (a production CS strategy's
    # speed-dependent target), so a cycle ends at the target, not above it by its
    # last stop
    soc_reg = soc + (s.regen_recovery * 0.5 * p.road.equivalent_mass_kg * demand.v1_mps ** 2
                     / (3600.0 * p.battery.nominal_energy_wh))
    # start before the battery reaches the bottom of its window, where it can no
    # longer discharge; above the target the battery covers more of the peaks
    soc_start = np.maximum(cs.target_soc - np.minimum(cs.band_soc, s.start_soc_margin),
                           p.battery.soc_min + s.soc_floor_margin)
    on_power = s.engine_on_power_w + s.engine_on_power_per_soc_w * np.maximum(
        soc_reg - cs.target_soc, 0.0)
    want_on = (wheel > on_power) | (soc_reg < soc_start)
    # a started engine is not stopped before its catalyst has lit off (emissions: the
    # ECU's catalyst warm-up, volt_gen2_energy_thesis 3.2.1.6)
    lit = state.catalyst_c >= p.penalties.catalyst_light_off_c
    may_stop = (wheel < s.engine_off_power_w) & (soc_reg >= cs.target_soc) & (
        on_time >= s.min_on_time_s) & lit
    engine_on = in_cs & np.where(state.engine_on, ~may_stop, want_on)

    loads = bus_loads_w(p, demand.ambient_c)
    charge_w = s.soc_gain_w * (cs.target_soc - soc_reg)
    # lowest power of a running engine; while the car brakes and the battery needs no
    # charge it idles instead (regeneration charges the battery)
    e_min = np.where((wheel < 0.0) & (charge_w <= 0.0), 0.0, s.engine_min_power_w)
    p_e = np.maximum(wheel, 0.0) / s.powertrain_efficiency + loads + charge_w
    p_e = np.clip(p_e, e_min, p.drive_unit.engine_max_power_w)
    # the estimate above leaves the bus with what the drive unit's losses make of it;
    # one correction from the physics of the preferred mode at the estimate (slope -1:
    # a watt more at the engine is about a watt less from the battery) aims the
    # battery at the charging power, so the SOC settles at the target instead of an
    # offset from it
    bus_w = _bus_power_w(p, state, demand, _preferred_er_mode(p, demand, p_e, s), p_e,
                         engine_on)
    p_e = p_e + np.where(engine_on, bus_w + charge_w, 0.0)
    p_e = np.clip(p_e, e_min, p.drive_unit.engine_max_power_w)
    # catalyst heating after a cold start: a low load until light-off (the ECU holds
    # the speed up, evgym.vehicles.volt.engine_request); the battery covers the rest
    p_e = np.where(lit, p_e, np.minimum(p_e, s.catalyst_heating_power_w))
    # a running engine's power is rate limited (smooth operation: fewer and smaller
    # transients, the battery buffers the rest); it may fall faster than it rises
    p_prev = state.engine_speed_radps * state.engine_torque_nm
    p_lim = np.clip(p_e, p_prev - s.engine_power_fall_rate_w_per_s * demand.dt_s,
                    p_prev + s.engine_power_rate_w_per_s * demand.dt_s)
    p_e = np.where(state.engine_on, np.maximum(p_lim, e_min), p_e)

    n = soc.shape[0]
    er_mode = er_mode_by_speed(p, state, demand, p_e, engine_on, s)
    mode = np.where(engine_on, er_mode, _ev_mode(p, state, demand, wheel, s))
    return VoltControls(mode=mode.astype(np.int64), engine_power_w=np.where(engine_on, p_e, 0.0),
                        regen_fraction=np.ones(n))


def _preferred_er_mode(p: VoltParams, demand: StepDemand, p_e, s: VoltSupervisorParams):
    v = demand.v_mean_mps
    w_ax = v / p.drive_unit.wheel_radius_m
    w_fer = p.drive_unit.fer_engine_ratio * w_ax
    fer_ok = ((w_fer >= p.drive_unit.engine_min_speed_radps)
              & (p_e <= np.minimum(s.fer_max_power_w,
                                   0.9 * eng.max_torque_nm(p.engine, w_fer) * w_fer)))
    return np.where(v < s.ler_max_speed_mps, LER,
                    np.where(v > s.her_min_speed_mps, HER, np.where(fer_ok, FER, LER)))


def er_mode_by_speed(p: VoltParams, state: VoltState, demand: StepDemand, p_e, engine_on,
                     s: VoltSupervisorParams) -> np.ndarray:
    """ER mode as the supervisor picks it for engine power ``p_e``: LER below
    ``ler_max_speed_mps``, HER above ``her_min_speed_mps``, FER in between where its
    fixed engine speed is in range and can give the power (below
    ``fer_max_power_w`` and 90 % of the engine's torque there), else LER; then
    :func:`_feasible_er_mode` (one batched physics call over LER/FER/HER) where the
    engine runs. Used by :func:`volt_supervisor` and the agents' power follower."""
    return _feasible_er_mode(p, state, demand, _preferred_er_mode(p, demand, p_e, s), p_e,
                             engine_on, s)


def _bus_power_w(p, state, demand, mode, p_e, engine_on):
    """The bus power (W, what the battery gives plus what it could not) of a step in
    ``mode`` at engine power ``p_e``, one physics call; 0 where the engine is off."""
    if not np.any(engine_on):
        return np.zeros(np.shape(p_e))
    n = np.shape(p_e)[0]
    res, _ = volt_step(p, state, demand, VoltControls(
        mode=np.asarray(mode, dtype=np.int64), engine_power_w=p_e, regen_fraction=np.ones(n)))
    return np.where(engine_on, res.batt_power_w + res.unmet_batt_w, 0.0)


_ER_MODES = np.array([LER, FER, HER])


def _feasible_er_mode(p, state, demand, preferred, p_e, engine_on, s):
    """Keep the preferred ER mode unless it leaves demand unmet (a machine or the
    engine at a limit, e.g. MGB at its top speed in HER at high engine speed); then
    take the ER mode with the least unmet power, evaluated for the whole batch in one
    physics call."""
    if not np.any(engine_on):
        return preferred
    n, k = preferred.shape[0], len(_ER_MODES)
    tiled = repeat_rows(state, k)
    d = repeat_rows(demand, k)
    modes = np.tile(_ER_MODES, n)
    controls = VoltControls(mode=modes, engine_power_w=np.repeat(p_e, k),
                            regen_fraction=np.ones(n * k))
    res, _ = volt_step(map_param_leaves(p, lambda a: np.repeat(a, k, axis=0)), tiled, d,
                       controls)
    unmet = res.unmet_power_w.reshape(n, k)
    pref_idx = np.argmax(_ER_MODES[None, :] == preferred[:, None], axis=1)
    pref_unmet = unmet[np.arange(n), pref_idx]
    best = _ER_MODES[np.argmin(unmet, axis=1)]
    switch = pref_unmet > s.unmet_tolerance_w + unmet.min(axis=1)
    return np.where(engine_on & switch, best, preferred)


# ----------------------------------------------------------------- compiled kernels
#
# The supervisor for one vehicle (the env's "mode" action and the rule-based agent in
# the compiled env step); the same rules as volt_supervisor / mode_engine_power_w, in
# the same order. ``sup``: the VoltSupervisorParams values (SUPERVISOR_ROW order);
# ``cs``: (target SOC, band).

SUPERVISOR_ROW = tuple(f.name for f in dataclasses.fields(VoltSupervisorParams))
(_EV2_T, _EV2_P, _ON_P, _OFF_P, _MIN_ON, _SOC_GAIN, _E_MIN, _LER_V, _HER_V, _FER_P, _PT_EFF,
 _RATE, _UNMET_TOL, _FLOOR, _FALL, _ON_PER_SOC, _CAT_HEAT_P, _REGEN_REC,
 _START_MARGIN, _EV_MARGIN) = range(len(SUPERVISOR_ROW))


def supervisor_row(s: VoltSupervisorParams | None = None) -> np.ndarray:
    """The values of :data:`SUPERVISOR_ROW` as float64."""
    s = s or VoltSupervisorParams()
    return np.array([float(getattr(s, n)) for n in SUPERVISOR_ROW])


@kernel
def _preferred_er_mode_k(v: float, p_e: float, fer_speed_ok: bool, fer_max_w: float,
                         sup) -> int:
    """Scalar kernel of :func:`_preferred_er_mode`."""
    if v < sup[_LER_V]:
        return LER
    if v > sup[_HER_V]:
        return HER
    return FER if (fer_speed_ok and p_e <= fer_max_w) else LER


@kernel
def volt_supervisor_k(q, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw,
                      pen_table, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor, sup,
                      target_soc: float, band_soc: float, batt_energy_j: float, v0_mps: float,
                      v1_mps: float, grade: float, ambient_c: float, dt: float, soc: float,
                      rc1_v: float, rc2_v: float, temp_c: float, prev_mode: int, engine_on: bool,
                      engine_speed: float, engine_torque: float, coolant_c: float,
                      catalyst_c: float, time_since_switch_s: float, scratch, scratch_state,
                      scratch_int, ev_choice: bool = True):
    """Scalar kernel of :func:`volt_supervisor`: (mode, engine power W, wheel power W,
    bus loads W) of one vehicle (parameter row ``q`` and tables as
    :func:`evgym.vehicles.volt.volt_step_row` takes them); ``batt_energy_j``: the
    pack's nominal energy; ``scratch*``: one-column arrays for the ER-mode
    candidates' steps. ``ev_choice`` False: with the engine off, the EV mode by the
    torque/power threshold alone, without stepping the two EV candidates (for
    callers that use only the power, which is zero then)."""
    d = q[vk._DU:vk._DU + vk._DU_N]
    mb = q[vk._MB:vk._MB + vk._M_N]
    er = q[vk._EN:vk._EN + vk._EN_N]
    v = 0.5 * (v0_mps + v1_mps)
    accel = (v1_mps - v0_mps) / dt
    f = road_forces_n(q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7], q[8], q[9], q[10],
                      q[11], 0.0, v, accel, grade, ambient_c)
    wheel = (f[0] + f[1] + f[2] + f[3]) * v
    in_cs = soc < target_soc + band_soc
    on_time = time_since_switch_s if engine_on else 0.0
    # the same operations, in the same order, as volt_supervisor (bit-equal)
    m_eq = q[4] * (1.0 + q[5])
    soc_reg = soc + sup[_REGEN_REC] * 0.5 * m_eq * (v1_mps * v1_mps) / batt_energy_j
    soc_start = fmax(target_soc - fmin(band_soc, sup[_START_MARGIN]),
                     q[vk._BT + batt._SOC_MIN] + sup[_FLOOR])
    on_power = sup[_ON_P] + sup[_ON_PER_SOC] * fmax(soc_reg - target_soc, 0.0)
    want_on = wheel > on_power or soc_reg < soc_start
    lit = catalyst_c >= q[vk._PN + PEN_LIGHT_OFF]
    may_stop = (wheel < sup[_OFF_P]) and (soc_reg >= target_soc) and (
        on_time >= sup[_MIN_ON]) and lit
    run = in_cs and ((not may_stop) if engine_on else want_on)
    a = vk._AX
    loads = q[a] + hvac_power_w_k(q[a + 1], q[a + 2], q[a + 3], q[a + 4], q[a + 5], q[a + 6],
                                  q[a + 7], ambient_c)
    e_max = d[du._EPMAX]
    charge_w = sup[_SOC_GAIN] * (target_soc - soc_reg)
    e_min = 0.0 if (wheel < 0.0 and charge_w <= 0.0) else sup[_E_MIN]
    p_e = fmax(wheel, 0.0) / sup[_PT_EFF] + loads + charge_w
    p_e = clip(p_e, e_min, e_max)
    r = d[du._RADIUS]
    w_ax = v / r
    if run:
        w_fer = d[du._FER] * w_ax
        fer_max = fmin(sup[_FER_P],
                       0.9 * eng.max_torque_nm_k(er, wot_speed, wot_torque, w_fer) * w_fer)
        fer_speed_ok = w_fer >= d[du._EWMIN]
        # the preferred ER mode at the estimate, and its bus power: the correction
        mode = _preferred_er_mode_k(v, p_e, fer_speed_ok, fer_max, sup)
        vk.volt_step_row(q, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw,
                         pen_table, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor,
                         v0_mps, v1_mps, grade, ambient_c, dt, soc, rc1_v, rc2_v, temp_c,
                         prev_mode, engine_on, engine_speed, engine_torque, coolant_c,
                         catalyst_c, time_since_switch_s, mode, p_e, 1.0, True, scratch,
                         scratch_state, scratch_int, SCRATCH_COLUMN)
        p_e = clip(p_e + ((scratch[vk._O_BP, 0] + scratch[vk._O_UB, 0]) + charge_w), e_min, e_max)
        if not lit:
            p_e = fmin(p_e, sup[_CAT_HEAT_P])
        if engine_on:
            p_prev = engine_speed * engine_torque
            p_e = fmax(clip(p_e, p_prev - sup[_FALL] * dt, p_prev + sup[_RATE] * dt), e_min)
        # er_mode_by_speed at the final power, then _feasible_er_mode: the ER mode with
        # the least unmet power if the preferred one misses more than the tolerance
        mode = _preferred_er_mode_k(v, p_e, fer_speed_ok, fer_max, sup)
        pref_unmet, best_unmet, best = 0.0, 0.0, LER
        for j in range(3):
            m = LER + j
            vk.volt_step_row(q, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw,
                             pen_table, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor,
                             c_soc_factor, v0_mps, v1_mps, grade, ambient_c, dt, soc, rc1_v,
                             rc2_v, temp_c, prev_mode, engine_on, engine_speed, engine_torque,
                             coolant_c, catalyst_c, time_since_switch_s, m, p_e, 1.0, True,
                             scratch, scratch_state, scratch_int, SCRATCH_COLUMN)
            unmet = scratch[vk._O_UW, 0] + fmax(scratch[vk._O_UB, 0], 0.0)
            if j == 0 or unmet < best_unmet:
                best_unmet, best = unmet, m
            if m == mode:
                pref_unmet = unmet
        if pref_unmet > sup[_UNMET_TOL] + best_unmet:
            mode = best
        return mode, p_e, wheel, loads
    # _ev_mode
    w_b = (1.0 + d[du._K2]) * d[du._FD] * w_ax
    t_axle = wheel / fmax(w_ax, 1e-6) if w_ax > 1e-6 else 0.0
    ev1_axle_max = machine_max_torque_nm_k(mb[9], mb[10], mb[11], w_b) * (
        (1.0 + d[du._K2]) * d[du._FD])
    heavy = (t_axle > sup[_EV2_T] * ev1_axle_max) or (wheel > sup[_EV2_P] * mb[10])
    if not ev_choice:
        return (EV2 if heavy else EV1), 0.0, wheel, loads
    p1, p2, u1, u2 = 0.0, 0.0, 0.0, 0.0
    for j in range(2):
        m = EV1 + j
        vk.volt_step_row(q, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw,
                         pen_table, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor,
                         v0_mps, v1_mps, grade, ambient_c, dt, soc, rc1_v, rc2_v, temp_c,
                         prev_mode, engine_on, engine_speed, engine_torque, coolant_c,
                         catalyst_c, time_since_switch_s, m, 0.0, 1.0, True, scratch,
                         scratch_state, scratch_int, SCRATCH_COLUMN)
        pw = scratch[vk._O_BP, 0]
        unmet = scratch[vk._O_UW, 0] + fmax(scratch[vk._O_UB, 0], 0.0)
        if j == 0:
            p1, u1 = pw, unmet
        else:
            p2, u2 = pw, unmet
    return _ev_choice_k(prev_mode, heavy, p1, p2, u1, u2, sup[_UNMET_TOL],
                        sup[_EV_MARGIN]), 0.0, wheel, loads


@kernel
def _ev_choice_k(prev_mode: int, heavy: bool, p1: float, p2: float, u1: float, u2: float,
                 tol_w: float, margin_w: float) -> int:
    """Scalar kernel of :func:`_ev_choice`."""
    if u1 > u2 + tol_w:
        return EV2
    if u2 > u1 + tol_w:
        return EV1
    if heavy:
        return EV2
    if prev_mode == EV2:
        return EV1 if p1 < p2 - margin_w else EV2
    if prev_mode == EV1:
        return EV2 if p2 < p1 - margin_w else EV1
    return EV2 if p2 < p1 else EV1


@kernel
def mode_engine_power_w_k(sup, target_soc: float, engine_max_power_w: float, soc: float,
                          rule_power_w: float, wheel_w: float, loads_w: float,
                          min_power_w: float) -> float:
    """Scalar kernel of :func:`mode_engine_power_w` given the supervisor's power, the
    wheel power and the bus loads."""
    need = (fmax(wheel_w, 0.0) / sup[_PT_EFF] + loads_w
            + sup[_SOC_GAIN] * fmax(target_soc - soc, 0.0))
    need = clip(need, sup[_E_MIN], engine_max_power_w)
    return fmax(rule_power_w if rule_power_w > 0.0 else need, min_power_w)
