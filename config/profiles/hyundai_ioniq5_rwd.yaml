# Signal profile of a Hyundai Ioniq 5 (vehicles/hyundai_ioniq5_rwd.yaml), a CAN FD car, on
# opendbc's hyundai_canfd.dbc (MIT; dbc/hyundai_canfd/hyundai_canfd_generated.dbc, its
# import concatenated as opendbc's generator does, with LICENSE and SOURCE.md): the real
# message and signal names, scales and IDs. Paths are relative to this file.
dbc: ../../dbc/hyundai_canfd/hyundai_canfd_generated.dbc
# strict mode rejects overlapping signals in SCC_CONTROL, a message not used here
dbc_strict: false
# Every input is on the E-CAN (opendbc's CanBus.ECAN: bus 0, or 1 on the cars with the
# HDA II harness, whose A-CAN is then bus 0: give their channel here).
log_channel: can0

# Frame checks, Hyundai/Kia's CAN FD convention (opendbc/car/hyundai/hyundaicanfd.py,
# hkg_can_fd_checksum, applied by opendbc to every signal named CHECKSUM): CRC-16/XMODEM
# (poly 0x1021, init 0, not reflected) over the data bytes from byte 2 on, then the ID's low
# and high byte, XORed with a constant of the frame's length (16 bytes 0x041D, 24 bytes
# 0x819D, 32 bytes 0x9F5B), in bytes 0-1 (little-endian); an 8-bit counter in byte 2.
# IMU_01_10ms has the same layout (IMU_Crc1Val, IMU_AlvCnt1Val); opendbc checks only
# signals named CHECKSUM, so its CRC being the same is an assumption (the platform's E2E
# layout; not verified on a log).
messages:
  IMU_01_10ms:
    counter: IMU_AlvCnt1Val
    checksum: {signal: IMU_Crc1Val, crc: {width: 16, poly: 0x1021, xor_out: 0x9F5B},
               frame_id: after, frame_id_bytes: 2, frame_id_order: little}
  WHEEL_SPEEDS:
    counter: COUNTER
    checksum: {signal: CHECKSUM, crc: {width: 16, poly: 0x1021, xor_out: 0x819D},
               frame_id: after, frame_id_bytes: 2, frame_id_order: little}
  STEERING_SENSORS:
    counter: COUNTER
    checksum: {signal: CHECKSUM, crc: {width: 16, poly: 0x1021, xor_out: 0x041D},
               frame_id: after, frame_id_bytes: 2, frame_id_order: little}
  TCS:
    counter: COUNTER
    checksum: {signal: CHECKSUM, crc: {width: 16, poly: 0x1021, xor_out: 0x819D},
               frame_id: after, frame_id_bytes: 2, frame_id_order: little}

# Axes: the inertial signals are taken as ISO 8855 (sign 1: the DBC does not say; not
# verified on a log); STEERING_ANGLE is positive left (opendbc uses it as openpilot's
# steeringAngleDeg, positive left). Timeouts: 5 periods of 10 ms (the messages' names say
# 10 ms where they say; the DBC has no GenMsgCycleTime).
inputs:
  yaw_rate_radps: {signal: IMU_01_10ms.IMU_YawRtVal, unit: deg/s, sign: 1, timeout_s: 0.05}
  ax_mps2: {signal: IMU_01_10ms.IMU_LongAccelVal, unit: g, sign: 1, timeout_s: 0.05,
            stuck_s: 0.2}
  ay_mps2: {signal: IMU_01_10ms.IMU_LatAccelVal, unit: g, sign: 1, timeout_s: 0.05,
            stuck_s: 0.2}
  # Signed 16 bits at 0.1 deg, but [0|255] in the DBC, which would drop every right turn:
  # the steering wheel's own range.
  steering_wheel_angle_rad: {signal: STEERING_SENSORS.STEERING_ANGLE, unit: deg, sign: 1,
                             timeout_s: 0.05, range: [-900, 900]}
  # 14 bits at 0.03125 km/h ("km^h" in the DBC, range [0|0]: none); no conversion radius
  # is published: the vehicle file's rolling radius.
  wheel_speed_fl_radps: {signal: WHEEL_SPEEDS.WHL_SpdFLVal, unit: km/h, sign: 1,
                         timeout_s: 0.05}
  wheel_speed_fr_radps: {signal: WHEEL_SPEEDS.WHL_SpdFRVal, unit: km/h, sign: 1,
                         timeout_s: 0.05}
  wheel_speed_rl_radps: {signal: WHEEL_SPEEDS.WHL_SpdRLVal, unit: km/h, sign: 1,
                         timeout_s: 0.05}
  wheel_speed_rr_radps: {signal: WHEEL_SPEEDS.WHL_SpdRRVal, unit: km/h, sign: 1,
                         timeout_s: 0.05}
  # opendbc's brakePressed on the CAN FD cars (carstate.py: TCS.DriverBraking == 1).
  brake_active: {signal: TCS.DriverBraking, unit: bool, sign: 1, timeout_s: 0.05}
