"""Controllers and the episode harness of the ``platoon_v0`` multi-agent env.

A platoon controller acts for every live follower at once, with the shape of the
single-agent agents (:mod:`evgym.agents.protocol`) lifted to PettingZoo dicts::

    ctrl = make_platoon_controller("idm", env)       # or a trained model's path
    summary = rollout(env, ctrl, seed=0)              # one episode -> report dict

- :class:`IDMController`: the Intelligent Driver Model (Treiber, Hennecke &
  Helbing, Phys. Rev. E 62, 1805 (2000)) for the acceleration, with each vehicle's
  rule-based powertrain supervisor (the env's ``powertrain="rule"``: the Volt
  supervisor, the two-speed Bolt's best-gear rule, the Bolt's full regen).
- :class:`PolicyController`: one stable-baselines3 policy shared by every
  follower (as ``examples/train_platoon_ppo.py`` trains it); ``residual=True``
  adds the policy's output, times ``residual_scale``, to the IDM action (a
  bounded residual policy), optionally shielded: the residual may then not widen a
  gap beyond 70 % of the max gap nor close one below the safe gap
  (:func:`residual_accel`).
- :func:`rollout`: one episode, returning per-vehicle and fleet energy, minimum
  gap and collisions (the CLI's ``evgym platoon`` report).
"""

from __future__ import annotations

import json
import math
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

J_PER_KWH = 3.6e6


@dataclass(frozen=True)
class IDMParams:
    """IDM parameters. ASSUMPTIONS (ours): Treiber's textbook city/highway values
    (a = 1-2 m/s^2, b = 1.5-2 m/s^2, T = 1-1.5 s, s0 = 2 m, delta = 4), with a and b
    at the top of that range so that the followers keep up with US06's 3.8 m/s^2
    launches, and T, s0 above the env's safe-gap rule (2 m + 1 s x v) so that
    braking transients stay above it: T = 1.5 s, the top of the range (with 1.3 s
    a follower spent 1 s below the safe gap in US06's hardest braking)."""

    desired_speed_mps: float = 40.0  # v0: above every bundled cycle's top speed
    accel_mps2: float = 2.0  # a
    comfort_decel_mps2: float = 2.5  # b
    time_headway_s: float = 1.5  # T
    standstill_gap_m: float = 2.5  # s0
    delta: float = 4.0


def idm_accel(p: IDMParams, v, v_pred, gap) -> np.ndarray:
    """IDM acceleration (m/s^2) for speed ``v``, the vehicle ahead's speed and the gap."""
    v = np.asarray(v, dtype=float)
    dv = v - np.asarray(v_pred, dtype=float)  # approach rate
    s = np.maximum(np.asarray(gap, dtype=float), 0.1)
    s_star = p.standstill_gap_m + np.maximum(
        0.0, v * p.time_headway_s + v * dv / (2.0 * math.sqrt(p.accel_mps2
                                                               * p.comfort_decel_mps2)))
    return p.accel_mps2 * (1.0 - (v / p.desired_speed_mps) ** p.delta - (s_star / s) ** 2)


class PlatoonController(ABC):
    """Acts for every live agent: ``act(observations, infos) -> {agent: action}``."""

    name = "controller"

    def __init__(self, env):
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env

    def reset(self, seed: int | None = None) -> None:  # noqa: B027 - a default, not abstract
        """Start of an episode; a controller without state keeps none."""

    @abstractmethod
    def act(self, observations: dict, infos: dict) -> dict:
        """Each agent's action: agent name -> action in its action space."""


class IDMController(PlatoonController):
    """IDM car following with each vehicle's rule-based powertrain supervisor."""

    name = "idm"

    def __init__(self, env, params: IDMParams | None = None):
        super().__init__(env)
        if self.env.powertrain != "rule":
            raise ValueError("the IDM controller drives the acceleration only: it needs the "
                             f"env's powertrain='rule', got {self.env.powertrain!r}")
        self.params = params or IDMParams()

    def accel(self, infos: dict, agents) -> np.ndarray:
        v = np.array([infos[a]["speed_mps"] for a in agents])
        vp = np.array([infos[a]["pred_speed_mps"] for a in agents])
        gap = np.array([infos[a]["gap_m"] for a in agents])
        return idm_accel(self.params, v, vp, gap)

    def normalised(self, infos: dict, agents) -> np.ndarray:
        """IDM acceleration as the env's a[0] in [-1, 1]."""
        a = self.accel(infos, agents)
        e = self.env
        return np.clip(np.where(a >= 0.0, a / e.accel_max_mps2, a / e.decel_max_mps2), -1.0, 1.0)

    def act(self, observations: dict, infos: dict) -> dict:
        agents = list(self.env.agents)
        a0 = self.normalised(infos, agents)
        return {a: np.array([x], dtype=np.float32) for a, x in zip(agents, a0, strict=True)}


