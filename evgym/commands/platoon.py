"""``evgym platoon``: drive a connected-vehicle platoon over a cycle.

Usage::

    evgym platoon --vehicles volt,bolt2,bolt --cycle udds --agents idm [--json] [--plot FILE]
    evgym platoon --cycle wltc3b --agents runs/platoon_ppo.zip

The leader drives the cycle exactly; the followers (front to back) are driven by
``--agents``: ``idm`` (IDM car following with each vehicle's rule-based powertrain
supervisor) or the path of a policy trained by ``examples/train_platoon_ppo.py``
(its JSON sidecar gives the env settings it was trained with; ``--vehicles``
defaults to the platoon it was trained on). Reports per-vehicle energy (fuel at
its lower heating value + battery terminal energy, kWh), fuel, distance, minimum
and maximum gap, time below the safe gap, collisions, and the fleet totals.

JSON keys: ``cycle``, ``agents``, ``drafting``, ``vehicles`` (per follower:
``vehicle``, ``energy_kwh``, ``fuel_kwh``, ``fuel_g``, ``battery_kwh``,
``energy_soc_corrected_kwh``, ``distance_km``, ``kwh_per_100km``, ``min_gap_m``,
``max_gap_m``, ``final_gap_m``, ``time_below_safe_gap_s``, ``time_above_max_gap_s``,
``collided``,
``unmet_kwh``, ``mean_drag_ratio``, ``reward``), ``fleet_energy_kwh``,
``fleet_energy_soc_corrected_kwh``, ``fleet_distance_km``, ``min_gap_m``,
``max_gap_m``, ``collisions``, ``steps``.
"""

from __future__ import annotations

import json
import sys

from evgym.commands import agent_spec_errors, ambient_arg, int_arg, json_safe
from evgym.errors import EvgymUserError

DEFAULT_VEHICLES = "volt,bolt2,bolt"


def add_parser(subparsers):
    p = subparsers.add_parser(
        "platoon", help="drive a connected-vehicle platoon (IDM or a trained policy)")
    p.add_argument("--vehicles", metavar="V1,V2,...", default=None,
                   help="followers front to back: volt, bolt, bolt2 or YAML paths "
                        f"(default {DEFAULT_VEHICLES}; a trained policy's own platoon)")
    p.add_argument("--cycle", default="udds", metavar="NAME|CSV",
                   help="bundled cycle (udds, hwfet, us06, wltc3b) or a CSV (default udds)")
    p.add_argument("--agents", default="idm", metavar="idm|PATH",
                   help="idm, or a trained platoon policy (.zip) (default idm)")
    p.add_argument("--ambient-c", type=ambient_arg(), default=None, metavar="T",
                   help="ambient temperature in degC (default: the cycle's, else 20)")
    p.add_argument("--no-drafting", dest="drafting", action="store_false",
                   help="followers' aero drag as if alone on the road")
    p.add_argument("--seed", type=int_arg(0), default=0, help="episode seed (default 0)")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="write a PNG of speeds and gaps")
    p.set_defaults(func=run)
    return p


def _vehicles(text: str) -> list[str]:
    names = [v.strip() for v in text.split(",") if v.strip()]
    if not names:
        raise EvgymUserError(f"--vehicles must name at least one follower, got {text!r}")
    return names


def run(args) -> int:
    from evgym.agents.platoon import env_kwargs_of, make_platoon_controller, rollout
    from evgym.multiagent import platoon_v0

    kwargs = {}
    if args.agents.strip().lower() != "idm":
        with agent_spec_errors("--agents"):
            kwargs = env_kwargs_of(args.agents)
    if args.vehicles is not None:
        kwargs["vehicles"] = _vehicles(args.vehicles)
    elif "vehicles" not in kwargs:
        kwargs["vehicles"] = _vehicles(DEFAULT_VEHICLES)
    kwargs.update(cycles=[args.cycle], ambient_c=args.ambient_c, drafting=args.drafting)
    if args.agents.strip().lower() == "idm":
        kwargs["powertrain"] = "rule"
    env = platoon_v0.parallel_env(**kwargs)
    with agent_spec_errors("--agents"):
        controller = make_platoon_controller(args.agents, env)
    report = rollout(env, controller, seed=args.seed, record=bool(args.plot))
    trace = report.pop("trace", None)
    report["agents"] = args.agents
    report["drafting"] = bool(args.drafting)
    if args.plot:
        _plot(trace, report, env, args.plot)
    if args.json:
        print(json.dumps(json_safe(report)))
        return 0
    _print_report(report)
    if args.plot:
        print(f"plot: {args.plot}")
    return 0




def _print_report(r: dict) -> None:
    out = sys.stdout
    print(f"platoon on {r['cycle']}, agents {r['agents']}, drafting "
          f"{'on' if r['drafting'] else 'off'}", file=out)
    head = (f"  {'follower':11} {'vehicle':12} {'energy kWh':>10} {'fuel g':>7} "
            f"{'batt kWh':>8} {'km':>7} {'kWh/100km':>9} {'min gap m':>9} {'max gap m':>9} "
            f"{'<safe s':>7} {'>max s':>6} {'collided':>8}")
    print(head, file=out)
    for a, v in r["vehicles"].items():
        per100 = v["kwh_per_100km"]
        print(f"  {a:11} {v['vehicle']:12} {v['energy_kwh']:10.3f} {v['fuel_g']:7.1f} "
              f"{v['battery_kwh']:8.3f} {v['distance_km']:7.3f} "
              f"{per100 if per100 is not None else float('nan'):9.2f} {v['min_gap_m']:9.2f} "
              f"{v['max_gap_m']:9.1f} {v['time_below_safe_gap_s']:7.0f} "
              f"{v['time_above_max_gap_s']:6.0f} "
              f"{str(v['collided']):>8}", file=out)
    print(f"  fleet: {r['fleet_energy_kwh']:.3f} kWh (SOC-corrected "
          f"{r['fleet_energy_soc_corrected_kwh']:.3f}) over {r['fleet_distance_km']:.3f} km; "
          f"min gap {r['min_gap_m']:.2f} m; collisions {r['collisions']}", file=out)


def _plot(trace: dict, report: dict, env, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    t = np.asarray(trace["time_s"])
    fig, (ax_v, ax_g) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax_v.plot(t, np.asarray(trace["leader_speed_mps"]) * 3.6, color="0.3", lw=1.5,
              label="leader (cycle)")
    for a, v in report["vehicles"].items():
        label = f"{a} ({v['vehicle']})"
        ax_v.plot(t, np.asarray(trace[f"{a}_speed_mps"]) * 3.6, lw=1, label=label)
        gap = np.asarray(trace[f"{a}_gap_m"], dtype=float)
        ax_g.plot(t, gap, lw=1, label=label)
    ax_g.axhline(env.max_gap_m, color="C3", ls="--", lw=0.8, label="max gap")
    ax_v.set_ylabel("speed (km/h)")
    ax_g.set_ylabel("gap (m)")
    ax_g.set_xlabel("time (s)")
    ax_v.legend(fontsize=7, loc="upper right")
    ax_g.legend(fontsize=7, loc="upper right")
    ax_v.set_title(f"platoon on {report['cycle']} ({report['agents']}): fleet "
                   f"{report['fleet_energy_kwh']:.3f} kWh, min gap {report['min_gap_m']:.2f} m, "
                   f"collisions {report['collisions']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
