"""The report of a training run: ``report.json`` (:func:`write_report`) and its
Markdown version ``report.md`` (:func:`report_markdown`).

The report names the training and the evaluation cycles (and says when they
overlap), the final model's metrics per evaluation cycle, the evaluations during
training, the command that reproduces the run, the hardware and the versions.
"""

from __future__ import annotations

import json
import math
import os
import platform
import shlex
from collections.abc import Mapping
from pathlib import Path

import gymnasium as gym
import numpy as np

from evgym.agents.training.config import TrainConfig, plain
from evgym.agents.training.run_folder import (
    BEST_MODEL_FILE,
    CONFIG_FILE,
    LAST_MODEL_FILE,
    MODEL_FILE,
    REPORT_FILE,
    VECNORMALIZE_FILE,
)


def _versions() -> dict:
    import stable_baselines3
    import torch

    import evgym

    return {"python": platform.python_version(), "evgym": evgym.__version__,
            "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
            "gymnasium": gym.__version__, "numpy": np.__version__}


def write_report(cfg: TrainConfig, out: Path, done: int, total: int, wall_s: float,
            eval_cycles: list[str], final: dict, history: list[dict], *, stopped_by_wall: bool,
            interrupted: bool, normalized: bool, feats: dict,
            extra: Mapping | None = None) -> dict:
    """The report of the run of ``cfg`` in ``out``, written there as ``report.json``
    and ``report.md``; returns it (plain JSON types)."""
    train_kwargs = cfg.env_kwargs
    train_cycles = train_kwargs.get("cycles")
    train_cycles = [train_cycles] if isinstance(train_cycles, str) else list(train_cycles)
    overlap = sorted({str(c).lower() for c in train_cycles} & {c.lower() for c in eval_cycles})
    files = {"model": MODEL_FILE, "config": CONFIG_FILE, "report": REPORT_FILE}
    if normalized:
        files["vecnormalize"] = VECNORMALIZE_FILE
    if (out / BEST_MODEL_FILE).exists():
        files["best_model"] = BEST_MODEL_FILE
    if (out / LAST_MODEL_FILE).exists() and (extra or {}).get("final_model") == "best":
        files["last_model"] = LAST_MODEL_FILE
    report = {
        "env_id": cfg.env_id, "algo": cfg.algo, "preset": cfg.preset,
        "description": cfg.description, "seed": cfg.seed, "config_source": cfg.source,
        "action_mode": train_kwargs.get("action_mode"),
        "timesteps": done, "timesteps_requested": total, "wall_s": round(wall_s, 1),
        "steps_per_s": round(done / max(wall_s, 1e-9), 1),
        "stopped_by_wall_clock": stopped_by_wall, "interrupted": interrupted,
        "n_envs": int(cfg.get("n_envs")), "reward": cfg.get("reward"),
        "terminal_penalty": cfg.get("terminal_penalty"),
        "bootstrap_on_terminate": cfg.get("bootstrap_on_terminate"),
        "training": {"cycles": [str(c) for c in train_cycles], "env_kwargs": train_kwargs},
        "evaluation": {"cycles": eval_cycles, "env_kwargs": cfg.eval_env_kwargs,
                       "held_out": not overlap, "overlap": overlap,
                       "episodes_per_cycle": 1, "deterministic": True},
        "final_evaluation": final, "evaluations": history, "files": files,
        "hardware": {"cpu_count": _cpu_count(), "machine": platform.machine()},
        "versions": _versions(),
        "command": command_line(cfg),
    }
    report.update({k: v for k, v in (extra or {}).items() if v is not None})
    report = plain(report)
    (out / REPORT_FILE).write_text(json.dumps(report, indent=2, allow_nan=False,
                                              default=_json_default) + "\n", encoding="utf-8")
    (out / "report.md").write_text(report_markdown(report), encoding="utf-8")
    return report


