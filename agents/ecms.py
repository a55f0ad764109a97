"""Adaptive equivalent consumption minimisation strategy (A-ECMS) for the Volt.

Registered as ``ecms`` (Volt, action mode ``"mode+power"``).

Method
------
Each step the agent evaluates every candidate control of the action space -- EV1
and EV2 (engine off) and each extended-range mode (LER, FER, HER) at each engine
power level ``j / (L - 1) x 75 kW`` of the env (``L = 11``: 0, 7.5, ..., 75 kW; level
0 in an ER mode is the engine idling) -- in **one** batched
:func:`evgym.vehicles.volt.volt_step` call on the current physics state tiled once
per candidate (with the look-ahead below, the same call also prices the next
steps), and takes the candidate of least equivalent power, the look-ahead's cost
to go added

    J = P_fuel + s P_cell + w_unmet P_unmet + P_limit [limit hit]
        + E_switch / dt [mode switch] + E_start / dt [engine start]
        + E_stop / dt [engine stop] + w_floor (SOC below the floor)

- ``P_fuel``: fuel power (g/s x LHV) of the step *as the physics computes it*, so
  the cranking fuel of an engine start, the transient-fuel penalty of a change in
  engine speed/torque and the cold-start and catalyst-heating penalties are in it;
- ``P_cell``: chemical power drawn from the cells (OCV x current; negative when
  charging), the quantity the SOC change and the SOC correction of the harness
  (nominal energy x delta SOC) are made of, so the battery's internal loss counts
  on both discharge and charge;
- ``s``: the equivalence factor (J of fuel per J from the cells), adapted to the
  SOC error (A-ECMS, a PI law on SOC as in Onori, Serrao & Rizzoni, *Hybrid
  Electric Vehicles: Energy Management Strategies*, Springer 2016):

      s = clip(s0 + k_p g(t) (SOC_ref - SOC) + k_i integral (SOC_ref - SOC) dt,
               s_min, s_max)
      g(t) = 1 + H / t_go                  (H = terminal_horizon_s)
      SOC_ref = SOC_target - f_KE x (m_eq v^2 / 2) / E_SOC   (f_KE = regen_reserve_fraction)

  with ``t_go`` the trip time left (the cycle is known, as it is to the DP; at
  least one step) and ``E_SOC`` the pack's nominal energy per unit SOC. Both
  additions are about where the trip *ends*, which a constant gain does not see:
  g(t) tightens the SOC hold as the end nears, so that a deficit or a surplus is
  worked off while there is time; SOC_ref keeps room for the share ``f_KE`` of the
  kinetic energy that the next stop brings back (at 130 km/h 0.7 x 1.2 MJ, ~1.3 %
  of SOC), so a trip that ends with a long braking from speed (WLTC 3b, HWFET)
  does not end above the target by that much. At a standstill SOC_ref is the target.
  ``f_KE = 0.7`` is that share as the physics gives it
  (:func:`regen_share_of_kinetic_energy`: EV1, full regen, a stop at 1 m/s^2 on the
  flat returns 0.73 / 0.73 / 0.69 of the kinetic energy to the cells from 50 / 80 /
  110 km/h; 0.56 / 0.78 at 0.5 / 1.5 m/s^2 from 80 km/h); the 1 m/s^2 is an
  ASSUMPTION (a usual service stop).

  ``s0``: one J from the cells is worth the fuel the engine -> generator ->
  battery path needs to put it back. The harness's SAE J1711 style SOC
  correction charges 1 / 0.30 = 3.33 per J of nominal energy
  (:data:`evgym.vehicles.volt.ENGINE_TO_BATTERY_EFFICIENCY`: 0.35 brake x 0.90
  generator and inverter x 0.95 battery, an average); the *marginal* efficiency
  of charging by shifting the engine's load up its optimal line is higher, so the
  costate of the charge-sustaining optimum is lower: the DP's costate on WLTC 3b,
  4270 g per unit SOC, is s = 2.89 per J from the cells at the 0.17 target (pack
  OCV 337 V there, 63.0 MJ per unit SOC). ``k_p`` per unit SOC: s moves by
  ``k_p / 100`` for 1 % of SOC error. The env ends the episode at ``soc_min``
  0.15, 2 % below the 0.17 target; no integral term by default;
- penalties: a mode switch costs ``E_switch`` (1 kJ, the env's own
  ``switch_penalty``); an engine start costs its cranking fuel and the energy
  to spin the engine up, both in the physics, and ``E_start`` on top, a stop
  ``E_stop`` (default 0). Without a look-ahead the agent is myopic about a start:
  it pays the whole cranking cost in one step and the saving of the running
  engine only over the following ones, and ``E_start`` (10 kJ in
  :data:`INSTANTANEOUS`) stands in for that; with it ``E_start`` is 0;
  ``w_unmet = 20`` J per J of demand not met and ``P_limit = 20 kW`` for a
  candidate that hits a component limit (the physics clipped it); ``w_floor``
  (1 MW per 0.1 % of SOC) for a next SOC below ``soc_min + soc_floor_margin``
  (graded, so that where every candidate ends below, the one that ends highest
  wins). All are ASSUMPTIONS (ours).

Look-ahead (``lookahead_s``)
----------------------------
The instantaneous minimum is myopic about whatever lasts longer than a step: a
start pays its cranking fuel, the engine's spin-up and the mode switch in one step
and earns the running engine's saving only over the following ones; the mode and
operating point taken now set the switch and transient costs of the next step. A
constant start penalty (``E_start``) is a crude patch for this. With a look-ahead
of ``n = lookahead_s / dt`` steps the agent adds to each candidate the least
equivalent cost of the next ``n`` steps of the known cycle after it (the speed
trace ahead, as a navigation system knows it; the DP knows the whole cycle): a
receding-horizon DP over the candidates, SOC priced linearly at this step's ``s``
for the whole horizon, solved backwards (:func:`cost_to_go`). Its parts come from
the same single batched physics call as this step's candidates (``k + 33 + k n``
rows, ``k = 35``):

- each candidate's cost in each future step at a steady operating point: an EV
  candidate with the engine off, an ER candidate with the engine already running
  at the speed and torque it asks for (:func:`lookahead_rows`); an ER candidate
  whose engine cannot run there (FER below its speed window) is not available;
- a transition between candidates (:func:`transition_costs`): a mode switch costs
  ``E_switch`` and the jump of the drive unit's rotating energy, priced at ``s``
  (what the physics books as the clutch synchronises); a change of the running
  engine's operating point, its transient fuel (the physics' MVEM map); a start,
  what each ER candidate started from EV1 in the first future step costs above its
  steady cost (cranking fuel, spin-up, switch, ``E_start``); a stop, ``E_stop``
  and the switch.

SOC, battery and engine temperatures are held at the current step's over the
horizon, and the horizon ends with no value on any candidate. ``lookahead_s = 0``
is the instantaneous ECMS.

Choice of the defaults (``s0 = 2.8``, ``k_p = 15``, ``E_start = 0``, ``H = 120 s``,
look-ahead 20 s, and ``f_KE = 0.7`` from the physics, above): the first row of
``python benchmarks/ecms_sweep.py`` on WLTC 3b, a cycle the benchmark does not
score (its default grid: s0 2.8 / 2.9 x k_p 15 / 30 x look-ahead 0 / 20 s at f_KE
0.7; the timing is in the README): +0.76 % under J1711 (+0.77 % at the DP's
costate), final SOC 0.1698, NEC +0.04 %; the same weights without the look-ahead
+4.65 %. The ranking: the SAE J1711 gap to the DP, the settings whose net energy
change is inside J1711's own 1 % window first. J1711 corrects SOC at the average
0.30 engine-to-battery efficiency, so it over-credits a surplus (the DP's costate
is about 0.8 of its rate), and it asks for the net energy change to be within 1 %
of the fuel energy for that reason; ranking by the J1711 gap alone would reward
settings that end high, ranking by the costate gap alone ignores where a run ends.

How it got there (all on WLTC 3b, the commands in the README): sweeps with f_KE
0.3 settled the look-ahead (10 / 20 / 40 s: 20 s first, 40 s no better), the start
penalty (0 ahead of 10 kJ at every setting once the look-ahead prices starts), s0
(2.6 - 3.1: 2.8 first) and k_p (7.5 - 120: 15 first, 7.5 within 0.04 points; the
instantaneous agent's 120 is 1.2 points worse with a look-ahead). Their best
ended WLTC 3b at SOC 0.1734 (-0.23 % under J1711, +0.20 % at the costate), and on
the scored cycles it ended HWFET and US06 at SOC 0.174 / 0.172, where J1711's
over-credit put it 0.55 / 0.29 % *below* the DP (+0.33 / +0.17 % at the costate).
f_KE was then set to the share the physics gives instead of the sweep's 0.3
-- after those scored runs had been seen -- and s0 and k_p swept again with it
(the default grid). :data:`INSTANTANEOUS` (s0 2.9, k_p 120, 10 kJ, H 120 s, f_KE
0.3, no look-ahead) is the first row of the earlier sweep without a look-ahead
(54 settings: s0 2.9 / 3.1 / 3.3, k_p 60 / 120, H 0 / 120 / 300 s, f_KE 0 / 0.3 /
0.6): +2.40 % under J1711 (+3.00 % at the costate), SOC 0.1748, NEC -0.92 %.
Before it: s0 3.1, k_p 120, 10 kJ, no H or f_KE, the best of a costate-ranked
sweep, ended WLTC 3b at SOC 0.1791, outside J1711's window; s0 3.0, k_p 60, no
start penalty, chosen by hand on the scored cycles before the drive unit's
rotating energy was booked across mode switches. An integral term did not earn
its place (``k_i`` 0.01 / 0.03 / 0.1 within 0.06 points of ``k_i = 0``, with the
TPIM losses before they were worked out from device data).

A running engine is not stopped before its catalyst has lit off (as the
rule-based supervisor, for emissions), which matters for cold starts only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evgym.agents.dp import CycleDemands
from evgym.agents.protocol import Agent, register_agent
from evgym.agents.rule_agents import volt_action
from evgym.physics import planetary as du
from evgym.physics.engine import transient_penalty_g
from evgym.vehicles.bev import StepDemand
from evgym.vehicles.rows import concat_rows, repeat_rows, take_rows
from evgym.vehicles.volt import (
    EV1,
    EV2,
    FER,
    HER,
    LER,
    VoltControls,
    VoltParams,
    VoltState,
    engine_request,
    initial_state,
    volt_step,
)


@dataclass(frozen=True)
class ECMSParams:
    """Weights of the A-ECMS (see the module doc; ASSUMPTIONS, ours)."""

    s0: float = 2.8  # J of fuel per J from the cells (DP costate on WLTC 3b: 2.89)
    kp: float = 15.0  # per unit of SOC error
    ki: float = 0.0  # per unit of SOC error and second
    s_min: float = 0.5
    s_max: float = 8.0
    integral_limit: float = 2.0  # |k_i x integral| at most this
    terminal_horizon_s: float = 120.0  # k_p x (1 + this / time to go); 0: a constant k_p
    regen_reserve_fraction: float = 0.7  # SOC target lowered by this x kinetic energy
    # (0.7: the share of it a stop brings back, regen_share_of_kinetic_energy)
    unmet_weight: float = 20.0  # J-equivalent per J of demand not met
    limit_penalty_w: float = 20e3  # for a candidate that hits a component limit
    switch_penalty_j: float = 1e3  # per mode switch (the env's switch_penalty, 1 kJ)
    start_penalty_j: float = 0.0  # per engine start, beyond its cranking fuel and spin-up
    stop_penalty_j: float = 0.0  # per engine stop
    soc_floor_margin: float = 0.005  # keep the next SOC this far above soc_min ...
    soc_floor_weight_w: float = 1e9  # ... or pay this per unit of SOC below (1 MW per 0.1 %)
    lookahead_s: float = 20.0  # look-ahead over the known cycle (s); 0: none

    def __post_init__(self):
        for name in ("s0", "kp", "ki", "terminal_horizon_s", "regen_reserve_fraction",
                     "lookahead_s"):
            x = getattr(self, name)
            if not np.isfinite(x) or x < 0:
                raise ValueError(f"ECMSParams.{name} must be a finite number >= 0, got {x!r}")


#: The instantaneous A-ECMS's weights (no look-ahead; the defaults before the
#: look-ahead was added, chosen by the same sweep without it: module doc).
INSTANTANEOUS = ECMSParams(s0=2.9, kp=120.0, start_penalty_j=10e3, terminal_horizon_s=120.0,
                           regen_reserve_fraction=0.3, lookahead_s=0.0)

ER_MODES = (LER, FER, HER)


def regen_share_of_kinetic_energy(p: VoltParams, speed_mps, decel_mps2: float = 1.0,
                                  soc: float = 0.17, dt_s: float = 1.0) -> np.ndarray:
    """Share of the kinetic energy (equivalent mass) that a stop brings back to the
    cells: EV1, full regen, braking at ``decel_mps2`` on the flat from each speed of
    ``speed_mps`` to a standstill, from ``soc`` (one batched run over the
    speeds). What the road load, the drive unit, the battery and the accessories
    take on the way is lost. The source of ``regen_reserve_fraction`` (module doc)."""
    v0 = np.atleast_1d(np.asarray(speed_mps, dtype=float))
    if decel_mps2 <= 0 or np.any(v0 <= 0):
        raise ValueError("regen_share_of_kinetic_energy needs speeds and a deceleration > 0")
    n = v0.size
    state = initial_state(p, n, soc=soc)
    v, cell_j = v0.copy(), np.zeros(n)
    controls = VoltControls(mode=np.full(n, EV1), engine_power_w=np.zeros(n),
                            regen_fraction=np.ones(n))
    while np.any(v > 0.0):
        v1 = np.maximum(v - decel_mps2 * dt_s, 0.0)
        res, state = volt_step(p, state, StepDemand(v, v1, np.zeros(n), np.full(n, 20.0),
                                                    dt_s), controls)
        cell_j += np.where(v > 0.0, res.cell_power_w * dt_s, 0.0)
        v = v1
    return -cell_j / (0.5 * p.road.equivalent_mass_kg * v0**2)


def candidate_controls(power_levels_w: np.ndarray):
    """(mode, engine power) of every candidate: EV1, EV2, then ER modes x levels."""
    levels = np.asarray(power_levels_w, dtype=float)
    modes = np.concatenate([[EV1, EV2], np.repeat(ER_MODES, levels.size)]).astype(np.int64)
    power = np.concatenate([[0.0, 0.0], np.tile(levels, len(ER_MODES))])
    return modes, power


def candidate_rows(state: VoltState, demand: StepDemand, modes, power):
    """Env 0's state and demand tiled once per candidate, and the candidates' controls."""
    k = np.asarray(modes).size
    return (repeat_rows(take_rows(state, slice(0, 1)), k),
            repeat_rows(take_rows(demand, slice(0, 1)), k),
            VoltControls(mode=np.asarray(modes), engine_power_w=np.asarray(power, dtype=float),
                         regen_fraction=np.ones(k)))


def equivalent_power(p: VoltParams, states: VoltState, demand: StepDemand, modes, res,
                     s: float, e: ECMSParams) -> np.ndarray:
    """J of every row (module doc), W: each row's own previous state in ``states``."""
    dt = demand.dt_s
    on = np.asarray(modes) >= LER
    stopped = np.asarray(states.engine_on, dtype=bool) & ~on
    cost = (res.fuel_power_w + s * res.cell_power_w
            + e.unmet_weight * np.maximum(res.unmet_power_w, 0.0)
            + e.limit_penalty_w * np.asarray(res.limit_hit, dtype=float)
            + e.switch_penalty_j / dt * np.asarray(res.switched, dtype=float)
            + e.start_penalty_j / dt * np.asarray(res.engine_started, dtype=float)
            + e.stop_penalty_j / dt * stopped.astype(float)
            + e.soc_floor_weight_w * np.maximum(p.battery.soc_min + e.soc_floor_margin
                                                - res.soc, 0.0))
    return cost


