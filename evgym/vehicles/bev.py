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
from evgym.physics.auxiliaries import AuxParams, hvac_with_warmup_w_k
from evgym.physics.batching import parameter_rows, per_object_cache
from evgym.physics.brakes import RegenParams, split_braking_w_k
from evgym.physics.compiled import clip, fmax, fmin, inline_kernel, kernel, run_rows
from evgym.physics.gearbox import GearboxParams
from evgym.physics.inverter import InverterParams, inverter_loss_w_k, inverter_phase_current_a_k
from evgym.physics.machine import MachineParams, machine_loss_w_k, max_torque_nm_k
from evgym.physics.road_load import RoadLoadParams, road_forces_n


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
    # time since the trip started at the step's start (s; one for the batch or per
    # row), for the cabin warm-up of the HVAC model; None: unknown, no warm-up
    trip_time_s: np.ndarray | float | None = None
    # cabin temperature at the trip's start (degC per row, e.g. a log's); None or
    # NaN: soaked at the ambient
    cabin0_c: np.ndarray | None = None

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


# ----------------------------------------------------------------- parameter rows
#
# The compiled step takes the scalar parameters of a BEVParams as one float64 row per
# parameter set (BEV_ROW names them, in order; a batched parameter object, whose
# numeric leaves are arrays over the batch, gives one row per vehicle) and the
# gearbox and battery tables as arrays. Derived values (torque constant, battery
# capacity in C, heat capacity) come from the parameter objects' own properties.

_ROAD_FIELDS = ("a_n", "b_n_per_mps", "c_n_per_mps2", "c_ref_temp_c", "mass_kg",
                "rotating_mass_fraction", "air_density_correction", "air_density_exponent",
                "rolling_temp_coeff_per_c", "rolling_ref_temp_c", "headwind_mps",
                "grade_offset")
_MACHINE_FIELDS = ("torque_constant_nm_per_a", "field_weakening_speed_radps",
                   "field_weakening_current_a", "stator_resistance_ohm",
                   "hysteresis_w_per_radps", "eddy_w_per_radps2", "windage_w_per_radps3",
                   "constant_loss_w", "loss_scale", "peak_torque_nm", "peak_power_w",
                   "max_speed_radps", "rotor_inertia_kgm2")
_INVERTER_FIELDS = ("constant_loss_w", "linear_loss_w_per_a", "quadratic_loss_w_per_a2",
                    "reference_voltage_v")
_REGEN_FIELDS = ("cutoff_speed_mps", "full_speed_mps", "soc_max")
_AUX_FIELDS = ("accessory_w", "hvac_enabled", "heater_off_above_c", "heater_w_per_c",
               "heater_max_w", "ac_on_above_c", "ac_w_per_c", "ac_max_w",
               "cabin_heat_capacity_j_per_k", "cabin_warmup_tau_s", "cabin_setpoint_c")
_GEARBOX_FIELDS = ("extra_mass_kg", "wheel_radius_m", "extra_loss_fraction")

BEV_ROW = (tuple(f"road.{f}" for f in _ROAD_FIELDS)
           + tuple(f"gearbox.{f}" for f in _GEARBOX_FIELDS)
           + tuple(f"machine.{f}" for f in _MACHINE_FIELDS)
           + tuple(f"inverter.{f}" for f in _INVERTER_FIELDS)
           + tuple(f"regen.{f}" for f in _REGEN_FIELDS)
           + tuple(f"aux.{f}" for f in _AUX_FIELDS)
           + tuple(f"battery.{f}" for f in batt.BATTERY_ROW))
_RD = 0
_GB = _RD + len(_ROAD_FIELDS)
_MC = _GB + len(_GEARBOX_FIELDS)
_IV = _MC + len(_MACHINE_FIELDS)
_RG = _IV + len(_INVERTER_FIELDS)
_AX = _RG + len(_REGEN_FIELDS)
_BT = _AX + len(_AUX_FIELDS)
_NROW = _BT + len(batt.BATTERY_ROW)


class BEVKernelParams(NamedTuple):
    """A :class:`BEVParams` as the compiled step takes it."""

    rows: np.ndarray  # (1 or B, len(BEV_ROW)) float64
    ratios: np.ndarray
    efficiencies: np.ndarray
    ocv_soc: np.ndarray
    ocv_cell_v: np.ndarray
    rc_soc: np.ndarray
    r_soc_factor: np.ndarray
    c_soc_factor: np.ndarray


