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

Machines: their losses are booked whenever they spin or carry torque (the
road-load coefficients of this vehicle are derived from drag and rolling
coefficients, not a coast-down with the drive unit turning, so nothing of the
drive unit's loss is in them): the loss map under torque; at zero torque (MGA in
EV1) the open-circuit loss with the inverter gated off where the back-EMF is
below the diodes' threshold, else with the zero-torque d-axis current and the
enabled inverter (:mod:`evgym.physics.inverter`).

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
from evgym.physics.aux_pump import AUX_PUMP_ROW, AuxPumpParams, aux_pump_power_w_k, aux_pump_row
from evgym.physics.auxiliaries import AuxParams, hvac_power_w_k
from evgym.physics.batching import parameter_rows, per_object_cache
from evgym.physics.brakes import RegenParams, split_braking_w_k
from evgym.physics.compiled import clip, fmax, fmin, inline_kernel, kernel, run_rows
from evgym.physics.engine_thermal import (
    _CAT_ON,
    _CAT_SPEED,
    _LIGHT_OFF,
    _TRANS_ON,
    CATALYST_ROW,
    COOLANT_ROW,
    PENALTY_ROW,
    CatalystParams,
    CoolantParams,
    FuelPenaltyParams,
    catalyst_step_k,
    coolant_step_k,
    exhaust_gas_k,
    fuel_penalties_k,
)
from evgym.physics.inverter import INVERTER_ROW, InverterParams, drive_losses_w_k
from evgym.physics.machine import MACHINE_ROW, MachineParams
from evgym.physics.road_load import RoadLoadParams, road_forces_n
from evgym.vehicles.bev import StepDemand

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


def engine_request(p: VoltParams, mode, axle_speed_radps, power_w, catalyst_c=None):
    """(speed, torque) the engine is asked for: optimal line in LER/HER, FER speed
    (broadcast over the inputs and batched parameters; :func:`engine_request_k`).
    catalyst_c: catalyst temperature (degC); below light-off the ECU's catalyst
    heating raises the speed (``penalties.catalyst_heating_speed_radps``). ``None``:
    lit off."""
    kp = kernel_params(p)
    cold = (np.zeros(np.shape(power_w), dtype=bool) if catalyst_c is None
            else catalyst_heating(p, catalyst_c))
    shapes = [np.shape(mode), np.shape(axle_speed_radps), np.shape(power_w), np.shape(cold)]
    if kp.rows.shape[0] > 1:
        shapes.append(kp.rows.shape[:1])
    shape = np.broadcast_shapes(*shapes)
    n = int(np.prod(shape))
    w, t = np.empty(n), np.empty(n)
    _engine_request_batch(kp.rows, kp.wot_speed, kp.wot_torque, kp.ool_power, kp.ool_speed,
                          _row_index(kp, shape), _flat(mode, shape, np.int64),
                          _flat(axle_speed_radps, shape), _flat(power_w, shape),
                          _flat(cold, shape, np.bool_), w, t)
    return w.reshape(shape), t.reshape(shape)


def catalyst_heating(p: VoltParams, catalyst_c) -> np.ndarray:
    """Where the ECU heats the catalyst (catalyst below light-off, heating penalty on)."""
    pen = p.penalties
    return (np.asarray(catalyst_c) < pen.catalyst_light_off_c) & bool(
        pen.catalyst_heating_enabled)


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


# ----------------------------------------------------------------- parameter rows
#
# The compiled step takes the scalar parameters of a VoltParams as one float64 row
# per parameter set (VOLT_ROW names them, in order; a batched parameter object gives
# one row per vehicle) and the tables (EV2 split grid, WOT curve, optimal operating
# line, transient penalty map, battery tables) as arrays.

_ROAD_FIELDS = ("a_n", "b_n_per_mps", "c_n_per_mps2", "c_ref_temp_c", "mass_kg",
                "rotating_mass_fraction", "air_density_correction", "air_density_exponent",
                "rolling_temp_coeff_per_c", "rolling_ref_temp_c", "headwind_mps",
                "grade_offset")
_REGEN_FIELDS = ("cutoff_speed_mps", "full_speed_mps", "soc_max")
_AUX_FIELDS = ("accessory_w", "hvac_enabled", "heater_off_above_c", "heater_w_per_c",
               "heater_max_w", "ac_on_above_c", "ac_w_per_c", "ac_max_w")
