"""Sweeps of ``evgym train`` runs on Ray Tune (``evgym sweep SPEC.yaml``,
``evgym train --seeds 0-4``).

::

    from evgym.agents.sweep import load_spec, run_sweep
    summary = run_sweep(load_spec("sweep.yaml"), "runs/sweep")

A trial is one :func:`evgym.agents.train.train` run: the spec's preset (or env and
algorithm), its ``overrides`` for every trial, and one point of its ``space``
(hyperparameters of the algorithm section, ``seed``, ``env_kwargs.KEY``). The
spec (:class:`SweepSpec`) is checked like the training YAML (unknown keys with a
close-match hint), and every trial's section against the algorithm's schema,
before Ray starts.

Metric (``metric``, lower is better):

- ``cost``: the mean over the evaluation cycles of what ``train`` reports for the
  final model (Volt: SOC-corrected fuel in g; BEVs: battery kWh);
- ``gap_to_dp``: the mean over the evaluation cycles of the final model's gap to
  DP as ``evgym evaluate`` computes it (the DP of each cycle solved once, before
  the trials; the bundled vehicles only);
- ``auto`` (default): ``gap_to_dp`` where there is a DP for the env, else ``cost``.

Every periodic evaluation of a trial reports the metric to Tune, from train's
evaluation on the evaluation cycles (the gap against the same DP costs:
:func:`estimated_gap`), and the end of the trial the metric of the saved model;
the search algorithms and ASHA (``asha:``, which stops lagging trials) read these.
A trial that fails is recorded with its error and the others go on.

Output folder (``out``): ``tune/`` (Ray Tune's experiment: rerun the same command
and an interrupted sweep resumes: finished trials are kept, unfinished ones run
again from their start), ``trials/<trial id>/`` (each trial's training folder),
``summary.csv``, ``summary.md`` and ``summary.png`` (every trial: its parameters,
status, metric, error), ``best/`` (the best trial's policy, in the layout of a
bundled one: ``--agents ppo:OUT/best``) and ``sweep.json``.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import json
import math
import os
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal

from evgym.config import ConfigError, close_match, from_mapping, param, read_yaml, shown

METRICS = ("auto", "gap_to_dp", "cost")
SEARCH_ALGORITHMS = ("grid", "random", "optuna")
DISTRIBUTIONS = ("choice", "uniform", "loguniform", "randint")
# the files of a bundled policy (agents/pretrained/NAME/): what best/ receives
POLICY_FILES = ("model.zip", "vecnormalize.pkl", "config.yaml", "report.json", "report.md")
EXPERIMENT = "tune"


@dataclasses.dataclass(frozen=True)
class SearchSpec:
    """How the trials are drawn from ``space``."""

    algorithm: Literal["grid", "random", "optuna"] = param(
        "grid", doc="grid: every combination of the lists; random: samples drawn from the "
                    "lists and distributions; optuna: Optuna's TPE through Ray Tune")
    samples: int = param(1, lo=1, doc="grid: repeats of the whole grid; random/optuna: "
                                      "the number of trials")
    seed: int = param(0, lo=0, doc="seed of the random and Optuna searches")
    max_concurrent: int | None = param(None, lo=1, doc="at most this many trials at once "
                                                       "(default: as the CPUs allow)")


@dataclasses.dataclass(frozen=True)
class ASHASpec:
    """Early stopping of trials whose periodic evaluation lags (Ray Tune's ASHA)."""

    grace_period: int = param(1, lo=1, doc="evaluations every trial gets before it can stop")
    reduction_factor: float = param(2.0, lo=1.01, doc="ASHA's halving rate")


@dataclasses.dataclass(frozen=True)
class ResourcesSpec:
    """What each trial asks of the cluster."""

    cpu: float = param(1.0, lo=0.01, doc="CPUs per trial (a trial's vector env and "
                                         "policy run in one process)")
    memory_gb: float | None = param(None, lo=0.0, unit="GiB",
                                    doc="memory reserved per trial (default: none reserved)")


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """An ``evgym sweep`` spec (the YAML's top level)."""

    preset: str | None = param(None, doc="a train preset (evgym train --list-presets)")
    env: str | None = param(None, doc="env id, with algo, instead of a preset")
    algo: Literal["ppo", "sac", "dqn"] | None = param(None, doc="algorithm, with env")
    config: str | None = param(None, doc="hyperparameter YAML (default: the bundled one); "
                                         "relative to the spec's folder")
    steps: int | None = param(None, lo=1, doc="env steps per trial (train --steps)")
    num_envs: int | None = param(None, lo=1, doc="envs per trial (train --num-envs)")
    max_minutes: float | None = param(None, lo=0.0, unit="min",
                                      doc="stop each trial after this long (train --max-minutes)")
    overrides: dict = param(default_factory=dict, doc="section keys set in every trial")
    space: dict = param(default_factory=dict,
                        doc="KEY: [values] (grid or choice) or {uniform|loguniform|randint: "
                            "[lo, hi]} or {choice: [values]}; KEY is seed, a section key or "
                            "env_kwargs.NAME")
    metric: Literal["auto", "gap_to_dp", "cost"] = param("auto", doc="what ranks the trials")
    search: SearchSpec = param(default_factory=SearchSpec)
    asha: ASHASpec | None = param(None, doc="early stopping; none by default")
    resources: ResourcesSpec = param(default_factory=ResourcesSpec)


@dataclasses.dataclass
class Sweep:
    """A checked spec: the spec, its source and the resolved base of the trials."""

    spec: SweepSpec
    source: str
    env_id: str
    algo: str
    base: dict  # resolve_config's arguments, paths absolute
    space: dict  # key -> ("grid"|"choice", values) or (distribution, lo, hi)


# ----------------------------------------------------------------------- the spec

def load_spec(path: str | os.PathLike) -> Sweep:
    """Read and check a sweep spec YAML (see :class:`SweepSpec`)."""
    data = read_yaml(path)
    return check_spec(data, source=str(path), root=Path(path).resolve().parent)


def _space_entry(key: str, value: Any, source: str):
    where = f"{source}: key 'space.{key}'"
    if isinstance(value, (list, tuple)):
        if not value:
            raise ConfigError(f"{where} is an empty list")
        return ("grid", list(value))
    if isinstance(value, Mapping):
        if len(value) != 1:
            raise ConfigError(f"{where} must be one of {{{', '.join(DISTRIBUTIONS)}: ...}}, "
                              f"got {shown(dict(value))}")
        (kind, arg), = value.items()
        if kind not in DISTRIBUTIONS:
            raise ConfigError(f"{where}: unknown distribution '{kind}'"
                              f"{close_match(kind, DISTRIBUTIONS)} (one of "
                              f"{', '.join(DISTRIBUTIONS)})")
        if kind == "choice":
            if not isinstance(arg, (list, tuple)) or not arg:
                raise ConfigError(f"{where}.choice must be a non-empty list, got {shown(arg)}")
            return ("choice", list(arg))
        ok = (isinstance(arg, (list, tuple)) and len(arg) == 2
              and all(isinstance(a, (int, float)) and not isinstance(a, bool)
                      and math.isfinite(a) for a in arg) and arg[0] < arg[1])
        if not ok or (kind == "loguniform" and arg[0] <= 0) or (
                kind == "randint" and not all(isinstance(a, int) for a in arg)):
            need = {"uniform": "[lo, hi] with lo < hi",
                    "loguniform": "[lo, hi] with 0 < lo < hi",
                    "randint": "[lo, hi] integers with lo < hi (hi excluded)"}[kind]
            raise ConfigError(f"{where}.{kind} must be {need}, got {shown(arg)}")
        return (kind, float(arg[0]) if kind != "randint" else arg[0],
                float(arg[1]) if kind != "randint" else arg[1])
    raise ConfigError(f"{where} must be a list of values or a distribution "
                      f"({', '.join(DISTRIBUTIONS)}), got {shown(value)}")


def _probe_points(space: dict) -> list[dict]:
    """Points whose trial configs are checked before Ray starts: every listed value
    and both ends of every range (one key varied at a time)."""
    points = [{}]
    for key, entry in space.items():
        values = entry[1] if entry[0] in ("grid", "choice") else [entry[1], entry[2] - (
            1 if entry[0] == "randint" else 0)]
        points += [{key: v} for v in values]
    return points


def check_spec(data: Mapping, *, source: str = "<spec>", root: Path | None = None) -> Sweep:
    """Check a spec mapping; resolve its preset/env; check each trial's section."""
    from evgym.agents.train import resolve_config

    spec = from_mapping(SweepSpec, data, source=source)
    if (spec.preset is None) == (spec.env is None):
        raise ConfigError(f"{source}: give either 'preset' or 'env' (with 'algo')")
    if spec.env is not None and spec.algo is None:
        raise ConfigError(f"{source}: key 'env' needs 'algo' (ppo, sac or dqn)")
    if spec.search.algorithm == "grid":
        ranged = [k for k, v in spec.space.items() if isinstance(v, Mapping)]
        if ranged:
            raise ConfigError(f"{source}: key 'space.{ranged[0]}' is a distribution; a grid "
                              "search takes lists only (search.algorithm: random or optuna "
                              "samples distributions)")
    config = spec.config
    if config is not None and root is not None and not Path(config).is_absolute():
        config = str((root / config).resolve())
    base = {"env_id": spec.env, "algo": spec.algo, "preset": spec.preset, "config": config,
            "steps": spec.steps, "num_envs": spec.num_envs, "max_minutes": spec.max_minutes,
            "overrides": copy.deepcopy(dict(spec.overrides))}
    space = {str(k): _space_entry(str(k), v, source) for k, v in spec.space.items()}
    if "seed" in space:
        for v in (space["seed"][1] if space["seed"][0] in ("grid", "choice") else []):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"{source}: key 'space.seed' values must be integers >= 0, "
                                  f"got {shown(v)}")
    cfg = resolve_config(base["env_id"], base["algo"], preset=base["preset"], config=config,
                         steps=base["steps"], num_envs=base["num_envs"],
                         max_minutes=base["max_minutes"])
    sweep = Sweep(spec=spec, source=source, env_id=cfg.env_id, algo=cfg.algo, base=base,
                  space=space)
    for point in _probe_points(space):
        trial = trial_config(sweep, point)
        if spec.asha is not None and not trial.get("eval_freq"):
            raise ConfigError(f"{source}: key 'asha' stops trials on their periodic "
                              f"evaluations, and a trial ({dict(point)}) has eval_freq 0; "
                              "set overrides.eval_freq")
    return sweep


