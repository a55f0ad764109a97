"""Train stable-baselines3 agents (PPO, SAC, DQN) on the evgym envs: the entry point.

:func:`train` runs a resolved :class:`TrainConfig` (from :func:`resolve_config`)
into a run folder. The pieces live in :mod:`evgym.agents.training`, one job
each:

- :mod:`~evgym.agents.training.config`: RL-Zoo-style hyperparameters from YAML
  (``configs/agents/sb3.yaml``: per env id, per algorithm; plus named presets),
  checked by :mod:`evgym.config`'s rules (unknown keys with close-match hints,
  types, errors naming file and key);
- :mod:`~evgym.agents.training.rewards`: training rewards rebuilt from the
  env's infos (``soc-dense``, ``soc-costate``);
- :mod:`~evgym.agents.training.envs`: the training and the held-out evaluation
  envs, on evgym's one SB3 adapter :class:`evgym.sb3_vec.SB3VecEnv`;
- :mod:`~evgym.agents.training.callbacks`: evaluation on the held-out cycles,
  checkpoints, the wall-clock limit, progress lines;
- :mod:`~evgym.agents.training.run_folder` and
  :mod:`~evgym.agents.training.report`: the output folder and its report.

Command line (``evgym train``, :mod:`evgym.commands.train`)::

    evgym train --preset volt-ppo-mode [--out DIR]
    evgym train --env evgym/Bolt2Speed-v0 --algo sac [--config my.yaml] [--steps N]
                [--seed S] [--num-envs N] [--out DIR]

Training and evaluation cycles are kept apart by default: training on WLTC
class 3b, in random segments, evaluation on whole UDDS, HWFET and US06, one
deterministic episode per cycle. The report says which were used, and warns
when they overlap.
"""

from __future__ import annotations

import importlib
import importlib.util
import shutil
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import yaml

from evgym.agents.training.callbacks import eval_line, evaluate_cycles, make_callbacks
from evgym.agents.training.config import (
    TrainConfig,
    algo_class,
    load_config,
    normalize_kwargs,
    policy_kwargs,
    presets,
    resolve_config,
    schedule,
    stderr_line,
)
from evgym.agents.training.envs import build_envs
from evgym.agents.training.report import write_report
from evgym.agents.training.run_folder import (
    BEST_MODEL_FILE,
    CONFIG_FILE,
    LAST_MODEL_FILE,
    MODEL_FILE,
    REPORT_FILE,
    VECNORMALIZE_FILE,
    clear_run_folder,
    default_out_dir,
    held_runs,
)
from evgym.config import ConfigError

__all__ = ["MODEL_FILE", "REPORT_FILE", "VECNORMALIZE_FILE", "TrainConfig", "default_out_dir",
           "load_config", "optional_features", "planned_timesteps", "presets",
           "resolve_config", "train"]

# Names that lived here before the split (agents/train.py did five jobs) and that
# user code is likely to import: they still resolve, with a DeprecationWarning
# naming the new home, for one release.
_MOVED = {
    "SB3VecEnv": "evgym.sb3_vec",
    "make_sb3_vec_env": "evgym.agents.training.envs",
    "SocDenseReward": "evgym.agents.training.rewards",
    "SocCostateReward": "evgym.agents.training.rewards",
    "ALGOS": "evgym.agents.training.config",
    "DEFAULT_TRAIN_CYCLES": "evgym.agents.training.config",
    "DEFAULT_EVAL_CYCLES": "evgym.agents.training.config",
    "PRETRAINED_DIR": "evgym.agents.training.run_folder",
    "report_markdown": "evgym.agents.training.report",
}


