"""Frame checks as data: CRCs by their catalogue parameters, byte sums, named presets.

A :class:`ChecksumSpec` says everything a sender computes: the kind (``crc`` or ``sum``), the
width (8 or 16 bits), for a CRC the parameters of the CRC catalogue (Williams' model:
``poly``, ``init``, ``reflect_in``, ``reflect_out``, ``xor_out``; a sum has ``init`` and
``xor_out``), which data bytes it covers (``first``..``last``, without the checksum's own
bytes), and whether the frame ID (``frame_id``: ``before`` or ``after`` the data, in
``frame_id_bytes`` bytes of ``frame_id_order``) and the frame's length (one byte after the
ID) go in. The two checks of earlier versions are presets (:data:`PRESETS`):
``crc8_sae_j1850`` and ``toyota`` (opendbc's: ID low byte + ID high byte + length + data,
modulo 256), with more from the catalogue.

Two implementations: :meth:`ChecksumSpec.compute`, bit by bit as the catalogue defines it
(the reference, for encoders and tests), and :func:`checksum_code`, the decoder's hot path:
straight-line Python generated per message at start-up from tables built once, the frame
ID and length folded in as constants, a CRC-16 kept as two bytes so that no step of it
makes an integer over 256 (small integers are shared objects: the check allocates
nothing), a sum kept as a float (floats come from the interpreter's free list).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

__all__ = ["ALGORITHMS", "KINDS", "PRESETS", "ChecksumSpec", "checksum_code", "crc8_sae_j1850",
           "toyota"]

KINDS = ("crc", "sum")
ID_MODES = ("none", "before", "after")


@dataclass(frozen=True)
class ChecksumSpec:
    kind: str
    """``crc`` or ``sum``."""
    width: int
    """8 or 16 bits."""
    poly: int = 0
    init: int = 0
    reflect_in: bool = False
    reflect_out: bool = False
    xor_out: int = 0
    first: int | None = None
    """The first data byte covered (None: 0)."""
    last: int | None = None
    """The last data byte covered, inclusive (None: the frame's last)."""
    frame_id: str = "none"
    """How the frame ID goes in: ``none``, ``before`` or ``after`` the data bytes."""
    frame_id_bytes: int = 2
    frame_id_order: str = "little"
    length: bool = False
    """The frame's length, one byte, after the ID (before the data)."""

    def covered(self, length: int, skip: tuple[int, ...]) -> list[int]:
        """The data byte indices covered in a frame of ``length`` bytes."""
        first = 0 if self.first is None else self.first
        last = length - 1 if self.last is None else self.last
        return [i for i in range(first, last + 1) if i not in skip]

    def prefix_suffix(self, arbitration_id: int, length: int) -> tuple[bytes, bytes]:
        """The constant bytes before and after the data (the ID, the length)."""
        ident = (arbitration_id & ((1 << (8 * self.frame_id_bytes)) - 1)).to_bytes(
            self.frame_id_bytes, "little" if self.frame_id_order == "little" else "big")
        lead = ident if self.frame_id == "before" else b""
        if self.length:
            lead += bytes([length & 0xFF])
        return lead, (ident if self.frame_id == "after" else b"")

    def compute(self, arbitration_id: int, data: bytes | bytearray,
                skip: tuple[int, ...]) -> int:
        """The checksum of ``data``, bit by bit as the catalogue defines it (the
        reference); ``skip``: the checksum's own byte indices."""
        lead, tail = self.prefix_suffix(arbitration_id, len(data))
        stream = lead + bytes(data[i] for i in self.covered(len(data), skip)) + tail
        return self.over(stream)

    def over(self, stream: bytes) -> int:
        """The checksum of a byte string as it is (no ID, no length, nothing skipped)."""
        mask = (1 << self.width) - 1
        if self.kind == "sum":
            return ((self.init + sum(stream)) & mask) ^ self.xor_out
        crc = self.init
        top = 1 << (self.width - 1)
        for byte in stream:
            b = _reflect(byte, 8) if self.reflect_in else byte
            crc ^= b << (self.width - 8)
            for _ in range(8):
                crc = ((crc << 1) ^ self.poly) & mask if crc & top else (crc << 1) & mask
        if self.reflect_out:
            crc = _reflect(crc, self.width)
        return crc ^ self.xor_out


def _reflect(value: int, bits: int) -> int:
    out = 0
    for _ in range(bits):
        out = (out << 1) | (value & 1)
        value >>= 1
    return out


PRESETS: dict[str, ChecksumSpec] = {
    # CRC-8/SAE-J1850 (AUTOSAR Crc_CalculateCRC8): check 0x4B
    "crc8_sae_j1850": ChecksumSpec("crc", 8, poly=0x1D, init=0xFF, xor_out=0xFF),
    # CRC-8/AUTOSAR (Crc_CalculateCRC8H2F): check 0xDF
    "crc8_autosar": ChecksumSpec("crc", 8, poly=0x2F, init=0xFF, xor_out=0xFF),
    # CRC-8/SMBUS: check 0xF4
    "crc8_smbus": ChecksumSpec("crc", 8, poly=0x07),
    # CRC-16/CCITT-FALSE (CRC-16/IBM-3740, AUTOSAR Crc_CalculateCRC16): check 0x29B1
    "crc16_ccitt_false": ChecksumSpec("crc", 16, poly=0x1021, init=0xFFFF),
    # CRC-16/ARC: check 0xBB3D
    "crc16_arc": ChecksumSpec("crc", 16, poly=0x8005, reflect_in=True, reflect_out=True),
    # CRC-16/XMODEM: check 0x31C3
    "crc16_xmodem": ChecksumSpec("crc", 16, poly=0x1021),
    # Toyota (opendbc): ID low byte + ID high byte + length + data, modulo 256
    "toyota": ChecksumSpec("sum", 8, frame_id="before", frame_id_bytes=2, length=True),
    # a plain byte sum modulo 256
    "sum8": ChecksumSpec("sum", 8),
}
"""Checksums a profile can name (``algorithm:``); any other is given by its parameters."""


def crc8_sae_j1850(data: bytes | bytearray, skip: int) -> int:
    """CRC-8 SAE J1850 over every byte of ``data`` except the checksum byte at ``skip``
    (table-driven: the encoders' and simulator's)."""
    crc = 0xFF
    table = _SAE_J1850
    i = 0
    n = len(data)
    while i < n:  # no enumerate(): its iterator is an object made per call (the daemon's step)
        if i != skip:
            crc = table[crc ^ data[i]]
        i += 1
    return crc ^ 0xFF


def toyota(arbitration_id: int, data: bytes | bytearray, skip: int) -> int:
    """Toyota's checksum (opendbc): ID low byte + ID high byte + length + the data bytes
    other than the checksum byte, modulo 256."""
    return PRESETS["toyota"].compute(arbitration_id, data, (skip,))


def _preset_function(spec: ChecksumSpec) -> Callable[[int, bytes | bytearray, int], int]:
    def compute(arbitration_id: int, data: bytes | bytearray, skip: int) -> int:
        return spec.compute(arbitration_id, data, (skip,))
    return compute


ALGORITHMS: dict[str, Callable[[int, bytes | bytearray, int], int]] = {
    name: _preset_function(spec) for name, spec in PRESETS.items() if spec.width == 8}
"""The 8-bit presets as functions of (ID, data, index of the checksum byte)."""


# -- the hot path -----------------------------------------------------------------------

_TABLES: dict[tuple[int, int, bool], tuple[tuple[int, ...], tuple[int, ...]]] = {}


def _tables(width: int, poly: int, reflected: bool) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The 256-entry CRC table (register update for one byte) as (high bytes, low bytes);
    built once per parameter set."""
    key = (width, poly, reflected)
    if key not in _TABLES:
        mask = (1 << width) - 1
        rpoly = _reflect(poly, width)
        table = []
        for byte in range(256):
            if reflected:
                crc = byte
                for _ in range(8):
                    crc = (crc >> 1) ^ rpoly if crc & 1 else crc >> 1
            else:
                crc = byte << (width - 8)
                for _ in range(8):
                    crc = ((crc << 1) ^ poly) & mask if crc & (1 << (width - 1)) \
                        else (crc << 1) & mask
            table.append(crc)
        _TABLES[key] = (tuple(t >> 8 for t in table), tuple(t & 0xFF for t in table))
    return _TABLES[key]


_SAE_J1850 = _tables(8, 0x1D, False)[1]
_REV8 = tuple(_reflect(b, 8) for b in range(256))


def checksum_code(spec: ChecksumSpec, arbitration_id: int, length: int,
                  positions: tuple[int, ...], ns: dict[str, Any], reject: str) -> list[str]:
    """Lines of a generated ``feed(t, arbitration_id, flags, data)`` (4-space indent) that
    run ``reject`` unless the frame's checksum bytes at ``positions`` (most significant
    first) hold the checksum; names it needs go into ``ns``. The frame's length is
    ``length`` already (checked before)."""
    covered = spec.covered(length, positions)
    lead, tail = spec.prefix_suffix(arbitration_id, length)
    xo = spec.xor_out
    lines: list[str] = []
    if spec.kind == "sum":
        start = float(spec.init + sum(lead) + sum(tail))
        terms = " + ".join(f"data[{i}]" for i in covered) or "0"
        lines.append(f"    k = {start!r} + {terms}  # a float: nothing allocated")
        if spec.width == 8:
            lines.append(f"    if k % 256.0 != data[{positions[0]}] ^ {xo}:")
        else:
            lines.append(f"    if k % 65536.0 != (data[{positions[0]}] ^ {xo >> 8}) * 256.0 "
                         f"+ (data[{positions[1]}] ^ {xo & 0xFF}):")
        return [*lines, f"        {reject}"]
    reflected = spec.reflect_in
    high, low = _tables(spec.width, spec.poly, reflected)
    ns["crc_high"], ns["crc_low"], ns["rev8"] = high, low, _REV8
    init = _reflect(spec.init, spec.width) if reflected else spec.init
    if spec.width == 8:
        reg = init
        for b in lead:  # constants folded in now
            reg = low[reg ^ b]
        lines.append(f"    k = {reg}")
        lines += [f"    k = crc_low[k ^ data[{i}]]" for i in covered]
        lines += [f"    k = crc_low[k ^ {b}]" for b in tail]
        if reflected != spec.reflect_out:
            lines.append("    k = rev8[k]")
        return [*lines, f"    if k ^ {xo} != data[{positions[0]}]:", f"        {reject}"]
    h, lo = init >> 8, init & 0xFF
    for b in lead:
        h, lo = _step16(h, lo, b, high, low, reflected)
    lines.append(f"    h = {h}")
    lines.append(f"    l = {lo}")
    for src in [f"data[{i}]" for i in covered] + [str(b) for b in tail]:
        if reflected:
            lines += [f"    x = l ^ {src}", "    l = h ^ crc_low[x]", "    h = crc_high[x]"]
        else:
            lines += [f"    x = h ^ {src}", "    h = l ^ crc_high[x]", "    l = crc_low[x]"]
    if reflected != spec.reflect_out:
        lines += ["    x = rev8[l]", "    l = rev8[h]", "    h = x"]  # no tuple
    return [*lines, f"    if h ^ {xo >> 8} != data[{positions[0]}] or l ^ {xo & 0xFF} != "
                    f"data[{positions[1]}]:", f"        {reject}"]


def _step16(h: int, lo: int, b: int, high: tuple[int, ...], low: tuple[int, ...],
            reflected: bool) -> tuple[int, int]:
    if reflected:
        x = lo ^ b
        return high[x], h ^ low[x]
    x = h ^ b
    return lo ^ high[x], low[x]


def with_bytes(spec: ChecksumSpec, first: int | None, last: int | None) -> ChecksumSpec:
    """``spec`` over other data bytes."""
    return replace(spec, first=first, last=last)
