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
- the same for SAC in the ``"continuous"`` action mode (:func:`pretrain_sac`): the
  actor's deterministic action is fitted to the DP's cheapest control written as a
  continuous action (mode bin centre, engine power), then its critics learn with
  the actor frozen for ``critic_steps``.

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
#: the action mode each algorithm's imitation start needs
PRETRAIN_ACTION_MODES = {"ppo": "control", "sac": "continuous"}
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
    if env_id != "evgym/VoltPHEV-v0" or algo not in PRETRAIN_ACTION_MODES:
        raise ConfigError(f"{where}.pretrain imitates the Volt DP: it is for evgym/VoltPHEV-v0 "
                          f"with --algo ppo or sac, not {env_id} with {algo}")
    need = PRETRAIN_ACTION_MODES[algo]
    if env_kwargs.get("action_mode") != need:
        what = ("the DP's control set, one head" if algo == "ppo"
                else "mode bin and engine power, the DP's controls written as a Box")
        raise ConfigError(f"{where}.pretrain with {algo} needs env_kwargs.action_mode "
                          f"{need!r} ({what}), got {env_kwargs.get('action_mode')!r}")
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
    """The parameters of a policy's actor: a PPO policy's policy net and action head
    (its critic and shared features stay out), or a SAC policy's whole actor."""
    if hasattr(policy, "actor") and hasattr(policy, "critic_target"):  # SAC
        return list(policy.actor.parameters())
    return [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]


class CriticWarmup(BaseCallback):
    """Keep the actor frozen for the first ``steps`` env steps of PPO or SAC, so that
    the critic learns the imitated policy's values before its advantages (PPO) or its
    action gradients (SAC) move the actor (a random critic would first undo the
    imitation)."""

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


def _imitation_core(policy, train_core, env_kwargs: Mapping, pre: Mapping, seed: int,
                    log: Callable[[str], None]):
    """(experts, windows, core): the DP on windows of the training env's cycles, and a
    core in the ``"control"`` action mode that drives whole windows (its step k is the
    DP's), with the training env's other ``env_kwargs``."""
    from evgym.envs.volt_env import build_volt_core

    p = train_core.params
    experts, wins = solve_experts(p, train_core.cycles, int(pre["window_s"]),
                                  int(pre["stride_s"]), log,
                                  float(env_kwargs.get("ambient_c", DEFAULT_AMBIENT_C)))
    n = int(pre["n_envs"])
    kw = {k: v for k, v in env_kwargs.items() if k not in ("min_segment_s", "max_segment_s")}
    kw.update(vehicle=p, action_mode="control", cycles=wins, init_soc=INIT_SOC,
              cold_start=False, random_segment=False)
    core = build_volt_core(n, **kw)
    for i in range(n):
        core.seed(i, seed * 1000 + i)
    core.reset_envs(np.arange(n))
    if core.observe().shape[1] != policy.observation_space.shape[0]:
        raise ConfigError("pretrain: the imitation env's observation differs from the "
                          "training env's")
    return experts, wins, core


def _dagger(core, experts, pre: Mapping, act, fit, standardize, log) -> list[dict]:
    """Round 0 driven by the expert, then ``pre['rounds']`` rounds driven by ``act``;
    ``fit(x, costs, epochs)`` trains on all labels so far and returns the share of
    states where the policy picks the DP's cheapest control; ``standardize(x)`` gets
    round 0's observations first."""
    x, y = collect(core, experts, None, int(pre["first_steps"]))
    standardize(x)
    rounds = []
    for r in range(int(pre["rounds"]) + 1):
        if r:
            xn, yn = collect(core, experts, act, int(pre["round_steps"]))
            x, y = np.concatenate([x, xn]), np.concatenate([y, yn])
        acc = fit(x, y, 20 if r == 0 else 8)
        rounds.append({"round": r, "labels": int(len(x)), "accuracy": acc})
        log(f"pretrain: round {r}: {len(x)} labelled states, the policy picks the DP's "
            f"cheapest control on {100 * acc:.1f} %")
    return rounds


