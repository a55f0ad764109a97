"""Measured logs: read, validate and regrid CSV/Parquet logs of a real drive.

A log is a table with one row per time stamp and the columns of
:mod:`evgym.discrepancy.schema` (file names carry edge units: ``speed_kph``,
``soc_pct``, ``eng_speed_rpm``...). Signals may be logged at different rates: a
signal's samples are its non-empty cells (a CAN log merged on one time axis).

Reading (:func:`load_log`, :func:`load_logs`, :func:`log_from_arrays`) gives a
:class:`MeasuredLog`: every known signal converted to SI, on its own sample
times, with the known logging delays of ``meta['offsets_s']`` subtracted.
Columns the schema does not know are kept, untouched, in ``extras``.
:meth:`MeasuredLog.on_grid` turns it into a :class:`GriddedLog` on the model's
step grid, which is what a simulation replays and is compared with.

Formats
    CSV (``.csv`` or gzip-compressed ``.csv.gz``): leading ``# key: value``
    comment lines hold the metadata (YAML), then the header row, then one row
    per time stamp; an empty cell means "not sampled" (a cell that reads NaN or
    inf is an error, not a gap). Parquet (``.parquet``,
    needs pyarrow): nulls (or NaN) mean "not sampled"; the metadata is a YAML
    string under the schema metadata key ``evgym``. :func:`write_log` writes
    both and round-trips through :func:`load_log`.

Errors
    Bad input raises :class:`LogFormatError` naming the file, the row (for CSV
    the 1-based line of the file, comment and header lines included; for
    Parquet the 0-based row index; for arrays the index) and the column.

Regridding (``on_grid(dt_s)``, grid ``t_k = t0 + k dt_s``, k = 0..N)
    speed   at the grid points: mean of the samples within +-dt_s/2 of the
            point (the window is narrowed symmetrically near the ends of the
            speed trace, so a ramp stays exact), else linear interpolation;
            clipped at 0.
    flow    per step: mean of the samples in [t_k, t_k+1); a step with no
            sample gets the linear interpolation at its midpoint.
    state   per step: the value at t_k+1 by linear interpolation; ``mode`` and
            ``gear`` by zero-order hold (last sample at or before t_k+1, the
            first sample before the signal starts).
    Values outside a signal's sampled span are held at its first/last sample
    (the span is checked against ``max_gap_s`` on load).

Nothing passed in is modified; arrays held by the log objects are read-only
copies. pyarrow and SciPy (for altitude -> grade) are imported only when needed.
"""

from __future__ import annotations

import codecs
import copy
import csv
import difflib
import gzip
import io
import math
import os
import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from evgym.cycles.cycle import ALTITUDE_MAX_SPAN_S, grade_from_altitude
from evgym.discrepancy.schema import (
    ALIASES,
    ALTITUDE_COLUMN,
    COLUMNS,
    INTEGER_SIGNALS,
    SPEED_COLUMNS,
    TIME_COLUMN,
)
from evgym.errors import LocatedError, Where

__all__ = [
    "GriddedLog",
    "LogFormatError",
    "MeasuredLog",
    "MissingDependencyError",
    "estimate_offset_s",
    "load_log",
    "load_logs",
    "log_from_arrays",
    "write_log",
]

MEMORY_LABEL = "<memory>"
PARQUET_META_KEY = b"evgym"
LOG_SUFFIXES = (".csv", ".csv.gz", ".parquet")

# Plausibility limits (SI, after unit conversion). They catch unit mistakes, not physics.
# Catalyst: [-60, 1200] degC, the range the brief sets for temperatures (a catalyst
# runs at up to about 1000 degC). Coolant is narrower (ASSUMPTION, ours: a pressurised
# 50/50 glycol coolant boils at about 125-130 degC, so an engine coolant above 150 degC
# is not plausible; kelvin, 213 K and up for -60 degC, always lands above it). Ambient
# is narrower too (assumption, ours: recorded air-temperature extremes are about -89
# and +57 degC; a vehicle log below -60 or above 70 degC is almost certainly kelvin or
# fahrenheit).
TEMPERATURE_RANGE_C = (-60.0, 1200.0)
COOLANT_RANGE_C = (-60.0, 150.0)
AMBIENT_RANGE_C = (-60.0, 70.0)
MODE_RANGE = (0, 4)  # EV1, EV2, LER, FER, HER (schema.py)
# As drive cycles (evgym.cycles): no public road is steeper than 100 % (assumption).
MAX_ABS_GRADE = 1.0

# Unit suffixes of the schema's file columns (docs/design.md "Conventions", plus the edge
# units).
_UNIT_SUFFIXES = ("s", "m", "mps", "kph", "mph", "pct", "c", "a", "v", "gps", "radps", "rpm",
                  "nm", "w")
_EDGE_UNITS = {"kph": "km/h", "mph": "mph", "pct": "%", "rpm": "rpm"}
_INPUT_SIGNALS = ("speed_mps", "grade", "ambient_c")  # own fields of GriddedLog
# an initial condition only: the cabin temperature at the start sets the heater's
# warm-up; the replay has no cabin model to compare the rest of the signal with
_INITIAL_ONLY = ("cabin_c",)
_INITIAL_SIGNALS = ("soc", "coolant_c", "catalyst_c", "mode", "gear") + _INITIAL_ONLY


# --------------------------------------------------------------------------- errors


class LogFormatError(LocatedError):
    """A measured log (file, table or arrays) is malformed.

    The message starts with the file (``"<memory>"`` for arrays), then the row
    or row range and the column where these apply, e.g.
    ``"drive.csv: row 7, column 'soc_pct': not a number: 'x'"``
    (:func:`evgym.errors.location_prefix`). For CSV the row is the 1-based line
    of the file (comment and header lines count); for Parquet it is the 0-based
    row index; for arrays the index. The parts are also attributes: ``file``,
    ``row`` (first row), ``row_end`` (last row of a range, else ``None``),
    ``column`` and ``reason`` (the message without the location).
    """

    default_file = MEMORY_LABEL


class MissingDependencyError(LogFormatError, ImportError):
    """An optional dependency (pyarrow) is needed for this file; catch as either base."""


@dataclass(frozen=True)
class _Where(Where):
    """How to name the rows of one table in error messages."""

    rows: np.ndarray  # location number of each data row
    error_class = LogFormatError


# --------------------------------------------------------------------------- log objects