def trial_config(sweep: Sweep, params: Mapping[str, Any]):
    """The :class:`evgym.agents.train.TrainConfig` of one trial (checked)."""
    from evgym.agents.train import resolve_config
    from evgym.agents.training.config import validate_section

    b = sweep.base
    seed = params.get("seed")
    cfg = resolve_config(b["env_id"], b["algo"], preset=b["preset"], config=b["config"],
                         steps=b["steps"], seed=None if seed is None else int(seed),
                         num_envs=b["num_envs"], max_minutes=b["max_minutes"])
    section = cfg.section
    for key, value in list(b["overrides"].items()) + [(k, v) for k, v in params.items()
                                                       if k != "seed"]:
        head, dot, tail = key.partition(".")
        if dot and head in ("env_kwargs", "eval_env_kwargs"):
            section[head] = {**(section.get(head) or {}), tail: copy.deepcopy(value)}
        elif key in ("env_kwargs", "eval_env_kwargs") and isinstance(value, Mapping):
            section[key] = {**(section.get(key) or {}), **copy.deepcopy(dict(value))}
        else:
            section[key] = copy.deepcopy(value)
    cfg.section = validate_section(section, cfg.env_id, cfg.algo,
                                   source=f"{sweep.source} (a trial: {dict(params)})")
    return cfg


