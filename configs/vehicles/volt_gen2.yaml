# 2016 Chevrolet Volt (Gen II) multi-mode PHEV: the VoltPHEV vehicle.
# Sources: volt_gen2_energy_thesis = [Thesis] (section / table cited); FASTSim 2
# vehicle database row "2016 CHEVROLET Volt" in shared/data/reference = [FASTSim];
# bolt_bev_model_validated = [Bolt] where the same method is reused; Heywood,
# "Internal Combustion Engine Fundamentals" = [Heywood]; Guzzella & Sciarretta,
# "Vehicle Propulsion Systems" = [G&S]. Every number not published in these is
# marked ASSUMPTION with its reasoning. GM gave the thesis authors the drive-unit
# teeth counts, final drive, inertias, mesh efficiency, spin losses, road-load
# coefficients, battery R/C maps and the engine maps ([Thesis] Tables 3.1-3.6), but
# none of those values is printed there.
type: volt
name: volt_gen2
description: 2016 Chevrolet Volt Gen II, two planetary gear sets, five modes, 1.5 L DI engine
source: volt_gen2_energy_thesis; FASTSim 2 vehicle DB; assumptions marked in this file

road:
  # No published coast-down (EPA test-car-list target A/B/C) coefficients for the
  # 2016 Volt were available to us; the [Thesis] uses GM's road-load equation (eq. 3.26)
  # without printing it. A, B, C are therefore derived from the [FASTSim] row:
  #   A = crr m g,  B = 0 (FASTSim has no speed-linear term),  C = 0.5 rho Cd A_f.
  # Replace them with the EPA "Test Car List" target coefficients for the MY2016 Volt
  # when they are at hand (those include drivetrain drag: then set
  # drive_unit.final_drive_efficiency to 1.0, as the Bolt config does).
  a_n: 119.65                # [FASTSim] wheel_rr_coef 0.007 x 1743 kg x 9.80665 m/s^2
  b_n_per_mps: 0.0           # ASSUMPTION: FASTSim's road-load model has no B term
  c_n_per_mps2: 0.4633       # 0.5 x 1.2041 kg/m^3 (dry air, 20 degC, 101.325 kPa) x [FASTSim] drag_coef 0.30 x frontal_area 2.565 m^2
  c_ref_temp_c: 20.0         # the air density above is taken at 20 degC
  mass_kg: 1743.0            # [Thesis] App. A.2 curb weight 1607 kg + 136 kg (300 lb) = EPA loaded vehicle weight (curb + 300 lb, 40 CFR 86.1803); = [FASTSim] cargo_kg 136. EPA's inertia class for 3843 lb would be 3875 lb (1758 kg).
  rotating_mass_fraction: 0.0179  # wheels and tyres only: [FASTSim] 4 x 0.815 kg m^2 / (0.323 m)^2 / 1743 kg. The drive-unit inertias are in drive_unit/mga/mgb and enter the planetary torque balance: do not add them here too.
  air_density_correction: true

