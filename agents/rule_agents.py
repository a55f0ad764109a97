"""Rule-based agents: the Volt supervisor, a power-follower, BEV max-regen and best-gear.

Every agent here is a thin :class:`~evgym.agents.protocol.Agent` around a batched
physics-level rule: ``act`` reads the physics state of env 0 (``self.core.state``)
and the demand of the coming step (``self.core.demand_at()``), asks the rule for
controls, and turns them into an action of the env's action space (any action
mode the env was built with, so the same agent runs in every variant).

Registered names
----------------
``rule-based``
    Volt: :func:`evgym.controllers.volt.volt_supervisor` (mode, engine power on the
    optimal line, start/stop hysteresis, rate-limited engine power). Preferred
    action mode ``"mode+power"``: the supervisor's engine power is rounded to the
    nearest power level of the env (0, 7.5, ..., 75 kW by default; its mode is
    kept). BEVs: ``best-gear`` below on multi-speed vehicles, ``max-regen`` on
    single-speed ones.
``power-follower``
    Volt only, ``"mode+power"``: :func:`power_follower`, the classic
    thermostat / power-follower supervisor (see its doc).
``max-regen``
    BEVs: full regeneration, keep the current gear.
``best-gear``
    BEVs (multi-speed: the two-speed Bolt): a shift map computed once from the
    machine and inverter loss maps (:func:`shift_map`), applied with hysteresis;
    full regeneration. Single-speed BEVs: the one gear, full regeneration.

Agents whose action mode is ``None`` in the registry adapt to the env's action
mode; :data:`PREFERRED_ACTION_MODES` says which mode the evaluation harness
builds the env with for each vehicle kind.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from evgym.agents.protocol import Agent, register_agent
from evgym.controllers.volt import (  # er_mode_by_speed: also importable from here
    VoltSupervisorParams,
    _ev_mode,
    _wheel_power_w,
    er_mode_by_speed,
    volt_supervisor,
)
from evgym.physics.inverter import inverter_loss_w, inverter_phase_current_a
from evgym.physics.machine import machine_loss_w, max_torque_nm
from evgym.vehicles.bev import BEVParams, BEVState, StepDemand
from evgym.vehicles.kind import vehicle_kind
from evgym.vehicles.volt import N_MODES, VoltControls, VoltParams, VoltState

# (agent name, vehicle kind) -> env action mode the harness should use when the
# agent is registered with ``action_mode=None`` (None here: the env's default).
# The Volt supervisor asks for a continuous, rate-limited engine power (3 kW/s):
# "continuous" passes it on as it is. Rounded to the "mode+power" levels (7.5 kW
# apart) the limited request could never leave a level (rounding took it back), and
# the engine stayed there while the battery emptied (seen on HWFET).
PREFERRED_ACTION_MODES: dict[tuple[str, str], str] = {("rule-based", "volt"): "continuous"}


# --------------------------------------------------------------------------- actions


def volt_action(core, mode: int, engine_power_w: float):
    """(mode, engine power) -> an action of the Volt env's action mode (env 0)."""
    mode = int(mode)
    am = core.action_mode
    if am == "mode":
        return mode
    if am == "mode+power":
        level = int(np.argmin(np.abs(core.power_levels_w - float(engine_power_w))))
        return np.array([mode, level], dtype=np.int64)
    a0 = -1.0 + (mode + 0.5) * 2.0 / N_MODES
    a1 = np.clip(2.0 * float(engine_power_w) / core.engine_max_power_w - 1.0, -1.0, 1.0)
    return np.array([a0, a1], dtype=np.float32)


def bev_action(core, gear: int, regen_fraction: float = 1.0):
    """(gear, regen fraction) -> an action of the BEV env's action mode (env 0).

    In ``"regen"`` mode the gear is not the agent's (the env's built-in rule picks
    it on a multi-speed vehicle).
    """
    am = core.action_mode
    frac = float(np.clip(regen_fraction, 0.0, 1.0))
    if am == "regen":
        return np.array([frac], dtype=np.float32)
    if am == "gear":
        return int(gear)
    g = core.params.n_gears
    a0 = -1.0 + (int(gear) + 0.5) * 2.0 / g
    return np.array([a0, 2.0 * frac - 1.0], dtype=np.float32)


# --------------------------------------------------------------------------- Volt rules


