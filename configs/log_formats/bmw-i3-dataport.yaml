# BMW i3 (60 Ah) trips of "Battery and Heating Data in Real Driving Cycles"
#
# Source: Steinstraeter, M., Buberger, J., Trifonov, D. (2020): Battery and Heating
# Data in Real Driving Cycles. IEEE DataPort, doi:10.21227/6jr9-5235.
# License: Creative Commons Attribution 4.0 (CC BY 4.0). The data set itself is not
# part of evgym; this file only describes its format (as published: ';' separated,
# cp1252, one header row, decimal point, 10 Hz, units in the column names).
#
# Usage: evgym logs convert --log-format bmw-i3-dataport TripA01.csv --out logs/
name: bmw-i3-dataport
description: >-
  BMW i3 (60 Ah) measured trips, IEEE DataPort doi:10.21227/6jr9-5235 (CC BY 4.0),
  summer TripA* (22-28 columns) and winter TripB* (48 columns)
delimiter: ";"
encoding: cp1252
decimal: "."
header_row: 1
time: {column: "Time [s]", unit: s}
signals:
  speed: {column: "Velocity [km/h]", unit: km/h}
  altitude: {column: "Elevation [m]", unit: m}
  batt_voltage: {column: "Battery Voltage [V]", unit: V}
  # the data set's current is negative while the pack discharges (about -2 A at
  # standstill from the 12 V and climate loads); the schema's is positive
  batt_current: {column: "Battery Current [A]", unit: A, sign: discharge_negative}
  # the battery management system's estimate ("displayed SoC [%]" is the dashboard's,
  # kept as an extra column)
  soc: {column: "SoC [%]", unit: "%"}
  ambient: {column: "Ambient Temperature [°C]", unit: degC}
  # kept as an extra column; the plausibility check compares it with d(speed)/dt
  accel: {column: "Longitudinal Acceleration [m/s^2]", unit: m/s^2}
  # heater (CAN) + A/C compressor power; every file has both. The data set's README
  # warns that the climate signals are not trustworthy in every file (e.g. summer
  # trips whose heater power exceeds the battery power at standstill): check them
  # against the battery power before fitting on them.
  hvac_power: {column: ["Heating Power CAN [kW]", "AirCon Power [kW]"], unit: kW}
  # the cabin air temperature (winter files only): its value at the trip's start sets
  # the heater model's warm-up (physics/auxiliaries.py). In these files it reads no
  # lower than 10.0 degC: six winter trips start at exactly 10.0 with 4-8 degC outside
  cabin: {column: "Cabin Temperature Sensor [°C]", unit: degC, optional: true}
# winter files name two columns "Temperature Vent right [°C]" (one with a trailing
# space); neither is needed, and two extra columns of one name cannot be kept
ignore: ["Temperature Vent right [°C]"]
others: keep
meta:
  notes: >-
    BMW i3 (60 Ah) trip, Steinstraeter, Buberger, Trifonov (2020), IEEE DataPort,
    doi:10.21227/6jr9-5235, CC BY 4.0
