"""Tests for the ``evgym`` command line, run in-process through ``main(argv)``."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from evgym.cli import main
from evgym.config import configs_dir

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SUMMARY_KEYS = {
    "vehicle", "cycle", "distance_km", "duration_s", "battery_energy_wh", "wh_per_km",
    "initial_soc", "final_soc", "shifts", "unmet_energy_wh", "energy_audit_error",
    "breakdown", "agent",
}
VOLT_SUMMARY_KEYS = {
    "vehicle", "cycle", "agent", "mode", "cold_start", "ambient_c", "distance_km",
    "duration_s", "fuel_g", "fuel_mj", "mode_time_s", "mode_switches", "engine_starts",
    "penalties_g", "catalyst_lightoff_s", "soc_corrected_fuel_g", "soc_correction",
    "battery_energy_wh", "wh_per_km", "initial_soc", "final_soc", "energy_audit_error",
    "breakdown", "unmet_energy_wh",
}
VOLT_BREAKDOWN_KEYS = {
    "fuel_energy", "cells_net", "engine_loss", "mga_loss", "mgb_loss", "inverter_loss",
    "final_drive_loss", "aux_pump", "accessories", "hvac", "friction_braking", "road_rolling",
    "road_aero", "battery_loss", "regenerated",
}
RANGE_KEYS = {"udds_wh_per_km", "hwfet_wh_per_km", "combined_wh_per_km", "range_km",
              "adjusted_wh_per_km", "nominal_energy_kwh", "vehicle", "agent"}
# bolt_bev_model_validated: "The model predicts ... a total range of 380 km".
PAPER_RANGE_KM = 380.0


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def run_json(capsys, *argv):
    rc, out, err = run(capsys, *argv, "--json")
    assert rc == 0, err
    return json.loads(out), err  # the whole of stdout is one JSON object


@pytest.fixture
def short_cycle(tmp_path):
    """A 60 s user cycle (evgym CSV format): accelerate, cruise, stop."""
    path = tmp_path / "short.csv"
    speeds = [min(t * 2.0, 50.0) if t < 45 else max(50.0 - (t - 45) * 4.0, 0.0)
              for t in range(61)]
    path.write_text("time_s,speed_kph\n" + "".join(f"{t},{v}\n" for t, v in enumerate(speeds)))
    return path


# --------------------------------------------------------------------------- import


def test_import_is_light():
    """evgym.cli adds only standard-library modules to what ``import evgym`` loads
    (and evgym.commands, the commands' shared helpers, and evgym.tables, the text
    tables, which import nothing else)."""
    code = ("import sys, evgym; before = set(sys.modules); import evgym.cli; "
            "new = sorted(m for m in set(sys.modules) - before "
            "if m.split('.')[0] in ('evgym', 'agents', 'matplotlib', 'numpy', 'scipy')); "
            "assert new == ['evgym.cli', 'evgym.commands', 'evgym.tables'], new; "
            "assert 'matplotlib' not in sys.modules, 'matplotlib imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_agent_choices_match_controllers():
    from evgym.commands.vehicle_args import VOLT_AGENTS, agent_names, volt_controller
    from evgym.controllers.bev import CONTROLLERS

    assert set(agent_names()) == set(CONTROLLERS)
    from evgym.controllers.volt import volt_supervisor

    assert [volt_controller(a) for a in VOLT_AGENTS] == [volt_supervisor]


def test_help_returns_zero(capsys):
    rc, out, _ = run(capsys, "--help")
    assert rc == 0
    for command in ("simulate", "range", "cycles", "benchmark"):
        assert command in out


# --------------------------------------------------------------------------- simulate


def test_simulate_json_bolt_udds(capsys):
    s, err = run_json(capsys, "simulate", "--vehicle", "bolt", "--cycle", "udds")
    assert SUMMARY_KEYS <= set(s)
    assert s["vehicle"] == "bolt" and s["cycle"] == "udds" and s["agent"] == "max-regen"
    assert s["distance_km"] == pytest.approx(11.99, rel=0.01)
    assert 80.0 < s["wh_per_km"] < 250.0
    assert abs(s["energy_audit_error"]) < 0.005
    assert s["final_soc"] < s["initial_soc"] == pytest.approx(0.9)
    assert s["shifts"] == 0
    assert s["unmet_energy_wh"] == pytest.approx(0.0, abs=1.0)
    assert {"road_rolling", "road_aero", "machine_loss", "regenerated"} <= set(s["breakdown"])
    assert err == ""  # nothing but the JSON, and no progress noise without --plot


def test_simulate_table(capsys):
    rc, out, _ = run(capsys, "simulate", "--vehicle", "bolt", "--cycle", "udds")
    assert rc == 0
    for label in ("distance", "Wh/km", "SOC", "shifts", "unmet energy", "energy audit error",
                  "energy breakdown", "aerodynamic drag", "% of battery"):
        assert label in out


def test_simulate_user_cycle_options_and_default_agent(capsys, short_cycle):
    s, _ = run_json(capsys, "simulate", "--vehicle", "bolt2", "--cycle", str(short_cycle),
                    "--init-soc", "0.5", "--ambient-c", "-5")
    assert s["agent"] == "best-gear"  # multi-speed default
    assert s["cycle"] == "short"
    assert s["initial_soc"] == pytest.approx(0.5)
    assert s["battery_energy_wh"] > 0


def test_simulate_config_path(capsys, short_cycle):
    yaml_path = configs_dir() / "vehicles" / "bolt.yaml"
    s, _ = run_json(capsys, "simulate", "--config", str(yaml_path), "--cycle", str(short_cycle),
                    "--agent", "best-gear")
    assert s["vehicle"] == "bolt" and s["agent"] == "best-gear"


def test_simulate_plot_writes_png(capsys, tmp_path, short_cycle):
    png = tmp_path / "run.png"
    rc, out, err = run(capsys, "simulate", "--vehicle", "bolt2", "--cycle", str(short_cycle),
                       "--plot", str(png), "--json")
    assert rc == 0
    json.loads(out)  # progress went to stderr, not into the JSON
    assert str(png) in err
    data = png.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 10_000


# --------------------------------------------------------------------------- simulate: volt


@pytest.fixture(scope="module")
def volt_udds_cs():
    """Default Volt run (CS, cold start, 22 degC), one JSON summary for several checks."""
    import io
    from contextlib import redirect_stdout

    buf = io.StringIO()
    with redirect_stdout(buf):
        rc = main(["simulate", "--vehicle", "volt", "--cycle", "udds", "--json"])
    assert rc == 0
    return json.loads(buf.getvalue())


def test_simulate_volt_json_schema(volt_udds_cs):
    s = volt_udds_cs
    assert VOLT_SUMMARY_KEYS <= set(s)
    assert s["vehicle"] == "volt_gen2" and s["cycle"] == "udds" and s["agent"] == "rule-based"
    assert s["mode"] == "cs" and s["cold_start"] is True and s["ambient_c"] == 22.0
    assert s["initial_soc"] == pytest.approx(0.17)
    assert s["distance_km"] == pytest.approx(11.99, rel=0.01)
    for key in ("fuel_g", "fuel_mj", "soc_corrected_fuel_g", "battery_energy_wh",
                "wh_per_km", "final_soc", "energy_audit_error"):
        assert isinstance(s[key], float), key
    assert isinstance(s["mode_switches"], int) and isinstance(s["engine_starts"], int)
    assert 200.0 < s["fuel_g"] < 600.0 and s["engine_starts"] >= 1
    assert list(s["mode_time_s"]) == ["EV1", "EV2", "LER", "FER", "HER"]
    assert sum(s["mode_time_s"].values()) == pytest.approx(s["duration_s"])
    assert set(s["penalties_g"]) == {"catalyst", "cold_start", "cranking", "transient"}
    assert all(v >= 0.0 for v in s["penalties_g"].values())
    assert s["penalties_g"]["cold_start"] > 0.0 and s["penalties_g"]["catalyst"] > 0.0
    assert isinstance(s["catalyst_lightoff_s"], float) and s["catalyst_lightoff_s"] > 0.0
    corr = s["soc_correction"]
    assert "J1711" in corr["method"]
    assert {"engine_to_battery_efficiency", "delta_soc", "battery_energy_delta_wh",
            "fuel_equivalent_g"} <= set(corr)
    assert s["soc_corrected_fuel_g"] == pytest.approx(s["fuel_g"] + corr["fuel_equivalent_g"])
    assert VOLT_BREAKDOWN_KEYS <= set(s["breakdown"])
    assert abs(s["energy_audit_error"]) < 0.005


def test_simulate_volt_cd_warm_options(capsys, short_cycle):
    s, err = run_json(capsys, "simulate", "--vehicle", "volt", "--cycle", str(short_cycle),
                      "--mode", "cd", "--warm-start", "--ambient-c", "-5")
    assert err == ""
    assert s["mode"] == "cd" and s["cold_start"] is False and s["ambient_c"] == -5.0
    assert s["initial_soc"] == pytest.approx(0.9)
    assert s["fuel_g"] == 0.0 and s["engine_starts"] == 0
    assert s["catalyst_lightoff_s"] is None  # JSON null: the engine never ran
    assert s["mode_time_s"]["LER"] == 0.0


def test_simulate_takes_the_cycles_ambient_and_resamples_with_dt(capsys, tmp_path):
    from evgym.controllers.bev import max_regen
    from evgym.cycles import load_cycle
    from evgym.simulate import simulate_bev
    from evgym.vehicles.loader import load_vehicle

    path = tmp_path / "cold_trace.csv"
    # unevenly sampled (0.5 s, then 1 s steps), with an ambient_c column of -10 degC
    rows = [(0.0, 0.0), (0.5, 4.0), (1.0, 8.0)] + [(float(t), min(8.0 + 4 * (t - 1), 40.0))
                                                   for t in range(2, 40)] + [(40.0, 0.0)]
    path.write_text("time_s,speed_kph,ambient_c\n" + "".join(f"{t},{v},-10\n" for t, v in rows))
    rc, _, err = run(capsys, "simulate", "--vehicle", "volt", "--cycle", str(path))
    assert rc == 2 and "cold_trace.csv" in err and "not uniformly sampled" in err
    assert "--dt" in err
    s, _ = run_json(capsys, "simulate", "--vehicle", "volt", "--cycle", str(path), "--dt", "0.5")
    assert s["ambient_c"] == -10.0 and s["duration_s"] == pytest.approx(40.0)
    s, _ = run_json(capsys, "simulate", "--vehicle", "volt", "--cycle", str(path), "--dt", "1",
                    "--ambient-c", "5")
    assert s["ambient_c"] == 5.0  # the flag overrides the column
    # a BEV's battery starts soaked at the cycle's ambient, as the Volt's does
    sim = simulate_bev(load_vehicle("bolt"), load_cycle(path, dt_s=1.0), max_regen)
    assert sim.trace["batt_temp_c"][0, 0] == pytest.approx(-10.0, abs=0.05)


def test_simulate_bev_caption_counts_unmet_demand(capsys):
    # a cold start at low SOC: the battery's power limit leaves demand unmet
    rc, out, _ = run(capsys, "simulate", "--vehicle", "bolt", "--cycle", "us06", "--init-soc",
                     "0.07", "--ambient-c=-30")
    s, _ = run_json(capsys, "simulate", "--vehicle", "bolt", "--cycle", "us06", "--init-soc",
                    "0.07", "--ambient-c=-30")
    assert rc == 0 and s["unmet_energy_wh"] > 1.0
    assert f"add up to it plus the {s['unmet_energy_wh']:.1f} Wh of unmet demand" in out
    assert abs(s["energy_audit_error"]) < 1e-9


def test_simulate_volt_init_soc_and_cold_start(capsys, short_cycle):
    s, _ = run_json(capsys, "simulate", "--vehicle", "volt", "--cycle", str(short_cycle),
                    "--init-soc", "0.3", "--cold-start", "--agent", "rule-based")
    assert s["initial_soc"] == pytest.approx(0.3) and s["mode"] == "cs"
    assert s["cold_start"] is True


def test_simulate_volt_table(capsys, short_cycle):
    rc, out, _ = run(capsys, "simulate", "--vehicle", "volt", "--cycle", str(short_cycle),
                     "--init-soc", "0.155")
    assert rc == 0
    for label in ("fuel", "SOC-corrected fuel", "engine", "catalyst light-off",
                  "mode switches", "mode time", "fuel penalties", "energy audit error",
                  "energy flow", "sources", "sinks", "engine loss", "% of inputs"):
        assert label in out, label


def test_simulate_volt_plot_writes_png(capsys, tmp_path, short_cycle):
    png = tmp_path / "volt.png"
    rc, out, err = run(capsys, "simulate", "--vehicle", "volt", "--cycle", str(short_cycle),
                       "--init-soc", "0.155", "--plot", str(png), "--json")
    assert rc == 0
    json.loads(out)
    assert str(png) in err
    data = png.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 10_000


# --------------------------------------------------------------------------- errors


def test_bad_cycle_file_names_the_file(capsys, tmp_path):
    bad = tmp_path / "bad_trace.csv"
    bad.write_text("time_s,velocity\n0,0\n1,1\n")
    rc, out, err = run(capsys, "simulate", "--vehicle", "bolt", "--cycle", str(bad))
    assert rc == 2
    assert out == ""
    assert err.startswith("evgym: error: ")
    assert "bad_trace.csv" in err and "Traceback" not in err


def test_missing_cycle_file(capsys, tmp_path):
    rc, _, err = run(capsys, "simulate", "--vehicle", "bolt", "--cycle",
                     str(tmp_path / "nope.csv"))
    assert rc == 2 and "nope.csv" in err and "udds" in err  # lists the bundled cycles


def test_unknown_vehicle_hint(capsys):
    rc, out, err = run(capsys, "simulate", "--vehicle", "bolx", "--cycle", "udds")
    assert rc == 2 and out == ""
    assert err.startswith("evgym: error: ") and "did you mean 'bolt'" in err


def test_bad_config_key_names_file_and_key(capsys, tmp_path):
    cfg = tmp_path / "my_bev.yaml"
    cfg.write_text("extends: bolt\nname: mine\nroad:\n  mass_kgg: 1700\n")
    rc, _, err = run(capsys, "range", "--config", str(cfg))
    assert rc == 2
    assert "my_bev.yaml" in err and "mass_kgg" in err and "mass_kg" in err


@pytest.mark.parametrize("argv", [
    ["simulate", "--vehicle", "bolt", "--cycle", "udds", "--init-soc", "90"],
    # at or below soc_min the battery cannot discharge (the envs refuse it too)
    ["simulate", "--vehicle", "bolt", "--cycle", "udds", "--init-soc", "0"],
    ["simulate", "--vehicle", "volt", "--cycle", "udds", "--init-soc", "0.1"],
    ["simulate", "--vehicle", "bolt", "--cycle", "udds", "--ambient-c", "300"],
    # one ambient range (the envs' -40..55 degC) for every command
    ["simulate", "--vehicle", "bolt", "--cycle", "udds", "--ambient-c=-50"],
    ["evaluate", "--vehicle", "bolt", "--agents", "max-regen", "--cycles", "udds",
     "--ambient-c=-50"],
    ["platoon", "--vehicles", "bolt", "--cycle", "udds", "--ambient-c=-50"],
    ["simulate", "--vehicle", "bolt", "--cycle", "udds", "--agent", "greedy"],
    ["simulate", "--vehicle", "bolt", "--config", "x.yaml", "--cycle", "udds"],
    ["simulate", "--cycle", "udds"],
    ["simulate", "--vehicle", "bolt", "--cycle", "udds", "--plot", "run.txt"],
    ["simulate", "--vehicle", "bolt", "--cycle", "udds", "--mode", "cd"],
    ["simulate", "--vehicle", "bolt", "--cycle", "udds", "--warm-start"],
    ["simulate", "--vehicle", "volt", "--cycle", "udds", "--agent", "best-gear"],
    ["simulate", "--vehicle", "volt", "--cycle", "udds", "--mode", "blended"],
    ["simulate", "--vehicle", "volt", "--cycle", "udds", "--cold-start", "--warm-start"],
    ["range", "--vehicle", "volt"],
    # one vehicle twice (two aliases): every table would hold it twice
    ["benchmark", "--skip-agents", "--vehicle", "bolt2", "--vehicle", "bolt_2speed"],
    ["range"],
    [],
])
def test_usage_errors_exit_2(capsys, argv):
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == ""
    assert "evgym" in err and "error" in err and "Traceback" not in err


# --------------------------------------------------------------------------- range, cycles


def test_range_bolt_json_schema(capsys):
    r, _ = run_json(capsys, "range", "--vehicle", "bolt")
    assert RANGE_KEYS <= set(r)
    assert r["combined_wh_per_km"] == pytest.approx(
        0.55 * r["udds_wh_per_km"] + 0.45 * r["hwfet_wh_per_km"])
    assert r["range_km"] == pytest.approx(
        r["nominal_energy_kwh"] * 1000.0 / (r["combined_wh_per_km"] / 0.7))


def test_range_bolt_matches_paper(capsys):
    # issue 2: the paper's model gives 380 km; evgym's Bolt must be within 2 %
    r, _ = run_json(capsys, "range", "--vehicle", "bolt")
    assert r["range_km"] == pytest.approx(PAPER_RANGE_KM, rel=0.02)


def test_range_table(capsys):
    rc, out, _ = run(capsys, "range", "--vehicle", "bolt")
    assert rc == 0 and "EPA range" in out and "km" in out and "UDDS" in out


def test_cycles(capsys):
    rc, out, _ = run(capsys, "cycles")
    assert rc == 0
    names = ("udds", "hwfet", "us06", "wltc3b")
    for name in names:
        assert name in out
    assert len(out.strip().splitlines()) == 2 + len(names)  # header, rule, one row each
    data, _ = run_json(capsys, "cycles")
    assert [c["name"] for c in data["cycles"]] == list(names)
    assert {"duration_s", "distance_km", "max_speed_kph"} <= set(data["cycles"][0])


# --------------------------------------------------------------------------- benchmark


def test_benchmark_full_json(capsys, tmp_path):
    out_dir = tmp_path / "report"
    data, err = run_json(capsys, "benchmark", "--out", str(out_dir), "--skip-agents")
    assert "simulating" in err  # progress on stderr only
    assert data["agents"] == []  # --skip-agents: physics rows only
    runs = data["runs"]
    bev = [r for r in runs if r["vehicle"] != "volt_gen2"]
    volt = [r for r in runs if r["vehicle"] == "volt_gen2"]
    assert len(bev) == 2 * 4
    # Volt: CS warm and CS cold on each cycle, CD on UDDS
    assert len(volt) == 2 * 4 + 1
    assert {(r["cycle"], r["run"]) for r in volt} == (
        {(c, k) for c in ("udds", "hwfet", "us06", "wltc3b") for k in ("CS warm", "CS cold")}
        | {("udds", "CD cold")})
    assert all(r["mode"] == ("cd" if r["run"] == "CD cold" else "cs") for r in volt)
    assert all(r["cold_start"] == r["run"].endswith("cold") for r in volt)
    assert {(r["vehicle"], r["cycle"]) for r in runs} >= {("bolt", "udds"),
                                                           ("bolt_2speed", "wltc3b")}
    assert all(abs(r["energy_audit_error"]) < 0.005 for r in runs)
    assert [r["vehicle"] for r in data["range"]] == ["bolt", "bolt_2speed"]
    md = (out_dir / "report.md").read_text()
    assert "| bolt | max-regen | udds |" in md and "range km" in md
    assert "| volt_gen2 | rule-based | udds | CS cold |" in md
    assert "SOC-corr. g" in md and "light-off s" in md
    pngs = sorted(p.name for p in out_dir.glob("*.png"))
    assert pngs == ["bolt.png", "bolt_2speed.png", "volt_gen2.png"]
    for name in pngs:
        assert f"({name})" in md
        assert (out_dir / name).read_bytes().startswith(PNG_MAGIC)




def test_benchmark_agents_against_dp(capsys, tmp_path):
    """The agents section: every benchmark agent (and the bundled policies) of each
    vehicle on the held-out cycles, gap to the DP optimum of the same cycle."""
    from evgym.commands.benchmark import BENCHMARK_AGENTS, pretrained_agents

    out_dir = tmp_path / "agents"
    data, err = run_json(capsys, "benchmark", "--out", str(out_dir), "--vehicle", "bolt2",
                         "--vehicle", "volt", "--cycle", "hwfet", "--cycle", "wltc3b")
    assert "dp on hwfet" in err
    rows = data["agents"]
    for vehicle in ("bolt2", "volt"):
        expected = [*BENCHMARK_AGENTS[vehicle], *pretrained_agents(vehicle)[0]]
        got = [r for r in rows if r["vehicle"] == vehicle]
        # agents run on the held-out cycles only: wltc3b trains the bundled policies
        assert [(r["agent"], r["cycle"]) for r in got] == [(a, "hwfet") for a in expected]
        dp = next(r for r in got if r["agent"] == "dp")
        assert dp["gap_to_dp"] == 0.0
        for r in got:  # the DP is the lowest-cost agent
            assert r["completed"], r["agent"]
            assert r["cost"] == pytest.approx(dp["cost"] * (1.0 + r["gap_to_dp"]))
            # Volt under J1711: only among agents that end at or below the DP's SOC.
            # J1711 credits stored charge at a higher rate than the DP's own marginal
            # value of SOC (docs/dp.md, "the J1711 correction can be gamed"), so an
            # agent ending above it can come out below the DP there (ECMS on HWFET:
            # SOC 0.171, -0.08 %); at the DP's price of SOC it cannot (checked below)
            if vehicle != "volt" or r["final_soc"] <= dp["final_soc"] + 1e-9:
                assert r["gap_to_dp"] >= 0.0, (vehicle, r["agent"])
        if vehicle == "volt":  # the DP's marginal value of SOC prices the SOC change too
            assert 1000.0 < dp["dp_costate_g_per_soc"] < 10000.0
            assert dp["gap_to_dp_at_costate"] == 0.0
            for r in got:  # at its own price of SOC the DP is the lowest
                assert r["gap_to_dp_at_costate"] >= 0.0, r["agent"]
    assert "ppo" in pretrained_agents("bolt2")[0]  # the bundled two-speed policy runs
    md = (out_dir / "report.md").read_text()
    assert "## Agents against the DP optimum: volt" in md
    assert "| dp | hwfet | cs |" in md and "gap to DP %" in md
    assert "agents/soc_volt_cs.png" in md
    assert (out_dir / "agents" / "soc_volt_cs.png").read_bytes().startswith(PNG_MAGIC)


def test_benchmark_rejects_own_trace(capsys, tmp_path):
    rc, _, err = run(capsys, "benchmark", "--out", str(tmp_path / "r"), "--cycle",
                     str(tmp_path / "mine.csv"))
    assert rc == 2 and "bundled cycles only" in err and "evgym evaluate" in err


def test_benchmark_table_subset(capsys, tmp_path):
    rc, out, _ = run(capsys, "benchmark", "--out", str(tmp_path / "r"),
                     "--vehicle", "bolt", "--cycle", "udds")
    assert rc == 0
    assert "Wh/km" in out and "audit error" in out and "range km" in out
    assert "Agents against the DP optimum" in out and "max-regen" in out
    assert (tmp_path / "r" / "report.md").is_file()


def test_benchmark_rerun_replaces_its_own_report_only(capsys, tmp_path):
    out = tmp_path / "r"
    base = ("benchmark", "--out", str(out), "--cycle", "udds", "--skip-agents")
    assert run(capsys, *base, "--vehicle", "bolt")[0] == 0
    assert (out / "bolt.png").is_file()
    (out / "notes.txt").write_text("mine")
    (out / "mine.png").write_text("not linked by the report")
    assert run(capsys, *base, "--vehicle", "bolt2")[0] == 0
    # the earlier run's plot is gone, the user's files stay, the report says what ran
    assert not (out / "bolt.png").exists() and (out / "bolt_2speed.png").is_file()
    assert (out / "notes.txt").is_file() and (out / "mine.png").is_file()
    md = (out / "report.md").read_text()
    assert ("Generated by `evgym benchmark --vehicle bolt2 --cycle udds --skip-agents`"
            in md)
    assert "over each cycle run (udds)" in md


def test_benchmark_volt_subset(capsys, tmp_path):
    data, _ = run_json(capsys, "benchmark", "--out", str(tmp_path / "v"),
                       "--vehicle", "volt", "--cycle", "hwfet", "--skip-agents")
    assert [(r["cycle"], r["run"]) for r in data["runs"]] == [("hwfet", "CS warm"),
                                                              ("hwfet", "CS cold")]
    assert data["range"] == []  # no EPA BEV range for the PHEV
    warm, cold = data["runs"]
    assert cold["fuel_g"] > warm["fuel_g"]
    assert warm["penalties_g"]["cold_start"] == 0.0 < cold["penalties_g"]["cold_start"]
    md = (tmp_path / "v" / "report.md").read_text()
    assert "Volt PHEV" in md and "EPA two-cycle range" not in md


def test_range_sensitivity_script_matches_evgym_range(capsys):
    """benchmarks/bolt_range_sensitivity.py's stock row is `evgym range`'s number."""
    import importlib.util
    from pathlib import Path

    import numpy as np

    from evgym.cycles import load_cycle
    from evgym.vehicles.loader import load_vehicle

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bolt_range_sensitivity.py"
    spec = importlib.util.spec_from_file_location("bolt_range_sensitivity", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    stock = script.epa_range_km(load_vehicle("bolt"),
                                {n: load_cycle(n) for n in script.WEIGHTS})
    r, _ = run_json(capsys, "range", "--vehicle", "bolt")
    assert stock["range_km"] == pytest.approx(r["range_km"], rel=1e-12)
    # its inverter variants start from the bundled coefficients
    derived = script.inverter_keys()
    inv = load_vehicle("bolt").inverter
    assert inv.linear_loss_w_per_a == pytest.approx(
        derived["inverter.linear_loss_w_per_a"], abs=0.05)
    smooth = script.smooth_cycle(load_cycle("udds"))
    assert smooth.dt_s == pytest.approx(0.1)
    assert smooth.distance_km == pytest.approx(load_cycle("udds").distance_km, rel=2e-3)
    assert np.all(smooth.speed_mps >= 0.0)
