"""Imitating the Volt DP (DAgger): does the optimum's decision rule transfer?

Issue 4 asks for a policy within 3 % of DP on UDDS, HWFET and US06 that never saw
them. PPO with the mode action falls far short (README), and A-ECMS restricted to
that action too (``volt_mode_ceiling.py``). This script asks the question from the
other side: learn the DP's own decisions, in the env's ``"mode+power"`` action and
from the env's observation, on the training cycle, and see what is left on the
held-out ones.

1. The DP (``evgym.agents.dp.dp_volt_cs``, default grid, costate terminal) on windows of
   WLTC 3b (``--window`` s every ``--stride`` s), each charge sustaining from 0.17:
   the labels are the optimum of a CS trip of that length, not of one long trip
   whose end lies far ahead.
2. DAgger: episodes on those windows (32 envs, initial SOC 0.151-0.195, warm
   engine, 22 degC); at every step the expert (``evgym.agents.dp.VoltDPPolicy``) prices
   each of the DP's 35 controls from the state the env is in: stage cost through
   the physics + the DP's cost-to-go. Round 0 drives with the expert, later
   rounds with the learned policy, so the labels cover the states the policy
   itself reaches. The last 60 s of a window are not labelled (the DP knows its
   trip ends there).
3. A 2 x 128 tanh MLP over the 35 controls, trained on everything collected by
   cross-entropy to soft targets exp(-(cost - min cost) / T), T = ``--temperature-g``
   (0.2 g: about a cranking or a transient penalty). Cost-sensitive: a near-tie
   costs little to get wrong, a costly mistake (an engine start missed near the
   SOC floor) a lot. With hard argmax labels instead (two heads, mode and level;
   episodes from SOC 0.155, 5 rounds) the policy emptied the battery on UDDS in
   all 5 evaluations and on WLTC itself in 3. After each round the policy drives
   UDDS, HWFET and US06 whole (SOC 0.17, warm), deterministic (the argmax
   control).

Reported per round: SAE J1711 SOC-corrected fuel, its gap to the DP and the final
SOC on each cycle; "EMPTY at k s" where the policy ran the battery down to soc_min
at second k, where the env ends the episode (the rest of the trip's fuel is then
missing, so no number is given). Also the policy on the whole WLTC 3b, which its
windows cover (a fit check, not held out).

Measured figures (2-core machine, torch 1 thread, defaults, seed 0; 9 min 7 s with
--regret, another job on the other core) are in the README's Volt PPO paragraph.
Needs torch (the ``rl`` extra).

With ``--regret``, after the last round each evaluation cycle is driven once more
and every state the policy reaches is priced by that cycle's own DP
(``VoltDPPolicy``, a diagnosis only: the policy never sees these cycles): per 200 s,
the one-step regret of the policy's control and how often each runs the engine.

Usage: python benchmarks/volt_dp_imitation.py [--rounds 8] [--window 600] [--stride 150]
       [--temperature-g 0.2] [--seed 0] [--regret]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from evgym.agents.dp import BIG_G, VoltDPPolicy, dp_volt_cs
from evgym.agents.imitation import (
    INIT_SOC,
    UNLABELLED_TAIL_STEPS,
    collect,
    soft_targets,
    solve_experts,
)
from evgym.cycles import load_cycle
from evgym.envs.volt_env import build_volt_core
from evgym.simulate import soc_corrected_fuel_g
from evgym.vehicles.loader import load_vehicle

N_ENVS = 32
EVAL_CYCLES = ("udds", "hwfet", "us06")


class Net:
    """Observation -> logits over the DP's controls; inputs standardised with the
    statistics of the first round's data."""

    def __init__(self, n_obs: int, ctrl, temperature_g: float, seed: int):
        import torch as th

        th.manual_seed(seed)
        self.th = th
        self.ctrl = ctrl
        self.temperature_g = temperature_g
        self.net = th.nn.Sequential(th.nn.Linear(n_obs, 128), th.nn.Tanh(),
                                    th.nn.Linear(128, 128), th.nn.Tanh(),
                                    th.nn.Linear(128, ctrl.size))
        self.opt = th.optim.Adam(self.net.parameters(), lr=1e-3)
        self.mu = self.sd = None

    def _x(self, obs):
        return self.th.as_tensor((obs - self.mu) / self.sd, dtype=self.th.float32)

    def fit(self, x, costs, epochs: int, rng: np.random.Generator) -> float:
        """Train on observations ``x`` and control costs (N, C); returns the share of
        ``x`` where the policy picks the cheapest control."""
        th = self.th
        if self.mu is None:
            self.mu, self.sd = x.mean(axis=0), x.std(axis=0) + 1e-3
        target = soft_targets(costs, self.temperature_g)
        xt, yt = self._x(x), th.as_tensor(target, dtype=th.float32)
        for _ in range(epochs):
            perm = th.as_tensor(rng.permutation(len(xt)))
            for b in range(0, len(xt), 512):
                i = perm[b:b + 512]
                loss = -(yt[i] * th.log_softmax(self.net(xt[i]), dim=1)).sum(dim=1).mean()
                self.opt.zero_grad()
                loss.backward()
                self.opt.step()
        return float((self.control(x) == costs.argmin(axis=1)).mean())

    def control(self, obs) -> np.ndarray:
        with self.th.no_grad():
            return self.net(self._x(obs)).argmax(dim=1).numpy()

    def act(self, obs) -> np.ndarray:
        """The env's "mode+power" actions of the argmax control."""
        return self.ctrl.mode_power_actions(self.control(obs))