def _json_default(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return str(obj)


def _cpu_count() -> int | None:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        return os.cpu_count()


def command_line(cfg: TrainConfig) -> str:
    """The ``evgym train`` command that reproduces the run of ``cfg``."""
    head = (f"evgym train --preset {cfg.preset}" if cfg.preset
            else f"evgym train --env {cfg.env_id} --algo {cfg.algo}")
    rest = "".join(f" {k} {shlex.quote(f'{v:g}' if isinstance(v, float) else str(v))}"
                   for k, v in cfg.cli_options.items())
    return f"{head} --seed {cfg.seed}{rest}"


def report_markdown(report: Mapping) -> str:
    """The Markdown version of a training report."""
    r = report
    lines = [f"# {r['algo'].upper()} on {r['env_id']}"
             + (f" (preset `{r['preset']}`)" if r.get("preset") else ""), ""]
    if r.get("description"):
        lines += [r["description"], ""]
    stop = " (stopped by the wall-clock limit)" if r.get("stopped_by_wall_clock") else ""
    lines += [
        f"- command: `{r['command']}`",
        f"- action mode: {r.get('action_mode') or 'default'}; reward: {r.get('reward')}",
        f"- timesteps: {r['timesteps']} of {r['timesteps_requested']}{stop}, "
        f"{r['wall_s']:.0f} s, {r['steps_per_s']:.0f} steps/s on "
        f"{r['hardware']['cpu_count']} CPU cores, {r['n_envs']} envs"
        + (f"; {r['total_wall_s']:.0f} s in all" if r.get("total_wall_s") else ""),
        f"- training cycles: {', '.join(r['training']['cycles'])} "
        f"(random segments: {bool(r['training']['env_kwargs'].get('random_segment'))})",
        *([f"- started from DAgger imitation of the DP ({r['pretrain']['windows']} windows of "
           f"{r['pretrain']['window_s']} s, {len(r['pretrain']['rounds']) - 1} rounds, "
           f"{r['pretrain']['rounds'][-1]['labels']} labelled states, the DP's cheapest "
           f"control on {100 * r['pretrain']['rounds'][-1]['accuracy']:.1f} % of them, "
           f"{r['pretrain']['wall_s']:.0f} s), critic alone for the first "
           f"{r['pretrain']['critic_steps']} steps"] if r.get("pretrain") else []),
        *([f"- SOC priced at the DP's costate on the training cycles, "
           f"{r['soc_costate_g_per_soc']:.0f} g per unit SOC"]
          if r.get("soc_costate_g_per_soc") else []),
        f"- evaluation cycles: {', '.join(r['evaluation']['cycles'])} "
        f"(whole cycles, one deterministic episode each; "
        + ("held out from training)" if r["evaluation"]["held_out"] else
           f"NOT held out: {', '.join(r['evaluation']['overlap'])} also used in training)"),
        *([f"- model.zip: the best model on the evaluation cycles (final_model best), at "
           f"{r['final_model_timesteps']} of {r['timesteps']} steps; the last one is "
           f"{LAST_MODEL_FILE}"] if "last_model" in r.get("files", {}) else []),
        "",
        "## Final model on the evaluation cycles"
        + (" (model.zip)" if "last_model" in r.get("files", {}) else ""), "",
    ]
    final = r.get("final_evaluation") or {}
    if final:
        first = next(iter(final.values()))
        cols = [("reward", "reward", ".1f")]
        if "soc_corrected_fuel_g" in first:
            cols += [("fuel g", "fuel_g", ".1f"), ("SOC-corr. fuel g", "soc_corrected_fuel_g",
                                                  ".1f"),
                     ("final SOC", "final_soc", ".4f"), ("switches", "mode_switches", "d"),
                     ("engine starts", "engine_starts", "d")]
        else:
            cols += [("kWh", "battery_kwh", ".3f"), ("Wh/km", "wh_per_km", ".1f"),
                     ("final SOC", "final_soc", ".4f"), ("shifts", "shifts", "d")]
        cols.append(("battery empty", "terminated", ""))
        lines.append("| cycle | " + " | ".join(c[0] for c in cols) + " |")
        lines.append("|---|" + "---:|" * len(cols))
        for cycle, row in final.items():
            cells = []
            for _, key, spec in cols:
                v = row.get(key)
                if key == "terminated":
                    cells.append(f"yes, step {row['steps']}" if v else "no")
                else:
                    cells.append("-" if v is None else format(v, spec))
            lines.append(f"| {cycle} | " + " | ".join(cells) + " |")
    hist = r.get("evaluations") or []
    if hist:
        names = list(hist[0]["cycles"])
        lines += ["", "## Evaluations during training", "",
                  "| timesteps | mean reward | " + " | ".join(names) + " |",
                  "|---:|---:|" + "---:|" * len(names)]
        for h in hist:
            cells = [eval_cell(h["cycles"].get(c, {})) for c in names]
            lines.append(f"| {h['timesteps']} | {h['mean_reward']:.1f} | "
                         + " | ".join(cells) + " |")
        lines += ["", "Cells: SOC-corrected fuel g (Volt) or Wh/km (BEV); 'empty at k': "
                  "the battery reached its floor at step k (episode terminated)."]
    lines += ["", "Rewards are the env's own (10 kJ units), minus the terminal penalty "
              f"({r.get('terminal_penalty', 0)}) where the battery reached its floor.",
              "SOC-corrected fuel (Volt) = fuel + nominal battery energy x (initial - "
              "final SOC) / (LHV x cs_efficiency), SAE J1711 style.",
              "`best_model.zip` is selected on the evaluation cycles, so its scores there "
              "are not held-out scores; `model.zip` is the one loaded by default"
              + (" (here the best model; score it on other cycles)."
                 if "last_model" in r.get("files", {}) else " (the final model)."), ""]
    return "\n".join(lines)


def eval_cell(row: Mapping) -> str:
    """One evaluation cycle in a table cell: SOC-corrected fuel, Wh/km or reward."""
    if not row:
        return "-"
    if row.get("terminated"):
        return f"empty at {row['steps']}"
    if row.get("soc_corrected_fuel_g") is not None:
        return f"{row['soc_corrected_fuel_g']:.1f} g"
    if row.get("wh_per_km") is not None:
        return f"{row['wh_per_km']:.1f} Wh/km"
    return f"{row['reward']:.1f}"
