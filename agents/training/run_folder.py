"""The layout of a training run's folder: its file names, the default folder, and
the clean-up that ``--overwrite`` does.

Output folder::

    model.zip            final model (``PPO.load``; ``make_agent("ppo:DIR", env)``)
    vecnormalize.pkl     VecNormalize statistics (only with ``normalize``)
    best_model.zip       best model on the evaluation cycles (among the evaluations
                         that drove every cycle to its end; CycleEvalCallback)
    last_model.zip       with ``final_model: best`` only: the last model trained
                         (``model.zip`` is then the best one)
    checkpoints/         periodic checkpoints (``checkpoint_freq``)
    eval/evaluations.npz EvalCallback history
    logs/                progress.csv (+ TensorBoard event files when installed)
    config.yaml          the resolved configuration (valid input for ``--config``)
    report.json, report.md

The bundled policies (:data:`PRETRAINED_DIR`) are run folders of this layout.
"""

from __future__ import annotations

import shutil
from pathlib import Path

#: the bundled trained policies, one run folder per preset
PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"
MODEL_FILE = "model.zip"
VECNORMALIZE_FILE = "vecnormalize.pkl"
REPORT_FILE = "report.json"
CONFIG_FILE = "config.yaml"
BEST_MODEL_FILE = "best_model.zip"
LAST_MODEL_FILE = "last_model.zip"

# What a training run writes into its folder (module doc); --overwrite removes these
# and nothing else, so a new run never inherits an old one's normalizer or best model.
RUN_FILES = (MODEL_FILE, VECNORMALIZE_FILE, REPORT_FILE, "report.md", CONFIG_FILE,
             BEST_MODEL_FILE, LAST_MODEL_FILE)
RUN_FOLDERS = ("checkpoints", "eval", "logs")


def default_out_dir(cfg) -> Path:
    """Where the run of ``cfg`` (a :class:`~evgym.agents.training.config.TrainConfig`)
    goes without ``--out``: ``runs/<preset, or env-algo>-s<seed>``."""
    name = cfg.preset or f"{cfg.env_id.split('/')[-1]}-{cfg.algo}"
    return Path("runs") / f"{name}-s{cfg.seed}"


def held_runs(out: Path) -> list[str]:
    """The files of ``out`` that show it already holds a training run."""
    return [f for f in (MODEL_FILE, REPORT_FILE) if (out / f).exists()]


def clear_run_folder(out: Path) -> list[str]:
    """Remove an earlier run's files (:data:`RUN_FILES`, :data:`RUN_FOLDERS`) from
    ``out``; returns their names. Other files in the folder are left alone."""
    removed = []
    for name in RUN_FILES:
        if (out / name).is_file():
            (out / name).unlink()
            removed.append(name)
    for name in RUN_FOLDERS:
        if (out / name).is_dir():
            shutil.rmtree(out / name)
            removed.append(name + "/")
    return removed
