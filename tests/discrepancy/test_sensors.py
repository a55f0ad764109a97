"""Tests for evgym.discrepancy.sensors: clean step signals -> measured-like samples."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from evgym.discrepancy.schema import ALIASES
from evgym.discrepancy.sensors import (
    DEFAULT_KINDS,
    DEFAULT_SENSORS,
    SensorSpec,
    apply_overrides,
    measure,
)


def _signals(n: int = 60) -> dict[str, np.ndarray]:
    """A small consistent set of step signals for n steps of 1 s."""
    t = np.arange(n + 1, dtype=float)
    return {
        "speed_mps": 10.0 + 5.0 * np.sin(t / 7.0),  # N+1 points
        "batt_current_a": 40.0 + 30.0 * np.cos(np.arange(n) / 5.0),  # N flows
        "batt_voltage_v": 350.0 + 10.0 * np.sin(np.arange(n) / 3.0),
        "soc": 0.8 - 0.001 * t,  # N+1 states
        "mode": (np.arange(n) // 10 % 3).astype(np.int64),
    }


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def test_default_specs_match_schema_aliases():
    for name, spec in DEFAULT_SENSORS.items():
        assert spec.column in ALIASES, spec.column
        canonical, factor, offset = ALIASES[spec.column]
        assert canonical == name
        assert offset == 0.0
        assert factor * spec.scale == pytest.approx(1.0)
        assert DEFAULT_KINDS[name] in ("point", "state", "flow", "discrete")
    # Table 2 of bev_calibration_from_can.
    assert DEFAULT_SENSORS["speed_mps"].resolution == 1.0
    assert DEFAULT_SENSORS["soc"].resolution == 0.5
    assert DEFAULT_SENSORS["batt_voltage_v"].resolution == 2.0
    assert DEFAULT_SENSORS["batt_current_a"].resolution == 1.0


def test_exact_flow_step_means_from_20hz_samples():
    n = 30
    flow = np.random.default_rng(3).uniform(-50.0, 150.0, n)
    out = measure({"batt_current_a": flow}, DEFAULT_KINDS, rng=None, exact=True)
    times, values = out["batt_current_a"]
    assert times.size == 20 * n + 1
    inside = times < n
    step = np.floor(times[inside] + 1e-9).astype(int)
    means = np.bincount(step, weights=values[inside]) / np.bincount(step)
    np.testing.assert_allclose(means, flow, rtol=0, atol=1e-12)


def test_exact_linear_speed_ramp():
    n = 20
    accel = 0.7
    speed = 2.0 + accel * np.arange(n + 1, dtype=float)
    out = measure({"speed_mps": speed}, DEFAULT_KINDS, t0=100.0, rng=None, exact=True)
    times, kph = out["speed_kph"]
    assert times[0] == pytest.approx(100.0)
    assert times[-1] == pytest.approx(100.0 + n)
    np.testing.assert_allclose(kph, 3.6 * (2.0 + accel * (times - 100.0)), rtol=1e-12)


def test_state_signal_starts_at_initial_value_and_is_linear():
    soc = np.array([0.5, 0.6, 0.4])
    sensors = apply_overrides(soc={"rate_hz": 4.0})
    times, pct = measure({"soc": soc}, DEFAULT_KINDS, sensors=sensors, rng=None,
                         exact=True)["soc_pct"]
    np.testing.assert_allclose(times, np.arange(9) / 4.0)
    np.testing.assert_allclose(pct, 100.0 * np.interp(times, [0, 1, 2], soc))


def test_quantisation_on_grid_and_error_bounded():
    signals = _signals()
    noisy = measure(signals, DEFAULT_KINDS, rng=_rng(11))
    clean = measure(signals, DEFAULT_KINDS, rng=None, exact=True)
    for name in ("speed_mps", "batt_current_a", "batt_voltage_v", "soc"):
        spec = DEFAULT_SENSORS[name]
        times, values = noisy[spec.column]
        clean_times, truth = clean[spec.column]
        np.testing.assert_array_equal(times, clean_times)
        steps = values / spec.resolution
        np.testing.assert_allclose(steps, np.round(steps), rtol=0, atol=1e-9)
        bound = spec.resolution / 2 + 4 * spec.noise_std + 1e-9
        assert np.max(np.abs(values - truth)) <= bound, name
        # Quantisation really happened: some values differ from the truth.
        assert np.any(values != truth)


def test_noise_std_matches_spec():
    n = 600
    sensors = apply_overrides(batt_current_a={"resolution": 0.0})
    times, values = measure({"batt_current_a": np.full(n, 25.0)}, DEFAULT_KINDS,
                            sensors=sensors, rng=_rng(5))["batt_current_a"]
    spec = sensors["batt_current_a"]
    assert values.size > 10_000
    assert np.std(values) == pytest.approx(spec.noise_std, rel=0.10)
    assert np.mean(values) == pytest.approx(25.0, abs=0.05)


def test_discrete_signals_are_exact():
    mode = np.repeat(np.array([0, 1, 4, 2]), 5)
    times, values = measure({"mode": mode}, DEFAULT_KINDS, rng=_rng(1))["mode"]
    assert values.dtype == mode.dtype
    np.testing.assert_array_equal(values, mode[np.minimum(times.astype(int), mode.size - 1)])


def test_offset_shifts_step_edge():
    offset = 0.3
    flow = np.where(np.arange(10) >= 5, 10.0, 0.0)
    base = apply_overrides(batt_current_a={"resolution": 0.0, "noise_std": 0.0})
    delayed = apply_overrides(base, batt_current_a={"offset_s": offset})

    def edge(sensors):
        times, values = measure({"batt_current_a": flow}, DEFAULT_KINDS, sensors=sensors,
                                rng=_rng())["batt_current_a"]
        return times[np.argmax(values > 5.0)]

    assert edge(base) == pytest.approx(5.0)
    assert edge(delayed) - edge(base) == pytest.approx(offset, abs=1e-9)
    # exact=True removes the delay.
    times, values = measure({"batt_current_a": flow}, DEFAULT_KINDS, sensors=delayed,
                            rng=None, exact=True)["batt_current_a"]
    assert times[np.argmax(values > 5.0)] == pytest.approx(5.0)


def test_hold_gives_runs_hold_s_long():
    n = 95
    hold = DEFAULT_SENSORS["hvac_w"].hold_s
    assert hold == 10.0
    hvac = 100.0 * np.arange(n, dtype=float)  # 1000 W between refreshes >> noise
    times, values = measure({"hvac_w": hvac}, DEFAULT_KINDS, rng=_rng(2))["hvac_w"]
    change = np.flatnonzero(np.diff(values) != 0) + 1
    starts = np.concatenate([[0], change])
    runs = np.diff(np.concatenate([starts, [values.size]]))
    np.testing.assert_allclose(times[starts] % hold, 0.0, atol=1e-9)
    assert np.all(runs[:-1] == round(hold * DEFAULT_SENSORS["hvac_w"].rate_hz))
    assert runs[-1] <= 10
    # Each run holds the (noisy, quantised) reading taken at its start.
    assert np.max(np.abs(values[starts] - hvac[starts])) <= 25.0 + 4 * 20.0
    # Without hold the signal follows every step.
    _, exact_values = measure({"hvac_w": hvac}, DEFAULT_KINDS, rng=None, exact=True)["hvac_w"]
    assert np.all(np.diff(exact_values[:n]) != 0)


def test_same_seed_same_output_different_seed_differs():
    signals = _signals()
    a = measure(signals, DEFAULT_KINDS, rng=_rng(42))
    b = measure(signals, DEFAULT_KINDS, rng=_rng(42))
    c = measure(signals, DEFAULT_KINDS, rng=_rng(43))
    assert a.keys() == b.keys() == c.keys()
    for col in a:
        np.testing.assert_array_equal(a[col][0], b[col][0])
        np.testing.assert_array_equal(a[col][1], b[col][1])
    assert any(not np.array_equal(a[col][1], c[col][1]) for col in a)


def test_multi_rate_sample_counts_and_duration():
    signals = _signals(n=60)
    out = measure(signals, DEFAULT_KINDS, rng=_rng(), duration_s=30.0)
    assert out["speed_kph"][0].size == 20 * 30 + 1
    assert out["soc_pct"][0].size == 31
    assert out["mode"][0].size == 10 * 30 + 1
    assert all(times[-1] <= 30.0 + 1e-9 for times, _ in out.values())
    with pytest.raises(ValueError, match="duration_s"):
        measure(signals, DEFAULT_KINDS, rng=_rng(), duration_s=61.0)


def test_phase_shifts_first_sample():
    sensors = apply_overrides(soc={"phase_s": 0.25})
    times, _ = measure({"soc": np.array([0.5, 0.5, 0.5])}, DEFAULT_KINDS, sensors=sensors,
                       rng=_rng())["soc_pct"]
    np.testing.assert_allclose(times, [0.25, 1.25])


def test_unknown_signal_raises_keyerror_naming_it():
    signals = {"batt_curent_a": np.ones(5)}
    with pytest.raises(KeyError, match="batt_curent_a"):
        measure(signals, {"batt_curent_a": "flow"}, rng=_rng())
    # The spec mapping passed in replaces the defaults.
    with pytest.raises(KeyError, match="speed_mps"):
        measure({"speed_mps": np.ones(3)}, DEFAULT_KINDS, sensors={}, rng=_rng())
    # Adding a spec makes it work.
    sensors = apply_overrides(batt_curent_a=SensorSpec("x_a", 1.0, 1.0, 0.0, 0.0))
    out = measure(signals, {"batt_curent_a": "flow"}, sensors=sensors, rng=_rng())
    np.testing.assert_array_equal(out["x_a"][1], np.ones(6))


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(KeyError, match="soc"):
        measure({"soc": np.ones(3)}, {}, rng=_rng())
    with pytest.raises(ValueError, match="must be one of"):
        measure({"soc": np.ones(3)}, {"soc": "level"}, rng=_rng())
    with pytest.raises(ValueError, match="implies"):
        # speed (point) needs N+1 values; here it has N like the current.
        measure({"speed_mps": np.ones(5), "batt_current_a": np.ones(5)}, DEFAULT_KINDS,
                rng=_rng())
    with pytest.raises(ValueError, match="non-finite"):
        measure({"batt_current_a": np.array([1.0, np.nan])}, DEFAULT_KINDS, rng=_rng())
    with pytest.raises(TypeError, match="rng"):
        measure({"batt_current_a": np.ones(3)}, DEFAULT_KINDS, rng=None)
    with pytest.raises(ValueError, match="rate_hz"):
        SensorSpec("x", 1.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="unknown SensorSpec field"):
        apply_overrides(soc={"rate": 2.0})


def test_inputs_not_modified():
    signals = _signals()
    copies = {k: v.copy() for k, v in signals.items()}
    defaults = dict(DEFAULT_SENSORS)
    kinds = dict(DEFAULT_KINDS)
    sensors = apply_overrides(DEFAULT_SENSORS, hvac_w={"hold_s": 5.0})
    out = measure(signals, kinds, sensors=sensors, rng=_rng(9))
    for k, v in signals.items():
        np.testing.assert_array_equal(v, copies[k])
        assert v.dtype == copies[k].dtype
    for _, values in out.values():
        assert not any(np.shares_memory(values, v) for v in signals.values())
    # Exact mode on a discrete signal must not hand back the caller's array either.
    _, mode = measure({"mode": signals["mode"]}, kinds, rng=None, exact=True)["mode"]
    assert not np.shares_memory(mode, signals["mode"])
    assert dict(DEFAULT_SENSORS) == defaults
    assert dict(DEFAULT_KINDS) == kinds
    assert DEFAULT_SENSORS["hvac_w"].hold_s == 10.0
    assert sensors["hvac_w"] == dataclasses.replace(DEFAULT_SENSORS["hvac_w"], hold_s=5.0)
