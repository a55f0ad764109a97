"""Trained stable-baselines3 policies as agents: ``ppo``, ``sac``, ``dqn``.

Specs (:func:`evgym.agents.protocol.make_agent`)::

    make_agent("ppo:runs/volt-ppo-mode-s0", env)          # a training output folder
    make_agent("ppo:runs/volt-ppo-mode-s0/best_model.zip", env)  # or a model file
    make_agent("ppo", env)    # the bundled pretrained policy of the env's preset

Without a path the agent loads ``agents/pretrained/<preset>/model.zip`` of the
first preset (``configs/agents/sb3.yaml``) whose env id and algorithm match the
env and the spec (``volt-ppo-route`` for ``evgym/VoltPHEV-v0``, ``bolt2-ppo`` for
``evgym/Bolt2Speed-v0``); where none is bundled the error says how to train one.

``act(obs, info)`` is ``model.predict(obs, deterministic=True)``, after the
observation normalization of training (``vecnormalize.pkl`` beside the model,
when training used ``normalize: {norm_obs: true}``). The env must have the
observation and action spaces the model was trained on, and the same
:data:`POLICY_SPACE_KWARGS` where training set them; otherwise the error names
what training used (from the folder's ``report.json``). Use
:func:`policy_env_kwargs` to learn, before building the env, which env kwargs
a spec needs: the bundled Volt ``ppo`` needs ``action_mode="control"`` and
``route_preview_s=[60, 300]``.
"""

from __future__ import annotations

import json
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from evgym.agents.protocol import Agent, register_agent
from evgym.agents.training.config import presets
from evgym.agents.training.run_folder import (
    MODEL_FILE,
    PRETRAINED_DIR,
    REPORT_FILE,
    VECNORMALIZE_FILE,
)

SB3_ALGOS = ("ppo", "sac", "dqn")


def _algo_class(algo: str):
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "dqn": sb3.DQN}[algo]


class _RenamedAgentsUnpickler(pickle.Unpickler):
    """Reads a pickle written when the agents layer was the top-level package
    ``agents`` (before it was installed as ``evgym.agents``): ``agents.X`` is looked
    up as ``evgym.agents.X`` (e.g. the feature extractor
    ``agents.imitation.Standardize`` of the policies started from imitation)."""

    def find_class(self, module: str, name: str):
        if module == "agents" or module.startswith("agents."):
            module = "evgym." + module
        return super().find_class(module, name)


