"""Train ``VoltPHEV-v0`` with RLlib's PPO, the env made from its Gymnasium id.

    pip install 'evgym[rllib]'
    python examples/rllib_volt_ppo.py --iterations 20                 # this machine
    python examples/rllib_volt_ppo.py --address auto --env-runners 8  # a Ray cluster

RLlib makes the env with ``gymnasium.make("evgym:evgym/VoltPHEV-v0", **env_config)``:
the ``evgym:`` prefix makes every env runner, on every node, import evgym (which
registers the ids) before it makes the env, so nothing evgym-specific is
registered with RLlib. The env is the Volt's ``"mode"`` action (Discrete(5): the
supervisor's modes) on random 200-600 s segments of WLTC 3b, the default reward
(fuel plus the SOC-deviation cost of the env); evaluation afterwards drives the
whole UDDS with the greedy policy and prints fuel and final SOC.

This is a starting point, not a tuned run: PPO's settings below are RLlib's
defaults but for the batch sizes (ASSUMPTION: sized for a few CPUs). The bundled
Volt policies are trained with stable-baselines3 (``evgym train``).
"""

from __future__ import annotations

import argparse
import json

ENV_ID = "evgym:evgym/VoltPHEV-v0"


def build_config(args):
    from ray.rllib.algorithms.ppo import PPOConfig

    env_config = {"action_mode": "mode", "cycles": ["wltc3b"], "random_segment": True,
                  "min_segment_s": args.min_segment_s, "max_segment_s": args.max_segment_s}
    return (PPOConfig()
            .environment(ENV_ID, env_config=env_config)
            .env_runners(num_env_runners=args.env_runners, num_envs_per_env_runner=1,
                         rollout_fragment_length="auto")
            .training(train_batch_size_per_learner=args.batch, minibatch_size=args.minibatch,
                      num_epochs=args.epochs, lr=args.lr, gamma=0.99)
            .rl_module(model_config={"fcnet_hiddens": list(args.hidden)})
            .debugging(seed=args.seed))


def greedy_episode(algo, cycle: str = "udds") -> dict:
    """One whole cycle with the greedy (argmax) action of the trained module."""
    import gymnasium as gym
    import numpy as np
    import torch

    module = algo.get_module()
    env = gym.make(ENV_ID, action_mode="mode", cycles=[cycle])
    obs, info = env.reset(seed=0)
    fuel_g, done, steps = 0.0, False, 0
    while not done:
        out = module.forward_inference({"obs": torch.as_tensor(obs[None], dtype=torch.float32)})
        action = int(np.argmax(out["action_dist_inputs"][0].detach().numpy()))
        obs, _, terminated, truncated, info = env.step(action)
        fuel_g += float(info.get("fuel_g", 0.0))
        steps += 1
        done = terminated or truncated
    return {"cycle": cycle, "steps": steps, "fuel_g": fuel_g, "final_soc": float(info["soc"])}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--env-runners", type=int, default=1, help="RLlib env runner processes")
    p.add_argument("--address", default=None, help="Ray cluster to join (default: start one)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of a Ray started here")
    p.add_argument("--batch", type=int, default=4000)
    p.add_argument("--minibatch", type=int, default=500)
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    p.add_argument("--min-segment-s", type=float, default=200.0)
    p.add_argument("--max-segment-s", type=float, default=600.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-cycle", default="udds", help="cycle of the final greedy episode")
    args = p.parse_args(argv)

    import ray

    started = not ray.is_initialized()
    if started:
        ray.init(address=args.address, num_cpus=None if args.address else args.num_cpus,
                 include_dashboard=False)
    try:
        algo = build_config(args).build_algo()
        history = []
        for i in range(args.iterations):
            result = algo.train()
            ret = result.get("env_runners", {}).get("episode_return_mean")
            history.append({"iteration": i + 1, "episode_return_mean": ret})
            print(f"iteration {i + 1}: episode return mean {ret}", flush=True)
        evaluation = greedy_episode(algo, args.eval_cycle)
        print(json.dumps(evaluation))
        algo.stop()
    finally:
        if started:
            ray.shutdown()
    return {"history": history, "evaluation": evaluation}


if __name__ == "__main__":
    main()