def _set_statistics(extractors, x: np.ndarray) -> None:
    with th.no_grad():
        for ext in extractors:
            ext.mean.copy_(th.as_tensor(x.mean(axis=0), dtype=th.float32))
            ext.std.copy_(th.as_tensor(x.std(axis=0) + 1e-3, dtype=th.float32))


def _report(wins, pre: Mapping, rounds: list[dict], t0: float) -> dict:
    return {"windows": len(wins), "window_s": int(pre["window_s"]),
            "stride_s": int(pre["stride_s"]), "rounds": rounds,
            "critic_steps": int(pre["critic_steps"]), "wall_s": time.perf_counter() - t0}


def pretrain_ppo(model, train_core, env_kwargs: Mapping, pre: Mapping, seed: int,
                 log: Callable[[str], None]) -> dict:
    """DAgger on the DP into ``model.policy`` (a PPO policy over the ``"control"``
    actions with :class:`Standardize` features), on windows of the training env's
    cycles (``train_core.cycles``) and with its other ``env_kwargs``; returns a report."""
    t0 = time.perf_counter()
    policy = model.policy
    experts, wins, core = _imitation_core(policy, train_core, env_kwargs, pre, seed, log)
    ctrl = experts[0].ctrl
    if policy.action_space.n != ctrl.size:
        raise ConfigError(f"pretrain: the policy has {policy.action_space.n} actions, the DP "
                          f"{ctrl.size} controls (n_power_levels must be the DP's)")
    rng = np.random.default_rng(seed)
    opt = th.optim.Adam(actor_parameters(policy), lr=1e-3)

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

    rounds = _dagger(core, experts, pre, act, fit,
                     lambda x: _set_statistics([policy.features_extractor], x), log)
    return _report(wins, pre, rounds, t0)


# =========================================================================== SAC start

#: the largest |target| of a fitted SAC action: tanh reaches +-1 only at infinity
BOX_TARGET_LIMIT = 0.96
#: the SAC actor's exploration after the imitation: std of its Gaussian before the
#: tanh (ASSUMPTION, chosen by us: 0.1 moves the mode out of its bin, 0.4 wide, on
#: about 5 % of the steps taken at a bin's centre, and the engine power by ~4 kW)
SAC_START_STD = 0.1


def control_box_actions(ctrl, index) -> np.ndarray:
    """(N, 2) ``"continuous"`` actions of the DP's controls ``index``: ``a[0]`` the centre
    of the mode's bin, ``a[1]`` the engine power level (-1 at 0 W; -1 for EV modes)."""
    from evgym.vehicles.volt import N_MODES

    index = np.asarray(index, dtype=np.int64)
    mode = np.asarray(ctrl.mode)[index]
    level = np.asarray(ctrl.level)[index]
    a0 = -1.0 + (2.0 * mode + 1.0) / N_MODES
    a1 = -1.0 + 2.0 * level / max(ctrl.n_power_levels - 1, 1)
    return np.stack([a0, np.where(np.asarray(ctrl.engine_on)[index], a1, -1.0)], axis=1)


def box_control_index(ctrl, actions) -> np.ndarray:
    """The DP control nearest each ``"continuous"`` action: the env's mode bin of
    ``a[0]``, and for an extended-range mode the power level nearest ``a[1]``."""
    from evgym.vehicles.volt import LER, N_MODES

    a = np.asarray(actions, dtype=float).reshape(-1, 2)
    mode = np.clip(np.floor((a[:, 0] + 1.0) * 0.5 * N_MODES), 0, N_MODES - 1).astype(np.int64)
    n_lv = ctrl.n_power_levels
    level = np.clip(np.rint((a[:, 1] + 1.0) * 0.5 * (n_lv - 1)), 0, n_lv - 1).astype(np.int64)
    return np.where(mode < LER, mode, LER + (mode - LER) * n_lv + level)


#: width (in action units) of the soft assignment of a continuous action to the DP's
#: controls in :func:`box_regret` (ASSUMPTION, chosen by us: a quarter of the power
#: levels' spacing of 0.2, an eighth of a mode bin)
BOX_ASSIGN_WIDTH = 0.05


