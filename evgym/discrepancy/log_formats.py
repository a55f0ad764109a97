"""Log formats: a declarative mapping from a foreign logger's export onto the log schema.

A real logger (a CAN tool, an OBD dongle, a data set) writes its own column
names, units, sign conventions, delimiter and encoding. A *log format* is a
YAML file that says, once per logger, which column is which schema signal and
in which unit it is; :func:`convert_file` reads one export with it and gives the
schema log of :mod:`evgym.discrepancy.logs` (docs/discrepancy.md, "Logs from
your own logger")::

    name: acme-obd                # what --log-format NAME finds (bundled formats)
    delimiter: ";"                # default ","
    encoding: utf-8               # default utf-8 (a BOM is skipped)
    decimal: ","                  # "." (default) or ","
    header_row: 3                 # 1-based line of the column names (lines above: preamble)
    skip_rows: 1                  # lines right after the header that are no data (a unit row)
    time: {column: "t (ms)", unit: ms}      # or {sample_rate_hz: 10}
    signals:                      # schema signal -> where it is in the file
      speed: {column: "Speed", unit: mph}
      batt_current: {column: "HV I", unit: A, sign: discharge_negative}
      hvac_power: {column: [Heater, AC], unit: kW}   # several columns: their sum
      altitude: {column: "Alt", unit: ft, optional: true}  # may be missing in some files
    ignore: ["GPS fix"]           # columns left out of the schema log
    others: keep                  # unmapped columns: keep (as extra columns) or drop
    meta: {notes: "..."}          # metadata written into every converted log

Nothing measured is changed or dropped silently:

- a unit is converted by an exact decimal scaling (:data:`UNITS`, e.g. kW -> W
  is x1000 on the decimal text, ft -> m x0.3048); a unit the schema has a column
  for (km/h, mph, %, rpm) is not converted at all, the text is written as read;
- a declared sign (``discharge_negative``) negates the value, exactly;
- an empty cell stays empty ("not sampled"; the schema loader checks the gaps);
  a cell that is not a number, a row of the wrong length, a time that does not
  increase: each is a :class:`LogFormatError` naming the file, its line, the
  column and the mapping key;
- columns left out (``ignore``, ``others: drop``) are listed in the result
  (:attr:`ConvertedLog.dropped`); the input file is only read.

Validation of a format file is that of the vehicle configs (:mod:`evgym.config`):
an unknown key gets a close-match hint, a unit the table does not have lists the
units it knows (a :class:`~evgym.config.ConfigError` naming the YAML and the key).
A mapped column absent from a file is a :class:`LogFormatError` naming the file
and the mapping key (unless the signal is ``optional``).

:func:`check_plausible` then catches a wrong sign or a wrong unit the numbers
betray (net charging while the car accelerates, battery power that is not
voltage x current, a speed that does not integrate to the logged distance) and
names the key to change; it never flips or rescales anything itself.
"""

from __future__ import annotations

import csv
import dataclasses
import difflib
import io
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

import numpy as np

from evgym.config import ConfigError, configs_dir, from_mapping, param, read_yaml, shown
from evgym.discrepancy.logs import (
    _STEMS,
    LogFormatError,
    MeasuredLog,
    _build_log,
    _meta_yaml,
    _stem,
    _Where,
    log_files,
)
from evgym.discrepancy.schema import ALIASES, ALTITUDE_COLUMN, COLUMNS, TIME_COLUMN
from evgym.errors import EvgymUserError

__all__ = [
    "UNITS",
    "SIGNALS",
    "ConvertedLog",
    "LogFormat",
    "SignalSpec",
    "bundled_log_formats",
    "check_plausible",
    "known_units_table",
    "convert_file",
    "convert_files",
    "load_foreign_logs",
    "load_log_format",
    "log_format_from_mapping",
    "to_measured",
    "write_converted",
]

FORMATS_DIR = "log_formats"

# --------------------------------------------------------------------------- unit table

# quantity -> unit -> (factor, offset): value in the quantity's base unit (the first
# entry) = value * factor + offset. Every factor and offset is an exact decimal, so a
# conversion on the decimal text of a cell is exact to the last digit (1 ft = 0.3048 m
# and 1 mi = 1609.344 m by definition; 0 degC = 273.15 K).
UNITS: dict[str, dict[str, tuple[Decimal, Decimal]]] = {
    "time": {"s": (Decimal(1), Decimal(0)), "ms": (Decimal("0.001"), Decimal(0)),
             "min": (Decimal(60), Decimal(0)), "h": (Decimal(3600), Decimal(0))},
    "speed": {"m/s": (Decimal(1), Decimal(0)), "ft/s": (Decimal("0.3048"), Decimal(0)),
              "mph": (Decimal("0.44704"), Decimal(0))},
    "length": {"m": (Decimal(1), Decimal(0)), "km": (Decimal(1000), Decimal(0)),
               "ft": (Decimal("0.3048"), Decimal(0)), "mi": (Decimal("1609.344"), Decimal(0))},
    "temperature": {"degC": (Decimal(1), Decimal(0)), "K": (Decimal(1), Decimal("-273.15"))},
    "current": {"A": (Decimal(1), Decimal(0)), "mA": (Decimal("0.001"), Decimal(0)),
                "kA": (Decimal(1000), Decimal(0))},
    "voltage": {"V": (Decimal(1), Decimal(0)), "mV": (Decimal("0.001"), Decimal(0)),
                "kV": (Decimal(1000), Decimal(0))},
    "power": {"W": (Decimal(1), Decimal(0)), "kW": (Decimal(1000), Decimal(0)),
              "MW": (Decimal(1000000), Decimal(0))},
    "fraction": {"-": (Decimal(1), Decimal(0)), "%": (Decimal("0.01"), Decimal(0))},
    "angular_speed": {"rad/s": (Decimal(1), Decimal(0))},
    "torque": {"N*m": (Decimal(1), Decimal(0)), "kN*m": (Decimal(1000), Decimal(0))},
    "mass_flow": {"g/s": (Decimal(1), Decimal(0)), "mg/s": (Decimal("0.001"), Decimal(0)),
                  "kg/s": (Decimal(1000), Decimal(0))},
    "acceleration": {"m/s^2": (Decimal(1), Decimal(0)), "g": (Decimal("9.80665"), Decimal(0))},
    "count": {"-": (Decimal(1), Decimal(0))},
}
# spellings of the same unit
UNIT_ALIASES = {"m/s2": "m/s^2", "m/s²": "m/s^2", "°C": "degC", "C": "degC", "kph": "km/h",
                "Nm": "N*m", "kNm": "kN*m", "1": "-", "percent": "%", "rad/sec": "rad/s",
                "sec": "s"}


@dataclass(frozen=True)
class _Target:
    """One schema signal a format can map: its quantity and the columns it is written to."""

    quantity: str
    columns: Mapping[str, str]  # unit -> output column (written as read, no conversion);
    # any other unit of the quantity is converted to the base unit's column
    doc: str
    signed: bool = False  # battery current / power: a sign convention is required


