"""Native vector versions of the Bolt envs: one batched physics step for all N envs.

``BoltBEVVectorEnv`` and ``Bolt2SpeedVectorEnv`` are
:class:`gymnasium.vector.VectorEnv` subclasses over the same :class:`BEVCore`
as the single envs, with batch N. They take the single envs' keyword arguments
plus ``num_envs``, and are the ``vector_entry_point`` of the registered ids::

    envs = gymnasium.make_vec("evgym/Bolt2Speed-v0", num_envs=8,
                              vectorization_mode="vector_entry_point")

Semantics (Gymnasium 1.x):

- Autoreset ``AutoresetMode.NEXT_STEP``: the step after an env terminates or
  truncates resets it (its action is ignored) and returns its first
  observation, reward 0, ``terminated = truncated = False`` and its reset info.
- Seeding: ``reset(seed=s)`` seeds env ``i`` with ``np.random.default_rng(s + i)``
  (a list of seeds gives each env its own); later resets (and autoresets) draw
  from each env's own generator. The results equal those of N single envs
  reset with seeds ``s + i`` and reset without a seed at each episode end,
  exactly, step by step (``evgym.testing.check_vector_matches_single``).
- Infos: a dict of arrays over envs, each key ``k`` with a boolean mask ``_k``
  saying which envs have it (step-only signals are masked out for envs that
  were just autoreset); ``infos["rewards"]`` is a nested dict of the reward
  terms with their own masks.
- ``reset(options=...)`` takes the single envs' options for every env, plus
  ``reset_mask`` (bool array): reset only those envs.
- ``render()`` in ``"rgb_array"`` mode returns a tuple of one frame per env.
"""

from __future__ import annotations

import inspect

from gymnasium.vector import AutoresetMode

from evgym.envs.bev_env import BEVEnvOptions, Bolt2SpeedEnv, BoltBEVEnv, build_bev_core
from evgym.envs.options import options_signature
from evgym.envs.vector_base import CoreVectorEnv


class _BEVVectorEnv(CoreVectorEnv):
    """Shared vector-env shell; subclasses name the single env whose defaults they use."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10,
                "autoreset_mode": AutoresetMode.NEXT_STEP}
    single_env_class = BoltBEVEnv
    options_class = BEVEnvOptions

    def __init__(self, num_envs: int = 1, **options):
        self.options = BEVEnvOptions.from_kwargs(options)
        self.core = build_bev_core(self.single_env_class, num_envs, self.options)
        self._setup_from_core(self.options.render_mode)

    __init__.__signature__ = options_signature(BEVEnvOptions, leading=[inspect.Parameter(
        "num_envs", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=1)])


class BoltBEVVectorEnv(_BEVVectorEnv):
    """N :class:`~evgym.envs.bev_env.BoltBEVEnv` episodes in one batched step."""

    single_env_class = BoltBEVEnv


class Bolt2SpeedVectorEnv(_BEVVectorEnv):
    """N :class:`~evgym.envs.bev_env.Bolt2SpeedEnv` episodes in one batched step."""

    single_env_class = Bolt2SpeedEnv