def ecms_costs(p: VoltParams, state: VoltState, demand: StepDemand, modes, power,
               s: float, e: ECMSParams, engine_may_stop: bool = True):
    """Equivalent power (W) of every candidate for env 0, one batched physics call.

    Returns (cost, result) with ``result`` the candidates' :class:`VoltStepResult`.
    """
    states, d, controls = candidate_rows(state, demand, modes, power)
    res, _ = volt_step(p, states, d, controls)
    cost = equivalent_power(p, states, d, modes, res, s, e)
    if not engine_may_stop:
        cost = np.where(bool(np.asarray(state.engine_on)[0]) & (np.asarray(modes) < LER),
                        np.inf, cost)
    return cost, res


def lookahead_rows(p: VoltParams, state: VoltState, future: StepDemand, modes, power):
    """Rows of the look-ahead (module doc) for the ``m`` future steps of
    ``future`` (env 0's state): the ER candidates *starting* in the first of them (from
    EV1, engine off), then every candidate at every future step in its own mode and
    at a steady operating point (an ER candidate with its engine already running at
    the speed and torque it asks for, an EV candidate with the engine off), step-major.
    ``power``: the candidates' engine power, (k,) for every step or (m, k) per step.
    """
    modes = np.asarray(modes)
    k, m = modes.size, future.v0_mps.size
    power_t = np.broadcast_to(np.asarray(power, dtype=float), (m, k)).reshape(-1)
    er = modes >= LER
    n_er = int(er.sum())
    one = take_rows(state, slice(0, 1))
    start = repeat_rows(one, n_er)._replace(
        mode=np.full(n_er, EV1, dtype=np.int64), engine_on=np.zeros(n_er, dtype=bool),
        engine_speed_radps=np.zeros(n_er), engine_torque_nm=np.zeros(n_er))
    start_d = repeat_rows(take_rows(future, slice(0, 1)), n_er)
    steady_d = repeat_rows(future, k)
    mode_t = np.tile(modes, m)
    w_ax = steady_d.v_mean_mps / p.drive_unit.wheel_radius_m
    w_e, t_e = engine_request(p, mode_t, w_ax, power_t)
    on_t = mode_t >= LER
    steady = repeat_rows(one, k * m)._replace(
        mode=mode_t, engine_on=on_t, engine_speed_radps=np.where(on_t, w_e, 0.0),
        engine_torque_nm=np.where(on_t, t_e, 0.0),
        time_since_switch_s=np.full(k * m, 1e3))  # long in its mode: no post-switch pump
    states = concat_rows(start, steady)
    demands = concat_rows(start_d, steady_d)
    controls = VoltControls(mode=np.concatenate([modes[er], mode_t]),
                            engine_power_w=np.concatenate([power_t[:k][er], power_t]),
                            regen_fraction=np.ones(n_er + k * m))
    return states, demands, controls