SIGNALS: dict[str, _Target] = {
    "speed": _Target("speed", {"m/s": "speed_mps", "km/h": "speed_kph", "mph": "speed_mph"},
                     "vehicle speed (required)"),
    "altitude": _Target("length", {"m": ALTITUDE_COLUMN}, "altitude; grade is derived from it"),
    "grade": _Target("fraction", {"-": "grade", "%": "grade_pct"}, "road grade, rise/run"),
    "ambient": _Target("temperature", {"degC": "ambient_c"}, "ambient air temperature"),
    "batt_current": _Target("current", {"A": "batt_current_a"}, "battery current", True),
    "batt_voltage": _Target("voltage", {"V": "batt_voltage_v"}, "battery terminal voltage"),
    "batt_power": _Target("power", {"W": "batt_power_w"},
                          "battery power (kept as an extra column; checks voltage x current)",
                          True),
    "soc": _Target("fraction", {"-": "soc", "%": "soc_pct"}, "battery state of charge"),
    "hvac_power": _Target("power", {"W": "hvac_w"}, "heater / A/C electrical power"),
    "cabin": _Target("temperature", {"degC": "cabin_c"},
                     "cabin air temperature (its value at the start sets the heater's warm-up)"),
    "fuel_rate": _Target("mass_flow", {"g/s": "fuel_rate_gps"}, "engine fuel mass flow"),
    "coolant": _Target("temperature", {"degC": "coolant_c"}, "engine coolant temperature"),
    "catalyst": _Target("temperature", {"degC": "catalyst_c"}, "catalyst temperature"),
    "eng_speed": _Target("angular_speed", {"rad/s": "eng_speed_radps", "rpm": "eng_speed_rpm"},
                         "engine speed"),
    "eng_torque": _Target("torque", {"N*m": "eng_torque_nm"}, "engine brake torque"),
    "mot_speed": _Target("angular_speed", {"rad/s": "mot_speed_radps", "rpm": "mot_speed_rpm"},
                         "traction machine speed"),
    "wheel_speed": _Target("angular_speed", {"rad/s": "wheel_speed_radps"}, "wheel speed"),
    "mode": _Target("count", {"-": "mode"}, "Volt operating mode 0..4"),
    "gear": _Target("count", {"-": "gear"}, "gear index"),
    "distance": _Target("length", {"m": "distance_m"},
                        "odometer / trip distance (kept as an extra column; checks speed)"),
    "accel": _Target("acceleration", {"m/s^2": "accel_mps2"},
                     "longitudinal acceleration (kept as an extra column; checks speed)"),
}
SIGNS = ("discharge_positive", "discharge_negative")
OTHERS = ("keep", "drop")
# output columns that are not schema signals: the loader keeps them as extras
_EXTRA_OUTPUTS = {"batt_power_w": "batt_power", "distance_m": "distance",
                  "accel_mps2": "accel"}


def _known_units(target: _Target) -> list[str]:
    return list(dict.fromkeys([*target.columns, *UNITS[target.quantity]]))


# --------------------------------------------------------------------------- the format


@dataclass(frozen=True)
class SignalSpec:
    """Where one schema signal is in the file (``signals.NAME`` of a format)."""

    column: Any = param(doc="column name, or a list of columns whose sum is the signal")
    unit: str = param(doc="unit of the column(s), one of the unit table's")
    sign: str | None = param(None, doc="battery current / power: discharge_positive or "
                                       "discharge_negative")
    optional: bool = param(False, doc="the column may be missing from some files")

    @property
    def columns(self) -> tuple[str, ...]:
        return (self.column,) if isinstance(self.column, str) else tuple(self.column)


@dataclass(frozen=True)
class TimeSpec:
    """The time axis: a column with its unit, or a fixed sample rate (row index / rate)."""

    column: str | None = param(None, doc="time column")
    unit: str = param("s", doc="unit of the time column")
    sample_rate_hz: float | None = param(None, unit="Hz", lo=1e-6, hi=1e6,
                                         doc="rows are sampled at this rate (no time column)")


@dataclass(frozen=True)
class LogFormat:
    """A validated log format (see the module docstring for the YAML keys)."""

    name: str = param(doc="format name")
    signals: Any = param(doc="schema signal -> SignalSpec")
    time: TimeSpec = param(doc="time axis")
    description: str = param("", doc="what logger / data set this is")
    delimiter: str = param(",", doc="cell separator")
    encoding: str = param("utf-8", doc="text encoding (cp1252, latin-1, utf-8, ...)")
    decimal: str = param(".", doc="decimal separator, '.' or ','")
    header_row: int = param(1, lo=1, doc="1-based line of the column names")
    skip_rows: int = param(0, lo=0, doc="lines after the header that hold no data")
    ignore: tuple[str, ...] = param(default_factory=tuple, doc="columns left out")
    others: str = param("keep", doc="unmapped columns: keep (extra columns) or drop")
    meta: Any = param(None, doc="metadata written into every converted log")
    source: str = field(default="<mapping>", init=False, metadata={"doc": "the format file"})

    def spec(self, signal: str) -> SignalSpec:
        return self.signals[signal]


def bundled_log_formats() -> list[str]:
    """Names of the bundled log formats (``configs/log_formats/*.yaml``)."""
    folder = configs_dir() / FORMATS_DIR
    return sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []


