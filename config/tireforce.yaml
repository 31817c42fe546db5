# tireforce top-level configuration. Paths are relative to this file.
vehicle: vehicles/midsize_fwd.yaml
tuning: tuning/default.yaml
