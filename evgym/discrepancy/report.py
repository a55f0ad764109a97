"""Report of a discrepancy diagnosis: Markdown tables and residual plots.

:func:`write_report` turns a :class:`~evgym.discrepancy.diagnose.Diagnosis`
into ``report.md`` plus three PNGs linked from it:

- ``residual_time.png``: residual (measured - model) of the main signals against
  time, before and after the fit, for up to four logs (held-out ones first);
- ``residual_driver.png``: the residual against the regime variable the first
  selected effect follows (``Effect.driver``). For ambient temperature this is
  the per-log relative energy error against the log's mean ambient temperature
  with a least-squares trend line before and after (the style of
  bolt_bev_model_validated Fig. 15): a missing temperature effect shows as a
  slope that the fit flattens. For a per-step driver the residual is averaged
  in bins of the driver;
- ``energy_error.png``: per-log relative cumulative energy error before and
  after, held-out logs hatched.

Plots are drawn on :class:`matplotlib.figure.Figure` objects with the Agg
canvas, without :mod:`matplotlib.pyplot` (as :mod:`evgym.report` does), so
writing a report never changes the backend of an interactive session.
matplotlib is imported inside the plotting functions only.

Units are converted here, at the edge: fractions to %, speed to km/h.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from evgym.discrepancy.schema import COLUMNS

__all__ = ["write_report", "trend_slope", "main_signals", "driver_of"]

# Energy error shown first in the per-log table and plots, by vehicle kind (the keys
# of Diagnosis.per_log[i]["energy_error_*"]). Not the gap's for the Volt: its gap is
# the fuel + battery energy error (diagnose.ENERGY_SIGNAL, ENERGY_LABEL).
_ENERGY_KEY = {"bev": "battery energy", "volt": "fuel"}

# Residuals plotted, by vehicle kind, in this order (those not compared are skipped).
_MAIN_SIGNALS = {
    "bev": ("batt_current_a",),
    "volt": ("fuel_rate_gps", "batt_current_a"),
}

# Per-step regime variables: (axis label, factor from SI to the plotted unit).
_DRIVER_AXIS = {
    "speed_mps": ("speed [km/h]", 3.6),
    "accel_mps2": ("acceleration [m/s²]", 1.0),
    "ambient_c": ("ambient temperature [°C]", 1.0),
    "time_since_start_s": ("time since start [s]", 1.0),
    "engine_on": ("engine on [-]", 1.0),
}
_FALLBACK_DRIVER = "time_since_start_s"
N_BINS = 15
MIN_PER_BIN = 3
MAX_TIME_LOGS = 4

_BEFORE = {"color": "tab:red", "label": "before"}
_AFTER = {"color": "tab:blue", "label": "after"}


# --------------------------------------------------------------------------- helpers


def trend_slope(x: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares slope dy/dx of a straight line through (x, y).

    Pairs with a non-finite member are dropped; NaN when fewer than two distinct
    x values remain.
    """
    xa = np.asarray(x, dtype=float).ravel()
    ya = np.asarray(y, dtype=float).ravel()
    if xa.shape != ya.shape:
        raise ValueError(f"trend_slope: x and y differ in length ({xa.size} vs {ya.size})")
    ok = np.isfinite(xa) & np.isfinite(ya)
    xa, ya = xa[ok], ya[ok]
    if np.unique(xa).size < 2:
        return float("nan")
    dx = xa - xa.mean()
    return float(np.dot(dx, ya - ya.mean()) / np.dot(dx, dx))


def _trend_line(x, y) -> tuple[float, float]:
    """(slope, intercept) of the least-squares line; NaNs when undefined."""
    xa = np.asarray(x, dtype=float)
    ya = np.asarray(y, dtype=float)
    ok = np.isfinite(xa) & np.isfinite(ya)
    slope = trend_slope(xa[ok], ya[ok])
    if not math.isfinite(slope):
        return slope, float("nan")
    return slope, float(ya[ok].mean() - slope * xa[ok].mean())


def main_signals(diag) -> list[str]:
    """Signals whose residuals are plotted: battery current (BEV), fuel rate and
    battery current (Volt), of those the diagnosis compared; else the first one."""
    signals = list(diag.signals)
    out = [s for s in _MAIN_SIGNALS.get(diag.kind, ()) if s in signals]
    return out or signals[:1]


