"""Gymnasium envs for the battery-electric Bolt: regen control and two-speed gear choice.

``BoltBEVEnv`` (``evgym/BoltBEV-v0``) and ``Bolt2SpeedEnv``
(``evgym/Bolt2Speed-v0``) are thin :class:`gymnasium.Env` shells around a
:class:`BEVCore` of batch 1; the vector envs in :mod:`evgym.envs.bev_vector` use
the same core with batch N, so a vector env equals N single envs exactly.

Reward unit: 1 reward unit = 10 kJ (2.78 Wh) of battery terminal energy
(:data:`ENERGY_UNIT_J`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from gymnasium import spaces

from evgym.controllers.bev import best_gear
from evgym.envs.core import EpisodeCore, _positive
from evgym.envs.options import (
    DEFAULT_UNMET_PENALTY,
    RENDER_MODES,  # noqa: F401 - defined here before the options moved out
    EnvOptions,
    _non_negative,
    check_choice,
    option,
    options_signature,
)
from evgym.envs.single_base import CoreEnv
from evgym.physics.road_load import road_forces
from evgym.vehicles.bev import (
    BEVControls,
    StepDemand,
    bev_step,
    feasible_gear,
    initial_state,
)
from evgym.vehicles.kind import vehicle_params

ENERGY_UNIT_J = 1.0e4  # reward unit: 10 kJ of battery terminal energy
POWER_SCALE_W = 150.0e3  # wheel demand power scale of the observation
POWER_BOUNDS = (-10.0, 10.0)  # +/- 1.5 MW at the wheels: generous, values are clipped
BATT_TEMP_SCALE_C = 50.0
BATT_TEMP_BOUNDS = (-2.0, 2.0)  # -100..+100 degC
TIME_IN_GEAR_SCALE_S = 30.0  # time in gear / 30 s, clipped to [0, 1]

# Assumption (ours): a shift costs as much reward as 1 kJ of battery energy (0.1
# unit). The rotor-synchronisation energy of a shift is already in the physics;
# this penalty stands for drivability and wear, and keeps a policy from
# toggling gears when they are nearly equal. Set it to 0 for pure energy.
DEFAULT_SHIFT_PENALTY = 0.1
ACTION_MODE_DOCS = {
    "regen": "Box([0], [1]) float32: regen fraction; the gear is the best_gear rule's "
             "(single-speed vehicles: the one gear)",
    "gear": "Discrete(n_gears): gear index (0 = first, 11.16:1 on the bolt2), full regen",
    "gear+regen": "Box([-1, -1], [1, 1]) float32: a[0] picks the gear (n_gears equal bins "
                  "of [-1, 1]; two gears: a[0] < 0 -> gear 0, else gear 1), a[1] -> regen "
                  "fraction (a[1] + 1) / 2",
}

_check_choice = check_choice  # the name the Volt env imported


@dataclasses.dataclass(frozen=True)
class BEVEnvOptions(EnvOptions):
    """The arguments of the Bolt envs (``BoltBEVEnv``, ``Bolt2SpeedEnv`` and their
    vector envs): :class:`~evgym.envs.options.EnvOptions` plus the shift penalty.
    ``vehicle`` and ``action_mode`` default to the env's (``None``)."""

    vehicle: Any = option(None, "bundled vehicle name or YAML path (None: the env's, "
                                "\"bolt\" or \"bolt2\")")
    action_mode: str | None = option(None, "what an action sets (None: the env's default; "
                                           "see Action)")
    shift_penalty: float = option(DEFAULT_SHIFT_PENALTY, "reward units per shift "
                                                         "(assumption)", _non_negative)