def rotating_energy_j(p: VoltParams, mode, speed_mps, engine_on, engine_speed_radps):
    """The drive unit's rotating energy (J) in ``mode`` at this vehicle speed."""
    return du.rotating_energy_j(p.drive_unit, p.mga, p.mgb, mode,
                                np.asarray(speed_mps) / p.drive_unit.wheel_radius_m,
                                np.where(engine_on, engine_speed_radps, 0.0))


def transition_costs(p: VoltParams, e: ECMSParams, s: float, dt: float, modes, prev, nxt,
                     start_overhead):
    """Cost (W) of going from each candidate ``j`` in one step to each ``i`` in the
    next (k x k), beyond the next step's own steady cost (module doc, look-ahead).

    ``prev`` / ``nxt``: (engine_on, engine speed, torque, rotating energy at the end /
    at the start of the step) of every candidate in the two steps, each (..., k):
    leading axes give a stack of matrices (..., k, k). A switch of mode
    costs ``switch_penalty_j`` and the jump of the rotating energy, priced at ``s``; a
    change of the engine's operating point while it runs, its transient fuel; a
    start, ``start_overhead`` (per candidate, measured from a start in the first
    future step: cranking, spin-up, switch, ``start_penalty_j``); a stop,
    ``stop_penalty_j`` on top of the switch.
    """
    on0, w0, t0, ke0 = (np.asarray(a)[..., :, None] for a in prev)
    on1, w1, t1, ke1 = (np.asarray(a)[..., None, :] for a in nxt)
    modes = np.asarray(modes)
    switch = modes[:, None] != modes[None, :]
    run_run = on0 & on1
    start = ~on0 & on1
    stop = on0 & ~on1
    cost = (e.switch_penalty_j / dt * switch + s * (ke1 - ke0) / dt
            + e.stop_penalty_j / dt * stop)
    pen = p.penalties
    if pen.transient_enabled:
        g = transient_penalty_g(p.engine, w1 - w0, t1 - t0, np.minimum(w0, w1))
        cost = cost + np.where(run_run, g * pen.transient_scale * 1e-3
                               * p.engine.fuel_lhv_j_per_kg / dt, 0.0)
    return np.where(start, np.asarray(start_overhead)[None, :], cost)


