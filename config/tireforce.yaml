# tireforce top-level configuration. Paths are relative to this file.
vehicle: vehicles/midsize_fwd.yaml
tuning: tuning/default.yaml
# The signal profile of the reference DBC (dbc/tireforce_inputs.dbc), for replay and the bus.
profile: profiles/reference.yaml
# The estimate frames tireforce sends.
estimates_dbc: ../dbc/tireforce_estimates.dbc
# The bus of `tireforce run` (optional; --interface, --channel, --bitrate override it), e.g.
# bus: {interface: socketcan, channel: can0}
