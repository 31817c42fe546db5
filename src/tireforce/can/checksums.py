"""Checksums of CAN frames, by name as a signal profile refers to them.

Each function takes the frame's arbitration ID and its data and returns the checksum the
sender should have put in the frame's checksum byte (computed over the other bytes).
"""

from __future__ import annotations

from collections.abc import Callable


def _crc8_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_SAE_J1850 = _crc8_table(0x1D)


def crc8_sae_j1850(data: bytes | bytearray, skip: int) -> int:
    """CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xor-out 0xFF; AUTOSAR ``Crc_CalculateCRC8``)
    over every byte of ``data`` except the checksum byte at index ``skip``."""
    crc = 0xFF
    table = _SAE_J1850
    for i, b in enumerate(data):
        if i != skip:
            crc = table[crc ^ b]
    return crc ^ 0xFF


def toyota(arbitration_id: int, data: bytes | bytearray, skip: int) -> int:
    """Toyota's checksum (opendbc): ID low byte + ID high byte + length + the data bytes
    other than the checksum byte, modulo 256."""
    total = (arbitration_id & 0xFF) + ((arbitration_id >> 8) & 0xFF) + len(data)
    for i, b in enumerate(data):
        if i != skip:
            total += b
    return total & 0xFF


ALGORITHMS: dict[str, Callable[[int, bytes | bytearray, int], int]] = {
    "crc8_sae_j1850": lambda _id, data, skip: crc8_sae_j1850(data, skip),
    "toyota": toyota,
}
"""Checksum algorithms a profile can name."""
