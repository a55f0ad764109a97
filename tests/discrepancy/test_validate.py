"""evgym validate: measured trips replayed on their own route, battery energy compared.

Runs on the committed excerpts of two BMW i3 trips (tests/data/real_logs, CC BY
4.0, attribution in its README).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from evgym.cli import main
from evgym.discrepancy.log_formats import load_foreign_logs
from evgym.discrepancy.logs import LogFormatError, log_from_arrays
from evgym.discrepancy.validate import hvac_check, validate_logs
from evgym.physics.auxiliaries import hvac_power_w
from evgym.vehicles.bev import StepDemand, bev_step, initial_state
from evgym.vehicles.loader import load_vehicle

DATA = Path(__file__).resolve().parents[1] / "data" / "real_logs"
SUMMER = DATA / "bmw_i3_TripA03_excerpt.csv"
WINTER = DATA / "bmw_i3_TripB02_excerpt.csv"


def _raw_energy_wh(path: Path) -> float:
    """Terminal energy from the file's own columns: trapezoid of V x (-I) (discharge +)."""
    with open(path, encoding="cp1252", newline="") as fh:
        rows = list(csv.DictReader(fh, delimiter=";"))
    t = np.array([float(r["Time [s]"]) for r in rows])
    p = np.array([float(r["Battery Voltage [V]"]) * -float(r["Battery Current [A]"])
                  for r in rows])
    # validate compares over the replay's 1 s grid, from the first sample on
    n = int(np.floor(t[-1] - t[0] + 1e-9))
    keep = t <= t[0] + n + 1e-9
    t, p = t[keep], p[keep]
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t))) / 3600.0


