"""Draw the figures of the README and the docs into docs/img/ (about 30 s on 2 cores).

    python docs/make_figures.py [--out docs/img] [--only NAME ...]

- ``volt_udds.png``: the Volt Gen II on UDDS with the rule-based supervisor, charge
  sustaining from a cold start at 22 degC (what ``evgym simulate --vehicle volt
  --cycle udds --mode cs --cold-start`` runs): speed, mode, engine power, SOC,
  coolant and catalyst temperature on one time axis.
- ``gap_to_dp.png``: every agent's gap to the DP optimum per cycle, read from the
  README's own headline tables (the Volt's J1711 gap and the two-speed Bolt's), so
  the picture cannot disagree with the numbers beside it.
- ``bolt_energy.png``: battery energy per km of the single-speed Bolt (max-regen)
  and the two-speed Bolt (best-gear) on every bundled cycle at 20 degC from SOC 0.9
  (``evgym simulate --vehicle bolt|bolt2 --cycle C``).
- ``i3_winter_heater.png``: the winter heater case of docs/discrepancy.md: the 13
  winter BMW i3 trips read without their climate columns, diagnosed with the i3
  without ``hvac_load``; per trip the battery energy error against ambient
  temperature before and after the fit (held-out trips filled). It runs that
  diagnosis on ../shared/data/real_logs/bmw_i3 (about 1 min on 2 cores), or reads
  its ``--json`` output given as ``--winter-json FILE``.

The figures are small PNGs (about 100 dpi), committed beside this script.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DPI = 100
MPS_TO_KPH = 3.6


def volt_udds(out: Path) -> Path:
    from evgym.cycles import load_cycle
    from evgym.simulate import simulate_volt
    from evgym.vehicles.loader import load_vehicle
    from evgym.vehicles.volt import MODE_NAMES

    cycle = load_cycle("udds")
    sim = simulate_volt(load_vehicle("volt"), cycle, mode="cs", cold_start=True,
                        ambient_c=22.0)
    tr = {k: v[:, 0] for k, v in sim.trace.items()}
    t = cycle.time_s[1:]  # trace rows are steps; a step ends at the next sample
    fig, ax = plt.subplots(5, 1, figsize=(8.0, 7.0), sharex=True,
                           gridspec_kw={"height_ratios": [1.2, 0.8, 1, 1, 1]})
    ax[0].plot(cycle.time_s, cycle.speed_mps * MPS_TO_KPH, color="k", lw=0.8)
    ax[0].set_ylabel("speed\nkm/h")
    ax[1].step(t, tr["mode"], where="pre", color="tab:purple", lw=0.8)
    ax[1].set_yticks(range(len(MODE_NAMES)), MODE_NAMES, fontsize=7)
    ax[1].set_ylabel("mode")
    ax[2].plot(t, tr["engine_power_w"] / 1e3, color="tab:red", lw=0.8)
    ax[2].set_ylabel("engine\nkW")
    ax[3].plot(t, tr["soc"], color="tab:green", lw=0.9)
    ax[3].axhline(sim.params.charge_sustaining.target_soc, color="0.5", ls=":", lw=0.8)
    ax[3].set_ylabel("SOC")
    ax[4].plot(t, tr["coolant_c"], label="coolant", color="tab:blue", lw=0.9)
    ax[4].plot(t, tr["catalyst_c"], label="catalyst", color="tab:orange", lw=0.9)
    ax[4].set_ylabel("degC")
    ax[4].legend(loc="lower right", fontsize=7, frameon=False)
    ax[4].set_xlabel("time [s]")
    s = sim.summary()
    fig.suptitle(f"Volt Gen II, UDDS, rule-based supervisor, CS cold start 22 degC: "
                 f"{s['fuel_g']:.1f} g fuel", fontsize=9)
    for a in ax:
        a.grid(alpha=0.3, lw=0.5)
        a.tick_params(labelsize=7)
        a.yaxis.label.set_size(8)
    fig.tight_layout(h_pad=0.3)
    path = out / "volt_udds.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


GAP = re.compile(r"\(([-+]\d+(?:\.\d+)?) %")


def readme_table(title: str) -> tuple[list[str], dict[str, list[float]]]:
    """(agent columns, {cycle: J1711 gap % per agent}) of the README table after
    the line starting with ``title``; the DP column (no gap) is left out."""
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(title))
    rows = []
    for line in lines[start + 1:]:
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif rows:
            break
    header, body = rows[0], rows[2:]
    agents = header[1:-1]
    gaps = {}
    for r in body:
        found = [GAP.search(c) for c in r[1:-1]]
        bad = [c for c, m in zip(r[1:-1], found, strict=True)
               if m is None and not c.startswith("incomplete")]
        if bad:
            raise ValueError(f"README table {title!r}: row {r[0]!r} has a cell without a gap "
                             f"({bad[0]!r}; a run that did not finish reads 'incomplete ...')")
        # an incomplete run (battery empty before the end) has no gap: no bar
        gaps[r[0]] = [float(m.group(1)) if m else float("nan") for m in found]
    return agents, gaps


def gap_to_dp(out: Path) -> Path:
    tables = [("Volt (SOC-corrected fuel, J1711)", readme_table("**Agents against DP**")),
              ("Two-speed Bolt (battery kWh)", readme_table("Two-speed Bolt, battery kWh"))]
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.4), gridspec_kw={"width_ratios": [5, 3]})
    for ax, (title, (agents, gaps)) in zip(axes, tables, strict=True):
        cycles = list(gaps)
        w = 0.8 / len(agents)
        x = np.arange(len(cycles))
        for j, a in enumerate(agents):
            label = re.sub(r"\s*\(.*\)", "", a) if "PPO" not in a else a.replace(
                ", bundled `ppo`", "").replace(", bundled", "")
            xs = x + (j - (len(agents) - 1) / 2) * w
            ax.bar(xs, [gaps[c][j] for c in cycles], w, label=label)
            for xi, c in zip(xs, cycles, strict=True):
                if np.isnan(gaps[c][j]):  # an incomplete run: say so where its bar would be
                    ax.text(xi, 0.0, "battery empty", rotation=90, ha="center", va="bottom",
                            fontsize=5)
        ax.set_xticks(x, [c.upper() for c in cycles])
        ax.set_ylabel("gap to DP [%]", fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.grid(axis="y", alpha=0.3, lw=0.5)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6, frameon=False)
    fig.tight_layout()
    path = out / "gap_to_dp.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def bolt_energy(out: Path) -> Path:
    from evgym.cycles import load_cycle
    from evgym.simulate import simulate
    from evgym.vehicles.loader import load_vehicle

    names = ["udds", "hwfet", "us06", "wltc3b"]
    vehicles = [("bolt", "single speed, max-regen"), ("bolt2", "two-speed, best-gear")]
    whpk = {v: [simulate(load_vehicle(v), load_cycle(c), init_soc=0.9).summary()["wh_per_km"]
                for c in names] for v, _ in vehicles}
    fig, ax = plt.subplots(figsize=(6.0, 3.0))
    x = np.arange(len(names))
    for j, (v, label) in enumerate(vehicles):
        bars = ax.bar(x + (j - 0.5) * 0.38, whpk[v], 0.38, label=f"{v} ({label})")
        ax.bar_label(bars, fmt="%.1f", fontsize=6)
    ax.set_xticks(x, [c.upper() for c in names])
    ax.set_ylabel("battery Wh/km", fontsize=8)
    ax.set_title("Bolt EV at 20 degC from SOC 0.9: one speed against two", fontsize=9)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, frameon=False, loc="upper left")
    ax.grid(axis="y", alpha=0.3, lw=0.5)
    fig.tight_layout()
    path = out / "bolt_energy.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


I3_LOGS = ROOT.parent / "shared" / "data" / "real_logs" / "bmw_i3"
# the trips of no fit (bmw_i3.yaml fit_logs: the odd-numbered ones are the fit set)
I3_WINTER_HELD_OUT = "TripB02,TripB06,TripB16,TripB18,TripB20,TripB22"
WINTER_JSON: Path | None = None


def _winter_diagnosis() -> dict:
    """``evgym diagnose --vehicle bmw_i3 --without hvac_load --log-format
    bmw-i3-dataport-no-climate --logs <winter trips> --holdout <held out> --json``."""
    import json

    if WINTER_JSON is not None:
        return json.loads(WINTER_JSON.read_text(encoding="utf-8"))
    from evgym.commands.synth_logs import vehicle_mapping
    from evgym.discrepancy.diagnose import diagnose
    from evgym.discrepancy.effects import remove_effects
    from evgym.discrepancy.log_formats import load_foreign_logs
    from evgym.vehicles.loader import vehicle_from_mapping

    mapping, _ = vehicle_mapping("bmw_i3", None)
    mapping = remove_effects(mapping, vehicle_from_mapping(mapping), ["hvac_load"])
    logs = load_foreign_logs(sorted(I3_LOGS.glob("TripB*.csv")), "bmw-i3-dataport-no-climate")
    return diagnose(mapping, logs, holdout=I3_WINTER_HELD_OUT).to_dict()


def i3_winter_heater(out: Path) -> Path:
    d = _winter_diagnosis()
    logs = d["logs"]
    amb = np.array([x["ambient_c"] for x in logs])
    before = np.array([100 * x["energy_error_before"]["energy"] for x in logs])
    after = np.array([100 * x["energy_error_after"]["energy"] for x in logs])
    held = np.array([bool(x["held_out"]) for x in logs])
    first = d["effects"][0] if d["selected"] else None
    fig, ax = plt.subplots(figsize=(6.0, 3.2))
    for err, color, label in ((before, "tab:red", "i3 without hvac_load"),
                              (after, "tab:blue", "after the diagnosis")):
        ax.scatter(amb[~held], err[~held], s=22, facecolors="none", edgecolors=color, lw=1.0)
        ax.scatter(amb[held], err[held], s=22, color=color, label=label)
    for a, b0, b1 in zip(amb, before, after, strict=True):
        ax.plot([a, a], [b0, b1], color="0.75", lw=0.6, zorder=0)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("trip mean ambient temperature [°C]", fontsize=8)
    ax.set_ylabel("battery energy error [%]", fontsize=8)
    named = ", ".join(d["selected"]) or "nothing"
    sub = (f"first: hvac_load, {first['params']['heater_w_per_c']:.0f} W/K steady + "
           f"{first['params'].get('warmup_j_per_k', 0.0) / 1000:.0f} kJ/K warm-up"
           if first and first["name"] == "hvac_load" else f"named: {named}")
    ax.set_title("BMW i3, 13 winter trips without climate columns: "
                 f"held-out gap {100 * d['gap_before']:.1f} % -> {100 * d['gap_after']:.1f} %"
                 f"\n{sub} (filled: held out; open: fit)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, frameon=False, loc="lower right")
    ax.grid(alpha=0.3, lw=0.5)
    fig.tight_layout()
    path = out / "i3_winter_heater.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


FIGURES = {"volt_udds": volt_udds, "gap_to_dp": gap_to_dp, "bolt_energy": bolt_energy,
           "i3_winter_heater": i3_winter_heater}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    ap.add_argument("--only", nargs="+", choices=list(FIGURES), default=list(FIGURES))
    ap.add_argument("--winter-json", type=Path, default=None,
                    help="i3_winter_heater: read this diagnose --json output instead of "
                         "running the diagnosis")
    args = ap.parse_args(argv)
    global WINTER_JSON
    WINTER_JSON = args.winter_json
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.only:
        path = FIGURES[name](args.out)
        print(f"{path} ({path.stat().st_size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
