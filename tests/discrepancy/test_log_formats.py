"""Tests for evgym.discrepancy.log_formats and `evgym logs convert`: foreign logs -> schema."""

from __future__ import annotations

import csv
import hashlib
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest
import yaml

from evgym.cli import main
from evgym.config import ConfigError, configs_dir
from evgym.discrepancy.log_formats import (
    bundled_log_formats,
    check_plausible,
    convert_file,
    convert_files,
    load_log_format,
    log_format_from_mapping,
    to_measured,
    write_converted,
)
from evgym.discrepancy.logs import LogFormatError, load_log, log_from_arrays
from evgym.errors import EvgymUserError

DATA = Path(__file__).resolve().parents[1] / "data"
SUMMER = DATA / "real_logs" / "bmw_i3_TripA03_excerpt.csv"
WINTER = DATA / "real_logs" / "bmw_i3_TripB02_excerpt.csv"
ACME = DATA / "log_formats" / "acme_datalog.csv"
ACME_FORMAT = DATA / "log_formats" / "acme-datalog.yaml"
BMW = "bmw-i3-dataport"


def _raw(path: Path, encoding="cp1252", delimiter=";", header_row=1, skip=0):
    """The input's cells per column name (the test's own reader)."""
    with open(path, encoding=encoding, newline="") as fh:
        rows = list(csv.reader(fh, delimiter=delimiter))
    header = [h.strip() for h in rows[header_row - 1]]
    data = [r for r in rows[header_row + skip:] if any(c.strip() for c in r)]
    return {h: [r[i] for r in data] for i, h in enumerate(header)}


def _bmw_mapping() -> dict:
    return yaml.safe_load((configs_dir() / "log_formats" / f"{BMW}.yaml")
                          .read_text(encoding="utf-8"))


def _acme_mapping() -> dict:
    return yaml.safe_load(ACME_FORMAT.read_text(encoding="utf-8"))


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# --------------------------------------------------------------------------- the formats


def test_bmw_format_is_bundled_and_loads_by_name_and_path():
    assert BMW in bundled_log_formats()
    by_name = load_log_format(BMW)
    by_path = load_log_format(configs_dir() / "log_formats" / f"{BMW}.yaml")
    assert by_name == by_path
    assert by_name.encoding == "cp1252" and by_name.delimiter == ";"
    assert by_name.signals["batt_current"].sign == "discharge_negative"


def test_unknown_format_name_gets_a_close_match():
    with pytest.raises(ConfigError, match="unknown log format 'bmw-i3-dataprt'.*did you mean "
                                          "'bmw-i3-dataport'"):
        load_log_format("bmw-i3-dataprt")


@pytest.mark.parametrize(("edit", "message"), [
    (lambda m: m.update(delimeter=";"), "unknown key 'delimeter'.*did you mean 'delimiter'"),
    (lambda m: m["signals"].update(batt_curent=m["signals"].pop("batt_current")),
     "unknown signal 'signals.batt_curent'.*did you mean 'batt_current'"),
    (lambda m: m["signals"]["soc"].update(optinal=True),
     "unknown key 'signals.soc.optinal'.*did you mean 'optional'"),
    (lambda m: m["time"].update(unt="s"), "unknown key 'time.unt'.*did you mean 'unit'"),
])
def test_unknown_key_is_named_with_a_hint(edit, message):
    mapping = _bmw_mapping()
    edit(mapping)
    with pytest.raises(ConfigError, match=message):
        log_format_from_mapping(mapping, source="fmt.yaml")


def test_unit_it_cannot_convert_lists_the_known_units():
    mapping = _bmw_mapping()
    mapping["signals"]["hvac_power"]["unit"] = "hp"
    with pytest.raises(ConfigError) as err:
        log_format_from_mapping(mapping, source="fmt.yaml")
    text = str(err.value)
    assert "fmt.yaml: key 'signals.hvac_power.unit'" in text and "'hp'" in text
    assert "known units: W, kW, MW" in text


