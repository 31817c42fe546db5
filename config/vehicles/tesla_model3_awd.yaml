# Tesla Model 3 Long Range AWD (2021: a motor per axle), one driver on board. SI
# units, ISO 8855 axes. Published data where there is some (each with its source); the rest
# are estimates of the class (said so, with their arithmetic, as in sedan_rwd_electric.yaml):
# replace them by the car's measured ones (the estimator is only as good as m, Iz and lf).
name: tesla-model3-awd

# Curb mass 1,844 kg (Tesla's published specification of the 2021 Model 3 Long Range
# AWD, 4,065 lb) + 75 kg driver.
mass_kg: 1919.0
# Wheelbase 2,875 mm (Tesla's specification; opendbc's CarSpecs for TESLA_MODEL_3 too).
wheelbase_m: 2.875
# ESTIMATE: 48 % of the weight on the front axle (the front motor; road tests of the dual-
# motor car weigh 48-49 % front): lf = 0.52 * 2.875 = 1.495 m.
cog_to_front_axle_m: 1.495
# ESTIMATE: Iz = DI * m * lf * lr, DI = 0.95: 0.95 * 1919 * 1.495 * 1.38 = 3760.
yaw_inertia_kgm2: 3760.0
# Track 1,580 mm front and rear (Tesla's specification, 62.2 in).
track_front_m: 1.58
track_rear_m: 1.58
# Cd 0.23 (Tesla) x frontal area 2.22 m^2 (ESTIMATE).
drag_area_m2: 0.51
air_density_kgpm3: 1.225
# ESTIMATE: the front wheel (1.2 kg m^2) + half of the front rotor's reflected inertia (0.015
# kg m^2 x 9^2 / 2 = 0.6): 1.8.
wheel_inertia_kgm2: 1.8
# ESTIMATE: the rear wheel's 1.2 kg m^2 + half of the rotor's reflected inertia (0.02 kg m^2
# x 9^2 reduction / 2 = 0.8). Required for a driven rear axle (eq. 4 on wheels 3, 4).
rear_wheel_inertia_kgm2: 2.0
# 235/45 R18 (the standard 18" Aero wheel's tyre): 18 * 25.4 / 2 + 0.45 * 235 = 334 mm
# unloaded, x 0.98: 0.327 m.
rolling_radius_m: 0.327
# ESTIMATE: f_r = 0.009 (low-rolling-resistance EV tyres) x Re.
rolling_resistance_offset_m: 0.0030
# ESTIMATES of the class (double wishbone front, multi-link rear).
roll_centre_height_front_m: 0.07
roll_centre_height_rear_m: 0.11
# ESTIMATE: the battery in the floor, CoG 0.46 m (sedans 0.50-0.58).
cog_height_m: 0.46
# ESTIMATE: h' = 0.46 - (0.07 + 0.04 * 1.495 / 2.875) = 0.369 m; roll gradient 4.5 deg/g:
# m g h' = 6948 Nm/rad, c = 6948 / 0.0785 + 6948 = 95,460 Nm/rad, split 55/45.
roll_stiffness_front_nmprad: 52500.0
roll_stiffness_rear_nmprad: 42960.0
# ESTIMATE: Ixx 620 kg m^2 (the class's 600 x 1919 / 1850); d for a damping ratio of 0.35:
# 2 * 0.35 * sqrt((95,460 - 6948) * 620) = 5186 Nm s/rad.
roll_inertia_kgm2: 620.0
roll_damping_nmsprad: 5186.0
# ESTIMATE: pitch gradient 1.4 deg/g: k = m h / 0.00249 + m g h = 882.7 / 0.00249 + 8657.
pitch_stiffness_nmprad: 363200.0
# 12.0, opendbc's CarSpecs for TESLA_MODEL_3 (opendbc/car/tesla/values.py).
steering_ratio: 12.0
max_steering_wheel_angle_rad: 8.4

# ESTIMATE: friction brakes front 30 Nm/bar, rear 18 Nm/bar per wheel (the class's).
brakes:
  gain_front_nmpbar: 30.0
  gain_rear_nmpbar: 18.0

drive:
  layout: all_wheel_drive
  # axle: DIR_torqueActual (0x108, "Rear Axle Torque") and DIF_torqueActual (0x186, "Front
  # Axle Torque" in Model3CAN.dbc), each drive unit's torque at its axle (+-7500 Nm at 2 Nm),
  # each axle split evenly by its open differential.
  torque_source: axle
  split_left: 0.5
  # ESTIMATE: the front axle's share of the drive force in the degraded mode (no torque
  # signal): 40 %, the class's cruise split.
  front_share: 0.4
  # Not known: no lead is assumed (the simulator sends every message with one latency).
  torque_delay_s: 0.0
