"""``platoon_v0``: a connected-vehicle platoon where every follower is an agent.

A lead vehicle drives a drive cycle exactly; behind it, in one lane, each follower
is an agent with its own vehicle (any mix of ``volt``, ``bolt``, ``bolt2``, or a
vehicle YAML / parameter object: the same models as the single-agent envs). Each
agent picks, every step, its longitudinal acceleration and (optionally) its
powertrain action. The followers that drive the same vehicle are stepped together,
as one batch of the single-agent envs' core (:class:`~evgym.envs.volt_env.VoltCore`,
:class:`~evgym.envs.bev_env.BEVCore`; :mod:`evgym.multiagent.followers`), each on
its own speeds: the same controls, engine request, physics, reward terms and step
signals as ``evgym/VoltPHEV-v0`` and the Bolt envs, with the follower's aerodynamic
drag reduced by drafting (:mod:`evgym.multiagent.drafting`).

Factories (PettingZoo convention)::

    from evgym.multiagent import platoon_v0
    env = platoon_v0.parallel_env(vehicles=("volt", "bolt2", "bolt"), cycles="udds")
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

    aec = platoon_v0.env(...)   # the same env through pettingzoo's parallel_to_aec

Agents
    ``follower_1`` .. ``follower_N`` in platoon order (``follower_1`` right behind
    the leader); ``env.vehicle_of(agent)`` is its vehicle name.

Action (one flat ``Box`` per agent, float32, the same for every agent so that one
policy can be shared; actions outside it, or NaN, raise ValueError, never clipped)
    ``powertrain="rule"`` (default): ``Box([-1], [1])``: ``a[0]`` is the
    acceleration command, ``a[0] x accel_max_mps2`` (4 m/s^2) for ``a[0] >= 0`` and
    ``a[0] x decel_max_mps2`` (6 m/s^2) below 0 (0 -> hold speed). Each vehicle's
    powertrain runs its rule-based supervisor: the Volt
    :func:`evgym.controllers.volt.volt_supervisor`, the two-speed Bolt
    :func:`evgym.controllers.bev.best_gear`, the Bolt full regeneration.

    ``powertrain="agent"``: ``Box([-1, -1, -1], [1, 1, 1])``, padded to one layout:

    - ``a[0]``: acceleration command, as above;
    - ``a[1]``: regen fraction ``(a[1] + 1) / 2`` (every vehicle);
    - ``a[2]``: Volt: the mode, 5 equal bins of [-1, 1] (EV1, EV2, LER, FER, HER;
      the engine power is the built-in request of the single-agent ``"mode"``
      action: the supervisor's charge-sustaining request, else the power the
      demand needs with the 12 V and HVAC loads, at least
      ``mode_engine_min_power_w``); two-speed Bolt: the gear, 2 equal bins (``a[2] < 0`` -> gear
      0); single-speed Bolt: ignored (padding).

    ``powertrain="agent+power"``: ``Box`` of 4: as ``"agent"`` plus ``a[3]`` ->
    Volt engine power ``(a[3] + 1) / 2 x engine max power`` (BEVs: ignored).

    The speed after the step is ``clip(v + a dt, 0, speed_max_mps)`` (40 m/s): the
    realised acceleration is what the physics is asked for (quasi-static, as the
    single-agent envs: what the powertrain cannot deliver is ``unmet`` energy and
    penalised, never silently dropped).

Observation (flat float32 ``Box``, names in ``env.observation_names``, clipped)
    car following: ``speed`` / 40 m/s, ``accel`` (own, last step) / 4 m/s^2,
    ``gap`` (bumper to bumper, to the vehicle ahead) / 100 m, ``gap_margin``
    (gap - safe gap) / 20 m, ``rel_speed`` (ahead - own) / 40 m/s, ``pred_speed``
    / 40 m/s, ``pred_accel`` (the vehicle ahead's, last step: V2V) / 4 m/s^2;
    powertrain, padded to one layout: ``wheel_power`` (own, last step) / 150 kW,
    ``soc``, ``batt_temp`` / 50 degC, ``is_volt``, ``gear_0``, ``gear_1``
    (one-hot; Volt: 0), ``engine_speed`` / 600 rad/s, ``engine_on``, ``coolant`` /
    100 degC, ``catalyst`` / 800 degC, ``mode_EV1`` .. ``mode_HER`` (one-hot; BEV:
    0), ``time_since_switch`` (gear or mode) / 30 s clipped to 1; ``ambient`` / 50
    degC; ``preview_speed_1..P``: the leader's cycle speed for the next
    ``P = round(preview_s / dt)`` samples / 40 m/s (V2V preview; ``preview_s=0``
    for none).

Reward (per agent, in the single-agent envs' unit, 10 kJ; the sum of the terms in
``infos[agent]["rewards"]``)
    - ``energy``: ``-(fuel energy at LHV + battery terminal energy) / 1e4`` of the
      step (BEV: battery only);
    - ``unmet``: ``-unmet_penalty x unmet energy / 1e4`` (10, as the single-agent
      envs);
    - ``shift``: ``-shift_penalty`` (0.1) on a gear change or Volt mode switch;
    - ``soc_correction`` (Volt, last step of its episode, ``soc_correction=True``):
      the SAE J1711 style charge-sustaining correction of the Volt env:
      ``-(target_soc - soc) x E_nom x (1 / 0.3 - 1) / 1e4``;
    - ``headway``: ``-headway_penalty x (safe - gap) / safe`` while the gap is
      below the safe gap ``standstill_gap_m + time_headway_s x speed`` (2 m + 1 s x
      v; penalty weight 2);
    - ``max_gap``: ``-max_gap_penalty x (gap - max_gap_m) / max_gap_m`` while the
      gap is above ``max_gap_m`` (100 m; weight 20);
    - ``jerk``: ``-jerk_penalty x jerk^2`` (comfort; jerk in m/s^3 from the change
      of the realised acceleration; weight 0.01);
    - ``collision``: ``-collision_penalty`` (1000 = 10 MJ) on the step the vehicle
      hits, or is hit by, another;
    - ``fleet`` (0 unless ``fleet_weight > 0``): ``fleet_weight x`` the mean of
      every live agent's ``energy`` term (a shared, cooperative term);
    - ``gap_cost`` (0 unless ``gap_cost_j_per_m > 0``): ``-gap_cost_j_per_m x
      (gap after - gap before the step) / 1e4``, a potential-based shaping term
      (Ng, Harada & Russell 1999): over an episode it adds up to ``-k x (final gap -
      initial gap)``, the energy of the distance a follower has not yet driven, so
      that falling back does not look like saving energy to a discounted learner
      (set ``k`` near the vehicle's energy per metre, e.g. 500 J/m for a Bolt).

    Every weight is an ASSUMPTION (ours), chosen so that the safety terms dominate
    the energy one; set any to 0 to rebuild another reward from ``infos``.

Car following
    Positions are integrated exactly for a speed linear in time over the step; the
    gap's minimum over the step (a quadratic in time) decides a collision
    (``gap <= 0``): both vehicles involved (the leader is not an agent) are
    terminated with the collision penalty and leave the road; the follower behind
    a removed vehicle then follows the next one ahead. Drafting: each follower's
    coast-down C is scaled by the drafting ratio of its step-mean gap
    (:mod:`evgym.multiagent.drafting`; ``drafting=False`` for none).

Episode end
    ``truncated`` for every live agent when the cycle (or its random segment)
    ends; ``terminated`` for the agents of a collision, and for a vehicle whose
    battery reaches ``soc_min``. A terminated vehicle leaves the road.

Arguments
    ``vehicles`` (followers, front to back; default ``("volt", "bolt")``),
    ``cycles`` (names, CSV paths or DriveCycles, one drawn per episode; default
    ``"udds"``), ``powertrain``, ``random_segment`` / ``min_segment_s`` /
    ``max_segment_s`` (drive a random part of the cycle), ``init_gap_m`` (5 m; or a
    ``(low, high)`` range, drawn per follower and episode: for training, to see
    large gaps too) and ``init_time_gap_s`` (1.5 s): the initial gaps ``init_gap_m +
    init_time_gap_s x v0`` at the leader's initial speed ``v0``, ``init_soc`` (None: 0.9 for BEVs,
    the charge-sustaining target for the Volt; or one number, or one per
    follower), ``ambient_c`` (None: the cycle's, else 20 degC), ``dt_s``,
    ``preview_s`` (5), ``leader_length_m`` (4.5 m), the limits and penalty weights
    above, ``drafting`` (True, False or a :class:`DraftingModel`),
    ``mode_engine_min_power_w`` (0; the Volt env's floor of the built-in engine
    request, powertrain ``"rule"`` and ``"agent"``), ``render_mode`` (None or
    ``"rgb_array"``). ``reset(options=...)`` takes ``cycle`` (a name or index in
    the set) and ``random_segment``; other keys are ignored with a warning
    (PettingZoo's API test passes one).
"""

