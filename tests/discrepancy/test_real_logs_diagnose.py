"""The discrepancy workflow on the real BMW i3 excerpts (tests/data/real_logs).

The full-set runs (all 29 trips) are documented commands with their measured
output in docs/discrepancy.md; these tests check the same three cases on the two
short excerpts: the heater found without the climate columns, the nominal model's
report on trips not used in the fit, and a discrepancy no library effect explains.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from evgym.cli import main
from evgym.commands.synth_logs import vehicle_mapping
from evgym.discrepancy.diagnose import diagnose
from evgym.discrepancy.effects import remove_effects
from evgym.discrepancy.log_formats import convert_file, load_foreign_logs, load_log_format
from evgym.physics.auxiliaries import hvac_power_w
from evgym.vehicles.loader import vehicle_from_mapping

DATA = Path(__file__).resolve().parents[1] / "data" / "real_logs"
SUMMER = DATA / "bmw_i3_TripA03_excerpt.csv"
WINTER = DATA / "bmw_i3_TripB02_excerpt.csv"
CLIMATE = ["Heating Power CAN [kW]", "AirCon Power [kW]"]


def _i3(without=()):
    mapping, _ = vehicle_mapping("bmw_i3", None)
    if without:
        mapping = remove_effects(mapping, vehicle_from_mapping(mapping), list(without))
    return mapping


def test_no_climate_format_leaves_the_climate_out_and_says_so():
    """The derived format (extends bmw-i3-dataport, hvac_power: null) reads the same
    trips without hvac_w, and lists every climate column it drops."""
    fmt = load_log_format("bmw-i3-dataport-no-climate")
    assert "hvac_power" not in fmt.signals and "speed" in fmt.signals
    conv = convert_file(WINTER, fmt)
    assert "hvac_w" not in conv.columns
    assert set(CLIMATE) <= set(conv.dropped)
    full = convert_file(WINTER, "bmw-i3-dataport")
    for col in ("time_s", "speed_kph", "batt_current_a", "batt_voltage_v", "ambient_c"):
        assert conv.columns[col] == full.columns[col]


def test_heater_fitted_without_climate_columns_matches_the_logged_heater():
    """Winter excerpt read without its climate columns, the i3 without hvac_load: the
    hvac_load fit (steady heater and warm-up from the logged cabin temperature at the
    log's start) recovers the logged mean heater power within 25 %."""
    logs = load_foreign_logs([WINTER], "bmw-i3-dataport-no-climate")
    logged = load_foreign_logs([WINTER], "bmw-i3-dataport")[0]
    diag = diagnose(_i3(["hvac_load"]), logs, effects=["hvac_load"], holdout="none")
    assert diag.selected_names == ["hvac_load"]
    p = diag.selected[0].params
    veh = vehicle_from_mapping(diag.mapping_after)
    assert veh.aux.cabin_heat_capacity_j_per_k == p["warmup_j_per_k"]
    grid = logs[0].on_grid(1.0)
    steps = np.arange(grid.n_steps, dtype=float)
    heating = hvac_power_w(veh.aux, grid.ambient_c, steps, 1.0, grid.initial["cabin_c"])
    heater_logged = float(np.mean(logged.values["hvac_w"]))
    assert abs(float(np.mean(heating)) / heater_logged - 1.0) < 0.25
    # the A/C slope has no say at 7 degC: it is not fitted (and not counted by the BIC)
    assert p["ac_w_per_c"] == 0.0
    assert diag.gap_after < 0.3 * diag.gap_before


def test_nominal_report_names_fitted_values_and_the_held_out_gap(tmp_path, capsys):
    """The nominal i3 on both excerpts, the winter one held out: JSON and report give
    the named effects with their values and the gap on the held-out trip alone."""
    out = tmp_path / "nominal"
    assert main(["diagnose", "--vehicle", "bmw_i3", "--log-format", "bmw-i3-dataport",
                 "--logs", str(DATA), "--holdout", "bmw_i3_TripB02_excerpt", "--out",
                 str(out), "--json", "--quiet"]) == 0
    res = json.loads(capsys.readouterr().out)
    held = [d for d in res["logs"] if d["held_out"]]
    assert [d["name"] for d in held] == ["bmw_i3_TripB02_excerpt"]
    assert res["gap_before"] == pytest.approx(abs(held[0]["energy_error_before"]["energy"]))
    assert res["gap_after"] == pytest.approx(abs(held[0]["energy_error_after"]["energy"]))
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "## Residual left" in report
    for e in res["effects"]:
        if e["name"] in res["selected"]:
            for k in e["params"]:
                assert k in report
    assert res["unexplained"]["material"] == (res["gap_after"] > 0.02)
    # every named effect is checked on the held-out trip; one whose gap grows there is
    # not confirmed and the verdict does not count it as an explanation
    for e in res["effects"][:len(res["selected"])]:
        chk = e["held_out_check"]
        assert chk["confirmed"] == (chk["after"] < chk["before"])
        if e["name"] in res["unexplained"]["confirmed"]:
            assert chk["confirmed"]
    if res["selected"] and not res["unexplained"]["confirmed"]:
        assert res["unexplained"]["verdict"].startswith("unexplained")


def _with_hills(path: Path, out: Path, amp_m: float = 5.0, period_m: float = 500.0) -> Path:
    """The export with a rolling hill added to its elevation (sine over distance): the
    logged power saw no such hills, so the model's climbing and regeneration are a
    discrepancy that no constant grade offset (or any library effect) expresses."""
    lines = path.read_bytes().decode("cp1252").split("\n")
    head = lines[0].split(";")
    it, iv, ie = (head.index(c) for c in ("Time [s]", "Velocity [km/h]", "Elevation [m]"))
    rows = [line.split(";") for line in lines[1:] if line]
    t = np.array([float(r[it]) for r in rows])
    v = np.array([float(r[iv]) for r in rows]) / 3.6
    d = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    for r, di in zip(rows, d, strict=True):
        r[ie] = f"{float(r[ie]) + amp_m * np.sin(2 * np.pi * di / period_m):.2f}"
    out.write_bytes(("\n".join([lines[0]] + [";".join(r) for r in rows]) + "\n")
                    .encode("cp1252"))
    return out


def test_hills_no_effect_explains_are_an_unexplained_residual_located_by_grade(tmp_path,
                                                                               capsys):
    paths = [_with_hills(p, tmp_path / p.name) for p in (SUMMER, WINTER)]
    out = tmp_path / "hills"
    assert main(["diagnose", "--vehicle", "bmw_i3", "--log-format", "bmw-i3-dataport",
                 "--logs", ",".join(map(str, paths)), "--out", str(out), "--json",
                 "--quiet"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["selected"] == []
    u = res["unexplained"]
    assert u["material"] and u["verdict"].startswith("unexplained")
    grade = {r["bin"]: r for r in u["bins"]["grade"]}
    # downhill the model regenerates what the car (on its real, flatter road) drew:
    # measured - model > 0; uphill the model climbs: < 0
    assert grade["downhill < -4 %"]["mean_after_w"] > 2000.0
    assert grade["uphill > +4 %"]["mean_after_w"] < -1000.0
    assert {"speed_mps", "grade", "ambient_c"} <= set(u["bins"])
    assert u["windows"] and u["windows"][0]["log"] in {p.stem for p in paths}
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "**Unexplained: no library effect explains it.**" in report
    assert "| grade | downhill < -4 % |" in report