def box_regret(a, pos, engine_on, regret):
    """(B,) the regret (g) of continuous actions ``a`` (B, 2): each action is assigned
    softly to the DP's controls at ``pos`` (C, 2; an EV control by ``a[0]`` alone)
    with weights ``softmax(-d^2 / (2 w^2))`` (w = :data:`BOX_ASSIGN_WIDTH`), and pays
    their ``regret`` (B, C; cost minus the cheapest). Unlike a squared error to the
    cheapest control, it never averages two good controls into a costly one between
    them (EV1 or HER into FER)."""
    d2 = (a[:, None, 0] - pos[None, :, 0]) ** 2 \
        + engine_on[None, :] * (a[:, None, 1] - pos[None, :, 1]) ** 2
    w = th.softmax(-d2 / (2.0 * BOX_ASSIGN_WIDTH ** 2), dim=1)
    return (w * regret).sum(dim=1)


def pretrain_sac(model, train_core, env_kwargs: Mapping, pre: Mapping, seed: int,
                 log: Callable[[str], None]) -> dict:
    """DAgger on the DP into the actor of ``model`` (SAC in the ``"continuous"`` action
    mode, :class:`Standardize` features): its deterministic action is fitted to the
    DP's cheapest control as a continuous action (squared error to
    :func:`control_box_actions`, targets within +-:data:`BOX_TARGET_LIMIT`, the power
    only in extended-range modes), plus the DP's regret of the controls it lands near
    (:func:`box_regret`, in units of ``temperature_g``), and it drives the later rounds
    through :func:`box_control_index`. Then its exploration is set to
    :data:`SAC_START_STD`. Returns a report."""
    t0 = time.perf_counter()
    policy = model.policy
    if tuple(policy.action_space.shape) != (2,):
        raise ConfigError(f"pretrain: SAC needs the Volt's 'continuous' action (a Box of 2), "
                          f"got {policy.action_space}")
    experts, wins, core = _imitation_core(policy, train_core, env_kwargs, pre, seed, log)
    ctrl = experts[0].ctrl
    actor = policy.actor
    rng = np.random.default_rng(seed)
    opt = th.optim.Adam(actor_parameters(policy), lr=1e-3)

    def box(obs):
        return actor(th.as_tensor(obs, dtype=th.float32), deterministic=True)

    def act(obs, _costs=None):
        with th.no_grad():
            return box_control_index(ctrl, box(obs).numpy())

    pos = th.as_tensor(np.clip(control_box_actions(ctrl, np.arange(ctrl.size)),
                               -BOX_TARGET_LIMIT, BOX_TARGET_LIMIT), dtype=th.float32)
    er = th.as_tensor(np.asarray(ctrl.engine_on), dtype=th.float32)

    def fit(x, costs, epochs):
        best = costs.argmin(axis=1)
        yt = pos[th.as_tensor(best)]
        wt = th.stack([th.ones(len(best)), er[th.as_tensor(best)]], dim=1)
        regret = th.as_tensor(np.minimum(costs - costs.min(axis=1, keepdims=True), 50.0),
                              dtype=th.float32)
        xt = th.as_tensor(x, dtype=th.float32)
        for _ in range(epochs):
            perm = th.as_tensor(rng.permutation(len(xt)))
            for b in range(0, len(xt), 512):
                i = perm[b:b + 512]
                a = box(xt[i])
                loss = ((wt[i] * (a - yt[i]) ** 2).sum(dim=1).mean()
                        + box_regret(a, pos, er, regret[i]).mean()
                        / float(pre["temperature_g"]))
                opt.zero_grad()
                loss.backward()
                opt.step()
        with th.no_grad():
            chosen = act(x)
        mean_regret = float(np.take_along_axis(regret.numpy(), chosen[:, None], 1).mean())
        log(f"pretrain: the policy's control costs {mean_regret:.3f} g a step more than the "
            "DP's cheapest, on average over the labelled states")
        return float((chosen == best).mean())

    extractors = [policy.actor.features_extractor, policy.critic.features_extractor,
                  policy.critic_target.features_extractor]
    rounds = _dagger(core, experts, pre, act, fit, lambda x: _set_statistics(extractors, x),
                     log)
    with th.no_grad():  # a state-independent, small exploration to start from
        actor.log_std.weight.zero_()
        actor.log_std.bias.fill_(float(np.log(SAC_START_STD)))
    return _report(wins, pre, rounds, t0)
