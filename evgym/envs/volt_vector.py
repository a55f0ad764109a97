"""Native vector version of the Volt PHEV env: one batched physics step for all N envs.

``VoltPHEVVectorEnv`` is a :class:`gymnasium.vector.VectorEnv` over the same
:class:`~evgym.envs.volt_env.VoltCore` as :class:`~evgym.envs.volt_env.VoltPHEVEnv`,
with batch N. It takes the single env's keyword arguments plus ``num_envs`` and is
the ``vector_entry_point`` of ``evgym/VoltPHEV-v0``::

    envs = gymnasium.make_vec("evgym/VoltPHEV-v0", num_envs=8,
                              vectorization_mode="vector_entry_point")

Semantics are those of the Bolt vector envs (:mod:`evgym.envs.bev_vector`):

- Autoreset ``AutoresetMode.NEXT_STEP``: the step after an env terminates or
  truncates resets it (its action is ignored) and returns its first
  observation, reward 0, ``terminated = truncated = False`` and its reset info.
- Seeding: ``reset(seed=s)`` seeds env ``i`` with ``np.random.default_rng(s + i)``
  (a list of seeds gives each env its own); later resets (and autoresets) draw
  from each env's own generator. The results equal those of N single envs
  reset with seeds ``s + i`` and reset without a seed at each episode end,
  exactly, step by step (``evgym.testing.check_vector_matches_single``).
- Infos: a dict of arrays over envs, each key ``k`` with a boolean mask ``_k``;
  step-only signals are masked out for envs that were just autoreset;
  ``infos["rewards"]`` is a nested dict of the reward terms with their own masks.
- ``reset(options=...)`` takes the single env's options for every env, plus
  ``reset_mask`` (bool array): reset only those envs.
- ``render()`` in ``"rgb_array"`` mode returns a tuple of one frame per env.
"""

from __future__ import annotations

from gymnasium.vector import AutoresetMode

from evgym.envs.bev_env import DEFAULT_UNMET_PENALTY
from evgym.envs.core import DEFAULT_MIN_SEGMENT_S
from evgym.envs.vector_base import CoreVectorEnv
from evgym.envs.volt_env import (
    DEFAULT_AMBIENT_C,
    DEFAULT_CS_EFFICIENCY,
    DEFAULT_N_POWER_LEVELS,
    DEFAULT_SWITCH_PENALTY,
    build_volt_core,
)


class VoltPHEVVectorEnv(CoreVectorEnv):
    """N :class:`~evgym.envs.volt_env.VoltPHEVEnv` episodes in one batched step."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, vehicle="volt", action_mode="mode",
                 n_power_levels=DEFAULT_N_POWER_LEVELS, cycles=None, init_soc=None,
                 ambient_c=DEFAULT_AMBIENT_C, batt_temp_c=None, cold_start=False,
                 random_segment=False, min_segment_s=DEFAULT_MIN_SEGMENT_S,
                 max_segment_s=None, dt_s=None, preview_s=5.0, route_preview_s=(),
                 switch_penalty=DEFAULT_SWITCH_PENALTY, unmet_penalty=DEFAULT_UNMET_PENALTY,
                 soc_correction=True, cs_efficiency=DEFAULT_CS_EFFICIENCY,
                 mode_engine_min_power_w=0.0, render_mode=None):
        self.core = build_volt_core(
            num_envs, vehicle=vehicle, action_mode=action_mode, n_power_levels=n_power_levels,
            cycles=cycles, init_soc=init_soc, ambient_c=ambient_c, batt_temp_c=batt_temp_c,
            cold_start=cold_start, random_segment=random_segment, min_segment_s=min_segment_s,
            max_segment_s=max_segment_s, dt_s=dt_s, preview_s=preview_s,
            route_preview_s=route_preview_s,
            switch_penalty=switch_penalty, unmet_penalty=unmet_penalty,
            soc_correction=soc_correction, cs_efficiency=cs_efficiency,
            mode_engine_min_power_w=mode_engine_min_power_w, render_mode=render_mode)
        self._setup_from_core(render_mode)
