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

from evgym.controllers.bev import DEFAULT_HYSTERESIS_W, best_gear
from evgym.envs import bev_kernels as bk
from evgym.envs.core import (
    ACCEL_SCALE_MPS2,
    AMBIENT_SCALE_C,
    SPEED_SCALE_MPS,
    CompiledStepCore,
    _positive,
)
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
from evgym.physics.battery import BatteryState
from evgym.physics.compiled import run_rows
from evgym.physics.road_load import road_forces
from evgym.vehicles.bev import (
    _N_OUT,
    BEVControls,
    BEVState,
    BEVStepResult,
    StepDemand,
    bev_step,
    feasible_gear,
    initial_state,
    kernel_params,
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


class BEVCore(CompiledStepCore):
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
        # the episode is the trip of the cabin warm-up (a cabin soaked at the ambient)
        return StepDemand(v0_mps, v1_mps, grade, ambient_c, dt_s,
                          trip_time_s=self.episode_step * dt_s)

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

    # ---- compiled step (bev_kernels): the hooks above, fused into one call per step

    _MODE_CODES = {"regen": bk.MODE_REGEN, "gear": bk.MODE_GEAR,
                   "gear+regen": bk.MODE_GEAR_REGEN}
    # the hooks the compiled step fuses; replacing one on an instance selects the
    # hooks' composition (EpisodeCore.step) for that instance
    _STEP_HOOKS = ("make_demand", "controls_from_actions", "physics_step", "reward_terms",
                   "step_info", "soc", "state_info")

    def _kernel_consts(self):
        """What the compiled step needs besides the per-step arrays (built once)."""
        consts = getattr(self, "_consts", None)
        if consts is None:
            kp = kernel_params(self.params)
            tables = [kp.ratios, kp.efficiencies, kp.ocv_soc, kp.ocv_cell_v, kp.rc_soc,
                      kp.r_soc_factor, kp.c_soc_factor]
            settings = np.zeros(bk.N_SETTINGS)
            settings[bk.C_DT] = self.dt_s
            settings[bk.C_MODE] = self._MODE_CODES[self.action_mode]
            settings[bk.C_RULE] = float(self._gear_rule is not None)
            settings[bk.C_HYSTERESIS] = DEFAULT_HYSTERESIS_W
            settings[bk.C_SHIFT_PENALTY] = self.shift_penalty
            settings[bk.C_UNMET_PENALTY] = self.unmet_penalty
            settings[bk.C_ENERGY_UNIT] = ENERGY_UNIT_J
            settings[bk.C_SOC_MIN] = self.soc_min
            settings[bk.C_PREVIEW] = self.preview_steps
            settings[bk.C_SCALES:] = (SPEED_SCALE_MPS, ACCEL_SCALE_MPS2, POWER_SCALE_W,
                                      BATT_TEMP_SCALE_C, TIME_IN_GEAR_SCALE_S, AMBIENT_SCALE_C)
            consts = self._consts = (
                kp.rows, np.concatenate(tables), np.cumsum([t.size for t in tables]),
                np.stack([self._speed, self._grade, self._amb, self._time_s]), settings,
                np.stack([self.obs_low, self.obs_high]).astype(float),
                int(self.route_steps.size))
        return consts

    def step(self, actions: np.ndarray, speeds: tuple[np.ndarray, np.ndarray] | None = None,
             ends: np.ndarray | None = None):
        """:meth:`EpisodeCore.step` in one compiled call (:func:`bev_kernels.bev_env_step_k`).

        Same results as the hooks (``controls_from_actions``, ``physics_step``,
        ``reward_terms``, ``step_info``) and ``observe`` compute; the next
        observation is made in the same call and kept for :meth:`observe`.
        ``speeds`` / ``ends`` (the platoon's followers) take the hooks' composition.
        """
        if self._needs_hooks_step(speeds, ends):
            return super().step(actions, speeds=speeds, ends=ends)
        self._ends_outside = None
        rows, tables, ends, cycles, settings, bounds, n_route = self._kernel_consts()
        n = self.num_envs
        st, b = self.state, self.state.battery
        fb = np.empty((bk.N_FLOAT, n))
        ib = np.empty((4, n), dtype=np.int64)
        bb = np.empty((4, n), dtype=bool)
        obs = np.empty((n, bounds.shape[1]), dtype=np.float32)
        run_rows(bk.bev_env_step_k, n, rows, tables, ends, cycles, self.cycle_index, self.k,
                 self.end, self.amb_const, self.episode_step, b.soc, b.v1_v, b.v2_v, b.temp_c,
                 st.gear, st.time_in_gear_s,
                 np.asarray(actions, dtype=float).reshape(n, -1), settings, bounds,
                 fb, ib, bb, obs)
        gear = ib[bk.I_GEAR]
        s0 = bk.F_STATE
        self.state = BEVState(battery=BatteryState(fb[s0], fb[s0 + 1], fb[s0 + 2], fb[s0 + 3]),
                              time_in_gear_s=fb[s0 + 4], gear=gear.copy())
        self._physics_blocks = (fb, ib, bb)  # _last_physics is built from them on demand
        self.k = ib[bk.I_K]
        self.episode_step = ib[bk.I_EPISODE_STEP]
        self._route_columns(obs, bounds, n_route)
        # what observe and cycle_info will be asked for next, valid while the state
        # and the positions are these (any other step or reset replaces them)
        self._made = (self.state, self.k, obs, fb[bk.F_NOW:bk.F_NOW + 3])
        r0, x0 = bk.F_REWARD, bk.F_EXTRA
        terms = {"energy": fb[r0 + 1], "shift": fb[r0 + 2], "unmet": fb[r0 + 3]}
        info = {
            "accel_mps2": fb[x0], "wheel_power_w": fb[0], "batt_power_w": fb[15],
            "batt_energy_j": fb[x0 + 1], "batt_current_a": fb[16], "batt_voltage_v": fb[17],
            "unmet_power_w": fb[x0 + 2], "unmet_energy_j": fb[x0 + 3],
            "friction_brake_w": fb[5], "regen_wheel_w": fb[6], "mot_speed_radps": fb[9],
            "mot_torque_nm": fb[10], "hvac_w": fb[14], "shifted": bb[bk.B_SHIFTED],
            "gear_overridden": bb[bk.B_OVERRIDDEN],
            "gear_requested": ib[bk.I_REQUESTED].copy(), "regen_fraction": fb[bk.F_FRAC].copy(),
        }
        if self.record_history:
            self._record_history(info, self.state)
        return fb[r0], bb[bk.B_TERMINATED], bb[bk.B_TRUNCATED], terms, info

    def physics_from_blocks(self, blocks):
        fb, ib, bb = blocks
        f = list(fb)
        result = BEVStepResult(*f[:7], ib[bk.I_GEAR], bb[bk.B_OVERRIDDEN],
                               bb[bk.B_SHIFTED], *f[7:_N_OUT])
        d0 = bk.F_DEMAND
        controls = BEVControls(gear=ib[bk.I_REQUESTED], regen_fraction=f[bk.F_FRAC])
        return StepDemand(*f[d0:d0 + 4], self.dt_s), controls, result

    def observe(self) -> np.ndarray:
        """Observation of every env, float32 (num_envs, obs_dim), clipped into bounds."""
        made = self._made_by_step()
        if made is not None:
            return made[0].copy()
        if not self._hooks_are_fused(("vehicle_features", "make_demand")):
            return super().observe()
        rows, _, _, cycles, settings, bounds, n_route = self._kernel_consts()
        st = self.state
        obs = np.empty((self.num_envs, bounds.shape[1]), dtype=np.float32)
        bk.bev_observe_k(rows, self.params.n_gears, cycles, self.cycle_index, self.k, self.end,
                         self.amb_const, st.battery.soc, st.battery.temp_c, st.gear,
                         st.time_in_gear_s, settings, bounds, obs)
        self._route_columns(obs, bounds, n_route)
        return obs

    def render_frame(self, i: int) -> np.ndarray:
        panels = [("soc", "SOC", 1.0), ("batt_power_w", "battery kW", 1e-3)]
        if self.params.n_gears > 1:
            panels.append(("gear", "gear", 1.0))
        return self.draw_dashboard(i, panels, f"{self.params.name} [{self.action_mode}]")


# BEVCore's hooks as defined above: the compiled step computes what they compute
BEVCore.fuse_hooks(("vehicle_features", "make_demand"))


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