drive_unit:
  # Topology from the [Thesis] 3.2.4 lever equations (see evgym/physics/planetary.py):
  # PG1 sun = MGA, PG1 ring = engine (OWC), carriers = output, PG2 sun = MGB, PG2 ring
  # grounded by C2 or tied to MGA by C1.
  # Teeth counts: ASSUMPTION (GM-provided to the [Thesis], Table 3.5, not printed).
  # Chosen as buildable simple planetaries (ring - sun even -> integer planet teeth;
  # ring + sun divisible by the planet count) whose ratios give plausible operation:
  #  - EV2 launch: (280 x 3.243 + 118 x 2.766) x 2.64 = 3259 N*m at the wheels ->
  #    ~5.5 m/s^2 at 1743 kg after final-drive loss and wheel inertia, i.e. 0-30 mph
  #    in ~2.5 s, close to GM's "launch to 30 mph" claim for EV2 (~2.6 s, a recalled
  #    press figure, not verified here);
  #  - top speed 98 mph ([Thesis] App. A.2) in EV1/EV2: MGB 11,100 rpm, MGA 9,450 rpm,
  #    both inside the assumed machine speed limits;
  #  - HER mechanical points at 70 mph: MGB at rest with the engine at 1,830 rpm,
  #    MGA at rest at 3,830 rpm (= the FER engine speed): a highway-cruise engine
  #    window of ~1,800-2,000 rpm, where HER is used ([Thesis] 4.1).
  pg1_sun_teeth: 47          # ASSUMPTION, k1 = R1/S1 = 1.766; 18-tooth planets, 5 planets (130/5)
  pg1_ring_teeth: 83         # ASSUMPTION
  pg2_sun_teeth: 37          # ASSUMPTION, k2 = R2/S2 = 2.243; 23-tooth planets, 4 planets (120/4)
  pg2_ring_teeth: 83         # ASSUMPTION
  final_drive_ratio: 2.64    # ASSUMPTION: Gen II Volt final drive as recalled from GM's drive-unit descriptions; not in the [Thesis] (Table 3.5 lists it as GM data)
  final_drive_efficiency: 0.98  # [FASTSim] trans_eff 0.98, lumped at the final drive: the road A/B/C above hold no drivetrain losses. GM's mesh efficiency and spin losses ([Thesis] Table 3.5) are not published.
  wheel_radius_m: 0.323      # 215/50 R17 ([Thesis] Table 2.1): same tyre size and radius as [Bolt] Table 2. ([FASTSim] generic 0.336 m is not used.)
  engine_inertia_kgm2: 0.13  # ASSUMPTION: 1.5 L I-4 crank train + flywheel/damper + PG1 ring (typical 0.10-0.15); GM's value ([Thesis] Table 3.1) is not printed
  carrier_inertia_kgm2: 0.03 # ASSUMPTION: both carriers with planets, chain and differential referred to carrier speed
  pg2_ring_inertia_kgm2: 0.01  # ASSUMPTION: PG2 ring + C1 hub (moves with MGA in HER only)
  engine_max_torque_nm: 140.0    # [Thesis] Table 3.7: 140 N*m @ 4300 rpm
  engine_max_power_w: 75000.0    # [Thesis] Table 3.7 and Table 2.1: 75 kW @ 5600 rpm
  engine_min_torque_nm: 0.0      # ASSUMPTION: the drive unit asks no fuel-cut drag of the engine; the engine model may lower this
  engine_min_speed_radps: 104.72 # ASSUMPTION: 1000 rpm lowest running (idle) speed
  engine_max_speed_radps: 586.43 # [Thesis] App. A.2: max engine speed 5600 rpm

mga:
  # Motor-generator A: ferrite magnets, distributed bar-wound stator ([Thesis] Table 3.9).
  peak_power_w: 48000.0      # [Thesis] Table 3.9
  peak_torque_nm: 118.0      # [Thesis] Table 3.9
  max_speed_radps: 1099.56   # ASSUMPTION: 10,500 rpm, above the 9,450 rpm that EV2 needs at 98 mph with the ratios above
  rated_current_a: 300.0     # ASSUMPTION: phase current at 118 N*m (k_t ~0.39 N*m/A; ferrite -> low flux, more current per N*m)
  # Loss coefficients: ASSUMPTION. The [Thesis] map (Fig. 3.14, from its ref. [32]) is
  # not available as data. Set with the [Bolt] method so that the synthesized map has
  # the peak a ferrite machine of this class shows (~93-95 %; weaker magnets -> more
  # copper loss per N*m than NdFeB MGB): with these values the peak is 94.0 % near
  # 7200 rpm / 64 N*m, 93 % at 3000-4000 rpm part load, 73 % at 1000 rpm / 106 N*m.
  stator_resistance_ohm: 0.018   # copper: 3 R I^2 = 4.9 kW at 300 A (peak torque)
  hysteresis_w_per_radps: 0.75   # iron, hysteresis: 0.31 kW at 4000 rpm
  eddy_w_per_radps2: 0.0013      # iron, eddy: 0.23 kW at 4000 rpm, 1.57 kW at 10,500 rpm
  windage_w_per_radps3: 2.0e-7   # windage: 0.27 kW at 10,500 rpm
  constant_loss_w: 30.0          # ASSUMPTION: resolver, bearing seals
  field_weakening_speed_radps: 420.0   # ASSUMPTION: ~4000 rpm, just above base speed (3885 rpm); the loaded map's field-weakening onset (at zero torque the inverter model uses the no-load EMF instead)
  field_weakening_current_a: 150.0     # ASSUMPTION: d-axis current towards infinite speed (the characteristic current psi_m / L_d; also sets the zero-torque d-axis current above the six-step voltage)
  rotor_inertia_kgm2: 0.025      # ASSUMPTION: rotor + PG1 sun (~10 kg, ~0.07 m radius)
  # At zero torque (EV1, where MGA spins with the PG1 sun): no-load EMF k_t w / 3
  # (0.131 V per rad/s, phase rms) stays below the gate-off limit V_dc / sqrt(6) up to
  # 1260 rad/s at 406 V, above max_speed_radps (it falls below only for V_dc < 353 V):
  # TPIM-A is gated off and MGA has its open-circuit loss, the iron, windage and
  # constant terms above (no copper). The iron terms stand for the magnet-flux iron
  # loss as they are: evgym/physics/machine.py says why, evgym/physics/inverter.py
  # gives the gate-off physics.

