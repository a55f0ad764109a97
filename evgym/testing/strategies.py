"""Hypothesis strategies for the batch conformance checks (:mod:`evgym.testing.batch`).

Needs hypothesis (the ``test`` extra). Each strategy draws single-row trees, to be
checked batched against row by row::

    from hypothesis import given
    from evgym.testing.batch import check_step_rows
    from evgym.testing.strategies import step_rows
    from evgym.vehicles import load_vehicle

    volt = load_vehicle("volt")

    @given(step_rows(volt))
    def test_volt_rows(rows):
        check_step_rows(rows.step, *rows[1:])

- :func:`param_rows`: B parameter sets, each the vehicle itself, or a copy with some
  (or every) float leaf of :func:`~evgym.testing.batch.float_leaf_paths` scaled by a
  factor in [1 - spread, 1 + spread]: loss scales, masses, resistances, envelopes.
- :func:`step_rows`: B parameter sets, states, demands and controls for the
  vehicle's step (``bev_step`` or ``volt_step``, by its type). The rows mix
  standstill, traction and braking (regen fractions 0..1, so friction braking
  too), every gear (BEV) or mode and engine power request up to beyond the
  engine's peak (Volt), engine on/off before the step, SOC at and around both
  window edges (charge and discharge limits), cold and hot packs (power
  limits), just-switched and settled mode timers.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from hypothesis import strategies as st

from evgym.testing.batch import float_leaf_paths, perturbed

__all__ = ["ParamRows", "StepRows", "param_rows", "step_rows"]

FINITE = {"allow_nan": False, "allow_infinity": False}


class StepRows(NamedTuple):
    """One batch to check with :func:`~evgym.testing.batch.check_step_rows`."""

    step: Any
    params: list
    states: list
    demands: list
    controls: list


class ParamRows(list):
    """The parameter sets of a batch (a list), shown by what was perturbed in each
    row (hypothesis prints a falsifying example with this, not the full objects)."""

    def __init__(self, rows, base_name: str, descriptions):
        super().__init__(rows)
        self.base_name = base_name
        self.descriptions = list(descriptions)

    def __repr__(self) -> str:
        return f"ParamRows({self.base_name!r}, {self.descriptions!r})"


def _factors(paths: list[str], spread: float):
    factor = st.floats(1.0 - spread, 1.0 + spread, **FINITE)
    some = st.dictionaries(st.sampled_from(paths), factor, min_size=1, max_size=6)

    @st.composite
    def every(draw):  # every leaf at once, factors from one drawn seed
        seed = draw(st.integers(0, 2**32 - 1))
        u = np.random.default_rng(seed).uniform(1.0 - spread, 1.0 + spread, len(paths))
        return f"every leaf x U({1 - spread:g}, {1 + spread:g}), seed {seed}", dict(
            zip(paths, u.tolist(), strict=True))

    # every leaf at once in half the rows: then each component's parameters are
    # batched in most batches, whichever sub-batch a row lands in
    return st.one_of(st.just(("nominal", {})), some.map(lambda d: (d, d)), every(), every())


def param_rows(params: Any, n: int, spread: float = 0.05, paths: list[str] | None = None):
    """Strategy: ``n`` parameter sets around ``params`` (perturbed per row), a
    :class:`ParamRows`."""
    paths = float_leaf_paths(params) if paths is None else list(paths)

    @st.composite
    def rows(draw):
        out, what = [], []
        for _ in range(n):
            desc, factors = draw(_factors(paths, spread))
            try:
                out.append(perturbed(params, factors))
                what.append(desc)
            except ValueError:  # a cross-field rule (e.g. soc window) broken: nominal
                out.append(params)
                what.append("nominal (the perturbation broke a cross-field rule)")
        return ParamRows(out, getattr(params, "name", type(params).__name__), what)

    return rows()


def _soc(p_batt):
    lo, hi = float(p_batt.soc_min), float(p_batt.soc_max)
    return st.one_of(st.floats(max(lo - 0.02, 0.01), lo + 0.02, **FINITE),
                     st.floats(hi - 0.02, min(hi + 0.01, 0.995), **FINITE),
                     st.floats(lo, hi, **FINITE))


def _demand(dt: float):
    @st.composite
    def one(draw):
        from evgym.vehicles.bev import StepDemand

        v0 = draw(st.one_of(st.just(0.0), st.floats(0.0, 45.0, **FINITE)))
        acc = draw(st.one_of(st.just(0.0), st.floats(-4.5, 3.5, **FINITE)))
        v1 = float(np.clip(v0 + acc * dt, 0.0, 45.0))
        grade = draw(st.floats(-0.08, 0.08, **FINITE))
        amb = draw(st.floats(-20.0, 40.0, **FINITE))
        return StepDemand(np.array([v0]), np.array([v1]), np.array([grade]),
                          np.array([amb]), dt)

    return one()


def _battery(p_batt):
    @st.composite
    def one(draw):
        from evgym.physics.battery import BatteryState

        def a(x):
            return np.array([float(x)])

        return BatteryState(soc=a(draw(_soc(p_batt))),
                            v1_v=a(draw(st.floats(-3.0, 3.0, **FINITE))),
                            v2_v=a(draw(st.floats(-3.0, 3.0, **FINITE))),
                            temp_c=a(draw(st.floats(-25.0, 50.0, **FINITE))))

    return one()


def _bev_row(p):
    from evgym.vehicles.bev import BEVControls, BEVState

    g = p.n_gears

    @st.composite
    def one(draw):
        state = BEVState(battery=draw(_battery(p.battery)),
                         gear=np.array([draw(st.integers(0, g - 1))], dtype=np.int64),
                         time_in_gear_s=np.array([draw(st.floats(0.0, 20.0, **FINITE))]))
        controls = BEVControls(gear=np.array([draw(st.integers(0, g - 1))], dtype=np.int64),
                               regen_fraction=np.array([draw(st.one_of(
                                   st.just(1.0), st.just(0.0), st.floats(0.0, 1.0, **FINITE)))]))
        return state, controls

    return one()


def _volt_row(p):
    from evgym.vehicles.volt import N_MODES, VoltControls, VoltState

    top = 1.3 * float(p.drive_unit.engine_max_power_w)

    @st.composite
    def one(draw):
        def a(x, dtype=float):
            return np.array([x], dtype=dtype)

        on = draw(st.booleans())
        state = VoltState(
            battery=draw(_battery(p.battery)),
            mode=a(draw(st.integers(0, N_MODES - 1)), np.int64),
            engine_on=a(on, bool),
            engine_speed_radps=a(draw(st.floats(100.0, 560.0, **FINITE)) if on else 0.0),
            engine_torque_nm=a(draw(st.floats(0.0, 160.0, **FINITE)) if on else 0.0),
            coolant_c=a(draw(st.floats(-20.0, 105.0, **FINITE))),
            catalyst_c=a(draw(st.floats(-20.0, 750.0, **FINITE))),
            time_since_switch_s=a(draw(st.one_of(st.just(1e3), st.floats(0.0, 3.0, **FINITE)))))
        controls = VoltControls(
            mode=a(draw(st.integers(0, N_MODES - 1)), np.int64),
            engine_power_w=a(draw(st.one_of(st.just(0.0), st.floats(0.0, top, **FINITE)))),
            regen_fraction=a(draw(st.one_of(st.just(1.0), st.just(0.0),
                                            st.floats(0.0, 1.0, **FINITE)))))
        return state, controls

    return one()


def step_rows(params: Any, min_rows: int = 2, max_rows: int = 6, spread: float = 0.05,
              dts: tuple[float, ...] = (1.0, 0.5), **step_kwargs):
    """Strategy: a :class:`StepRows` batch for ``params``'s vehicle step (B rows in
    [min_rows, max_rows], one ``dt_s`` from ``dts`` for the batch)."""
    from evgym.vehicles.bev import BEVParams, bev_step
    from evgym.vehicles.volt import VoltParams, volt_step

    if isinstance(params, BEVParams):
        step, row = bev_step, _bev_row(params)
    elif isinstance(params, VoltParams):
        step, row = volt_step, _volt_row(params)
    else:
        raise TypeError(f"step_rows: no step for {type(params).__name__} (BEVParams or "
                        "VoltParams)")
    if step_kwargs:
        def bound(p, s, d, c, _step=step):
            return _step(p, s, d, c, **step_kwargs)

        bound.__name__ = step.__name__
        step = bound

    @st.composite
    def rows(draw):
        n = draw(st.integers(min_rows, max_rows))
        dt = draw(st.sampled_from(dts))
        ps = draw(param_rows(params, n, spread))
        pairs = [draw(row) for _ in range(n)]
        demands = [draw(_demand(dt)) for _ in range(n)]
        return StepRows(step, ps, [s for s, _ in pairs], demands, [c for _, c in pairs])

    return rows()
