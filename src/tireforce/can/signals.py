"""Signal layouts compiled from cantools' DBC model: shift and mask on one integer per frame.

A frame's data is read as one integer, little-endian for Intel signals and big-endian for
Motorola ones (``int.from_bytes``); a signal is then ``(word >> shift) & mask``, two's
complement when signed, times scale plus offset. cantools stays the reference: the tests
compare every signal of every shipped DBC against ``cantools.database.Message.decode`` on
random payloads.

Motorola bit numbering (DBC): the start bit is the most significant bit, numbered
``8 * byte + bit`` with bit 7 the byte's MSB; in the big-endian integer of an ``L``-byte
frame, bit ``j`` of byte ``i`` sits at position ``8 (L - 1 - i) + j``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


class LayoutError(ValueError):
    """A DBC signal this fast path cannot handle (it says which and why)."""


@dataclass(frozen=True)
class SignalLayout:
    message: str
    name: str
    big_endian: bool
    shift: int
    """Position of the signal's least significant bit in the frame's integer."""
    length: int
    mask: int
    signed: bool
    scale: float
    offset: float
    minimum: float | None
    maximum: float | None
    unit: str

    def raw(self, word: int) -> int:
        """The raw (integer) value from the frame's integer of the right byte order."""
        v = (word >> self.shift) & self.mask
        if self.signed and v >> (self.length - 1):
            v -= self.mask + 1
        return v

    def physical(self, data: bytes | bytearray) -> float:
        """Decode from a frame's data (slow path, for tests and checks)."""
        word = int.from_bytes(data, "big" if self.big_endian else "little")
        return self.raw(word) * self.scale + self.offset

    @property
    def raw_min(self) -> int:
        return -(1 << (self.length - 1)) if self.signed else 0

    @property
    def raw_max(self) -> int:
        return (1 << (self.length - 1)) - 1 if self.signed else (1 << self.length) - 1


def compile_signal(message: Any, signal: Any) -> SignalLayout:
    """The layout of ``signal`` (a cantools Signal) in ``message`` (a cantools Message)."""
    where = f"{message.name}.{signal.name}"
    if getattr(signal, "is_float", False):
        raise LayoutError(f"{where}: float signals are not supported")
    if getattr(signal, "multiplexer_ids", None):
        raise LayoutError(f"{where}: multiplexed signals are not supported")
    length_bytes = message.length
    start = signal.start
    n = signal.length
    if signal.byte_order == "big_endian":
        msb = 8 * (length_bytes - 1 - start // 8) + start % 8
        shift = msb - n + 1
        big = True
    else:
        shift = start
        big = False
    if shift < 0 or shift + n > 8 * length_bytes:
        raise LayoutError(f"{where}: does not fit in the {length_bytes}-byte frame")
    return SignalLayout(
        message=message.name, name=signal.name, big_endian=big, shift=shift, length=n,
        mask=(1 << n) - 1, signed=bool(signal.is_signed), scale=float(signal.scale),
        offset=float(signal.offset), minimum=_num(signal.minimum), maximum=_num(signal.maximum),
        unit=signal.unit or "",
    )


def _num(x: Any) -> float | None:
    return None if x is None else float(x)
