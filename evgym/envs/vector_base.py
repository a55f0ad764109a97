"""Shared shell of the native vector envs: Gymnasium VectorEnv over an EpisodeCore.

Subclasses build their batched core in ``__init__`` and call
:meth:`CoreVectorEnv._setup_from_core`; semantics (autoreset NEXT_STEP, seeding
s + i, masked infos, ``reset_mask``) are documented in :mod:`evgym.envs.bev_vector`.
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from evgym.envs.core import check_batch_actions


def _masked(values: dict, mask: np.ndarray) -> dict:
    """Gymnasium vector info: each key with its ``_key`` mask; masked-out entries zeroed."""
    out: dict = {}
    off = None if mask.all() else ~mask
    for key, value in values.items():
        arr = np.array(value, copy=True)
        if off is not None:
            arr[off] = None if arr.dtype == object else 0
        out[key] = arr
        out[f"_{key}"] = mask.copy()
    return out



class CoreVectorEnv(VectorEnv):
    """VectorEnv whose every step is one batched :class:`EpisodeCore` step."""

    def _setup_from_core(self, render_mode) -> None:
        self.num_envs = self.core.num_envs
        self.render_mode = render_mode
        self.action_mode = self.core.action_mode
        self.single_observation_space = self.core.single_observation_space
        self.single_action_space = self.core.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_names = list(self.core.observation_names)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = False


    def _seeds(self, seed) -> list:
        n = self.num_envs
        def ok(s) -> bool:
            return s is None or (isinstance(s, (int, np.integer)) and not isinstance(s, bool)
                                 and s >= 0)

        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            if seed < 0:
                raise ValueError(f"seed must be a non-negative int, got {seed!r}")
            return [int(seed) + i for i in range(n)]
        bad = (isinstance(seed, (str, bytes, float, np.floating)) or not hasattr(seed, "__len__")
               or len(seed) != n or not all(ok(s) for s in seed))
        if bad:
            raise ValueError(f"seed must be a non-negative int, None or a list of {n} such "
                             f"seeds (or None), got {seed!r}")
        return [None if s is None else int(s) for s in seed]

    def reset(self, *, seed=None, options: dict | None = None):
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != bool:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape "
                                 f"({self.num_envs},), got {mask!r}")
            if not self._started and not mask.all():
                raise ValueError("the first reset must reset every env (no reset_mask)")
        # everything is checked before any env is reseeded or reset (an error changes
        # nothing)
        seeds = self._seeds(seed)
        self.core._parse_options(options)
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        for i, s in enumerate(seeds):
            if s is not None and mask[i]:
                self.core.seed(i, s)
        idx = np.flatnonzero(mask)
        self.core.reset_envs(idx, options)
        self._autoreset[idx] = False
        self._started = True
        return self.core.observe(), _masked(self.core.info_now(), mask)

    def step(self, actions):
        a = check_batch_actions(self.single_action_space, actions, self.num_envs)
        if not self._started:
            raise RuntimeError("call reset() before step()")
        reward, terminated, truncated, terms, step_info = self.core.step(a)
        restart = self._autoreset
        if restart.any():
            self.core.reset_envs(np.flatnonzero(restart))
            reward = np.where(restart, 0.0, reward)
            terminated = terminated & ~restart
            truncated = truncated & ~restart
        stepped = ~restart
        infos = _masked(step_info, stepped)
        infos.update(_masked(self.core.info_now(), np.ones(self.num_envs, dtype=bool)))
        infos["rewards"] = _masked(terms, stepped)
        infos["_rewards"] = stepped.copy()
        self._autoreset = terminated | truncated
        return self.core.observe(), reward, terminated, truncated, infos

    def render(self):
        if self.render_mode is None:
            return None
        if not self._started:
            raise RuntimeError("call reset() before render()")
        return tuple(self.core.render_frame(i) for i in range(self.num_envs))
