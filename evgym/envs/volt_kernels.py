"""Compiled env step of the Volt env: one call per step for the whole batch.

:class:`~evgym.envs.volt_env.VoltCore` steps through :func:`volt_env_step_k`, which
for every env of the batch gathers the step's demand from the padded cycle arrays,
turns the action into controls (with the built-in supervisor's engine power where
the ``"mode"`` action asks for it), runs the vehicle step
(:func:`evgym.vehicles.volt.volt_step_row`, the physics), books the reward terms
and writes the next observation. Nothing here is physics: the demand gather, action
mapping, reward and observation scaling are the env's, and they compute exactly
what the numpy hooks of :class:`~evgym.envs.core.EpisodeCore` and
:class:`~evgym.envs.volt_env.VoltCore` define (same formulas, same order).
"""

from __future__ import annotations

import numpy as np

from evgym.controllers.volt import mode_engine_power_w_k, volt_supervisor_k
from evgym.envs.bev_kernels import demand_row
from evgym.physics.compiled import allocating_kernel, clip, fmax, fmin, kernel
from evgym.physics.road_load import road_forces_n
from evgym.vehicles import volt as vk

# action modes, as codes for the kernel
MODE_MODE, MODE_MODE_POWER, MODE_CONTROL, MODE_CONTINUOUS = 0, 1, 2, 3
ACTION_MODE_CODES = {"mode": MODE_MODE, "mode+power": MODE_MODE_POWER,
                     "control": MODE_CONTROL, "continuous": MODE_CONTINUOUS}
# rows of the reward block: total, then the terms in the order of VoltCore.reward_terms
REWARD_ROWS = ("reward", "fuel", "battery", "switch", "unmet", "soc_correction")
DEMAND_ROWS = ("v0_mps", "v1_mps", "grade", "ambient_c")
# rows of the env's derived info block
EXTRA_ROWS = ("accel_mps2", "fuel_j", "fuel_base_g", "penalty_g", "batt_energy_j",
              "unmet_power_w", "unmet_energy_j", "soc_correction_j", "engine_power_request_w")
NOW_ROWS = ("time_s", "speed_mps", "ambient_c")

# Layout of the float block (rows; one column per env): the physics' float outputs
# (evgym.vehicles.volt._OUT_FIELDS), the next state's floats, then these:
F_STATE = vk._N_OUT
F_DEMAND = F_STATE + vk._N_STATE
F_REWARD = F_DEMAND + len(DEMAND_ROWS)
F_EXTRA = F_REWARD + len(REWARD_ROWS)
F_NOW = F_EXTRA + len(EXTRA_ROWS)
N_FLOAT = F_NOW + len(NOW_ROWS)
# int block: the physics' int outputs (mode, switched, engine on, started, limit hit),
# then the requested mode, the next sample index and the next episode step
I_REQUESTED = vk._N_INT
I_K = I_REQUESTED + 1
I_EPISODE_STEP = I_K + 1
N_INT = I_EPISODE_STEP + 1
# bool block: terminated, truncated
B_TERMINATED, B_TRUNCATED = range(2)
# entries of the settings array
(C_DT, C_MODE, C_N_LEVELS, C_ENGINE_MAX_W, C_MIN_POWER_W, C_SWITCH_PENALTY, C_UNMET_PENALTY,
 C_ENERGY_UNIT, C_SOC_MIN, C_PREVIEW, C_LHV_J_PER_G, C_TARGET_SOC, C_BAND_SOC,
 C_SOC_CORRECTION, C_CORRECTION_EXTRA, C_BATT_ENERGY_J) = range(16)
C_SCALES = 16  # then the observation scales of observe_row (OBS_SCALES)
OBS_SCALES = ("speed", "accel", "power", "batt_temp", "engine_speed", "coolant", "catalyst",
              "time_since_switch", "ambient")
N_SETTINGS = C_SCALES + len(OBS_SCALES)


