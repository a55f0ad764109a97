# Log format of an imaginary logger, "ACME DataLog Pro 2.1": the example of
# docs/discrepancy.md ("Logs from your own logger"). Its export has two preamble
# lines, the column names on line 3, a unit row under them, ';' between cells,
# decimal commas, time in milliseconds, speed in mph, altitude in feet, the trip
# distance in miles and the battery power in kW (discharge positive).
name: acme-datalog
description: ACME DataLog Pro 2.1 CSV export (imaginary logger, example)
delimiter: ";"
decimal: ","
encoding: utf-8
header_row: 3
skip_rows: 1            # the unit row
time: {column: t, unit: ms}
signals:
  speed: {column: Speed, unit: mph}
  altitude: {column: Alt, unit: ft}
  batt_voltage: {column: HV Volts, unit: V}
  batt_current: {column: HV Amps, unit: A, sign: discharge_positive}
  batt_power: {column: HV Power, unit: kW, sign: discharge_positive}
  soc: {column: SOC, unit: "%"}
  ambient: {column: OAT, unit: degC}
  distance: {column: Trip, unit: mi}
ignore: [GPS fix]
