"""benchmarks/volt_dp_imitation.py: its cost-sensitive fit (windows: test_imitation.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from evgym.agents.dp import VoltControlSet
from evgym.vehicles.loader import load_vehicle

pytest.importorskip("torch")
SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "volt_dp_imitation.py"


@pytest.fixture(scope="module")
def mod():
    spec = importlib.util.spec_from_file_location("volt_dp_imitation", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_soft_targets_learn_the_cheapest_control_and_map_to_env_actions(mod):
    ctrl = VoltControlSet.build(load_vehicle("volt"), 11)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(2000, 3))
    # control 1 (EV2) cheapest where x0 < 0, control 2 + 2 * 11 + 7 (HER, level 7)
    # elsewhere; everything else 1 g dearer, the runner-up only 0.05 g
    her7 = 2 + 2 * 11 + 7
    costs = np.ones((x.shape[0], ctrl.size))
    best = np.where(x[:, 0] < 0, 1, her7)
    costs[np.arange(x.shape[0]), best] = 0.0
    costs[np.arange(x.shape[0]), np.where(best == 1, 0, her7 - 1)] = 0.05
    net = mod.Net(3, ctrl, temperature_g=0.2, seed=0)
    acc = net.fit(x, costs, 30, rng)
    assert acc > 0.95
    a = net.act(np.array([[-2.0, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    assert a.tolist() == [[1, 0], [4, 7]]  # EV2; HER at power level 7
