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

Two layers: :class:`AgentSlots` shows the copies as one Gymnasium vector env
(a slot per agent, ``AutoresetMode.NEXT_STEP``, masked resets), and
:class:`SharedPolicyVecEnv` is evgym's one SB3 adapter,
:class:`evgym.sb3_vec.SB3VecEnv`, on it: the autoreset translation,
``terminal_observation`` and ``TimeLimit.truncated`` are the single-agent
trainer's own.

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
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from evgym.sb3_vec import SB3VecEnv


def _same_box(a: gym.Space, b: gym.Space) -> bool:
    if type(a) is not type(b):
        return False
    if isinstance(a, gym.spaces.Box):
        return (a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a.low, b.low)
                and np.array_equal(a.high, b.high))
    return a == b


def _vector_infos(per_slot: Sequence[dict]) -> dict:
    """Per-slot info dicts -> Gymnasium vector infos: an object array per key (its
    items as the env gave them) and the ``_key`` mask of the slots that have it."""
    n = len(per_slot)
    out: dict = {}
    for s, info in enumerate(per_slot):
        for key, value in info.items():
            if key not in out:
                out[key] = np.empty(n, dtype=object)
                out[f"_{key}"] = np.zeros(n, dtype=bool)
            out[key][s] = value
            out[f"_{key}"][s] = True
    return out


class AgentSlots(gym.vector.VectorEnv):
    """``n_envs`` copies of a ParallelEnv as one vector env, each agent one slot.

    Episode ends reach a whole copy (see the module doc): when any agent of a
    copy is done, every slot of the copy reports the end, its done agents with
    their own termination flag, the others as truncated. The copy is reset by a
    masked ``reset(options={"reset_mask": ...})`` (which must hold all or none of
    a copy's slots), or else at its next step (``AutoresetMode.NEXT_STEP``: that
    step ignores the copy's actions and returns reward 0).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, env_fn: Callable[[], Any], n_envs: int = 1,
                 action_fn: Callable[[Any, dict, dict], dict] | None = None):
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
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
        self.num_envs = n_envs * self.n_agents
        self.single_observation_space = obs_space
        self.single_action_space = act_space
        self.observation_space = batch_space(obs_space, self.num_envs)
        self.action_space = batch_space(act_space, self.num_envs)
        self._buf_obs = np.zeros((self.num_envs, *obs_space.shape), dtype=obs_space.dtype)
        self._infos: list[dict] = [{} for _ in self.envs]
        self._ended = np.zeros(n_envs, dtype=bool)

    def _slot(self, c: int, j: int) -> int:
        return c * self.n_agents + j

    def _reset_copy(self, c: int, seed: int | None, options: dict | None) -> None:
        obs, infos = self.envs[c].reset(seed=seed, options=options or None)
        self._infos[c] = infos
        self._ended[c] = False
        for j, a in enumerate(self.agent_names):
            self._buf_obs[self._slot(c, j)] = obs[a]

    def _slot_infos(self, copies) -> list[dict]:
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for c in copies:
            for j, a in enumerate(self.agent_names):
                infos[self._slot(c, j)] = dict(self._infos[c].get(a, {}))
        return infos

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict | None = None):
        """Reset every copy, or those of ``options["reset_mask"]`` (a bool per slot).

        ``seed``: an int (slot ``s`` gets ``seed + s``) or one seed per slot; a copy
        takes the seed of its first slot. The other options go to every copy reset.
        """
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        copies = list(range(len(self.envs)))
        if mask is not None:
            mask = np.asarray(mask, dtype=bool).reshape(len(self.envs), self.n_agents)
            if not (mask.all(axis=1) | ~mask.any(axis=1)).all():
                raise ValueError("reset_mask must hold all or none of an env copy's slots: "
                                 "a copy's agents reset together")
            copies = [int(c) for c in np.flatnonzero(mask[:, 0])]
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + s for s in range(self.num_envs)]
        else:
            seeds = list(seed)
        for c in copies:
            self._reset_copy(c, seeds[self._slot(c, 0)], options)
        return self._buf_obs.copy(), _vector_infos(self._slot_infos(copies))

    def step(self, actions):
        actions = np.asarray(actions)
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for c, env in enumerate(self.envs):
            if self._ended[c]:  # NEXT_STEP autoreset: no masked reset came
                self._reset_copy(c, None, None)
                infos[self._slot(c, 0):self._slot(c + 1, 0)] = self._slot_infos([c])[
                    self._slot(c, 0):self._slot(c + 1, 0)]
                continue
            acts = {a: actions[self._slot(c, j)]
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
                    terminated[s] = bool(term.get(a, False))
                    truncated[s] = not terminated[s]
            self._ended[c] = copy_done
        return self._buf_obs.copy(), rewards, terminated, truncated, _vector_infos(infos)

    def render(self):
        return None

    def close_extras(self, **kwargs) -> None:
        for env in self.envs:
            env.close()


class SharedPolicyVecEnv(SB3VecEnv):
    """``n_envs`` copies of a ParallelEnv, each agent one slot (see the module doc):
    :class:`evgym.sb3_vec.SB3VecEnv` on :class:`AgentSlots`, every info key passed on."""

    def __init__(self, env_fn: Callable[[], Any], n_envs: int = 1,
                 action_fn: Callable[[Any, dict, dict], dict] | None = None):
        slots = AgentSlots(env_fn, n_envs, action_fn)
        self.envs = slots.envs
        self.agent_names = slots.agent_names
        self.n_agents = slots.n_agents
        super().__init__(slots, info_keys=None)

    @property
    def action_fn(self):
        return self.venv.action_fn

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