@per_object_cache
def kernel_params(p: BEVParams) -> BEVKernelParams:
    """The compiled step's view of ``p`` (built once per parameter object, then cached).

    Batched leaves (arrays over the batch, :func:`evgym.physics.batching.is_batched_leaf`)
    give one row each; ``ValueError`` if batched leaves disagree on the batch size.
    """
    values = ([getattr(p.road, f) for f in _ROAD_FIELDS]
              + [getattr(p.gearbox, f) for f in _GEARBOX_FIELDS]
              + [getattr(p.machine, f) for f in _MACHINE_FIELDS]
              + [getattr(p.inverter, f) for f in _INVERTER_FIELDS]
              + [getattr(p.regen, f) for f in _REGEN_FIELDS]
              + [getattr(p.aux, f) for f in _AUX_FIELDS]
              + batt.battery_row(p.battery))
    tables = [np.ascontiguousarray(p.gearbox.ratios, dtype=float),
              np.ascontiguousarray(p.gearbox.efficiencies, dtype=float),
              *batt.battery_tables(p.battery)]
    return BEVKernelParams(parameter_rows(values, BEV_ROW, "BEV"), *tables)


# ----------------------------------------------------------------- compiled kernels

@inline_kernel
def feasible_gear_k(ratios, wheel_radius_m: float, max_speed_radps: float, requested: int,
                    v_mps: float):
    """Scalar kernel of :func:`feasible_gear`: (gear, overridden)."""
    n = ratios.shape[0]
    req = min(max(requested, 0), n - 1)
    w_lim = max_speed_radps * (1.0 + 1e-9)
    if v_mps / wheel_radius_m * ratios[req] <= w_lim:
        return req, False
    for g in range(req, n):
        if v_mps / wheel_radius_m * ratios[g] <= w_lim:
            return g, g != req
    return n - 1, n - 1 != req


@kernel
def _feasible_gear_batch(rows, ratios, requested, v_mps, gear_out, overridden_out):
    shared = rows.shape[0] == 1
    for i in range(v_mps.shape[0]):
        q = rows[0] if shared else rows[i]
        g, o = feasible_gear_k(ratios, q[_GB + 1], q[_MC + 11], requested[i], v_mps[i])
        gear_out[i] = g
        overridden_out[i] = o


@kernel
def _traction_electrical_w_k(q, w: float, torque: float, v_dc: float):
    """(electrical power, machine loss, inverter loss) W at machine speed and torque."""
    m = _MC
    loss = machine_loss_w_k(q[m], q[m + 1], q[m + 2], q[m + 3], q[m + 4], q[m + 5], q[m + 6],
                            q[m + 7], q[m + 8], w, torque)
    enabled = np.abs(torque) > 1e-9
    i_ph = inverter_phase_current_a_k(q[m], q[m + 1], q[m + 2], w, torque, v_dc, loss)
    inv = inverter_loss_w_k(q[_IV], q[_IV + 1], q[_IV + 2], q[_IV + 3], i_ph, v_dc, enabled)
    loss = loss if enabled else 0.0
    return torque * w + loss + inv, loss, inv


# rows of the float output of the compiled step (the float fields of BEVStepResult)
_OUT_FIELDS = ("wheel_power_w", "rolling_power_w", "aero_power_w", "grade_power_w",
               "kinetic_power_w", "friction_brake_w", "regen_wheel_w", "sync_power_w",
               "gearbox_loss_w", "mot_speed_radps", "mot_torque_nm", "mot_loss_w",
               "inv_loss_w", "accessory_w", "hvac_w", "batt_power_w", "batt_current_a",
               "batt_voltage_v", "batt_loss_w", "cell_power_w", "soc", "batt_temp_c",
               "unmet_wheel_w", "unmet_batt_w")
_N_OUT = len(_OUT_FIELDS)
# rows of the float state output: soc, v1, v2, temperature, time in gear
_N_STATE = 5


