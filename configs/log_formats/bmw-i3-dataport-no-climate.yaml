# The bmw-i3-dataport format with the heater and A/C signals left out: the same
# trips read as from a logger that does not record the climate power (what most
# CAN or OBD exports are). `evgym diagnose --without hvac_load` on the winter trips
# read with it is the test that the workflow finds the heater on real data
# (docs/discrepancy.md, "The winter heater").
#
# Data: Steinstraeter, Buberger, Trifonov (2020), IEEE DataPort,
# doi:10.21227/6jr9-5235, CC BY 4.0 (see bmw-i3-dataport.yaml).
extends: bmw-i3-dataport
name: bmw-i3-dataport-no-climate
description: >-
  BMW i3 (60 Ah) measured trips as bmw-i3-dataport, without the heater and A/C
  power (hvac_power not logged; the climate columns are dropped and listed)
signals:
  hvac_power: null   # not logged
# every climate-power column of the files, so none is kept as an extra column either
ignore: ["Heating Power CAN [kW]", "AirCon Power [kW]", "Heating Power LIN [W]",
         "Requested Heating Power [W]", "Heater Signal", "Heater Voltage [V]",
         "Heater Current [A]"]
