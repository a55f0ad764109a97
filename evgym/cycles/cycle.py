"""Drive cycles: the speed-time traces the vehicle is asked to follow.

A :class:`DriveCycle` is an immutable record of per-sample time, speed, road
grade and (optionally) ambient temperature, all in SI units (s, m/s, rise/run,
degC). Cycles come from the bundled EPA/WLTC files (:func:`load_cycle`), from a
user CSV (:func:`read_cycle_csv`) or from arrays (:func:`cycle_from_arrays`).

Everything here is pure NumPy plus the standard library; SciPy is imported
lazily and only when a grade has to be derived from an altitude column. Nothing
is read at import time.

CSV formats understood by :func:`read_cycle_csv` (detected from the header,
column names matched case-insensitively, surrounding spaces ignored):

evgym format
    ``time_s`` and exactly one of ``speed_kph``, ``speed_mph``, ``speed_mps``;
    optionally ``grade_pct`` (percent, positive uphill) *or* ``altitude_m``;
    optionally ``ambient_c``. Other columns are ignored, except names that look
    like one of these quantities with an unknown unit (``speed``, ``speed_kmh``,
    ``grade``, ``grade_deg``, ``altitude_ft``, ``ambient_f``, ...) or by another
    name (``elevation_m``, ``slope``, ``velocity``; FASTSim's ``cycGrade`` beside
    ``time_s``), which are an error rather than being silently dropped.
FASTSim format
    ``cycSecs`` (s), ``cycMps`` (m/s), optional ``cycGrade`` (rise/run, *not*
    percent); ``cycRoadType`` and any other column are ignored.

Rows are numbered as in the file (the header is row 1). Blank lines are
skipped.
"""

from __future__ import annotations

import codecs
import csv
import difflib
import io
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np

from evgym.errors import EvgymUserError, LocatedError, Where

__all__ = [
    "CycleFormatError",
    "DriveCycle",
    "bundled_cycle_info",
    "bundled_cycle_names",
    "cycle_from_arrays",
    "grade_from_altitude",
    "load_cycle",
    "read_cycle_csv",
]

MPS_PER_KPH = 1.0 / 3.6
MPS_PER_MPH = 0.44704  # exact: 1 mi = 1609.344 m, 1 h = 3600 s
KPH_PER_MPS = 3.6

ARRAYS_LABEL = "<arrays>"

# Plausibility limits. They are guards against unit mistakes, not physics.
# Assumption (ours): no public road is steeper than 100 % (45 deg); steepest
# streets are about 35-37 %. A larger |grade| almost certainly means percent
# was passed where rise/run was expected.
MAX_ABS_GRADE = 1.0
# Speed and acceleration of a cycle file (read_cycle_csv; DriveCycle arrays are not
# held to them, so that synthetic step traces stay possible from Python). Guards
# against unit mistakes, as the log loader's limits (evgym/discrepancy/logs.py):
# ASSUMPTION (ours): no road drive cycle exceeds 250 km/h (about 69 m/s). The bundled
# cycles peak at 91 (UDDS), 96 (HWFET), 129 (US06) and 131 km/h (WLTC 3b); the
# vehicles modelled are road cars, and 250 km/h is the speed at which fast production
# cars are commonly limited. A km/h trace read as m/s exceeds it as soon as the trace
# passes 69 km/h (every bundled cycle would).
MAX_SPEED_MPS = 250.0 / 3.6
# ASSUMPTION (ours): |acceleration| between two samples of at most 15 m/s^2 (about
# 1.5 g). A road tyre transmits about mu * g with a tyre-road friction coefficient mu
# of about 1 on dry asphalt (common vehicle-dynamics figure), so a road vehicle cannot
# follow a trace much beyond 1 g either way; 1.5 g leaves margin for sensor noise in
# recorded traces. The bundled cycles stay within 3.8 m/s^2 (US06). A time column in
# minutes, or speed in the wrong unit, lands far above it.
MAX_ABS_ACCEL_MPS2 = 15.0
# Ambient temperature: the range the vehicle models are offered for, shared by the
# cycle files, the envs' options and every command's --ambient-c. ASSUMPTION (ours):
# the usual automotive operating range, -40..55 degC (the papers validate their
# models over less: about -8..32 degC for the Bolt, -5..22 degC for the Volt).
# Recorded air temperatures lie within about -89..57 degC, so values far outside
# are kelvin or fahrenheit.
AMBIENT_RANGE_C = (-40.0, 55.0)

# Altitude -> grade defaults. The Bolt paper (bolt_bev_model_validated) resamples
# altitude to 1 Hz and applies "a low pass Butterworth filter" without giving its
# order or cutoff. Assumption (ours): 2nd order, 0.05 Hz cutoff (a 20 s period),
# run forward and backward (zero phase). Derived grades are clipped to +/-0.3
# (assumption: steeper than the steepest through roads, about 30 %, is noise).
ALTITUDE_FILTER_ORDER = 2
ALTITUDE_CUTOFF_HZ = 0.05
ALTITUDE_MIN_STEP_M = 0.1
ALTITUDE_MAX_ABS_GRADE = 0.3
# The 1 s grid of that method is allocated whole, so a longer trace is refused rather
# than exhausting memory (a stray 1e9 in a time cell). ASSUMPTION (ours): 1e6 s, 11.6
# days, is longer than any drive.
ALTITUDE_MAX_SPAN_S = 1.0e6
# Likewise DriveCycle.resample. ASSUMPTION (ours): 1e7 samples (116 days at 1 s, about
# 0.3 GB for a cycle's four arrays) is more than any drive needs.
MAX_RESAMPLE_SAMPLES = 1.0e7

