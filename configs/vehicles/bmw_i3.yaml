# BMW i3 (I01, 2013-2016, "60 Ah"), single-speed, rear-wheel drive.
# Sources: the public vehicle data quoted in the README of the measured trips
# (shared/data/real_logs/bmw_i3/README.md: BMW launch material and commonly quoted
# figures) = [i3]; the Chevrolet Bolt model of this repository (configs/vehicles/
# bolt.yaml, bolt_bev_model_validated) where a loss model is sized from a rating =
# [Bolt-scaled]; values fitted on the measured trips (Steinstraeter, Buberger,
# Trifonov 2020, IEEE DataPort doi:10.21227/6jr9-5235, CC BY 4.0) = [FIT], each with
# how and on which trips; everything else is marked ASSUMPTION.
#
# [FIT]: benchmarks/fit_bmw_i3.py reproduces every fitted value. Fit set (chosen by
# rule before any error was looked at): the trips with an ODD number, TripA01, A03,
# ..., A15 (8 summer) and TripB03, B05, B11, B13, B17, B19, B21 (7 winter). The trips
# with an even number (8 summer, 6 winter) are held out of every fit; `evgym validate`
# reports them separately (fit_logs below).
type: bev
name: bmw_i3
description: BMW i3 (60 Ah), 125 kW, single-speed 9.665:1, fitted on 15 measured trips
source: public i3 data [i3]; losses sized from the Bolt's [Bolt-scaled]; road load, loss
  scale, mass, 12 V load and regen limit fitted on measured trips [FIT]; see this file
fit_logs: [TripA01, TripA03, TripA05, TripA07, TripA09, TripA11, TripA13, TripA15,
           TripB03, TripB05, TripB11, TripB13, TripB17, TripB19, TripB21]

road:
  # [FIT] a_n, c_n_per_mps2, mass_kg, rolling_temp_coeff_per_c and machine.loss_scale
  # together: bounded least squares of the battery power AND of the logged shaft
  # power (motor torque x speed) averaged over 300 s windows, all 15 fit trips
  # (python benchmarks/fit_bmw_i3.py --shaft --cold-rolling), 1 sigma from its
  # Jacobian. The shaft power separates the road load from the drive losses.
  a_n: 211.3                 # [FIT] +- 18 N at 20 degC
  b_n_per_mps: 0.0           # ASSUMPTION: no speed-linear term (A and C are fitted; the trips' speeds do not separate a third coefficient)
  c_n_per_mps2: 0.2781       # [FIT] +- 0.025 N/(m/s)^2 (Cd 0.29 x 2.38 m^2 [i3] x 1.204/2 would be 0.415: the fit is low, see docs/studies/bmw-i3.md)
  c_ref_temp_c: 20.0         # C is fitted at 20 degC air density (SAE J1263 reference)
  mass_kg: 1600.0            # [FIT] at its upper bound (+- 120 kg), bounded to 1270 (the [i3] EU mass: 1195 kg DIN curb + 75 kg driver) .. 1600 kg: the logging equipment and passengers of the test car are not published
  rotating_mass_fraction: 0.04   # ASSUMPTION: 19-inch wheels and a 11 400 rpm rotor, a little above the Bolt's 3 %
  air_density_correction: true
  rolling_temp_coeff_per_c: 0.0197  # [FIT] +- 0.0036 1/K: A rises 2 %/K below 20 degC, +32 % at 4 degC; the winter trips (Dec-Jan) on cold, wet roads and likely winter tyres: more than cold tyres alone do (docs/studies/bmw-i3.md)
  rolling_ref_temp_c: 20.0

gearbox:
  ratios: [9.665]            # [i3] one-speed reduction 9.665:1 (commonly quoted)
  efficiencies: [0.97]       # ASSUMPTION: two-stage helical reduction + differential; unlike the Bolt's, the i3's A/C are not coast-down values that already hold the drivetrain drag
  extra_mass_kg: 0.0
  wheel_radius_m: 0.339      # [i3] 155/70 R19: 19 x 25.4 / 2 + 0.70 x 155 = 349.8 mm unloaded; ASSUMPTION 3 % tyre deflection -> 0.339 m

