"""Tests for evgym.discrepancy.report: Markdown + PNGs from a (synthetic) Diagnosis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evgym.discrepancy.diagnose import Diagnosis, FittedEffect
from evgym.discrepancy.report import trend_slope, write_report

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
AMBIENTS = (-8.0, 5.0, 20.0, 32.0)
N = 120


def _fake_diagnosis(kind: str = "bev", selected: str | None = "hvac_load",
                    threshold: float = 10.0) -> Diagnosis:
    """Four logs; before the fit the energy error grows as it gets colder (a
    missing heater load), after it is flat. Residuals follow the same story."""
    rng = np.random.default_rng(0)
    t = np.arange(1, N + 1, dtype=float)
    speed = 12.0 + 8.0 * np.sin(t / 9.0)
    signals = ("batt_current_a", "batt_voltage_v", "soc")
    if kind == "volt":
        signals += ("fuel_rate_gps",)
    per_log, res_b, res_a, regimes = [], {}, {}, {}
    for i, amb in enumerate(AMBIENTS):
        name = f"log{i}_{amb:+.0f}C"
        held = i == 1
        err_b = 0.002 * (20.0 - amb) + 0.005  # fraction, steep in temperature
        err_a = 0.003 + 0.001 * rng.standard_normal()
        res_b[name] = {"batt_current_a": 0.4 * (20.0 - amb) + rng.normal(0, 1.0, N),
                       "batt_voltage_v": rng.normal(0, 0.5, N),
                       "soc": rng.normal(0, 0.002, N)}
        res_a[name] = {"batt_current_a": rng.normal(0, 1.0, N),
                       "batt_voltage_v": rng.normal(0, 0.5, N),
                       "soc": rng.normal(0, 0.002, N)}
        e_b, e_a = {"battery energy": err_b}, {"battery energy": err_a}
        if kind == "volt":
            res_b[name]["fuel_rate_gps"] = 0.05 + rng.normal(0, 0.01, N)
            res_a[name]["fuel_rate_gps"] = rng.normal(0, 0.01, N)
            e_b["fuel"], e_a["fuel"] = -1.5 * err_b, 0.5 * err_a
        per_log.append({
            "name": name, "source": f"/logs/{name}.csv", "held_out": held, "ambient_c": amb,
            "energy_error_before": e_b, "energy_error_after": e_a,
            "rms_before": {s: float(np.sqrt(np.mean(v ** 2))) for s, v in res_b[name].items()},
            "rms_after": {s: float(np.sqrt(np.mean(v ** 2))) for s, v in res_a[name].items()},
        })
        regimes[name] = {"speed_mps": speed, "accel_mps2": np.gradient(speed),
                         "ambient_c": np.full(N, amb), "time_since_start_s": t}
    ranking = [
        FittedEffect("hvac_load", {"heater_w_per_c": 171.0, "ac_w_per_c": 12.0},
                     {"heater_w_per_c": 6.5, "ac_w_per_c": 9.0}, 412.3, 0.81),
        FittedEffect("headwind", {"wind_mps": 2.1}, {"wind_mps": 0.3}, 85.0, 0.22),
        FittedEffect("air_density_temp", {"exponent": 1.4}, {"exponent": 0.2}, 4.2, 0.01),
        FittedEffect("rotating_mass", {"extra_fraction": 0.0}, {}, float("-inf"), 0.0),
    ]
    if selected is None:
        chosen = []
    else:
        top = next(fe for fe in ranking if fe.name == selected)
        chosen = [FittedEffect(top.name, dict(top.params), dict(top.std), top.score,
                               top.explained, ["air_density_temp"])]
        ranking = [top] + [fe for fe in ranking if fe.name != selected]
    gap_b = float(np.sqrt(np.mean([per_log[1]["energy_error_before"]["battery energy"] ** 2])))
    gap_a = float(np.sqrt(np.mean([per_log[1]["energy_error_after"]["battery energy"] ** 2])))
    if kind == "volt":
        gap_b = abs(per_log[1]["energy_error_before"]["fuel"])
        gap_a = abs(per_log[1]["energy_error_after"]["fuel"])
    return Diagnosis(
        vehicle="bolt" if kind == "bev" else "volt", kind=kind, selected=chosen,
        ranking=ranking, gap_before=gap_b, gap_after=gap_a, per_log=per_log, signals=signals,
        threshold=threshold, mapping_after={}, residuals_before=res_b, residuals_after=res_a,
        regimes=regimes, holdout="held-out logs")


def _assert_png(path):
    assert path.exists(), path
    data = path.read_bytes()
    assert len(data) > 1000 and data.startswith(PNG_MAGIC), path


FIGURES = ("residual_time.png", "residual_driver.png", "energy_error.png")


@pytest.fixture(scope="module")
def bev_report(tmp_path_factory):
    """One BEV report (hvac_load named) shared by the tests that only read it."""
    diag = _fake_diagnosis()
    out = tmp_path_factory.mktemp("report") / "nested" / "diag"
    return diag, out, write_report(diag, out, title="Bolt check")


def test_report_files_and_content(bev_report):
    diag, out, report = bev_report
    assert report == out / "report.md"
    for f in FIGURES:
        _assert_png(out / f)
    text = report.read_text()
    assert text.startswith("# Bolt check")
    assert f"{100 * diag.gap_before:.2f} % -> {100 * diag.gap_after:.2f} %" in text
    reduction = 100 * (1 - diag.gap_after / diag.gap_before)
    assert f"{reduction:.1f} % reduction" in text
    assert diag.holdout in text
    for fe in diag.ranking:
        assert fe.name in text
    for f in FIGURES:
        assert f"]({f})" in text
    assert "threshold dBIC = 10" in text
    assert "| 1 | hvac_load | ✓ (1) | 412.3 |" in text  # named one marked in the ranking
    assert text.count("| 81.0 % | air_density_temp |") == 2  # alternative in both tables
    assert "heater_w_per_c = 171 ± 6.5 W/K" in text  # units from the effect's params
    assert "not refined" in text
    assert "[A]" in text  # RMS units from the schema
    for d in diag.per_log:
        assert d["name"] in text
    assert "no effect explains" not in text
    assert "writes the fitted model as `vehicle_fitted.yaml`" in text  # not there yet


def test_trend_flattens_after_fit(bev_report):
    diag, _, report = bev_report
    amb = [d["ambient_c"] for d in diag.per_log]
    before = [100 * d["energy_error_before"]["battery energy"] for d in diag.per_log]
    after = [100 * d["energy_error_after"]["battery energy"] for d in diag.per_log]
    s_b, s_a = trend_slope(amb, before), trend_slope(amb, after)
    assert s_b == pytest.approx(-0.2)
    assert abs(s_b) > 5 * abs(s_a)
    text = report.read_text()
    assert f"before {s_b:+.3f} %/K" in text
    assert f"after {s_a:+.3f} %/K" in text


def test_trend_slope_edge_cases():
    assert trend_slope([0, 1, 2], [1, 3, 5]) == pytest.approx(2.0)
    assert math.isnan(trend_slope([1.0], [2.0]))
    assert math.isnan(trend_slope([3.0, 3.0, 3.0], [1.0, 2.0, 3.0]))
    assert trend_slope([0, 1, np.nan, 2], [0, 1, 7, 2]) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        trend_slope([0, 1], [0, 1, 2])


def test_no_effect_sentence(tmp_path):
    diag = _fake_diagnosis(selected=None, threshold=12.5)
    text = write_report(diag, tmp_path).read_text()
    assert "no effect explains the residual beyond noise (threshold dBIC > 12.5)" in text
    assert "%/K" in text  # ambient temperature is the default driver
    for f in FIGURES:
        _assert_png(tmp_path / f)


def test_volt_per_step_driver_and_fitted_config(tmp_path):
    (tmp_path / "vehicle_fitted.yaml").write_text("name: volt\n")
    diag = _fake_diagnosis(kind="volt", selected="rotating_mass")  # driver: accel_mps2
    text = write_report(diag, tmp_path).read_text()
    for f in FIGURES:
        _assert_png(tmp_path / f)
    assert "averaged in bins of accel_mps2" in text
    assert "fuel error before [%]" in text
    assert "RMS fuel_rate_gps before [g/s]" in text
    assert f"evgym simulate --config {tmp_path / 'vehicle_fitted.yaml'}" in text
    assert "writes the fitted model" not in text


def test_logged_signal_driver_falls_back_to_time(tmp_path):
    diag = _fake_diagnosis()
    # capacity_fade follows soc, which is a logged signal, not a regime variable
    diag.selected = [FittedEffect("capacity_fade", {"fade": 0.1}, {"fade": 0.01}, 50.0, 0.4)]
    text = write_report(diag, tmp_path).read_text()
    assert "time since start is shown instead" in text
    _assert_png(tmp_path / "residual_driver.png")


def test_binned_residuals_by_regime(bev_report):
    from evgym.discrepancy.diagnose import binned_residuals

    diag = _fake_diagnosis()
    bins = binned_residuals(diag, "batt_current_a")
    assert {"speed_mps", "accel_mps2", "ambient_c", "time_since_start_s"} <= set(bins)
    amb = {r["bin"]: r for r in bins["ambient_c"]}
    # the fake residual before is 0.4 A per K below 20 C (plus noise), flat after
    cold = amb["< 0 C"]
    assert cold["mean_before"] == pytest.approx(0.4 * 28.0, abs=0.5)
    assert abs(cold["mean_after"]) < 0.5
    assert sum(r["steps"] for r in bins["speed_mps"]) == len(AMBIENTS) * N
    assert "## Residuals by regime" in bev_report[2].read_text()


def test_volt_headline_names_the_gap_it_reports(tmp_path):
    """The Volt's gap is the fuel + battery energy error (diagnose.ENERGY_SIGNAL),
    not the fuel error shown first in the per-log table."""
    text = write_report(_fake_diagnosis(kind="volt"), tmp_path).read_text()
    headline = next(line for line in text.splitlines() if "gap" in line)
    assert "relative cumulative fuel + battery energy error" in headline
    assert "cumulative fuel error" not in text
    assert headline.startswith("- Held-out gap (RMS over the 1 held-out logs")
