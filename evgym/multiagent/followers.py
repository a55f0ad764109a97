"""The platoon's followers on the single-agent env cores: one batched step per vehicle.

The followers of a platoon (:mod:`evgym.multiagent.platoon`) that drive the same
vehicle are one :class:`~evgym.envs.volt_env.VoltCore` or
:class:`~evgym.envs.bev_env.BEVCore` with one env per follower: the step template,
the demand, the controls of an action (the Volt's engine request with its bus loads
and ``mode_engine_min_power_w`` floor, the Bolt's gear rule), the physics, the
reward terms and the step info are the single-agent envs' own, so a change there
reaches the platoon by construction. What this module adds is the platoon's side:

- the platoon's padded action (``a[0]`` acceleration, ``a[1]`` regen, ``a[2]``
  mode or gear, ``a[3]`` Volt engine power) mapped onto a core action mode;
- each follower's own speeds (the core's :meth:`~evgym.envs.core.EpisodeCore.step`
  with ``speeds``) and drafting-reduced aero drag (per-row road coefficients);
- the padded powertrain features of the platoon's observation.
"""

from __future__ import annotations

import numpy as np

from evgym.controllers.volt import VoltSupervisorParams, volt_supervisor
from evgym.envs.bev_env import BATT_TEMP_SCALE_C, POWER_SCALE_W, BEVCore
from evgym.envs.volt_env import (
    CATALYST_SCALE_C,
    COOLANT_SCALE_C,
    ENGINE_SPEED_SCALE_RADPS,
    TIME_SINCE_SWITCH_SCALE_S,
    VoltCore,
)
from evgym.vehicles.bev import BEVParams
from evgym.vehicles.rows import with_road_rows
from evgym.vehicles.volt import MODE_NAMES, N_MODES, VoltParams

MAX_GEARS = 2  # gear one-hot slots of the padded observation

#: names of the padded powertrain features, with their bounds (every vehicle)
POWERTRAIN_FEATURES = (
    ("wheel_power", -10.0, 10.0), ("soc", 0.0, 1.0), ("batt_temp", -2.0, 2.0),
    ("is_volt", 0.0, 1.0), *((f"gear_{i}", 0.0, 1.0) for i in range(MAX_GEARS)),
    ("engine_speed", 0.0, 1.2), ("engine_on", 0.0, 1.0), ("coolant", -1.0, 1.5),
    ("catalyst", -0.125, 1.5), *((f"mode_{m}", 0.0, 1.0) for m in MODE_NAMES),
    ("time_since_switch", 0.0, 1.0),
)


def _col(x) -> np.ndarray:
    return np.asarray(x, dtype=float)[:, None]


class _FollowerCore:
    """The platoon's side of a follower core (mixed into the Volt and BEV cores)."""

    #: key of the switch / shift reward term of the core
    shift_term: str
    is_volt: bool

    def step_followers(self, actions: np.ndarray, v0: np.ndarray, v1: np.ndarray,
                       drag_ratio: np.ndarray, ends: np.ndarray):
        """One batched core step of every follower: platoon ``actions`` (n, n_act),
        own speeds ``v0`` -> ``v1``, aero C scaled by ``drag_ratio`` per follower,
        ``ends``: episodes that end now for the platoon (collisions).

        Returns the core step's ``(reward, terminated, truncated, terms, info)`` and
        the physics' step result."""
        base = self.params
        if np.any(drag_ratio != 1.0):
            self.params = with_road_rows(base, c_n_per_mps2=base.road.c_n_per_mps2 * drag_ratio)
        try:
            out = self.step(actions, speeds=(v0, v1), ends=ends)
        finally:
            self.params = base
        return out, self._last_physics[2]