mgb:
  # Motor-generator B: NdFeB magnets, distributed bar-wound stator ([Thesis] Table 3.9).
  peak_power_w: 87000.0      # [Thesis] Table 3.9
  peak_torque_nm: 280.0      # [Thesis] Table 3.9
  max_speed_radps: 1256.64   # ASSUMPTION: 12,000 rpm, above the 11,100 rpm that EV1 needs at 98 mph
  rated_current_a: 420.0     # ASSUMPTION: phase current at 280 N*m (k_t ~0.67 N*m/A)
  # Loss coefficients: ASSUMPTION, as for MGA (map Fig. 3.15 not available as data),
  # set for the ~96-97 % peak of an NdFeB bar-wound machine of this class: with these
  # values the peak is 97.0 % near 6500 rpm / 127 N*m, > 96 % at 3000-4000 rpm part
  # load, 84 % at 1000 rpm / 252 N*m.
  stator_resistance_ohm: 0.011   # copper: 3 R I^2 = 5.8 kW at 420 A (peak torque)
  hysteresis_w_per_radps: 0.8    # iron, hysteresis: 0.34 kW at 4000 rpm
  eddy_w_per_radps2: 0.0011      # iron, eddy: 0.19 kW at 4000 rpm, 1.74 kW at 12,000 rpm
  windage_w_per_radps3: 2.5e-7   # windage: 0.50 kW at 12,000 rpm
  constant_loss_w: 35.0          # ASSUMPTION: resolver, bearing seals
  field_weakening_speed_radps: 330.0   # ASSUMPTION: ~3150 rpm, just above base speed (2967 rpm)
  field_weakening_current_a: 200.0     # ASSUMPTION
  rotor_inertia_kgm2: 0.03       # ASSUMPTION: rotor + PG2 sun (~11 kg, ~0.075 m radius)
  # At zero torque (rare: MGB carries the traction torque in EV1/EV2 and works in
  # every ER mode): gated off below its no-load gate-off limit, 750 rad/s
  # (7200 rpm) at 410 V (k_t w / 3 = V_dc / sqrt(6)); above it TPIM-B stays on with
  # the d-axis current that holds the six-step voltage (0 up to 830 rad/s).

tpim_a:
  # TPIM-A (inverter of MGA). GM's map ([Thesis] Fig. 3.16, from its ref. [33]) is not
  # available as data. ASSUMPTION: the Bolt's inverter derivation (configs/vehicles/
  # bolt.yaml; evgym.physics.inverter.sized_igbt_coefficients): Semikron 600 V trench
  # IGBT3 device data at Tj 150 degC, f_sw 10 kHz, diode E_rr 15 mJ, in a module of
  # 2.25 x the machine's rated current as the Bolt paper's 900 A for 400 A: 675 A for
  # MGA's 300 A. Linear 2.30 + 4.41 x 406/350 = 7.4 W/A at 406 V, quadratic
  # 3 x 1.3 mOhm x 600/675 = 0.0035 W/A^2. With MGA's loss model: peak 97.8 % (10,500
  # rpm / 44 N*m, 406 V), median 94.8 % over the motoring envelope.
  constant_loss_w: 25.0          # ASSUMPTION: gate drive, control (smaller bridge than the Bolt's 60 W); while enabled: zero with MGA at zero torque and the bridge gated off (EV1)
  linear_loss_w_per_a: 7.4
  quadratic_loss_w_per_a2: 0.0035
  reference_voltage_v: 406.0     # [Thesis] Fig. 3.16: TPIM-A map given at 406 V

