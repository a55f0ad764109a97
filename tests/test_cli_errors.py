"""The CLI's error contract (issue 26): user errors are one family and one line
(exit 2); anything else is an internal error with its traceback (exit 3); option
values may start with a minus sign; cycle files have plausibility bounds; simulate
warns where the vehicle cannot follow the trace; synth-logs says when a hidden
effect hides nothing. Run in-process through ``main(argv)``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evgym import cli
from evgym.cli import main
from evgym.config import ConfigError
from evgym.cycles import CycleFormatError, load_cycle
from evgym.cycles.cycle import MAX_ABS_ACCEL_MPS2, MAX_SPEED_MPS
from evgym.discrepancy.logs import LogFormatError
from evgym.errors import EXIT_INTERNAL, EXIT_USER, EvgymUserError


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def broadcasting_bug(args):
    """What issue 26 saw: numpy's broadcasting ValueError from deep in a command."""
    return np.ones((76, 34)) + np.ones(152)


# --------------------------------------------------------------------------- family


@pytest.mark.parametrize("cls", [ConfigError, CycleFormatError, LogFormatError, cli.UserError])
def test_user_errors_are_one_family_and_still_value_errors(cls):
    assert issubclass(cls, EvgymUserError)
    assert issubclass(cls, ValueError)


def test_cycle_and_log_errors_name_their_place_with_one_helper():
    """CycleFormatError and LogFormatError are located errors, built by one Where."""
    from evgym.cycles.cycle import _Where as CycleWhere
    from evgym.discrepancy.logs import _Where as LogWhere
    from evgym.errors import LocatedError, Where

    cyc = CycleWhere(file="t.csv", rows=np.array([2, 3, 4]), columns={"speed_mps": "speed_kph"})
    log = LogWhere("t.csv", np.array([2, 3, 4]), "row", 1)
    assert isinstance(cyc, Where) and isinstance(log, Where)
    e_cyc = cyc.at("bad", "speed_mps", 1)
    e_log = log.at("bad", "speed_kph", 1)
    assert isinstance(e_cyc, CycleFormatError) and isinstance(e_log, LogFormatError)
    assert isinstance(e_cyc, LocatedError) and isinstance(e_log, LocatedError)
    assert str(e_cyc) == str(e_log) == "t.csv: row 3, column 'speed_kph': bad"
    assert str(log.at("bad", "soc", 0, 2)) == "t.csv: rows 2-4, column 'soc': bad"
    assert str(log.header("no time")) == "t.csv: row 1: no time"
    # arrays: the cycle names the index, the log (rows 0..n-1 as "index") the same way
    assert str(CycleWhere().at("bad", "grade", 5)) == "<arrays>: index 5, column 'grade': bad"
    assert str(LogWhere("<memory>", np.arange(9), "index").at("bad", "soc", 5)) == (
        "<memory>: index 5, column 'soc': bad")


def test_internal_error_prints_traceback_and_its_own_exit_code(capsys, monkeypatch):
    from evgym.commands import cycles

    monkeypatch.setattr(cycles, "run", broadcasting_bug)
    rc, out, err = run(capsys, "cycles")
    assert rc == EXIT_INTERNAL != EXIT_USER
    assert "Traceback (most recent call last)" in err
    assert "broadcasting_bug" in err  # the frame that raised
    last = err.strip().splitlines()[-1]
    assert last.startswith("evgym: internal error")
    assert "please report it" in last
    assert "ValueError: operands could not be broadcast" in last
    assert "evgym: error:" not in err
    assert out == ""


def test_internal_error_of_a_plugin_command(capsys, monkeypatch):
    from evgym.commands import synth_logs

    monkeypatch.setattr(synth_logs, "run", broadcasting_bug)
    rc, _, err = run(capsys, "synth-logs", "--vehicle", "bolt", "--out", "unused")
    assert rc == EXIT_INTERNAL
    assert "internal error" in err and "Traceback" in err


def test_evaluate_run_errors_are_not_dressed_as_user_errors(capsys, monkeypatch):
    from evgym.agents import harness

    def bug(*args, **kwargs):
        raise ValueError("operands could not be broadcast together with shapes (76,34) (152,)")

    monkeypatch.setattr(harness, "evaluate", bug)
    rc, _, err = run(capsys, "evaluate", "--vehicle", "bolt", "--cycles", "udds")
    assert rc == EXIT_INTERNAL
    assert "internal error" in err and "Traceback" in err


def test_evaluate_unknown_agent_stays_a_user_error(capsys):
    rc, _, err = run(capsys, "evaluate", "--vehicle", "bolt", "--agents", "no-such-agent")
    assert rc == EXIT_USER
    assert err.startswith("evgym: error: --agents: unknown agent 'no-such-agent'")
    assert "Traceback" not in err