def cost_to_go(first, steady, between):
    """Least cost of the look-ahead's future steps after each candidate of this step.

    ``steady`` (m, k): each candidate's cost in each future step; ``first`` (k, k):
    the transition cost from this step's candidate ``j`` to candidate ``i`` in the
    first future step; ``between`` (m - 1, k, k): from future step ``n`` to ``n + 1``.
    Backward recursion, no value at the horizon's end. Returns (k,).
    """
    steady = np.asarray(steady, dtype=float)
    m = steady.shape[0]
    if len(between) != m - 1:
        raise ValueError(f"need {m - 1} transition matrices between {m} steps, "
                         f"got {len(between)}")
    value = steady[m - 1].copy()
    for n in range(m - 2, -1, -1):
        value = steady[n] + np.min(np.asarray(between[n]) + value[None, :], axis=1)
    return np.min(np.asarray(first) + value[None, :], axis=1)


class ECMSAgent(Agent):
    """A-ECMS over mode x engine power level (see the module doc)."""

    name = "ecms"
    action_mode = "mode+power"
    vehicles = ("volt",)

    def __init__(self, env, params: ECMSParams | None = None, **kwargs):
        super().__init__(env, **kwargs)
        self.ecms = params or ECMSParams()
        core = self.core
        levels = getattr(core, "power_levels_w", None)
        if levels is None:
            levels = np.linspace(0.0, core.engine_max_power_w, 11)
        self.modes, self.power = candidate_controls(levels)
        # J per unit SOC (the pack's nominal energy), for the SOC reference
        self.soc_energy_j = core.params.battery.nominal_energy_wh * 3600.0
        self.integral = 0.0
        self.last_s = self.ecms.s0

    def reset(self, seed=None):
        super().reset(seed)
        self.integral = 0.0
        self.last_s = self.ecms.s0

    def soc_reference(self, speed_mps: float) -> float:
        """The SOC to steer to: the target, lowered by the share
        ``regen_reserve_fraction`` of the vehicle's kinetic energy (equivalent mass)
        that the next stop would bring back to the cells, so that the battery is at
        the target when the vehicle stands (at the end of a trip)."""
        e, p = self.ecms, self.core.params
        if not e.regen_reserve_fraction:
            return float(self.core.target_soc)
        ke_j = 0.5 * p.road.equivalent_mass_kg * float(speed_mps) ** 2
        return float(self.core.target_soc - e.regen_reserve_fraction * ke_j / self.soc_energy_j)

    def equivalence_factor(self, soc: float, dt: float, time_to_go_s: float | None = None,
                           soc_ref: float | None = None) -> float:
        """s for the step; ``time_to_go_s`` (the trip time left, s) scales k_p by
        ``1 + terminal_horizon_s / time_to_go_s`` (not below one step); the SOC
        error is taken from ``soc_ref`` (default: the target)."""
        e = self.ecms
        err = (self.core.target_soc if soc_ref is None else soc_ref) - soc
        if e.ki:
            self.integral = float(np.clip(self.integral + err * dt,
                                          -e.integral_limit / e.ki, e.integral_limit / e.ki))
        kp = e.kp
        if e.terminal_horizon_s and time_to_go_s is not None:
            kp = kp * (1.0 + e.terminal_horizon_s / max(float(time_to_go_s), dt))
        s = e.s0 + kp * err + e.ki * self.integral
        return float(np.clip(s, e.s_min, e.s_max))

    def step_equivalence_factor(self, state: VoltState, demand: StepDemand) -> float:
        """s for the step about to be taken (env 0), kept as ``last_s``."""
        soc = float(np.asarray(state.battery.soc)[0])
        self.last_s = self.equivalence_factor(
            soc, demand.dt_s, self.time_to_go_s(),
            self.soc_reference(float(np.asarray(demand.v0_mps)[0])))
        return self.last_s

    def time_to_go_s(self) -> float:
        """Trip time left from the current step's start (env 0), s."""
        core = self.core
        return float(core.end[0] - core.k[0]) * float(core.dt_s)

    def lookahead_steps(self) -> int:
        """Future steps the look-ahead covers (0: none)."""
        return int(round(self.ecms.lookahead_s / float(self.core.dt_s)))

    def step_costs(self, state: VoltState, demand: StepDemand, s: float, modes=None,
                   power=None, power_ahead=None):
        """Equivalent power of each candidate for the step (env 0), the look-ahead's
        cost to go included: one batched physics call. ``modes`` / ``power``: the
        candidates (default the agent's 35); ``power_ahead(future)``: their engine
        power in each future step of ``future`` (m, k) (default ``power``)."""
        p, e = self.core.params, self.ecms
        modes = self.modes if modes is None else np.asarray(modes)
        power = self.power if power is None else np.asarray(power, dtype=float)
        lit = float(state.catalyst_c[0]) >= p.penalties.catalyst_light_off_c
        may_stop = lit or not bool(state.engine_on[0])
        n = self.lookahead_steps()
        if n == 0:
            return ecms_costs(p, state, demand, modes, power, s, e,
                              engine_may_stop=may_stop)[0]
        nxt = CycleDemands.from_core(self.core, 0, max_steps=n + 1)
        states, d, controls = candidate_rows(state, demand, modes, power)
        k, m = modes.size, nxt.n_steps - 1
        if m > 0:
            future = nxt.at(np.arange(1, m + 1), 1)
            ahead = power if power_ahead is None else power_ahead(future)
            ls, ld, lc = lookahead_rows(p, state, future, modes, ahead)
            states, d, controls = (concat_rows(states, ls), concat_rows(d, ld),
                                   concat_rows(controls, lc))
        res, _ = volt_step(p, states, d, controls)
        cost = equivalent_power(p, states, d, controls.mode, res, s, e)
        head = cost[:k]
        if not may_stop:
            head = np.where(modes < LER, np.inf, head)
        if m == 0:
            return head
        er = modes >= LER
        n_er = int(er.sum())
        dt = demand.dt_s
        sl = slice(k + n_er, None)
        steady = cost[sl].reshape(m, k)
        on = np.asarray(res.engine_on, dtype=bool)
        steady = np.where(er[None, :] & ~on[sl].reshape(m, k), np.inf, steady)
        # each candidate's operating point and rotating energy, at the end of the
        # current step and at the start and end of each future one
        w = np.where(on, res.engine_speed_radps, 0.0)
        tq = np.where(on, res.engine_torque_nm, 0.0)
        ke_end = rotating_energy_j(p, res.mode, d.v1_mps, on, res.engine_speed_radps)
        ke_start = rotating_energy_j(p, states.mode, d.v0_mps, states.engine_on,
                                     states.engine_speed_radps)
        overhead = np.full(k, np.inf)
        overhead[er] = cost[k:k + n_er] - steady[0, er]
        overhead = np.where(np.isfinite(overhead), overhead, np.inf)

        def point(rows, ke):
            return on[rows], w[rows], tq[rows], ke[rows]

        ahead_end = tuple(a.reshape(m, k) for a in point(sl, ke_end))
        ahead_start = tuple(a.reshape(m, k) for a in point(sl, ke_start))
        # from each future step to the next, and from this step to the first
        between = transition_costs(p, e, s, dt, modes, tuple(a[:-1] for a in ahead_end),
                                   tuple(a[1:] for a in ahead_start), overhead)
        first = transition_costs(p, e, s, dt, modes, point(slice(0, k), ke_end),
                                 tuple(a[0] for a in ahead_start), overhead)
        return head + cost_to_go(first, steady, between)

    def act(self, obs, info):
        core = self.core
        state, demand = core.state, core.demand_at()
        s = self.step_equivalence_factor(state, demand)
        i = int(np.argmin(self.step_costs(state, demand, s)))
        return volt_action(core, self.modes[i], self.power[i])


register_agent("ecms", ECMSAgent, action_mode="mode+power", vehicles=("volt",))
