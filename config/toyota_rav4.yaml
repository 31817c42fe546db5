# Replaying the real 2017 Toyota RAV4 log (tests/data/toyota_rav4). Paths relative to this file.
vehicle: vehicles/toyota_rav4_2017.yaml
tuning: tuning/default.yaml
profile: profiles/toyota_rav4.yaml
# The estimate frames tireforce sends.
estimates_dbc: ../dbc/tireforce_estimates.dbc