@pytest.mark.parametrize(("edit", "message"), [
    (lambda m: m["signals"]["batt_current"].pop("sign"), "signals.batt_current.sign' must be"),
    (lambda m: m["signals"]["soc"].update(sign="discharge_positive"), "only batt_current"),
    (lambda m: m["signals"].pop("speed"), "'signals.speed' is required"),
    (lambda m: m["signals"].update(grade={"column": "x", "unit": "%"}), "map one"),
    (lambda m: m["time"].update(sample_rate_hz=10), "either 'time.column'"),
    (lambda m: m.update(decimal=",", delimiter=","), "'decimal' and 'delimiter'"),
    (lambda m: m.update(encoding="cp9999"), "unknown encoding"),
    (lambda m: m.update(others="maybe"), "'others' must be one of keep, drop"),
    (lambda m: m.update(ignore=["SoC [%]"]), "is mapped .* and ignored"),
])
def test_inconsistent_format_is_refused(edit, message):
    mapping = _bmw_mapping()
    edit(mapping)
    with pytest.raises(ConfigError, match=message):
        log_format_from_mapping(mapping, source="fmt.yaml")


# --------------------------------------------------------------------------- conversion


@pytest.mark.parametrize("path", [SUMMER, WINTER])
def test_bmw_excerpt_round_trips_exactly(tmp_path, path):
    before = _digest(path)
    conv = convert_file(path, BMW)
    log = to_measured(conv)
    out = write_converted(conv, tmp_path / "trip.csv")
    back = load_log(out)
    assert _digest(path) == before  # the input is only read
    assert back.name == log.name == path.stem
    assert back.signals == log.signals
    for key in log.signals:
        np.testing.assert_array_equal(back.times[key], log.times[key])
        np.testing.assert_array_equal(back.values[key], log.values[key])
    raw = _raw(path)
    n = len(raw["Time [s]"])
    assert conv.n_rows == n and back.meta["log_format"] == BMW
    np.testing.assert_array_equal(back.times["speed_mps"], [float(t) for t in raw["Time [s]"]])
    # km/h is a schema unit: written as read, the loader scales by 1/3.6
    np.testing.assert_array_equal(back.values["speed_mps"],
                                  [float(v) * (1.0 / 3.6) for v in raw["Velocity [km/h]"]])
    # the declared sign negates exactly; nothing else changes
    np.testing.assert_array_equal(back.values["batt_current_a"],
                                  [-float(v) for v in raw["Battery Current [A]"]])
    np.testing.assert_array_equal(back.values["soc"], [float(v) * 0.01 for v in raw["SoC [%]"]])
    # kW -> W on the decimal text: exactly the decimal sum x 1000
    want = [float((Decimal(h) + Decimal(a)) * 1000) for h, a in
            zip(raw["Heating Power CAN [kW]"], raw["AirCon Power [kW]"], strict=True)]
    np.testing.assert_array_equal(back.values["hvac_w"], want)
    # unmapped columns are kept as they were, the ignored duplicates are listed
    np.testing.assert_array_equal(back.extras["accel_mps2"][1],
                                  [float(v) for v in raw["Longitudinal Acceleration [m/s^2]"]])
    np.testing.assert_array_equal(back.extras["Motor Torque [Nm]"][1],
                                  [float(v) for v in raw["Motor Torque [Nm]"]])
    if path is WINTER:
        assert conv.dropped == ("Temperature Vent right [°C]",) * 2
        header = WINTER.read_bytes().decode("cp1252").splitlines()[0].split(";")
        # all but time, the 10 mapped columns (hvac is two) and the 2 ignored ones
        assert len(header) == 48 and len(back.extras) == 48 - 1 - 10 - 2 + 1  # + accel_mps2
        np.testing.assert_array_equal(back.values["cabin_c"],
                                      [float(v) for v in raw["Cabin Temperature Sensor [°C]"]])
    else:
        assert conv.dropped == ()


def test_bmw_excerpts_pass_the_plausibility_check():
    for _conv, log in convert_files([SUMMER, WINTER], BMW):
        checked = check_plausible(log, BMW)
        assert checked["accelerating_s"] >= 5
        assert checked["batt_current_charging_share_accelerating"] < 0.2
        assert 300 < checked["median_voltage_v"] < 420  # a 96-cell pack