_GROUPS = (  # (attribute, its row's names, how the row is read off the parameters)
    ("road", _ROAD_FIELDS, None),
    ("drive_unit", du.DRIVE_UNIT_ROW, None),
    ("mga", MACHINE_ROW, None),
    ("mgb", MACHINE_ROW, None),
    ("tpim_a", INVERTER_ROW, None),
    ("tpim_b", INVERTER_ROW, None),
    ("battery", batt.BATTERY_ROW, None),
    ("aux_pump", AUX_PUMP_ROW, aux_pump_row),
    ("engine", eng.ENGINE_ROW, None),
    ("coolant", COOLANT_ROW, None),
    ("catalyst", CATALYST_ROW, None),
    ("penalties", PENALTY_ROW, None),
    ("regen", _REGEN_FIELDS, None),
    ("aux", _AUX_FIELDS, None),
)
VOLT_ROW = tuple(f"{g}.{name}" for g, names, _ in _GROUPS for name in names)
_OFF = {}
_o = 0
for _g, _names, _ in _GROUPS:
    _OFF[_g] = _o
    _o += len(_names)
_NROW = _o
_RD, _DU, _MA, _MB, _IA, _IB, _BT, _AP, _EN, _CL, _CT, _PN, _RG, _AX = (
    _OFF[g] for g, _, _ in _GROUPS)
_DU_N, _M_N, _I_N = len(du.DRIVE_UNIT_ROW), len(MACHINE_ROW), len(INVERTER_ROW)
_BT_N, _AP_N, _EN_N = len(batt.BATTERY_ROW), len(AUX_PUMP_ROW), len(eng.ENGINE_ROW)
_CL_N, _CT_N, _PN_N = len(COOLANT_ROW), len(CATALYST_ROW), len(PENALTY_ROW)
EV2_GRID = np.linspace(0.0, 1.0, 33)  # the EV2 split's search grid (solve_torques' n_grid)


class VoltKernelParams(NamedTuple):
    """A :class:`VoltParams` as the compiled step takes it."""

    rows: np.ndarray  # (1 or B, len(VOLT_ROW)) float64
    ev2_grid: np.ndarray
    wot_speed: np.ndarray
    wot_torque: np.ndarray
    ool_power: np.ndarray
    ool_speed: np.ndarray
    pen_dt: np.ndarray
    pen_dw: np.ndarray
    pen_table: np.ndarray
    ocv_soc: np.ndarray
    ocv_cell_v: np.ndarray
    rc_soc: np.ndarray
    r_soc_factor: np.ndarray
    c_soc_factor: np.ndarray


@per_object_cache
def kernel_params(p: VoltParams) -> VoltKernelParams:
    """The compiled step's view of ``p`` (built once per parameter object, then cached).

    Batched leaves (arrays over the batch) give one row each; ``ValueError`` if
    batched leaves disagree on the batch size. The engine's tables are shared (the
    engine's parameters are not batched: its operating line is cached per object).
    """
    values = []
    for g, names, read in _GROUPS:
        sub = getattr(p, g)
        values += read(sub) if read is not None else [getattr(sub, n) for n in names]
    return VoltKernelParams(parameter_rows(values, VOLT_ROW, "Volt"), EV2_GRID,
                            *eng.engine_tables(p.engine), *batt.battery_tables(p.battery))


# ----------------------------------------------------------------- compiled kernels

# rows of the float output of the compiled step (the float fields of VoltStepResult)
_INT_FIELDS = ("mode", "switched", "engine_on", "engine_started", "limit_hit")
_OUT_FIELDS = tuple(f for f in VoltStepResult._fields if f not in _INT_FIELDS)
_N_OUT = len(_OUT_FIELDS)
(_O_WHEEL, _O_ROLL, _O_AERO, _O_GRADE, _O_KIN, _O_FRIC, _O_AXLE, _O_WE, _O_TE, _O_PE,
 _O_FBASE, _O_FUEL, _O_FUELW, _O_ELOSS, _O_PCAT, _O_PCOLD, _O_PCRANK, _O_PTRANS, _O_COOL,
 _O_CAT, _O_WA, _O_TA, _O_WB, _O_TB, _O_LA, _O_LB, _O_IA, _O_IB, _O_FD, _O_INER, _O_SYNC,
 _O_ACC, _O_HVAC, _O_PUMP, _O_BP, _O_BI, _O_BV, _O_BL, _O_CELL, _O_SOC, _O_BT, _O_UW,
 _O_UB) = range(_N_OUT)
