# 2017 Toyota RAV4 (XA40), front-wheel drive, one driver: APPROXIMATE values for replaying
# the real log in tests/data/toyota_rav4. Dimensions from the manufacturer's published
# specifications of the model; the rest are class estimates (marked), not measurements of
# the recorded car. Replace them with measured values before trusting FyR (paper Fig. 6).
name: toyota-rav4-2017-approximate

# Curb mass 1565-1660 kg by trim + 75 kg driver.
mass_kg: 1650.0
# Iz = DI m lf lr, DI 0.95 (class estimate): 0.95 * 1650 * 1.09 * 1.57 = 2680.
yaw_inertia_kgm2: 2700.0
# Wheelbase 2660 mm.
wheelbase_m: 2.66
# About 59 % of the weight on the front axle (class estimate for FWD SUVs): lf = 0.41 L.
cog_to_front_axle_m: 1.09
# Track widths about 1.57 m.
track_front_m: 1.57
track_rear_m: 1.57
# Cd 0.33 x frontal area 2.6 m^2 (class estimate).
drag_area_m2: 0.86
# ISA sea-level air density (ISO 2533).
air_density_kgpm3: 1.225
# One 17" wheel with a 225/65 R17 tyre (class estimate).
wheel_inertia_kgm2: 1.3
# 225/65 R17: 17 * 25.4 / 2 + 0.65 * 225 = 362 mm unloaded, x 0.98 effective = 0.355 m.
rolling_radius_m: 0.355
# e = f_r Re with f_r = 0.011.
rolling_resistance_offset_m: 0.0039
# Roll centres (class estimates: MacPherson front, double-wishbone rear).
roll_centre_height_front_m: 0.10
roll_centre_height_rear_m: 0.15
# CoG height of compact SUVs, about 0.63-0.68 m (class estimate).
cog_height_m: 0.65
# Roll stiffness for 5.5 deg/g with h' = 0.65 - 0.1205 = 0.5295 m (m g h' = 8568 Nm/rad):
# c_f + c_r = 97,800 Nm/rad, split 62/38.
roll_stiffness_front_nmprad: 60600.0
roll_stiffness_rear_nmprad: 37200.0
# Steering-wheel angle / road-wheel angle (class estimate, 14-16).
steering_ratio: 14.5

drive:
  layout: front_wheel_drive
  # The car's bus has no wheel or engine torque: the profile maps none, and the estimator
  # runs in its degraded mode. 'measured' is what a torque signal would be, if mapped.
  torque_source: measured
  torque_delay_s: 0.0
