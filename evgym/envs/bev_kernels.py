"""Compiled env step of the BEV envs: one call per step for the whole batch.

:class:`~evgym.envs.bev_env.BEVCore` steps through :func:`bev_env_step_k`, which
for every env of the batch gathers the step's demand from the padded cycle arrays,
turns the action into controls (with the built-in ``best_gear`` rule where the
action mode asks for it), runs the vehicle step
(:func:`evgym.vehicles.bev.bev_step_row`, the physics), books the reward terms and
writes the next observation. Nothing here is physics: the demand gather, action
mapping, reward and observation scaling are the env's, and they compute exactly
what the numpy hooks of :class:`~evgym.envs.core.EpisodeCore` and
:class:`~evgym.envs.bev_env.BEVCore` define (same formulas, same order).
"""

from __future__ import annotations

import numpy as np

from evgym.controllers.bev import best_gear_k
from evgym.physics.compiled import allocating_kernel, clip, fmax, fmin, kernel
from evgym.physics.road_load import road_forces_n
from evgym.vehicles.bev import _GB, _N_OUT, _N_STATE, bev_step_row

# action modes, as codes for the kernel
MODE_REGEN, MODE_GEAR, MODE_GEAR_REGEN = 0, 1, 2
# rows of the reward block: total, then the terms in the order of BEVCore.reward_terms
REWARD_ROWS = ("reward", "energy", "shift", "unmet")
# rows of the demand block (StepDemand's arrays) and of the env's derived info block
DEMAND_ROWS = ("v0_mps", "v1_mps", "grade", "ambient_c")
EXTRA_ROWS = ("accel_mps2", "batt_energy_j", "unmet_power_w", "unmet_energy_j")
# rows of the "now" block (where each env is after the step) and of the done flags
NOW_ROWS = ("time_s", "speed_mps", "ambient_c")


@kernel
def demand_row(speed, grade, amb, c: int, k: int, end: int, amb_const: float):
    """(v0, v1, grade, ambient) of the step starting at sample ``k`` of cycle ``c``
    (:meth:`EpisodeCore.demand_at`: speed held at the episode's end)."""
    k1 = min(k + 1, end)
    if amb_const != amb_const:  # NaN: the cycle's ambient
        a = 0.5 * (amb[c, k] + amb[c, k1])
    else:
        a = amb_const
    return speed[c, k], speed[c, k1], 0.5 * (grade[c, k] + grade[c, k1]), a


@kernel
def observe_row(q, n_gears: int, speed, grade, amb, c: int, k: int, end: int,
                amb_const: float, dt: float, soc: float, temp_c: float, gear: int,
                time_in_gear_s: float, preview_steps: int, scales, obs_low, obs_high, obs,
                i: int):
    """Row ``i`` of the observation (all but the route-preview columns), clipped
    into ``obs_low``..``obs_high`` and cast to float32.

    ``scales``: speed, accel, wheel power, battery temperature, time in gear and
    ambient scales (the constants of evgym.envs.core and evgym.envs.bev_env).
    """
    v0, v1, g, a = demand_row(speed, grade, amb, c, k, end, amb_const)
    v = 0.5 * (v0 + v1)
    accel = (v1 - v0) / dt
    rolling, aero, grade_n, inertia = road_forces_n(
        q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7], q[8], q[9], q[10], q[11], q[_GB], v,
        accel, g, a)
    wheel = (rolling + aero + grade_n + inertia) * v
    j = 0
    obs[i, j] = np.float32(clip(v0 / scales[0], obs_low[j], obs_high[j]))
    j += 1
    obs[i, j] = np.float32(clip(accel / scales[1], obs_low[j], obs_high[j]))
    j += 1
    obs[i, j] = np.float32(clip(wheel / scales[2], obs_low[j], obs_high[j]))
    j += 1
    obs[i, j] = np.float32(clip(soc, obs_low[j], obs_high[j]))
    j += 1
    obs[i, j] = np.float32(clip(temp_c / scales[3], obs_low[j], obs_high[j]))
    j += 1
    for gi in range(n_gears):
        obs[i, j] = np.float32(clip(1.0 if gear == gi else 0.0, obs_low[j], obs_high[j]))
        j += 1
    obs[i, j] = np.float32(clip(fmin(time_in_gear_s / scales[4], 1.0), obs_low[j],
                                obs_high[j]))
    j += 1
    obs[i, j] = np.float32(clip(a / scales[5], obs_low[j], obs_high[j]))
    j += 1
    for p in range(1, preview_steps + 1):
        obs[i, j] = np.float32(clip(speed[c, min(k + p, end)] / scales[0], obs_low[j],
                                    obs_high[j]))
        j += 1


