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

import inspect

from gymnasium.vector import AutoresetMode

from evgym.envs.options import options_signature
from evgym.envs.vector_base import CoreVectorEnv
from evgym.envs.volt_env import VoltEnvOptions, build_volt_core


class VoltPHEVVectorEnv(CoreVectorEnv):
    """N :class:`~evgym.envs.volt_env.VoltPHEVEnv` episodes in one batched step."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10,
                "autoreset_mode": AutoresetMode.NEXT_STEP}
    options_class = VoltEnvOptions

    def __init__(self, num_envs: int = 1, **options):
        self.options = VoltEnvOptions.from_kwargs(options)
        self.core = build_volt_core(num_envs, self.options)
        self._setup_from_core(self.options.render_mode)

    __init__.__signature__ = options_signature(VoltEnvOptions, leading=[inspect.Parameter(
        "num_envs", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=1)])