@kernel
def bev_step_row(q, ratios, efficiencies, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor,
                 c_soc_factor, v0_mps: float, v1_mps: float, grade: float, ambient_c: float,
                 hvac_given: bool, hvac_in_w: float, trip_time_s: float, cabin0_c: float,
                 dt: float, soc: float, rc1_v: float, rc2_v: float, temp_c: float,
                 gear_old: int, time_in_gear_s: float, gear_req: int, regen_fraction: float,
                 out, state_out, i: int):
    """One vehicle's step (parameter row ``q``): writes column ``i`` of ``out``
    (:data:`_OUT_FIELDS`) and ``state_out`` (SOC, V1, V2, temperature, time in gear);
    returns (gear, overridden, shifted)."""
    bp = q[_BT:]
    v = 0.5 * (v0_mps + v1_mps)
    accel = (v1_mps - v0_mps) / dt
    extra = q[_GB]
    radius = q[_GB + 1]
    rolling_n, aero_n, grade_n, inertia_n = road_forces_n(
        q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7], q[8], q[9], q[10], q[11], extra, v,
        accel, grade, ambient_c)
    wheel = (rolling_n + aero_n + grade_n + inertia_n) * v
    m_eq = (q[4] + extra) * (1.0 + q[5])
    kinetic = 0.5 * m_eq * (v1_mps ** 2 - v0_mps ** 2) / dt

    # gear and rotor synchronisation (at the step's start speed)
    gear, overridden = feasible_gear_k(ratios, radius, q[_MC + 11], gear_req,
                                       fmax(v0_mps, v1_mps))
    shifted = gear != gear_old
    r_old, r_new = ratios[gear_old], ratios[gear]
    w0 = v0_mps / radius
    sync = 0.5 * q[_MC + 12] * w0 ** 2 * (r_new ** 2 - r_old ** 2) / dt

    w = v / radius * r_new
    eta = efficiencies[gear] * (1.0 - q[_GB + 2])
    t_max = max_torque_nm_k(q[_MC + 9], q[_MC + 10], q[_MC + 11], w)
    w_safe = fmax(w, 1e-9)
    moving = w > 1e-6

    # traction side
    mech_req = fmax(wheel, 0.0) / eta
    t_trac = mech_req / w_safe if moving else 0.0
    t_trac_c = clip(t_trac, -t_max, t_max)

    # braking side: regen target, limited by machine torque and battery charge power
    brake = fmin(wheel, 0.0)
    regen_target = split_braking_w_k(q[_RG], q[_RG + 1], q[_RG + 2], brake, v, regen_fraction,
                                     soc)
    t_regen = regen_target * eta / w_safe if moving else 0.0
    t_regen = fmax(t_regen, -t_max)
    v_dc = batt.pack_ocv_v_k(bp, ocv_soc, ocv_cell_v, soc, temp_c)
    rc = batt.pack_rc_k(bp, rc_soc, r_soc_factor, c_soc_factor, soc, temp_c)
    p_dis_max, p_ch_max = batt.power_limits_w_k(bp, v_dc, rc[0], soc, rc1_v, rc2_v, dt)
    a = _AX
    if hvac_given:
        hvac = hvac_in_w
    else:
        hvac = hvac_with_warmup_w_k(q[a + 1], q[a + 2], q[a + 3], q[a + 4], q[a + 5],
                                    q[a + 6], q[a + 7], q[a + 8], q[a + 9], q[a + 10],
                                    cabin0_c, ambient_c, trip_time_s, dt)
    loads = q[a] + hvac
    charge_floor = -(p_ch_max + loads + sync)  # most negative traction power the bus takes
    # If the bus cannot take the regenerated power, solve f(x) = loss(-x) - x w - floor = 0
    # for the braking torque x = -T >= 0 by Newton's method. f is convex in x, so
    # starting on the safe side (x0 from the no-torque loss, f(x0) >= 0) every
    # iterate stays at or below the root: the bus is never asked to take too much.
    # (without a braking torque nothing is limited: the traction side needs no check)
    elec, mot_loss, inv_loss = 0.0, 0.0, 0.0
    over = False
    if t_regen < 0.0:
        elec, mot_loss, inv_loss = _traction_electrical_w_k(q, w, t_regen, v_dc)
        over = elec < charge_floor
    if over:
        _, m0, i0 = _traction_electrical_w_k(q, w, -0.0, v_dc)
        x = fmax((-charge_floor + (m0 + i0)) / w_safe, 0.0)
        x = fmin(x, -t_regen)
        h = 1e-3
        for _ in range(4):  # fixed count
            _, m1, i1 = _traction_electrical_w_k(q, w, -x, v_dc)
            resid = (m1 + i1) - x * w - charge_floor
            _, m2, i2 = _traction_electrical_w_k(q, w, -(x + h), v_dc)
            _, m3, i3 = _traction_electrical_w_k(q, w, -fmax(x - h, 0.0), v_dc)
            slope = ((m2 + i2) - (m3 + i3)) / (h + fmin(x, h)) - w
            step = -resid / fmin(slope, -1e-9) if slope < -1e-9 else 0.0
            x = clip(x + step, 0.0, -t_regen)
        t_regen = -x

    braking = wheel < 0.0
    torque = t_regen if braking else t_trac_c
    through = torque * w  # what the gearbox passes towards the wheels
    at_wheel = through * eta if through >= 0.0 else through / eta
    gb_loss = np.abs(through - at_wheel)
    unmet_wheel = 0.0 if braking else fmax(wheel - at_wheel, 0.0)
    regen_wheel = at_wheel if braking else 0.0
    friction = at_wheel - wheel if braking else 0.0

    if over or not braking or t_regen >= 0.0:  # else: the torque priced above
        elec, mot_loss, inv_loss = _traction_electrical_w_k(q, w, torque, v_dc)
    # what the bus cannot take of an upshift's rotor energy is burnt in the synchroniser
    sync_bus = fmax(sync, -fmax(p_ch_max + loads + elec, 0.0))
    gb_loss = gb_loss + (sync_bus - sync)
    request = elec + loads + sync_bus
    (b_power, b_current, b_voltage, _, b_cell, b_loss, b_unmet, _, soc_next, rc1_next,
     rc2_next, temp_next) = batt.battery_step_k(bp, v_dc, rc, p_dis_max, p_ch_max, soc, rc1_v,
                                                rc2_v, temp_c, request, ambient_c, dt, 1)
    out[0, i] = wheel
    out[1, i] = rolling_n * v
    out[2, i] = aero_n * v
    out[3, i] = grade_n * v
    out[4, i] = kinetic
    out[5, i] = friction
    out[6, i] = regen_wheel
    out[7, i] = sync
    out[8, i] = gb_loss
    out[9, i] = w
    out[10, i] = torque
    out[11, i] = mot_loss
    out[12, i] = inv_loss
    out[13, i] = loads - hvac
    out[14, i] = hvac
    out[15, i] = b_power
    out[16, i] = b_current
    out[17, i] = b_voltage
    out[18, i] = b_loss
    out[19, i] = b_cell
    out[20, i] = soc_next
    out[21, i] = temp_next
    out[22, i] = unmet_wheel
    out[23, i] = b_unmet
    state_out[0, i] = soc_next
    state_out[1, i] = rc1_next
    state_out[2, i] = rc2_next
    state_out[3, i] = temp_next
    state_out[4, i] = dt if shifted else time_in_gear_s + dt
    return gear, overridden, shifted