@dataclass(frozen=True)
class PowerFollowerParams:
    """Thresholds of :func:`power_follower`. Every value is an ASSUMPTION (ours): the
    classic power-follower / thermostat calibration (ADVISOR's parallel "electric
    assist" and series "power follower" strategies) scaled to the Volt, not fitted
    to any fuel result."""

    engine_on_power_w: float = 15e3  # start above this wheel power (in CS)
    engine_off_power_w: float = 5e3  # allow a stop below this wheel power once SOC >= target
    min_on_time_s: float = 5.0  # minimum run time once started
    soc_gain_w: float = 300e3  # charging power per unit SOC below target (3 kW per %)
    engine_min_power_w: float = 5e3  # lowest power asked of a running engine
    powertrain_efficiency: float = 0.88  # wheel -> bus, to size the engine request
    soc_floor_margin: float = 0.01  # start the engine at least this far above soc_min
    modes: VoltSupervisorParams = VoltSupervisorParams()  # EV/ER mode choice by speed, load


def power_follower(params: VoltParams, state: VoltState, demand: StepDemand,
                   pf: PowerFollowerParams | None = None) -> VoltControls:
    """Thermostat / power-follower supervisor of the Volt, batched.

    - charge depleting (SOC >= target + band): EV only (EV1/EV2 by battery power, as the
      rule-based supervisor);
    - thermostat: the engine starts when SOC falls below ``target - band`` (but at
      least ``soc_floor_margin`` above ``soc_min``) or the wheel power exceeds
      ``engine_on_power_w``; it stops when SOC is above ``target + band``, or when
      the wheel power is below ``engine_off_power_w`` with SOC back at the target,
      after ``min_on_time_s`` and only with a lit catalyst;
    - power follower: a running engine delivers the power the vehicle needs,
      ``max(wheel, 0) / eta + accessories + soc_gain x (target - SOC)``, clipped to
      ``[engine_min_power_w, engine max]``, on its optimal operating line, with no
      rate limit (the difference from the rule-based supervisor, which smooths
      the engine power and lets the battery buffer transients);
    - ER mode by speed as the rule-based supervisor
      (:func:`evgym.controllers.volt.er_mode_by_speed`).
    """
    s = pf or PowerFollowerParams()
    p = params
    wheel = _wheel_power_w(p, demand)
    soc = state.battery.soc
    cs = p.charge_sustaining
    soc_low = max(cs.target_soc - cs.band_soc, p.battery.soc_min + s.soc_floor_margin)
    soc_high = cs.target_soc + cs.band_soc
    in_cs = soc < soc_high
    on_time = np.where(state.engine_on, state.time_since_switch_s, 0.0)
    lit = state.catalyst_c >= p.penalties.catalyst_light_off_c
    want_on = (soc < soc_low) | (wheel > s.engine_on_power_w)
    may_stop = ((wheel < s.engine_off_power_w) & (soc >= cs.target_soc)
                & (on_time >= s.min_on_time_s) & lit)
    engine_on = in_cs & np.where(state.engine_on, ~may_stop, want_on)
    p_e = (np.maximum(wheel, 0.0) / s.powertrain_efficiency + p.aux.accessory_w
           + s.soc_gain_w * (cs.target_soc - soc))
    p_e = np.clip(p_e, s.engine_min_power_w, p.drive_unit.engine_max_power_w)
    er = er_mode_by_speed(p, state, demand, p_e, engine_on, s.modes)
    mode = np.where(engine_on, er, _ev_mode(p, state, demand, wheel, s.modes))
    n = soc.shape[0]
    return VoltControls(mode=mode.astype(np.int64), engine_power_w=np.where(engine_on, p_e, 0.0),
                        regen_fraction=np.ones(n))


# --------------------------------------------------------------------------- BEV shift map


class ShiftMap(NamedTuple):
    """Best gear over a (vehicle speed, wheel torque) grid, from the loss maps.

    ``loss_w[g, i, j]``: machine + inverter + gearbox loss (W) in gear ``g`` at
    speed ``speed_mps[i]`` and wheel torque ``wheel_torque_nm[j]`` (inf where the
    gear cannot deliver it: machine overspeed or torque above the envelope);
    ``best_gear[i, j]`` the gear of least loss (ties: the higher gear; -1 where
    no gear can deliver the torque).
    """

    speed_mps: np.ndarray
    wheel_torque_nm: np.ndarray
    loss_w: np.ndarray
    best_gear: np.ndarray

    def shift_speed_mps(self) -> np.ndarray:
        """Per wheel torque: the lowest grid speed from which the top gear is best
        (NaN where it never is) -- the shift line of a two-speed map."""
        top = self.best_gear == self.loss_w.shape[0] - 1
        first = np.argmax(top, axis=0)
        return np.where(top.any(axis=0), self.speed_mps[first], np.nan)


# Nominal DC voltage for the inverter loss of the map (the loss depends on it
# weakly; ASSUMPTION: the Bolt pack's OCV at mid SOC, ~350 V).
SHIFT_MAP_DC_VOLTAGE_V = 350.0


