"""Gymnasium envs of evgym and their explicit, idempotent registration.

Registered ids (``gymnasium.make`` / ``gymnasium.make_vec``):

- ``evgym/BoltBEV-v0``: :class:`~evgym.envs.bev_env.BoltBEVEnv`, vector entry
  point :class:`~evgym.envs.bev_vector.BoltBEVVectorEnv`;
- ``evgym/Bolt2Speed-v0``: :class:`~evgym.envs.bev_env.Bolt2SpeedEnv`, vector entry
  point :class:`~evgym.envs.bev_vector.Bolt2SpeedVectorEnv`;
- ``evgym/VoltPHEV-v0``: :class:`~evgym.envs.volt_env.VoltPHEVEnv`, vector entry
  point :class:`~evgym.envs.volt_vector.VoltPHEVVectorEnv`.

The time limit is the cycle's end (the core truncates), so the ids carry
``max_episode_steps=None``. Importing this module twice, or after another
package registered the same id, registers nothing new.
"""

from __future__ import annotations

import gymnasium

from evgym.envs.bev_env import BEVCore, BEVEnvOptions, Bolt2SpeedEnv, BoltBEVEnv
from evgym.envs.bev_vector import Bolt2SpeedVectorEnv, BoltBEVVectorEnv
from evgym.envs.core import EpisodeCore
from evgym.envs.options import EnvOptions, EnvOptionsError
from evgym.envs.volt_env import VoltCore, VoltEnvOptions, VoltPHEVEnv
from evgym.envs.volt_vector import VoltPHEVVectorEnv

__all__ = [
    "ENV_IDS", "BEVCore", "BEVEnvOptions", "Bolt2SpeedEnv", "Bolt2SpeedVectorEnv",
    "BoltBEVEnv", "BoltBEVVectorEnv", "EnvOptions", "EnvOptionsError", "EpisodeCore",
    "VoltCore", "VoltEnvOptions", "VoltPHEVEnv", "VoltPHEVVectorEnv", "register_envs",
]

# id -> (entry point, vector entry point)
ENV_IDS = {
    "evgym/BoltBEV-v0": ("evgym.envs.bev_env:BoltBEVEnv",
                         "evgym.envs.bev_vector:BoltBEVVectorEnv"),
    "evgym/Bolt2Speed-v0": ("evgym.envs.bev_env:Bolt2SpeedEnv",
                            "evgym.envs.bev_vector:Bolt2SpeedVectorEnv"),
    "evgym/VoltPHEV-v0": ("evgym.envs.volt_env:VoltPHEVEnv",
                          "evgym.envs.volt_vector:VoltPHEVVectorEnv"),
}


def register_envs() -> None:
    """Register every evgym id that ``gymnasium.registry`` does not hold yet."""
    for env_id, (entry_point, vector_entry_point) in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point,
                               vector_entry_point=vector_entry_point,
                               max_episode_steps=None)


register_envs()