def test_optional_signal_missing_from_some_files():
    mapping = _bmw_mapping()
    mapping["signals"]["hvac_power"] = {"column": "Heating Power LIN [W]", "unit": "W",
                                        "optional": True}
    fmt = log_format_from_mapping(mapping, source="fmt.yaml")
    summer, winter = convert_file(SUMMER, fmt), convert_file(WINTER, fmt)
    assert summer.missing == ("hvac_power",) and "hvac_w" not in summer.columns
    assert winter.missing == () and winter.columns["hvac_w"] == \
        [c.strip() for c in _raw(WINTER)["Heating Power LIN [W]"]]
    mapping["signals"]["hvac_power"]["optional"] = False
    with pytest.raises(LogFormatError) as err:
        convert_file(SUMMER, log_format_from_mapping(mapping, source="fmt.yaml"))
    text = str(err.value)
    assert text.startswith(f"{SUMMER}: row 1:")
    assert "'Heating Power LIN [W]' is not in the header" in text
    assert "mapping key 'signals.hvac_power.column'" in text


def test_missing_column_is_named_with_file_and_key():
    mapping = _bmw_mapping()
    mapping["signals"]["soc"]["column"] = "SOC [%]"
    with pytest.raises(LogFormatError) as err:
        convert_file(WINTER, log_format_from_mapping(mapping, source="fmt.yaml"))
    assert str(err.value).startswith(str(WINTER))
    assert "mapped column 'SOC [%]' is not in the header; did you mean 'SoC [%]'?" \
        in str(err.value)
    assert err.value.reason.endswith("mapping key 'signals.soc.column')")


def test_acme_example_converts_units_exactly():
    conv, log = convert_files(ACME, ACME_FORMAT)[0]
    raw = _raw(ACME, encoding="utf-8", header_row=3, skip=1)
    dec = [Decimal(c.replace(",", ".")) for c in raw["Alt"]]
    assert conv.columns["altitude_m"] == [format(d * Decimal("0.3048"), "f") for d in dec]
    assert [Decimal(t) for t in conv.columns["time_s"]] == \
        [Decimal(t) * Decimal("0.001") for t in raw["t"]]
    np.testing.assert_array_equal(log.extras["batt_power_w"][1],
                                  [float(Decimal(c.replace(",", ".")) * 1000)
                                   for c in raw["HV Power"]])
    assert conv.dropped == ("GPS fix",) and conv.n_rows == len(raw["t"]) == 301
    checked = check_plausible(log, ACME_FORMAT)
    assert 0.95 < checked["power_ratio"] < 1.05
    assert 0.95 < checked["speed_distance_ratio"] < 1.05


# --------------------------------------------------------------------------- problems


def test_wrong_current_sign_is_caught_and_names_the_key():
    mapping = _bmw_mapping()
    mapping["signals"]["batt_current"]["sign"] = "discharge_positive"
    fmt = log_format_from_mapping(mapping, source="fmt.yaml")
    conv = convert_file(SUMMER, fmt)
    log = to_measured(conv)  # the schema loader cannot tell
    with pytest.raises(LogFormatError) as err:
        check_plausible(log, fmt)
    text = str(err.value)
    assert "batt_current sign" in text
    assert "set `signals.batt_current.sign: discharge_negative` (now discharge_positive)" in text
    # nothing was flipped: the log holds the values as the (wrong) mapping said
    np.testing.assert_array_equal(log.values["batt_current_a"],
                                  [float(v) for v in _raw(SUMMER)["Battery Current [A]"]])


def test_wrong_power_sign_is_caught():
    mapping = _acme_mapping()
    mapping["signals"]["batt_power"]["sign"] = "discharge_negative"
    fmt = log_format_from_mapping(mapping, source="fmt.yaml")
    with pytest.raises(LogFormatError, match="set `signals.batt_power.sign: discharge_positive`"):
        convert_files(ACME, fmt)


