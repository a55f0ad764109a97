"""The measured-log schema: column names, units, sensor resolutions.

A measured log is a table (CSV or Parquet) with one row per time stamp. Column
names carry their unit as a suffix (docs/design.md); the loader converts edge units
(km/h, mph, %, rpm) to SI. Signals may be logged at different rates: a column
may be empty on rows where that signal was not sampled (a CAN log merged on one
time axis). A run of empty cells longer than ``max_gap_s`` inside a signal is an
error, not something to interpolate over silently.

Optional metadata lives in the file: for CSV, leading lines ``# key: value``
(YAML); for Parquet, the schema metadata key ``evgym`` (a YAML string). Known
keys: ``name``, ``vehicle``, ``cycle``, ``ambient_c`` (used when the table has
no ``ambient_c`` column), ``offsets_s`` (mapping signal -> known logging delay in
s, subtracted from that signal's time stamps on load), ``notes``.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Column:
    name: str  # canonical SI name used inside evgym
    unit: str
    doc: str
    kind: str  # "flow" (time-average over a step), "state" (value at step end) or
    # "point" (value at the grid points, like speed)
    resolution: float | None = None  # typical sensor quantisation (SI), for noise floors


# Canonical signals (SI). ``aliases`` below map accepted file columns to these.
COLUMNS: dict[str, Column] = {c.name: c for c in (
    Column("speed_mps", "m/s", "vehicle speed", "state", 1.0 / 3.6),
    Column("grade", "-", "road grade rise/run (from grade_pct or altitude_m)", "flow"),
    Column("ambient_c", "degC", "ambient air temperature", "flow", 0.5),
    Column("batt_current_a", "A", "battery current, discharge positive", "flow", 1.0),
    Column("batt_voltage_v", "V", "battery terminal voltage", "flow", 2.0),
    Column("soc", "-", "battery state of charge (fraction)", "state", 0.005),
    Column("fuel_rate_gps", "g/s", "engine fuel mass flow", "flow", 0.01),
    Column("coolant_c", "degC", "engine coolant temperature", "state", 1.0),
    Column("catalyst_c", "degC", "catalyst temperature", "state", 1.0),
    Column("eng_speed_radps", "rad/s", "engine speed", "flow", 0.1047),
    Column("eng_torque_nm", "N*m", "engine brake torque", "flow", 1.0),
    # bev_calibration_from_can derives vehicle speed from the motor speed (1 rpm
    # resolution) through the fixed reduction ratio, far finer than the 1 km/h
    # speed signal; the diagnosis does the same for a BEV log that has it.
    Column("mot_speed_radps", "rad/s", "traction machine speed (BEV)", "point", 0.1047),
    # ABS wheel-speed sensors: ASSUMPTION 0.01 rad/s steps (~0.01 km/h at the rim),
    # the order of a tone wheel's resolution on the brake CAN
    Column("wheel_speed_radps", "rad/s", "driven-axle wheel speed", "point", 0.01),
    Column("mode", "-", "Volt operating mode index 0..4 (EV1, EV2, LER, FER, HER)",
           "state"),
    Column("gear", "-", "gear index (0 = first)", "state"),
    Column("hvac_w", "W", "heater / AC electrical power", "flow", 50.0),
    # the cabin air temperature at the trip's start sets the HVAC model's warm-up
    Column("cabin_c", "degC", "cabin air temperature", "state", 0.5),
)}

# file column -> (canonical name, factor to SI, offset added after scaling)
ALIASES: dict[str, tuple[str, float, float]] = {
    "speed_mps": ("speed_mps", 1.0, 0.0),
    "speed_kph": ("speed_mps", 1.0 / 3.6, 0.0),
    "speed_mph": ("speed_mps", 0.44704, 0.0),
    "grade": ("grade", 1.0, 0.0),
    "grade_pct": ("grade", 0.01, 0.0),
    "ambient_c": ("ambient_c", 1.0, 0.0),
    "batt_current_a": ("batt_current_a", 1.0, 0.0),
    "batt_voltage_v": ("batt_voltage_v", 1.0, 0.0),
    "soc": ("soc", 1.0, 0.0),
    "soc_pct": ("soc", 0.01, 0.0),
    "fuel_rate_gps": ("fuel_rate_gps", 1.0, 0.0),
    "coolant_c": ("coolant_c", 1.0, 0.0),
    "catalyst_c": ("catalyst_c", 1.0, 0.0),
    "eng_speed_radps": ("eng_speed_radps", 1.0, 0.0),
    "eng_speed_rpm": ("eng_speed_radps", 3.141592653589793 / 30.0, 0.0),
    "eng_torque_nm": ("eng_torque_nm", 1.0, 0.0),
    "mot_speed_radps": ("mot_speed_radps", 1.0, 0.0),
    "mot_speed_rpm": ("mot_speed_radps", 3.141592653589793 / 30.0, 0.0),
    "wheel_speed_radps": ("wheel_speed_radps", 1.0, 0.0),
    "mode": ("mode", 1.0, 0.0),
    "gear": ("gear", 1.0, 0.0),
    "hvac_w": ("hvac_w", 1.0, 0.0),
    "cabin_c": ("cabin_c", 1.0, 0.0),
}

TIME_COLUMN = "time_s"
SPEED_COLUMNS = ("speed_kph", "speed_mph", "speed_mps")
# altitude_m is accepted instead of a grade column; grade is derived from it
# with the same filtering as drive cycles (evgym.cycles).
ALTITUDE_COLUMN = "altitude_m"
INTEGER_SIGNALS = ("mode", "gear")
