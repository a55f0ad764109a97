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

      s = clip(s0 + k_p (SOC_target - SOC) + k_i integral (SOC_target - SOC) dt,
               s_min, s_max)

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

Choice of the defaults (``s0 = 3.1``, ``k_p = 120``, ``E_start = 10 kJ``): the best
of 24 settings on WLTC 3b, a cycle the benchmark does not score (``python
benchmarks/ecms_sweep.py --s0 2.9,3.1,3.3,3.5 --kp 30,60,120 --start-penalty-kj
0,10``, 225 s), ranked by the gap to the DP with the SOC change priced at the DP's
costate: +2.96 % there (J1711: +1.84 %, end SOC 0.1791; with the TPIM losses
before they were worked out from device data, +2.40 %). A ranking by the J1711
gap would reward settings that end high, since J1711 credits a surplus at 1 /
0.30 while the DP's costate is about 0.8 of that. The settings of k_p = 120 with
the 10 kJ start penalty come first for every s0 (+2.96 to +3.11 %). With the
earlier TPIM losses: the earlier defaults (s0 3.0, k_p 60, no start penalty),
chosen by hand on UDDS / HWFET / US06 before the drive unit's rotating energy was
booked across mode switches, came 16th (+3.37 %, J1711 +2.98 %), and an
integral term did not earn its place: the same grid with ``k_i`` 0.01 / 0.03 /
0.1 was at best +2.36 / +2.34 / +2.41 % (each at s0 3.1, k_p 120, 10 kJ), within
0.06 points of ``k_i = 0``.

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

    s0: float = 3.1  # J of fuel per J from the cells (DP costate on WLTC 3b: 2.89)
    kp: float = 120.0  # per unit of SOC error
    ki: float = 0.0  # per unit of SOC error and second
    s_min: float = 0.5
    s_max: float = 8.0
    integral_limit: float = 2.0  # |k_i x integral| at most this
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
        self.integral = 0.0
        self.last_s = self.ecms.s0

    def reset(self, seed=None):
        super().reset(seed)
        self.integral = 0.0
        self.last_s = self.ecms.s0

    def equivalence_factor(self, soc: float, dt: float) -> float:
        e = self.ecms
        err = self.core.target_soc - soc
        if e.ki:
            self.integral = float(np.clip(self.integral + err * dt,
                                          -e.integral_limit / e.ki, e.integral_limit / e.ki))
        s = e.s0 + e.kp * err + e.ki * self.integral
        return float(np.clip(s, e.s_min, e.s_max))

    def act(self, obs, info):
        core = self.core
        p, state, demand = core.params, core.state, core.demand_at()
        soc = float(state.battery.soc[0])
        s = self.last_s = self.equivalence_factor(soc, demand.dt_s)
        lit = float(state.catalyst_c[0]) >= p.penalties.catalyst_light_off_c
        cost, _ = ecms_costs(p, state, demand, self.modes, self.power, s, self.ecms,
                             engine_may_stop=lit or not bool(state.engine_on[0]))
        i = int(np.argmin(cost))
        return volt_action(core, self.modes[i], self.power[i])


register_agent("ecms", ECMSAgent, action_mode="mode+power", vehicles=("volt",))
