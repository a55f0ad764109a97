"""``evaluate`` over several training seeds of a learned agent: the glob of policies,
the IQM of the gap to DP per cycle with its stratified-bootstrap interval."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from evgym.agents import harness
from evgym.cli import main
from evgym.stats import iqm, stratified_bootstrap_ci

BOLT2_PPO = Path(__file__).resolve().parents[1] / "agents" / "pretrained" / "bolt2-ppo"


def _row(agent, cycle, gap, cost=1.0, completed=True):
    return {"agent": agent, "cycle": cycle, "gap_to_dp": gap, "cost": cost,
            "cost_metric": "battery_kwh", "completed": completed}


def test_expand_seed_groups_natural_order_and_no_match(tmp_path):
    for s in (10, 2, 1):
        (tmp_path / f"run-s{s}").mkdir()
    specs, groups = harness.expand_seed_groups(["dp", f"ppo:{tmp_path}/run-s*"])
    members = [f"ppo:{tmp_path}/run-s{s}" for s in (1, 2, 10)]
    assert specs == ["dp"] + members
    assert groups == {f"ppo:{tmp_path}/run-s*": members}
    with pytest.raises(ValueError, match="matches no file or folder"):
        harness.expand_seed_groups([f"ppo:{tmp_path}/nothing-*"])


def test_seed_intervals_per_cycle_and_over_all_cycles():
    members = [f"ppo:s{i}" for i in range(5)]
    gaps = {"udds": [0.10, 0.02, 0.05, 0.50, 0.04], "hwfet": [0.01, 0.03, 0.02, 0.02, 0.90]}
    results = [_row("dp", c, 0.0) for c in gaps]
    results += [_row(m, c, gaps[c][i]) for c in gaps for i, m in enumerate(members)]
    rows = harness.seed_intervals(results, {"ppo:s*": members}, reps=500, seed=3)
    assert [(r["cycle"], r["seeds"], r["metric"]) for r in rows] == [
        ("udds", 5, "gap_to_dp"), ("hwfet", 5, "gap_to_dp"), ("all", 5, "gap_to_dp")]
    udds = rows[0]
    assert udds["iqm"] == pytest.approx((0.04 + 0.05 + 0.10) / 3)  # 0.02 and 0.50 cut
    ci = stratified_bootstrap_ci(gaps["udds"], reps=500, seed=3)
    assert (udds["ci_low"], udds["ci_high"]) == (ci.low, ci.high)
    assert udds["ci_low"] <= udds["iqm"] <= udds["ci_high"]
    both = rows[2]
    assert both["iqm"] == pytest.approx(iqm(gaps["udds"] + gaps["hwfet"]))
    matrix = np.array([gaps["udds"], gaps["hwfet"]]).T
    assert both["ci_low"] == stratified_bootstrap_ci(matrix, reps=500, seed=3).low


def test_a_cycle_without_dp_reports_the_cost_and_incomplete_runs_are_left_out():
    members = ["ppo:a", "ppo:b", "ppo:c"]
    results = [_row("ppo:a", "x", None, 1.0), _row("ppo:b", "x", None, 2.0),
               _row("ppo:c", "x", None, 9.0, completed=False)]
    (row,) = harness.seed_intervals(results, {"ppo:*": members}, reps=200)
    assert row["metric"] == "battery_kwh" and row["seeds"] == 2
    assert row["iqm"] == pytest.approx(1.5) and row["scores"] == [1.0, 2.0]


@pytest.fixture(scope="module")
def short_cycle(tmp_path_factory):
    t = np.arange(61)
    v = np.interp(t, [0, 15, 45, 60], [0.0, 50.0, 50.0, 0.0])
    path = tmp_path_factory.mktemp("cycles") / "short60.csv"
    path.write_text("time_s,speed_kph\n" + "".join(f"{a},{b:.3f}\n"
                                                    for a, b in zip(t, v, strict=True)))
    return str(path)


def test_cli_reports_the_iqm_of_the_gap_over_the_seeds(tmp_path, short_cycle, capsys):
    # three copies of the bundled policy stand in for three training seeds: their
    # gaps are equal, so the IQM is that gap and the interval has no width
    for s in range(3):
        shutil.copytree(BOLT2_PPO, tmp_path / f"bolt2-ppo-s{s}")
    pattern = f"ppo:{tmp_path}/bolt2-ppo-s*"
    rc = main(["evaluate", "--vehicle", "bolt2", "--agents", f"dp,{pattern}",
               "--cycles", short_cycle, "--json", "--out", str(tmp_path / "rep")])
    assert rc == 0
    obj = json.loads(capsys.readouterr().out)
    assert [r["agent"] for r in obj["results"]] == ["dp"] + obj["seed_groups"][pattern]
    gap = obj["results"][1]["gap_to_dp"]
    (row,) = obj["seed_intervals"]
    assert row["agent"] == pattern and row["cycle"] == "short60" and row["seeds"] == 3
    assert row["iqm"] == pytest.approx(gap) and row["ci_low"] == row["ci_high"] == row["iqm"]
    assert "Learned agents over training seeds" in (tmp_path / "rep" / "report.md").read_text()
    assert main(["evaluate", "--vehicle", "bolt2", "--agents", f"dp,{pattern}",
                 "--cycles", short_cycle]) == 0
    out = capsys.readouterr().out
    assert "interquartile mean" in out and f"{100 * gap:+.2f}" in out


def test_cli_pattern_without_a_match_is_a_user_error(tmp_path, capsys):
    rc = main(["evaluate", "--vehicle", "bolt2", "--agents", f"ppo:{tmp_path}/none-*",
               "--cycles", "udds"])
    assert rc == 2 and "--agents: agent" in capsys.readouterr().err