def test_user_error_keeps_one_line_and_exit_2(capsys):
    rc, out, err = run(capsys, "simulate", "--vehicle", "no-such-car", "--cycle", "udds")
    assert rc == EXIT_USER
    assert err.count("\n") == 1 and err.startswith("evgym: error: unknown vehicle 'no-such-car'")
    assert out == ""


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_adds_the_traceback_of_a_user_error(capsys, where):
    argv = ["simulate", "--vehicle", "no-such-car", "--cycle", "udds"]
    argv = ["--debug", *argv] if where == "before" else [*argv, "--debug"]
    rc, _, err = run(capsys, *argv)
    assert rc == EXIT_USER
    assert "Traceback (most recent call last)" in err and "ConfigError" in err
    assert err.strip().splitlines()[-1].startswith("evgym: error: unknown vehicle")


def test_unknown_cycle_is_a_user_error(capsys):
    rc, _, err = run(capsys, "simulate", "--vehicle", "bolt", "--cycle", "no_such_cycle")
    assert rc == EXIT_USER
    assert err.startswith("evgym: error: unknown cycle 'no_such_cycle'")


def test_os_error_of_a_file_names_the_file(capsys, monkeypatch):
    def missing(args):
        raise FileNotFoundError(2, "No such file or directory", "trace.csv")

    from evgym.commands import cycles

    monkeypatch.setattr(cycles, "run", missing)
    rc, _, err = run(capsys, "cycles")
    assert rc == EXIT_USER
    assert err == "evgym: error: trace.csv: No such file or directory\n"


def test_help_documents_the_exit_codes(capsys):
    rc, out, _ = run(capsys, "--help")
    assert rc == 0
    assert f"{EXIT_INTERNAL}    internal error" in out
    assert f"{EXIT_USER}    bad input" in out


def test_library_checks_of_user_values_raise_the_family():
    from evgym.discrepancy.effects import get_effect
    from evgym.discrepancy.synth import parse_effect_spec

    with pytest.raises(EvgymUserError, match="unknown cycle"):
        load_cycle("no_such_cycle")
    with pytest.raises(EvgymUserError, match="unknown effect"):
        get_effect("no_such_effect")
    with pytest.raises(EvgymUserError, match="outside its bounds"):
        parse_effect_spec("headwind:wind_mps=1000")


# --------------------------------------------------------------------------- minus sign


def _value_options():
    parser = cli.build_parser()
    return parser, sorted({(name, opt) for name, p in parser._commands.items()
                           for opt in p._value_options})


def test_every_value_option_takes_a_leading_minus():
    parser, options = _value_options()
    assert ("synth-logs", "--ambient-c") in options  # the comma list of issue 26
    assert ("simulate", "--init-soc") in options
    for name, opt in options:
        glued = parser.glue_negative_values([name, opt, "-5,10,25,32"])
        assert glued == [name, f"{opt}=-5,10,25,32"], (name, opt)


def test_flags_and_options_are_not_taken_as_values():
    parser = cli.build_parser()
    argv = ["simulate", "--json", "-5", "--ambient-c", "--json"]
    assert parser.glue_negative_values(argv) == argv  # --json takes no value
    argv = ["simulate", "--cycle", "x.csv", "--", "--ambient-c", "-5"]
    assert parser.glue_negative_values(argv) == argv  # nothing after --
    assert parser.glue_negative_values(["simulate", "--ambient", "-5,1"]) == [
        "simulate", "--ambient=-5,1"]  # an abbreviation argparse accepts


@pytest.mark.parametrize("value", ["-5,10,25,32", "-.5,3", "-5e0,10"])
def test_synth_logs_ambient_list_with_a_leading_minus(value):
    parser = cli.build_parser()
    spaced = parser.parse_args(["synth-logs", "--vehicle", "bolt", "--ambient-c", value,
                                "--out", "o"])
    glued = parser.parse_args(["synth-logs", "--vehicle", "bolt", f"--ambient-c={value}",
                               "--out", "o"])
    assert spaced.ambient_c == glued.ambient_c == value


def test_single_number_options_take_a_leading_minus(capsys):
    parser = cli.build_parser()
    args = parser.parse_args(["simulate", "--vehicle", "bolt", "--cycle", "udds",
                              "--ambient-c", "-5e0"])
    assert args.ambient_c == -5.0
    rc, _, err = run(capsys, "simulate", "--vehicle", "bolt", "--cycle", "udds",
                     "--init-soc", "-0.5")
    assert rc == EXIT_USER
    assert "SOC is a fraction in [0, 1]" in err and "expected one argument" not in err


def test_platoon_refuses_a_negative_seed(capsys):
    rc, _, err = run(capsys, "platoon", "--seed", "-1")
    assert rc == EXIT_USER
    assert "--seed" in err and "an integer >= 0" in err


