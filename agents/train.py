"""Train stable-baselines3 agents (PPO, SAC, DQN) on the evgym envs.

The pieces, each usable on its own:

- :class:`SB3VecEnv`: a native :class:`gymnasium.vector.VectorEnv` (one batched
  physics step for N envs) behind SB3's :class:`~stable_baselines3.common.vec_env.VecEnv`
  API, with SB3's autoreset semantics (see the class docstring);
- :func:`load_config` / :func:`resolve_config`: RL-Zoo-style hyperparameters from
  YAML (``configs/agents/sb3.yaml``: per env id, per algorithm; plus named
  presets), validated with close-match hints;
- :func:`train`: builds the training and the held-out evaluation envs, trains
  with periodic evaluation, checkpoints, logs, and writes the final model and a
  report (``report.json``, ``report.md``) that names the training and the
  evaluation cycles.

Command line (``evgym train``, :mod:`evgym.commands.train`)::

    evgym train --preset volt-ppo-mode [--out DIR]
    evgym train --env evgym/Bolt2Speed-v0 --algo sac [--config my.yaml] [--steps N]
                [--seed S] [--num-envs N] [--out DIR]

Output folder::

    model.zip            final model (``PPO.load``; ``make_agent("ppo:DIR", env)``)
    vecnormalize.pkl     VecNormalize statistics (only with ``normalize``)
    best_model.zip       best model on the evaluation cycles (EvalCallback)
    checkpoints/         periodic checkpoints (``checkpoint_freq``)
    eval/evaluations.npz EvalCallback history
    logs/                progress.csv (+ TensorBoard event files when installed)
    config.yaml          the resolved configuration (valid input for ``--config``)
    report.json, report.md

Training and evaluation cycles are kept apart by default: training on WLTC
class 3b, in random segments, evaluation on whole UDDS, HWFET and US06, one
deterministic episode per cycle. The report says which were used, and warns
when they overlap.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import importlib.util
import inspect
import json
import math
import platform
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv

from evgym.config import ConfigError, configs_dir, read_yaml

ALGOS = ("ppo", "sac", "dqn")
DEFAULT_TRAIN_CYCLES = ("wltc3b",)
DEFAULT_EVAL_CYCLES = ("udds", "hwfet", "us06")
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
MODEL_FILE = "model.zip"
VECNORMALIZE_FILE = "vecnormalize.pkl"
REPORT_FILE = "report.json"

# Info keys the evaluation env passes on (per-cycle metrics); training envs pass none.
EVAL_INFO_KEYS = ("fuel_g", "batt_energy_j", "soc", "speed_mps", "switched",
                  "engine_started", "shifted", "cycle")
REWARDS = ("env", "soc-dense", "soc-costate")


def default_config_path() -> Path:
    return configs_dir() / "agents" / "sb3.yaml"


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _algo_class(algo: str):
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "dqn": sb3.DQN}[algo]


# =========================================================================== VecEnv adapter


def _split_infos(infos: Mapping, n: int, keys: Sequence[str] | None) -> list[dict]:
    """Gymnasium vector infos (dict of arrays + ``_key`` masks) -> one dict per env.

    ``keys=None`` keeps every key; nested dicts (``infos["rewards"]``) stay nested.
    """
    out: list[dict] = [{} for _ in range(n)]
    for key, value in infos.items():
        if key.startswith("_") or (keys is not None and key not in keys):
            continue
        mask = infos.get(f"_{key}")
        if isinstance(value, Mapping):
            for i, sub in enumerate(_split_infos(value, n, None)):
                if mask is None or mask[i]:
                    out[i][key] = sub
            continue
        arr = np.asarray(value)
        for i in range(n):
            if mask is None or mask[i]:
                x = arr[i]
                out[i][key] = x.item() if isinstance(x, np.generic) else x
    return out


class SB3VecEnv(VecEnv):
    """A native Gymnasium ``VectorEnv`` as an SB3 ``VecEnv``.

    Autoreset semantics. SB3 resets an env *in the step* that ends its episode:
    that step returns ``done[i] = True``, the *first observation of the next
    episode*, and the real last observation in ``infos[i]["terminal_observation"]``
    (``infos[i]["TimeLimit.truncated"]`` says it was a truncation, so that
    off-policy and GAE bootstrapping use the terminal observation's value). The
    evgym vector envs use Gymnasium's ``AutoresetMode.NEXT_STEP`` instead (the
    *next* step resets, ignoring its action, and returns reward 0). Wrapping
    NEXT_STEP naively would hand SB3 a fake zero-reward transition per episode
    and the terminal observation as if it were a reset. So this adapter, after
    each step, resets the envs that just ended at once through
    ``reset(options={"reset_mask": done})`` (which the evgym envs, and Gymnasium's
    own vector envs, support in every autoreset mode; a masked reset also clears
    the pending NEXT_STEP autoreset). The episode draws (cycle, segment, SOC, ...)
    come from each env's own generator, as the env's own autoreset would draw
    them. Envs in ``AutoresetMode.SAME_STEP`` are passed through, with
    ``terminal_observation`` taken from ``infos["final_obs"]``.

    Parameters
    ----------
    venv:
        The Gymnasium vector env (e.g. ``gymnasium.make_vec(id, num_envs=N,
        vectorization_mode="vector_entry_point")``).
    info_keys:
        Vector-info keys copied into SB3's per-env info dicts (``None``: all;
        default none, since splitting dozens of arrays per step costs time).
        ``terminal_observation`` and ``TimeLimit.truncated`` are always set.
    per_env_options:
        Optional reset options for each env, applied at every reset of that env
        (initial and automatic), e.g. ``[{"cycle": "udds"}, {"cycle": "hwfet"}]``
        to pin each env of an evaluation env to one cycle. Needs ``reset_mask``
        support (not available in SAME_STEP mode).
    reward_transform:
        Optional ``f(reward, infos, terminated, truncated, reset_infos) -> reward``
        (with a ``reset(reset_infos)`` method) that rebuilds the reward from the
        infos, e.g. :class:`SocDenseReward`.
    bootstrap_on_terminate:
        Report terminations as ``TimeLimit.truncated`` too, so that SB3 bootstraps
        from the terminal observation's value: for an env whose termination is
        not the end of the task. The Volt env terminates at the battery floor
        (SOC 0.15, 0.02 below the CS target), yet the trip goes on; with a
        terminal value of 0 a learner finds that draining the battery ends the
        costs early (the env's SOC correction charges the deficit only, not the
        rest of the trip). ``infos[i]["terminated"]`` keeps the env's flag.
    terminal_penalty:
        Subtracted from the reward of a terminating step (reward units). With
        ``bootstrap_on_terminate`` it makes reaching the battery floor cost that
        much more than driving on from it; without a penalty, a SOC-neutral
        reward (``soc-dense``) leaves the learner indifferent to it.
    """

    def __init__(self, venv: gym.vector.VectorEnv, *, info_keys: Sequence[str] | None = (),
                 per_env_options: Sequence[Mapping] | None = None,
                 reward_transform: Callable | None = None, bootstrap_on_terminate: bool = False,
                 terminal_penalty: float = 0.0):
        self.venv = venv
        self.reward_transform = reward_transform
        self.bootstrap_on_terminate = bool(bootstrap_on_terminate)
        self.terminal_penalty = float(terminal_penalty)
        mode = venv.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if isinstance(mode, str):
            mode = AutoresetMode(mode)
        self.autoreset_mode = mode
        n = venv.num_envs
        if per_env_options is not None:
            per_env_options = [dict(o) for o in per_env_options]
            if len(per_env_options) != n:
                raise ValueError(f"per_env_options needs one dict per env ({n}), got "
                                 f"{len(per_env_options)}")
            if mode == AutoresetMode.SAME_STEP:
                raise ValueError("per_env_options needs masked resets; a SAME_STEP vector "
                                 "env resets itself")
        self.per_env_options = per_env_options
        self.info_keys = None if info_keys is None else tuple(info_keys)
        self._actions: np.ndarray | None = None
        super().__init__(n, venv.single_observation_space, venv.single_action_space)

    # ---- helpers

    def _option_groups(self, mask: np.ndarray) -> list[tuple[np.ndarray, dict]]:
        """(mask, options) groups of the envs in ``mask`` that share reset options."""
        if self.per_env_options is None:
            return [(mask, {})]
        groups: dict[str, tuple[np.ndarray, dict]] = {}
        for i in np.flatnonzero(mask):
            opts = self.per_env_options[i]
            key = repr(sorted(opts.items()))
            if key not in groups:
                groups[key] = (np.zeros(self.num_envs, dtype=bool), opts)
            groups[key][0][i] = True
        return list(groups.values())

    def _reset_masked(self, obs: np.ndarray, mask: np.ndarray) -> None:
        """Reset the envs in ``mask`` now; write their first observations into ``obs``."""
        for group, opts in self._option_groups(mask):
            new_obs, info = self.venv.reset(options={**opts, "reset_mask": group.copy()})
            obs[group] = np.asarray(new_obs)[group]
            split = _split_infos(info, self.num_envs, self.info_keys)
            for i in np.flatnonzero(group):
                self.reset_infos[i] = split[i]

    # ---- VecEnv API

    def reset(self):
        seeds = self._seeds
        if all(s is None for s in seeds):
            seed = None
        else:
            seed = [None if s is None else int(s) for s in seeds]
        opts = self._options
        if any(opts) and any(o != opts[0] for o in opts):
            raise ValueError("SB3VecEnv: different reset options per env are not supported "
                             "through set_options; use per_env_options")
        base = dict(opts[0]) if opts and opts[0] else {}
        first = dict(self.per_env_options[0]) if self.per_env_options else {}
        obs, info = self.venv.reset(seed=seed, options={**base, **first} or None)
        obs = np.array(obs, copy=True)
        self.reset_infos = _split_infos(info, self.num_envs, self.info_keys)
        if self.per_env_options is not None:
            rest = np.array([o != self.per_env_options[0] for o in self.per_env_options])
            if rest.any():
                self._reset_masked(obs, rest)
        self._reset_seeds()
        self._reset_options()
        if self.reward_transform is not None:
            self.reward_transform.reset(self.reset_infos)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        actions, self._actions = self._actions, None
        obs, reward, terminated, truncated, infos = self.venv.step(actions)
        obs = np.array(obs, copy=True)
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        dones = terminated | truncated
        n = self.num_envs
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            final_obs = infos.get("final_obs")
            step_infos = _split_infos({k: v for k, v in infos.items()
                                       if k not in ("final_obs", "_final_obs", "final_info",
                                                    "_final_info")}, n, self.info_keys)
            final_info = infos.get("final_info")
            finals = (_split_infos(final_info, n, self.info_keys)
                      if isinstance(final_info, Mapping) else None)
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = step_infos[i]
                step_infos[i] = dict(finals[i]) if finals is not None else {}
                step_infos[i]["terminal_observation"] = np.array(final_obs[i], copy=True)
        else:
            step_infos = _split_infos(infos, n, self.info_keys)
            if dones.any():
                for i in np.flatnonzero(dones):
                    step_infos[i]["terminal_observation"] = obs[i].copy()
                self._reset_masked(obs, dones)
        reward = np.asarray(reward, dtype=np.float32)
        if self.reward_transform is not None:
            reward = self.reward_transform(reward, step_infos, terminated, truncated,
                                           self.reset_infos)
        if self.terminal_penalty:
            reward = reward - np.float32(self.terminal_penalty) * terminated
        for i in range(n):
            time_limit = bool(truncated[i] and not terminated[i])
            if terminated[i]:
                step_infos[i]["terminated"] = True
                time_limit = time_limit or self.bootstrap_on_terminate
            step_infos[i]["TimeLimit.truncated"] = time_limit
        return obs, reward, dones, step_infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        if indices is not None and len(self._indices(indices)) != self.num_envs:
            raise ValueError("SB3VecEnv.set_attr sets an attribute of the whole vector env; "
                             "it cannot set it for some envs only")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self):
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)


class SocDenseReward:
    """Volt training reward with the SOC correction spread over the episode.

    The env's reward charges battery energy at 1 J per J each step and adds the
    fuel equivalent of the SOC deficit (``1/cs_efficiency - 1`` per J) only on the
    last step, which a discounted learner (gamma 0.99: a horizon of ~100 steps)
    hardly sees. This transform replaces the ``battery`` and ``soc_correction``
    terms by ``-(soc_before - soc_after) x E_nom / cs_efficiency`` every step.
    Summed over an episode that is ``-(fuel + (soc_0 - soc_end) E_nom / eff)``
    plus penalties: minus the SAE J1711-style SOC-corrected fuel the harness
    reports (an ECMS-like equivalence factor ``1 / cs_efficiency``).

    Used as ``SB3VecEnv(..., reward_transform=SocDenseReward(core))``, which must
    pass the ``soc`` and ``rewards`` infos (``info_keys``). It lives inside the
    adapter, not as a VecEnvWrapper, so that training and evaluation envs keep
    the same wrapper chain (SB3 syncs VecNormalize statistics along it).
    """

    info_keys = ("soc", "rewards")

    def __init__(self, core):
        if not hasattr(core, "batt_nominal_energy_j") or not hasattr(core, "cs_efficiency"):
            raise ConfigError("rewards 'soc-dense' and 'soc-costate' are for the Volt PHEV env "
                              "(they need the battery's nominal energy and the CS efficiency)")
        from evgym.envs.bev_env import ENERGY_UNIT_J

        self.scale = core.batt_nominal_energy_j / core.cs_efficiency / ENERGY_UNIT_J
        self.prev_soc = np.zeros(core.num_envs)

    def reset(self, reset_infos: Sequence[Mapping]) -> None:
        self.prev_soc = np.array([float(info["soc"]) for info in reset_infos])

    def value(self, soc: float) -> float:
        """Reward units the battery holds at ``soc`` (the step reward adds its change)."""
        return soc * self.scale

    def __call__(self, reward: np.ndarray, infos: Sequence[Mapping], terminated: np.ndarray,
                 truncated: np.ndarray, reset_infos: Sequence[Mapping]) -> np.ndarray:
        dones = terminated | truncated
        out = np.zeros(len(infos), dtype=np.float32)
        for i, info in enumerate(infos):
            terms = info["rewards"]
            soc = float(info["soc"])
            out[i] = (terms["fuel"] + terms["switch"] + terms["unmet"]
                      + self.value(soc) - self.value(float(self.prev_soc[i])))
            self.prev_soc[i] = float(reset_infos[i]["soc"]) if dones[i] else soc
        return out


class SocCostateReward(SocDenseReward):
    """``soc-dense`` with the SOC priced as the Volt DP prices the end of a trip.

    The J1711 price of ``soc-dense`` (``1 / cs_efficiency``, 0.30) is below the
    marginal engine-to-battery efficiency of the Volt's good operating points, so a
    policy that sets the engine power itself (``"mode+power"``, ``"control"``)
    earns reward by charging: measured, a DP-imitating PPO policy ran HWFET up to
    SOC 0.40 within 400 k steps. Here the battery at SOC ``s`` is worth
    ``lambda x (s - target) x (1 + band)`` below the target and ``x (1 - band)``
    above it, where ``lambda`` is the DP's costate (marginal fuel per unit SOC of
    ``evgym.agents.dp.dp_volt_cs``, warm, charge sustaining, at the env's ambient
    temperature) averaged over the training cycles, and ``band`` the DP's own
    ``COSTATE_BAND`` (0.25): the terminal cost the DP optimises, spread over the
    trip as the SOC changes. Summed over an episode the reward is ``-(fuel + switch
    + unmet penalties) + V(soc_end) - V(soc_0)`` in reward units. Solving the DP
    takes about 40 s per WLTC 3b.
    """

    def __init__(self, core):
        super().__init__(core)
        from evgym.agents.dp import COSTATE_BAND, dp_volt_cs
        from evgym.envs.bev_env import ENERGY_UNIT_J

        lo, hi = core.ambient_c if core.ambient_c is not None else (None, None)
        if lo is None or lo != hi:
            raise ConfigError("reward 'soc-costate' solves the DP at one ambient temperature: "
                              f"env_kwargs.ambient_c must be a number, got {core.ambient_c}")
        lams = [dp_volt_cs(core.params, c, ambient_c=lo).costate_g_per_soc
                for c in core.cycles]
        if any(lam is None for lam in lams):
            raise ConfigError("reward 'soc-costate': the DP found no costate on "
                              f"{[c.name for c in core.cycles]}")
        self.costate_g_per_soc = float(np.mean(lams))
        self.band = float(COSTATE_BAND)
        self.target = float(core.target_soc)
        self.per_soc = self.costate_g_per_soc * core.fuel_lhv_j_per_g / ENERGY_UNIT_J

    def value(self, soc: float) -> float:
        d = soc - self.target
        return self.per_soc * d * ((1.0 + self.band) if d < 0.0 else (1.0 - self.band))


# =========================================================================== configuration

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
    "pretrain": "Volt PPO in action mode 'control' only: DAgger imitation of the DP before "
                "PPO, a mapping of evgym.agents.imitation.PRETRAIN_DEFAULTS' keys (or true)",
    "bootstrap_on_terminate": "treat terminations as truncations when bootstrapping "
                              "(see SB3VecEnv)",
    "terminal_penalty": "reward units subtracted on a terminating step (see SB3VecEnv)",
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
    "terminal_penalty": 0.0, "pretrain": None,
}


def _hint(key: str, valid) -> str:
    close = difflib.get_close_matches(str(key), list(valid), n=1)
    return f"; did you mean '{close[0]}'?" if close else ""


def algo_arguments(algo: str) -> list[str]:
    """Constructor arguments of ``algo`` that a config section may set."""
    params = inspect.signature(_algo_class(algo).__init__).parameters
    return [p for p in params if p not in _RESERVED]


def resolve_env_id(env_id: str) -> str:
    """A registered env id (``VoltPHEV-v0`` -> ``evgym/VoltPHEV-v0``); clear error otherwise."""
    import evgym  # noqa: F401  (registers the ids)

    if env_id in gym.registry:
        return env_id
    if f"evgym/{env_id}" in gym.registry:
        return f"evgym/{env_id}"
    ids = [i for i in gym.registry if i.startswith("evgym/")]
    raise ConfigError(f"unknown env id '{env_id}'{_hint(env_id, ids)} (evgym ids: "
                      f"{', '.join(sorted(ids))})")


def env_arguments(env_id: str) -> list[str]:
    """Keyword arguments of the vector env of ``env_id`` (what env_kwargs may set)."""
    from gymnasium.envs.registration import load_env_creator

    spec = gym.spec(env_id)
    entry = spec.vector_entry_point or spec.entry_point
    creator = load_env_creator(entry) if isinstance(entry, str) else entry
    params = inspect.signature(creator).parameters
    return [p for p in params if p not in ("self", "num_envs", "render_mode")]


def _check_int(value, where: str, lo: int) -> int:
    expected = _hp_int(lo)(value)
    if expected is not None:
        raise ConfigError(f"{where} must be {expected}, got {value!r}")
    return int(value)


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
    try:
        _schedule(v)
    except ConfigError:
        return "a positive number or 'lin_<number>'"
    return None


def _hp_not_from_yaml(v):
    return "a Python class; it cannot be set from a config file"


def _float_or_none(text: str):
    try:
        return float(text)
    except ValueError:
        return None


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


def validate_section(section: Any, env_id: str, algo: str, where: str) -> dict:
    """Check an algorithm section's keys and simple values; returns a copy."""
    if not isinstance(section, Mapping):
        raise ConfigError(f"{where} must be a mapping of hyperparameters, got {section!r}")
    valid = list(SECTION_KEYS) + algo_arguments(algo)
    out = copy.deepcopy(dict(section))
    for key in out:
        if key not in valid:
            raise ConfigError(f"{where}: unknown key '{key}' for {algo}{_hint(key, valid)} "
                              f"(valid keys: {', '.join(sorted(valid))})")
    for key in ("n_timesteps", "n_envs"):
        if key in out:
            out[key] = _check_int(out[key], f"{where}.{key}", 1)
    for key in ("eval_freq", "checkpoint_freq"):
        if key in out:
            out[key] = _check_int(out[key], f"{where}.{key}", 0)
    if out.get("max_minutes") is not None:
        m = out["max_minutes"]
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not m > 0:
            raise ConfigError(f"{where}.max_minutes must be a positive number or null, "
                              f"got {m!r}")
    if "bootstrap_on_terminate" in out and not isinstance(out["bootstrap_on_terminate"], bool):
        raise ConfigError(f"{where}.bootstrap_on_terminate must be true or false, got "
                          f"{out['bootstrap_on_terminate']!r}")
    if "terminal_penalty" in out:
        tp = out["terminal_penalty"]
        if isinstance(tp, bool) or not isinstance(tp, (int, float)) or not tp >= 0:
            raise ConfigError(f"{where}.terminal_penalty must be a number >= 0, got {tp!r}")
    if "pretrain" in out and not isinstance(out["pretrain"], (bool, Mapping, type(None))):
        raise ConfigError(f"{where}.pretrain must be a mapping (or true / false / null), got "
                          f"{out['pretrain']!r}")
    if "reward" in out and out["reward"] not in REWARDS:
        raise ConfigError(f"{where}.reward must be one of {', '.join(REWARDS)}, got "
                          f"{out['reward']!r}{_hint(out['reward'], REWARDS)}")
    norm = out.get("normalize")
    if isinstance(norm, Mapping):
        for key in norm:
            if key not in NORMALIZE_KEYS:
                raise ConfigError(f"{where}.normalize: unknown key '{key}'"
                                  f"{_hint(key, NORMALIZE_KEYS)} (valid keys: "
                                  f"{', '.join(NORMALIZE_KEYS)})")
    elif norm is not None and not isinstance(norm, bool):
        raise ConfigError(f"{where}.normalize must be true, false or a mapping, got {norm!r}")
    env_args = env_arguments(env_id)
    for name in ("env_kwargs", "eval_env_kwargs"):
        kwargs = out.get(name)
        if kwargs is None:
            continue
        if not isinstance(kwargs, Mapping):
            raise ConfigError(f"{where}.{name} must be a mapping, got {kwargs!r}")
        for key in kwargs:
            if key not in env_args:
                raise ConfigError(f"{where}.{name}: unknown argument '{key}' of {env_id}"
                                  f"{_hint(key, env_args)} (valid: {', '.join(env_args)})")
    pk = out.get("policy_kwargs")
    if pk is not None and not isinstance(pk, Mapping):
        raise ConfigError(f"{where}.policy_kwargs must be a mapping, got {pk!r}")
    act = (pk or {}).get("activation_fn")
    if act is not None and act not in ACTIVATIONS:
        raise ConfigError(f"{where}.policy_kwargs.activation_fn must be one of "
                          f"{', '.join(ACTIVATIONS)}, got {act!r}{_hint(act, ACTIVATIONS)}")
    lr = out.get("learning_rate")
    if lr is not None:
        _schedule(lr, f"{where}.learning_rate")
    for key, check in HYPERPARAMETER_CHECKS.items():
        if key in out:
            if key == "ent_coef" and algo != "sac":  # 'auto' is SAC's only
                check = _hp_float(0.0)
            expected = check(out[key])
            if expected is not None:
                raise ConfigError(f"{where}.{key} must be {expected}, got {out[key]!r}")
    return out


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

    Unknown keys, env ids, algorithms and env arguments are errors that name the
    file and the key, with a close-match hint.
    """
    path = Path(path) if path is not None else default_config_path()
    data = read_yaml(path)
    src = str(path)
    out: dict = {"presets": {}, "sections": {}, "source": src}
    for top, body in data.items():
        if top == "presets":
            if not isinstance(body, Mapping):
                raise ConfigError(f"{src}: 'presets' must be a mapping of preset names")
            for name, preset in body.items():
                out["presets"][str(name)] = _validate_preset(preset, f"{src}: presets.{name}")
            continue
        try:
            env_id = resolve_env_id(str(top))
        except ConfigError as exc:
            raise ConfigError(f"{src}: top-level key '{top}': {exc} (or 'presets')") from None
        if not isinstance(body, Mapping):
            raise ConfigError(f"{src}: {top} must map algorithm names ({', '.join(ALGOS)}) "
                              "to hyperparameters")
        for algo, section in body.items():
            if algo not in ALGOS:
                raise ConfigError(f"{src}: {top}: unknown algorithm '{algo}'{_hint(algo, ALGOS)}"
                                  f" (one of {', '.join(ALGOS)})")
            out["sections"][(env_id, algo)] = validate_section(section, env_id, algo,
                                                               f"{src}: {top}.{algo}")
    return out


def _validate_preset(preset: Any, where: str) -> dict:
    if not isinstance(preset, Mapping):
        raise ConfigError(f"{where} must be a mapping")
    for key in ("env", "algo"):
        if key not in preset:
            raise ConfigError(f"{where}: missing required key '{key}'")
    env_id = resolve_env_id(str(preset["env"]))
    algo = preset["algo"]
    if algo not in ALGOS:
        raise ConfigError(f"{where}.algo: unknown algorithm '{algo}'{_hint(algo, ALGOS)} "
                          f"(one of {', '.join(ALGOS)})")
    meta = {k: preset[k] for k in PRESET_KEYS if k in preset}
    rest = {k: v for k, v in preset.items() if k not in PRESET_KEYS}
    valid = list(PRESET_KEYS) + list(SECTION_KEYS) + algo_arguments(algo)
    for key in rest:
        if key not in valid:
            raise ConfigError(f"{where}: unknown key '{key}'{_hint(key, valid)} (valid keys: "
                              f"{', '.join(sorted(valid))})")
    if "seed" in meta:
        meta["seed"] = _check_int(meta["seed"], f"{where}.seed", 0)
    return {**meta, "env": env_id, "overrides": validate_section(rest, env_id, algo, where)}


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
        return {self.env_id: {self.algo: _plain(section)}}


def _plain(obj):
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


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
            raise ConfigError(f"unknown preset '{preset}'{_hint(preset, presets)} (presets: "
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
        raise ConfigError(f"unknown algorithm '{algo}'{_hint(algo, ALGOS)} (one of "
                          f"{', '.join(ALGOS)})")
    env_id = resolve_env_id(env_id)
    section = cfg["sections"].get((env_id, algo))
    if section is None and default is not None and default is not cfg:
        section = default["sections"].get((env_id, algo))
    if section is None:
        _stderr(f"train: no {algo} section for {env_id} in {cfg['source']}; using SB3 defaults")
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


# =========================================================================== building


def _schedule(value, where: str = "learning_rate"):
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


def _policy_kwargs(pk: Mapping) -> dict:
    import torch.nn as nn

    out = dict(pk)
    act = out.get("activation_fn")
    if act is not None:
        out["activation_fn"] = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU,
                                "leaky_relu": nn.LeakyReLU, "gelu": nn.GELU,
                                "silu": nn.SiLU}[act]
    return out


def make_sb3_vec_env(env_id: str, num_envs: int, env_kwargs: Mapping | None = None, *,
                     info_keys: Sequence[str] | None = (),
                     per_env_options: Sequence[Mapping] | None = None,
                     reward: str = "env", bootstrap_on_terminate: bool = False,
                     terminal_penalty: float = 0.0) -> SB3VecEnv:
    """``gymnasium.make_vec(env_id, num_envs, "vector_entry_point", **env_kwargs)`` for SB3.

    ``reward="soc-dense"`` rebuilds the Volt reward with :class:`SocDenseReward`,
    ``"soc-costate"`` with :class:`SocCostateReward`.
    """
    env_id = resolve_env_id(env_id)
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        **dict(env_kwargs or {}))
    transform = None
    if reward in ("soc-dense", "soc-costate"):
        cls = SocDenseReward if reward == "soc-dense" else SocCostateReward
        transform = cls(getattr(venv, "core", None))
        keys = set(info_keys) if info_keys is not None else None
        info_keys = None if keys is None else tuple(keys | set(SocDenseReward.info_keys))
    elif reward != "env":
        raise ConfigError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")
    return SB3VecEnv(venv, info_keys=info_keys, per_env_options=per_env_options,
                     reward_transform=transform, bootstrap_on_terminate=bootstrap_on_terminate,
                     terminal_penalty=terminal_penalty)


def _normalize_kwargs(norm) -> dict | None:
    if not norm:
        return None
    kwargs = {"norm_obs": True, "norm_reward": True}
    if isinstance(norm, Mapping):
        kwargs.update(norm)
    return kwargs


# action modes that give each algorithm the space it needs, per env id
DISCRETE_ACTION_MODES = {"evgym/VoltPHEV-v0": ("mode", "control"), "evgym/Bolt2Speed-v0": ("gear",)}
BOX_ACTION_MODES = {"evgym/VoltPHEV-v0": ("continuous",),
                    "evgym/Bolt2Speed-v0": ("gear+regen", "regen"),
                    "evgym/BoltBEV-v0": ("regen",)}


def _check_action_space(algo: str, space, env_id: str, env_kwargs: Mapping) -> None:
    from gymnasium import spaces

    mode = env_kwargs.get("action_mode")
    shown = repr(mode) if mode is not None else "(the env's default)"
    need = {"sac": (spaces.Box, "a continuous (Box)", BOX_ACTION_MODES, "ppo or dqn"),
            "dqn": (spaces.Discrete, "a Discrete", DISCRETE_ACTION_MODES, "ppo or sac")}
    if algo not in need or isinstance(space, need[algo][0]):
        return
    _, kind, table, others = need[algo]
    modes = table.get(env_id, ())
    fix = (f"set env_kwargs.action_mode to {' or '.join(repr(m) for m in modes)}" if modes
           else f"{env_id} has no such action mode; use --algo {others}")
    raise ConfigError(f"{algo.upper()} needs {kind} action space; {env_id} with action_mode "
                      f"{shown} has {space}: {fix}")


def build_envs(cfg: TrainConfig):
    """(training VecEnv, evaluation VecEnv, eval cycle names) for ``cfg``."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    train_env: VecEnv = make_sb3_vec_env(
        cfg.env_id, cfg.get("n_envs"), cfg.env_kwargs, reward=cfg.get("reward"),
        bootstrap_on_terminate=cfg.get("bootstrap_on_terminate"),
        terminal_penalty=cfg.get("terminal_penalty"))
    _check_action_space(cfg.algo, train_env.action_space, cfg.env_id, cfg.env_kwargs)
    train_env = VecMonitor(train_env)
    eval_kwargs = cfg.eval_env_kwargs
    cycles = eval_kwargs["cycles"]
    cycles = [cycles] if isinstance(cycles, str) else list(cycles)
    # the evaluation reward is the env's own, minus the same terminal penalty as in
    # training, so that the best model is never one that empties the battery early
    eval_env: VecEnv = make_sb3_vec_env(
        cfg.env_id, len(cycles), eval_kwargs, info_keys=EVAL_INFO_KEYS,
        per_env_options=[{"cycle": i} for i in range(len(cycles))],
        terminal_penalty=cfg.get("terminal_penalty"))
    eval_env = VecMonitor(eval_env)
    norm = _normalize_kwargs(cfg.get("normalize"))
    if norm is not None:
        gamma = cfg.hyperparams.get("gamma", 0.99)
        train_env = VecNormalize(train_env, gamma=gamma, **norm)
        eval_env = VecNormalize(eval_env, training=False, norm_obs=norm["norm_obs"],
                                norm_reward=False,
                                **{k: v for k, v in norm.items() if k == "clip_obs"})
    return train_env, eval_env, [str(c) for c in cycles]