tpim_b:
  # TPIM-B (inverter of MGB), [Thesis] Fig. 3.17 not available as data. ASSUMPTION as
  # for TPIM-A, module 945 A for MGB's 420 A: linear 2.30 + 4.41 x 410/350 = 7.5 W/A
  # at 410 V, quadratic 3 x 1.3 mOhm x 600/945 = 0.0025 W/A^2; peak 98.4 % (11,800 rpm
  # / 70 N*m, 410 V), median 96.1 % over the motoring envelope.
  constant_loss_w: 30.0          # ASSUMPTION
  linear_loss_w_per_a: 7.5
  quadratic_loss_w_per_a2: 0.0025
  reference_voltage_v: 410.0     # [Thesis] Fig. 3.17: TPIM-B map given at 410 V

battery:
  # [Thesis] Table 3.10: 18.4 kWh, 120 kW, 52 Ah, 96s2p Li-ion (LG Chem cells,
  # 192 prismatic: App. A.2), 183 kg pack, liquid cooled; 2-RC cell model (eq. 3.14-3.18)
  # whose R/C/OCV maps came from GM and are not printed.
  n_series: 96                 # [Thesis] Table 3.10
  n_parallel: 2                # [Thesis] Table 3.10
  cell_capacity_ah: 26.0       # [Thesis] Table 3.10: 52 Ah pack / 2 in parallel
  ocv_soc:    [0.0,  0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 1.00]
  ocv_cell_v: [3.00, 3.33, 3.45, 3.53, 3.58, 3.62, 3.66, 3.73, 3.82, 3.91, 4.01, 4.12]
  # ^ ASSUMPTION: generic NMC/LMO-graphite shape at 25 degC, scaled so that
  #   nominal_energy_wh = 96 x 52 Ah x mean OCV (3.692 V) = 18.43 kWh ([Thesis] 18.4 kWh)
  ocv_temp_coeff_v_per_c: 0.0001   # ASSUMPTION: small entropic term
  hysteresis_cell_v: 0.0           # ASSUMPTION: NMC/LMO hysteresis is small; off
  r0_cell_ohm: 0.0015          # ASSUMPTION: power-oriented 26 Ah cell DCR ~1.5 mOhm at 25 degC (pack 72 mOhm)
  r1_cell_ohm: 0.0006          # ASSUMPTION: short RC ("TS" in [Thesis] eq. 3.15), tau = 10 s
  c1_cell_f: 16667.0
  r2_cell_ohm: 0.0008          # ASSUMPTION: long RC ("TL", eq. 3.16), tau = 200 s
  c2_cell_f: 250000.0
  rc_soc:       [0.0, 0.1, 0.2, 0.5, 0.8, 1.0]
  r_soc_factor: [2.2, 1.5, 1.15, 1.0, 1.0, 1.1]   # ASSUMPTION: R rises at low SOC
  c_soc_factor: [0.7, 0.85, 0.95, 1.0, 1.0, 0.95]
  ref_temp_c: 25.0
  arrhenius_theta_k: 3000.0    # ASSUMPTION: Ea ~ 25 kJ/mol
  cell_v_min: 3.0              # ASSUMPTION: NMC/LMO lower cut-off
  cell_v_max: 4.2              # ASSUMPTION: upper cut-off (pack 403 V)
  max_discharge_current_a: 400.0   # ASSUMPTION: 120 kW at ~300 V loaded (~7.7C per 26 Ah cell)
  max_charge_current_a: 200.0      # ASSUMPTION: ~70 kW regen at ~350 V
  max_discharge_power_w: 120000.0  # [Thesis] Table 3.10 ([FASTSim] ess_max_kw says 115)
  max_charge_power_w: 65000.0      # ASSUMPTION: regenerative / engine-charging power cap
  soc_min: 0.15                # [FASTSim] min_soc: bottom of the usable window, where CD ends
  soc_max: 0.90                # [FASTSim] max_soc: 0.75 x 18.4 = 13.8 kWh usable
  thermal_mass_kg: 140.0       # ASSUMPTION: cells + cooling plates out of the 183 kg pack ([Thesis] Table 3.10)
  specific_heat_j_per_kgk: 1000.0  # ASSUMPTION
  surface_area_m2: 3.0         # ASSUMPTION
  convection_w_per_m2k: 15.0   # ASSUMPTION: stands in for the liquid loop as an effective coefficient to ambient (no thermostat modelled)
  emissivity: 0.95

