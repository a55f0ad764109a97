"""benchmarks/bolt2_ratio_sweep.py: its backward model is the simulator's physics.

The study (docs/studies/bolt2-ratio.md) reads the machine and inverter losses of
every second in each gear outside the simulator, as the paper's method does. This
checks that, given the same bus voltage, it books exactly what the simulator books
at the stock ratio, and that its per-second gear choice never loses more than
either gear alone.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from evgym.cycles import load_cycle
from evgym.vehicles import load_vehicle

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bolt2_ratio_sweep.py"


@pytest.fixture(scope="module")
def sweep():
    spec = importlib.util.spec_from_file_location("bolt2_ratio_sweep", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
    finally:
        sys.modules.pop(spec.name, None)
    return module


@pytest.fixture(scope="module")
def trace(sweep):
    return sweep.wheel_side_trace(load_cycle("udds").segment(0.0, 400.0))


def test_backward_losses_at_the_stock_ratio_are_the_simulators(sweep, trace):
    p = load_vehicle("bolt")
    m, i, ok = sweep.gear_losses(p, trace["v_mps"], trace["mech_w"], sweep.STOCK_RATIO,
                                 trace["ocv_v"])
    assert ok.all()
    wh = float((m + i).sum() * trace["dt_s"] / 3600.0)
    assert wh == pytest.approx(trace["sim_machine_wh"] + trace["sim_inverter_wh"], rel=1e-9)
    assert wh > 10.0  # the segment drives: the comparison is not 0 == 0


def test_best_gear_each_second_loses_no_more_than_either_gear(sweep, trace):
    p = load_vehicle("bolt")
    pair = sweep.combined_efficiency(p, trace, sweep.PAPER_PAIR)
    singles = [sweep.combined_efficiency(p, trace, (g,)) for g in sweep.PAPER_PAIR]
    loss = pair["machine_wh"] + pair["inverter_wh"]
    # 11.16 alone overspeeds nowhere on this urban segment: both are valid bounds
    assert all(s["infeasible_steps"] == 0 for s in singles)
    assert loss <= min(s["machine_wh"] + s["inverter_wh"] for s in singles) + 1e-9
    assert 0.0 < pair["first_gear_share"] < 1.0  # both gears used
    assert pair["eta"] > singles[1]["eta"]
    # the stock single speed loses more than the pair (the paper's Figure 19 finding,
    # reached here from the loss models)
    stock = sweep.combined_efficiency(p, trace, (sweep.STOCK_RATIO,))
    assert np.isfinite(stock["eta"]) and pair["eta"] > stock["eta"]
