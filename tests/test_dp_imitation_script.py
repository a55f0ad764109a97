"""benchmarks/volt_dp_imitation.py: its windows and its cost-sensitive fit."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from agents.dp import VoltControlSet
from evgym.cycles import load_cycle
from evgym.vehicles.loader import load_vehicle

pytest.importorskip("torch")
SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "volt_dp_imitation.py"


@pytest.fixture(scope="module")
def mod():
    spec = importlib.util.spec_from_file_location("volt_dp_imitation", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_windows_are_slices_of_the_cycle_from_time_zero(mod):
    udds = load_cycle("udds")
    wins = mod.windows(udds, 300, 500)
    assert [w.name for w in wins] == ["udds_0", "udds_500", "udds_1000"]
    for s0, w in zip((0, 500, 1000), wins, strict=True):
        assert w.time_s[0] == 0.0 and w.time_s[-1] == pytest.approx(300.0)
        np.testing.assert_array_equal(w.speed_mps, udds.speed_mps[s0:s0 + 301])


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