# --------------------------------------------------------------------------- cycle bounds


def _write(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(f"{x:g}" for x in r) for r in rows)
                    + "\n")
    return path


def test_cycle_file_above_the_speed_bound(tmp_path):
    path = _write(tmp_path / "fast.csv", "time_s,speed_kph",
                  [(0, 0), (1, 10), (2, 15), (3, 900), (4, 0)])
    before = path.read_bytes()
    with pytest.raises(CycleFormatError) as exc:
        load_cycle(path)
    e = exc.value
    assert e.file == str(path) and e.row == 5 and e.column == "speed_kph"
    assert "900 km/h" in str(e) and "t = 3 s" in str(e)
    assert path.read_bytes() == before


def test_cycle_file_km_per_h_in_a_speed_mps_column(tmp_path):
    """UDDS written in km/h under a speed_mps header: 3.6 times too fast."""
    udds = load_cycle("udds")
    rows = list(zip(udds.time_s, udds.speed_mps * 3.6, strict=True))
    with pytest.raises(CycleFormatError, match="above 250 km/h"):
        load_cycle(_write(tmp_path / "kph_as_mps.csv", "time_s,speed_mps", rows))


def test_cycle_file_beyond_the_acceleration_bound(tmp_path):
    a = MAX_ABS_ACCEL_MPS2 + 1.0
    path = _write(tmp_path / "jump.csv", "time_s,speed_mps",
                  [(0, 0), (1, 2), (2, 2 + a), (3, 0)])
    with pytest.raises(CycleFormatError) as exc:
        load_cycle(path)
    assert exc.value.row == 4 and "from t = 1 s to 2 s" in str(exc.value)
    # decelerating as hard is refused too
    path = _write(tmp_path / "stop.csv", "time_s,speed_mps",
                  [(0, 20), (1, 20), (2, 20 - a), (3, 0)])
    with pytest.raises(CycleFormatError, match="acceleration"):
        load_cycle(path)