charge_sustaining:
  # Not a BatteryParams field (battery.py has none); for the supervisor / VoltPHEV
  # assembly. The Volt runs charge-depleting until the bottom of its window, then
  # holds SOC there with the engine ([Thesis] 4.1, its ref. [17]).
  target_soc: 0.17             # ASSUMPTION: just above [FASTSim] min_soc 0.15 (absolute SOC)
  band_soc: 0.02               # ASSUMPTION: +/- band the supervisor may use around the target

aux_pump:
  # Structure from [Thesis] 3.2.5 (regression on axle torque, vehicle speed, mode;
  # eq. 3.23 for the electrical load) and 4.3 (spike at every mode transition). The
  # regression coefficients and GM's pump motor/inverter efficiencies are not printed:
  # ASSUMPTION values giving ~140 W in light city driving and ~400 W at high torque and
  # speed ("a few hundred W"), which the held-out validation plots were not used to set.
  mode_base_w: [60.0, 70.0, 80.0, 100.0, 80.0]  # EV1, EV2, LER, FER, HER: ASSUMPTION, more line pressure with more clutches applied (FER: C1 + C2) and with the engine running
  torque_w_per_nm: 0.06        # ASSUMPTION: clutch apply pressure ~ held torque; +90 W at 1500 N*m axle
  speed_w_per_mps: 2.5         # ASSUMPTION: lubrication/cooling flow ~ shaft speed; +75 W at 30 m/s
  motor_efficiency: 0.80       # ASSUMPTION: small BLDC pump motor
  inverter_efficiency: 0.95    # ASSUMPTION: oil-pump inverter inside the TPIM ([Thesis] 3.2.2)
  switch_spike_w: 350.0        # ASSUMPTION: clutch fill / apply surge
  switch_spike_tau_s: 1.0      # ASSUMPTION: decays within "few seconds" ([Thesis] 4.3)
  switch_spike_duration_s: 3.0 # ASSUMPTION: spike over 3 s after the switch (~440 J electrical per switch)
  max_electrical_w: 1000.0     # ASSUMPTION: pump motor rating

