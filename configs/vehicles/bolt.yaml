# 2017 Chevrolet Bolt EV, single-speed.
# Sources: bolt_bev_model_validated (Tables 2-4, text) = [Bolt]; FASTSim 2 vehicle
# database row (shared/data/reference) = [FASTSim]; assumptions are marked ASSUMPTION.
type: bev
name: bolt
description: 2017 Chevrolet Bolt EV, single-speed 7.05:1 reduction
source: bolt_bev_model_validated Tables 2-4; assumptions marked in this file

road:
  a_n: 126.3295              # [Bolt] Table 2, EPA test-car list A
  b_n_per_mps: 2.0079        # [Bolt] Table 2, B
  c_n_per_mps2: 0.4207       # [Bolt] Table 2, C (at 20 degC per SAE J1263)
  c_ref_temp_c: 20.0         # [Bolt] eq. 18
  mass_kg: 1705.0            # [Bolt] Table 2: 1625 kg unloaded + 80 kg driver
  rotating_mass_fraction: 0.03   # [Bolt] "equivalent mass ... 3 % of the total vehicle mass"
  air_density_correction: true

gearbox:
  ratios: [7.05]             # [Bolt] Table 2, final gear ratio
  efficiencies: [1.0]        # [Bolt] gearbox/differential losses are inside the ABC coast-down
  extra_mass_kg: 0.0
  wheel_radius_m: 0.323      # [Bolt] Table 2, 215/50 R17

machine:                     # PMSM, [Bolt] Table 3
  peak_power_w: 150000.0
  peak_torque_nm: 360.0
  max_speed_radps: 922.581   # 8810 rpm
  rated_current_a: 400.0     # [Bolt] Table 3, rated current (A rms)
  # Loss coefficients: ASSUMPTION. No published loss map exists as data, so they are
  # chosen so the synthesized map has the published characteristics of GM's measured
  # map ([Bolt] Fig. 4, text and Figs. 16-17): peak efficiency ~97 % in the mid-speed,
  # part-torque region, above 93 % for much of the driving time, efficiency not falling
  # with road speed. Result: peak 97.4 % near 5700 rpm / 100 N*m; motoring time above
  # 93 %: 58 % (UDDS), 67 % (HWFET) (paper's drives: > 75 %); eq. 25 average 94.0 /
  # 94.3 % (paper's drives: 92.7 %). tests/physics/test_machine.py checks the peak.
  stator_resistance_ohm: 0.022     # copper: 3 R I^2 = 10.6 kW at 400 A
  hysteresis_w_per_radps: 0.5      # iron, hysteresis: 0.21 kW at 4000 rpm
  eddy_w_per_radps2: 0.0010        # iron, eddy: 0.18 kW at 4000 rpm, 0.85 kW at 8810 rpm
  windage_w_per_radps3: 5.0e-7     # windage: 0.39 kW at 8810 rpm
  constant_loss_w: 40.0            # ASSUMPTION: resolver, bearing seals
  field_weakening_speed_radps: 576.0   # ASSUMPTION: ~5500 rpm, light-load back-EMF reaches the 350 V bus
  field_weakening_current_a: 250.0     # ASSUMPTION: d-axis current towards infinite speed (94 A at 8810 rpm)
  rotor_inertia_kgm2: 0.04         # ASSUMPTION: ~15 kg rotor of ~0.07 m radius

inverter:
  # [Bolt]'s method: loss of the Semikron SKiM909GD066HD (600 V / 900 A trench IGBT
  # six-pack), 350 V DC, 40 degC heat sink. Its datasheet is not at hand; the figures
  # are those of its 600 A sibling SKiM606GD066HD (same IGBT3 600 V chips, Semikron
  # datasheet Rev. 2, 2009; diode forward data from SKiM406GD066HD, Rev. 4, 2011),
  # scaled to 900 A by chip area (resistances x 600/900; threshold voltages and
  # switching energy per amp unchanged), all at the datasheets' Tj = 150 degC (the
  # only temperature with switching energies; the hot end, so the losses are not low).
  # Per leg the current flows through one device at a time, so with mean |i| =
  # (2 sqrt(2) / pi) I = 0.900 I (I rms) the three legs lose (evgym.physics.inverter.
  # sized_igbt_coefficients does this arithmetic, for a module of 900/400 = 2.25 x the
  # machine's rated current)
  #   conduction 3 (V0 0.900 I + r I^2),  V0 = 0.85 V (V_CE0 and V_F0),
  #              r = (1.4 + 1.8 x 400/600) / 2 mOhm x 600/900 = 0.87 mOhm;
  #   switching  3 f_sw (E_on + E_off + E_rr) / 600 A x 0.900 I x V_dc / 300 V,
  #              E_on 16 + E_off 53 mJ (300 V, 600 A) + E_rr 15 mJ (ASSUMPTION: the
  #              diode's recovery energy is not in the excerpt; typical of such 600 A
  #              diodes), f_sw = 10 kHz (ASSUMPTION: usual traction switching frequency).
  # -> linear 3 x 0.900 x 0.85 + 3 x 10 kHz x 0.14 mJ/A x 0.900 x 350/300
  #    = 2.30 + 4.41 = 6.7 W/A at 350 V, quadratic 3 x 0.87 mOhm = 0.0026 W/A^2.
  # With the bridge-voltage current bound (evgym/physics/inverter.py) the map peaks
  # at 98.4 % (5600 rpm, 119 N*m, 350 V), [Bolt] Fig. 5: 98 %.
  # benchmarks/bolt_range_sensitivity.py shows what f_sw and E_rr move.
  constant_loss_w: 60.0              # ASSUMPTION: gate drive, control, DC-link capacitor
  linear_loss_w_per_a: 6.7
  quadratic_loss_w_per_a2: 0.0026
  reference_voltage_v: 350.0

