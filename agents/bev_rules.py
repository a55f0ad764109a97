"""The BEV rules ``max_regen`` and ``best_gear``, re-exported from their place in the
library, :mod:`evgym.controllers.bev` (the agents of :mod:`evgym.agents.rule_agents` wrap
them)."""

from evgym.controllers.bev import CONTROLLERS, best_gear, max_regen

__all__ = ["CONTROLLERS", "best_gear", "max_regen"]