def load_sb3_model(algo_class, path: str | Path):
    """``algo_class.load(path, device="cpu")`` for a saved SB3 model, also one saved
    when the agents layer was the top-level package ``agents``: the entries of the
    zip's ``data`` that name it are unpickled with :class:`_RenamedAgentsUnpickler`
    and handed to SB3 as ``custom_objects``. An entry that does not unpickle that
    way, or a file that is no zip, is left to SB3 (and its own errors)."""
    import base64
    import io
    import zipfile

    zpath = Path(path)
    if not zpath.is_file():
        zpath = Path(f"{path}.zip")  # SB3's own rule: the suffix may be left off
    try:
        with zipfile.ZipFile(zpath) as zf:
            data = json.loads(zf.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        data = {}
    custom = {}
    for key, value in data.items() if isinstance(data, dict) else ():
        raw = value.get(":serialized:") if isinstance(value, dict) else None
        if not isinstance(raw, str):
            continue
        blob = base64.b64decode(raw)
        if b"agents" not in blob:
            continue
        try:
            custom[key] = _RenamedAgentsUnpickler(io.BytesIO(blob)).load()
        except Exception:  # noqa: BLE001 - SB3 deserialises (or warns about) it as before
            continue
    return algo_class.load(str(path), device="cpu", custom_objects=custom or None)


def env_id_of(env) -> str | None:
    """Registered id of ``env`` (from its spec, else from its class's entry point)."""
    spec = getattr(env, "spec", None)
    if spec is not None and getattr(spec, "id", None):
        return spec.id
    from evgym.envs import ENV_IDS

    cls = type(getattr(env, "unwrapped", env))
    entry = f"{cls.__module__}:{cls.__name__}"
    for env_id, (single, vector) in ENV_IDS.items():
        if entry in (single, vector):
            return env_id
    return None


def _pretrained_dir(algo: str, env_id: str | None) -> tuple[Path | None, str | None]:
    """(folder, preset name) of the bundled policy for ``algo`` on ``env_id``."""
    for name, preset in presets().items():
        if preset["algo"] == algo and preset["env"] == env_id:
            return PRETRAINED_DIR / name, name
    return None, None


def resolve_model_path(algo: str, path: str | None, env_id: str | None) -> Path:
    """The model file of ``algo:path`` (a .zip, or a folder with model.zip)."""
    if path is None:
        folder, preset = _pretrained_dir(algo, env_id)
        if folder is None:
            raise ValueError(
                f"no pretrained {algo} policy is defined for env {env_id or '(unknown id)'}: "
                f"pass a trained model as '{algo}:PATH' (train one with `evgym train --env "
                f"{env_id or 'ID'} --algo {algo} --out DIR`, then use '{algo}:DIR')")
        model = folder / MODEL_FILE
        if not model.is_file():
            raise ValueError(
                f"the pretrained {algo} policy for {env_id} is not bundled (no {model}); "
                f"train it with `evgym train --preset {preset} --out {folder}` (documented to "
                f"finish within 30 minutes on 2 CPU cores), or pass '{algo}:PATH' to a "
                "trained model")
        return model
    p = Path(path).expanduser()
    if p.is_dir():
        if (p / MODEL_FILE).is_file():
            return p / MODEL_FILE
        raise ValueError(f"{p} is a folder without {MODEL_FILE}; pass the model .zip "
                         f"or a training output folder ('{algo}:DIR')")
    if not p.is_file() and p.with_suffix(".zip").is_file():
        p = p.with_suffix(".zip")
    if not p.is_file():
        raise ValueError(f"model file not found: {path} (spec '{algo}:{path}')")
    if p.suffix.lower() != ".zip":
        raise ValueError(f"{p} is not a saved SB3 model (a .zip); pass the model .zip or a "
                         f"training output folder ('{algo}:DIR')")
    return p


def check_trained_algo(report: Mapping, algo: str, path: Path) -> None:
    """A model trained with one algorithm cannot be loaded as another: say so before
    any run, from the training report beside it (nothing is checked without one)."""
    trained = report.get("algo")
    if trained and str(trained).lower() != algo:
        raise ValueError(f"{path} was trained with {str(trained).upper()} (its "
                         f"report.json); use '{str(trained).lower()}:{path}', not "
                         f"'{algo}:...'")


def _training_report(model_path: Path) -> dict:
    """report.json of the training folder of ``model_path`` (its folder or the parent)."""
    for folder in (model_path.parent, model_path.parent.parent):
        f = folder / REPORT_FILE
        if f.is_file():
            try:
                return json.loads(f.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                return {}
    return {}


# training env kwargs that shape the policy's observation or action space, or what
# its action does: an env for the policy is made with the values it was trained with
POLICY_SPACE_KWARGS = ("n_power_levels", "preview_s", "route_preview_s",
                       "mode_engine_min_power_w")


def _space_kwargs(report: Mapping) -> dict:
    """Those of :data:`POLICY_SPACE_KWARGS` that the training env of ``report`` set."""
    trained_kw = report.get("training", {}).get("env_kwargs", {})
    return {k: trained_kw[k] for k in POLICY_SPACE_KWARGS if k in trained_kw}


def policy_env_kwargs(spec: str, env_id: str) -> dict:
    """Env kwargs a spec's policy needs, before an env exists: its ``action_mode``
    and whichever of :data:`POLICY_SPACE_KWARGS` its training env set.

    Read from the training report beside the model; ``{}`` where it is not known.
    """
    algo, _, arg = spec.partition(":")
    path = resolve_model_path(algo.strip().lower(), arg or None, env_id)
    report = _training_report(path)
    check_trained_algo(report, algo.strip().lower(), path)
    trained_env = report.get("env_id")
    if trained_env and env_id and trained_env != env_id:
        raise ValueError(f"{path} (spec '{spec}') was trained on {trained_env}; it cannot "
                         f"drive {env_id}")
    mode = report.get("action_mode")
    return {**({"action_mode": mode} if mode else {}), **_space_kwargs(report)}


class SB3Agent(Agent):
    """A saved SB3 model acting deterministically in the env it is bound to."""

    algo: ClassVar[str] = "ppo"
    name: ClassVar[str] = "ppo"
    action_mode: ClassVar[str | None] = None  # depends on the model; see policy_env_kwargs
    #: torch intra-op threads set when a model loads (None: leave torch's setting).
    #: One thread is fastest for these small MLPs and avoids torch's thread pool
    #: spin-waiting on busy shared cores (measured: ~7 ms per softmax with the
    #: default pool on 2 loaded cores, i.e. ~10 s per UDDS episode).
    torch_threads: ClassVar[int | None] = 1

    def __init__(self, env, arg: str | None = None, **kwargs: Any):
        super().__init__(env, **kwargs)
        if self.torch_threads is not None:
            import torch

            torch.set_num_threads(self.torch_threads)
        self.env_id = env_id_of(env)
        self.model_path = resolve_model_path(self.algo, arg, self.env_id)
        self.report = _training_report(self.model_path)
        check_trained_algo(self.report, self.algo, self.model_path)
        try:
            self.model = load_sb3_model(_algo_class(self.algo), self.model_path)
        except Exception as exc:  # a zip of another algorithm, a corrupt file, ...
            raise ValueError(f"cannot load {self.model_path} as a {self.algo.upper()} model "
                             f"({type(exc).__name__}: {exc})") from exc
        self._check_spaces(env)
        self.obs_normalizer = self._load_normalizer()

    def _check_spaces(self, env) -> None:
        trained_mode = self.report.get("action_mode")
        trained_env = self.report.get("env_id")
        where = f"{self.model_path}" + (f" (trained on {trained_env}" + (
            f", action_mode {trained_mode!r})" if trained_mode else ")") if trained_env else "")
        if env.action_space != self.model.action_space:
            hint = (f"; make the env with action_mode={trained_mode!r}" if trained_mode else "")
            raise ValueError(f"{where}: the model acts in {self.model.action_space}, the env's "
                             f"action space is {env.action_space}{hint}")
        shaping = _space_kwargs(self.report)
        make_with = ", ".join(f"{k}={v!r}" for k, v in shaping.items())
        core = getattr(getattr(env, "unwrapped", env), "core", None)
        for key, value in shaping.items():
            have = getattr(core, key, None)
            if have is not None and not np.array_equal(np.asarray(have, dtype=float),
                                                       np.asarray(value, dtype=float)):
                raise ValueError(f"{where}: the model was trained with {key}={value!r}, the "
                                 f"env has {key}={have!r}; make the env with {make_with}")
        if env.observation_space.shape != self.model.observation_space.shape:
            hint = (f"make the env with {make_with}" if shaping
                    else "same preview_s / route_preview_s as in training?")
            raise ValueError(f"{where}: the model observes shape "
                             f"{self.model.observation_space.shape}, the env gives "
                             f"{env.observation_space.shape} ({hint})")

    def _load_normalizer(self):
        f = self.model_path.parent / VECNORMALIZE_FILE
        if not f.is_file():
            return None
        with open(f, "rb") as fh:
            vecnorm = _RenamedAgentsUnpickler(fh).load()
        return vecnorm if getattr(vecnorm, "norm_obs", False) else None

    def act(self, obs: np.ndarray, info: dict):
        x = np.asarray(obs, dtype=np.float32)
        if self.obs_normalizer is not None:
            x = self.obs_normalizer.normalize_obs(x).astype(np.float32)
        action, _ = self.model.predict(x, deterministic=True)
        return action


class PPOAgent(SB3Agent):
    algo = "ppo"
    name = "ppo"


class SACAgent(SB3Agent):
    algo = "sac"
    name = "sac"


class DQNAgent(SB3Agent):
    algo = "dqn"
    name = "dqn"


register_agent("ppo", PPOAgent, argument="PATH")
register_agent("sac", SACAgent, argument="PATH")
register_agent("dqn", DQNAgent, argument="PATH")
