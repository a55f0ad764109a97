"""Chevrolet Volt Gen II style multi-mode PHEV assembly, one batched step.

Data flow (docs/design.md): cycle step -> road load -> controls (mode, engine power
request, regen fraction) -> engine operating point (optimal line, or fixed speed in
FER) -> drive unit (two planetary sets, five modes, inertia terms, limits) ->
machines MGA/MGB and their inverters -> HV bus (+ 12 V, HVAC, drive-unit
auxiliary pump with its mode-switch spike) -> battery -> engine fuel with the
thermal penalties -> coolant and catalyst temperatures -> step result.

Engine: runs in the extended-range modes (LER, FER, HER) and is off in EV1/EV2.
In FER its speed is the wheels' (x the FER ratio): outside its running window
(below 1000 rpm, e.g. at standstill, or over its top speed) it cannot run there:
it stalls (off: no fuel, no torque; flagged ``limit_hit``), and the next ER step
starts it again. A switch from off to on is an engine start (cranking penalty, and the drive unit
spins the engine up). Requested engine brake power is met on the
optimal operating line in LER/HER (free engine speed) and at the kinematic speed
in FER. All fuel, penalties included, is booked as fuel energy (LHV); what is not
brake work is engine loss (heat to coolant, exhaust and surroundings).

Engine power the vehicle cannot take: where the engine would give more power than
the wheels, the machines and the battery's charge limit can absorb (a large request
at light load, or a battery that refuses charge), the surplus would either overdrive
the axle or vanish as refused charge. The request is lowered by that surplus and
the step solved again for those rows (at most :data:`SURPLUS_PASSES` times), as the
hybrid controller limits engine torque to what the battery and machines accept; a
remainder is reported (negative ``unmet_batt_w`` or ``unmet_wheel_w``). Not covered:
axle power that comes from the engine slowing down (its rotating energy) when a
request falls faster than the machines can absorb, e.g. at steps well under 1 s;
that shows as negative ``unmet_wheel_w`` too.

Machines: their loss maps are booked whenever they spin or carry torque (the
road-load coefficients of this vehicle are derived from drag and rolling
coefficients, not a coast-down with the drive unit turning, so nothing of the
drive unit's loss is in them).

Rotating energy: the drive unit's inertia torques (``inertia_power_w``) book
I dw/dt within the step's mode. The change of its rotating kinetic energy over the
step (previous mode and engine speed at the step's start speed -> this mode and
engine speed at its end speed) also holds what they cannot: the node speeds' jump
when a mode switch changes the clutch constraints (entering FER spins the engine up
to the wheels' speed), and the engine speed change of LER/HER, which they book at
its final speed. The difference (``rotor_sync_w``) is exchanged with the HV bus by
the machines that synchronise the clutches.

Energy audit (every step): fuel energy + cells (OCV I) + unmet = battery loss +
road work + change in kinetic and potential energy + friction braking + engine
loss + machine and inverter losses + final-drive loss + change in the drive unit's
rotating kinetic energy (inertia torques + clutch sync) + accessories + HVAC +
auxiliary pump.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from evgym.config import param
from evgym.physics import battery as batt
from evgym.physics import engine as eng
from evgym.physics import planetary as du
from evgym.physics.aux_pump import AuxPumpParams, advance_switch_timer, aux_pump_power_w
from evgym.physics.auxiliaries import AuxParams, accessory_power_w, hvac_power_w
from evgym.physics.batching import take_param_rows
from evgym.physics.brakes import RegenParams, split_braking
from evgym.physics.engine_thermal import (
    CatalystParams,
    CatalystState,
    CoolantParams,
    CoolantState,
    FuelPenaltyParams,
    catalyst_step,
    coolant_step,
    exhaust_gas,
    fuel_penalties,
)
from evgym.physics.inverter import InverterParams, inverter_loss_w, inverter_phase_current_a
from evgym.physics.machine import MachineParams, machine_loss_w
from evgym.physics.road_load import RoadLoadParams, road_forces
from evgym.vehicles.bev import StepDemand
from evgym.vehicles.rows import scatter_rows, take_rows

MODE_NAMES = du.MODE_NAMES
# ASSUMPTION: fuel-to-battery efficiency of charge-sustaining charging, for SOC
# corrections (SAE J1711 style): engine ~0.35 x generator + inverter ~0.90 x battery
# ~0.95 = 0.30 J into the battery per J of fuel.
ENGINE_TO_BATTERY_EFFICIENCY = 0.30
N_MODES = 5
EV1, EV2, LER, FER, HER = du.EV1, du.EV2, du.LER, du.FER, du.HER


@dataclass(frozen=True, kw_only=True)
class ChargeSustainingParams:
    target_soc: float = param(unit="-", lo=0.0, hi=1.0,
                              doc="SOC held in charge-sustaining operation")
    band_soc: float = param(0.02, unit="-", lo=0.0, hi=0.5,
                            doc="+/- band the supervisor may use around the target")


@dataclass(frozen=True, kw_only=True)
class VoltParams:
    name: str = param(doc="vehicle name")
    road: RoadLoadParams = param(doc="road load")
    drive_unit: du.DriveUnitParams = param(doc="planetary drive unit")
    mga: MachineParams = param(doc="motor-generator A")
    mgb: MachineParams = param(doc="motor-generator B")
    tpim_a: InverterParams = param(doc="inverter of MGA")
    tpim_b: InverterParams = param(doc="inverter of MGB")
    battery: batt.BatteryParams = param(doc="traction battery")
    charge_sustaining: ChargeSustainingParams = param(doc="charge-sustaining target")
    aux_pump: AuxPumpParams = param(doc="drive-unit auxiliary pump")
    engine: eng.EngineParams = param(doc="engine")
    coolant: CoolantParams = param(doc="engine coolant")
    catalyst: CatalystParams = param(doc="three-way catalyst")
    penalties: FuelPenaltyParams = param(doc="thermal and transient fuel penalties")
    regen: RegenParams = param(doc="regenerative braking")
    aux: AuxParams = param(doc="12 V and HVAC loads")
    description: str = param("", doc="free text")
    source: str = param("", doc="where the parameters came from")

    def __post_init__(self):
        cs, b = self.charge_sustaining, self.battery
        if not b.soc_min < cs.target_soc < b.soc_max:
            raise ValueError(f"charge_sustaining.target_soc ({cs.target_soc:g}) must lie inside "
                             f"the battery's usable window (soc_min {b.soc_min:g}, soc_max "
                             f"{b.soc_max:g})")
        if abs(self.engine.inertia_kgm2 - self.drive_unit.engine_inertia_kgm2) > 1e-12:
            raise ValueError(
                "engine.inertia_kgm2 and drive_unit.engine_inertia_kgm2 must agree (one "
                f"engine inertia), got {self.engine.inertia_kgm2} and "
                f"{self.drive_unit.engine_inertia_kgm2}")


class VoltState(NamedTuple):
    battery: batt.BatteryState
    mode: np.ndarray  # int
    engine_on: np.ndarray  # bool
    engine_speed_radps: np.ndarray
    engine_torque_nm: np.ndarray
    coolant_c: np.ndarray
    catalyst_c: np.ndarray
    time_since_switch_s: np.ndarray


class VoltControls(NamedTuple):
    mode: np.ndarray  # int 0..4 (EV1, EV2, LER, FER, HER)
    engine_power_w: np.ndarray  # requested engine brake power (ER modes)
    regen_fraction: np.ndarray  # 0..1 share of braking to regenerate


class VoltStepResult(NamedTuple):
    # road side (W at the wheels)
    wheel_power_w: np.ndarray
    rolling_power_w: np.ndarray
    aero_power_w: np.ndarray
    grade_power_w: np.ndarray
    kinetic_power_w: np.ndarray
    friction_brake_w: np.ndarray
    axle_power_w: np.ndarray  # delivered by the drive unit (signed)
    # mode and engine
    mode: np.ndarray
    switched: np.ndarray
    engine_on: np.ndarray
    engine_started: np.ndarray
    engine_speed_radps: np.ndarray
    engine_torque_nm: np.ndarray
    engine_power_w: np.ndarray  # brake power
    fuel_base_gps: np.ndarray  # steady-state map fuel rate
    fuel_g: np.ndarray  # all fuel of the step, penalties included
    fuel_power_w: np.ndarray  # fuel_g x LHV / dt
    engine_loss_w: np.ndarray  # fuel power - brake power
    pen_catalyst_g: np.ndarray
    pen_cold_start_g: np.ndarray
    pen_cranking_g: np.ndarray
    pen_transient_g: np.ndarray
    coolant_c: np.ndarray
    catalyst_c: np.ndarray
    # drive unit and machines
    mga_speed_radps: np.ndarray
    mga_torque_nm: np.ndarray
    mgb_speed_radps: np.ndarray
    mgb_torque_nm: np.ndarray
    mga_loss_w: np.ndarray
    mgb_loss_w: np.ndarray
    tpim_a_loss_w: np.ndarray
    tpim_b_loss_w: np.ndarray
    final_drive_loss_w: np.ndarray
    inertia_power_w: np.ndarray
    rotor_sync_w: np.ndarray  # rotating energy change the inertia torques did not book
    limit_hit: np.ndarray
    # electrical
    accessory_w: np.ndarray
    hvac_w: np.ndarray
    aux_pump_w: np.ndarray
    batt_power_w: np.ndarray
    batt_current_a: np.ndarray
    batt_voltage_v: np.ndarray
    batt_loss_w: np.ndarray
    cell_power_w: np.ndarray
    soc: np.ndarray
    batt_temp_c: np.ndarray
    # not delivered
    unmet_wheel_w: np.ndarray
    unmet_batt_w: np.ndarray

    @property
    def unmet_power_w(self):
        return self.unmet_wheel_w + np.maximum(self.unmet_batt_w, 0.0)

    @property
    def penalty_g(self):
        return (self.pen_catalyst_g + self.pen_cold_start_g + self.pen_cranking_g
                + self.pen_transient_g)


VOLT_AUDIT_SOURCES = ("fuel_power_w", "cell_power_w", "unmet_wheel_w", "unmet_batt_w")
VOLT_AUDIT_SINKS = (
    "batt_loss_w", "rolling_power_w", "aero_power_w", "grade_power_w", "kinetic_power_w",
    "friction_brake_w", "engine_loss_w", "mga_loss_w", "mgb_loss_w", "tpim_a_loss_w",
    "tpim_b_loss_w", "final_drive_loss_w", "inertia_power_w", "rotor_sync_w", "accessory_w",
    "hvac_w", "aux_pump_w",
)


def initial_state(p: VoltParams, batch: int, soc=0.9, temp_c=22.0, coolant_c=None,
                  catalyst_c=None, mode=EV1) -> VoltState:
    """Engine off and, unless given, coolant and catalyst at ``temp_c`` (a cold start)."""
    def full(x):
        return np.broadcast_to(np.asarray(x, dtype=float), (batch,)).copy()

    return VoltState(
        battery=batt.initial_state(p.battery, soc, temp_c, batch=batch),
        mode=np.broadcast_to(np.asarray(mode, dtype=np.int64), (batch,)).copy(),
        engine_on=np.zeros(batch, dtype=bool),
        engine_speed_radps=np.zeros(batch), engine_torque_nm=np.zeros(batch),
        coolant_c=full(temp_c if coolant_c is None else coolant_c),
        catalyst_c=full(temp_c if catalyst_c is None else catalyst_c),
        time_since_switch_s=np.full(batch, 1e3),
    )


def warm_state(p: VoltParams, batch: int, soc, temp_c=22.0) -> VoltState:
    """Warm engine: coolant at the thermostat, catalyst well above light-off."""
    return initial_state(p, batch, soc=soc, temp_c=temp_c, coolant_c=p.coolant.thermostat_c,
                         catalyst_c=max(2.0 * p.penalties.catalyst_light_off_c, 500.0))


def _machine_electrical(m: MachineParams, inv: InverterParams, w, t, v_dc):
    active = (np.abs(w) > 1e-6) | (np.abs(t) > 1e-9)
    loss = np.where(active, machine_loss_w(m, w, t), 0.0)
    inv_loss = inverter_loss_w(inv, inverter_phase_current_a(m, w, t, v_dc, loss), v_dc, active)
    return t * w + loss + inv_loss, loss, inv_loss


def engine_request(p: VoltParams, mode, axle_speed_radps, power_w):
    """(speed, torque) the engine is asked for: optimal line in LER/HER, FER speed."""
    pw = np.clip(np.asarray(power_w, dtype=float), 0.0, p.drive_unit.engine_max_power_w)
    w_ool, t_ool = eng.ool_point(p.engine, pw)
    w_fer = p.drive_unit.fer_engine_ratio * np.asarray(axle_speed_radps, dtype=float)
    fer = mode == FER
    w_req = np.where(fer, w_fer, w_ool)
    t_req = np.where(fer, pw / np.maximum(w_fer, 1.0), t_ool)
    w_req = du.mode_engine_speed_radps(p.drive_unit, p.mga, p.mgb, mode, axle_speed_radps,
                                       w_req)
    t_req = np.minimum(t_req, eng.max_torque_nm(p.engine, w_req))
    er = mode >= LER
    return np.where(er, w_req, 0.0), np.where(er, np.maximum(t_req, 0.0), 0.0)


# Engine-surplus limiter (module doc): re-solves at most this many times, and leaves a
# step whose surplus is below the tolerance. Each pass lowers the brake power by the
# surplus / SURPLUS_PATH_EFFICIENCY: ASSUMPTION, a little below the generating path's
# efficiency (engine brake -> DC bus through a machine and its inverter, ~0.85-0.9),
# so that a pass rather takes off slightly too much (the battery then takes a little
# less than its limit) than too little.
SURPLUS_PASSES = 4
SURPLUS_TOL_W = 1.0
SURPLUS_PATH_EFFICIENCY = 0.8


def engine_surplus_w(res: VoltStepResult) -> np.ndarray:
    """Engine power no one takes in a step (W, >= 0): charge the battery refused, and
    axle power above the wheels' demand in traction; zero with the engine off."""
    refused = np.maximum(-res.unmet_batt_w, 0.0)
    overdrive = np.where(res.wheel_power_w >= 0.0,
                         np.maximum(res.axle_power_w - res.wheel_power_w, 0.0), 0.0)
    return np.where(res.engine_on, refused + overdrive, 0.0)


