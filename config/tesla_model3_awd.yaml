# A Tesla Model 3 Long Range AWD (a motor per axle) on Josh Wardell's Model3CAN.dbc (dbc/tesla_model3/, MIT):
# two buses (vehicle: can0, chassis: can1), Tesla's checksums. docs/explanation/cars.md has what is
# measured, what is estimated and the accuracy on the simulator. Paths relative to this file.
vehicle: vehicles/tesla_model3_awd.yaml
tuning: tuning/default.yaml
profile: profiles/tesla_model3_awd.yaml
estimates_dbc: ../dbc/tireforce_estimates.dbc