# Layout of the blocks the compiled env step fills (rows; one column per env).
# float block: the physics' float outputs (evgym.vehicles.bev._OUT_FIELDS), the next
# state's floats (SOC, V1, V2, temperature, time in gear), then these:
F_STATE = _N_OUT
F_DEMAND = F_STATE + _N_STATE  # DEMAND_ROWS
F_FRAC = F_DEMAND + len(DEMAND_ROWS)  # regen fraction of the controls
F_REWARD = F_FRAC + 1  # REWARD_ROWS
F_EXTRA = F_REWARD + len(REWARD_ROWS)  # EXTRA_ROWS
F_NOW = F_EXTRA + len(EXTRA_ROWS)  # NOW_ROWS
N_FLOAT = F_NOW + len(NOW_ROWS)
# int block: next gear, requested gear, next sample index, next episode step
I_GEAR, I_REQUESTED, I_K, I_EPISODE_STEP = range(4)
# bool block: gear overridden, shifted, terminated, truncated
B_OVERRIDDEN, B_SHIFTED, B_TERMINATED, B_TRUNCATED = range(4)
# entries of the settings array
(C_DT, C_MODE, C_RULE, C_HYSTERESIS, C_SHIFT_PENALTY, C_UNMET_PENALTY, C_ENERGY_UNIT,
 C_SOC_MIN, C_PREVIEW) = range(9)
C_SCALES = 9  # then the six observation scales of observe_row
N_SETTINGS = C_SCALES + 6


@allocating_kernel
def bev_env_step_k(rows, tables, table_ends, cycles, cycle_index, k, end, amb_const,
                   episode_step, soc, rc1_v, rc2_v, temp_c, gear, time_in_gear_s, actions,
                   settings, obs_bounds, fblock, iblock, bblock, obs, lo, hi):
    """One env step of the envs ``lo``..``hi - 1`` of the batch; see the module docstring.

    Inputs: the vehicle's parameter rows and its tables (ratios, efficiencies and
    the five battery tables, one after the other, ending at ``table_ends``), the
    padded cycle arrays stacked (speed, grade, ambient, time), the episode
    positions, the state, the validated ``actions`` (num_envs, action size) as
    float64, the ``settings`` (C_* entries) and the observation bounds (low, high).
    Outputs, one column per env: ``fblock``, ``iblock``, ``bblock`` (layouts above)
    and the next observation ``obs``.
    """
    scratch = np.empty((_N_OUT, 1))
    scratch_state = np.empty((_N_STATE, 1))
    _bev_env_step_rows(rows, tables, table_ends, cycles, cycle_index, k, end, amb_const,
                       episode_step, soc, rc1_v, rc2_v, temp_c, gear, time_in_gear_s, actions,
                       settings, obs_bounds, fblock, iblock, bblock, obs, scratch,
                       scratch_state, lo, hi)