# rows of the float state output: soc, v1, v2, temperature, engine speed, engine torque,
# coolant, catalyst, time since switch
_N_STATE = 9
# rows of the int output: mode, switched, engine on, engine started, limit hit
_N_INT = 5


@inline_kernel
def _machine_electrical_k(mr, ir, w: float, t: float, v_dc: float):
    """(electrical power, machine loss, inverter loss) W of a machine and its inverter:
    the loss map under torque; at zero torque the bridge gated off where the back-EMF
    allows it, else zero-torque current control (:func:`evgym.physics.inverter.
    drive_losses_w_k`)."""
    loss, inv = drive_losses_w_k(mr, ir, w, t, v_dc)
    return t * w + loss + inv, loss, inv


@kernel
def engine_request_k(d, ma, mb, er, wot_speed, wot_torque, ool_power, ool_speed, mode: int,
                     axle_speed_radps: float, power_w: float, min_speed_radps: float):
    """Scalar kernel of :func:`engine_request`: (speed, torque). ``min_speed_radps``:
    the catalyst-heating speed floor in the speed-free modes (0 where none)."""
    pw = clip(power_w, 0.0, d[du._EPMAX])
    w_ool, t_ool = eng.ool_point_k(er, wot_speed, wot_torque, ool_power, ool_speed, pw)
    if w_ool < min_speed_radps:
        w_ool = min_speed_radps
        t_ool = pw / min_speed_radps
    w_fer = d[du._FER] * axle_speed_radps
    fer = mode == FER
    w_req = w_fer if fer else w_ool
    t_req = pw / fmax(w_fer, 1.0) if fer else t_ool
    w_req = du.mode_engine_speed_radps_k(d, ma, mb, mode, axle_speed_radps, w_req)
    t_req = fmin(t_req, eng.max_torque_nm_k(er, wot_speed, wot_torque, w_req))
    if mode >= LER:
        return w_req, fmax(t_req, 0.0)
    return 0.0, 0.0


