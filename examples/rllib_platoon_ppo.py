"""Train the platoon's followers with RLlib's multi-agent PPO (one shared policy),
through RLlib's PettingZoo wrapper.

    pip install 'evgym[rllib]'
    python examples/rllib_platoon_ppo.py --iterations 20                 # this machine
    python examples/rllib_platoon_ppo.py --address auto --env-runners 8  # a Ray cluster

The env is ``platoon_v0.parallel_env`` (followers ``bolt2`` and ``bolt``, each
with its rule-based powertrain supervisor: the policy picks the acceleration) on
random 200-600 s segments of UDDS, HWFET and US06, wrapped for RLlib by
``ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv``. Every follower
maps to one policy module, ``shared`` (parameter sharing, as
``examples/train_platoon_ppo.py`` does with stable-baselines3). After training
the greedy policy drives WLTC 3b, a cycle it has not seen, and the script prints
the fleet's battery energy and the smallest gap.

A starting point, not a tuned run: the batch sizes are ASSUMPTIONS sized for a
few CPUs, the other settings RLlib's PPO defaults. The env factory is a module
function so that env runners on other nodes can rebuild it: every node needs
evgym installed (docs/scaling.md).
"""

from __future__ import annotations

import argparse
import json

ENV_NAME = "evgym_platoon_v0"
POLICY = "shared"


def make_env(env_config: dict):
    """The platoon as an RLlib MultiAgentEnv (registered under ENV_NAME)."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from evgym.multiagent.platoon_v0 import parallel_env

    return ParallelPettingZooEnv(parallel_env(**dict(env_config)))


def policy_mapping(agent_id, episode=None, **kwargs) -> str:
    return POLICY


def build_config(args):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    register_env(ENV_NAME, make_env)
    env_config = {"vehicles": list(args.vehicles), "cycles": list(args.cycles),
                  "random_segment": True, "min_segment_s": args.min_segment_s,
                  "max_segment_s": args.max_segment_s}
    return (PPOConfig()
            .environment(ENV_NAME, env_config=env_config)
            .env_runners(num_env_runners=args.env_runners, rollout_fragment_length="auto")
            .multi_agent(policies={POLICY}, policy_mapping_fn=policy_mapping)
            .training(train_batch_size_per_learner=args.batch, minibatch_size=args.minibatch,
                      num_epochs=args.epochs, lr=args.lr, gamma=0.95)
            .rl_module(model_config={"fcnet_hiddens": list(args.hidden)})
            .debugging(seed=args.seed))


def greedy_episode(algo, args, cycle: str) -> dict:
    """One whole cycle of ``cycle`` with the mean action of the shared module."""
    import numpy as np
    import torch

    from evgym.multiagent.platoon_v0 import parallel_env

    module = algo.get_module(POLICY)
    env = parallel_env(vehicles=list(args.vehicles), cycles=[cycle])
    obs, infos = env.reset(seed=0)
    kwh, min_gap, steps = 0.0, float("inf"), 0
    while env.agents:
        actions = {}
        for agent in env.agents:  # those still driving
            o = torch.as_tensor(obs[agent][None], dtype=torch.float32)
            out = module.forward_inference({"obs": o})
            mean = out["action_dist_inputs"][0].detach().numpy()[:1]  # Gaussian: mean first
            actions[agent] = np.clip(mean, -1.0, 1.0).astype(np.float32)
        obs, _, terms, truncs, infos = env.step(actions)
        for info in infos.values():
            kwh += float(info.get("batt_energy_j", 0.0)) / 3.6e6
            min_gap = min(min_gap, float(info.get("gap_m", min_gap)))
        steps += 1
    return {"cycle": cycle, "steps": steps, "fleet_battery_kwh": kwh, "min_gap_m": min_gap}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--env-runners", type=int, default=1, help="RLlib env runner processes")
    p.add_argument("--address", default=None, help="Ray cluster to join (default: start one)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of a Ray started here")
    p.add_argument("--vehicles", nargs="+", default=["bolt2", "bolt"])
    p.add_argument("--cycles", nargs="+", default=["udds", "hwfet", "us06"])
    p.add_argument("--batch", type=int, default=4000)
    p.add_argument("--minibatch", type=int, default=500)
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    p.add_argument("--min-segment-s", type=float, default=200.0)
    p.add_argument("--max-segment-s", type=float, default=600.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-cycle", default="wltc3b", help="cycle of the final greedy episode")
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
        evaluation = greedy_episode(algo, args, args.eval_cycle)
        print(json.dumps(evaluation))
        algo.stop()
    finally:
        if started:
            ray.shutdown()
    return {"history": history, "evaluation": evaluation}


if __name__ == "__main__":
    main()
