"""Evaluation harness: every agent on the same env instances, one table, plots.

::

    from evgym.agents.harness import evaluate, write_report
    rows = evaluate("volt", ["rule-based", "ecms", "power-follower"], ["udds", "hwfet"])
    write_report(rows, "eval-report")

Runs
----
For each cycle and agent, a fresh env (``gymnasium.make``) drives the **whole
cycle** (no random segment) with the agent's action mode (:func:`agent_env_kwargs`:
its registered one; a trained policy's training mode; for agents that adapt to
any mode, ``evgym.agents.rule_agents.PREFERRED_ACTION_MODES``; else the env's default).
Charge sustaining (``mode="cs"``) starts the Volt at its charge-sustaining target
SOC (0.17), charge depleting (``"cd"``) at 0.9; BEVs
start at 0.9 in both (they have no charge-sustaining operation; the label is
kept). ``warm`` (default) starts the Volt's engine warm (coolant at the thermostat,
catalyst lit), else cold at ambient. ``ambient_c`` None keeps each env's default
(Volt 22 degC; BEV: the cycle's ambient column, else 20 degC). Seeds ``0 ..
seeds-1`` go to ``agent.reset(seed)`` and ``env.reset(seed=...)``; numeric fields
are the mean over seeds, their population standard deviation is in ``std``.

Every physics step the env takes is recorded (the env core's ``physics_step`` is
wrapped for the duration of ``env.step``), so the summary is the one ``evgym
simulate`` prints for the same trace (:class:`evgym.simulate.VoltSimResult` /
:class:`evgym.simulate.SimResult`): fuel, penalties, light-off, energy audit,
energy breakdown.

Result fields (one dict per agent x cycle)
------------------------------------------
``agent, vehicle, kind`` (``"volt"`` or ``"bev"``), ``cycle, mode, warm, ambient_c,
action_mode, seeds`` (number of seeds), ``seed_list``, ``completed`` (False if the
battery emptied before the cycle's end: the row then covers only the part driven,
``cycle_duration_s`` is the whole cycle's, and the gaps to DP are None),
``distance_km, duration_s``,

- ``fuel_g``: all fuel burnt, penalties included (BEV: 0);
- ``soc_corrected_fuel_g`` (Volt; None for BEVs): SAE J1711 style,
  ``fuel_g + E_nom (SOC_0 - SOC_end) / (LHV x 0.30)``: the SOC change at the
  battery's nominal energy, converted to the fuel the engine -> generator ->
  battery path would burn to restore it (0.30 J into the battery per J of fuel,
  ``evgym.vehicles.volt.ENGINE_TO_BATTERY_EFFICIENCY``, an assumption);
  on a CD run it is the fuel equivalent of all the energy used (fuel + battery),
  not a charge-sustaining figure;
  ``soc_correction_g`` its correction term, ``soc_correction_method`` the text,
  ``soc_correction_nec`` the net battery energy change / fuel energy and
  ``soc_correction_within_j1711`` whether it is within J1711's 1 % (beyond it the
  ranking leans on the assumed 0.30: the marginal efficiency of charging by
  load-point shifting is nearer 0.35, so a run that ends above its start SOC is
  credited more than its charge cost);
- ``battery_kwh``: net battery terminal energy (discharge positive); ``wh_per_km``;
- ``mpge``: EPA miles per gallon equivalent, distance [mi] / ((fuel energy at LHV
  [kWh] + battery_kwh) / 33.705 kWh per gallon); battery energy counted at the
  battery terminals (not from the wall), None where the energy is <= 0;
  ``soc_corrected_mpg`` (Volt): the same with the SOC-corrected fuel alone;
- ``initial_soc, final_soc``;
- ``cost``, ``cost_metric``: what agents are ranked on (Volt:
  ``soc_corrected_fuel_g``; BEV: ``battery_kwh``); ``gap_to_dp``: ``(cost -
  cost_dp) / cost_dp`` against the "dp" row of the same cycle (or ``dp_costs[cycle]``
  when given), None when there is neither;
- ``dp_costate_g_per_soc`` (Volt "dp" rows): the DP's marginal value of SOC at the
  start (g of fuel per unit SOC, from its value function), and on every Volt row
  of a cycle with a DP row ``gap_to_dp_at_costate``: the gap with both runs'
  SOC change priced at that marginal value instead of the J1711 rate,
  ``fuel + costate (SOC_0 - SOC_end)``. The J1711 rate assumes 0.30 J into the
  battery per J of fuel; the DP's costate is the model's own marginal (0.74-0.82
  of the J1711 rate on UDDS/HWFET/US06: charging by load-point shifting is
  cheaper than the average), so a run that ends far from its start SOC ranks
  differently under the two (read both; the J1711 flag above says when);
- ``mode_switches`` (Volt mode changes; BEV gear shifts), ``engine_starts``,
  ``engine_on_s``, ``penalties_g`` (dict: catalyst, cold_start, cranking,
  transient, grams included in ``fuel_g``), ``penalty_g`` (their sum),
  ``catalyst_lightoff_s`` (cycle time at which the catalyst is lit after the first
  engine start; the start time itself on a warm run; None without a start),
  ``unmet_energy_wh``, ``limit_steps``, ``energy_audit_error``, ``breakdown``
  (Wh), ``wall_s`` (run time of the episode, seconds);
- ``trace`` (not JSON: dropped by :func:`json_rows`): per-step arrays of the first
  seed for the plots.
"""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from evgym.agents.protocol import agent_info, make_agent

KWH_PER_GALLON_EQUIVALENT = 33.705  # EPA: 1 US gallon of gasoline = 33.705 kWh
M_PER_MILE = 1609.344
J_PER_KWH = 3.6e6
CD_INITIAL_SOC = 0.9
BEV_INITIAL_SOC = 0.9
RUN_MODES = ("cs", "cd")