@kernel
def observe_row(q, speed, grade, amb, c: int, k: int, end: int, amb_const: float, dt: float,
                soc: float, temp_c: float, engine_speed: float, engine_on: bool,
                coolant_c: float, catalyst_c: float, mode: int, time_since_switch_s: float,
                preview_steps: int, scales, obs_low, obs_high, obs, i: int):
    """Row ``i`` of the observation (all but the route-preview columns), clipped
    into ``obs_low``..``obs_high`` and cast to float32 (:meth:`EpisodeCore.observe`
    with :meth:`VoltCore.vehicle_features`)."""
    v0, v1, g, a = demand_row(speed, grade, amb, c, k, end, amb_const)
    v = 0.5 * (v0 + v1)
    accel = (v1 - v0) / dt
    rolling, aero, grade_n, inertia = road_forces_n(
        q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7], q[8], q[9], q[10], q[11], 0.0, v,
        accel, g, a)
    wheel = (rolling + aero + grade_n + inertia) * v
    values = (v0 / scales[0], accel / scales[1], wheel / scales[2], soc, temp_c / scales[3],
              engine_speed / scales[4], 1.0 if engine_on else 0.0, coolant_c / scales[5],
              catalyst_c / scales[6])
    j = 0
    for x in values:
        obs[i, j] = np.float32(clip(x, obs_low[j], obs_high[j]))
        j += 1
    for m in range(vk.N_MODES):
        obs[i, j] = np.float32(clip(1.0 if mode == m else 0.0, obs_low[j], obs_high[j]))
        j += 1
    obs[i, j] = np.float32(clip(fmin(time_since_switch_s / scales[7], 1.0), obs_low[j],
                                obs_high[j]))
    j += 1
    obs[i, j] = np.float32(clip(a / scales[8], obs_low[j], obs_high[j]))
    j += 1
    for p in range(1, preview_steps + 1):
        obs[i, j] = np.float32(clip(speed[c, min(k + p, end)] / scales[0], obs_low[j],
                                    obs_high[j]))
        j += 1


@allocating_kernel
def volt_env_step_k(rows, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw,
                    pen_table, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor, sup,
                    power_levels, cycles, cycle_index, k, end, amb_const, episode_step, soc,
                    rc1_v, rc2_v, temp_c, prev_mode, engine_on, engine_speed, engine_torque,
                    coolant_c, catalyst_c, time_since_switch_s, actions, settings,
                    obs_bounds, fblock, iblock, bblock, obs, lo, hi):
    """One env step of the envs ``lo``..``hi - 1`` of the batch; see the module docstring.

    Inputs: the vehicle's parameter rows and tables (as
    :func:`evgym.vehicles.volt.volt_step_batch` takes them), the supervisor's row
    ``sup`` and the engine power levels, the padded cycle arrays stacked (speed,
    grade, ambient, time), the episode positions, the state, the validated
    ``actions`` (num_envs, action size) as float64, the ``settings`` (C_* entries)
    and the observation bounds (low, high). Outputs, one column per env: ``fblock``,
    ``iblock``, ``bblock`` (layouts above) and the next observation ``obs``.
    """
    scratch = np.empty((vk._N_OUT, 1))
    scratch_state = np.empty((vk._N_STATE, 1))
    scratch_int = np.empty((vk._N_INT, 1), dtype=np.int64)
    _volt_env_step_rows(rows, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw,
                        pen_table, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor, sup,
                        power_levels, cycles, cycle_index, k, end, amb_const, episode_step, soc,
                        rc1_v, rc2_v, temp_c, prev_mode, engine_on, engine_speed, engine_torque,
                        coolant_c, catalyst_c, time_since_switch_s, actions, settings,
                        obs_bounds, fblock, iblock, bblock, obs,
                        scratch, scratch_state, scratch_int, lo, hi)


