"""The built-in rule-based controllers, at the physics level (batched).

They are part of the library: the envs (the Volt's ``"mode"`` action, the BEV's
``"regen"`` action), :mod:`evgym.simulate`, the platoon and the discrepancy replay
drive with them. :mod:`evgym.agents` wraps them as agents.

- :mod:`evgym.controllers.volt`: the Volt Gen II supervisor
  (:func:`~evgym.controllers.volt.volt_supervisor`) and the engine request of the
  ``"mode"`` action (:func:`~evgym.controllers.volt.mode_engine_power_w`);
- :mod:`evgym.controllers.bev`: ``max_regen`` and ``best_gear``.
"""

from evgym.controllers.bev import CONTROLLERS, best_gear, max_regen
from evgym.controllers.volt import (
    VoltSupervisorParams,
    bus_loads_w,
    mode_engine_power_w,
    volt_supervisor,
)

__all__ = [
    "CONTROLLERS", "VoltSupervisorParams", "best_gear", "bus_loads_w", "max_regen",
    "mode_engine_power_w", "volt_supervisor",
]