class BEVCore(EpisodeCore):
    """Episode core for a :class:`BEVParams` vehicle (any number of gears).

    Vehicle features of the observation: wheel demand power of the coming step
    / 150 kW, SOC, battery temperature / 50 degC, current gear one-hot
    (``n_gears`` entries), time in gear / 30 s (clipped to 1).
    """

    history_signals = ("speed_mps", "soc", "batt_power_w", "gear")

    def __init__(self, num_envs: int = 1, *, vehicle="bolt", action_mode: str = "regen",
                 action_modes=tuple(ACTION_MODE_DOCS), shift_penalty=DEFAULT_SHIFT_PENALTY,
                 unmet_penalty=DEFAULT_UNMET_PENALTY, **core_kwargs):
        params = vehicle_params(vehicle, kinds=("bev",))
        self.params = params
        _check_choice(action_mode, "action_mode", action_modes)
        if action_mode in ("gear", "gear+regen") and params.n_gears < 2:
            raise ValueError(f"action_mode {action_mode!r} needs a vehicle with 2 or more "
                             f"gears; {params.name!r} has {params.n_gears}")
        self.action_mode = action_mode
        self.shift_penalty = self._penalty(shift_penalty, "shift_penalty")
        self.unmet_penalty = self._penalty(unmet_penalty, "unmet_penalty")
        n = params.n_gears
        if action_mode == "regen":
            self._action_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        elif action_mode == "gear":
            self._action_space = spaces.Discrete(n)
        else:
            self._action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        # the built-in rule of `evgym range` picks the gear of the "regen" action
        self._gear_rule = best_gear if action_mode == "regen" and n > 1 else None
        super().__init__(num_envs, **core_kwargs)

    @staticmethod
    def _penalty(value, name: str) -> float:
        return _positive(value, name, allow_zero=True)

    # ---- hooks

    @property
    def soc_min(self) -> float:
        return float(self.params.battery.soc_min)

    @property
    def single_action_space(self) -> spaces.Space:
        return self._action_space

    def initial_state(self, n, soc, batt_temp_c, v_mps):
        # Start in the lowest gear that keeps the machine within its speed range.
        gear, _ = feasible_gear(self.params, np.zeros(n, dtype=np.int64), v_mps)
        return initial_state(self.params, n, soc=soc, temp_c=batt_temp_c, gear=gear)

    def make_demand(self, v0_mps, v1_mps, grade, ambient_c, dt_s):
        return StepDemand(v0_mps, v1_mps, grade, ambient_c, dt_s)

    def controls_from_actions(self, actions, state, demand):
        n = self.num_envs
        g = self.params.n_gears
        if self.action_mode == "regen":
            frac = actions.reshape(n)
            if self._gear_rule is None:
                gear = state.gear.copy()
            else:
                gear = self._gear_rule(self.params, state, demand).gear
        elif self.action_mode == "gear":
            gear = actions.reshape(n).astype(np.int64)
            frac = np.ones(n)
        else:
            a = actions.reshape(n, 2)
            gear = np.clip(np.floor((a[:, 0] + 1.0) * 0.5 * g), 0, g - 1).astype(np.int64)
            frac = (a[:, 1] + 1.0) * 0.5
        controls = BEVControls(gear=gear, regen_fraction=frac)
        return controls, {"gear_requested": gear.copy(), "regen_fraction": frac.copy()}

    def physics_step(self, state, demand, controls):
        return bev_step(self.params, state, demand, controls)

    def soc(self, state):
        return state.battery.soc

    def vehicle_feature_bounds(self):
        g = self.params.n_gears
        names = ["wheel_power", "soc", "batt_temp"] + [f"gear_{i}" for i in range(g)] + [
            "time_in_gear"]
        low = np.array([POWER_BOUNDS[0], 0.0, BATT_TEMP_BOUNDS[0]] + [0.0] * g + [0.0])
        high = np.array([POWER_BOUNDS[1], 1.0, BATT_TEMP_BOUNDS[1]] + [1.0] * g + [1.0])
        return names, low, high

    def wheel_demand_w(self, demand) -> np.ndarray:
        """Wheel power the coming step asks for (W; negative when braking)."""
        p = self.params
        f = road_forces(p.road, demand.v_mean_mps, demand.accel_mps2, demand.grade,
                        demand.ambient_c, p.gearbox.extra_mass_kg)
        return f.total_n * demand.v_mean_mps

    def vehicle_features(self, state, demand):
        g = self.params.n_gears
        one_hot = (state.gear[:, None] == np.arange(g)[None, :]).astype(float)
        return np.concatenate([
            (self.wheel_demand_w(demand) / POWER_SCALE_W)[:, None],
            np.asarray(state.battery.soc, dtype=float)[:, None],
            (np.asarray(state.battery.temp_c, dtype=float) / BATT_TEMP_SCALE_C)[:, None],
            one_hot,
            np.minimum(state.time_in_gear_s / TIME_IN_GEAR_SCALE_S, 1.0)[:, None],
        ], axis=1)

    def reward_terms(self, result, demand, controls):
        dt = demand.dt_s
        unmet_j = np.maximum(result.unmet_power_w, 0.0) * dt
        return {
            "energy": -(result.batt_power_w * dt) / ENERGY_UNIT_J,
            "shift": np.where(result.shifted, -self.shift_penalty, 0.0),
            "unmet": -self.unmet_penalty * unmet_j / ENERGY_UNIT_J,
        }

    def step_info(self, result, demand, controls):
        dt = demand.dt_s
        return {
            "accel_mps2": np.asarray(demand.accel_mps2, dtype=float),
            "wheel_power_w": result.wheel_power_w,
            "batt_power_w": result.batt_power_w,
            "batt_energy_j": result.batt_power_w * dt,
            "batt_current_a": result.batt_current_a,
            "batt_voltage_v": result.batt_voltage_v,
            "unmet_power_w": np.maximum(result.unmet_power_w, 0.0),
            "unmet_energy_j": np.maximum(result.unmet_power_w, 0.0) * dt,
            "friction_brake_w": result.friction_brake_w,
            "regen_wheel_w": result.regen_wheel_w,
            "mot_speed_radps": result.mot_speed_radps,
            "mot_torque_nm": result.mot_torque_nm,
            "hvac_w": result.hvac_w,
            "shifted": np.asarray(result.shifted, dtype=bool),
            "gear_overridden": np.asarray(result.gear_overridden, dtype=bool),
        }

    def state_info(self, state):
        return {
            "soc": np.array(state.battery.soc, dtype=float),
            "batt_temp_c": np.array(state.battery.temp_c, dtype=float),
            "gear": np.array(state.gear, dtype=np.int64),
            "time_in_gear_s": np.array(state.time_in_gear_s, dtype=float),
        }

    def render_frame(self, i: int) -> np.ndarray:
        panels = [("soc", "SOC", 1.0), ("batt_power_w", "battery kW", 1e-3)]
        if self.params.n_gears > 1:
            panels.append(("gear", "gear", 1.0))
        return self.draw_dashboard(i, panels, f"{self.params.name} [{self.action_mode}]")


