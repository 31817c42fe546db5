# Hyundai Ioniq 5 Long Range RWD (2022-24, one rear motor), one driver on board. SI units,
# ISO 8855 axes. Published data where there is some (each with its source); the rest are
# estimates of the class (said so, with their arithmetic, as in sedan_rwd_electric.yaml):
# replace them by the car's measured ones (the estimator is only as good as m, Iz and lf).
name: hyundai-ioniq5-rwd

# 1,948 kg, opendbc's CarSpecs for HYUNDAI_IONIQ_5 (opendbc/car/hyundai/values.py; the
# curb weight of the Long Range cars, 1,830-2,020 kg by version) + 75 kg driver.
mass_kg: 2023.0
# Wheelbase 3,000 mm (Hyundai's specification; opendbc's CarSpecs say 2.97 m).
wheelbase_m: 3.0
# ESTIMATE: 48 % of the weight on the front axle (the rear motor and the floor battery):
# lf = 0.52 * 3.0 = 1.56 m.
cog_to_front_axle_m: 1.56
# ESTIMATE: Iz = DI * m * lf * lr, DI = 0.95: 0.95 * 2023 * 1.56 * 1.44 = 4320.
yaw_inertia_kgm2: 4320.0
# APPROXIMATE: track 1.63 m front, 1.64 m rear (Hyundai's published tracks are 1.62-1.64 m
# by wheel size).
track_front_m: 1.63
track_rear_m: 1.64
# Cd 0.288 (Hyundai) x frontal area 2.6 m^2 (ESTIMATE of a crossover of its size).
drag_area_m2: 0.75
air_density_kgpm3: 1.225
# ESTIMATE: a 19" wheel with its 235/55 R19 tyre, about 1.4 kg m^2.
wheel_inertia_kgm2: 1.4
# ESTIMATE: the rear wheel's 1.4 kg m^2 + half of the rotor's reflected inertia (0.02 kg m^2
# x 10.65^2 reduction / 2 = 1.1). Required for a driven rear axle (eq. 4 on wheels 3, 4).
rear_wheel_inertia_kgm2: 2.5
# 235/55 R19: 19 * 25.4 / 2 + 0.55 * 235 = 371 mm unloaded, x 0.98: 0.363 m.
rolling_radius_m: 0.363
# ESTIMATE: f_r = 0.009 x Re.
rolling_resistance_offset_m: 0.0033
# ESTIMATES of the class (MacPherson front, multi-link rear).
roll_centre_height_front_m: 0.07
roll_centre_height_rear_m: 0.11
# ESTIMATE: a crossover with the battery in the floor, CoG 0.52 m.
cog_height_m: 0.52
# ESTIMATE: h' = 0.52 - (0.07 + 0.04 * 1.56 / 3.0) = 0.429 m; roll gradient 5.0 deg/g:
# m g h' = 8515 Nm/rad, c = 8515 / 0.0873 + 8515 = 106,090 Nm/rad, split 55/45.
roll_stiffness_front_nmprad: 58350.0
roll_stiffness_rear_nmprad: 47740.0
# ESTIMATE: Ixx 700 kg m^2; d for a damping ratio of 0.35:
# 2 * 0.35 * sqrt((106,090 - 8515) * 700) = 5785 Nm s/rad.
roll_inertia_kgm2: 700.0
roll_damping_nmsprad: 5785.0
# ESTIMATE: pitch gradient 1.4 deg/g: k = m h / 0.00249 + m g h = 1052 / 0.00249 + 10316.
pitch_stiffness_nmprad: 432800.0
# 14.26, opendbc's CarSpecs for HYUNDAI_IONIQ_5.
steering_ratio: 14.26
max_steering_wheel_angle_rad: 8.4

# ESTIMATE: friction brakes front 32 Nm/bar, rear 20 Nm/bar per wheel.
brakes:
  gain_front_nmpbar: 32.0
  gain_rear_nmpbar: 20.0

drive:
  layout: rear_wheel_drive
  # opendbc's hyundai_canfd.dbc has no motor torque: the estimator runs in its degraded mode
  # (FyF, FyR with the drive force assumed on this rear axle; Fx invalid). axle would be the
  # source of a profile that finds the motor's torque on the bus.
  torque_source: axle
  split_left: 0.5
  torque_delay_s: 0.0
