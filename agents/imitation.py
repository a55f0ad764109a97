"""Imitation of the Volt DP (DAgger), and the start it gives a PPO training.

The DP (``evgym.agents.dp.dp_volt_cs``) is solved on windows of the training cycle, each
charge sustaining from the 0.17 target; :class:`evgym.agents.dp.VoltDPPolicy` then
prices each of the DP's controls (EV1, EV2, LER/FER/HER x power level) from any
state the env reaches in a window: stage cost through the physics plus the DP's
cost-to-go. DAgger: envs drive the windows, the expert prices every state they
reach, a policy learns the prices' soft argmin, and from the second round on the
policy itself drives, so the labels cover the states it reaches. Used by

- ``benchmarks/volt_dp_imitation.py`` (the imitation alone, a plain MLP), and
- ``evgym train`` with a ``pretrain`` section (:func:`pretrain_ppo`): a PPO
  policy in the Volt env's ``"control"`` action mode (the DP's control set, one
  35-way head) starts from the imitation, its critic is trained with the actor
  frozen for ``critic_steps``, then PPO trains both. Needs torch and SB3.

Soft targets: ``exp(-(cost - min cost) / T)`` normalised, T = ``temperature_g``
(default 0.2 g: about one cranking or transient penalty), so that a near tie
costs little to get wrong and a costly mistake (an engine start missed near the
SOC floor) a lot.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from evgym.config import ConfigError
from evgym.cycles.cycle import DriveCycle
from evgym.envs.volt_env import DEFAULT_AMBIENT_C
from evgym.vehicles.rows import take_rows

INIT_SOC = (0.151, 0.195)  # down to the floor (0.15): the states where a start matters
UNLABELLED_TAIL_STEPS = 60  # steps (60 s at 1 s): the DP knows its window ends there

# Keys of a training section's ``pretrain`` mapping, with their defaults.
PRETRAIN_DEFAULTS: dict[str, float | int] = {
    "window_s": 600,       # DP window length (s)
    "stride_s": 150,       # DP window spacing (s)
    "rounds": 8,           # DAgger rounds after the expert-driven round 0
    "temperature_g": 0.2,  # soft-target temperature (g of fuel)
    "n_envs": 32,          # envs driving the windows
    "first_steps": 1500,   # steps of round 0 (expert driving)
    "round_steps": 1000,   # steps of each later round (policy driving)
    "critic_steps": 200_000,  # PPO env steps with the actor frozen
}
PRETRAIN_DOCS = {
    "window_s": "DP window length, s", "stride_s": "DP window spacing, s",
    "rounds": "DAgger rounds after round 0", "temperature_g": "soft-target temperature, g",
    "n_envs": "envs driving the windows", "first_steps": "steps of round 0",
    "round_steps": "steps of each later round",
    "critic_steps": "PPO env steps with the actor frozen (critic warm-up)",
}


def windows(cycle: DriveCycle, length: float, stride: float) -> list[DriveCycle]:
    """Windows of ``length`` s of ``cycle`` every ``stride`` s (its ``segment``), each
    on a clock from 0 and named after its start."""
    start, end = float(cycle.time_s[0]), float(cycle.time_s[-1])
    out = []
    for t0 in np.arange(start, end - length + 1e-9, stride):
        w = cycle.segment(t0, t0 + length)
        out.append(DriveCycle(name=f"{cycle.name}_{t0 - start:g}", time_s=w.time_s - w.time_s[0],
                              speed_mps=w.speed_mps, grade=w.grade, ambient_c=w.ambient_c,
                              source=w.source))
    return out


def soft_targets(costs: np.ndarray, temperature_g: float) -> np.ndarray:
    """(N, C) soft argmin of control costs (g): exp(-regret / T), rows summing to 1."""
    regret = np.minimum(costs - costs.min(axis=1, keepdims=True), 50.0)
    y = np.exp(-regret / temperature_g)
    return y / y.sum(axis=1, keepdims=True)


def price_states(core, experts: Sequence) -> np.ndarray:
    """(N, C) each window's expert's price of every control from each env's state
    (env ``i`` drives window ``core.cycle_index[i]``, at its step ``core.k[i]``)."""
    costs = np.empty((core.num_envs, experts[0].ctrl.size))
    d = core.demand_at()
    state = core.state
    for c in np.unique(core.cycle_index):  # one expert per window
        m = core.cycle_index == c
        costs[m] = experts[c].control_costs(take_rows(state, m), take_rows(d, m), core.k[m])
    return costs


def collect(core, experts: Sequence, act: Callable[[np.ndarray, np.ndarray], np.ndarray] | None,
            steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Drive ``core`` for ``steps`` steps; (observations, control costs) of the
    labelled states. ``act(obs, costs)`` gives the actions (``None``: the expert's
    cheapest control as a ``"mode+power"`` or ``"control"`` action, per the core's
    action mode). Ended envs restart at once."""
    ctrl = experts[0].ctrl
    xs, ys = [], []
    for _ in range(steps):
        obs = core.observe()
        costs = price_states(core, experts)
        keep = core.k < core.end - UNLABELLED_TAIL_STEPS
        xs.append(obs[keep])
        ys.append(costs[keep])
        if act is not None:
            action = act(obs, costs)
        else:
            best = costs.argmin(axis=1)
            action = best if core.action_mode == "control" else ctrl.mode_power_actions(best)
        _, term, trunc, _, _ = core.step(action)
        core.reset_envs(np.flatnonzero(term | trunc))
    return np.concatenate(xs), np.concatenate(ys)