@kernel
def _volt_env_step_rows(rows, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw,
                        pen_table, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor, sup,
                        power_levels, cycles, cycle_index, k, end, amb_const, episode_step, soc,
                        rc1_v, rc2_v, temp_c, prev_mode, engine_on, engine_speed, engine_torque,
                        coolant_c, catalyst_c, time_since_switch_s, actions, settings,
                        obs_bounds, fblock, iblock, bblock, obs,
                        scratch, scratch_state, scratch_int, lo, hi):
    """:func:`volt_env_step_k` given its scratch columns (no allocation: compiled
    without numba's reference counting)."""
    speed, grade, amb, time_s = cycles[0], cycles[1], cycles[2], cycles[3]
    dt = settings[C_DT]
    amode = np.int64(settings[C_MODE])
    n_levels = np.int64(settings[C_N_LEVELS])
    preview_steps = np.int64(settings[C_PREVIEW])
    scales = settings[C_SCALES:C_SCALES + len(OBS_SCALES)]
    obs_low, obs_high = obs_bounds[0], obs_bounds[1]
    eu = settings[C_ENERGY_UNIT]
    out = fblock
    state_out = fblock[F_STATE:F_STATE + vk._N_STATE]
    shared = rows.shape[0] == 1
    for i in range(lo, hi):
        q = rows[0] if shared else rows[i]
        c, kk, e = cycle_index[i], k[i], end[i]
        v0, v1, g, a = demand_row(speed, grade, amb, c, kk, e, amb_const[i])
        fblock[F_DEMAND, i] = v0
        fblock[F_DEMAND + 1, i] = v1
        fblock[F_DEMAND + 2, i] = g
        fblock[F_DEMAND + 3, i] = a
        # VoltCore.controls_from_actions
        if amode == MODE_MODE:
            mode = np.int64(actions[i, 0])
            _, rule_w, wheel_w, loads_w = volt_supervisor_k(
                q, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw, pen_table,
                ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor, sup,
                settings[C_TARGET_SOC], settings[C_BAND_SOC], settings[C_BATT_ENERGY_J], v0, v1,
                g, a, dt, soc[i], rc1_v[i], rc2_v[i], temp_c[i], prev_mode[i], engine_on[i],
                engine_speed[i], engine_torque[i], coolant_c[i], catalyst_c[i],
                time_since_switch_s[i], scratch, scratch_state, scratch_int, False)
            power = mode_engine_power_w_k(sup, settings[C_TARGET_SOC], settings[C_ENGINE_MAX_W],
                                          soc[i], rule_w, wheel_w, loads_w,
                                          settings[C_MIN_POWER_W])
        elif amode == MODE_MODE_POWER:
            mode = np.int64(actions[i, 0])
            power = power_levels[np.int64(actions[i, 1])]
        elif amode == MODE_CONTROL:
            index = np.int64(actions[i, 0])
            if index < vk.LER:
                mode, level = index, 0
            else:
                kk2 = index - vk.LER
                mode, level = vk.LER + kk2 // n_levels, kk2 % n_levels
            power = power_levels[level]
        else:
            mode = np.int64(clip(np.floor((actions[i, 0] + 1.0) * 0.5 * vk.N_MODES), 0.0,
                                 vk.N_MODES - 1.0))
            power = (actions[i, 1] + 1.0) * 0.5 * settings[C_ENGINE_MAX_W]
        if mode < vk.LER:  # the engine runs in the extended-range modes only
            power = 0.0
        iblock[I_REQUESTED, i] = mode
        fblock[F_EXTRA + 8, i] = power
        vk.volt_step_row(q, u, wot_speed, wot_torque, ool_power, ool_speed, pen_dt, pen_dw,
                         pen_table, ocv_soc, ocv_cell_v, rc_soc, r_soc_factor, c_soc_factor,
                         v0, v1, g, a, dt, soc[i], rc1_v[i], rc2_v[i], temp_c[i], prev_mode[i],
                         engine_on[i], engine_speed[i], engine_torque[i], coolant_c[i],
                         catalyst_c[i], time_since_switch_s[i], mode, power, 1.0, True, out,
                         state_out, iblock, i)
        # episode bookkeeping (EpisodeCore.step: the positions move before the rewards)
        k_next = min(kk + 1, e)
        iblock[I_K, i] = k_next
        iblock[I_EPISODE_STEP, i] = episode_step[i] + 1
        soc_next = out[vk._O_SOC, i]
        # reward terms (VoltCore.reward_terms) and derived info (VoltCore.step_info)
        unmet_w = fmax(out[vk._O_UW, i] + fmax(out[vk._O_UB, i], 0.0), 0.0)
        unmet_j = unmet_w * dt
        fuel_j = out[vk._O_FUEL, i] * settings[C_LHV_J_PER_G]
        ends = k_next >= e or soc_next <= settings[C_SOC_MIN]
        corr_j = 0.0
        if settings[C_SOC_CORRECTION] != 0.0 and ends:
            corr_j = ((settings[C_TARGET_SOC] - soc_next) * settings[C_BATT_ENERGY_J]
                      * settings[C_CORRECTION_EXTRA])
        fuel = -fuel_j / eu
        battery = -(out[vk._O_BP, i] * dt) / eu
        switch = -settings[C_SWITCH_PENALTY] if iblock[1, i] != 0 else 0.0
        unmet = -settings[C_UNMET_PENALTY] * unmet_j / eu
        soc_corr = -corr_j / eu
        fblock[F_REWARD, i] = 0.0 + fuel + battery + switch + unmet + soc_corr
        fblock[F_REWARD + 1, i] = fuel
        fblock[F_REWARD + 2, i] = battery
        fblock[F_REWARD + 3, i] = switch
        fblock[F_REWARD + 4, i] = unmet
        fblock[F_REWARD + 5, i] = soc_corr
        fblock[F_EXTRA, i] = (v1 - v0) / dt
        fblock[F_EXTRA + 1, i] = fuel_j
        fblock[F_EXTRA + 2, i] = out[vk._O_FBASE, i] * dt
        fblock[F_EXTRA + 3, i] = (out[vk._O_PCAT, i] + out[vk._O_PCOLD, i]
                                  + out[vk._O_PCRANK, i] + out[vk._O_PTRANS, i])
        fblock[F_EXTRA + 4, i] = out[vk._O_BP, i] * dt
        fblock[F_EXTRA + 5, i] = unmet_w
        fblock[F_EXTRA + 6, i] = unmet_j
        fblock[F_EXTRA + 7, i] = corr_j
        term = soc_next <= settings[C_SOC_MIN]
        bblock[B_TERMINATED, i] = term
        bblock[B_TRUNCATED, i] = (k_next >= e) and not term
        observe_row(q, speed, grade, amb, c, k_next, e, amb_const[i], dt, soc_next,
                    state_out[3, i], state_out[4, i], iblock[2, i] != 0, state_out[6, i],
                    state_out[7, i], iblock[0, i], state_out[8, i], preview_steps, scales,
                    obs_low, obs_high, obs, i)
        fblock[F_NOW, i] = time_s[c, k_next]
        fblock[F_NOW + 1, i] = speed[c, k_next]
        fblock[F_NOW + 2, i] = amb[c, k_next] if amb_const[i] != amb_const[i] else amb_const[i]


@kernel
def volt_observe_k(rows, cycles, cycle_index, k, end, amb_const, soc, temp_c, engine_speed,
                   engine_on, coolant_c, catalyst_c, mode, time_since_switch_s, settings,
                   obs_bounds, obs):
    """The observation of every env now (route-preview columns left to the caller)."""
    shared = rows.shape[0] == 1
    for i in range(k.shape[0]):
        q = rows[0] if shared else rows[i]
        observe_row(q, cycles[0], cycles[1], cycles[2], cycle_index[i], k[i], end[i],
                    amb_const[i], settings[C_DT], soc[i], temp_c[i], engine_speed[i],
                    engine_on[i], coolant_c[i], catalyst_c[i], mode[i], time_since_switch_s[i],
                    np.int64(settings[C_PREVIEW]), settings[C_SCALES:C_SCALES + len(OBS_SCALES)],
                    obs_bounds[0], obs_bounds[1], obs, i)