from __future__ import annotations

import difflib
import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from evgym.envs.bev_env import DEFAULT_SHIFT_PENALTY, DEFAULT_UNMET_PENALTY, ENERGY_UNIT_J
from evgym.envs.core import (
    DEFAULT_AMBIENT_C,
    check_action,
    cycle_index_option,
    draw_segment,
    load_cycle_set,
)
from evgym.envs.volt_env import DEFAULT_CS_EFFICIENCY
from evgym.errors import EvgymUserError
from evgym.multiagent.drafting import DEFAULT_DRAFTING, NO_DRAFTING, DraftingModel
from evgym.multiagent.followers import (
    MAX_GEARS,
    POWERTRAIN_FEATURES,
    BEVFollowers,
    VoltFollowers,
)
from evgym.vehicles.bev import BEVParams
from evgym.vehicles.kind import vehicle_params
from evgym.vehicles.volt import VoltParams

# ---- limits and defaults (every one an ASSUMPTION unless a source is given)
ACCEL_MAX_MPS2 = 4.0  # Bolt 0-60 mph in about 6.5 s is 4.1 m/s^2 on average
DECEL_MAX_MPS2 = 6.0  # firm service braking; emergency braking on dry asphalt is ~8-9
SPEED_MAX_MPS = 40.0  # 144 km/h, about both cars' top speeds (~145-160 km/h)
STANDSTILL_GAP_M = 2.0  # minimum safe gap = 2 m + 1 s x speed (issue #6)
TIME_HEADWAY_S = 1.0
MAX_GAP_M = 100.0
INIT_GAP_M = 5.0
INIT_TIME_GAP_S = 1.5
LEADER_LENGTH_M = 4.5  # a generic compact car
HEADWAY_PENALTY = 2.0
MAX_GAP_PENALTY = 20.0  # beyond the max gap the platoon is broken: strong
JERK_PENALTY = 0.01
COLLISION_PENALTY = 1000.0  # 10 MJ: more than a BEV's energy over a whole cycle
DEFAULT_INIT_SOC_BEV = 0.9  # as the BEV envs
DEFAULT_CYCLES = ("udds",)
DEFAULT_VEHICLES = ("volt", "bolt")
POWERTRAIN_MODES = ("rule", "agent", "agent+power")
RESET_OPTION_KEYS = ("cycle", "random_segment")

