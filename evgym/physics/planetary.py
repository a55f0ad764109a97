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
from evgym.physics.batching import map_param_leaves, take_param_rows
from evgym.physics.inverter import InverterParams, inverter_loss_w, inverter_phase_current_a
from evgym.physics.machine import MachineParams, machine_loss_w, max_torque_nm

EV1, EV2, LER, FER, HER = 0, 1, 2, 3, 4
MODE_NAMES = ("EV1", "EV2", "LER", "FER", "HER")
N_MODES = len(MODE_NAMES)
ENGINE_ON_MODES = (LER, FER, HER)

_TOL_NM = 1e-6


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


class _Jacobian(NamedTuple):
    """Node speed = J_c * w_carrier + J_e * w_engine_free, per node (batched)."""

    e_c: np.ndarray
    a_c: np.ndarray
    b_c: np.ndarray
    e_e: np.ndarray
    a_e: np.ndarray
    b_e: np.ndarray


def _jacobian(p: DriveUnitParams, mode: np.ndarray) -> _Jacobian:
    k1, k2 = p.k1, p.k2
    m = mode
    e_c = np.where(m == FER, (1.0 + k1) / k1, 0.0)
    a_c = np.where(m == FER, 0.0, 1.0 + k1)
    b_c = np.where(m == HER, 1.0 - k1 * k2, 1.0 + k2)
    two = (m == LER) | (m == HER)
    e_e = np.where(two, 1.0, 0.0)
    a_e = np.where(two, -k1, 0.0)
    b_e = np.where(m == HER, k1 * k2, 0.0)
    return _Jacobian(e_c, a_c, b_c, e_e, a_e, b_e)


def engine_torque_envelope_nm(p: DriveUnitParams, engine_speed_radps) -> np.ndarray:
    """Engine brake-torque ceiling min(T_peak, P_peak / w) inside the running window, else 0."""
    w = np.asarray(engine_speed_radps, dtype=float)
    t = np.minimum(p.engine_max_torque_nm, p.engine_max_power_w / np.maximum(w, 1e-9))
    running = (w >= p.engine_min_speed_radps * (1 - 1e-12)) & (
        w <= p.engine_max_speed_radps * (1 + 1e-12))
    return np.where(running, t, 0.0)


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
    m, w_ax, w_e_in = np.broadcast_arrays(m, w_ax, w_e_in)
    j = _jacobian(p, m)
    w_c = p.final_drive_ratio * w_ax
    w_e = j.e_c * w_c + j.e_e * w_e_in
    w_a = j.a_c * w_c + j.a_e * w_e_in
    w_b = j.b_c * w_c + j.b_e * w_e_in
    return NodeSpeeds(mga_radps=w_a, mgb_radps=w_b, engine_radps=w_e)


def _mga_inertia_kgm2(p: DriveUnitParams, mga: MachineParams, m) -> np.ndarray:
    """Inertia on the MGA node: its rotor, plus the PG2 ring that HER couples to it."""
    return mga.rotor_inertia_kgm2 + np.where(m == HER, p.pg2_ring_inertia_kgm2, 0.0)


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
    s = speeds(p, m, w_ax, engine_speed_radps)
    i_a = _mga_inertia_kgm2(p, mga, m)
    w_c = p.final_drive_ratio * w_ax
    return 0.5 * (i_a * s.mga_radps**2 + mgb.rotor_inertia_kgm2 * s.mgb_radps**2
                  + p.engine_inertia_kgm2 * s.engine_radps**2
                  + p.carrier_inertia_kgm2 * w_c**2)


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
    m, w_ax = np.broadcast_arrays(m, w_ax)
    k1, k2 = p.k1, p.k2
    w_c = p.final_drive_ratio * w_ax
    wa_max, wb_max = mga.max_speed_radps, mgb.max_speed_radps
    e_lo = np.full(w_c.shape, p.engine_min_speed_radps)
    e_hi = np.full(w_c.shape, p.engine_max_speed_radps)
    # MGA: w_A = (1 + k1) w_c - k1 w_e in LER and HER
    a_lo = ((1.0 + k1) * w_c - wa_max) / k1
    a_hi = ((1.0 + k1) * w_c + wa_max) / k1
    # MGB in HER: w_B = (1 - k1 k2) w_c + k1 k2 w_e
    kk = k1 * k2
    b_lo = (-wb_max - (1.0 - kk) * w_c) / kk
    b_hi = (wb_max - (1.0 - kk) * w_c) / kk
    her = m == HER
    lo = np.maximum(e_lo, a_lo)
    hi = np.minimum(e_hi, a_hi)
    lo = np.where(her, np.maximum(lo, b_lo), lo)
    hi = np.where(her, np.minimum(hi, b_hi), hi)
    free_ok = lo <= hi
    # empty window: the running-range point closest to the machines' window
    mach_lo = np.where(her, np.maximum(a_lo, b_lo), a_lo)
    mach_hi = np.where(her, np.minimum(a_hi, b_hi), a_hi)
    nearest = np.clip(0.5 * (mach_lo + mach_hi), e_lo, e_hi)
    lo = np.where(free_ok, lo, nearest)
    hi = np.where(free_ok, hi, nearest)
    # FER: fixed by kinematics
    w_fer = (1.0 + 1.0 / k1) * w_c
    fer_ok = ((w_fer >= p.engine_min_speed_radps) & (w_fer <= p.engine_max_speed_radps)
              & (np.abs((1.0 + k2) * w_c) <= wb_max))
    fer = m == FER
    lo = np.where(fer, w_fer, lo)
    hi = np.where(fer, w_fer, hi)
    ev = (m == EV1) | (m == EV2)
    lo = np.where(ev, 0.0, lo)
    hi = np.where(ev, 0.0, hi)
    feasible = np.where(ev, True, np.where(fer, fer_ok, free_ok))
    return lo, hi, feasible


