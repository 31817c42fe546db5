# Signal profile of a Tesla Model 3 Long Range AWD (vehicles/tesla_model3_awd.yaml) on Josh Wardell's
# Model3CAN.dbc (MIT; dbc/tesla_model3/ with its LICENSE and SOURCE.md): the real message
# and signal names, scales and IDs of that DBC. Paths are relative to this file.
dbc: ../../dbc/tesla_model3/Model3CAN.dbc
# strict mode rejects a signal that does not fit in ID5D5RearDItemps, a message not used here
dbc_strict: false
# The car's diagnostic connector carries two buses (Model3CAN.dbc's nodes VehicleBus and
# ChassisBus): the drive units and the steering-angle sensor on the vehicle bus, the
# restraint module's inertial sensor and the ESP's wheel speeds on the chassis bus (the
# channels as a two-channel logger records them, vehicle first).
buses: {vehicle: can0, chassis: can1}

# Frame checks, Tesla's convention (opendbc/car/tesla/teslacan.py, tesla_checksum, which
# opendbc applies to every signal ending in "Checksum"): ID low byte + ID high byte + every
# data byte but the checksum's, modulo 256 -- a byte sum with the ID before the data -- and
# a 4-bit rolling counter. ID129SteeringAngle has none in this DBC: its bytes 0-1 (opendbc's
# SCCM_steeringAngleCrc and SCCM_steeringAngleCounter at the same ID 0x129) are a CRC whose
# algorithm no public source gives (opendbc does not check it), so the message is taken on
# its length and range only.
messages:
  ID101RCM_inertial1:
    bus: chassis
    counter: RCM_inertial1Counter
    checksum: {signal: RCM_inertial1Checksum, sum: {width: 8}, frame_id: before}
  ID111RCM_inertial2:
    bus: chassis
    counter: RCM_inertial2Counter
    checksum: {signal: RCM_inertial2Checksum, sum: {width: 8}, frame_id: before}
  ID175WheelSpeed:
    bus: chassis
    counter: ESP_wheelSpeedsCounter
    checksum: {signal: ESP_wheelSpeedsChecksum, sum: {width: 8}, frame_id: before}
  ID129SteeringAngle: {bus: vehicle}
  ID108DIR_torque:
    bus: vehicle
    counter: DIR_torqueCounter
    checksum: {signal: DIR_torqueChecksum, sum: {width: 8}, frame_id: before}
  ID186DIF_torque:
    bus: vehicle
    counter: DIF_torqueCounter
    checksum: {signal: DIF_torqueChecksum, sum: {width: 8}, frame_id: before}
  ID118DriveSystemStatus:
    bus: vehicle
    counter: DI_systemStatusCounter
    checksum: {signal: DI_systemStatusChecksum, sum: {width: 8}, frame_id: before}

# Axes: the DBC does not say. The inertial signals are taken as ISO 8855 (sign 1: not
# verified on a log of this car); the steering angle is positive to the right (opendbc
# negates Tesla's steering angles and rates: opendbc/car/tesla/carstate.py), sign -1.
# "Not available" codes are the DBC's VAL_ "SNA" entries; the QF signals' valid codes its
# VAL_ tables (RCM_*QF 1 NOT_FAULTED). Timeouts: 5 periods of 10 ms (the DBC's
# GenMsgCycleTime of 0x108, 0x118 and 0x129; the RCM's, ESP's and 0x186's are not given).
inputs:
  yaw_rate_radps: {signal: ID101RCM_inertial1.RCM_yawRate, unit: rad/s, sign: 1,
                   timeout_s: 0.05, valid: RCM_yawRateQF, invalid_values: [-32768]}
  ax_mps2: {signal: ID111RCM_inertial2.RCM_longitudinalAccel, unit: m/s^2, sign: 1,
            timeout_s: 0.05, stuck_s: 0.2, valid: RCM_longitudinalAccelQF,
            invalid_values: [-32768]}
  ay_mps2: {signal: ID111RCM_inertial2.RCM_lateralAccel, unit: m/s^2, sign: 1,
            timeout_s: 0.05, stuck_s: 0.2, valid: RCM_lateralAccelQF,
            invalid_values: [-32768]}
  # SteeringAngle129: 14 bits at 0.1 deg, offset -819.2 deg
  steering_wheel_angle_rad: {signal: ID129SteeringAngle.SteeringAngle129, unit: deg,
                             sign: -1, timeout_s: 0.05}
  # 13 bits at 0.04 km/h; 8191 (327.64 km/h, the top of the DBC's range) is SNA. No
  # conversion radius is published: the vehicle file's rolling radius.
  wheel_speed_fl_radps: {signal: ID175WheelSpeed.WheelSpeedFL175, unit: km/h, sign: 1,
                         timeout_s: 0.05, invalid_values: [8191]}
  wheel_speed_fr_radps: {signal: ID175WheelSpeed.WheelSpeedFR175, unit: km/h, sign: 1,
                         timeout_s: 0.05, invalid_values: [8191]}
  wheel_speed_rl_radps: {signal: ID175WheelSpeed.WheelSpeedRL175, unit: km/h, sign: 1,
                         timeout_s: 0.05, invalid_values: [8191]}
  wheel_speed_rr_radps: {signal: ID175WheelSpeed.WheelSpeedRR175, unit: km/h, sign: 1,
                         timeout_s: 0.05, invalid_values: [8191]}
  # The rear drive unit's torque at the axle, 2 Nm; -4096 (raw) is SNA.
  axle_torque_rear_nm: {signal: ID108DIR_torque.DIR_torqueActual, unit: Nm, sign: 1,
                        timeout_s: 0.05, invalid_values: [-4096]}
  # The front drive unit's, the same layout at 0x186.
  axle_torque_front_nm: {signal: ID186DIF_torque.DIF_torqueActual, unit: Nm, sign: 1,
                         timeout_s: 0.05, invalid_values: [-4096]}
  # DI_brakePedalState: 0 OFF, 1 ON, 2 INVALID (the DBC's VAL_).
  brake_active: {signal: ID118DriveSystemStatus.DI_brakePedalState, unit: bool, sign: 1,
                 timeout_s: 0.05, active_values: [1], invalid_values: [2]}
