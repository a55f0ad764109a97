"""The discrepancy workflow end to end: hide an effect in synthetic logs, find it.

Each test builds a model *without* the effect (the effect at its neutral value,
or the vehicle as configured for offset-type effects), makes synthetic logs from
the model *with* it at its typical magnitude (sensor noise, quantisation and
logging delays included) and runs the diagnosis, which never sees what was
hidden. The logs are short (the 505 s cold-start phase of UDDS, FTP-75 bag 1)
to keep the suite fast; a few effects need longer or other logs, said below.
"""

from __future__ import annotations

import numpy as np
import pytest

from evgym.discrepancy.diagnose import diagnose
from evgym.discrepancy.effects import EFFECTS, effect_names, get_effect, remove_effects
from evgym.discrepancy.synth import synth_logs
from evgym.vehicles.loader import read_vehicle_mapping, resolve_vehicle_path, vehicle_from_mapping

BAG1 = "udds[0:505]"
BEV_AMBIENTS = (-8.0, 5.0, 20.0, 32.0)
VOLT_AMBIENTS = (10.0, 22.0, 30.0)


def _mapping(vehicle: str) -> dict:
    return read_vehicle_mapping(resolve_vehicle_path(vehicle))


def _without(mapping: dict, names) -> dict:
    return remove_effects(mapping, vehicle_from_mapping(mapping), list(names))


def _run(vehicle, hidden_names, *, cycles=(BAG1,), ambients=BEV_AMBIENTS, seed=11,
         values=None):
    model = _without(_mapping(vehicle), hidden_names)
    hidden = {n: (values or {}).get(n, get_effect(n).typical()) for n in hidden_names}
    logs = synth_logs(model, hidden=hidden, cycles=cycles, ambients_c=ambients, seed=seed)
    return diagnose(model, logs), hidden


def _gap(diag, effect):
    sig = get_effect(effect).gap_signal
    if sig == "energy":
        return diag.gap_before, diag.gap_after
    if sig in diag.energy_gaps:
        return diag.energy_gaps[sig]
    return diag.signal_gap_before[sig], diag.signal_gap_after[sig]


BOLT = vehicle_from_mapping(_mapping("bolt"))
VOLT = vehicle_from_mapping(_mapping("volt"))
BEV_CASES = effect_names(BOLT)
VOLT_ONLY = [n for n in effect_names(VOLT) if n not in BEV_CASES]
# logs for the effects that bag 1 at four temperatures does not show well:
# capacity fade needs a large SOC swing (0.5 % SOC steps), so a long hard log
SPECIAL = {"capacity_fade": {"cycles": ("us06*4",), "ambients": (-8.0, 20.0, 32.0)},
           # the coolant's heat loss shows once the engine has run warm: all of UDDS
           "coolant_heat_loss": {"cycles": ("udds",), "ambients": VOLT_AMBIENTS},
           # the pump spike is ~5 kJ of battery energy per bag-1 log, against a noise
           # floor of ~1 kJ in a log's cumulative I x V: on bag 1 the held-out gap
           # shrank >= 70 % for 5 of 6 noise seeds (seed 11: 65 %), on all of UDDS
           # (more switches, signal ~ t, noise ~ sqrt(t)) for 6 of 6 (76-98 %)
           "aux_pump_switch_spike": {"cycles": ("udds",), "ambients": VOLT_AMBIENTS}}


def test_every_named_effect_of_the_issue_is_in_the_library():
    wanted = {"air_density_temp", "rolling_resistance_temp", "hvac_load", "accessory_load",
              "regen_cutoff", "rotating_mass", "headwind", "road_grade",
              "battery_resistance_growth", "capacity_fade", "machine_loss_scale",
              "gearbox_loss", "cold_start_penalty", "catalyst_heating_penalty",
              "cranking_penalty", "transient_fuel_penalty", "aux_pump_switch_spike",
              "coolant_heat_loss"}
    assert wanted <= set(EFFECTS)
    # every effect is covered by one of the parametrised cases below
    assert wanted <= set(BEV_CASES) | set(VOLT_ONLY)


def _check_named_and_fitted(diag, name, hidden):
    assert diag.selected, f"nothing named; ranking {[(e.name, e.score) for e in diag.ranking]}"
    first = diag.selected[0]
    assert first.name == name, [(e.name, e.score) for e in diag.selected]
    for key, value in hidden[name].items():
        assert first.params[key] == pytest.approx(value, rel=0.25), (key, first.params)
    before, after = _gap(diag, name)
    assert after <= 0.3 * before, (before, after)


CASES = [("bolt", n) for n in BEV_CASES] + [("volt", n) for n in VOLT_ONLY]


@pytest.mark.parametrize("vehicle,name", CASES, ids=[f"{v}-{n}" for v, n in CASES])
def test_hidden_effect_is_named_fitted_and_closes_the_gap(vehicle, name):
    kw = SPECIAL.get(name, {})
    default_ambients = BEV_AMBIENTS if vehicle == "bolt" else VOLT_AMBIENTS
    diag, hidden = _run(vehicle, [name], cycles=kw.get("cycles", (BAG1,)),
                        ambients=kw.get("ambients", default_ambients))
    _check_named_and_fitted(diag, name, hidden)