VEHICLE_ENVS = {
    "volt": "evgym/VoltPHEV-v0",
    "bolt": "evgym/BoltBEV-v0",
    "bolt2": "evgym/Bolt2Speed-v0",
}
MPGE_METHOD = ("EPA MPGe: distance [mi] / ((fuel energy at LHV + net battery terminal "
               "energy) [kWh] / 33.705 kWh per gallon equivalent)")
# Numeric fields that are averaged over seeds (with a std); dict fields per key.
TRACE_SIGNALS_VOLT = ("soc", "mode", "engine_on", "engine_speed_radps", "engine_torque_nm",
                      "fuel_g", "batt_power_w", "catalyst_c")
TRACE_SIGNALS_BEV = ("soc", "gear", "batt_power_w", "mot_speed_radps", "mot_torque_nm")


# --------------------------------------------------------------------------- set-up


def resolve_vehicle(vehicle: str):
    """(name, params, env id, kind) for a bundled vehicle name or a vehicle YAML."""
    from evgym.vehicles.kind import vehicle_kind, vehicle_params

    params = vehicle_params(vehicle)
    if vehicle_kind(params) == "volt":
        return str(vehicle), params, VEHICLE_ENVS["volt"], "volt"
    env_id = VEHICLE_ENVS["bolt2"] if params.n_gears > 1 else VEHICLE_ENVS["bolt"]
    return str(vehicle), params, env_id, "bev"


def _env_action_modes(env_id: str) -> tuple[str, ...]:
    """Action modes the env class of ``env_id`` accepts (its ``ACTION_MODES``)."""
    import gymnasium as gym

    import evgym.envs  # noqa: F401  (registers the ids)

    entry = gym.spec(env_id).entry_point
    if isinstance(entry, str):
        import importlib

        module, _, attr = entry.partition(":")
        entry = getattr(importlib.import_module(module), attr)
    return tuple(getattr(entry, "ACTION_MODES", ()))


def agent_env_kwargs(spec: str, kind: str, env_id: str) -> dict:
    """Env kwargs an agent needs (``{"action_mode": ...}`` or ``{}``: the env default).

    In order: the action mode the agent is registered with; for a trained SB3
    policy (``ppo``, ``sac``, ``dqn``), the mode it was trained in and the env
    kwargs that shaped its spaces (:func:`evgym.agents.sb3_agents.policy_env_kwargs`:
    e.g. a ``route_preview_s``); for an agent that adapts to any
    mode, ``evgym.agents.rule_agents.PREFERRED_ACTION_MODES[(name, kind)]`` where the env
    accepts that mode; else the env's default.
    """
    name, mode, _ = agent_info(spec)
    if mode is not None:
        return {"action_mode": mode}
    try:
        from evgym.agents import sb3_agents
    except ImportError:  # the rl extra is not installed
        sb3_agents = None
    if sb3_agents is not None and name in getattr(sb3_agents, "SB3_ALGOS", ()):
        return dict(sb3_agents.policy_env_kwargs(spec, env_id))
    from evgym.agents.rule_agents import PREFERRED_ACTION_MODES

    preferred = PREFERRED_ACTION_MODES.get((name, kind))
    if preferred is not None and preferred in _env_action_modes(env_id):
        return {"action_mode": preferred}
    return {}


def resolve_action_mode(spec: str, kind: str, env_id: str) -> str | None:
    """The env action mode an agent runs in (None: the env's default)."""
    return agent_env_kwargs(spec, kind, env_id).get("action_mode")


def initial_soc(kind: str, mode: str, params) -> float:
    """The SOC the harness starts an episode at (see the module doc)."""
    if kind != "volt":
        return BEV_INITIAL_SOC
    return params.charge_sustaining.target_soc if mode == "cs" else CD_INITIAL_SOC


def check_agents(agents: Sequence[str], kind: str, vehicle: str,
                 env_id: str | None = None, mode: str = "cs", params=None) -> None:
    """Raise ValueError for unknown agents, agents that do not drive ``kind``, the
    Volt's DP from a start its default grid cannot serve (charge depleting; the
    rule of :func:`evgym.agents.dp.default_grid_problem`, checked before any run) and,
    with ``env_id``, agents whose env settings cannot be resolved (e.g. a policy
    file that is missing). ``params``: the vehicle's (loaded from ``vehicle`` if
    needed)."""
    for spec in agents:
        name, _, vehicles = agent_info(spec)  # unknown -> ValueError naming the known
        if kind not in vehicles:
            raise ValueError(f"agent '{spec}' does not drive the {vehicle} "
                             f"(it supports: {', '.join(vehicles)})")
        if kind == "volt" and _is_dp(spec):
            from evgym.agents.dp import DPAgent, default_grid_problem, dp_settings

            if params is None:
                params = resolve_vehicle(vehicle)[1]
            # the grid the dp agent would solve on (the spec's preset, else its default)
            preset = spec.partition(":")[2].strip().lower() or DPAgent.DEFAULT_PRESET
            n_soc = dp_settings(preset, "volt")["n_soc"]
            problem = default_grid_problem(params, initial_soc(kind, mode, params), n_soc=n_soc)
            if problem is not None:
                raise ValueError(f"agent '{spec}' is the Volt's charge-sustaining optimum "
                                 f"(evgym.agents.dp.dp_volt_cs): in mode {mode!r}, {problem}; run "
                                 "it with mode 'cs'")
        if env_id is not None:
            agent_env_kwargs(spec, kind, env_id)


