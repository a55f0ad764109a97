"""Battery-electric vehicle assembly (single- or multi-speed), one batched step.

Data flows one way (docs/design.md): cycle step -> road load -> controls (gear,
regen fraction) -> gearbox -> machine envelope and losses -> inverter ->
electrical bus (+ accessories, HVAC) -> battery -> step result.

Conventions: arrays carry a leading batch axis; the machine's no-torque spin
losses are not booked because the coast-down ABC coefficients already contain
them (the Bolt is coasted down with its machine and reduction gears turning,
bolt_bev_model_validated), so the machine and inverter draw nothing while the
torque is zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from evgym.config import param
from evgym.physics import battery as batt
from evgym.physics.auxiliaries import AuxParams, accessory_power_w, hvac_power_w
from evgym.physics.brakes import RegenParams, split_braking
from evgym.physics.gearbox import GearboxParams, gear_efficiency, gear_ratio
from evgym.physics.inverter import InverterParams, inverter_loss_w, inverter_phase_current_a
from evgym.physics.machine import (
    MachineParams,
    machine_loss_w,
    max_torque_nm,
)
from evgym.physics.road_load import RoadLoadParams, road_forces


@dataclass(frozen=True, kw_only=True)
class BEVParams:
    name: str = param(doc="vehicle name")
    road: RoadLoadParams = param(doc="road load")
    gearbox: GearboxParams = param(doc="gearbox")
    machine: MachineParams = param(doc="traction machine")
    inverter: InverterParams = param(doc="traction inverter")
    battery: batt.BatteryParams = param(doc="traction battery")
    regen: RegenParams = param(doc="regenerative braking")
    aux: AuxParams = param(doc="auxiliary loads")
    description: str = param("", doc="free text")
    source: str = param("", doc="where the parameters came from")
    fit_logs: tuple[str, ...] = param((), doc="names of the logs the fitted parameters were "
                                              "fitted on (evgym validate holds the others out)")

    @property
    def n_gears(self) -> int:
        return self.gearbox.n_gears


class BEVState(NamedTuple):
    battery: batt.BatteryState
    gear: np.ndarray  # int, index into gearbox.ratios
    time_in_gear_s: np.ndarray


class StepDemand(NamedTuple):
    """What the cycle asks of one step (batch arrays)."""

    v0_mps: np.ndarray
    v1_mps: np.ndarray
    grade: np.ndarray
    ambient_c: np.ndarray
    dt_s: float
    # heater + A/C electrical power the step is given (W, e.g. a log's measured
    # climate power); None: the vehicle's ambient-temperature HVAC model decides
    hvac_w: np.ndarray | None = None

    @property
    def v_mean_mps(self):
        return 0.5 * (self.v0_mps + self.v1_mps)

    @property
    def accel_mps2(self):
        return (self.v1_mps - self.v0_mps) / self.dt_s


class BEVControls(NamedTuple):
    gear: np.ndarray  # requested gear index (int)
    regen_fraction: np.ndarray  # 0..1 share of braking to regenerate


class BEVStepResult(NamedTuple):
    # road side (W, at the wheels)
    wheel_power_w: np.ndarray
    rolling_power_w: np.ndarray
    aero_power_w: np.ndarray
    grade_power_w: np.ndarray
    kinetic_power_w: np.ndarray  # 1/2 m_eq (v1^2 - v0^2) / dt, computed independently
    friction_brake_w: np.ndarray  # >= 0, dissipated
    regen_wheel_w: np.ndarray  # <= 0, regenerative share at the wheels
    # drivetrain
    gear: np.ndarray
    gear_overridden: np.ndarray  # requested gear infeasible (overspeed) -> replaced
    shifted: np.ndarray
    sync_power_w: np.ndarray  # rotor synchronisation on shifts
    gearbox_loss_w: np.ndarray
    mot_speed_radps: np.ndarray
    mot_torque_nm: np.ndarray
    mot_loss_w: np.ndarray
    inv_loss_w: np.ndarray
    # electrical
    accessory_w: np.ndarray
    hvac_w: np.ndarray
    batt_power_w: np.ndarray  # terminal, discharge +
    batt_current_a: np.ndarray
    batt_voltage_v: np.ndarray
    batt_loss_w: np.ndarray
    cell_power_w: np.ndarray  # OCV * I
    soc: np.ndarray  # after the step
    batt_temp_c: np.ndarray
    # what could not be delivered
    unmet_wheel_w: np.ndarray  # traction the machine could not give (>= 0)
    unmet_batt_w: np.ndarray  # requested minus delivered terminal power (signed)

    @property
    def unmet_power_w(self):
        """Demand not met (W >= 0): traction shortfall plus battery discharge shortfall."""
        return self.unmet_wheel_w + np.maximum(self.unmet_batt_w, 0.0)


def initial_state(p: BEVParams, batch: int, soc=0.9, temp_c=20.0, gear=0) -> BEVState:
    return BEVState(
        battery=batt.initial_state(p.battery, soc, temp_c, batch=batch),
        gear=np.broadcast_to(np.asarray(gear, dtype=np.int64), (batch,)).copy(),
        time_in_gear_s=np.zeros(batch),
    )


def feasible_gear(p: BEVParams, requested, v_mps) -> tuple[np.ndarray, np.ndarray]:
    """Requested gear, or the nearest higher gear that keeps the machine in speed.

    Returns (gear, overridden). If no gear is feasible the highest gear is used
    (the machine envelope then gives zero torque and the demand is unmet).
    """
    req = np.clip(np.asarray(requested, dtype=np.int64), 0, p.n_gears - 1)
    ratios = np.asarray(p.gearbox.ratios)
    # a gear axis after the batch: batched parameters (one value per row) get one too
    radius = np.asarray(p.gearbox.wheel_radius_m, dtype=float)[..., None]
    w_max = np.asarray(p.machine.max_speed_radps, dtype=float)[..., None]
    speeds = np.asarray(v_mps, dtype=float)[..., None] / radius * ratios
    ok = speeds <= w_max * (1.0 + 1e-9)
    idx = np.arange(p.n_gears)
    candidates = ok & (idx >= req[..., None])
    first = np.where(candidates.any(axis=-1), np.argmax(candidates, axis=-1), p.n_gears - 1)
    gear = np.where(np.take_along_axis(ok, req[..., None], axis=-1)[..., 0], req, first)
    return gear, gear != req


def _traction_electrical_w(p: BEVParams, w, torque, v_dc):
    loss = machine_loss_w(p.machine, w, torque)
    inv = inverter_loss_w(p.inverter, inverter_phase_current_a(p.machine, w, torque, v_dc, loss),
                          v_dc, np.abs(torque) > 1e-9)
    loss = np.where(np.abs(torque) > 1e-9, loss, 0.0)
    return torque * w + loss + inv, loss, inv


def bev_step(p: BEVParams, state: BEVState, demand: StepDemand,
             controls: BEVControls) -> tuple[BEVStepResult, BEVState]:
    """Advance every vehicle of the batch by one step of ``demand.dt_s``."""
    dt = demand.dt_s
    v = demand.v_mean_mps
    extra = p.gearbox.extra_mass_kg
    f = road_forces(p.road, v, demand.accel_mps2, demand.grade, demand.ambient_c, extra)
    wheel = f.total_n * v
    m_eq = (p.road.mass_kg + extra) * (1.0 + p.road.rotating_mass_fraction)
    kinetic = 0.5 * m_eq * (demand.v1_mps**2 - demand.v0_mps**2) / dt

    # gear and rotor synchronisation (at the step's start speed)
    gear, overridden = feasible_gear(p, controls.gear, np.maximum(demand.v0_mps, demand.v1_mps))
    shifted = gear != state.gear
    r_old, r_new = gear_ratio(p.gearbox, state.gear), gear_ratio(p.gearbox, gear)
    w0 = demand.v0_mps / p.gearbox.wheel_radius_m
    sync = 0.5 * p.machine.rotor_inertia_kgm2 * w0**2 * (r_new**2 - r_old**2) / dt

    w = v / p.gearbox.wheel_radius_m * r_new
    eta = gear_efficiency(p.gearbox, gear)
    t_max = max_torque_nm(p.machine, w)
    w_safe = np.maximum(w, 1e-9)
    moving = w > 1e-6

    # traction side
    traction = np.maximum(wheel, 0.0)
    mech_req = traction / eta
    t_trac = np.where(moving, mech_req / w_safe, 0.0)
    t_trac_c = np.clip(t_trac, -t_max, t_max)

    # braking side: regen target, limited by machine torque and battery charge power
    brake = np.minimum(wheel, 0.0)
    regen_target = split_braking(p.regen, brake, v, controls.regen_fraction,
                                 state.battery.soc)
    t_regen = np.where(moving, regen_target * eta / w_safe, 0.0)
    t_regen = np.maximum(t_regen, -t_max)
    v_dc = batt.pack_ocv_v(p.battery, state.battery.soc, state.battery.temp_c)
    _, p_ch_max = batt.power_limits_w(p.battery, state.battery, dt)
    hvac = (hvac_power_w(p.aux, demand.ambient_c) if demand.hvac_w is None
            else np.broadcast_to(np.asarray(demand.hvac_w, dtype=float), v.shape))
    loads = accessory_power_w(p.aux, v.shape) + hvac
    charge_floor = -(p_ch_max + loads + sync)  # most negative traction power the bus takes
    # If the bus cannot take the regenerated power, solve f(x) = loss(-x) - x w - floor = 0
    # for the braking torque x = -T >= 0 by Newton's method. f is convex in x, so
    # starting on the safe side (x0 from the no-torque loss, f(x0) >= 0) every
    # iterate stays at or below the root: the bus is never asked to take too much.
    elec, _, _ = _traction_electrical_w(p, w, t_regen, v_dc)
    over = (elec < charge_floor) & (t_regen < 0)

    if np.any(over):  # skipped on the (common) steps where nothing is limited
        def bus_loss(x):
            _, m_loss, i_loss = _traction_electrical_w(p, w, -x, v_dc)
            return m_loss + i_loss

        x = np.maximum((-charge_floor + bus_loss(np.zeros_like(w))) / w_safe, 0.0)
        x = np.minimum(x, -t_regen)
        h = 1e-3
        for _ in range(4):  # fixed count, batched
            resid = bus_loss(x) - x * w - charge_floor
            slope = (bus_loss(x + h) - bus_loss(np.maximum(x - h, 0.0))) / (
                h + np.minimum(x, h)) - w
            step = np.where(slope < -1e-9, -resid / np.minimum(slope, -1e-9), 0.0)
            x = np.clip(x + step, 0.0, -t_regen)
        t_regen = np.where(over, -x, t_regen)

    braking = wheel < 0.0
    torque = np.where(braking, t_regen, t_trac_c)
    mech = torque * w
    through = mech  # what the gearbox passes towards the wheels
    at_wheel = np.where(through >= 0.0, through * eta, through / eta)
    gb_loss = np.abs(through - at_wheel)
    unmet_wheel = np.where(braking, 0.0, np.maximum(wheel - at_wheel, 0.0))
    regen_wheel = np.where(braking, at_wheel, 0.0)
    friction = np.where(braking, at_wheel - wheel, 0.0)

    elec, mot_loss, inv_loss = _traction_electrical_w(p, w, torque, v_dc)
    # what the bus cannot take of an upshift's rotor energy is burnt in the synchroniser
    sync_bus = np.maximum(sync, -np.maximum(p_ch_max + loads + elec, 0.0))
    gb_loss = gb_loss + (sync_bus - sync)
    request = elec + loads + sync_bus
    res_b, next_b = batt.battery_step(p.battery, state.battery, request, demand.ambient_c, dt)
    result = BEVStepResult(
        wheel_power_w=wheel, rolling_power_w=f.rolling_n * v, aero_power_w=f.aero_n * v,
        grade_power_w=f.grade_n * v, kinetic_power_w=kinetic, friction_brake_w=friction,
        regen_wheel_w=regen_wheel, gear=gear, gear_overridden=overridden, shifted=shifted,
        sync_power_w=sync, gearbox_loss_w=gb_loss, mot_speed_radps=w, mot_torque_nm=torque,
        mot_loss_w=mot_loss, inv_loss_w=inv_loss, accessory_w=loads - hvac, hvac_w=hvac,
        batt_power_w=res_b.power_w, batt_current_a=res_b.current_a,
        batt_voltage_v=res_b.voltage_v, batt_loss_w=res_b.loss_w,
        cell_power_w=res_b.cell_power_w, soc=next_b.soc, batt_temp_c=next_b.temp_c,
        unmet_wheel_w=unmet_wheel, unmet_batt_w=res_b.unmet_w,
    )
    next_state = BEVState(battery=next_b, gear=gear,
                          time_in_gear_s=np.where(shifted, dt, state.time_in_gear_s + dt))
    return result, next_state
