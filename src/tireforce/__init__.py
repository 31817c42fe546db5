"""tireforce: real-time tire force estimation from CAN-bus signals (RLS, AVEC 2014)."""

__version__ = "0.1.0"
