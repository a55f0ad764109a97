"""A Gymnasium vector env as a stable-baselines3 ``VecEnv``: the one SB3 adapter.

Both uses of SB3 in evgym go through :class:`SB3VecEnv`: the single-agent
trainer (``evgym train``, :mod:`evgym.agents.train`) wraps a native evgym vector
env (one batched physics step for N envs), and the platoon's shared-policy
adapter (:class:`evgym.multiagent.sb3_vec.SharedPolicyVecEnv`) wraps copies of
a PettingZoo ``ParallelEnv`` seen as one vector env with a slot per agent. The
autoreset translation (Gymnasium's ``NEXT_STEP`` or ``SAME_STEP`` to SB3's
reset-in-the-step with ``terminal_observation``), the ``TimeLimit.truncated``
flag SB3 bootstraps on, the split of vector infos into per-env dicts and the
reset options live here once.

stable-baselines3 is an optional dependency (the ``rl`` extra): importing this
module imports it; ``import evgym`` does not.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv


def split_infos(infos: Mapping, n: int, keys: Sequence[str] | None) -> list[dict]:
    """Gymnasium vector infos (dict of arrays + ``_key`` masks) -> one dict per env.

    ``keys=None`` keeps every key; nested dicts (``infos["rewards"]``) stay nested.
    NumPy scalars of numeric arrays become Python scalars; the items of an object
    array (per-agent infos of any type) are passed on as they are.
    """
    out: list[dict] = [{} for _ in range(n)]
    for key, value in infos.items():
        if key.startswith("_") or (keys is not None and key not in keys):
            continue
        mask = infos.get(f"_{key}")
        if isinstance(value, Mapping):
            for i, sub in enumerate(split_infos(value, n, None)):
                if mask is None or mask[i]:
                    out[i][key] = sub
            continue
        arr = np.asarray(value)
        for i in range(n):
            if mask is None or mask[i]:
                x = arr[i]
                out[i][key] = (x.item() if isinstance(x, np.generic) and arr.dtype != object
                               else x)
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
        infos, e.g. :class:`evgym.agents.training.rewards.SocDenseReward`.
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
            split = split_infos(info, self.num_envs, self.info_keys)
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
        self.reset_infos = split_infos(info, self.num_envs, self.info_keys)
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
            step_infos = split_infos({k: v for k, v in infos.items()
                                       if k not in ("final_obs", "_final_obs", "final_info",
                                                    "_final_info")}, n, self.info_keys)
            final_info = infos.get("final_info")
            finals = (split_infos(final_info, n, self.info_keys)
                      if isinstance(final_info, Mapping) else None)
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = step_infos[i]
                step_infos[i] = dict(finals[i]) if finals is not None else {}
                step_infos[i]["terminal_observation"] = np.array(final_obs[i], copy=True)
        else:
            step_infos = split_infos(infos, n, self.info_keys)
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