battery:
  # [Bolt]: 60 kWh nominal, 96s3p, ~350 V nominal. Cell chemistry NMC (LG Chem pouch).
  n_series: 96
  n_parallel: 3
  cell_capacity_ah: 55.85      # ASSUMPTION: sized so that nominal_energy_wh = 60 kWh with the OCV below
  ocv_soc:    [0.0,  0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 1.00]
  ocv_cell_v: [3.00, 3.35, 3.47, 3.56, 3.61, 3.65, 3.70, 3.78, 3.87, 3.96, 4.06, 4.17]
  # ^ ASSUMPTION: generic NMC/graphite OCV shape at 25 degC, mean ~3.69 V (350 V pack nominal)
  ocv_temp_coeff_v_per_c: 0.0001   # ASSUMPTION: small entropic term for NMC
  hysteresis_cell_v: 0.0           # NMC hysteresis is small; off by default
  r0_cell_ohm: 0.0013          # ASSUMPTION: large-format pouch DCR ~1.3 mOhm at 25 degC
  r1_cell_ohm: 0.0005          # ASSUMPTION: short RC, tau = R1 C1 = 10 s
  c1_cell_f: 20000.0
  r2_cell_ohm: 0.0006          # ASSUMPTION: long RC, tau = R2 C2 = 300 s
  c2_cell_f: 500000.0
  rc_soc:       [0.0, 0.1, 0.2, 0.5, 0.8, 1.0]
  r_soc_factor: [2.2, 1.5, 1.15, 1.0, 1.0, 1.1]   # ASSUMPTION: R rises at low SOC
  c_soc_factor: [0.7, 0.85, 0.95, 1.0, 1.0, 0.95]
  ref_temp_c: 25.0
  arrhenius_theta_k: 3000.0    # ASSUMPTION: Ea ~ 25 kJ/mol, R x2.5 from 25 to 0 degC
  cell_v_min: 3.0
  cell_v_max: 4.2
  max_discharge_current_a: 500.0   # ASSUMPTION: ~160 kW at 320 V
  max_charge_current_a: 240.0      # ASSUMPTION: ~1.4C regen / DC fast charge limit
  max_discharge_power_w: 160000.0  # [FASTSim] ess_max_kw = 160
  max_charge_power_w: 80000.0      # ASSUMPTION
  soc_min: 0.05                    # ASSUMPTION usable window
  soc_max: 0.97
  thermal_mass_kg: 300.0           # ASSUMPTION: 288 cells x ~1 kg
  specific_heat_j_per_kgk: 1000.0  # ASSUMPTION: NMC pouch cell average
  surface_area_m2: 4.0             # ASSUMPTION: pack enclosure area
  convection_w_per_m2k: 4.0        # generic_ev_energy_model Table 4 (natural convection)
  emissivity: 0.95                 # generic_ev_energy_model Table 4

regen:
  cutoff_speed_mps: 1.389     # generic_ev_energy_model: 5 km/h
  full_speed_mps: 4.722       # generic_ev_energy_model: 17 km/h
  soc_max: 0.95               # ASSUMPTION: no regen near full charge

aux:
  accessory_w: 200.0          # [Bolt] Table 4, typical 12 V accessory power
  hvac_enabled: true
  heater_off_above_c: 18.0    # [Bolt] Fig. 10: heater trends to zero around 18 degC
  heater_w_per_c: 170.0       # ASSUMPTION read off [Bolt] Fig. 10 trend (~2.1 kW mean at ~6 degC)
  heater_max_w: 7500.0        # ASSUMPTION: resistive PTC heater rating
  ac_on_above_c: 22.0         # [Bolt] Fig. 10: AC used above 22 degC
  ac_w_per_c: 100.0           # ASSUMPTION from [Bolt] Fig. 10 (~0.73 kW mean at ~29 degC)
  ac_max_w: 4000.0