def solve_experts(params, cycles: Sequence[DriveCycle], window_s: int, stride_s: int,
                  log: Callable[[str], None] | None = None,
                  ambient_c: float = DEFAULT_AMBIENT_C) -> tuple[list, list[DriveCycle]]:
    """(experts, windows): the DP on every window of every cycle (at ``ambient_c``),
    with its tables."""
    from evgym.agents.dp import VoltDPPolicy, dp_volt_cs

    wins = [w for c in cycles for w in windows(c, window_s, stride_s)]
    if not wins:
        raise ConfigError(f"pretrain: no {window_s} s window fits the training cycles "
                          f"({', '.join(c.name for c in cycles)})")
    t0 = time.perf_counter()
    experts = [VoltDPPolicy(params, dp_volt_cs(params, w, keep_tables=True,
                                               ambient_c=ambient_c)) for w in wins]
    if log is not None:
        log(f"pretrain: DP on {len(wins)} windows of {window_s} s every {stride_s} s: "
            f"{time.perf_counter() - t0:.0f} s")
    return experts, wins


# =========================================================================== PPO start

def check_pretrain(pre, env_id: str, algo: str, env_kwargs: Mapping, where: str,
                   norm_obs: bool = False) -> dict:
    """The validated ``pretrain`` mapping of a training section (defaults filled in);
    ``env_id`` is the resolved id, ``norm_obs`` whether the section normalises the
    observations (VecNormalize)."""
    if pre in (None, False):
        return {}
    if pre is True:
        pre = {}
    if not isinstance(pre, Mapping):
        raise ConfigError(f"{where}.pretrain must be a mapping of "
                          f"{', '.join(PRETRAIN_DEFAULTS)} (or true for the defaults), got "
                          f"{pre!r}")
    unknown = sorted(set(pre) - set(PRETRAIN_DEFAULTS))
    if unknown:
        raise ConfigError(f"{where}.pretrain: unknown key(s) {unknown}; valid: "
                          + "; ".join(f"{k} ({v})" for k, v in PRETRAIN_DOCS.items()))
    out = dict(PRETRAIN_DEFAULTS)
    for k, v in pre.items():
        if k == "temperature_g":
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0
            need = "a number > 0"
        else:
            lo = 0 if k in ("rounds", "critic_steps") else 1
            ok = isinstance(v, int) and not isinstance(v, bool) and v >= lo
            need = f"an integer >= {lo}"
        if not ok:
            raise ConfigError(f"{where}.pretrain.{k} must be {need}, got {v!r}")
        out[k] = v
    if out["window_s"] <= UNLABELLED_TAIL_STEPS:
        raise ConfigError(f"{where}.pretrain.window_s must exceed the {UNLABELLED_TAIL_STEPS} s "
                          f"left unlabelled at a window's end, got {out['window_s']}")
    if env_id != "evgym/VoltPHEV-v0" or algo != "ppo":
        raise ConfigError(f"{where}.pretrain imitates the Volt DP: it is for evgym/VoltPHEV-v0 "
                          f"with --algo ppo, not {env_id} with {algo}")
    if env_kwargs.get("action_mode") != "control":
        raise ConfigError(f"{where}.pretrain needs env_kwargs.action_mode 'control' (the DP's "
                          f"control set, one head), got {env_kwargs.get('action_mode')!r}")
    if env_kwargs.get("cold_start", False):
        raise ConfigError(f"{where}.pretrain imitates the warm charge-sustaining DP: "
                          "env_kwargs.cold_start must be false")
    amb = env_kwargs.get("ambient_c", DEFAULT_AMBIENT_C)
    if isinstance(amb, bool) or not isinstance(amb, (int, float)):
        raise ConfigError(f"{where}.pretrain solves the DP at one ambient temperature: "
                          f"env_kwargs.ambient_c must be a number, got {amb!r}")
    if norm_obs:
        raise ConfigError(f"{where}.pretrain fixes the policy's input statistics itself "
                          "(Standardize): set normalize.norm_obs false")
    return out


class Standardize(BaseFeaturesExtractor):
    """Features ``(obs - mean) / std`` with fixed statistics (buffers, saved with the
    policy): those of the imitation's round-0 data, kept through PPO (a VecNormalize
    would move them under the imitated policy)."""

    def __init__(self, observation_space):
        n = int(np.prod(observation_space.shape))
        super().__init__(observation_space, n)
        self.register_buffer("mean", th.zeros(n))
        self.register_buffer("std", th.ones(n))

    def forward(self, obs):
        return (th.flatten(obs, 1) - self.mean) / self.std