# ------------------------------------------------------------------------- metrics

def _cost_key(rows: Mapping[str, Mapping]) -> str:
    first = next(iter(rows.values()))
    return "soc_corrected_fuel_g" if "soc_corrected_fuel_g" in first else "battery_kwh"


def mean_cost(summary: Mapping[str, Mapping]) -> float:
    """Mean over the evaluation cycles of train's cost (inf if the battery emptied
    on one: only part of that cycle was driven)."""
    if not summary:
        return math.inf
    key = _cost_key(summary)
    if any(r.get("terminated") for r in summary.values()):
        return math.inf
    return float(sum(float(r[key]) for r in summary.values()) / len(summary))


def estimated_gap(summary: Mapping[str, Mapping], dp: Mapping[str, float]) -> float:
    """The mean gap to DP of train's periodic evaluation (``summary``, per cycle)
    against the DP costs ``dp``: what a trial reports while it trains (the final
    report is the gap as ``evgym evaluate`` computes it, on the saved model)."""
    cost = mean_cost(summary)
    if not math.isfinite(cost) or any(c not in dp for c in summary):
        return math.inf
    key = _cost_key(summary)
    gaps = [(float(r[key]) - dp[c]) / abs(dp[c]) for c, r in summary.items()]
    return float(sum(gaps) / len(gaps))