@kernel
def _volt_once_k(q, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw, pen_table,
                 ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor, v0_mps: float,
                 v1_mps: float, grade: float, ambient_c: float, dt: float, soc: float,
                 rc1_v: float, rc2_v: float, temp_c: float, prev_mode: int, engine_on: bool,
                 engine_speed: float, engine_torque: float, coolant_c: float,
                 catalyst_c: float, time_since_switch_s: float, mode_req: int,
                 engine_power_w: float, regen_fraction: float, out, state_out, int_out,
                 i: int):
    """One solve of a vehicle's step at the controls as given: column ``i`` of
    ``out`` (:data:`_OUT_FIELDS`), ``state_out`` and ``int_out``."""
    d = q[_DU:_DU + _DU_N]
    ma = q[_MA:_MA + _M_N]
    mb = q[_MB:_MB + _M_N]
    ia = q[_IA:_IA + _I_N]
    ib = q[_IB:_IB + _I_N]
    bp = q[_BT:_BT + _BT_N]
    ap = q[_AP:_AP + _AP_N]
    er = q[_EN:_EN + _EN_N]
    cr = q[_CL:_CL + _CL_N]
    kr = q[_CT:_CT + _CT_N]
    pr = q[_PN:_PN + _PN_N]
    v = 0.5 * (v0_mps + v1_mps)
    accel = (v1_mps - v0_mps) / dt
    mode = min(max(mode_req, 0), N_MODES - 1)
    rolling_n, aero_n, grade_n, inertia_n = road_forces_n(
        q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7], q[8], q[9], q[10], q[11], 0.0, v,
        accel, grade, ambient_c)
    wheel = (rolling_n + aero_n + grade_n + inertia_n) * v
    m_eq = q[4] * (1.0 + q[5])
    kinetic = 0.5 * m_eq * (v1_mps ** 2 - v0_mps ** 2) / dt
    r = d[du._RADIUS]
    w_ax = v / r
    acc_ax = accel / r
    w_ax_safe = fmax(w_ax, 1e-9)

    # what the drive unit is asked for at the axle: traction, or the regen share
    a = _AX
    hvac = hvac_power_w_k(q[a + 1], q[a + 2], q[a + 3], q[a + 4], q[a + 5], q[a + 6],
                          q[a + 7], ambient_c)
    loads = q[a] + hvac
    v_dc = batt.pack_ocv_v_k(bp, ocv_soc, ocv_cell_v, soc, temp_c)
    rc = batt.pack_rc_k(bp, rc_soc, r_soc_factor, c_soc_factor, soc, temp_c)
    p_dis_max, p_ch_max = batt.power_limits_w_k(bp, v_dc, rc[0], soc, rc1_v, rc2_v, dt)
    braking = wheel < 0.0
    regen_target = split_braking_w_k(q[_RG], q[_RG + 1], q[_RG + 2], wheel, v, regen_fraction,
                                     soc)
    regen_target = fmax(regen_target, -(p_ch_max + loads))
    axle_req_w = regen_target if braking else wheel
    t_axle_req = axle_req_w / w_ax_safe if w_ax > 1e-6 else 0.0

    # engine operating request and its speed change (spin-up on a start)
    cat_heat = catalyst_c < pr[_LIGHT_OFF] and pr[_CAT_ON] != 0.0
    w_e_req, t_e_req = engine_request_k(d, ma, mb, er, wot_speed, wot_torque, ool_power,
                                        ool_speed, mode, w_ax, engine_power_w,
                                        pr[_CAT_SPEED] if cat_heat else 0.0)
    acc_e = (w_e_req - engine_speed) / dt
    ext = eng.max_torque_nm_k(er, wot_speed, wot_torque, w_e_req)
    res = du.solve_torques_k(d, ma, mb, ia, ib, u, 0, True, True, mode, w_ax, t_axle_req,
                             w_e_req, t_e_req, acc_ax, acc_e, v_dc, ext)
    w_a, w_b, w_e_du = res[2], res[3], res[4]
    t_a, t_b, t_e_du, t_out = res[8], res[9], res[10], res[12]
    e_env, inertia_power, fd_loss = res[16], res[17], res[18]
    limit_hit = res[22] or res[23] or res[24] or res[25] or res[26] or res[27] or res[28]

    axle_w = t_out * w_ax
    unmet_wheel = 0.0 if braking else wheel - axle_w
    friction = axle_w - wheel if braking else 0.0

    pa, a_loss, a_inv = _machine_electrical_k(ma, ia, w_a, t_a, v_dc)
    pb, b_loss, b_inv = _machine_electrical_k(mb, ib, w_b, t_b, v_dc)

    # mode switch, pump, engine events
    switched = mode != prev_mode
    t_switch = 0.0 if switched else time_since_switch_s + dt
    pump = aux_pump_power_w_k(ap, mode, t_out, v, t_switch, dt)
    on = mode >= LER and e_env > 0.0
    started = on and not engine_on
    w_e = w_e_du
    t_e = t_e_du if on else 0.0
    base_gps = eng.fuel_rate_gps_k(er, wot_speed, wot_torque, w_e, t_e, on)
    running_before = on and engine_on
    tr_g = 0.0
    if on and not started and pr[_TRANS_ON] != 0.0:  # the map's grams, where they count
        tr_g = eng.transient_penalty_g_k(pen_dt, pen_dw, pen_table,
                                         w_e - engine_speed if running_before else 0.0,
                                         t_e - engine_torque if running_before else 0.0,
                                         fmin(w_e, engine_speed) if running_before else w_e)
    pen_cat, pen_cold, pen_crank, pen_trans = fuel_penalties_k(
        pr, base_gps, on, started, coolant_c, catalyst_c, fmax(w_e, 1.0) if started else 1.0,
        tr_g)
    fuel_g = base_gps * dt + ((pen_cat + pen_cold) * dt + pen_crank + pen_trans)
    lhv = er[eng._LHV]
    fuel_w = fuel_g * 1e-3 * lhv / dt
    brake_w = t_e * w_e
    engine_loss = fuel_w - brake_w

    # thermal states
    cool_next = coolant_step_k(cr, coolant_c, fuel_w, ambient_c, dt)[3]
    h_exh, m_exh = exhaust_gas_k(kr, cr[2], fuel_g / dt, brake_w, lhv)
    cat_next = catalyst_step_k(kr, catalyst_c, h_exh, m_exh, v, ambient_c, dt)[3]

    # rotating energy (module doc)
    ke0 = du.rotating_energy_j_k(d, ma, mb, prev_mode, v0_mps / r, engine_speed)
    ke1 = du.rotating_energy_j_k(d, ma, mb, mode, v1_mps / r, w_e if on else 0.0)
    sync = (ke1 - ke0) / dt - inertia_power

    # bus and battery
    request = pa + pb + loads + pump + sync
    (b_power, b_current, b_voltage, _, b_cell, batt_loss, b_unmet, _, soc_next, rc1_next,
     rc2_next, temp_next) = batt.battery_step_k(bp, v_dc, rc, p_dis_max, p_ch_max, soc, rc1_v,
                                                rc2_v, temp_c, request, ambient_c, dt, 1)
    out[_O_WHEEL, i] = wheel
    out[_O_ROLL, i] = rolling_n * v
    out[_O_AERO, i] = aero_n * v
    out[_O_GRADE, i] = grade_n * v
    out[_O_KIN, i] = kinetic
    out[_O_FRIC, i] = friction
    out[_O_AXLE, i] = axle_w
    out[_O_WE, i] = w_e
    out[_O_TE, i] = t_e
    out[_O_PE, i] = brake_w
    out[_O_FBASE, i] = base_gps
    out[_O_FUEL, i] = fuel_g
    out[_O_FUELW, i] = fuel_w
    out[_O_ELOSS, i] = engine_loss
    out[_O_PCAT, i] = pen_cat * dt
    out[_O_PCOLD, i] = pen_cold * dt
    out[_O_PCRANK, i] = pen_crank
    out[_O_PTRANS, i] = pen_trans
    out[_O_COOL, i] = cool_next
    out[_O_CAT, i] = cat_next
    out[_O_WA, i] = w_a
    out[_O_TA, i] = t_a
    out[_O_WB, i] = w_b
    out[_O_TB, i] = t_b
    out[_O_LA, i] = a_loss
    out[_O_LB, i] = b_loss
    out[_O_IA, i] = a_inv
    out[_O_IB, i] = b_inv
    out[_O_FD, i] = fd_loss
    out[_O_INER, i] = inertia_power
    out[_O_SYNC, i] = sync
    out[_O_ACC, i] = loads - hvac
    out[_O_HVAC, i] = hvac
    out[_O_PUMP, i] = pump
    out[_O_BP, i] = b_power
    out[_O_BI, i] = b_current
    out[_O_BV, i] = b_voltage
    out[_O_BL, i] = batt_loss
    out[_O_CELL, i] = b_cell
    out[_O_SOC, i] = soc_next
    out[_O_BT, i] = temp_next
    out[_O_UW, i] = unmet_wheel
    out[_O_UB, i] = b_unmet
    state_out[0, i] = soc_next
    state_out[1, i] = rc1_next
    state_out[2, i] = rc2_next
    state_out[3, i] = temp_next
    state_out[4, i] = w_e if on else 0.0
    state_out[5, i] = t_e
    state_out[6, i] = cool_next
    state_out[7, i] = cat_next
    state_out[8, i] = t_switch
    int_out[0, i] = mode
    int_out[1, i] = switched
    int_out[2, i] = on
    int_out[3, i] = started
    int_out[4, i] = limit_hit


