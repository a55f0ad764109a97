"""Traction battery: 2-RC equivalent circuit with OCV(SOC, T), R/C(SOC, T) and a
lumped thermal balance.

Circuit (pack values = cell values x n_series / n_parallel for R, x n_parallel /
n_series for C):

    V_t = OCV(SOC, T) - h sign(I) - V_1 - V_2 - R_0 I
    dV_k/dt = I / C_k - V_k / (R_k C_k),       k = 1, 2
    dSOC/dt = -I / Q

with I > 0 discharging. For a requested terminal power P the current solves
R_0 I^2 - E I + P = 0, E = OCV - h sign(P) - V_1 - V_2 (RC voltages held over the
step), taking the root that tends to P/E: I = 2P / (E + sqrt(E^2 - 4 R_0 P)).
The RC voltages then advance with the exact exponential solution for constant
current, so the step response is exact for any dt.

Temperature dependence: every resistance follows an Arrhenius law
R(T) = R_ref exp(theta (1/T - 1/T_ref)) (T in K); OCV shifts linearly with
dOCV/dT; SOC dependence of R and C is a multiplier table over SOC.

Thermal balance (generic_ev_energy_model eq. 4):

    M c_p dT/dt = I (OCV - V_t) - hA (T - T_amb) - eps sigma A (T^4 - T_amb^4)

integrated with explicit sub-steps. I (OCV - V_t) is also the internal loss the
energy audit books: energy released by the cells (OCV I dt) = terminal energy +
internal loss, exactly. It holds the RC branches' stored energy as well as their
dissipation, so just after a current reversal it can be briefly negative (the
capacitors give back what they stored); the paper's equation is kept as it is
(the dissipation alone, R_0 I^2 + V_1^2/R_1 + V_2^2/R_2, differs from it by
d/dt of sum C_k V_k^2 / 2: the Bolt pack's long RC branch stores ~30 kJ at 100 A and
gives it back over its ~300 s time constant, about 0.1 K of its 300 kJ/K).

Limits: terminal voltage window, discharge/charge current limits, a power cap and
the usable SOC window [soc_min, soc_max] that the BMS keeps (no step may leave it);
``power_limits_w`` gives the powers these allow so that the vehicle can plan
regeneration and report demand the battery cannot meet.

Aging (optional, for the discrepancy workflow): ``resistance_growth`` scales all
resistances by (1 + growth); ``capacity_fade`` scales capacity by (1 - fade).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from evgym.config import param
from evgym.physics.compiled import clip, fmax, fmin, inline_kernel, interp, kernel, sign
from evgym.physics.road_load import KELVIN_OFFSET

STEFAN_BOLTZMANN = 5.670374419e-8


@dataclass(frozen=True, kw_only=True)
class BatteryParams:
    n_series: int = param(unit="cells", lo=1, hi=1000, doc="cells in series")
    n_parallel: int = param(unit="cells", lo=1, hi=100, doc="cells in parallel")
    cell_capacity_ah: float = param(unit="A*h", lo=0.1, hi=1000.0, doc="cell capacity")
    ocv_soc: tuple[float, ...] = param(unit="-", lo=0.0, hi=1.0, doc="SOC breakpoints of OCV")
    ocv_cell_v: tuple[float, ...] = param(unit="V", lo=0.5, hi=5.0,
                                          doc="cell OCV at ocv_soc, at ref_temp_c")
    ocv_temp_coeff_v_per_c: float = param(0.0, unit="V/K", lo=-0.01, hi=0.01,
                                          doc="cell dOCV/dT")
    hysteresis_cell_v: float = param(0.0, unit="V", lo=0.0, hi=0.1,
                                     doc="half-gap between charge and discharge OCV")
    r0_cell_ohm: float = param(unit="ohm", lo=0.0, hi=1.0, doc="cell ohmic R0 at ref T, mid SOC")
    r1_cell_ohm: float = param(unit="ohm", lo=0.0, hi=1.0, doc="cell R1 (short RC)")
    c1_cell_f: float = param(unit="F", lo=1.0, hi=1e7, doc="cell C1 (short RC)")
    r2_cell_ohm: float = param(unit="ohm", lo=0.0, hi=1.0, doc="cell R2 (long RC)")
    c2_cell_f: float = param(unit="F", lo=1.0, hi=1e8, doc="cell C2 (long RC)")
    rc_soc: tuple[float, ...] = param(unit="-", lo=0.0, hi=1.0,
                                      doc="SOC breakpoints of the R/C multipliers")
    r_soc_factor: tuple[float, ...] = param(unit="-", lo=0.1, hi=20.0,
                                            doc="multiplier on all R at rc_soc")
    c_soc_factor: tuple[float, ...] = param(unit="-", lo=0.1, hi=20.0,
                                            doc="multiplier on all C at rc_soc")
    ref_temp_c: float = param(25.0, unit="degC", lo=-40.0, hi=60.0,
                              doc="temperature of the R, C and OCV values")
    arrhenius_theta_k: float = param(3000.0, unit="K", lo=0.0, hi=20000.0,
                                     doc="activation temperature Ea/R of all resistances")
    cell_v_min: float = param(unit="V", lo=0.5, hi=5.0, doc="minimum cell terminal voltage")
    cell_v_max: float = param(unit="V", lo=0.5, hi=5.0, doc="maximum cell terminal voltage")
    max_discharge_current_a: float = param(unit="A", lo=1.0, hi=10000.0, doc="pack limit")
    max_charge_current_a: float = param(unit="A", lo=1.0, hi=10000.0, doc="pack limit")
    max_discharge_power_w: float = param(unit="W", lo=1e3, hi=5e6, doc="pack power cap")
    max_charge_power_w: float = param(unit="W", lo=1e3, hi=5e6, doc="pack power cap")
    soc_min: float = param(0.0, unit="-", lo=0.0, hi=1.0, doc="lowest usable SOC")
    soc_max: float = param(1.0, unit="-", lo=0.0, hi=1.0, doc="highest usable SOC")
    thermal_mass_kg: float = param(unit="kg", lo=1.0, hi=10000.0, doc="lumped cell mass")
    specific_heat_j_per_kgk: float = param(unit="J/(kg*K)", lo=100.0, hi=5000.0,
                                           doc="cell specific heat c_p")
    surface_area_m2: float = param(unit="m^2", lo=0.01, hi=100.0, doc="heat-exchange area")
    convection_w_per_m2k: float = param(unit="W/(m^2*K)", lo=0.0, hi=1000.0,
                                        doc="convective coefficient h")
    emissivity: float = param(0.95, unit="-", lo=0.0, hi=1.0, doc="surface emissivity")
    resistance_growth: float = param(0.0, unit="-", lo=-0.5, hi=5.0,
                                     doc="aging: relative growth of every resistance")
    capacity_fade: float = param(0.0, unit="-", lo=0.0, hi=0.9,
                                 doc="aging: relative loss of capacity")

    def __post_init__(self):
        if len(self.ocv_soc) != len(self.ocv_cell_v) or len(self.ocv_soc) < 2:
            raise ValueError("ocv_soc and ocv_cell_v must have the same length (>= 2)")
        if np.any(np.diff(self.ocv_soc) <= 0):
            raise ValueError("ocv_soc must be strictly increasing")
        n = len(self.rc_soc)
        if n < 1 or len(self.r_soc_factor) != n or len(self.c_soc_factor) != n:
            raise ValueError("rc_soc, r_soc_factor and c_soc_factor must have the same length")
        if np.any(np.diff(self.rc_soc) <= 0):
            raise ValueError("rc_soc must be strictly increasing")
        if self.cell_v_min >= self.cell_v_max:
            raise ValueError("cell_v_min must be below cell_v_max")
        if self.soc_min >= self.soc_max:
            raise ValueError("soc_min must be below soc_max")

    @property
    def capacity_ah(self) -> float:
        return self.cell_capacity_ah * self.n_parallel * (1.0 - self.capacity_fade)

    @property
    def capacity_c(self) -> float:
        return self.capacity_ah * 3600.0

    @property
    def nominal_energy_wh(self) -> float:
        """Energy between SOC 0 and 1 at ref T: Q * integral of OCV over SOC."""
        soc = np.linspace(0.0, 1.0, 2001)
        ocv = np.interp(soc, self.ocv_soc, self.ocv_cell_v) * self.n_series
        return float(self.capacity_ah * np.trapezoid(ocv, soc))

    @property
    def heat_capacity_j_per_k(self) -> float:
        return self.thermal_mass_kg * self.specific_heat_j_per_kgk


class BatteryState(NamedTuple):
    soc: np.ndarray
    v1_v: np.ndarray
    v2_v: np.ndarray
    temp_c: np.ndarray


class BatteryResult(NamedTuple):
    power_w: np.ndarray  # terminal power delivered (discharge +)
    current_a: np.ndarray
    voltage_v: np.ndarray  # terminal voltage
    ocv_v: np.ndarray
    cell_power_w: np.ndarray  # OCV * I: power released by the cells
    loss_w: np.ndarray  # (OCV - V_t) I: internal dissipation
    unmet_w: np.ndarray  # requested minus delivered terminal power
    heat_rejected_w: np.ndarray  # mean convective + radiative loss over the step


def initial_state(p: BatteryParams, soc, temp_c, batch: int | None = None) -> BatteryState:
    soc = np.asarray(soc, dtype=float)
    if batch is not None:
        soc = np.broadcast_to(soc, (batch,)).copy()
    t = np.broadcast_to(np.asarray(temp_c, dtype=float), soc.shape).copy()
    z = np.zeros_like(soc)
    return BatteryState(soc=soc, v1_v=z, v2_v=z.copy(), temp_c=t)


def pack_ocv_v(p: BatteryParams, soc, temp_c) -> np.ndarray:
    """Pack open-circuit voltage (V) at (SOC, T) (SOC clipped to [0, 1])."""
    return _battery_apply(0, p, soc, temp_c)[0]


class PackRC(NamedTuple):
    r0_ohm: np.ndarray
    r1_ohm: np.ndarray
    c1_f: np.ndarray
    r2_ohm: np.ndarray
    c2_f: np.ndarray


def pack_rc(p: BatteryParams, soc, temp_c) -> PackRC:
    """Pack R0, R1, C1, R2, C2 at (SOC, T)."""
    return PackRC(*_battery_apply(1, p, soc, temp_c)[:5])


def power_limits_w(p: BatteryParams, state: BatteryState, dt_s: float | None = None):
    """(max discharge power, max charge power) at the terminals, both >= 0 (W).

    With ``dt_s`` the currents are also capped so that one step of that length
    keeps SOC inside the usable window [soc_min, soc_max] (the BMS window).
    """
    out = _battery_apply(2, p, state.soc, state.temp_c, state.v1_v, state.v2_v,
                         dt_s=0.0 if dt_s is None else float(dt_s))
    return out[0], out[1]


def battery_step(p: BatteryParams, state: BatteryState, power_w, ambient_c, dt_s: float,
                 thermal_substeps: int = 1) -> tuple[BatteryResult, BatteryState]:
    """Deliver terminal ``power_w`` (clipped to the limits) for ``dt_s`` seconds."""
    out = _battery_apply(3, p, state.soc, state.temp_c, state.v1_v, state.v2_v, power_w,
                         ambient_c, float(dt_s), int(thermal_substeps))
    result = BatteryResult(*out[:8])
    return result, BatteryState(soc=out[8], v1_v=out[9], v2_v=out[10], temp_c=out[11])


# ----------------------------------------------------------------- compiled kernels
#
# The kernels take the battery's scalar parameters as one float64 row ``bp`` (the
# values of BATTERY_ROW, in that order: fields and the derived capacity and heat
# capacity) and its five tables as arrays; :func:`battery_row` builds the rows.

BATTERY_ROW = (
    "n_series", "n_parallel", "ocv_temp_coeff_v_per_c", "hysteresis_cell_v", "r0_cell_ohm",
    "r1_cell_ohm", "c1_cell_f", "r2_cell_ohm", "c2_cell_f", "ref_temp_c", "arrhenius_theta_k",
    "cell_v_min", "cell_v_max", "max_discharge_current_a", "max_charge_current_a",
    "max_discharge_power_w", "max_charge_power_w", "soc_min", "soc_max", "surface_area_m2",
    "convection_w_per_m2k", "emissivity", "resistance_growth", "capacity_c",
    "heat_capacity_j_per_k",
)
(_NS, _NP, _OCV_TC, _HYST, _R0, _R1, _C1, _R2, _C2, _TREF, _THETA, _VMIN, _VMAX, _IDIS, _ICH,
 _PDIS, _PCH, _SOC_MIN, _SOC_MAX, _AREA, _HCONV, _EPS, _RGROW, _CAP_C, _HEAT_C) = range(
    len(BATTERY_ROW))


def battery_row(p: BatteryParams) -> list:
    """The values of :data:`BATTERY_ROW` (each a float or, for batched parameters, an
    array over the batch), computed as the numpy properties compute them."""
    return [getattr(p, name) for name in BATTERY_ROW]


def battery_tables(p: BatteryParams) -> tuple[np.ndarray, ...]:
    """(ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor) as float64 arrays."""
    return tuple(np.ascontiguousarray(getattr(p, name), dtype=float) for name in
                 ("ocv_soc", "ocv_cell_v", "rc_soc", "r_soc_factor", "c_soc_factor"))


@inline_kernel
def pack_ocv_v_k(bp, ocv_soc, ocv_cell_v, soc: float, temp_c: float) -> float:
    """Scalar kernel of :func:`pack_ocv_v`."""
    cell = interp(clip(soc, 0.0, 1.0), ocv_soc, ocv_cell_v)
    cell = cell + bp[_OCV_TC] * (temp_c - bp[_TREF])
    return cell * bp[_NS]


@inline_kernel
def pack_rc_k(bp, rc_soc, r_soc_factor, c_soc_factor, soc: float, temp_c: float):
    """Scalar kernel of :func:`pack_rc`: (R0, R1, C1, R2, C2) of the pack."""
    s = clip(soc, 0.0, 1.0)
    t_k = temp_c + KELVIN_OFFSET
    arr = np.exp(bp[_THETA] * (1.0 / t_k - 1.0 / (bp[_TREF] + KELVIN_OFFSET)))
    rf = interp(s, rc_soc, r_soc_factor) * arr * (1.0 + bp[_RGROW])
    cf = interp(s, rc_soc, c_soc_factor)
    rs = bp[_NS] / bp[_NP]
    cs = bp[_NP] / bp[_NS]
    return (bp[_R0] * rs * rf, bp[_R1] * rs * rf, bp[_C1] * cs * cf, bp[_R2] * rs * rf,
            bp[_C2] * cs * cf)


@inline_kernel
def power_limits_w_k(bp, ocv_v: float, r0_ohm: float, soc: float, v1_v: float, v2_v: float,
                     dt_s: float):
    """Scalar kernel of :func:`power_limits_w` given OCV and R0 at the state;
    ``dt_s`` <= 0 means no SOC-window cap. (max discharge, max charge) W, >= 0."""
    hyst = bp[_HYST] * bp[_NS]
    r0 = fmax(r0_ohm, 1e-9)
    e_dis = ocv_v - hyst - v1_v - v2_v
    e_ch = ocv_v + hyst - v1_v - v2_v
    v_min, v_max = bp[_VMIN] * bp[_NS], bp[_VMAX] * bp[_NS]
    i_dis = fmin(fmin(bp[_IDIS], fmax((e_dis - v_min) / r0, 0.0)), fmax(e_dis / (2.0 * r0), 0.0))
    i_ch = fmin(bp[_ICH], fmax((v_max - e_ch) / r0, 0.0))
    if dt_s > 0.0:
        i_dis = fmin(i_dis, fmax(soc - bp[_SOC_MIN], 0.0) * bp[_CAP_C] / dt_s)
        i_ch = fmin(i_ch, fmax(bp[_SOC_MAX] - soc, 0.0) * bp[_CAP_C] / dt_s)
    p_dis = fmin(e_dis * i_dis - r0 * i_dis ** 2, bp[_PDIS])
    p_ch = fmin(e_ch * i_ch + r0 * i_ch ** 2, bp[_PCH])
    p_dis = fmax(p_dis, 0.0) if soc > bp[_SOC_MIN] else 0.0
    p_ch = fmax(p_ch, 0.0) if soc < bp[_SOC_MAX] else 0.0
    return p_dis, p_ch


@kernel
def _rc_advance_k(v: float, r: float, c: float, current: float, dt: float) -> float:
    tau = fmax(r * c, 1e-12)
    decay = np.exp(-dt / tau)
    return v * decay + r * current * (1.0 - decay)


@inline_kernel
def battery_step_k(bp, ocv_v: float, rc, p_dis_w: float, p_ch_w: float, soc: float,
                   v1_v: float, v2_v: float, temp_c: float, power_w: float, ambient_c: float,
                   dt_s: float, thermal_substeps: int):
    """Scalar kernel of :func:`battery_step`, given the state's OCV, pack RC
    ``(R0, R1, C1, R2, C2)`` and power limits.

    Returns (applied power W, current A, terminal voltage V, OCV V, cell power W,
    loss W, unmet W, heat rejected W, next SOC, next V1, next V2, next temperature degC).
    """
    r0, r1, c1, r2, c2 = rc
    applied = clip(power_w, -p_ch_w, p_dis_w)
    hyst = bp[_HYST] * bp[_NS] * sign(applied)
    e = ocv_v - hyst - v1_v - v2_v
    disc = fmax(e * e - 4.0 * r0 * applied, 0.0)
    current = 2.0 * applied / (e + np.sqrt(disc))
    v_t = e - r0 * current
    cell_power = ocv_v * current
    loss = (ocv_v - v_t) * current
    soc_next = soc - current * dt_s / bp[_CAP_C]
    v1 = _rc_advance_k(v1_v, r1, c1, current, dt_s)
    v2 = _rc_advance_k(v2_v, r2, c2, current, dt_s)
    temp = temp_c
    h = dt_s / thermal_substeps
    rejected = 0.0
    for _ in range(thermal_substeps):
        q_out = (bp[_HCONV] * bp[_AREA] * (temp - ambient_c)
                 + bp[_EPS] * STEFAN_BOLTZMANN * bp[_AREA]
                 * ((temp + KELVIN_OFFSET) ** 4.0 - (ambient_c + KELVIN_OFFSET) ** 4.0))
        temp = temp + h * (loss - q_out) / bp[_HEAT_C]
        rejected = rejected + q_out / thermal_substeps
    return (applied, current, v_t, ocv_v, cell_power, loss, power_w - applied, rejected,
            soc_next, v1, v2, temp)


@kernel
def _battery_batch(which: int, rows, row, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor,
                   c_soc_factor, soc, temp_c, v1_v, v2_v, power_w, ambient_c, dt_s: float,
                   thermal_substeps: int, out) -> None:
    """Elementwise battery kernels: ``which`` 0 OCV, 1 pack RC, 2 power limits, 3 step."""
    for i in range(soc.shape[0]):
        bp = rows[row[i]]
        ocv = pack_ocv_v_k(bp, ocv_soc, ocv_cell_v, soc[i], temp_c[i])
        if which == 0:
            out[0, i] = ocv
            continue
        rc = pack_rc_k(bp, rc_soc, r_soc_factor, c_soc_factor, soc[i], temp_c[i])
        if which == 1:
            out[0, i], out[1, i], out[2, i], out[3, i], out[4, i] = rc
            continue
        p_dis, p_ch = power_limits_w_k(bp, ocv, rc[0], soc[i], v1_v[i], v2_v[i], dt_s)
        if which == 2:
            out[0, i], out[1, i] = p_dis, p_ch
            continue
        (out[0, i], out[1, i], out[2, i], out[3, i], out[4, i], out[5, i], out[6, i],
         out[7, i], out[8, i], out[9, i], out[10, i], out[11, i]) = battery_step_k(
            bp, ocv, rc, p_dis, p_ch, soc[i], v1_v[i], v2_v[i], temp_c[i], power_w[i],
            ambient_c[i], dt_s, thermal_substeps)


def _battery_apply(which: int, p: BatteryParams, soc, temp_c, v1_v=0.0, v2_v=0.0,
                   power_w=0.0, ambient_c=0.0, dt_s: float = 0.0, thermal_substeps: int = 1):
    """:func:`_battery_batch` over the broadcast inputs (and batched parameters, one
    row each, broadcast as numpy broadcasts them): 12 arrays of their shape."""
    arrays = [np.asarray(v, dtype=float).reshape(-1) for v in battery_row(p)]
    sizes = {a.size for a in arrays} - {1}
    if len(sizes) > 1:
        raise ValueError(f"batched battery parameters disagree on the batch size: "
                         f"{sorted(sizes)}")
    n_rows = sizes.pop() if sizes else 1
    rows = np.ascontiguousarray(np.stack([np.broadcast_to(a, (n_rows,)) for a in arrays],
                                         axis=1))
    inputs = (soc, temp_c, v1_v, v2_v, power_w, ambient_c)
    shape = np.broadcast_shapes(*(np.shape(x) for x in inputs),
                                (n_rows,) if n_rows > 1 else ())
    n = int(np.prod(shape))

    def flat(a, dtype=float):
        return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=dtype),
                                                    shape)).reshape(-1)

    row = flat(np.arange(n_rows), np.int64) if n_rows > 1 else np.zeros(n, dtype=np.int64)
    out = np.empty((12, n))
    _battery_batch(which, rows, row, *battery_tables(p), *(flat(x) for x in inputs),
                   float(dt_s), int(thermal_substeps), out)
    return [o.reshape(shape) for o in out]
