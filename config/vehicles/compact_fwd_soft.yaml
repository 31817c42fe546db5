# A soft front-wheel-drive compact car (C segment hatchback, in the class of the VW Golf IV/V,
# Ford Focus I/II, Opel Astra H on their base suspensions), one driver on board: the soft
# variant of the reference car for validation (docs/explanation/simulator.md), of the kind the
# independent multi-body check of issue 12 used (about 1,230 kg, roll gradient about 9 deg/g).
# SI units, ISO 8855 axes. Each value says where it comes from; the derived ones show the
# arithmetic. Same DBC and signal profile as the reference car (config/compact_soft.yaml).
name: compact-fwd-soft

# Curb mass of the class 1,130-1,200 kg (manufacturers' data sheets, 1.4-1.6 l petrol) + 75 kg
# driver (the EU "mass in running order" convention): 1,155 + 75 = 1,230 kg.
mass_kg: 1230.0
# Iz = DI * m * lf * lr with the dynamic index DI ~ 0.9-1.0 of passenger cars
# (Milliken & Milliken, Race Car Vehicle Dynamics, ch. 5): 0.95 * 1230 * 1.01 * 1.59 = 1876.
yaw_inertia_kgm2: 1880.0
# Wheelbase of the class 2.58-2.64 m (Golf IV 2.51, Golf V 2.58, Focus II 2.64).
wheelbase_m: 2.60
# 61 % of the weight on the front axle, typical of transverse-engine FWD compacts (60-63 %):
# lf = 0.39 * 2.60 = 1.014 m.
cog_to_front_axle_m: 1.01
# Track widths of the class (about 1.50-1.55 m).
track_front_m: 1.54
track_rear_m: 1.52
# Cd 0.31 x frontal area 2.15 m^2 (class values 0.30-0.33 and 2.1-2.2 m^2) = 0.667.
drag_area_m2: 0.67
# ISA sea-level air density (ISO 2533, 15 degC, 101.325 kPa).
air_density_kgpm3: 1.225
# One 15" steel wheel with a 205/60 R15 tyre, about 0.8-1.0 kg m^2 (the torque is taken at
# the hub, so only the wheel's own inertia counts).
wheel_inertia_kgm2: 0.9
# 205/60 R15: unloaded radius 15 * 25.4 / 2 + 0.60 * 205 = 313.5 mm (the MF example tyre's
# UNLOADED_RADIUS 0.3135 m, src/tireforce/sim/tire_sets.py); the effective rolling radius of a
# radial tyre is about 0.98 of it: 0.307 m.
rolling_radius_m: 0.307
# e = f_r * Re with the rolling resistance coefficient f_r = 0.010 of passenger tyres on
# asphalt (Gillespie, Fundamentals of Vehicle Dynamics, ch. 4: 0.010-0.015): 0.00307.
rolling_resistance_offset_m: 0.0031
# Roll centres: MacPherson front about 0.05-0.10 m, twist-beam rear about 0.10-0.20 m.
roll_centre_height_front_m: 0.06
roll_centre_height_rear_m: 0.12
# CoG height of compact hatchbacks, 0.50-0.56 m (NHTSA measured inertial parameters).
cog_height_m: 0.53
# h' is derived: roll axis under the CoG 0.06 + (0.12 - 0.06) * 1.01 / 2.60 = 0.0833 m,
# h' = 0.53 - 0.0833 = 0.4467 m.
# Roll stiffness for a roll gradient of 9.0 deg/g (soft: passenger cars 3-7 deg/g, Gillespie
# ch. 8; a soft compact on comfort springs and a thin anti-roll bar 8-10): m g h' / (c_f + c_r
# - m g h') = 0.1571 rad/g with m g h' = 1230 * 9.80665 * 0.4467 = 5388 Nm/rad gives c_f + c_r
# = 5388 / 0.1571 + 5388 = 39,690 Nm/rad, split 65/35 front/rear (front anti-roll bar, a
# twist beam without one): 25,800 + 13,900 = 39,700 Nm/rad (9.0 deg/g).
roll_stiffness_front_nmprad: 25800.0
roll_stiffness_rear_nmprad: 13900.0
# Roll dynamics (the simulator's body roll; the kalman method's dynamic roll model): Ixx of
# the body about its roll axis, m ((s / 4)^2 + h'^2) = 1230 * (0.3825^2 + 0.4467^2) = 425 kg
# m^2 (config.py's estimate; compacts 350-450), 420; d of the dampers front and rear together
# for a roll damping ratio of 0.30 (soft comfort dampers; passenger cars 0.3-0.5): d = 2 *
# 0.30 * sqrt((c_f + c_r - m g h') Ixx) = 0.6 * sqrt(34312 * 420) = 2278 Nm s/rad. The roll
# mode is at sqrt(34312 / 420) = 9.04 rad/s (1.44 Hz; the reference car 1.85 Hz): the body's
# roll lags ay and overshoots it (a step: 37 % overshoot).
roll_inertia_kgm2: 420.0
roll_damping_nmsprad: 2278.0
# Pitch stiffness of the springs front and rear together, for a pitch gradient of 2.0 deg/g
# (soft; passenger cars 1-2 deg/g): theta / f_x = m h / (k - m g h) = 0.0349 / 9.80665 rad per
# m/s^2 gives k = 1230 * 0.53 / 0.003559 + 1230 * 9.80665 * 0.53 = 183,170 + 6,393 = 189,560.
pitch_stiffness_nmprad: 189500.0
# Steering-wheel angle / road-wheel angle, typical 14-16 for the class.
steering_ratio: 15.0
# Plausibility limit of the steering-wheel angle: full lock of the class, about 1.45 turns
# (steering ratio 15 x a 35 deg inner road-wheel angle = 525 deg = 9.2 rad), plus 0.3 rad for
# the sensor's offset.
max_steering_wheel_angle_rad: 9.5

# Friction brakes: brake torque of one wheel per bar of the master cylinder's pressure =
# piston area x pad friction x effective radius x 2 pads (a floating caliper): front 54 mm
# piston, 2.29e-3 m^2 = 229 N/bar, x 0.40 x 0.124 m (280 mm disc) x 2 = 22.7; rear 38 mm
# piston, 1.13e-3 m^2 = 113 N/bar, x 0.40 x 0.115 m (253 mm disc) x 2 = 10.4 (a 69/31
# front/rear balance, the class's).
brakes:
  gain_front_nmpbar: 22.7
  gain_rear_nmpbar: 10.4

drive:
  layout: front_wheel_drive
  # measured: one torque per front wheel, as the reference car (the same DBC and profile).
  torque_source: measured
  # The same gateway as the reference car: the chassis signals reach the bus 0.07 s after the
  # torque hubs' (the simulator's CHASSIS_LATENCY_S), so the estimator delays the torques.
  torque_delay_s: 0.07