engine:
  displacement_m3: 0.00149          # [Thesis] Table 3.7: 1490 cc
  stroke_m: 0.0866                  # [Thesis] Table 3.7: 74 x 86.6 mm
  compression_ratio: 12.5           # [Thesis] Table 3.7 (informative; enters via e00)
  # WOT torque curve: ASSUMPTION on the shape, through the published rated points
  # 140 N*m @ 4300 rpm and 75 kW @ 5600 rpm ([Thesis] Table 3.7). Below the peak
  # T = 140 (1 - 0.35 ((4300 - n)/3500)^2) (NA volumetric-efficiency shape, BMEP 7.7 bar
  # at 800 rpm, 11.8 bar at the peak); above it T = 140 - 12.108 ((n - 4300)/1300)^2,
  # ending at 75 kW / 5600 rpm = 127.89 N*m with power still rising.
  #                 800 rpm    1000       1250       1500       2000       2500       3000       3500       4000       4300       4600       5000       5300       5600
  wot_speed_radps: [83.775804, 104.719755, 130.899694, 157.079633, 209.439510, 261.799388, 314.159265, 366.519143, 418.879020, 450.294947, 481.710874, 523.598776, 555.014702, 586.430629]
  wot_torque_nm:   [91.0,      96.44,      102.79,     108.64,     118.84,     127.04,     133.24,     137.44,     139.64,     140.0,      139.36,     136.49,     132.84,     127.892]
  idle_speed_radps: 104.719755      # ASSUMPTION: 1000 rpm lowest running speed = low end of the optimal line; [Thesis] cranking ends at 600-700 rpm; same as drive_unit.engine_min_speed_radps
  max_speed_radps: 586.430629       # [Thesis] App. A.2 GM spec sheet: max engine speed 5600 rpm
  inertia_kgm2: 0.13                # ASSUMPTION, = drive_unit.engine_inertia_kgm2 (the vehicle checks they agree; the drive unit's torque balance uses it): 1.5 L I-4 crank train + damper, 0.1-0.2 kg m^2, GM's value ([Thesis] eq. 3.7 J_eff) not printed
  fuel_lhv_j_per_kg: 42600000.0     # ASSUMPTION within [Heywood] App. D range for gasolines (42-44 MJ/kg); E10 pump fuel at the low end
  # Chen-Flynn friction fmep = a + b c_m + c c_m^2 (c_m mean piston speed): ASSUMPTION,
  # ~70 % of [Heywood] eq. 13.15 (1980s SI engines) for a modern low-friction I-4:
  # 0.46 bar @ 800 rpm, 0.75 bar @ 2500 rpm, 1.47 bar @ 5600 rpm (5.5 / 8.9 / 17.4 N*m).
  fmep_a_pa: 35000.0
  fmep_b_pa_per_mps: 4500.0
  fmep_c_pa_per_mps2: 150.0
  pmep0_pa: 60000.0                 # ASSUMPTION: pumping MEP at closed throttle, falling linearly to 0 at WOT; ~0.9 bar throttled, less with late-IVC cam phasing
  # Willans fuel map [G&S] ch. 4: p_me = e p_mf - fmep - pmep, e = e00 + e01 c_m + e02 c_m^2
  # + (e10 + e11 c_m) p_mf. ASSUMPTION: least-squares fit to BSFC targets typical of
  # published maps of this engine class (g/kWh @ rpm/N*m: 234 @ 2500/95, 240 @ 2500/WOT,
  # 268 @ 2500/47, 245 @ 1500/81, 258 @ 1000/WOT, 237 @ 2000/90, 237 @ 3000/110,
  # 241 @ 3500/100, 245 @ 4300/100, 250 @ 4300/WOT, 270 @ 5600/WOT). Result: best BSFC
  # 237 g/kWh near 2900 rpm / 114 N*m (9.6 bar, ~85 % WOT), indicated efficiency ~0.40
  # there (fuel-air-cycle limit of 12.5:1 ~0.47). Idle fuel 0.076 g/s at 1000 rpm.
  e00: 0.3599
  e01_s_per_m: 0.01657
  e02_s2_per_m2: -0.0007866
  e10_per_pa: -1.975e-08            # knock-limited spark at high load, 12.5:1 on regular fuel
  e11_s_per_m_pa: 0.0               # no speed dependence of the high-load loss fitted
  dynamics:                         # mean-value model ([Thesis] eqs. 3.1-3.7, Fig. 3.3) for the transient penalty map
    manifold_volume_m3: 0.002       # ASSUMPTION: plenum + runners ~1.3 x displacement
    manifold_temp_c: 30.0           # ASSUMPTION: warm engine at 25 degC ambient
    ambient_pressure_pa: 101325.0   # sea level, for the map
    ambient_temp_c: 25.0            # for the map
    throttle_cda_max_m2: 0.0012     # ASSUMPTION: 45 mm bore x C_D 0.75
    throttle_time_constant_s: 0.03  # ASSUMPTION: electronic throttle 20-50 ms
    # eta_vol = ev0 + ev1 w + ev3 w^3 + evp p_man ([Thesis] eq. 3.5 form; GM regression not
    # printed). ASSUMPTION: 0.89 @ 1000 rpm WOT, ~1.08 @ 4300-5000 rpm (tuned runners, DI
    # charge cooling) so the fuel map's WOT air is reached at p_man <= 0.96 p_amb.
    vol_eff_0: 0.72
    vol_eff_speed_per_radps: 0.0008
    vol_eff_speed3_per_radps3: -1.055e-09   # = -ev1 / (3 w^2) at 4800 rpm
    vol_eff_pressure_per_pa: 1.0e-06        # less residual gas at higher p_man: +0.1 per bar
    stoich_afr: 14.7                # gasoline, [Heywood]
    ecu_kp: 0.5                     # ASSUMPTION: PI on the torque set-point fed through the feed-forward throttle map
    ecu_ki_per_s: 4.0               # ASSUMPTION
    # Torque reserve after a request change (torque-structured ECU strategy): air path
    # aims at T_req + r |dT| exp(-t / tau), spark retard removes it. ASSUMPTION, the one
    # value chosen against a paper number: with it the 50 -> 60 N*m step at 1000 rpm costs
    # 0.037 g ([Thesis] 4.2 reports 0.054 g); with r = 0 the air-path-only MVEM gives 0.007 g.
    torque_reserve_per_nm: 0.5
    torque_reserve_time_constant_s: 1.0
    # Only the part of a request change faster than this rate builds the reserve: the air
    # path follows a ramp of rate a with a lag of a x tau_man (manifold filling 0.06-0.18 s
    # at 3000-1000 rpm + 0.03 s throttle), so at 20 N*m/s it trails by <= ~4 N*m, which the
    # Volt's motors cover. ASSUMPTION; a step (the thesis's test) keeps its reserve.
    torque_reserve_rate_threshold_nm_per_s: 20.0
    spark_efficiency_min: 0.7       # ASSUMPTION: combustion stability limits retard to ~30 % torque cut
    speed_time_constant_s: 0.3      # ASSUMPTION: drive-unit (MGA) speed control of the engine
    sim_step_s: 0.002
    sim_duration_s: 3.0                 # simulated after each map change (settled by then)
    map_ramp_time_s: 1.0                # ASSUMPTION = the 1 Hz step: a map change is a linear ramp over one step, not a step
    map_d_torque_nm: [0.0, 5.0, 10.0, 20.0, 40.0, 70.0, 100.0]   # |dT| breakpoints, mirrored for decreases
    #                  0 rpm  250          500          1000         2000         3000         4000
    map_d_speed_radps: [0.0, 26.179939, 52.359878, 104.719755, 209.439510, 314.159265, 418.879020]
    #                1000 rpm    1500         2000         3000         4500
    map_speed_radps: [104.719755, 157.079633, 209.439510, 314.159265, 471.238898]   # lower speed of a change: the map's third axis (penalty grows with speed)
    map_min_torque_nm: 10.0
    map_wot_fraction: 0.9
    map_starts_per_axis: 3              # 3 start torques averaged per cell ("average fuel penalty map", [Thesis] Fig. 4.12)

