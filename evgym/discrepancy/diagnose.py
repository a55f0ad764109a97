"""Diagnosis: which named effect explains where the model and the logs disagree.

For each log the model is replayed on the log's own speed, grade, ambient and
(where logged) controls. Residuals (measured - model) of the logged signals are
normalised by each signal's noise level. For every candidate effect of the
library, the sensitivity of those signals to the effect's parameters comes
from one batched replay (batch = the nominal model plus one perturbation per
parameter); a bounded linear least-squares fit of the parameters follows, then
a few Gauss-Newton refinements with fresh sensitivities for the best
candidates.

Score: the drop of the Bayesian information criterion (Schwarz 1978),

    dBIC = sum_s n_eff,s ln(SSE_0,s / SSE_1,s) - k ln(sum_s n_eff,s)

summed over signals s, with SSE the sum of squared residuals before and after
the fit, k the number of fitted parameters and n_eff,s the effective number of
independent samples, n (1 - rho) / (1 + rho) for residuals with lag-1
autocorrelation rho (an AR(1) variance-inflation correction: slowly wandering
residuals carry less evidence than white ones). An effect is named when dBIC
exceeds ``threshold`` (default 10, "very strong" on the Kass & Raftery 1995
scale); pure noise then names nothing. Effects are added greedily (forward
selection), each new one fitted jointly with those already chosen, until no
candidate passes. A runner-up within ``ambiguity`` of the winner's score is
reported as an ambiguous alternative.

Logs are split into fitting and held-out sets; the gap before and after is the
RMS over held-out logs of the relative cumulative error (bev_calibration_from_can
eq. 17) of the energy signal: battery terminal energy for a BEV, fuel + battery
energy for the Volt. When no log is held out (``holdout="none"``, or fewer than
three logs), the gap is in sample: measured on the fitting logs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from evgym.discrepancy.effects import (
    apply_effects,
    get_effect,
    stack_params,
    vehicle_kind,
)
from evgym.discrepancy.replay import ReplayInputs, inputs_from_log, run_logs
from evgym.discrepancy.schema import COLUMNS
from evgym.errors import EvgymUserError

__all__ = ["Diagnosis", "FittedEffect", "PreparedLog", "diagnose", "prepare_logs",
           "binned_residuals", "energy_errors", "unexplained_residual", "DIAGNOSIS_SIGNALS",
           "REGIME_BINS", "UNEXPLAINED_GAP"]

# Signals compared, by vehicle kind (those a log lacks are skipped).
DIAGNOSIS_SIGNALS = {
    "bev": ("batt_current_a", "batt_voltage_v", "soc", "hvac_w"),
    "volt": ("batt_current_a", "batt_voltage_v", "soc", "hvac_w", "fuel_rate_gps",
             "coolant_c", "catalyst_c"),
}
# the gap's energy: battery terminal energy for a BEV; fuel + battery for the Volt
ENERGY_SIGNAL = {"bev": "energy", "volt": "energy"}
ENERGY_LABEL = {"bev": "battery energy", "volt": "fuel + battery energy"}
# the signals that energy is computed from (energy_errors): every log needs them
ENERGY_INPUTS = {"bev": ("batt_current_a", "batt_voltage_v"),
                 "volt": ("fuel_rate_gps", "batt_current_a", "batt_voltage_v")}
# The gap left after the fit above which the report calls the residual unexplained and
# says where it sits: 2 % of the trip energy. ASSUMPTION of ours: about the spread of a
# well-calibrated BEV model on measured trips (bev_calibration_from_can reports 1-3 %
# per trip), so a residual above it is model error, not measurement noise.
UNEXPLAINED_GAP = 0.02
# battery power residual (measured - model, W): where the unexplained residual sits
POWER_RESIDUAL = "batt_power_w"
# windows in which the residual is located in time (log, start - end)
WINDOW_S = 60.0
N_WINDOWS = 5
# shortest log, in steps: each signal's noise level comes from the step-to-step
# differences of its residual (_noise_sigma), which one step does not have
MIN_STEPS = 2


@dataclass
class PreparedLog:
    name: str
    source: str
    inputs: ReplayInputs
    measured: dict[str, np.ndarray]  # per step, canonical names
    regimes: dict[str, np.ndarray]  # per step: speed, accel, ambient, time since start...
    held_out: bool = False
    # the logged climate power's standstill check (validate.hvac_check): ok, implausible
    # (then hvac_w is not compared), unchecked or absent
    hvac_check: str = "absent"

    @property
    def n_steps(self) -> int:
        return self.inputs.n_steps


@dataclass
class FittedEffect:
    name: str
    params: dict[str, float]
    std: dict[str, float]
    score: float  # dBIC
    explained: float  # fraction of the normalised SSE it removes
    ambiguous_with: list[str] = field(default_factory=list)
    # the held-out check of a named effect (diagnose: _held_out_checks): its gap signal's
    # held-out gap without and with it, and whether it shrinks
    held_out: dict = field(default_factory=dict)

    @property
    def confirmed(self) -> bool | None:
        """True / False: the held-out gap of its signal shrinks / does not; None: no
        held-out logs to check on."""
        return self.held_out.get("confirmed")

    def to_dict(self) -> dict:
        out = {"name": self.name, "score": self.score, "params": self.params,
               "std": self.std, "explained": self.explained,
               "ambiguous_with": list(self.ambiguous_with)}
        if self.held_out:
            out["held_out_check"] = dict(self.held_out)
        return out


@dataclass
class Diagnosis:
    vehicle: str
    kind: str
    selected: list[FittedEffect]
    ranking: list[FittedEffect]  # first round: every candidate, best first
    gap_before: float
    gap_after: float
    per_log: list[dict]  # name, held_out, energy error before/after, rms per signal
    signals: tuple[str, ...]
    threshold: float
    mapping_after: dict  # the vehicle mapping with the selected effects written
    residuals_before: dict[str, dict[str, np.ndarray]]  # log -> signal -> residual
    residuals_after: dict[str, dict[str, np.ndarray]]
    regimes: dict[str, dict[str, np.ndarray]]
    holdout: str
    # held-out RMS residual per signal (SI), before / after: the gap for effects that
    # leave the energy unchanged (battery resistance and capacity change voltage, SOC)
    energy_gaps: dict[str, tuple[float, float]] = field(default_factory=dict)  # key: before, after
    signal_gap_before: dict[str, float] = field(default_factory=dict)
    signal_gap_after: dict[str, float] = field(default_factory=dict)
    # battery power residual (W) per log, before / after: where an unexplained residual is
    power_before: dict[str, np.ndarray] = field(default_factory=dict)
    power_after: dict[str, np.ndarray] = field(default_factory=dict)
    unexplained_gap: float = UNEXPLAINED_GAP

    @property
    def selected_names(self) -> list[str]:
        return [e.name for e in self.selected]

    def to_dict(self) -> dict:
        return {
            "vehicle": self.vehicle,
            "energy_signal": ENERGY_SIGNAL[self.kind],
            "gap_before": self.gap_before,
            "gap_after": self.gap_after,
            "gap_reduction": (1.0 - self.gap_after / self.gap_before
                              if self.gap_before > 0 else 0.0),
            "selected": self.selected_names,
            "effects": [e.to_dict() for e in self.selected]
            + [e.to_dict() for e in self.ranking if e.name not in self.selected_names],
            "ranking": [e.to_dict() for e in self.ranking],
            "energy_gaps": {k: {"before": b, "after": a} for k, (b, a) in self.energy_gaps.items()},
            "signal_gap_before": self.signal_gap_before,
            "signal_gap_after": self.signal_gap_after,
            "threshold": self.threshold,
            "holdout": self.holdout,
            "signals": list(self.signals),
            "logs": self.per_log,
            "unexplained": unexplained_residual(self),
        }


# ------------------------------------------------------------------ preparation


def prepare_logs(logs, vehicle, *, dt_s: float = 1.0, controls: str = "auto",
                 holdout: str = "every-third") -> list[PreparedLog]:
    """Grid each log, build its replay inputs, mark the held-out ones.

    holdout: ``"every-third"`` (logs sorted by mean ambient temperature and name,
    every third one held out, so the held-out set spans the temperatures; fewer
    than three logs: none), ``"none"`` (gap measured on the fitting logs, in
    sample) or a comma list of log names. Every log needs the signals of the
    gap's energy (:data:`ENERGY_INPUTS`), at least :data:`MIN_STEPS` steps and a
    name of its own; errors name its file.
    """
    logs = list(logs)
    try:
        dt = float(dt_s)
    except (TypeError, ValueError):
        dt = math.nan
    if not (math.isfinite(dt) and dt > 0):
        raise EvgymUserError(f"dt_s must be a number > 0, got {dt_s!r}")
    kind = vehicle_kind(vehicle)
    need = ENERGY_INPUTS[kind]
    seen: dict[str, str] = {}
    for log in logs:
        where = f"{log.source}: log {log.name!r}"
        missing = [s for s in need if not log.has(s)]
        if missing:
            raise EvgymUserError(
                f"{where} has no {' or '.join(missing)} column: a {kind} diagnosis needs "
                f"{', '.join(need)} in every log (its gap is the {ENERGY_LABEL[kind]} error)"
                + ("; is this a log of another vehicle?" if kind == "volt" else ""))
        if kind == "bev" and log.has("fuel_rate_gps"):
            raise EvgymUserError(f"{where} has a fuel_rate_gps column, which a battery-"
                                 "electric vehicle does not have; is this a log of another "
                                 "vehicle?")
        steps = math.floor((log.end_s - log.start_s) / dt + 1e-9)  # as on_grid
        if steps < MIN_STEPS:
            raise EvgymUserError(
                f"{where} is too short: its speed trace spans {log.end_s - log.start_s:g} s, "
                f"{steps} step(s) of dt_s={dt:g} s; the diagnosis needs at least "
                f"{MIN_STEPS} steps ({MIN_STEPS * dt:g} s), as it takes each signal's "
                "noise level from step-to-step differences")
        if log.name in seen:
            raise EvgymUserError(f"logs must have distinct names: {seen[log.name]} and "
                                 f"{log.source} are both named {log.name!r} (metadata 'name', "
                                 "else the file name); rename one")
        seen[log.name] = log.source
    out = []
    for log in logs:
        g = log.on_grid(dt_s)
        inp = inputs_from_log(g, vehicle, controls=controls)
        v = np.asarray(g.speed_mps)
        t = np.asarray(g.time_s)
        regimes = {"speed_mps": 0.5 * (v[1:] + v[:-1]), "accel_mps2": np.diff(v) / g.dt_s,
                   "grade": np.asarray(inp.grade, dtype=float),
                   "ambient_c": np.asarray(g.ambient_c),
                   "time_since_start_s": t[1:] - t[0]}
        if "eng_speed_radps" in g.signals:
            regimes["engine_on"] = (np.asarray(g.signals["eng_speed_radps"]) > 10.0) * 1.0
        measured = {k: np.asarray(val, dtype=float) for k, val in g.signals.items()}
        check = "absent"
        if kind == "bev" and "hvac_w" in measured:
            # the check evgym validate makes: at standstill the battery feeds the climate
            # unit, so a logged climate power above the battery power there is a signal
            # not to fit an HVAC effect on (the i3 data set warns of such files)
            from evgym.discrepancy.validate import hvac_check

            check = hvac_check(g, measured["batt_current_a"] * measured["batt_voltage_v"])[0]
            if check == "implausible":
                del measured["hvac_w"]
        out.append(PreparedLog(g.name, g.source, inp, measured, regimes, hvac_check=check))
    names = [p.name for p in out]
    if holdout == "every-third":
        if len(out) >= 3:
            order = sorted(range(len(out)), key=lambda i: (float(np.mean(
                out[i].inputs.ambient_c)), out[i].name))
            for j, i in enumerate(order):
                out[i].held_out = j % 3 == 1
    elif holdout != "none":
        wanted = {s.strip() for s in holdout.split(",") if s.strip()}
        missing = wanted - set(names)
        if missing:
            raise EvgymUserError(f"holdout names unknown logs: {', '.join(sorted(missing))}")
        for p in out:
            p.held_out = p.name in wanted
        if all(p.held_out for p in out):
            raise EvgymUserError("holdout leaves no log to fit on")
    return out


# ------------------------------------------------------------------ statistics


def _rho(r: np.ndarray) -> float:
    r = r - r.mean()
    den = float(np.dot(r, r))
    if len(r) < 3 or den <= 0.0:
        return 0.0
    return float(np.clip(np.dot(r[1:], r[:-1]) / den, 0.0, 0.99))


def _noise_sigma(name: str, residuals: list[np.ndarray]) -> float:
    """Noise level of a signal: robust spread of the residual's first differences
    (a slowly varying model error barely moves them), floored at the sensor's
    quantisation level resolution / sqrt(12)."""
    d = np.concatenate([np.diff(r) for r in residuals if len(r) > 1])
    mad = float(np.median(np.abs(d - np.median(d)))) * 1.4826 / math.sqrt(2.0) if len(d) else 0
    res = COLUMNS[name].resolution or 0.0
    floor = max(res / math.sqrt(12.0), 1e-9)
    return max(mad, floor)


def energy_errors(kind: str, measured: Mapping[str, np.ndarray],
                  model: Mapping[str, np.ndarray], dt_s: float,
                  lhv_j_per_kg: float | None = None) -> dict[str, float]:
    """Relative cumulative errors (sim - meas) / meas (bev_calibration_from_can eq. 17).

    Keys: ``battery energy`` (terminal, discharge positive), ``fuel`` (mass) and,
    with a fuel heating value, ``energy``: fuel energy + battery energy, all the
    energy that went into the drive (the Volt's gap: with the logged engine
    commands replayed, an electrical load shows in the battery, not in the fuel).
    """
    def rel(sim, meas):
        return (sim - meas) / abs(meas) if meas else float("nan")

    out = {}
    e_meas = e_sim = None
    if "batt_current_a" in measured and "batt_voltage_v" in measured:
        e_meas = float(np.sum(measured["batt_current_a"] * measured["batt_voltage_v"]) * dt_s)
        e_sim = float(np.sum(model["batt_current_a"] * model["batt_voltage_v"]) * dt_s)
        out["battery energy"] = rel(e_sim, e_meas)
    if "fuel_rate_gps" in measured:
        f_meas = float(np.sum(measured["fuel_rate_gps"]) * dt_s)
        f_sim = float(np.sum(model["fuel_rate_gps"]) * dt_s)
        out["fuel"] = rel(f_sim, f_meas) if f_meas > 0 else float("nan")
        if lhv_j_per_kg is not None and e_meas is not None:
            q = 1e-3 * lhv_j_per_kg
            out["energy"] = rel(f_sim * q + e_sim, f_meas * q + e_meas)
    if kind == "bev" and "battery energy" in out:
        out["energy"] = out["battery energy"]
    return out


# ------------------------------------------------------------------ the fit


class _Problem:
    """Residuals and batched sensitivities over the fitting logs."""

    def __init__(self, mapping, base_vehicle, logs: list[PreparedLog], signals, sigma,
                 progress: Callable[[str], None] | None, block: int = 1):
        self.block = int(block)
        self.mapping = mapping
        self.base = base_vehicle
        self.logs = logs
        self.signals = signals
        self.sigma = sigma
        self.progress = progress
        self.n_runs = 0

    def vehicles(self, values_list: Sequence[Mapping[str, Mapping[str, float]]]):
        from evgym.vehicles.loader import vehicle_from_mapping

        return [vehicle_from_mapping(apply_effects(self.mapping, self.base, vals),
                                     "<diagnosis>") for vals in values_list]

    def simulate(self, values_list) -> list[dict[str, np.ndarray]]:
        """Per log: signal -> (B, N) for each parameter set in ``values_list``."""
        vehicles = self.vehicles(values_list)
        stacked = stack_params(vehicles)
        self.n_runs += 1
        out, _ = run_logs(stacked, [log.inputs for log in self.logs], len(vehicles),
                          record=self.signals)
        return out

    def z(self, sims, member: int) -> dict[str, list[np.ndarray]]:
        """Normalised block-mean residuals of one batch member, per signal, per log."""
        out = {s: [] for s in self.signals}
        for log, sig in zip(self.logs, sims, strict=True):
            for s in self.signals:
                if s in log.measured:
                    r = (log.measured[s] - sig[s][member]) / self.sigma[s]
                    out[s].append(_block_means(r, self.block))
        return out


def _block_means(r: np.ndarray, block: int) -> np.ndarray:
    """Means over consecutive blocks of ``block`` steps (the last may be shorter)."""
    if block <= 1:
        return r
    n = len(r)
    full = n // block * block
    out = r[:full].reshape(-1, block).mean(axis=1)
    return np.concatenate([out, [r[full:].mean()]]) if full < n else out


def _sse(z: Mapping[str, list[np.ndarray]]) -> dict[str, float]:
    return {s: float(sum(np.dot(r, r) for r in rs)) for s, rs in z.items() if rs}


def _n_eff(z: Mapping[str, list[np.ndarray]]) -> dict[str, float]:
    out = {}
    for s, rs in z.items():
        if rs:
            out[s] = sum(len(r) * (1 - _rho(r)) / (1 + _rho(r)) for r in rs)
    return out


def _dbic(z0, z1, k: int) -> tuple[float, float]:
    s0, s1, ne = _sse(z0), _sse(z1), _n_eff(z1)
    gain = 0.0
    for s in s0:
        if s0[s] > 0 and s1.get(s, 0) > 0:
            gain += ne[s] * math.log(s0[s] / s1[s])
    n_total = max(sum(ne.values()), 2.0)
    explained = 1.0 - sum(s1.values()) / max(sum(s0.values()), 1e-300)
    return gain - k * math.log(n_total), explained


def _flat(z: Mapping[str, list[np.ndarray]]) -> np.ndarray:
    return np.concatenate([r for rs in z.values() for r in rs]) if z else np.zeros(0)


def _unflat(vec: np.ndarray, like: Mapping[str, list[np.ndarray]]):
    """Inverse of _flat: split a flat vector into the structure of ``like``."""
    out, i = {}, 0
    for s, rs in like.items():
        out[s] = []
        for r in rs:
            out[s].append(vec[i:i + len(r)])
            i += len(r)
    return out


def _param_list(names: Sequence[str]) -> list[tuple[str, object]]:
    return [(n, p) for n in names for p in get_effect(n).params]


def _values_dict(plist, theta) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for (n, p), v in zip(plist, theta, strict=True):
        out.setdefault(n, {})[p.name] = float(v)
    return out


def _fd_plan(plist, theta):
    """Finite-difference steps, pointing inward at a bound."""
    steps = []
    for (_, p), v in zip(plist, theta, strict=True):
        h = p.fd_step
        steps.append(-h if v + h > p.hi else h)
    return np.asarray(steps)


def _jacobians(problem: _Problem, jobs):
    """For each job (plist, theta, fixed values): its normalised residual at theta and
    the Jacobian d model / d theta (normalised), all jobs in one batched replay."""
    sets, layout = [], []
    for plist, theta, fixed in jobs:
        steps = _fd_plan(plist, theta)
        layout.append((len(sets), steps))
        sets.append({**fixed, **_values_dict(plist, theta)})
        for j in range(len(plist)):
            th = np.array(theta, dtype=float)
            th[j] += steps[j]
            sets.append({**fixed, **_values_dict(plist, th)})
    sims = problem.simulate(sets)
    out = []
    for (first, steps), (plist, _, _) in zip(layout, jobs, strict=True):
        z0 = problem.z(sims, first)
        f0 = _flat(z0)
        # z = (meas - model) / sigma, so d model / d theta = -(zj - z0) / h
        cols = [-(_flat(problem.z(sims, first + 1 + j)) - f0) / steps[j]
                for j in range(len(plist))]
        out.append((z0, np.stack(cols, axis=1) if cols else np.zeros((len(f0), 0))))
    return out


def _jacobian(problem: _Problem, plist, theta, base_values):
    """Normalised residual of theta and its Jacobian (one job of :func:`_jacobians`)."""
    return _jacobians(problem, [(plist, theta, base_values)])[0]


def _sensitive(J) -> np.ndarray:
    """Columns of a Jacobian the logs respond to (a parameter whose change moves no
    signal, e.g. the A/C slope on logs below the A/C-on temperature, is not fitted)."""
    scale = np.linalg.norm(J, axis=0)
    return scale > 1e-12 * max(float(np.max(scale, initial=0.0)), 1e-300)


def _bounded_step(J, r, theta, plist):
    from scipy.optimize import lsq_linear

    lo = np.array([p.lo for _, p in plist]) - theta
    hi = np.array([p.hi for _, p in plist]) - theta
    scale = np.linalg.norm(J, axis=0)
    ok = _sensitive(J)
    delta = np.zeros(len(theta))
    if not np.any(ok):
        return delta, ok
    Js = J[:, ok] / scale[ok]
    res = lsq_linear(Js, r, bounds=(lo[ok] * scale[ok], hi[ok] * scale[ok]))
    delta[ok] = res.x / scale[ok]
    return delta, ok


def _fit_many(problem: _Problem, jobs, iterations: int):
    """Bounded Gauss-Newton for several independent fits at once.

    jobs: list of (names, start values); every fit's Jacobians come from the same
    batched replays (the replay's cost is per step, nearly independent of the
    batch size). Returns per job (theta, plist, z at theta, std).
    """
    state = []
    for names, start in jobs:
        plist = _param_list(names)
        theta = np.array([start[n][p.name] for n, p in plist], dtype=float)
        state.append({"plist": plist, "theta": theta, "z1": None, "J": None,
                      "lo": np.array([p.lo for _, p in plist]),
                      "hi": np.array([p.hi for _, p in plist]),
                      "tol": 1e-3 * np.array([p.fd_step for _, p in plist])})
    for _ in range(iterations):
        active = [st for st in state if st["z1"] is None]
        if not active:
            break
        results = _jacobians(problem, [(st["plist"], st["theta"], {}) for st in active])
        for st, (z_at, J_at) in zip(active, results, strict=True):
            delta, _ = _bounded_step(J_at, _flat(z_at), st["theta"], st["plist"])
            st["J"] = J_at
            if np.all(np.abs(delta) < st["tol"]):  # converged: the residual at theta is final
                st["z1"] = z_at
            else:
                st["theta"] = np.clip(st["theta"] + delta, st["lo"], st["hi"])
    left = [st for st in state if st["z1"] is None]
    if left:
        sims = problem.simulate([_values_dict(st["plist"], st["theta"]) for st in left])
        for i, st in enumerate(left):
            st["z1"] = problem.z(sims, i)
    out = []
    for st in state:
        theta, z1, J = st["theta"], st["z1"], st["J"]
        # parameter uncertainty from the last linearisation, residual variance per
        # effective sample (AR(1) inflation)
        std = np.full(len(theta), float("nan"))
        if J is not None and J.size:
            r1 = _flat(z1)
            n = len(r1)
            ne = sum(_n_eff(z1).values())
            s2 = float(np.dot(r1, r1)) / max(n - len(theta), 1) * n / max(ne, 1.0)
            try:
                cov = np.linalg.pinv(J.T @ J) * s2
                std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
            except np.linalg.LinAlgError:
                pass
        out.append((theta, st["plist"], z1, std, J))
    return out


def diagnose(mapping: Mapping, logs, *, effects: Sequence[str] | None = None,
             threshold: float = 10.0, ambiguity: float = 0.1, max_effects: int = 3,
             candidates: int = 5, iterations: int = 3, dt_s: float = 1.0,
             controls: str = "auto", holdout: str = "every-third", block_s: float = 10.0,
             unexplained_gap: float = UNEXPLAINED_GAP,
             progress: Callable[[str], None] | None = None) -> Diagnosis:
    """Name, fit and check the effects that explain the logs (module doc).

    mapping: the model's vehicle mapping (YAML content, ``extends`` resolved);
    logs: :class:`~evgym.discrepancy.logs.MeasuredLog` objects; effects: the
    candidate names (default: every registered effect that applies).
    unexplained_gap: the gap after the fit above which the residual is reported as
    unexplained, with where it sits (:func:`unexplained_residual`).
    """
    from evgym.discrepancy.effects import effect_names
    from evgym.vehicles.loader import vehicle_from_mapping

    say = progress or (lambda msg: None)
    if isinstance(max_effects, bool) or not isinstance(max_effects, (int, np.integer)) \
            or max_effects < 1:
        raise EvgymUserError(f"max_effects must be an integer >= 1, got {max_effects!r}")
    base = vehicle_from_mapping(mapping, "<model>")
    kind = vehicle_kind(base)
    names = list(effects) if effects is not None else effect_names(base)
    for n in names:
        eff = get_effect(n)
        if not eff.applies_to(base):
            raise EvgymUserError(f"effect '{n}' does not apply to a {kind} vehicle")
    logs = list(logs)
    if not logs:
        raise EvgymUserError("diagnose needs at least one log")
    prepared = prepare_logs(logs, base, dt_s=dt_s, controls=controls, holdout=holdout)
    fit_idx = [i for i, p in enumerate(prepared) if not p.held_out] or list(
        range(len(prepared)))
    fit_logs = [prepared[i] for i in fit_idx]
    signals = tuple(s for s in DIAGNOSIS_SIGNALS[kind]
                    if any(s in p.measured for p in fit_logs))
    if not signals:
        raise EvgymUserError("the logs have none of the signals the diagnosis compares: "
                             f"{', '.join(DIAGNOSIS_SIGNALS[kind])}")

    # nominal residuals and noise levels
    say(f"replaying {len(prepared)} logs with the nominal model")
    nominal = _Problem(mapping, base, prepared, signals, {s: 1.0 for s in signals}, progress)
    sims0 = nominal.simulate([{}])
    raw0 = nominal.z(sims0, 0)
    sigma = {}
    for s in signals:
        rs = [r for i, r in enumerate(_per_log(raw0, prepared, s)) if i in fit_idx and
              r is not None]
        sigma[s] = _noise_sigma(s, rs) if rs else 1.0
    block = max(int(round(block_s / dt_s)), 1)
    problem = _Problem(mapping, base, fit_logs, signals, sigma, progress, block=block)

    current = {n: get_effect(n).current(base) for n in names}
    selected: list[str] = []
    fitted_values: dict[str, dict[str, float]] = {}
    results: list[FittedEffect] = []
    ranking: list[FittedEffect] = []
    z_now = problem.z([sims0[i] for i in fit_idx], 0)  # the nominal replay, fit logs
    for round_no in range(max_effects):
        remaining = [n for n in names if n not in selected]
        if not remaining:
            break
        say(f"round {round_no + 1}: sensitivities of {len(remaining)} effects")
        plist = _param_list(remaining)
        theta0 = np.array([current[n][p.name] for n, p in plist], dtype=float)
        z_at, J = _jacobian(problem, plist, theta0, fitted_values)
        r = _flat(z_at)
        linear = []
        col = 0
        for n in remaining:
            k = len(get_effect(n).params)
            Jn = J[:, col:col + k]
            sub = plist[col:col + k]
            delta, _ = _bounded_step(Jn, r, theta0[col:col + k], sub)
            col += k
            pred = r - Jn @ delta
            gain = float(np.dot(r, r) - np.dot(pred, pred))
            k_fit = int(_sensitive(Jn).sum()) if np.any(Jn) else k
            linear.append((gain, n, _dbic(z_at, _unflat(pred, z_at), k_fit)[0]))
        linear.sort(key=lambda x: x[0], reverse=True)
        say("  linearised: " + ", ".join(f"{n} {lin:.0f}" for _, n, lin in linear[:5]))
        # refine the best few; after the first round only those whose linearised
        # score is positive (screening: later rounds mostly confirm that nothing is left)
        shortlist = [n for g, n, lin in linear[:candidates]
                     if g > 0 and (round_no == 0 or lin > 0)]
        scored = []
        if shortlist:
            say(f"  fitting {', '.join(shortlist)}")
        jobs = [(selected + [n], {**fitted_values, n: current[n]}) for n in shortlist]
        for n, (theta, pl, z1, std, J_fit) in zip(shortlist,
                                                  _fit_many(problem, jobs, iterations),
                                                  strict=True):
            k_n = len(get_effect(n).params)
            # BIC counts the parameters fitted: those the logs respond to
            if J_fit is not None and J_fit.shape[1] >= k_n:
                k_n = max(int(_sensitive(J_fit)[-k_n:].sum()), 1)
            score, explained = _dbic(z_now, z1, k_n)
            scored.append((score, n, _values_dict(pl, theta), _values_dict(pl, std),
                           explained, z1))
        scored.sort(key=lambda t: t[0], reverse=True)
        round_rank = [FittedEffect(n, vals[n], sd[n], sc, ex)
                      for sc, n, vals, sd, ex, _ in scored]
        # the rest of the candidates: linear score only (not refined)
        for _, n, _ in [x for x in linear if x[1] not in shortlist]:
            round_rank.append(FittedEffect(n, dict(current[n]), {}, float("-inf"), 0.0))
        if round_no == 0:
            ranking = round_rank
        if not scored or scored[0][0] <= threshold:
            break
        best_score, best, vals, sd, explained, z1 = scored[0]
        amb = [n for sc, n, *_ in scored[1:]
               if sc > threshold and sc >= best_score - ambiguity * abs(best_score)]
        say(f"  named {best} (dBIC {best_score:.1f})")
        selected.append(best)
        fitted_values = {m: vals[m] for m in selected}
        for fe in results:  # joint refit moved the earlier ones
            fe.params = vals[fe.name]
            fe.std = sd[fe.name]
        results.append(FittedEffect(best, vals[best], sd[best], best_score, explained, amb))
        z_now = z1

    from evgym.vehicles.loader import vehicle_from_mapping as build

    mapping_after = apply_effects(mapping, base, fitted_values) if fitted_values else dict(
        mapping)
    after = build(mapping_after, "<fitted>")
    # before / after on every log (one batch of two)
    say("replaying every log with the fitted model")
    per_log, res_before, res_after, regimes = [], {}, {}, {}
    pow_before, pow_after = {}, {}
    both = stack_params([base, after])
    record = tuple(dict.fromkeys([*signals, "batt_current_a", "batt_voltage_v"]))
    sims, _ = run_logs(both, [p.inputs for p in prepared], 2, record=record)
    for p, sig in zip(prepared, sims, strict=True):
        m0 = {s: sig[s][0] for s in signals}
        m1 = {s: sig[s][1] for s in signals}
        lhv = base.engine.fuel_lhv_j_per_kg if kind == "volt" else None
        e0 = energy_errors(kind, p.measured, m0, p.inputs.dt_s, lhv)
        e1 = energy_errors(kind, p.measured, m1, p.inputs.dt_s, lhv)
        res_before[p.name] = {s: p.measured[s] - m0[s] for s in signals if s in p.measured}
        res_after[p.name] = {s: p.measured[s] - m1[s] for s in signals if s in p.measured}
        regimes[p.name] = p.regimes
        p_meas = p.measured["batt_current_a"] * p.measured["batt_voltage_v"]
        pow_before[p.name] = p_meas - sig["batt_current_a"][0] * sig["batt_voltage_v"][0]
        pow_after[p.name] = p_meas - sig["batt_current_a"][1] * sig["batt_voltage_v"][1]
        per_log.append({
            "name": p.name, "source": p.source, "held_out": p.held_out,
            "hvac_check": p.hvac_check,
            "ambient_c": float(np.mean(p.inputs.ambient_c)),
            "energy_error_before": e0, "energy_error_after": e1,
            "rms_before": {s: float(np.sqrt(np.mean(v ** 2))) for s, v in
                           res_before[p.name].items()},
            "rms_after": {s: float(np.sqrt(np.mean(v ** 2))) for s, v in
                          res_after[p.name].items()},
        })
    key = ENERGY_SIGNAL[kind]
    _held_out_checks(mapping, base, prepared, results, signals, kind, say)

    def gap(which):
        vals = [d[which][key] for d in per_log if d["held_out"] or not any(
            x["held_out"] for x in per_log)]
        vals = [v for v in vals if np.isfinite(v)]
        return float(np.sqrt(np.mean(np.square(vals)))) if vals else float("nan")

    def signal_gap(which):
        out = {}
        for s in signals:
            vals = [d[which][s] for d in per_log if s in d[which] and (
                d["held_out"] or not any(x["held_out"] for x in per_log))]
            if vals:
                out[s] = float(np.sqrt(np.mean(np.square(vals))))
        return out

    def named_gap(which, key):
        vals = [d[which].get(key, float("nan")) for d in per_log if d["held_out"] or not any(
            x["held_out"] for x in per_log)]
        vals = [v for v in vals if np.isfinite(v)]
        return float(np.sqrt(np.mean(np.square(vals)))) if vals else float("nan")

    keys = ("energy", "battery energy", "fuel") if kind == "volt" else ("energy",
                                                                       "battery energy")
    return Diagnosis(
        energy_gaps={k: (named_gap("energy_error_before", k), named_gap("energy_error_after", k))
                     for k in keys},
        signal_gap_before=signal_gap("rms_before"), signal_gap_after=signal_gap("rms_after"),
        vehicle=base.name, kind=kind, selected=results, ranking=ranking,
        gap_before=gap("energy_error_before"), gap_after=gap("energy_error_after"),
        per_log=per_log, signals=signals, threshold=threshold, mapping_after=mapping_after,
        residuals_before=res_before, residuals_after=res_after, regimes=regimes,
        power_before=pow_before, power_after=pow_after, unexplained_gap=unexplained_gap,
        holdout=("held-out logs" if any(p.held_out for p in prepared)
                 else "none: in-sample gap, on the fitting logs"))


# regime -> (label, lower, upper) bins, in the regime's SI unit (speed m/s, accel m/s^2)
REGIME_BINS = {
    "speed_mps": [("standstill", -1.0, 0.05), ("0-18 km/h", 0.05, 5.0),
                  ("18-36 km/h", 5.0, 10.0), ("36-72 km/h", 10.0, 20.0),
                  ("72-108 km/h", 20.0, 30.0), (">108 km/h", 30.0, np.inf)],
    "accel_mps2": [("braking (< -0.1 m/s2)", -np.inf, -0.1), ("steady", -0.1, 0.1),
                   ("accelerating (> 0.1 m/s2)", 0.1, np.inf)],
    "grade": [("downhill < -4 %", -np.inf, -0.04), ("-4..-1 %", -0.04, -0.01),
              ("flat -1..+1 %", -0.01, 0.01), ("+1..+4 %", 0.01, 0.04),
              ("uphill > +4 %", 0.04, np.inf)],
    "ambient_c": [("< 0 C", -np.inf, 0.0), ("0-10 C", 0.0, 10.0), ("10-20 C", 10.0, 20.0),
                  ("20-30 C", 20.0, 30.0), (">= 30 C", 30.0, np.inf)],
    "engine_on": [("engine off", -0.5, 0.5), ("engine on", 0.5, 1.5)],
    "time_since_start_s": [("0-60 s", -np.inf, 60.0), ("60-300 s", 60.0, 300.0),
                           ("300-600 s", 300.0, 600.0), (">= 600 s", 600.0, np.inf)],
}


def binned_residuals(diag: Diagnosis, signal: str) -> dict[str, list[dict]]:
    """Mean residual of ``signal`` per regime bin over all logs, before and after.

    Regimes: speed, acceleration sign, ambient temperature, engine state (Volt)
    and time since the log's start; bins with no step are left out.
    """
    out: dict[str, list[dict]] = {}
    for regime, bins in REGIME_BINS.items():
        x, rb, ra = [], [], []
        for name, reg in diag.regimes.items():
            if regime not in reg or signal not in diag.residuals_before.get(name, {}):
                continue
            x.append(np.asarray(reg[regime], dtype=float))
            rb.append(diag.residuals_before[name][signal])
            ra.append(diag.residuals_after[name][signal])
        if not x:
            continue
        x, rb, ra = np.concatenate(x), np.concatenate(rb), np.concatenate(ra)
        rows = []
        for label, lo, hi in bins:
            m = (x >= lo) & (x < hi)
            if np.any(m):
                rows.append({"bin": label, "steps": int(m.sum()),
                             "mean_before": float(rb[m].mean()),
                             "mean_after": float(ra[m].mean())})
        out[regime] = rows
    return out


def _per_log(z, prepared, s):
    """Residual list of signal s aligned with ``prepared`` (None where missing)."""
    it = iter(z[s])
    return [next(it) if s in p.measured else None for p in prepared]


def _held_out_checks(mapping, base, prepared, results, signals, kind, say) -> None:
    """Check each named effect on the held-out logs: the model with the effects named
    up to it against the one without it, on the effect's gap signal (the energy
    error's RMS over the held-out logs, or the RMS residual of the signal it moves).
    A fit on the fitting logs can follow something that is not that effect (a
    discrepancy that happens to correlate with its driver there); then it does not
    carry over and ``confirmed`` is False. Nothing held out: no check (None)."""
    from evgym.vehicles.loader import vehicle_from_mapping as build

    held = [p for p in prepared if p.held_out]
    if not results:
        return
    if not held:
        for fe in results:
            fe.held_out = {"confirmed": None, "reason": "no held-out logs"}
        return
    say(f"checking {len(results)} named effect(s) on {len(held)} held-out logs")
    vals = {fe.name: fe.params for fe in results}
    models = [base] + [build(apply_effects(mapping, base, {n: vals[n] for n in
                                                           [f.name for f in results[:k]]}),
                             "<check>") for k in range(1, len(results) + 1)]
    record = tuple(dict.fromkeys([*signals, "batt_current_a", "batt_voltage_v"]))
    sims, _ = run_logs(stack_params(models), [p.inputs for p in held], len(models),
                       record=record)
    lhv = base.engine.fuel_lhv_j_per_kg if kind == "volt" else None

    def metric(member: int, target: str) -> float:
        vals_ = []
        for p, sig in zip(held, sims, strict=True):
            model = {s: sig[s][member] for s in record}
            if target == "energy":
                vals_.append(energy_errors(kind, p.measured, model, p.inputs.dt_s,
                                           lhv).get(ENERGY_SIGNAL[kind], float("nan")))
            elif target in p.measured:
                vals_.append(float(np.sqrt(np.mean((p.measured[target] - model[target]) ** 2))))
        vals_ = [v for v in vals_ if np.isfinite(v)]
        return float(np.sqrt(np.mean(np.square(vals_)))) if vals_ else float("nan")

    for k, fe in enumerate(results, 1):
        target = get_effect(fe.name).gap_signal
        before, after = metric(k - 1, target), metric(k, target)
        ok = bool(after < before) if np.isfinite(before) and np.isfinite(after) else None
        fe.held_out = {"signal": target, "before": before, "after": after, "confirmed": ok}


# regimes the unexplained residual is located in (the speed, grade, temperature;
# acceleration and time since start too)
UNEXPLAINED_REGIMES = ("speed_mps", "grade", "ambient_c", "accel_mps2", "time_since_start_s")


def _power_bins(diag: Diagnosis, regime: str) -> list[dict]:
    x, rb, ra = [], [], []
    for name, reg in diag.regimes.items():
        if regime not in reg or name not in diag.power_after:
            continue
        x.append(np.asarray(reg[regime], dtype=float))
        rb.append(diag.power_before[name])
        ra.append(diag.power_after[name])
    if not x:
        return []
    x, rb, ra = np.concatenate(x), np.concatenate(rb), np.concatenate(ra)
    total = float(np.sum(np.abs(ra))) or 1.0
    rows = []
    for label, lo, hi in REGIME_BINS[regime]:
        m = (x >= lo) & (x < hi)
        if np.any(m):
            rows.append({"bin": label, "steps": int(m.sum()),
                         "mean_before_w": float(rb[m].mean()),
                         "mean_after_w": float(ra[m].mean()),
                         "rms_after_w": float(np.sqrt(np.mean(ra[m] ** 2))),
                         "share_abs_after": float(np.sum(np.abs(ra[m])) / total)})
    return rows


def _power_windows(diag: Diagnosis, n: int = N_WINDOWS) -> list[dict]:
    """The ``n`` windows of WINDOW_S with the largest mean |power residual| after the fit."""
    cands = []
    for d in diag.per_log:
        name = d["name"]
        if name not in diag.power_after:
            continue
        r = diag.power_after[name]
        reg = diag.regimes[name]
        dt = float(np.median(np.diff(reg["time_since_start_s"]))) if len(r) > 1 else 1.0
        w = max(int(round(WINDOW_S / max(dt, 1e-9))), 1)
        for i in range(0, max(len(r) - w + 1, 1), w):
            sl = slice(i, i + w)
            cands.append({"log": name, "start_s": float(reg["time_since_start_s"][sl][0] - dt),
                          "end_s": float(reg["time_since_start_s"][sl][-1]),
                          "mean_after_w": float(np.mean(r[sl])),
                          "mean_speed_kph": float(3.6 * np.mean(reg["speed_mps"][sl])),
                          "mean_grade_pct": float(100 * np.mean(reg["grade"][sl]))
                          if "grade" in reg else float("nan")})
    cands.sort(key=lambda c: abs(c["mean_after_w"]), reverse=True)
    return cands[:n]


def unexplained_residual(diag: Diagnosis) -> dict:
    """What the fit leaves: the gap after it and where the residual sits.

    ``material`` is true when the gap after the fit (held-out, or in sample) is above
    ``diag.unexplained_gap``: the logs then hold a discrepancy that the named effects
    (or, with nothing named, no effect of the library) explain. ``bins``: the battery
    power residual (measured - model, W) by speed, grade, ambient temperature,
    acceleration and time since start (mean before and after the fit, RMS after, and
    the bin's share of the summed |residual| after); ``windows``: the 60 s windows
    with the largest mean residual after, with the log and time. ``flat_grade`` is
    true when no log has a grade outside -1..+1 %: a log without altitude (or a flat
    route) cannot locate a residual by grade.
    """
    gap = diag.gap_after
    material = bool(np.isfinite(gap) and gap > diag.unexplained_gap)
    grades = [np.asarray(r["grade"]) for r in diag.regimes.values() if "grade" in r]
    flat = bool(grades) and all(np.all(np.abs(g) < 0.01) for g in grades)
    confirmed = [fe.name for fe in diag.selected if fe.confirmed is not False]
    refuted = [fe.name for fe in diag.selected if fe.confirmed is False]
    if not material:
        verdict = "explained" if diag.selected else "no discrepancy beyond the threshold"
    elif confirmed:
        verdict = "partly explained: a residual remains after the named effects"
    elif refuted:
        verdict = ("unexplained: no library effect explains it (the named ones do not hold "
                   "on the held-out logs)")
    else:
        verdict = "unexplained: no library effect explains it"
    return {
        "material": material, "verdict": verdict, "gap_after": gap,
        "threshold": diag.unexplained_gap, "named": diag.selected_names,
        "confirmed": confirmed, "not_confirmed": refuted,
        "signal": "battery power residual (measured - model) [W]", "flat_grade": flat,
        "bins": {r: _power_bins(diag, r) for r in UNEXPLAINED_REGIMES},
        "windows": _power_windows(diag),
    }
