"""Evaluation on the held-out cycles and the training callbacks.

- :class:`CycleMetrics` / :func:`evaluate_cycles`: one deterministic episode per
  evaluation cycle, energy metrics per cycle (SOC-corrected fuel for the Volt,
  kWh and Wh/km for the BEVs);
- :class:`CycleEvalCallback` (periodic evaluation, the best model, metrics
  history), :class:`WallClockLimit`, :class:`TextProgress` (progress lines when
  tqdm/rich are missing), and :func:`make_callbacks`, which picks them for a run.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv

from evgym.agents.training.config import TrainConfig


class CycleMetrics:
    """``evaluate_policy`` callback: per-env (= per eval cycle) energy metrics."""

    def __init__(self, eval_env: VecEnv):
        self.adapter = eval_env.unwrapped
        core = getattr(getattr(self.adapter, "venv", None), "core", None)
        self.dt_s = float(getattr(core, "dt_s", 1.0))
        self.volt = core is not None and hasattr(core, "fuel_lhv_j_per_g")
        if self.volt:
            self.soc_j = core.batt_nominal_energy_j
            self.lhv = core.fuel_lhv_j_per_g
            self.eff = core.cs_efficiency
        self.reset()

    def reset(self) -> None:
        n = self.adapter.num_envs
        self.acc: list[dict] = [{} for _ in range(n)]
        self.finished = [False] * n

    def __call__(self, locals_: dict, globals_: dict) -> None:
        i = locals_["i"]
        if self.finished[i]:
            return
        info = locals_["info"]
        acc = self.acc[i]
        if not acc:
            acc.update(steps=0, reward=0.0, fuel_g=0.0, batt_j=0.0, dist_m=0.0, switches=0,
                       starts=0, shifts=0,
                       soc_start=float(self.adapter.reset_infos[i].get("soc", np.nan)))
        acc["steps"] += 1
        acc["reward"] += float(locals_["reward"])
        acc["fuel_g"] += float(info.get("fuel_g", 0.0))
        acc["batt_j"] += float(info.get("batt_energy_j", 0.0))
        acc["dist_m"] += float(info.get("speed_mps", 0.0)) * self.dt_s
        acc["switches"] += int(bool(info.get("switched", False)))
        acc["starts"] += int(bool(info.get("engine_started", False)))
        acc["shifts"] += int(bool(info.get("shifted", False)))
        acc["soc_end"] = float(info.get("soc", np.nan))
        acc["cycle"] = str(info.get("cycle", i))
        if locals_["done"]:
            self.finished[i] = True
            acc["terminated"] = bool(info.get("terminated", False))

    def summary(self) -> dict[str, dict]:
        """Metrics per cycle name."""
        out = {}
        for acc in self.acc:
            if not acc:
                continue
            km = acc["dist_m"] / 1000.0
            row = {"reward": acc["reward"], "steps": acc["steps"],
                   "initial_soc": acc["soc_start"], "final_soc": acc["soc_end"],
                   "battery_kwh": acc["batt_j"] / 3.6e6, "distance_km": km,
                   "wh_per_km": acc["batt_j"] / 3600.0 / km if km > 0 else None,
                   "terminated": acc.get("terminated", False)}
            if self.volt:
                corr = (acc["soc_start"] - acc["soc_end"]) * self.soc_j / (self.eff * self.lhv)
                row.update(fuel_g=acc["fuel_g"], soc_corrected_fuel_g=acc["fuel_g"] + corr,
                           mode_switches=acc["switches"], engine_starts=acc["starts"])
            else:
                row.update(shifts=acc["shifts"])
            out[acc["cycle"]] = row
        return out


def evaluate_cycles(model, eval_env: VecEnv) -> dict[str, dict]:
    """One deterministic episode per evaluation cycle; metrics per cycle."""
    metrics = CycleMetrics(eval_env)
    evaluate_policy(model, eval_env, n_eval_episodes=eval_env.num_envs, deterministic=True,
                    return_episode_rewards=True, warn=False, callback=metrics)
    return metrics.summary()


def drove_every_cycle(summary: Mapping[str, Mapping]) -> bool:
    """Whether no evaluation cycle of ``summary`` ended early (battery floor)."""
    return not any(row.get("terminated") for row in summary.values())


def is_new_best(summary: Mapping[str, Mapping], mean_reward: float, best: float) -> bool:
    """Whether an evaluation is the new best model: every cycle driven to its end, and
    a mean reward above the best so far (the first of equals stays)."""
    return drove_every_cycle(summary) and float(mean_reward) > best


class CycleEvalCallback(EvalCallback):
    """EvalCallback on the held-out cycles, one episode each, plus energy metrics
    (:class:`CycleMetrics`) logged and kept in :attr:`history`; ``log`` gets a line
    per evaluation.

    The best model (``best_model.zip`` in ``best_model_save_path``) is the one of the
    highest mean reward among the evaluations in which every cycle was driven to its
    end: an episode cut short at the battery floor has fewer steps to pay for, so its
    reward can beat a whole trip's although the policy is worse. ``history`` marks each
    evaluation ``complete`` (no cycle ended early) and the best one ``best``."""

    def __init__(self, *args, log: Callable[[str], None],
                 on_evaluation: Callable[[int, dict], None] | None = None, **kwargs):
        self.best_path = kwargs.pop("best_model_save_path", None)
        super().__init__(*args, best_model_save_path=None, **kwargs)
        self.log_line = log
        self.on_evaluation = on_evaluation
        self.metrics = CycleMetrics(self.eval_env)
        self.history: list[dict] = []
        self.best_complete_reward = -np.inf

    def _log_success_callback(self, locals_, globals_):
        self.metrics(locals_, globals_)
        super()._log_success_callback(locals_, globals_)

    def _on_step(self) -> bool:
        due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if due:
            self.metrics.reset()
        keep_going = super()._on_step()
        if due:
            summary = self.metrics.summary()
            entry = {"timesteps": int(self.num_timesteps),
                     "mean_reward": float(self.last_mean_reward), "cycles": summary,
                     "complete": drove_every_cycle(summary), "best": False}
            if is_new_best(summary, self.last_mean_reward, self.best_complete_reward):
                self.best_complete_reward = float(self.last_mean_reward)
                for h in self.history:
                    h["best"] = False
                entry["best"] = True
                if self.best_path is not None:
                    os.makedirs(self.best_path, exist_ok=True)
                    self.model.save(os.path.join(self.best_path, "best_model"))
            self.history.append(entry)
            for cycle, row in summary.items():
                for key in ("reward", "soc_corrected_fuel_g", "wh_per_km", "final_soc"):
                    if row.get(key) is not None:
                        self.logger.record(f"eval_{cycle}/{key}", row[key])
            self.logger.dump(self.num_timesteps)
            self.log_line(f"train: eval at {self.num_timesteps} steps: " + eval_line(summary))
            if self.on_evaluation is not None:
                self.on_evaluation(int(self.num_timesteps), summary)
        return keep_going


class WallClockLimit(BaseCallback):
    """Stop training after ``max_s`` seconds of it (:attr:`hit` says it did)."""

    def __init__(self, max_s: float):
        super().__init__()
        self.max_s = max_s
        self.t0 = time.perf_counter()
        self.hit = False

    def _on_training_start(self) -> None:
        self.t0 = time.perf_counter()

    def _on_step(self) -> bool:
        if time.perf_counter() - self.t0 > self.max_s:
            self.hit = True
            return False
        return True


class TextProgress(BaseCallback):
    """Progress lines on stderr every ~10 % (when tqdm/rich are missing)."""

    def __init__(self, total: int, log: Callable[[str], None]):
        super().__init__()
        self.total = total
        self.log_line = log
        self.next = 0.1
        self.t0 = time.perf_counter()

    def _on_training_start(self) -> None:
        self.t0 = time.perf_counter()

    def _on_step(self) -> bool:
        frac = self.num_timesteps / self.total
        if frac >= self.next:
            el = time.perf_counter() - self.t0
            sps = self.num_timesteps / max(el, 1e-9)
            eta = (self.total - self.num_timesteps) / max(sps, 1e-9)
            self.log_line(f"train: {self.num_timesteps}/{self.total} steps "
                          f"({100 * frac:.0f} %), {sps:.0f} steps/s, {el:.0f} s elapsed, "
                          f"ETA {eta:.0f} s")
            while self.next <= frac:
                self.next += 0.1
        return True


def make_callbacks(cfg: TrainConfig, eval_env, eval_cycles, out: Path, n_envs: int,
                    progress_bar: bool, log: Callable[[str], None], planned: int,
                    on_evaluation: Callable[[int, dict], None] | None = None):
    """The callbacks of the run of ``cfg``: (list, the evaluation callback or None,
    the wall-clock limit or None). ``on_evaluation(timesteps, summary)`` is called
    after each periodic evaluation (``evgym sweep``: an intermediate Tune result)."""
    callbacks = []
    eval_cb = None
    eval_freq = cfg.get("eval_freq")
    if eval_freq:
        eval_cb = CycleEvalCallback(eval_env, n_eval_episodes=len(eval_cycles),
                                    eval_freq=max(eval_freq // n_envs, 1),
                                    log_path=str(out / "eval"), best_model_save_path=str(out),
                                    deterministic=True, verbose=0, warn=False, log=log,
                                    on_evaluation=on_evaluation)
        callbacks.append(eval_cb)
    ckpt = cfg.get("checkpoint_freq")
    if ckpt:
        callbacks.append(CheckpointCallback(save_freq=max(ckpt // n_envs, 1),
                                            save_path=str(out / "checkpoints"),
                                            name_prefix=cfg.algo,
                                            save_vecnormalize=bool(cfg.get("normalize"))))
    wall = None
    if cfg.get("max_minutes"):
        wall = WallClockLimit(60.0 * float(cfg.get("max_minutes")))
        callbacks.append(wall)
    if not progress_bar:
        callbacks.append(TextProgress(planned, log))
    return callbacks, eval_cb, wall


def eval_line(summary: Mapping[str, Mapping]) -> str:
    """Metrics per evaluation cycle as one log line."""
    parts = []
    for cycle, row in summary.items():
        if row.get("terminated"):
            parts.append(f"{cycle} BATTERY EMPTY at step {row['steps']}")
        elif row.get("soc_corrected_fuel_g") is not None:
            parts.append(f"{cycle} {row['soc_corrected_fuel_g']:.1f} g corr. "
                         f"(SOC {row['final_soc']:.3f})")
        elif row.get("wh_per_km") is not None:
            parts.append(f"{cycle} {row['wh_per_km']:.1f} Wh/km")
        else:
            parts.append(f"{cycle} reward {row['reward']:.1f}")
    return ", ".join(parts)