def volt_step(p: VoltParams, state: VoltState, demand: StepDemand,
              controls: VoltControls, *, limit_surplus: bool = True
              ) -> tuple[VoltStepResult, VoltState]:
    """Advance every vehicle of the batch by one step of ``demand.dt_s``.

    Rows whose engine would give more than the vehicle can take are solved again
    with the request lowered by the surplus (module doc, "Engine power the vehicle
    cannot take"). ``limit_surplus=False`` leaves every request as given (the
    surplus is then reported as refused charge or axle overdrive): the DP prices
    each of its controls as one fixed engine operating point, so it uses that."""
    res, nxt = _volt_step_once(p, state, demand, controls)
    if not limit_surplus:
        return res, nxt
    prev_p = prev_s = None
    for _ in range(SURPLUS_PASSES):
        surplus = engine_surplus_w(res)
        idx = np.flatnonzero(surplus > SURPLUS_TOL_W)
        if idx.size == 0:
            break
        n = surplus.shape[0]
        mode = np.broadcast_to(controls.mode, (n,))
        regen = np.broadcast_to(controls.regen_fraction, (n,))
        power, s_now = res.engine_power_w[idx], surplus[idx]
        # first pass: surplus / path efficiency; then a secant step on each row's own
        # surplus-vs-power slope (overdrive through a split mode changes less than
        # one for one with the engine power)
        step = s_now / SURPLUS_PATH_EFFICIENCY
        if prev_p is not None:
            slope = (prev_s[idx] - s_now) / np.maximum(prev_p[idx] - power, 1e-9)
            step = np.where(slope > 0.05, s_now / np.maximum(slope, 0.05), step)
        prev_p, prev_s = res.engine_power_w.copy(), surplus
        sub = VoltControls(mode=mode[idx], engine_power_w=np.maximum(power - step, 0.0),
                           regen_fraction=regen[idx])
        # the parameters too: a batched leaf (a perturbed parameter set per row) must
        # come at the same rows as the states
        r2, n2 = _volt_step_once(take_param_rows(p, idx, n), take_rows(state, idx),
                                 take_rows(demand, idx), sub)
        res, nxt = scatter_rows(res, idx, r2), scatter_rows(nxt, idx, n2)
    return res, nxt


