"""Bad requests to the discrepancy workflow: clear errors, nothing half written.

Every case goes through the command line (``evgym synth-logs``, ``evgym
diagnose``) as a user would, or through the library function it calls, on short
exact logs (30-60 s) so the file stays fast.
"""

from __future__ import annotations

import json
import shutil

import pytest

from evgym.cli import main
from evgym.discrepancy.diagnose import diagnose
from evgym.discrepancy.effects import get_effect
from evgym.discrepancy.logs import load_logs
from evgym.discrepancy.synth import synth_logs
from evgym.vehicles.loader import read_vehicle_mapping, resolve_vehicle_path, vehicle_from_mapping

SHORT = "udds[0:60]"


def _mapping(name="bolt"):
    return read_vehicle_mapping(resolve_vehicle_path(name))


def _synth(out, *extra, cycles=SHORT, ambients="20"):
    return main(["synth-logs", "--vehicle", "bolt", "--cycles", cycles,
                 f"--ambient-c={ambients}", "--exact", "--out", str(out), *extra])


def _diagnose(logs, out, *extra, vehicle="bolt"):
    return main(["diagnose", "--vehicle", vehicle, "--logs", str(logs), "--out", str(out),
                 "--quiet", "--effects", "accessory_load", *extra])


def _error(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


@pytest.fixture(scope="module")
def bolt_logs(tmp_path_factory):
    """Two exact 60 s Bolt logs written by synth-logs."""
    out = tmp_path_factory.mktemp("bolt") / "logs"
    assert _synth(out, ambients="5,25") == 0
    return out


# ------------------------------------------------------------------ diagnose


def test_volt_diagnosis_of_logs_without_fuel_names_file_and_signal(bolt_logs, tmp_path,
                                                                   capsys):
    assert _diagnose(bolt_logs, tmp_path / "o", vehicle="volt") == 2
    err = _error(capsys)
    first = sorted(bolt_logs.glob("*.csv"))[0]
    assert f"evgym: error: {first}: " in err
    assert "no fuel_rate_gps column" in err and "volt diagnosis needs" in err


def test_bev_log_without_voltage_names_file_and_signal(tmp_path, capsys):
    path = tmp_path / "novolt.csv"
    path.write_text("time_s,speed_kph,ambient_c,soc,batt_current_a\n"
                    + "".join(f"{i},{10 + i},20,0.9,{20 + i}\n" for i in range(6)))
    assert _diagnose(path, tmp_path / "o") == 2
    err = _error(capsys)
    assert f"evgym: error: {path}: " in err and "no batt_voltage_v column" in err


@pytest.mark.parametrize("times", ["0,1", "0,0.05"])
def test_too_short_log_names_its_file_and_the_minimum(tmp_path, capsys, times):
    path = tmp_path / "short.csv"
    rows = "".join(f"{t},0,20,0.9,1,390\n" for t in times.split(","))
    path.write_text("# name: metaname\ntime_s,speed_kph,ambient_c,soc,batt_current_a,"
                    "batt_voltage_v\n" + rows)
    assert _diagnose(path, tmp_path / "o") == 2
    err = _error(capsys)
    assert f"evgym: error: {path}: log 'metaname' is too short" in err
    assert "at least 2 steps (2 s)" in err


def test_one_second_synth_log_is_too_short_for_a_diagnosis(tmp_path, capsys):
    assert _synth(tmp_path / "s", cycles="udds[0:1]") == 0
    capsys.readouterr()
    assert _diagnose(tmp_path / "s", tmp_path / "o") == 2
    err = _error(capsys)
    assert str(tmp_path / "s" / "udds_0m1s_p20C.csv") in err and "too short" in err


def test_two_logs_with_one_name_name_both_files(bolt_logs, tmp_path, capsys):
    first = sorted(bolt_logs.glob("*.csv"))[0]
    copy = tmp_path / "again" / first.name
    copy.parent.mkdir()
    shutil.copy(first, copy)
    assert _diagnose(f"{first},{copy}", tmp_path / "o") == 2
    err = _error(capsys)
    assert "distinct names" in err and str(first) in err and str(copy) in err


def test_nothing_held_out_is_called_in_sample(bolt_logs, tmp_path, capsys):
    for extra in ((), ("--holdout", "none")):  # two logs: every-third holds none out
        out = tmp_path / f"o{len(extra)}"
        assert _diagnose(bolt_logs, out, "--max-effects", "1", *extra) == 0
        printed = capsys.readouterr().out
        assert "in-sample gap" in printed and "held-out gap" not in printed
        text = (out / "report.md").read_text()
        assert "In-sample gap, nothing held out (RMS over the 2 fitting logs" in text
        assert "0 of 2 logs held out" in text and "Held-out gap" not in text
        assert "| yes |" not in text  # no row of the per-log table is marked held out
    logs = load_logs(bolt_logs)
    diag = diagnose(_mapping(), logs, effects=["accessory_load"], max_effects=1)
    assert [d["held_out"] for d in diag.per_log] == [False, False]
    assert "in-sample" in diag.holdout
    # with three logs, every third is held out and said to be
    logs = synth_logs(_mapping(), cycles=("udds[0:30]",), ambients_c=(0.0, 10.0, 20.0),
                      exact=True)
    diag = diagnose(_mapping(), logs, effects=["accessory_load"], max_effects=1)
    assert [d["held_out"] for d in diag.per_log] == [False, True, False]
    assert diag.holdout == "held-out logs"


def test_diagnose_flag_errors(bolt_logs, tmp_path, capsys):
    assert _diagnose(bolt_logs, tmp_path / "o", "--max-effects", "-1") == 2
    assert "argument --max-effects: must be a positive integer, got '-1'" in _error(capsys)
    with pytest.raises(ValueError, match="max_effects must be an integer >= 1"):
        diagnose(_mapping(), load_logs(bolt_logs), max_effects=0)
    missing = tmp_path / "nowhere"
    assert _diagnose(missing, tmp_path / "o") == 2
    err = _error(capsys)
    assert f"--logs {missing}: no such log file or folder" in err
    assert "unsupported log format" not in err
    with pytest.raises(FileNotFoundError, match="no such log file or folder"):
        load_logs([bolt_logs, missing])


# ------------------------------------------------------------------ synth-logs


@pytest.mark.parametrize("cycles,ambients,expected", [
    (SHORT, "5,5", "--ambient-c: 5 is given twice"),
    (SHORT, "5,5.0", "--ambient-c: 5.0 is given twice"),
    (f"{SHORT},{SHORT}", "20", f"--cycles: '{SHORT}' is given twice"),
    (SHORT, "300", "--ambient-c: 300 is not a number in [-60, 70] degC"),
    (SHORT, "-61", "--ambient-c: -61 is not a number in [-60, 70] degC"),
])
def test_synth_logs_bad_lists_are_refused_before_writing(tmp_path, capsys, cycles, ambients,
                                                         expected):
    out = tmp_path / "logs"
    assert _synth(out, cycles=cycles, ambients=ambients) == 2
    assert expected in _error(capsys)
    assert not out.exists()


def test_synth_logs_library_refuses_repeats_and_names_that_round_alike(tmp_path):
    out = tmp_path / "logs"
    with pytest.raises(ValueError, match=r"5 and 5.4 degC round to one whole degC"):
        synth_logs(_mapping(), cycles=("udds[0:30]",), ambients_c=(5.0, 5.4), out=out)
    with pytest.raises(ValueError, match=r"cycle 'udds\[0:30\]' is given twice"):
        synth_logs(_mapping(), cycles=("udds[0:30]", "udds[0:30]"), out=out)
    with pytest.raises(ValueError, match="ambient temperature 5 degC is given twice"):
        synth_logs(_mapping(), cycles=("udds[0:30]",), ambients_c=(5, 5.0), out=out)
    with pytest.raises(ValueError, match=r"300 degC is outside \[-60, 70\]"):
        synth_logs(_mapping(), cycles=("udds[0:30]",), ambients_c=(300.0,), out=out)
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        synth_logs(_mapping(), cycles=("udds[0:30]",), seed=-1, out=out)
    with pytest.raises(ValueError, match="hvac_load is both hidden and removed"):
        synth_logs(_mapping(), hidden={"hvac_load": get_effect("hvac_load").typical()},
                   removed=["hvac_load"], cycles=("udds[0:30]",), out=out)
    assert not out.exists()


@pytest.mark.parametrize("extra,expected", [
    (("--effect", "hvac_load", "--remove", "hvac_load"),
     "--effect hvac_load and --remove hvac_load: an effect is either hidden or removed"),
    (("--effect", "headwind:wind_mps=2", "--effect", "headwind:wind_mps=4"),
     "--effect: headwind is given twice"),
    (("--remove", "hvac_load", "--remove", "hvac_load"), "--remove: hvac_load is given twice"),
    (("--seed", "-1",), "argument --seed: must be an integer >= 0, got '-1'"),
])
def test_synth_logs_flag_conflicts_are_errors(tmp_path, capsys, extra, expected):
    out = tmp_path / "logs"
    assert _synth(out, *extra) == 2
    assert expected in _error(capsys)
    assert not out.exists()


def test_removed_effect_is_recorded_in_truth(tmp_path, capsys):
    out = tmp_path / "logs"
    assert _synth(out, "--remove", "hvac_load", "--effect", "headwind:wind_mps=2") == 0
    assert "removed: hvac_load" in capsys.readouterr().err
    truth = json.loads((out / "truth.json").read_text())
    neutral = get_effect("hvac_load").neutral(vehicle_from_mapping(_mapping()))
    assert truth["removed"] == {"hvac_load": neutral}
    assert neutral == {"heater_w_per_c": 0.0, "ac_w_per_c": 0.0, "warmup_j_per_k": 0.0}
    assert truth["hidden"] == {"headwind": {"wind_mps": 2.0}}
    assert truth["logs"] == ["udds_0m60s_p20C.csv"]


def test_synth_logs_refuses_a_folder_with_logs_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "logs"
    assert _synth(out, ambients="5,25") == 0
    old = sorted(p.name for p in out.iterdir())
    (out / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert _synth(out, cycles="hwfet[0:30]") == 2
    assert "already holds 2 logs" in _error(capsys)
    assert sorted(p.name for p in out.iterdir()) == sorted(old + ["notes.txt"])
    # --overwrite: the earlier run's logs and truth.json go, other files stay
    assert _synth(out, "--overwrite", cycles="hwfet[0:30]") == 0
    truth = json.loads((out / "truth.json").read_text())
    assert truth["logs"] == ["hwfet_0m30s_p20C.csv"]
    assert sorted(p.name for p in out.iterdir()) == ["hwfet_0m30s_p20C.csv", "notes.txt",
                                                     "truth.json"]
    assert (out / "notes.txt").read_text() == "mine"
    # a log truth.json does not list was not written by synth-logs: refused, nothing deleted
    (out / "field.csv").write_text("time_s,speed_kph\n0,0\n")
    capsys.readouterr()
    assert _synth(out, "--overwrite") == 2
    assert "field.csv" in _error(capsys)
    assert sorted(p.name for p in out.iterdir()) == ["field.csv", "hwfet_0m30s_p20C.csv",
                                                     "notes.txt", "truth.json"]


def test_overwrite_is_documented(capsys):
    assert main(["synth-logs", "--help"]) == 0
    assert "--overwrite" in capsys.readouterr().out
