# tireforce top-level configuration of the reference car with its inputs on two buses
# (profiles/reference_two_buses.yaml: chassis and vehicle). Paths are relative to this file.
vehicle: vehicles/midsize_fwd.yaml
tuning: tuning/default.yaml
profile: profiles/reference_two_buses.yaml
estimates_dbc: ../dbc/tireforce_estimates.dbc
# The buses of `tireforce run`, one per bus of the profile (--bus NAME=INTERFACE:CHANNEL
# replaces one), and the one the estimates are sent on (--estimates-bus), e.g.
# bus:
#   buses:
#     chassis: {interface: socketcan, channel: can0, bitrate: 500000}
#     vehicle: {interface: socketcan, channel: can1}
#   estimates: chassis
