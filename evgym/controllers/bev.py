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
"""

from __future__ import annotations

import numpy as np

from evgym.physics.batching import map_param_leaves
from evgym.vehicles.bev import BEVControls, BEVParams, BEVState, StepDemand, bev_step
from evgym.vehicles.rows import repeat_rows


def max_regen(params: BEVParams, state: BEVState, demand: StepDemand) -> BEVControls:
    n = state.gear.shape[0]
    return BEVControls(gear=state.gear.copy(), regen_fraction=np.ones(n))


def best_gear(params: BEVParams, state: BEVState, demand: StepDemand,
              hysteresis_w: float = 50.0) -> BEVControls:
    """Gear with the lowest battery power (unmet demand counted heavily)."""
    n, g = state.gear.shape[0], params.n_gears
    if g == 1:
        return max_regen(params, state, demand)
    tiled = repeat_rows(state, g)
    d = repeat_rows(demand, g)
    gears = np.tile(np.arange(g), n)
    # parameters given per row (arrays over the batch) are repeated with the rows
    res, _ = bev_step(map_param_leaves(params, lambda a: np.repeat(a, g, axis=0)), tiled, d,
                      BEVControls(gear=gears, regen_fraction=np.ones(n * g)))
    cost = (res.batt_power_w + 10.0 * res.unmet_power_w).reshape(n, g)
    cost = cost + np.where(res.gear_overridden.reshape(n, g), 1e9, 0.0)
    keep = cost[np.arange(n), state.gear] <= cost.min(axis=1) + hysteresis_w
    choice = np.where(keep, state.gear, np.argmin(cost, axis=1))
    return BEVControls(gear=choice.astype(np.int64), regen_fraction=np.ones(n))


CONTROLLERS = {"max-regen": max_regen, "best-gear": best_gear}
