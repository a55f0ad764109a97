"""Rows of batched parameter objects.

The physics is batched over a leading axis and broadcasts its parameters, so a
parameter object whose numeric leaves are arrays over that axis (what
:func:`evgym.discrepancy.effects.stack_params` builds for the sensitivity rounds:
one row per perturbed parameter set) runs B vehicles in one call. A leaf is

- shared: a Python scalar, a tuple (a table), or an array of shape () or (1,);
- batched: an array of shape (B, ...), one value per row of the batch.

Wherever the physics works on a masked sub-batch (rows ``idx`` of its arrays), the
batched leaves must be taken at the same rows, or they broadcast against the
wrong rows (or not at all). :func:`take_param_rows` does that;
:func:`map_param_leaves` applies any function to the batched leaves (e.g. a
trailing axis to broadcast against a grid per row).

Parameter objects are frozen dataclasses whose ``__post_init__`` checks scalar
values; the copies made here set their fields directly, as ``stack_params`` does,
so the checks are not re-run on arrays (every row was checked on its own).
"""

from __future__ import annotations

import copy
import dataclasses
import weakref
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["is_batched_leaf", "map_param_leaves", "parameter_rows", "per_object_cache",
           "take_param_rows"]


def is_batched_leaf(value: Any) -> bool:
    """True for an array leaf with a batch axis (shape (B, ...)); Python scalars,
    tuples and arrays of shape () or (1,) are shared by every row."""
    return isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape != (1,)


def map_param_leaves(params: Any, fn: Callable[[np.ndarray], np.ndarray]) -> Any:
    """Copy of ``params`` (a dataclass or NamedTuple, nested) with ``fn`` applied to
    every batched leaf (:func:`is_batched_leaf`); shared leaves are kept as they are.

    ``params`` itself is returned when no leaf is batched (nothing to copy)."""
    if dataclasses.is_dataclass(params) and not isinstance(params, type):
        changed = {}
        for f in dataclasses.fields(params):
            v = getattr(params, f.name)
            new = map_param_leaves(v, fn)
            if new is not v:
                changed[f.name] = new
        if not changed:
            return params
        out = copy.copy(params)
        for name, v in changed.items():
            object.__setattr__(out, name, v)
        return out
    if isinstance(params, tuple) and hasattr(params, "_fields"):
        parts = [map_param_leaves(v, fn) for v in params]
        if all(a is b for a, b in zip(parts, params, strict=True)):
            return params
        return type(params)(*parts)
    if is_batched_leaf(params):
        return fn(params)
    return params


def take_param_rows(params: Any, idx, batch: int) -> Any:
    """``params`` at rows ``idx`` (an index array, a tuple from ``np.nonzero``, a
    boolean mask or a slice) of a batch of ``batch`` rows.

    Batched leaves must have ``batch`` rows; shared leaves stay (they broadcast
    against any sub-batch). A leaf with another number of rows is a caller's bug:
    ``ValueError`` names the leaf's shape and the batch size.
    """
    def take(a: np.ndarray) -> np.ndarray:
        if a.shape[0] != batch:
            raise ValueError(f"take_param_rows: a batched parameter has {a.shape[0]} rows "
                             f"(shape {a.shape}), the batch it is taken from {batch}")
        return a[idx]

    return map_param_leaves(params, take)


def parameter_rows(values: Sequence, names: Sequence[str], what: str) -> np.ndarray:
    """The scalar parameters ``values`` (named ``names``) as the compiled steps take
    them: one float64 row per parameter set, ``(1, len(values))`` when every value
    is shared, ``(B, len(values))`` when some are batched over B rows (shared
    values repeated). ``ValueError`` naming the leaves (``what``: the vehicle kind)
    if batched values disagree on B."""
    arrays = [np.asarray(v, dtype=float).reshape(-1) for v in values]
    sizes = {a.size for a in arrays} - {1}
    if len(sizes) > 1:
        bad = {name: a.shape for name, a in zip(names, arrays, strict=True) if a.size != 1}
        raise ValueError(f"batched {what} parameters disagree on the batch size: {bad}")
    n_rows = sizes.pop() if sizes else 1
    return np.ascontiguousarray(np.stack([np.broadcast_to(a, (n_rows,)) for a in arrays],
                                         axis=1))


def per_object_cache(build: Callable[[Any], Any], limit: int = 256) -> Callable[[Any], Any]:
    """``build(p)`` memoised per parameter object (by identity, held weakly): the
    compiled steps' view of a parameter object is built once. The cache is emptied
    past ``limit`` entries (parameter objects come and go in sensitivity rounds)."""
    cache: dict[int, tuple] = {}

    def cached(p):
        hit = cache.get(id(p))
        if hit is not None and hit[0]() is p:
            return hit[1]
        out = build(p)
        if len(cache) > limit:
            cache.clear()
        cache[id(p)] = (weakref.ref(p), out)
        return out

    cached.__doc__ = build.__doc__
    cached.__name__ = build.__name__
    cached.__wrapped__ = build
    return cached

