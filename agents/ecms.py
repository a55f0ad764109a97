"""Adaptive equivalent consumption minimisation strategy (A-ECMS) for the Volt.

Registered as ``ecms`` (Volt, action mode ``"mode+power"``).

Method
------
Each step the agent evaluates every candidate control of the action space -- EV1
and EV2 (engine off) and each extended-range mode (LER, FER, HER) at each engine
power level ``j / (L - 1) x 75 kW`` of the env (``L = 11``: 0, 7.5, ..., 75 kW; level
0 in an ER mode is the engine idling) -- in **one** batched
:func:`evgym.vehicles.volt.volt_step` call on the current physics state tiled once
per candidate, and takes the candidate of least equivalent power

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
  kinetic energy that the next stop brings back (at 130 km/h 0.3 x 1.2 MJ, ~0.5 %
  of SOC), so a trip that ends with a long braking from speed (WLTC 3b, HWFET)
  does not end above the target by that much. At a standstill SOC_ref is the target.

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
  ``E_stop`` (default 0). Without ``E_start`` the agent is myopic about a start:
  it pays the whole cranking cost in one step and the saving of the running
  engine only over the following ones;
  ``w_unmet = 20`` J per J of demand not met and ``P_limit = 20 kW`` for a
  candidate that hits a component limit (the physics clipped it); ``w_floor``
  (1 MW per 0.1 % of SOC) for a next SOC below ``soc_min + soc_floor_margin``
  (graded, so that where every candidate ends below, the one that ends highest
  wins). All are ASSUMPTIONS (ours).

Choice of the defaults (``s0 = 2.9``, ``k_p = 120``, ``E_start = 10 kJ``, ``H = 120
s``, ``f_KE = 0.3``): the first row of ``python benchmarks/ecms_sweep.py`` on WLTC 3b,
a cycle the benchmark does not score (54 settings: s0 2.9 / 3.1 / 3.3, k_p 60 / 120,
H 0 / 120 / 300 s, f_KE 0 / 0.3 / 0.6; the timing is in the README). The ranking:
the SAE J1711 gap to the DP, the settings whose net energy change is inside
J1711's own 1 % window first. J1711 corrects SOC at the average 0.30
engine-to-battery efficiency, so it over-credits a surplus (the DP's costate is
about 0.8 of its rate), and it asks for the net energy change to be within 1 % of
the fuel energy for that reason; ranking by the J1711 gap alone would reward
settings that end high, ranking by the costate gap alone ignores where a run ends.
The default there: +2.40 % under J1711 (+3.00 % at the costate), final SOC 0.1748,
NEC -0.92 %. The earlier defaults (s0 3.1, k_p 120, 10 kJ, no H or f_KE, the best
of a costate-ranked sweep: +2.96 % at the costate) ended WLTC 3b at SOC 0.1791,
NEC -1.69 % (+1.85 % under J1711, outside J1711's window); without f_KE every
setting with k_p 120 ended outside it. With the TPIM losses before they were
worked out from device data: the defaults before those (s0 3.0, k_p 60, no start
penalty), chosen by hand on UDDS / HWFET / US06 before the drive unit's rotating
energy was booked across mode switches, came 16th of that sweep, and an integral
term did not earn its place (``k_i`` 0.01 / 0.03 / 0.1 within 0.06 points of
``k_i = 0``).

A running engine is not stopped before its catalyst has lit off (as the
rule-based supervisor, for emissions), which matters for cold starts only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.protocol import Agent, register_agent
from agents.rule_agents import volt_action
from evgym.vehicles.bev import StepDemand
from evgym.vehicles.rows import repeat_rows, take_rows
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
class ECMSParams:
    """Weights of the A-ECMS (see the module doc; ASSUMPTIONS, ours)."""

    s0: float = 2.9  # J of fuel per J from the cells (DP costate on WLTC 3b: 2.89)
    kp: float = 120.0  # per unit of SOC error
    ki: float = 0.0  # per unit of SOC error and second
    s_min: float = 0.5
    s_max: float = 8.0
    integral_limit: float = 2.0  # |k_i x integral| at most this
    terminal_horizon_s: float = 120.0  # k_p x (1 + this / time to go); 0: a constant k_p
    regen_reserve_fraction: float = 0.3  # SOC target lowered by this x kinetic energy
    unmet_weight: float = 20.0  # J-equivalent per J of demand not met
    limit_penalty_w: float = 20e3  # for a candidate that hits a component limit
    switch_penalty_j: float = 1e3  # per mode switch (the env's switch_penalty, 1 kJ)
    start_penalty_j: float = 10e3  # per engine start, beyond its cranking fuel and spin-up
    stop_penalty_j: float = 0.0  # per engine stop
    soc_floor_margin: float = 0.005  # keep the next SOC this far above soc_min ...
    soc_floor_weight_w: float = 1e9  # ... or pay this per unit of SOC below (1 MW per 0.1 %)


ER_MODES = (LER, FER, HER)


def candidate_controls(power_levels_w: np.ndarray):
    """(mode, engine power) of every candidate: EV1, EV2, then ER modes x levels."""
    levels = np.asarray(power_levels_w, dtype=float)
    modes = np.concatenate([[EV1, EV2], np.repeat(ER_MODES, levels.size)]).astype(np.int64)
    power = np.concatenate([[0.0, 0.0], np.tile(levels, len(ER_MODES))])
    return modes, power


def ecms_costs(p: VoltParams, state: VoltState, demand: StepDemand, modes, power,
               s: float, e: ECMSParams, engine_may_stop: bool = True):
    """Equivalent power (W) of every candidate for env 0, one batched physics call.

    Returns (cost, result) with ``result`` the candidates' :class:`VoltStepResult`.
    """
    k = modes.size
    tiled = repeat_rows(take_rows(state, slice(0, 1)), k)
    d = repeat_rows(take_rows(demand, slice(0, 1)), k)
    res, _ = volt_step(p, tiled, d, VoltControls(mode=modes, engine_power_w=power,
                                                 regen_fraction=np.ones(k)))
    dt = demand.dt_s
    was_on = bool(np.asarray(state.engine_on)[0])
    on = modes >= LER
    stopped = was_on & ~on
    cost = (res.fuel_power_w + s * res.cell_power_w
            + e.unmet_weight * np.maximum(res.unmet_power_w, 0.0)
            + e.limit_penalty_w * np.asarray(res.limit_hit, dtype=float)
            + e.switch_penalty_j / dt * np.asarray(res.switched, dtype=float)
            + e.start_penalty_j / dt * np.asarray(res.engine_started, dtype=float)
            + e.stop_penalty_j / dt * stopped.astype(float)
            + e.soc_floor_weight_w * np.maximum(p.battery.soc_min + e.soc_floor_margin
                                                - res.soc, 0.0))
    if not engine_may_stop:
        cost = np.where(stopped, np.inf, cost)
    return cost, res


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

    def act(self, obs, info):
        core = self.core
        p, state, demand = core.params, core.state, core.demand_at()
        s = self.step_equivalence_factor(state, demand)
        lit = float(state.catalyst_c[0]) >= p.penalties.catalyst_light_off_c
        cost, _ = ecms_costs(p, state, demand, self.modes, self.power, s, self.ecms,
                             engine_may_stop=lit or not bool(state.engine_on[0]))
        i = int(np.argmin(cost))
        return volt_action(core, self.modes[i], self.power[i])


register_agent("ecms", ECMSAgent, action_mode="mode+power", vehicles=("volt",))