@pytest.mark.parametrize(("signal", "unit", "key"), [
    ("batt_power", "W", "signals.batt_power.unit"),  # kW read as W
    ("batt_current", "mA", "signals.batt_current.unit"),
    ("batt_voltage", "kV", "signals.batt_voltage.unit"),
    ("speed", "km/h", "signals.speed.unit"),  # mph read as km/h: distance disagrees
    ("speed", "m/s", "signals.speed.unit"),
    ("distance", "km", "signals.speed.unit"),
])
def test_wrong_unit_is_caught_and_names_the_key(signal, unit, key):
    mapping = _acme_mapping()
    mapping["signals"][signal]["unit"] = unit
    fmt = log_format_from_mapping(mapping, source="fmt.yaml")
    with pytest.raises(LogFormatError) as err:
        convert_files(ACME, fmt)
    assert f"mapping key '{key}'" in str(err.value)
    assert str(err.value).startswith(str(ACME))


def test_bmw_speed_read_as_metres_per_second_is_caught():
    mapping = _bmw_mapping()
    mapping["signals"]["speed"]["unit"] = "m/s"
    with pytest.raises(LogFormatError, match="speed/acceleration: the speed changes 3.*"
                                             "signals.speed.unit: m/s"):
        convert_files(WINTER, log_format_from_mapping(mapping, source="fmt.yaml"))


def _acme_copy(tmp_path, edit_line: int, column: int, value: str) -> Path:
    lines = ACME.read_bytes().decode("utf-8").split("\r\n")
    cells = lines[edit_line - 1].split(";")
    cells[column] = value
    lines[edit_line - 1] = ";".join(cells)
    path = tmp_path / "acme.csv"
    path.write_text("\r\n".join(lines), encoding="utf-8", newline="")
    return path


def test_bad_cell_names_line_column_and_key(tmp_path):
    path = _acme_copy(tmp_path, 40, 6, "80,x")
    with pytest.raises(LogFormatError) as err:
        convert_file(path, ACME_FORMAT)
    assert err.value.row == 40 and err.value.column == "SOC"
    assert "not a number: '80,x'" in str(err.value)
    assert "mapping key 'signals.soc.column'" in str(err.value)


def test_empty_cell_stays_empty_and_is_counted(tmp_path):
    path = _acme_copy(tmp_path, 40, 6, "")
    conv = convert_file(path, ACME_FORMAT)
    assert conv.empty["soc_pct"] == 1 and conv.summary()["empty_cells"] == {"soc_pct": 1}
    log = to_measured(conv)
    assert log.values["soc"].size == conv.n_rows - 1


def test_loader_error_names_input_line_and_mapping_key(tmp_path):
    path = _acme_copy(tmp_path, 40, 6, "180,0")  # SOC above 100 %
    with pytest.raises(LogFormatError) as err:
        convert_files(path, ACME_FORMAT)
    assert err.value.row == 40 and err.value.column == "SOC"
    assert "soc must be in [0, 1]" in str(err.value) and "'signals.soc'" in str(err.value)


def test_time_that_does_not_increase_is_an_error(tmp_path):
    path = _acme_copy(tmp_path, 40, 0, "17000")  # line 39 holds 17000 ms
    with pytest.raises(LogFormatError, match="row 40, column 't': time must be strictly "
                                             "increasing; duplicate time"):
        convert_file(path, ACME_FORMAT)


def test_row_of_wrong_length_is_an_error(tmp_path):
    path = _acme_copy(tmp_path, 12, 9, "3;4")
    with pytest.raises(LogFormatError, match="row 12: row has 11 cells but the header has 10"):
        convert_file(path, ACME_FORMAT)


# --------------------------------------------------------------------------- CLI