_BUNDLED_FILES = {
    "udds": "udds.csv",
    "hwfet": "hwfet.csv",
    "us06": "us06.csv",
    "wltc3b": "wltc_3b.csv",
}
_BUNDLED_TITLES = {
    "udds": "EPA Urban Dynamometer Driving Schedule (FTP-72/LA4)",
    "hwfet": "EPA Highway Fuel Economy Test",
    "us06": "EPA US06 supplemental FTP",
    "wltc3b": "WLTC class 3b (UNECE GTR 15)",
}
_ALIASES = {"wltc_3b": "wltc3b", "wltc": "wltc3b"}


# --------------------------------------------------------------------------- errors


class CycleFormatError(LocatedError):
    """A drive cycle (file or arrays) is malformed.

    The message starts with the file (or ``"<arrays>"``), then the row (as
    numbered in the file, header = row 1) or the array index, then the column,
    where these apply (:func:`evgym.errors.location_prefix`). They are also
    available as attributes ``file``, ``row``, ``index`` and ``column`` (``None``
    when not applicable).
    """

    default_file = ARRAYS_LABEL


@dataclass(frozen=True)
class _Where(Where):
    """How to name a sample in error messages: file rows, or array indices."""

    file: str = ARRAYS_LABEL
    error_class = CycleFormatError


# --------------------------------------------------------------------------- validation


def _as_vector(value, field: str, where: _Where) -> np.ndarray:
    """Return a read-only float64 1-D copy of ``value`` or raise CycleFormatError."""
    try:
        arr = np.array(value, dtype=float, copy=True)
    except (TypeError, ValueError) as exc:
        raise where.at(f"cannot convert to float: {exc}", field) from None
    if arr.ndim != 1:
        raise where.at(f"expected a 1-D array, got shape {arr.shape}", field)
    arr.setflags(write=False)
    return arr


def _first(mask: np.ndarray) -> int | None:
    """Index of the first True in ``mask``, or None."""
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else None


def _check_finite(arr: np.ndarray, field: str, where: _Where) -> None:
    """Raise if any element is NaN or inf."""
    i = _first(~np.isfinite(arr))
    if i is not None:
        raise where.at(f"NaN or inf is not allowed (got {arr[i]!r})", field, i)


def _check_time(time_s: np.ndarray, where: _Where) -> None:
    """Raise unless time is strictly increasing."""
    i = _first(np.diff(time_s) <= 0.0)
    if i is None:
        return
    prev, cur = time_s[i], time_s[i + 1]
    kind = "duplicate time" if cur == prev else "time goes backwards"
    raise where.at(
        f"time must be strictly increasing; {kind}: {cur:g} follows {prev:g}", "time_s", i + 1
    )


def _check_range(arr, field, where, low, high, hint) -> None:
    """Raise if any element lies outside [low, high]."""
    i = _first((arr < low) | (arr > high))
    if i is not None:
        raise where.at(f"value {arr[i]:g} is outside [{low:g}, {high:g}]; {hint}", field, i)


def _check_cycle_arrays(time_s, speed_mps, grade, ambient_c, where: _Where) -> None:
    """Validate already-converted cycle arrays; raise CycleFormatError naming the sample."""
    n = time_s.size
    if n < 2:
        raise where.at(f"a cycle needs at least 2 samples, got {n}", "time_s")
    for field, arr in (("speed_mps", speed_mps), ("grade", grade), ("ambient_c", ambient_c)):
        if arr is not None and arr.size != n:
            raise where.at(f"length {arr.size} does not match time_s length {n}", field)
    for field, arr in (
        ("time_s", time_s),
        ("speed_mps", speed_mps),
        ("grade", grade),
        ("ambient_c", ambient_c),
    ):
        if arr is not None:
            _check_finite(arr, field, where)
    _check_time(time_s, where)
    i = _first(speed_mps < 0.0)
    if i is not None:
        raise where.at(f"speed must be >= 0, got {speed_mps[i]:g}", "speed_mps", i)
    if where.column("grade") == "grade_pct":  # a file's percent column: speak percent
        i = _first(np.abs(grade) > MAX_ABS_GRADE)
        if i is not None:
            raise where.at(f"value {100.0 * grade[i]:g} % is outside +/-"
                              f"{100.0 * MAX_ABS_GRADE:g} %; no public road is that steep",
                              "grade", i)
    grade_hint = "grade is rise/run (0.03 = 3 %), was percent passed?"
    _check_range(grade, "grade", where, -MAX_ABS_GRADE, MAX_ABS_GRADE, grade_hint)
    if ambient_c is not None:
        low, high = AMBIENT_RANGE_C
        _check_range(ambient_c, "ambient_c", where, low, high,
                     "ambient_c is in degC, within the range the models are offered for")


# --------------------------------------------------------------------------- DriveCycle


