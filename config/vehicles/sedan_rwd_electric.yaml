# An electric rear-wheel-drive sedan with one motor on the rear axle (D segment, in the
# class of the Tesla Model 3 RWD, BMW i4 eDrive40, Polestar 2 single motor), one driver on
# board. SI units, ISO 8855 axes. Class values with their arithmetic; replace them by your
# car's measured ones (the estimator is only as good as m, Iz and lf).
name: sedan-rwd-electric

# Curb mass of the class 1760-2100 kg (data sheets; the battery is 450-500 kg) + 75 kg.
mass_kg: 1850.0
# The class's wheelbase, 2.85-2.90 m.
wheelbase_m: 2.875
# 47 % of the weight on the front axle (the motor and battery put the weight back; class
# 46-48 %): lf = 0.53 * 2.875 = 1.524 m.
cog_to_front_axle_m: 1.52
# Iz = DI * m * lf * lr, DI = 0.95: 0.95 * 1850 * 1.52 * 1.355 = 3620.
yaw_inertia_kgm2: 3620.0
track_front_m: 1.58
track_rear_m: 1.59
# Cd 0.23 x frontal area 2.22 m^2.
drag_area_m2: 0.51
air_density_kgpm3: 1.225
# Front wheel (undriven): an 18" wheel with a 235/45 R18 tyre, about 1.2 kg m^2.
wheel_inertia_kgm2: 1.2
# Rear wheel with its share of the driveline: the wheel's 1.2 kg m^2 + half of the rotor's
# reflected inertia (0.02 kg m^2 x 9^2 reduction / 2 = 0.8): 2.0. Required for a driven rear
# axle (eq. 4 on wheels 3, 4): the motor's torque is measured before its rotor.
rear_wheel_inertia_kgm2: 2.0
# 235/45 R18: 18 * 25.4 / 2 + 0.45 * 235 = 334 mm unloaded, x 0.98: 0.327 m.
rolling_radius_m: 0.327
# f_r = 0.009 (low-rolling-resistance EV tyres) x Re.
rolling_resistance_offset_m: 0.0030
roll_centre_height_front_m: 0.07
roll_centre_height_rear_m: 0.11
# The battery in the floor: CoG 0.48 m (sedans 0.50-0.58).
cog_height_m: 0.48
# h' = 0.48 - (0.07 + 0.04 * 1.52 / 2.875) = 0.389 m; roll gradient 4.5 deg/g: m g h' /
# (c - m g h') = 0.0785 rad/g with m g h' = 7057 Nm/rad gives c = 96,950 Nm/rad, split
# 55/45 front/rear.
roll_stiffness_front_nmprad: 53300.0
roll_stiffness_rear_nmprad: 43600.0
# Ixx about the roll axis 600 kg m^2; d for a damping ratio of 0.35:
# 2 * 0.35 * sqrt((96,900 - 7057) * 600) = 5140 Nm s/rad.
roll_inertia_kgm2: 600.0
roll_damping_nmsprad: 5140.0
# Pitch gradient 1.4 deg/g: theta / f_x = m h / (k - m g h) = 0.00249 rad per m/s^2 ->
# k = 888 / 0.00249 + 8709 = 365,300 Nm/rad.
pitch_stiffness_nmprad: 365000.0
steering_ratio: 14.5
max_steering_wheel_angle_rad: 9.2

# Friction brakes: front 30 Nm/bar, rear 18 Nm/bar per wheel (a 62/38 balance).
brakes:
  gain_front_nmpbar: 30.0
  gain_rear_nmpbar: 18.0

drive:
  layout: rear_wheel_drive
  # axle: one torque for the rear axle, the motor's torque at the wheels (the inverter's
  # torque x the 9.0 reduction), split evenly by the open differential.
  torque_source: axle
  split_left: 0.5
  # The motor's torque reaches the bus 0.07 s ahead of the chassis signals, as the
  # reference car's hubs (dbc/tireforce_inputs.dbc's MOTOR_TORQUE).
  torque_delay_s: 0.07
