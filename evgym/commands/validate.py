"""``evgym validate``: a BEV model against measured trips, battery energy per trip.

Usage::

    evgym validate --vehicle bmw_i3 --log-format bmw-i3-dataport \\
        --logs ../shared/data/real_logs/bmw_i3 [--out DIR] [--json]

PATHS (``--logs``, repeatable or comma separated) are log files or folders of
logs; with ``--log-format NAME|YAML`` a logger's own export. Every log is
replayed in one batch on its own speed, grade and ambient temperature, with its
logged heater + A/C power where that passes the standstill check, from its
logged initial SOC (:mod:`evgym.discrepancy.validate`), and its battery energy
at the terminals (discharge positive) is compared with the logged voltage x
current.

JSON: ``{"vehicle", "logs": [{"log", "duration_s", "distance_km", "measured_wh",
"simulated_wh", "energy_error", "final_soc_error", "power_rms_w", "held_out",
...}], "summary": {"median_abs_energy_error", "p90_abs_energy_error", "n_logs",
"held_out": {...}, "fit": {...}}}`` (errors as fractions; ``held_out`` and the
split summaries when the vehicle names its ``fit_logs``). ``--out DIR`` writes
``DIR/report.md``, a plot per log of measured and simulated battery power and
cumulative energy, and the energy error against ambient temperature, mean speed
and trip length.
"""

from __future__ import annotations

import json

from evgym.commands import add_model_and_logs_options, json_safe, read_logs_arg


def add_parser(subparsers):
    p = subparsers.add_parser("validate",
                              help="compare a BEV model with measured trips (battery energy)")
    add_model_and_logs_options(p)
    p.add_argument("--out", default=None, metavar="DIR", help="folder for report and plots")
    p.add_argument("--hvac", choices=("log", "model"), default="log",
                   help="climate power: the log's where plausible (default) or the model's")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)
    return p


def _pct(x) -> str:
    return "n/a" if x != x else f"{100 * x:+.1f} %"


def _summary_line(label: str, s: dict) -> str:
    if not s.get("n_logs"):
        return f"{label}: no logs"
    return (f"{label} ({s['n_logs']} logs): median |energy error| "
            f"{100 * s['median_abs_energy_error']:.1f} %, p90 "
            f"{100 * s['p90_abs_energy_error']:.1f} %")


def write_report(val, out, title: str, command: str) -> str:
    """OUT/report.md with per-log plots and the error-against-conditions figure."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out = Path(out)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    rows = [lv.row for lv in val.logs]
    held = any("held_out" in r for r in rows)
    for lv in val.logs:
        r = lv.row
        t = lv.time_s[:-1] / 60.0
        dt = float(np.diff(lv.time_s[:2])[0])
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        a1.plot(t, lv.measured_w / 1000, lw=0.6, label="measured")
        a1.plot(t, lv.simulated_w / 1000, lw=0.6, label="simulated")
        a1.set_ylabel("battery power [kW]")
        a1.legend(loc="upper right")
        a2.plot(t, np.cumsum(lv.measured_w) * dt / 3600, label="measured")
        a2.plot(t, np.cumsum(lv.simulated_w) * dt / 3600, label="simulated")
        a2.set_ylabel("energy [Wh]")
        a2.set_xlabel("time [min]")
        a1.set_title(f"{r['log']}: energy error {_pct(r['energy_error'])}")
        fig.tight_layout()
        fig.savefig(out / "logs" / f"{r['log']}.png", dpi=80)
        plt.close(fig)
    err = np.array([100 * r["energy_error"] for r in rows])
    mask = np.array([bool(r.get("held_out", False)) for r in rows])
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharey=True)
    for ax, key, label in zip(axes, ("mean_ambient_c", "mean_speed_kmh", "distance_km"),
                              ("mean ambient [degC]", "mean speed [km/h]", "trip length [km]"),
                              strict=True):
        x = np.array([r[key] for r in rows])
        if held:
            ax.scatter(x[~mask], err[~mask], label="fit trips", marker="o")
            ax.scatter(x[mask], err[mask], label="held out", marker="s")
        else:
            ax.scatter(x, err)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xlabel(label)
    axes[0].set_ylabel("energy error [%]")
    if held:
        axes[0].legend()
    fig.tight_layout()
    fig.savefig(out / "error_vs_conditions.png", dpi=90)
    plt.close(fig)
    s = val.summary
    lines = [f"# {title}", "", f"Command: `{command}`", "",
             _summary_line("All logs", s)]
    if held:
        lines += ["", _summary_line("Held out (in no fit)", s["held_out"]), "",
                  _summary_line("Fit trips", s["fit"])]
    lines += ["", "Battery energy at the terminals, discharge positive; error = (simulated - "
              "measured) / measured. Climate power: `log` = the logged heater + A/C power, "
              "`model` = the vehicle's HVAC model (the logged signal failed the standstill "
              "check: it exceeds the battery power at standstill).", "",
              "| log | held out | km | min | km/h | degC | measured Wh | simulated Wh | "
              "error | final SOC error | power RMS W | climate |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['log']} | {'yes' if r.get('held_out') else ('no' if held else '-')} | "
            f"{r['distance_km']:.1f} | {r['duration_s'] / 60:.1f} | {r['mean_speed_kmh']:.0f} | "
            f"{r['mean_ambient_c']:.1f} | {r['measured_wh']:.0f} | {r['simulated_wh']:.0f} | "
            f"{_pct(r['energy_error'])} | {_pct(r['final_soc_error'])} | "
            f"{r['power_rms_w']:.0f} | {r['hvac']} ({r['hvac_check']}) |")
    lines += ["", "![error against conditions](error_vs_conditions.png)", ""]
    lines += [f"![{r['log']}](logs/{r['log']}.png)" for r in rows]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def run(args) -> int:

    from evgym.commands.synth_logs import vehicle_mapping
    from evgym.discrepancy.validate import validate_logs
    from evgym.vehicles.loader import vehicle_from_mapping

    mapping, name = vehicle_mapping(args.vehicle, args.config)
    vehicle = vehicle_from_mapping(mapping, source=name)
    paths, logs = read_logs_arg(args.logs, args.log_format)
    val = validate_logs(vehicle, logs, hvac=args.hvac)
    result = val.to_dict()
    if args.out:
        command = " ".join(
            ["evgym validate", f"--vehicle {args.vehicle}" if args.vehicle
             else f"--config {args.config}"]
            + ([f"--log-format {args.log_format}"] if args.log_format else [])
            + [f"--logs {','.join(paths)}", f"--out {args.out}"]
            + ([f"--hvac {args.hvac}"] if args.hvac != "log" else []))
        result["report"] = write_report(val, args.out, f"Validation: {name}", command)
    if args.json:
        print(json.dumps(json_safe(result)))
        return 0
    for r in result["logs"]:
        tag = "" if "held_out" not in r else (" held out" if r["held_out"] else " fit")
        print(f"{r['log']}{tag}: {r['distance_km']:.1f} km, measured {r['measured_wh']:.0f} Wh, "
              f"simulated {r['simulated_wh']:.0f} Wh ({_pct(r['energy_error'])}), "
              f"final SOC {_pct(r['final_soc_error'])}, climate {r['hvac']}")
    s = result["summary"]
    print(_summary_line(f"vehicle {name}, all", s))
    if "held_out" in s:
        print(_summary_line("held out", s["held_out"]))
        print(_summary_line("fit trips", s["fit"]))
    if args.out:
        print(f"report: {result['report']}")
    return 0