def _gear_loss_w(p: BEVParams, gear: int, v_mps, wheel_torque_nm, v_dc: float):
    r = p.gearbox.wheel_radius_m
    ratio = p.gearbox.ratios[gear]
    eta = p.gearbox.efficiencies[gear]
    w = v_mps / r * ratio
    # motoring: the machine gives T_w / (ratio eta); generating: T_w eta / ratio
    t = np.where(wheel_torque_nm >= 0.0, wheel_torque_nm / (ratio * eta),
                 wheel_torque_nm * eta / ratio)
    mot = machine_loss_w(p.machine, w, t)
    loss = mot + inverter_loss_w(
        p.inverter, inverter_phase_current_a(p.machine, w, t, v_dc, mot), v_dc, np.abs(t) > 1e-9)
    gb = np.abs(t * w) * (1.0 - eta)
    feasible = (np.abs(t) <= max_torque_nm(p.machine, w) * (1.0 + 1e-9)) & (
        w <= p.machine.max_speed_radps * (1.0 + 1e-9))
    return np.where(feasible, loss + gb, np.inf)


@functools.lru_cache(maxsize=8)
def shift_map(p: BEVParams, n_speed: int = 121, n_torque: int = 121,
              v_dc: float = SHIFT_MAP_DC_VOLTAGE_V) -> ShiftMap:
    """The loss-optimal gear over speed x wheel torque (computed once per vehicle).

    Speeds 0 .. the top gear's maximum vehicle speed; wheel torques +/- the
    largest wheel torque any gear can give. The loss counted is the machine's
    (copper, iron, windage, constant; with field weakening), its inverter's and
    the gearbox's, at the same wheel torque and speed in each gear: the
    comparison the Bolt paper's two-speed study makes on the efficiency maps.
    """
    r = p.gearbox.wheel_radius_m
    ratios = np.asarray(p.gearbox.ratios)
    v_max = p.machine.max_speed_radps * r / ratios.min()
    t_max = p.machine.peak_torque_nm * ratios.max()
    v = np.linspace(0.0, v_max, n_speed)
    t = np.linspace(-t_max, t_max, n_torque)
    vv, tt = np.meshgrid(v, t, indexing="ij")
    loss = np.stack([_gear_loss_w(p, g, vv, tt, v_dc) for g in range(p.n_gears)])
    # ties (equal loss, e.g. at standstill) go to the higher gear; -1 where no gear
    # can deliver the torque at that speed
    best = (p.n_gears - 1) - np.argmin(loss[::-1], axis=0)
    best = np.where(np.isfinite(loss).any(axis=0), best, -1)
    for a in (v, t, loss, best):
        a.setflags(write=False)
    return ShiftMap(v, t, loss, best)


def _interp2(x, y, table, xq, yq):
    """Bilinear interpolation on a regular grid (clamped at the edges); inf-aware:
    a cell with an infeasible corner reads as infeasible."""
    i = np.clip(np.searchsorted(x, xq) - 1, 0, x.size - 2)
    j = np.clip(np.searchsorted(y, yq) - 1, 0, y.size - 2)
    fx = np.clip((xq - x[i]) / (x[i + 1] - x[i]), 0.0, 1.0)
    fy = np.clip((yq - y[j]) / (y[j + 1] - y[j]), 0.0, 1.0)
    c = [table[..., i + a, j + b] for a in (0, 1) for b in (0, 1)]
    w = [(1 - fx) * (1 - fy), (1 - fx) * fy, fx * (1 - fy), fx * fy]
    out = sum(np.where(np.isinf(cc), 0.0, cc) * ww for cc, ww in zip(c, w, strict=True))
    bad = np.zeros(np.broadcast(*c).shape, dtype=bool)
    for cc, ww in zip(c, w, strict=True):
        bad |= np.isinf(cc) & (ww > 1e-12)
    return np.where(bad, np.inf, out)


@dataclass(frozen=True)
class ShiftParams:
    """Hysteresis of the best-gear shift map. ASSUMPTIONS (ours): a shift costs the
    rotor synchronisation energy (a few kJ) and a torque interruption, so a gear is
    left only for a clear, lasting gain."""

    hysteresis_w: float = 300.0  # shift only if the other gear loses this much less ...
    hysteresis_fraction: float = 0.05  # ... or this fraction of the current loss, if more
    min_time_in_gear_s: float = 2.0  # and not within this time of the last shift