# Overall lengths from the makers' published dimensions: 2017 Chevrolet Bolt EV
# 4166 mm (164.0 in); 2016+ Chevrolet Volt 4582 mm (180.4 in).
VEHICLE_LENGTHS_M = {"bolt": 4.166, "bolt_2speed": 4.166, "volt_gen2": 4.582}

# observation scales
SPEED_SCALE_MPS = 40.0
ACCEL_SCALE_MPS2 = 4.0
GAP_SCALE_M = 100.0
GAP_MARGIN_SCALE_M = 20.0
AMBIENT_SCALE_C = 50.0

_FOLLOW_FEATURES = (
    ("speed", 0.0, 2.0), ("accel", -3.0, 3.0), ("gap", -0.5, 3.0),
    ("gap_margin", -5.0, 10.0), ("rel_speed", -2.0, 2.0), ("pred_speed", 0.0, 2.0),
    ("pred_accel", -3.0, 3.0),
)
def _number(value, name: str, lo: float = 0.0, hi: float = math.inf,
            allow_lo: bool = True) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x) or x < lo or (x == lo and not allow_lo) or x > hi:
        rng = f"{'[' if allow_lo else '('}{lo:g}, {hi:g}]"
        raise ValueError(f"{name} must be a finite number in {rng}, got {value!r}")
    return x


# --------------------------------------------------------------------------- vehicles


class _Follower:
    """One follower's vehicle: its parameters, length, and where it rides (its core
    ``group`` of the platoon and its ``row`` in that core's batch)."""

    def __init__(self, spec):
        params = vehicle_params(spec)
        self.params = params
        self.name = params.name
        self.is_volt = isinstance(params, VoltParams)
        if not self.is_volt and params.n_gears > MAX_GEARS:
            raise EvgymUserError(f"vehicle {params.name!r} has {params.n_gears} gears; the platoon "
                                 f"observation holds at most {MAX_GEARS}")
        self.length_m = VEHICLE_LENGTHS_M.get(params.name, LEADER_LENGTH_M)
        self.soc_min = float(params.battery.soc_min)
        self.default_init_soc = (float(params.charge_sustaining.target_soc) if self.is_volt
                                 else DEFAULT_INIT_SOC_BEV)
        self.group = -1
        self.row = -1

    def same_vehicle(self, other: _Follower) -> bool:
        """Equal parameters: the two followers can share one batched core."""
        try:
            return type(self.params) is type(other.params) and bool(self.params == other.params)
        except (ValueError, TypeError):  # array-valued fields that do not compare
            return self.params is other.params


# --------------------------------------------------------------------------- the env


