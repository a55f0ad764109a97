"""Train one PPO policy shared by every follower of ``platoon_v0``; compare with IDM.

    nice -n 10 python examples/train_platoon_ppo.py        # <= 8.5 min of training
    python examples/train_platoon_ppo.py --timesteps 1000000 --max-minutes 30

What it does:

1. builds ``--n-envs`` copies of the platoon (followers ``--vehicles``, default
   ``bolt2,bolt``, each with its rule-based powertrain supervisor:
   ``powertrain="rule"``, so the policy picks the acceleration; a 10 s preview of
   the leader's cycle in the observation) driving random 200-600 s segments of the
   training cycles (default UDDS, HWFET, US06) from initial gaps drawn in 3-60 m,
   and turns them into one stable-baselines3 VecEnv with
   :class:`evgym.multiagent.sb3_vec.SharedPolicyVecEnv` (every follower of every
   copy is one slot: parameter sharing, as SuperSuit's
   ``pettingzoo_env_to_vec_env_v1`` would do);
2. trains PPO on it (gamma 0.95, 512 steps x 8 slots per update, rewards
   normalised by ``VecNormalize``; observations are already scaled by the env).
   By default the policy is a residual one: its acceleration output, times
   ``--residual-scale`` (0.5: at most +2 / -3 m/s^2), is added to the IDM
   baseline's (``--no-residual`` to learn from scratch), so that exploration
   starts collision-free. ``--shield`` stops the residual from widening a gap
   beyond 70 m or closing one below the safe gap; ``--gap-cost`` turns on the
   env's potential-based gap shaping term (both off by default: neither made the
   result better in our runs);
3. evaluates the policy (deterministic) and the IDM baseline on a held-out cycle
   (default WLTC class 3b, never seen in training) and prints per-vehicle and
   fleet energy, distance, minimum and maximum gap and collisions;
4. saves the model (``--out``, default ``runs/platoon_ppo.zip``) and a JSON
   sidecar beside it with the env settings and the evaluation, which
   ``evgym platoon --agents runs/platoon_ppo.zip`` reads.

Training stops at ``--timesteps`` agent steps (400 000) or ``--max-minutes`` (8.5)
of wall time, whichever comes first, so on a busy machine a run trains less and
its result differs. The result varies a lot with the settings and the seed
(fleet energy against IDM from -3.7 % to +3.6 % in our runs; the better ones let
gaps pass the 100 m maximum for a while): read it as a starting point, not as a
tuned result.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from evgym.agents.platoon import (
    IDMController,
    IDMParams,
    PolicyController,
    idm_params_dict,
    residual_accel,
    rollout,
    sidecar_path,
)
from evgym.multiagent import platoon_v0


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--vehicles", default="bolt2,bolt",
                   help="followers, front to back (default bolt2,bolt)")
    p.add_argument("--train-cycles", default="udds,hwfet,us06")
    p.add_argument("--eval-cycle", default="wltc3b", help="held-out cycle (default wltc3b)")
    p.add_argument("--timesteps", type=int, default=400_000, help="agent steps (all slots)")
    p.add_argument("--max-minutes", type=float, default=8.5, help="wall-time cap of training")
    p.add_argument("--n-envs", type=int, default=4, help="platoon copies")
    p.add_argument("--no-residual", dest="residual", action="store_false",
                   help="learn the acceleration from scratch instead of on top of IDM")
    p.add_argument("--preview-s", type=float, default=10.0,
                   help="leader-cycle preview in the observation, s (default 10)")
    p.add_argument("--residual-scale", type=float, default=0.5,
                   help="largest residual, as a fraction of the acceleration range")
    p.add_argument("--fleet-weight", type=float, default=0.0,
                   help="weight of the shared fleet-energy reward term")
    p.add_argument("--log-std-init", type=float, default=None,
                   help="initial log std of the Gaussian policy (default -1.1 residual, "
                        "-0.5 from scratch)")
    p.add_argument("--gap-cost", type=float, default=0.0,
                   help="potential-based gap shaping, J per metre of gap change (e.g. 500, "
                        "about a Bolt's energy per metre; default 0: none)")
    p.add_argument("--shield", action="store_true",
                   help="shield the residual: it may not widen a gap beyond 70 m nor close "
                        "one below the safe gap")
    p.add_argument("--gamma", type=float, default=0.95,
                   help="discount (default 0.95: a 20 s horizon, the scale of the "
                        "anticipation that saves energy)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/platoon_ppo.zip")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from evgym.multiagent.sb3_vec import SharedPolicyVecEnv

    torch.set_num_threads(1)
    vehicles = [v.strip() for v in args.vehicles.split(",") if v.strip()]
    env_kwargs = {"vehicles": vehicles, "powertrain": "rule", "preview_s": args.preview_s,
                  "fleet_weight": args.fleet_weight}
    train_kwargs = dict(env_kwargs, cycles=[c.strip() for c in args.train_cycles.split(",")],
                        random_segment=True, min_segment_s=200.0, max_segment_s=600.0,
                        init_gap_m=(3.0, 60.0), gap_cost_j_per_m=args.gap_cost)
    idm = IDMParams()
    action_fn = None
    if args.residual:
        def action_fn(env, infos, actions, _cache={}):  # noqa: B006  (one IDM per env)
            ctrl = _cache.get(id(env))
            if ctrl is None:
                ctrl = _cache[id(env)] = IDMController(env, idm)
            agents = list(actions)
            raw = np.array([actions[a][0] for a in agents])
            a0 = residual_accel(ctrl, infos, agents, raw, args.residual_scale, args.shield)
            return {a: np.array([x], dtype=np.float32) for a, x in zip(agents, a0, strict=True)}

    venv = SharedPolicyVecEnv(lambda: platoon_v0.parallel_env(**train_kwargs),
                              n_envs=args.n_envs, action_fn=action_fn)
    venv = VecNormalize(VecMonitor(venv), norm_obs=False, norm_reward=True, gamma=args.gamma)
    log_std = args.log_std_init if args.log_std_init is not None else (
        -1.1 if args.residual else -0.5)
    model = PPO("MlpPolicy", venv, n_steps=512, batch_size=512, n_epochs=10,
                learning_rate=3e-4, gamma=args.gamma, gae_lambda=0.9, clip_range=0.2,
                policy_kwargs={"net_arch": [64, 64],
                               "log_std_init": log_std},
                seed=args.seed, device="cpu", verbose=0)

    class WallClock(BaseCallback):
        def __init__(self, seconds):
            super().__init__()
            self.seconds = seconds
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            return time.perf_counter() - self.t0 < self.seconds

    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=WallClock(args.max_minutes * 60.0))
    train_s = time.perf_counter() - t0
    print(f"trained {model.num_timesteps} agent steps in {train_s:.0f} s "
          f"({'residual on IDM' if args.residual else 'from scratch'}; vehicles "
          f"{','.join(vehicles)}; train cycles {args.train_cycles})")

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(out))

    eval_kwargs = dict(env_kwargs, cycles=[args.eval_cycle])
    results = {}
    for name in ("idm", "ppo"):
        env = platoon_v0.parallel_env(**eval_kwargs)
        ctrl = (IDMController(env, idm) if name == "idm" else
                PolicyController(env, model, residual=args.residual, idm=idm,
                                 residual_scale=args.residual_scale, shield=args.shield))
        results[name] = rollout(env, ctrl, seed=args.seed)

    print(f"\nheld-out cycle {args.eval_cycle}:")
    print(f"  {'agents':6} {'follower':11} {'vehicle':12} {'kWh':>7} {'km':>7} "
          f"{'kWh/100km':>9} {'min gap m':>9} {'max gap m':>9} {'>max s':>6} {'collided':>8}")
    for name, r in results.items():
        for a, v in r["vehicles"].items():
            print(f"  {name:6} {a:11} {v['vehicle']:12} {v['energy_kwh']:7.3f} "
                  f"{v['distance_km']:7.3f} {v['kwh_per_100km']:9.2f} {v['min_gap_m']:9.2f} "
                  f"{v['max_gap_m']:9.1f} {v['time_above_max_gap_s']:6.0f} "
                  f"{str(v['collided']):>8}")
    idm_e, ppo_e = results["idm"]["fleet_energy_kwh"], results["ppo"]["fleet_energy_kwh"]
    change = (ppo_e - idm_e) / idm_e * 100.0
    for name, r in results.items():
        print(f"  {name:6} fleet {r['fleet_energy_kwh']:.3f} kWh over "
              f"{r['fleet_distance_km']:.3f} km, min gap {r['min_gap_m']:.2f} m, max gap "
              f"{r['max_gap_m']:.1f} m, collisions {r['collisions']}")
    print(f"  PPO vs IDM fleet energy: {change:+.2f} %")

    meta = {"env": env_kwargs, "train_env": train_kwargs,
            "residual": args.residual, "residual_scale": args.residual_scale, "shield": args.shield,
            "idm": idm_params_dict(idm),
            "timesteps": int(model.num_timesteps), "train_seconds": train_s,
            "eval_cycle": args.eval_cycle,
            "eval": {k: {kk: vv for kk, vv in r.items() if kk != "trace"}
                     for k, r in results.items()},
            "fleet_energy_change_pct": change}
    sidecar_path(out).write_text(json.dumps(meta, indent=2))
    print(f"\nmodel: {out}  settings: {sidecar_path(out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