@kernel
def bev_step_batch(rows, ratios, efficiencies, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor,
                   c_soc_factor, v0_mps, v1_mps, grade, ambient_c, hvac_given: bool, hvac_w,
                   trip_time_s, cabin0_c, dt: float, soc, rc1_v, rc2_v, temp_c, gear,
                   time_in_gear_s, gear_req, regen_fraction, out, state_out, gear_out,
                   flags_out, lo, hi):
    """The step of the vehicles ``lo``..``hi - 1`` of a batch (1-D inputs of one length
    B; ``rows`` one parameter row or B); ``flags_out`` rows: overridden, shifted."""
    shared = rows.shape[0] == 1
    for i in range(lo, hi):
        q = rows[0] if shared else rows[i]
        g, o, s = bev_step_row(q, ratios, efficiencies, ocv_soc, ocv_cell_v, rc_soc,
                               r_soc_factor, c_soc_factor, v0_mps[i], v1_mps[i], grade[i],
                               ambient_c[i], hvac_given, hvac_w[i], trip_time_s[i],
                               cabin0_c[i], dt, soc[i], rc1_v[i], rc2_v[i], temp_c[i], gear[i],
                               time_in_gear_s[i], gear_req[i], regen_fraction[i], out,
                               state_out, i)
        gear_out[i] = g
        flags_out[0, i] = o
        flags_out[1, i] = s


# ----------------------------------------------------------------- numpy-facing API