@dataclass(frozen=True, eq=False)
class DriveCycle:
    """An immutable speed-time trace in SI units.

    Attributes
    ----------
    name:
        Short identifier (``"udds"``, a file stem, ...).
    time_s:
        Sample times [s], strictly increasing; may start anywhere.
    speed_mps:
        Vehicle speed at each sample [m/s], >= 0.
    grade:
        Road grade at each sample, rise/run, positive uphill. ``None`` -> zeros.
    ambient_c:
        Ambient temperature at each sample [degC], or ``None`` if not given.
    source:
        Where the cycle came from (file path, ``"bundled: ..."`` or ``"<arrays>"``).

    The arrays are stored as read-only float64 copies, so neither the caller's
    arrays nor the cycle can be changed afterwards. Construction validates
    them and raises :class:`CycleFormatError` on bad input.
    """

    name: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    grade: np.ndarray
    ambient_c: np.ndarray | None = None
    source: str = ""

    def __post_init__(self) -> None:
        where = _Where(file=self.source or ARRAYS_LABEL)
        time_s = _as_vector(self.time_s, "time_s", where)
        speed = _as_vector(self.speed_mps, "speed_mps", where)
        if self.grade is None:
            grade = np.zeros_like(time_s)
            grade.setflags(write=False)
        else:
            grade = _as_vector(self.grade, "grade", where)
        ambient = None if self.ambient_c is None else _as_vector(self.ambient_c, "ambient_c", where)
        _check_cycle_arrays(time_s, speed, grade, ambient, where)
        object.__setattr__(self, "name", str(self.name))
        object.__setattr__(self, "source", str(self.source))
        object.__setattr__(self, "time_s", time_s)
        object.__setattr__(self, "speed_mps", speed)
        object.__setattr__(self, "grade", grade)
        object.__setattr__(self, "ambient_c", ambient)

    def __repr__(self) -> str:
        return (
            f"DriveCycle(name={self.name!r}, samples={self.time_s.size}, "
            f"duration_s={self.duration_s:g}, distance_km={self.distance_km:.4f}, "
            f"ambient={'yes' if self.ambient_c is not None else 'no'}, source={self.source!r})"
        )

    def __reduce__(self):
        # Rebuild through __init__ so unpickled/deep-copied arrays are read-only again.
        fields = (self.name, self.time_s, self.speed_mps, self.grade, self.ambient_c, self.source)
        return (type(self), fields)

    # ---- derived quantities

    @property
    def duration_s(self) -> float:
        """Time from first to last sample [s]."""
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def distance_m(self) -> float:
        """Distance travelled [m], trapezoid rule over the samples."""
        v = self.speed_mps
        return float(np.sum(0.5 * (v[:-1] + v[1:]) * np.diff(self.time_s)))

    @property
    def distance_km(self) -> float:
        """Distance travelled [km]."""
        return self.distance_m / 1000.0

    @property
    def max_speed_mps(self) -> float:
        """Highest sample speed [m/s]."""
        return float(np.max(self.speed_mps))

    @property
    def mean_speed_mps(self) -> float:
        """Distance over duration [m/s] (stops included)."""
        return self.distance_m / self.duration_s

    @property
    def n_steps(self) -> int:
        """Number of steps between samples (samples - 1)."""
        return int(self.time_s.size - 1)

    @property
    def dt_s(self) -> float:
        """Median time step [s]."""
        return float(np.median(np.diff(self.time_s)))

    # ---- transformations

    def resample(self, dt_s: float) -> DriveCycle:
        """Linearly interpolate onto a uniform grid of step ``dt_s`` [s].

        The grid starts at ``time_s[0]`` and runs to ``time_s[-1]``; the end
        sample is included when it lands on the grid within 1e-9 s (relative to
        the time magnitude, for large clocks); otherwise the grid stops at the
        last point before the end. Linear interpolation never exceeds the
        original speed range. Raises ``ValueError`` if ``dt_s`` is not a
        positive finite number or leaves fewer than 2 samples, and
        :class:`CycleFormatError` if it would make more than
        :data:`MAX_RESAMPLE_SAMPLES` (a stray huge time in the file).
        """
        dt = _positive_finite(dt_s, "dt_s")
        t0, t1 = float(self.time_s[0]), float(self.time_s[-1])
        tol = _time_tol(t1)
        if not (t1 - t0) / dt < MAX_RESAMPLE_SAMPLES:
            raise CycleFormatError(
                f"the trace spans {t1 - t0:g} s; resampling it at dt_s={dt:g} would make more "
                f"than {MAX_RESAMPLE_SAMPLES:g} samples", file=self.source or ARRAYS_LABEL,
                column="time_s")
        k = math.floor((t1 - t0) / dt)
        if t0 + (k + 1) * dt <= t1 + tol:
            k += 1
        grid = t0 + dt * np.arange(k + 1, dtype=float)
        if abs(grid[-1] - t1) <= tol:
            grid[-1] = t1
        if grid.size < 2:
            raise EvgymUserError(
                f"dt_s={dt:g} is longer than the cycle {self.name!r} ({self.duration_s:g} s); "
                "resampling would leave fewer than 2 samples"
            )
        return self._interpolated(grid, f"{self.source} (resampled, dt_s={dt:g})")

    def segment(self, start_s: float, end_s: float) -> DriveCycle:
        """Sub-trace from ``start_s`` to ``end_s`` [s] on this cycle's clock.

        Samples strictly inside the window are kept; the two ends are linearly
        interpolated when they fall between samples. The result keeps the
        parent's clock (its ``time_s[0] == start_s``) and name; subtract
        ``time_s[0]`` for a zero-based clock. Raises ``EvgymUserError`` (a ValueError) unless
        ``time_s[0] <= start_s < end_s <= time_s[-1]``.
        """
        start = float(start_s)
        end = float(end_s)
        t0, t1 = float(self.time_s[0]), float(self.time_s[-1])
        tol = _time_tol(t1)
        if not (math.isfinite(start) and math.isfinite(end)) or not start < end:
            raise EvgymUserError(f"segment needs finite start_s < end_s, got {start_s!r}, "
                                 f"{end_s!r}")
        if start < t0 - tol or end > t1 + tol:
            raise EvgymUserError(
                f"segment [{start:g}, {end:g}] s is outside cycle {self.name!r} [{t0:g}, {t1:g}] s"
            )
        start, end = max(start, t0), min(end, t1)
        t = self.time_s
        inner = t[(t > start + tol) & (t < end - tol)]
        grid = np.concatenate(([start], inner, [end]))
        return self._interpolated(grid, f"{self.source} (segment {start:g}-{end:g} s)")

    def _interpolated(self, grid: np.ndarray, source: str) -> DriveCycle:
        """A new cycle with every signal linearly interpolated onto ``grid``."""
        t = self.time_s
        speed = np.interp(grid, t, self.speed_mps)
        # np.interp can overshoot an end value by an ulp; keep the range exact.
        speed = np.clip(speed, 0.0, self.max_speed_mps)
        grade = np.interp(grid, t, self.grade)
        ambient = None if self.ambient_c is None else np.interp(grid, t, self.ambient_c)
        return DriveCycle(self.name, grid, speed, grade, ambient, source)

    def step_arrays(self) -> dict[str, np.ndarray]:
        """Per-step quantities, each of length :attr:`n_steps`.

        Step ``k`` runs from sample ``k`` to ``k + 1``. Keys: ``dt_s``,
        ``v0_mps``, ``v1_mps``, ``v_mean_mps`` = (v0+v1)/2, ``accel_mps2`` =
        (v1-v0)/dt, ``grade`` (mean of the two ends) and, only when the cycle
        has ambient temperature, ``ambient_c`` (mean of the ends). With this
        scheme ``m*accel*v_mean*dt == m/2*(v1**2 - v0**2)``: the inertial work
        equals the kinetic energy change exactly (up to rounding).
        The arrays are fresh and may be modified by the caller.
        """
        v = self.speed_mps
        dt = np.diff(self.time_s)
        v0 = v[:-1].copy()
        v1 = v[1:].copy()
        steps = {
            "dt_s": dt,
            "v0_mps": v0,
            "v1_mps": v1,
            "v_mean_mps": 0.5 * (v0 + v1),
            "accel_mps2": (v1 - v0) / dt,
            "grade": 0.5 * (self.grade[:-1] + self.grade[1:]),
        }
        if self.ambient_c is not None:
            steps["ambient_c"] = 0.5 * (self.ambient_c[:-1] + self.ambient_c[1:])
        return steps

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the cycle in evgym CSV format and return the path.

        Columns: ``time_s``, ``speed_mps``, ``grade_pct`` and, if present,
        ``ambient_c``; floats are written with ``repr`` (shortest exact form).
        """
        path = Path(path)
        header = ["time_s", "speed_mps", "grade_pct"]
        columns = [self.time_s, self.speed_mps, self.grade * 100.0]
        if self.ambient_c is not None:
            header.append("ambient_c")
            columns.append(self.ambient_c)
        with open(path, "w", encoding="utf-8", newline="") as fh:
            writer = csv.writer(fh, lineterminator="\n")
            writer.writerow(header)
            for row in zip(*columns, strict=True):
                writer.writerow([repr(float(x)) for x in row])
        return path


def _time_tol(t_end: float) -> float:
    """Tolerance for 'same time' comparisons: 1e-9 s, relative for large clocks."""
    return 1e-9 * max(1.0, abs(t_end))


def _positive_finite(value, label: str) -> float:
    """Return ``value`` as float or raise ValueError unless it is finite and > 0."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{label} must be a positive number, got {value!r}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"{label} must be a positive finite number, got {value!r}")
    return x


