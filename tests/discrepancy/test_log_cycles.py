"""Tests for evgym.discrepancy.log_cycles and `evgym logs cycle`: real trips as cycles."""

from __future__ import annotations

import csv
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import evgym  # noqa: F401  (registers the environments)
from evgym.cli import main
from evgym.controllers.bev import max_regen
from evgym.cycles import load_cycle
from evgym.discrepancy.log_cycles import cycle_from_log, load_log_cycle
from evgym.discrepancy.log_formats import convert_file, to_measured, write_converted
from evgym.discrepancy.logs import log_from_arrays
from evgym.simulate import simulate_bev
from evgym.vehicles.loader import load_vehicle

DATA = Path(__file__).resolve().parents[1] / "data" / "real_logs"
SUMMER = DATA / "bmw_i3_TripA03_excerpt.csv"
WINTER = DATA / "bmw_i3_TripB02_excerpt.csv"
BMW = "bmw-i3-dataport"


def _raw(path: Path) -> dict[str, np.ndarray]:
    with open(path, encoding="cp1252", newline="") as fh:
        rows = list(csv.reader(fh, delimiter=";"))
    header = [h.strip() for h in rows[0]]
    want = ("Time [s]", "Velocity [km/h]", "Elevation [m]", "Ambient Temperature [°C]")
    return {k: np.array([float(r[header.index(k)]) for r in rows[1:]]) for k in want}


def _rise_m(cycle) -> float:
    s = cycle.step_arrays()
    return float(np.sum(s["grade"] * s["v_mean_mps"] * s["dt_s"]))


@pytest.mark.parametrize("path", [SUMMER, WINTER])
def test_log_cycle_keeps_the_route(path):
    cycle = load_log_cycle(path, log_format=BMW)
    raw = _raw(path)
    t = raw["Time [s]"]
    assert cycle.name == path.stem and cycle.time_s[0] == 0.0
    assert cycle.duration_s == pytest.approx(np.floor(t[-1] - t[0]), abs=1e-9)
    assert np.all(np.diff(cycle.time_s) == pytest.approx(1.0))
    # distance: the 1 s trace drives what the 10 Hz log drove over the same span
    span = t <= t[0] + cycle.duration_s + 1e-9
    v = raw["Velocity [km/h]"][span] / 3.6
    logged_m = float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t[span])))
    assert cycle.distance_m == pytest.approx(logged_m, rel=0.005)
    # grade: the net climb along the cycle is the logged elevation change
    elev = raw["Elevation [m]"][span]
    assert _rise_m(cycle) == pytest.approx(elev[-1] - elev[0], abs=1.0)
    # ambient: the logged temperature, sampled at the grid
    amb = raw["Ambient Temperature [°C]"]
    assert cycle.ambient_c.min() >= amb.min() and cycle.ambient_c.max() <= amb.max()
    assert cycle.ambient_c[0] == amb[0]


def test_schema_log_and_export_give_the_same_cycle(tmp_path):
    conv = convert_file(WINTER, BMW)
    schema = write_converted(conv, tmp_path / "winter.csv")
    a = load_log_cycle(schema)
    b = cycle_from_log(to_measured(conv))
    for key in ("time_s", "speed_mps", "grade", "ambient_c"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


def test_ambient_from_metadata_or_none():
    t = np.arange(0.0, 30.0, 0.5)
    v = np.minimum(t, 10.0)
    with_meta = cycle_from_log(log_from_arrays("m", {"speed_mps": v}, t, {"ambient_c": -5}))
    assert np.all(with_meta.ambient_c == -5.0) and np.all(with_meta.grade == 0.0)
    without = cycle_from_log(log_from_arrays("n", {"speed_mps": v}, t), dt_s=2.0)
    assert without.ambient_c is None and without.n_steps == 14
    # the speed fit keeps a ramp exact at the grid points
    np.testing.assert_allclose(without.speed_mps, np.minimum(without.time_s, 10.0), atol=1e-9)
    with pytest.raises(ValueError, match="dt_s must be a positive"):
        cycle_from_log(log_from_arrays("n", {"speed_mps": v}, t), dt_s=0.0)


def test_log_cycle_drives_simulate_and_the_env():
    cycle = load_log_cycle(WINTER, log_format=BMW)
    vehicle = load_vehicle("bolt")
    flat = load_log_cycle(WINTER, log_format=BMW)
    flat = type(flat)(flat.name, flat.time_s, flat.speed_mps, None, flat.ambient_c, "flat")
    hilly = simulate_bev(vehicle, cycle, max_regen).summary()
    level = simulate_bev(vehicle, flat, max_regen).summary()
    # the excerpt climbs (net +1.5 m; 1705 kg x g x 1.5 m is about 7 Wh at the wheels)
    assert hilly["battery_energy_wh"] > level["battery_energy_wh"] + 3.0
    env = gym.make("evgym/BoltBEV-v0", cycles=[cycle])
    obs, info = env.reset(seed=0)
    total = 0
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        total += 1
        if terminated or truncated:
            break
    assert info["cycle"] == cycle.name and total == 20
    env.close()


def test_cli_logs_cycle_writes_cycles_that_simulate_reads(tmp_path, capsys):
    out = tmp_path / "cycles"
    assert main(["logs", "cycle", "--log-format", BMW, str(SUMMER), str(WINTER),
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"{out / WINTER.name}: 89 s, 0.92 km" in text
    back = load_cycle(out / WINTER.name)
    ref = load_log_cycle(WINTER, log_format=BMW)
    np.testing.assert_array_equal(back.speed_mps, ref.speed_mps)
    np.testing.assert_allclose(back.grade, ref.grade, rtol=1e-12, atol=1e-15)
    assert main(["simulate", "--vehicle", "bolt", "--cycle", str(out / WINTER.name)]) == 0
    assert main(["logs", "cycle", "--log-format", BMW, str(WINTER), "--out", str(out)]) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err


def test_cli_logs_cycle_reads_schema_logs(tmp_path, capsys):
    schema = write_converted(convert_file(SUMMER, BMW), tmp_path / SUMMER.name)
    assert main(["logs", "cycle", str(schema), "--out", str(tmp_path / "c"), "--dt", "2"]) == 0
    assert f"{SUMMER.name}: 118 s, 0.92 km" in capsys.readouterr().out
    cycle = load_cycle(tmp_path / "c" / SUMMER.name)
    assert cycle.dt_s == 2.0 and cycle.n_steps == 59
    assert main(["logs", "cycle", str(schema), "--out", str(tmp_path), "--overwrite"]) == 2
    assert "is an input log" in capsys.readouterr().err