machine:                     # hybrid synchronous machine, [i3] 125 kW / 250 N*m
  peak_power_w: 125000.0     # [i3]
  peak_torque_nm: 250.0      # [i3]
  max_speed_radps: 1188.0    # [i3] top speed 150 km/h: 41.67 m/s / 0.339 m x 9.665 = 1188 rad/s (11 340 rpm; 11 400 rpm is commonly quoted)
  # [Bolt-scaled]: the Bolt's loss model (bolt.yaml, 150 kW / 360 N*m / 400 A) sized
  # to this rating. Rated current at the Bolt's torque per amp (same pack voltage
  # class, ~350 V): 400 A x 250/360 = 278 A. Copper: the same share of peak power
  # at rated current as the Bolt's (10.6 kW / 150 kW = 7.07 %): 3 R 278^2 = 8.8 kW
  # -> R = 0.038 ohm. Iron and windage per (rad/s)^k scale with the machine's
  # power (x 125/150), a machine of the same design and pole count but smaller
  # active volume. Field weakening starts at the Bolt's ratio to base speed
  # (576 / 417 rad/s) x the i3's base speed 125 kW / 250 N*m = 500 rad/s -> 691
  # rad/s; its d-axis current x 278/400. All ASSUMPTION in shape; their overall
  # level is fitted (loss_scale).
  rated_current_a: 278.0
  stator_resistance_ohm: 0.038
  hysteresis_w_per_radps: 0.417
  eddy_w_per_radps2: 0.00083
  windage_w_per_radps3: 4.2e-7
  constant_loss_w: 40.0            # ASSUMPTION: as the Bolt's (resolver, bearing seals)
  field_weakening_speed_radps: 691.0
  field_weakening_current_a: 174.0
  rotor_inertia_kgm2: 0.028        # ASSUMPTION: the Bolt's 0.04 x 250/360 (torque ~ rotor volume)
  loss_scale: 0.688                # [FIT] +- 0.26 (see road: the shaft-power fit), bounded to 0.5..2

inverter:
  # [Bolt-scaled]: evgym.physics.inverter.sized_igbt_coefficients(278 A, 360 V), the
  # Bolt's IGBT datasheet method (see bolt.yaml) for a module of 2.25 x the rated
  # current at the i3's 360 V nominal [i3]: 6.83 W/A, 0.00374 W/A^2.
  constant_loss_w: 60.0              # ASSUMPTION: as the Bolt's (gate drive, control)
  linear_loss_w_per_a: 6.83
  quadratic_loss_w_per_a2: 0.00374
  reference_voltage_v: 360.0         # [i3] ~360 V nominal