class PlatoonParallelEnv(ParallelEnv):
    """Connected-vehicle platoon (see the module doc for spaces, reward and episodes)."""

    metadata = {"name": "platoon_v0", "render_modes": ["rgb_array"], "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, vehicles: Sequence = DEFAULT_VEHICLES, *, cycles=DEFAULT_CYCLES,
                 powertrain: str = "rule", random_segment: bool = False,
                 min_segment_s: float = 300.0, max_segment_s: float | None = None,
                 init_gap_m: float = INIT_GAP_M, init_time_gap_s: float = INIT_TIME_GAP_S,
                 init_soc=None, ambient_c: float | None = None, dt_s: float | None = None,
                 preview_s: float = 5.0, leader_length_m: float = LEADER_LENGTH_M,
                 accel_max_mps2: float = ACCEL_MAX_MPS2,
                 decel_max_mps2: float = DECEL_MAX_MPS2,
                 speed_max_mps: float = SPEED_MAX_MPS,
                 standstill_gap_m: float = STANDSTILL_GAP_M,
                 time_headway_s: float = TIME_HEADWAY_S, max_gap_m: float = MAX_GAP_M,
                 headway_penalty: float = HEADWAY_PENALTY,
                 max_gap_penalty: float = MAX_GAP_PENALTY,
                 jerk_penalty: float = JERK_PENALTY,
                 collision_penalty: float = COLLISION_PENALTY,
                 unmet_penalty: float = DEFAULT_UNMET_PENALTY,
                 shift_penalty: float = DEFAULT_SHIFT_PENALTY,
                 soc_correction: bool = True, cs_efficiency: float = DEFAULT_CS_EFFICIENCY,
                 mode_engine_min_power_w: float = 0.0,
                 fleet_weight: float = 0.0, gap_cost_j_per_m: float = 0.0, drafting=True,
                 render_mode: str | None = None):
        if isinstance(vehicles, (str, BEVParams, VoltParams)):
            # a comma-separated string: empty entries ("bolt,", "bolt,,bolt") are dropped,
            # as the CLI's --vehicles does
            vehicles = [v.strip() for v in vehicles.split(",") if v.strip()] if isinstance(
                vehicles, str) else [vehicles]
        vehicles = list(vehicles)
        if not vehicles:
            raise ValueError("vehicles must name at least one follower, got an empty list")
        if powertrain not in POWERTRAIN_MODES:
            raise ValueError(f"powertrain must be one of {list(POWERTRAIN_MODES)}, got "
                             f"{powertrain!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be one of [None, 'rgb_array'], got "
                             f"{render_mode!r}")
        self.powertrain = powertrain
        self.render_mode = render_mode
        self.followers = [_Follower(v) for v in vehicles]
        self.vehicle_names = [f.name for f in self.followers]
        self.possible_agents = [f"follower_{i + 1}" for i in range(len(self.followers))]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}

        self.cycles, self.dt_s = load_cycle_set(cycles, dt_s)
        self.cycle_names = [c.name for c in self.cycles]
        if not isinstance(random_segment, (bool, np.bool_)):
            raise ValueError(f"random_segment must be True or False, got {random_segment!r}")
        self.random_segment = bool(random_segment)
        self.min_segment_s = _number(min_segment_s, "min_segment_s", allow_lo=False)
        self.max_segment_s = (None if max_segment_s is None else
                              _number(max_segment_s, "max_segment_s", lo=self.min_segment_s))
        if isinstance(init_gap_m, (Sequence, np.ndarray)) and not isinstance(init_gap_m, str):
            if len(init_gap_m) != 2:
                raise ValueError(f"init_gap_m must be a number or a (low, high) pair, got "
                                 f"{init_gap_m!r}")
            low = _number(init_gap_m[0], "init_gap_m", allow_lo=False)
            self.init_gap_m = (low, _number(init_gap_m[1], "init_gap_m", lo=low))
        else:
            x = _number(init_gap_m, "init_gap_m", allow_lo=False)
            self.init_gap_m = (x, x)
        self.init_time_gap_s = _number(init_time_gap_s, "init_time_gap_s")
        self.init_soc = self._init_soc(init_soc)
        self.ambient_c = None if ambient_c is None else _number(ambient_c, "ambient_c", -40.0,
                                                                 55.0)
        self.preview_s = _number(preview_s, "preview_s")
        self.preview_steps = int(round(self.preview_s / self.dt_s))
        self.leader_length_m = _number(leader_length_m, "leader_length_m", allow_lo=False,
                                       hi=30.0)
        self.accel_max_mps2 = _number(accel_max_mps2, "accel_max_mps2", allow_lo=False)
        self.decel_max_mps2 = _number(decel_max_mps2, "decel_max_mps2", allow_lo=False)
        self.speed_max_mps = _number(speed_max_mps, "speed_max_mps", allow_lo=False)
        self.standstill_gap_m = _number(standstill_gap_m, "standstill_gap_m")
        self.time_headway_s = _number(time_headway_s, "time_headway_s")
        self.max_gap_m = _number(max_gap_m, "max_gap_m", allow_lo=False)
        self.headway_penalty = _number(headway_penalty, "headway_penalty")
        self.max_gap_penalty = _number(max_gap_penalty, "max_gap_penalty")
        self.jerk_penalty = _number(jerk_penalty, "jerk_penalty")
        self.collision_penalty = _number(collision_penalty, "collision_penalty")
        self.unmet_penalty = _number(unmet_penalty, "unmet_penalty")
        self.shift_penalty = _number(shift_penalty, "shift_penalty")
        if not isinstance(soc_correction, (bool, np.bool_)):
            raise ValueError(f"soc_correction must be True or False, got {soc_correction!r}")
        self.soc_correction = bool(soc_correction)
        self.cs_efficiency = _number(cs_efficiency, "cs_efficiency", hi=1.0, allow_lo=False)
        self.mode_engine_min_power_w = _number(mode_engine_min_power_w,
                                               "mode_engine_min_power_w")
        if self.mode_engine_min_power_w > 0.0 and powertrain == "agent+power":
            raise ValueError("mode_engine_min_power_w sets the floor of the built-in engine "
                             "request (powertrain 'rule' or 'agent'); with 'agent+power' the "
                             "agent asks for the engine power itself")
        self.fleet_weight = _number(fleet_weight, "fleet_weight")
        self.gap_cost_j_per_m = _number(gap_cost_j_per_m, "gap_cost_j_per_m")
        if drafting is True:
            self.drafting = DEFAULT_DRAFTING
        elif drafting is False or drafting is None:
            self.drafting = NO_DRAFTING
        elif isinstance(drafting, DraftingModel):
            self.drafting = drafting
        else:
            raise ValueError(f"drafting must be True, False or a DraftingModel, got {drafting!r}")

        self._groups = self._build_groups()

        names, low, high = self._feature_bounds()
        self.observation_names = names
        self._obs_low, self._obs_high = low, high
        n_act = self._n_act = {"rule": 1, "agent": 3, "agent+power": 4}[powertrain]
        # equal spaces, one object per agent, always returned as is (PettingZoo seeds
        # each agent's space on its own)
        self._observation_spaces = {a: spaces.Box(low, high, dtype=np.float32)
                                    for a in self.possible_agents}
        self._action_spaces = {a: spaces.Box(-1.0, 1.0, shape=(n_act,), dtype=np.float32)
                               for a in self.possible_agents}
        self.np_random = np.random.default_rng()
        self._started = False
        self._history: dict[str, list] = {}

    def _build_groups(self) -> list:
        """One single-agent env core per distinct vehicle, one env (row) per follower
        driving it (:mod:`evgym.multiagent.followers`)."""
        members: list[list[int]] = []
        for i, f in enumerate(self.followers):
            for g in members:
                if f.same_vehicle(self.followers[g[0]]):
                    g.append(i)
                    break
            else:
                members.append([i])
        groups = []
        for gi, rows in enumerate(members):
            first = self.followers[rows[0]]
            common = dict(powertrain=self.powertrain, vehicle=first.params, cycles=self.cycles,
                          init_soc=self.init_soc[rows[0]], ambient_c=self.ambient_c,
                          preview_s=0.0, unmet_penalty=self.unmet_penalty)
            if first.is_volt:
                core = VoltFollowers(len(rows), switch_penalty=self.shift_penalty,
                                     soc_correction=self.soc_correction,
                                     cs_efficiency=self.cs_efficiency,
                                     mode_engine_min_power_w=self.mode_engine_min_power_w,
                                     **common)
            else:
                core = BEVFollowers(len(rows), shift_penalty=self.shift_penalty, **common)
            for r, i in enumerate(rows):
                self.followers[i].group, self.followers[i].row = gi, r
            groups.append((core, np.array(rows, dtype=np.int64)))
        return groups

    # ------------------------------------------------------------------ spaces

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[self._agent(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[self._agent(agent)]

    def _agent(self, agent: str) -> str:
        if agent not in self._index:
            close = difflib.get_close_matches(str(agent), self.possible_agents, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise KeyError(f"unknown agent {agent!r}{hint} (agents: {self.possible_agents})")
        return agent

    def vehicle_of(self, agent: str) -> str:
        """Vehicle name of ``agent`` (e.g. ``"volt_gen2"``)."""
        return self.followers[self._index[self._agent(agent)]].name

    def _feature_bounds(self):
        feats = list(_FOLLOW_FEATURES) + list(POWERTRAIN_FEATURES) + [("ambient", -2.0, 2.0)]
        feats += [(f"preview_speed_{j}", 0.0, 2.0) for j in range(1, self.preview_steps + 1)]
        names = [f[0] for f in feats]
        low = np.array([f[1] for f in feats], dtype=np.float32)
        high = np.array([f[2] for f in feats], dtype=np.float32)
        return names, low, high

    def _init_soc(self, init_soc) -> list[float]:
        n = len(self.followers)
        if init_soc is None:
            values = [f.default_init_soc for f in self.followers]
        elif isinstance(init_soc, (int, float, np.floating, np.integer)) and not isinstance(
                init_soc, bool):
            values = [float(init_soc)] * n
        else:
            try:
                values = list(init_soc)
            except TypeError:
                values = None
            if isinstance(init_soc, (bool, np.bool_, str)) or values is None or len(values) != n:
                raise ValueError(f"init_soc must be a number or one value per follower ({n}), "
                                 f"got {init_soc!r}")
        out = []
        for f, v in zip(self.followers, values, strict=True):
            x = _number(v, "init_soc", hi=1.0)
            if x <= f.soc_min:
                raise ValueError(f"init_soc {x:g} of {f.name!r} must lie above its soc_min "
                                 f"({f.soc_min:g})")
            out.append(x)
        return out

    # ------------------------------------------------------------------ episodes

    def _parse_options(self, options) -> dict:
        if options is None:
            return {}
        if not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict, got {options!r}")
        out: dict[str, Any] = {}
        for key, value in options.items():
            if key == "cycle":
                out["cycle"] = cycle_index_option(value, self.cycle_names)
            elif key == "random_segment":
                if not isinstance(value, (bool, np.bool_)):
                    raise ValueError(f"options['random_segment'] must be True or False, got "
                                     f"{value!r}")
                out["random_segment"] = bool(value)
            else:
                close = difflib.get_close_matches(str(key), RESET_OPTION_KEYS, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                warnings.warn(f"platoon_v0 ignores reset option {key!r}{hint}; it takes "
                              f"{list(RESET_OPTION_KEYS)}", stacklevel=3)
        return out

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        opt = self._parse_options(options)
        rng = self.np_random
        ci = opt["cycle"] if "cycle" in opt else (
            int(rng.integers(len(self.cycles))) if len(self.cycles) > 1 else 0)
        cyc = self.cycles[ci]
        n_steps = cyc.time_s.size - 1
        start, length = 0, n_steps
        if opt.get("random_segment", self.random_segment):
            start, length = draw_segment(rng, n_steps, self.min_segment_s, self.max_segment_s,
                                         self.dt_s)
        self._cycle = cyc
        self._speed = np.asarray(cyc.speed_mps, dtype=float)
        self._grade = np.asarray(cyc.grade, dtype=float)
        if self.ambient_c is not None:
            self._amb = np.full(self._speed.size, self.ambient_c)
        elif cyc.ambient_c is not None:
            self._amb = np.asarray(cyc.ambient_c, dtype=float)
        else:
            self._amb = np.full(self._speed.size, DEFAULT_AMBIENT_C)
        self._k, self._start, self._end = start, start, start + length

        n = len(self.followers)
        v0 = float(self._speed[start])
        low, high = self.init_gap_m
        gaps = (np.full(n, low) if low == high else rng.uniform(low, high, size=n))
        gaps = gaps + self.init_time_gap_s * v0
        # vehicle 0 is the leader; x is the front bumper position
        self._len = np.array([self.leader_length_m] + [f.length_m for f in self.followers])
        x = np.zeros(n + 1)
        for i in range(1, n + 1):
            x[i] = x[i - 1] - self._len[i - 1] - gaps[i - 1]
        self._x = x
        self._v = np.full(n + 1, v0)
        self._a = np.zeros(n + 1)
        self._alive = np.ones(n + 1, dtype=bool)
        self._wheel_w = np.zeros(n + 1)
        # every follower drives the leader's segment on its core; the episode draws
        # nothing there (cycle, segment and SOC are given), its generator is the platoon's
        for core, rows in self._groups:
            core.rngs = [rng] * core.num_envs
            socs = [self.init_soc[i] for i in rows]
            core.reset_envs(np.arange(rows.size), {"cycle": ci, "init_soc": socs[0]},
                            segment=(start, length))
            for r in np.flatnonzero(np.asarray(socs) != socs[0]):  # one init_soc per follower
                core.reset_envs([r], {"cycle": ci, "init_soc": socs[r]}, segment=(start, length))
        self.agents = list(self.possible_agents)
        self._started = True
        self._history = {"time_s": [0.0], "gap_m": [self._gaps().tolist()],
                         "speed_mps": [self._v.tolist()]}
        self._powertrain = self._powertrain_features()
        obs = {a: self._observe(self._index[a] + 1) for a in self.agents}
        infos = {a: self._state_info(self._index[a] + 1) for a in self.agents}
        return obs, infos

    # ------------------------------------------------------------------ geometry

    def _pred(self, i: int) -> int:
        """Index (0 = leader) of the nearest live vehicle ahead of follower ``i`` (1-based)."""
        j = i - 1
        while j > 0 and not self._alive[j]:
            j -= 1
        return j

    def _gaps(self) -> np.ndarray:
        """Bumper-to-bumper gap of every follower (NaN for removed ones)."""
        out = np.full(len(self.followers), np.nan)
        for i in range(1, len(self.followers) + 1):
            if self._alive[i]:
                j = self._pred(i)
                out[i - 1] = self._x[j] - self._x[i] - self._len[j]
        return out

    def safe_gap_m(self, speed_mps) -> np.ndarray:
        """Minimum safe gap: standstill distance + time headway x speed."""
        return self.standstill_gap_m + self.time_headway_s * np.asarray(speed_mps, dtype=float)

    # ------------------------------------------------------------------ stepping

    def _accel_command(self, a0: float) -> float:
        return a0 * (self.accel_max_mps2 if a0 >= 0.0 else self.decel_max_mps2)

    def step(self, actions: dict):
        live, act = self._checked_actions(actions)
        road = self._kinematics(live, act)
        vehicle = self._step_vehicles(live, act, road)
        terms = {i: self._reward_terms(i, road, vehicle[i]) for i in live}
        if self.fleet_weight > 0.0:
            mean = float(np.mean([terms[i]["energy"] for i in live]))
            for i in live:
                terms[i]["fleet"] = self.fleet_weight * mean
        infos = {self.possible_agents[i - 1]: self._step_info(i, act[i], road, vehicle[i])
                 for i in live}

        # advance the road
        k1 = road["k1"]
        self._x, self._v, self._a = road["x1"], road["v1"], road["acc"]
        self._k = k1
        truncate = k1 >= self._end
        rewards, terminations, truncations, obs = {}, {}, {}, {}
        for i in live:
            agent = self.possible_agents[i - 1]
            term = bool(road["collided"][i] or vehicle[i]["battery_empty"])
            terminations[agent] = term
            truncations[agent] = bool(truncate and not term)
            rewards[agent] = float(sum(terms[i].values()))
            infos[agent]["rewards"] = dict(terms[i])
            if term:
                self._alive[i] = False
        self._powertrain = self._powertrain_features()
        for i in live:
            obs[self.possible_agents[i - 1]] = self._observe(i)
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        self._history["time_s"].append(float(self._cycle.time_s[k1]
                                             - self._cycle.time_s[self._start]))
        self._history["gap_m"].append(self._gaps().tolist())
        self._history["speed_mps"].append(self._v.tolist())
        return obs, rewards, terminations, truncations, infos

    def _checked_actions(self, actions) -> tuple[list[int], dict[int, np.ndarray]]:
        """(vehicle indices of the live agents, their validated actions)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode has ended (every agent is done); call reset()")
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict agent -> action, got {actions!r}")
        for agent in actions:
            if agent not in self.agents:
                self._agent(agent)
                raise ValueError(f"agent {agent!r} is done (terminated or truncated) and "
                                 "takes no action")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for live agent(s) {missing}")
        live = [self._index[a] + 1 for a in self.agents]  # vehicle indices
        act = {}
        for i in live:
            agent = self.possible_agents[i - 1]
            try:
                act[i] = check_action(self.action_space(agent), actions[agent]).reshape(-1)
            except ValueError as e:
                raise ValueError(f"agent {agent!r}: {e}") from None
        return live, act

    def _kinematics(self, live: list[int], act: dict[int, np.ndarray]) -> dict[str, Any]:
        """The road over the step: speeds linear in time, positions exact; each live
        follower's vehicle ahead, gaps before / after, the least gap in between, and
        who collides with whom."""
        dt = self.dt_s
        k1 = min(self._k + 1, self._end)
        v0 = self._v.copy()
        v1 = v0.copy()
        v1[0] = self._speed[k1]
        for i in live:
            cmd = self._accel_command(float(act[i][0]))
            v1[i] = min(max(v0[i] + cmd * dt, 0.0), self.speed_max_mps)
        acc = (v1 - v0) / dt
        x1 = self._x + 0.5 * (v0 + v1) * dt
        pred = {i: self._pred(i) for i in live}
        gap0 = {i: self._x[pred[i]] - self._x[i] - self._len[pred[i]] for i in live}
        gap1 = {i: x1[pred[i]] - x1[i] - self._len[pred[i]] for i in live}
        min_gap = {}
        for i in live:
            j = pred[i]
            dv, da = v0[j] - v0[i], acc[j] - acc[i]
            g = min(gap0[i], gap1[i])
            if da > 0.0 and 0.0 < -dv / da < dt:  # the quadratic's minimum inside the step
                t = -dv / da
                g = min(g, gap0[i] + dv * t + 0.5 * da * t * t)
            min_gap[i] = g
        collided = {i: False for i in live}
        hit_by: dict[int, list[int]] = {}
        for i in live:
            if min_gap[i] <= 0.0:
                collided[i] = True
                if pred[i] > 0:
                    collided[pred[i]] = True
                    hit_by.setdefault(pred[i], []).append(i)
        return dict(k1=k1, v0=v0, v1=v1, acc=acc, x1=x1, pred=pred, gap0=gap0, gap1=gap1,
                    min_gap=min_gap, collided=collided, hit_by=hit_by)

    def _step_vehicles(self, live: list[int], act: dict[int, np.ndarray],
                       road: dict[str, Any]) -> dict[int, dict[str, Any]]:
        """One batched step of the single-agent core per vehicle, each follower on its
        own speeds and with the aero drag its gap leaves (drafting); per live
        follower, what the platoon takes from it."""
        live_set = set(live)
        pred, gap0, gap1 = road["pred"], road["gap0"], road["gap1"]
        ratio = {i: float(self.drafting.ratio(0.5 * (gap0[i] + gap1[i]), self._len[pred[i]]))
                 for i in live}
        out: dict[int, dict[str, Any]] = {}
        for core, rows in self._groups:
            m = rows.size
            a = np.zeros((m, self._n_act))
            v0, v1, drag = np.zeros(m), np.zeros(m), np.ones(m)
            ends = np.zeros(m, dtype=bool)
            for r, f in enumerate(rows):  # a removed follower stands (its rows are unused)
                i = f + 1
                if i in live_set:
                    a[r], v0[r], v1[r], drag[r], ends[r] = (
                        act[i], road["v0"][i], road["v1"][i], ratio[i], road["collided"][i])
            (_, empty, _, terms, info), result = core.step_followers(a, v0, v1, drag, ends)
            for r, f in enumerate(rows):
                i = f + 1
                if i in live_set:
                    out[i] = {
                        "fuel_g": float(info["fuel_g"][r]) if core.is_volt else 0.0,
                        "fuel_j": float(info["fuel_j"][r]) if core.is_volt else 0.0,
                        "batt_energy_j": float(info["batt_energy_j"][r]),
                        "unmet_energy_j": float(info["unmet_energy_j"][r]),
                        "soc_correction_j": (float(info["soc_correction_j"][r]) if core.is_volt
                                             else 0.0),
                        "unmet": float(terms["unmet"][r]),
                        "shift": float(terms[core.shift_term][r]),
                        "battery_empty": bool(empty[r]),
                        "wheel_power_w": float(info["wheel_power_w"][r]),
                        "aero_power_w": float(result.aero_power_w[r]),
                        "drag_ratio": ratio[i],
                    }
                    self._wheel_w[i] = out[i]["wheel_power_w"]
        return out

    def _reward_terms(self, i: int, road: dict[str, Any], veh: dict[str, Any]) -> dict:
        """Reward terms of follower ``i`` (1-based) for the step (module doc, Reward)."""
        gap0, gap1 = road["gap0"][i], road["gap1"][i]
        acc = road["acc"][i]
        safe = float(self.safe_gap_m(road["v1"][i]))
        jerk = (acc - self._a[i]) / self.dt_s
        return {
            "energy": -(veh["fuel_j"] + veh["batt_energy_j"]) / ENERGY_UNIT_J,
            "unmet": veh["unmet"],
            "shift": veh["shift"],
            "soc_correction": -veh["soc_correction_j"] / ENERGY_UNIT_J,
            "headway": (-self.headway_penalty * min((safe - gap1) / safe, 1.0)
                        if gap1 < safe and safe > 0.0 else 0.0),
            "max_gap": (-self.max_gap_penalty * (gap1 - self.max_gap_m) / self.max_gap_m
                        if gap1 > self.max_gap_m else 0.0),
            "jerk": -self.jerk_penalty * jerk * jerk,
            "collision": -self.collision_penalty if road["collided"][i] else 0.0,
            "fleet": 0.0,
            "gap_cost": -self.gap_cost_j_per_m * (gap1 - gap0) / ENERGY_UNIT_J,
        }

    def _step_info(self, i: int, act: np.ndarray, road: dict[str, Any],
                   veh: dict[str, Any]) -> dict[str, Any]:
        """Info of follower ``i`` (1-based) after the step (without its rewards)."""
        j = road["pred"][i]
        v0, v1, acc = road["v0"], road["v1"], road["acc"]
        fuel_j, batt_j = veh["fuel_j"], veh["batt_energy_j"]
        return {
            "vehicle": self.followers[i - 1].name,
            "time_s": float(self._cycle.time_s[road["k1"]] - self._cycle.time_s[self._start]),
            "position_m": float(road["x1"][i]),
            "speed_mps": float(v1[i]),
            "accel_mps2": float(acc[i]),
            "accel_cmd_mps2": float(self._accel_command(float(act[0]))),
            "jerk_mps3": float((acc[i] - self._a[i]) / self.dt_s),
            "gap_m": float(road["gap1"][i]),
            "min_gap_m": float(road["min_gap"][i]),
            "safe_gap_m": float(self.safe_gap_m(v1[i])),
            "pred_speed_mps": float(v1[j]),
            "pred_accel_mps2": float(acc[j]),
            "pred": "leader" if j == 0 else self.possible_agents[j - 1],
            "drag_ratio": veh["drag_ratio"],
            "aero_power_w": veh["aero_power_w"],
            "wheel_power_w": veh["wheel_power_w"],
            "fuel_g": veh["fuel_g"],
            "fuel_j": fuel_j,
            "batt_energy_j": batt_j,
            "energy_j": fuel_j + batt_j,
            "unmet_energy_j": veh["unmet_energy_j"],
            "soc_correction_j": veh["soc_correction_j"],
            "distance_m": float(0.5 * (v0[i] + v1[i]) * self.dt_s),
            "collided": bool(road["collided"][i]),
            "collided_with": self._collision_partners(i, j, road["min_gap"][i],
                                                      road["hit_by"]),
            "battery_empty": veh["battery_empty"],
            **self._follower_state(i - 1),
        }

    def _collision_partners(self, i, j, min_gap, hit_by) -> list[str]:
        out = []
        if min_gap <= 0.0:
            out.append("leader" if j == 0 else self.possible_agents[j - 1])
        return out + [self.possible_agents[b - 1] for b in hit_by.get(i, [])]

    # ------------------------------------------------------------------ observations

    def _observe(self, i: int) -> np.ndarray:
        """Observation of follower ``i`` (1-based vehicle index) in the current state."""
        j = self._pred(i)
        gap = self._x[j] - self._x[i] - self._len[j]
        v = self._v[i]
        safe = float(self.safe_gap_m(v))
        feats = [v / SPEED_SCALE_MPS, self._a[i] / ACCEL_SCALE_MPS2, gap / GAP_SCALE_M,
                 (gap - safe) / GAP_MARGIN_SCALE_M, (self._v[j] - v) / SPEED_SCALE_MPS,
                 self._v[j] / SPEED_SCALE_MPS, self._a[j] / ACCEL_SCALE_MPS2]
        feats += list(self._powertrain[i - 1])
        feats.append(float(self._amb[self._k]) / AMBIENT_SCALE_C)
        if self.preview_steps:
            ahead = np.minimum(self._k + np.arange(1, self.preview_steps + 1), self._end)
            feats += list(self._speed[ahead] / SPEED_SCALE_MPS)
        obs = np.asarray(feats, dtype=np.float64)
        return np.clip(obs, self._obs_low, self._obs_high).astype(np.float32)

    def _powertrain_features(self) -> np.ndarray:
        """Padded powertrain features of every follower (rows in platoon order), from
        its core's state and its last step's wheel power."""
        out = np.zeros((len(self.followers), len(POWERTRAIN_FEATURES)))
        for core, rows in self._groups:
            out[rows] = core.features(self._wheel_w[rows + 1])
        return out

    def _follower_state(self, f: int) -> dict[str, Any]:
        """State signals of follower ``f`` (0-based) as plain Python values."""
        core, _ = self._groups[self.followers[f].group]
        r = self.followers[f].row
        return {k: v[r].item() for k, v in core.follower_info().items()}

    def _state_info(self, i: int) -> dict[str, Any]:
        f = self.followers[i - 1]
        j = self._pred(i)
        gap = float(self._x[j] - self._x[i] - self._len[j])
        return {"vehicle": f.name, "time_s": 0.0, "position_m": float(self._x[i]),
                "speed_mps": float(self._v[i]), "accel_mps2": float(self._a[i]), "gap_m": gap,
                "safe_gap_m": float(self.safe_gap_m(self._v[i])),
                "pred_speed_mps": float(self._v[j]), "pred_accel_mps2": float(self._a[j]),
                "pred": "leader" if j == 0 else self.possible_agents[j - 1],
                **self._follower_state(i - 1)}

    # ------------------------------------------------------------------ rendering

    def render(self):
        if self.render_mode is None:
            warnings.warn("render() called with render_mode=None; pass render_mode='rgb_array' "
                          "to get frames", stacklevel=2)
            return None
        if not self._started:
            raise RuntimeError("call reset() before render()")
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6.4, 4.8), dpi=100)
        canvas = FigureCanvasAgg(fig)
        ax_v, ax_g = fig.subplots(2, 1, sharex=True)
        t = np.asarray(self._history["time_s"])
        v = np.asarray(self._history["speed_mps"]) * 3.6
        g = np.asarray(self._history["gap_m"], dtype=float)
        ax_v.plot(t, v[:, 0], color="0.4", lw=1.5, label="leader")
        for i, agent in enumerate(self.possible_agents):
            ax_v.plot(t, v[:, i + 1], lw=1, label=f"{agent} ({self.vehicle_names[i]})")
            ax_g.plot(t, g[:, i], lw=1)
        ax_v.set_ylabel("km/h")
        ax_v.legend(fontsize=7, loc="upper right")
        ax_g.set_ylabel("gap (m)")
        ax_g.set_xlabel("time (s)")
        ax_v.set_title(f"platoon_v0  {self._cycle.name}", fontsize=9)
        fig.tight_layout()
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def close(self):
        pass


def parallel_env(**kwargs) -> PlatoonParallelEnv:
    """The platoon as a PettingZoo ``ParallelEnv`` (keyword arguments: see the module doc)."""
    return PlatoonParallelEnv(**kwargs)


def env(**kwargs):
    """The platoon as a PettingZoo AEC env (``parallel_to_aec`` of :func:`parallel_env`)."""
    return parallel_to_aec(parallel_env(**kwargs))


raw_env = PlatoonParallelEnv
