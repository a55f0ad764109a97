"""Batch conformance: B rows computed together equal B rows computed one at a time.

The physics is batched over a leading axis, and that axis carries whatever the
caller stacks on it: vehicles of a vector env, the candidate controls of a DP
stage, or, in the discrepancy workflow's sensitivity rounds, B *parameter sets*
(:func:`~evgym.discrepancy.effects.stack_params` turns the leaves that differ
into arrays over the batch). Every row must come out exactly as it would alone:
a masked sub-batch (rows that need an extra solve: the Volt's EV2 torque split,
its engine-surplus passes) that takes the states at its rows but the parameters
at all rows breaks that, with a broadcasting error or, worse, silently.

- :func:`check_rows_independent`: any function of (parameters, per-row trees);
  the batched call on the stacked parameters and concatenated rows equals the
  per-row calls bit for bit (``np.array_equal``, NaN equal to NaN).
- :func:`check_step_rows`: the same for a vehicle step (``bev_step``,
  ``volt_step``, or your own with the same signature).
- :func:`check_replay_rows`: the discrepancy replay of B parameter sets
  together equals B replays of one set.
- :func:`perturbed`: a validated copy of a parameter object with scalar leaves
  scaled (clipped to each field's declared range), to build the rows from;
  :func:`float_leaf_paths` lists the leaves one may perturb.

The hypothesis strategies that draw such batches (every mode, gear, engine
on/off, regen and friction braking, SOC and power limits) are in
:mod:`evgym.testing.strategies` (needs hypothesis).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from evgym.discrepancy.effects import stack_params
from evgym.vehicles.rows import concat_rows

__all__ = ["BATCH_EXCLUDED_PREFIXES", "check_replay_rows", "check_rows_independent",
           "check_step_rows", "float_leaf_paths", "perturbed"]

# Leaves left out of :func:`float_leaf_paths` (perturbing them per row is not
# something the batched physics is meant to support):
# - engine.*: the engine's fuel map, optimal line and WOT envelope are built once
#   from its parameters (a table per engine, not a formula per row); a batch of
#   engines would need a table per row.
# - drive_unit.engine_inertia_kgm2: must equal engine.inertia_kgm2 (VoltParams).
# - *.reference_voltage_v, battery.ref_temp_c and the like stay in: they are plain
#   scalars of formulas.
BATCH_EXCLUDED_PREFIXES = ("engine.", "drive_unit.engine_inertia_kgm2")


# --------------------------------------------------------------------------- parameters


def float_leaf_paths(params: Any, exclude: Sequence[str] = BATCH_EXCLUDED_PREFIXES
                     ) -> list[str]:
    """Dotted paths of every float leaf of a (nested) parameter dataclass, except
    those starting with one of ``exclude`` (ints, strings and tables are left out:
    :func:`~evgym.discrepancy.effects.stack_params` batches only numbers)."""
    out: list[str] = []

    def walk(obj, prefix):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            path = prefix + f.name
            if dataclasses.is_dataclass(v):
                walk(v, path + ".")
            elif isinstance(v, float) and not any(path.startswith(e) for e in exclude):
                out.append(path)

    walk(params, "")
    return out


def _declared_range(obj, name: str) -> tuple[float, float]:
    for f in dataclasses.fields(obj):
        if f.name == name:
            lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
            return (-np.inf if lo is None else lo), (np.inf if hi is None else hi)
    raise KeyError(name)


def perturbed(params: Any, factors: Mapping[str, float], _prefix: str = "") -> Any:
    """Copy of ``params`` with each leaf at a dotted path of ``factors`` multiplied by
    its factor, clipped to the field's declared [lo, hi]. Built with
    ``dataclasses.replace``, so every level is validated again (a perturbation that
    breaks a cross-field rule raises that rule's ``ValueError``)."""
    nested: dict[str, Any] = {}
    for path, factor in factors.items():
        head, _, rest = path.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = factor
        else:
            value = getattr(params, head)
            if not isinstance(value, float):
                raise TypeError(f"perturbed: {_prefix}{path} is a {type(value).__name__}, "
                                "not a float")
            lo, hi = _declared_range(params, head)
            nested[head] = float(np.clip(value * float(factor), lo, hi))
    changes = {k: (perturbed(getattr(params, k), v, f"{_prefix}{k}.") if isinstance(v, dict)
                   else v)
               for k, v in nested.items()}
    return dataclasses.replace(params, **changes) if changes else params


# --------------------------------------------------------------------------- comparison


def _leaves(tree, path: str = ""):
    """(path, array) of every leaf of nested NamedTuples / tuples / dicts."""
    if isinstance(tree, Mapping):
        for k, v in tree.items():
            yield from _leaves(v, f"{path}[{k!r}]")
    elif isinstance(tree, tuple) and hasattr(tree, "_fields"):
        for name, v in zip(tree._fields, tree, strict=True):
            yield from _leaves(v, f"{path}.{name}" if path else name)
    elif isinstance(tree, (tuple, list)):
        for i, v in enumerate(tree):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path, np.asarray(tree)


def _equal(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype.kind in "fc":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))


