"""Fit the BMW i3's unpublished parameters on the measured trips of its fit set.

Reproduces every value marked [FIT] in configs/vehicles/bmw_i3.yaml::

    python benchmarks/fit_bmw_i3.py --shaft --cold-rolling [--logs ../shared/data/real_logs/bmw_i3]

(without ``--shaft`` the residual is the battery power alone, and without
``--cold-rolling`` the rolling resistance does not depend on temperature: the
two earlier variants that docs/studies/bmw-i3.md compares).

Data: the 29 measured trips in shared/data/real_logs/bmw_i3 (Steinstraeter,
Buberger, Trifonov 2020, IEEE DataPort doi:10.21227/6jr9-5235, CC BY 4.0), read
with the bundled ``bmw-i3-dataport`` log format. Only the trips the YAML's
``fit_logs`` names (the odd-numbered ones) are read into the fit; the others are
never replayed here.

Each trip is replayed exactly as ``evgym validate`` replays it
(:func:`evgym.discrepancy.validate.prepare`: 1 s steps, logged speed, grade,
ambient, initial SOC, the logged climate power where it passes the standstill
check, else the vehicle's HVAC model). The residual is the battery power error
averaged over 300 s windows, in kW, over all fit trips together (so a trip weighs
by its duration, and the fit sees where along a trip the energy goes, not only
the trip totals; shorter windows are dominated by the transients of the
1 s power and let the losses trade against the road load). Free parameters
(bounded least squares, scipy's ``least_squares``, trust-region reflective;
the Jacobian by forward differences, all perturbed vehicles of one Jacobian in
one batched replay):

- road.a_n, road.c_n_per_mps2 (b fixed at 0): road load;
- machine.loss_scale: the level of the rating-sized machine loss model,
  bounded to 0.5..2 (a loss model sized from a rating is not off by more);
- road.mass_kg: the test car's mass with driver, logging equipment and any
  passengers, bounded to 1270 (EU mass with driver) .. 1600 kg.

Measured directly rather than fitted: the 12 V / standby load (aux.accessory_w),
the median over the fit trips of the battery power minus the logged climate
power at standstill (trips whose climate signal passes the check), set before
the least squares; the regeneration limit (battery.max_charge_power_w), the fit
trips' most negative logged power. Tried and left out (see the YAML): the
regeneration ramp's cut-off speed (not determined by the logs) and, with the
12 V load, mass and a cold rolling-resistance coefficient free, a fit that ran
every loss and load parameter to its bound (loss_scale 4, 12 V load 0 W).

Prints the fitted values, their 1-sigma from the Jacobian, and the fit set's
trip-energy errors (never the held-out trips').
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from evgym.discrepancy.effects import set_key, stack_params
from evgym.discrepancy.log_formats import load_foreign_logs
from evgym.discrepancy.replay import run_logs
from evgym.discrepancy.validate import prepare, validate_logs
from evgym.vehicles.loader import read_vehicle_mapping, resolve_vehicle_path, vehicle_from_mapping

HERE = Path(__file__).resolve().parent
DEFAULT_LOGS = HERE.parent.parent / "shared" / "data" / "real_logs" / "bmw_i3"
WINDOW_S = 300

# (dotted key, lower, upper, finite-difference step)
FREE = [
    ("road.a_n", 20.0, 500.0, 5.0),
    ("road.c_n_per_mps2", 0.1, 1.0, 0.01),
    ("machine.loss_scale", 0.5, 2.0, 0.05),
    ("road.mass_kg", 1270.0, 1600.0, 10.0),
]


def _get(mapping, dotted):
    node = mapping
    for k in dotted.split("."):
        node = node[k]
    return float(node)


def _vehicle(base: dict, x) -> object:
    m = copy.deepcopy(base)
    for (key, *_), val in zip(FREE, x, strict=True):
        set_key(m, key, float(val))
    return vehicle_from_mapping(m, source="fit_bmw_i3")


def _windows(err_w: np.ndarray) -> np.ndarray:
    n = err_w.size // WINDOW_S
    if n == 0:
        return np.array([err_w.mean()])
    return err_w[: n * WINDOW_S].reshape(n, WINDOW_S).mean(axis=1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", default=str(DEFAULT_LOGS), help="folder of the i3 trips")
    ap.add_argument("--shaft", action="store_true",
                    help="add the logged motor torque x speed (shaft power) to the residual, "
                         "so that road load and losses separate (docs/studies/bmw-i3.md)")
    ap.add_argument("--cold-rolling", action="store_true",
                    help="free road.rolling_temp_coeff_per_c too (0..0.03 1/K), the test "
                         "of a cold rolling-resistance rise (docs/studies/bmw-i3.md)")
    args = ap.parse_args(argv)
    if args.cold_rolling:
        FREE.append(("road.rolling_temp_coeff_per_c", 0.0, 0.03, 0.001))
    base = read_vehicle_mapping(resolve_vehicle_path("bmw_i3"))
    fit_names = list(base["fit_logs"])
    paths = [str(Path(args.logs) / f"{n}.csv") for n in fit_names]
    t0 = time.perf_counter()
    logs = load_foreign_logs(paths, "bmw-i3-dataport")
    nominal = _vehicle(base, [_get(base, k) for k, *_ in FREE])
    grids, measured, checks, inputs = prepare(nominal, logs)
    meas = [m[2] for m in measured]
    standby = [c[2] - c[1] for c in checks if c[0] == "ok"]
    accessory = float(np.median(standby))
    print(f"12 V / standby load: median of (battery - logged climate power) at standstill over "
          f"the {len(standby)} fit trips whose climate power passes the check: "
          f"{accessory:.0f} W (range {min(standby):.0f}..{max(standby):.0f} W)")
    set_key(base, "aux.accessory_w", round(accessory))
    peak = min((float(np.min(m[1])), g.name) for g, m in zip(grids, measured, strict=True))
    print(f"most negative logged terminal power (regeneration limit): {peak[0] / 1000:.1f} kW "
          f"({peak[1]})")
    shaft = []  # measured shaft power per step (logged motor torque x motor speed), or None
    if args.shaft:
        from evgym.discrepancy.logs import _step_means, _time_tol

        for log, g in zip(logs, grids, strict=True):
            if "Motor Torque [Nm]" not in log.extras:
                shaft.append(None)
                continue
            tt, tq = log.extras["Motor Torque [Nm]"]
            ok = np.isfinite(tq)
            tq = _step_means(tt[ok], tq[ok], g.time_s,
                             _time_tol(float(g.time_s[0]), float(g.time_s[-1])))
            v = 0.5 * (np.asarray(g.speed_mps)[1:] + np.asarray(g.speed_mps)[:-1])
            w = v / nominal.gearbox.wheel_radius_m * nominal.gearbox.ratios[0]
            shaft.append(tq * w)
    print(f"read {len(logs)} fit trips in {time.perf_counter() - t0:.1f} s; climate power "
          "check: " + ", ".join(f"{g.name} {c[0]}" for g, c in zip(grids, checks, strict=True)),
          file=sys.stderr)

    def residuals_for(vehicles) -> np.ndarray:
        """(members, R) window residuals in kW for each vehicle."""
        stacked = stack_params(vehicles) if len(vehicles) > 1 else vehicles[0]
        sims, _ = run_logs(stacked, inputs, len(vehicles),
                           record=("batt_power_w", "mot_torque_nm", "mot_speed_radps"))
        rows = []
        for mem in range(len(vehicles)):
            parts = [_windows(s["batt_power_w"][mem] - m) / 1000.0
                     for s, m in zip(sims, meas, strict=True)]
            for s, sh in zip(sims, shaft, strict=False):
                if sh is not None:
                    sim_sh = s["mot_torque_nm"][mem] * s["mot_speed_radps"][mem]
                    parts.append(_windows(sim_sh - sh) / 1000.0)
            rows.append(np.concatenate(parts))
        return np.stack(rows)

    cache = {}

    def fun(x):
        key = tuple(np.round(x, 12))
        if key not in cache:
            cache[key] = residuals_for([_vehicle(base, x)])[0]
        return cache[key]

    def jac(x):
        steps = np.array([s for *_, s in FREE])
        upper = np.array([u for _, _, u, _ in FREE])
        sign = np.where(x + steps <= upper, 1.0, -1.0)
        xs = [x] + [x + np.eye(len(x))[i] * steps[i] * sign[i] for i in range(len(x))]
        r = residuals_for([_vehicle(base, xi) for xi in xs])
        cache[tuple(np.round(x, 12))] = r[0]
        return ((r[1:] - r[0]) / (steps * sign)[:, None]).T

    x0 = np.array([_get(base, k) for k, *_ in FREE])
    lo = np.array([lo for _, lo, _, _ in FREE])
    hi = np.array([hi for _, _, hi, _ in FREE])
    t1 = time.perf_counter()
    sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), x_scale=np.array(
        [s for *_, s in FREE]) * 10.0, max_nfev=30, verbose=0)
    dof = max(sol.fun.size - len(x0), 1)
    s2 = float(sol.fun @ sol.fun) / dof
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * s2
        std = np.sqrt(np.diag(cov))
    except np.linalg.LinAlgError:
        std = np.full(len(x0), np.nan)
    print(f"least squares: {sol.nfev} evaluations, {sol.njev} Jacobians, "
          f"{time.perf_counter() - t1:.0f} s; RMS of the {WINDOW_S} s window power error "
          f"{np.sqrt(np.mean(sol.fun ** 2)) * 1000:.0f} W over {sol.fun.size} windows")
    for (key, *_), v, sd in zip(FREE, sol.x, std, strict=True):
        print(f"  {key:26s} {v:10.4g}  +- {sd:.2g}")
    fitted = _vehicle(base, sol.x)
    val = validate_logs(fitted, logs)
    print("fit-set trip energy errors:")
    for lv in val.logs:
        r = lv.row
        print(f"  {r['log']}: {100 * r['energy_error']:+.1f} % (hvac {r['hvac']})")
    s = val.summary
    print(f"fit set: median |error| {100 * s['median_abs_energy_error']:.1f} %, "
          f"p90 {100 * s['p90_abs_energy_error']:.1f} % over {s['n_logs']} trips")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