battery:
  # [i3]: 96 cells in series of 60 Ah (one string), ~360 V and ~22 kWh nominal.
  n_series: 96
  n_parallel: 1
  cell_capacity_ah: 60.0       # [i3]
  ocv_soc:    [0.0,  0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 1.00]
  # [FIT] python benchmarks/fit_bmw_i3_ocv.py: the Bolt's generic NMC/graphite shape
  #   (3.00 ... 4.17 V, an assumption) plus a piecewise-linear offset in SOC fitted
  #   to the terminal-voltage residual of the 15 fit trips (least squares over their
  #   18 839 s, 1 s steps). The trips reach SOC 0.3-0.9; the nodes below 0.3 and at
  #   1.0 take the offset of the nearest reached node (ASSUMPTION). The Bolt's curve
  #   left the logged voltage 16 V (median; p90 24 V) above the model's, most at low
  #   SOC; this one 2.0 V (p90 6.7 V). Resistances stay as assumed below.
  ocv_cell_v: [3.206, 3.556, 3.676, 3.766, 3.816, 3.889, 3.931, 3.959, 4.033, 4.081, 4.082, 4.192]
  ocv_temp_coeff_v_per_c: 0.0001   # ASSUMPTION: as the Bolt's
  hysteresis_cell_v: 0.0
  r0_cell_ohm: 0.0013          # ASSUMPTION: as the Bolt's cells (not fitted: the terminal energy compared by evgym validate does not depend on it)
  r1_cell_ohm: 0.0005          # ASSUMPTION: as the Bolt's cells (tau 10 s)
  c1_cell_f: 20000.0
  r2_cell_ohm: 0.0006          # ASSUMPTION: as the Bolt's cells (tau 300 s)
  c2_cell_f: 500000.0
  rc_soc:       [0.0, 0.1, 0.2, 0.5, 0.8, 1.0]
  r_soc_factor: [2.2, 1.5, 1.15, 1.0, 1.0, 1.1]   # ASSUMPTION: as the Bolt's
  c_soc_factor: [0.7, 0.85, 0.95, 1.0, 1.0, 0.95]
  ref_temp_c: 25.0
  arrhenius_theta_k: 3000.0    # ASSUMPTION: as the Bolt's
  cell_v_min: 3.0
  cell_v_max: 4.2
  max_discharge_current_a: 450.0   # ASSUMPTION: ~147 kW at 330 V for the 125 kW machine
  max_charge_current_a: 150.0      # ASSUMPTION: 2.5C
  max_discharge_power_w: 147000.0  # ASSUMPTION: 125 kW shaft / ~0.85 drive efficiency
  max_charge_power_w: 52000.0      # [FIT] the regeneration limit: the most negative logged terminal power of the fit trips is -52.5 kW (TripA07; 8 of the 15 reach -50 +- 2.5 kW, none beyond): a flat cap
  soc_min: 0.05                    # ASSUMPTION usable window
  soc_max: 0.97
  thermal_mass_kg: 230.0           # ASSUMPTION: 96 x ~2 kg prismatic cells + modules
  specific_heat_j_per_kgk: 1000.0  # ASSUMPTION: as the Bolt's
  surface_area_m2: 3.5             # ASSUMPTION: pack enclosure area
  convection_w_per_m2k: 4.0        # generic_ev_energy_model Table 4 (natural convection)
  emissivity: 0.95                 # generic_ev_energy_model Table 4

regen:
  # The i3 regenerates strongly on lifting the accelerator ("one-pedal driving"),
  # down to low speed; the replay regenerates every braking demand the machine and
  # the battery can take (regen_fraction 1), so the strategy is the speed ramp.
  # The low-speed end of the ramp is not determined by the logs: fitted together with
  # the road load (60 s window power, fit trips) it came out 0.74 m/s +- 11 m/s (1
  # sigma), as little braking energy lies below ~10 km/h. So ASSUMPTION: regeneration
  # from 1 m/s (3.6 km/h), full from 3 m/s (10.8 km/h), below the generic 5/17 km/h
  # of the Bolt for the i3's one-pedal regeneration down to crawling speed.
  cutoff_speed_mps: 1.0
  full_speed_mps: 3.0
  soc_max: 0.97               # ASSUMPTION: regen up to the usable window's top

aux:
  accessory_w: 527.0          # [FIT] 12 V + standby: median over the fit trips of battery power minus logged climate power at standstill (10 trips whose climate signal passes the check; 260..621 W), measured by benchmarks/fit_bmw_i3.py
  # Heater / A/C: ASSUMPTION, an ambient trend for runs without a logged climate
  # power (simulate, envs). `evgym validate` and the discrepancy replay use the
  # logged heater + A/C power instead where the log has it.
  hvac_enabled: true
  heater_off_above_c: 18.0    # ASSUMPTION: as the Bolt's ([Bolt] Fig. 10)
  heater_w_per_c: 170.0       # ASSUMPTION: as the Bolt's
  heater_max_w: 5500.0        # ASSUMPTION: i3 high-voltage PTC heater (~5.5 kW)
  ac_on_above_c: 22.0         # ASSUMPTION: as the Bolt's
  ac_w_per_c: 100.0           # ASSUMPTION: as the Bolt's
  ac_max_w: 4000.0
