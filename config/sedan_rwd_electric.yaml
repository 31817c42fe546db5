# The electric rear-wheel-drive sedan on the reference DBC (validated with the
# simulator like the reference car: docs/explanation/validation.md). Paths are relative to this file.
vehicle: vehicles/sedan_rwd_electric.yaml
tuning: tuning/default.yaml
profile: profiles/reference_rwd_electric.yaml
estimates_dbc: ../dbc/tireforce_estimates.dbc
