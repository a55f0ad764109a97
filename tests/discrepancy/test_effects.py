"""Effect library, batched parameters, exact replay, synthetic logs and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evgym.cli import main
from evgym.discrepancy.effects import (
    EFFECTS,
    Effect,
    EffectParam,
    apply_effects,
    get_effect,
    register_effect,
    remove_effects,
    set_key,
    stack_params,
)
from evgym.discrepancy.replay import inputs_from_log, run_logs, run_model
from evgym.discrepancy.synth import cycle_from_spec, parse_effect_spec, synth_logs
from evgym.vehicles.loader import read_vehicle_mapping, resolve_vehicle_path, vehicle_from_mapping


def _mapping(name="bolt"):
    return read_vehicle_mapping(resolve_vehicle_path(name))


def test_effect_parameters_are_documented_and_typical_inside_bounds():
    for name, eff in EFFECTS.items():
        assert eff.name == name and eff.summary and eff.source
        for p in eff.params:
            assert p.lo <= p.typical <= p.hi and p.unit and p.doc
            if p.neutral is not None and p.kind == "absolute":
                assert p.lo <= p.neutral <= p.hi
                assert p.neutral != p.typical  # hiding the typical value changes something


@pytest.mark.parametrize("vehicle", ["bolt", "volt"])
def test_every_effect_round_trips_through_the_vehicle_config(vehicle):
    mapping = _mapping(vehicle)
    base = vehicle_from_mapping(mapping)
    for name, eff in EFFECTS.items():
        if not eff.applies_to(base):
            continue
        typical = eff.typical()
        written = apply_effects(mapping, base, {name: typical})
        rebuilt = vehicle_from_mapping(written)  # validated like any YAML
        if all(p.kind == "absolute" for p in eff.params):
            # a parameter of another vehicle kind (the BEV cabin warm-up on the Volt)
            # moves nothing here: it reads back as absent
            want = {p.name: typical[p.name] if p.acts_on(base) else eff.neutral(base)[p.name]
                    for p in eff.params}
            assert eff.current(rebuilt) == pytest.approx(want), name
        removed = remove_effects(mapping, base, [name])
        assert eff.current(vehicle_from_mapping(removed)) == pytest.approx(
            eff.neutral(base)), name
    assert mapping == _mapping(vehicle)  # nothing passed in was changed


def test_bad_effect_values_and_names_are_clear_errors():
    mapping = _mapping()
    base = vehicle_from_mapping(mapping)
    with pytest.raises(ValueError, match="outside its bounds"):
        apply_effects(mapping, base, {"headwind": {"wind_mps": 99.0}})
    with pytest.raises(ValueError, match="no parameter 'speed'"):
        apply_effects(mapping, base, {"headwind": {"speed": 1.0}})
    with pytest.raises(ValueError, match="did you mean 'headwind'"):
        get_effect("headwnd")
    with pytest.raises(ValueError, match="does not apply"):
        apply_effects(mapping, base, {"cranking_penalty": {"scale": 1.0}})
    with pytest.raises(ValueError, match=r"--effect 'headwind:wind_mps=x'"):
        parse_effect_spec("headwind:wind_mps=x")
    assert parse_effect_spec("headwind") == ("headwind", {"wind_mps": 3.0})
    assert parse_effect_spec("headwind:wind_mps=-2") == ("headwind", {"wind_mps": -2.0})


def test_a_user_effect_is_one_small_class():
    @register_effect
    class TyreWear(Effect):
        name = "test_tyre_wear"
        summary = "worn tyres roll more easily"
        source = "test"
        params = (EffectParam("a_change_n", "N", -50.0, 50.0, typical=-20.0, kind="offset",
                              doc="added to A"),)

        def write(self, mapping, vehicle, values):
            set_key(mapping, "road.a_n", vehicle.road.a_n + values["a_change_n"])

    try:
        mapping = _mapping()
        base = vehicle_from_mapping(mapping)
        out = vehicle_from_mapping(apply_effects(mapping, base, {"test_tyre_wear": {
            "a_change_n": -20.0}}))
        assert out.road.a_n == pytest.approx(base.road.a_n - 20.0)
        with pytest.raises(ValueError, match="already registered"):
            register_effect(type("Other", (TyreWear,), {}))
    finally:
        EFFECTS.pop("test_tyre_wear", None)


def test_stacked_parameters_run_as_one_batch_identical_to_separate_runs():
    mapping = _mapping()
    base = vehicle_from_mapping(mapping)
    sets = [{}, {"headwind": {"wind_mps": 4.0}}, {"accessory_load": {"extra_w": 300.0}},
            {"machine_loss_scale": {"extra_fraction": 0.5}}]
    vehicles = [vehicle_from_mapping(apply_effects(mapping, base, s)) for s in sets]
    logs = synth_logs(mapping, cycles=("udds[0:200]",), ambients_c=(0.0, 25.0), exact=True)
    inputs = [inputs_from_log(log.on_grid(1.0), base) for log in logs]
    batched, _ = run_logs(stack_params(vehicles), inputs, len(vehicles))
    for li, inp in enumerate(inputs):
        for m, veh in enumerate(vehicles):
            alone, _ = run_model(veh, inp, batch=1)
            np.testing.assert_allclose(batched[li]["batt_current_a"][m],
                                       alone["batt_current_a"][0], rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("vehicle", ["bolt", "bolt2", "volt"])
def test_exact_synthetic_logs_replay_to_the_model_itself(vehicle):
    """No sensor traits: writing, loading, gridding and replaying reproduce the model."""
    mapping = _mapping(vehicle)
    base = vehicle_from_mapping(mapping)
    logs = synth_logs(mapping, cycles=("udds[0:300]",), ambients_c=(5.0,), exact=True)
    g = logs[0].on_grid(1.0)
    sig, _ = run_model(base, inputs_from_log(g, base), batch=1)
    # the Volt replays the engine power it *delivered* (logged speed x torque) as
    # its command; where the supervisor asked for more than a step allowed the two
    # differ slightly, so its replay is close rather than exact: within 1e-4 of each
    # signal's full scale (a relative test of each sample fails where the current
    # crosses zero: 3.5e-5 A off at 0.19 A)
    for name in ("batt_current_a", "batt_voltage_v", "soc"):
        if vehicle == "volt":
            scale = float(np.abs(g.signals[name]).max())
            np.testing.assert_allclose(g.signals[name], sig[name][0], rtol=0.0,
                                       atol=1e-4 * scale)
        else:
            np.testing.assert_allclose(g.signals[name], sig[name][0], rtol=1e-9, atol=1e-12)
    if vehicle == "volt":
        np.testing.assert_allclose(g.signals["fuel_rate_gps"], sig["fuel_rate_gps"][0],
                                   rtol=1e-4, atol=1e-9)


def test_synth_logs_writes_files_truth_and_sensor_traits(tmp_path):
    mapping = _mapping()
    logs = synth_logs(mapping, hidden={"headwind": {"wind_mps": 2.0}},
                      cycles=("udds[0:120]", "hwfet[0:60]"), ambients_c=(-5.0, 25.0),
                      seed=3, out=tmp_path)
    assert len(logs) == 4
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert truth["hidden"] == {"headwind": {"wind_mps": 2.0}}
    assert len(truth["logs"]) == 4 and all((tmp_path / f).is_file() for f in truth["logs"])
    text = (tmp_path / truth["logs"][0]).read_text()
    assert "headwind" not in text  # the logs never say what was hidden
    cur = logs[0].values["batt_current_a"]
    assert np.allclose(cur, np.round(cur))  # 1 A steps
    soc = logs[0].values["soc"] * 200.0
    assert np.allclose(soc, np.round(soc))  # 0.5 % steps
    again = synth_logs(mapping, hidden={"headwind": {"wind_mps": 2.0}},
                       cycles=("udds[0:120]",), ambients_c=(-5.0,), seed=3)
    np.testing.assert_array_equal(again[0].values["batt_current_a"], cur)


def test_cycle_specs():
    assert cycle_from_spec("udds[0:505]").duration_s == pytest.approx(505.0)
    long = cycle_from_spec("hwfet*2")
    assert long.distance_m == pytest.approx(2 * cycle_from_spec("hwfet").distance_m, rel=1e-3)
    for bad in ("udds*x", "udds[0-5]", "udds*0"):
        with pytest.raises(ValueError):
            cycle_from_spec(bad)


def test_cli_effects_lists_the_library(capsys):
    assert main(["effects", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert {e["name"] for e in table} == set(EFFECTS)
    head = next(e for e in table if e["name"] == "headwind")
    assert head["params"][0] | {"unit": "m/s", "typical": 3.0} == head["params"][0]
    assert main(["effects", "--vehicle", "bolt"]) == 0
    out = capsys.readouterr().out
    assert "gearbox_loss" in out and "cranking_penalty" not in out


def test_cli_synth_then_diagnose(tmp_path, capsys):
    logs = tmp_path / "logs"
    assert main(["synth-logs", "--vehicle", "bolt", "--effect", "accessory_load:extra_w=400",
                 "--cycles", "udds[0:505]", "--ambient-c", "0,15,30", "--seed", "1",
                 "--out", str(logs)]) == 0
    out = tmp_path / "diag"
    assert main(["diagnose", "--vehicle", "bolt", "--logs", str(logs), "--out", str(out),
                 "--json", "--quiet"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["selected"][0] == "accessory_load"
    assert result["effects"][0]["params"]["extra_w"] == pytest.approx(400.0, rel=0.1)
    assert result["gap_after"] < 0.3 * result["gap_before"]
    assert (out / "report.md").is_file() and (out / "vehicle_fitted.yaml").is_file()
    # the fitted config is a vehicle evgym simulates, with the extra load in it
    fitted = vehicle_from_mapping(read_vehicle_mapping(out / "vehicle_fitted.yaml"))
    base = vehicle_from_mapping(_mapping())
    assert fitted.aux.accessory_w == pytest.approx(base.aux.accessory_w + 400.0, rel=0.1)
    assert main(["simulate", "--config", str(out / "vehicle_fitted.yaml"), "--cycle",
                 "udds", "--json"]) == 0


def test_cli_errors_name_the_problem(tmp_path, capsys):
    assert main(["synth-logs", "--vehicle", "bolt", "--effect", "hedwind", "--out",
                 str(tmp_path)]) == 2
    assert "did you mean 'headwind'" in capsys.readouterr().err
    assert main(["diagnose", "--vehicle", "bolt", "--logs", str(tmp_path / "none"),
                 "--out", str(tmp_path / "o")]) == 2
    assert "none" in capsys.readouterr().err
