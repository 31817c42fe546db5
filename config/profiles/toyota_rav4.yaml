# Signal profile of a 2017 Toyota RAV4 (opendbc's toyota_new_mc_pt, in tests/data/toyota_rav4
# with its SOURCES.md). This car has no wheel or engine torque on the bus: the estimator runs
# in its degraded mode (FyF, FyR with an assumed drive force; Fx1, Fx2, FxR invalid).
dbc: ../../tests/data/toyota_rav4/toyota_new_mc_pt_generated.dbc
# strict mode rejects overlapping signals in one unrelated HUD message (see SOURCES.md)
dbc_strict: false
# can0 is the powertrain bus of the recording; can1 (radar) reuses ID 0x224 for another message
log_channel: can0

# Frame checks: the DBC declares no checksum in KINEMATICS, STEER_ANGLE_SENSOR, WHEEL_SPEEDS
# or BRAKE_MODULE, but KINEMATICS and STEER_ANGLE_SENSOR carry Toyota's in their last byte on
# the car (every one of the recording's 4974 frames of each; WHEEL_SPEEDS and BRAKE_MODULE
# do not): `byte: 7` checks it without a DBC signal. It is what tells another car's frames
# on these IDs from the RAV4's (tests/test_replay.py::test_a_wrong_car_whose_ids_collide_...).
messages:
  KINEMATICS: {checksum: {byte: 7, algorithm: toyota}}
  STEER_ANGLE_SENSOR: {checksum: {byte: 7, algorithm: toyota}}

# Axes, found on the real log (tests/test_replay.py::test_rav4_axes_in_the_profile_are_the_ones_the_log_shows
# checks them on the log, decoded by cantools): the KINEMATICS frame is
# ISO 8855 turned 180 deg about z, so ACCEL_X and ACCEL_Y change sign and YAW_RATE does not
# (0.5 s minus 5 s moving averages: ay = -0.99 v r, correlation -0.84; ACCEL_X opposes dv/dt, -0.63);
# STEER_ANGLE is positive left (it follows the yaw rate, 0.83). KINEMATICS' DBC ranges [0|65535] are raw, not physical: explicit ranges.
# Timeouts: the 83 Hz messages' longest gap in the recording is 29 ms; 5 periods = 60 ms.
# stuck_s: ax and ay change every few frames (at most 6 equal in a row while moving in the
# recorded drive); not the yaw rate (13 distinct values in 60 s, 98 equal frames in a row)
# nor the steering angle (781): constant for seconds on a straight road.
inputs:
  yaw_rate_radps: {signal: KINEMATICS.YAW_RATE, unit: deg/s, sign: 1, timeout_s: 0.06,
                   range: [-125, 124.8]}
  ax_mps2: {signal: KINEMATICS.ACCEL_X, unit: m/s^2, sign: -1, timeout_s: 0.06, stuck_s: 0.5,
            range: [-18.375, 18.34]}
  ay_mps2: {signal: KINEMATICS.ACCEL_Y, unit: m/s^2, sign: -1, timeout_s: 0.06, stuck_s: 0.5,
            range: [-18.375, 18.34]}
  steering_wheel_angle_rad: {signal: STEER_ANGLE_SENSOR.STEER_ANGLE, unit: deg, sign: 1,
                             timeout_s: 0.06}
  # The wheel speed signals have an offset of -67.67 km/h in the DBC; values below 0 are
  # not physical for this forward drive.
  wheel_speed_fl_radps: {signal: WHEEL_SPEEDS.WHEEL_SPEED_FL, unit: km/h, sign: 1,
                         timeout_s: 0.06, fault: WHEEL_SPEEDS.WHEEL_SPEED_FL_FAULT,
                         range: [0, 260]}
  wheel_speed_fr_radps: {signal: WHEEL_SPEEDS.WHEEL_SPEED_FR, unit: km/h, sign: 1,
                         timeout_s: 0.06, fault: WHEEL_SPEEDS.WHEEL_SPEED_FR_FAULT,
                         range: [0, 260]}
  wheel_speed_rl_radps: {signal: WHEEL_SPEEDS.WHEEL_SPEED_RL, unit: km/h, sign: 1,
                         timeout_s: 0.06, fault: WHEEL_SPEEDS.WHEEL_SPEED_RL_FAULT,
                         range: [0, 260]}
  wheel_speed_rr_radps: {signal: WHEEL_SPEEDS.WHEEL_SPEED_RR, unit: km/h, sign: 1,
                         timeout_s: 0.06, fault: WHEEL_SPEEDS.WHEEL_SPEED_RR_FAULT,
                         range: [0, 260]}
  # BRAKE_MODULE comes at ~41 Hz: timeout 5 periods.
  brake_active: {signal: BRAKE_MODULE.BRAKE_PRESSED, unit: bool, sign: 1, timeout_s: 0.12}