def mode_engine_speed_radps(p: DriveUnitParams, mga: MachineParams, mgb: MachineParams,
                            mode, output_speed_radps, requested_engine_speed_radps=0.0):
    """Engine speed the mode implies: 0 in EV1/EV2 (engine at rest, OWC), fixed in FER,
    the request clipped to :func:`engine_speed_window_radps` in LER/HER."""
    req = _as_float("requested_engine_speed_radps", requested_engine_speed_radps)
    lo, hi, _ = engine_speed_window_radps(p, mga, mgb, mode, output_speed_radps)
    return np.clip(np.broadcast_to(req, lo.shape), lo, hi)


# --------------------------------------------------------------------------- torques

def _ev2_split(mga, mgb, inverters, v_dc, w_a, w_b, s, j_ac, j_bc, a_lo, a_hi, b_lo, b_hi,
               rule: str, n_grid: int = 33):
    """MGA torque for EV2 given the generalised torque s = j_ac T_A + j_bc T_B (feasible).

    Every array, the machines' and inverters' batched parameters included, has the
    rows of the EV2 sub-batch; the loss search adds a grid axis after them."""
    lo = np.maximum(a_lo, (s - j_bc * b_hi) / j_ac)
    hi = np.minimum(a_hi, (s - j_bc * b_lo) / j_ac)
    hi = np.maximum(hi, lo)
    if rule == "proportional":
        cap_a = np.where(s >= 0, a_hi, a_lo)
        cap_b = np.where(s >= 0, b_hi, b_lo)
        den = j_ac * cap_a + j_bc * cap_b
        safe = np.where(np.abs(den) > 1e-12, den, 1.0)
        frac = np.where(np.abs(den) > 1e-12, s / safe, 0.0)
        return np.clip(frac * cap_a, lo, hi)

    # batched parameters (one value per row) broadcast against the grid axis
    mga, mgb = (map_param_leaves(x, lambda a: a[..., None]) for x in (mga, mgb))
    if inverters is not None:
        inverters = tuple(map_param_leaves(x, lambda a: a[..., None]) for x in inverters)

    def loss(t_a):
        t_b = (s[..., None] - j_ac[..., None] * t_a) / j_bc[..., None]
        wa, wb = w_a[..., None], w_b[..., None]
        loss_a, loss_b = machine_loss_w(mga, wa, t_a), machine_loss_w(mgb, wb, t_b)
        total = loss_a + loss_b
        if inverters is not None:
            inv_a, inv_b = inverters
            v = v_dc[..., None]
            i_a = inverter_phase_current_a(mga, wa, t_a, v, loss_a)
            i_b = inverter_phase_current_a(mgb, wb, t_b, v, loss_b)
            total = total + inverter_loss_w(inv_a, i_a, v, np.abs(t_a) > 1e-9)
            total = total + inverter_loss_w(inv_b, i_b, v, np.abs(t_b) > 1e-9)
        return total

    u = np.linspace(0.0, 1.0, n_grid)
    grid = lo[..., None] + (hi - lo)[..., None] * u
    grid = np.concatenate([grid, np.clip(np.zeros_like(lo), lo, hi)[..., None]], axis=-1)
    best = np.take_along_axis(grid, np.argmin(loss(grid), axis=-1)[..., None], -1)[..., 0]
    step = (hi - lo) / (n_grid - 1)
    lo2, hi2 = np.maximum(lo, best - step), np.minimum(hi, best + step)
    grid2 = lo2[..., None] + (hi2 - lo2)[..., None] * u
    grid2 = np.concatenate([grid2, best[..., None]], axis=-1)
    return np.take_along_axis(grid2, np.argmin(loss(grid2), axis=-1)[..., None], -1)[..., 0]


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
    bcast = np.broadcast_arrays(m, *arrays)
    shape = bcast[0].shape
    # work on flat copies (scalars included); outputs get the broadcast shape back
    m, w_ax, t_req, w_e_req, t_e_req, acc_ax, acc_e_req, v_dc, ext = (
        np.array(a, copy=True).reshape(-1) for a in bcast)

    # batched parameters (perturbed per row) get the same flat rows as the inputs
    def flat(a):
        return np.broadcast_to(a, shape).reshape(-1)

    p, mga, mgb = (map_param_leaves(x, flat) for x in (p, mga, mgb))
    if inverters is not None:
        inverters = tuple(map_param_leaves(x, flat) for x in inverters)

    k1, k2 = p.k1, p.k2
    fd, eta = p.final_drive_ratio, p.final_drive_efficiency
    j = _jacobian(p, m)
    ev = (m == EV1) | (m == EV2)
    two = (m == LER) | (m == HER)

    # ---- speeds: carrier from the axle, engine from the mode
    w_c = fd * w_ax
    acc_c = fd * acc_ax
    lo_e, hi_e, window_ok = engine_speed_window_radps(p, mga, mgb, m, w_ax)
    w_e_free = np.where(two, np.clip(w_e_req, lo_e, hi_e), 0.0)
    w_e = j.e_c * w_c + j.e_e * w_e_free
    fer_out = (w_e < p.engine_min_speed_radps) | (w_e > p.engine_max_speed_radps)
    speed_flag_e = np.where(two, ~window_ok | (np.abs(w_e_free - w_e_req) > 1e-9),
                            (m == FER) & fer_out)
    w_a = j.a_c * w_c + j.a_e * w_e_free
    w_b = j.b_c * w_c + j.b_e * w_e_free

    # ---- envelopes at those speeds
    i_a = _mga_inertia_kgm2(p, mga, m)
    i_b = np.full(m.shape, mgb.rotor_inertia_kgm2)
    i_e = np.full(m.shape, p.engine_inertia_kgm2)
    i_c = p.carrier_inertia_kgm2
    a_max = max_torque_nm(mga, w_a)
    b_max = max_torque_nm(mgb, w_b)
    e_env = engine_torque_envelope_nm(p, w_e)
    if has_ext:
        e_env = np.where(e_env > 0, np.clip(ext, 0.0, None), 0.0)
    running = ~ev & (e_env > 0)
    e_hi = np.where(ev, 0.0, e_env)
    e_lo = np.where(running, p.engine_min_torque_nm, 0.0)
    a_hi = np.where((m == EV1) | (m == FER), 0.0, a_max)
    a_lo = np.where((m == EV1) | (m == FER), 0.0, -a_max)
    b_hi, b_lo = b_max, -b_max

    # ---- generalised mass terms
    def inertia_terms(acc_e):
        da = j.a_c * acc_c + j.a_e * acc_e
        db = j.b_c * acc_c + j.b_e * acc_e
        de = j.e_c * acc_c + j.e_e * acc_e
        m_c = j.a_c * i_a * da + j.b_c * i_b * db + j.e_c * i_e * de + i_c * acc_c
        m_e = j.a_e * i_a * da + j.b_e * i_b * db + j.e_e * i_e * de
        return da, db, de, m_c, m_e

    m_ee = j.a_e**2 * i_a + j.b_e**2 * i_b + j.e_e**2 * i_e
    m_ec = j.a_e * j.a_c * i_a + j.b_e * j.b_c * i_b + j.e_e * j.e_c * i_e
    has_m_ee = m_ee > 1e-12
    acc_e_req2 = np.where(two, acc_e_req, 0.0)

    # EV2: OWC holds the PG1 ring against reverse rotation only -> T_A - I_A dw_A/dt >= 0
    da_req = j.a_c * acc_c + j.a_e * acc_e_req2
    a_lo = np.where(m == EV2, np.minimum(np.maximum(-a_max, i_a * da_req), a_max), a_lo)

    # ---- carrier torque request from the axle request (final-drive efficiency)
    mot_req = (t_req * w_ax > 0) | ((w_ax == 0) & (t_req >= 0))
    t_c_req = np.where(mot_req, t_req / (fd * eta), t_req * eta / fd)

    # ---- reference (unclipped) solution, for the limit flags
    t_e_ref = np.where(ev, 0.0, t_e_req)
    _, _, _, m_c0, m_e0 = inertia_terms(acc_e_req2)
    r0 = m_e0 - t_e_ref  # = a_e T_A + b_e T_B in two-DOF modes
    ta_ler0 = r0 / -k1
    safe_bc = np.where(np.abs(j.b_c) > 1e-12, j.b_c, 1.0)
    tb_one0 = (t_c_req + m_c0 - j.a_c * ta_ler0 * (m == LER) - j.e_c * t_e_ref) / safe_bc
    tb_her0 = (t_c_req + m_c0 + j.a_c * r0 / k1) / (1.0 + k2)
    ta_her0 = (k1 * k2 * tb_her0 - r0) / k1
    s0 = t_c_req + m_c0
    cap_den = j.a_c * a_max + j.b_c * b_max  # EV2 reference: proportional split, unclipped
    frac0 = np.where(cap_den > 1e-12, s0 / np.where(cap_den > 1e-12, cap_den, 1.0), 0.0)
    ta_ref = np.select([m == LER, m == HER, m == EV2], [ta_ler0, ta_her0, frac0 * a_max], 0.0)
    tb_ref = np.select([m == HER, m == EV2], [tb_her0, frac0 * b_max], tb_one0)

    # ---- two-DOF modes: engine acceleration the machines can support
    p_lo = np.minimum(j.a_e * a_lo, j.a_e * a_hi) + np.minimum(j.b_e * b_lo, j.b_e * b_hi)
    p_hi = np.maximum(j.a_e * a_lo, j.a_e * a_hi) + np.maximum(j.b_e * b_lo, j.b_e * b_hi)
    big_l, big_u = e_lo + p_lo, e_hi + p_hi
    m_ee_safe = np.where(has_m_ee, m_ee, 1.0)
    acc_e_lo = (big_l - m_ec * acc_c) / m_ee_safe
    acc_e_hi = (big_u - m_ec * acc_c) / m_ee_safe
    acc_e = np.where(two & has_m_ee, np.clip(acc_e_req2, acc_e_lo, acc_e_hi), acc_e_req2)
    accel_flag = two & (np.abs(acc_e - acc_e_req2) > 1e-9 * (1.0 + np.abs(acc_e_req2)))
    da, db, de, m_c, m_e = inertia_terms(acc_e)

    # ---- engine torque: envelope, then what MGA/MGB can react (two-DOF modes)
    t_e = np.clip(np.where(ev, 0.0, t_e_req), e_lo, e_hi)
    t_e = np.where(two, np.clip(t_e, np.maximum(e_lo, m_e - p_hi), np.minimum(e_hi, m_e - p_lo)),
                   t_e)
    r = m_e - t_e  # a_e T_A + b_e T_B

    # ---- machine torques
    # LER: the engine row fixes T_A; EV1/FER: T_A = 0; then MGB from the carrier row
    ta_ler = np.clip(r / -k1, a_lo, a_hi)
    ta_one = np.where(m == LER, ta_ler, 0.0)
    tb_one = np.clip((t_c_req + m_c - j.a_c * ta_one - j.e_c * t_e) / safe_bc, b_lo, b_hi)
    # HER: on the engine-row line, T_B within both boxes; carrier row slope 1 + k2
    kk = k1 * k2
    tb_lo_h = np.maximum(b_lo, (k1 * a_lo + r) / kk)
    tb_hi_h = np.maximum(np.minimum(b_hi, (k1 * a_hi + r) / kk), tb_lo_h)
    tb_her = np.clip((t_c_req + m_c + j.a_c * r / k1) / (1.0 + k2), tb_lo_h, tb_hi_h)
    ta_her = (kk * tb_her - r) / k1
    # EV2: free split of s = a_c T_A + b_c T_B within both boxes
    t_a = np.select([m == LER, m == HER], [ta_one, ta_her], 0.0)
    t_b = np.where(m == HER, tb_her, tb_one)
    idx = np.nonzero(m == EV2)
    if idx[0].size:
        s_lo = j.a_c * a_lo + j.b_c * b_lo
        s_hi = j.a_c * a_hi + j.b_c * b_hi
        s = np.clip(t_c_req + m_c, s_lo, s_hi)
        n = m.size
        mga2, mgb2 = take_param_rows(mga, idx, n), take_param_rows(mgb, idx, n)
        inv = (None if inverters is None
               else tuple(take_param_rows(x, idx, n) for x in inverters))
        ta2 = _ev2_split(mga2, mgb2, inv, v_dc[idx], w_a[idx], w_b[idx], s[idx], j.a_c[idx],
                         j.b_c[idx], a_lo[idx], a_hi[idx], b_lo[idx], b_hi[idx], ev2_split)
        tb2 = np.clip((s[idx] - j.a_c[idx] * ta2) / j.b_c[idx], b_lo[idx], b_hi[idx])
        t_a = t_a.copy()
        t_b = t_b.copy()
        t_a[idx] = ta2
        t_b[idx] = tb2

    # ---- final safety clip, achieved engine acceleration, delivered torque
    t_a = np.clip(t_a, a_lo, a_hi)
    t_b = np.clip(t_b, b_lo, b_hi)
    t_e = np.clip(t_e, e_lo, e_hi)
    resid = j.e_e * t_e + j.a_e * t_a + j.b_e * t_b - m_e
    fix = two & has_m_ee & (np.abs(resid) > 1e-9 * (1.0 + np.abs(m_e)))
    acc_e = np.where(fix, acc_e + resid / m_ee_safe, acc_e)
    accel_flag = accel_flag | fix
    da, db, de, m_c, m_e = inertia_terms(acc_e)
    t_c = j.a_c * t_a + j.b_c * t_b + j.e_c * t_e - m_c

    mot_del = (t_c * w_c > 0) | ((w_c == 0) & (t_c >= 0))
    t_out = np.where(mot_del, t_c * fd * eta, t_c * fd / eta)
    fd_loss = t_c * w_c - t_out * w_ax
    inertia_power = i_a * da * w_a + i_b * db * w_b + i_e * de * w_e + i_c * acc_c * w_c

    unmet_t = t_req - t_out
    p_req, p_del = t_req * w_ax, t_out * w_ax
    unmet_p = np.where(p_req > 0, np.maximum(p_req - p_del, 0.0), 0.0)
    unabsorbed = np.where(p_req < 0, np.maximum(p_del - p_req, 0.0), 0.0)

    tol = _TOL_NM
    e_req_env = np.where(ev, 0.0, t_e_req)
    flags = LimitFlags(
        mga_torque=(ta_ref > a_hi + tol) | (ta_ref < a_lo - tol),
        mgb_torque=(tb_ref > b_hi + tol) | (tb_ref < b_lo - tol),
        engine_torque=np.abs(t_e - e_req_env) > tol,
        mga_speed=np.abs(w_a) > mga.max_speed_radps * (1 + 1e-12),
        mgb_speed=np.abs(w_b) > mgb.max_speed_radps * (1 + 1e-12),
        engine_speed=speed_flag_e,
        engine_accel=accel_flag,
    )
    flags = LimitFlags(*(f.reshape(shape) for f in flags))
    out = dict(
        mode=m, axle_speed_radps=w_ax, carrier_speed_radps=w_c,
        mga_speed_radps=w_a, mgb_speed_radps=w_b, engine_speed_radps=w_e,
        mga_accel_radps2=da, mgb_accel_radps2=db, engine_accel_radps2=de,
        mga_torque_nm=t_a, mgb_torque_nm=t_b, engine_torque_nm=t_e,
        carrier_torque_nm=t_c, output_torque_nm=t_out, requested_output_torque_nm=t_req,
        mga_max_torque_nm=a_max, mgb_max_torque_nm=b_max, engine_max_torque_nm=e_env,
        inertia_power_w=inertia_power, final_drive_loss_w=fd_loss,
        unmet_torque_nm=unmet_t, unmet_power_w=unmet_p,
        unabsorbed_braking_power_w=unabsorbed,
    )
    return DriveUnitResult(**{k: v.reshape(shape) for k, v in out.items()}, limits=flags)