def _env_kwargs(kind, vehicle, cycle, mode, warm, ambient_c, agent_kw, params):
    kw = {"vehicle": vehicle, "cycles": [cycle], "random_segment": False}
    kw.update(agent_kw)
    if ambient_c is not None:
        kw["ambient_c"] = float(ambient_c)
    kw["init_soc"] = initial_soc(kind, mode, params)
    if kind == "volt":
        kw["cold_start"] = not warm
    return kw


# --------------------------------------------------------------------------- one episode


def run_episode(vehicle: str, agent: str, cycle, *, mode: str = "cs", seed: int = 0,
                warm: bool = True, ambient_c: float | None = None,
                env_kwargs: dict | None = None,
                agent_kwargs: dict | None = None) -> tuple[dict, dict]:
    """One agent over one whole cycle: (summary, trace). See the module doc.

    ``env_kwargs`` override the env's constructor arguments, ``agent_kwargs`` go to
    the agent's factory (e.g. ``{"params": ECMSParams(kp=60)}`` for ``ecms``).
    """
    import gymnasium as gym

    import evgym.envs  # noqa: F401  (registers the ids)
    from evgym.cycles import DriveCycle, cycle_from_arrays
    from evgym.simulate import SimResult, VoltSimResult

    if mode not in RUN_MODES:
        raise ValueError(f"mode must be one of {list(RUN_MODES)}, got {mode!r}")
    name, params, env_id, kind = resolve_vehicle(vehicle)
    check_agents([agent], kind, name, mode=mode, params=params)
    kw = _env_kwargs(kind, vehicle, cycle, mode, warm, ambient_c,
                     agent_env_kwargs(agent, kind, env_id), params)
    kw.update(env_kwargs or {})
    env = gym.make(env_id, **kw)
    core = env.unwrapped.core
    ag = make_agent(agent, env, **(agent_kwargs or {}))
    t0 = time.perf_counter()
    ag.reset(seed=seed)
    obs, info = env.reset(seed=seed)
    state0 = core.state
    soc0 = float(core.soc(state0)[0])

    rows = []
    recording = [False]
    physics_step = core.physics_step

    def recorded_step(state, demand, controls):
        res, nxt = physics_step(state, demand, controls)
        if recording[0]:
            rows.append(res)
        return res, nxt

    core.physics_step = recorded_step  # instance attribute: only this env's core
    terminated = truncated = False
    try:
        while not (terminated or truncated):
            action = ag.act(obs, info)
            recording[0] = True
            try:
                obs, _, terminated, truncated, info = env.step(action)
            finally:
                recording[0] = False
    finally:
        del core.physics_step
    wall = time.perf_counter() - t0
    trace = {k: np.stack([np.asarray(getattr(r, k)) for r in rows]) for k in rows[0]._fields}
    cyc: DriveCycle = core.cycles[0]
    full_s = float(cyc.time_s[-1] - cyc.time_s[0])
    n = len(rows)
    completed = not terminated
    if n < cyc.time_s.size - 1:  # the battery emptied first: summarise what was driven
        cyc = cycle_from_arrays(cyc.time_s[: n + 1], cyc.speed_mps[: n + 1],
                                grade=cyc.grade[: n + 1], name=cyc.name)
    amb0 = float(np.asarray(core.cycle_info()["ambient_c"])[0])
    if kind == "volt":
        sim = VoltSimResult(vehicle=params.name, cycle=cyc, dt_s=core.dt_s, trace=trace,
                            initial_soc=np.array([soc0]), params=params, run_mode=mode,
                            cold_start=not warm, ambient_c=amb0,
                            initial_coolant_c=np.asarray(state0.coolant_c, dtype=float),
                            initial_catalyst_c=np.asarray(state0.catalyst_c, dtype=float))
    else:
        sim = SimResult(vehicle=params.name, cycle=cyc, dt_s=core.dt_s, trace=trace,
                        initial_soc=np.array([soc0]))
    s = sim.summary(0)
    out = _row(s, kind, params)
    out.update(agent=agent, vehicle=name, kind=kind, cycle=core.cycle_names[0], mode=mode,
               warm=bool(warm), ambient_c=amb0, action_mode=core.action_mode,
               completed=completed, cycle_duration_s=full_s, wall_s=wall)
    if kind == "volt" and _is_dp(agent):
        out["dp_costate_g_per_soc"] = getattr(getattr(ag, "plan", None),
                                              "costate_g_per_soc", None)
    t_steps = sim.step_time_s
    tr = {"time_s": np.concatenate([[0.0], t_steps + core.dt_s]),
          "speed_mps": cyc.speed_mps.copy(), "dt_s": core.dt_s}
    for k in (TRACE_SIGNALS_VOLT if kind == "volt" else TRACE_SIGNALS_BEV):
        tr[k] = np.asarray(trace[k][:, 0])
    tr["soc"] = np.concatenate([[soc0], tr["soc"]])
    env.close()
    return out, tr


def _mpge(distance_km: float, energy_kwh: float):
    if energy_kwh <= 1e-12 or distance_km <= 0:
        return None
    return (distance_km * 1000.0 / M_PER_MILE) / (energy_kwh / KWH_PER_GALLON_EQUIVALENT)


