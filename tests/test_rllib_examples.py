"""Smoke tests of the RLlib examples (examples/rllib_*.py): two tiny PPO iterations
each, then the greedy episode. They need RLlib (pip install 'evgym[rllib]'; the test
extra has it, so CI runs them); they skip without it."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray.rllib", reason="RLlib is not installed (pip install 'evgym[rllib]')")
pytest.importorskip("torch", reason="RLlib's PPO runs on torch")

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TINY = ["--iterations", "2", "--env-runners", "0", "--batch", "128", "--minibatch", "64",
        "--epochs", "1", "--hidden", "16", "--min-segment-s", "20", "--max-segment-s", "40"]


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def short_cycle(tmp_path_factory):
    t = np.arange(61)
    v = np.interp(t, [0, 15, 45, 60], [0.0, 50.0, 50.0, 0.0])
    path = tmp_path_factory.mktemp("cycles") / "short60.csv"
    path.write_text("time_s,speed_kph\n" + "".join(f"{a},{b:.3f}\n"
                                                    for a, b in zip(t, v, strict=True)))
    return str(path)


def test_rllib_volt_ppo_example(ray_local, short_cycle):
    out = _load("rllib_volt_ppo").main(TINY + ["--eval-cycle", short_cycle])
    assert [h["iteration"] for h in out["history"]] == [1, 2]
    ev = out["evaluation"]
    assert ev["steps"] == 60 and math.isfinite(ev["fuel_g"]) and 0.0 < ev["final_soc"] < 1.0


def test_rllib_platoon_ppo_example(ray_local, short_cycle):
    out = _load("rllib_platoon_ppo").main(TINY + ["--eval-cycle", short_cycle])
    assert [h["iteration"] for h in out["history"]] == [1, 2]
    ev = out["evaluation"]
    assert ev["steps"] > 0 and math.isfinite(ev["fleet_battery_kwh"])
    assert ev["fleet_battery_kwh"] > 0.0 and math.isfinite(ev["min_gap_m"])
