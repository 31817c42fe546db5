# The reference car with the engine's torque estimate as the torque source (paper Fig. 5).
# Paths are relative to this file.
vehicle: vehicles/midsize_fwd_engine.yaml
tuning: tuning/default.yaml
# The reference DBC's profile with ENGINE as the torque source.
profile: profiles/reference_engine.yaml
# The estimate frames tireforce sends.
estimates_dbc: ../dbc/tireforce_estimates.dbc
