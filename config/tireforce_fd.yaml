# The reference car (as config/tireforce.yaml) sending its estimates as CAN FD: one 48-byte
# frame per step (dbc/tireforce_estimates_fd.dbc). Paths are relative to this file.
vehicle: vehicles/midsize_fwd.yaml
tuning: tuning/default.yaml
profile: profiles/reference.yaml
estimates_dbc: ../dbc/tireforce_estimates_fd.dbc
# SocketCAN sends CAN FD frames only on a socket opened for them (the interface's MTU must be
# 72: `ip link set can0 mtu 72`, or the controller's `fd on`); --interface socketcan keeps these
# options, --channel replaces the channel.
bus: {interface: socketcan, channel: can0, options: {fd: true}}