def driver_of(diag) -> str:
    """Regime variable of the first selected effect (``ambient_c`` if none or unknown)."""
    if not diag.selected:
        return "ambient_c"
    try:
        from evgym.discrepancy.effects import get_effect

        return str(get_effect(diag.selected[0].name).driver)
    except (ValueError, AttributeError):
        return "ambient_c"


def _energy_keys(diag) -> list[str]:
    """Energy-error keys present in the per-log results, the gap's own key first."""
    keys: list[str] = []
    first = _ENERGY_KEY.get(diag.kind)
    for d in diag.per_log:
        for which in ("energy_error_before", "energy_error_after"):
            for k in d.get(which, {}) or {}:
                if k not in keys:
                    keys.append(k)
    if first in keys:
        keys.remove(first)
        keys.insert(0, first)
    return keys


def _energy_pct(d: dict, which: str, key: str) -> float:
    v = (d.get(which) or {}).get(key)
    return 100.0 * float(v) if v is not None else float("nan")


def _unit(signal: str) -> str:
    col = COLUMNS.get(signal)
    return col.unit if col is not None else ""


def _signal_label(signal: str) -> str:
    col = COLUMNS.get(signal)
    name = col.doc if col is not None else signal
    unit = _unit(signal)
    return f"{name} [{unit}]" if unit else name


def _ordered_logs(diag) -> list[dict]:
    """Per-log results, held-out logs first (otherwise in their original order)."""
    return sorted(diag.per_log, key=lambda d: not d.get("held_out", False))


def _time_axis(diag, name: str, n: int) -> tuple[np.ndarray, bool]:
    """Step-end times since the log start, and whether they came from the log
    (else steps are counted, which is seconds at the default 1 s step)."""
    t = (diag.regimes.get(name) or {}).get("time_since_start_s")
    if t is not None and len(t) == n:
        return np.asarray(t, dtype=float), True
    return np.arange(1, n + 1, dtype=float), False