def _row(s: dict, kind: str, params) -> dict:
    """Harness fields from a simulate summary."""
    dist = float(s["distance_km"])
    batt_kwh = float(s["battery_energy_wh"]) / 1000.0
    row = {
        "distance_km": dist,
        "duration_s": float(s["duration_s"]),
        "battery_kwh": batt_kwh,
        "wh_per_km": float(s["wh_per_km"]),
        "initial_soc": float(s["initial_soc"]),
        "final_soc": float(s["final_soc"]),
        "unmet_energy_wh": float(s["unmet_energy_wh"]),
        "energy_audit_error": float(s["energy_audit_error"]),
        "breakdown": {k: float(v) for k, v in s["breakdown"].items()},
        "mpge_method": MPGE_METHOD,
    }
    if kind == "volt":
        lhv = params.engine.fuel_lhv_j_per_kg
        fuel_kwh = s["fuel_g"] * 1e-3 * lhv / J_PER_KWH
        corr_kwh = s["soc_corrected_fuel_g"] * 1e-3 * lhv / J_PER_KWH
        pens = {k: float(v) for k, v in s["penalties_g"].items()}
        row.update(
            fuel_g=float(s["fuel_g"]),
            soc_corrected_fuel_g=float(s["soc_corrected_fuel_g"]),
            soc_correction_g=float(s["soc_correction"]["fuel_equivalent_g"]),
            soc_correction_nec=s["soc_correction"]["net_energy_change_ratio"],
            soc_correction_within_j1711=s["soc_correction"]["within_j1711_tolerance"],
            soc_correction_method=(s["soc_correction"]["method"] + "; efficiency "
                                   f"{s['soc_correction']['engine_to_battery_efficiency']:g}"),
            mpge=_mpge(dist, fuel_kwh + batt_kwh),
            soc_corrected_mpg=_mpge(dist, corr_kwh),
            cost=float(s["soc_corrected_fuel_g"]), cost_metric="soc_corrected_fuel_g",
            mode_switches=int(s["mode_switches"]), engine_starts=int(s["engine_starts"]),
            engine_on_s=float(s["engine_on_s"]), penalties_g=pens,
            penalty_g=float(sum(pens.values())),
            catalyst_lightoff_s=s["catalyst_lightoff_s"],
            limit_steps=int(s["limit_steps"]),
            mode_time_s=dict(s["mode_time_s"]),
        )
    else:
        row.update(
            fuel_g=0.0, soc_corrected_fuel_g=None, soc_correction_g=None,
            soc_correction_nec=None, soc_correction_within_j1711=None,
            soc_correction_method=None, mpge=_mpge(dist, batt_kwh), soc_corrected_mpg=None,
            cost=batt_kwh, cost_metric="battery_kwh", mode_switches=int(s["shifts"]),
            engine_starts=0, engine_on_s=0.0, penalties_g={}, penalty_g=0.0,
            catalyst_lightoff_s=None, limit_steps=None, mode_time_s={},
        )
    return row


# --------------------------------------------------------------------------- many


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def _aggregate(runs: list[dict]) -> dict:
    """Mean over seeds of the numeric fields (and of numeric dict entries); their
    population standard deviations in ``std``. Other fields: the first seed's."""
    out = dict(runs[0])
    std: dict = {}
    for key, v0 in runs[0].items():
        if _is_number(v0) and all(_is_number(r.get(key)) for r in runs):
            vals = np.array([float(r[key]) for r in runs])
            out[key] = float(vals.mean())
            std[key] = float(vals.std())
        elif isinstance(v0, dict):
            sub, sub_std = {}, {}
            for k, x in v0.items():
                if _is_number(x) and all(_is_number(r[key].get(k)) for r in runs):
                    vals = np.array([float(r[key][k]) for r in runs])
                    sub[k], sub_std[k] = float(vals.mean()), float(vals.std())
                else:
                    sub[k] = x
            out[key] = sub
            if sub_std:
                std[key] = sub_std
    for key in ("mode_switches", "engine_starts", "limit_steps"):
        if _is_number(out.get(key)) and len(runs) == 1:
            out[key] = int(round(out[key]))
    out["completed"] = all(r["completed"] for r in runs)
    out["std"] = std
    return out


def evaluate(vehicle: str, agents: Sequence[str], cycles: Sequence, mode: str = "cs",
             seeds: int = 1, warm: bool = True, ambient_c: float | None = None,
             dp_costs: dict | None = None,
             progress: Callable[[str], None] | None = None,
             workers: int | None = None, address: str | None = None) -> list[dict]:
    """Run every agent on every cycle (fresh env per run); one dict per agent x cycle.

    ``vehicle``: "volt", "bolt", "bolt2" or a vehicle YAML; ``agents``: registered
    specs ("rule-based", "ecms", "dp", "ppo:PATH", ...); ``cycles``: bundled names or
    CSV paths; ``dp_costs``: {cycle name: DP cost} for the gap where no "dp" agent
    is run. Fields: see the module doc.

    ``workers`` / ``address``: run the (cycle x agent x seed) episodes as Ray tasks
    (:func:`evgym.distributed.ray_map`: ``workers`` at once, on this machine or on
    the cluster at ``address``). Each episode is the same pure function of its
    arguments either way, so the rows equal the serial run's bit for bit, in the
    same order, except ``wall_s`` (the episode's own run time). Paths (cycle CSVs,
    policy folders) must be readable where the tasks run.
    """
    if mode not in RUN_MODES:
        raise ValueError(f"mode must be one of {list(RUN_MODES)}, got {mode!r}")
    if isinstance(seeds, bool) or not isinstance(seeds, (int, np.integer)) or seeds < 1:
        raise ValueError(f"seeds must be a positive integer, got {seeds!r}")
    agents = list(agents)
    cycles = list(cycles)
    if not agents:
        raise ValueError("agents must name at least one agent")
    if not cycles:
        raise ValueError("cycles must name at least one cycle")
    name, params, env_id, kind = resolve_vehicle(vehicle)
    check_agents(agents, kind, name, env_id, mode=mode, params=params)
    from evgym.cycles import load_cycle

    # an unknown name or a bad file fails before any run; rows and the gaps to DP are
    # keyed by cycle name, so two cycles of one name would be compared crosswise
    names = [c.name if hasattr(c, "time_s") else load_cycle(c).name for c in cycles]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"cycles must have distinct names (results and gaps to DP are keyed "
                         f"by them): {', '.join(repr(n) for n in repeated)} more than once; "
                         "give each cycle its own name")
    cells = [(vehicle, spec, cyc, mode, seed, warm, ambient_c)
             for cyc in cycles for spec in agents for seed in range(int(seeds))]
    if workers is None and address is None:
        episodes = []
        for cell in cells:
            if progress:
                progress(f"{name}: {cell[1]} on {getattr(cell[2], 'name', cell[2])} "
                         f"({mode}, seed {cell[4]})")
            episodes.append(_run_cell(*cell))
    else:
        from evgym.distributed import ray_map

        if progress:
            progress(f"{name}: {len(cells)} episodes as Ray tasks "
                     f"({workers or 'all'} at once{f', cluster {address}' if address else ''})")
        tick = ((lambda done, total: progress(f"{name}: {done}/{total} episodes done"))
                if progress else None)
        episodes = ray_map(_run_cell, cells, workers=workers, address=address,
                           progress=tick, what="evaluate --workers/--address")
    results = []
    per = int(seeds)
    for i in range(0, len(episodes), per):
        runs = [row for row, _ in episodes[i:i + per]]
        trace = None
        for _, tr in episodes[i:i + per]:
            trace = trace or tr
        row = _aggregate(runs)
        row["seeds"] = per
        row["seed_list"] = list(range(per))
        row["trace"] = trace
        results.append(row)
    add_gap_to_dp(results, dp_costs)
    return results