coolant:                            # [Thesis] eq. 3.9; the thesis tunes M, c, h, A to ANL data without printing them
  heat_fraction: 0.25               # ASSUMPTION: alpha, [Heywood] sec. 12.1: 17-26 % of fuel energy to coolant at rated power, more at part load
  coolant_mass_kg: 12.0             # ASSUMPTION: ~6 L DEX-COOL 50/50 (6.4 kg) + water-jacket metal as coolant-equivalent (~25 kg Al x 0.9/3.5)
  specific_heat_j_per_kgk: 3500.0   # 50/50 ethylene glycol/water near 50 degC (3.4-3.6 kJ/kgK)
  convection_w_per_m2k: 12.0        # ASSUMPTION: with area 1 m^2, cool-down time constant M c / hA ~ 58 min
  area_m2: 1.0                      # ASSUMPTION
  thermostat_c: 90.0                # ASSUMPTION: GM thermostats open ~87-92 degC; radiator holds the coolant there

catalyst:                           # [Thesis] eqs. 3.10-3.13, lumped close-coupled TWC
  mass_kg: 1.2                      # ASSUMPTION: ~1 L cordierite monolith + washcoat + shell share
  specific_heat_j_per_kgk: 1000.0   # cordierite 0.8 (25 degC) - 1.1 kJ/kgK (500 degC)
  area_m2: 0.2                      # ASSUMPTION: shell area
  natural_convection_w_per_m2k: 3.0 # ASSUMPTION: overall h through mat/shell/heat shield parked: M c / hA ~ 33 min
  forced_convection_w_per_m2k: 12.0 # ASSUMPTION: added at 20 m/s: ~5 min from 600 to 300 degC in EV driving
  ref_speed_mps: 20.0
  ref_temp_c: 20.0
  speed_exponent: 0.8               # turbulent forced convection, h ~ Re^0.8
  temp_exponent: -0.56              # air properties: rho ~ 1/T, mu ~ T^0.7, k ~ T^0.8 -> h ~ T^-0.56 ([Thesis] eq. 3.13 h = f(T_amb, v))
  exhaust_cp_j_per_kgk: 1100.0      # burnt stoichiometric gas at 400-700 degC
  air_fuel_ratio: 14.7              # exhaust flow = fuel x (1 + AFR)
  upstream_loss_fraction: 0.15      # ASSUMPTION: port/manifold heat, incomplete combustion, oil; exhaust sensible enthalpy then ~30-40 % of fuel energy ([Heywood] 12.1)
  # resulting steady state on the optimal line (5-75 kW, 0-30 m/s, 22 degC): 447-730 degC;
  # light-off at 1200 rpm / 20 N*m with the heating penalty: ~70 s from 22 degC