def dp_vehicle(env_id: str) -> str | None:
    """The bundled vehicle of ``env_id`` (the DP reference), or None."""
    from evgym.agents.harness import VEHICLE_ENVS

    return next((v for v, e in VEHICLE_ENVS.items() if e == env_id), None)


def dp_costs(vehicle: str, cycles: list, progress: Callable[[str], None] | None = None
             ) -> dict[str, float]:
    """{cycle name: DP cost} of the evaluation cycles (one DP solve each)."""
    from evgym.agents.harness import evaluate

    rows = evaluate(vehicle, ["dp"], cycles, progress=progress)
    return {r["cycle"]: float(r["cost"]) for r in rows}


# -------------------------------------------------------------------------- trials

def _trial(params: dict, *, sweep: Sweep, trials_dir: str, metric: str,
           vehicle: str | None, dp: dict | None) -> None:
    """One Tune trial: train, report the metric per evaluation, then the final one
    (``final: True``)."""
    from ray import tune

    from evgym.agents.train import train
    from evgym.physics.compiled import set_num_threads

    # the trial's own CPUs only: trials side by side would oversubscribe the cores
    set_num_threads(max(1, int(sweep.spec.resources.cpu)))
    cfg = trial_config(sweep, params)
    out = Path(trials_dir) / trial_folder(params, tune.get_context().get_trial_id())

    def on_evaluation(timesteps: int, summary: dict) -> None:
        cost = mean_cost(summary)
        result = {"eval_cost": cost, "cost": cost, "timesteps": timesteps}
        if metric == "gap_to_dp":
            result["gap_to_dp"] = estimated_gap(summary, dp)
        tune.report(result)

    report = train(cfg, out, progress=False, log=lambda m: None, overwrite=True,
                   on_evaluation=on_evaluation)
    final = report["final_evaluation"]
    result = {"final": True, "eval_cost": mean_cost(final), "cost": mean_cost(final),
              "timesteps": int(report["timesteps"]), "train_wall_s": report.get("total_wall_s"),
              "trial_dir": str(out)}
    if metric == "gap_to_dp":
        from evgym.agents.harness import evaluate

        cycles = cfg.eval_env_kwargs["cycles"]
        rows = evaluate(vehicle, [f"{cfg.algo}:{out}"], cycles, dp_costs=dp)
        gaps = [r["gap_to_dp"] for r in rows]
        result["gap_to_dp"] = (math.inf if any(g is None for g in gaps)
                               else float(sum(gaps) / len(gaps)))
        result["gap_to_dp_per_cycle"] = {r["cycle"]: r["gap_to_dp"] for r in rows}
    tune.report(result)


def trial_folder(params: Mapping[str, Any], trial_id: str) -> str:
    """``seed0-learning_rate0.001_00003``: the trial's parameters, then Tune's trial
    number (unique within the sweep)."""
    import re

    text = "-".join(f"{k.rsplit('.', 1)[-1]}{_fmt(v)}" for k, v in sorted(params.items()))
    text = re.sub(r"[^A-Za-z0-9._=+-]+", "", text)[:80]
    number = str(trial_id).rsplit("_", 1)[-1]
    return f"{text}_{number}" if text else f"trial_{number}"


def _param_space(sweep: Sweep):
    from ray import tune

    space = {}
    for key, entry in sweep.space.items():
        kind = entry[0]
        if kind == "grid" and sweep.spec.search.algorithm == "grid":
            space[key] = tune.grid_search(entry[1])
        elif kind in ("grid", "choice"):
            space[key] = tune.choice(entry[1])
        else:
            space[key] = getattr(tune, kind)(entry[1], entry[2])
    return space


def resolve_metric(sweep: Sweep) -> tuple[str, str | None]:
    """(the metric, the vehicle whose DP it needs or None)."""
    vehicle = dp_vehicle(sweep.env_id)
    metric = sweep.spec.metric
    if metric == "auto":
        metric = "gap_to_dp" if vehicle is not None else "cost"
    if metric == "gap_to_dp" and vehicle is None:
        raise ConfigError(f"{sweep.source}: metric gap_to_dp needs a DP of the env "
                          f"{sweep.env_id}; only the bundled vehicles' envs have one "
                          "(metric: cost)")
    return metric, vehicle


