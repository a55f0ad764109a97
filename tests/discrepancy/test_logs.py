"""Tests for evgym.discrepancy.logs: reading, validating and regridding measured logs."""

from __future__ import annotations

import math
import pickle
import sys

import numpy as np
import pytest

from evgym.cycles import grade_from_altitude
from evgym.discrepancy.logs import (
    GriddedLog,
    LogFormatError,
    MeasuredLog,
    estimate_offset_s,
    load_log,
    load_logs,
    log_from_arrays,
    write_log,
)

MPH = 0.44704


def _csv(tmp_path, text: str, name: str = "log.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _rows(n: int, fmt) -> str:
    return "".join(fmt(i) + "\n" for i in range(n))


def _multi_rate(duration_s: float = 30.0):
    """speed at 20 Hz, soc at 1 Hz, hvac every 10 s, plus two extra columns."""
    t20 = np.arange(0.0, duration_s + 1e-9, 0.05)
    t1 = np.arange(0.0, duration_s + 1e-9, 1.0)
    t10 = np.arange(0.0, duration_s + 1e-9, 10.0)
    return {
        "speed_kph": (t20, 3.6 * (5.0 + 0.5 * t20)),
        "soc_pct": (t1, 80.0 - 0.05 * t1),
        "hvac_w": (t10, np.full(t10.size, 1500.0)),
        "batt_temp_c": (t1, 25.0 + 0.01 * t1),  # not in the schema: an extra
        "event": (t10, np.array([f"e{i}" for i in range(t10.size)], dtype=object)),
    }


META = {"name": "drive 1", "vehicle": "volt", "ambient_c": -7.0, "operator": "jd",
        "offsets_s": {"soc_pct": 0.0}, "notes": "line one\nline two"}


def _check_round_trip(log: MeasuredLog, signals) -> None:
    t20, kph = signals["speed_kph"]
    t1, soc_pct = signals["soc_pct"]
    t10, hvac = signals["hvac_w"]
    assert log.signals == ("speed_mps", "soc", "hvac_w")
    np.testing.assert_array_equal(log.times["speed_mps"], t20)
    np.testing.assert_allclose(log.values["speed_mps"], kph / 3.6, rtol=1e-15)
    np.testing.assert_array_equal(log.times["soc"], t1)
    np.testing.assert_allclose(log.values["soc"], soc_pct / 100.0, rtol=1e-15)
    np.testing.assert_array_equal(log.times["hvac_w"], t10)
    np.testing.assert_array_equal(log.values["hvac_w"], hvac)
    assert dict(log.meta) == META
    assert log.name == "drive 1"
    assert log.ignored_columns == ("batt_temp_c", "event")
    np.testing.assert_array_equal(log.extras["batt_temp_c"][0], signals["batt_temp_c"][0])
    np.testing.assert_array_equal(log.extras["batt_temp_c"][1], signals["batt_temp_c"][1])
    np.testing.assert_array_equal(log.extras["event"][0], t10)
    assert list(log.extras["event"][1]) == ["e0", "e1", "e2", "e3"]


# --------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("suffix", [".csv", ".csv.gz"])
def test_csv_round_trip(tmp_path, suffix):
    signals = _multi_rate()
    path = write_log(tmp_path / f"drive{suffix}", signals, META)
    assert path.exists()
    _check_round_trip(load_log(path, max_gap_s=10.0), signals)


def test_parquet_round_trip(tmp_path):
    pytest.importorskip("pyarrow")
    signals = _multi_rate()
    path = write_log(tmp_path / "drive.parquet", signals, META)
    _check_round_trip(load_log(path, max_gap_s=10.0), signals)


def test_multi_rate_merge_on_union_of_time_stamps(tmp_path):
    signals = _multi_rate(20.0)
    path = write_log(tmp_path / "m.csv", signals, {"ambient_c": 20})
    lines = path.read_text().splitlines()
    assert lines[0] == "# ambient_c: 20"
    assert lines[1] == "time_s,speed_kph,soc_pct,hvac_w,batt_temp_c,event"
    data = [line.split(",") for line in lines[2:]]
    assert len(data) == 401  # the 20 Hz stamps hold all the 1 Hz and 0.1 Hz ones
    filled = np.array([[cell != "" for cell in row] for row in data])
    assert filled.sum(axis=0).tolist() == [401, 401, 21, 3, 21, 3]
    assert data[20][3] == "" and data[20][2] != ""  # t = 1 s: soc sampled, hvac not
    log = load_log(path, max_gap_s=10.0)
    np.testing.assert_array_equal(log.times["hvac_w"], [0.0, 10.0, 20.0])
    assert log.times["soc"].size == 21


def test_write_log_merges_time_stamps_that_differ_by_rounding(tmp_path):
    t_fast = np.arange(61) * 0.05  # 0.05 * 60 == 3.0000000000000004
    t_slow = np.array([0.0, 1.0, 2.0, 3.0])
    path = write_log(tmp_path / "r.csv", {"speed_mps": (t_fast, t_fast),
                                          "soc": (t_slow, np.full(4, 0.5))})
    assert len(path.read_text().splitlines()) == 1 + 61


# --------------------------------------------------------------------------- on_grid


def test_on_grid_linear_ramp_speed_is_exact():
    t = np.arange(0.0, 20.0 + 1e-9, 0.05)
    log = log_from_arrays("ramp", {"speed_mps": 2.0 + 0.7 * t}, t, {"ambient_c": 20})
    grid = log.on_grid(1.0)
    assert isinstance(grid, GriddedLog)
    assert grid.n_steps == 20
    np.testing.assert_allclose(grid.time_s, np.arange(21.0))
    np.testing.assert_allclose(grid.speed_mps, 2.0 + 0.7 * grid.time_s, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(grid.grade, np.zeros(20))
    np.testing.assert_array_equal(grid.ambient_c, np.full(20, 20.0))
    part = log.on_grid(0.5, start_s=3.2, end_s=7.3)
    assert part.n_steps == 8
    np.testing.assert_allclose(part.speed_mps, 2.0 + 0.7 * part.time_s, rtol=0, atol=1e-12)


def test_on_grid_speed_recovers_a_cornered_trace_and_clips_at_zero():
    # a trace linear between 1 s knots, with sharp corners: the least-squares
    # linear spline recovers the knots exactly, a moving average would not
    knots_t = np.arange(0.0, 11.0)
    knots_v = np.array([0.0, 0.0, 2.0, 5.0, 5.0, 3.0, 0.0, 0.0, 1.0, 4.0, 4.0])
    t = np.arange(0.0, 10.0 + 1e-9, 0.05)
    log = log_from_arrays("c", {"speed_mps": np.interp(t, knots_t, knots_v)}, t,
                          {"ambient_c": 0})
    np.testing.assert_allclose(log.on_grid(1.0).speed_mps, knots_v, atol=1e-9)
    # zero-mean noise averages out; a negative estimate is clipped at 0
    rng = np.random.default_rng(3)
    noisy = np.interp(t, knots_t, knots_v) + rng.normal(0.0, 0.1, t.size)
    grid = log_from_arrays("n", {"speed_mps": np.abs(noisy)}, t, {"ambient_c": 0}).on_grid(1.0)
    assert grid.speed_mps.min() >= 0.0
    np.testing.assert_allclose(grid.speed_mps[2:6], knots_v[2:6], atol=0.06)


def test_on_grid_flow_step_mean_and_midpoint_interpolation():
    t = np.arange(0.0, 30.0 + 1e-9, 0.05)
    current = np.full(t.size, 42.5)
    hvac = np.full(t.size, np.nan)
    hvac[::200] = [0.0, 1000.0, 3000.0, 3000.0]  # every 10 s: steps without a sample
    log = log_from_arrays(
        "flow", {"speed_kph": 36.0 + 0 * t, "batt_current_a": current, "hvac_w": hvac}, t,
        {"ambient_c": 20}, max_gap_s=10.0)
    grid = log.on_grid(1.0)
    np.testing.assert_allclose(grid.signals["batt_current_a"], 42.5, rtol=1e-14)
    # step 0 holds the sample at t=0 (0 W), step 10 the one at t=10 (1000 W),
    # others get the interpolation at their midpoint
    hv = grid.signals["hvac_w"]
    assert hv[0] == 0.0 and hv[10] == 1000.0 and hv[20] == 3000.0
    np.testing.assert_allclose(hv[3], 100.0 * 3.5)
    np.testing.assert_allclose(hv[14], 1000.0 + 200.0 * 4.5)
    assert "speed_mps" not in grid.signals and "ambient_c" not in grid.signals


def test_on_grid_flow_mean_uses_half_open_steps():
    # a flow logged at 10 Hz and held per step: the sample at t_k+1 belongs to the next step
    t = np.arange(0.0, 5.0 + 1e-9, 0.1)
    fuel = np.floor(t + 1e-9) * 0.1
    log = log_from_arrays("f", {"speed_mps": 0 * t + 1, "fuel_rate_gps": fuel}, t,
                          {"ambient_c": 20})
    np.testing.assert_allclose(log.on_grid(1.0).signals["fuel_rate_gps"],
                               [0.0, 0.1, 0.2, 0.3, 0.4], atol=1e-12)


def test_on_grid_states_at_step_end_and_initial_values():
    t = np.arange(0.0, 10.0 + 1e-9, 0.1)
    soc = np.full(t.size, np.nan)
    soc[5::10] = 0.9 - 0.01 * t[5::10]  # 1 Hz at half seconds: interpolated at t_k+1
    mode = np.full(t.size, np.nan)
    mode[::5] = np.where(t[::5] < 3.5 - 1e-9, 1.0, 2.0)  # 2 Hz, switches at t = 3.5
    mode[60::5] = 3.0  # a switch on a grid point (t = 6) belongs to the step after it
    gear = np.full(t.size, np.nan)
    gear[20] = 1.0  # single sample at t=2: held backwards and forwards
    log = log_from_arrays(
        "s", {"speed_mps": 0 * t + 3, "soc": soc, "mode": mode, "coolant_c": 20 + t,
              "gear": gear}, t, {"ambient_c": 20}, max_gap_s=8.5)
    grid = log.on_grid(1.0)
    k = np.arange(1, 11)
    np.testing.assert_allclose(grid.signals["soc"][:9], 0.9 - 0.01 * k[:9], atol=1e-12)
    np.testing.assert_allclose(grid.signals["coolant_c"], 20.0 + k, atol=1e-12)
    # mode/gear: the value held during each step (at its midpoint)
    assert grid.signals["mode"].tolist() == [1, 1, 1, 2, 2, 2, 3, 3, 3, 3]
    assert grid.signals["gear"].tolist() == [1.0] * 10
    assert dict(grid.initial) == pytest.approx(
        {"soc": 0.895, "coolant_c": 20.0, "mode": 1.0, "gear": 1.0})


def test_offset_in_meta_shifts_a_step_signal(tmp_path):
    t = np.arange(0.0, 20.0 + 1e-9, 0.1)
    true_hvac = np.where(t >= 10.0 - 1e-9, 1000.0, 0.0)
    stamped = t + 0.5  # the logger stamps hvac 0.5 s late
    signals = {"speed_kph": (t, np.full(t.size, 30.0)), "hvac_w": (stamped, true_hvac)}
    late = load_log(write_log(tmp_path / "late.csv", signals, {"ambient_c": 5}))
    fixed = load_log(write_log(tmp_path / "fixed.csv", signals,
                               {"ambient_c": 5, "offsets_s": {"hvac_w": 0.5}}))
    np.testing.assert_allclose(fixed.times["hvac_w"], t, atol=1e-12)
    hv_fixed = fixed.on_grid(1.0).signals["hvac_w"]
    hv_late = late.on_grid(1.0).signals["hvac_w"]
    np.testing.assert_array_equal(hv_fixed, np.where(np.arange(20) >= 10, 1000.0, 0.0))
    assert hv_late[10] == pytest.approx(500.0)  # half the step still reads the old value
    assert late.times["speed_mps"][0] == fixed.times["speed_mps"][0] == 0.0


def test_on_grid_needs_ambient_temperature_and_a_valid_span():
    t = np.arange(0.0, 5.0 + 1e-9, 1.0)
    log = log_from_arrays("x", {"speed_mps": t}, t)
    with pytest.raises(LogFormatError, match="ambient temperature is needed"):
        log.on_grid()
    with pytest.raises(ValueError, match="start_s < end_s"):
        log.on_grid(1.0, start_s=-1.0)
    with pytest.raises(ValueError, match="shorter than one step"):
        log.on_grid(10.0)
    with pytest.raises(ValueError, match="dt_s"):
        log.on_grid(0.0)
    amb = log_from_arrays("y", {"speed_mps": t, "ambient_c": 10 + t}, t)
    np.testing.assert_allclose(amb.on_grid().ambient_c, 10.0 + np.arange(5))


# --------------------------------------------------------------------------- units, grade


def test_unit_conversion_to_si(tmp_path):
    path = _csv(tmp_path, "time_s,speed_mph,soc_pct,grade_pct,eng_speed_rpm,ambient_c\n"
                          "0,0,55,2.5,0,-5\n1,10,54.5,-1,1500,-5\n2,20,54,0,3000,-4.5\n")
    log = load_log(path)
    np.testing.assert_allclose(log.values["speed_mps"], [0.0, 10 * MPH, 20 * MPH])
    np.testing.assert_allclose(log.values["soc"], [0.55, 0.545, 0.54])
    np.testing.assert_allclose(log.values["grade"], [0.025, -0.01, 0.0])
    np.testing.assert_allclose(log.values["eng_speed_radps"], [0.0, 50 * math.pi, 100 * math.pi])
    np.testing.assert_allclose(log.values["ambient_c"], [-5.0, -5.0, -4.5])
    kph = log_from_arrays("k", {"SPEED_KPH": [0.0, 36.0, 72.0]}, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(kph.values["speed_mps"], [0.0, 10.0, 20.0])
    assert kph.has("speed_kph") and kph.has("speed_mps") and not kph.has("soc")


def test_altitude_gives_grade_through_the_cycle_function():
    t = np.arange(0.0, 120.0 + 1e-9, 0.5)
    v = 10.0 + 2.0 * np.sin(t / 10.0)
    dist = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    alt = 100.0 + 0.03 * dist  # 3 % climb
    log = log_from_arrays("hill", {"speed_mps": v, "altitude_m": alt}, t)
    np.testing.assert_allclose(log.values["grade"], grade_from_altitude(t, v, alt))
    assert np.median(log.values["grade"]) == pytest.approx(0.03, rel=0.01)
    assert "altitude_m" not in log.extras and log.has("grade")


# --------------------------------------------------------------------------- validation

HEAD = "# name: bad\n# ambient_c: 20\n"  # two comment lines: the header is file line 3


def _error(tmp_path, text, **kw) -> str:
    with pytest.raises(LogFormatError) as info:
        load_log(_csv(tmp_path, text), **kw)
    message = str(info.value)
    assert message.startswith(str(tmp_path / "log.csv") + ": ")
    return message


@pytest.mark.parametrize(
    "header, expected",
    [
        ("speed_kph,soc_pct", "missing column 'time_s'"),
        ("time_s,soc_pct", "no speed column; give exactly one of speed_kph, speed_mph, speed_mps"),
        ("time_s,speed_kph,speed_mps", "column 'speed_mps': two speed columns"),
        ("time_s,speed_kph,grade_pct,altitude_m",
         "column 'altitude_m': both 'grade_pct' and 'altitude_m' given"),
        ("time_s,speed_kph,soc,soc_pct", "column 'soc_pct': 'soc' and 'soc_pct' are both soc"),
        ("time_s,speed_fps", "column 'speed_fps': unknown unit in column 'speed_fps'"),
        ("time_s,speed_kph,ambient_f", "did you mean 'ambient_c'?"),
        ("time_s,speed_kph,soc_frac", "accepted columns for this quantity are soc [-], soc_pct"),
        ("time_s,speed_kph,Speed_KPH", "column 'Speed_KPH': duplicate column name"),
        ("time_ms,speed_kph", "unknown unit in column 'time_ms'"),
        (",time_s,speed_kph", "empty column name (an index column written by pandas?"),
    ],
)
def test_header_errors_name_the_header_row_and_column(tmp_path, header, expected):
    ncol = header.count(",") + 1
    message = _error(tmp_path, HEAD + header + "\n" + ",".join(["1"] * ncol) + "\n"
                     + ",".join(["2"] * ncol) + "\n")
    assert "row 3" in message
    assert expected in message


def test_unknown_unit_hint_for_speed(tmp_path):
    message = _error(tmp_path, "time_s,speed_fps\n0,1\n")
    assert "did you mean 'speed_mps'?" in message and "speed_kph [km/h]" in message


def test_non_numeric_cell_names_file_line_and_column(tmp_path):
    message = _error(tmp_path, HEAD + "time_s,speed_kph,soc_pct\n0,0,80\n\n1,1,x\n")
    assert "row 6, column 'soc_pct': not a number: 'x'" in message


@pytest.mark.parametrize("second, kind", [("0", "duplicate time"), ("-1", "time goes backwards")])
def test_time_must_increase(tmp_path, second, kind):
    message = _error(tmp_path, HEAD + f"time_s,speed_kph\n0,0\n{second},1\n")
    assert f"row 5, column 'time_s': time must be strictly increasing; {kind}" in message


def test_empty_time_cell(tmp_path):
    assert "row 5, column 'time_s': empty time cell" in _error(
        tmp_path, HEAD + "time_s,speed_kph\n0,0\n,1\n2,2\n")


def test_gap_inside_a_signal_names_the_empty_rows(tmp_path):
    body = _rows(12, lambda i: f"{i},10," + ("80" if i in (0, 1, 8, 9, 10, 11) else ""))
    message = _error(tmp_path, HEAD + "time_s,speed_kph,soc_pct\n" + body)
    # data rows 2..7 (t = 2..7 s) are empty: file lines 6..11
    assert "rows 6-11, column 'soc_pct': empty cells: no sample for 7 s" in message
    assert "max_gap_s=5" in message
    assert load_log(tmp_path / "log.csv", max_gap_s=7.0).times["soc"].size == 6


def test_time_jump_without_empty_cells_is_a_gap(tmp_path):
    message = _error(tmp_path, "time_s,speed_kph\n0,1\n1,1\n9,1\n10,1\n")
    assert "rows 3-4, column 'speed_kph': time jumps: no sample for 8 s" in message


def test_leading_and_trailing_gaps_relative_to_speed(tmp_path):
    lead = _rows(10, lambda i: f"{i},10," + ("80" if i >= 7 else ""))
    message = _error(tmp_path, "time_s,speed_kph,soc_pct\n" + lead)
    assert "rows 2-8, column 'soc_pct': empty cells: first sample at t=7 s" in message
    trail = _rows(10, lambda i: f"{i},10," + ("80" if i <= 3 else ""))
    message = _error(tmp_path, "time_s,speed_kph,soc_pct\n" + trail)
    assert "rows 6-11, column 'soc_pct': empty cells: last sample at t=3 s" in message


def test_entirely_empty_column(tmp_path):
    message = _error(tmp_path, HEAD + "time_s,speed_kph,hvac_w\n0,0,\n1,1,\n")
    assert "row 3, column 'hvac_w': column is entirely empty" in message


@pytest.mark.parametrize(
    "column, bad, expected",
    [
        ("speed_kph", "-3", "value -3 (-0.833333 m/s): speed must be >= 0"),
        ("soc_pct", "105", "value 105 (1.05 -): soc must be in [0, 1]"),
        ("soc", "-0.1", "soc must be in [0, 1]"),
        ("mode", "5", "mode must be an integer 0..4"),
        ("mode", "1.5", "mode must be an integer 0..4"),
        ("gear", "-1", "gear must be an integer >= 0"),
        ("coolant_c", "1300", "coolant temperature must be in [-60, 150] degC"),
        ("coolant_c", "268", "coolant temperature must be in [-60, 150] degC (kelvin"),
        ("catalyst_c", "1300", "temperature must be in [-60, 1200] degC"),
        ("catalyst_c", "-70", "temperature must be in [-60, 1200] degC"),
        ("ambient_c", "293", "ambient temperature must be in [-60, 70] degC"),
        ("batt_voltage_v", "0", "battery voltage must be > 0"),
        ("grade", "4", "grade must be within +-1 rise/run"),
    ],
)
def test_physical_range(tmp_path, column, bad, expected):
    good = {"speed_kph": "10", "soc_pct": "50", "soc": "0.5", "mode": "1", "gear": "0",
            "coolant_c": "80", "catalyst_c": "300", "ambient_c": "20", "batt_voltage_v": "350",
            "grade": "0.01"}[column]
    speed = "" if column == "speed_kph" else ",10"
    head = "time_s," + column + ("" if column == "speed_kph" else ",speed_kph")
    text = HEAD + head + "\n" + f"0,{good}{speed}\n1,{good}{speed}\n2,{bad}{speed}\n"
    message = _error(tmp_path, text)
    assert f"row 6, column {column!r}: value {bad}" in message
    assert expected in message


def test_infinite_value(tmp_path):
    message = _error(tmp_path, "time_s,speed_kph\n0,0\n1,inf\n")
    assert "row 3, column 'speed_kph': value inf is not finite" in message


@pytest.mark.parametrize("cell", ["nan", "NaN", " -inf"])
def test_written_nan_is_an_error_not_a_gap(tmp_path, cell):
    """An empty cell means 'not sampled'; a logged NaN is a bad value and is refused,
    even in a run far shorter than max_gap_s."""
    message = _error(tmp_path, f"time_s,speed_kph\n0,0\n0.1,{cell}\n0.2,{cell}\n0.3,1\n")
    assert "row 3, column 'speed_kph': value" in message and "is not finite" in message
    assert "leave the cell empty" in message


def test_row_with_wrong_number_of_cells(tmp_path):
    assert "row 3: row has 3 cells but the header has 2" in _error(
        tmp_path, "time_s,speed_kph\n0,0\n1,1,1\n")


@pytest.mark.parametrize(
    "offsets, expected",
    [
        ("{soc_frac: 0.1}", "unknown signal 'soc_frac'; did you mean"),
        ("{soc: .nan}", "offsets_s['soc'] must be finite"),
        ("{soc: late}", "offsets_s['soc'] must be a number"),
        ("[0.1]", "must map signal names to seconds"),
        ("{soc: 0.1, soc_pct: 0.2}", "'soc' and 'soc_pct' give different offsets"),
    ],
)
def test_offsets_metadata_is_validated(tmp_path, offsets, expected):
    message = _error(tmp_path, f"# ambient_c: 20\n# offsets_s: {offsets}\n"
                               "time_s,speed_kph,soc_pct\n0,0,50\n1,1,50\n")
    assert "row 2: metadata 'offsets_s'" in message and expected in message


def test_offsets_accept_file_and_canonical_names_and_keep_unknown_meta(tmp_path):
    text = ("# offsets_s: {soc_pct: 0.25, speed_mps: -0.1, altitude_m: 1}\n"
            "# ambient_c: 12\n# my_key: [1, 2]\n"
            "time_s,speed_kph,soc_pct,altitude_m\n" + _rows(12, lambda i: f"{i},36,50,{i}"))
    log = load_log(_csv(tmp_path, text))
    np.testing.assert_allclose(log.times["soc"], np.arange(12) - 0.25)
    np.testing.assert_allclose(log.times["speed_mps"], np.arange(12) + 0.1)
    np.testing.assert_allclose(log.times["grade"], np.arange(12) - 1.0)
    assert log.meta["my_key"] == [1, 2]


def test_invalid_yaml_metadata_names_its_line(tmp_path):
    message = _error(tmp_path, "# ok: 1\n# bad: [1, 2\ntime_s,speed_kph\n0,0\n1,1\n")
    assert "not valid YAML" in message


def test_errors_from_arrays_name_memory_and_index():
    t = np.arange(5.0)
    with pytest.raises(LogFormatError) as info:
        log_from_arrays("m", {"speed_kph": [0, 1, -2, 3, 4]}, t)
    assert str(info.value).startswith("<memory>: index 2, column 'speed_kph': value -2")
    with pytest.raises(LogFormatError, match="column 'soc': length 3 does not match"):
        log_from_arrays("m", {"speed_kph": t, "soc": [0.5, 0.5, 0.5]}, t)
    with pytest.raises(LogFormatError, match="indices 1-3, column 'soc'"):
        log_from_arrays("m", {"speed_kph": t, "soc": [0.5, np.nan, None, np.nan, 0.5]}, t,
                        max_gap_s=1.0)


def test_parquet_errors_name_the_row_index(tmp_path):
    pytest.importorskip("pyarrow")
    t = np.arange(6.0)
    path = write_log(tmp_path / "bad.parquet", {"speed_kph": (t, t), "soc_pct": (t, 5 + 20 * t)})
    with pytest.raises(LogFormatError) as info:
        load_log(path)
    assert str(info.value).startswith(f"{path}: row index 5, column 'soc_pct': value 105")


def test_unsupported_suffix_and_missing_file(tmp_path):
    with pytest.raises(LogFormatError, match="unsupported log format '.txt'"):
        load_log(tmp_path / "a.txt")
    with pytest.raises(FileNotFoundError):
        load_log(tmp_path / "missing.csv")


def test_missing_pyarrow_gives_a_clear_message(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    path = tmp_path / "x.parquet"
    path.write_bytes(b"PAR1")
    with pytest.raises(ImportError, match="install pyarrow to read Parquet logs"):
        load_log(path)
    with pytest.raises(LogFormatError, match="install pyarrow to write Parquet logs"):
        write_log(path, {"speed_mps": ([0.0, 1.0], [0.0, 1.0])})


# --------------------------------------------------------------------------- extras, inputs


def test_extras_are_kept_and_listed(tmp_path):
    text = ("time_s,speed_kph,batt_temp_c,driver note,soc_pct_display\n"
            "0,0,25.5,,50\n1,1,,start,\n2,2,26,,51\n")
    log = load_log(_csv(tmp_path, text))
    assert log.ignored_columns == ("batt_temp_c", "driver note", "soc_pct_display")
    assert "ignored_columns=('batt_temp_c', 'driver note', 'soc_pct_display')" in repr(log)
    np.testing.assert_array_equal(log.extras["batt_temp_c"][0], [0.0, 2.0])
    np.testing.assert_array_equal(log.extras["batt_temp_c"][1], [25.5, 26.0])
    assert log.extras["driver note"][1].tolist() == ["start"]
    assert log.extras["soc_pct_display"][1].tolist() == [50.0, 51.0]  # untouched: percent


def test_inputs_are_not_modified(tmp_path):
    t = np.arange(0.0, 10.0, 0.5)
    speed = np.linspace(0.0, 50.0, t.size)
    soc = np.where(np.arange(t.size) % 2 == 0, 60.0, np.nan)
    meta = {"ambient_c": 20, "offsets_s": {"soc_pct": 0.5}}
    for arr in (t, speed, soc):
        arr.setflags(write=False)  # any in-place change would raise
    copies = [a.copy() for a in (t, speed, soc)]
    log = log_from_arrays("in", {"speed_kph": speed, "soc_pct": soc}, t, meta)
    log.on_grid(1.0)
    write_log(tmp_path / "in.csv", {"speed_kph": (t, speed), "soc_pct": (t, soc)}, meta)
    for arr, before in zip((t, speed, soc), copies, strict=True):
        np.testing.assert_array_equal(arr, before)
    assert meta == {"ambient_c": 20, "offsets_s": {"soc_pct": 0.5}}
    with pytest.raises(ValueError):
        log.values["speed_mps"][0] = 1.0  # the log's arrays are read-only
    with pytest.raises(TypeError):
        log.meta["ambient_c"] = 0  # and its mappings too


def test_logs_pickle():
    t = np.arange(4.0)
    log = log_from_arrays("p", {"speed_mps": t, "event": np.array(["a", "", "b", ""])}, t,
                          {"ambient_c": 3, "offsets_s": {"speed_mps": 0.0}})
    back = pickle.loads(pickle.dumps(log))
    np.testing.assert_array_equal(back.values["speed_mps"], t)
    assert dict(back.meta) == dict(log.meta)
    assert back.extras["event"][1].tolist() == ["a", "b"]
    grid = pickle.loads(pickle.dumps(log.on_grid()))
    assert grid.n_steps == 3 and not grid.speed_mps.flags.writeable


def test_load_logs_reads_a_folder_in_name_order(tmp_path):
    t = np.arange(3.0)
    for name in ("b.csv", "a.csv.gz", "c.csv"):
        write_log(tmp_path / name, {"speed_mps": (t, t)})
    (tmp_path / "readme.txt").write_text("not a log")
    logs = load_logs([tmp_path])
    assert [log.name for log in logs] == ["a", "b", "c"]
    assert [log.name for log in load_logs(tmp_path / "c.csv")] == ["c"]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(LogFormatError, match="folder holds no log"):
        load_logs([empty])


# --------------------------------------------------------------------------- alignment


def _smooth_signal(rng):
    """A random smooth function of time: a sum of sines of 0.05-0.6 Hz."""
    freqs = rng.uniform(0.05, 0.6, 8)[:, None]
    phases = rng.uniform(0.0, 2 * np.pi, 8)[:, None]
    amps = rng.uniform(0.5, 1.5, 8)[:, None]
    return lambda t: (amps * np.sin(2 * np.pi * freqs * t + phases)).sum(axis=0)


def test_estimate_offset_recovers_a_known_lag():
    rng = np.random.default_rng(7)
    f = _smooth_signal(rng)
    ref_t = np.arange(0.0, 120.0, 0.05)
    ref_v = f(ref_t)
    t = np.arange(0.013, 118.0, 0.1)  # another rate and phase
    v = f(t - 0.3) + 0.01 * rng.standard_normal(t.size)  # 0.3 s late, a little noise
    assert estimate_offset_s(ref_t, ref_v, t, v) == pytest.approx(0.3, abs=0.02)
    assert estimate_offset_s(t, v, ref_t, ref_v) == pytest.approx(-0.3, abs=0.02)
    # 1.5 grid steps of 0.2 s: only the parabolic refinement gets below one step
    assert estimate_offset_s(ref_t, ref_v, t, v, dt_s=0.2) == pytest.approx(0.3, abs=0.02)
    assert estimate_offset_s(ref_t, ref_v, ref_t, ref_v) == pytest.approx(0.0, abs=1e-3)
    with pytest.raises(ValueError, match="edge"):
        estimate_offset_s(ref_t, ref_v, t, v, max_lag_s=0.2)