# A residual may not push a follower further back once its gap is beyond this share
# of the env's max gap, nor closer while it is below the safe gap (a safety shield
# on the residual, ASSUMPTION: ours; IDM alone keeps both bounds on every bundled
# cycle).
SHIELD_MAX_GAP_SHARE = 0.7


def residual_accel(idm: IDMController, infos: dict, agents, residual: np.ndarray,
                   scale: float, shield: bool = True) -> np.ndarray:
    """IDM's normalised acceleration plus ``scale x residual`` (shielded), in [-1, 1]."""
    base = idm.normalised(infos, agents)
    res = scale * np.asarray(residual, dtype=float).reshape(-1)
    if shield:
        gap = np.array([infos[a]["gap_m"] for a in agents])
        safe = np.array([infos[a]["safe_gap_m"] for a in agents])
        res = np.where(gap > SHIELD_MAX_GAP_SHARE * idm.env.max_gap_m, np.maximum(res, 0.0), res)
        res = np.where(gap < safe, np.minimum(res, 0.0), res)
    return np.clip(base + res, -1.0, 1.0)


def sidecar_path(model_path: str | Path) -> Path:
    """The JSON file saved beside a trained platoon model (env settings, residual)."""
    p = Path(model_path)
    return p.with_suffix(".json") if p.suffix == ".zip" else Path(str(p) + ".json")


def load_sidecar(model_path: str | Path) -> dict:
    p = sidecar_path(model_path)
    return json.loads(p.read_text()) if p.is_file() else {}


class PolicyController(PlatoonController):
    """One SB3 policy shared by every follower (deterministic actions)."""

    name = "policy"

    def __init__(self, env, model, residual: bool = False, idm: IDMParams | None = None,
                 residual_scale: float = 1.0, shield: bool = False):
        super().__init__(env)
        self.model = model
        self.residual = bool(residual)
        self.residual_scale = float(residual_scale)
        self.shield = bool(shield)
        self.idm = IDMController(env, idm) if residual else None
        space = self.env.observation_space(self.env.possible_agents[0])
        if model.observation_space.shape != space.shape:
            raise ValueError(f"the policy expects observations of shape "
                             f"{model.observation_space.shape}, the env gives {space.shape} "
                             "(train it with the same preview_s and powertrain)")

    @classmethod
    def load(cls, env, path: str | Path) -> PolicyController:
        from stable_baselines3 import PPO

        from evgym.agents.sb3_agents import load_sb3_model

        path = Path(path)
        if not path.exists() and not Path(str(path) + ".zip").exists():
            raise FileNotFoundError(f"{path}: no such file; a platoon controller is 'idm' or "
                                    "the path of a trained platoon model (train one with "
                                    "examples/train_platoon_ppo.py)")
        meta = load_sidecar(path)
        model = load_sb3_model(PPO, path)
        return cls(env, model, residual=meta.get("residual", False),
                   idm=IDMParams(**meta["idm"]) if "idm" in meta else None,
                   residual_scale=meta.get("residual_scale", 1.0),
                   shield=meta.get("shield", False))

    def act(self, observations: dict, infos: dict) -> dict:
        agents = list(self.env.agents)
        if not agents:
            return {}
        obs = np.stack([observations[a] for a in agents])
        act, _ = self.model.predict(obs, deterministic=True)
        act = np.clip(np.asarray(act, dtype=np.float32), -1.0, 1.0)
        if self.residual:
            act = act.copy()
            act[:, 0] = residual_accel(self.idm, infos, agents, act[:, 0],
                                       self.residual_scale, self.shield)
        return {a: act[k] for k, a in enumerate(agents)}


def make_platoon_controller(spec: str, env) -> PlatoonController:
    """``"idm"`` or the path of a trained model (SB3 ``.zip``)."""
    if spec.strip().lower() == "idm":
        return IDMController(env)
    return PolicyController.load(env, spec)


def env_kwargs_of(model_path: str | Path) -> dict:
    """The env settings a trained model was trained with (from its sidecar), if any."""
    return dict(load_sidecar(model_path).get("env", {}))


# --------------------------------------------------------------------------- harness