@kernel
def volt_step_row(q, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw, pen_table,
                  ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor, v0_mps: float,
                  v1_mps: float, grade: float, ambient_c: float, dt: float, soc: float,
                  rc1_v: float, rc2_v: float, temp_c: float, prev_mode: int, engine_on: bool,
                  engine_speed: float, engine_torque: float, coolant_c: float,
                  catalyst_c: float, time_since_switch_s: float, mode_req: int,
                  engine_power_w: float, regen_fraction: float, limit_surplus: bool, out,
                  state_out, int_out, i: int) -> None:
    """One vehicle's step (parameter row ``q``), with the engine-surplus limiter
    (module doc): writes column ``i`` of ``out``, ``state_out`` and ``int_out``."""
    power = engine_power_w
    prev_p, prev_s = 0.0, 0.0
    for k in range(SURPLUS_PASSES + 1):
        _volt_once_k(q, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw,
                     pen_table, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor,
                     v0_mps, v1_mps, grade, ambient_c, dt, soc, rc1_v, rc2_v, temp_c,
                     prev_mode, engine_on, engine_speed, engine_torque, coolant_c, catalyst_c,
                     time_since_switch_s, mode_req, power, regen_fraction, out, state_out,
                     int_out, i)
        if not limit_surplus or k == SURPLUS_PASSES:
            return
        # engine_surplus_w of this solve
        wheel = out[_O_WHEEL, i]
        refused = fmax(-out[_O_UB, i], 0.0)
        overdrive = fmax(out[_O_AXLE, i] - wheel, 0.0) if wheel >= 0.0 else 0.0
        s_now = refused + overdrive if int_out[2, i] != 0 else 0.0
        if not s_now > SURPLUS_TOL_W:
            return
        p_now = out[_O_PE, i]
        step = s_now / SURPLUS_PATH_EFFICIENCY
        if k > 0:
            slope = (prev_s - s_now) / fmax(prev_p - p_now, 1e-9)
            if slope > 0.05:
                step = s_now / fmax(slope, 0.05)
        prev_p, prev_s = p_now, s_now
        power = fmax(p_now - step, 0.0)


