# Signal profile of the tireforce reference vehicle (dbc/tireforce_inputs.dbc), its inputs
# spread over two buses: the chassis bus (IMU, steering, wheel speeds, brakes) on can0 and
# the vehicle bus (drive torque, GNSS) on can1. The same car as reference.yaml otherwise.
# Paths are relative to this file. Units are the DBC signals' units; sign is the DBC's
# axis convention against ISO 8855 (x forward, y left, z up, yaw counter-clockwise).
dbc: ../../dbc/tireforce_inputs.dbc
dbc_strict: true
buses: {chassis: can0, vehicle: can1}   # each bus's channel in a log

messages:
  IMU_DATA: {bus: chassis, counter: COUNTER,
             checksum: {signal: CHECKSUM, algorithm: crc8_sae_j1850}}
  STEERING: {bus: chassis, counter: COUNTER,
             checksum: {signal: CHECKSUM, algorithm: crc8_sae_j1850}}
  WHEEL_SPEEDS: {bus: chassis}
  BRAKE: {bus: chassis, counter: COUNTER,
          checksum: {signal: CHECKSUM, algorithm: crc8_sae_j1850}}
  DRIVE_TORQUE: {bus: vehicle, counter: COUNTER,
                 checksum: {signal: CHECKSUM, algorithm: crc8_sae_j1850}}
  GNSS_SPEED: {bus: vehicle}

# Timeouts: 5 periods of the 100 Hz messages.
# stuck_s: the IMU's noise moves each of its signals every frame or two (at most 2 equal
# values in a row over the simulated scenarios): 20 equal frames are a frozen sensor.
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
  torque_fl_nm: {signal: DRIVE_TORQUE.TORQUE_FL, unit: Nm, sign: 1, timeout_s: 0.05,
                 valid: DRIVE_TORQUE.TORQUE_VALID}
  torque_fr_nm: {signal: DRIVE_TORQUE.TORQUE_FR, unit: Nm, sign: 1, timeout_s: 0.05,
                 valid: DRIVE_TORQUE.TORQUE_VALID}
  brake_active: {signal: BRAKE.BRAKE_ACTIVE, unit: bool, sign: 1, timeout_s: 0.05,
                 fault: BRAKE.BRAKE_FAULT}
  # Optional inputs: the brake pressure (braking torque = pressure x the vehicle file's brake
  # gains, eq. 4) and the GNSS speed (the rolling radii), 10 Hz, valid with a fix.
  brake_pressure_bar: {signal: BRAKE.BRAKE_PRESSURE, unit: bar, sign: 1, timeout_s: 0.05,
                       fault: BRAKE.BRAKE_FAULT}
  gnss_speed_mps: {signal: GNSS_SPEED.SPEED, unit: km/h, sign: 1, timeout_s: 0.5,
                   valid: GNSS_SPEED.FIX_VALID}