def run_sweep(sweep: Sweep, out: str | os.PathLike, *, address: str | None = None,
              progress: Callable[[str], None] | None = None, verbose: int = 0) -> dict:
    """Run (or resume) the sweep into ``out``; returns the summary (also sweep.json)."""
    from evgym.distributed import import_ray

    import_ray("evgym sweep")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    from ray import tune

    say = progress or (lambda m: None)
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    metric, vehicle = resolve_metric(sweep)
    first = trial_config(sweep, {})
    dp = None
    if metric == "gap_to_dp":
        cycles = first.eval_env_kwargs["cycles"]
        say(f"sweep: DP of the evaluation cycles {cycles} (once, for the gap to DP)")
        dp = dp_costs(vehicle, cycles)
    trials_dir = out / "trials"
    trials_dir.mkdir(exist_ok=True)
    spec = sweep.spec
    res = {"cpu": spec.resources.cpu}
    if spec.resources.memory_gb:
        res["memory"] = int(spec.resources.memory_gb * 2**30)
    trainable = tune.with_resources(
        tune.with_parameters(_trial, sweep=sweep, trials_dir=str(trials_dir), metric=metric,
                             vehicle=vehicle, dp=dp), res)
    started = False
    import ray

    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=verbose > 0)
        else:
            ray.init(include_dashboard=False, log_to_driver=verbose > 0)
        started = True
    try:
        exp = out / EXPERIMENT
        if tune.Tuner.can_restore(str(exp)):
            say(f"sweep: resuming {exp}")
            tuner = tune.Tuner.restore(str(exp), trainable, resume_unfinished=True,
                                       resume_errored=False, restart_errored=False)
        else:
            tuner = tune.Tuner(trainable, param_space=_param_space(sweep),
                               tune_config=_tune_config(sweep, metric),
                               run_config=tune.RunConfig(
                                   name=EXPERIMENT, storage_path=str(out), verbose=verbose,
                                   failure_config=tune.FailureConfig(max_failures=0)))
        grid = tuner.fit()
        summary = summarize(grid, sweep, metric, out)
    finally:
        if started:
            ray.shutdown()
    return summary