def _run_cell(vehicle, spec, cyc, mode, seed, warm, ambient_c):
    """One episode of :func:`evaluate` (a Ray task with ``workers``)."""
    return run_episode(vehicle, spec, cyc, mode=mode, seed=seed, warm=warm,
                       ambient_c=ambient_c)


def _is_dp(spec: str) -> bool:
    return spec.split(":", 1)[0].strip().lower() == "dp"


def add_gap_to_dp(results: list[dict], dp_costs: dict | None = None) -> None:
    """Set ``gap_to_dp`` on every row: fraction above the DP cost of its cycle."""
    ref = dict(dp_costs or {})
    for r in results:
        if _is_dp(r["agent"]) and r.get("cost") is not None:
            ref[(r["vehicle"], r["cycle"], r["mode"])] = r["cost"]
    for r in results:
        c = ref.get((r["vehicle"], r["cycle"], r["mode"]), ref.get(r["cycle"]))
        cost = r.get("cost")
        # a run that emptied the battery drove only part of the cycle: its cost is not
        # comparable (it would look far below DP), so it gets no gap
        r["gap_to_dp"] = (None if c is None or cost is None or abs(c) < 1e-12
                          or r.get("completed") is False else float((cost - c) / abs(c)))
    # Volt: the gap with the SOC change priced at the DP's own marginal value of SOC
    dp_rows = {(r["vehicle"], r["cycle"], r["mode"]): r for r in results
               if _is_dp(r["agent"]) and r.get("dp_costate_g_per_soc") is not None}
    for r in results:
        if r.get("cost_metric") != "soc_corrected_fuel_g":
            continue
        dp = dp_rows.get((r["vehicle"], r["cycle"], r["mode"]))
        r["gap_to_dp_at_costate"] = None
        if dp is not None and r.get("completed") is not False:
            lam = float(dp["dp_costate_g_per_soc"])
            ref_c = dp["fuel_g"] + lam * (dp["initial_soc"] - dp["final_soc"])
            own = r["fuel_g"] + lam * (r["initial_soc"] - r["final_soc"])
            if abs(ref_c) > 1e-12:
                r["gap_to_dp_at_costate"] = float((own - ref_c) / abs(ref_c))


def json_rows(results: Sequence[dict]) -> list[dict]:
    """The results without their traces, as plain JSON types (NaN/inf -> None)."""
    def clean(x):
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, (bool, np.bool_)):
            return bool(x)
        if isinstance(x, (int, np.integer)):
            return int(x)
        if isinstance(x, (float, np.floating)):
            return float(x) if math.isfinite(x) else None
        return x

    return [clean({k: v for k, v in r.items() if k != "trace"}) for r in results]


# --------------------------------------------------------------------- seeds of a policy

GLOB_CHARS = "*?["