def shift_map_gear(p: BEVParams, state: BEVState, demand: StepDemand,
                   sp: ShiftParams | None = None) -> np.ndarray:
    """Gear from the shift map with hysteresis (batched): keep the current gear
    unless another gear's map loss is lower by the hysteresis band and the minimum
    time in gear has passed, or the current gear cannot deliver the step."""
    s = sp or ShiftParams()
    g = p.n_gears
    cur = np.asarray(state.gear, dtype=np.int64)
    if g == 1:
        return cur.copy()
    m = shift_map(p)
    from evgym.physics.road_load import road_forces

    v = np.maximum(demand.v0_mps, demand.v1_mps)  # feasibility at the step's top speed
    f = road_forces(p.road, demand.v_mean_mps, demand.accel_mps2, demand.grade,
                    demand.ambient_c, p.gearbox.extra_mass_kg)
    t_wheel = f.total_n * p.gearbox.wheel_radius_m
    loss = _interp2(m.speed_mps, m.wheel_torque_nm, m.loss_w, v, t_wheel)  # (g, n)
    n = cur.shape[0]
    cur_loss = loss[cur, np.arange(n)]
    best = (g - 1) - np.argmin(loss[::-1], axis=0)
    best_loss = loss[best, np.arange(n)]
    band = np.maximum(s.hysteresis_w, s.hysteresis_fraction * np.where(
        np.isfinite(cur_loss), cur_loss, 0.0))
    gain = np.where(np.isfinite(cur_loss), cur_loss - best_loss, np.inf)
    forced = ~np.isfinite(cur_loss) & np.isfinite(best_loss)
    moving = demand.v_mean_mps > 0.1
    settled = state.time_in_gear_s >= s.min_time_in_gear_s
    shift = forced | (moving & settled & (gain > band))
    # at standstill with no torque ask for the launch gear (the map's best at low speed)
    return np.where(shift, best, cur).astype(np.int64)


# --------------------------------------------------------------------------- agents


class VoltRuleAgent(Agent):
    """The Volt's rule-based supervisor (:func:`evgym.controllers.volt.volt_supervisor`)."""

    name = "rule-based"
    action_mode = None  # adapts; the harness uses PREFERRED_ACTION_MODES
    vehicles = ("volt",)

    def __init__(self, env, supervisor: VoltSupervisorParams | None = None, **kwargs):
        super().__init__(env, **kwargs)
        self.supervisor = supervisor or VoltSupervisorParams()

    def controls(self):
        core = self.core
        return volt_supervisor(core.params, core.state, core.demand_at(), self.supervisor)

    def act(self, obs, info):
        c = self.controls()
        return volt_action(self.core, c.mode[0], c.engine_power_w[0])


class PowerFollowerAgent(VoltRuleAgent):
    """Thermostat / power-follower supervisor (:func:`power_follower`)."""

    name = "power-follower"
    action_mode = "mode+power"

    def __init__(self, env, follower: PowerFollowerParams | None = None, **kwargs):
        super().__init__(env, **kwargs)
        self.follower = follower or PowerFollowerParams()

    def controls(self):
        core = self.core
        return power_follower(core.params, core.state, core.demand_at(), self.follower)


class MaxRegenAgent(Agent):
    """Full regeneration; keep the current gear."""

    name = "max-regen"
    action_mode = None
    vehicles = ("bev",)

    def act(self, obs, info):
        return bev_action(self.core, int(self.core.state.gear[0]), 1.0)


class BestGearAgent(Agent):
    """Two-speed shift map from the loss maps, with hysteresis; full regeneration."""

    name = "best-gear"
    action_mode = None
    vehicles = ("bev",)

    def __init__(self, env, shift: ShiftParams | None = None, **kwargs):
        super().__init__(env, **kwargs)
        self.shift = shift or ShiftParams()
        if self.core.params.n_gears > 1:
            shift_map(self.core.params)  # precompute once, at construction

    def act(self, obs, info):
        core = self.core
        gear = shift_map_gear(core.params, core.state, core.demand_at(), self.shift)
        return bev_action(core, int(gear[0]), 1.0)


def _rule_based(env, **kwargs) -> Agent:
    """``rule-based``: the Volt supervisor, or best-gear / max-regen on a BEV."""
    params = env.unwrapped.core.params
    if vehicle_kind(params) == "volt":
        return VoltRuleAgent(env, **kwargs)
    if params.n_gears > 1:
        return BestGearAgent(env, **kwargs)
    return MaxRegenAgent(env, **kwargs)


register_agent("rule-based", _rule_based, action_mode=None, vehicles=("bev", "volt"))
register_agent("power-follower", PowerFollowerAgent, action_mode="mode+power",
               vehicles=("volt",))
register_agent("max-regen", MaxRegenAgent, action_mode=None, vehicles=("bev",))
register_agent("best-gear", BestGearAgent, action_mode=None, vehicles=("bev",))
