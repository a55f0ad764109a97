"""The two-speed Bolt's first-gear ratio, by the paper's method and by the simulator.

    python benchmarks/bolt2_ratio_sweep.py [--json] [--plot PATH] [--quick]

bolt_bev_model_validated ("Model Predicted Benefits of a Two-Speed Gearbox")
evaluates gear-ratio pairs with its backward model: the machine efficiency map
is read at the wheel torque and vehicle speed of each second of UDDS and HWFET
for each gear, the vehicle "always operated in the most efficient gear", and
the 55 % UDDS / 45 % HWFET weighted combined machine + inverter efficiency is
plotted against the first-gear ratio (its Figure 19; first gears >= 7.05,
second gears <= 7.05; best pair 11.16 / 6.46). Its per-cycle figures are
withheld. This script does four things with evgym's own loss models:

1. ``sweep``: the paper's method. The wheel-side mechanical power of every
   second (traction, and the regenerated share of braking) comes from the
   single-speed simulation; for each ratio the machine speed and torque follow,
   the machine loss (:func:`evgym.physics.machine.machine_loss_w`) and inverter
   loss (:func:`evgym.physics.inverter.inverter_loss_w`, 350 V DC as the paper
   assumes) are read, the lower-loss gear is taken each second, and the
   combined efficiency is the paper's eq. (25) extended to the inverter:
   net mechanical energy / (net mechanical energy + machine + inverter loss).
   No gearbox loss, mass or shift cost enters: Figure 19 is a machine +
   inverter efficiency.
2. ``split``: ``evgym simulate``'s energy breakdown per cycle (UDDS, HWFET,
   US06, WLTC 3b) for the single-speed Bolt (max-regen) and the two-speed
   Bolt (best-gear).
3. ``ablation``: the EPA two-cycle range of the two-speed Bolt with one
   modelling choice switched at a time: the +1 % gearbox loss, the +15 kg,
   the shift schedule (best-gear's 50 W hysteresis; the paper's per-second
   most-efficient gear, which ignores the rotor's synchronisation energy),
   and the machine loss map's part-load shape (speed-dependent iron/windage
   losses scaled, see ``PART_LOAD``).
4. ``where``: where on UDDS the first gear gains and loses, split by the
   machine's loss terms (copper, iron, windage + constant) and the inverter.

Nothing is tuned: every variant is a stated change, and the bundled vehicles
stay as they are. Everything runs on evgym's bundled cycles; no shared data is
needed (the paper text in ../shared/papers is only cited).
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from evgym.controllers.bev import (  # noqa: E402
    DEFAULT_HYSTERESIS_W,
    INFEASIBLE_COST_W,
    UNMET_WEIGHT,
    best_gear,
    max_regen,
)
from evgym.cycles import load_cycle  # noqa: E402
from evgym.discrepancy.effects import set_key  # noqa: E402
from evgym.physics.inverter import inverter_loss_w, inverter_phase_current_a  # noqa: E402
from evgym.physics.machine import machine_loss_w, max_torque_nm  # noqa: E402
from evgym.simulate import simulate_bev  # noqa: E402
from evgym.vehicles.bev import BEVControls, bev_step  # noqa: E402
from evgym.vehicles.loader import (  # noqa: E402
    load_vehicle,
    read_vehicle_mapping,
    resolve_vehicle_path,
    vehicle_from_mapping,
)

WEIGHTS = {"udds": 0.55, "hwfet": 0.45}  # EPA two-cycle weighting (paper, Figure 19)
ADJUSTMENT = 0.7  # EPA real-world adjustment
PAPER_PAIR = (11.16, 6.46)  # bolt_bev_model_validated: best first / second overall ratios
STOCK_RATIO = 7.05  # bolt_bev_model_validated Table 2
DC_VOLTAGE_V = 350.0  # bolt_bev_model_validated: inverter loss "assuming 350 V dc bus voltage"
SPLIT_CYCLES = ("udds", "hwfet", "us06", "wltc3b")
FIRST_GEARS = tuple(np.round(np.arange(7.05, 14.06, 0.25), 2)) + (11.16,)
SECOND_GEARS = (5.5, 6.0, 6.46, 7.05)
# part-load shape variants: the machine's speed-dependent losses (hysteresis, eddy,
# windage, constant) scaled by these factors, the copper loss kept. 0 is the
# "all no-load loss inside the coast-down" bound of bolt_range_sensitivity.py.
PART_LOAD = (0.0, 0.5, 2.0)


def _mapping(name: str) -> dict:
    return read_vehicle_mapping(resolve_vehicle_path(name))


def variant(name: str, keys: dict, label: str):
    """Bundled vehicle ``name`` with the dotted config ``keys`` set."""
    m = copy.deepcopy(_mapping(name))
    for k, v in keys.items():
        set_key(m, k, v)
    return vehicle_from_mapping(m, source=f"{name} ({label})")


# ----------------------------------------------------------------- 1. paper's method

def wheel_side_trace(cycle_name) -> dict:
    """Per-second mean speed and the machine-side mechanical power the single-speed
    Bolt's simulation asks of the drive unit (traction > 0, regenerated braking < 0,
    W): the gear-independent input of the backward sweep. The single-speed Bolt has
    no gearbox loss (efficiency 1), so wheel and machine power coincide."""
    p = load_vehicle("bolt")
    cycle = load_cycle(cycle_name) if isinstance(cycle_name, str) else cycle_name
    sim = simulate_bev(p, cycle, max_regen)
    t = sim.trace
    mech = (t["mot_torque_nm"] * t["mot_speed_radps"])[:, 0]
    w = t["mot_speed_radps"][:, 0]
    v = w * p.gearbox.wheel_radius_m / p.gearbox.ratios[0]
    # the bus voltage the simulator's inverter saw: the cells' open-circuit voltage
    ocv = t["cell_power_w"][:, 0] / t["batt_current_a"][:, 0]
    return {"v_mps": v, "mech_w": mech, "dt_s": sim.dt_s, "ocv_v": ocv,
            "sim_machine_wh": float(sim.total_wh("mot_loss_w")[0]),
            "sim_inverter_wh": float(sim.total_wh("inv_loss_w")[0])}


def gear_losses(params, v_mps, mech_w, ratio: float, dc_voltage_v: float = DC_VOLTAGE_V):
    """(machine loss, inverter loss, feasible) per step for one overall ratio; the
    machine and inverter draw nothing at zero torque (as evgym.vehicles.bev books
    it: the coast-down holds the machine's no-torque drag)."""
    r = params.gearbox.wheel_radius_m
    w = v_mps / r * ratio
    moving = w > 1e-6
    torque = np.where(moving, mech_w / np.maximum(w, 1e-9), 0.0)
    feasible = (np.abs(torque) <= max_torque_nm(params.machine, w) * (1 + 1e-9)) & (
        w <= params.machine.max_speed_radps * (1 + 1e-9))
    enabled = np.abs(torque) > 1e-9
    m_loss = np.where(enabled, machine_loss_w(params.machine, w, torque), 0.0)
    i_ph = inverter_phase_current_a(params.machine, w, torque, dc_voltage_v, m_loss)
    i_loss = inverter_loss_w(params.inverter, i_ph, dc_voltage_v, enabled)
    return m_loss, i_loss, feasible


def combined_efficiency(params, trace: dict, ratios, rule: str = "drive") -> dict:
    """The paper's Figure 19 quantity on one cycle for a set of ratios, the
    lower-loss feasible gear taken each step (``rule`` "drive": machine + inverter
    loss; "machine": the machine's loss alone, the shift line of its Figure 18)."""
    per = [gear_losses(params, trace["v_mps"], trace["mech_w"], g) for g in ratios]
    m = np.stack([x[0] for x in per])
    i = np.stack([x[1] for x in per])
    ok = np.stack([x[2] for x in per])
    key = (m + i) if rule == "drive" else m
    key = np.where(ok, key, np.inf)
    pick = np.argmin(key, axis=0)
    cols = np.arange(m.shape[1])
    to_wh = trace["dt_s"] / 3600.0
    mech_wh = float(trace["mech_w"].sum() * to_wh)
    m_wh = float(m[pick, cols].sum() * to_wh)
    i_wh = float(i[pick, cols].sum() * to_wh)
    stuck = int(np.sum(~ok.any(axis=0) & (trace["mech_w"] != 0.0)))
    return {"eta": mech_wh / (mech_wh + m_wh + i_wh), "machine_wh": m_wh, "inverter_wh": i_wh,
            "infeasible_steps": stuck,
            "mech_wh": mech_wh, "first_gear_share": float(np.mean(pick[trace["mech_w"] != 0]
                                                                 == 0))}


def sweep(traces: dict, params, rule: str = "drive") -> list[dict]:
    """Weighted combined efficiency for every (first, second) pair and single speeds."""
    rows = []
    pairs = [(float(g),) for g in sorted(set(FIRST_GEARS) | set(SECOND_GEARS))]
    pairs += [(float(g1), g2) for g1 in FIRST_GEARS for g2 in SECOND_GEARS]
    for ratios in pairs:
        per = {c: combined_efficiency(params, traces[c], ratios, rule) for c in WEIGHTS}
        eta = sum(WEIGHTS[c] * per[c]["eta"] for c in WEIGHTS)
        rows.append({"ratios": list(ratios), "eta_weighted": eta,
                     "feasible": all(per[c]["infeasible_steps"] == 0 for c in per),
                     **{f"{c}_eta": per[c]["eta"] for c in per},
                     **{f"{c}_loss_wh": per[c]["machine_wh"] + per[c]["inverter_wh"]
                        for c in per},
                     **{f"{c}_first_gear_share": per[c]["first_gear_share"] for c in per}})
    return rows


# ----------------------------------------------------------------- 2. loss split

SPLIT_KEYS = ("machine_loss", "inverter_loss", "gearbox_loss", "battery_loss",
              "friction_braking", "road_rolling", "road_aero", "accessories")


def loss_split(cycles=SPLIT_CYCLES) -> list[dict]:
    rows = []
    for vehicle, ctrl in (("bolt", max_regen), ("bolt2", best_gear)):
        p = load_vehicle(vehicle)
        for c in cycles:
            s = simulate_bev(p, load_cycle(c), ctrl).summary()
            rows.append({"vehicle": vehicle, "cycle": c, "wh_per_km": s["wh_per_km"],
                         "battery_wh": s["battery_energy_wh"], "shifts": s["shifts"],
                         **{k: s["breakdown"][k] for k in SPLIT_KEYS}})
    return rows


# ----------------------------------------------------------------- 3. ablation

def most_efficient_gear(params, state, demand) -> BEVControls:
    """The paper's schedule: each step the gear with the lower machine + inverter
    loss, each gear stepped from the current state without charging the rotor's
    synchronisation energy or any hysteresis (full regeneration)."""
    n = state.gear.shape[0]
    costs = []
    for g in range(params.n_gears):
        res, _ = bev_step(params, state, demand,
                          BEVControls(gear=np.full(n, g), regen_fraction=np.ones(n)))
        bad = res.gear_overridden | (res.unmet_wheel_w > 1e-6)
        costs.append(np.where(bad, np.inf, res.mot_loss_w + res.inv_loss_w))
    return BEVControls(gear=np.argmin(np.stack(costs), axis=0), regen_fraction=np.ones(n))


def greedy_with_sync(params, state, demand, hysteresis_w: float = DEFAULT_HYSTERESIS_W
                     ) -> BEVControls:
    """The best-gear rule as it stood before this study: the lowest battery power of
    the step, the rotor's synchronisation energy of a shift charged in full to the
    step of the shift (though the next upshift returns it)."""
    n = state.gear.shape[0]
    costs = []
    for g in range(params.n_gears):
        res, _ = bev_step(params, state, demand,
                          BEVControls(gear=np.full(n, g), regen_fraction=np.ones(n)))
        c = res.batt_power_w + UNMET_WEIGHT * res.unmet_power_w
        costs.append(c + np.where(res.gear_overridden, INFEASIBLE_COST_W, 0.0))
    costs = np.stack(costs)
    cols = np.arange(n)
    best = np.argmin(costs, axis=0)
    keep = costs[state.gear, cols] <= costs[best, cols] + hysteresis_w
    return BEVControls(gear=np.where(keep, state.gear, best), regen_fraction=np.ones(n))


def epa(params, controller) -> dict:
    out = {c: simulate_bev(params, load_cycle(c), controller).summary() for c in WEIGHTS}
    combined = sum(WEIGHTS[c] * out[c]["wh_per_km"] for c in WEIGHTS)
    return {"udds_wh_per_km": out["udds"]["wh_per_km"],
            "hwfet_wh_per_km": out["hwfet"]["wh_per_km"],
            "range_km": params.battery.nominal_energy_wh / (combined / ADJUSTMENT),
            **{f"{c}_drive_loss_wh": out[c]["breakdown"]["machine_loss"]
               + out[c]["breakdown"]["inverter_loss"] for c in WEIGHTS},
            **{f"{c}_gearbox_wh": out[c]["breakdown"]["gearbox_loss"] for c in WEIGHTS}}


def _no_load_keys(base: str, factor: float) -> dict:
    m = _mapping(base)["machine"]
    return {f"machine.{k}": float(m[k]) * factor
            for k in ("hysteresis_w_per_radps", "eddy_w_per_radps2", "windage_w_per_radps3",
                      "constant_loss_w")}


def ablation(quick: bool = False) -> list[dict]:
    no_box = {"gearbox.efficiencies": [1.0, 1.0]}
    no_mass = {"gearbox.extra_mass_kg": 0.0}
    rows = []
    cases = [
        ("bolt", "single speed (stock)", {}, max_regen),
        ("bolt2", "two-speed (stock: best-gear, +1 %, +15 kg)", {}, best_gear),
        ("bolt2", "two-speed, best-gear as before (shift's rotor energy charged)", {},
         greedy_with_sync),
        ("bolt2", "ratios alone, best-gear as before", {**no_box, **no_mass},
         greedy_with_sync),
        ("bolt2", "no +1 % gearbox loss", no_box, best_gear),
        ("bolt2", "no +15 kg", no_mass, best_gear),
        ("bolt2", "neither (ratios alone)", {**no_box, **no_mass}, best_gear),
        ("bolt2", "best-gear without hysteresis",
         {}, lambda p, s, d: best_gear(p, s, d, hysteresis_w=0.0)),
        ("bolt2", "paper's schedule (most efficient gear, no sync cost)", {},
         most_efficient_gear),
    ]
    for f in ([] if quick else PART_LOAD):
        cases.append(("bolt", f"single speed, machine no-load losses x{f:g}",
                      _no_load_keys("bolt", f), max_regen))
        cases.append(("bolt2", f"two-speed, machine no-load losses x{f:g}",
                      _no_load_keys("bolt", f), best_gear))
        cases.append(("bolt2", f"ratios alone, machine no-load losses x{f:g}",
                      {**no_box, **no_mass, **_no_load_keys("bolt", f)}, best_gear))
    for vehicle, label, keys, ctrl in cases:
        p = variant(vehicle, keys, label)
        rows.append({"vehicle": vehicle, "variant": label, **epa(p, ctrl)})
    return rows


# ----------------------------------------------------------------- 4. where

def loss_terms(params, w, torque):
    """Machine loss split (copper, iron, windage + constant) at (w, T), and total."""
    m = params.machine
    from evgym.physics.machine import phase_current_a
    i = phase_current_a(m, w, torque)
    on = np.abs(torque) > 1e-9
    copper = np.where(on, 3 * m.stator_resistance_ohm * i ** 2, 0.0)
    iron = np.where(on, m.hysteresis_w_per_radps * w + m.eddy_w_per_radps2 * w ** 2, 0.0)
    rest = np.where(on, m.windage_w_per_radps3 * w ** 3 + m.constant_loss_w, 0.0)
    return copper, iron, rest


def where_gained(traces: dict, params, pair=PAPER_PAIR) -> dict:
    """Per cycle: the loss terms in the chosen gear against the stock 7.05 single speed."""
    out = {}
    for c, tr in traces.items():
        terms = {}
        for label, ratios in (("stock", (STOCK_RATIO,)), ("pair", pair)):
            per = [gear_losses(params, tr["v_mps"], tr["mech_w"], g) for g in ratios]
            key = np.where(np.stack([x[2] for x in per]),
                           np.stack([x[0] + x[1] for x in per]), np.inf)
            pick = np.argmin(key, axis=0)
            g = np.asarray(ratios)[pick]
            w = tr["v_mps"] / params.gearbox.wheel_radius_m * g
            torque = np.where(w > 1e-6, tr["mech_w"] / np.maximum(w, 1e-9), 0.0)
            cu, fe, rest = loss_terms(params, w, torque)
            inv = np.stack([x[1] for x in per])[pick, np.arange(len(pick))]
            to_wh = tr["dt_s"] / 3600.0
            terms[label] = {"copper_wh": cu.sum() * to_wh, "iron_wh": fe.sum() * to_wh,
                            "windage_const_wh": rest.sum() * to_wh,
                            "inverter_wh": inv.sum() * to_wh}
        out[c] = {k: {"stock": float(terms["stock"][k]), "pair": float(terms["pair"][k])}
                  for k in terms["stock"]}
    return out


# ----------------------------------------------------------------- report

def plot(rows: list[dict], rows_machine: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 3.4), dpi=80)
    for g2, style in zip(SECOND_GEARS, ("-", "--", "-", ":"), strict=True):
        pts = sorted((r["ratios"][0], 100 * r["eta_weighted"]) for r in rows
                     if len(r["ratios"]) == 2 and r["ratios"][1] == g2)
        lw = 2.2 if g2 == PAPER_PAIR[1] else 1.0
        ax.plot(*zip(*pts, strict=True), style, lw=lw, label=f"2nd gear {g2:g}")
    single = sorted((r["ratios"][0], 100 * r["eta_weighted"]) for r in rows
                    if len(r["ratios"]) == 1 and r["feasible"])
    ax.plot(*zip(*single, strict=True), color="grey", lw=1, label="single speed at that ratio")
    stock = next(r for r in rows if r["ratios"] == [STOCK_RATIO])
    paper = next(r for r in rows if r["ratios"] == list(PAPER_PAIR))
    ax.plot(STOCK_RATIO, 100 * stock["eta_weighted"], "ko", label="stock 7.05")
    ax.plot(PAPER_PAIR[0], 100 * paper["eta_weighted"], "r*", ms=11, label="11.16 / 6.46")
    ax.set_xlabel("first-gear overall ratio")
    ax.set_ylabel("machine + inverter eff. (%)")
    ax.set_title("Bolt, 55 % UDDS + 45 % HWFET, evgym loss models", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print everything as JSON")
    ap.add_argument("--plot", type=Path, help="draw the sweep (PNG) to this path")
    ap.add_argument("--quick", action="store_true",
                    help="sweep and split only UDDS/HWFET, no part-load ablation")
    args = ap.parse_args()
    t0 = time.perf_counter()
    params = load_vehicle("bolt")
    traces = {c: wheel_side_trace(c) for c in WEIGHTS}
    rows = sweep(traces, params, "drive")
    rows_m = sweep(traces, params, "machine")
    split = loss_split(WEIGHTS if args.quick else SPLIT_CYCLES)
    abl = ablation(args.quick)
    where = where_gained(traces, params)
    check = {c: {"sweep_7.05_wh": float(sum(gear_losses(params, tr["v_mps"], tr["mech_w"],
                                                        STOCK_RATIO)[k].sum()
                                            for k in (0, 1)) * tr["dt_s"] / 3600),
                 "sim_wh": tr["sim_machine_wh"] + tr["sim_inverter_wh"]}
             for c, tr in traces.items()}
    if args.plot:
        plot(rows, rows_m, args.plot)
    out = {"sweep": rows, "sweep_machine_rule": rows_m, "split": split, "ablation": abl,
           "where": where, "check": check, "seconds": time.perf_counter() - t0}
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    _print(out)
    return 0


def _print(out: dict) -> None:
    rows = out["sweep"]
    stock = next(r for r in rows if r["ratios"] == [STOCK_RATIO])
    print("1. Paper's method (backward, lower-loss gear each second, 350 V), 55/45 weighted")
    print(f"   stock 7.05 single speed: {100 * stock['eta_weighted']:.2f} %  "
          f"(UDDS {100 * stock['udds_eta']:.2f}, HWFET {100 * stock['hwfet_eta']:.2f})")
    for rule, rr in (("drive", rows), ("machine", out["sweep_machine_rule"])):
        best = max((r for r in rr if len(r["ratios"]) == 2 and r["feasible"]),
                   key=lambda r: r["eta_weighted"])
        paper = next(r for r in rr if r["ratios"] == list(PAPER_PAIR))
        print(f"   [{rule} rule] 11.16/6.46: {100 * paper['eta_weighted']:.2f} % (UDDS "
              f"{100 * paper['udds_eta']:.2f}, HWFET {100 * paper['hwfet_eta']:.2f}; loss "
              f"UDDS {paper['udds_loss_wh']:.1f} vs {stock['udds_loss_wh']:.1f} Wh, HWFET "
              f"{paper['hwfet_loss_wh']:.1f} vs {stock['hwfet_loss_wh']:.1f} Wh); best pair "
              f"{best['ratios']}: {100 * best['eta_weighted']:.2f} %")
    print("   first gear | " + " | ".join(f"2nd {g:g}" for g in SECOND_GEARS) + " | single")
    for g1 in FIRST_GEARS:
        cells = [next(r for r in rows if r["ratios"] == [g1, g2])["eta_weighted"]
                 for g2 in SECOND_GEARS]
        one = next(r for r in rows if r["ratios"] == [g1])
        single = f"{100 * one['eta_weighted']:6.2f}" if one["feasible"] else "  (overspeeds)"
        print(f"   {g1:>10.2f} | " + " | ".join(f"{100 * x:7.2f}" for x in cells)
              + f" | {single}")
    print("   check, 7.05 backward vs simulator machine+inverter Wh: "
          + ", ".join(f"{c} {v['sweep_7.05_wh']:.1f} / {v['sim_wh']:.1f}"
                      for c, v in out["check"].items()))
    print("\n2. Loss split (Wh), evgym simulate")
    keys = SPLIT_KEYS
    print("   vehicle cycle  Wh/km  " + " ".join(f"{k[:10]:>10}" for k in keys))
    for r in out["split"]:
        print(f"   {r['vehicle']:<7} {r['cycle']:<6} {r['wh_per_km']:6.2f} "
              + " ".join(f"{r[k]:10.1f}" for k in keys))
    print("\n3. Ablation, EPA two-cycle")
    for r in out["ablation"]:
        print(f"   {r['variant']:<58} UDDS {r['udds_wh_per_km']:7.2f} HWFET "
              f"{r['hwfet_wh_per_km']:7.2f} range {r['range_km']:6.1f} km  drive loss "
              f"{r['udds_drive_loss_wh']:6.1f} / {r['hwfet_drive_loss_wh']:6.1f} Wh, gearbox "
              f"{r['udds_gearbox_wh']:5.1f} / {r['hwfet_gearbox_wh']:5.1f}")
    print("\n4. Where (Wh, stock 7.05 -> 11.16/6.46, lower-loss gear)")
    for c, terms in out["where"].items():
        print(f"   {c}: " + ", ".join(f"{k} {v['stock']:.1f} -> {v['pair']:.1f}"
                                      for k, v in terms.items()))
    print(f"\n{out['seconds']:.0f} s")


if __name__ == "__main__":
    raise SystemExit(main())
