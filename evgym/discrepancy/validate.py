"""Validate a BEV model on measured trips: replay each log, compare battery energy.

Each log is replayed (:func:`evgym.discrepancy.replay.run_logs`, all logs in one
batch) on its own speed, grade and ambient temperature, with its measured heater
+ A/C power where it has one (``hvac_w``; else the vehicle's HVAC model), from
its logged initial state of charge. What is compared, per log:

- ``measured_wh``: battery energy at the terminals, discharge positive, the
  integral of the logged voltage x current over the replayed span (on the
  samples as logged, trapezoidal; the voltage is interpolated onto the current's
  times where the two are not sampled together);
- ``simulated_wh``: the replay's terminal energy over the same span;
- ``energy_error`` = (simulated - measured) / |measured|, a fraction;
- ``final_soc_error``: simulated minus logged SOC at the end (fraction of capacity);
- ``power_rms_w``: RMS of the per-step difference of battery power (the measured
  power averaged over each step).

A logged climate power is checked before it is used, as the data set's README
asks: at standstill the battery feeds the climate unit and the 12 V system, so
the logged heater + A/C power averaged over the standstill steps cannot exceed
the measured battery power over the same steps. A log whose climate signal
fails that (``hvac_check: "implausible"``), or has too little standstill to
check (fewer than ``MIN_STANDSTILL_S``; ``"unchecked"``, used as logged), is
said so in its row; an implausible one is replayed with the vehicle's HVAC model
instead (``hvac: "model"``).

A vehicle whose ``fit_logs`` names the logs its fitted values were fitted on
marks every other log ``held_out`` and gets a summary over those separately.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from evgym.discrepancy.effects import vehicle_kind
from evgym.discrepancy.logs import LogFormatError, MeasuredLog, _step_means, _time_tol
from evgym.discrepancy.replay import inputs_from_log, run_logs
from evgym.errors import EvgymUserError

__all__ = ["LogValidation", "Validation", "validate_logs", "summarize"]

_RECORD = ("batt_power_w", "soc", "hvac_w")
MIN_STANDSTILL_S = 30.0  # standstill needed to check a logged climate power


def hvac_check(glog, measured_w: np.ndarray) -> tuple[str, float, float]:
    """(verdict, logged climate W, measured battery W), means over the standstill steps.

    verdict: ``"ok"``, ``"implausible"`` (the climate power exceeds the battery
    power), ``"unchecked"`` (less than MIN_STANDSTILL_S of standstill) or
    ``"absent"`` (no ``hvac_w`` signal).
    """
    if "hvac_w" not in glog.signals:
        return "absent", float("nan"), float("nan")
    v = np.asarray(glog.speed_mps)
    still = (v[1:] == 0.0) & (v[:-1] == 0.0)
    if still.sum() * glog.dt_s < MIN_STANDSTILL_S:
        return "unchecked", float("nan"), float("nan")
    h = float(np.mean(np.asarray(glog.signals["hvac_w"])[still]))
    m = float(np.mean(measured_w[still]))
    return ("implausible" if h > m else "ok"), h, m


@dataclass(frozen=True, eq=False)
class LogValidation:
    """One log's comparison (``row``: the JSON row) and its traces for plots."""

    row: dict
    time_s: np.ndarray  # N + 1 grid points from 0
    measured_w: np.ndarray  # N per-step means
    simulated_w: np.ndarray  # N


@dataclass(frozen=True, eq=False)
class Validation:
    vehicle: str
    logs: list[LogValidation]
    summary: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"vehicle": self.vehicle, "logs": [lv.row for lv in self.logs],
                "summary": self.summary}


def _measured_power(log: MeasuredLog) -> tuple[np.ndarray, np.ndarray]:
    """(times, terminal power W, discharge +) on the current's samples."""
    for key in ("batt_voltage_v", "batt_current_a"):
        if key not in log.values:
            raise LogFormatError(f"log {log.name!r} has no {key} signal: the measured battery "
                                 "energy is voltage x current", file=log.source)
    t_i, i = log.times["batt_current_a"], log.values["batt_current_a"]
    t_v, v = log.times["batt_voltage_v"], log.values["batt_voltage_v"]
    if t_v.shape != t_i.shape or not np.array_equal(t_v, t_i):
        v = np.interp(t_i, t_v, v)
    return np.asarray(t_i, dtype=float), np.asarray(v * i, dtype=float)


def _trapz_between(t: np.ndarray, y: np.ndarray, lo: float, hi: float) -> float:
    """Integral of the piecewise-linear (t, y) over [lo, hi] (held flat outside)."""
    inside = (t > lo) & (t < hi)
    tt = np.concatenate([[lo], t[inside], [hi]])
    yy = np.interp(tt, t, y)
    return float(np.sum(0.5 * (yy[1:] + yy[:-1]) * np.diff(tt)))