def _compare_rows(label: str, batched, singles: Sequence, hint: str) -> None:
    """Row block i of every leaf of ``batched`` equals the same leaf of ``singles[i]``."""
    b_leaves = list(_leaves(batched))
    offsets = {}
    for i, single in enumerate(singles):
        s_leaves = list(_leaves(single))
        if [p for p, _ in s_leaves] != [p for p, _ in b_leaves]:
            raise AssertionError(f"{label}: row {i}: the single-row result has other fields "
                                 "than the batched one")
        for (path, big), (_, one) in zip(b_leaves, s_leaves, strict=True):
            if one.ndim == 0:
                got = big if big.ndim == 0 else big[i]
                k = 1
            else:
                k = one.shape[0]
                start = offsets.get(path, 0)
                got = big[start:start + k]
                offsets[path] = start + k
            if not _equal(np.asarray(got), one):
                where = ""
                g, o = np.asarray(got, dtype=object).reshape(-1), one.reshape(-1).astype(object)
                if g.shape == o.shape:
                    bad = [j for j in range(o.size)
                           if not (g[j] == o[j] or (g[j] != g[j] and o[j] != o[j]))]
                    if bad:
                        where = f" (first at element {bad[0]}: {g[bad[0]]!r} vs {o[bad[0]]!r})"
                raise AssertionError(
                    f"{label}: row {i}: {path}: batched {np.asarray(got)!r} vs alone "
                    f"{one!r}{where}. {hint}")
    for path, big in b_leaves:
        if big.ndim and path in offsets and offsets[path] != big.shape[0]:
            raise AssertionError(f"{label}: {path}: the batched result has {big.shape[0]} "
                                 f"rows, the single-row results {offsets[path]} in all")


HINT = ("A batched computation must treat each row on its own: where it works on a "
        "masked sub-batch (rows idx), take the batched parameter leaves at the same rows "
        "(evgym.physics.batching.take_param_rows), and keep the rows free of cross-row "
        "terms (sums, sorts, shared iteration counts).")


def check_rows_independent(fn: Callable[..., Any], params_rows: Sequence[Any],
                           *row_trees: Sequence[Any], label: str = "batch") -> None:
    """``fn(stack_params(params_rows), concat_rows(*trees_0), ...)`` equals, row by
    row, ``fn(params_rows[i], trees_0[i], ...)``.

    Each element of ``row_trees`` is a sequence of B single-row trees (NamedTuples of
    arrays with a leading axis of length 1, e.g. a state; a
    :class:`~evgym.vehicles.bev.StepDemand`'s ``dt_s`` must agree). ``fn`` returns
    any nest of NamedTuples, tuples, dicts and arrays whose leading axis holds the
    rows (a row may own several consecutive entries, e.g. one per candidate control,
    as long as it owns as many alone). Raises :class:`AssertionError` naming the row,
    the field and both values at the first difference.
    """
    n = len(params_rows)
    if n == 0 or any(len(t) != n for t in row_trees):
        raise ValueError(f"{label}: need the same number (>= 1) of parameter sets and rows "
                         f"of every tree, got {n} and {[len(t) for t in row_trees]}")
    stacked = stack_params(list(params_rows))
    batched = fn(stacked, *(concat_rows(*t) for t in row_trees))
    singles = [fn(params_rows[i], *(t[i] for t in row_trees)) for i in range(n)]
    _compare_rows(label, batched, singles, HINT)


def check_step_rows(step: Callable, params_rows: Sequence[Any], states: Sequence[Any],
                    demands: Sequence[Any], controls: Sequence[Any], **step_kwargs) -> None:
    """A vehicle step (``step(params, state, demand, controls, **step_kwargs) ->
    (result, next_state)``) of B parameter sets and states together equals B steps of
    one row each."""
    name = getattr(step, "__name__", "step")

    def run(p, s, d, c):
        return step(p, s, d, c, **step_kwargs)

    check_rows_independent(run, params_rows, states, demands, controls,
                           label=f"{name} of {len(params_rows)} rows")


def check_replay_rows(params_rows: Sequence[Any], inputs: Sequence[Any],
                      record: tuple[str, ...] | None = None) -> None:
    """:func:`evgym.discrepancy.replay.run_logs` of B parameter sets stacked equals B
    replays of one set each, log by log and signal by signal (and the controls used).

    ``inputs``: :class:`~evgym.discrepancy.replay.ReplayInputs`, with the controls
    the vehicle needs (else the nominal member's controller decides, which is the
    same for every member by design and so not what this checks)."""
    from evgym.discrepancy.replay import run_logs

    n = len(params_rows)
    sig_b, ctrl_b = run_logs(stack_params(list(params_rows)), list(inputs), n, record=record)
    for i, p in enumerate(params_rows):
        sig_1, ctrl_1 = run_logs(p, list(inputs), 1, record=record)
        for li, (big, one) in enumerate(zip(sig_b, sig_1, strict=True)):
            for name in one:
                got, want = np.asarray(big[name][i:i + 1]), np.asarray(one[name])
                if not _equal(got, want):
                    bad = np.flatnonzero(~((got == want) | (np.isnan(got) & np.isnan(want)))
                                         if got.shape == want.shape else [0])
                    k = int(bad[0]) if bad.size else 0
                    raise AssertionError(
                        f"replay of {n} parameter sets: member {i}, log {li} "
                        f"({getattr(inputs[li], 'name', li)}): {name} at step {k}: batched "
                        f"{got.reshape(-1)[k]!r} vs alone {want.reshape(-1)[k]!r}. {HINT}")
        for key in ctrl_1:
            if not _equal(np.asarray(ctrl_b[key]), np.asarray(ctrl_1[key])):
                raise AssertionError(f"replay of {n} parameter sets: member {i}: the controls "
                                     f"{key!r} differ from a replay of that member alone")
