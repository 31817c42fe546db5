# A Hyundai Ioniq 5 RWD, a CAN FD car, on opendbc's hyundai_canfd.dbc (dbc/hyundai_canfd/,
# MIT): 16-32 byte frames, Hyundai's CRC-16; no motor torque on the bus (degraded mode).
# docs/explanation/cars.md has what is measured, what is estimated and the accuracy on the simulator.
# Paths relative to this file.
vehicle: vehicles/hyundai_ioniq5_rwd.yaml
tuning: tuning/default.yaml
profile: profiles/hyundai_ioniq5_rwd.yaml
estimates_dbc: ../dbc/tireforce_estimates.dbc