penalties:                          # [Thesis] Fig. 3.4 flow chart; each term separately, with an ablation flag
  # CALIBRATION (issue 24): the four thermal magnitudes below (catalyst_heating_extra,
  # cold_start_extra_at_ref, cold_start_extra_max, cranking_warm_g) are the physical
  # ASSUMPTIONS 0.20 / 0.15 / 0.35 / 0.25 g times one common scale k = 2.995, fitted by
  # evgym.calibration (benchmarks/volt_thermal_calibration.py) so that on the thesis's
  # test, ANL 61607029 (UDDS CS cold start from SOC 0.17, 29 degC test cell per [Thesis]
  # Table B.7, no climate control: B.7 lists "72F auto" only for the -7 degC tests),
  # with the rule-based supervisor, they cost the share of the run that the thesis's
  # own model gives them: 1 - 367 g / 401 g = 8.48 % ([Thesis] 3.2.1.6). Fitted on
  # 2026-12-24 with the issue-24 physics: 401.9 g with, 367.8 g without them (the 405 g
  # measurement was not a fit target). The shapes (thresholds, linear fall to 55 degC,
  # the cranking trends) are not fitted. Re-run the calibration after a change to the
  # Volt's physics (tests/test_volt.py checks the share).
  catalyst_heating_enabled: true
  cold_start_enabled: true
  cranking_enabled: true
  transient_enabled: true
  catalyst_light_off_c: 300.0       # [Thesis] 3.2.1.6: from vehicle tests and GM
  catalyst_heating_extra: 0.599     # CALIBRATION: 0.20 x k (ASSUMPTION 0.20: spark retard costs 10-30 % of fuel while the engine runs and the TWC is < 300 degC)
  cold_start_threshold_c: 55.0      # [Thesis] 3.2.1.6: coolant 55 degC
  cold_start_extra_at_ref: 0.4493   # CALIBRATION: 0.15 x k (ASSUMPTION 0.15: lambda ~0.9 enrichment + cold-oil friction at 20 degC, lambda 0.8-0.9 typical); linear to 0 at 55 degC
  cold_start_ref_temp_c: 20.0
  cold_start_extra_max: 1.048       # CALIBRATION: 0.35 x k (ASSUMPTION 0.35: cap at very cold coolant, reached below -27 degC)
  cranking_warm_g: 0.7488           # CALIBRATION: 0.25 g x k (ASSUMPTION 0.25 g per start, warm engine, 1200 rpm start; [Thesis] Fig. 4.16 gives trends only)
  cranking_warm_ref_c: 90.0
  cranking_per_k: 0.02              # ASSUMPTION: +2 %/K below 90 degC: 1.8 g at 20 degC, 2.2 g at -7 degC after the calibration (colder: more, Fig. 4.16)
  cranking_min_coolant_c: -40.0
  cranking_ref_speed_radps: 125.663706   # 1200 rpm
  cranking_speed_sensitivity: 0.5   # ASSUMPTION: +50 % fuel per +100 % start speed (higher start speed: more, Fig. 4.16)
  catalyst_heating_speed_radps: 146.608  # ASSUMPTION: 1400 rpm floor while the TWC is below light-off ([Thesis] 3.2.1.8: "engine initially runs at higher speed to heat up TWC")

regen:
  cutoff_speed_mps: 1.389     # generic_ev_energy_model: 5 km/h
  full_speed_mps: 4.722       # generic_ev_energy_model: 17 km/h
  soc_max: 0.89               # ASSUMPTION: no regen at the top of the usable window (0.90)

aux:
  accessory_w: 250.0          # ASSUMPTION: 12 V load of a compact car ([Bolt] measured 200 W on the Bolt; [FASTSim] aux_kw 0.3 for the Volt row)
  hvac_enabled: true
  heater_off_above_c: 18.0    # as [Bolt] Fig. 10
  heater_w_per_c: 170.0       # ASSUMPTION as for the Bolt (Volt heats with a PTC heater in EV, engine coolant in ER)
  heater_max_w: 6000.0        # ASSUMPTION
  ac_on_above_c: 22.0
  ac_w_per_c: 100.0
  ac_max_w: 4000.0
