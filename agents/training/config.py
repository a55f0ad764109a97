"""The training configuration: RL-Zoo-style YAML, validated by :mod:`evgym.config`.

A config file (default ``configs/agents/sb3.yaml``) holds one section per env id
and algorithm, and named presets (:func:`load_config`); :func:`resolve_config`
merges a section, a preset and the command-line overrides into a
:class:`TrainConfig`. Every section and preset is checked by
:func:`evgym.config.from_mapping` against a schema dataclass built for its
algorithm and env (:func:`section_schema`: the keys of :data:`SECTION_KEYS`,
the algorithm's constructor arguments, the env's keyword arguments), so that an
unknown key gets a close-match hint and a wrong value an error naming the file
and the dotted key, before anything is built.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import inspect
import math
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from evgym.agents.training.rewards import REWARDS
from evgym.config import ConfigError, close_match, configs_dir, from_mapping, param, read_yaml

ALGOS = ("ppo", "sac", "dqn")
DEFAULT_TRAIN_CYCLES = ("wltc3b",)
DEFAULT_EVAL_CYCLES = ("udds", "hwfet", "us06")


def default_config_path() -> Path:
    return configs_dir() / "agents" / "sb3.yaml"


def algo_class(algo: str):
    """The stable-baselines3 class of ``algo`` (one of :data:`ALGOS`)."""
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "dqn": sb3.DQN}[algo]


# Keys of an algorithm section besides the algorithm's own constructor arguments.
SECTION_KEYS = {
    "policy": "policy class name (MlpPolicy)",
    "n_timesteps": "total env steps",
    "n_envs": "envs in the native vector env",
    "normalize": "VecNormalize: false, true, or {norm_obs, norm_reward, clip_obs, clip_reward}",
    "env_kwargs": "keyword arguments of the env (action_mode, cycles, random_segment, ...)",
    "eval_env_kwargs": "overrides of env_kwargs for the evaluation env (cycles, ...)",
    "eval_freq": "evaluate every this many env steps (0: never)",
    "checkpoint_freq": "checkpoint every this many env steps (0: never)",
    "max_minutes": "stop training after this wall time, then save (null: no limit)",
    "policy_kwargs": "policy keyword arguments (net_arch, activation_fn: tanh|relu|...)",
    "reward": "training reward: env (the env's own), soc-dense or soc-costate (Volt, see "
              "SocDenseReward, SocCostateReward)",
    "pretrain": "Volt only, PPO in action mode 'control' or SAC in 'continuous': DAgger "
                "imitation of the DP before training, a mapping of "
                "evgym.agents.imitation.PRETRAIN_DEFAULTS' keys (or true)",
    "bootstrap_on_terminate": "treat terminations as truncations when bootstrapping "
                              "(see SB3VecEnv)",
    "terminal_penalty": "reward units subtracted on a terminating step (see SB3VecEnv)",
    "final_model": "which model becomes model.zip: last (the last one trained) or best (the "
                   "best on the evaluation cycles during training; set "
                   "eval_env_kwargs.cycles to cycles you do not score on)",
}
PRESET_KEYS = {"env": "env id", "algo": "ppo, sac or dqn", "seed": "random seed",
               "description": "one line shown by the report"}
# Constructor arguments the trainer sets itself.
_RESERVED = {"self", "policy", "env", "tensorboard_log", "verbose", "seed", "device",
             "_init_setup_model", "policy_kwargs"}
NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward")
ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "gelu", "silu")
SECTION_DEFAULTS: dict[str, Any] = {
    "policy": "MlpPolicy", "n_timesteps": 100_000, "n_envs": 8, "normalize": False,
    "env_kwargs": {}, "eval_env_kwargs": {}, "eval_freq": 20_000, "checkpoint_freq": 50_000,
    "max_minutes": None, "policy_kwargs": {}, "reward": "env", "bootstrap_on_terminate": False,
    "terminal_penalty": 0.0, "pretrain": None, "final_model": "last",
}
# section keys that hold a count (an integral float such as 3.0e+5 is taken as an int)
_COUNT_KEYS = {"n_timesteps": 1, "n_envs": 1, "eval_freq": 0, "checkpoint_freq": 0}


def algo_arguments(algo: str) -> list[str]:
    """Constructor arguments of ``algo`` that a config section may set."""
    params = inspect.signature(algo_class(algo).__init__).parameters
    return [p for p in params if p not in _RESERVED]


def resolve_env_id(env_id: str) -> str:
    """A registered env id (``VoltPHEV-v0`` -> ``evgym/VoltPHEV-v0``); clear error otherwise."""
    import evgym  # noqa: F401  (registers the ids)

    if env_id in gym.registry:
        return env_id
    if f"evgym/{env_id}" in gym.registry:
        return f"evgym/{env_id}"
    ids = [i for i in gym.registry if i.startswith("evgym/")]
    raise ConfigError(f"unknown env id '{env_id}'{close_match(env_id, ids)} (evgym ids: "
                      f"{', '.join(sorted(ids))})")


def env_arguments(env_id: str) -> list[str]:
    """Keyword arguments of the vector env of ``env_id`` (what env_kwargs may set)."""
    from gymnasium.envs.registration import load_env_creator

    spec = gym.spec(env_id)
    entry = spec.vector_entry_point or spec.entry_point
    creator = load_env_creator(entry) if isinstance(entry, str) else entry
    params = inspect.signature(creator).parameters
    return [p for p in params if p not in ("self", "num_envs", "render_mode")]


# --------------------------------------------------------------------------- value checks
# Each returns None for a valid value, else what the key expects (evgym.config.param's
# ``check``: the error reads "<file>: key '<key>' must be <expected>, got <value>").


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _hp_int(lo: int):
    def check(v):
        if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                or v != int(v) or v < lo):
            return f"an integer >= {lo}"
        return None
    return check


def _hp_float(lo: float, hi: float = math.inf, lo_open: bool = False, none_ok: bool = False):
    def check(v):
        if v is None and none_ok:
            return None
        ok = _is_number(v) and (v > lo if lo_open else v >= lo) and v <= hi
        if ok:
            return None
        span = (f"in {'(' if lo_open else '['}{lo:g}, {hi:g}]" if math.isfinite(hi)
                else f"{'>' if lo_open else '>='} {lo:g}")
        return f"a number {span}" + (" or null" if none_ok else "")
    return check


def _hp_bool(v):
    return None if isinstance(v, bool) else "true or false"


def _hp_mapping(v):
    return None if v is None or isinstance(v, Mapping) else "a mapping or null"


def _float_or_none(text: str):
    try:
        return float(text)
    except ValueError:
        return None


def _hp_ent_coef(v):
    if _is_number(v) and v >= 0:
        return None
    if isinstance(v, str) and (v == "auto" or (v.startswith("auto_")
                                               and _hp_float(0, lo_open=True)(
                                                   _float_or_none(v[5:])) is None)):
        return None
    return "a number >= 0, or 'auto' / 'auto_<initial value>' (SAC)"


def _hp_target_entropy(v):
    return None if v == "auto" or _is_number(v) else "a number or 'auto'"


def _hp_train_freq(v):
    if _hp_int(1)(v) is None:
        return None
    if (isinstance(v, (list, tuple)) and len(v) == 2 and _hp_int(1)(v[0]) is None
            and v[1] in ("step", "episode")):
        return None
    return "an integer >= 1 or [n, 'step' | 'episode']"


def _hp_schedule(v):
    if isinstance(v, str) and v.startswith("lin_") and _float_or_none(v[4:]) is not None:
        return None
    if _is_number(v) and v > 0:
        return None
    return "a positive number or 'lin_<number>'"


def _hp_not_from_yaml(v):
    return "a Python class; it cannot be set from a config file"


# Types and ranges of the SB3 constructor arguments a config section may set
# (SB3's documented meanings; checked here so that a wrong value is a ConfigError
# naming the key, not a TypeError from inside SB3 after training has started).
HYPERPARAMETER_CHECKS: dict[str, Callable[[Any], str | None]] = {
    "n_steps": _hp_int(1), "batch_size": _hp_int(1), "n_epochs": _hp_int(1),
    "buffer_size": _hp_int(1), "learning_starts": _hp_int(0),
    "target_update_interval": _hp_int(1), "gradient_steps": _hp_int(-1),
    "sde_sample_freq": _hp_int(-1), "stats_window_size": _hp_int(1),
    "gamma": _hp_float(0.0, 1.0), "gae_lambda": _hp_float(0.0, 1.0),
    "tau": _hp_float(0.0, 1.0), "exploration_fraction": _hp_float(0.0, 1.0),
    "exploration_initial_eps": _hp_float(0.0, 1.0),
    "exploration_final_eps": _hp_float(0.0, 1.0),
    "learning_rate": _hp_schedule,
    "clip_range": _hp_schedule, "clip_range_vf": _hp_float(0.0, lo_open=True, none_ok=True),
    "target_kl": _hp_float(0.0, lo_open=True, none_ok=True),
    "vf_coef": _hp_float(0.0), "max_grad_norm": _hp_float(0.0, lo_open=True),
    "ent_coef": _hp_ent_coef, "target_entropy": _hp_target_entropy,
    "train_freq": _hp_train_freq, "normalize_advantage": _hp_bool, "use_sde": _hp_bool,
    "use_sde_at_warmup": _hp_bool, "optimize_memory_usage": _hp_bool,
    "rollout_buffer_kwargs": _hp_mapping, "replay_buffer_kwargs": _hp_mapping,
    "rollout_buffer_class": _hp_not_from_yaml, "replay_buffer_class": _hp_not_from_yaml,
    "action_noise": _hp_not_from_yaml,
}


# --------------------------------------------------------------------------- schemas


@dataclasses.dataclass(frozen=True)
class NormalizeOptions:
    """The ``normalize`` mapping: SB3 ``VecNormalize`` arguments (SB3's defaults)."""

    norm_obs: bool = True
    norm_reward: bool = True
    clip_obs: float = param(10.0, lo=0.0, doc="observations are clipped to +-clip_obs")
    clip_reward: float = param(10.0, lo=0.0, doc="rewards are clipped to +-clip_reward")


@dataclasses.dataclass(frozen=True)
class PolicyActivation:
    """The ``activation_fn`` of ``policy_kwargs`` (its other keys go to SB3 unchecked)."""

    activation_fn: Literal[ACTIVATIONS] | None = None  # type: ignore[valid-type]


# what a preset must name before the rest of it can be checked
PresetHead = dataclasses.make_dataclass(
    "a preset", [("env", str), ("algo", Literal[ALGOS])], frozen=True)


def _field(key: str, tp: Any, check=None):
    return (key, tp, param(None, check=check, doc=SECTION_KEYS.get(key, "")))


@functools.cache
def env_kwargs_schema(env_id: str) -> type:
    """The keyword arguments of ``env_id``'s vector env as a schema dataclass."""
    return dataclasses.make_dataclass(
        f"the arguments of {env_id}",
        [(name, Any, dataclasses.field(default=None)) for name in env_arguments(env_id)],
        frozen=True)


@functools.cache
def section_schema(env_id: str, algo: str, preset: bool = False) -> type:
    """The schema of an algorithm section (or, with ``preset``, of a preset: the
    section's keys plus :data:`PRESET_KEYS`) for ``env_id`` and ``algo``."""
    env_args = env_kwargs_schema(env_id)
    fields = [
        _field("policy", str),
        *[_field(k, Any, _hp_int(lo)) for k, lo in _COUNT_KEYS.items()],
        _field("normalize", bool | NormalizeOptions | None),
        _field("env_kwargs", env_args | None),
        _field("eval_env_kwargs", env_args | None),
        _field("max_minutes", Any, _hp_float(0.0, lo_open=True, none_ok=True)),
        _field("policy_kwargs", dict | None),
        _field("reward", Literal[REWARDS]),
        _field("pretrain", bool | dict | None),
        _field("bootstrap_on_terminate", bool),
        _field("terminal_penalty", Any, _hp_float(0.0)),
        _field("final_model", Literal["last", "best"]),
    ]
    for arg in algo_arguments(algo):
        check = HYPERPARAMETER_CHECKS.get(arg)
        if arg == "ent_coef" and algo != "sac":  # 'auto' is SAC's only
            check = _hp_float(0.0)
        fields.append((arg, Any, param(None, check=check, doc=f"{algo} constructor argument")))
    name = f"{algo} on {env_id}"
    if preset:
        fields += [("env", str, param(None)), ("algo", str, param(None)),
                   ("seed", Any, param(None, check=_hp_int(0), doc="random seed")),
                   ("description", str, param(None, doc=PRESET_KEYS["description"]))]
        name = f"a preset of {name}"
    return dataclasses.make_dataclass(name, fields, frozen=True)


def _counts(section: dict) -> dict:
    """The count keys as ints (the schema has checked that they are integral)."""
    for key in _COUNT_KEYS:
        if key in section:
            section[key] = int(section[key])
    return section


def validate_section(section: Any, env_id: str, algo: str, source: str,
                     prefix: str = "") -> dict:
    """Check an algorithm section of file ``source`` (at dotted key ``prefix``)
    against :func:`section_schema`; returns a copy (counts as ints)."""
    if not isinstance(section, Mapping):
        raise ConfigError(f"{source}: key '{prefix}' must be a mapping of hyperparameters, "
                          f"got {section!r}")
    from_mapping(section_schema(env_id, algo), section, source=source, prefix=prefix)
    _check_activation(section, source, prefix)
    return _counts(copy.deepcopy(dict(section)))


def _check_activation(section: Mapping, source: str, prefix: str) -> None:
    pk = section.get("policy_kwargs") or {}
    if "activation_fn" in pk:
        key = f"{prefix}.policy_kwargs" if prefix else "policy_kwargs"
        from_mapping(PolicyActivation, {"activation_fn": pk["activation_fn"]}, source=source,
                     prefix=key)


_ALGORITHM_SECTIONS = dataclasses.make_dataclass(
    "the algorithms of an env id", [(a, Any, dataclasses.field(default=None)) for a in ALGOS],
    frozen=True)


def load_config(path: str | Path | None = None) -> dict:
    """Read and validate an agents config file (default ``configs/agents/sb3.yaml``).

    Layout (RL Zoo style, one section per env id and algorithm)::

        evgym/VoltPHEV-v0:
          ppo:
            policy: MlpPolicy
            n_timesteps: 300000
            n_envs: 16
            normalize: {norm_obs: false, norm_reward: true}
            env_kwargs: {action_mode: mode, cycles: [wltc3b], random_segment: true}
            learning_rate: 3.0e-4     # or lin_3.0e-4 (linear decay to 0)
            n_steps: 256
            ...
        presets:
          volt-ppo-mode:
            env: evgym/VoltPHEV-v0
            algo: ppo
            seed: 0
            n_timesteps: 600000       # any section key overrides the section

    Every key is checked (:func:`section_schema`); an error names the file and the
    dotted key, with a close-match hint for unknown keys, env ids and algorithms.
    """
    path = Path(path) if path is not None else default_config_path()
    data = read_yaml(path)
    src = str(path)
    out: dict = {"presets": {}, "sections": {}, "source": src}
    for top, body in data.items():
        if top == "presets":
            if not isinstance(body, Mapping):
                raise ConfigError(f"{src}: key 'presets' must be a mapping of preset names, "
                                  f"got {body!r}")
            for name, preset in body.items():
                out["presets"][str(name)] = _validate_preset(preset, src, f"presets.{name}")
            continue
        try:
            env_id = resolve_env_id(str(top))
        except ConfigError as exc:
            raise ConfigError(f"{src}: top-level key '{top}': {exc} (or 'presets')") from None
        if not isinstance(body, Mapping):
            raise ConfigError(f"{src}: key '{top}' must map algorithm names "
                              f"({', '.join(ALGOS)}) to hyperparameters")
        from_mapping(_ALGORITHM_SECTIONS, body, source=src, prefix=str(top))
        for algo, section in body.items():
            out["sections"][(env_id, algo)] = validate_section(section, env_id, algo, src,
                                                               f"{top}.{algo}")
    return out


def _validate_preset(preset: Any, source: str, prefix: str) -> dict:
    if not isinstance(preset, Mapping):
        raise ConfigError(f"{source}: key '{prefix}' must be a mapping, got {preset!r}")
    head = from_mapping(PresetHead, {k: preset[k] for k in ("env", "algo") if k in preset},
                        source=source, prefix=prefix)
    try:
        env_id = resolve_env_id(head.env)
    except ConfigError as exc:
        raise ConfigError(f"{source}: key '{prefix}.env': {exc}") from None
    from_mapping(section_schema(env_id, head.algo, preset=True), preset, source=source,
                 prefix=prefix)
    _check_activation(preset, source, prefix)
    meta = {k: preset[k] for k in PRESET_KEYS if k in preset}
    rest = {k: v for k, v in preset.items() if k not in PRESET_KEYS}
    if "seed" in meta:
        meta["seed"] = int(meta["seed"])
    return {**meta, "env": env_id, "overrides": _counts(copy.deepcopy(rest))}


@dataclasses.dataclass
class TrainConfig:
    """Everything :func:`train` needs, resolved from the YAML and the command line."""

    env_id: str
    algo: str
    seed: int = 0
    preset: str | None = None
    description: str = ""
    source: str = ""
    section: dict = dataclasses.field(default_factory=dict)
    #: the command-line options besides env/algo/preset/seed that shaped it
    #: (``--config``, ``--steps``, ``--num-envs``, ``--max-minutes``), for the report
    cli_options: dict = dataclasses.field(default_factory=dict)

    def get(self, key: str):
        value = self.section.get(key, SECTION_DEFAULTS.get(key))
        return copy.deepcopy(value)

    @property
    def hyperparams(self) -> dict:
        """The algorithm's own constructor arguments."""
        return {k: copy.deepcopy(v) for k, v in self.section.items() if k not in SECTION_KEYS}

    @property
    def env_kwargs(self) -> dict:
        kwargs = self.get("env_kwargs") or {}
        kwargs.setdefault("cycles", list(DEFAULT_TRAIN_CYCLES))
        return kwargs

    @property
    def eval_env_kwargs(self) -> dict:
        kwargs = self.env_kwargs
        kwargs.update({"cycles": list(DEFAULT_EVAL_CYCLES), "random_segment": False})
        kwargs.update(self.get("eval_env_kwargs") or {})
        return kwargs

    def as_yaml_mapping(self) -> dict:
        """The resolved configuration in the config-file layout (valid ``--config``)."""
        section = {k: v for k, v in SECTION_DEFAULTS.items()}
        section.update(copy.deepcopy(self.section))
        section["env_kwargs"] = self.env_kwargs
        section["eval_env_kwargs"] = self.get("eval_env_kwargs") or {}
        return {self.env_id: {self.algo: plain(section)}}


def plain(obj):
    """``obj`` with plain Python types (str keys, lists, no NumPy scalars): YAML/JSON-safe."""
    if isinstance(obj, Mapping):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _check_int(value, where: str, lo: int) -> int:
    expected = _hp_int(lo)(value)
    if expected is not None:
        raise ConfigError(f"{where} must be {expected}, got {value!r}")
    return int(value)


def stderr_line(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def resolve_config(env_id: str | None = None, algo: str | None = None, *,
                   preset: str | None = None, config: str | Path | None = None,
                   steps: int | None = None, seed: int | None = None,
                   num_envs: int | None = None, max_minutes: float | None = None) -> TrainConfig:
    """Merge config file section, preset and command-line overrides into a TrainConfig.

    Presets are looked up in ``config`` and then in the bundled default config.
    """
    cfg = load_config(config)
    default = cfg if config is None else None
    meta: dict = {}
    overrides: dict = {}
    if preset is not None:
        presets = dict(cfg["presets"])
        if default is None:
            default = load_config(None)
            presets = {**default["presets"], **presets}
        if preset not in presets:
            raise ConfigError(f"unknown preset '{preset}'{close_match(preset, presets)} (presets: "
                              f"{', '.join(sorted(presets)) or 'none'})")
        p = presets[preset]
        if env_id is not None and resolve_env_id(env_id) != p["env"]:
            raise ConfigError(f"--env {env_id} disagrees with preset '{preset}' ({p['env']}); "
                              "leave --env out or pick another preset")
        if algo is not None and algo != p["algo"]:
            raise ConfigError(f"--algo {algo} disagrees with preset '{preset}' ({p['algo']})")
        env_id, algo = p["env"], p["algo"]
        meta = p
        overrides = p["overrides"]
    if env_id is None or algo is None:
        raise ConfigError("give --env ID and --algo {ppo,sac,dqn}, or --preset NAME")
    if algo not in ALGOS:
        raise ConfigError(f"unknown algorithm '{algo}'{close_match(algo, ALGOS)} (one of "
                          f"{', '.join(ALGOS)})")
    env_id = resolve_env_id(env_id)
    section = cfg["sections"].get((env_id, algo))
    if section is None and default is not None and default is not cfg:
        section = default["sections"].get((env_id, algo))
    if section is None:
        stderr_line(f"train: no {algo} section for {env_id} in {cfg['source']}; using SB3 defaults")
        section = {}
    section = copy.deepcopy(section)
    for key, value in overrides.items():
        if key in ("env_kwargs", "eval_env_kwargs") and isinstance(value, Mapping):
            section[key] = {**(section.get(key) or {}), **value}
        else:
            section[key] = copy.deepcopy(value)
    if steps is not None:
        section["n_timesteps"] = _check_int(steps, "--steps", 1)
    if num_envs is not None:
        section["n_envs"] = _check_int(num_envs, "--num-envs", 1)
    if max_minutes is not None:
        if not max_minutes > 0:
            raise ConfigError(f"--max-minutes must be positive, got {max_minutes!r}")
        section["max_minutes"] = float(max_minutes)
    cli = {"--config": None if config is None else str(config), "--steps": steps,
           "--num-envs": num_envs, "--max-minutes": max_minutes}
    return TrainConfig(env_id=env_id, algo=algo,
                       seed=int(seed if seed is not None else meta.get("seed", 0)),
                       preset=preset, description=str(meta.get("description", "")),
                       source=cfg["source"], section=section,
                       cli_options={k: v for k, v in cli.items() if v is not None})


def presets(config: str | Path | None = None) -> dict[str, dict]:
    """Named presets of a config file (default: the bundled one)."""
    return load_config(config)["presets"]


# --------------------------------------------------------------------------- resolved values


def schedule(value, where: str = "learning_rate"):
    """A float, or ``"lin_X"``: linear decay from X to 0 over training (RL Zoo)."""
    if isinstance(value, str) and value.startswith("lin_"):
        try:
            x0 = float(value[4:])
        except ValueError:
            raise ConfigError(f"{where} = {value!r}: expected lin_<number>") from None
        return lambda progress_remaining: progress_remaining * x0
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ConfigError(f"{where} must be a positive number or 'lin_<number>', got {value!r}")
    return float(value)


def policy_kwargs(pk: Mapping) -> dict:
    """``policy_kwargs`` for SB3: the activation's name replaced by its torch class."""
    import torch.nn as nn

    out = dict(pk)
    act = out.get("activation_fn")
    if act is not None:
        out["activation_fn"] = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU,
                                "leaky_relu": nn.LeakyReLU, "gelu": nn.GELU,
                                "silu": nn.SiLU}[act]
    return out


def normalize_kwargs(norm) -> dict | None:
    """VecNormalize arguments of a ``normalize`` value (``None``: no normalization)."""
    if not norm:
        return None
    kwargs = {"norm_obs": True, "norm_reward": True}
    if isinstance(norm, Mapping):
        kwargs.update(norm)
    return kwargs
