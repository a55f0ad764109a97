"""Chevrolet Volt Gen II drive unit: two planetary gear sets, three clutches, five modes.

Topology (volt_gen2_energy_thesis section 3.2.4, read off the constraint rows of
the lever-diagram equations of each mode; clutch names are the thesis's)::

    PG1: sun = MGA,  ring = engine (held against reverse rotation by the OWC),
         carrier = output (to the final drive)
    PG2: sun = MGB,  carrier = output (tied to the PG1 carrier),
         ring = grounded by C2, or tied to MGA / PG1 sun by C1

Evidence, per mode (thesis 3.2.4.1, the matrices after eq. 3.22; F1, F2 are the
mesh-force rows, i.e. the speed constraints of PG1 and PG2):

- EV1 (C2 closed; C1 open, OWC unloaded): only the PG2 row,
  (S2 + R2) w_out - S2 w_MGB = 0  ->  PG2 ring grounded, MGB on the sun, output on
  the carrier.
- EV2 (C2 closed, OWC engaged): adds (S1 + R1) w_out - S1 w_MGA = 0 -> MGA on the
  PG1 sun, the PG1 ring held at zero speed by the OWC.
- LER (C2 closed, OWC freewheeling): PG1 row (S1 + R1) w_out - R1 w_e - S1 w_MGA = 0
  -> engine on the PG1 ring; engine row I_e w_e' - R1 F1 = T_e agrees.
- FER (C1 and C2 closed): MGA row absent, so MGA (PG1 sun) is tied to the grounded
  PG2 ring and stands still; the engine drives the carrier through PG1 with the sun
  held. The thesis's PG1 row here reads "(S1 + R1), -S1" in the engine column,
  which contradicts its own engine row (-R1 F1) and the symmetry of these
  matrices; the engine-on-ring form (S1 + R1) w_out = R1 w_e is used.
- HER (C1 closed, C2 open): MGA row carries -S1 F1 - R2 F2 and the PG2 row reads
  (S2 + R2) w_out - R2 w_MGA - S2 w_MGB = 0 -> MGA drives the PG1 sun and the PG2
  ring together: a compound split with two mechanical points.

(The right-hand side printed for EV2 in the thesis is garbled; the torque balance
here follows eq. 3.20-3.22 node by node instead.)

Kinematics, eq. 3.19 for each gear set, with teeth counts in place of radii
(same pitch) and k = R / S::

    w_sun + k w_ring = (1 + k) w_carrier

Output speed and torque in this module are at the axle (after the final drive,
ratio ``final_drive_ratio``): w_carrier = FD w_axle.

Torque balance (eq. 3.20-3.22 eliminated for the gear forces, which is the same as
Lagrange's equations of the ideal, massless-planet gear train): with generalised
speeds q (q = w_carrier, plus q_e = w_engine in LER and HER) and node speeds
w_i = sum_j J_ij q_j, every generalised coordinate j obeys

    sum_i J_ij (T_i - I_i dw_i/dt) = T_carrier,j      (T_carrier on the carrier row only)

where T_carrier is the torque the drive unit hands to the final drive and the sum
runs over the engine, MGA (+ PG2 ring in HER), MGB and the carrier's own inertia.
The reaction torques at grounded members do no work and drop out. Ideal gears
conserve power exactly: sum_i T_i w_i = T_carrier w_carrier + d/dt(kinetic energy);
mesh, bearing and chain losses are lumped into one final-drive efficiency.

Clipping (quasi-static, docs/design.md): the output speed and acceleration are imposed
by the cycle; the engine torque request is clipped to its envelope; in LER and HER
the engine speed is clipped to the window in which engine, MGA and MGB all stay
within their speed limits, the engine acceleration is reduced if no machine torque
can provide it, the engine torque is reduced if MGA/MGB cannot react it, and then
the output torque is clipped to what the machines can give. What is left is
reported: ``unmet_power_w`` (traction shortfall, >= 0) and
``unabsorbed_braking_power_w`` (braking the drive unit could not absorb, >= 0, for
the friction brakes), with per-node limit flags. Nothing returns NaN.

EV2 has one free torque: the MGA/MGB split. ``ev2_split="min_loss"`` (default)
picks, by a two-stage grid search, the split with the least machine loss (plus
inverter loss when inverters and a DC voltage are passed);
``"proportional"`` gives each machine the same fraction of its torque envelope.
In EV2 the OWC can only hold the PG1 ring against reverse rotation, so MGA can
only motor forward (regeneration goes to MGB), as the thesis's mode analysis
reports (4.1: regeneration in EV1, MGA only assisting at launch).

In EV1 MGA carries no torque but spins with the PG1 sun (the engine, at rest, holds
the PG1 ring); its rotor inertia is reflected to the output through PG1. In FER MGA
is held by C1 + C2 and carries no torque.

Engine start/stop transients (cranking through MGA) are not modelled here; the
engine-start penalty belongs to the EV -> ER mode-switch model (thesis 4.3).
The inertia terms are those of one mode: a mode switch changes the kinematics, and
the jump of the node speeds it implies is outside them. ``rotating_energy_j`` gives
the rotating kinetic energy, so that the vehicle step books that jump
(``evgym.vehicles.volt``, "Rotating energy").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from evgym.config import param
from evgym.physics.compiled import clip, fmax, fmin, inline_kernel, kernel
from evgym.physics.inverter import InverterParams, drive_losses_w_k
from evgym.physics.machine import MachineParams, machine_loss_w_k
from evgym.physics.machine import max_torque_nm_k as machine_max_torque_nm_k

EV1, EV2, LER, FER, HER = 0, 1, 2, 3, 4
MODE_NAMES = ("EV1", "EV2", "LER", "FER", "HER")
N_MODES = len(MODE_NAMES)
ENGINE_ON_MODES = (LER, FER, HER)

_TOL_NM = 1e-6


class _NoMachine:
    """Machine parameters for the kinematics that use none (zeros in the rows)."""

    def __getattr__(self, name):
        return 0.0


_NO_MACHINE = _NoMachine()


@dataclass(frozen=True, kw_only=True)
class DriveUnitParams:
    """Gear sets, final drive, rotating inertias and the engine envelope the drive unit
    enforces (the engine's fuel map lives with the engine model)."""

    pg1_sun_teeth: int = param(unit="teeth", lo=5, hi=500, doc="PG1 sun (MGA)")
    pg1_ring_teeth: int = param(unit="teeth", lo=10, hi=1000, doc="PG1 ring (engine)")
    pg2_sun_teeth: int = param(unit="teeth", lo=5, hi=500, doc="PG2 sun (MGB)")
    pg2_ring_teeth: int = param(unit="teeth", lo=10, hi=1000,
                                doc="PG2 ring (grounded by C2 / tied to MGA by C1)")
    final_drive_ratio: float = param(unit="-", lo=0.5, hi=20.0,
                                     doc="carrier speed / axle speed")
    final_drive_efficiency: float = param(1.0, unit="-", lo=0.5, hi=1.0,
                                          doc="lumped mesh/chain/bearing efficiency "
                                              "between carrier and axle")
    wheel_radius_m: float = param(unit="m", lo=0.1, hi=1.0, doc="dynamic rolling radius")
    engine_inertia_kgm2: float = param(unit="kg*m^2", lo=0.0, hi=5.0,
                                       doc="engine + damper + PG1 ring")
    carrier_inertia_kgm2: float = param(unit="kg*m^2", lo=0.0, hi=5.0,
                                        doc="both carriers + final drive, at carrier speed")
    pg2_ring_inertia_kgm2: float = param(unit="kg*m^2", lo=0.0, hi=5.0,
                                         doc="PG2 ring + C1 hub (moves with MGA in HER)")
    engine_max_torque_nm: float = param(unit="N*m", lo=1.0, hi=2000.0, doc="peak brake torque")
    engine_max_power_w: float = param(unit="W", lo=1e3, hi=1e6, doc="peak brake power")
    engine_min_torque_nm: float = param(0.0, unit="N*m", lo=-500.0, hi=0.0,
                                        doc="most negative brake torque allowed (fuel-cut "
                                            "drag); 0 = engine only drives")
    engine_min_speed_radps: float = param(unit="rad/s", lo=0.0, hi=1000.0,
                                          doc="lowest running speed (idle)")
    engine_max_speed_radps: float = param(unit="rad/s", lo=10.0, hi=2000.0,
                                          doc="highest running speed")

    def __post_init__(self):
        for s, r, name in ((self.pg1_sun_teeth, self.pg1_ring_teeth, "pg1"),
                           (self.pg2_sun_teeth, self.pg2_ring_teeth, "pg2")):
            if r <= s:
                raise ValueError(f"{name}_ring_teeth must exceed {name}_sun_teeth, "
                                 f"got ring {r}, sun {s}")
            if (r - s) % 2:
                raise ValueError(f"{name}: ring - sun teeth must be even (integer planet "
                                 f"teeth), got {r} - {s}")
        if self.engine_min_speed_radps >= self.engine_max_speed_radps:
            raise ValueError("engine_min_speed_radps must be below engine_max_speed_radps")

    @property
    def k1(self) -> float:
        """PG1 ring/sun ratio R1/S1."""
        return self.pg1_ring_teeth / self.pg1_sun_teeth

    @property
    def k2(self) -> float:
        """PG2 ring/sun ratio R2/S2."""
        return self.pg2_ring_teeth / self.pg2_sun_teeth

    @property
    def mgb_ratio_ev(self) -> float:
        """MGB speed / axle speed with the PG2 ring grounded (EV1, EV2, LER, FER)."""
        return (1.0 + self.k2) * self.final_drive_ratio

    @property
    def mga_ratio_ev2(self) -> float:
        """MGA speed / axle speed with the PG1 ring held (EV1, EV2)."""
        return (1.0 + self.k1) * self.final_drive_ratio

    @property
    def fer_engine_ratio(self) -> float:
        """Engine speed / axle speed in FER (PG1 sun held): FD (1 + S1/R1)."""
        return (1.0 + 1.0 / self.k1) * self.final_drive_ratio

    def axle_speed_radps(self, v_mps) -> np.ndarray:
        return np.asarray(v_mps, dtype=float) / self.wheel_radius_m


class NodeSpeeds(NamedTuple):
    mga_radps: np.ndarray
    mgb_radps: np.ndarray
    engine_radps: np.ndarray


class LimitFlags(NamedTuple):
    """True where the unclipped solution would leave the component's envelope."""

    mga_torque: np.ndarray
    mgb_torque: np.ndarray
    engine_torque: np.ndarray  # request outside envelope, or reduced so MGA/MGB can react it
    mga_speed: np.ndarray  # |speed| above max (kinematically imposed; torque envelope 0)
    mgb_speed: np.ndarray
    engine_speed: np.ndarray  # request outside the feasible window, or FER outside range
    engine_accel: np.ndarray  # requested engine acceleration not achievable

    @property
    def any(self) -> np.ndarray:
        out = np.zeros_like(self.mga_torque, dtype=bool)
        for f in self:
            out = out | f
        return out


class DriveUnitResult(NamedTuple):
    mode: np.ndarray
    # speeds (rad/s) and accelerations (rad/s^2) of every node
    axle_speed_radps: np.ndarray
    carrier_speed_radps: np.ndarray
    mga_speed_radps: np.ndarray
    mgb_speed_radps: np.ndarray
    engine_speed_radps: np.ndarray
    mga_accel_radps2: np.ndarray
    mgb_accel_radps2: np.ndarray
    engine_accel_radps2: np.ndarray
    # torques after clipping (N*m, motoring / driving positive)
    mga_torque_nm: np.ndarray
    mgb_torque_nm: np.ndarray
    engine_torque_nm: np.ndarray
    carrier_torque_nm: np.ndarray  # into the final drive
    output_torque_nm: np.ndarray  # delivered at the axle
    requested_output_torque_nm: np.ndarray
    # envelopes at the node speeds
    mga_max_torque_nm: np.ndarray
    mgb_max_torque_nm: np.ndarray
    engine_max_torque_nm: np.ndarray
    # power bookkeeping (W)
    inertia_power_w: np.ndarray  # d/dt of the drive unit's rotating kinetic energy
    final_drive_loss_w: np.ndarray  # >= 0
    unmet_torque_nm: np.ndarray  # requested - delivered at the axle (signed)
    unmet_power_w: np.ndarray  # traction shortfall at the axle, >= 0
    unabsorbed_braking_power_w: np.ndarray  # braking not absorbed (friction brakes), >= 0
    limits: LimitFlags

    @property
    def mga_power_w(self):
        return self.mga_torque_nm * self.mga_speed_radps

    @property
    def mgb_power_w(self):
        return self.mgb_torque_nm * self.mgb_speed_radps

    @property
    def engine_power_w(self):
        return self.engine_torque_nm * self.engine_speed_radps

    @property
    def output_power_w(self):
        return self.output_torque_nm * self.axle_speed_radps


# --------------------------------------------------------------------------- helpers

def _as_mode(mode) -> np.ndarray:
    m = np.asarray(mode)
    if m.dtype.kind not in "iub":
        mf = np.asarray(m, dtype=float)
        if not np.all(np.isfinite(mf)) or np.any(mf != np.round(mf)):
            raise ValueError(f"mode must be integers, one of {_mode_list()}, got {mode!r}")
        m = mf.astype(np.int64)
    m = m.astype(np.int64)
    if np.any((m < 0) | (m >= N_MODES)):
        bad = np.unique(m[(m < 0) | (m >= N_MODES)])
        raise ValueError(f"mode must be one of {_mode_list()}, got {bad.tolist()}")
    return m


def _mode_list() -> str:
    return ", ".join(f"{n}={i}" for i, n in enumerate(MODE_NAMES))


def _as_float(name: str, value) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got non-finite values")
    return a


def engine_torque_envelope_nm(p: DriveUnitParams, engine_speed_radps) -> np.ndarray:
    """Engine brake-torque ceiling min(T_peak, P_peak / w) inside the running window, else 0."""
    mga = mgb = _NO_MACHINE
    return _unit_apply(4, p, mga, mgb, 0, engine_speed_radps)[0]


# ------------------------------------------------------------------------ kinematics

def speeds(p: DriveUnitParams, mode, output_speed_radps, engine_speed_radps=0.0) -> NodeSpeeds:
    """Node speeds (MGA, MGB, engine) from the axle speed and, in LER/HER, the engine speed.

    Pure kinematics (eq. 3.19 for PG1 and PG2 with the mode's clutch constraints), no
    limits: EV modes put the engine at 0, FER at ``fer_engine_ratio`` x axle speed,
    LER/HER take ``engine_speed_radps`` as given. Linear, so it maps accelerations too.
    """
    m = _as_mode(mode)
    w_ax = _as_float("output_speed_radps", output_speed_radps)
    w_e_in = _as_float("engine_speed_radps", engine_speed_radps)
    w_a, w_b, w_e = _unit_apply(0, p, _NO_MACHINE, _NO_MACHINE, m, w_ax, w_e_in)
    return NodeSpeeds(mga_radps=w_a, mgb_radps=w_b, engine_radps=w_e)


def rotating_energy_j(p: DriveUnitParams, mga: MachineParams, mgb: MachineParams, mode,
                      output_speed_radps, engine_speed_radps=0.0) -> np.ndarray:
    """Kinetic energy (J) of the drive unit's rotating parts at these speeds.

    The inertias :func:`solve_torques` uses: MGA (with the PG2 ring in HER), MGB, the
    engine and the carrier, at the node speeds of :func:`speeds`. The inertia torques
    of a step book ``I dw/dt`` at the step's speeds within one mode; the difference
    of this energy across a step also counts what they cannot: the jump of the node
    speeds when the mode (the clutch constraints) changes, and the engine's speed
    change in LER/HER, which they book at the step's final engine speed.
    """
    m = _as_mode(mode)
    w_ax = _as_float("output_speed_radps", output_speed_radps)
    w_e = _as_float("engine_speed_radps", engine_speed_radps)
    return _unit_apply(1, p, mga, mgb, m, w_ax, w_e)[0]


def engine_speed_window_radps(p: DriveUnitParams, mga: MachineParams, mgb: MachineParams,
                              mode, output_speed_radps):
    """(lo, hi, feasible): engine speeds a mode allows at this axle speed.

    EV modes: (0, 0); FER: the fixed speed, feasible if inside the running range and
    MGB in speed; LER/HER: the running range intersected with |w_MGA| <= max and, in
    HER, |w_MGB| <= max (both are affine in the engine speed). ``feasible`` is False
    where the intersection is empty (then lo = hi = the running range clipped value
    nearest the machines' window).
    """
    m = _as_mode(mode)
    w_ax = _as_float("output_speed_radps", output_speed_radps)
    lo, hi, ok = _unit_apply(2, p, mga, mgb, m, w_ax)
    return lo, hi, ok != 0.0


def mode_engine_speed_radps(p: DriveUnitParams, mga: MachineParams, mgb: MachineParams,
                            mode, output_speed_radps, requested_engine_speed_radps=0.0):
    """Engine speed the mode implies: 0 in EV1/EV2 (engine at rest, OWC), fixed in FER,
    the request clipped to :func:`engine_speed_window_radps` in LER/HER."""
    req = _as_float("requested_engine_speed_radps", requested_engine_speed_radps)
    m = _as_mode(mode)
    w_ax = _as_float("output_speed_radps", output_speed_radps)
    return _unit_apply(3, p, mga, mgb, m, w_ax, req)[0]


# --------------------------------------------------------------------------- torques

def solve_torques(p: DriveUnitParams, mga: MachineParams, mgb: MachineParams, mode,
                  output_speed_radps, output_torque_nm, engine_speed_radps=0.0,
                  engine_torque_nm=0.0, output_accel_radps2=0.0, engine_accel_radps2=0.0,
                  *, ev2_split: str = "min_loss", engine_max_torque_nm=None,
                  inverters: tuple[InverterParams, InverterParams] | None = None,
                  dc_voltage_v=None) -> DriveUnitResult:
    """Machine torques that deliver ``output_torque_nm`` at the axle in ``mode``.

    Inputs are batched arrays (broadcast together): axle speed and acceleration,
    requested axle torque, requested engine speed/acceleration (used in LER/HER;
    EV modes hold the engine at rest, FER fixes its speed) and engine torque (ignored
    in EV modes). ``engine_max_torque_nm`` optionally replaces the engine ceiling
    (e.g. a WOT curve from the engine model) inside the running window. ``inverters``
    (TPIM-A, TPIM-B) with ``dc_voltage_v`` add inverter loss to the EV2 split cost.
    See the module docstring for the equations and the clipping order.
    """
    if ev2_split not in ("min_loss", "proportional"):
        raise ValueError(f"ev2_split must be one of 'min_loss', 'proportional', got {ev2_split!r}")
    m = _as_mode(mode)
    arrays = [_as_float(n, v) for n, v in (
        ("output_speed_radps", output_speed_radps), ("output_torque_nm", output_torque_nm),
        ("engine_speed_radps", engine_speed_radps), ("engine_torque_nm", engine_torque_nm),
        ("output_accel_radps2", output_accel_radps2),
        ("engine_accel_radps2", engine_accel_radps2))]
    if inverters is not None:
        if dc_voltage_v is None:
            raise ValueError("dc_voltage_v is required when inverters are given")
        arrays.append(_as_float("dc_voltage_v", dc_voltage_v))
    else:
        arrays.append(np.zeros(()))
    has_ext = engine_max_torque_nm is not None
    arrays.append(_as_float("engine_max_torque_nm", engine_max_torque_nm) if has_ext
                  else np.zeros(()))
    rows = _unit_rows(p, mga, mgb, inverters)
    shape = np.broadcast_shapes(m.shape, *(a.shape for a in arrays),
                                rows.shape[:1] if rows.shape[0] > 1 else ())
    n = int(np.prod(shape))
    m = _flat_to(m, shape, np.int64)
    fout = np.empty((len(_DU_FLOATS), n))
    bout = np.empty((len(LimitFlags._fields), n), dtype=np.bool_)
    _solve_torques_batch(rows, _row_index(rows, shape), EV2_GRID, EV2_RULES.index(ev2_split),
                         inverters is not None, has_ext, m,
                         *(_flat_to(a, shape) for a in arrays), fout, bout)
    out = dict(zip(_DU_FLOATS, fout, strict=True))
    return DriveUnitResult(mode=m.reshape(shape), **{k: v.reshape(shape) for k, v in out.items()},
                           limits=LimitFlags(*(f.reshape(shape) for f in bout)))


# ----------------------------------------------------------------- compiled kernels
#
# The drive unit's scalar parameters as one float64 row ``d`` (DRIVE_UNIT_ROW: the
# ratios k1, k2 and the fields, in order); each machine as its MACHINE_ROW ``ma`` /
# ``mb``, each inverter as its INVERTER_ROW ``ia`` / ``ib``.

DRIVE_UNIT_ROW = ("k1", "k2", "final_drive_ratio", "final_drive_efficiency", "wheel_radius_m",
                  "engine_inertia_kgm2", "carrier_inertia_kgm2", "pg2_ring_inertia_kgm2",
                  "engine_max_torque_nm", "engine_max_power_w", "engine_min_torque_nm",
                  "engine_min_speed_radps", "engine_max_speed_radps", "fer_engine_ratio")
(_K1, _K2, _FD, _ETA, _RADIUS, _IE, _IC, _IRING, _ETMAX, _EPMAX, _ETMIN, _EWMIN, _EWMAX,
 _FER) = range(len(DRIVE_UNIT_ROW))
# the float outputs of solve_torques_k, in order (DriveUnitResult's float fields)
_DU_FLOATS = ("axle_speed_radps", "carrier_speed_radps", "mga_speed_radps", "mgb_speed_radps",
              "engine_speed_radps", "mga_accel_radps2", "mgb_accel_radps2",
              "engine_accel_radps2", "mga_torque_nm", "mgb_torque_nm", "engine_torque_nm",
              "carrier_torque_nm", "output_torque_nm", "requested_output_torque_nm",
              "mga_max_torque_nm", "mgb_max_torque_nm", "engine_max_torque_nm",
              "inertia_power_w", "final_drive_loss_w", "unmet_torque_nm", "unmet_power_w",
              "unabsorbed_braking_power_w")
EV2_RULES = ("min_loss", "proportional")
EV2_GRID = np.linspace(0.0, 1.0, 33)  # the EV2 split's loss-search grid over [lo, hi]


@inline_kernel
def _machine_loss_k(mr, w: float, t: float) -> float:
    return machine_loss_w_k(mr[0], mr[1], mr[2], mr[3], mr[4], mr[5], mr[6], mr[7], mr[8], w, t)


@inline_kernel
def _machine_max_k(mr, w: float) -> float:
    return machine_max_torque_nm_k(mr[9], mr[10], mr[11], w)


@inline_kernel
def jacobian_k(d, mode: int):
    """Scalar kernel of the mode's speed Jacobian: (e_c, a_c, b_c, e_e, a_e, b_e)."""
    k1, k2 = d[_K1], d[_K2]
    two = mode == LER or mode == HER
    return ((1.0 + k1) / k1 if mode == FER else 0.0, 0.0 if mode == FER else 1.0 + k1,
            1.0 - k1 * k2 if mode == HER else 1.0 + k2, 1.0 if two else 0.0,
            -k1 if two else 0.0, k1 * k2 if mode == HER else 0.0)


@kernel
def rotating_energy_j_k(d, ma, mb, mode: int, output_speed_radps: float,
                        engine_speed_radps: float) -> float:
    """Scalar kernel of :func:`rotating_energy_j`."""
    e_c, a_c, b_c, e_e, a_e, b_e = jacobian_k(d, mode)
    w_c = d[_FD] * output_speed_radps
    w_e = e_c * w_c + e_e * engine_speed_radps
    w_a = a_c * w_c + a_e * engine_speed_radps
    w_b = b_c * w_c + b_e * engine_speed_radps
    i_a = ma[12] + (d[_IRING] if mode == HER else 0.0)
    return 0.5 * (i_a * w_a ** 2 + mb[12] * w_b ** 2 + d[_IE] * w_e ** 2 + d[_IC] * w_c ** 2)


@kernel
def engine_speed_window_k(d, ma, mb, mode: int, output_speed_radps: float):
    """Scalar kernel of :func:`engine_speed_window_radps`: (lo, hi, feasible)."""
    k1, k2 = d[_K1], d[_K2]
    w_c = d[_FD] * output_speed_radps
    wa_max, wb_max = ma[11], mb[11]
    e_lo, e_hi = d[_EWMIN], d[_EWMAX]
    a_lo = ((1.0 + k1) * w_c - wa_max) / k1
    a_hi = ((1.0 + k1) * w_c + wa_max) / k1
    kk = k1 * k2
    b_lo = (-wb_max - (1.0 - kk) * w_c) / kk
    b_hi = (wb_max - (1.0 - kk) * w_c) / kk
    her = mode == HER
    lo = fmax(e_lo, a_lo)
    hi = fmin(e_hi, a_hi)
    if her:
        lo = fmax(lo, b_lo)
        hi = fmin(hi, b_hi)
    free_ok = lo <= hi
    mach_lo = fmax(a_lo, b_lo) if her else a_lo
    mach_hi = fmin(a_hi, b_hi) if her else a_hi
    if not free_ok:
        nearest = clip(0.5 * (mach_lo + mach_hi), e_lo, e_hi)
        lo = nearest
        hi = nearest
    if mode == FER:
        w_fer = (1.0 + 1.0 / k1) * w_c
        fer_ok = (w_fer >= d[_EWMIN]) and (w_fer <= d[_EWMAX]) and (
            np.abs((1.0 + k2) * w_c) <= wb_max)
        return w_fer, w_fer, fer_ok
    if mode == EV1 or mode == EV2:
        return 0.0, 0.0, True
    return lo, hi, free_ok


@kernel
def mode_engine_speed_radps_k(d, ma, mb, mode: int, output_speed_radps: float,
                              requested_engine_speed_radps: float) -> float:
    """Scalar kernel of :func:`mode_engine_speed_radps`."""
    lo, hi, _ = engine_speed_window_k(d, ma, mb, mode, output_speed_radps)
    return clip(requested_engine_speed_radps, lo, hi)


@inline_kernel
def engine_torque_envelope_nm_k(d, engine_speed_radps: float) -> float:
    """Scalar kernel of :func:`engine_torque_envelope_nm`."""
    w = engine_speed_radps
    t = fmin(d[_ETMAX], d[_EPMAX] / fmax(w, 1e-9))
    running = (w >= d[_EWMIN] * (1 - 1e-12)) and (w <= d[_EWMAX] * (1 + 1e-12))
    return t if running else 0.0


@inline_kernel
def _ev2_loss_k(ma, mb, ia, ib, has_inverters: bool, v_dc: float, w_a: float, w_b: float,
                s: float, j_ac: float, j_bc: float, t_a: float) -> float:
    t_b = (s - j_ac * t_a) / j_bc
    if has_inverters:  # the vehicle's booking, gate-off at zero torque included
        loss_a, inv_a = drive_losses_w_k(ma, ia, w_a, t_a, v_dc)
        loss_b, inv_b = drive_losses_w_k(mb, ib, w_b, t_b, v_dc)
        return loss_a + inv_a + loss_b + inv_b
    return _machine_loss_k(ma, w_a, t_a) + _machine_loss_k(mb, w_b, t_b)


@kernel
def _argmin_grid_k(ma, mb, ia, ib, has_inverters, v_dc, w_a, w_b, s, j_ac, j_bc, lo, hi, u,
                   extra):
    """The point of lo + (hi - lo) u (then ``extra``) of least EV2 loss (np.argmin:
    the first least value, or the first NaN)."""
    n = u.shape[0]
    best_t = lo
    best_l = 0.0
    for k in range(n + 1):
        t = lo + (hi - lo) * u[k] if k < n else extra
        loss = _ev2_loss_k(ma, mb, ia, ib, has_inverters, v_dc, w_a, w_b, s, j_ac, j_bc, t)
        if k == 0 or (best_l == best_l and (loss < best_l or loss != loss)):
            best_t, best_l = t, loss
    return best_t


@kernel
def ev2_split_k(ma, mb, ia, ib, has_inverters: bool, v_dc: float, w_a: float, w_b: float,
                s: float, j_ac: float, j_bc: float, a_lo: float, a_hi: float, b_lo: float,
                b_hi: float, rule: int, u) -> float:
    """Scalar kernel of the EV2 torque split (MGA torque); ``rule`` 0 min_loss (grid
    ``u`` of the unit interval), 1 proportional."""
    lo = fmax(a_lo, (s - j_bc * b_hi) / j_ac)
    hi = fmin(a_hi, (s - j_bc * b_lo) / j_ac)
    hi = fmax(hi, lo)
    if rule == 1:
        cap_a = a_hi if s >= 0 else a_lo
        cap_b = b_hi if s >= 0 else b_lo
        den = j_ac * cap_a + j_bc * cap_b
        frac = s / den if np.abs(den) > 1e-12 else 0.0
        return clip(frac * cap_a, lo, hi)
    best = _argmin_grid_k(ma, mb, ia, ib, has_inverters, v_dc, w_a, w_b, s, j_ac, j_bc, lo, hi,
                          u, clip(0.0, lo, hi))
    step = (hi - lo) / (u.shape[0] - 1)
    lo2, hi2 = fmax(lo, best - step), fmin(hi, best + step)
    return _argmin_grid_k(ma, mb, ia, ib, has_inverters, v_dc, w_a, w_b, s, j_ac, j_bc, lo2,
                          hi2, u, best)


@kernel
def solve_torques_k(d, ma, mb, ia, ib, u, rule: int, has_inverters: bool, has_ext: bool,
                    m: int, w_ax: float, t_req: float, w_e_req: float, t_e_req: float,
                    acc_ax: float, acc_e_req: float, v_dc: float, ext: float):
    """Scalar kernel of :func:`solve_torques`: the 22 floats of :data:`_DU_FLOATS`,
    then the 7 limit flags of :class:`LimitFlags`."""
    k1, k2 = d[_K1], d[_K2]
    fd, eta = d[_FD], d[_ETA]
    e_c, a_c, b_c, e_e, a_e, b_e = jacobian_k(d, m)
    ev = m == EV1 or m == EV2
    two = m == LER or m == HER

    w_c = fd * w_ax
    acc_c = fd * acc_ax
    lo_e, hi_e, window_ok = engine_speed_window_k(d, ma, mb, m, w_ax)
    w_e_free = clip(w_e_req, lo_e, hi_e) if two else 0.0
    w_e = e_c * w_c + e_e * w_e_free
    fer_out = (w_e < d[_EWMIN]) or (w_e > d[_EWMAX])
    if two:
        speed_flag_e = (not window_ok) or (np.abs(w_e_free - w_e_req) > 1e-9)
    else:
        speed_flag_e = m == FER and fer_out
    w_a = a_c * w_c + a_e * w_e_free
    w_b = b_c * w_c + b_e * w_e_free

    i_a = ma[12] + (d[_IRING] if m == HER else 0.0)
    i_b = mb[12]
    i_e = d[_IE]
    i_c = d[_IC]
    a_max = _machine_max_k(ma, w_a)
    b_max = _machine_max_k(mb, w_b)
    e_env = engine_torque_envelope_nm_k(d, w_e)
    if has_ext:
        e_env = fmax(ext, 0.0) if e_env > 0 else 0.0
    running = (not ev) and (e_env > 0)
    e_hi = 0.0 if ev else e_env
    e_lo = d[_ETMIN] if running else 0.0
    held = m == EV1 or m == FER
    a_hi = 0.0 if held else a_max
    a_lo = 0.0 if held else -a_max
    b_hi, b_lo = b_max, -b_max

    m_ee = a_e ** 2 * i_a + b_e ** 2 * i_b + e_e ** 2 * i_e
    m_ec = a_e * a_c * i_a + b_e * b_c * i_b + e_e * e_c * i_e
    has_m_ee = m_ee > 1e-12
    acc_e_req2 = acc_e_req if two else 0.0

    da_req = a_c * acc_c + a_e * acc_e_req2
    if m == EV2:
        a_lo = fmin(fmax(-a_max, i_a * da_req), a_max)

    mot_req = (t_req * w_ax > 0) or ((w_ax == 0) and (t_req >= 0))
    t_c_req = t_req / (fd * eta) if mot_req else t_req * eta / fd

    # reference (unclipped) solution, for the limit flags
    t_e_ref = 0.0 if ev else t_e_req
    da = a_c * acc_c + a_e * acc_e_req2
    db = b_c * acc_c + b_e * acc_e_req2
    de = e_c * acc_c + e_e * acc_e_req2
    m_c0 = a_c * i_a * da + b_c * i_b * db + e_c * i_e * de + i_c * acc_c
    m_e0 = a_e * i_a * da + b_e * i_b * db + e_e * i_e * de
    r0 = m_e0 - t_e_ref
    ta_ler0 = r0 / -k1
    safe_bc = b_c if np.abs(b_c) > 1e-12 else 1.0
    tb_one0 = (t_c_req + m_c0 - a_c * ta_ler0 * (1.0 if m == LER else 0.0)
               - e_c * t_e_ref) / safe_bc
    tb_her0 = (t_c_req + m_c0 + a_c * r0 / k1) / (1.0 + k2)
    ta_her0 = (k1 * k2 * tb_her0 - r0) / k1
    s0 = t_c_req + m_c0
    cap_den = a_c * a_max + b_c * b_max
    frac0 = s0 / cap_den if cap_den > 1e-12 else 0.0
    if m == LER:
        ta_ref = ta_ler0
    elif m == HER:
        ta_ref = ta_her0
    elif m == EV2:
        ta_ref = frac0 * a_max
    else:
        ta_ref = 0.0
    if m == HER:
        tb_ref = tb_her0
    elif m == EV2:
        tb_ref = frac0 * b_max
    else:
        tb_ref = tb_one0

    # two-DOF modes: engine acceleration the machines can support
    p_lo = fmin(a_e * a_lo, a_e * a_hi) + fmin(b_e * b_lo, b_e * b_hi)
    p_hi = fmax(a_e * a_lo, a_e * a_hi) + fmax(b_e * b_lo, b_e * b_hi)
    big_l, big_u = e_lo + p_lo, e_hi + p_hi
    m_ee_safe = m_ee if has_m_ee else 1.0
    acc_e_lo = (big_l - m_ec * acc_c) / m_ee_safe
    acc_e_hi = (big_u - m_ec * acc_c) / m_ee_safe
    acc_e = clip(acc_e_req2, acc_e_lo, acc_e_hi) if two and has_m_ee else acc_e_req2
    accel_flag = two and (np.abs(acc_e - acc_e_req2) > 1e-9 * (1.0 + np.abs(acc_e_req2)))
    da = a_c * acc_c + a_e * acc_e
    db = b_c * acc_c + b_e * acc_e
    de = e_c * acc_c + e_e * acc_e
    m_c = a_c * i_a * da + b_c * i_b * db + e_c * i_e * de + i_c * acc_c
    m_e = a_e * i_a * da + b_e * i_b * db + e_e * i_e * de

    # engine torque: envelope, then what MGA/MGB can react (two-DOF modes)
    t_e = clip(0.0 if ev else t_e_req, e_lo, e_hi)
    if two:
        t_e = clip(t_e, fmax(e_lo, m_e - p_hi), fmin(e_hi, m_e - p_lo))
    r = m_e - t_e

    # machine torques
    ta_ler = clip(r / -k1, a_lo, a_hi)
    ta_one = ta_ler if m == LER else 0.0
    tb_one = clip((t_c_req + m_c - a_c * ta_one - e_c * t_e) / safe_bc, b_lo, b_hi)
    kk = k1 * k2
    tb_lo_h = fmax(b_lo, (k1 * a_lo + r) / kk)
    tb_hi_h = fmax(fmin(b_hi, (k1 * a_hi + r) / kk), tb_lo_h)
    tb_her = clip((t_c_req + m_c + a_c * r / k1) / (1.0 + k2), tb_lo_h, tb_hi_h)
    ta_her = (kk * tb_her - r) / k1
    if m == LER:
        t_a = ta_one
    elif m == HER:
        t_a = ta_her
    else:
        t_a = 0.0
    t_b = tb_her if m == HER else tb_one
    if m == EV2:
        s_lo = a_c * a_lo + b_c * b_lo
        s_hi = a_c * a_hi + b_c * b_hi
        s = clip(t_c_req + m_c, s_lo, s_hi)
        t_a = ev2_split_k(ma, mb, ia, ib, has_inverters, v_dc, w_a, w_b, s, a_c, b_c, a_lo,
                          a_hi, b_lo, b_hi, rule, u)
        t_b = clip((s - a_c * t_a) / b_c, b_lo, b_hi)

    # final safety clip, achieved engine acceleration, delivered torque
    t_a = clip(t_a, a_lo, a_hi)
    t_b = clip(t_b, b_lo, b_hi)
    t_e = clip(t_e, e_lo, e_hi)
    resid = e_e * t_e + a_e * t_a + b_e * t_b - m_e
    fix = two and has_m_ee and (np.abs(resid) > 1e-9 * (1.0 + np.abs(m_e)))
    if fix:
        acc_e = acc_e + resid / m_ee_safe
    accel_flag = accel_flag or fix
    da = a_c * acc_c + a_e * acc_e
    db = b_c * acc_c + b_e * acc_e
    de = e_c * acc_c + e_e * acc_e
    m_c = a_c * i_a * da + b_c * i_b * db + e_c * i_e * de + i_c * acc_c
    t_c = a_c * t_a + b_c * t_b + e_c * t_e - m_c

    mot_del = (t_c * w_c > 0) or ((w_c == 0) and (t_c >= 0))
    t_out = t_c * fd * eta if mot_del else t_c * fd / eta
    fd_loss = t_c * w_c - t_out * w_ax
    inertia_power = i_a * da * w_a + i_b * db * w_b + i_e * de * w_e + i_c * acc_c * w_c

    unmet_t = t_req - t_out
    p_req, p_del = t_req * w_ax, t_out * w_ax
    unmet_p = fmax(p_req - p_del, 0.0) if p_req > 0 else 0.0
    unabsorbed = fmax(p_del - p_req, 0.0) if p_req < 0 else 0.0

    tol = _TOL_NM
    e_req_env = 0.0 if ev else t_e_req
    return (w_ax, w_c, w_a, w_b, w_e, da, db, de, t_a, t_b, t_e, t_c, t_out, t_req, a_max,
            b_max, e_env, inertia_power, fd_loss, unmet_t, unmet_p, unabsorbed,
            (ta_ref > a_hi + tol) or (ta_ref < a_lo - tol),
            (tb_ref > b_hi + tol) or (tb_ref < b_lo - tol),
            np.abs(t_e - e_req_env) > tol,
            np.abs(w_a) > ma[11] * (1 + 1e-12),
            np.abs(w_b) > mb[11] * (1 + 1e-12),
            speed_flag_e, accel_flag)


# ----------------------------------------------------------------- numpy-facing API
#
# The functions above broadcast these kernels: the parameters (drive unit, machines,
# inverters; batched leaves give one row per vehicle) as float64 rows, every input
# flattened to the broadcast shape.

_ROW_OFFSETS = np.cumsum([0, len(DRIVE_UNIT_ROW), 13, 13, 4, 4])  # du, mga, mgb, tpim a, b


def _unit_rows(p: DriveUnitParams, mga: MachineParams, mgb: MachineParams,
               inverters=None) -> np.ndarray:
    """(R, n) float64: the drive unit's, MGA's, MGB's and the inverters' rows (zeros
    without inverters); R = 1, or the batch of batched leaves."""
    from evgym.physics.inverter import INVERTER_ROW
    from evgym.physics.machine import MACHINE_ROW

    values = ([getattr(p, n) for n in DRIVE_UNIT_ROW] + [getattr(mga, n) for n in MACHINE_ROW]
              + [getattr(mgb, n) for n in MACHINE_ROW])
    for inv in inverters if inverters is not None else (None, None):
        values += ([getattr(inv, n) for n in INVERTER_ROW] if inv is not None
                   else [0.0] * len(INVERTER_ROW))
    arrays = [np.asarray(v, dtype=float).reshape(-1) for v in values]
    sizes = {a.size for a in arrays} - {1}
    if len(sizes) > 1:
        raise ValueError(f"batched drive-unit parameters disagree on the batch size: "
                         f"{sorted(sizes)}")
    n_rows = sizes.pop() if sizes else 1
    return np.ascontiguousarray(np.stack([np.broadcast_to(a, (n_rows,)) for a in arrays],
                                         axis=1))


def _flat_to(a, shape, dtype=float) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=dtype), shape)).reshape(-1)