def load_log_format(name_or_path: str | os.PathLike | LogFormat) -> LogFormat:
    """A bundled format by NAME, or a format YAML by path; raises ConfigError."""
    if isinstance(name_or_path, LogFormat):
        return name_or_path
    text = os.fspath(name_or_path)
    path = Path(text)
    bundled = configs_dir() / FORMATS_DIR / f"{text}.yaml"
    if bundled.is_file() and os.sep not in text and "/" not in text:
        path = bundled
    elif not path.is_file():
        names = bundled_log_formats()
        if text.endswith((".yaml", ".yml")) or os.sep in text or "/" in text:
            raise ConfigError(f"{text}: no such log format file")
        close = difflib.get_close_matches(text, names, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ConfigError(f"unknown log format '{text}'{hint} (bundled: {', '.join(names)}; "
                          "or give the path of a format YAML)")
    return log_format_from_mapping(_read_format(path, ()), source=str(path))


def _read_format(path: Path, seen: tuple[str, ...]) -> dict:
    """A format YAML's mapping with ``extends:`` resolved.

    ``extends: NAME|PATH`` (a bundled format or a path relative to the file) takes
    that format's keys; the file's own keys override them, except ``signals``,
    merged signal by signal (``SIGNAL: null`` removes one: a signal this logger
    does not record), and ``ignore``, the union of both lists.
    """
    data = read_yaml(path)
    if not isinstance(data, dict) or "extends" not in data:
        return data
    parent = data.pop("extends")
    if not isinstance(parent, str) or not parent.strip():
        raise ConfigError(f"{path}: key 'extends' must name a log format (a bundled name "
                          f"or a YAML path), got {shown(parent)}")
    bundled = configs_dir() / FORMATS_DIR / f"{parent}.yaml"
    target = (bundled if "/" not in parent and os.sep not in parent and bundled.is_file()
              else (path.parent / parent))
    if not target.is_file():
        names = ", ".join(bundled_log_formats())
        raise ConfigError(f"{path}: key 'extends' = {parent!r}: no such log format (bundled: "
                          f"{names}; or a YAML path relative to this file)")
    key = str(target.resolve())
    if key in seen or key == str(path.resolve()):
        raise ConfigError(f"{path}: key 'extends' makes a cycle through {target}")
    base = _read_format(target, (*seen, str(path.resolve())))
    if not isinstance(base, dict):
        raise ConfigError(f"{target}: a log format must be a mapping")
    merged = {**base, **{k: v for k, v in data.items() if k not in ("signals", "ignore")}}
    own = data.get("signals") or {}
    if not isinstance(own, dict):
        raise ConfigError(f"{path}: key 'signals' must be a mapping")
    signals = dict(base.get("signals") or {})
    for sig, spec in own.items():
        if spec is None:
            if sig not in signals:
                raise ConfigError(f"{path}: key 'signals.{sig}': null removes a signal of "
                                  f"the format it extends ({parent}), which has no {sig!r}")
            del signals[sig]
        else:
            signals[sig] = spec
    merged["signals"] = signals
    ignore = [*(base.get("ignore") or []), *(data.get("ignore") or [])]
    if ignore:
        merged["ignore"] = list(dict.fromkeys(ignore))
    return merged


def _unit(value: str) -> str:
    return UNIT_ALIASES.get(value, value)


def log_format_from_mapping(data: Mapping[str, Any], *, source: str = "<mapping>") -> LogFormat:
    """Validate a format mapping (as read from YAML); errors name ``source`` and the key."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: a log format must be a mapping")
    fmt = from_mapping(LogFormat, data, source=source)
    if not isinstance(fmt.name, str) or not fmt.name.strip():
        raise ConfigError(f"{source}: key 'name' must be a non-empty string")
    if not isinstance(fmt.signals, Mapping) or not fmt.signals:
        raise ConfigError(f"{source}: key 'signals' must map schema signals "
                          f"({', '.join(SIGNALS)}) to {{column, unit}}")
    signals: dict[str, SignalSpec] = {}
    for key, raw in fmt.signals.items():
        where = f"{source}: key 'signals.{key}"
        if key not in SIGNALS:
            close = difflib.get_close_matches(str(key), list(SIGNALS), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ConfigError(f"{source}: unknown signal 'signals.{key}'{hint} (known: "
                              f"{', '.join(SIGNALS)})")
        spec = from_mapping(SignalSpec, raw, source=source, prefix=f"signals.{key}")
        cols = spec.column
        if isinstance(cols, str):
            cols = [cols]
        if (not isinstance(cols, (list, tuple)) or not cols
                or not all(isinstance(c, str) and c.strip() for c in cols)):
            raise ConfigError(f"{where}.column' must be a column name or a list of names, got "
                              f"{shown(spec.column)}")
        if len(set(c.strip() for c in cols)) != len(cols):
            raise ConfigError(f"{where}.column' names a column twice")
        if not isinstance(spec.unit, str):
            raise ConfigError(f"{where}.unit' must be a string, got {shown(spec.unit)}")
        target = SIGNALS[key]
        unit = _unit(spec.unit)
        if unit not in _known_units(target):
            raise ConfigError(f"{where}.unit': cannot convert {spec.unit!r} to {key} "
                              f"({target.doc}); known units: {', '.join(_known_units(target))}")
        if target.signed:
            if spec.sign not in SIGNS:
                raise ConfigError(f"{where}.sign' must be one of {', '.join(SIGNS)} (the sign "
                                  f"of {key} while the battery discharges), got "
                                  f"{shown(spec.sign)}")
        elif spec.sign is not None:
            raise ConfigError(f"{where}.sign': only batt_current and batt_power have a sign")
        signals[key] = dataclasses.replace(spec, unit=unit, column=tuple(c.strip() for c in cols))
    if "speed" not in signals:
        raise ConfigError(f"{source}: key 'signals.speed' is required (the vehicle speed)")
    if signals["speed"].optional:
        raise ConfigError(f"{source}: key 'signals.speed.optional': speed cannot be optional")
    if "altitude" in signals and "grade" in signals:
        raise ConfigError(f"{source}: keys 'signals.altitude' and 'signals.grade': map one "
                          "(grade is derived from altitude)")
    t = fmt.time
    if (t.column is None) == (t.sample_rate_hz is None):
        raise ConfigError(f"{source}: key 'time': give either 'time.column' (with 'time.unit') "
                          "or 'time.sample_rate_hz'")
    if t.column is not None and _unit(t.unit) not in UNITS["time"]:
        raise ConfigError(f"{source}: key 'time.unit': cannot convert {t.unit!r} to seconds; "
                          f"known units: {', '.join(UNITS['time'])}")
    if len(fmt.delimiter) != 1:
        raise ConfigError(f"{source}: key 'delimiter' must be one character, got "
                          f"{shown(fmt.delimiter)}")
    if fmt.decimal not in (".", ","):
        raise ConfigError(f"{source}: key 'decimal' must be '.' or ',', got {shown(fmt.decimal)}")
    if fmt.decimal == fmt.delimiter:
        raise ConfigError(f"{source}: keys 'decimal' and 'delimiter' are both "
                          f"{fmt.delimiter!r}")
    try:
        "".encode(fmt.encoding)
    except LookupError:
        raise ConfigError(f"{source}: key 'encoding': unknown encoding "
                          f"{shown(fmt.encoding)}") from None
    if fmt.others not in OTHERS:
        raise ConfigError(f"{source}: key 'others' must be one of {', '.join(OTHERS)}, got "
                          f"{shown(fmt.others)}")
    if fmt.meta is not None and not isinstance(fmt.meta, Mapping):
        raise ConfigError(f"{source}: key 'meta' must be a mapping")
    mapped = {c: k for k, s in signals.items() for c in s.columns}
    if t.column is not None:
        mapped[t.column.strip()] = "time"
    for col in fmt.ignore:
        if col.strip() in mapped:
            raise ConfigError(f"{source}: key 'ignore': column {col!r} is mapped (as "
                              f"{mapped[col.strip()]}) and ignored")
    time = dataclasses.replace(t, column=None if t.column is None else t.column.strip(),
                               unit=_unit(t.unit))
    fmt = dataclasses.replace(fmt, signals=signals, time=time,
                              ignore=tuple(c.strip() for c in fmt.ignore),
                              meta=dict(fmt.meta or {}))
    object.__setattr__(fmt, "source", source)
    return fmt


# --------------------------------------------------------------------------- conversion


@dataclass(frozen=True)
class ConvertedLog:
    """One foreign log in the schema's columns, as decimal text, before it is validated.

    ``columns`` maps output columns (``time_s`` first) to their cells (text; empty
    = not sampled); ``lines`` holds the input file's line of each row, so errors
    name the line a user can open. ``origin`` maps each output column to the
    input column(s) and the mapping key it came from. ``dropped`` lists the
    input columns left out (``ignore`` / ``others: drop``), ``missing`` the
    optional signals the file lacks, ``empty`` the empty cells per output column.
    """

    name: str
    source: str
    log_format: str
    columns: Mapping[str, list[str]]
    lines: np.ndarray
    header_line: int
    origin: Mapping[str, tuple[str, str]]
    meta: Mapping[str, Any]
    dropped: tuple[str, ...] = ()
    missing: tuple[str, ...] = ()
    empty: Mapping[str, int] = field(default_factory=dict)

    @property
    def n_rows(self) -> int:
        return int(self.lines.size)

    def summary(self) -> dict:
        """Counts for a report: rows, signals, empty cells, what was left out."""
        return {"log": self.name, "source": self.source, "rows": self.n_rows,
                "columns": [c for c in self.columns if c != TIME_COLUMN],
                "check_columns": [c for c in self.columns if c in _EXTRA_OUTPUTS],
                "empty_cells": {k: v for k, v in self.empty.items() if v},
                "missing_optional": list(self.missing), "dropped_columns": list(self.dropped)}


def _fail(fmt: LogFormat, label: str, message: str, line: int | None = None,
          column: str | None = None, key: str | None = None) -> LogFormatError:
    text = message + (f" (log format {fmt.name!r}, mapping key '{key}')" if key else "")
    return LogFormatError(text, file=label, row=line, column=column)


def _read_text(path: Path, fmt: LogFormat, label: str) -> str:
    try:
        with open(path, encoding=fmt.encoding, newline="") as fh:
            text = fh.read()
    except UnicodeDecodeError as exc:
        raise _fail(fmt, label, f"not {fmt.encoding} text (byte {exc.start}: {exc.reason})",
                    key="encoding") from None
    return text[1:] if text.startswith("\ufeff") else text


class _Table:
    """The data rows of an export, read by column: ``column(i)`` is the list of the
    raw cells (text, as the CSV reader gives them) of column ``i``; ``array`` is the
    cells as a 2-D text array when the fast reader read the file (else None)."""

    def __init__(self, header, header_line, lines, rows=None, array=None):
        self.header, self.header_line, self.lines = header, header_line, lines
        self._rows, self.array = rows, array

    def column(self, i: int) -> list[str]:
        if self.array is not None:
            return self.array[:, i].tolist()
        return [row[i] for row in self._rows]


# characters of a data region the fast reader takes on (anything else: a quote, a
# space, a tab, a lone carriage return: the CSV reader reads the file)
_FAST_BAD = ('"', " ", "\t", "\r")


def _fast_table(text: str, fmt: LogFormat) -> _Table | None:
    """The table of a plain export (no quoting, no blanks, one row per line, every row
    as long as the header), split in bulk; None where the CSV reader is needed. It
    gives the same cells and line numbers as :func:`_read_rows` on such a file."""
    if fmt.decimal != "." or '"' in text:
        return None
    if "\r" in text:
        if text.count("\r") != text.count("\r\n"):
            return None
        text = text.replace("\r\n", "\n")
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    h = fmt.header_row - 1
    first = h + 1 + fmt.skip_rows
    if len(lines) <= first:
        return None
    header = next(csv.reader([lines[h]], delimiter=fmt.delimiter))
    ncols = len(header)
    if ncols < 2 or not any(c.strip() for c in header):
        return None
    data = lines[first:]
    d = fmt.delimiter
    blob = "\n".join(data)
    if any(bad in blob for bad in _FAST_BAD):
        return None
    if any(line.count(d) != ncols - 1 for line in data):
        return None  # a short, long or blank row: the CSV reader names it
    if d * (ncols - 1) in data:
        return None  # a row of empty cells, which the CSV reader skips
    cells = np.array(blob.replace("\n", d).split(d))
    array = cells.reshape(len(data), ncols)
    lines_no = np.arange(first + 1, first + 1 + len(data), dtype=int)
    return _Table([c.strip() for c in header], h + 1, lines_no, array=array)


def _read_table(path: Path, fmt: LogFormat, label: str) -> _Table:
    text = _read_text(path, fmt, label)
    table = _fast_table(text, fmt)
    if table is not None:
        return table
    return _read_rows(text, fmt, label)


def _read_rows(text: str, fmt: LogFormat, label: str) -> _Table:
    reader = csv.reader(io.StringIO(text), delimiter=fmt.delimiter)
    header = None
    rows: list[list[str]] = []
    lines: list[int] = []
    try:
        for row in reader:
            line = reader.line_num
            if line < fmt.header_row:
                continue
            if header is None:
                header = row
                header_line = line
                continue
            if line <= header_line + fmt.skip_rows:
                continue
            if not any(c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise _fail(fmt, label, f"row has {len(row)} cells but the header has "
                            f"{len(header)}", line, key="delimiter")
            rows.append(row)
            lines.append(line)
    except csv.Error as exc:
        raise _fail(fmt, label, f"CSV syntax error: {exc}", reader.line_num) from None
    if header is None:
        raise _fail(fmt, label, f"no header: the file has fewer than {fmt.header_row} lines",
                    key="header_row")
    if not rows:
        raise _fail(fmt, label, "no data rows below the header", header_line,
                    key="header_row")
    return _Table([h.strip() for h in header], header_line, np.asarray(lines, dtype=int),
                  rows=rows)


def _find(header: list[str], col: str, fmt: LogFormat, label: str, header_line: int,
          key: str) -> int | None:
    hits = [i for i, h in enumerate(header) if h == col]
    if len(hits) > 1:
        raise _fail(fmt, label, f"column {col!r} appears {len(hits)} times in the header",
                    header_line, key=key)
    return hits[0] if hits else None


def _missing(header, col, fmt, label, header_line, key) -> LogFormatError:
    close = difflib.get_close_matches(col, header, n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return _fail(fmt, label, f"mapped column {col!r} is not in the header{hint} (found "
                 f"{len(header)} columns; mark the signal 'optional: true' if some files "
                 "lack it)", header_line, key=key)


def _decimal(cell: str, fmt: LogFormat) -> Decimal | None:
    """Cell text as a Decimal; None for an empty cell; raises ValueError if not a number."""
    text = cell.strip()
    if not text:
        return None
    if fmt.decimal == ",":
        if "." in text:
            raise ValueError("'.' in a number of a format with decimal ','")
        text = text.replace(",", ".")
    try:
        d = Decimal(text)
    except InvalidOperation:
        raise ValueError("not a number") from None
    if not d.is_finite():
        raise ValueError("not finite")
    return d


def _text(d: Decimal) -> str:
    """Decimal -> plain text that float() reads as the nearest double."""
    return format(d, "f") if d != 0 else "0"


def _time_cells(raw, lines, fmt, label, factor, offset) -> list[str]:
    """Time cells in seconds, each checked: a number, not empty, strictly increasing."""
    cells = []
    prev = None
    for r, cell in enumerate(raw):
        try:
            d = _decimal(cell, fmt)
        except ValueError as exc:
            raise _fail(fmt, label, f"{exc}: {cell!r}", int(lines[r]), fmt.time.column,
                        "time.column") from None
        if d is None:
            raise _fail(fmt, label, "empty time cell", int(lines[r]), fmt.time.column,
                        "time.column")
        t = d * factor + offset
        if prev is not None and t <= prev:
            kind = "duplicate time" if t == prev else "time goes backwards"
            raise _fail(fmt, label, f"time must be strictly increasing; {kind}: "
                        f"{cell.strip()} follows the line above", int(lines[r]),
                        fmt.time.column, "time.column")
        prev = t
        cells.append(cell.strip() if factor == 1 and offset == 0 and fmt.decimal == "."
                     else _text(t))
    return cells


def _fast_float(cells: list[str]) -> np.ndarray | None:
    """Stripped text cells as floats (NaN where empty), or None if any cell is not a
    finite number (then the schema loader parses the text and names the bad cell)."""
    try:
        if "" not in cells:
            vals = np.array(cells, dtype=float)
            return vals if np.all(np.isfinite(vals)) else None
        empty = np.fromiter((not c for c in cells), dtype=bool, count=len(cells))
        vals = np.array([c for c in cells if c], dtype=float)
    except ValueError:
        return None
    if not np.all(np.isfinite(vals)):
        return None
    out = np.full(len(cells), np.nan)
    out[~empty] = vals
    return out


def _array_float(col: np.ndarray) -> np.ndarray | None:
    """:func:`_fast_float` of a text array from the fast reader (no blanks in it): the
    same floats, NaN where empty, None where a cell is not a finite number. Plain
    decimals take the exact integer path (:func:`_exact_scaled`; a ``-0`` stays
    -0.0, as float() reads it), anything else numpy's parser."""
    exact = _exact_scaled([col], Decimal(1), Decimal(0), False, signed_zero=True)
    if exact is not None:
        return exact
    empty = col == ""
    try:
        vals = col.astype(float) if not empty.any() else col[~empty].astype(float)
    except ValueError:
        return None
    if not np.all(np.isfinite(vals)):
        return None
    if not empty.any():
        return vals
    out = np.full(col.shape, np.nan)
    out[~empty] = vals
    return out


_MAX_DIGITS = 15  # decimal digits a cell may have for the integer path (< 2**53 / 9)


def _decimal_ints(col: np.ndarray):
    """Plain decimal cells (``-``, digits, one ``.``) of a text array as exact integers:
    (mantissa, digits after the point, empty); None if any cell is written otherwise
    (an exponent, a ``+``, ``nan``, too many digits): the Decimal path reads those."""
    col = np.ascontiguousarray(col)
    n = col.shape[0]
    width = col.dtype.itemsize // 4
    if width == 0:
        return np.zeros(n, np.int64), np.zeros(n, np.int64), np.ones(n, bool)
    cp = col.view(np.uint32).reshape(n, width)
    empty = cp[:, 0] == 0
    digit = (cp >= 48) & (cp <= 57)
    dot = cp == 46
    minus = cp == 45
    if (not np.all(digit | dot | minus | (cp == 0)) or np.any(minus[:, 1:])
            or np.any(dot.sum(axis=1) > 1)):
        return None
    ndig = digit.sum(axis=1)
    if np.any(ndig[~empty] == 0) or np.any(ndig > _MAX_DIGITS):
        return None
    mant = np.zeros(n, np.int64)
    for j in range(width):
        mant = np.where(digit[:, j], mant * 10 + (cp[:, j].astype(np.int64) - 48), mant)
    at = np.where(dot.any(axis=1), dot.argmax(axis=1), width)
    frac = (digit & (np.arange(width) > at[:, None])).sum(axis=1)
    return np.where(minus[:, 0], -mant, mant), frac.astype(np.int64), empty


def _power_of_ten(d: Decimal) -> int | None:
    """e where d == 10**e exactly, else None."""
    sign, digits, exp = d.normalize().as_tuple()
    return exp if sign == 0 and digits == (1,) else None


def _exact_scaled(cols: list[np.ndarray], factor: Decimal, offset: Decimal,
                  negate: bool, *, signed_zero: bool = False) -> np.ndarray | None:
    """The Decimal conversion of :func:`convert_file` (sum of the columns x factor +
    offset, negated), done on exact integers for a whole column: the same double as
    ``float(text of the Decimal result)`` (both operands of the final division are
    exact doubles, so IEEE division rounds as float() of the exact decimal does).
    NaN where every column is empty. None (the Decimal path then reads the cells and
    names a bad one) for a factor that is not a power of ten, an offset, a row where
    only some of the columns are empty, or a cell the integer path does not take.
    ``signed_zero`` (one column, factor 1: the text read as is): a ``-0`` cell gives
    -0.0 as float() does; the Decimal path writes every zero as "0"."""
    e = _power_of_ten(factor)
    if e is None or offset != 0 or len(cols) > 9:
        return None
    parts = [_decimal_ints(c) for c in cols]
    if any(p is None for p in parts):
        return None
    empty = parts[0][2]
    if any(np.any(p[2] != empty) for p in parts[1:]):
        return None
    scale = np.max(np.stack([p[1] for p in parts]), axis=0)
    total = np.zeros(empty.shape, np.int64)
    for mant, frac, _ in parts:
        shift = scale - frac
        # each term below 10**15 (digits before the point + scale), so 9 of them
        # stay below 2**53
        ndig = np.floor(np.log10(np.maximum(np.abs(mant), 1))).astype(np.int64) + 1
        if np.any(ndig + shift > _MAX_DIGITS):
            return None
        total = total + mant * 10 ** shift
    if negate:
        total = -total
    power = e - scale  # value = total * 10**power
    if np.any(np.abs(total).astype(float) * 10.0 ** np.maximum(power, 0) >= 2.0 ** 53):
        return None
    if np.any(power < -22):
        return None
    up = np.maximum(power, 0)
    down = np.maximum(-power, 0)
    out = (total * 10 ** up).astype(float) / (10 ** down).astype(float)
    if signed_zero:
        cp0 = np.ascontiguousarray(cols[0]).view(np.uint32)[::max(cols[0].dtype.itemsize // 4,
                                                                   1)]
        out[(total == 0) & (cp0 == 45)] = -0.0
    out[empty] = np.nan
    return out


def convert_file(path: str | os.PathLike, log_format: str | os.PathLike | LogFormat,
                 *, name: str | None = None, numeric: bool = False) -> ConvertedLog:
    """Read one foreign export with ``log_format`` into schema columns (module docstring).

    ``numeric``: where a column converts cleanly, give it as floats (NaN where
    empty), the values :func:`to_measured` would parse from its text, exactly;
    for reading logs (:func:`load_foreign_logs`), not for :func:`write_converted`.
    """
    fmt = load_log_format(log_format)
    path = Path(path)
    label = str(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such log file: {label}")
    table = _read_table(path, fmt, label)
    header, header_line, lines = table.header, table.header_line, table.lines
    arr = table.array if numeric else None
    n = int(lines.size)
    columns: dict[str, Any] = {}
    origin: dict[str, tuple[str, str]] = {}
    empty: dict[str, int] = {}
    used: set[int] = set()
    # time
    if fmt.time.column is not None:
        i = _find(header, fmt.time.column, fmt, label, header_line, "time.column")
        if i is None:
            raise _missing(header, fmt.time.column, fmt, label, header_line, "time.column")
        used.add(i)
        factor, offset = UNITS["time"][fmt.time.unit]
        raw = table.column(i)
        cells = [c.strip() for c in raw]
        fast = None
        if factor == 1 and offset == 0 and fmt.decimal == ".":
            fast = _fast_float(cells)
        if fast is None or not np.all(np.diff(fast) > 0.0):
            cells = _time_cells(raw, lines, fmt, label, factor, offset)
        elif numeric:
            cells = fast
        origin[TIME_COLUMN] = (fmt.time.column, "time.column")
    else:
        rate = Decimal(repr(float(fmt.time.sample_rate_hz)))
        cells = [_text(Decimal(k) / rate) for k in range(n)]
        origin[TIME_COLUMN] = ("(row index / sample rate)", "time.sample_rate_hz")
    columns[TIME_COLUMN] = cells
    missing = []
    for sig, spec in fmt.signals.items():
        key = f"signals.{sig}.column"
        idx = [_find(header, c, fmt, label, header_line, key) for c in spec.columns]
        absent = [c for c, i in zip(spec.columns, idx, strict=True) if i is None]
        if absent:
            if spec.optional:
                missing.append(sig)
                continue
            raise _missing(header, absent[0], fmt, label, header_line, key)
        used.update(idx)
        target = SIGNALS[sig]
        if spec.unit in target.columns and len(idx) == 1:
            out, factor, offset = target.columns[spec.unit], Decimal(1), Decimal(0)
        else:
            base = next(iter(UNITS[target.quantity]))
            out = target.columns[base]
            factor, offset = UNITS[target.quantity][spec.unit]
        negate = spec.sign == "discharge_negative"
        plain = (factor == 1 and offset == 0 and not negate and len(idx) == 1
                 and fmt.decimal == ".")
        if plain:  # written as read; the schema loader checks every cell
            fast = None if arr is None else _array_float(arr[:, idx[0]])
            if fast is not None:
                columns[out] = fast
                empty[out] = int(np.isnan(fast).sum())
            else:
                cells = [c.strip() for c in table.column(idx[0])]
                columns[out] = cells
                empty[out] = cells.count("")
            origin[out] = (spec.columns[0], f"signals.{sig}")
            continue
        origin[out] = (" + ".join(spec.columns), f"signals.{sig}")
        if arr is not None:
            fast = _exact_scaled([arr[:, i] for i in idx], factor, offset, negate)
            if fast is not None:
                columns[out] = fast
                empty[out] = int(np.isnan(fast).sum())
                continue
        raws = [table.column(i) for i in idx]
        cells = []
        n_empty = 0
        for r, row in enumerate(zip(*raws, strict=True)):
            vals = []
            for c, cell in zip(spec.columns, row, strict=True):
                try:
                    vals.append(_decimal(cell, fmt))
                except ValueError as exc:
                    raise _fail(fmt, label, f"{exc}: {cell!r}", int(lines[r]), c,
                                key) from None
            if all(v is None for v in vals):
                cells.append("")
                n_empty += 1
                continue
            if any(v is None for v in vals):
                gone = [c for c, v in zip(spec.columns, vals, strict=True) if v is None]
                raise _fail(fmt, label, f"{sig} is the sum of {list(spec.columns)}, but "
                            f"{gone[0]!r} is empty on this row while the others are not",
                            int(lines[r]), gone[0], key)
            d = sum(vals, Decimal(0)) * factor + offset
            cells.append(_text(-d if negate else d))
        columns[out] = cells
        empty[out] = n_empty
    dropped = []
    extra_names: dict[str, str] = {}
    reserved = {*ALIASES, *COLUMNS, ALTITUDE_COLUMN, TIME_COLUMN, *_EXTRA_OUTPUTS}
    for i, col in enumerate(header):
        if i in used:
            continue
        if col in fmt.ignore or fmt.others == "drop":
            dropped.append(col)
            continue
        low = col.lower()
        if not low:
            raise _fail(fmt, label, f"column {i + 1} has no name; list it under 'ignore' as "
                        "'' or set 'others: drop'", header_line, key="ignore")
        if (low in reserved or low in extra_names or low in _STEMS or _stem(low) in _STEMS
                or low.rpartition("_")[0] in _STEMS):
            why = (f"its name is also {extra_names[low]!r}" if low in extra_names
                   else "its name is a schema column")
            raise _fail(fmt, label, f"unmapped column {col!r} cannot be kept: {why}; map it "
                        "under 'signals' or list it under 'ignore'", header_line, col, "ignore")
        extra_names[low] = col
        fast = None if arr is None else _array_float(arr[:, i])
        columns[col] = fast if fast is not None else [c.strip() for c in table.column(i)]
        origin[col] = (col, "others")
    meta = {"name": name or path.stem, **dict(fmt.meta or {}),
            "log_format": fmt.name, "converted_from": path.name}
    return ConvertedLog(str(meta["name"]), label, fmt.name, columns, lines, header_line,
                        origin, meta, tuple(dropped), tuple(missing), empty)


def _translate(exc: LogFormatError, conv: ConvertedLog) -> LogFormatError:
    """A schema-loader error on converted columns, named by the input column and key."""
    if exc.column is None or exc.column not in conv.origin:
        return exc
    col, key = conv.origin[exc.column]
    return LogFormatError(f"{exc.reason} (schema column {exc.column!r}; log format "
                          f"{conv.log_format!r}, mapping key '{key}')", file=exc.file,
                          row=exc.row, column=col, row_end=exc.row_end)


def to_measured(conv: ConvertedLog, *, max_gap_s: float = 5.0) -> MeasuredLog:
    """Validate a converted log as the schema loader does; errors name the input lines."""
    where = _Where(conv.source, conv.lines, "row", conv.header_line)
    try:
        columns = {}
        for key, cells in conv.columns.items():
            fast = cells if isinstance(cells, np.ndarray) else _fast_float(cells)
            columns[key] = cells if fast is None else fast
        return _build_log(conv.name, conv.source, where, columns, dict(conv.meta), max_gap_s)
    except LogFormatError as exc:
        raise _translate(exc, conv) from None


def write_converted(conv: ConvertedLog, path: str | os.PathLike) -> Path:
    """Write a converted log as a schema CSV (UTF-8, metadata in ``# key: value`` lines)."""
    path = Path(path)
    buf = io.StringIO()
    for line in _meta_yaml(dict(conv.meta)).splitlines():
        buf.write(f"# {line}\n" if line else "#\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(list(conv.columns))
    writer.writerows(zip(*conv.columns.values(), strict=True))
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(buf.getvalue())
    return path


def _is_export(f: Path) -> bool:
    """A logger export in a folder: a text table, not the data set's overview or README."""
    return (f.suffix.lower() in (".csv", ".txt", ".tsv")
            and not f.name.lower().startswith(("overview", "readme")))


def _input_files(paths: Iterable[str | os.PathLike] | str | os.PathLike) -> list[Path]:
    files = log_files(paths, _is_export, "*.csv, *.txt, *.tsv")
    if not files:
        raise EvgymUserError("need at least one log path")
    return files


def convert_files(paths, log_format, *, max_gap_s: float = 5.0, check: bool = True,
                  numeric: bool = False) -> list[tuple[ConvertedLog, MeasuredLog]]:
    """Convert, validate and (``check``) plausibility-check every file of ``paths``.

    A folder stands for its ``*.csv`` / ``*.txt`` / ``*.tsv`` files in name order,
    except ``overview*`` and ``README*`` (a data set's trip table and notes).
    """
    fmt = load_log_format(log_format)
    out = []
    for f in _input_files(paths):
        conv = convert_file(f, fmt, numeric=numeric)
        log = to_measured(conv, max_gap_s=max_gap_s)
        if check:
            check_plausible(log, fmt)
        out.append((conv, log))
    return out


def load_foreign_logs(paths, log_format, *, max_gap_s: float = 5.0) -> list[MeasuredLog]:
    """Read foreign logs directly (what ``--log-format`` does on commands that read logs)."""
    return [log for _, log in convert_files(paths, log_format, max_gap_s=max_gap_s,
                                            numeric=True)]


# --------------------------------------------------------------------------- plausibility

# Thresholds of the plausibility checks. They catch sign and unit mistakes (factors of
# -1, 3.6, 1000), not physics; each is an ASSUMPTION of ours, chosen far from both the
# right and the wrong value.
MOVING_MPS = 3.0  # "driving": above ~11 km/h
ACCEL_MPS2 = 0.5  # "accelerating": a clear traction demand (a gentle car start is ~1 m/s^2)
MIN_ACCEL_S = 5.0  # seconds of accelerating needed before the sign test says anything
WRONG_SIGN_SHARE = 0.8  # of accelerating seconds with net charging: the sign is wrong
MIN_DRIVING_S = 60.0  # driving seconds needed before the magnitude tests say anything
MAX_SPEED_MPS = 70.0  # 252 km/h: above it, speed is in a smaller unit than declared
PACK_VOLTAGE_V = (6.0, 1500.0)  # 12 V class to the highest traction packs (~1000 V)
PEAK_POWER_W = (500.0, 2.0e6)  # peak battery power while driving (W): a car that drives
# needs more than 500 W at some point; no road vehicle's pack delivers 2 MW
POWER_RATIO = (0.8, 1.25)  # batt_power / (voltage x current), allowing for filtering
DISTANCE_RATIO = (0.85, 1.18)  # integral of speed / logged distance
# spread of d(speed)/dt over that of a logged acceleration, both on 1 s: 0.75-0.97 on the
# 29 BMW i3 trips (measured with this code; the accelerometer also reads grade and body
# pitch), so a factor 3.6 (km/h read as m/s) gives 2.7-3.5
ACCEL_RATIO = (0.5, 1.8)
MIN_ACCEL_CORRELATION = 0.5  # below it the two are not the same signal: no verdict
MIN_MAX_SOC = 0.02  # a log whose SOC never exceeds 2 %: a fraction read as percent
SOC_SIGN_MIN_CHANGE = 0.02  # SOC change (2 %, four 0.5 % BMS counts) that lets the
# charge balance judge the current's sign and the capacity it implies
CAPACITY_AH = (1.0, 2000.0)  # implied capacity: a 1000x current or 100x SOC error leaves it


def _on_seconds(log: MeasuredLog, key: str, grid: np.ndarray) -> np.ndarray:
    return np.interp(grid, log.times[key], log.values[key])


def _extra_on(log: MeasuredLog, column: str, grid: np.ndarray) -> np.ndarray | None:
    if column not in log.extras:
        return None
    t, v = log.extras[column]
    if t.size < 2 or v.dtype == object:
        return None
    return np.interp(grid, t, v)


def _other_sign(spec: SignalSpec) -> str:
    return SIGNS[1] if spec.sign == SIGNS[0] else SIGNS[0]


def check_plausible(log: MeasuredLog, log_format: str | os.PathLike | LogFormat) -> dict:
    """Catch a wrong sign or unit in a converted log; returns what was checked.

    Raises :class:`LogFormatError` naming the log and the mapping key to change
    (``set `signals.batt_current.sign: discharge_negative```); it changes
    nothing. Checks, each where the log has the signals (thresholds above):

    - speed: at most 70 m/s (a larger value is a smaller unit than declared);
      with ``accel`` mapped, the spread of d(speed)/dt is 0.5..1.8 x that of
      the logged acceleration (where the two correlate); with ``distance``
      mapped, the integral of speed matches the distance driven within
      -15..+18 % (3.6 is km/h vs m/s, 1.609 mph vs km/h);
    - battery voltage 6..1500 V; peak |voltage x current| while driving
      0.5 kW..2 MW (a factor 1000: mA vs A, kV vs V);
    - current sign: over the seconds the car accelerates (> 0.5 m/s^2 above
      3 m/s, not downhill where a grade is known), net charging on more than
      80 % of them means the sign is inverted; the same for ``batt_power``;
    - ``batt_power`` within 0.8..1.25 of voltage x current (median ratio over
      |power| > 2 kW);
    - SOC: above 2 % somewhere (else a fraction read as percent); where it
      changes by 2 % or more, the charge the current moved must lower it
      (else the current's sign is inverted) and imply a pack of 1..2000 Ah.
    """
    fmt = load_log_format(log_format)
    label = log.source
    checked: dict[str, Any] = {}

    def err(msg: str, key: str) -> LogFormatError:
        return LogFormatError(f"{msg} (log format {fmt.name!r}, mapping key '{key}')",
                              file=label)

    spec = fmt.signals
    t0, t1 = log.start_s, log.end_s
    grid = np.arange(t0, t1 + 1e-9, 1.0)
    if grid.size < 3:
        return checked
    v = _on_seconds(log, "speed_mps", grid)
    vmax = float(np.max(log.values["speed_mps"]))
    checked["max_speed_mps"] = vmax
    if vmax > MAX_SPEED_MPS:
        raise err(f"speed unit: the speed reaches {vmax:g} m/s ({3.6 * vmax:.0f} km/h), "
                  f"above {MAX_SPEED_MPS:g} m/s for a road vehicle; is "
                  f"`signals.speed.unit: {spec['speed'].unit}` right?", "signals.speed.unit")
    dist = _extra_on(log, "distance_m", grid)
    driving_s = float(np.sum(v > MOVING_MPS))
    if dist is not None:
        logged = float(dist[-1] - dist[0])
        integ = float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(grid)))
        if abs(logged) > 100.0:
            ratio = integ / logged
            checked["speed_distance_ratio"] = ratio
            if not DISTANCE_RATIO[0] <= ratio <= DISTANCE_RATIO[1]:
                raise err(f"speed/distance: the speed integrates to {integ:.0f} m but the "
                          f"distance advances {logged:.0f} m (ratio {ratio:.3g}; 3.6 is km/h vs "
                          f"m/s, 1.609 mph vs km/h); check `signals.speed.unit: "
                          f"{spec['speed'].unit}` and `signals.distance.unit: "
                          f"{spec['distance'].unit}`", "signals.speed.unit")
    acc = _extra_on(log, "accel_mps2", grid)
    moving = v > MOVING_MPS
    if acc is not None and driving_s >= MIN_DRIVING_S:
        dv = np.gradient(v, grid)[moving]
        am = acc[moving]
        if np.std(am) > 0 and np.std(dv) > 0:
            corr = float(np.corrcoef(dv, am)[0, 1])
            ratio = float(np.std(dv) / np.std(am))
            checked["speed_accel_ratio"] = ratio
            if corr >= MIN_ACCEL_CORRELATION and not ACCEL_RATIO[0] <= ratio <= ACCEL_RATIO[1]:
                raise err(f"speed/acceleration: the speed changes {ratio:.3g} x as fast as the "
                          f"logged acceleration says (expected about 1; 3.6 is km/h vs m/s); "
                          f"check `signals.speed.unit: {spec['speed'].unit}` and "
                          f"`signals.accel.unit: {spec['accel'].unit}`", "signals.speed.unit")
    if "batt_voltage_v" in log.values:
        vb = np.median(log.values["batt_voltage_v"])
        checked["median_voltage_v"] = float(vb)
        lo, hi = PACK_VOLTAGE_V
        if not lo <= vb <= hi:
            raise err(f"voltage unit: the battery voltage is {vb:g} V (median), outside "
                      f"{lo:g}..{hi:g} V for a vehicle battery; is `signals.batt_voltage.unit: "
                      f"{spec['batt_voltage'].unit}` right?", "signals.batt_voltage.unit")
    accel = np.gradient(v, grid)
    grade = _on_seconds(log, "grade", grid) if "grade" in log.values else np.zeros_like(v)
    pushing = (v > MOVING_MPS) & (accel > ACCEL_MPS2) & (grade >= -0.005)
    checked["accelerating_s"] = float(pushing.sum())
    powers = []
    if "batt_current_a" in log.values and "batt_voltage_v" in log.values:
        p_vi = (_on_seconds(log, "batt_current_a", grid)
                * _on_seconds(log, "batt_voltage_v", grid))
        powers.append(("batt_current", p_vi, "voltage x current"))
    else:
        p_vi = None
    p_log = _extra_on(log, "batt_power_w", grid)
    if p_log is not None:
        powers.append(("batt_power", p_log, "battery power"))
    for sig, p, what in powers:
        if driving_s >= MIN_DRIVING_S:
            peak = float(np.max(np.abs(p[v > MOVING_MPS])))
            checked[f"{sig}_peak_w"] = peak
            lo, hi = PEAK_POWER_W
            if not lo <= peak <= hi:
                keys = ("`signals.batt_current.unit`, `signals.batt_voltage.unit`"
                        if sig == "batt_current" else "`signals.batt_power.unit`")
                raise err(f"{sig} unit: the peak {what} while driving is {peak:g} W, outside "
                          f"{lo:g}..{hi:g} W for a vehicle (a factor 1000 is mA vs A, W vs kW); "
                          f"check {keys}", f"signals.{sig}.unit")
        if pushing.sum() >= MIN_ACCEL_S:
            share = float(np.mean(p[pushing] < 0.0))
            checked[f"{sig}_charging_share_accelerating"] = share
            if share > WRONG_SIGN_SHARE:
                s = spec[sig]
                raise err(f"{sig} sign: the {what} is net charging on {100 * share:.0f} % of "
                          f"the {int(pushing.sum())} s the car accelerates (> {ACCEL_MPS2:g} "
                          f"m/s^2, not downhill): set `signals.{sig}.sign: {_other_sign(s)}` "
                          f"(now {s.sign})", f"signals.{sig}.sign")
    if "soc" in log.values:
        soc = log.values["soc"]
        checked["max_soc"] = float(soc.max())
        if soc.max() < MIN_MAX_SOC:
            raise err(f"soc unit: the state of charge never exceeds {100 * soc.max():.3g} %; "
                      f"a fraction (0-1) read as percent? is `signals.soc.unit: "
                      f"{spec['soc'].unit}` right?", "signals.soc.unit")
    if "soc" in log.values and "batt_current_a" in log.values:
        t_i, cur = log.times["batt_current_a"], log.values["batt_current_a"]
        charge_as = float(np.sum(0.5 * (cur[1:] + cur[:-1]) * np.diff(t_i)))
        d_soc = float(log.values["soc"][-1] - log.values["soc"][0])
        if abs(d_soc) >= SOC_SIGN_MIN_CHANGE:
            capacity_ah = -charge_as / d_soc / 3600.0
            checked["implied_capacity_ah"] = capacity_ah
            s = spec["batt_current"]
            if capacity_ah < 0.0:
                raise err(f"batt_current sign: the SOC goes {'up' if d_soc > 0 else 'down'} by "
                          f"{100 * abs(d_soc):.1f} % while the current "
                          f"{'discharges' if charge_as > 0 else 'charges'} "
                          f"{abs(charge_as) / 3600:.2f} Ah: set `signals.batt_current.sign: "
                          f"{_other_sign(s)}` (now {s.sign})", "signals.batt_current.sign")
            lo, hi = CAPACITY_AH
            if not lo <= capacity_ah <= hi:
                raise err(f"batt_current or soc unit: {abs(charge_as) / 3600:.4g} Ah moved the "
                          f"SOC by {100 * abs(d_soc):.3g} %, a {capacity_ah:.4g} Ah pack, "
                          f"outside {lo:g}..{hi:g} Ah; check `signals.batt_current.unit: "
                          f"{s.unit}` (1000 is mA vs A) and `signals.soc.unit: "
                          f"{spec['soc'].unit}` (100 is a fraction read as %)",
                          "signals.batt_current.unit")
    if p_vi is not None and p_log is not None:
        big = np.abs(p_vi) > 2000.0
        if big.sum() >= 10:
            ratio = float(np.median(p_log[big] / p_vi[big]))
            checked["power_ratio"] = ratio
            if not POWER_RATIO[0] <= ratio <= POWER_RATIO[1]:
                raise err(f"battery power is {ratio:.3g} x voltage x current (median over "
                          f"{int(big.sum())} s above 2 kW); expected 1: check "
                          f"`signals.batt_power.unit: {spec['batt_power'].unit}` (1000 is W vs "
                          "kW) and the units of batt_current / batt_voltage",
                          "signals.batt_power.unit")
    return checked


def known_units_table() -> list[dict]:
    """Rows of the unit table for docs and ``evgym logs formats``."""
    rows = []
    for sig, target in SIGNALS.items():
        rows.append({"signal": sig, "quantity": target.quantity,
                     "units": _known_units(target), "doc": target.doc,
                     "sign": target.signed})
    return rows


