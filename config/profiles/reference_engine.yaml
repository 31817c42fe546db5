# Signal profile of the tireforce reference vehicle (dbc/tireforce_inputs.dbc) with the
# engine's torque estimate and gear (ENGINE) as the torque source, for a vehicle file with
# torque_source: engine (config/vehicles/midsize_fwd_engine.yaml).
# Paths are relative to this file. Units are the DBC signals' units; sign is the DBC's
# axis convention against ISO 8855 (x forward, y left, z up, yaw counter-clockwise).
dbc: ../../dbc/tireforce_inputs.dbc
dbc_strict: true

messages:
  IMU_DATA: {counter: COUNTER, checksum: {signal: CHECKSUM, algorithm: crc8_sae_j1850}}
  STEERING: {counter: COUNTER, checksum: {signal: CHECKSUM, algorithm: crc8_sae_j1850}}
  ENGINE: {counter: COUNTER, checksum: {signal: CHECKSUM, algorithm: crc8_sae_j1850}}
  BRAKE: {counter: COUNTER, checksum: {signal: CHECKSUM, algorithm: crc8_sae_j1850}}

# Timeouts: 5 periods of the 100 Hz messages.
# stuck_s: as in reference.yaml.
# radius_m: the ABS sends omega x its own fixed conversion radius (0.327 m, the
# reference tyre's nominal Re), not the tyre's current effective radius; omega = v / 0.327.
inputs:
  yaw_rate_radps: {signal: IMU_DATA.YAW_RATE, unit: deg/s, sign: 1, timeout_s: 0.05, stuck_s: 0.2,
                   fault: IMU_DATA.IMU_FAULT}
  ax_mps2: {signal: IMU_DATA.ACCEL_X, unit: m/s^2, sign: 1, timeout_s: 0.05, stuck_s: 0.2,
            fault: IMU_DATA.IMU_FAULT}
  ay_mps2: {signal: IMU_DATA.ACCEL_Y, unit: m/s^2, sign: 1, timeout_s: 0.05, stuck_s: 0.2,
            fault: IMU_DATA.IMU_FAULT}
  steering_wheel_angle_rad: {signal: STEERING.STEER_ANGLE, unit: deg, sign: 1, timeout_s: 0.05,
                             fault: STEERING.STEER_FAULT}
  wheel_speed_fl_radps: {signal: WHEEL_SPEEDS.WHEEL_SPEED_FL, unit: km/h, sign: 1, timeout_s: 0.05,
                         radius_m: 0.327}
  wheel_speed_fr_radps: {signal: WHEEL_SPEEDS.WHEEL_SPEED_FR, unit: km/h, sign: 1, timeout_s: 0.05,
                         radius_m: 0.327}
  wheel_speed_rl_radps: {signal: WHEEL_SPEEDS.WHEEL_SPEED_RL, unit: km/h, sign: 1, timeout_s: 0.05,
                         radius_m: 0.327}
  wheel_speed_rr_radps: {signal: WHEEL_SPEEDS.WHEEL_SPEED_RR, unit: km/h, sign: 1, timeout_s: 0.05,
                         radius_m: 0.327}
  engine_torque_nm: {signal: ENGINE.ENGINE_TORQUE, unit: Nm, sign: 1, timeout_s: 0.05,
                     valid: ENGINE.ENGINE_TORQUE_VALID}
  gear: {signal: ENGINE.GEAR, unit: "", sign: 1, timeout_s: 0.05,
         valid: ENGINE.ENGINE_TORQUE_VALID}
  brake_active: {signal: BRAKE.BRAKE_ACTIVE, unit: bool, sign: 1, timeout_s: 0.05,
                 fault: BRAKE.BRAKE_FAULT}
  # Optional inputs, as in profiles/reference.yaml.
  brake_pressure_bar: {signal: BRAKE.BRAKE_PRESSURE, unit: bar, sign: 1, timeout_s: 0.05,
                       fault: BRAKE.BRAKE_FAULT}
  gnss_speed_mps: {signal: GNSS_SPEED.SPEED, unit: km/h, sign: 1, timeout_s: 0.5,
                   valid: GNSS_SPEED.FIX_VALID}
