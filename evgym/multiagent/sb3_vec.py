"""PettingZoo ``ParallelEnv`` -> stable-baselines3 ``VecEnv``, one policy for all agents.

The documented equivalent of SuperSuit's ``pettingzoo_env_to_vec_env_v1`` +
``concat_vec_envs_v1`` (parameter sharing), without the extra dependency: every
agent of every one of ``n_envs`` env copies is one slot of the VecEnv, so a single
SB3 policy acts for (and learns from) all followers at once::

    from stable_baselines3 import PPO
    from evgym.multiagent import platoon_v0
    from evgym.multiagent.sb3_vec import SharedPolicyVecEnv

    venv = SharedPolicyVecEnv(lambda: platoon_v0.parallel_env(vehicles="bolt2,bolt"),
                              n_envs=4)
    PPO("MlpPolicy", venv).learn(10_000)

Slot order: copy 0's agents in ``possible_agents`` order, then copy 1's, ...
(``num_envs = n_envs x len(possible_agents)``).

Requirements and choices:

- every agent must have the same observation and action space (same shape, dtype
  and bounds); :mod:`evgym.multiagent.platoon` pads every vehicle's spaces to one
  layout for this;
- episode ends: SB3 needs every slot alive on every step, while PettingZoo removes
  an agent once it is done. When any agent of a copy is done (a collision
  terminates the agents involved; the cycle's end truncates all), the whole copy
  is reset: its done agents report ``done`` with their own termination flag, the
  others ``done`` with ``TimeLimit.truncated=True`` (their episode was cut, not
  ended, so SB3 bootstraps from ``terminal_observation``). SuperSuit needs its
  ``black_death`` wrapper for the same case instead;
- seeding: :meth:`seed` (SB3 calls it with the model's seed) gives copy ``c`` the
  seed of its first slot at the next reset; later resets continue each copy's own
  generator, so a run is reproducible; :meth:`set_options` likewise reaches each
  copy (its first slot's options) at the next :meth:`reset` only, as in SB3's
  ``DummyVecEnv``; the automatic reset after an episode end takes none;
- ``get_attr`` / ``env_method`` answer per slot, but ``set_attr`` and
  ``env_method`` act once per copy (a copy's slots share one env);
- ``action_fn(env, infos, actions) -> actions``, optional, maps the policy's
  actions of one copy (dict by agent, with the latest ``infos`` of that copy)
  before they reach the env: e.g. a residual policy added to a rule-based one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv


def _same_box(a: gym.Space, b: gym.Space) -> bool:
    if type(a) is not type(b):
        return False
    if isinstance(a, gym.spaces.Box):
        return (a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a.low, b.low)
                and np.array_equal(a.high, b.high))
    return a == b


class SharedPolicyVecEnv(VecEnv):
    """``n_envs`` copies of a ParallelEnv, each agent one slot (see the module doc)."""

    def __init__(self, env_fn: Callable[[], Any], n_envs: int = 1,
                 action_fn: Callable[[Any, dict, dict], dict] | None = None):
        if not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
        self.envs = [env_fn() for _ in range(n_envs)]
        first = self.envs[0]
        self.agent_names = list(first.possible_agents)
        self.n_agents = len(self.agent_names)
        obs_space = first.observation_space(self.agent_names[0])
        act_space = first.action_space(self.agent_names[0])
        for env in self.envs:
            if list(env.possible_agents) != self.agent_names:
                raise ValueError("every env copy must have the same possible_agents")
            for a in self.agent_names:
                if not (_same_box(env.observation_space(a), obs_space)
                        and _same_box(env.action_space(a), act_space)):
                    raise ValueError(
                        f"agent {a!r} has other spaces than {self.agent_names[0]!r} "
                        f"({env.observation_space(a)}, {env.action_space(a)} vs {obs_space}, "
                        f"{act_space}): one shared policy needs equal spaces (pad them)")
        self.action_fn = action_fn
        super().__init__(n_envs * self.n_agents, obs_space, act_space)
        self._buf_obs = np.zeros((self.num_envs, *obs_space.shape), dtype=obs_space.dtype)
        self._infos: list[dict] = [{} for _ in self.envs]
        self._actions: np.ndarray | None = None

    # ------------------------------------------------------------------ helpers

    def _slot(self, c: int, j: int) -> int:
        return c * self.n_agents + j

    def _reset_copy(self, c: int, seed: int | None, options: dict | None = None) -> None:
        obs, infos = self.envs[c].reset(seed=seed, options=options or None)
        self._infos[c] = infos
        for j, a in enumerate(self.agent_names):
            self._buf_obs[self._slot(c, j)] = obs[a]

    # ------------------------------------------------------------------ VecEnv

    def reset(self):
        # seeds and options (VecEnv.seed / set_options) are per slot; a copy takes those
        # of its first agent's slot
        for c in range(len(self.envs)):
            s = self._slot(c, 0)
            self._reset_copy(c, self._seeds[s], self._options[s])
        self._reset_seeds()
        self._reset_options()
        return self._buf_obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for c, env in enumerate(self.envs):
            acts = {a: self._actions[self._slot(c, j)]
                    for j, a in enumerate(self.agent_names) if a in env.agents}
            if self.action_fn is not None:
                acts = self.action_fn(env, self._infos[c], acts)
            obs, rew, term, trunc, info = env.step(acts)
            self._infos[c] = info
            copy_done = not env.agents or any(term.values()) or any(trunc.values())
            for j, a in enumerate(self.agent_names):
                s = self._slot(c, j)
                rewards[s] = rew.get(a, 0.0)
                infos[s] = dict(info.get(a, {}))
                if a in obs:
                    self._buf_obs[s] = obs[a]
                if copy_done:
                    dones[s] = True
                    infos[s]["terminal_observation"] = self._buf_obs[s].copy()
                    infos[s]["TimeLimit.truncated"] = not term.get(a, False)
            if copy_done:
                self._reset_copy(c, None)
        self._actions = None
        return self._buf_obs.copy(), rewards, dones, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _copies(self, indices) -> list[int]:
        return [i // self.n_agents for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.envs[c], attr_name) for c in self._copies(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for c in sorted(set(self._copies(indices))):
            setattr(self.envs[c], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        # once per env copy (as set_attr), the result repeated for each of its slots
        copies = self._copies(indices)
        results = {c: getattr(self.envs[c], method_name)(*method_args, **method_kwargs)
                   for c in dict.fromkeys(copies)}
        return [results[c] for c in copies]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]
