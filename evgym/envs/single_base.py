"""The single-env shell shared by the Bolt and Volt Gymnasium envs.

A subclass builds its :class:`~evgym.envs.core.EpisodeCore` (one episode) as
``self.core`` and calls :meth:`CoreEnv._adopt_core`; reset, step and render are
the same for every vehicle, as :class:`~evgym.envs.vector_base.CoreVectorEnv`
is for the vector envs.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from evgym.envs.core import check_action


def _item(value, i: int = 0):
    """Element ``i`` of an info array as a plain Python value."""
    if type(value) is np.ndarray and value.ndim == 1:
        return value.item(i)  # a Python scalar (the object itself for object arrays)
    x = np.asarray(value)[i]
    return x.item() if isinstance(x, np.generic) else x


class CoreEnv(gym.Env):
    """One episode of an :class:`EpisodeCore` behind the Gymnasium ``Env`` API."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # 10x real time at 1 Hz

    def _adopt_core(self, render_mode) -> None:
        self.render_mode = render_mode
        self.action_mode = self.core.action_mode
        self.observation_space = self.core.single_observation_space
        self.action_space = self.core.single_action_space
        self.observation_names = list(self.core.observation_names)
        self._done = True
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.core._parse_options(options)  # a bad option changes nothing, not even the seed
        super().reset(seed=seed)
        self.core.rngs[0] = self.np_random  # the env's generator drives the episode draws
        self.core.reset_envs([0], options)
        self._done = False
        self._started = True
        info = {k: _item(v) for k, v in self.core.info_now().items()}
        return self.core.observe()[0], info

    def step(self, action):
        a = check_action(self.action_space, action)
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode has ended (terminated or truncated); "
                               "call reset() before step()")
        reward, terminated, truncated, terms, step_info = self.core.step(a[None])
        info = {k: v.item(0) if type(v) is np.ndarray and v.ndim == 1 else _item(v)
                for k, v in step_info.items()}
        info.update({k: v.item(0) if type(v) is np.ndarray and v.ndim == 1 else _item(v)
                     for k, v in self.core.info_now().items()})
        info["rewards"] = {k: float(v[0]) for k, v in terms.items()}
        term, trunc = bool(terminated[0]), bool(truncated[0])
        self._done = term or trunc
        return self.core.observe()[0], float(reward[0]), term, trunc, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass "
                            "render_mode='rgb_array' to the constructor to get frames")
            return None
        if not self._started:
            raise RuntimeError("call reset() before render()")
        return self.core.render_frame(0)
