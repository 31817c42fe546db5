# The default vehicle: a mid-size front-wheel-drive passenger car (D segment sedan, in the
# class of the Toyota Camry XV70, VW Passat B8, Mazda6 GJ), one driver on board.
# SI units, ISO 8855 axes. Each value says where it comes from; the derived ones show the
# arithmetic. Replace this file by measured values of your own car: the estimator is only as
# good as m, Iz and lf (the paper, Fig. 6).
name: midsize-fwd-reference

# Curb mass of the class 1450-1600 kg (manufacturers' data sheets) + 75 kg driver
# (the EU "mass in running order" convention), rounded.
mass_kg: 1600.0
# Iz = DI * m * lf * lr with the dynamic index DI ~ 0.9-1.0 of passenger cars
# (Milliken & Milliken, Race Car Vehicle Dynamics, ch. 5): 0.95 * 1600 * 1.08 * 1.70 = 2790.
yaw_inertia_kgm2: 2800.0
# Wheelbase of the class 2.79-2.83 m (Passat B8 2.79 m, Camry XV70 2.83 m).
wheelbase_m: 2.78
# 61 % of the weight on the front axle, typical of transverse-engine FWD sedans (60-63 %):
# lf = 0.39 * 2.78 = 1.084 m.
cog_to_front_axle_m: 1.08
# Track widths of the class (about 1.57-1.60 m).
track_front_m: 1.58
track_rear_m: 1.57
# Cd 0.28 x frontal area 2.35 m^2 (class values 0.26-0.30 and 2.2-2.4 m^2).
drag_area_m2: 0.66
# ISA sea-level air density (ISO 2533, 15 degC, 101.325 kPa).
air_density_kgpm3: 1.225
# One 17" wheel with a 215/55 R17 tyre, about 1.0-1.2 kg m^2 (the torque is taken at the
# hub, so only the wheel's own inertia counts).
wheel_inertia_kgm2: 1.2
# 215/55 R17: unloaded radius 17 * 25.4 / 2 + 0.55 * 215 = 334 mm; the effective rolling
# radius of a radial tyre is about 0.98 of it: 0.327 m. One value, or fl/fr/rl/rr.
rolling_radius_m: 0.327
# e = f_r * Re with the rolling resistance coefficient f_r = 0.010 of passenger tyres on
# asphalt (Gillespie, Fundamentals of Vehicle Dynamics, ch. 4: 0.010-0.015).
rolling_resistance_offset_m: 0.0033
# Roll centres: MacPherson front about 0.05-0.10 m, multi-link rear about 0.10-0.15 m.
roll_centre_height_front_m: 0.08
roll_centre_height_rear_m: 0.12
# CoG height of sedans, 0.50-0.58 m (NHTSA measured inertial parameters).
cog_height_m: 0.55
# h' is derived: roll axis under the CoG 0.08 + (0.12 - 0.08) * 1.08 / 2.78 = 0.0955 m,
# h' = 0.55 - 0.0955 = 0.4545 m. Give cog_above_roll_axis_m to override it.
# Roll stiffness for a roll gradient of 5.5 deg/g (passenger cars 3-7 deg/g, Gillespie ch. 8):
# m g h' / (c_f + c_r - m g h') = 0.096 rad/g with m g h' = 7131 Nm/rad gives
# c_f + c_r = 81,400 Nm/rad, split 62/38 front/rear (front anti-roll bar, for understeer).
roll_stiffness_front_nmprad: 50500.0
roll_stiffness_rear_nmprad: 30900.0
# Roll dynamics (optional; the kalman method's dynamic roll model, Ixx phi'' + d phi' + c phi
# = m h' ay, where the paper's RLS uses the steady-state roll angle): Ixx of the body about
# its roll axis, sedans 450-650 kg m^2; d of the dampers front and rear together for a roll
# damping ratio of 0.35 (passenger cars 0.3-0.5): d = 2 * 0.35 * sqrt((c_f + c_r - m g h')
# Ixx) = 2 * 0.35 * sqrt(74269 * 550) = 4474 Nm s/rad. Without roll_inertia_kgm2 it is
# estimated as m ((s / 4)^2 + h'^2).
roll_inertia_kgm2: 550.0
roll_damping_nmsprad: 4474.0
# Pitch stiffness of the springs front and rear together, for a pitch gradient of 1.6 deg/g
# (passenger cars 1-2 deg/g): theta / f_x = m h / (k - m g h) = 880 / (320,000 - 8,633)
# = 0.00283 rad per m/s^2. The online mass removes the pitch angle's gravity from ax with it
# (about 3 % of m).
pitch_stiffness_nmprad: 320000.0
# Steering-wheel angle / road-wheel angle, typical 14-16 for the class.
steering_ratio: 15.0
# Plausibility limit of the steering-wheel angle (optional; 4 pi rad when absent): full lock
# of the class, about 1.45 turns (steering ratio 15 x a 35 deg inner road-wheel angle =
# 525 deg = 9.2 rad), plus 0.3 rad for the sensor's offset. A reading beyond it counts as a
# missing steering input.
max_steering_wheel_angle_rad: 9.5

# Friction brakes (optional section; without it braking makes Fx1, Fx2 and the planar
# estimates invalid): brake torque of one wheel per bar of the BRAKE_PRESSURE on the bus, the
# master cylinder's, which reaches both axles unchanged (no proportioning valve). Torque =
# pressure x piston area x pad friction x effective radius x 2 pads (a floating caliper):
# front 57 mm piston, 2.55e-3 m^2 = 255 N/bar, x 0.40 x 0.147 m (330 mm disc) x 2 = 30.0;
# rear 48 mm piston, 1.81e-3 m^2 = 181 N/bar, x 0.40 x 0.138 m (300 mm disc) x 2 = 20.0
# (a 60/40 front/rear balance). Measure yours on a brake dynamometer or from the caliper's
# data sheet; the pad friction varies with temperature (0.35-0.45), so does the gain.
brakes:
  gain_front_nmpbar: 30.0
  gain_rear_nmpbar: 20.0

drive:
  layout: front_wheel_drive
  # measured: one torque per front wheel (torque hubs or e-motors), as in the paper.
  # engine: engine torque x total ratio of the engaged gear x split, e.g.
  #   torque_source: engine
  #   engine:
  #     gear_ratios: [13.6, 8.2, 5.6, 4.3, 3.5, 2.9]   # gearbox x final drive, gear 1 first
  #     split_left: 0.5                                 # open differential
  torque_source: measured
  # How much the torque signal leads the others. The reference car's chassis signals reach
  # the bus through a gateway 0.07 s after its torque hubs' (the paper measured the same
  # 70 ms between its hubs and the CAN bus), so the estimator delays the torques by 0.07 s.
  # 0 for signals that all come from the same bus.
  torque_delay_s: 0.07
