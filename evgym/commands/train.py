"""``evgym train``: train a stable-baselines3 agent (PPO, SAC, DQN) on an evgym env.

Usage::

    evgym train --preset volt-ppo-route [--out DIR]
    evgym train --preset volt-ppo-dp [--out DIR]
    evgym train --preset volt-ppo-mode [--out DIR]
    evgym train --preset bolt2-ppo --out agents/pretrained/bolt2-ppo --overwrite
    evgym train --env evgym/VoltPHEV-v0 --algo {ppo,sac,dqn} [--config configs/agents/X.yaml]
                [--steps N] [--seed S] [--num-envs N] [--max-minutes M] [--out DIR] [--json]
    evgym train --list-presets

Hyperparameters come from ``configs/agents/sb3.yaml`` (or ``--config``): one
section per env id and algorithm, RL Zoo style (see
:func:`evgym.agents.training.config.load_config`); ``--steps``, ``--seed``,
``--num-envs`` and ``--max-minutes`` override them.
Training runs on WLTC 3b (random segments) and is evaluated on whole UDDS,
HWFET and US06 unless the config says otherwise; the output folder holds the
final ``model.zip``, ``best_model.zip``, checkpoints, logs and
``report.json``/``report.md``, which name the cycles used for each. A trained
folder plugs into the harness as ``--agents ppo:DIR``.

Progress goes to stderr; with ``--json`` stdout is exactly the report as one
JSON object. Bad input (unknown env, preset, algorithm or config key; an
algorithm that cannot act in the env's action space) prints ``evgym: error:
...`` and returns 2. Importing this module is cheap: SB3 and torch are imported
by :func:`run`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys

from evgym.commands import float_arg, int_arg

ALGOS = ("ppo", "sac", "dqn")








def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``train`` sub-parser to ``subparsers`` and return it."""
    p = subparsers.add_parser(
        "train", help="train a PPO/SAC/DQN agent (stable-baselines3) on an evgym env",
        description="Train on the native vector env with periodic evaluation on held-out "
                    "cycles, checkpoints and logs; writes the final model and a report.")
    p.add_argument("--env", metavar="ID",
                   help="env id, e.g. evgym/VoltPHEV-v0, evgym/Bolt2Speed-v0, evgym/BoltBEV-v0")
    p.add_argument("--algo", choices=ALGOS, help="algorithm")
    p.add_argument("--preset", metavar="NAME",
                   help="named preset (env, algorithm, hyperparameters): volt-ppo-route, "
                        "volt-ppo-dp, volt-ppo-mode, bolt2-ppo; see --list-presets")
    p.add_argument("--config", metavar="YAML",
                   help="hyperparameter file (default: the bundled configs/agents/sb3.yaml)")
    p.add_argument("--steps", type=int_arg(1), metavar="N",
                   help="total env steps (overrides n_timesteps)")
    p.add_argument("--seed", type=int_arg(0), metavar="S",
                   help="random seed (default: preset's, 0)")
    p.add_argument("--num-envs", type=int_arg(1), metavar="N",
                   help="envs in the native vector env (overrides n_envs)")
    p.add_argument("--max-minutes", metavar="M",
                   type=float_arg(0.0, None, "a number of minutes", open_lo=True),
                   help="stop after M minutes of training, then save and report")
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default runs/<preset or env-algo>-s<seed>)")
    p.add_argument("--overwrite", action="store_true",
                   help="train into an --out folder that already holds a run: the earlier "
                        "run's files (model, normalizer, best model, checkpoints, logs, "
                        "report, config) are removed first, other files are kept")
    p.add_argument("--verbose", action="store_true", help="print SB3's training tables")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.add_argument("--list-presets", action="store_true", help="list the presets and exit")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from evgym.agents import train as tr

    if args.list_presets:
        presets = tr.presets(args.config) if args.config else tr.presets()
        if args.json:
            sys.stdout.write(json.dumps({"presets": {
                name: {"env": p["env"], "algo": p["algo"],
                       "description": p.get("description", "")}
                for name, p in presets.items()}}, indent=2) + "\n")
        else:
            for name, p in presets.items():
                print(f"{name}: {p['algo']} on {p['env']}")
                if p.get("description"):
                    print(f"    {p['description']}")
        return 0
    cfg = tr.resolve_config(args.env, args.algo, preset=args.preset, config=args.config,
                            steps=args.steps, seed=args.seed, num_envs=args.num_envs,
                            max_minutes=args.max_minutes)
    # SB3's progress bar (tqdm.rich) and its verbose log print to stdout; they are
    # progress, so they go to stderr and stdout stays the command's result
    with contextlib.redirect_stdout(sys.stderr):
        report = tr.train(cfg, args.out, progress=True, verbose=1 if args.verbose else 0,
                          overwrite=args.overwrite)
    if args.json:
        sys.stdout.write(json.dumps(report, indent=2) + "\n")
    else:
        out = args.out or str(tr.default_out_dir(cfg))
        print(f"model: {out}/{tr.MODEL_FILE}")
        print(f"report: {out}/report.md")
        for cycle, row in report["final_evaluation"].items():
            empty = (f" (BATTERY EMPTY at step {row['steps']}: only part of the cycle was "
                     "driven)" if row.get("terminated") else "")
            if "soc_corrected_fuel_g" in row:
                print(f"  {cycle}: fuel {row['fuel_g']:.1f} g, SOC-corrected "
                      f"{row['soc_corrected_fuel_g']:.1f} g, final SOC {row['final_soc']:.4f}"
                      + empty)
            else:
                wh = row.get("wh_per_km")
                print(f"  {cycle}: {row['battery_kwh']:.3f} kWh"
                      + (f", {wh:.1f} Wh/km" if wh is not None else "")
                      + f", final SOC {row['final_soc']:.4f}" + empty)
    return 0