@kernel
def first_nonfinite_input(v0_mps, v1_mps, grade, ambient_c, engine_power_w,
                          regen_fraction) -> int:
    """0 when every step input of the batch is finite, else 1 + the index of the
    first one (v0, v1, grade, ambient, engine power, regen fraction) of the first row
    that is not (:data:`_INPUT_NAMES`)."""
    for i in range(v0_mps.shape[0]):
        for k, x in enumerate((v0_mps[i], v1_mps[i], grade[i], ambient_c[i],
                               engine_power_w[i], regen_fraction[i])):
            if not np.isfinite(x):
                return k + 1
    return 0


@kernel
def volt_step_batch(rows, row, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw,
                    pen_table, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor, v0_mps,
                    v1_mps, grade, ambient_c, dt: float, soc, rc1_v, rc2_v, temp_c, prev_mode,
                    engine_on, engine_speed, engine_torque, coolant_c, catalyst_c,
                    time_since_switch_s, mode, engine_power_w, regen_fraction,
                    limit_surplus: bool, out, state_out, int_out, lo: int, hi: int) -> None:
    """The step of the vehicles ``lo``..``hi - 1`` of a batch (1-D inputs of one
    length B, checked finite by :func:`first_nonfinite_input`; ``rows`` one parameter
    row or B). ``row[i]``: the parameter row of vehicle ``i``."""
    for i in range(lo, hi):
        q = rows[row[i]]
        volt_step_row(q, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw,
                      pen_table, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor,
                      v0_mps[i], v1_mps[i], grade[i], ambient_c[i], dt, soc[i], rc1_v[i],
                      rc2_v[i], temp_c[i], prev_mode[i], engine_on[i], engine_speed[i],
                      engine_torque[i], coolant_c[i], catalyst_c[i], time_since_switch_s[i],
                      mode[i], engine_power_w[i], regen_fraction[i], limit_surplus, out,
                      state_out, int_out, i)


#: the fewest vehicles a thread of :func:`volt_step` steps (ASSUMPTION, measured by us:
#: a Volt row costs 2-4 us, so 64 rows outweigh a thread hand-over of 27-66 us)
MIN_ROWS_PER_THREAD = 64


@kernel
def _engine_request_batch(rows, wot_speed, wot_torque, ool_power, ool_speed, row, mode,
                          axle_speed_radps, power_w, cold, w_out, t_out):
    for i in range(mode.shape[0]):
        q = rows[row[i]]
        w_min = q[_PN + _CAT_SPEED] if cold[i] else 0.0
        w_out[i], t_out[i] = engine_request_k(
            q[_DU:_DU + _DU_N], q[_MA:_MA + _M_N], q[_MB:_MB + _M_N], q[_EN:_EN + _EN_N],
            wot_speed, wot_torque, ool_power, ool_speed, mode[i], axle_speed_radps[i],
            power_w[i], w_min)


# ----------------------------------------------------------------- numpy-facing API

_INPUT_NAMES = ("demand.v0_mps", "demand.v1_mps", "demand.grade", "demand.ambient_c",
                "controls.engine_power_w", "controls.regen_fraction")


def _row_index(kp: VoltKernelParams, shape) -> np.ndarray:
    """The parameter row of each element of ``shape`` (flat): a batched leaf of B rows
    broadcasts against the last axis, as numpy broadcasts it."""
    n_rows = kp.rows.shape[0]
    if n_rows == 1:
        return np.zeros(int(np.prod(shape)), dtype=np.int64)
    return _flat(np.arange(n_rows), shape, np.int64)