def summarize(rows: list[dict]) -> dict:
    """Median and 90th percentile of |energy_error| over ``rows`` (nan for none)."""
    errs = np.abs([r["energy_error"] for r in rows], dtype=float)
    if errs.size == 0:
        return {"median_abs_energy_error": float("nan"), "p90_abs_energy_error": float("nan"),
                "n_logs": 0}
    return {"median_abs_energy_error": float(np.median(errs)),
            "p90_abs_energy_error": float(np.percentile(errs, 90)),
            "max_abs_energy_error": float(errs.max()),
            "mean_energy_error": float(np.mean([r["energy_error"] for r in rows])),
            "n_logs": int(errs.size)}


def prepare(vehicle, logs: list[MeasuredLog], dt_s: float = 1.0, hvac: str = "log"):
    """(grids, measured (t, W, per-step W), hvac checks, replay inputs) of ``logs``."""
    grids = [log.on_grid(dt_s) for log in logs]
    measured = []
    for log, g in zip(logs, grids, strict=True):
        t, p = _measured_power(log)
        measured.append((t, p, _step_means(t, p, g.time_s,
                                           _time_tol(float(g.time_s[0]), float(g.time_s[-1])))))
    checks = [hvac_check(g, m[2]) for g, m in zip(grids, measured, strict=True)]
    inputs = [inputs_from_log(g, vehicle, controls="model",
                              hvac=hvac if c[0] in ("ok", "unchecked") else "model")
              for g, c in zip(grids, checks, strict=True)]
    return grids, measured, checks, inputs


def validate_logs(vehicle, logs: list[MeasuredLog], dt_s: float = 1.0,
                  hvac: str = "log") -> Validation:
    """Replay every log with ``vehicle`` (a BEV) in one batch; compare (module docstring)."""
    if vehicle_kind(vehicle) != "bev":
        raise EvgymUserError(f"validate compares a BEV's battery energy; {vehicle.name!r} is a "
                             f"{vehicle_kind(vehicle)}")
    if not logs:
        raise EvgymUserError("no logs to validate on")
    if hvac not in ("log", "model"):
        raise ValueError(f"hvac must be 'log' or 'model', got {hvac!r}")
    names = [log.name for log in logs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise LogFormatError(f"two logs are named {dup[0]!r}: log names must be unique")
    grids, measured, checks, inputs = prepare(vehicle, logs, dt_s, hvac)
    sims, _ = run_logs(vehicle, inputs, 1, record=_RECORD)
    fit = set(getattr(vehicle, "fit_logs", ()) or ())
    out = []
    for log, g, inp, sim, (t, p, meas_w), chk in zip(logs, grids, inputs, sims, measured,
                                                     checks, strict=True):
        t0, t1 = float(g.time_s[0]), float(g.time_s[-1])
        measured_wh = _trapz_between(t, p, t0, t1) / 3600.0
        sim_w = np.asarray(sim["batt_power_w"][0], dtype=float)
        simulated_wh = float(np.sum(sim_w) * g.dt_s / 3600.0)
        v = np.asarray(g.speed_mps)
        dist_km = float(np.sum(0.5 * (v[1:] + v[:-1])) * g.dt_s / 1000.0)
        duration = t1 - t0
        row = {
            "log": log.name,
            "source": log.source,
            "duration_s": round(duration, 3),
            "distance_km": dist_km,
            "mean_speed_kmh": 3.6 * dist_km * 1000.0 / duration,
            "mean_ambient_c": float(np.mean(g.ambient_c)),
            "initial_soc": float(g.initial["soc"]),
            "measured_wh": measured_wh,
            "simulated_wh": simulated_wh,
            "energy_error": (simulated_wh - measured_wh) / max(abs(measured_wh), 1e-9),
            "measured_wh_per_km": measured_wh / dist_km if dist_km > 0 else float("nan"),
            "power_rms_w": float(np.sqrt(np.mean((sim_w - meas_w) ** 2))),
            "hvac": "log" if inp.hvac_w is not None else "model",
            "hvac_check": chk[0],
            "standstill_hvac_w": chk[1],
            "standstill_battery_w": chk[2],
            "hvac_wh": float(np.sum(sim["hvac_w"][0]) * g.dt_s / 3600.0),
        }
        if "soc" in g.signals:
            row["final_soc_error"] = float(sim["soc"][0][-1] - g.signals["soc"][-1])
        else:
            row["final_soc_error"] = float("nan")
        if fit:
            row["held_out"] = log.name not in fit
        out.append(LogValidation(row, np.asarray(g.time_s) - t0, meas_w, sim_w))
    rows = [lv.row for lv in out]
    summary = summarize(rows)
    if fit:
        summary["held_out"] = summarize([r for r in rows if r["held_out"]])
        summary["fit"] = summarize([r for r in rows if not r["held_out"]])
        summary["fit_logs"] = sorted(fit)
    return Validation(vehicle.name, out, summary)