# =========================================================================== evaluation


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
    from stable_baselines3.common.evaluation import evaluate_policy

    metrics = CycleMetrics(eval_env)
    evaluate_policy(model, eval_env, n_eval_episodes=eval_env.num_envs, deterministic=True,
                    return_episode_rewards=True, warn=False, callback=metrics)
    return metrics.summary()


def _make_callbacks(cfg: TrainConfig, eval_env, eval_cycles, out: Path, n_envs: int,
                    progress_bar: bool, log: Callable[[str], None], planned: int):
    from stable_baselines3.common.callbacks import (
        BaseCallback,
        CheckpointCallback,
        EvalCallback,
    )

    class CycleEvalCallback(EvalCallback):
        """EvalCallback on the held-out cycles, one episode each, plus energy metrics."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.metrics = CycleMetrics(self.eval_env)
            self.history: list[dict] = []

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
                self.history.append({"timesteps": int(self.num_timesteps),
                                     "mean_reward": float(self.last_mean_reward),
                                     "cycles": summary})
                for cycle, row in summary.items():
                    for key in ("reward", "soc_corrected_fuel_g", "wh_per_km", "final_soc"):
                        if row.get(key) is not None:
                            self.logger.record(f"eval_{cycle}/{key}", row[key])
                self.logger.dump(self.num_timesteps)
                log(f"train: eval at {self.num_timesteps} steps: " + _eval_line(summary))
            return keep_going

    class WallClockLimit(BaseCallback):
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

        def __init__(self, total: int):
            super().__init__()
            self.total = total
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
                log(f"train: {self.num_timesteps}/{self.total} steps ({100 * frac:.0f} %), "
                    f"{sps:.0f} steps/s, {el:.0f} s elapsed, ETA {eta:.0f} s")
                while self.next <= frac:
                    self.next += 0.1
            return True

    callbacks = []
    eval_cb = None
    eval_freq = cfg.get("eval_freq")
    if eval_freq:
        eval_cb = CycleEvalCallback(eval_env, n_eval_episodes=len(eval_cycles),
                                    eval_freq=max(eval_freq // n_envs, 1),
                                    log_path=str(out / "eval"), best_model_save_path=str(out),
                                    deterministic=True, verbose=0, warn=False)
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
        callbacks.append(TextProgress(planned))
    return callbacks, eval_cb, wall


def _eval_cell(row: Mapping) -> str:
    if not row:
        return "-"
    if row.get("terminated"):
        return f"empty at {row['steps']}"
    if row.get("soc_corrected_fuel_g") is not None:
        return f"{row['soc_corrected_fuel_g']:.1f} g"
    if row.get("wh_per_km") is not None:
        return f"{row['wh_per_km']:.1f} Wh/km"
    return f"{row['reward']:.1f}"


def _eval_line(summary: Mapping[str, Mapping]) -> str:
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


# =========================================================================== training


def optional_features() -> dict[str, bool]:
    """Which optional packages are there: progress bar (tqdm + rich), TensorBoard."""
    def has(name: str) -> bool:
        return importlib.util.find_spec(name) is not None

    return {"progress_bar": has("tqdm") and has("rich"), "tensorboard": has("tensorboard")}


# What a training run writes into its folder (module doc); --overwrite removes these
# and nothing else, so a new run never inherits an old one's normalizer or best model.
RUN_FILES = (MODEL_FILE, VECNORMALIZE_FILE, REPORT_FILE, "report.md", "config.yaml",
             "best_model.zip")
RUN_FOLDERS = ("checkpoints", "eval", "logs")


def clear_run_folder(out: Path) -> list[str]:
    """Remove an earlier run's files (:data:`RUN_FILES`, :data:`RUN_FOLDERS`) from
    ``out``; returns their names. Other files in the folder are left alone."""
    import shutil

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


def default_out_dir(cfg: TrainConfig) -> Path:
    name = cfg.preset or f"{cfg.env_id.split('/')[-1]}-{cfg.algo}"
    return Path("runs") / f"{name}-s{cfg.seed}"


def train(cfg: TrainConfig, out: str | Path | None = None, *, progress: bool = True,
          verbose: int = 0, log: Callable[[str], None] = _stderr,
          overwrite: bool = False) -> dict:
    """Train ``cfg`` into folder ``out``; returns the report (also written as JSON/MD).

    A folder that already holds a run (a model or a report) is refused unless
    ``overwrite``: a second training would replace the first one's files. With it,
    the earlier run's files (:func:`clear_run_folder`) are removed once the config
    has been checked and the model built, so a refused start leaves the folder as it
    was and a new run inherits no old normalizer, best model or checkpoint.
    """
    import torch
    from stable_baselines3.common.logger import configure

    # Small MLPs: one intra-op thread is fastest, and avoids the spin-waiting of
    # torch's thread pool on busy shared cores (measured: a 64x64 softmax took
    # ~7 ms with the default pool on 2 loaded cores).
    torch.set_num_threads(1)
    t_start = time.perf_counter()
    out = Path(out) if out is not None else default_out_dir(cfg)
    held = [f for f in (MODEL_FILE, REPORT_FILE) if (out / f).exists()]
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

    pre = {}
    if cfg.get("pretrain") not in (None, False):
        from evgym.agents import imitation

        norm = _normalize_kwargs(cfg.get("normalize"))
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
            hp[key] = _schedule(hp[key], key)
    algo_cls = _algo_class(cfg.algo)
    pk = _policy_kwargs(cfg.get("policy_kwargs") or {})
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
    with open(out / "config.yaml", "w", encoding="utf-8") as fh:
        yaml.safe_dump(cfg.as_yaml_mapping(), fh, sort_keys=False)
    model.set_logger(configure(str(out / "logs"), formats))
    eval_env.seed(cfg.seed + 10_000)
    total = int(cfg.get("n_timesteps"))
    planned = planned_timesteps(model, total)
    if planned != total:
        log(f"train: {cfg.algo} collects whole rollouts of "
            f"{planned_timesteps(model, 1)} steps, so it runs {planned} steps for the "
            f"{total} asked")
    callbacks, eval_cb, wall = _make_callbacks(cfg, eval_env, eval_cycles, out, n_envs,
                                               use_bar, log, planned)
    pre_report = None
    if pre:
        pre_report = imitation.pretrain_ppo(model, adapter.venv.core, cfg.env_kwargs, pre,
                                            cfg.seed, log)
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
    log(f"train: {done} steps in {wall_s:.0f} s ({done / max(wall_s, 1e-9):.0f} steps/s); "
        "evaluating the final model")
    if vecnorm is not None:
        from stable_baselines3.common.vec_env import sync_envs_normalization

        sync_envs_normalization(train_env, eval_env)
    final = evaluate_cycles(model, eval_env)
    log("train: final model: " + _eval_line(final))
    report = _report(cfg, out, done, total, wall_s, eval_cycles, final,
                     eval_cb.history if eval_cb is not None else [],
                     stopped_by_wall=bool(wall and wall.hit), interrupted=interrupted,
                     normalized=vecnorm is not None, feats=feats,
                     extra={"pretrain": pre_report, "soc_costate_g_per_soc": costate,
                            "total_wall_s": round(time.perf_counter() - t_start, 1)})
    model.logger.close()  # progress.csv: closed here, not whenever the model is collected
    train_env.close()
    eval_env.close()
    return report


def _versions() -> dict:
    import stable_baselines3
    import torch

    import evgym

    return {"python": platform.python_version(), "evgym": evgym.__version__,
            "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
            "gymnasium": gym.__version__, "numpy": np.__version__}


def _report(cfg: TrainConfig, out: Path, done: int, total: int, wall_s: float,
            eval_cycles: list[str], final: dict, history: list[dict], *, stopped_by_wall: bool,
            interrupted: bool, normalized: bool, feats: dict,
            extra: Mapping | None = None) -> dict:
    train_kwargs = cfg.env_kwargs
    train_cycles = train_kwargs.get("cycles")
    train_cycles = [train_cycles] if isinstance(train_cycles, str) else list(train_cycles)
    overlap = sorted({str(c).lower() for c in train_cycles} & {c.lower() for c in eval_cycles})
    files = {"model": MODEL_FILE, "config": "config.yaml", "report": REPORT_FILE}
    if normalized:
        files["vecnormalize"] = VECNORMALIZE_FILE
    if (out / "best_model.zip").exists():
        files["best_model"] = "best_model.zip"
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
        "command": _command(cfg),
    }
    report.update({k: v for k, v in (extra or {}).items() if v is not None})
    report = _plain(report)
    (out / REPORT_FILE).write_text(json.dumps(report, indent=2, allow_nan=False,
                                              default=_json_default) + "\n", encoding="utf-8")
    (out / "report.md").write_text(report_markdown(report), encoding="utf-8")
    return report


def _json_default(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return str(obj)


def _cpu_count() -> int | None:
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        return os.cpu_count()


def _command(cfg: TrainConfig) -> str:
    import shlex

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
        "",
        "## Final model on the evaluation cycles", "",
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
            cells = [_eval_cell(h["cycles"].get(c, {})) for c in names]
            lines.append(f"| {h['timesteps']} | {h['mean_reward']:.1f} | "
                         + " | ".join(cells) + " |")
        lines += ["", "Cells: SOC-corrected fuel g (Volt) or Wh/km (BEV); 'empty at k': "
                  "the battery reached its floor at step k (episode terminated)."]
    lines += ["", "Rewards are the env's own (10 kJ units), minus the terminal penalty "
              f"({r.get('terminal_penalty', 0)}) where the battery reached its floor.",
              "SOC-corrected fuel (Volt) = fuel + nominal battery energy x (initial - "
              "final SOC) / (LHV x cs_efficiency), SAE J1711 style.",
              "`best_model.zip` is selected on the evaluation cycles, so its scores there "
              "are not held-out scores; `model.zip` (the final model) is the one loaded by "
              "default.", ""]
    return "\n".join(lines)