def test_cli_convert_writes_schema_logs_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "schema"
    rc = main(["logs", "convert", "--log-format", BMW, str(SUMMER), str(WINTER),
               "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert f"{WINTER} -> {out / WINTER.name}: 900 rows" in text
    assert "columns left out (2): Temperature Vent right [°C], Temperature Vent right [°C]" \
        in text
    logs = sorted(p.name for p in out.iterdir())
    assert logs == sorted([SUMMER.name, WINTER.name])
    assert load_log(out / SUMMER.name).has("batt_current_a")
    assert main(["logs", "convert", "--log-format", BMW, str(SUMMER), "--out", str(out)]) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err
    assert main(["logs", "convert", "--log-format", BMW, str(SUMMER), "--out", str(out),
                 "--overwrite"]) == 0


def test_cli_convert_never_writes_the_input(tmp_path, capsys):
    src = tmp_path / SUMMER.name
    src.write_bytes(SUMMER.read_bytes())
    before = _digest(src)
    assert main(["logs", "convert", "--log-format", BMW, str(src), "--out", str(tmp_path),
                 "--overwrite"]) == 2
    assert "the input is never written" in capsys.readouterr().err
    assert _digest(src) == before


def test_cli_convert_error_is_clear(tmp_path, capsys):
    bad = tmp_path / "fmt.yaml"
    mapping = _acme_mapping()
    mapping["signals"]["batt_power"]["unit"] = "W"
    bad.write_text(yaml.safe_dump(mapping), encoding="utf-8")
    assert main(["logs", "convert", "--log-format", str(bad), str(ACME),
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "batt_power unit" in err and "mapping key 'signals.batt_power.unit'" in err
    assert not (tmp_path / "o").exists()  # nothing is written when a file fails


def test_cli_formats_lists_the_bundled_formats(capsys):
    assert main(["logs", "formats"]) == 0
    text = capsys.readouterr().out
    assert text.startswith(f"{BMW}: ")
    assert "batt_current  A, mA, kA  (sign: discharge_positive | discharge_negative)" in text


def test_cli_diagnose_reads_foreign_logs_with_log_format(tmp_path, monkeypatch, capsys):
    import evgym.discrepancy.diagnose as diagnose_module

    seen = {}

    def fake_diagnose(mapping, logs, **kw):
        seen["logs"] = logs
        raise EvgymUserError("stop after reading")  # a user error: exit status 2

    monkeypatch.setattr(diagnose_module, "diagnose", fake_diagnose)
    assert main(["diagnose", "--vehicle", "bolt", "--log-format", BMW, "--logs",
                 str(DATA / "real_logs"), "--out", str(tmp_path / "d"), "--quiet"]) == 2
    assert "stop after reading" in capsys.readouterr().err
    want = [to_measured(convert_file(p, BMW)) for p in (SUMMER, WINTER)]
    assert [g.name for g in seen["logs"]] == [w.name for w in want]
    for got, ref in zip(seen["logs"], want, strict=True):
        np.testing.assert_array_equal(got.values["batt_current_a"], ref.values["batt_current_a"])
    # without --log-format the exports are not schema logs: the loader says so
    assert main(["diagnose", "--vehicle", "bolt", "--logs", str(SUMMER),
                 "--out", str(tmp_path / "d")]) == 2
    assert "not UTF-8 text" in capsys.readouterr().err


def _cruise(current_a, soc_pct, voltage_v=380.0):
    """A steady 20 m/s cruise (nothing accelerates) with the given current and SOC."""
    t = np.arange(0.0, 600.0, 1.0)
    cols = {"speed_mps": np.full(t.size, 20.0), "batt_current_a": np.full(t.size, current_a),
            "soc_pct": soc_pct(t), "ambient_c": np.full(t.size, 20.0)}
    if voltage_v is not None:
        cols["batt_voltage_v"] = np.full(t.size, voltage_v)
    return log_from_arrays("cruise", cols, t)


def test_soc_balance_catches_a_current_sign_without_accelerations():
    fmt = load_log_format(BMW)  # its current is discharge_negative
    # 40 A for 600 s is 6.67 Ah; on a 60 Ah pack the SOC falls 11.1 %
    right = check_plausible(_cruise(40.0, lambda t: 80.0 - t * 40.0 / 3600 / 60 * 100), fmt)
    assert right["implied_capacity_ah"] == pytest.approx(60.0, rel=0.01)
    assert right["accelerating_s"] == 0.0
    with pytest.raises(LogFormatError, match="batt_current sign: the SOC goes down by 11.1 % "
                                             "while the current charges 6.6.* set `signals."
                                             "batt_current.sign: discharge_positive`"):
        check_plausible(_cruise(-40.0, lambda t: 80.0 - t * 40.0 / 3600 / 60 * 100), fmt)


def test_soc_balance_catches_current_and_soc_units():
    fmt = load_log_format(BMW)
    # mA read as A, in a log without voltage (so no power check sees it first)
    milli = _cruise(40000.0, lambda t: 80.0 - t * 40.0 / 3600 / 60 * 100, voltage_v=None)
    with pytest.raises(LogFormatError, match="a 6e\\+04 Ah pack.*1000 is mA vs A"):
        check_plausible(milli, fmt)
    fraction = _cruise(40.0, lambda t: 0.8 - t * 40.0 / 3600 / 60)  # 0..1 read as %
    with pytest.raises(LogFormatError, match="soc unit: the state of charge never exceeds "
                                             "0.8 %.*`signals.soc.unit: %`"):
        check_plausible(fraction, fmt)


def test_wrong_encoding_names_the_key():
    mapping = _bmw_mapping()
    mapping["encoding"] = "utf-8"
    with pytest.raises(LogFormatError, match="not utf-8 text .*mapping key 'encoding'"):
        convert_file(WINTER, log_format_from_mapping(mapping, source="fmt.yaml"))


def test_sample_rate_instead_of_a_time_column():
    mapping = _acme_mapping()
    mapping["time"] = {"sample_rate_hz": 2}
    mapping["ignore"] = ["GPS fix", "t"]
    conv = convert_file(ACME, log_format_from_mapping(mapping, source="fmt.yaml"))
    ref = convert_file(ACME, ACME_FORMAT)
    assert [Decimal(t) for t in conv.columns["time_s"]] == \
        [Decimal(t) for t in ref.columns["time_s"]]
    assert conv.dropped == ("t", "GPS fix")


def test_others_drop_lists_every_column_left_out():
    mapping = _bmw_mapping()
    mapping["others"] = "drop"
    conv = convert_file(SUMMER, log_format_from_mapping(mapping, source="fmt.yaml"))
    header = [h.strip() for h in SUMMER.read_bytes().decode("cp1252").splitlines()[0].split(";")]
    mapped = {"Time [s]", "Velocity [km/h]", "Elevation [m]", "Battery Voltage [V]",
              "Battery Current [A]", "SoC [%]", "Ambient Temperature [°C]",
              "Longitudinal Acceleration [m/s^2]", "Heating Power CAN [kW]",
              "AirCon Power [kW]", "Cabin Temperature Sensor [°C]"}
    assert conv.dropped == tuple(h for h in header if h not in mapped)
    assert set(conv.columns) == {"time_s", "speed_kph", "altitude_m", "batt_voltage_v",
                                 "batt_current_a", "soc_pct", "ambient_c", "accel_mps2",
                                 "hvac_w", "cabin_c"}


def test_bad_cell_in_a_column_written_as_read(tmp_path):
    lines = SUMMER.read_bytes().split(b"\r\n")
    cells = lines[49].split(b";")
    cells[1] = b"12..5"  # Velocity [km/h], a schema unit: passed on as text
    lines[49] = b";".join(cells)
    path = tmp_path / "trip.csv"
    path.write_bytes(b"\r\n".join(lines))
    conv = convert_file(path, BMW)
    with pytest.raises(LogFormatError) as err:
        to_measured(conv)
    assert err.value.row == 50 and err.value.column == "Velocity [km/h]"
    assert "not a number: '12..5'" in str(err.value)
    assert "schema column 'speed_kph'" in str(err.value)
    assert "mapping key 'signals.speed'" in str(err.value)


def test_cli_convert_json_summary(tmp_path, capsys):
    import json

    assert main(["logs", "convert", "--log-format", str(ACME_FORMAT), str(ACME),
                 "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["log_format"] == "acme-datalog"
    (row,) = out["logs"]
    assert row["rows"] == 301 and row["duration_s"] == 150.0
    assert row["dropped_columns"] == ["GPS fix"] and row["empty_cells"] == {}
    assert row["check_columns"] == ["batt_power_w", "distance_m"]
    assert row["out"] == str(tmp_path / "acme_datalog.csv")


# --------------------------------------------------------------------------- fast reader


def _bits(a) -> np.ndarray:
    a = np.asarray(a)
    return a.view(np.uint64) if a.dtype == np.float64 else a


def _same_log(a, b):
    assert a.times.keys() == b.times.keys() and a.values.keys() == b.values.keys()
    for k in a.times:
        assert np.array_equal(_bits(a.times[k]), _bits(b.times[k])), k
        assert np.array_equal(_bits(a.values[k]), _bits(b.values[k])), k
    assert a.extras.keys() == b.extras.keys()
    for k, (t, v) in a.extras.items():
        assert np.array_equal(_bits(t), _bits(b.extras[k][0])), k
        assert v.dtype == b.extras[k][1].dtype and np.array_equal(_bits(v),
                                                                 _bits(b.extras[k][1])), k


@pytest.mark.parametrize("path", [SUMMER, WINTER], ids=["summer", "winter"])
def test_fast_reader_gives_the_csv_readers_values_bit_for_bit(path, monkeypatch):
    """The bulk reader and the float columns of ``numeric=True`` change no value: the
    converted text and the logs (every float's bits) equal the CSV reader's."""
    import evgym.discrepancy.log_formats as lf

    fast_text = convert_file(path, BMW)
    fast_num = convert_file(path, BMW, numeric=True)
    assert any(isinstance(c, np.ndarray) for c in fast_num.columns.values())
    monkeypatch.setattr(lf, "_fast_table", lambda text, fmt: None)  # the CSV reader only
    slow = convert_file(path, BMW)
    assert list(slow.columns) == list(fast_text.columns) == list(fast_num.columns)
    assert slow.columns == fast_text.columns  # the same text in every cell
    assert np.array_equal(slow.lines, fast_text.lines) and slow.empty == fast_num.empty
    _same_log(to_measured(slow), to_measured(fast_num))


def test_fast_reader_keeps_signed_zero_and_falls_back_on_other_spellings(tmp_path):
    """A cell that is not a plain decimal (an exponent, -0, a quoted cell) reads as the
    CSV reader and float() read it; a bad cell is still named with its line."""
    head = "Time [s];Velocity [km/h];Battery Current [A];Battery Voltage [V]\n"
    rows = [f"{i};{30 + i};{'-0' if i == 2 else '-1.5e1'};3.9e2" for i in range(40)]
    p = tmp_path / "t.csv"
    p.write_text(head + "\n".join(rows) + "\n", encoding="cp1252")
    fmt = {"name": "t", "delimiter": ";", "time": {"column": "Time [s]", "unit": "s"},
           "signals": {"speed": {"column": "Velocity [km/h]", "unit": "km/h"},
                       "batt_current": {"column": "Battery Current [A]", "unit": "A",
                                        "sign": "discharge_negative"},
                       "batt_voltage": {"column": "Battery Voltage [V]", "unit": "V"}}}
    fmt = log_format_from_mapping(fmt)
    num = convert_file(p, fmt, numeric=True)
    txt = convert_file(p, fmt)
    a, b = to_measured(num), to_measured(txt)
    assert np.array_equal(_bits(a.values["batt_current_a"]), _bits(b.values["batt_current_a"]))
    assert b.values["batt_current_a"][0] == 15.0 and b.values["batt_voltage_v"][0] == 390.0
    rows[7] = "7;37;x;390"
    p.write_text(head + "\n".join(rows) + "\n", encoding="cp1252")
    with pytest.raises(LogFormatError) as exc:
        convert_file(p, fmt, numeric=True)
    assert exc.value.row == 9 and "Battery Current" in str(exc.value)


def test_extends_merges_signals_removes_null_ones_and_refuses_bad_parents(tmp_path):
    child = tmp_path / "child.yaml"
    child.write_text(f"extends: {BMW}\nname: child\nsignals:\n  hvac_power: null\n"
                     "  soc: {column: 'displayed SoC [%]', unit: '%'}\n"
                     "ignore: ['AirCon Power [kW]']\n", encoding="utf-8")
    fmt = load_log_format(child)
    base = load_log_format(BMW)
    assert "hvac_power" not in fmt.signals and fmt.signals["soc"].column == ("displayed SoC [%]",)
    assert fmt.signals["speed"] == base.signals["speed"] and fmt.delimiter == ";"
    assert set(base.ignore) | {"AirCon Power [kW]"} == set(fmt.ignore)
    child.write_text(f"extends: {BMW}\nname: c\nsignals:\n  grade: null\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"signals.grade.*has no 'grade'"):
        load_log_format(child)
    child.write_text("extends: child.yaml\nname: c\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="cycle"):
        load_log_format(child)
    child.write_text("extends: nowhere\nname: c\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="no such log format"):
        load_log_format(child)