def _natural_key(text: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


def expand_seed_groups(specs: Sequence[str]) -> tuple[list[str], dict[str, list[str]]]:
    """Agent specs with a glob pattern in their argument (``ppo:runs/bolt2-ppo-s*``):
    one learned agent trained with several seeds, one policy per matching file or
    folder. Returns (the specs with each pattern replaced by its matches, in natural
    order: s2 before s10; {pattern spec: [its matches]}). Specs without a pattern
    are kept as they are; a pattern that matches nothing is a ValueError."""
    import glob

    out, groups = [], {}
    for spec in specs:
        name, sep, arg = spec.partition(":")
        if not sep or not any(c in arg for c in GLOB_CHARS):
            out.append(spec)
            continue
        paths = sorted(glob.glob(os.path.expanduser(arg)), key=_natural_key)
        if not paths:
            raise ValueError(f"agent '{spec}': the pattern {arg!r} matches no file or folder")
        members = [f"{name}:{p}" for p in paths]
        groups[spec] = members
        out += [m for m in members if m not in out]
    return out, groups


def seed_intervals(results: Sequence[dict], groups: dict[str, list[str]], *,
                   reps: int | None = None, seed: int = 0) -> list[dict]:
    """Per seed group and cycle: the IQM over the group's policies (training seeds) of
    the gap to DP (of the cost where a cycle has no DP row), with its 95 %
    stratified-bootstrap interval (:func:`evgym.stats.stratified_bootstrap_ci`,
    bootstrap ``seed``); with more than one cycle, also the IQM over all (seed,
    cycle) gaps, resampled within each cycle (``cycle`` ``"all"``).

    Row fields: ``agent`` (the pattern spec), ``cycle``, ``metric`` (``gap_to_dp`` or
    the cost metric), ``iqm``, ``ci_low``, ``ci_high``, ``confidence``, ``seeds`` (the
    number of policies), ``scores`` (one per policy, in the group's order). A policy
    whose battery emptied before the cycle's end has no gap: that cycle reports
    the IQM of the cost of the policies that completed it, ``seeds`` counting them.
    """
    from evgym.stats import DEFAULT_REPS, stratified_bootstrap_ci

    reps = DEFAULT_REPS if reps is None else reps
    by_key = {(r["agent"], r["cycle"]): r for r in results}
    out = []
    for label, members in groups.items():
        cycles = list(dict.fromkeys(r["cycle"] for r in results if r["agent"] in members))
        gaps = []
        for cycle in cycles:
            rows = [by_key[(m, cycle)] for m in members if (m, cycle) in by_key]
            if rows and all(r.get("gap_to_dp") is not None for r in rows):
                metric, scores = "gap_to_dp", [float(r["gap_to_dp"]) for r in rows]
                gaps.append(scores)
            else:
                done = [r for r in rows if r.get("completed") is not False]
                if not done:
                    continue
                metric = done[0]["cost_metric"]
                scores = [float(r["cost"]) for r in done]
            ci = stratified_bootstrap_ci(scores, reps=reps, seed=seed)
            out.append({"agent": label, "cycle": cycle, "metric": metric, "iqm": ci.point,
                        "ci_low": ci.low, "ci_high": ci.high, "confidence": ci.confidence,
                        "seeds": ci.n, "scores": scores})
        if len(cycles) > 1 and len(gaps) == len(cycles) and len({len(g) for g in gaps}) == 1:
            ci = stratified_bootstrap_ci(np.array(gaps).T, reps=reps, seed=seed)
            out.append({"agent": label, "cycle": "all", "metric": "gap_to_dp",
                        "iqm": ci.point, "ci_low": ci.low, "ci_high": ci.high,
                        "confidence": ci.confidence, "seeds": ci.n,
                        "scores": [s for g in gaps for s in g]})
    return out


def format_seed_intervals(rows: Sequence[dict]) -> str:
    """Plain-text table of :func:`seed_intervals` (gaps in %, costs as they are)."""
    from evgym.tables import text_table

    def num(r, v):
        return f"{100.0 * v:+.2f}" if r["metric"] == "gap_to_dp" else f"{v:.4g}"

    body = [[r["agent"], r["cycle"], "gap to DP %" if r["metric"] == "gap_to_dp"
             else r["metric"], num(r, r["iqm"]), f"[{num(r, r['ci_low'])}, "
             f"{num(r, r['ci_high'])}]", str(r["seeds"])] for r in rows]
    conf = f"{100 * rows[0]['confidence']:.0f} % CI" if rows else "CI"
    return ("learned agents over training seeds: interquartile mean, stratified-bootstrap "
            f"{conf}\n" + text_table(["agent", "cycle", "metric", "IQM", conf, "seeds"],
                                       body, left=3))


# --------------------------------------------------------------------------- tables

TABLE_COLUMNS = (
    # (header, key, format)
    ("agent", "agent", "s"),
    ("cycle", "cycle", "s"),
    ("mode", "mode", "s"),
    ("fuel g", "fuel_g", ".1f"),
    ("SOC-corr. fuel g", "soc_corrected_fuel_g", ".1f"),
    ("gap to DP %", "gap_to_dp", "pct"),
    ("gap @ DP costate %", "gap_to_dp_at_costate", "pct"),
    ("battery kWh", "battery_kwh", ".3f"),
    ("Wh/km", "wh_per_km", ".1f"),
    ("MPGe", "mpge", ".1f"),
    ("SOC start->end", None, "soc"),
    ("switches", "mode_switches", "d"),
    ("starts", "engine_starts", "d"),
    ("penalty g", "penalty_g", ".2f"),
    ("light-off s", "catalyst_lightoff_s", ".0f"),
)


def _cell(r: dict, key, fmt: str) -> str:
    if fmt == "soc":
        return f"{r['initial_soc']:.3f}->{r['final_soc']:.3f}"
    v = r.get(key)
    if fmt == "pct" and r.get("completed") is False:
        return "incomplete"  # the battery emptied before the cycle's end (see the notes)
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if fmt == "s":
        return str(v)
    if fmt == "pct":
        return f"{100.0 * v:+.2f}"
    if fmt == "d":
        return str(int(round(v)))
    return format(float(v), fmt)


def table_rows(results: Sequence[dict], bev: bool | None = None):
    """(headers, rows) of the summary table; BEV-only results drop the Volt columns."""
    if bev is None:
        bev = all(r.get("cost_metric") == "battery_kwh" for r in results)
    volt_only = {"fuel_g", "soc_corrected_fuel_g", "engine_starts", "penalty_g",
                 "catalyst_lightoff_s", "gap_to_dp_at_costate"}
    cols = [c for c in TABLE_COLUMNS if not (bev and c[1] in volt_only)]
    headers = [c[0] for c in cols]
    if bev:
        headers = [("shifts" if h == "switches" else h) for h in headers]
    rows = [[_cell(r, key, fmt) for _, key, fmt in cols] for r in results]
    return headers, rows


def format_table(results: Sequence[dict]) -> str:
    """Plain-text table of the results (one block per vehicle)."""
    from evgym.tables import text_table

    blocks = []
    for vehicle in dict.fromkeys(r["vehicle"] for r in results):
        sub = [r for r in results if r["vehicle"] == vehicle]
        headers, rows = table_rows(sub)
        blocks.append(f"{vehicle}\n" + text_table(headers, rows, left=3))
    return "\n\n".join(blocks)


# --------------------------------------------------------------------------- plots


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(name))