def actor_parameters(policy) -> list:
    """The parameters of a PPO policy's actor (its critic and features stay out)."""
    return [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]


class CriticWarmup(BaseCallback):
    """Keep the actor frozen for the first ``steps`` env steps of PPO, so that the
    critic learns the imitated policy's values before its advantages move the actor
    (a random critic's advantages would first undo the imitation)."""

    def __init__(self, steps: int, log: Callable[[str], None]):
        super().__init__()
        self.steps, self.log, self.frozen = int(steps), log, False

    def _set(self, trainable: bool) -> None:
        for q in actor_parameters(self.model.policy):
            q.requires_grad_(trainable)
        self.frozen = not trainable

    def _on_training_start(self) -> None:
        if self.num_timesteps < self.steps:
            self._set(False)

    def _on_rollout_end(self) -> None:
        if self.frozen and self.num_timesteps >= self.steps:
            self._set(True)
            self.log(f"train: actor trainable from {self.num_timesteps} steps (critic warm-up "
                     "done)")

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        if self.frozen:
            self._set(True)


def pretrain_ppo(model, train_core, env_kwargs: Mapping, pre: Mapping, seed: int,
                 log: Callable[[str], None]) -> dict:
    """DAgger on the DP into ``model.policy`` (a PPO policy over the ``"control"``
    actions with :class:`Standardize` features), on windows of the training env's
    cycles (``train_core.cycles``) and with its other ``env_kwargs``; returns a report."""
    from evgym.envs.volt_env import build_volt_core

    t0 = time.perf_counter()
    policy = model.policy
    p = train_core.params
    experts, wins = solve_experts(p, train_core.cycles, int(pre["window_s"]),
                                  int(pre["stride_s"]), log,
                                  float(env_kwargs.get("ambient_c", DEFAULT_AMBIENT_C)))
    ctrl = experts[0].ctrl
    if policy.action_space.n != ctrl.size:
        raise ConfigError(f"pretrain: the policy has {policy.action_space.n} actions, the DP "
                          f"{ctrl.size} controls (n_power_levels must be the DP's)")
    n = int(pre["n_envs"])
    kw = {k: v for k, v in env_kwargs.items() if k not in ("min_segment_s", "max_segment_s")}
    kw.update(vehicle=p, action_mode="control", cycles=wins, init_soc=INIT_SOC,
              cold_start=False, random_segment=False)  # whole windows: step k is the DP's
    core = build_volt_core(n, **kw)
    for i in range(n):
        core.seed(i, seed * 1000 + i)
    core.reset_envs(np.arange(n))
    if core.observe().shape[1] != policy.observation_space.shape[0]:
        raise ConfigError("pretrain: the imitation env's observation differs from the "
                          "training env's")
    rng = np.random.default_rng(seed)
    params = actor_parameters(policy)
    opt = th.optim.Adam(params, lr=1e-3)
    ext = policy.features_extractor

    def logits(obs):
        return policy.get_distribution(th.as_tensor(obs, dtype=th.float32)).distribution.logits

    def act(obs, _costs=None):
        with th.no_grad():
            return logits(obs).argmax(dim=1).numpy()

    def fit(x, costs, epochs):
        y = th.as_tensor(soft_targets(costs, float(pre["temperature_g"])), dtype=th.float32)
        xt = th.as_tensor(x, dtype=th.float32)
        for _ in range(epochs):
            perm = th.as_tensor(rng.permutation(len(xt)))
            for b in range(0, len(xt), 512):
                i = perm[b:b + 512]
                loss = -(y[i] * th.log_softmax(logits(xt[i]), dim=1)).sum(dim=1).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
        return float((act(x) == costs.argmin(axis=1)).mean())

    x, y = collect(core, experts, None, int(pre["first_steps"]))
    with th.no_grad():
        ext.mean.copy_(th.as_tensor(x.mean(axis=0), dtype=th.float32))
        ext.std.copy_(th.as_tensor(x.std(axis=0) + 1e-3, dtype=th.float32))
    rounds = []
    for r in range(int(pre["rounds"]) + 1):
        if r:
            xn, yn = collect(core, experts, act, int(pre["round_steps"]))
            x, y = np.concatenate([x, xn]), np.concatenate([y, yn])
        acc = fit(x, y, 20 if r == 0 else 8)
        rounds.append({"round": r, "labels": int(len(x)), "accuracy": acc})
        log(f"pretrain: round {r}: {len(x)} labelled states, the policy picks the DP's "
            f"cheapest control on {100 * acc:.1f} %")
    return {"windows": len(wins), "window_s": int(pre["window_s"]),
            "stride_s": int(pre["stride_s"]), "rounds": rounds,
            "critic_steps": int(pre["critic_steps"]), "wall_s": time.perf_counter() - t0}