def _row_index(rows: np.ndarray, shape) -> np.ndarray:
    """Parameter row of each element (a batched leaf broadcasts as numpy broadcasts it)."""
    if rows.shape[0] == 1:
        return np.zeros(int(np.prod(shape)), dtype=np.int64)
    return _flat_to(np.arange(rows.shape[0]), shape, np.int64)


@kernel
def _unit_batch(which: int, rows, row, mode, x, y, out0, out1, out2):
    """Elementwise drive-unit kinematics: ``which`` 0 speeds (MGA, MGB, engine), 1 rotating
    energy, 2 engine speed window (lo, hi, feasible), 3 mode engine speed, 4 engine
    torque envelope."""
    o = _ROW_OFFSETS
    for i in range(mode.shape[0]):
        q = rows[row[i]]
        d, ma, mb = q[o[0]:o[1]], q[o[1]:o[2]], q[o[2]:o[3]]
        m = mode[i]
        if which == 0:
            e_c, a_c, b_c, e_e, a_e, b_e = jacobian_k(d, m)
            w_c = d[_FD] * x[i]
            out0[i] = a_c * w_c + a_e * y[i]
            out1[i] = b_c * w_c + b_e * y[i]
            out2[i] = e_c * w_c + e_e * y[i]
        elif which == 1:
            out0[i] = rotating_energy_j_k(d, ma, mb, m, x[i], y[i])
        elif which == 2:
            lo, hi, ok = engine_speed_window_k(d, ma, mb, m, x[i])
            out0[i], out1[i], out2[i] = lo, hi, 1.0 if ok else 0.0
        elif which == 3:
            out0[i] = mode_engine_speed_radps_k(d, ma, mb, m, x[i], y[i])
        else:
            out0[i] = engine_torque_envelope_nm_k(d, x[i])


