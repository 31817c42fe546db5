"""The live daemon: ``tireforce run`` on a real CAN bus, supervised by systemd."""
