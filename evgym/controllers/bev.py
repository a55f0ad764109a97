"""Rule-based controllers for the BEVs, at the physics level.

A controller maps (params, state, demand) -> BEVControls for a whole batch; the
simulation runner, the BEV env's ``"regen"`` action mode, the platoon and the CLI
call them directly, and the Gymnasium-facing agents of :mod:`evgym.agents` wrap
them.

- ``max_regen``: always request full regeneration (the speed ramp, machine and
  battery limits still apply) and keep the current gear.
- ``best_gear``: at each step evaluate every gear in one batched physics call and
  take the one with the lower electrical power (the built-in rule of
  ``evgym range`` for the two-speed Bolt), with full regeneration. A small
  hysteresis (``hysteresis_w``) keeps it from toggling when the gears are equal.
  The power compared leaves out the rotor's synchronisation power of a shift
  (``sync_power_w``): a downshift stores J (w_new^2 - w_old^2) / 2 in the rotor
  and the next upshift returns it to the bus (evgym.physics.gearbox), so it is
  no loss. Charging it in the one step of the shift, as the rule once did, made
  every downshift look several kW dearer than it is and kept the two-speed Bolt
  in second gear where first gear loses less; bolt_bev_model_validated's study
  assumes "the vehicle always operated in the most efficient gear"
  (benchmarks/bolt2_ratio_sweep.py, docs/studies/bolt2-ratio.md). What the bus
  cannot take of an upshift's energy is burnt in the synchroniser and stays
  in the cost (the battery power is then higher by it).
"""

from __future__ import annotations

import numpy as np

from evgym.physics.compiled import SCRATCH_COLUMN, allocating_kernel, fmax, kernel
from evgym.vehicles.bev import (
    _N_OUT,
    _N_STATE,
    BEVControls,
    BEVParams,
    BEVState,
    StepDemand,
    bev_step_row,
    kernel_params,
)

# Assumption (ours): unmet demand weighs 10x battery power in the gear choice; an
# infeasible (overspeed) gear costs 1e9 W, so it is never chosen over a feasible one.
UNMET_WEIGHT = 10.0
INFEASIBLE_COST_W = 1e9
DEFAULT_HYSTERESIS_W = 50.0


def max_regen(params: BEVParams, state: BEVState, demand: StepDemand) -> BEVControls:
    n = state.gear.shape[0]
    return BEVControls(gear=state.gear.copy(), regen_fraction=np.ones(n))


@kernel
def best_gear_k(q, ratios, efficiencies, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor,
                c_soc_factor, v0_mps: float, v1_mps: float, grade: float, ambient_c: float,
                hvac_given: bool, hvac_w: float, trip_time_s: float, cabin0_c: float,
                dt: float, soc: float, rc1_v: float, rc2_v: float, temp_c: float, gear: int,
                time_in_gear_s: float, hysteresis_w: float, scratch, scratch_state) -> int:
    """Scalar kernel of :func:`best_gear` for one vehicle (parameter row ``q``):
    every gear is stepped with full regeneration into ``scratch`` (shape (_N_OUT, 1))
    and the cheapest kept unless the current one is within ``hysteresis_w``."""
    n = ratios.shape[0]
    best, best_cost, cur_cost = 0, 0.0, 0.0
    for g in range(n):
        _, over, _ = bev_step_row(q, ratios, efficiencies, ocv_soc, ocv_cell_v, rc_soc,
                                  r_soc_factor, c_soc_factor, v0_mps, v1_mps, grade,
                                  ambient_c, hvac_given, hvac_w, trip_time_s, cabin0_c, dt,
                                  soc, rc1_v, rc2_v,
                                  temp_c, gear, time_in_gear_s, g, 1.0, scratch,
                                  scratch_state, SCRATCH_COLUMN)
        unmet = scratch[22, 0] + fmax(scratch[23, 0], 0.0)
        # battery power less the rotor's synchronisation energy (row 7): that is
        # stored in the rotor, not lost, and comes back on the next upshift
        cost = scratch[15, 0] - scratch[7, 0] + UNMET_WEIGHT * unmet
        cost = cost + (INFEASIBLE_COST_W if over else 0.0)
        if g == 0 or cost < best_cost:
            best, best_cost = g, cost
        if g == gear:
            cur_cost = cost
    return gear if cur_cost <= best_cost + hysteresis_w else best


@allocating_kernel
def _best_gear_batch(rows, ratios, efficiencies, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor,
                     c_soc_factor, v0_mps, v1_mps, grade, ambient_c, hvac_given, hvac_w,
                     trip_time_s, cabin0_c, dt, soc, rc1_v, rc2_v, temp_c, gear,
                     time_in_gear_s, hysteresis_w, choice):
    shared = rows.shape[0] == 1
    scratch = np.empty((_N_OUT, 1))
    scratch_state = np.empty((_N_STATE, 1))
    for i in range(v0_mps.shape[0]):
        q = rows[0] if shared else rows[i]
        choice[i] = best_gear_k(q, ratios, efficiencies, ocv_soc, ocv_cell_v, rc_soc,
                                r_soc_factor, c_soc_factor, v0_mps[i], v1_mps[i], grade[i],
                                ambient_c[i], hvac_given, hvac_w[i], trip_time_s[i],
                                cabin0_c[i], dt, soc[i], rc1_v[i], rc2_v[i], temp_c[i], gear[i],
                                time_in_gear_s[i],
                                hysteresis_w, scratch, scratch_state)


def best_gear(params: BEVParams, state: BEVState, demand: StepDemand,
              hysteresis_w: float = DEFAULT_HYSTERESIS_W) -> BEVControls:
    """Gear with the lowest battery power, the rotor's synchronisation power left out
    (it is stored, not lost: see the module docstring); unmet demand counted heavily."""
    n, g = state.gear.shape[0], params.n_gears
    if g == 1:
        return max_regen(params, state, demand)
    kp = kernel_params(params)
    b = state.battery

    def f(a, dtype=float):
        return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=dtype), (n,)))

    hvac_given = demand.hvac_w is not None
    v0 = f(demand.v0_mps)
    choice = np.empty(n, dtype=np.int64)
    _best_gear_batch(kp.rows, kp.ratios, kp.efficiencies, kp.ocv_soc, kp.ocv_cell_v,
                     kp.rc_soc, kp.r_soc_factor, kp.c_soc_factor, v0, f(demand.v1_mps),
                     f(demand.grade), f(demand.ambient_c), hvac_given,
                     f(demand.hvac_w) if hvac_given else v0,
                     f(np.nan if demand.trip_time_s is None else demand.trip_time_s),
                     f(np.nan if demand.cabin0_c is None else demand.cabin0_c),
                     float(demand.dt_s), f(b.soc),
                     f(b.v1_v), f(b.v2_v), f(b.temp_c), f(state.gear, np.int64),
                     f(state.time_in_gear_s), float(hysteresis_w), choice)
    return BEVControls(gear=choice, regen_fraction=np.ones(n))


CONTROLLERS = {"max-regen": max_regen, "best-gear": best_gear}