def _unit_apply(which: int, p, mga, mgb, mode, x, y=0.0):
    """:func:`_unit_batch` over the broadcast inputs: three arrays of their shape."""
    rows = _unit_rows(p, mga, mgb)
    shape = np.broadcast_shapes(np.shape(mode), np.shape(x), np.shape(y),
                                rows.shape[:1] if rows.shape[0] > 1 else ())
    n = int(np.prod(shape))
    outs = [np.empty(n) for _ in range(3)]
    _unit_batch(which, rows, _row_index(rows, shape), _flat_to(mode, shape, np.int64),
                _flat_to(x, shape), _flat_to(y, shape), *outs)
    return tuple(o.reshape(shape) for o in outs)


@kernel
def _solve_torques_batch(rows, row, u, rule: int, has_inverters: bool, has_ext: bool, mode,
                         w_ax, t_req, w_e_req, t_e_req, acc_ax, acc_e_req, v_dc, ext, fout,
                         bout):
    o = _ROW_OFFSETS
    for i in range(mode.shape[0]):
        q = rows[row[i]]
        r = solve_torques_k(q[o[0]:o[1]], q[o[1]:o[2]], q[o[2]:o[3]], q[o[3]:o[4]],
                            q[o[4]:o[5]], u, rule, has_inverters, has_ext, mode[i], w_ax[i],
                            t_req[i], w_e_req[i], t_e_req[i], acc_ax[i], acc_e_req[i], v_dc[i],
                            ext[i])
        (fout[0, i], fout[1, i], fout[2, i], fout[3, i], fout[4, i], fout[5, i], fout[6, i],
         fout[7, i], fout[8, i], fout[9, i], fout[10, i], fout[11, i], fout[12, i],
         fout[13, i], fout[14, i], fout[15, i], fout[16, i], fout[17, i], fout[18, i],
         fout[19, i], fout[20, i], fout[21, i], bout[0, i], bout[1, i], bout[2, i],
         bout[3, i], bout[4, i], bout[5, i], bout[6, i]) = r