def _groups(results):
    out: dict = {}
    for r in results:
        out.setdefault((r["vehicle"], r["mode"]), []).append(r)
    return out


VOLT_ENERGY_STACK = (
    ("engine_loss", "engine loss"), ("machine_loss", "machine loss"),
    ("inverter_loss", "inverter loss"), ("final_drive_loss", "final drive"),
    ("aux_pump", "aux pump"), ("accessories", "accessories"), ("hvac", "HVAC"),
    ("battery_loss", "battery loss"), ("road_rolling", "rolling"), ("road_aero", "aero"),
    ("friction_braking", "friction braking"),
)


def plots(results: Sequence[dict], out_dir) -> list[tuple[str, Path]]:
    """PNGs per (vehicle, run mode): SOC traces, mode/gear timelines, engine operating
    points on the BSFC map (Volt), energy breakdown bars. Returns [(caption, path)]."""
    from evgym.report import BSFC_LEVELS, MODE_COLORS, mode_spans, new_figure, save_figure
    from evgym.vehicles.volt import MODE_NAMES

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    made: list[tuple[str, Path]] = []
    for (vehicle, mode), rows in _groups(results).items():
        rows = [r for r in rows if r.get("trace") is not None]
        if not rows:
            continue
        volt = rows[0].get("cost_metric") == "soc_corrected_fuel_g"
        cycles = list(dict.fromkeys(r["cycle"] for r in rows))
        agents = list(dict.fromkeys(r["agent"] for r in rows))
        color = {a: f"C{i % 10}" for i, a in enumerate(agents)}
        tag = f"{_safe(vehicle)}_{mode}"

        # SOC traces
        fig = new_figure(10.0, 2.4 * len(cycles) + 0.6)
        axes = fig.subplots(len(cycles), 1, squeeze=False)[:, 0]
        for ax, cyc in zip(axes, cycles, strict=True):
            for r in rows:
                if r["cycle"] == cyc:
                    tr = r["trace"]
                    ax.plot(tr["time_s"], tr["soc"], color=color[r["agent"]], lw=1.1,
                            label=r["agent"])
            ax.set_title(f"{vehicle} on {cyc} ({mode.upper()})", loc="left", fontsize=9)
            ax.set_ylabel("SOC [-]")
            ax.grid(True, lw=0.3, alpha=0.6)
            ax.legend(fontsize=7, loc="best")
        axes[-1].set_xlabel("time [s]")
        made.append((f"SOC traces, {vehicle} {mode.upper()}",
                     save_figure(fig, out / f"soc_{tag}.png")))

        # mode / gear timelines: one row per (cycle, agent)
        pairs = [(c, r) for c in cycles for r in rows if r["cycle"] == c]
        fig = new_figure(10.0, 0.75 * len(pairs) + 1.2)
        axes = fig.subplots(len(pairs), 1, squeeze=False)[:, 0]
        for ax, (cyc, r) in zip(axes, pairs, strict=True):
            tr = r["trace"]
            t = tr["time_s"][:-1]
            sig = np.asarray(tr["mode"] if volt else tr["gear"], dtype=int)
            for m, start, dur in mode_spans(sig, t, tr["dt_s"]):
                c = MODE_COLORS[m % len(MODE_COLORS)] if volt else f"C{m}"
                ax.broken_barh([(start, dur)], (0, 1), facecolors=c, lw=0)
            ax.set_yticks([])
            ax.set_ylabel(f"{r['agent']}\n{cyc}", rotation=0, ha="right", va="center",
                          fontsize=7)
            ax.set_xlim(tr["time_s"][0], tr["time_s"][-1])
            tw = ax.twinx()
            tw.plot(tr["time_s"], tr["speed_mps"] * 3.6, color="k", lw=0.5)
            tw.set_yticks([])
        from matplotlib.patches import Patch

        if volt:
            handles = [Patch(color=MODE_COLORS[k], label=n) for k, n in enumerate(MODE_NAMES)]
        else:
            n_g = 1 + max(int(np.max(r["trace"]["gear"])) for r in rows)
            handles = [Patch(color=f"C{g}", label=f"gear {g + 1}") for g in range(n_g)]
        axes[0].legend(handles=handles, ncol=len(handles), fontsize=7, loc="lower left",
                       bbox_to_anchor=(0.0, 1.0))
        axes[-1].set_xlabel("time [s] (black: speed)")
        made.append((f"{'Mode' if volt else 'Gear'} timelines, {vehicle} {mode.upper()}",
                     save_figure(fig, out / f"modes_{tag}.png")))

        # engine operating points on the BSFC map
        if volt:
            from evgym.physics.engine import bsfc_map, max_torque_nm
            from evgym.vehicles.loader import load_vehicle

            try:
                eng_p = load_vehicle(vehicle).engine
            except (ValueError, OSError):
                eng_p = None
            if eng_p is not None:
                fig = new_figure(5.0 * len(cycles), 4.4)
                axes = fig.subplots(1, len(cycles), squeeze=False)[0]
                ww, tt, bsfc = bsfc_map(eng_p, 120, 100)
                rpm = 60.0 / (2.0 * np.pi)
                for ax, cyc in zip(axes, cycles, strict=True):
                    cs = ax.contour(ww * rpm, tt, bsfc, levels=BSFC_LEVELS, colors="0.5",
                                    linewidths=0.6)
                    ax.clabel(cs, fmt="%.0f", fontsize=6)
                    w_env = np.linspace(eng_p.idle_speed_radps, eng_p.max_speed_radps, 200)
                    ax.plot(w_env * rpm, max_torque_nm(eng_p, w_env), color="k", lw=1.0)
                    for r in rows:
                        if r["cycle"] != cyc:
                            continue
                        tr = r["trace"]
                        on = np.asarray(tr["engine_on"], dtype=bool)
                        ax.scatter(tr["engine_speed_radps"][on] * rpm,
                                   tr["engine_torque_nm"][on], s=5, alpha=0.5,
                                   color=color[r["agent"]], edgecolors="none",
                                   label=f"{r['agent']} ({on.sum()} s)")
                    ax.set_title(f"{cyc}: engine points on BSFC [g/kWh]", loc="left",
                                 fontsize=9)
                    ax.set_xlabel("engine speed [rpm]")
                    ax.set_ylabel("engine torque [N m]")
                    ax.legend(fontsize=7, markerscale=2.5, loc="lower right")
                made.append((f"Engine operating points, {vehicle} {mode.upper()}",
                             save_figure(fig, out / f"engine_{tag}.png")))

        # energy breakdown bars
        if volt:
            stack = VOLT_ENERGY_STACK
        else:
            from evgym.report import BREAKDOWN_STACK as stack
        fig = new_figure(max(5.0, 1.2 * len(rows) + 3.0), 4.6)
        ax = fig.subplots()
        labels = [f"{r['agent']}\n{r['cycle']}" for c in cycles for r in rows
                  if r["cycle"] == c]
        ordered = [r for c in cycles for r in rows if r["cycle"] == c]
        x = np.arange(len(ordered))
        bottom = np.zeros(len(ordered))
        cmap = _cmap(len(stack))
        for i, (key, label) in enumerate(stack):
            vals = np.array([max(r["breakdown"].get(key, 0.0), 0.0) / 1000.0
                             for r in ordered])
            ax.bar(x, vals, bottom=bottom, color=cmap[i], label=label, width=0.7)
            bottom += vals
        ax.set_xticks(x, labels, fontsize=7)
        ax.set_ylabel("energy [kWh]")
        ax.set_title(f"Energy breakdown (sinks), {vehicle} {mode.upper()}", loc="left",
                     fontsize=9)
        ax.legend(fontsize=7, ncol=2, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        made.append((f"Energy breakdown, {vehicle} {mode.upper()}",
                     save_figure(fig, out / f"energy_{tag}.png")))
    return made


def _cmap(n: int):
    import matplotlib

    cm = matplotlib.colormaps["tab20"]
    return [cm(i % 20) for i in range(n)]


NOTES = (
    "- **SOC-corrected fuel** (SAE J1711 style): fuel + nominal battery energy x (initial SOC "
    "- final SOC) / (LHV x 0.30); 0.30 J into the battery per J of fuel is the assumed "
    "engine -> generator -> battery efficiency (`ENGINE_TO_BATTERY_EFFICIENCY`).",
    f"- **MPGe**: {MPGE_METHOD}; battery energy at the terminals, not from the wall.",
    "- **gap to DP**: (cost - DP cost) / DP cost on the same cycle; cost = SOC-corrected "
    "fuel (Volt) or net battery energy (BEV).",
    "- **gap @ DP costate** (Volt): the same gap with each run's SOC change priced at the "
    "DP's marginal value of SOC on that cycle (from its value function) instead of the "
    "J1711 rate; the two differ for runs that end away from their start SOC.",
    "- Whole cycles, fresh env per run; CS starts the Volt at its 0.17 target SOC, CD at "
    "0.9; BEVs start at 0.9. Penalty grams (catalyst, cold start, cranking, transient) "
    "are included in the fuel.",
)


def caveats(results: Sequence[dict]) -> list[str]:
    """Warnings that the numbers of ``results`` need beside them (Markdown bullets)."""
    notes = []
    short = [r for r in results if r.get("completed") is False]
    if short:
        runs = "; ".join(
            f"{r['agent']} on {r['cycle']} after {r['duration_s']:.0f} s of "
            + (f"{r['cycle_duration_s']:.0f} s" if r.get("cycle_duration_s") else "the cycle")
            for r in short)
        notes.append(
            f"- **Battery empty before the end of the cycle** ({runs}): the episode ended "
            "at the battery's floor, so the row's figures cover only the part driven and "
            "are not comparable with complete runs; it has no gap to DP (\"incomplete\").")
    cold_dp = sorted({r["cycle"] for r in results
                      if _is_dp(r["agent"]) and r.get("kind") == "volt"
                      and not r.get("warm", True)})
    if cold_dp:
        notes.append(
            "- **DP from a cold start** (" + ", ".join(cold_dp) + "): its backward pass "
            "sees the engine's warm-up only through the first pass's forward trajectory "
            "(`agents/dp.py`, fills), so it is the optimum of an approximation; an agent "
            "close to it may come out below it.")
    return notes


def write_report(results: Sequence[dict], out_dir, title: str = "evgym evaluate") -> Path:
    """``out_dir/report.md``: the table per vehicle and run mode, notes, and the plots."""
    from evgym.report import markdown_table

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    images = plots(results, out)
    parts = [f"# {title}", ""]
    for (vehicle, mode), rows in _groups(results).items():
        headers, cells = table_rows(rows)
        warm = "warm" if rows[0].get("warm", True) else "cold"
        parts += [f"## {vehicle}, {mode.upper()} ({warm} start)", "",
                  markdown_table(headers, cells, left=3), ""]
        seeds = rows[0].get("seeds", 1)
        if seeds > 1:
            parts += [f"Means over {seeds} seeds; standard deviations in the JSON output.", ""]
    parts += ["## Method", "", *NOTES, *caveats(results), ""]
    if images:
        parts += ["## Plots", ""]
        for caption, img in images:
            rel = os.path.relpath(img, out)
            parts += [f"### {caption}", "", f"![{caption}]({Path(rel).as_posix()})", ""]
    path = out / "report.md"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path
