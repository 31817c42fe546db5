"""Estimator outputs -> the estimate frames of ``dbc/tireforce_estimates.dbc``.

Compiled at start-up from the DBC (cantools' model): every signal of an estimate message
must be a byte-aligned little-endian integer of 8, 16 or 32 bits, so each field is written
byte by byte into a buffer made once, by straight-line Python generated from the DBC at
start-up (no integer over 255 made: :meth:`EstimateEncoder._generate`). Values are
quantised with the DBC's scale and offset and saturated at the signal's range (never
wrapped); a saturated message
sets its bit in TF_STATUS.SATURATED. A non-finite value is sent as 0 and counts as
saturated. TF_STATUS goes last with the step's counter and its CRC-8 (SAE J1850). The CAN FD
variant (``dbc/tireforce_estimates_fd.dbc``) carries all of it in one 64-byte frame.
cantools is the test oracle (``tests/test_can_codec.py``).
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Any

from tireforce.can.checksums import crc8_sae_j1850
from tireforce.can.codegen import compiled
from tireforce.can.dbcfile import DbcError, load_dbc
from tireforce.can.signals import LayoutError
from tireforce.config_file import ConfigError, ConfigProblem
from tireforce.estimator.outputs import EstimatorOutputs

SOURCES: dict[str, dict[str, str]] = {
    "TF_FX_FRONT": {"FX_FL": "fx_fl_n", "FX_FR": "fx_fr_n", "STD_FX_FL": "std_fx_fl_n",
                    "STD_FX_FR": "std_fx_fr_n"},
    "TF_AXLE": {"FY_FRONT": "fy_front_n", "FY_REAR": "fy_rear_n", "FX_REAR": "fx_rear_n",
                "STD_FX_REAR": "std_fx_rear_n"},
    "TF_AXLE_STD": {"STD_FY_FRONT": "std_fy_front_n", "STD_FY_REAR": "std_fy_rear_n"},
    "TF_FZ": {"FZ_FL": "fz_fl_n", "FZ_FR": "fz_fr_n", "FZ_RL": "fz_rl_n", "FZ_RR": "fz_rr_n"},
    "TF_FY_WHEEL": {"FY_FL": "fy_fl_n", "FY_FR": "fy_fr_n"},
    "TF_VEHICLE": {"MASS": "mass_kg", "STD_MASS": "std_mass_kg",
                   "RE_FRONT": "rolling_radius_front_m", "RE_REAR": "rolling_radius_rear_m"},
    "TF_VEHICLE_STD": {"LF": "cog_to_front_axle_m", "STD_LF": "std_cog_to_front_axle_m",
                       "STD_RE_FRONT": "std_rolling_radius_front_m",
                       "STD_RE_REAR": "std_rolling_radius_rear_m"},
    "TF_STATUS": {"MODE": "mode", "VALID": "valid", "INPUT_HEALTH": "input_health",
                  "SATURATED": ":saturated", "ADAPT": "adapt", "COUNTER": ":counter",
                  "CHECKSUM": ":checksum"},
}
"""Message -> signal -> the :class:`EstimatorOutputs` attribute it carries (':' = computed)."""

FD_MESSAGE = "TF_ESTIMATES_FD"
"""The one message of the CAN FD variant (``dbc/tireforce_estimates_fd.dbc``): every signal
of :data:`SOURCES` in one frame, its counter and CRC-8 in its last two bytes."""
FD_SOURCES: dict[str, dict[str, str]] = {
    FD_MESSAGE: {sig: attr for signals in SOURCES.values() for sig, attr in signals.items()}}

_CODES = {(8, False): "B", (8, True): "b", (16, False): "H", (16, True): "h",
          (32, False): "I", (32, True): "i"}


def load_estimates_database(path: Path) -> Any:
    """Load the estimates DBC and compile the encoder from it once, so that a DBC this
    encoder cannot use is a :class:`ConfigError` (one line) at start-up."""
    try:
        db = load_dbc(path, strict=True)
    except DbcError as exc:
        raise ConfigError([ConfigProblem(str(path), "(file)", "estimates DBC",
                                         f"cantools cannot load it: {exc}")]) from None
    try:
        EstimateEncoder(db)
    except LayoutError as exc:
        raise ConfigError([ConfigProblem(str(path), "(file)", "estimates DBC",
                                         f"not usable for the estimate frames: {exc}")]) from None
    return db


class _Field:
    __slots__ = ("attr", "byte", "hi", "lo", "offset", "scale", "signed", "size")

    def __init__(self, attr: str, scale: float, offset: float, lo: int, hi: int,
                 byte: int = 0, size: int = 1, signed: bool = False) -> None:
        self.attr = attr
        self.scale = scale
        self.offset = offset
        self.lo = lo
        self.hi = hi
        self.byte = byte
        """The field's first byte in the frame (little-endian)."""
        self.size = size
        """Its width in bytes (1, 2 or 4)."""
        self.signed = signed


