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

from evgym.commands import UserError, float_arg, int_arg, progress

ALGOS = ("ppo", "sac", "dqn")


def seed_list(text: str) -> list[int]:
    """``--seeds``: ``0-4`` (inclusive), ``0,2,5`` or both (``0-2,7``); distinct
    non-negative integers, in the order given."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        lo, dash, hi = part.partition("-")
        try:
            values = (list(range(int(lo), int(hi) + 1)) if dash else [int(part)])
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{part!r} is not a seed or a range of seeds (e.g. 0-4 or 0,1,2)") from None
        if dash and int(hi) < int(lo):
            raise argparse.ArgumentTypeError(f"range {part!r} is empty (write LOW-HIGH)")
        for v in values:
            if v in seeds:
                raise argparse.ArgumentTypeError(f"seed {v} is given more than once")
            seeds.append(v)
    return seeds








def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``train`` sub-parser to ``subparsers`` and return it."""
    p = subparsers.add_parser(
        "train", help="train a PPO/SAC/DQN agent (stable-baselines3) on an evgym env",
        description="Train on the native vector env with periodic evaluation on held-out "
                    "cycles, checkpoints and logs; writes the final model (or, with the "
                    "final_model: best key, the best on the evaluation cycles) and a "
                    "report.")
    p.add_argument("--env", metavar="ID",
                   help="env id, e.g. evgym/VoltPHEV-v0, evgym/Bolt2Speed-v0, evgym/BoltBEV-v0")
    p.add_argument("--algo", choices=ALGOS, help="algorithm")
    p.add_argument("--preset", metavar="NAME",
                   help="named preset (env, algorithm, hyperparameters): volt-ppo-route, "
                        "volt-ppo-dp, volt-ppo-mode, bolt2-ppo, bolt2-sac, volt-sac; see "
                        "--list-presets")
    p.add_argument("--config", metavar="YAML",
                   help="hyperparameter file (default: the bundled configs/agents/sb3.yaml)")
    p.add_argument("--steps", type=int_arg(1), metavar="N",
                   help="total env steps (overrides n_timesteps)")
    p.add_argument("--seed", type=int_arg(0), metavar="S",
                   help="random seed (default: preset's, 0)")
    p.add_argument("--seeds", type=seed_list, metavar="LIST",
                   help="train one run per seed (0-4, 0,2,5) as Ray Tune trials, like "
                        "evgym sweep (needs pip install 'evgym[ray]'); runs go to "
                        "OUT/trials/seed<S>_<n>; rerun to resume; then evaluate them "
                        "with --agents 'ppo:OUT/trials/seed*'")
    p.add_argument("--address", metavar="ADDR",
                   help="with --seeds: join the Ray cluster at ADDR instead of starting "
                        "Ray on this machine")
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
    if args.seeds is not None:
        return _run_seeds(args)
    if args.address is not None:
        raise UserError("--address applies to --seeds only (one run trains here)")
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


def _run_seeds(args) -> int:
    """``--seeds``: the runs as the trials of a sweep over ``seed`` (metric: train's
    cost on the evaluation cycles)."""
    from pathlib import Path

    from evgym.agents.sweep import check_spec, run_sweep
    from evgym.agents.train import default_out_dir, resolve_config
    from evgym.commands.sweep import print_summary
    from evgym.distributed import import_ray

    if args.seed is not None:
        raise UserError("give --seed S (one run) or --seeds LIST (several), not both")
    if args.overwrite:
        raise UserError("--overwrite does not apply to --seeds: rerunning into the same "
                        "--out resumes the runs; give a new --out to start over")
    data = {"preset": args.preset, "env": args.env, "algo": args.algo,
            "config": str(Path(args.config).resolve()) if args.config else None,
            "steps": args.steps, "num_envs": args.num_envs, "max_minutes": args.max_minutes,
            "space": {"seed": list(args.seeds)}, "metric": "cost"}
    sweep = check_spec({k: v for k, v in data.items() if v is not None},
                       source="evgym train --seeds")
    import_ray("evgym train --seeds")
    out = args.out
    if out is None:
        cfg = resolve_config(sweep.env_id, sweep.algo, preset=args.preset, config=args.config)
        out = str(default_out_dir(cfg)).rsplit("-s", 1)[0] + "-seeds"
    with contextlib.redirect_stdout(sys.stderr):
        summary = run_sweep(sweep, out, address=args.address, progress=progress,
                            verbose=1 if args.verbose else 0)
    rc = print_summary(summary, args.json)
    if not args.json:
        print(f"evaluate them: evgym evaluate --agents 'dp,{sweep.algo}:{Path(out).resolve()}"
              "/trials/seed*' ...")
    return rc
