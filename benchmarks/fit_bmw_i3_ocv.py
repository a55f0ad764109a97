"""Fit the BMW i3's open-circuit voltage curve on the terminal voltage of its fit trips.

Reproduces ``battery.ocv_cell_v`` of configs/vehicles/bmw_i3.yaml::

    python benchmarks/fit_bmw_i3_ocv.py [--logs ../shared/data/real_logs/bmw_i3]

The YAML started from the Bolt's generic NMC/graphite OCV shape (an assumption).
Replayed on the measured trips, that model's terminal voltage sat 6-25 V (2-7 %)
below the logged one, most at low SOC (docs/discrepancy.md, "The nominal i3
against all trips"): a curve of the wrong shape, which no effect of the
discrepancy library expresses (battery_resistance_growth, the nearest, is a
resistance: it moves the voltage with the current, not with the SOC).

Method: each fit trip (the YAML's ``fit_logs``; the held-out trips are never read)
is replayed as ``evgym validate`` replays it (evgym.discrepancy.validate.prepare:
1 s steps, logged climate power where it passes the standstill check); the
voltage residual (logged - model) of every step, pooled over the trips, is
fitted by least squares as a piecewise-linear function of the model's SOC on the
OCV table's SOC nodes (hat functions), divided by the 96 cells in series and added
to the cell OCV. Nodes the trips' SOC never reaches (the trips span SOC
0.31-0.87) take the offset of the nearest node that is reached. Two passes (the
voltage moves the current a little, which moves the ohmic drop). The resistance
and its temperature dependence are left as they are (assumptions as before).

Prints the fitted cell OCV table and the fit trips' voltage residual before and
after (median, 90th percentile of |residual|).
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import numpy as np

from evgym.discrepancy.log_formats import load_foreign_logs
from evgym.discrepancy.replay import run_logs
from evgym.discrepancy.validate import prepare
from evgym.vehicles.loader import read_vehicle_mapping, resolve_vehicle_path, vehicle_from_mapping

HERE = Path(__file__).resolve().parent
DEFAULT_LOGS = HERE.parent.parent / "shared" / "data" / "real_logs" / "bmw_i3"
MIN_NODE_WEIGHT_S = 60.0  # seconds of hat-function weight a node needs to be fitted


def _hat(x: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """(len(x), len(nodes)) piecewise-linear interpolation weights."""
    eye = np.eye(len(nodes))
    return np.stack([np.interp(x, nodes, eye[j]) for j in range(len(nodes))], axis=1)


def _residuals(mapping, logs):
    veh = vehicle_from_mapping(mapping, "<ocv fit>")
    grids, _, _, inputs = prepare(veh, logs)
    sims, _ = run_logs(veh, inputs, 1, record=("batt_voltage_v", "soc"))
    soc, dv = [], []
    for g, s in zip(grids, sims, strict=True):
        v_meas = np.asarray(g.signals["batt_voltage_v"], dtype=float)
        soc.append(s["soc"][0])
        dv.append(v_meas - s["batt_voltage_v"][0])
    return np.concatenate(soc), np.concatenate(dv)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", default=str(DEFAULT_LOGS), help="folder of the i3 trips")
    args = ap.parse_args(argv)
    base = read_vehicle_mapping(resolve_vehicle_path("bmw_i3"))
    names = list(base["fit_logs"])
    logs = load_foreign_logs([str(Path(args.logs) / f"{n}.csv") for n in names],
                             "bmw-i3-dataport")
    bat = base["battery"]
    nodes = np.asarray(bat["ocv_soc"], dtype=float)
    n_series = int(bat["n_series"])
    mapping = copy.deepcopy(base)
    soc, dv = _residuals(mapping, logs)
    first = np.abs(dv)
    for _ in range(2):
        H = _hat(soc, nodes)
        reached = H.sum(axis=0) >= MIN_NODE_WEIGHT_S
        coef, *_ = np.linalg.lstsq(H[:, reached], dv, rcond=None)
        offset = np.zeros(len(nodes))
        offset[reached] = coef
        idx = np.flatnonzero(reached)
        for j in np.flatnonzero(~reached):  # unreached node: nearest reached node's offset
            offset[j] = offset[idx[np.argmin(np.abs(idx - j))]]
        cell = np.asarray(mapping["battery"]["ocv_cell_v"], dtype=float) + offset / n_series
        mapping["battery"]["ocv_cell_v"] = [round(float(c), 3) for c in cell]
        soc, dv = _residuals(mapping, logs)
    print(f"fit trips: {', '.join(names)}")
    print(f"nodes reached (>= {MIN_NODE_WEIGHT_S:g} s): "
          f"{', '.join(f'{x:g}' for x in nodes[reached])}")
    print("ocv_soc:    [" + ", ".join(f"{x:.2f}" for x in nodes) + "]")
    print("ocv_cell_v: [" + ", ".join(f"{x:.3f}" for x in mapping["battery"]["ocv_cell_v"])
          + "]")
    print(f"|voltage residual| over {len(dv)} s of the fit trips: median "
          f"{np.median(first):.1f} V, p90 {np.percentile(first, 90):.1f} V before; median "
          f"{np.median(np.abs(dv)):.1f} V, p90 {np.percentile(np.abs(dv), 90):.1f} V after")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