def build_bev_core(env_cls, num_envs: int, options: BEVEnvOptions | None = None,
                   **kwargs) -> BEVCore:
    """The core of ``env_cls`` (its defaults and action modes) for ``num_envs`` envs,
    from ``options`` or the keyword arguments of :class:`BEVEnvOptions`."""
    if options is None:
        options = BEVEnvOptions.from_kwargs(kwargs)
    elif kwargs:
        raise TypeError("give either options or keyword arguments, not both")
    core_kwargs = options.core_kwargs()
    if core_kwargs["vehicle"] is None:
        core_kwargs["vehicle"] = env_cls.DEFAULT_VEHICLE
    if core_kwargs["action_mode"] is None:
        core_kwargs["action_mode"] = env_cls.DEFAULT_ACTION_MODE
    return BEVCore(num_envs, action_modes=env_cls.ACTION_MODES, **core_kwargs)


class _BEVEnv(CoreEnv):
    """Shared single-env shell; subclasses set the vehicle and action modes."""

    DEFAULT_VEHICLE = "bolt"
    ACTION_MODES: tuple[str, ...] = ("regen",)
    DEFAULT_ACTION_MODE = "regen"
    options_class = BEVEnvOptions

    def __init__(self, **options):
        self.options = BEVEnvOptions.from_kwargs(options)
        self.core = build_bev_core(type(self), 1, self.options)
        self._adopt_core(self.options.render_mode)

    __init__.__signature__ = options_signature(BEVEnvOptions)


