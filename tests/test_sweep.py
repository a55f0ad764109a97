"""``evgym sweep`` and ``evgym train --seeds``: train runs as Ray Tune trials."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
import yaml

from evgym.agents.sweep import check_spec, load_spec, trial_folder
from evgym.cli import main
from evgym.config import ConfigError

# a few hundred steps of a tiny PPO, evaluated on a 40 s cycle
TINY = {"n_steps": 64, "batch_size": 64, "n_epochs": 2, "eval_freq": 128,
        "checkpoint_freq": 0, "policy_kwargs": {"net_arch": [16, 16]},
        "env_kwargs.random_segment": True, "env_kwargs.min_segment_s": 20,
        "env_kwargs.max_segment_s": 40}


@pytest.fixture(scope="module")
def mini_cycle(tmp_path_factory):
    path = tmp_path_factory.mktemp("cycles") / "mini.csv"
    t = np.arange(41)
    v = np.interp(t, [0, 10, 30, 40], [0.0, 12.0, 12.0, 0.0])
    path.write_text("cycSecs,cycMps,cycGrade,cycRoadType\n"
                    + "".join(f"{a},{b:.4f},0,0\n" for a, b in zip(t, v, strict=True)))
    return str(path)


def _spec(mini_cycle, **extra):
    data = {"preset": "bolt2-ppo", "steps": 256, "num_envs": 2,
            "overrides": {**TINY, "eval_env_kwargs": {"cycles": [mini_cycle]}}}
    data.update(extra)
    return data


@pytest.mark.parametrize("change, message", [
    ({"serach": {}}, r"unknown key 'serach' for SweepSpec; did you mean 'search'\?"),
    ({"search": {"algoritm": "grid"}}, r"unknown key 'search.algoritm'.*'algorithm'"),
    ({"search": {"algorithm": "bayes"}}, r"search.algorithm' must be one of grid, random"),
    ({"space": {"learnin_rate": [1e-3]}}, r"unknown key 'learnin_rate'.*'learning_rate'"),
    ({"space": {"learning_rate": {"uniform": [1e-4, 1e-3]}}}, r"a grid search takes lists"),
    ({"space": {"learning_rate": {"unifrom": [1e-4, 1e-3]}}, "search": {"algorithm": "random"}},
     r"unknown distribution 'unifrom'; did you mean 'uniform'\?"),
    ({"space": {"learning_rate": {"loguniform": [0, 1e-3]}}, "search": {"algorithm": "random"}},
     r"loguniform must be \[lo, hi\] with 0 < lo < hi"),
    ({"space": {"learning_rate": [1e-3, -1.0]}}, r"learning_rate"),
    ({"space": {"seed": [0, -1]}}, r"space.seed' values must be integers >= 0"),
    ({"space": {"env_kwargs.action_mod": ["gear"]}}, r"did you mean 'action_mode'\?"),
    ({"metric": "reward"}, r"metric' must be one of auto, gap_to_dp, cost"),
    ({"preset": None, "env": "evgym/Bolt2Speed-v0"}, r"'env' needs 'algo'"),
])
def test_spec_errors_name_the_key(mini_cycle, change, message):
    data = _spec(mini_cycle)
    data.update(change)
    data = {k: v for k, v in data.items() if v is not None}
    with pytest.raises(ConfigError, match=message):
        check_spec(data, source="s.yaml")


def test_spec_file_resolves_and_checks(tmp_path, mini_cycle):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(_spec(mini_cycle, space={"learning_rate": [1e-3, 3e-4],
                                                            "seed": [0, 1]})))
    sweep = load_spec(path)
    assert sweep.env_id == "evgym/Bolt2Speed-v0" and sweep.algo == "ppo"
    assert sweep.space == {"learning_rate": ("grid", [1e-3, 3e-4]), "seed": ("grid", [0, 1])}
    assert trial_folder({"seed": 3, "learning_rate": 0.001}, "ab12_00007") == \
        "learning_rate0.001-seed3_00007"


def test_cli_spec_error_before_ray(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # not needed to reject a spec
    path = tmp_path / "bad.yaml"
    path.write_text("preset: bolt2-ppo\nspace: {learnin_rate: [0.001]}\n")
    assert main(["sweep", str(path)]) == 2
    assert "did you mean 'learning_rate'" in capsys.readouterr().err
    good = tmp_path / "good.yaml"
    good.write_text("preset: bolt2-ppo\nmetric: cost\n")
    assert main(["sweep", str(good)]) == 2
    assert "pip install 'evgym[ray]'" in capsys.readouterr().err


def test_sweep_grid_with_a_failing_trial_summary_best_and_resume(ray_local, tmp_path,
                                                                 mini_cycle, capsys):
    # two trials: one evaluates on a file that does not exist and fails; the other
    # finishes, is the best, and its policy is exported
    missing = str(tmp_path / "missing.csv")
    spec = _spec(mini_cycle, metric="cost",
                 space={"eval_env_kwargs.cycles": [[mini_cycle], [missing]]})
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)  # stdout: the JSON alone
    status = {t["param:eval_env_kwargs.cycles"][0]: t for t in summary["trials"]}
    ok, bad = status[mini_cycle], status[missing]
    assert ok["status"] == "done" and np.isfinite(ok["cost"]) and ok["timesteps"] >= 256
    assert bad["status"] == "error" and "missing.csv" in bad["error"]
    assert summary["errors"] == 1 and summary["best"]["trial"] == ok["trial"]
    for name in ("model.zip", "config.yaml", "report.json", "report.md"):
        assert (out / "best" / name).is_file(), name
    report = json.loads((out / "best" / "report.json").read_text())
    assert report["final_evaluation"]["mini"]["battery_kwh"] == pytest.approx(
        ok["cost"], rel=1e-12)
    md = (out / "summary.md").read_text()
    assert "1 failed" in md and ok["trial"] in md and "missing.csv" in md
    assert (out / "summary.png").stat().st_size > 1000
    assert len((out / "summary.csv").read_text().splitlines()) == 3
    # rerun: the finished experiment is restored, nothing trains again
    model = out / "best" / "model.zip"
    trained = (ok["trial_dir"] + "/model.zip")
    before = open(trained, "rb").read(), __import__("os").stat(trained).st_mtime_ns
    assert main(["sweep", str(path), "--out", str(out), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["best"]["trial"] == ok["trial"] and again["errors"] == 1
    assert __import__("os").stat(trained).st_mtime_ns == before[1]
    assert model.read_bytes() == before[0]


@pytest.mark.parametrize("text, seeds", [("0-4", [0, 1, 2, 3, 4]), ("3,1", [3, 1]),
                                         ("0-1,7", [0, 1, 7])])
def test_seed_list(text, seeds):
    from evgym.commands.train import seed_list

    assert seed_list(text) == seeds


@pytest.mark.parametrize("text, message", [("a", "not a seed"), ("4-2", "empty"),
                                           ("1,0-2", "more than once")])
def test_seed_list_errors(text, message):
    import argparse

    from evgym.commands.train import seed_list

    with pytest.raises(argparse.ArgumentTypeError, match=message):
        seed_list(text)


def test_train_seeds_runs_one_trial_per_seed(ray_local, tmp_path, mini_cycle, capsys):
    section = {k: v for k, v in TINY.items() if "." not in k}
    section["env_kwargs"] = {"action_mode": "gear+regen", "random_segment": True,
                             "min_segment_s": 20, "max_segment_s": 40}
    section["eval_env_kwargs"] = {"cycles": [mini_cycle]}
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({"evgym/Bolt2Speed-v0": {"ppo": section}}))
    out = tmp_path / "seeds"
    args = ["train", "--env", "evgym/Bolt2Speed-v0", "--algo", "ppo", "--config", str(cfg),
            "--steps", "256", "--num-envs", "2", "--seeds", "0-1", "--out", str(out)]
    assert main(args + ["--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["metric"] == "cost" and summary["errors"] == 0
    assert sorted(t["param:seed"] for t in summary["trials"]) == [0, 1]
    runs = sorted(p.name for p in (out / "trials").glob("seed*"))
    assert [r.split("_")[0] for r in runs] == ["seed0", "seed1"]
    for r in runs:
        report = json.loads((out / "trials" / r / "report.json").read_text())
        assert report["seed"] == int(r[4]) and report["timesteps"] >= 256
    assert main(args[:-4] + ["--seed", "1", "--seeds", "0-1"]) == 2
    assert "not both" in capsys.readouterr().err


def test_search_spaces_and_asha_horizon(mini_cycle):
    pytest.importorskip("ray.tune", reason="Ray Tune is not installed")
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch
    from ray.tune.search.sample import Categorical, Float, Integer

    from evgym.agents.sweep import _param_space, _tune_config, estimated_gap, max_reports

    space = {"learning_rate": {"loguniform": [1e-4, 1e-2]}, "seed": {"randint": [0, 5]},
             "n_epochs": [1, 2]}
    sweep = check_spec(_spec(mini_cycle, space=space, asha={"grace_period": 1},
                             search={"algorithm": "optuna", "samples": 3}), source="s")
    ps = _param_space(sweep)
    assert isinstance(ps["learning_rate"], Float) and ps["learning_rate"].lower == 1e-4
    assert isinstance(ps["seed"], Integer) and (ps["seed"].lower, ps["seed"].upper) == (0, 5)
    assert isinstance(ps["n_epochs"], Categorical) and ps["n_epochs"].categories == [1, 2]
    tc = _tune_config(sweep, "cost")
    assert isinstance(tc.search_alg, OptunaSearch) and isinstance(tc.scheduler, ASHAScheduler)
    assert tc.num_samples == 3 and tc.metric == "cost" and tc.mode == "min"
    assert max_reports(sweep) == 256 // 128 + 2  # the evaluations, rounding, the final
    with pytest.raises(ConfigError, match="eval_freq 0"):
        check_spec(_spec(mini_cycle, overrides={**TINY, "eval_freq": 0}, asha={}), source="s")
    # the estimated gap: per cycle against its DP cost, then the mean
    summary = {"a": {"battery_kwh": 1.1, "terminated": False},
               "b": {"battery_kwh": 2.4, "terminated": False}}
    assert estimated_gap(summary, {"a": 1.0, "b": 2.0}) == pytest.approx((0.1 + 0.2) / 2)
    assert estimated_gap({**summary, "b": {**summary["b"], "terminated": True}},
                         {"a": 1.0, "b": 2.0}) == float("inf")