def drive(net, cycle, expert=None):
    """(fuel g, final SOC, second the battery hit soc_min or None, trace) on a whole
    cycle. With ``expert`` (the cycle's own :class:`VoltDPPolicy`) the trace holds per
    step: second, the policy's control, the expert's, and the regret (g) of the
    policy's control under the expert's prices (NaN where the expert finds the
    policy's control infeasible: demand unmet or SOC at the floor); else None."""
    core = build_volt_core(1, action_mode="mode+power", cycles=[cycle], init_soc=0.17,
                           cold_start=False, ambient_c=22.0)
    core.seed(0, 0)
    core.reset_envs([0])
    fuel = 0.0
    trace = [] if expert is not None else None
    while True:
        obs = core.observe()
        if expert is not None:
            costs = expert.control_costs(core.state, core.demand_at(), int(core.k[0]))[0]
            mine = int(net.control(obs)[0])
            regret = float(costs[mine] - costs.min())
            trace.append((int(core.k[0]), mine, int(costs.argmin()),
                          regret if regret < 0.5 * BIG_G else np.nan))
        _, term, trunc, _, info = core.step(net.act(obs))
        fuel += float(info["fuel_g"][0])
        if term[0] or trunc[0]:
            return (fuel, float(core.state.battery.soc[0]),
                    int(core.k[0]) if term[0] else None, trace)


def print_regret(name: str, trace, seg_s: int = 200) -> None:
    """Where on ``name`` the policy departs from that cycle's own DP, per segment."""
    t = np.array(trace)
    bad = np.isnan(t[:, 3])
    print(f"{name}: one-step regret under its own DP's prices {np.nansum(t[:, 3]):.1f} g, "
          f"{int(bad.sum())} infeasible choices (not in the sum)")
    print(f"{'seconds':>11} {'regret g':>8} {'engine on: policy':>17} {'DP':>5} {'differ':>6}")
    for a in range(0, int(t[-1, 0]) + 1, seg_s):
        m = (t[:, 0] >= a) & (t[:, 0] < a + seg_s)
        if m.any():
            print(f"{a:>5}-{a + seg_s:<5} {np.nansum(t[m, 3]):>8.1f} "
                  f"{np.mean(t[m, 1] >= 2):>17.2f} {np.mean(t[m, 2] >= 2):>5.2f} "
                  f"{np.mean(t[m, 1] != t[m, 2]):>6.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=8, help="DAgger rounds after round 0")
    ap.add_argument("--window", type=int, default=600, help="DP window length (s)")
    ap.add_argument("--stride", type=int, default=150, help="DP window spacing (s)")
    ap.add_argument("--temperature-g", type=float, default=0.2,
                    help="soft-target temperature (g of fuel)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--regret", action="store_true",
                    help="after the last round, show per 200 s where the policy departs "
                         "from each evaluation cycle's own DP (its prices, its choice)")
    args = ap.parse_args()
    wltc = load_cycle("wltc3b")
    longest = int(wltc.time_s[-1] - wltc.time_s[0]) - 1
    if not UNLABELLED_TAIL_STEPS < args.window <= longest:
        ap.error(f"--window must lie in ({UNLABELLED_TAIL_STEPS}, {longest}] s, got "
                 f"{args.window}")
    if args.stride < 1 or args.rounds < 0 or not args.temperature_g > 0.0:
        ap.error("--stride must be >= 1, --rounds >= 0 and --temperature-g > 0")
    import torch

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    p = load_vehicle("volt")
    experts, wins = solve_experts(p, [wltc], args.window, args.stride)
    ref_dp = {name: dp_volt_cs(p, load_cycle(name), keep_tables=args.regret)
              for name in (*EVAL_CYCLES, "wltc3b")}
    refs = {name: r.soc_corrected_fuel_g for name, r in ref_dp.items()}
    print(f"DP on {len(wins)} WLTC 3b windows of {args.window} s and on the evaluation "
          f"cycles: {time.perf_counter() - t0:.0f} s")
    print("DP SOC-corrected fuel: " + ", ".join(f"{k} {v:.1f} g" for k, v in refs.items()))

    core = build_volt_core(N_ENVS, action_mode="mode+power", cycles=wins, init_soc=INIT_SOC,
                           cold_start=False, ambient_c=22.0)
    for i in range(N_ENVS):
        core.seed(i, args.seed * 1000 + i)
    core.reset_envs(np.arange(N_ENVS))
    rng = np.random.default_rng(args.seed)
    x, y = collect(core, experts, None, 1500)

    def act(obs, _costs):
        return net.act(obs)

    net = Net(x.shape[1], experts[0].ctrl, args.temperature_g, args.seed)
    header = " | ".join(f"{c:>24}" for c in (*EVAL_CYCLES, "wltc3b (fit)"))
    print(f"{'round':>5} {'labels':>7} {'acc':>5} | {header}")
    for r in range(args.rounds + 1):
        if r:
            xn, yn = collect(core, experts, act, 1000)
            x, y = np.concatenate([x, xn]), np.concatenate([y, yn])
        acc = net.fit(x, y, 20 if r == 0 else 8, rng)
        cells = []
        for name in (*EVAL_CYCLES, "wltc3b"):
            fuel, soc, empty, _ = drive(net, load_cycle(name))
            sc = soc_corrected_fuel_g(fuel, 0.17, soc, p.battery.nominal_energy_wh,
                                      p.engine.fuel_lhv_j_per_kg)
            cells.append(f"EMPTY at {empty} s" if empty is not None else
                         f"{sc:.1f} g {100 * (sc / refs[name] - 1):+.1f} % {soc:.3f}")
        print(f"{r:>5} {len(x):>7} {acc:>5.3f} | " + " | ".join(f"{c:>24}" for c in cells),
              flush=True)
    if args.regret:
        for name in EVAL_CYCLES:
            *_, trace = drive(net, load_cycle(name), VoltDPPolicy(p, ref_dp[name]))
            print_regret(name, trace)
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