class BoltBEVEnv(_BEVEnv):
    """Regenerative-braking control of the single-speed 2017 Chevrolet Bolt EV.

    Id ``evgym/BoltBEV-v0``; vehicle ``"bolt"`` (``configs/vehicles/bolt.yaml``).

    Action
        ``action_mode="regen"`` (the only mode): ``Box([0], [1], float32)``, the
        fraction of each braking demand to regenerate (then limited by the speed
        ramp, machine torque, battery charge power and the regen SOC ceiling; the
        rest goes to the friction brakes). Actions outside the space, or NaN, raise
        ValueError; they are never clipped.

    Observation
        Flat float32 ``Box``; features (names in ``env.observation_names``),
        each clipped into its bounds:

        ====================  ==========================================  ===========
        feature               meaning                                     bounds
        ====================  ==========================================  ===========
        speed                 speed now / 40 m/s                          [0, 2]
        accel                 acceleration of the coming step / 4 m/s^2   [-3, 3]
        wheel_power           wheel demand power of the coming step /     [-10, 10]
                              150 kW (road load + grade + inertia)
        soc                   battery SOC                                 [0, 1]
        batt_temp             battery temperature / 50 degC               [-2, 2]
        gear_0..gear_{n-1}    current gear one-hot (one entry here)       [0, 1]
        time_in_gear          time in gear / 30 s, clipped                [0, 1]
        ambient               ambient temperature / 50 degC               [-2, 2]
        preview_speed_1..P    next P = round(preview_s / dt_s) sample     [0, 2]
                              speeds / 40 m/s (held at the episode end)
        mean_speed_next_{H}s  only with ``route_preview_s``: mean speed   [0, 2]
                              over the next H s of the episode / 40 m/s
                              (0 past its end), one per horizon H
        time_to_go            only with ``route_preview_s``: episode      [0, 1]
                              time left / the longest H, clipped
        ====================  ==========================================  ===========

    Reward
        ``-(battery terminal energy of the step, J) / 1e4`` (1 unit = 10 kJ;
        regeneration earns reward) ``- shift_penalty * shifted
        - unmet_penalty * (unmet demand energy, J) / 1e4``. The terms are in
        ``info["rewards"]`` (``energy``, ``shift``, ``unmet``) and sum to the
        reward; ``info`` also carries the unscaled signals (``speed_mps``,
        ``soc``, ``gear``, ``batt_power_w``, ``batt_energy_j``,
        ``unmet_power_w``, ``time_s``, ``cycle``, ...).

    Episode End
        ``truncated`` when the cycle (or its random segment) ends;
        ``terminated`` when the SOC reaches the battery's ``soc_min``.

    Arguments
        Keyword arguments, the fields of :class:`BEVEnvOptions` (each with its
        default, meaning and check; ``gymnasium.make(id, **kwargs)`` and the vector
        envs take the same). A bad value, or an unknown name, raises ValueError
        naming the argument. The route preview is described in
        :class:`evgym.envs.core.EpisodeCore`.
        ``reset(options=...)`` takes ``cycle`` (name or index in the set),
        ``init_soc``, ``ambient_c``, ``batt_temp_c`` and ``random_segment`` for
        one episode.
    """

    DEFAULT_VEHICLE = "bolt"
    ACTION_MODES = ("regen",)
    DEFAULT_ACTION_MODE = "regen"


class Bolt2SpeedEnv(_BEVEnv):
    """Gear choice (and regen) for the Bolt EV with a two-speed gearbox (11.16 / 6.46).

    Id ``evgym/Bolt2Speed-v0``; vehicle ``"bolt2"`` (``configs/vehicles/bolt_2speed.yaml``).

    Action (``action_mode``)
        - ``"gear"`` (default): ``Discrete(2)``; 0 = first gear (11.16:1),
          1 = second gear (6.46:1); full regeneration.
        - ``"regen"``: ``Box([0], [1], float32)`` regen fraction; the built-in
          ``best_gear`` rule (evgym.controllers.bev) picks the gear each step.
        - ``"gear+regen"``: ``Box([-1, -1], [1, 1], float32)``; ``a[0] < 0`` ->
          gear 0 (first, 11.16:1), ``a[0] >= 0`` -> gear 1; ``a[1]`` maps
          linearly to the regen fraction ``(a[1] + 1) / 2`` (-1 -> none, 1 -> full).

        A requested gear that would overspeed the machine is replaced by the
        physics with the next feasible higher gear (``info["gear_overridden"]``).
        Actions outside the space, or NaN, raise ValueError.

    Observation, Reward, Episode End, Arguments
        As :class:`BoltBEVEnv`, with two gear one-hot entries. Every shift
        (agent's or rule's) costs ``shift_penalty`` (default 0.1 unit = 1 kJ
        equivalent); the rotor-synchronisation energy of the shift is already in
        the battery energy. Episodes start in the lowest gear feasible at the
        starting speed.
    """

    DEFAULT_VEHICLE = "bolt2"
    ACTION_MODES = ("gear", "regen", "gear+regen")
    DEFAULT_ACTION_MODE = "gear"