def __getattr__(name: str):
    if name in _MOVED:
        home = _MOVED[name]
        warnings.warn(f"evgym.agents.train.{name} has moved to {home}.{name}; import it from "
                      "there (the old name goes in the next release)", DeprecationWarning,
                      stacklevel=2)
        return getattr(importlib.import_module(home), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def optional_features() -> dict[str, bool]:
    """Which optional packages are there: progress bar (tqdm + rich), TensorBoard."""
    def has(name: str) -> bool:
        return importlib.util.find_spec(name) is not None

    return {"progress_bar": has("tqdm") and has("rich"), "tensorboard": has("tensorboard")}


def planned_timesteps(model, total: int) -> int:
    """Env steps ``model.learn(total)`` will run: SB3 stops only after a whole rollout
    (on-policy: n_steps x n_envs; off-policy: train_freq vector steps of n_envs, or
    one vector step where train_freq counts episodes)."""
    if hasattr(model, "rollout_buffer"):
        per = int(model.n_steps)
    else:
        tf = getattr(model, "train_freq", None)
        per = int(tf.frequency) if getattr(getattr(tf, "unit", None), "value", "") == "step" \
            else 1
    chunk = int(model.n_envs) * per
    return -(-int(total) // chunk) * chunk


def check_final_model(cfg: TrainConfig) -> None:
    """``final_model: best`` needs evaluations during training, and a best model that
    runs alone: without observation statistics (VecNormalize's are saved only at the
    end, not with the best model)."""
    if cfg.get("final_model") != "best":
        return
    if not cfg.get("eval_freq"):
        raise ConfigError(f"{cfg.source}: final_model 'best' needs evaluations during "
                          "training; set eval_freq > 0, or final_model 'last'")
    norm = normalize_kwargs(cfg.get("normalize"))
    if norm is not None and norm.get("norm_obs"):
        raise ConfigError(f"{cfg.source}: final_model 'best' cannot be used with "
                          "normalize.norm_obs: the observation statistics are saved at the "
                          "end of training only, not with the best model; set "
                          "normalize.norm_obs false, or final_model 'last'")


def best_timesteps(history: list[dict]) -> int | None:
    """Timesteps of the evaluation the best model is from (:class:`CycleEvalCallback`:
    the highest mean reward among those that drove every cycle to its end), or None
    without one."""
    best = [h for h in history if h.get("best")]
    return int(best[-1]["timesteps"]) if best else None


def train(cfg: TrainConfig, out: str | Path | None = None, *, progress: bool = True,
          verbose: int = 0, log: Callable[[str], None] = stderr_line,
          overwrite: bool = False,
          on_evaluation: Callable[[int, dict], None] | None = None) -> dict:
    """Train ``cfg`` into folder ``out``; returns the report (also written as JSON/MD).

    A folder that already holds a run (a model or a report) is refused unless
    ``overwrite``: a second training would replace the first one's files. With it,
    the earlier run's files (:func:`clear_run_folder`) are removed once the config
    has been checked and the model built, so a refused start leaves the folder as it
    was and a new run inherits no old normalizer, best model or checkpoint.

    ``on_evaluation(timesteps, summary)``: called after each periodic evaluation
    with its metrics per cycle (``evgym sweep`` reports them to Ray Tune).
    """
    import torch
    from stable_baselines3.common.logger import configure

    # Small MLPs: one intra-op thread is fastest, and avoids the spin-waiting of
    # torch's thread pool on busy shared cores (measured: a 64x64 softmax took
    # ~7 ms with the default pool on 2 loaded cores).
    torch.set_num_threads(1)
    t_start = time.perf_counter()
    out = Path(out) if out is not None else default_out_dir(cfg)
    held = held_runs(out)
    if held and not overwrite:
        raise ConfigError(f"{out} already holds a training run ({', '.join(held)}); pass "
                          "another output folder, or --overwrite (train(..., overwrite=True))"
                          " to replace it")
    feats = optional_features()
    use_bar = progress and feats["progress_bar"]
    if progress and not feats["progress_bar"]:
        log("train: progress bar needs tqdm and rich (pip install tqdm rich); "
            "printing progress lines instead")
    formats = ["csv"] + (["stdout"] if verbose else [])
    if feats["tensorboard"]:
        formats.append("tensorboard")
    else:
        log("train: tensorboard is not installed; skipping TensorBoard logs "
            "(pip install tensorboard); progress.csv is written")

    check_final_model(cfg)
    pre = {}
    if cfg.get("pretrain") not in (None, False):
        from evgym.agents import imitation

        norm = normalize_kwargs(cfg.get("normalize"))
        pre = imitation.check_pretrain(cfg.get("pretrain"), cfg.env_id, cfg.algo,
                                       cfg.env_kwargs, "pretrain",
                                       norm_obs=bool(norm and norm.get("norm_obs")))
    train_env, eval_env, eval_cycles = build_envs(cfg)
    n_envs = train_env.num_envs
    adapter = train_env.unwrapped
    costate = getattr(adapter.reward_transform, "costate_g_per_soc", None)
    if costate is not None:
        log(f"train: reward soc-costate prices SOC at the DP's costate on the training cycles, "
            f"{costate:.0f} g per unit SOC")
    hp = cfg.hyperparams
    for key in ("learning_rate", "clip_range"):  # a number or 'lin_<number>'
        if key in hp:
            hp[key] = schedule(hp[key], key)
    algo_cls = algo_class(cfg.algo)
    pk = policy_kwargs(cfg.get("policy_kwargs") or {})
    if pre:
        pk["features_extractor_class"] = imitation.Standardize
    model = algo_cls(cfg.get("policy"), train_env, seed=cfg.seed, verbose=verbose,
                     device="cpu", policy_kwargs=pk, **hp)
    # everything is checked and built: only now the output folder is touched
    if overwrite:
        removed = clear_run_folder(out)
        if removed:
            log(f"train: --overwrite: removed the earlier run's {', '.join(removed)} from {out}")
    out.mkdir(parents=True, exist_ok=True)
    with open(out / CONFIG_FILE, "w", encoding="utf-8") as fh:
        yaml.safe_dump(cfg.as_yaml_mapping(), fh, sort_keys=False)
    model.set_logger(configure(str(out / "logs"), formats))
    eval_env.seed(cfg.seed + 10_000)
    total = int(cfg.get("n_timesteps"))
    planned = planned_timesteps(model, total)
    if planned != total:
        log(f"train: {cfg.algo} collects whole rollouts of "
            f"{planned_timesteps(model, 1)} steps, so it runs {planned} steps for the "
            f"{total} asked")
    callbacks, eval_cb, wall = make_callbacks(cfg, eval_env, eval_cycles, out, n_envs,
                                               use_bar, log, planned, on_evaluation)
    pre_report = None
    if pre:
        start = imitation.pretrain_sac if cfg.algo == "sac" else imitation.pretrain_ppo
        pre_report = start(model, adapter.venv.core, cfg.env_kwargs, pre, cfg.seed, log)
        callbacks.append(imitation.CriticWarmup(int(pre["critic_steps"]), log))
    train_cycles = cfg.env_kwargs.get("cycles")
    log(f"train: {cfg.algo} on {cfg.env_id} for {total} steps ({n_envs} envs, seed "
        f"{cfg.seed}); training cycles {train_cycles}, evaluation cycles {eval_cycles}; "
        f"output {out}")
    t0 = time.perf_counter()
    interrupted = False
    try:
        model.learn(total_timesteps=total, callback=callbacks, progress_bar=use_bar)
    except KeyboardInterrupt:
        interrupted = True
        log("train: interrupted; saving the model trained so far")
    wall_s = time.perf_counter() - t0
    model.save(out / MODEL_FILE)
    vecnorm = model.get_vec_normalize_env()
    if vecnorm is not None:
        vecnorm.save(str(out / VECNORMALIZE_FILE))
    done = int(model.num_timesteps)
    history = eval_cb.history if eval_cb is not None else []
    final_model, best_at = model, None
    if cfg.get("final_model") == "best":
        best_at = best_timesteps(history)
        if best_at is not None and (out / BEST_MODEL_FILE).is_file():
            shutil.copyfile(out / MODEL_FILE, out / LAST_MODEL_FILE)
            shutil.copyfile(out / BEST_MODEL_FILE, out / MODEL_FILE)
            final_model = algo_cls.load(out / BEST_MODEL_FILE, device="cpu")
            log(f"train: final_model best: model.zip is the best model on the evaluation "
                f"cycles {eval_cycles}, at {best_at} steps; the last one is "
                f"{LAST_MODEL_FILE}")
        else:
            best_at = None
            log("train: final_model best: no evaluation drove every cycle to its end, so "
                "model.zip is the last model")
    log(f"train: {done} steps in {wall_s:.0f} s ({done / max(wall_s, 1e-9):.0f} steps/s); "
        "evaluating the final model")
    if vecnorm is not None:
        from stable_baselines3.common.vec_env import sync_envs_normalization

        sync_envs_normalization(train_env, eval_env)
    final = evaluate_cycles(final_model, eval_env)
    log("train: final model: " + eval_line(final))
    report = write_report(cfg, out, done, total, wall_s, eval_cycles, final,
                     history,
                     stopped_by_wall=bool(wall and wall.hit), interrupted=interrupted,
                     normalized=vecnorm is not None, feats=feats,
                     extra={"pretrain": pre_report, "soc_costate_g_per_soc": costate,
                            "final_model": cfg.get("final_model"),
                            "final_model_timesteps": best_at if best_at is not None else done,
                            "total_wall_s": round(time.perf_counter() - t_start, 1)})
    model.logger.close()  # progress.csv: closed here, not whenever the model is collected
    train_env.close()
    eval_env.close()
    return report


