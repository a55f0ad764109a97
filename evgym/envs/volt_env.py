"""Gymnasium env for the Chevrolet Volt Gen II style PHEV: mode and engine power choice.

``VoltPHEVEnv`` (``evgym/VoltPHEV-v0``) is a thin :class:`gymnasium.Env` shell
around a :class:`VoltCore` of batch 1; the vector env in
:mod:`evgym.envs.volt_vector` uses the same core with batch N, so a vector env
equals N single envs exactly.

Reward unit: 1 reward unit = 10 kJ (2.78 Wh) of energy, fuel (at its lower
heating value) and battery terminal energy alike (:data:`ENERGY_UNIT_J`, the
unit of the BEV envs).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from gymnasium import spaces

from evgym.controllers.volt import mode_engine_power_w, supervisor_row
from evgym.envs import volt_kernels as vk
from evgym.envs.bev_env import (
    BATT_TEMP_BOUNDS,
    BATT_TEMP_SCALE_C,
    ENERGY_UNIT_J,
    POWER_BOUNDS,
    POWER_SCALE_W,
)
from evgym.envs.core import (
    ACCEL_SCALE_MPS2,
    AMBIENT_SCALE_C,
    SPEED_SCALE_MPS,
    CompiledStepCore,
    _flag,
    _positive,
)
from evgym.envs.options import (
    AMBIENT_CHECK,
    DEFAULT_UNMET_PENALTY,
    EnvOptions,
    _number_or_range,
    check_choice,
    option,
    options_signature,
)
from evgym.envs.single_base import CoreEnv
from evgym.physics.battery import BatteryState
from evgym.physics.compiled import run_rows
from evgym.physics.road_load import road_forces
from evgym.vehicles import volt as vk_step
from evgym.vehicles.bev import StepDemand
from evgym.vehicles.kind import vehicle_params
from evgym.vehicles.volt import (
    ENGINE_TO_BATTERY_EFFICIENCY,
    LER,
    MODE_NAMES,
    N_MODES,
    VoltControls,
    VoltState,
    initial_state,
    kernel_params,
    volt_step,
    warm_state,
)

# Observation scales of the Volt features (values are clipped into the bounds).
ENGINE_SPEED_SCALE_RADPS = 600.0  # engine speed / 600 rad/s (max 586 rad/s = 5600 rpm)
ENGINE_SPEED_BOUNDS = (0.0, 1.2)
COOLANT_SCALE_C = 100.0
COOLANT_BOUNDS = (-1.0, 1.5)  # -100..+150 degC
CATALYST_SCALE_C = 800.0
CATALYST_BOUNDS = (-0.125, 1.5)  # -100..+1200 degC
TIME_SINCE_SWITCH_SCALE_S = 30.0  # time since the last mode switch / 30 s, clipped to [0, 1]

DEFAULT_AMBIENT_C = 22.0
DEFAULT_N_POWER_LEVELS = 11  # 0, 7.5, ..., 75 kW on the Volt

# Assumption (ours), as the BEV shift penalty: a mode switch costs as much reward as
# 1 kJ (0.1 unit). The physics already books the switch's auxiliary-pump spike and,
# on an EV -> ER switch, the cranking fuel and the engine spin-up; this penalty
# stands for drivability (clutch events) and keeps a policy from chattering between
# nearly equal modes. Set it to 0 for pure energy.
DEFAULT_SWITCH_PENALTY = 0.1

# Assumption (ours): fuel -> battery efficiency of charge-sustaining operation, used to
# turn the SOC deficit at the end of an episode into fuel energy (SAE J1711 style):
# ~0.33 brake efficiency on the optimal operating line x ~0.92 generator + inverter x
# ~0.97 battery charging ~= 0.3 J of battery energy per J of fuel.
DEFAULT_CS_EFFICIENCY = ENGINE_TO_BATTERY_EFFICIENCY

ACTION_MODE_DOCS = {
    "mode": "Discrete(5): the mode (0 EV1, 1 EV2, 2 LER, 3 FER, 4 HER); the engine power "
            "is the built-in supervisor's charge-sustaining request (at least "
            "mode_engine_min_power_w)",
    "mode+power": "MultiDiscrete([5, n_power_levels]): mode, and engine power level j -> "
                  "j / (n_power_levels - 1) x engine max power",
    "continuous": "Box([-1, -1], [1, 1]) float32: a[0] -> mode (5 equal bins of [-1, 1]), "
                  "a[1] -> engine power (a[1] + 1) / 2 x engine max power",
    "control": "Discrete(2 + 3 n_power_levels): one joint control, 0 EV1, 1 EV2, then "
               "LER, FER, HER at each engine power level (the DP's control set)",
}


def control_mode_level(index, n_power_levels: int) -> tuple[np.ndarray, np.ndarray]:
    """(mode, power level) of ``"control"`` actions: 0 EV1, 1 EV2, and index
    ``2 + k`` is ER mode ``LER + k // n_power_levels`` at level ``k % n_power_levels``
    (an EV mode's level is 0). The order is ``evgym.agents.dp.VoltControlSet``'s."""
    index = np.asarray(index, dtype=np.int64)
    k = np.maximum(index - LER, 0)
    ev = index < LER
    return (np.where(ev, index, LER + k // n_power_levels),
            np.where(ev, 0, k % n_power_levels))


def _non_negative(value, name: str) -> float:
    return _positive(value, name, allow_zero=True)


def _action_mode(value, name: str = "action_mode") -> str:
    check_choice(value, name, tuple(ACTION_MODE_DOCS))
    return value


def _power_levels(value, name: str = "n_power_levels") -> int:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 2:
        raise ValueError(f"{name} must be an integer >= 2, got {value!r}")
    return int(value)


def _cs_efficiency(value, name: str = "cs_efficiency") -> float:
    eff = _non_negative(value, name)
    if not 0.0 < eff <= 1.0:
        raise ValueError(f"{name} must lie in (0, 1], got {value!r}")
    return eff


def _check_engine_floor(floor: float, action_mode: str) -> None:
    """``mode_engine_min_power_w`` > 0 sets the built-in request of ``"mode"`` only."""
    if floor > 0.0 and action_mode != "mode":
        raise ValueError("mode_engine_min_power_w sets the built-in engine power of "
                         f"action_mode 'mode' only; action_mode is {action_mode!r}")


@dataclasses.dataclass(frozen=True)
class VoltEnvOptions(EnvOptions):
    """The arguments of the Volt env and its vector env:
    :class:`~evgym.envs.options.EnvOptions` with the Volt's defaults (vehicle
    ``"volt"``, action mode ``"mode"``, initial SOC the charge-sustaining target,
    22 degC), plus the engine power levels, the engine's start state, the
    switch penalty and the end-of-episode SOC correction."""

    vehicle: Any = option("volt", "bundled vehicle name or YAML path, or a VoltParams")
    action_mode: str = option("mode", "what an action sets (see Action)", _action_mode)
    init_soc: Any = option(None, "initial SOC, a number or a (low, high) range drawn per "
                                 "episode (None: the charge-sustaining target, 0.17)",
                           _number_or_range(0.0, 1.0, none_ok=True))
    ambient_c: Any = option(DEFAULT_AMBIENT_C, "ambient temperature in degC, a number or a "
                                               "range; None: the cycle's ambient column, "
                                               "else 20", AMBIENT_CHECK)
    n_power_levels: int = option(DEFAULT_N_POWER_LEVELS, "engine power levels of "
                                                         "\"mode+power\" and \"control\"",
                                 _power_levels)
    cold_start: bool = option(False, "True: coolant and catalyst at the episode's starting "
                                     "ambient; False: warm engine, catalyst lit", _flag)
    switch_penalty: float = option(DEFAULT_SWITCH_PENALTY, "reward units per mode switch "
                                                           "(assumption)", _non_negative)
    soc_correction: bool = option(True, "charge the SOC deficit at the episode end as fuel "
                                        "(SAE J1711 style)", _flag)
    cs_efficiency: float = option(DEFAULT_CS_EFFICIENCY, "engine-to-battery efficiency of "
                                                         "the SOC correction (assumption)",
                                  _cs_efficiency)
    mode_engine_min_power_w: float = option(0.0, "least engine power of the \"mode\" "
                                                 "action's built-in request (W); any other "
                                                 "action mode rejects a value > 0",
                                            _non_negative)

    def check_together(self) -> None:
        super().check_together()
        _check_engine_floor(float(self.mode_engine_min_power_w), self.action_mode)


class VoltCore(CompiledStepCore):
    """Episode core for a :class:`VoltParams` vehicle.

    Vehicle features of the observation: wheel demand power of the coming step /
    150 kW, SOC, battery temperature / 50 degC, engine speed / 600 rad/s, engine
    on (0/1), coolant / 100 degC, catalyst / 800 degC, current mode one-hot (EV1,
    EV2, LER, FER, HER), time since the last mode switch / 30 s (clipped to 1).
    """

    history_signals = ("speed_mps", "soc", "mode", "engine_power_w", "batt_power_w")

    def __init__(self, num_envs: int = 1, *, vehicle="volt", action_mode: str = "mode",
                 n_power_levels: int = DEFAULT_N_POWER_LEVELS, cold_start: bool = False,
                 switch_penalty=DEFAULT_SWITCH_PENALTY, unmet_penalty=DEFAULT_UNMET_PENALTY,
                 soc_correction: bool = True, cs_efficiency=DEFAULT_CS_EFFICIENCY,
                 mode_engine_min_power_w=0.0, init_soc=None, **core_kwargs):
        params = vehicle_params(vehicle, kinds=("volt",))
        self.params = params
        self.action_mode = _action_mode(action_mode)
        self.n_power_levels = _power_levels(n_power_levels)
        self.cold_start = _flag(cold_start, "cold_start")
        self.soc_correction = _flag(soc_correction, "soc_correction")
        self.switch_penalty = _non_negative(switch_penalty, "switch_penalty")
        self.unmet_penalty = _non_negative(unmet_penalty, "unmet_penalty")
        self.cs_efficiency = _cs_efficiency(cs_efficiency)
        self.target_soc = float(params.charge_sustaining.target_soc)
        self.engine_max_power_w = float(params.drive_unit.engine_max_power_w)
        floor = _non_negative(mode_engine_min_power_w, "mode_engine_min_power_w")
        if floor > self.engine_max_power_w:
            raise ValueError(f"mode_engine_min_power_w must be at most the engine's "
                             f"{self.engine_max_power_w:g} W, got {mode_engine_min_power_w!r}")
        _check_engine_floor(floor, action_mode)
        self.mode_engine_min_power_w = floor
        self.batt_nominal_energy_j = float(params.battery.nominal_energy_wh) * 3600.0
        self.fuel_lhv_j_per_g = float(params.engine.fuel_lhv_j_per_kg) * 1e-3
        self.power_levels_w = np.linspace(0.0, self.engine_max_power_w, self.n_power_levels)
        if action_mode == "mode":
            self._action_space = spaces.Discrete(N_MODES)
        elif action_mode == "mode+power":
            self._action_space = spaces.MultiDiscrete([N_MODES, self.n_power_levels])
        elif action_mode == "control":
            self._action_space = spaces.Discrete(LER + (N_MODES - LER) * self.n_power_levels)
        else:
            self._action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._resetting = np.zeros(0, dtype=np.int64)
        super().__init__(num_envs, init_soc=self.target_soc if init_soc is None else init_soc,
                         **core_kwargs)

    # ---- hooks

    @property
    def soc_min(self) -> float:
        return float(self.params.battery.soc_min)

    @property
    def single_action_space(self) -> spaces.Space:
        return self._action_space

    def reset_envs(self, indices, options=None, segment=None) -> None:
        # initial_state needs each new episode's starting ambient (cold start);
        # CompiledStepCore.reset_envs drops what the last step made
        self._resetting = np.asarray(indices, dtype=np.int64).reshape(-1)
        super().reset_envs(indices, options, segment)

    def start_ambient_c(self, idx: np.ndarray) -> np.ndarray:
        """Ambient temperature at the first sample of the episodes of envs ``idx``."""
        amb = self.amb_const[idx]
        return np.where(np.isnan(amb), self._amb[self.cycle_index[idx], self.start[idx]], amb)

    def initial_state(self, n, soc, batt_temp_c, v_mps):
        if self.cold_start:
            amb = self.start_ambient_c(self._resetting)
            return initial_state(self.params, n, soc=soc, temp_c=batt_temp_c, coolant_c=amb,
                                 catalyst_c=amb)
        return warm_state(self.params, n, soc=soc, temp_c=batt_temp_c)

    def make_demand(self, v0_mps, v1_mps, grade, ambient_c, dt_s):
        return StepDemand(v0_mps, v1_mps, grade, ambient_c, dt_s)

    def wheel_demand_w(self, demand) -> np.ndarray:
        """Wheel power the coming step asks for (W; negative when braking)."""
        p = self.params
        f = road_forces(p.road, demand.v_mean_mps, demand.accel_mps2, demand.grade,
                        demand.ambient_c)
        return f.total_n * demand.v_mean_mps

    def rule_engine_power_w(self, state, demand, rule=None) -> np.ndarray:
        """Engine power of the ``"mode"`` action: the supervisor's CS request, else
        the power the demand needs, at least ``mode_engine_min_power_w`` (see
        :class:`VoltPHEVEnv`, Action, and
        :func:`evgym.controllers.volt.mode_engine_power_w`; ``rule``: the
        supervisor's controls of this state and demand, if already computed)."""
        return mode_engine_power_w(self.params, state, demand,
                                   min_power_w=self.mode_engine_min_power_w, rule=rule)

    def controls_from_actions(self, actions, state, demand):
        n = self.num_envs
        if self.action_mode == "mode":
            mode = actions.reshape(n).astype(np.int64)
            power = self.rule_engine_power_w(state, demand)
        elif self.action_mode == "mode+power":
            a = actions.reshape(n, 2)
            mode = a[:, 0].astype(np.int64)
            power = self.power_levels_w[a[:, 1]]
        elif self.action_mode == "control":
            mode, level = control_mode_level(actions.reshape(n).astype(np.int64),
                                             self.n_power_levels)
            power = self.power_levels_w[level]
        else:
            a = actions.reshape(n, 2)
            mode = np.clip(np.floor((a[:, 0] + 1.0) * 0.5 * N_MODES), 0, N_MODES - 1
                           ).astype(np.int64)
            power = (a[:, 1] + 1.0) * 0.5 * self.engine_max_power_w
        # the engine runs in the extended-range modes only; in EV modes it asks nothing
        power = np.where(mode >= LER, power, 0.0)
        controls = VoltControls(mode=mode, engine_power_w=power, regen_fraction=np.ones(n))
        return controls, {"mode_requested": mode.copy(),
                          "engine_power_request_w": power.copy()}

    def physics_step(self, state, demand, controls):
        return volt_step(self.params, state, demand, controls)

    def soc(self, state):
        return state.battery.soc

    def vehicle_feature_bounds(self):
        names = ["wheel_power", "soc", "batt_temp", "engine_speed", "engine_on", "coolant",
                 "catalyst", *[f"mode_{m}" for m in MODE_NAMES], "time_since_switch"]
        low = np.array([POWER_BOUNDS[0], 0.0, BATT_TEMP_BOUNDS[0], ENGINE_SPEED_BOUNDS[0], 0.0,
                        COOLANT_BOUNDS[0], CATALYST_BOUNDS[0]] + [0.0] * N_MODES + [0.0])
        high = np.array([POWER_BOUNDS[1], 1.0, BATT_TEMP_BOUNDS[1], ENGINE_SPEED_BOUNDS[1], 1.0,
                         COOLANT_BOUNDS[1], CATALYST_BOUNDS[1]] + [1.0] * N_MODES + [1.0])
        return names, low, high

    def vehicle_features(self, state, demand):
        one_hot = (state.mode[:, None] == np.arange(N_MODES)[None, :]).astype(float)

        def col(x):
            return np.asarray(x, dtype=float)[:, None]

        return np.concatenate([
            col(self.wheel_demand_w(demand) / POWER_SCALE_W),
            col(state.battery.soc),
            col(state.battery.temp_c / BATT_TEMP_SCALE_C),
            col(state.engine_speed_radps / ENGINE_SPEED_SCALE_RADPS),
            col(state.engine_on),
            col(state.coolant_c / COOLANT_SCALE_C),
            col(state.catalyst_c / CATALYST_SCALE_C),
            one_hot,
            col(np.minimum(state.time_since_switch_s / TIME_SINCE_SWITCH_SCALE_S, 1.0)),
        ], axis=1)

    def soc_correction_j(self, soc_next: np.ndarray) -> np.ndarray:
        """Fuel-equivalent energy of the SOC deficit at the episode end (J; < 0: surplus)."""
        if not self.soc_correction:
            return np.zeros(self.num_envs)
        deficit_j = (self.target_soc - soc_next) * self.batt_nominal_energy_j
        # the per-step battery term already charged the deficit once (1 J per J), so
        # the correction adds the rest: the episode then charges it 1/eff J of fuel per J
        extra = 1.0 / self.cs_efficiency - 1.0
        return np.where(self.episode_ends(soc_next), deficit_j * extra, 0.0)

    def reward_terms(self, result, demand, controls):
        dt = demand.dt_s
        unmet_j = np.maximum(result.unmet_power_w, 0.0) * dt
        return {
            "fuel": -(result.fuel_g * self.fuel_lhv_j_per_g) / ENERGY_UNIT_J,
            "battery": -(result.batt_power_w * dt) / ENERGY_UNIT_J,
            "switch": np.where(result.switched, -self.switch_penalty, 0.0),
            "unmet": -self.unmet_penalty * unmet_j / ENERGY_UNIT_J,
            "soc_correction": -self.soc_correction_j(result.soc) / ENERGY_UNIT_J,
        }

    def step_info(self, result, demand, controls):
        dt = demand.dt_s
        unmet_w = np.maximum(result.unmet_power_w, 0.0)
        return {
            "accel_mps2": np.asarray(demand.accel_mps2, dtype=float),
            "wheel_power_w": result.wheel_power_w,
            "axle_power_w": result.axle_power_w,
            "friction_brake_w": result.friction_brake_w,
            "fuel_g": result.fuel_g,
            "fuel_j": result.fuel_g * self.fuel_lhv_j_per_g,
            "fuel_power_w": result.fuel_power_w,
            "fuel_base_g": result.fuel_base_gps * dt,
            "pen_catalyst_g": result.pen_catalyst_g,
            "pen_cold_start_g": result.pen_cold_start_g,
            "pen_cranking_g": result.pen_cranking_g,
            "pen_transient_g": result.pen_transient_g,
            "penalty_g": result.penalty_g,
            "engine_power_w": result.engine_power_w,
            "engine_torque_nm": result.engine_torque_nm,
            "engine_started": np.asarray(result.engine_started, dtype=bool),
            "switched": np.asarray(result.switched, dtype=bool),
            "mga_speed_radps": result.mga_speed_radps,
            "mga_torque_nm": result.mga_torque_nm,
            "mgb_speed_radps": result.mgb_speed_radps,
            "mgb_torque_nm": result.mgb_torque_nm,
            "batt_power_w": result.batt_power_w,
            "batt_energy_j": result.batt_power_w * dt,
            "batt_current_a": result.batt_current_a,
            "batt_voltage_v": result.batt_voltage_v,
            "aux_pump_w": result.aux_pump_w,
            "hvac_w": result.hvac_w,
            "unmet_power_w": unmet_w,
            "unmet_energy_j": unmet_w * dt,
            "limit_hit": np.asarray(result.limit_hit, dtype=bool),
            "soc_correction_j": self.soc_correction_j(result.soc),
        }

    def state_info(self, state):
        return {
            "soc": np.array(state.battery.soc, dtype=float),
            "batt_temp_c": np.array(state.battery.temp_c, dtype=float),
            "mode": np.array(state.mode, dtype=np.int64),
            "engine_on": np.array(state.engine_on, dtype=bool),
            "engine_speed_radps": np.array(state.engine_speed_radps, dtype=float),
            "coolant_c": np.array(state.coolant_c, dtype=float),
            "catalyst_c": np.array(state.catalyst_c, dtype=float),
            "time_since_switch_s": np.array(state.time_since_switch_s, dtype=float),
        }

    # ---- compiled step (volt_kernels): the hooks above, fused into one call per step

    # the hooks the compiled step fuses; replacing one on an instance selects the
    # hooks' composition (EpisodeCore.step) for that instance
    _STEP_HOOKS = ("make_demand", "controls_from_actions", "rule_engine_power_w",
                   "physics_step", "reward_terms", "step_info", "soc", "soc_correction_j",
                   "episode_ends", "state_info")

    def _kernel_consts(self):
        """What the compiled step needs besides the per-step arrays (built once)."""
        consts = getattr(self, "_consts", None)
        if consts is None:
            kp = kernel_params(self.params)
            settings = np.zeros(vk.N_SETTINGS)
            settings[vk.C_DT] = self.dt_s
            settings[vk.C_MODE] = vk.ACTION_MODE_CODES[self.action_mode]
            settings[vk.C_N_LEVELS] = self.n_power_levels
            settings[vk.C_ENGINE_MAX_W] = self.engine_max_power_w
            settings[vk.C_MIN_POWER_W] = self.mode_engine_min_power_w
            settings[vk.C_SWITCH_PENALTY] = self.switch_penalty
            settings[vk.C_UNMET_PENALTY] = self.unmet_penalty
            settings[vk.C_ENERGY_UNIT] = ENERGY_UNIT_J
            settings[vk.C_SOC_MIN] = self.soc_min
            settings[vk.C_PREVIEW] = self.preview_steps
            settings[vk.C_LHV_J_PER_G] = self.fuel_lhv_j_per_g
            settings[vk.C_TARGET_SOC] = self.target_soc
            settings[vk.C_BAND_SOC] = float(self.params.charge_sustaining.band_soc)
            settings[vk.C_SOC_CORRECTION] = float(self.soc_correction)
            settings[vk.C_CORRECTION_EXTRA] = 1.0 / self.cs_efficiency - 1.0
            settings[vk.C_BATT_ENERGY_J] = self.batt_nominal_energy_j
            settings[vk.C_SCALES:] = (SPEED_SCALE_MPS, ACCEL_SCALE_MPS2, POWER_SCALE_W,
                                      BATT_TEMP_SCALE_C, ENGINE_SPEED_SCALE_RADPS,
                                      COOLANT_SCALE_C, CATALYST_SCALE_C,
                                      TIME_SINCE_SWITCH_SCALE_S, AMBIENT_SCALE_C)
            consts = self._consts = (
                kp, supervisor_row(), np.ascontiguousarray(self.power_levels_w, dtype=float),
                np.stack([self._speed, self._grade, self._amb, self._time_s]), settings,
                np.stack([self.obs_low, self.obs_high]).astype(float),
                int(self.route_steps.size))
        return consts

    def step(self, actions: np.ndarray, speeds: tuple[np.ndarray, np.ndarray] | None = None,
             ends: np.ndarray | None = None):
        """:meth:`EpisodeCore.step` in one compiled call (:func:`volt_kernels.volt_env_step_k`).

        Same results as the hooks (``controls_from_actions``, ``physics_step``,
        ``reward_terms``, ``step_info``) and ``observe`` compute; the next
        observation is made in the same call and kept for :meth:`observe`.
        ``speeds`` / ``ends`` (outside speeds and episode ends) and the
        ``mode_engine_rule`` of another supervisor take the hooks' composition.
        """
        if self._needs_hooks_step(speeds, ends):
            return super().step(actions, speeds=speeds, ends=ends)
        self._ends_outside = None
        kp, sup, levels, cycles, settings, bounds, n_route = self._kernel_consts()
        n = self.num_envs
        st, b = self.state, self.state.battery
        fb = np.empty((vk.N_FLOAT, n))
        ib = np.empty((vk.N_INT, n), dtype=np.int64)
        bb = np.empty((2, n), dtype=bool)
        obs = np.empty((n, bounds.shape[1]), dtype=np.float32)
        run_rows(vk.volt_env_step_k, n, kp.rows, kp.ev2_grid, kp.wot_speed, kp.wot_torque,
                 kp.ool_power, kp.ool_speed, kp.pen_dt, kp.pen_dw, kp.pen_table, kp.ocv_soc,
                 kp.ocv_cell_v, kp.rc_soc, kp.r_soc_factor, kp.c_soc_factor, sup, levels,
                 cycles, self.cycle_index, self.k, self.end, self.amb_const,
                 self.episode_step, b.soc, b.v1_v, b.v2_v, b.temp_c, st.mode, st.engine_on,
                 st.engine_speed_radps, st.engine_torque_nm, st.coolant_c, st.catalyst_c,
                 st.time_since_switch_s, np.asarray(actions, dtype=float).reshape(n, -1),
                 settings, bounds, fb, ib, bb, obs, min_rows=vk_step.MIN_ROWS_PER_THREAD)
        s0 = vk.F_STATE
        flags = ib[1:vk_step._N_INT].astype(bool)
        self.state = VoltState(
            battery=BatteryState(fb[s0], fb[s0 + 1], fb[s0 + 2], fb[s0 + 3]),
            mode=ib[0].copy(), engine_on=flags[1].copy(), engine_speed_radps=fb[s0 + 4],
            engine_torque_nm=fb[s0 + 5], coolant_c=fb[s0 + 6], catalyst_c=fb[s0 + 7],
            time_since_switch_s=fb[s0 + 8])
        self._physics_blocks = (fb, ib)  # _last_physics is built from them on demand
        self.k = ib[vk.I_K]
        self.episode_step = ib[vk.I_EPISODE_STEP]
        self._route_columns(obs, bounds, n_route)
        self._made = (self.state, self.k, obs, fb[vk.F_NOW:vk.F_NOW + 3])
        r0, x0 = vk.F_REWARD, vk.F_EXTRA
        terms = {"fuel": fb[r0 + 1], "battery": fb[r0 + 2], "switch": fb[r0 + 3],
                 "unmet": fb[r0 + 4], "soc_correction": fb[r0 + 5]}
        info = {name: (flags[row] if is_flag else fb[row]) for name, is_flag, row in _INFO_ROWS}
        info["mode_requested"] = ib[vk.I_REQUESTED].copy()
        info["engine_power_request_w"] = fb[x0 + 8].copy()
        if self.record_history:
            self._record_history(info, self.state)
        return fb[r0], bb[vk.B_TERMINATED], bb[vk.B_TRUNCATED], terms, info

    def physics_from_blocks(self, blocks):
        fb, ib = blocks
        result, _ = vk_step.wrap_step_outputs(fb[:vk_step._N_OUT],
                                              fb[vk.F_STATE:vk.F_STATE + vk_step._N_STATE],
                                              ib[:vk_step._N_INT])
        d0 = vk.F_DEMAND
        controls = VoltControls(mode=ib[vk.I_REQUESTED], engine_power_w=fb[vk.F_EXTRA + 8],
                                regen_fraction=np.ones(fb.shape[1]))
        return StepDemand(*fb[d0:d0 + 4], self.dt_s), controls, result

    def observe(self) -> np.ndarray:
        """Observation of every env, float32 (num_envs, obs_dim), clipped into bounds."""
        made = self._made_by_step()
        if made is not None:
            return made[0].copy()
        if not self._hooks_are_fused(("vehicle_features", "make_demand", "wheel_demand_w")):
            return super().observe()
        kp, _, _, cycles, settings, bounds, n_route = self._kernel_consts()
        st = self.state
        obs = np.empty((self.num_envs, bounds.shape[1]), dtype=np.float32)
        vk.volt_observe_k(kp.rows, cycles, self.cycle_index, self.k, self.end, self.amb_const,
                          st.battery.soc, st.battery.temp_c, st.engine_speed_radps,
                          st.engine_on, st.coolant_c, st.catalyst_c, st.mode,
                          st.time_since_switch_s, settings, bounds, obs)
        self._route_columns(obs, bounds, n_route)
        return obs

    def render_frame(self, i: int) -> np.ndarray:
        panels = [("soc", "SOC", 1.0), ("mode", "mode (0 EV1..4 HER)", 1.0),
                  ("engine_power_w", "engine kW", 1e-3)]
        return self.draw_dashboard(i, panels, f"{self.params.name} [{self.action_mode}]")


# info of the compiled step, in the order of VoltCore.step_info: (name, a flag, row of
# the float block or of the flags: switched, engine on, started, limit hit)
_FLAG_ROWS = {"switched": 0, "engine_started": 2, "limit_hit": 3}
_INFO_ROWS = tuple(
    (name, name in _FLAG_ROWS, _FLAG_ROWS[name] if name in _FLAG_ROWS
     else vk.F_EXTRA + vk.EXTRA_ROWS.index(name) if name in vk.EXTRA_ROWS
     else vk_step._OUT_FIELDS.index(name)) for name in (
        "accel_mps2", "wheel_power_w", "axle_power_w", "friction_brake_w", "fuel_g", "fuel_j",
        "fuel_power_w", "fuel_base_g", "pen_catalyst_g", "pen_cold_start_g", "pen_cranking_g",
        "pen_transient_g", "penalty_g", "engine_power_w", "engine_torque_nm", "engine_started",
        "switched", "mga_speed_radps", "mga_torque_nm", "mgb_speed_radps", "mgb_torque_nm",
        "batt_power_w", "batt_energy_j", "batt_current_a", "batt_voltage_v", "aux_pump_w",
        "hvac_w", "unmet_power_w", "unmet_energy_j", "limit_hit", "soc_correction_j"))

# VoltCore's hooks as defined above: the compiled step computes what they compute
VoltCore.fuse_hooks(("vehicle_features", "make_demand", "wheel_demand_w"))


def build_volt_core(num_envs: int, options: VoltEnvOptions | None = None,
                    **kwargs) -> VoltCore:
    """The :class:`VoltCore` of the Volt envs for ``num_envs`` envs, from ``options``
    or the keyword arguments of :class:`VoltEnvOptions`."""
    if options is None:
        options = VoltEnvOptions.from_kwargs(kwargs)
    elif kwargs:
        raise TypeError("give either options or keyword arguments, not both")
    return VoltCore(num_envs, **options.core_kwargs())


class VoltPHEVEnv(CoreEnv):
    """Energy management of the Chevrolet Volt Gen II style multi-mode plug-in hybrid.

    Id ``evgym/VoltPHEV-v0``; vehicle ``"volt"`` (``configs/vehicles/volt_gen2.yaml``).
    The agent picks the drive-unit mode each step (and, in two action modes, the
    engine brake power); the physics (``evgym.vehicles.volt.volt_step``) solves the
    planetary torques, machines, battery, fuel with its cold-start, catalyst,
    cranking and transient penalties, and the coolant/catalyst temperatures.

    Action (``action_mode``)
        Modes: 0 EV1 (MGB alone), 1 EV2 (both machines), 2 LER (input split),
        3 FER (fixed ratio), 4 HER (compound split); the engine runs in 2..4 and is
        off in 0..1 (the engine power of an EV mode is ignored: 0). The regen
        fraction is always 1 (all the braking the machines, battery and regen
        speed ramp allow).

        - ``"mode"`` (default): ``Discrete(5)``, the mode. The engine power is the
          built-in supervisor's (``evgym.controllers.volt.volt_supervisor``,
          called once per step for the batch; its mode is not used) charge-
          sustaining request wherever the rule runs its engine: wheel power /
          0.88 + accessories + HVAC + 400 kW per unit of SOC below the 0.17 target,
          clipped to 4..75 kW, rate limited for a running engine (see that module
          for the current rule). Where the agent picks an ER mode but the rule has its
          engine off (rule power 0, e.g. charge depleting), the engine is asked for
          the power the demand needs: ``max(wheel power, 0) / 0.88 + accessories
          + HVAC + 400 kW x max(0.17 - SOC, 0)``, clipped to the rule's
          ``engine_min_power_w`` (4 kW) .. engine max power (75 kW). With
          ``mode_engine_min_power_w`` > 0 the request is at least that: a running
          engine is held at an efficient load and the surplus charges the battery
          (a thermostat on the optimal line; ``benchmarks/volt_mode_ceiling.py
          --engine-floor-kw`` measures what it does).
        - ``"mode+power"``: ``MultiDiscrete([5, n_power_levels])``: ``a[0]`` the
          mode, ``a[1] = j`` the engine power ``j / (n_power_levels - 1) x 75 kW``
          (default 11 levels: 0, 7.5, ..., 75 kW).
        - ``"control"``: ``Discrete(2 + 3 n_power_levels)`` (35 by default), one joint
          control: 0 EV1, 1 EV2, then ``2 + i x n_power_levels + j`` for ER mode
          LER / FER / HER (``i`` = 0 / 1 / 2) at power level ``j`` (as in
          ``"mode+power"``). This is the DP's control set (``evgym.agents.dp.VoltControlSet``,
          same order), with no EV mode repeated at every level: a policy over it (PPO,
          or DQN, which needs a ``Discrete`` space) picks mode and power together.
        - ``"continuous"`` (for SAC): ``Box([-1, -1], [1, 1], float32)``: ``a[0]``
          in 5 equal bins of [-1, 1] -> mode ``min(floor((a[0] + 1) / 2 x 5), 4)``
          (-1 -> EV1, 1 -> HER); ``a[1]`` -> engine power ``(a[1] + 1) / 2 x 75 kW``.

        The requested power and mode are in ``info["engine_power_request_w"]`` and
        ``info["mode_requested"]``. An ER power request is met on the engine's
        optimal operating line (LER/HER) or at the FER kinematic speed, within the
        engine and machine envelopes (``info["limit_hit"]``). Actions outside the
        space, of the wrong dtype, or NaN, raise ValueError; they are never clipped.

    Observation
        Flat float32 ``Box``; features (names in ``env.observation_names``),
        each clipped into its bounds:

        =====================  =========================================  =============
        feature                meaning                                    bounds
        =====================  =========================================  =============
        speed                  speed now / 40 m/s                         [0, 2]
        accel                  acceleration of the coming step / 4 m/s^2  [-3, 3]
        wheel_power            wheel demand power of the coming step /    [-10, 10]
                               150 kW (road load + grade + inertia)
        soc                    battery SOC                                [0, 1]
        batt_temp              battery temperature / 50 degC              [-2, 2]
        engine_speed           engine speed / 600 rad/s                   [0, 1.2]
        engine_on              1 if the engine runs, else 0               [0, 1]
        coolant                engine coolant temperature / 100 degC      [-1, 1.5]
        catalyst               catalyst temperature / 800 degC            [-0.125, 1.5]
        mode_EV1..mode_HER     current mode one-hot (5 entries)           [0, 1]
        time_since_switch      time since the last mode switch / 30 s,    [0, 1]
                               clipped
        ambient                ambient temperature / 50 degC              [-2, 2]
        preview_speed_1..P     next P = round(preview_s / dt_s) sample    [0, 2]
                               speeds / 40 m/s (held at the episode end)
        mean_speed_next_{H}s   only with ``route_preview_s``: mean speed  [0, 2]
                               over the next H s of the episode / 40 m/s
                               (0 past its end), one per horizon H
        time_to_go             only with ``route_preview_s``: episode     [0, 1]
                               time left / the longest H, clipped
        =====================  =========================================  =============

    Reward
        In units of 10 kJ (:data:`ENERGY_UNIT_J`), the sum of the terms in
        ``info["rewards"]``:

        - ``fuel``: ``-(fuel_g x LHV)`` of the step (penalties included; LHV
          42.6 MJ/kg) / 1e4;
        - ``battery``: ``-(battery terminal energy of the step, J) / 1e4``
          (charging earns reward);
        - ``switch``: ``-switch_penalty`` on a step whose mode differs from the
          previous one (default 0.1, assumption);
        - ``unmet``: ``-unmet_penalty x (unmet demand energy, J) / 1e4`` (default 10,
          assumption);
        - ``soc_correction`` (0 except on the last step of an episode, and always 0
          with ``soc_correction=False``): ``-(target_soc - soc_end) x E_nom x
          (1 / cs_efficiency - 1) / 1e4``, SAE J1711 style: the SOC deficit below the
          charge-sustaining target 0.17 (``E_nom`` = the battery's nominal energy,
          18.43 kWh, x the deficit), charged as the fuel it would take to put it
          back at ``cs_efficiency`` (default 0.3 J of battery energy per J of fuel,
          assumption): the per-step ``battery`` terms have already charged that
          energy once, so together the episode charges the net deficit 1 /
          cs_efficiency J of fuel per J; a surplus earns a credit. The reference is the target, not
          the episode's initial SOC, so the reward depends only on what the
          observation shows. It is applied at every episode end, the cycle's
          (truncation) and battery empty (termination), so that ending an
          episode early by draining the battery does not pay.
          ``info["soc_correction_j"]`` is its fuel-equivalent energy (J).

        ``info`` carries the unscaled signals: ``speed_mps``, ``soc``, ``mode``,
        ``engine_on``, ``engine_speed_radps``, ``engine_power_w``, ``fuel_g``,
        ``fuel_j``, ``pen_catalyst_g``, ``pen_cold_start_g``, ``pen_cranking_g``,
        ``pen_transient_g``, ``penalty_g``, ``coolant_c``, ``catalyst_c``,
        ``batt_power_w``, ``batt_energy_j``, ``unmet_power_w``, ``limit_hit``,
        ``switched``, ``engine_started``, ``time_s``, ``cycle``, ...

    Episode End
        ``truncated`` when the cycle (or its random segment) ends; ``terminated``
        when the SOC reaches the battery's ``soc_min`` (0.15).

    Arguments
        Keyword arguments, the fields of :class:`VoltEnvOptions` (each with its
        default, meaning and check; ``gymnasium.make(id, **kwargs)`` and the vector
        env take the same). A bad value, or an unknown name, raises ValueError
        naming the argument. The route preview is described in
        :class:`evgym.envs.core.EpisodeCore`.
        ``reset(options=...)`` takes ``cycle`` (name or index in the set),
        ``init_soc``, ``ambient_c``, ``batt_temp_c`` and ``random_segment`` for
        one episode. Episodes start in EV1 with the engine off.
    """

    ACTION_MODES = tuple(ACTION_MODE_DOCS)
    DEFAULT_ACTION_MODE = "mode"

    options_class = VoltEnvOptions

    def __init__(self, **options):
        self.options = VoltEnvOptions.from_kwargs(options)
        self.core = build_volt_core(1, self.options)
        self._adopt_core(self.options.render_mode)

    __init__.__signature__ = options_signature(VoltEnvOptions)