def test_validate_json_on_the_excerpts(capsys):
    assert main(["validate", "--vehicle", "bmw_i3", "--log-format", "bmw-i3-dataport",
                 "--logs", f"{SUMMER},{WINTER}", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = {r["log"]: r for r in out["logs"]}
    assert set(rows) == {"bmw_i3_TripA03_excerpt", "bmw_i3_TripB02_excerpt"}
    for path in (SUMMER, WINTER):
        r = rows[path.stem]
        assert r["measured_wh"] == pytest.approx(_raw_energy_wh(path), rel=1e-9)
        assert r["energy_error"] == pytest.approx(
            (r["simulated_wh"] - r["measured_wh"]) / abs(r["measured_wh"]))
        # the excerpts are not among the i3's fit trips
        assert r["held_out"] is True
        for key in ("duration_s", "distance_km", "final_soc_error", "power_rms_w"):
            assert np.isfinite(r[key])
    errs = sorted(abs(r["energy_error"]) for r in rows.values())
    s = out["summary"]
    assert s["n_logs"] == 2 and s["held_out"]["n_logs"] == 2 and s["fit"]["n_logs"] == 0
    assert s["median_abs_energy_error"] == pytest.approx(np.median(errs))
    assert s["p90_abs_energy_error"] == pytest.approx(np.percentile(errs, 90))
    # the winter excerpt's logged heater power drives the replay (it passes the check)
    assert rows[WINTER.stem]["hvac"] == "log"


def test_logged_climate_power_goes_straight_to_the_battery():
    (log,) = load_foreign_logs([WINTER], "bmw-i3-dataport")
    v = load_vehicle("bmw_i3")
    with_log = validate_logs(v, [log], hvac="log").logs[0].row
    with_model = validate_logs(v, [log], hvac="model").logs[0].row
    assert with_log["hvac"] == "log" and with_model["hvac"] == "model"
    g = log.on_grid(1.0)
    logged_wh = float(np.sum(g.signals["hvac_w"])) / 3600.0
    model_wh = float(np.sum(hvac_power_w(v.aux, g.ambient_c))) / 3600.0
    assert with_log["hvac_wh"] == pytest.approx(logged_wh)
    assert abs(logged_wh - model_wh) > 1.0  # the two differ...
    # and the difference reaches the terminals unchanged (a bus load)
    assert with_log["simulated_wh"] - with_model["simulated_wh"] == pytest.approx(
        logged_wh - model_wh, rel=1e-3)


def test_step_takes_a_given_climate_power():
    v = load_vehicle("bmw_i3")
    s = initial_state(v, 2, soc=0.8, temp_c=20.0)
    zero = np.zeros(2)
    amb = np.array([0.0, 0.0])
    given = np.array([1500.0, 3000.0])
    r_given, _ = bev_step(v, s, StepDemand(zero, zero, zero, amb, 1.0, given),
                          _ctrl())
    r_model, _ = bev_step(v, s, StepDemand(zero, zero, zero, amb, 1.0), _ctrl())
    np.testing.assert_allclose(r_given.hvac_w, given)
    np.testing.assert_allclose(r_model.hvac_w, hvac_power_w(v.aux, amb))
    # at standstill the battery feeds the accessories and the climate unit only
    np.testing.assert_allclose(r_given.batt_power_w, given + v.aux.accessory_w, rtol=1e-9)


def _ctrl():
    from evgym.vehicles.bev import BEVControls

    return BEVControls(gear=np.zeros(2, dtype=np.int64), regen_fraction=np.ones(2))


def _standstill_log(hvac_w: float, current_a: float):
    t = np.arange(0.0, 60.0, 0.5)
    n = t.size
    return log_from_arrays("still", {
        "speed_kph": np.zeros(n), "batt_voltage_v": np.full(n, 360.0),
        "batt_current_a": np.full(n, current_a), "soc_pct": np.full(n, 70.0),
        "ambient_c": np.full(n, 5.0), "hvac_w": np.full(n, hvac_w)}, time_s=t)


def test_climate_power_above_the_battery_power_is_not_used():
    v = load_vehicle("bmw_i3")
    # 360 V x 5 A = 1800 W at standstill: 1000 W of climate power is possible, 2500 W not
    ok = validate_logs(v, [_standstill_log(1000.0, 5.0)]).logs[0].row
    bad = validate_logs(v, [_standstill_log(2500.0, 5.0)]).logs[0].row
    assert ok["hvac_check"] == "ok" and ok["hvac"] == "log"
    assert bad["hvac_check"] == "implausible" and bad["hvac"] == "model"
    assert bad["standstill_hvac_w"] == pytest.approx(2500.0)
    assert bad["standstill_battery_w"] == pytest.approx(1800.0)
    g = _standstill_log(1000.0, 5.0).on_grid(1.0)
    assert hvac_check(g, np.full(g.n_steps, 900.0))[0] == "implausible"
    assert hvac_check(g, np.full(g.n_steps, 1100.0))[0] == "ok"


def test_fit_logs_split_the_summary(tmp_path, capsys):
    cfg = tmp_path / "i3.yaml"
    cfg.write_text("extends: bmw_i3\nname: i3_split\nfit_logs: [bmw_i3_TripA03_excerpt]\n")
    assert main(["validate", "--config", str(cfg), "--log-format", "bmw-i3-dataport",
                 "--logs", str(SUMMER), "--logs", str(WINTER), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    held = {r["log"]: r["held_out"] for r in out["logs"]}
    assert held == {"bmw_i3_TripA03_excerpt": False, "bmw_i3_TripB02_excerpt": True}
    s = out["summary"]
    assert s["fit"]["n_logs"] == 1 and s["held_out"]["n_logs"] == 1
    winter = next(r for r in out["logs"] if r["held_out"])
    assert s["held_out"]["median_abs_energy_error"] == pytest.approx(
        abs(winter["energy_error"]))


def test_out_writes_report_and_plots(tmp_path, capsys):
    out = tmp_path / "val"
    assert main(["validate", "--vehicle", "bmw_i3", "--log-format", "bmw-i3-dataport",
                 "--logs", str(WINTER), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "bmw_i3_TripB02_excerpt held out" in text
    report = (out / "report.md").read_text()
    assert "| bmw_i3_TripB02_excerpt | yes |" in report
    assert (out / "logs" / "bmw_i3_TripB02_excerpt.png").stat().st_size > 1000
    assert (out / "error_vs_conditions.png").stat().st_size > 1000


def test_user_errors():
    (log,) = load_foreign_logs([WINTER], "bmw-i3-dataport")
    with pytest.raises(ValueError, match="BEV"):
        validate_logs(load_vehicle("volt_gen2"), [log])
    t = np.arange(0.0, 60.0, 1.0)
    no_volt = log_from_arrays("nov", {"speed_kph": np.zeros(t.size),
                                      "batt_current_a": np.ones(t.size),
                                      "soc_pct": np.full(t.size, 50.0),
                                      "ambient_c": np.full(t.size, 5.0)}, time_s=t)
    with pytest.raises(LogFormatError, match="batt_voltage_v"):
        validate_logs(load_vehicle("bmw_i3"), [no_volt])
    with pytest.raises(LogFormatError, match="unique"):
        validate_logs(load_vehicle("bmw_i3"), [log, log])
