"""Sensor models: clean model signals on the step grid -> measured-like samples.

A CAN logger does not see the model's 1 Hz step signals. Each signal arrives at
its own rate, delayed, sometimes refreshed only every few seconds, with noise
and quantised to the resolution of its CAN message. :func:`measure` applies
those effects so that synthetic logs look like a logger's output; the result
uses file columns in edge units (km/h, %, rpm) as in
:mod:`evgym.discrepancy.schema`, ready to be merged onto one time axis.

How a step signal is read as a continuous signal depends on its kind:

``point``
    N+1 values at the grid points t_0 .. t_N, linear in between (the model
    assumes constant acceleration within a step). Used for ``speed_mps``.
``state``
    N+1 values: the initial value at t_0 followed by the N step-end values,
    linear in between (SOC, temperatures).
``flow``
    N values, piecewise constant over each step [t_k, t_k+1) (currents,
    power, fuel rate, HVAC, engine speed and torque, grade, ambient).
``discrete``
    N values, piecewise constant over each step, never noisy (mode, gear).

Changing one sensor: specs are frozen dataclasses, so use
``dataclasses.replace`` or :func:`apply_overrides`::

    sensors = apply_overrides(DEFAULT_SENSORS, hvac_w={"hold_s": 5.0},
                              batt_current_a={"offset_s": 0.2})
    measure(signals, DEFAULT_KINDS, sensors=sensors, rng=rng)

Pure NumPy, no I/O; nothing passed in is modified.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from types import MappingProxyType

import numpy as np

KINDS = ("point", "state", "flow", "discrete")

# Tolerance (in units of one step / one sample period) that keeps a time that
# lands on a grid point, up to rounding, on that grid point.
_EPS = 1e-9


@dataclass(frozen=True)
class SensorSpec:
    """How one canonical signal is logged.

    ``column`` is the file column written (edge units); SI value * ``scale``
    = file value. ``resolution`` (quantisation step) and ``noise_std`` (white
    Gaussian, added before quantisation) are in file units. The sample stamped
    ``t`` holds the value at ``t - offset_s``. With ``hold_s > 0`` the sensor
    refreshes only at ``phase_s + m * hold_s`` after the log start and repeats
    its last reading (noise included) in between. The first sample is at
    ``phase_s`` after the log start.
    """

    column: str
    scale: float
    rate_hz: float
    resolution: float
    noise_std: float
    offset_s: float = 0.0
    hold_s: float = 0.0
    phase_s: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.column, str) or not self.column:
            raise ValueError(f"SensorSpec.column must be a non-empty string, got {self.column!r}")
        checks = (
            ("scale", math.isfinite(self.scale) and self.scale != 0.0, "finite and non-zero"),
            ("rate_hz", math.isfinite(self.rate_hz) and self.rate_hz > 0.0, "finite and > 0"),
            ("resolution", math.isfinite(self.resolution) and self.resolution >= 0.0,
             "finite and >= 0"),
            ("noise_std", math.isfinite(self.noise_std) and self.noise_std >= 0.0,
             "finite and >= 0"),
            ("offset_s", math.isfinite(self.offset_s), "finite"),
            ("hold_s", math.isfinite(self.hold_s) and self.hold_s >= 0.0, "finite and >= 0"),
            ("phase_s", math.isfinite(self.phase_s) and self.phase_s >= 0.0, "finite and >= 0"),
        )
        for name, ok, rule in checks:
            if not ok:
                raise ValueError(
                    f"SensorSpec({self.column!r}).{name} must be {rule}, "
                    f"got {getattr(self, name)!r}"
                )


_RPM_PER_RADPS = 30.0 / math.pi

# Resolutions marked "Table 2" are from bev_calibration_from_can, Table 2 (the
# smallest value change seen on the test car's CAN bus). The 20 Hz rate of the
# fast signals follows from its CAN messages arriving about 50 ms apart. Every
# other number (rates of slow signals, all noise levels, the HVAC hold) is an
# assumption: a typical CAN logger, chosen so that quantisation rather than
# noise dominates, as the paper reports.
DEFAULT_SENSORS: Mapping[str, SensorSpec] = MappingProxyType({
    # Table 2: 1 km/h; 20 Hz from ~50 ms CAN spacing; noise 0.1 km/h assumed.
    "speed_mps": SensorSpec("speed_kph", 3.6, 20.0, 1.0, 0.1),
    # Table 2: 0.5 %; 1 Hz and noise 0.02 % assumed (BMS SOC is a filtered value).
    "soc": SensorSpec("soc_pct", 100.0, 1.0, 0.5, 0.02),
    # Table 2: 2 V; 20 Hz from ~50 ms CAN spacing; noise 0.5 V assumed.
    "batt_voltage_v": SensorSpec("batt_voltage_v", 1.0, 20.0, 2.0, 0.5),
    # Table 2: 1 A; 20 Hz from ~50 ms CAN spacing; noise 0.5 A assumed.
    "batt_current_a": SensorSpec("batt_current_a", 1.0, 20.0, 1.0, 0.5),
    # Table 2: 1 rpm; 10 Hz assumed. No noise: crank-tooth timing computed by the ECU.
    "eng_speed_radps": SensorSpec("eng_speed_rpm", _RPM_PER_RADPS, 10.0, 1.0, 0.0),
    # Table 2: 1 rpm (motor speed); 20 Hz like the other fast signals, noise 1 rpm assumed.
    "mot_speed_radps": SensorSpec("mot_speed_rpm", _RPM_PER_RADPS, 20.0, 1.0, 1.0),
    # ABS wheel speed: 20 Hz, 0.01 rad/s steps (schema), no noise; all ASSUMPTIONS.
    "wheel_speed_radps": SensorSpec("wheel_speed_radps", 1.0, 20.0, 0.01, 0.0),
    # Table 2: 0.1 N*m; 10 Hz assumed. No noise: the bus carries the ECU's torque
    # model output, a computed value (quantised, not a noisy measurement).
    "eng_torque_nm": SensorSpec("eng_torque_nm", 1.0, 10.0, 0.1, 0.0),
    # Assumed: 10 Hz, 0.01 g/s (schema resolution), noise 0.01 g/s.
    "fuel_rate_gps": SensorSpec("fuel_rate_gps", 1.0, 10.0, 0.01, 0.01),
    # Assumed: 1 Hz, 0.5 degC (schema resolution), noise 0.1 degC.
    "ambient_c": SensorSpec("ambient_c", 1.0, 1.0, 0.5, 0.1),
    # Assumed: 1 Hz, 1 degC (schema resolution), noise 0.2 degC.
    "coolant_c": SensorSpec("coolant_c", 1.0, 1.0, 1.0, 0.2),
    "catalyst_c": SensorSpec("catalyst_c", 1.0, 1.0, 1.0, 0.2),
    # Assumed: HVAC power reported at 1 Hz but refreshed only every 10 s, 50 W
    # steps (schema resolution), noise 20 W.
    "hvac_w": SensorSpec("hvac_w", 1.0, 1.0, 50.0, 20.0, hold_s=10.0),
    # Assumed: grade from a survey/map, logged as percent at 1 Hz in 0.1 % steps,
    # no noise.
    "grade": SensorSpec("grade_pct", 100.0, 1.0, 0.1, 0.0),
    # Assumed: status messages at 10 Hz, exact.
    "mode": SensorSpec("mode", 1.0, 10.0, 0.0, 0.0),
    "gear": SensorSpec("gear", 1.0, 10.0, 0.0, 0.0),
})

# Convenience: the kind of each canonical signal as evgym's models produce it.
DEFAULT_KINDS: Mapping[str, str] = MappingProxyType({
    "speed_mps": "point",
    "mot_speed_radps": "point",
    "wheel_speed_radps": "point",
    "soc": "state",
    "coolant_c": "state",
    "catalyst_c": "state",
    "batt_current_a": "flow",
    "batt_voltage_v": "flow",
    "eng_speed_radps": "flow",
    "eng_torque_nm": "flow",
    "fuel_rate_gps": "flow",
    "ambient_c": "flow",
    "hvac_w": "flow",
    "grade": "flow",
    "mode": "discrete",
    "gear": "discrete",
})


def _close_hint(name: str, known) -> str:
    match = difflib.get_close_matches(name, list(known), n=1)
    return f" Did you mean {match[0]!r}?" if match else ""


def apply_overrides(
    sensors: Mapping[str, SensorSpec] | None = None, **changes
) -> dict[str, SensorSpec]:
    """Return a new sensor mapping with some specs changed or added.

    Each keyword is a canonical signal name; its value is either a
    :class:`SensorSpec` (replaces or adds that signal) or a mapping of field
    name -> new value applied with ``dataclasses.replace`` to the existing
    spec. ``sensors`` (default :data:`DEFAULT_SENSORS`) is not modified.
    """
    base = DEFAULT_SENSORS if sensors is None else sensors
    out = dict(base)
    field_names = [f.name for f in fields(SensorSpec)]
    for name, change in changes.items():
        if isinstance(change, SensorSpec):
            out[name] = change
            continue
        if not isinstance(change, Mapping):
            raise TypeError(
                f"override for {name!r} must be a SensorSpec or a mapping of fields, "
                f"got {type(change).__name__}"
            )
        if name not in out:
            raise KeyError(
                f"no sensor spec for {name!r} to override; pass a full SensorSpec to add "
                f"one.{_close_hint(name, out)}"
            )
        for key in change:
            if key not in field_names:
                raise ValueError(
                    f"override for {name!r}: unknown SensorSpec field {key!r}, must be one "
                    f"of {field_names}.{_close_hint(key, field_names)}"
                )
        out[name] = replace(out[name], **dict(change))
    return out


def _as_signal(name: str, values, kind: str) -> np.ndarray:
    arr = np.array(values, copy=True)  # never alias the caller's array
    if arr.ndim != 1:
        raise ValueError(f"signal {name!r} must be 1-D, got shape {arr.shape}")
    if kind != "discrete":
        arr = arr.astype(np.float64)
    if not np.issubdtype(arr.dtype, np.number) and arr.dtype != np.bool_:
        raise ValueError(f"signal {name!r} must be numeric, got dtype {arr.dtype}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"signal {name!r} has a non-finite value at index {bad}")
    return arr


def _n_steps(name: str, arr: np.ndarray, kind: str) -> int:
    n = arr.size - 1 if kind in ("point", "state") else arr.size
    if n < 1:
        need = "at least 2 values (N+1)" if kind in ("point", "state") else "at least 1 value"
        raise ValueError(f"signal {name!r} of kind {kind!r} needs {need}, got {arr.size}")
    return n


def _evaluate(arr: np.ndarray, kind: str, tau: np.ndarray, t0: float, dt_s: float,
              n: int) -> np.ndarray:
    """Continuous signal at times ``tau`` (already clamped to the span)."""
    if kind in ("point", "state"):
        grid = t0 + dt_s * np.arange(n + 1)
        return np.interp(tau, grid, arr)
    k = np.floor((tau - t0) / dt_s + _EPS).astype(np.int64)
    return arr[np.clip(k, 0, n - 1)]


def measure(
    step_signals: Mapping[str, np.ndarray],
    kinds: Mapping[str, str],
    *,
    t0: float = 0.0,
    dt_s: float = 1.0,
    duration_s: float | None = None,
    sensors: Mapping[str, SensorSpec] | None = None,
    rng: np.random.Generator | None,
    exact: bool = False,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Sample clean step signals as a CAN logger would.

    ``step_signals`` maps canonical names to the model's output for N steps of
    ``dt_s`` starting at ``t0`` (lengths N or N+1 by kind, see the module
    docstring); ``kinds`` gives each signal's kind. Every signal needs a spec
    in ``sensors`` (default :data:`DEFAULT_SENSORS`; a given mapping replaces
    the defaults, see :func:`apply_overrides`), otherwise ``KeyError``.

    For each signal, samples are taken at ``t0 + phase_s + i / rate_hz``
    within ``[t0, t0 + duration_s]`` (default ``N * dt_s``, which it may not
    exceed); each holds the continuous signal at the latest refresh instant
    minus ``offset_s``, clamped to the span, plus noise (not for discrete
    signals), times ``scale``, rounded to ``resolution``. Noise is drawn from
    ``rng`` in sorted signal order, so the same seed gives the same log.
    ``exact=True`` turns off noise, quantisation, offsets and holds (``rng``
    may then be None); rates, phases and scales still apply.

    Returns ``{file column: (times_s, values)}`` with new arrays; discrete
    signals keep their dtype when ``scale`` is 1, all others are float64.
    """
    if not (math.isfinite(t0)):
        raise ValueError(f"t0 must be finite, got {t0!r}")
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
    specs = DEFAULT_SENSORS if sensors is None else sensors
    if not exact and not isinstance(rng, np.random.Generator):
        raise TypeError(
            f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), "
            f"got {type(rng).__name__}; only exact=True runs without one"
        )

    # Validate everything before drawing any noise.
    prepared = []
    n_steps = None
    first = None
    columns: dict[str, str] = {}
    for name in sorted(step_signals):
        if name not in kinds:
            raise KeyError(f"no kind given for signal {name!r}; kinds must name every signal "
                           f"(one of {list(KINDS)}).{_close_hint(name, kinds)}")
        kind = kinds[name]
        if kind not in KINDS:
            raise ValueError(f"kind of signal {name!r} must be one of {list(KINDS)}, "
                             f"got {kind!r}")
        if name not in specs:
            raise KeyError(f"no sensor spec for signal {name!r}; add one with "
                           f"apply_overrides(sensors, {name}=SensorSpec(...))."
                           f"{_close_hint(name, specs)}")
        spec = specs[name]
        if not isinstance(spec, SensorSpec):
            raise TypeError(f"sensor spec for {name!r} must be a SensorSpec, "
                            f"got {type(spec).__name__}")
        if spec.column in columns:
            raise ValueError(f"signals {columns[spec.column]!r} and {name!r} both write file "
                             f"column {spec.column!r}")
        columns[spec.column] = name
        arr = _as_signal(name, step_signals[name], kind)
        n = _n_steps(name, arr, kind)
        if n_steps is None:
            n_steps, first = n, name
        elif n != n_steps:
            raise ValueError(
                f"signal {name!r} ({kind}, {arr.size} values) implies {n} steps but "
                f"{first!r} implies {n_steps}; point/state signals need N+1 values, "
                f"flow/discrete signals N"
            )
        prepared.append((kind, spec, arr))
    if n_steps is None:
        return {}

    span = n_steps * dt_s
    if duration_s is None:
        duration_s = span
    if not (math.isfinite(duration_s) and 0.0 <= duration_s <= span * (1.0 + _EPS)):
        raise ValueError(f"duration_s must be in [0, N * dt_s] = [0, {span}], got {duration_s!r}")
    t_end = t0 + span

    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for kind, spec, arr in prepared:
        n_samples = max(0, math.floor((duration_s - spec.phase_s) * spec.rate_hz + _EPS) + 1)
        times = t0 + spec.phase_s + np.arange(n_samples) / spec.rate_hz
        hold = 0.0 if exact else spec.hold_s
        offset = 0.0 if exact else spec.offset_s
        if hold > 0.0:
            refresh = np.floor((times - t0 - spec.phase_s) / hold + _EPS).astype(np.int64)
            read_t = t0 + spec.phase_s + refresh * hold
        else:
            refresh = np.arange(n_samples)
            read_t = times
        tau = np.clip(read_t - offset, t0, t_end)
        values = _evaluate(arr, kind, tau, t0, dt_s, n_steps)
        if kind == "discrete":
            if spec.scale != 1.0:
                values = values * spec.scale
        else:
            values = values * spec.scale
            if not exact and spec.noise_std > 0.0 and n_samples > 0:
                # One draw per refresh, repeated while the sensor holds its reading.
                uniq, inverse = np.unique(refresh, return_inverse=True)
                noise = rng.normal(0.0, spec.noise_std, size=uniq.size)
                values = values + noise[inverse]
        if not exact and spec.resolution > 0.0:
            values = np.round(values / spec.resolution) * spec.resolution
        out[spec.column] = (times, np.array(values, copy=True))
    return out