@pytest.mark.parametrize("vehicle,ambients", [("bolt", BEV_AMBIENTS), ("volt", VOLT_AMBIENTS)])
def test_noise_and_quantisation_only_names_nothing(vehicle, ambients):
    diag, _ = _run(vehicle, [], ambients=ambients, seed=5)
    assert diag.selected == [], [(e.name, e.score, e.params) for e in diag.selected]
    # the best candidate is below the threshold, not merely unrefined
    assert diag.ranking[0].score <= diag.threshold


def test_two_hidden_effects_are_both_named():
    diag, hidden = _run("bolt", ["headwind", "accessory_load"], seed=3)
    named = {e.name: e.params for e in diag.selected}
    assert set(hidden) <= set(named), named
    assert named["headwind"]["wind_mps"] == pytest.approx(3.0, rel=0.25)
    assert named["accessory_load"]["extra_w"] == pytest.approx(150.0, rel=0.25)
    assert diag.gap_after <= 0.3 * diag.gap_before


def test_bolt_example_air_density_and_hvac_across_temperatures(tmp_path):
    """bolt_bev_model_validated: the error drifts with ambient temperature until air
    density and HVAC load are in the model; both are named and the trend flattens."""
    from evgym.discrepancy.report import trend_slope, write_report

    ambients = (-8.0, -2.0, 5.0, 12.0, 20.0, 26.0, 32.0)
    diag, hidden = _run("bolt", ["air_density_temp", "hvac_load"], ambients=ambients, seed=2)
    named = {e.name: e.params for e in diag.selected}
    assert {"air_density_temp", "hvac_load"} <= set(named), named
    assert named["air_density_temp"]["exponent"] == pytest.approx(1.0, rel=0.25)
    assert named["hvac_load"]["heater_w_per_c"] == pytest.approx(170.0, rel=0.25)
    amb = np.array([d["ambient_c"] for d in diag.per_log])
    before = np.array([d["energy_error_before"]["energy"] for d in diag.per_log])
    after = np.array([d["energy_error_after"]["energy"] for d in diag.per_log])
    # before: a strong trend (heater in the cold); after: flat to within 5 % of it
    assert abs(trend_slope(amb, after)) < 0.05 * abs(trend_slope(amb, before))
    assert np.max(np.abs(after)) < 0.005
    report = write_report(diag, tmp_path)
    text = report.read_text()
    assert "residual_driver.png" in text and (tmp_path / "residual_driver.png").stat().st_size
    assert "air_density_temp" in text and "hvac_load" in text


def test_thesis_example_volt_penalties_named_and_udds_fuel_gap_closes():
    """volt_gen2_energy_thesis: a model without catalyst-heating, cold-start and
    cranking penalties under-predicts UDDS fuel; adding them closes the gap."""
    names = ["catalyst_heating_penalty", "cold_start_penalty", "cranking_penalty"]
    diag, hidden = _run("volt", names, cycles=("udds",), ambients=(-7.0, 10.0, 22.0, 30.0),
                        seed=4)
    named = {e.name: e.params for e in diag.selected}
    assert set(names) <= set(named), named
    for n in names:
        assert named[n]["scale"] == pytest.approx(1.0, rel=0.25)
    udds22 = next(d for d in diag.per_log if abs(d["ambient_c"] - 22.0) < 0.5)
    fuel_before = udds22["energy_error_before"]["fuel"]
    fuel_after = udds22["energy_error_after"]["fuel"]
    assert fuel_before < -0.02  # without the penalties the model burns too little
    assert abs(fuel_after) < 0.02
    fuel_gap_before, fuel_gap_after = diag.energy_gaps["fuel"]
    assert fuel_gap_after < 0.3 * fuel_gap_before


def test_confusable_effects_are_told_apart_or_reported_ambiguous():
    """HVAC load and rolling resistance both grow in the cold; their signatures over
    speed and power differ (a load vs a force), so hiding one does not name the other."""
    diag, _ = _run("bolt", ["rolling_resistance_temp"], ambients=(-8.0, 0.0, 10.0, 20.0),
                   seed=9)
    first = diag.selected[0]
    assert first.name == "rolling_resistance_temp"
    assert "hvac_load" not in diag.selected_names or "hvac_load" in first.ambiguous_with


def test_diagnose_rejects_bad_requests():
    model = _mapping("bolt")
    logs = synth_logs(model, cycles=(BAG1,), ambients_c=(20.0,), exact=True)
    with pytest.raises(ValueError, match="does not apply"):
        diagnose(model, logs, effects=["cranking_penalty"])
    with pytest.raises(ValueError, match="unknown effect"):
        diagnose(model, logs, effects=["headwnd"])
    with pytest.raises(ValueError, match="at least one log"):
        diagnose(model, [])
    with pytest.raises(ValueError, match="holdout"):
        diagnose(model, logs, holdout="nope")