def cycle_from_arrays(
    time_s,
    speed_mps,
    *,
    grade=None,
    ambient_c=None,
    name: str = "custom",
) -> DriveCycle:
    """Build a :class:`DriveCycle` from array-likes in SI units.

    ``grade`` (rise/run) and ``ambient_c`` (degC) may be arrays of the same
    length as ``time_s``, scalars (held constant) or ``None`` (zero grade / no
    ambient). Inputs are copied, never modified. Errors name ``"<arrays>"``,
    the array index and the array.
    """
    n = np.shape(time_s)[0] if np.ndim(time_s) >= 1 else 1
    if grade is not None and np.ndim(grade) == 0:
        grade = np.full(n, float(grade))
    if ambient_c is not None and np.ndim(ambient_c) == 0:
        ambient_c = np.full(n, float(ambient_c))
    return DriveCycle(name, time_s, speed_mps, grade, ambient_c, ARRAYS_LABEL)


# --------------------------------------------------------------------------- altitude -> grade


def grade_from_altitude(
    time_s,
    speed_mps,
    altitude_m,
    *,
    cutoff_hz: float = ALTITUDE_CUTOFF_HZ,
    order: int = ALTITUDE_FILTER_ORDER,
    min_step_m: float = ALTITUDE_MIN_STEP_M,
    max_abs_grade: float = ALTITUDE_MAX_ABS_GRADE,
) -> np.ndarray:
    """Road grade (rise/run) at each sample, derived from an altitude trace.

    Method (after bolt_bev_model_validated, which resamples altitude to 1 Hz and
    low-pass filters it with a Butterworth filter):

    1. resample altitude and travelled distance onto a uniform grid of about
       1 s spacing covering the whole trace;
    2. filter the altitude with a zero-phase (``filtfilt``) Butterworth low-pass,
       ``order`` 2 and ``cutoff_hz`` 0.05 by default (assumed: the paper gives
       neither), padded by odd extension so a constant slope is preserved up to
       the ends. A trace of 3*(order+1) samples or fewer, too short for
       ``filtfilt``, is used unfiltered;
    3. grade = d(altitude)/d(distance) by central differences where the distance
       increment per grid step exceeds ``min_step_m`` (0.1 m), else 0 (standing
       still, the grade is undefined and has no effect on energy);
    4. clip to +/- ``max_abs_grade`` (0.3, assumed) and interpolate back onto
       ``time_s``.

    Limitation: the filter smooths altitude in time, not distance, so just
    after a start from rest (little distance, smeared altitude change) the grade
    can be off by a few percent for a few seconds; the clip bounds it.

    Inputs are not modified; a new array is returned.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    h = np.asarray(altitude_m, dtype=float)
    if not (t.ndim == 1 and t.shape == v.shape == h.shape and t.size >= 2):
        raise ValueError(
            "time_s, speed_mps and altitude_m must be 1-D arrays of one length >= 2, got shapes "
            f"{t.shape}, {v.shape}, {h.shape}"
        )
    if not np.all(np.diff(t) > 0.0):
        raise ValueError("time_s must be strictly increasing")
    if not t[-1] - t[0] <= ALTITUDE_MAX_SPAN_S:
        raise ValueError(f"time_s spans {t[-1] - t[0]:g} s; a grade is derived from altitude "
                         f"over at most {ALTITUDE_MAX_SPAN_S:g} s (a 1 s grid)")
    n_grid = max(2, math.ceil(t[-1] - t[0] - 1e-9) + 1)
    grid = np.linspace(t[0], t[-1], n_grid)
    fs_hz = 1.0 / (grid[1] - grid[0])
    h_grid = _lowpass(np.interp(grid, t, h), fs_hz, cutoff_hz, order)
    dist = np.concatenate(([0.0], np.cumsum(0.5 * (v[:-1] + v[1:]) * np.diff(t))))
    d_grid = np.interp(grid, t, dist)
    dh = np.gradient(h_grid)
    dd = np.gradient(d_grid)
    moving = dd > min_step_m
    grade = np.zeros_like(dh)
    grade[moving] = dh[moving] / dd[moving]
    grade = np.clip(grade, -max_abs_grade, max_abs_grade)
    return np.interp(t, grid, grade)


def _lowpass(x: np.ndarray, fs_hz: float, cutoff_hz: float, order: int) -> np.ndarray:
    """Zero-phase Butterworth low-pass of ``x``; ``x`` unfiltered if too short."""
    from scipy.signal import butter, filtfilt  # lazy: keep `import evgym` light

    nyquist = 0.5 * fs_hz
    if not 0.0 < cutoff_hz < nyquist:
        raise ValueError(f"cutoff_hz must be in (0, {nyquist:g}) Hz, got {cutoff_hz!r}")
    b, a = butter(order, cutoff_hz, btype="low", fs=fs_hz)
    if x.size <= 3 * max(len(a), len(b)):  # shorter than filtfilt's minimum padding
        return x.copy()
    # Odd extension over ~10 filter periods (filtfilt's default, 3*(order+1)
    # samples, leaves a visible start-up transient on a ramp): a constant slope
    # then passes through unchanged up to the ends of the trace.
    padlen = min(x.size - 1, math.ceil(10.0 * fs_hz / cutoff_hz))
    return filtfilt(b, a, x, padtype="odd", padlen=padlen)


# --------------------------------------------------------------------------- CSV reading


@dataclass(frozen=True)
class _Column:
    """One column the reader uses: which field, where, and how to scale it to SI."""

    field: str  # time_s | speed_mps | grade | altitude_m | ambient_c
    name: str  # as written in the header
    index: int
    scale: float = 1.0


_SPEED_UNITS = {"speed_kph": MPS_PER_KPH, "speed_mph": MPS_PER_MPH, "speed_mps": 1.0}
# Quantities whose unit must be one we know; other unit suffixes are errors.
_KNOWN_UNITS = {
    "speed": tuple(_SPEED_UNITS),
    "grade": ("grade_pct",),
    "altitude": ("altitude_m",),
    "ambient": ("ambient_c",),
}

# Other names of those quantities: an error too, rather than a silently flat road.
_SYNONYMS = {"elevation": "altitude", "slope": "grade", "velocity": "speed"}
_FASTSIM_ONLY = ("cycgrade", "cycmps", "cycroadtype")


def read_cycle_csv(path: str | os.PathLike, *, name: str | None = None) -> DriveCycle:
    """Read a drive cycle CSV (evgym or FASTSim format, see the module docstring).

    ``name`` defaults to the file stem. A UTF-8 byte-order mark and CRLF line
    endings are accepted. Raises :class:`CycleFormatError` naming the file, row
    and column for a malformed file, and for a trace faster than
    :data:`MAX_SPEED_MPS` or with an acceleration beyond :data:`MAX_ABS_ACCEL_MPS2`;
    ``OSError`` if it cannot be opened.
    """
    path = Path(path)
    label = str(path)
    text = _decode_utf8(path.read_bytes(), label)
    return _parse_cycle(io.StringIO(text, newline=""), label=label, name=name or path.stem,
                        source=label)


def _decode_utf8(raw: bytes, label: str) -> str:
    """File bytes as text (a UTF-8 byte-order mark dropped); the error names row and byte."""
    skip = len(codecs.BOM_UTF8) if raw.startswith(codecs.BOM_UTF8) else 0
    try:
        return raw[skip:].decode("utf-8")
    except UnicodeDecodeError as exc:
        at = skip + exc.start
        raise CycleFormatError(f"not UTF-8 text ({exc.reason} at byte {at})", file=label,
                               row=raw.count(b"\n", 0, at) + 1) from None


def _parse_cycle(lines: Iterable[str], *, label: str, name: str, source: str) -> DriveCycle:
    """Parse CSV text lines into a validated DriveCycle."""
    reader = csv.reader(lines)
    try:
        header, header_row = _read_header(reader, label)
        columns = _detect_columns(header, label, header_row)
        values, rows = _read_values(reader, columns, len(header), label, header_row)
    except csv.Error as exc:
        raise CycleFormatError(
            f"CSV syntax error: {exc}", file=label, row=reader.line_num
        ) from None
    return _build_cycle(values, rows, columns, label=label, name=name, source=source)


def _read_header(reader, label: str) -> tuple[list[str], int]:
    """First non-blank row, stripped; raise if the file is empty."""
    for row in reader:
        if any(cell.strip() for cell in row):
            return [cell.strip() for cell in row], reader.line_num
    raise CycleFormatError("empty file: no header row", file=label, row=1)


def _detect_columns(header: list[str], label: str, header_row: int) -> dict[str, _Column]:
    """Map fields to header columns, detecting evgym vs FASTSim format."""
    lookup: dict[str, int] = {}
    for i, col in enumerate(header):
        key = col.lower()
        if key and key in lookup:
            raise CycleFormatError("duplicate column name", file=label, row=header_row, column=col)
        lookup[key] = i
    has_evgym, has_fastsim = "time_s" in lookup, "cycsecs" in lookup
    if has_evgym and has_fastsim:
        raise CycleFormatError(
            "both 'time_s' (evgym format) and 'cycSecs' (FASTSim format) found; use one format",
            file=label,
            row=header_row,
        )
    if has_fastsim:
        return _fastsim_columns(header, lookup, label, header_row)
    if has_evgym:
        return _evgym_columns(header, lookup, label, header_row)
    raise _missing(
        "'time_s' (evgym format) or 'cycSecs' (FASTSim format)", header, label, header_row
    )


def _missing(what: str, header: list[str], label: str, header_row: int) -> CycleFormatError:
    """Error for a missing required column, listing the columns found."""
    found = ", ".join(repr(c) for c in header)
    return CycleFormatError(
        f"missing required column {what}; found columns: {found}", file=label, row=header_row
    )


def _fastsim_columns(header, lookup, label, header_row) -> dict[str, _Column]:
    """Columns of a FASTSim cycle: cycSecs, cycMps, optional cycGrade (rise/run)."""
    if "cycmps" not in lookup:
        raise _missing("'cycMps' (FASTSim format)", header, label, header_row)
    cols = {
        "time_s": _Column("time_s", header[lookup["cycsecs"]], lookup["cycsecs"]),
        "speed_mps": _Column("speed_mps", header[lookup["cycmps"]], lookup["cycmps"]),
    }
    if "cycgrade" in lookup:
        cols["grade"] = _Column("grade", header[lookup["cycgrade"]], lookup["cycgrade"])
    return cols


def _evgym_columns(header, lookup, label, header_row) -> dict[str, _Column]:
    """Columns of an evgym cycle: time_s, one speed_<unit>, grade_pct|altitude_m, ambient_c."""
    _reject_unknown_units(header, label, header_row)
    cols = {"time_s": _Column("time_s", header[lookup["time_s"]], lookup["time_s"])}
    speeds = [key for key in _SPEED_UNITS if key in lookup]
    if not speeds:
        raise _missing("speed_kph, speed_mph or speed_mps", header, label, header_row)
    if len(speeds) > 1:
        names = " and ".join(header[lookup[k]] for k in speeds)
        raise CycleFormatError(
            f"both {names} given; give exactly one speed column",
            file=label,
            row=header_row,
            column=header[lookup[speeds[1]]],
        )
    key = speeds[0]
    cols["speed_mps"] = _Column("speed_mps", header[lookup[key]], lookup[key], _SPEED_UNITS[key])
    if "grade_pct" in lookup and "altitude_m" in lookup:
        raise CycleFormatError(
            "both grade_pct and altitude_m given; give one (grade is derived from altitude)",
            file=label,
            row=header_row,
            column=header[lookup["altitude_m"]],
        )
    optional = (("grade_pct", "grade", 0.01), ("altitude_m", "altitude_m", 1.0))
    for key, field, scale in (*optional, ("ambient_c", "ambient_c", 1.0)):
        if key in lookup:
            cols[field] = _Column(field, header[lookup[key]], lookup[key], scale)
    return cols


def _reject_unknown_units(header: list[str], label: str, header_row: int) -> None:
    """Raise for columns like speed_kmh or grade_deg instead of silently ignoring them."""
    for col in header:
        key = col.lower()
        if key in _FASTSIM_ONLY:
            raise CycleFormatError(
                f"FASTSim column {col!r} in an evgym-format file (it has 'time_s'); use the "
                "evgym columns (grade_pct, speed_mps, ...) or the FASTSim ones throughout",
                file=label, row=header_row, column=col)
        for synonym, quantity in _SYNONYMS.items():
            if key == synonym or key.startswith(synonym + "_"):
                raise CycleFormatError(
                    f"column {col!r} looks like {quantity}, which is read only as "
                    + ", ".join(_KNOWN_UNITS[quantity]) + "; rename it",
                    file=label, row=header_row, column=col)
        for quantity, allowed in _KNOWN_UNITS.items():
            if (key == quantity or key.startswith(quantity + "_")) and key not in allowed:
                raise CycleFormatError(
                    f"unknown {quantity} unit in column {col!r}; expected one of "
                    + ", ".join(allowed),
                    file=label,
                    row=header_row,
                    column=col,
                )


def _read_values(reader, columns, n_header, label, header_row):
    """Read the used columns of every data row as floats; return (values, rows)."""
    values: dict[str, list[float]] = {field: [] for field in columns}
    rows: list[int] = []
    for row in reader:
        if not any(cell.strip() for cell in row):
            continue
        line = reader.line_num
        if len(row) > n_header and any(cell.strip() for cell in row[n_header:]):
            raise CycleFormatError(
                f"row has {len(row)} cells but the header has {n_header}", file=label, row=line
            )
        for col in columns.values():
            values[col.field].append(_parse_cell(row, col, label, line, n_header))
        rows.append(line)
    if not rows:
        raise CycleFormatError("no data rows below the header", file=label, row=header_row + 1)
    return values, np.asarray(rows, dtype=int)


def _parse_cell(row: list[str], col: _Column, label: str, line: int, n_header: int) -> float:
    """One cell as a finite float, or a CycleFormatError naming row and column."""
    if col.index >= len(row):
        raise CycleFormatError(
            f"missing cell (row has {len(row)} cells, header has {n_header})",
            file=label,
            row=line,
            column=col.name,
        )
    text = row[col.index].strip()
    if not text:
        raise CycleFormatError("empty cell", file=label, row=line, column=col.name)
    try:
        value = float(text)
    except ValueError:
        raise CycleFormatError(
            f"not a number: {text!r}", file=label, row=line, column=col.name
        ) from None
    if not math.isfinite(value):
        raise CycleFormatError(
            f"NaN or inf is not allowed: {text!r}", file=label, row=line, column=col.name
        )
    return value * col.scale


def _build_cycle(values, rows, columns, *, label, name, source) -> DriveCycle:
    """Turn parsed columns into a DriveCycle, validating with file rows in errors."""
    names = {col.field: col.name for col in columns.values()}
    names.setdefault("grade", names.get("altitude_m", "grade"))
    where = _Where(file=label, rows=rows, columns=names)
    time_s = np.asarray(values["time_s"], dtype=float)
    speed = np.asarray(values["speed_mps"], dtype=float)
    if time_s.size < 2:
        raise where.at(f"a cycle needs at least 2 data rows, got {time_s.size}", None, 0)
    _check_time(time_s, where)
    i = _first(speed < 0.0)
    if i is not None:
        raw = speed[i] / columns["speed_mps"].scale  # as written in the file
        raise where.at(f"speed must be >= 0, got {raw:g}", "speed_mps", i)
    _check_plausible_motion(time_s, speed, columns["speed_mps"].scale, where)
    if "altitude_m" in values:
        span = time_s[-1] - time_s[0]
        if not span <= ALTITUDE_MAX_SPAN_S:
            raise where.at(f"the trace spans {span:g} s; a grade is derived from altitude "
                              f"over at most {ALTITUDE_MAX_SPAN_S:g} s (a 1 s grid)", "time_s",
                              time_s.size - 1)
        grade = grade_from_altitude(time_s, speed, np.asarray(values["altitude_m"]))
    elif "grade" in values:
        grade = np.asarray(values["grade"], dtype=float)
    else:
        grade = np.zeros_like(time_s)
    ambient = np.asarray(values["ambient_c"], dtype=float) if "ambient_c" in values else None
    _check_cycle_arrays(time_s, speed, grade, ambient, where)
    return DriveCycle(name, time_s, speed, grade, ambient, source)


def _check_plausible_motion(time_s: np.ndarray, speed_mps: np.ndarray, scale: float,
                            where: _Where) -> None:
    """Raise CycleFormatError at the first sample above :data:`MAX_SPEED_MPS`, or the
    first step whose acceleration exceeds :data:`MAX_ABS_ACCEL_MPS2` (the row named is
    the step's end); ``scale`` converts the file's speed unit to m/s."""
    i = _first(speed_mps > MAX_SPEED_MPS)
    if i is not None:
        raise where.at(
            f"speed {speed_mps[i] / scale:g} ({speed_mps[i] * KPH_PER_MPS:g} km/h) at t = "
            f"{time_s[i]:g} s is above {MAX_SPEED_MPS * KPH_PER_MPS:g} km/h, faster than a "
            "road drive cycle goes; is the speed in the unit its column name says?",
            "speed_mps", i)
    accel = np.diff(speed_mps) / np.diff(time_s)
    k = _first(np.abs(accel) > MAX_ABS_ACCEL_MPS2)
    if k is not None:
        raise where.at(
            f"acceleration {accel[k]:g} m/s^2 ({accel[k] / 9.80665:.1f} g) from t = "
            f"{time_s[k]:g} s to {time_s[k + 1]:g} s is beyond +-{MAX_ABS_ACCEL_MPS2:g} "
            "m/s^2, more than road tyres can transmit; are time in s and speed in the unit "
            "its column name says?", "speed_mps", k + 1)


# --------------------------------------------------------------------------- bundled cycles


def bundled_cycle_names() -> list[str]:
    """Names of the cycles shipped with evgym: ``["udds", "hwfet", "us06", "wltc3b"]``."""
    return list(_BUNDLED_FILES)


def bundled_cycle_info() -> list[dict]:
    """Summary of each bundled cycle (for ``evgym cycles``), in km/h at the edge."""
    info = []
    for name in bundled_cycle_names():
        cycle = _load_bundled(name)
        info.append(
            {
                "name": name,
                "duration_s": cycle.duration_s,
                "distance_km": cycle.distance_km,
                "max_speed_kph": cycle.max_speed_mps * KPH_PER_MPS,
                "mean_speed_kph": cycle.mean_speed_mps * KPH_PER_MPS,
            }
        )
    return info


def _canonical_bundled(name: str) -> str | None:
    """Canonical bundled name for ``name`` (case-insensitive, aliases), or None."""
    key = name.strip().lower().replace("-", "_")
    key = _ALIASES.get(key, key)
    return key if key in _BUNDLED_FILES else None


@cache
def _load_bundled(name: str) -> DriveCycle:
    """Read a bundled cycle from package data (cached; cycles are immutable)."""
    filename = _BUNDLED_FILES[name]
    resource = resources.files("evgym.cycles").joinpath("data", filename)
    source = f"bundled: {filename}, {_BUNDLED_TITLES[name]} (from FASTSim 2.1.5 resources)"
    with resource.open("r", encoding="utf-8-sig", newline="") as fh:
        return _parse_cycle(fh, label=f"evgym/cycles/data/{filename}", name=name, source=source)


def load_cycle(name_or_path: str | os.PathLike, *, dt_s: float | None = None) -> DriveCycle:
    """Load a bundled cycle by name, or a user CSV by path; optionally resample.

    Bundled names are matched case-insensitively (``udds``, ``hwfet``, ``us06``,
    ``wltc3b``; aliases ``wltc_3b`` and ``wltc``) and take precedence over a file
    of the same name in the working directory. Anything else must be an
    existing CSV file (see :func:`read_cycle_csv`). An unknown name raises
    ``ValueError`` listing the bundled names, with a close-match hint.
    If ``dt_s`` is given the cycle is resampled to that step.
    """
    cycle = None
    if isinstance(name_or_path, str):
        canonical = _canonical_bundled(name_or_path)
        if canonical is not None:
            cycle = _load_bundled(canonical)
    if cycle is None:
        path = Path(name_or_path)
        if not path.is_file():
            raise EvgymUserError(_unknown_cycle_message(name_or_path, path))
        cycle = read_cycle_csv(path)
    return cycle if dt_s is None else cycle.resample(dt_s)


def _unknown_cycle_message(name_or_path, path: Path) -> str:
    """Explain an unknown cycle name, listing bundled names and a close match."""
    if path.is_dir():
        what = "is a directory, not a CSV file"
    else:
        what = "is neither a bundled cycle name nor an existing file"
    message = (
        f"unknown cycle {os.fspath(name_or_path)!r}: it {what}. Bundled cycles: "
        f"{', '.join(bundled_cycle_names())} (aliases: {', '.join(_ALIASES)})"
    )
    key = path.stem.lower() if path.suffix.lower() == ".csv" else os.fspath(name_or_path).lower()
    candidates = bundled_cycle_names() + list(_ALIASES)
    match = difflib.get_close_matches(key, candidates, n=1, cutoff=0.6)
    if match:
        message += f"; did you mean {_ALIASES.get(match[0], match[0])!r}?"
    return message