class VoltFollowers(_FollowerCore, VoltCore):
    """Volt followers: ``powertrain="rule"`` is the ``"mode"`` action fed with the
    supervisor's mode (so its engine power is the supervisor's); ``"agent"`` the
    ``"mode"`` action of ``a[2]``'s bin (the built-in engine request); ``"agent+power"``
    the ``"continuous"`` action of ``(a[2], a[3])``. The regen fraction is ``(a[1] +
    1) / 2`` (the supervisor's full regeneration under ``"rule"``)."""

    shift_term = "switch"
    is_volt = True

    def __init__(self, num_envs: int, *, powertrain: str, vehicle: VoltParams, **kwargs):
        self.powertrain = powertrain
        self._sup = VoltSupervisorParams()
        self._rule = None  # the supervisor's controls while a "rule" step is taken
        super().__init__(num_envs, vehicle=vehicle,
                         action_mode="continuous" if powertrain == "agent+power" else "mode",
                         **kwargs)

    def controls_from_actions(self, actions, state, demand):
        n = self.num_envs
        a = np.asarray(actions, dtype=float).reshape(n, -1)
        if self.powertrain == "rule":
            self._rule = volt_supervisor(self.params, state, demand, self._sup)
            own = self._rule.mode
        elif self.powertrain == "agent":
            own = np.clip(np.floor((a[:, 2] + 1.0) * 0.5 * N_MODES), 0, N_MODES - 1)
        else:
            own = a[:, 2:4]
        try:
            controls, info = super().controls_from_actions(own, state, demand)
        finally:
            self._rule = None
        if self.powertrain != "rule":
            controls = controls._replace(regen_fraction=(a[:, 1] + 1.0) * 0.5)
        return controls, info

    def rule_engine_power_w(self, state, demand, rule=None) -> np.ndarray:
        # "rule": the supervisor of this step has run already (its mode is the action)
        return super().rule_engine_power_w(state, demand,
                                           rule=self._rule if rule is None else rule)

    def features(self, wheel_w: np.ndarray) -> np.ndarray:
        """Padded powertrain features (n, len(POWERTRAIN_FEATURES)) of the state."""
        s = self.state
        n = self.num_envs
        modes = (s.mode[:, None] == np.arange(N_MODES)[None, :]).astype(float)
        return np.concatenate([
            _col(wheel_w / POWER_SCALE_W), _col(s.battery.soc),
            _col(s.battery.temp_c / BATT_TEMP_SCALE_C), np.ones((n, 1)),
            np.zeros((n, MAX_GEARS)), _col(s.engine_speed_radps / ENGINE_SPEED_SCALE_RADPS),
            _col(s.engine_on), _col(s.coolant_c / COOLANT_SCALE_C),
            _col(s.catalyst_c / CATALYST_SCALE_C), modes,
            _col(np.minimum(s.time_since_switch_s / TIME_SINCE_SWITCH_SCALE_S, 1.0)),
        ], axis=1)

    def follower_info(self) -> dict[str, np.ndarray]:
        """Per-follower state signals of the platoon's infos."""
        s = self.state
        return {"soc": s.battery.soc, "batt_temp_c": s.battery.temp_c, "mode": s.mode,
                "engine_on": s.engine_on, "coolant_c": s.coolant_c, "catalyst_c": s.catalyst_c}


class BEVFollowers(_FollowerCore, BEVCore):
    """BEV followers: ``powertrain="rule"`` is the ``"regen"`` action at full
    regeneration (the gear is the ``best_gear`` rule's on a two-speed vehicle);
    ``"agent"`` / ``"agent+power"`` the ``"gear+regen"`` action of ``(a[2], a[1])``
    on a vehicle with gears to choose, else the ``"regen"`` action of ``(a[1] + 1) / 2``."""

    shift_term = "shift"
    is_volt = False

    def __init__(self, num_envs: int, *, powertrain: str, vehicle: BEVParams, **kwargs):
        self.powertrain = powertrain
        choose_gear = powertrain != "rule" and vehicle.n_gears > 1
        super().__init__(num_envs, vehicle=vehicle,
                         action_mode="gear+regen" if choose_gear else "regen", **kwargs)

    def controls_from_actions(self, actions, state, demand):
        n = self.num_envs
        a = np.asarray(actions, dtype=float).reshape(n, -1)
        if self.powertrain == "rule":
            own = np.ones(n)
        elif self.action_mode == "regen":
            own = (a[:, 1] + 1.0) * 0.5
        else:
            own = np.stack([a[:, 2], a[:, 1]], axis=1)
        return super().controls_from_actions(own, state, demand)

    def features(self, wheel_w: np.ndarray) -> np.ndarray:
        s = self.state
        n = self.num_envs
        gears = (s.gear[:, None] == np.arange(MAX_GEARS)[None, :]).astype(float)
        return np.concatenate([
            _col(wheel_w / POWER_SCALE_W), _col(s.battery.soc),
            _col(s.battery.temp_c / BATT_TEMP_SCALE_C), np.zeros((n, 1)), gears,
            np.zeros((n, 4)), np.zeros((n, N_MODES)),
            _col(np.minimum(s.time_in_gear_s / TIME_SINCE_SWITCH_SCALE_S, 1.0)),
        ], axis=1)

    def follower_info(self) -> dict[str, np.ndarray]:
        s = self.state
        return {"soc": s.battery.soc, "batt_temp_c": s.battery.temp_c, "gear": s.gear}