def _flat(a, shape, dtype=float) -> np.ndarray:
    """``a`` broadcast to ``shape``, as a contiguous 1-D array of ``dtype``."""
    a = np.asarray(a, dtype=dtype)
    if a.shape != shape:
        a = np.broadcast_to(a, shape)
    return np.ascontiguousarray(a).reshape(-1)


def volt_step(p: VoltParams, state: VoltState, demand: StepDemand,
              controls: VoltControls, *, limit_surplus: bool = True
              ) -> tuple[VoltStepResult, VoltState]:
    """Advance every vehicle of the batch by one step of ``demand.dt_s``.

    Rows whose engine would give more than the vehicle can take are solved again
    with the request lowered by the surplus (module doc, "Engine power the vehicle
    cannot take"). ``limit_surplus=False`` leaves every request as given (the
    surplus is then reported as refused charge or axle overdrive): the DP prices
    each of its controls as one fixed engine operating point, so it uses that.

    The compiled kernel :func:`volt_step_batch` does the work; this wraps its inputs
    (any shapes that broadcast together, and batched parameters) and its outputs.
    ``ValueError`` if a demand or control value is not finite.
    """
    kp = kernel_params(p)
    b = state.battery
    inputs = (demand.v0_mps, demand.v1_mps, demand.grade, demand.ambient_c, b.soc, b.v1_v,
              b.v2_v, b.temp_c, state.mode, state.engine_on, state.engine_speed_radps,
              state.engine_torque_nm, state.coolant_c, state.catalyst_c,
              state.time_since_switch_s, controls.mode, controls.engine_power_w,
              controls.regen_fraction)
    shapes = [np.shape(x) for x in inputs]
    if kp.rows.shape[0] > 1:
        shapes.append(kp.rows.shape[:1])
    shape = np.broadcast_shapes(*shapes)
    n = int(np.prod(shape))
    kinds = {8: np.int64, 9: np.bool_, 15: np.int64}
    flat = [_flat(x, shape, kinds.get(k, float)) for k, x in enumerate(inputs)]
    out = np.empty((_N_OUT, n))
    state_out = np.empty((_N_STATE, n))
    int_out = np.empty((_N_INT, n), dtype=np.int64)
    bad = first_nonfinite_input(*flat[:4], flat[16], flat[17])
    if bad:
        raise ValueError(f"volt_step: {_INPUT_NAMES[bad - 1]} must be finite, got non-finite "
                         "values")
    run_rows(volt_step_batch, n, kp.rows, _row_index(kp, shape), kp.ev2_grid, kp.wot_speed,
             kp.wot_torque, kp.ool_power, kp.ool_speed, kp.pen_dt, kp.pen_dw, kp.pen_table,
             kp.ocv_soc, kp.ocv_cell_v, kp.rc_soc, kp.r_soc_factor, kp.c_soc_factor, *flat[:4],
             float(demand.dt_s), *flat[4:], bool(limit_surplus), out, state_out, int_out,
             min_rows=MIN_ROWS_PER_THREAD)
    return wrap_step_outputs(out, state_out, int_out, shape)


def wrap_step_outputs(out, state_out, int_out, shape=None):
    """(VoltStepResult, VoltState) over the arrays :func:`volt_step_batch` filled."""
    if shape is not None and shape != out.shape[1:]:
        out = out.reshape((_N_OUT, *shape))
        state_out = state_out.reshape((_N_STATE, *shape))
        int_out = int_out.reshape((_N_INT, *shape))
    f = dict(zip(_OUT_FIELDS, out, strict=True))
    flags = int_out[1:].astype(bool)
    result = VoltStepResult(mode=int_out[0], switched=flags[0], engine_on=flags[1],
                            engine_started=flags[2], limit_hit=flags[3], **f)
    next_state = VoltState(
        battery=batt.BatteryState(soc=state_out[0], v1_v=state_out[1], v2_v=state_out[2],
                                  temp_c=state_out[3]),
        mode=int_out[0].copy(), engine_on=flags[1].copy(), engine_speed_radps=state_out[4],
        engine_torque_nm=state_out[5], coolant_c=state_out[6], catalyst_c=state_out[7],
        time_since_switch_s=state_out[8])
    return result, next_state