@kernel
def _bev_env_step_rows(rows, tables, table_ends, cycles, cycle_index, k, end, amb_const,
                       episode_step, soc, rc1_v, rc2_v, temp_c, gear, time_in_gear_s, actions,
                       settings, obs_bounds, fblock, iblock, bblock, obs, scratch,
                       scratch_state, lo, hi):
    """:func:`bev_env_step_k` given its scratch columns (no allocation: compiled
    without numba's reference counting)."""
    te = table_ends
    ratios, efficiencies = tables[:te[0]], tables[te[0]:te[1]]
    ocv_soc, ocv_cell_v = tables[te[1]:te[2]], tables[te[2]:te[3]]
    rc_soc, r_soc_factor = tables[te[3]:te[4]], tables[te[4]:te[5]]
    c_soc_factor = tables[te[5]:te[6]]
    speed, grade, amb, time_s = cycles[0], cycles[1], cycles[2], cycles[3]
    dt = settings[C_DT]
    mode = np.int64(settings[C_MODE])
    use_rule = settings[C_RULE] != 0.0
    preview_steps = np.int64(settings[C_PREVIEW])
    scales = settings[C_SCALES:C_SCALES + 6]
    obs_low, obs_high = obs_bounds[0], obs_bounds[1]
    out = fblock
    state_out = fblock[F_STATE:F_STATE + _N_STATE]
    shared = rows.shape[0] == 1
    n_gears = ratios.shape[0]
    for i in range(lo, hi):
        q = rows[0] if shared else rows[i]
        c, kk, e = cycle_index[i], k[i], end[i]
        v0, v1, g, a = demand_row(speed, grade, amb, c, kk, e, amb_const[i])
        fblock[F_DEMAND, i] = v0
        fblock[F_DEMAND + 1, i] = v1
        fblock[F_DEMAND + 2, i] = g
        fblock[F_DEMAND + 3, i] = a
        # time since the episode started: the trip time of the cabin warm-up (a cabin
        # soaked at the ambient at reset)
        trip_time = episode_step[i] * dt
        if mode == MODE_REGEN:
            frac = actions[i, 0]
            if use_rule:
                req = best_gear_k(q, ratios, efficiencies, ocv_soc, ocv_cell_v, rc_soc,
                                  r_soc_factor, c_soc_factor, v0, v1, g, a, False, 0.0,
                                  trip_time, np.nan, dt,
                                  soc[i], rc1_v[i], rc2_v[i], temp_c[i], gear[i],
                                  time_in_gear_s[i], settings[C_HYSTERESIS], scratch,
                                  scratch_state)
            else:
                req = gear[i]
        elif mode == MODE_GEAR:
            req = np.int64(actions[i, 0])
            frac = 1.0
        else:
            req = np.int64(clip(np.floor((actions[i, 0] + 1.0) * 0.5 * n_gears), 0.0,
                                n_gears - 1.0))
            frac = (actions[i, 1] + 1.0) * 0.5
        iblock[I_REQUESTED, i] = req
        fblock[F_FRAC, i] = frac
        gi, over, shifted = bev_step_row(q, ratios, efficiencies, ocv_soc, ocv_cell_v, rc_soc,
                                         r_soc_factor, c_soc_factor, v0, v1, g, a, False, 0.0,
                                         trip_time, np.nan, dt, soc[i], rc1_v[i], rc2_v[i],
                                         temp_c[i], gear[i], time_in_gear_s[i], req, frac, out,
                                         state_out, i)
        iblock[I_GEAR, i] = gi
        bblock[B_OVERRIDDEN, i] = over
        bblock[B_SHIFTED, i] = shifted
        # reward terms (BEVCore.reward_terms) and derived info (BEVCore.step_info)
        unmet_w = fmax(out[22, i] + fmax(out[23, i], 0.0), 0.0)
        unmet_j = unmet_w * dt
        energy = -(out[15, i] * dt) / settings[C_ENERGY_UNIT]
        shift = -settings[C_SHIFT_PENALTY] if shifted else 0.0
        unmet = -settings[C_UNMET_PENALTY] * unmet_j / settings[C_ENERGY_UNIT]
        fblock[F_REWARD, i] = 0.0 + energy + shift + unmet
        fblock[F_REWARD + 1, i] = energy
        fblock[F_REWARD + 2, i] = shift
        fblock[F_REWARD + 3, i] = unmet
        fblock[F_EXTRA, i] = (v1 - v0) / dt
        fblock[F_EXTRA + 1, i] = out[15, i] * dt
        fblock[F_EXTRA + 2, i] = unmet_w
        fblock[F_EXTRA + 3, i] = unmet_j
        # episode bookkeeping (EpisodeCore.step)
        k_next = min(kk + 1, e)
        iblock[I_K, i] = k_next
        iblock[I_EPISODE_STEP, i] = episode_step[i] + 1
        term = state_out[0, i] <= settings[C_SOC_MIN]
        bblock[B_TERMINATED, i] = term
        bblock[B_TRUNCATED, i] = (k_next >= e) and not term
        observe_row(q, n_gears, speed, grade, amb, c, k_next, e, amb_const[i], dt,
                    state_out[0, i], state_out[3, i], gi, state_out[4, i], preview_steps,
                    scales, obs_low, obs_high, obs, i)
        fblock[F_NOW, i] = time_s[c, k_next]
        fblock[F_NOW + 1, i] = speed[c, k_next]
        fblock[F_NOW + 2, i] = amb[c, k_next] if amb_const[i] != amb_const[i] else amb_const[i]


@kernel
def bev_observe_k(rows, n_gears, cycles, cycle_index, k, end, amb_const, soc, temp_c, gear,
                  time_in_gear_s, settings, obs_bounds, obs):
    """The observation of every env now (route-preview columns left to the caller)."""
    shared = rows.shape[0] == 1
    for i in range(k.shape[0]):
        q = rows[0] if shared else rows[i]
        observe_row(q, n_gears, cycles[0], cycles[1], cycles[2], cycle_index[i], k[i], end[i],
                    amb_const[i], settings[C_DT], soc[i], temp_c[i], gear[i],
                    time_in_gear_s[i], np.int64(settings[C_PREVIEW]),
                    settings[C_SCALES:C_SCALES + 6], obs_bounds[0], obs_bounds[1], obs, i)
