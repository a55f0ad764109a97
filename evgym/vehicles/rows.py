"""Row operations on batched vehicle states and step demands.

A state (:class:`~evgym.vehicles.bev.BEVState`, :class:`~evgym.vehicles.volt.VoltState`,
their :class:`~evgym.physics.battery.BatteryState`) is a nested NamedTuple whose
leaves are arrays with one row per vehicle of the batch. A
:class:`~evgym.vehicles.bev.StepDemand` is the same except for ``dt_s``, one step
length for the whole batch, which these functions pass through unchanged.

Agents that price several candidate controls from each state (DP, ECMS, the
rule-based mode and gear choices) repeat every row once per candidate; the
env cores and the DP's forward pass pick or replace rows.
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np

from evgym.vehicles.bev import StepDemand


def map_rows(tree, fn: Callable[[np.ndarray], np.ndarray]):
    """``tree`` with ``fn`` applied to every per-row array (``StepDemand.dt_s`` kept)."""
    if isinstance(tree, StepDemand):
        def opt(a, per_row=True):
            # optional fields stay None; a scalar trip time is one for every row
            if a is None or (not per_row and np.ndim(a) == 0):
                return a
            return fn(np.asarray(a))

        return StepDemand(*(fn(np.asarray(a)) for a in tree[:4]), tree.dt_s, opt(tree.hvac_w),
                          opt(tree.trip_time_s, per_row=False), opt(tree.cabin0_c))
    if isinstance(tree, tuple) and hasattr(tree, "_fields"):
        return type(tree)(*(map_rows(a, fn) for a in tree))
    return fn(np.asarray(tree))


def repeat_rows(tree, reps: int):
    """Every row ``reps`` times in a row (row-major: row 0 ``reps`` times, then row 1, ...)."""
    return map_rows(tree, lambda a: np.repeat(a, reps, axis=0))


def with_road_rows(params, **coefficients):
    """A copy of ``params`` whose road-load ``coefficients`` (e.g. ``c_n_per_mps2``)
    are replaced, as numbers or as arrays over the batch (one value per row: a
    batched leaf, :mod:`evgym.physics.batching`). The copy is built without
    re-running the parameters' scalar validation, as each value is the caller's
    (e.g. a validated coefficient times a drafting ratio)."""
    road = copy.copy(params.road)
    for name, value in coefficients.items():
        getattr(road, name)  # an unknown coefficient raises AttributeError here
        object.__setattr__(road, name, value)
    out = copy.copy(params)
    object.__setattr__(out, "road", road)
    return out


def take_rows(tree, idx):
    """Rows ``idx`` (an index array, boolean mask or slice) of every array."""
    return map_rows(tree, lambda a: a[idx])


def concat_rows(*trees):
    """The rows of every tree, one after the other (same structure; a
    :class:`~evgym.vehicles.bev.StepDemand`'s ``dt_s`` must agree)."""
    if not trees:
        raise ValueError("concat_rows needs at least one tree")
    first = trees[0]
    if isinstance(first, StepDemand):
        dts = {float(t.dt_s) for t in trees}
        if len(dts) != 1:
            raise ValueError(f"concat_rows: step demands of different dt_s {sorted(dts)}")
        given = [t.hvac_w is not None for t in trees]
        if any(given) and not all(given):
            raise ValueError("concat_rows: some step demands give hvac_w and some do not")
        hvac = (np.concatenate([np.asarray(t.hvac_w) for t in trees], axis=0)
                if all(given) else None)
        extra = []
        for field in ("trip_time_s", "cabin0_c"):
            vals = [getattr(t, field) for t in trees]
            if all(v is None for v in vals):
                extra.append(None)
                continue
            if any(v is None for v in vals):
                raise ValueError(f"concat_rows: some step demands give {field} and some do not")
            rows = [np.broadcast_to(np.asarray(v, dtype=float), np.shape(np.asarray(t[0])))
                    for v, t in zip(vals, trees, strict=True)]
            extra.append(np.concatenate(rows, axis=0))
        return StepDemand(*(np.concatenate([np.asarray(t[i]) for t in trees], axis=0)
                            for i in range(4)), first.dt_s, hvac, *extra)
    if isinstance(first, tuple) and hasattr(first, "_fields"):
        return type(first)(*(concat_rows(*parts) for parts in zip(*trees, strict=True)))
    return np.concatenate([np.asarray(t) for t in trees], axis=0)


def scatter_rows(tree, idx, new):
    """Copy of ``tree`` with rows ``idx`` replaced by the rows of ``new`` (same structure)."""
    if isinstance(tree, tuple) and hasattr(tree, "_fields"):
        return type(tree)(*(scatter_rows(a, idx, b) for a, b in zip(tree, new, strict=True)))
    out = np.array(tree, copy=True)
    out[idx] = new
    return out