def max_reports(sweep: Sweep) -> int:
    """ASHA's horizon: the most results a trial reports (its periodic evaluations,
    rollouts rounded up, and the final result), over the checked trial configs."""
    most = 1
    for point in _probe_points(sweep.space):
        cfg = trial_config(sweep, point)
        freq = int(cfg.get("eval_freq") or 0)
        if freq > 0:
            most = max(most, int(cfg.get("n_timesteps")) // freq + 2)
    return most


def _tune_config(sweep: Sweep, metric: str):
    from ray import tune

    s = sweep.spec.search
    search_alg = None
    if s.algorithm == "optuna":
        from ray.tune.search.optuna import OptunaSearch

        search_alg = OptunaSearch(seed=s.seed)
    elif s.algorithm == "random":
        from ray.tune.search.basic_variant import BasicVariantGenerator

        search_alg = BasicVariantGenerator(random_state=s.seed,
                                           max_concurrent=s.max_concurrent or 0)
    elif search_alg is not None and s.max_concurrent:
        from ray.tune.search import ConcurrencyLimiter

        search_alg = ConcurrencyLimiter(search_alg, max_concurrent=s.max_concurrent)
    scheduler = None
    if sweep.spec.asha is not None:
        from ray.tune.schedulers import ASHAScheduler

        a = sweep.spec.asha
        scheduler = ASHAScheduler(time_attr="training_iteration",
                                  grace_period=a.grace_period, max_t=max_reports(sweep),
                                  reduction_factor=a.reduction_factor)
    kw = {}
    if s.max_concurrent and search_alg is None:
        kw["max_concurrent_trials"] = s.max_concurrent
    return tune.TuneConfig(metric=metric, mode="min", num_samples=s.samples,
                           search_alg=search_alg, scheduler=scheduler, **kw)


# ------------------------------------------------------------------------- summary

def summarize(grid, sweep: Sweep, metric: str, out: Path) -> dict:
    """Write summary.csv/.md/.png, best/ and sweep.json from Tune's ResultGrid."""
    trials = []
    for result in grid:
        m = dict(result.metrics or {})
        value = m.get(metric)
        trial_id = m.get("trial_id") or Path(result.path).name
        error = None
        if result.error is not None:
            error = error_line(result.error)
        # stopped: reported evaluations, then ended early (ASHA, an interruption);
        # not run: never started (an interrupted sweep: rerun to resume)
        status = ("error" if error else "done" if m.get("final")
                  else "stopped" if m.get("eval_cost") is not None else "not run")
        params = {k: (result.config or {}).get(k) for k in sweep.space}
        trials.append({"trial": trial_id, **{f"param:{k}": v for k, v in params.items()},
                       "status": status, metric: value, "eval_cost": m.get("eval_cost"),
                       "timesteps": m.get("timesteps"), "trial_dir": m.get("trial_dir"),
                       "error": error})
    trials.sort(key=lambda t: str(t["trial"]))
    ranked = [t for t in trials if t["status"] == "done" and t[metric] is not None
              and math.isfinite(t[metric])]
    best = min(ranked, key=lambda t: t[metric]) if ranked else None
    if best is not None:
        _export(Path(best["trial_dir"]), out / "best", best, metric, sweep)
    keys = list(trials[0]) if trials else ["trial"]
    with open(out / "summary.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(trials)
    (out / "summary.md").write_text(_markdown(trials, keys, metric, best), encoding="utf-8")
    _plot(trials, metric, out / "summary.png")
    summary = {"metric": metric, "trials": trials, "best": best,
               "best_dir": str(out / "best") if best else None,
               "errors": sum(t["status"] == "error" for t in trials),
               "unfinished": sum(t["status"] in ("stopped", "not run") for t in trials),
               "summary_csv": str(out / "summary.csv"), "summary_md": str(out / "summary.md"),
               "plot": str(out / "summary.png")}
    (out / "sweep.json").write_text(json.dumps(summary, indent=2, default=str) + "\n",
                                    encoding="utf-8")
    return summary


def error_line(exc: BaseException) -> str:
    """``Type: message`` of a trial's error, the trial's own exception where Ray
    wrapped it (``RayTaskError.cause``), on one line of at most 300 characters."""
    cause = getattr(exc, "cause", None)
    exc = cause if isinstance(cause, BaseException) else exc
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}"[:300]


def _export(src: Path, dst: Path, best: dict, metric: str, sweep: Sweep) -> None:
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    for name in POLICY_FILES:
        if (src / name).is_file():
            shutil.copy2(src / name, dst / name)
    (dst / "sweep_trial.json").write_text(json.dumps(
        {"source": sweep.source, "trial": best["trial"], "metric": metric,
         "value": best[metric], "trial_dir": str(src)}, indent=2) + "\n", encoding="utf-8")


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.6g}"
    return str(v)


def _markdown(trials, keys, metric, best) -> str:
    shown_keys = [k for k in keys if k not in ("trial_dir",)]
    lines = ["# evgym sweep", "", f"metric: `{metric}` (lower is better); "
             f"{len(trials)} trials, {sum(t['status'] == 'error' for t in trials)} failed", ""]
    if best is not None:
        lines += [f"best: trial `{best['trial']}`, {metric} {_fmt(best[metric])}; "
                  "its policy is in `best/`", ""]
    lines.append("| " + " | ".join(shown_keys) + " |")
    lines.append("|" + "---|" * len(shown_keys))
    for t in trials:
        lines.append("| " + " | ".join(_fmt(t[k]).replace("|", "/") for k in shown_keys) + " |")
    return "\n".join(lines) + "\n"


def _plot(trials, metric, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(4.0, 0.5 * len(trials) + 2), 3.2))
    names = [str(t["trial"]).rsplit("_", 1)[-1] for t in trials]
    vals = [t[metric] if t[metric] is not None and math.isfinite(t[metric]) else 0.0
            for t in trials]
    if metric == "gap_to_dp":
        vals = [100.0 * v for v in vals]
    colors = ["tab:blue" if t["status"] == "done" else "tab:gray" if t["status"] == "stopped"
              else "tab:red" for t in trials]
    ax.bar(range(len(trials)), vals, color=colors)
    ax.set_xticks(range(len(trials)), names, rotation=90, fontsize=7)
    ax.set_ylabel("gap to DP %" if metric == "gap_to_dp" else metric)
    ax.set_title("evgym sweep: blue done, grey stopped early, red failed", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