def rollout(env, controller: PlatoonController, seed: int | None = 0,
            options: dict | None = None, record: bool = False) -> dict[str, Any]:
    """Run one episode; return the platoon report (plus traces with ``record``).

    Keys: ``cycle``, ``agents``, ``vehicles`` (per agent: ``vehicle``, ``energy_kwh``
    = fuel + battery, ``fuel_kwh``, ``fuel_g``, ``battery_kwh``,
    ``energy_soc_corrected_kwh``, ``distance_km``, ``kwh_per_100km``,
    ``min_gap_m``, ``final_gap_m``, ``time_below_safe_gap_s``, ``max_gap_m``,
    ``time_above_max_gap_s``,
    ``collided``, ``unmet_kwh``, ``reward``, ``mean_drag_ratio``),
    ``fleet_energy_kwh``, ``fleet_energy_soc_corrected_kwh``, ``fleet_distance_km``,
    ``min_gap_m``, ``max_gap_m``, ``collisions`` (number of vehicles that
    collided), ``steps``.
    """
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    controller.reset(seed)
    obs, infos = env.reset(seed=seed, options=options)
    agents = list(base.possible_agents)
    acc = {a: {"fuel_j": 0.0, "fuel_g": 0.0, "batt_energy_j": 0.0, "soc_correction_j": 0.0,
               "distance_m": 0.0, "unmet_energy_j": 0.0, "min_gap_m": math.inf,
               "max_gap_m": -math.inf, "below_s": 0.0, "above_s": 0.0, "collided": False,
               "reward": 0.0,
               "ratio_sum": 0.0, "steps": 0, "final_gap_m": infos[a]["gap_m"]}
           for a in agents}
    trace: dict[str, list] = {"time_s": [0.0]}
    for a in agents:
        trace[f"{a}_gap_m"] = [infos[a]["gap_m"]]
        trace[f"{a}_speed_mps"] = [infos[a]["speed_mps"]]
    trace["leader_speed_mps"] = [float(base._v[0])]
    steps = 0
    while base.agents:
        actions = controller.act(obs, infos)
        obs, rewards, terms, truncs, infos = env.step(actions)
        steps += 1
        for a, info in infos.items():
            s = acc[a]
            for key in ("fuel_j", "fuel_g", "batt_energy_j", "soc_correction_j", "distance_m",
                        "unmet_energy_j"):
                s[key] += info[key]
            s["min_gap_m"] = min(s["min_gap_m"], info["min_gap_m"])
            s["max_gap_m"] = max(s["max_gap_m"], info["gap_m"])
            s["below_s"] += base.dt_s if info["gap_m"] < info["safe_gap_m"] else 0.0
            s["above_s"] += base.dt_s if info["gap_m"] > base.max_gap_m else 0.0
            s["collided"] |= info["collided"]
            s["reward"] += rewards[a]
            s["ratio_sum"] += info["drag_ratio"]
            s["steps"] += 1
            s["final_gap_m"] = info["gap_m"]
        if record:
            trace["time_s"].append(steps * base.dt_s)
            trace["leader_speed_mps"].append(float(base._v[0]))
            for a in agents:
                info = infos.get(a)
                trace[f"{a}_gap_m"].append(info["gap_m"] if info else math.nan)
                trace[f"{a}_speed_mps"].append(info["speed_mps"] if info else math.nan)
    vehicles = {}
    for i, a in enumerate(agents):
        s = acc[a]
        energy_j = s["fuel_j"] + s["batt_energy_j"]
        dist_km = s["distance_m"] / 1e3
        vehicles[a] = {
            "vehicle": base.vehicle_names[i],
            "energy_kwh": energy_j / J_PER_KWH,
            "fuel_kwh": s["fuel_j"] / J_PER_KWH,
            "fuel_g": s["fuel_g"],
            "battery_kwh": s["batt_energy_j"] / J_PER_KWH,
            "energy_soc_corrected_kwh": (energy_j + s["soc_correction_j"]) / J_PER_KWH,
            "distance_km": dist_km,
            "kwh_per_100km": (energy_j / J_PER_KWH) / dist_km * 100.0 if dist_km > 0 else None,
            "min_gap_m": s["min_gap_m"],
            "max_gap_m": s["max_gap_m"],
            "final_gap_m": s["final_gap_m"],
            "time_below_safe_gap_s": s["below_s"],
            "time_above_max_gap_s": s["above_s"],
            "collided": bool(s["collided"]),
            "unmet_kwh": s["unmet_energy_j"] / J_PER_KWH,
            "mean_drag_ratio": s["ratio_sum"] / max(s["steps"], 1),
            "reward": s["reward"],
        }
    report = {
        "cycle": base._cycle.name,
        "agents": controller.name,
        "vehicles": vehicles,
        "fleet_energy_kwh": sum(v["energy_kwh"] for v in vehicles.values()),
        "fleet_energy_soc_corrected_kwh": sum(v["energy_soc_corrected_kwh"]
                                              for v in vehicles.values()),
        "fleet_distance_km": sum(v["distance_km"] for v in vehicles.values()),
        "min_gap_m": min(v["min_gap_m"] for v in vehicles.values()),
        "max_gap_m": max(v["max_gap_m"] for v in vehicles.values()),
        "collisions": sum(1 for v in vehicles.values() if v["collided"]),
        "steps": steps,
    }
    if record:
        report["trace"] = trace
    return report


def idm_params_dict(p: IDMParams | None = None) -> dict:
    return asdict(p or IDMParams())