def feasible_gear(p: BEVParams, requested, v_mps) -> tuple[np.ndarray, np.ndarray]:
    """Requested gear, or the nearest higher gear that keeps the machine in speed.

    Returns (gear, overridden). If no gear is feasible the highest gear is used
    (the machine envelope then gives zero torque and the demand is unmet).
    """
    kp = kernel_params(p)
    req = np.asarray(requested, dtype=np.int64)
    v = np.asarray(v_mps, dtype=float)
    shape = np.broadcast_shapes(req.shape, v.shape, kp.rows.shape[:1] if
                                kp.rows.shape[0] > 1 else ())
    n = int(np.prod(shape))
    gear = np.empty(n, dtype=np.int64)
    over = np.empty(n, dtype=bool)
    _feasible_gear_batch(kp.rows, kp.ratios, _flat(req, shape, np.int64), _flat(v, shape),
                         gear, over)
    return gear.reshape(shape), over.reshape(shape)


def _flat(a, shape, dtype=float) -> np.ndarray:
    """``a`` broadcast to ``shape``, as a contiguous 1-D array of ``dtype``."""
    a = np.asarray(a, dtype=dtype)
    if a.shape != shape:
        a = np.broadcast_to(a, shape)
    return np.ascontiguousarray(a).reshape(-1)


def bev_step(p: BEVParams, state: BEVState, demand: StepDemand,
             controls: BEVControls) -> tuple[BEVStepResult, BEVState]:
    """Advance every vehicle of the batch by one step of ``demand.dt_s``.

    The compiled kernel :func:`bev_step_batch` does the work; this wraps its inputs
    (any shapes that broadcast together, and batched parameters) and its outputs.
    """
    kp = kernel_params(p)
    b = state.battery
    inputs = (demand.v0_mps, demand.v1_mps, demand.grade, demand.ambient_c, b.soc, b.v1_v,
              b.v2_v, b.temp_c, state.gear, state.time_in_gear_s, controls.gear,
              controls.regen_fraction)
    hvac_given = demand.hvac_w is not None
    shapes = [np.shape(x) for x in inputs]
    if hvac_given:
        shapes.append(np.shape(demand.hvac_w))
    if kp.rows.shape[0] > 1:
        shapes.append(kp.rows.shape[:1])
    shape = np.broadcast_shapes(*shapes)
    n = int(np.prod(shape))
    (v0, v1, grade, amb, soc, rc1, rc2, temp, gear, tig, req, frac) = (
        _flat(x, shape, np.int64 if k in (8, 10) else float) for k, x in enumerate(inputs))
    hvac = _flat(demand.hvac_w, shape) if hvac_given else v0
    trip_time = _flat(np.nan if demand.trip_time_s is None else demand.trip_time_s, shape)
    cabin0 = _flat(np.nan if demand.cabin0_c is None else demand.cabin0_c, shape)
    out = np.empty((_N_OUT, n))
    state_out = np.empty((_N_STATE, n))
    gear_out = np.empty(n, dtype=np.int64)
    flags = np.empty((2, n), dtype=bool)
    run_rows(bev_step_batch, n, kp.rows, kp.ratios, kp.efficiencies, kp.ocv_soc,
             kp.ocv_cell_v, kp.rc_soc, kp.r_soc_factor, kp.c_soc_factor, v0, v1, grade, amb,
             hvac_given, hvac, trip_time, cabin0, float(demand.dt_s), soc, rc1, rc2, temp,
             gear, tig, req, frac, out, state_out, gear_out, flags)
    return wrap_step_outputs(out, state_out, gear_out, flags, shape)


def wrap_step_outputs(out, state_out, gear_out, flags, shape=None):
    """(BEVStepResult, BEVState) over the arrays :func:`bev_step_batch` filled."""
    if shape is not None and shape != out.shape[1:]:
        out = out.reshape((_N_OUT, *shape))
        state_out = state_out.reshape((_N_STATE, *shape))
        gear_out = gear_out.reshape(shape)
        flags = flags.reshape((2, *shape))
    f = dict(zip(_OUT_FIELDS, out, strict=True))
    result = BEVStepResult(gear=gear_out, gear_overridden=flags[0], shifted=flags[1], **f)
    next_state = BEVState(
        battery=batt.BatteryState(soc=state_out[0], v1_v=state_out[1], v2_v=state_out[2],
                                  temp_c=state_out[3]),
        gear=gear_out.copy(), time_in_gear_s=state_out[4])
    return result, next_state
