"""The CAN layer: DBC-compiled decoders and encoders, signal profiles, checksums.

Pure conversions (as in cantools): nothing here opens a bus or reads a clock.
"""
