"""The SB3 training and evaluation envs of a run: the native evgym vector env
behind :class:`evgym.sb3_vec.SB3VecEnv`, with the run's reward transform,
``VecMonitor`` and (where the config asks) ``VecNormalize``.

The evaluation env has one env per evaluation cycle, each pinned to its cycle
(``per_env_options``), and passes on the per-cycle metric infos
(:data:`EVAL_INFO_KEYS`); training envs pass none.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import gymnasium as gym
from stable_baselines3.common.vec_env import VecEnv

from evgym.agents.training.config import TrainConfig, normalize_kwargs, resolve_env_id
from evgym.agents.training.rewards import reward_transform
from evgym.config import ConfigError
from evgym.sb3_vec import SB3VecEnv

# Info keys the evaluation env passes on (per-cycle metrics); training envs pass none.
EVAL_INFO_KEYS = ("fuel_g", "batt_energy_j", "soc", "speed_mps", "switched",
                  "engine_started", "shifted", "cycle")


def make_sb3_vec_env(env_id: str, num_envs: int, env_kwargs: Mapping | None = None, *,
                     info_keys: Sequence[str] | None = (),
                     per_env_options: Sequence[Mapping] | None = None,
                     reward: str = "env", bootstrap_on_terminate: bool = False,
                     terminal_penalty: float = 0.0) -> SB3VecEnv:
    """``gymnasium.make_vec(env_id, num_envs, "vector_entry_point", **env_kwargs)`` for SB3.

    ``reward="soc-dense"`` rebuilds the Volt reward with
    :class:`~evgym.agents.training.rewards.SocDenseReward`, ``"soc-costate"`` with
    :class:`~evgym.agents.training.rewards.SocCostateReward`.
    """
    env_id = resolve_env_id(env_id)
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        **dict(env_kwargs or {}))
    transform = reward_transform(reward, getattr(venv, "core", None))
    if transform is not None and info_keys is not None:
        info_keys = tuple(set(info_keys) | set(transform.info_keys))
    return SB3VecEnv(venv, info_keys=info_keys, per_env_options=per_env_options,
                     reward_transform=transform, bootstrap_on_terminate=bootstrap_on_terminate,
                     terminal_penalty=terminal_penalty)


# action modes that give each algorithm the space it needs, per env id
DISCRETE_ACTION_MODES = {"evgym/VoltPHEV-v0": ("mode", "control"), "evgym/Bolt2Speed-v0": ("gear",)}
BOX_ACTION_MODES = {"evgym/VoltPHEV-v0": ("continuous",),
                    "evgym/Bolt2Speed-v0": ("gear+regen", "regen"),
                    "evgym/BoltBEV-v0": ("regen",)}


def check_action_space(algo: str, space, env_id: str, env_kwargs: Mapping) -> None:
    """A :class:`ConfigError` naming the action mode to set where ``algo`` cannot act
    in ``space`` (SAC needs a Box, DQN a Discrete)."""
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
    check_action_space(cfg.algo, train_env.action_space, cfg.env_id, cfg.env_kwargs)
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
    norm = normalize_kwargs(cfg.get("normalize"))
    if norm is not None:
        gamma = cfg.hyperparams.get("gamma", 0.99)
        train_env = VecNormalize(train_env, gamma=gamma, **norm)
        eval_env = VecNormalize(eval_env, training=False, norm_obs=norm["norm_obs"],
                                norm_reward=False,
                                **{k: v for k, v in norm.items() if k == "clip_obs"})
    return train_env, eval_env, [str(c) for c in cycles]