def _frozen_array(values, dtype=float) -> np.ndarray:
    arr = np.array(values, dtype=dtype, copy=True)
    if arr.ndim != 1:
        raise ValueError(f"expected a 1-D array, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


def _extra_values(values) -> np.ndarray:
    arr = np.array(values, copy=True)
    if arr.dtype.kind in "biuf":
        arr = arr.astype(float)
    elif arr.dtype.kind != "O":
        arr = arr.astype(object)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class MeasuredLog:
    """One measured drive: each signal in SI on its own sample times.

    ``times[sig]`` holds the sample times [s] of canonical signal ``sig``
    (logging offsets already subtracted, strictly increasing) and
    ``values[sig]`` the SI values there (``mode``/``gear`` are integers stored
    as float). ``meta`` is the file's metadata (unknown keys kept as read);
    ``extras`` maps each column the schema does not know to its ``(times,
    values)`` as read from the file (non-empty cells only, no unit conversion,
    no offset). ``speed_mps`` is always present.

    Arrays are read-only copies and the mappings read-only views, so a log can
    be shared freely; it pickles and deep-copies.
    """

    name: str
    source: str
    times: Mapping[str, np.ndarray]
    values: Mapping[str, np.ndarray]
    meta: Mapping[str, Any] = field(default_factory=dict)
    extras: Mapping[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if set(self.times) != set(self.values):
            raise ValueError(
                f"times and values must have the same signals, got {sorted(self.times)} and "
                f"{sorted(self.values)}"
            )
        unknown = [k for k in self.values if k not in COLUMNS]
        if unknown:
            raise ValueError(f"unknown canonical signals {unknown}; known: {', '.join(COLUMNS)}")
        if "speed_mps" not in self.values:
            raise ValueError("a measured log needs the signal 'speed_mps'")
        times, values = {}, {}
        for key in COLUMNS:  # schema order
            if key not in self.values:
                continue
            t, v = _frozen_array(self.times[key]), _frozen_array(self.values[key])
            if t.shape != v.shape or t.size == 0:
                raise ValueError(f"signal {key!r}: times and values need one length >= 1, got "
                                 f"{t.size} and {v.size}")
            if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
                raise ValueError(f"signal {key!r}: times and values must be finite")
            if np.any(np.diff(t) <= 0.0):
                raise ValueError(f"signal {key!r}: times must be strictly increasing")
            times[key], values[key] = t, v
        extras = {}
        for key, (t, v) in self.extras.items():
            t, v = _frozen_array(t), _extra_values(v)
            if t.shape != v.shape:
                raise ValueError(f"extra column {key!r}: times and values differ in length")
            extras[str(key)] = (t, v)
        object.__setattr__(self, "name", str(self.name))
        object.__setattr__(self, "source", str(self.source))
        object.__setattr__(self, "times", MappingProxyType(times))
        object.__setattr__(self, "values", MappingProxyType(values))
        object.__setattr__(self, "meta", MappingProxyType(copy.deepcopy(dict(self.meta))))
        object.__setattr__(self, "extras", MappingProxyType(extras))

    def __reduce__(self):
        return (type(self), (self.name, self.source, dict(self.times), dict(self.values),
                             copy.deepcopy(dict(self.meta)), dict(self.extras)))

    def __repr__(self) -> str:
        return (
            f"MeasuredLog(name={self.name!r}, source={self.source!r}, "
            f"signals={self.signals}, span_s=({self.start_s:g}, {self.end_s:g}), "
            f"ignored_columns={self.ignored_columns})"
        )

    @property
    def signals(self) -> tuple[str, ...]:
        """Canonical names of the signals in the log, in schema order."""
        return tuple(self.values)

    @property
    def ignored_columns(self) -> tuple[str, ...]:
        """File columns the schema does not know (kept in :attr:`extras`)."""
        return tuple(self.extras)

    @property
    def start_s(self) -> float:
        """Time of the first speed sample [s]."""
        return float(self.times["speed_mps"][0])

    @property
    def end_s(self) -> float:
        """Time of the last speed sample [s]."""
        return float(self.times["speed_mps"][-1])

    def has(self, name: str) -> bool:
        """Whether the log has signal ``name`` (canonical, or a file column like ``soc_pct``)."""
        key = str(name).strip().lower()
        key = ALIASES[key][0] if key in ALIASES else key
        return key in self.values

    def on_grid(self, dt_s: float = 1.0, start_s: float | None = None,
                end_s: float | None = None) -> GriddedLog:
        """Resample onto ``t_k = start_s + k*dt_s``, k = 0..N (see the module docstring).

        ``start_s`` / ``end_s`` default to the first / last speed sample and must
        lie within the speed trace; N = floor((end_s - start_s) / dt_s), at least 1.
        Raises ``ValueError`` for a bad grid and :class:`LogFormatError` if the log
        has neither an ``ambient_c`` column nor ``ambient_c`` metadata.
        """
        dt = _positive(dt_s, "dt_s")
        first, last = self.start_s, self.end_s
        tol = _time_tol(first, last)
        t0 = first if start_s is None else _finite(start_s, "start_s")
        t1 = last if end_s is None else _finite(end_s, "end_s")
        if t0 < first - tol or t1 > last + tol or not t0 < t1:
            raise ValueError(
                f"log {self.name!r}: need {first:g} <= start_s < end_s <= {last:g} s (the speed "
                f"trace), got start_s={t0:g}, end_s={t1:g}"
            )
        n = math.floor((t1 - t0) / dt + 1e-9)
        if n < 1:
            raise ValueError(f"log {self.name!r}: [{t0:g}, {t1:g}] s is shorter than one step "
                             f"of dt_s={dt:g} s")
        grid = t0 + dt * np.arange(n + 1)
        tol = _time_tol(grid[0], grid[-1])
        speed = _point_means(*self._ts("speed_mps"), grid, dt, tol)
        # below half a count of the speed sensor (schema resolution, 1 km/h) the car
        # stands still; noise around zero must not read as creeping
        speed = np.where(speed < 0.5 * (COLUMNS["speed_mps"].resolution or 0.0), 0.0, speed)
        grade = (_step_means(*self._ts("grade"), grid, tol) if "grade" in self.values
                 else np.zeros(n))
        ambient = self._ambient(grid, tol)
        signals, initial, points = {}, {}, {}
        for key in self.values:
            t, v = self._ts(key)
            if key in _INITIAL_SIGNALS:
                initial[key] = float(_state_at(key, t, v, grid[:1], tol)[0])
            if key in _INPUT_SIGNALS or key in _INITIAL_ONLY:
                continue
            if COLUMNS[key].kind == "point":  # like speed: values at the grid points
                points[key] = _point_means(t, v, grid, dt, tol)
            elif COLUMNS[key].kind == "flow":
                signals[key] = _step_means(t, v, grid, tol)
            elif key in INTEGER_SIGNALS:  # the mode / gear held during the step
                signals[key] = _state_at(key, t, v, 0.5 * (grid[:-1] + grid[1:]), tol)
            else:
                signals[key] = _state_at(key, t, v, grid[1:], tol)
        return GriddedLog(self.name, self.source, dt, grid, speed, grade, ambient, signals,
                          initial, copy.deepcopy(dict(self.meta)), points)

    def _ts(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        return self.times[key], self.values[key]

    def _ambient(self, grid: np.ndarray, tol: float) -> np.ndarray:
        if "ambient_c" in self.values:
            return _step_means(*self._ts("ambient_c"), grid, tol)
        if "ambient_c" in self.meta:
            return np.full(grid.size - 1, float(self.meta["ambient_c"]))
        raise LogFormatError(
            "ambient temperature is needed: the log has no 'ambient_c' column and no "
            "'ambient_c' metadata (add '# ambient_c: 20' to the CSV, or meta={'ambient_c': 20})",
            file=self.source,
        )


@dataclass(frozen=True, eq=False)
class GriddedLog:
    """A measured log on the model's step grid: N steps of ``dt_s``.

    ``time_s`` and ``speed_mps`` have N+1 points; ``grade``, ``ambient_c`` and
    every entry of ``signals`` (all signals but speed, grade and ambient) have N
    per-step values; ``initial`` holds the state signals (soc, coolant_c,
    catalyst_c, mode, gear, when present) at ``time_s[0]``. Arrays are
    read-only.
    """

    name: str
    source: str
    dt_s: float
    time_s: np.ndarray
    speed_mps: np.ndarray
    grade: np.ndarray
    ambient_c: np.ndarray
    signals: Mapping[str, np.ndarray]
    initial: Mapping[str, float]
    meta: Mapping[str, Any] = field(default_factory=dict)
    points: Mapping[str, np.ndarray] = field(default_factory=dict)  # N+1, 'point' signals

    def __post_init__(self) -> None:
        time_s = _frozen_array(self.time_s)
        n = time_s.size - 1
        if n < 1:
            raise ValueError(f"a gridded log needs at least 2 grid points, got {time_s.size}")
        arrays = {"speed_mps": (self.speed_mps, n + 1), "grade": (self.grade, n),
                  "ambient_c": (self.ambient_c, n)}
        for key, (arr, size) in arrays.items():
            arr = _frozen_array(arr)
            if arr.size != size:
                raise ValueError(f"{key} must have {size} values, got {arr.size}")
            object.__setattr__(self, key, arr)
        signals = {}
        for key, arr in self.signals.items():
            arr = _frozen_array(arr)
            if arr.size != n:
                raise ValueError(f"signal {key!r} must have {n} values, got {arr.size}")
            signals[key] = arr
        object.__setattr__(self, "name", str(self.name))
        object.__setattr__(self, "source", str(self.source))
        object.__setattr__(self, "dt_s", float(self.dt_s))
        object.__setattr__(self, "time_s", time_s)
        points = {}
        for key, arr in self.points.items():
            arr = _frozen_array(arr)
            if arr.size != n + 1:
                raise ValueError(f"point signal {key!r} must have {n + 1} values, got {arr.size}")
            points[key] = arr
        object.__setattr__(self, "points", MappingProxyType(points))
        object.__setattr__(self, "signals", MappingProxyType(signals))
        object.__setattr__(self, "initial",
                           MappingProxyType({k: float(v) for k, v in self.initial.items()}))
        object.__setattr__(self, "meta", MappingProxyType(copy.deepcopy(dict(self.meta))))

    def __reduce__(self):
        return (type(self), (self.name, self.source, self.dt_s, self.time_s, self.speed_mps,
                             self.grade, self.ambient_c, dict(self.signals), dict(self.initial),
                             copy.deepcopy(dict(self.meta)), dict(self.points)))

    def __repr__(self) -> str:
        return (f"GriddedLog(name={self.name!r}, n_steps={self.n_steps}, dt_s={self.dt_s:g}, "
                f"signals={tuple(self.signals)}, source={self.source!r})")

    @property
    def n_steps(self) -> int:
        """Number of steps N (``time_s`` has N+1 points)."""
        return self.time_s.size - 1


# --------------------------------------------------------------------------- regridding


def _time_tol(*times: float) -> float:
    """'Same time' tolerance: 1e-9 s, relative for large clocks."""
    return 1e-9 * max(1.0, *(abs(float(t)) for t in times))


def _window_means(t, v, lo_t, hi_t, side_hi):
    """Mean of samples with lo_t <= t < hi_t (side_hi='left') or <= hi_t ('right')."""
    lo = np.searchsorted(t, lo_t, side="left")
    hi = np.searchsorted(t, hi_t, side=side_hi)
    ref = v[0]  # subtracting a sample keeps a constant signal exact under cumsum
    csum = np.concatenate(([0.0], np.cumsum(v - ref)))
    count = hi - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        means = ref + (csum[hi] - csum[lo]) / count
    return means, count > 0


def _point_means(t, v, grid, dt, tol):
    """Speed at the grid points: the least-squares fit of a piecewise-linear trace.

    The model assumes constant acceleration within a step, i.e. a speed trace
    linear between grid points; the knot values that fit the samples best in the
    least-squares sense are its estimate (a linear regression spline). Unlike a
    moving average it does not round off the corners of a trace, which would
    bias every acceleration towards zero. Knots without samples nearby fall back
    on linear interpolation of the samples (a weak tie keeps the system regular).
    """
    from scipy.linalg import solve_banded

    n = grid.size
    inside = (t >= grid[0] - tol) & (t <= grid[-1] + tol)
    ts, vs = t[inside], v[inside]
    pos = np.clip((ts - grid[0]) / dt, 0.0, n - 1.0)
    k = np.minimum(np.floor(pos + 1e-9).astype(np.int64), n - 2)
    u = pos - k
    diag = np.zeros(n)
    off = np.zeros(n - 1)
    rhs = np.zeros(n)
    np.add.at(diag, k, (1.0 - u) ** 2)
    np.add.at(diag, k + 1, u ** 2)
    np.add.at(off, k, u * (1.0 - u))
    np.add.at(rhs, k, (1.0 - u) * vs)
    np.add.at(rhs, k + 1, u * vs)
    prior = np.interp(grid, t, v)
    lam = 1e-6 * max(float(diag.mean()), 1e-12)
    diag += lam
    rhs += lam * prior
    ab = np.zeros((3, n))
    ab[0, 1:] = off
    ab[1] = diag
    ab[2, :-1] = off
    return solve_banded((1, 1), ab, rhs)


def _step_means(t, v, grid, tol):
    """Flow per step: mean of samples in [t_k, t_k+1), else interpolation at the midpoint."""
    means, ok = _window_means(t, v, grid[:-1] - tol, grid[1:] - tol, "left")
    mid = 0.5 * (grid[:-1] + grid[1:])
    return np.where(ok, means, np.interp(mid, t, v))


def _state_at(key, t, v, x, tol):
    """State value at times ``x``: linear, or zero-order hold for mode/gear."""
    if key in INTEGER_SIGNALS:
        idx = np.searchsorted(t, x + tol, side="right") - 1
        return v[np.maximum(idx, 0)]
    return np.interp(x, t, v)


# --------------------------------------------------------------------------- loading


def load_log(path: str | os.PathLike, *, max_gap_s: float = 5.0,
             name: str | None = None) -> MeasuredLog:
    """Read one log: ``.csv``, ``.csv.gz`` or ``.parquet`` (needs pyarrow).

    ``name`` defaults to ``meta['name']``, else the file name without its
    suffix. ``max_gap_s`` is the longest time a signal may go without a sample
    (between two of its samples, or at either end relative to the speed
    trace). Raises :class:`LogFormatError` for a malformed file (a
    :class:`MissingDependencyError`, also an ``ImportError``, if pyarrow is
    needed and missing) and ``OSError`` if the file cannot be read.
    """
    path = Path(path)
    label = str(path)
    suffix = _log_suffix(path)
    if suffix is None:
        raise LogFormatError(
            f"unsupported log format {path.suffix!r}; expected one of {', '.join(LOG_SUFFIXES)}",
            file=label,
        )
    if not path.is_file():
        raise FileNotFoundError(f"no such log file: {label}")
    if suffix == ".parquet":
        columns, meta, where = _read_parquet(path, label)
    else:
        columns, meta, where = _read_csv(path, label, gz=suffix == ".csv.gz")
    stem = path.name[: -len(suffix)]
    log_name = name if name is not None else meta.get("name", stem) if meta else stem
    return _build_log(str(log_name), label, where, columns, meta, max_gap_s)


def log_files(paths: Iterable[str | os.PathLike] | str | os.PathLike,
              is_log: Callable[[Path], bool], patterns: str) -> list[Path]:
    """The files ``paths`` name, a folder standing for its files that ``is_log``
    accepts, in name order (``patterns`` describes them in the error of a folder
    that holds none); a path that does not exist is an error."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    files: list[Path] = []
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such log file or folder")
        if p.is_dir():
            found = sorted((f for f in p.iterdir() if f.is_file() and is_log(f)),
                           key=lambda f: f.name)
            if not found:
                raise LogFormatError(f"folder holds no log ({patterns})", file=str(p))
            files.extend(found)
        else:
            files.append(p)
    return files


def load_logs(paths: Iterable[str | os.PathLike] | str | os.PathLike,
              **kw) -> list[MeasuredLog]:
    """Read several logs; a folder stands for its ``*.csv``, ``*.csv.gz``, ``*.parquet``.

    Files of a folder are read in name order; a folder with no log, or a path
    that does not exist, is an error. Keyword arguments go to :func:`load_log`.
    """
    files = log_files(paths, _log_suffix, ", ".join("*" + s for s in LOG_SUFFIXES))
    if not files:
        raise ValueError("load_logs needs at least one path")
    return [load_log(f, **kw) for f in files]


def log_from_arrays(
    name: str,
    columns: Mapping[str, Any],
    time_s=None,
    meta: Mapping[str, Any] | None = None,
    *,
    max_gap_s: float = 5.0,
) -> MeasuredLog:
    """Build a :class:`MeasuredLog` from arrays, validated as a file would be.

    ``columns`` maps FILE column names (``speed_kph``, ``soc_pct``...) to
    arrays of the length of ``time_s``; NaN (or None) marks "not sampled".
    ``time_s`` may instead be given as ``columns['time_s']``. Errors name
    ``"<memory>"``, the index and the column. Inputs are copied, never modified.
    """
    cols = dict(columns)
    if time_s is not None:
        if any(str(k).strip().lower() == TIME_COLUMN for k in cols):
            raise LogFormatError("time given twice: as the time_s argument and in columns",
                                 column=TIME_COLUMN)
        cols = {TIME_COLUMN: time_s, **cols}
    raw = {}
    n = None
    for key, arr in cols.items():
        arr = np.array(arr, copy=True)
        if arr.ndim != 1:
            raise LogFormatError(f"expected a 1-D array, got shape {arr.shape}", column=str(key))
        if n is not None and arr.size != n:
            raise LogFormatError(f"length {arr.size} does not match time_s length {n}",
                                 column=str(key))
        n = arr.size if n is None else n
        raw[str(key)] = arr
    where = _Where(MEMORY_LABEL, np.arange(n or 0), "index")
    _check_header_names(list(raw), where)
    return _build_log(str(name), MEMORY_LABEL, where, raw, copy.deepcopy(meta), max_gap_s)


def _log_suffix(path: Path) -> str | None:
    low = path.name.lower()
    for suffix in (".csv.gz", ".csv", ".parquet"):
        if low.endswith(suffix) and len(low) > len(suffix):
            return suffix
    return None


def _read_csv(path: Path, label: str, gz: bool):
    """Cells of a CSV log as strings per column, its metadata and row numbering."""
    raw = path.read_bytes()
    if gz:
        try:
            raw = gzip.decompress(raw)
        except (gzip.BadGzipFile, EOFError, zlib.error) as exc:
            raise LogFormatError(f"not a valid gzip file ({exc})", file=label) from None
    skip = len(codecs.BOM_UTF8) if raw.startswith(codecs.BOM_UTF8) else 0
    try:
        text = raw[skip:].decode("utf-8")
    except UnicodeDecodeError as exc:
        at = skip + exc.start
        raise LogFormatError(f"not UTF-8 text ({exc.reason} at byte {at})", file=label,
                             row=raw.count(b"\n", 0, at) + 1) from None
    return _parse_csv(io.StringIO(text, newline=""), label)


def _parse_csv(fh, label: str):
    comments: list[tuple[int, str]] = []
    line_no = 0
    header_line = None
    for raw in fh:
        line_no += 1
        text = raw.strip()
        if text.startswith("#"):
            comments.append((line_no, raw.rstrip("\r\n")))
        elif text:
            header_line = raw
            break
    if header_line is None:
        raise LogFormatError("empty file: no header row", file=label, row=line_no or 1)
    header_row = line_no
    meta, meta_rows = _parse_comment_meta(comments, label)
    try:
        header = [c.strip() for c in next(csv.reader([header_line]))]
    except csv.Error as exc:
        raise LogFormatError(f"CSV syntax error: {exc}", file=label, row=header_row) from None
    reader = csv.reader(fh)
    data: list[list[str]] = []
    lines: list[int] = []
    try:
        for row in reader:
            line = header_row + reader.line_num
            if not any(c.strip() for c in row):
                continue
            if row[0].strip().startswith("#"):
                raise LogFormatError("comment lines are only allowed above the header",
                                     file=label, row=line)
            if len(row) != len(header):
                raise LogFormatError(f"row has {len(row)} cells but the header has "
                                     f"{len(header)}", file=label, row=line)
            data.append(row)
            lines.append(line)
    except csv.Error as exc:
        raise LogFormatError(f"CSV syntax error: {exc}", file=label,
                             row=header_row + reader.line_num) from None
    where = _Where(label, np.asarray(lines, dtype=int), "row", header_row, meta_rows)
    _check_header_names(header, where)
    columns = {name: [r[i] for r in data] for i, name in enumerate(header)}
    return columns, meta, where


def _parse_comment_meta(comments: list[tuple[int, str]], label: str):
    """YAML metadata from leading ``# key: value`` lines; key -> line of each top-level key."""
    if not comments:
        return None, {}
    body = []
    meta_rows: dict[str, int] = {}
    for line_no, raw in comments:
        text = raw.lstrip()[1:]
        text = text[1:] if text.startswith(" ") else text
        body.append(text)
        if text and not text[0].isspace() and ":" in text:
            meta_rows.setdefault(text.split(":", 1)[0].strip().strip("'\""), line_no)
    import yaml  # lazy: only needed for files with metadata

    try:
        meta = yaml.safe_load("\n".join(body))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        row = comments[min(mark.line, len(comments) - 1)][0] if mark is not None else None
        raise LogFormatError(f"metadata comment lines are not valid YAML: {exc}",
                             file=label, row=row) from None
    except RecursionError:  # PyYAML composes nested collections recursively
        raise LogFormatError("metadata comment lines are not valid YAML: lists or mappings "
                             "nested too deeply", file=label, row=comments[0][0]) from None
    if meta is not None and not isinstance(meta, Mapping):
        raise LogFormatError(
            f"metadata comment lines must be '# key: value' pairs, got {type(meta).__name__}",
            file=label, row=comments[0][0],
        )
    return meta, meta_rows


def _import_pyarrow(what: str, label: str):
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise MissingDependencyError(f"install pyarrow to {what} Parquet logs "
                                     "(pip install pyarrow)", file=label) from None
    return pa, pq


def _read_parquet(path: Path, label: str):
    pa, pq = _import_pyarrow("read", label)
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise LogFormatError(f"cannot read Parquet file: {exc}", file=label) from None
    meta = None
    raw_meta = (table.schema.metadata or {}).get(PARQUET_META_KEY)
    if raw_meta is not None:
        import yaml

        try:
            meta = yaml.safe_load(raw_meta.decode("utf-8"))
        except (yaml.YAMLError, UnicodeDecodeError) as exc:
            raise LogFormatError(f"schema metadata 'evgym' is not valid YAML: {exc}",
                                 file=label) from None
        except RecursionError:
            raise LogFormatError("schema metadata 'evgym' is not valid YAML: lists or "
                                 "mappings nested too deeply", file=label) from None
        if meta is not None and not isinstance(meta, Mapping):
            raise LogFormatError("schema metadata 'evgym' must be a YAML mapping", file=label)
    columns = {}
    for name in table.column_names:
        col = table.column(name)
        if pa.types.is_floating(col.type) or pa.types.is_integer(col.type) \
                or pa.types.is_boolean(col.type):
            arr = col.cast(pa.float64()).to_numpy()
            arr = np.where(col.is_null().to_numpy(), np.nan, arr)
        elif pa.types.is_nested(col.type):
            # a list / struct / map cell per row is not a signal's value (numpy would make
            # a list column of equal lengths a 2-D array, one row per list element)
            raise LogFormatError(f"column {name!r} holds {col.type} values: a log column "
                                 "holds one number (or text) per row", file=label)
        else:
            arr = np.empty(table.num_rows, dtype=object)
            arr[:] = col.to_pylist()
        columns[name] = arr
    where = _Where(label, np.arange(table.num_rows), "row index")
    _check_header_names(list(columns), where)
    return columns, meta, where


# --------------------------------------------------------------------------- validation


def _check_header_names(names: list[str], where: _Where) -> None:
    seen: dict[str, str] = {}
    for col in names:
        key = col.strip().lower()
        if not key:
            raise where.header("empty column name (an index column written by pandas? write "
                               "with index=False)")
        if key in seen:
            raise where.header(f"duplicate column name (also {seen[key]!r})", col)
        seen[key] = col


def _stem(name: str) -> str:
    head, _, tail = name.rpartition("_")
    return head if head and tail in _UNIT_SUFFIXES else name


# quantity stem -> accepted file columns (speed -> speed_kph, speed_mph, speed_mps, ...)
_STEMS: dict[str, list[str]] = {}
for _name in (*ALIASES, ALTITUDE_COLUMN, TIME_COLUMN):
    _STEMS.setdefault(_stem(_name), []).append(_name)
del _name


def _describe(column: str) -> str:
    if column == TIME_COLUMN:
        return "time_s [s]"
    if column == ALTITUDE_COLUMN:
        return "altitude_m [m]"
    tail = column.rpartition("_")[2]
    unit = _EDGE_UNITS.get(tail, COLUMNS[ALIASES[column][0]].unit)
    return f"{column} [{unit}]"


@dataclass(frozen=True)
class _Layout:
    time: str
    signals: tuple[tuple[str, str], ...]  # (file column, canonical name)
    altitude: str | None
    extras: tuple[str, ...]


def _classify(names: Iterable[str], where: _Where) -> _Layout:
    """Sort the columns into time / known signals / altitude / extras, or raise."""
    time = altitude = None
    signals: dict[str, str] = {}  # canonical -> file column
    extras = []
    for col in names:
        key = col.strip().lower()
        if key == TIME_COLUMN:
            time = col
        elif key == ALTITUDE_COLUMN:
            altitude = col
        elif key in ALIASES:
            canon = ALIASES[key][0]
            if canon in signals:
                other = signals[canon]
                if canon == "speed_mps":
                    raise where.header(
                        f"two speed columns, {other!r} and {col!r}; give exactly one of "
                        f"{', '.join(SPEED_COLUMNS)}", col)
                raise where.header(f"{other!r} and {col!r} are both {canon}; keep one", col)
            signals[canon] = col
        elif key in _STEMS or _stem(key) in _STEMS or key.rpartition("_")[0] in _STEMS:
            raise _unknown_unit(col, key, where)
        else:
            extras.append(col)
    if time is None:
        found = ", ".join(repr(c) for c in names) or "none"
        raise where.header(f"missing column 'time_s' (time in seconds); found columns: {found}")
    if "speed_mps" not in signals:
        raise where.header(
            f"no speed column; give exactly one of {', '.join(SPEED_COLUMNS)} "
            "(km/h, mph or m/s)")
    if altitude is not None and "grade" in signals:
        raise where.header(
            f"both {signals['grade']!r} and {altitude!r} given; give one (grade is derived "
            "from altitude)", altitude)
    return _Layout(time, tuple((col, canon) for canon, col in signals.items()), altitude,
                   tuple(extras))


def _unknown_unit(col: str, key: str, where: _Where) -> LogFormatError:
    stem = key if key in _STEMS else _stem(key) if _stem(key) in _STEMS \
        else key.rpartition("_")[0]
    accepted = _STEMS[stem]
    message = (f"unknown unit in column {col!r}: accepted columns for this quantity are "
               + ", ".join(_describe(a) for a in accepted))
    match = difflib.get_close_matches(key, accepted, n=1, cutoff=0.0)
    if match:
        message += f"; did you mean {match[0]!r}?"
    return where.header(message, col)


def _positive(value, label: str) -> float:
    x = _finite(value, label)
    if x <= 0.0:
        raise ValueError(f"{label} must be > 0, got {value!r}")
    return x


def _finite(value, label: str) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{label} must be a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{label} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{label} must be finite, got {value!r}")
    return x


def _to_float(raw, column: str, where: _Where, strict: bool = True) -> np.ndarray | None:
    """Cells as floats, NaN where empty; a non-number raises (strict) or returns None."""
    if isinstance(raw, np.ndarray) and raw.dtype.kind in "biuf":
        return raw.astype(float)
    cells = list(raw)
    try:
        return np.array([_cell(c) for c in cells], dtype=float)
    except (TypeError, ValueError):
        if not strict:
            return None
    for i, c in enumerate(cells):
        try:
            _cell(c)
        except _NonFiniteCell as exc:
            raise where.at(f"value {exc.value!r} is not finite (leave the cell empty where "
                           "the signal was not sampled)", column, i) from None
        except (TypeError, ValueError):
            raise where.at(f"not a number: {c!r}", column, i) from None
    raise AssertionError("unreachable")  # pragma: no cover


class _NonFiniteCell(ValueError):
    """A text cell that parses to NaN or inf (``value``)."""

    def __init__(self, value: float):
        super().__init__(f"not finite: {value!r}")
        self.value = value


def _cell(c) -> float:
    if c is None:
        return math.nan
    if isinstance(c, str):
        # text cells (CSV): empty means "not sampled"; a written NaN or inf is a bad
        # value, not a missing one, so it is refused rather than read as a gap
        c = c.strip()
        if not c:
            return math.nan
        x = float(c)
        if not math.isfinite(x):
            raise _NonFiniteCell(x)
        return x
    if isinstance(c, (bool, np.bool_)):
        return float(c)
    if isinstance(c, (int, float, np.integer, np.floating)):
        return float(c)
    raise TypeError(type(c).__name__)


def _is_empty(c) -> bool:
    if c is None:
        return True
    if isinstance(c, str):
        return not c.strip()
    return isinstance(c, (float, np.floating)) and math.isnan(c)


@dataclass
class _Signal:
    column: str  # as named in the file
    idx: np.ndarray  # data rows holding a sample
    raw: np.ndarray  # file values at those rows
    si: np.ndarray  # SI values


def _parse_signal(column: str, canon: str, raw, where: _Where) -> _Signal:
    values = _to_float(raw, column, where)
    bad = np.flatnonzero(np.isinf(values))
    if bad.size:
        raise where.at(f"value {float(values[bad[0]])!r} is not finite", column, int(bad[0]))
    idx = np.flatnonzero(~np.isnan(values))
    if idx.size == 0:
        raise where.header("column is entirely empty (no sample at all)", column)
    factor, offset = ALIASES[_key(column)][1:] if canon != "altitude_m" else (1.0, 0.0)
    raw_vals = values[idx]
    return _Signal(column, idx, raw_vals, raw_vals * factor + offset)


def _key(column: str) -> str:
    return column.strip().lower()


def _parse_time(raw, column: str, where: _Where) -> np.ndarray:
    time = _to_float(raw, column, where)
    for i in np.flatnonzero(~np.isfinite(time))[:1]:
        what = "empty time cell" if np.isnan(time[i]) else f"time {float(time[i])!r} is not finite"
        raise where.at(what, column, int(i))
    back = np.flatnonzero(np.diff(time) <= 0.0)
    if back.size:
        i = int(back[0]) + 1
        kind = "duplicate time" if time[i] == time[i - 1] else "time goes backwards"
        raise where.at(f"time must be strictly increasing; {kind}: {time[i]:g} follows "
                       f"{time[i - 1]:g}", column, i)
    return time


def _check_gaps(sig: _Signal, time: np.ndarray, span: tuple[int, int], max_gap: float,
                where: _Where) -> None:
    """A signal may not go more than max_gap s without a sample (inside or at the ends)."""
    ts = time[sig.idx]
    tol = _time_tol(time[0], time[-1])
    hint = (f"the longest allowed gap is max_gap_s={max_gap:g} s (pass a larger max_gap_s "
            "if the signal is logged this slowly)")
    gaps = np.diff(ts)
    bad = np.flatnonzero(gaps > max_gap + tol)
    if bad.size:
        k = int(bad[0])
        i0, i1 = int(sig.idx[k]), int(sig.idx[k + 1])
        msg = (f"no sample for {gaps[k]:g} s, between t={ts[k]:g} s and t={ts[k + 1]:g} s; "
               + hint)
        if i1 > i0 + 1:
            raise where.at("empty cells: " + msg, sig.column, i0 + 1, i1 - 1)
        raise where.at("time jumps: " + msg, sig.column, i0, i1)
    first, last = span
    lead = ts[0] - time[first]
    if lead > max_gap + tol:
        raise where.at(f"empty cells: first sample at t={ts[0]:g} s, {lead:g} s after the speed "
                       f"trace starts; " + hint, sig.column, first, int(sig.idx[0]) - 1)
    trail = time[last] - ts[-1]
    if trail > max_gap + tol:
        raise where.at(f"empty cells: last sample at t={ts[-1]:g} s, {trail:g} s before the "
                       f"speed trace ends; " + hint, sig.column, int(sig.idx[-1]) + 1, last)


def _check_range(canon: str, sig: _Signal, where: _Where) -> None:
    """Physical plausibility of SI values; the message shows the file value."""
    v = sig.si
    if canon == "speed_mps":
        bad, rule = v < 0.0, "speed must be >= 0"
    elif canon == "soc":
        bad, rule = (v < 0.0) | (v > 1.0), "soc must be in [0, 1] (soc_pct in [0, 100])"
    elif canon == "coolant_c":
        lo, hi = COOLANT_RANGE_C
        bad = (v < lo) | (v > hi)
        rule = f"coolant temperature must be in [{lo:g}, {hi:g}] degC (kelvin or fahrenheit?)"
    elif canon == "catalyst_c":
        lo, hi = TEMPERATURE_RANGE_C
        bad, rule = (v < lo) | (v > hi), f"temperature must be in [{lo:g}, {hi:g}] degC"
    elif canon == "ambient_c":
        lo, hi = AMBIENT_RANGE_C
        bad = (v < lo) | (v > hi)
        rule = f"ambient temperature must be in [{lo:g}, {hi:g}] degC (kelvin or fahrenheit?)"
    elif canon == "batt_voltage_v":
        bad, rule = v <= 0.0, "battery voltage must be > 0"
    elif canon == "grade":
        bad = np.abs(v) > MAX_ABS_GRADE
        rule = "grade must be within +-1 rise/run (+-100 %); was percent given as 'grade'?"
    elif canon == "mode":
        lo, hi = MODE_RANGE
        bad = (v != np.round(v)) | (v < lo) | (v > hi)
        rule = f"mode must be an integer {lo}..{hi} (EV1, EV2, LER, FER, HER)"
    elif canon == "gear":
        bad, rule = (v != np.round(v)) | (v < 0.0), "gear must be an integer >= 0"
    else:
        return
    hits = np.flatnonzero(bad)
    if hits.size:
        k = int(hits[0])
        shown = f"{sig.raw[k]:g}"
        if sig.si[k] != sig.raw[k]:
            shown += f" ({sig.si[k]:g} {COLUMNS[canon].unit})"
        raise where.at(f"value {shown}: {rule}", sig.column, int(sig.idx[k]))


_OFFSET_TARGETS = {**{k: v[0] for k, v in ALIASES.items()}, **{k: k for k in COLUMNS},
                   ALTITUDE_COLUMN: "grade"}


def _check_meta(meta, where: _Where) -> tuple[dict, dict[str, float]]:
    """Validated copy of the metadata and its offsets as canonical -> seconds."""
    if meta is None:
        return {}, {}
    if not isinstance(meta, Mapping):
        raise where.meta(f"metadata must be a mapping, got {type(meta).__name__}")
    meta = copy.deepcopy(dict(meta))
    if "ambient_c" in meta:
        lo, hi = AMBIENT_RANGE_C
        try:
            amb = _finite(meta["ambient_c"], "ambient_c")
        except ValueError as exc:
            raise where.meta(f"metadata 'ambient_c': {exc}", "ambient_c") from None
        if not lo <= amb <= hi:
            raise where.meta(f"metadata 'ambient_c' = {amb:g} is outside [{lo:g}, {hi:g}] degC",
                             "ambient_c")
    offsets: dict[str, float] = {}
    raw = meta.get("offsets_s")
    if raw is None:
        return meta, offsets
    if not isinstance(raw, Mapping):
        raise where.meta(f"metadata 'offsets_s' must map signal names to seconds, got {raw!r}",
                         "offsets_s")
    given: dict[str, str] = {}
    for key, value in raw.items():
        name = str(key).strip().lower()
        if name not in _OFFSET_TARGETS:
            match = difflib.get_close_matches(name, list(_OFFSET_TARGETS), n=1)
            hint = f"; did you mean {match[0]!r}?" if match else ""
            raise where.meta(f"metadata 'offsets_s': unknown signal {key!r}{hint} (known: file "
                             "columns such as soc_pct or canonical names such as soc)",
                             "offsets_s")
        try:
            seconds = _finite(value, f"offsets_s[{key!r}]")
        except ValueError as exc:
            raise where.meta(f"metadata 'offsets_s': {exc}", "offsets_s") from None
        canon = _OFFSET_TARGETS[name]
        if canon in offsets and offsets[canon] != seconds:
            raise where.meta(f"metadata 'offsets_s': {given[canon]!r} and {key!r} give different "
                             f"offsets for {canon}", "offsets_s")
        offsets[canon], given[canon] = seconds, str(key)
    return meta, offsets


def _build_log(name: str, source: str, where: _Where, columns: Mapping[str, Any], meta,
               max_gap_s: float) -> MeasuredLog:
    """Validate raw columns (file names -> cells) and assemble the MeasuredLog."""
    max_gap = _positive(max_gap_s, "max_gap_s")
    meta, offsets = _check_meta(meta, where)
    layout = _classify(list(columns), where)
    time = _parse_time(columns[layout.time], layout.time, where)
    parsed = {canon: _parse_signal(col, canon, columns[col], where)
              for col, canon in layout.signals}
    if layout.altitude is not None:
        parsed["altitude_m"] = _parse_signal(layout.altitude, "altitude_m",
                                             columns[layout.altitude], where)
    speed = parsed["speed_mps"]
    if speed.idx.size < 2:
        raise where.header("the speed column needs at least 2 samples", speed.column)
    span = (int(speed.idx[0]), int(speed.idx[-1]))
    for canon, sig in parsed.items():
        _check_gaps(sig, time, span, max_gap, where)
        _check_range(canon, sig, where)
    times = {}
    values = {}
    for canon, sig in parsed.items():
        target = "grade" if canon == "altitude_m" else canon
        times[target] = time[sig.idx] - offsets.get(target, 0.0)
        values[target] = sig.si
        shifted = times[target]
        if target in offsets and not (np.all(np.isfinite(shifted))
                                      and np.all(np.diff(shifted) > 0.0)):
            raise where.meta(
                f"metadata 'offsets_s': {offsets[target]:g} s for {sig.column!r} leaves its time "
                "stamps non-finite or no longer strictly increasing (float rounding); an offset "
                "is a logging delay of seconds", "offsets_s")
    if layout.altitude is not None:
        alt_t = times["grade"]
        if alt_t.size < 2:
            raise where.header("altitude needs at least 2 samples to derive a grade",
                               layout.altitude)
        if not alt_t[-1] - alt_t[0] <= ALTITUDE_MAX_SPAN_S:
            raise where.at(f"altitude spans {alt_t[-1] - alt_t[0]:g} s; a grade is derived "
                           f"from altitude over at most {ALTITUDE_MAX_SPAN_S:g} s (a 1 s grid)",
                           layout.altitude, int(parsed["altitude_m"].idx[-1]))
        v_at = np.interp(alt_t, times["speed_mps"], values["speed_mps"])
        values["grade"] = grade_from_altitude(alt_t, v_at, values["grade"])
    extras = {}
    for col in layout.extras:
        cells = columns[col]
        numeric = _to_float(cells, col, where, strict=False)
        if numeric is not None:
            keep = ~np.isnan(numeric)
            extras[col] = (time[keep], numeric[keep])
        else:
            cells = list(cells)
            keep = np.array([not _is_empty(c) for c in cells], dtype=bool)
            extras[col] = (time[keep], np.array([c for c, k in zip(cells, keep, strict=True) if k],
                                                dtype=object))
    return MeasuredLog(name, source, times, values, meta, extras)


# --------------------------------------------------------------------------- writing


def write_log(path: str | os.PathLike, signals: Mapping[str, tuple[Any, Any]],
              meta: Mapping[str, Any] | None = None) -> Path:
    """Write a log file (``.csv``, ``.csv.gz`` or ``.parquet``) and return its path.

    ``signals`` maps FILE column names (``speed_kph``, ``soc_pct``, any extra
    column) to ``(times, values)``, each signal at its own rate. They are merged
    on the union of the time stamps (stamps within 1e-9 s are one row), with
    empty cells where a signal has no sample; NaN values are written as empty.
    Columns: ``time_s`` first, then ``signals`` in order. The metadata goes into
    leading ``# key: value`` YAML comment lines (CSV) or the Parquet schema
    metadata key ``evgym``. Floats are written in their shortest exact form, so
    :func:`load_log` reads back exactly what was written.
    """
    path = Path(path)
    suffix = _log_suffix(path)
    if suffix is None:
        raise ValueError(f"{path}: unsupported log format; expected one of "
                         f"{', '.join(LOG_SUFFIXES)}")
    grid, table = _merge_signals(signals, str(path))
    meta_text = _meta_yaml(meta) if meta else None
    if suffix == ".parquet":
        _write_parquet(path, grid, table, meta_text)
    else:
        _write_csv(path, grid, table, meta_text, gz=suffix == ".csv.gz")
    return path


def _merge_signals(signals, label):
    if not signals:
        raise ValueError(f"{label}: write_log needs at least one signal")
    prepared = {}
    for col, pair in signals.items():
        col = str(col)
        if col.strip().lower() == TIME_COLUMN:
            raise ValueError(f"{label}: {TIME_COLUMN!r} is the time axis, not a signal")
        try:
            t, v = pair
        except (TypeError, ValueError):
            raise ValueError(f"{label}: signal {col!r} must be a (times, values) pair") from None
        t = np.array(t, dtype=float, copy=True)
        v = np.array(v, copy=True)
        if v.dtype.kind in "biuf":
            v = v.astype(float)
        elif v.dtype.kind != "O":
            v = v.astype(object)
        if t.ndim != 1 or t.shape != v.shape:
            raise ValueError(f"{label}: signal {col!r}: times and values must be 1-D arrays of "
                             f"one length, got shapes {t.shape} and {v.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise ValueError(f"{label}: signal {col!r}: times must be finite and strictly "
                             "increasing")
        prepared[col] = (t, v)
    all_t = np.unique(np.concatenate([t for t, _ in prepared.values()]))
    tol = _time_tol(all_t[0], all_t[-1])
    grid = all_t[np.concatenate(([True], np.diff(all_t) > tol))]
    table = {}
    for col, (t, v) in prepared.items():
        idx = np.searchsorted(grid, t + tol, side="right") - 1
        if np.any(np.diff(idx) <= 0):
            raise ValueError(f"{label}: signal {col!r} has two samples within {tol:g} s")
        if v.dtype == object:
            column = np.full(grid.size, None, dtype=object)
        else:
            column = np.full(grid.size, np.nan)
        column[idx] = v
        table[col] = column
    return grid, table


def _plain(value):
    """Metadata as plain YAML-safe Python types (numpy scalars, tuples, paths)."""
    if isinstance(value, Mapping):
        return {_plain(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def _meta_yaml(meta: Mapping[str, Any]) -> str:
    import yaml

    if not isinstance(meta, Mapping):
        raise ValueError(f"meta must be a mapping, got {type(meta).__name__}")
    return yaml.safe_dump(_plain(meta), sort_keys=False, allow_unicode=True)


def _cell_text(x) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        return "" if math.isnan(x) else repr(x)
    return str(x)


def _write_csv(path: Path, grid, table, meta_text, gz: bool) -> None:
    buf = io.StringIO()
    if meta_text:
        for line in meta_text.splitlines():
            buf.write(f"# {line}\n" if line else "#\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([TIME_COLUMN, *table])
    columns = [[_cell_text(x) for x in col.tolist()] for col in table.values()]
    times = [repr(t) for t in grid.tolist()]
    writer.writerows(zip(times, *columns, strict=True))
    if gz:
        with gzip.open(path, "wt", encoding="utf-8", newline="") as fh:
            fh.write(buf.getvalue())
    else:
        with open(path, "w", encoding="utf-8", newline="") as fh:
            fh.write(buf.getvalue())


def _write_parquet(path: Path, grid, table, meta_text) -> None:
    pa, pq = _import_pyarrow("write", str(path))
    arrays = {TIME_COLUMN: pa.array(grid, type=pa.float64())}
    for col, values in table.items():
        if values.dtype == object:
            arrays[col] = pa.array([None if _is_empty(x) else x for x in values.tolist()])
        else:
            arrays[col] = pa.array(values, type=pa.float64(), mask=np.isnan(values))
    tab = pa.table(arrays)
    if meta_text:
        tab = tab.replace_schema_metadata({PARQUET_META_KEY: meta_text.encode("utf-8")})
    pq.write_table(tab, path)


# --------------------------------------------------------------------------- alignment


def _series(t, v, label: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    if t.ndim != 1 or t.shape != v.shape:
        raise ValueError(f"{label}: times and values must be 1-D of one length, got shapes "
                         f"{t.shape} and {v.shape}")
    keep = np.isfinite(t) & np.isfinite(v)
    t, v = t[keep], v[keep]
    if t.size < 2 or np.any(np.diff(t) <= 0.0):
        raise ValueError(f"{label}: need at least 2 finite samples at strictly increasing times")
    return t, v


def estimate_offset_s(ref_t, ref_v, t, v, max_lag_s: float = 2.0, dt_s: float = 0.05) -> float:
    """Time lag [s] of signal ``(t, v)`` against ``(ref_t, ref_v)``; positive = late.

    Both are resampled (linear interpolation) on a common grid of ``dt_s`` over
    their overlap; the lag maximising the correlation coefficient of the
    reference (central part) and the shifted signal, searched in
    ``[-max_lag_s, max_lag_s]``, is refined below one grid step by fitting a
    parabola through the peak and its neighbours. A positive result means
    ``v(t) ~ ref(t - lag)``: subtract it from ``t`` (``meta['offsets_s']``) to
    align. Non-finite samples are ignored. Raises ``ValueError`` when the
    overlap is too short, a signal is constant there, or the peak lies at the
    edge of the search range (increase ``max_lag_s``).
    """
    ref_t, ref_v = _series(ref_t, ref_v, "reference")
    t, v = _series(t, v, "signal")
    max_lag = _positive(max_lag_s, "max_lag_s")
    dt = _positive(dt_s, "dt_s")
    lo, hi = max(ref_t[0], t[0]), min(ref_t[-1], t[-1])
    n = math.floor((hi - lo) / dt + 1e-9) + 1 if hi > lo else 0
    n_lag = math.ceil(max_lag / dt - 1e-9)
    if n < 2 * n_lag + 8:
        raise ValueError(f"the signals overlap for {max(hi - lo, 0.0):g} s; need more than "
                         f"2*max_lag_s = {2 * max_lag:g} s")
    grid = lo + dt * np.arange(n)
    x = np.interp(grid, ref_t, ref_v)[n_lag:n - n_lag]
    y = np.interp(grid, t, v)
    x = x - x.mean()
    sx = math.sqrt(float(x @ x))
    m = x.size
    corr = np.empty(2 * n_lag + 1)
    for k, lag in enumerate(range(-n_lag, n_lag + 1)):
        seg = y[n_lag + lag:n_lag + lag + m]
        seg = seg - seg.mean()
        sy = math.sqrt(float(seg @ seg))
        if sx == 0.0 or sy == 0.0:
            raise ValueError("a signal is constant over the overlap; no lag can be estimated")
        corr[k] = float(x @ seg) / (sx * sy)
    k = int(np.argmax(corr))
    if k in (0, corr.size - 1):
        raise ValueError(f"correlation peaks at the edge of +-max_lag_s={max_lag:g} s; "
                         "increase max_lag_s")
    c0, c1, c2 = corr[k - 1], corr[k], corr[k + 1]
    denom = c0 - 2.0 * c1 + c2
    delta = 0.5 * (c0 - c2) / denom if denom < 0.0 else 0.0
    return float((k - n_lag + delta) * dt)