class _Message:
    __slots__ = ("arbitration_id", "buf", "fields", "name", "saturated_bit", "struct", "values")

    def __init__(self, name: str, arbitration_id: int, fmt: str, length: int,
                 fields: list[_Field], bit: int) -> None:
        self.name = name
        self.arbitration_id = arbitration_id
        self.struct = struct.Struct(fmt)
        self.buf = bytearray(length)
        self.fields = fields
        self.values = [0] * len(fields)
        self.saturated_bit = bit


class EstimateEncoder:
    """``encode(outputs)`` fills :attr:`frames`: (arbitration ID, data buffer) per message,
    the same buffers every step (copy them to keep them).

    Two layouts: classic CAN, the eight 8-byte messages of :data:`SOURCES` (TF_STATUS last),
    or CAN FD, the one message :data:`FD_MESSAGE` (a DBC that has it must have no other):
    :attr:`is_fd` tells which."""

    def __init__(self, database: Any) -> None:
        self.messages: list[_Message] = []
        names_in_db = {m.name for m in database.messages}
        if FD_MESSAGE in names_in_db:
            if len(names_in_db) != 1:
                raise LayoutError(f"an estimates DBC with {FD_MESSAGE} (the CAN FD variant) "
                                  "must have no other message")
            sources, names = FD_SOURCES, [FD_MESSAGE]
        else:
            sources = SOURCES
            names = [n for n in SOURCES if n != "TF_STATUS"] + ["TF_STATUS"]
        for bit, name in enumerate(names):
            try:
                msg = database.get_message_by_name(name)
            except KeyError:
                raise LayoutError(f"the estimates DBC has no message {name}") from None
            self.messages.append(self._compile(msg, sources[name], bit))
        self.status = self.messages[-1]
        self.is_fd = any(len(m.buf) > 8 for m in self.messages)
        """Frames longer than 8 bytes: the bus must be opened for CAN FD."""
        self.frames: list[tuple[int, bytearray]] = [(m.arbitration_id, m.buf)
                                                    for m in self.messages]
        self.counter = 0
        self.saturated_total = 0.0
        """Steps with a saturated frame (a float: an int over 255 is an object per step)."""
        self.saturated = 0
        """SATURATED bits of the last step."""
        last = self.status.fields[-1]
        status = self.status.name
        checksum = database.get_message_by_name(status).get_signal_by_name("CHECKSUM")
        if last.attr != ":checksum" or checksum.start != 8 * (len(self.status.buf) - 1):
            raise LayoutError(f"{status}.CHECKSUM must be the last byte of {status}")
        self._encode = self._generate()

    @staticmethod
    def _compile(msg: Any, sources: dict[str, str], bit: int) -> _Message:
        by_byte: dict[int, Any] = {}
        for sig in msg.signals:
            where = f"{msg.name}.{sig.name}"
            if sig.name not in sources:
                raise LayoutError(f"{where}: no output is mapped to it")
            code = _CODES.get((sig.length, bool(sig.is_signed)))
            if sig.byte_order != "little_endian" or sig.start % 8 or code is None:
                raise LayoutError(f"{where}: not a byte-aligned little-endian 8/16/32-bit int")
            by_byte[sig.start // 8] = sig
        fmt = "<"
        fields: list[_Field] = []
        pos = 0
        for start in sorted(by_byte):
            sig = by_byte[start]
            if start < pos:
                raise LayoutError(f"{msg.name}.{sig.name}: overlaps the signal before it")
            fmt += "x" * (start - pos) + _CODES[(sig.length, bool(sig.is_signed))]
            pos = start + sig.length // 8
            scale, offset = float(sig.scale), float(sig.offset)
            lo = -(1 << (sig.length - 1)) if sig.is_signed else 0
            hi = (1 << (sig.length - 1)) - 1 if sig.is_signed else (1 << sig.length) - 1
            if sig.minimum is not None:
                lo = max(lo, math.ceil((sig.minimum - offset) / scale - 1e-9))
            if sig.maximum is not None:
                hi = min(hi, math.floor((sig.maximum - offset) / scale + 1e-9))
            fields.append(_Field(sources[sig.name], scale, offset, lo, hi, start,
                                 sig.length // 8, bool(sig.is_signed)))
        fmt += "x" * (msg.length - pos)
        return _Message(msg.name, msg.frame_id, fmt, msg.length, fields, bit)

    def _generate(self) -> Any:
        """Python source for all messages, compiled once: straight-line code per field (no
        loop, no getattr by name), its bytes written into the message's buffer. Returns the
        function ``encode(out, counter) -> saturated bits``.

        No integer over 255 is made (they are objects, allocated and freed at every step):
        a value is quantised and saturated as a float, rounded half to even as ``round()``
        does (``x - floor(x)`` is exact for a double), and written byte by byte from float
        quotients (``int()`` of a float below 256 is one of the interpreter's shared small
        integers); the same bytes as ``struct.pack_into`` of ``round()`` (the tests compare
        with cantools)."""
        lines = ["def encode(out, counter):", "    saturated = 0"]
        namespace: dict[str, Any] = {}

        def write(var: str, f: _Field, buf: str) -> None:
            """The float ``var`` (integral, in the field's range) as its bytes."""
            if f.signed:
                lines.append(f"    if {var} < 0.0:  # two's complement")
                lines.append(f"        {var} += {float(1 << (8 * f.size))!r}")
            for k in range(f.size):
                part = f"{var} // {float(1 << (8 * k))!r} % 256.0" if k else f"{var} % 256.0"
                lines.append(f"    {buf}[{f.byte + k}] = int({part})")

        for m, msg in enumerate(self.messages):
            buf = f"buf{m}"
            namespace[buf] = msg.buf
            lines.append(f"    sat = 0  # {msg.name}")
            for i, f in enumerate(msg.fields):
                r = f"r{m}_{i}"
                if f.attr in (":saturated", ":counter", ":checksum"):
                    # small integers (the SATURATED bits, the counter, the CRC's byte)
                    value = {":saturated": f"saturated | sat << {msg.saturated_bit}",
                             ":counter": "counter", ":checksum": "0"}[f.attr]
                    lines.append(f"    {r} = {value}")
                    for k in range(f.size):
                        lines.append(f"    {buf}[{f.byte + k}] = ({r} >> {8 * k}) & 255"
                                     if k else f"    {buf}[{f.byte}] = {r} & 255")
                    continue
                scaled = (f"x * {1.0 / f.scale!r}" if f.offset == 0.0
                          else f"(x - {f.offset!r}) / {f.scale!r}")
                lines += [
                    f"    x = out.{f.attr}",
                    "    if x - x == 0:  # finite",
                    f"        y = {scaled}  # raw = (physical - offset) / scale",
                    f"        {r} = y // 1.0",
                    f"        d = y - {r}",
                    f"        if d > 0.5 or (d == 0.5 and {r} % 2.0 == 1.0):  # half to even",
                    f"            {r} += 1.0",
                    f"        if {r} < {float(f.lo)!r}:",
                    f"            {r} = {float(f.lo)!r}",
                    "            sat = 1",
                    f"        elif {r} > {float(f.hi)!r}:",
                    f"            {r} = {float(f.hi)!r}",
                    "            sat = 1",
                    "    else:",
                    f"        {r} = 0.0",
                    "        sat = 1",
                ]
                write(r, f, buf)
            lines.append(f"    saturated |= sat << {msg.saturated_bit}")
        lines.append("    return saturated")
        source = "\n".join(lines) + "\n"
        exec(compiled(source, "<tireforce estimate encoder>", "exec"), namespace)  # noqa: S102
        self.source = source
        return namespace["encode"]

    def encode(self, out: EstimatorOutputs) -> list[tuple[int, bytearray]]:
        """Fill the frames of one step; returns them (the same buffers every step)."""
        saturated: int = self._encode(out, self.counter)
        buf = self.status.buf
        buf[-1] = crc8_sae_j1850(buf, len(buf) - 1)  # CHECKSUM is the last byte
        self.counter = (self.counter + 1) & 0xFF
        self.saturated = saturated
        if saturated:
            self.saturated_total += 1.0
        return self.frames
