# tireforce top-level configuration: the soft compact car (vehicles/compact_fwd_soft.yaml) with
# the reference car's DBC, signal profile and tuning, so that the simulator's frames of this car
# decode as the reference car's do. Paths are relative to this file.
vehicle: vehicles/compact_fwd_soft.yaml
tuning: tuning/default.yaml
profile: profiles/reference.yaml
estimates_dbc: ../dbc/tireforce_estimates.dbc