def _volt_step_once(p: VoltParams, state: VoltState, demand: StepDemand,
                    controls: VoltControls) -> tuple[VoltStepResult, VoltState]:
    """One solve of :func:`volt_step` at the controls as given."""
    dt = demand.dt_s
    v = demand.v_mean_mps
    mode = np.clip(np.asarray(controls.mode, dtype=np.int64), 0, N_MODES - 1)
    f = road_forces(p.road, v, demand.accel_mps2, demand.grade, demand.ambient_c)
    wheel = f.total_n * v
    m_eq = p.road.mass_kg * (1.0 + p.road.rotating_mass_fraction)
    kinetic = 0.5 * m_eq * (demand.v1_mps**2 - demand.v0_mps**2) / dt
    r = p.drive_unit.wheel_radius_m
    w_ax = v / r
    acc_ax = demand.accel_mps2 / r
    w_ax_safe = np.maximum(w_ax, 1e-9)

    # what the drive unit is asked for at the axle: traction, or the regen share
    loads = accessory_power_w(p.aux, v.shape) + hvac_power_w(p.aux, demand.ambient_c)
    _, p_ch_max = batt.power_limits_w(p.battery, state.battery, dt)
    braking = wheel < 0.0
    regen_target = split_braking(p.regen, wheel, v, controls.regen_fraction,
                                 state.battery.soc)
    regen_target = np.maximum(regen_target, -(p_ch_max + loads))  # the bus cannot take more
    axle_req_w = np.where(braking, regen_target, wheel)
    t_axle_req = np.where(w_ax > 1e-6, axle_req_w / w_ax_safe, 0.0)

    # engine operating request and its speed change (spin-up on a start)
    w_e_req, t_e_req = engine_request(p, mode, w_ax, controls.engine_power_w)
    acc_e = (w_e_req - state.engine_speed_radps) / dt
    v_dc = batt.pack_ocv_v(p.battery, state.battery.soc, state.battery.temp_c)
    res = du.solve_torques(
        p.drive_unit, p.mga, p.mgb, mode, w_ax, t_axle_req, w_e_req, t_e_req, acc_ax, acc_e,
        engine_max_torque_nm=eng.max_torque_nm(p.engine, w_e_req),
        inverters=(p.tpim_a, p.tpim_b), dc_voltage_v=v_dc)

    axle_w = res.output_torque_nm * w_ax
    # the solver never delivers more than requested, so both are >= 0 up to rounding
    unmet_wheel = np.where(braking, 0.0, wheel - axle_w)
    friction = np.where(braking, axle_w - wheel, 0.0)

    # machines and inverters
    pa, a_loss, a_inv = _machine_electrical(p.mga, p.tpim_a, res.mga_speed_radps,
                                            res.mga_torque_nm, v_dc)
    pb, b_loss, b_inv = _machine_electrical(p.mgb, p.tpim_b, res.mgb_speed_radps,
                                            res.mgb_torque_nm, v_dc)

    # mode switch, pump, engine events
    switched = mode != state.mode
    t_switch = advance_switch_timer(state.mode, mode, state.time_since_switch_s, dt)
    pump = aux_pump_power_w(p.aux_pump, mode, res.output_torque_nm, v, t_switch, dt)
    # the engine runs in the ER modes, where its speed lies in its running window: FER
    # ties it to the wheels, and below 1000 rpm (or over its top speed) it cannot run
    # there (a stall: no fuel, no torque; the next ER step is a start)
    on = (mode >= LER) & (res.engine_max_torque_nm > 0.0)
    started = on & ~state.engine_on
    w_e, t_e = res.engine_speed_radps, np.where(on, res.engine_torque_nm, 0.0)
    base_gps = eng.fuel_rate_gps(p.engine, w_e, t_e, on)
    running_before = on & state.engine_on
    pens = fuel_penalties(
        p.penalties, p.engine, base_gps, on, started, state.coolant_c, state.catalyst_c,
        start_speed_radps=np.where(started, np.maximum(w_e, 1.0), 1.0),
        d_speed_radps=np.where(running_before, w_e - state.engine_speed_radps, 0.0),
        d_torque_nm=np.where(running_before, t_e - state.engine_torque_nm, 0.0))
    fuel_g = base_gps * dt + pens.total_g(dt)
    lhv = p.engine.fuel_lhv_j_per_kg
    fuel_w = fuel_g * 1e-3 * lhv / dt
    brake_w = t_e * w_e
    engine_loss = fuel_w - brake_w

    # thermal states
    _, cool_next = coolant_step(p.coolant, CoolantState(state.coolant_c), fuel_w,
                                demand.ambient_c, dt)
    exhaust = exhaust_gas(p.catalyst, p.coolant, fuel_g / dt, brake_w, lhv)
    _, cat_next = catalyst_step(p.catalyst, CatalystState(state.catalyst_c), exhaust, v,
                                demand.ambient_c, dt)

    # rotating energy: the drive unit's kinetic energy at the end of the step minus at
    # its start (previous mode and engine speed at the step's start speed). The inertia
    # torques above book I dw/dt within this step's mode; at a mode switch the node
    # speeds jump (a new clutch constraint), and in LER/HER they book the engine's
    # speed change at its final speed. What they leave out the machines exchange
    # with the bus, as they synchronise the oncoming clutch (an ASSUMPTION: at no
    # extra machine loss). Without it a DP cycled HER <-> FER for free energy.
    ke0 = du.rotating_energy_j(p.drive_unit, p.mga, p.mgb, state.mode, demand.v0_mps / r,
                               state.engine_speed_radps)
    ke1 = du.rotating_energy_j(p.drive_unit, p.mga, p.mgb, mode, demand.v1_mps / r,
                               np.where(on, w_e, 0.0))
    sync = (ke1 - ke0) / dt - res.inertia_power_w

    # bus and battery
    request = pa + pb + loads + pump + sync
    res_b, next_b = batt.battery_step(p.battery, state.battery, request, demand.ambient_c, dt)
    hvac = hvac_power_w(p.aux, demand.ambient_c)

    result = VoltStepResult(
        wheel_power_w=wheel, rolling_power_w=f.rolling_n * v, aero_power_w=f.aero_n * v,
        grade_power_w=f.grade_n * v, kinetic_power_w=kinetic, friction_brake_w=friction,
        axle_power_w=axle_w, mode=mode, switched=switched, engine_on=on,
        engine_started=started, engine_speed_radps=w_e, engine_torque_nm=t_e,
        engine_power_w=brake_w, fuel_base_gps=base_gps, fuel_g=fuel_g, fuel_power_w=fuel_w,
        engine_loss_w=engine_loss, pen_catalyst_g=pens.catalyst_heating_gps * dt,
        pen_cold_start_g=pens.cold_start_gps * dt, pen_cranking_g=pens.cranking_g,
        pen_transient_g=pens.transient_g, coolant_c=cool_next.temp_c,
        catalyst_c=cat_next.temp_c, mga_speed_radps=res.mga_speed_radps,
        mga_torque_nm=res.mga_torque_nm, mgb_speed_radps=res.mgb_speed_radps,
        mgb_torque_nm=res.mgb_torque_nm, mga_loss_w=a_loss, mgb_loss_w=b_loss,
        tpim_a_loss_w=a_inv, tpim_b_loss_w=b_inv, final_drive_loss_w=res.final_drive_loss_w,
        inertia_power_w=res.inertia_power_w, rotor_sync_w=sync, limit_hit=res.limits.any,
        accessory_w=loads - hvac, hvac_w=hvac, aux_pump_w=pump,
        batt_power_w=res_b.power_w, batt_current_a=res_b.current_a,
        batt_voltage_v=res_b.voltage_v, batt_loss_w=res_b.loss_w,
        cell_power_w=res_b.cell_power_w, soc=next_b.soc, batt_temp_c=next_b.temp_c,
        unmet_wheel_w=unmet_wheel, unmet_batt_w=res_b.unmet_w,
    )
    next_state = VoltState(
        battery=next_b, mode=mode, engine_on=on, engine_speed_radps=np.where(on, w_e, 0.0),
        engine_torque_nm=t_e, coolant_c=cool_next.temp_c, catalyst_c=cat_next.temp_c,
        time_since_switch_s=t_switch)
    return result, next_state