def _figure(width_in: float, height_in: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _fmt(v: float, spec: str = ".2f") -> str:
    return format(v, spec) if v is not None and math.isfinite(v) else "n/a"


def _md(text) -> str:
    return str(text).replace("|", "\\|")


# --------------------------------------------------------------------------- plots


def plot_residual_time(diag, path: str | os.PathLike) -> Path:
    """Residual vs time of the main signals, before and after, one row per log."""
    signals = main_signals(diag)
    logs = [d for d in _ordered_logs(diag) if d["name"] in diag.residuals_before][
        :MAX_TIME_LOGS]
    n_rows, n_cols = max(len(logs), 1), max(len(signals), 1)
    fig = _figure(6.0 * n_cols + 1.0, 2.2 * n_rows + 0.6)
    axes = fig.subplots(n_rows, n_cols, squeeze=False)
    if not logs or not signals:
        axes[0, 0].text(0.5, 0.5, "no residuals to plot", ha="center", va="center",
                        transform=axes[0, 0].transAxes)
    counted = False
    for i, d in enumerate(logs):
        name = d["name"]
        for j, s in enumerate(signals):
            ax = axes[i, j]
            before = diag.residuals_before.get(name, {}).get(s)
            after = diag.residuals_after.get(name, {}).get(s)
            if before is None and after is None:
                ax.text(0.5, 0.5, f"{s} not logged", ha="center", va="center",
                        transform=ax.transAxes, fontsize=8)
            for r, style, lw in ((before, _BEFORE, 1.3), (after, _AFTER, 0.7)):
                if r is None:
                    continue
                r = np.asarray(r, dtype=float)
                t, from_log = _time_axis(diag, name, len(r))
                counted |= not from_log
                ax.plot(t, r, lw=lw, alpha=0.8, **style)
            ax.axhline(0.0, color="0.3", lw=0.5)
            ax.grid(True, lw=0.3, alpha=0.6)
            held = " (held out)" if d.get("held_out") else ""
            ax.set_title(f"{name}{held}, {_fmt(d.get('ambient_c', float('nan')), '.1f')} °C",
                         loc="left", fontsize=9)
            ax.set_ylabel(f"{s} residual [{_unit(s)}]", fontsize=8)
            if i == n_rows - 1:
                ax.set_xlabel("time [s]" + (" (1 s steps assumed)" if counted else ""))
            if i == 0 and j == 0:
                ax.legend(loc="upper right", fontsize=8, ncol=2)
    fig.suptitle(f"{diag.vehicle}: residual (measured - model) vs time", fontsize=10)
    fig.savefig(path, dpi=110)
    return Path(path)


def _ambient_panel(ax, diag, key: str) -> dict[str, float]:
    """Per-log relative energy error vs mean ambient, with trend lines; slopes %/K."""
    amb = np.array([float(d.get("ambient_c", np.nan)) for d in diag.per_log])
    held = np.array([bool(d.get("held_out")) for d in diag.per_log])
    slopes = {}
    finite_amb = amb[np.isfinite(amb)]
    span = (np.array([finite_amb.min(), finite_amb.max()]) if finite_amb.size else None)
    for which, style, marker in (("energy_error_before", _BEFORE, "o"),
                                 ("energy_error_after", _AFTER, "s")):
        err = np.array([_energy_pct(d, which, key) for d in diag.per_log])
        slope, icpt = _trend_line(amb, err)
        slopes[which] = slope
        label = f"{style['label']} (trend {_fmt(slope, '+.3f')} %/K)"
        ax.scatter(amb[~held], err[~held], marker=marker, color=style["color"], s=36,
                   label=label, zorder=3)
        if np.any(held):
            ax.scatter(amb[held], err[held], marker=marker, facecolors="none",
                       edgecolors=style["color"], s=60, lw=1.5, zorder=3,
                       label=f"{style['label']}, held out")
        if span is not None and math.isfinite(slope):
            ax.plot(span, icpt + slope * span, color=style["color"], lw=1.2, ls="--")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel(_DRIVER_AXIS["ambient_c"][0])
    ax.set_ylabel(f"{key} error (model - measured) / measured [%]")
    ax.grid(True, lw=0.3, alpha=0.6)
    ax.legend(fontsize=8)
    return slopes


def _bin_means(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centres, means, counts) of y in bins of x: one bin per value when x takes at
    most 20 values, else N_BINS equal bins between its 1st and 99th percentiles."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    values = np.unique(x)
    if values.size <= 20:
        idx = np.searchsorted(values, x)
        centres = values
    else:
        lo, hi = np.percentile(x, [1.0, 99.0])
        if not hi > lo:
            lo, hi = float(x.min()), float(x.max())
        edges = np.linspace(lo, hi, N_BINS + 1)
        idx = np.clip(np.digitize(x, edges) - 1, 0, N_BINS - 1)
        centres = 0.5 * (edges[1:] + edges[:-1])
    counts = np.bincount(idx, minlength=centres.size).astype(float)
    sums = np.bincount(idx, weights=y, minlength=centres.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(counts > 0, sums / counts, np.nan)
    means[counts < MIN_PER_BIN] = np.nan
    return centres, means, counts


def _pooled(diag, residuals, signal: str, driver: str):
    xs, ys = [], []
    for name, per_signal in residuals.items():
        r = per_signal.get(signal)
        x = (diag.regimes.get(name) or {}).get(driver)
        if r is None or x is None:
            continue
        n = min(len(r), len(x))
        xs.append(np.asarray(x[:n], dtype=float))
        ys.append(np.asarray(r[:n], dtype=float))
    if not xs:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(xs), np.concatenate(ys)


def _regime_driver(diag, driver: str) -> str:
    """The driver if every log's regimes carry it, else time since start."""
    if diag.regimes and all(driver in (diag.regimes.get(d["name"]) or {})
                            for d in diag.per_log if d["name"] in diag.regimes):
        return driver
    return _FALLBACK_DRIVER


def plot_residual_driver(diag, path: str | os.PathLike) -> dict:
    """Residual vs the winning effect's driver; returns what was plotted:
    ``driver`` (the effect's), ``plotted`` (the x variable) and, for ambient,
    ``slope_before`` / ``slope_after`` in %/K."""
    driver = driver_of(diag)
    info: dict = {"driver": driver}
    if driver == "ambient_c":
        key = (_energy_keys(diag) or [_ENERGY_KEY.get(diag.kind, "battery energy")])[0]
        fig = _figure(7.0, 4.6)
        ax = fig.add_subplot(1, 1, 1)
        slopes = _ambient_panel(ax, diag, key)
        ax.set_title(f"{diag.vehicle}: per-log {key} error vs mean ambient temperature",
                     loc="left", fontsize=10)
        info.update(plotted="ambient_c", energy_key=key,
                    slope_before=slopes["energy_error_before"],
                    slope_after=slopes["energy_error_after"])
        fig.savefig(path, dpi=110)
        return info

    x_name = _regime_driver(diag, driver)
    info["plotted"] = x_name
    label, factor = _DRIVER_AXIS.get(x_name, (x_name, 1.0))
    signals = main_signals(diag)
    fig = _figure(6.0 * max(len(signals), 1) + 0.5, 4.4)
    axes = fig.subplots(1, max(len(signals), 1), squeeze=False)[0]
    for ax, s in zip(axes, signals, strict=True):
        for residuals, style, marker in ((diag.residuals_before, _BEFORE, "o"),
                                         (diag.residuals_after, _AFTER, "s")):
            x, y = _pooled(diag, residuals, s, x_name)
            centres, means, _ = _bin_means(x, y)
            ax.plot(centres * factor, means, marker=marker, ms=4, lw=1.2, **style)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel(label)
        ax.set_ylabel(f"mean {s} residual [{_unit(s)}]")
        ax.grid(True, lw=0.3, alpha=0.6)
        ax.legend(fontsize=8)
    note = "" if x_name == driver else f" ({driver} is not a regime variable)"
    fig.suptitle(f"{diag.vehicle}: residual binned by {label.split(' [')[0]}{note}",
                 fontsize=10)
    fig.savefig(path, dpi=110)
    return info


def plot_energy_error(diag, path: str | os.PathLike) -> Path:
    """Grouped bars of the per-log relative energy error before / after, in %."""
    keys = _energy_keys(diag) or [_ENERGY_KEY.get(diag.kind, "battery energy")]
    logs = diag.per_log
    n = len(logs)
    fig = _figure(max(5.0, 0.9 * n + 2.5), 3.4 * len(keys) + 0.4)
    axes = fig.subplots(len(keys), 1, squeeze=False)[:, 0]
    x = np.arange(n, dtype=float)
    w = 0.38
    names = [d["name"] + ("\n(held out)" if d.get("held_out") else "") for d in logs]
    for ax, key in zip(axes, keys, strict=True):
        for which, style, off in (("energy_error_before", _BEFORE, -w / 2),
                                  ("energy_error_after", _AFTER, w / 2)):
            vals = np.array([_energy_pct(d, which, key) for d in logs])
            bars = ax.bar(x + off, np.nan_to_num(vals), width=w, color=style["color"],
                          alpha=0.85, label=style["label"], edgecolor="k", lw=0.4)
            for bar, d in zip(bars, logs, strict=True):
                if d.get("held_out"):
                    bar.set_hatch("//")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xticks(x)
        ax.set_xticklabels(names, fontsize=8, rotation=30 if n > 6 else 0,
                           ha="right" if n > 6 else "center")
        ax.set_ylabel(f"{key} error [%]")
        ax.grid(True, axis="y", lw=0.3, alpha=0.6)
        ax.legend(fontsize=8, title="hatched: held out", title_fontsize=7)
    axes[0].set_title(f"{diag.vehicle}: relative cumulative energy error per log "
                      "(model - measured) / measured", loc="left", fontsize=10)
    fig.savefig(path, dpi=110)
    return Path(path)


# --------------------------------------------------------------------------- markdown


def _effect_meta(name: str):
    try:
        from evgym.discrepancy.effects import get_effect

        return get_effect(name)
    except ValueError:
        return None


def _params_text(fe) -> str:
    eff = _effect_meta(fe.name)
    units = {p.name: p.unit for p in eff.params} if eff is not None else {}
    parts = []
    for k, v in fe.params.items():
        sd = (fe.std or {}).get(k)
        unit = units.get(k, "")
        unit = "" if unit in ("", "-") else f" {unit}"
        pm = f" ± {sd:.3g}" if sd is not None and math.isfinite(sd) else ""
        parts.append(f"{k} = {v:.4g}{pm}{unit}")
    return "; ".join(parts) if parts else "—"


def _score_text(score: float) -> str:
    if score == float("-inf"):
        return "not refined"
    return _fmt(score, ".1f")


def _check_text(fe) -> str:
    h = getattr(fe, "held_out", None) or {}
    if h.get("confirmed") is None:
        return "— (nothing held out)" if h else "—"
    sig, b, a = h["signal"], h["before"], h["after"]
    vals = (f"{100 * b:.2f} -> {100 * a:.2f} %" if sig == "energy"
            else f"{b:.4g} -> {a:.4g} {_unit(sig)}")
    return f"{'confirmed' if h['confirmed'] else 'NOT confirmed'} ({sig} {vals})"


def _effects_section(diag) -> list[str]:
    thr = diag.threshold
    lines = ["## Effects", ""]
    if not diag.selected:
        lines += [f"**Result:** no effect explains the residual beyond noise "
                  f"(threshold dBIC > {thr:g}).", ""]
    else:
        lines += [f"Named (dBIC > {thr:g}, forward selection; parameters from the final "
                  "joint fit):", "",
                  "| round | effect | dBIC | parameters | explained | ambiguous with | "
                  "held-out check | summary |",
                  "|---:|---|---:|---|---:|---|---|---|"]
        for i, fe in enumerate(diag.selected, 1):
            eff = _effect_meta(fe.name)
            lines.append(
                f"| {i} | **{_md(fe.name)}** | {_score_text(fe.score)} | "
                f"{_md(_params_text(fe))} | {_fmt(100 * fe.explained, '.1f')} % | "
                f"{_md(', '.join(fe.ambiguous_with) or '—')} | {_md(_check_text(fe))} | "
                f"{_md(eff.summary if eff is not None else '')} |")
        lines += ["", "Held-out check: the held-out gap of the effect's signal (energy "
                  "error RMS, or the RMS residual of the signal it moves) without and with "
                  "it; an effect whose gap does not shrink there is *not confirmed*: the fit "
                  "followed something else on the fitting logs.", ""]
    selected_round = {fe.name: i for i, fe in enumerate(diag.selected, 1)}
    # the first-round entries carry no alternatives; the named ones do
    ambiguous = {fe.name: list(fe.ambiguous_with) for fe in diag.selected}
    lines += ["### Ranking of the first round", "",
              f"Every candidate, best first. Effects above the threshold line "
              f"(dBIC > {thr:g}) pass; \"not refined\" ones were dropped by the linear "
              "screen (parameters shown at their model values). ✓ marks the named "
              "effects (the round in which they were named).", "",
              "| rank | effect | named | dBIC | parameters | explained | ambiguous with |",
              "|---:|---|:---:|---:|---|---:|---|"]
    line_drawn = False
    for rank, fe in enumerate(diag.ranking, 1):
        if not line_drawn and not (fe.score > thr):
            lines.append(f"| | *threshold dBIC = {thr:g}* | | | | | |")
            line_drawn = True
        mark = f"✓ ({selected_round[fe.name]})" if fe.name in selected_round else ""
        refined = fe.score != float("-inf")
        lines.append(
            f"| {rank} | {_md(fe.name)} | {mark} | {_score_text(fe.score)} | "
            f"{_md(_params_text(fe)) if refined else '—'} | "
            f"{_fmt(100 * fe.explained, '.1f') + ' %' if refined else '—'} | "
            f"{_md(', '.join(fe.ambiguous_with or ambiguous.get(fe.name, [])) or '—')} |")
    if not line_drawn:
        lines.append(f"| | *threshold dBIC = {thr:g}* | | | | | |")
    missing = [n for n in selected_round if n not in {fe.name for fe in diag.ranking}]
    if missing:
        lines += ["", f"Named but not in the first-round ranking: {', '.join(missing)}."]
    lines.append("")
    return lines


def _per_log_section(diag) -> list[str]:
    keys = _energy_keys(diag)
    signals = list(diag.signals)
    head = ["log", "held out", "ambient [°C]"]
    for k in keys:
        head += [f"{k} error before [%]", f"{k} error after [%]"]
    for s in signals:
        u = _unit(s)
        u = f" [{u}]" if u else ""
        head += [f"RMS {s} before{u}", f"RMS {s} after{u}"]
    align = ["---", ":---:", "---:"] + ["---:"] * (len(head) - 3)
    lines = ["## Per log", "",
             "Energy error: relative cumulative error (model - measured) / measured "
             "(bev_calibration_from_can eq. 17). RMS: of the residual measured - model.", "",
             "| " + " | ".join(head) + " |", "|" + "|".join(align) + "|"]
    for d in _ordered_logs(diag):
        row = [_md(d["name"]), "yes" if d.get("held_out") else "",
               _fmt(float(d.get("ambient_c", float("nan"))), ".1f")]
        for k in keys:
            row += [_fmt(_energy_pct(d, "energy_error_before", k), "+.2f"),
                    _fmt(_energy_pct(d, "energy_error_after", k), "+.2f")]
        for s in signals:
            for which in ("rms_before", "rms_after"):
                v = (d.get(which) or {}).get(s)
                row.append(_fmt(float(v), ".4g") if v is not None else "—")
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    return lines


def _regime_section(diag) -> list[str]:
    """Mean residual by regime (speed, acceleration sign, ambient, engine, time)."""
    from evgym.discrepancy.diagnose import binned_residuals

    lines = ["## Residuals by regime", "",
             "Mean residual (measured - model) over all logs' steps in each bin.", ""]
    for signal in main_signals(diag):
        unit = _unit(signal)
        lines += [f"**{signal}** [{unit}]", "",
                  "| regime | bin | steps | mean before | mean after |",
                  "|---|---|---:|---:|---:|"]
        for regime, rows in binned_residuals(diag, signal).items():
            for r in rows:
                lines.append(f"| {regime} | {r['bin']} | {r['steps']} | "
                             f"{r['mean_before']:.4g} | {r['mean_after']:.4g} |")
        lines.append("")
    return lines


_REGIME_NAMES = {"speed_mps": "speed", "grade": "grade", "ambient_c": "ambient",
                 "accel_mps2": "acceleration", "time_since_start_s": "time since start"}


def _unexplained_section(diag) -> list[str]:
    """What the fit leaves and where it sits (diagnose.unexplained_residual)."""
    from evgym.discrepancy.diagnose import unexplained_residual

    u = unexplained_residual(diag)
    gap = 100.0 * u["gap_after"]
    lines = ["## Residual left", ""]
    if not u["material"]:
        lines += [f"Gap after the fit {_fmt(gap)} %, within {100 * u['threshold']:g} %: "
                  f"{u['verdict']}.", ""]
        return lines
    named = ", ".join(u["named"])
    if u.get("not_confirmed"):
        named += (f" ({', '.join(u['not_confirmed'])} not confirmed on the held-out logs, "
                  "see Effects)")
    lines += [f"**{u['verdict'][0].upper() + u['verdict'][1:]}.** The gap after the fit is "
              f"{_fmt(gap)} % (above {100 * u['threshold']:g} %)"
              + (f" with {named} named" if named else ", and no effect passes the "
                 "threshold: none is named rather than the nearest wrong one") + ".", "",
              "Where it sits: battery power residual (measured - model, W) over all logs' "
              "steps, by regime; *share* is the bin's part of the summed |residual| after "
              "the fit.", ""]
    if u["flat_grade"]:
        lines += ["No log has a grade outside -1..+1 %: logs without altitude (or a flat "
                  "route) cannot place a residual by grade; a residual that follows the "
                  "route (the windows below) rather than speed or temperature points at "
                  "the missing elevation.", ""]
    lines += ["| regime | bin | steps | mean before [W] | mean after [W] | RMS after [W] | "
              "share |", "|---|---|---:|---:|---:|---:|---:|"]
    for regime, rows in u["bins"].items():
        for r in rows:
            lines.append(f"| {_REGIME_NAMES.get(regime, regime)} | {r['bin']} | {r['steps']} "
                         f"| {r['mean_before_w']:.0f} | {r['mean_after_w']:.0f} | "
                         f"{r['rms_after_w']:.0f} | {100 * r['share_abs_after']:.0f} % |")
    lines += ["", f"The {len(u['windows'])} windows of 60 s with the largest mean residual "
              "after the fit:", "",
              "| log | from [s] | to [s] | mean residual [W] | mean speed [km/h] | "
              "mean grade [%] |", "|---|---:|---:|---:|---:|---:|"]
    for w in u["windows"]:
        lines.append(f"| {_md(w['log'])} | {w['start_s']:.0f} | {w['end_s']:.0f} | "
                     f"{w['mean_after_w']:+.0f} | {w['mean_speed_kph']:.0f} | "
                     f"{_fmt(w['mean_grade_pct'], '+.1f')} |")
    lines.append("")
    return lines


def write_report(diag, out_dir: str | os.PathLike, *, title: str | None = None) -> Path:
    """Write ``report.md`` and its PNGs into ``out_dir`` (created if needed).

    Returns the path of ``report.md``. The PNGs are linked relatively, so the
    folder can be moved as a whole.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plot_residual_time(diag, out / "residual_time.png")
    driver_info = plot_residual_driver(diag, out / "residual_driver.png")
    plot_energy_error(diag, out / "energy_error.png")

    from evgym.discrepancy.diagnose import ENERGY_LABEL

    label = ENERGY_LABEL.get(diag.kind, "energy")
    gb, ga = 100.0 * diag.gap_before, 100.0 * diag.gap_after
    if math.isfinite(gb) and math.isfinite(ga) and gb > 0:
        reduction = f"{100.0 * (1.0 - ga / gb):.1f} % reduction"
    else:
        reduction = "reduction n/a"
    n_held = sum(1 for d in diag.per_log if d.get("held_out"))
    n_logs = len(diag.per_log)
    if n_held:
        gap = (f"- Held-out gap (RMS over the {n_held} held-out logs of the relative "
               f"cumulative {label} error)")
    else:
        gap = (f"- In-sample gap, nothing held out (RMS over the {n_logs} fitting logs of "
               f"the relative cumulative {label} error)")
    lines = [f"# {title or f'Discrepancy diagnosis: {diag.vehicle}'}", "",
             f"- Vehicle: `{diag.vehicle}` ({diag.kind})",
             f"{gap}: **{_fmt(gb)} % -> {_fmt(ga)} %** ({reduction})",
             f"- Holdout: {diag.holdout} ({n_held} of {n_logs} logs held out)",
             f"- Signals compared: {', '.join(diag.signals)}",
             f"- Named effects: {', '.join(diag.selected_names) or 'none'} "
             f"(threshold dBIC > {diag.threshold:g})", ""]
    lines += _effects_section(diag)
    lines += _unexplained_section(diag)
    lines += _per_log_section(diag)
    lines += _regime_section(diag)

    lines += ["## Figures", "",
              "Residual (measured - model) of "
              f"{', '.join(main_signals(diag))} against time, before and after the fit "
              f"(up to {MAX_TIME_LOGS} logs, held-out ones first):", "",
              "![residual vs time](residual_time.png)", ""]
    driver = driver_info["driver"]
    if driver_info.get("plotted") == "ambient_c":
        ek = driver_info["energy_key"]
        lines += [
            f"Per-log {ek} error against the log's mean ambient temperature"
            + (" (no effect named: ambient temperature shown by default)"
               if not diag.selected else f" (driver of {diag.selected[0].name})")
            + ". Least-squares trend: "
            f"**before {_fmt(driver_info['slope_before'], '+.3f')} %/K, "
            f"after {_fmt(driver_info['slope_after'], '+.3f')} %/K**.", ""]
    else:
        plotted = driver_info["plotted"]
        fallback = ("" if plotted == driver else
                    f" ({driver} is not among the logged regime variables, so time since "
                    "start is shown instead)")
        lines += [f"Residual of {', '.join(main_signals(diag))} averaged in bins of "
                  f"{plotted}, the driver of {diag.selected[0].name}{fallback}:", ""]
    lines += ["![residual vs driver](residual_driver.png)", "",
              "Relative cumulative energy error per log (held-out logs hatched):", "",
              "![energy error per log](energy_error.png)", ""]

    lines += ["## Using the fitted model", ""]
    fitted = out / "vehicle_fitted.yaml"
    if fitted.exists():
        lines.append(f"Simulate with the fitted effects: `evgym simulate --config {fitted}`")
    else:
        lines.append("`evgym diagnose` writes the fitted model as `vehicle_fitted.yaml` next "
                     "to this report; simulate with it: "
                     f"`evgym simulate --config {fitted}`")
    if not diag.selected:
        lines.append("(nothing was named, so it is the nominal model).")
    lines.append("")
    report = out / "report.md"
    report.write_text("\n".join(lines), encoding="utf-8")
    return report