def test_cycle_file_within_the_bounds_loads(tmp_path):
    v = MAX_SPEED_MPS - 0.01
    step = MAX_ABS_ACCEL_MPS2 - 0.01
    n = int(v // step) + 1
    rows = [(t, min(t * step, v)) for t in range(n + 1)]
    cyc = load_cycle(_write(tmp_path / "edge.csv", "time_s,speed_mps", rows))
    assert cyc.speed_mps.max() == pytest.approx(v)


def test_simulate_refuses_a_900_kph_trace(capsys, tmp_path):
    path = _write(tmp_path / "fast.csv", "time_s,speed_kph", [(0, 0), (1, 900), (2, 0)])
    rc, _, err = run(capsys, "simulate", "--vehicle", "bolt", "--cycle", str(path))
    assert rc == EXIT_USER
    assert err.startswith(f"evgym: error: {path}: row 3, column 'speed_kph'")


# --------------------------------------------------------------------------- unmet demand


def test_simulate_warns_with_the_seconds_of_unmet_demand(capsys, tmp_path):
    # 0 -> 240 km/h at 3 km/h per s (0.83 m/s^2), held for a minute: beyond the Bolt
    rows = [(t, min(3.0 * t, 240.0)) for t in range(141)]
    path = _write(tmp_path / "too_fast.csv", "time_s,speed_kph", rows)
    rc, out, err = run(capsys, "simulate", "--vehicle", "bolt", "--cycle", str(path), "--json")
    assert rc == 0
    miss = json.loads(out)["unmet_demand"]
    assert miss["seconds"] > 30 and miss["steps"] == miss["seconds"]  # 1 s steps
    assert miss["peak_kw"] > 100
    assert "warning" in err and f"for {miss['seconds']:g} s of 140 s" in err


def test_simulate_no_warning_where_the_trace_is_followed(capsys):
    rc, out, err = run(capsys, "simulate", "--vehicle", "bolt", "--cycle", "us06", "--json")
    assert rc == 0
    assert json.loads(out)["unmet_demand"] == {"seconds": 0.0, "steps": 0, "first_s": None,
                                               "peak_kw": pytest.approx(0.0, abs=1e-3)}
    assert "warning" not in err


# --------------------------------------------------------------------------- synth-logs


def _bolt_mapping():
    from evgym.commands.synth_logs import vehicle_mapping

    return vehicle_mapping("bolt", None)[0]


def test_inert_effects_finds_the_models_own_values():
    from evgym.discrepancy.effects import get_effect
    from evgym.discrepancy.synth import inert_effects

    mapping = _bolt_mapping()
    # the Bolt corrects its C for air density with the exponent 1, the typical value
    typical = {n: get_effect(n).typical() for n in ("air_density_temp", "headwind")}
    assert inert_effects(mapping, typical) == {"air_density_temp": typical["air_density_temp"]}
    # another value hides something
    assert inert_effects(mapping, {"air_density_temp": {"exponent": 1.5}}) == {}
    # the typical hvac_load adds a cabin warm-up the Bolt's config does not have
    assert inert_effects(mapping, {"hvac_load": get_effect("hvac_load").typical()}) == {}
    # with the effect removed from the model, its typical values are hidden again
    assert inert_effects(mapping, {"air_density_temp": typical["air_density_temp"]},
                         removed=["air_density_temp"]) == {}


def test_synth_logs_says_nothing_is_hidden(capsys, tmp_path):
    out = tmp_path / "logs"
    rc, _, err = run(capsys, "synth-logs", "--vehicle", "bolt", "--effect", "air_density_temp",
                     "--cycles", "udds[0:120]", "--ambient-c", "-5", "--exact",
                     "--out", str(out))
    assert rc == 0
    assert "warning: --effect air_density_temp hides nothing" in err
    assert "diagnose --without air_density_temp" in err
    assert "(hidden: nothing; not hidden, as the model's own: air_density_temp;" in err
    truth = json.loads((out / "truth.json").read_text())
    assert truth["hidden"] == {}
    assert truth["not_hidden"] == {"air_density_temp": {"exponent": 1.0}}
    assert "diagnose --without" in truth["note"]


def test_synth_logs_of_an_inert_effect_equal_the_nominal_model():
    from evgym.discrepancy.synth import synth_logs

    kw = dict(cycles=["udds[0:120]"], ambients_c=[-5.0], exact=True)
    mapping = _bolt_mapping()
    nominal = synth_logs(mapping, **kw)[0]
    own = {"heater_w_per_c": 170.0, "ac_w_per_c": 100.0, "warmup_j_per_k": 0.0}
    inert = synth_logs(mapping, hidden={"hvac_load": own}, **kw)[0]
    hot = synth_logs(mapping, hidden={"hvac_load": {**own, "heater_w_per_c": 300.0}}, **kw)[0]
    warm = synth_logs(mapping, hidden={"hvac_load": {**own, "warmup_j_per_k": 6e4}}, **kw)[0]
    key = "batt_current_a"
    assert np.array_equal(nominal.values[key], inert.values[key])
    assert not np.array_equal(nominal.values[key], hot.values[key])
    # the warm-up of a cabin soaked at -5 degC draws more from the start of the log
    assert np.mean(warm.values[key][:60]) > np.mean(nominal.values[key][:60]) + 1.0


# --------------------------------------------------------------------------- found by trying


def test_cycle_segment_outside_the_cycle_is_a_user_error(capsys, tmp_path):
    rc, _, err = run(capsys, "synth-logs", "--vehicle", "bolt", "--cycles", "udds[0:99999]",
                     "--out", str(tmp_path / "o"))
    assert rc == EXIT_USER
    assert err == "evgym: error: segment [0, 99999] s is outside cycle 'udds' [0, 1369] s\n"


def test_diagnosing_a_bev_on_volt_logs_is_a_user_error(capsys, tmp_path):
    logs = tmp_path / "volt_logs"
    rc, _, _ = run(capsys, "synth-logs", "--vehicle", "volt", "--cycles", "udds[0:60]",
                   "--exact", "--out", str(logs))
    assert rc == 0
    rc, _, err = run(capsys, "diagnose", "--vehicle", "bolt", "--logs", str(logs),
                     "--out", str(tmp_path / "diag"))
    assert rc == EXIT_USER  # was a KeyError deep in the energy comparison
    assert "has a fuel_rate_gps column" in err and "another vehicle" in err
    assert "Traceback" not in err


def test_diagnose_with_no_log_path(capsys, tmp_path):
    rc, _, err = run(capsys, "diagnose", "--vehicle", "bolt", "--logs", ",",
                     "--out", str(tmp_path / "d"))
    assert rc == EXIT_USER
    assert err == "evgym: error: --logs ',' names no log file or folder\n"


def test_an_offset_effect_with_a_value_hides_it():
    """Offset effects (an extra load, a headwind) read 0 on every vehicle; a value
    given to one changes the vehicle and hides something."""
    from evgym.discrepancy.effects import get_effect
    from evgym.discrepancy.synth import inert_effects

    mapping = _bolt_mapping()
    assert inert_effects(mapping, {"accessory_load": {"extra_w": 300.0}}) == {}
    assert inert_effects(mapping, {"headwind": get_effect("headwind").typical()}) == {}
    assert inert_effects(mapping, {"accessory_load": {"extra_w": 0.0}}) == {
        "accessory_load": {"extra_w": 0.0}}
