"""The Volt's rule-based supervisor, re-exported from its place in the library,
:mod:`evgym.controllers.volt` (the envs, ``simulate``, the platoon and the replay
drive with it; the agent of :mod:`evgym.agents.rule_agents` wraps it)."""

from evgym.controllers.volt import (
    VoltSupervisorParams,
    bus_loads_w,
    mode_engine_power_w,
    volt_supervisor,
)

__all__ = ["VoltSupervisorParams", "bus_loads_w", "mode_engine_power_w", "volt_supervisor"]
