"""Input frames -> the latest value of each estimator input, with its age and validity.

:class:`InputDecoder` is compiled from a :class:`~tireforce.can.profile.Profile` at start-up.
``feed`` takes one frame: IDs the profile does not use are dropped before any decoding; a
frame of the wrong length, with a bad checksum, a repeated rolling counter or a value
outside its signal's range is not used at all; each cause is counted per message. Nothing
raises. ``fill`` copies the latest values into :class:`EstimatorInputs` and sets each
validity flag: the input's last frame is younger than its timeout, its validity/fault
signal said valid, and (with the profile's ``stuck_s``) its value changed within that time.

Rolling counters: a repeated value means a stuck sender and the frame is dropped; a jump
means frames were lost on the way and is counted (``counter_jumps``), the frame is used.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from typing import Any

from tireforce.can.checksums import ALGORITHMS
from tireforce.can.codegen import compiled
from tireforce.can.profile import GROUPS, TORQUE_INPUTS, InputMapping, Profile
from tireforce.can.signals import SignalLayout
from tireforce.estimator.inputs import EstimatorInputs
from tireforce.logs.frames import FLAG_ERROR, FLAG_EXTENDED, FLAG_FD, FLAG_REMOTE
from tireforce.params import VehicleParams

EXTENDED_KEY = 1 << 31
"""Added to a 29-bit frame ID in the decoder's keys (IDs are below 2^29)."""
_TYPE_FLAGS = FLAG_EXTENDED | FLAG_FD | FLAG_REMOTE | FLAG_ERROR
"""The flags that make a frame another type; BRS and ESI do not."""

# Causes a frame is not used, as counted.
USED = "used"
UNKNOWN_ID = "unknown_id"
OTHER_CHANNEL = "other_channel"
REMOTE = "remote_frame"
ERROR_FRAME = "error_frame"
WRONG_TYPE = "wrong_frame_type"
LENGTH = "wrong_length"
CHECKSUM = "bad_checksum"
COUNTER = "repeated_counter"
RANGE = "out_of_range"
FLAGGED = "flagged_invalid"
"""Used, but its validity/fault signal marks the values invalid."""
SATURATED = "torque_saturated"
"""Used, but a torque was at its signal's range limit: that input is not valid."""


class _Slot:
    """One input: how to get it out of its frame, and its latest value."""

    __slots__ = ("big", "changed", "factor", "flag_big", "flag_mask", "flag_ok", "flag_shift",
                 "hi", "length", "lo", "mask", "name", "offset", "ok", "phys_offset", "scale",
                 "shift", "signed", "stuck", "t", "timeout", "value")

    def __init__(self, m: InputMapping) -> None:
        lay = m.layout
        self.name = m.name
        self.big = lay.big_endian
        self.shift = lay.shift
        self.mask = lay.mask
        self.length = lay.length
        self.signed = lay.signed
        self.scale = lay.scale
        self.phys_offset = lay.offset
        self.lo = m.range_lo
        self.hi = m.range_hi
        self.offset = m.offset
        self.factor = m.factor
        self.timeout = m.timeout_s
        self.stuck = m.stuck_s
        self.changed = -math.inf
        """When the value last changed (only kept with a finite :attr:`stuck`)."""
        self.flag_big = m.flag.big_endian if m.flag else False
        self.flag_shift = m.flag.shift if m.flag else 0
        self.flag_mask = m.flag.mask if m.flag else 0
        self.flag_ok = m.flag_ok_value  # None: fault signal, 0 = ok
        self.value = math.nan
        self.t = -math.inf
        self.ok = False


class _Message:
    __slots__ = ("algorithm", "checksum_byte", "counter", "counter_jumps", "counts",
                 "extended", "fd", "flagged", "last_counter", "length", "name", "needs_big",
                 "needs_little", "saturated", "slots", "source", "used")

    def __init__(self, name: str, length: int, extended: bool, fd: bool) -> None:
        self.name = name
        self.length = length
        self.extended = extended
        self.fd = fd
        self.slots: list[_Slot] = []
        self.counter: SignalLayout | None = None
        self.last_counter = -1
        self.counter_jumps = 0
        self.checksum_byte = -1
        self.algorithm: Callable[[int, bytes | bytearray, int], int] | None = None
        self.needs_big = False
        self.needs_little = False
        self.counts: Counter[str] = Counter()
        self.used = 0
        self.flagged = 0
        self.saturated = 0
        """Frames whose torque value was at its signal's range limit (used, not valid)."""
        self.source = ""


class InputDecoder:
    """Frames in, latest input values out (see the module docstring)."""

    def __init__(self, profile: Profile, vehicle: VehicleParams) -> None:
        self.profile = profile
        self.channel = profile.log_channel
        self.messages: dict[int, _Message] = {}
        """By key: the frame ID, plus EXTENDED_KEY for a 29-bit one."""
        self.slots: dict[str, _Slot] = {}
        db = profile.database
        for mapping in profile.inputs.values():
            msg = db.get_message_by_name(mapping.layout.message)
            key = msg.frame_id | (EXTENDED_KEY if msg.is_extended_frame else 0)
            dec = self.messages.get(key)
            if dec is None:
                dec = _Message(msg.name, msg.length, bool(msg.is_extended_frame),
                               bool(getattr(msg, "is_fd", False)))
                self.messages[key] = dec
            slot = _Slot(mapping)
            dec.slots.append(slot)
            self.slots[mapping.name] = slot
        for dec in self.messages.values():
            checks = profile.checks.get(dec.name)
            if checks is not None:
                dec.counter = checks.counter
                if checks.checksum is not None:
                    lay = checks.checksum
                    byte = lay.shift // 8
                    dec.checksum_byte = dec.length - 1 - byte if lay.big_endian else byte
                    dec.algorithm = ALGORITHMS[checks.checksum_algorithm]
            layouts = [s.big for s in dec.slots] + [s.flag_big for s in dec.slots if s.flag_mask]
            if dec.counter is not None:
                layouts.append(dec.counter.big_endian)
            dec.needs_big = any(layouts)
            dec.needs_little = not all(layouts)
        source = vehicle.drive.torque_source
        # Inputs whose sample time the estimator gets (EstimatorInputs.*_t_s).
        self.timed = {"yaw_rate_radps": "yaw_rate_t_s", "ay_mps2": "ay_t_s",
                      "wheel_speed_fl_radps": "wheel_speed_t_s",
                      ("engine_torque_nm" if source == "engine" else "torque_fl_nm"):
                      "torque_t_s"}
        groups = dict(GROUPS)
        groups["torque_valid"] = TORQUE_INPUTS[source]
        self.groups: list[tuple[str, list[_Slot] | None]] = []
        for flag, names in groups.items():
            have = [self.slots[n] for n in names if n in self.slots]
            self.groups.append((flag, have if len(have) == len(names) else None))
        self.unknown: dict[int, int] = {}
        """Frames of IDs the profile does not use, by key (ID | EXTENDED_KEY if 29-bit)."""
        self.other_channel = 0
        self.error_frames = 0
        self.remote_frames = 0
        self.rejected_since_fill = 0
        self.handlers = {key: self._generate(dec) for key, dec in self.messages.items()}
        self.standard = {k: h for k, h in self.handlers.items() if not k & EXTENDED_KEY}
        self.extended = {k & ~EXTENDED_KEY: h for k, h in self.handlers.items()
                         if k & EXTENDED_KEY}
        self.frame_ids = frozenset(k & ~EXTENDED_KEY for k in self.handlers)
        """The bare IDs of the profile's messages (a log reader's pre-filter)."""
        self._fill = self._generate_fill()

    def feed(self, t_s: float, arbitration_id: int, flags: int, data: bytes | bytearray,
             channel: str = "") -> str:
        """Take one frame; returns USED or the cause it was not used."""
        if flags:  # the rare frames: error, remote, extended, CAN FD
            if flags & FLAG_ERROR:  # its "ID" is the error class, not a message
                self.error_frames += 1
                return ERROR_FRAME
            if flags & FLAG_REMOTE:
                self.remote_frames += 1
                return REMOTE
            handler = (self.extended if flags & FLAG_EXTENDED else self.standard).get(
                arbitration_id)
        else:
            handler = self.standard.get(arbitration_id)
        if handler is None:
            key = arbitration_id | (EXTENDED_KEY if flags & FLAG_EXTENDED else 0)
            unknown = self.unknown
            unknown[key] = unknown.get(key, 0) + 1
            return UNKNOWN_ID
        if self.channel is not None and channel != self.channel:
            self.other_channel += 1
            return OTHER_CHANNEL
        result: str = handler(t_s, arbitration_id, flags, data)
        return result

    def _reject(self, dec: _Message, cause: str) -> str:
        dec.counts[cause] += 1
        self.rejected_since_fill += 1
        return cause

    def _generate(self, dec: _Message) -> Callable[..., str]:
        """Straight-line Python for one message, compiled at start-up: the checks, one
        ``int.from_bytes`` per byte order, shift/mask/scale per signal with the profile's
        conversion folded in, the range checks, then the stores."""
        ns: dict[str, Any] = {"dec": dec, "reject": self._reject, "check": self._check,
                              "from_bytes": int.from_bytes, "USED": USED, "FLAGGED": FLAGGED,
                              "RANGE": RANGE, "COUNTER": COUNTER, "CHECKSUM": CHECKSUM,
                              "WRONG_TYPE": WRONG_TYPE}
        expected = (FLAG_EXTENDED if dec.extended else 0) | (FLAG_FD if dec.fd else 0)
        code = [
            "def feed(t, arbitration_id, flags, data):",
            f"    if flags & {_TYPE_FLAGS} != {expected} or len(data) != {dec.length}:",
            "        return reject(dec, check(dec, arbitration_id, flags, data) or WRONG_TYPE)",
        ]
        if dec.algorithm is not None:
            ns["algorithm"] = dec.algorithm
            i = dec.checksum_byte
            code += [f"    if algorithm(arbitration_id, data, {i}) != data[{i}]:",
                     "        return reject(dec, CHECKSUM)"]
        if dec.needs_big:
            code.append("    big = from_bytes(data, 'big')")
        if dec.needs_little:
            code.append("    little = from_bytes(data, 'little')")

        def extract(var: str, word: str, shift: int, mask: int, signed: bool, length: int) -> None:
            code.append(f"    {var} = ({word} >> {shift}) & {mask}" if shift
                        else f"    {var} = {word} & {mask}")
            if signed:
                code.extend([f"    if {var} >> {length - 1}:", f"        {var} -= {mask + 1}"])

        if dec.counter is not None:
            c = dec.counter
            extract("c", "big" if c.big_endian else "little", c.shift, c.mask, False, c.length)
            code += ["    last = dec.last_counter",
                     "    if c == last:",
                     "        return reject(dec, COUNTER)",
                     f"    if last >= 0 and c != (last + 1) & {c.mask}:",
                     "        dec.counter_jumps += 1",
                     "    dec.last_counter = c"]
        for i, sl in enumerate(dec.slots):
            ns[f"s{i}"] = sl
            extract(f"v{i}", "big" if sl.big else "little", sl.shift, sl.mask, sl.signed,
                    sl.length)
            bounds = _raw_bounds(sl)
            if bounds is not None:  # the range on the raw integer: exact, no float edge
                code += [f"    if not {bounds[0]} <= v{i} <= {bounds[1]}:",
                         "        return reject(dec, RANGE)"]
            code.append(f"    p{i} = v{i} * {sl.scale!r} + {sl.phys_offset!r}  # DBC physical")
        oks = []
        for i, sl in enumerate(dec.slots):
            if sl.flag_mask:
                extract(f"f{i}", "big" if sl.flag_big else "little", sl.flag_shift,
                        sl.flag_mask, False, 1)
                code.append(f"    ok{i} = f{i} == {0 if sl.flag_ok is None else sl.flag_ok}")
                oks.append(f"ok{i}")
            else:
                code.append(f"    ok{i} = True")
            limits = _saturation_codes(sl)
            if limits:  # a torque at its range limit is a saturated sensor, not a value
                code += [f"    if v{i} in {limits!r}:", f"        ok{i} = False",
                         "        dec.saturated += 1"]
            si = f"(p{i} - {sl.offset!r}) * {sl.factor!r}  # SI, ISO 8855"
            if math.isfinite(sl.stuck):  # a frozen value: when did it last change?
                code += [f"    x{i} = {si}", f"    if x{i} != s{i}.value:",
                         f"        s{i}.changed = t", f"        s{i}.value = x{i}"]
            else:
                code.append(f"    s{i}.value = {si}")
            code += [f"    s{i}.t = t", f"    s{i}.ok = ok{i}"]
        if oks:
            code += [f"    if not ({' and '.join(oks)}):", "        dec.flagged += 1",
                     "        return USED"]
        code += ["    dec.used += 1", "    return USED"]
        source = "\n".join(code) + "\n"
        exec(compiled(source, f"<tireforce decoder {dec.name}>", "exec"), ns)  # noqa: S102
        dec.source = source
        handler: Callable[..., str] = ns["feed"]
        return handler

    @staticmethod
    def _check(dec: _Message, arbitration_id: int, flags: int,
               data: bytes | bytearray) -> str | None:
        if flags & FLAG_REMOTE:
            return REMOTE
        if flags & FLAG_ERROR:
            return ERROR_FRAME
        if bool(flags & FLAG_EXTENDED) != dec.extended or bool(flags & FLAG_FD) != dec.fd:
            return WRONG_TYPE
        if len(data) != dec.length:
            return LENGTH
        if dec.algorithm is not None and (
                dec.algorithm(arbitration_id, data, dec.checksum_byte)
                != data[dec.checksum_byte]):
            return CHECKSUM
        return None

    def fill(self, t_s: float, inp: EstimatorInputs) -> int:
        """Latest values into ``inp`` with validity flags for time ``t_s``; returns how many
        frames were rejected since the last fill."""
        self._fill(t_s, inp)
        rejected = self.rejected_since_fill
        self.rejected_since_fill = 0
        return rejected

    def _generate_fill(self) -> Callable[[float, EstimatorInputs], None]:
        """Straight-line Python for :meth:`fill`, compiled at start-up: each input's latest
        value, then each validity flag = every input of its group fresh and flagged ok."""
        ns: dict[str, Any] = {"floor": math.floor}
        code = ["def fill(t, inp):"]
        names = {}
        for i, (name, slot) in enumerate(self.slots.items()):
            ns[f"s{i}"] = slot
            names[name] = f"s{i}"
            if name == "brake_active":  # NaN (never received) counts as not braking
                code.append(f"    inp.brake_active = s{i}.value != 0.0 and s{i}.value == "
                            f"s{i}.value")
            elif name == "gear":
                # floor(x + 0.5), not round(): round() allocates its bound method each call
                code.append(f"    inp.gear = floor(s{i}.value + 0.5) if s{i}.value == s{i}.value "
                            "else -1")
            else:
                code.append(f"    inp.{name} = s{i}.value")
            if name in self.timed:  # the frame's time stamp (-inf: never received)
                code.append(f"    inp.{self.timed[name]} = s{i}.t")
        for flag, slots in self.groups:
            if slots is None:  # an input the profile does not map: missing for good
                code.append(f"    inp.{flag} = False")
                continue
            terms = [f"({names[sl.name]}.ok and t - {names[sl.name]}.t <= {sl.timeout!r}"
                     + (f" and t - {names[sl.name]}.changed <= {sl.stuck!r})"
                        if math.isfinite(sl.stuck) else ")")
                     for sl in slots]
            code.append(f"    inp.{flag} = {' and '.join(terms)}")
        source = "\n".join(code) + "\n"
        exec(compiled(source, "<tireforce input fill>", "exec"), ns)  # noqa: S102
        self.fill_source = source
        fill: Callable[[float, EstimatorInputs], None] = ns["fill"]
        return fill

    def summary(self) -> dict[str, dict[str, int]]:
        """Frames per message (name and ID) and cause, plus the unused IDs and their counts."""
        out: dict[str, dict[str, int]] = {}
        for key, dec in self.messages.items():
            counts = dict(dec.counts)
            if dec.used:
                counts[USED] = dec.used
            if dec.flagged:
                counts[FLAGGED] = dec.flagged
            if dec.saturated:
                counts[SATURATED] = dec.saturated
            if dec.counter_jumps:
                counts["counter_jumps"] = dec.counter_jumps
            out[f"{dec.name} ({_show_key(key)})"] = counts
        if self.unknown:
            out["(not in the profile)"] = {_show_key(k): v for k, v in sorted(self.unknown.items())}
        if self.other_channel:
            out["(other channel)"] = {OTHER_CHANNEL: self.other_channel}
        if self.error_frames or self.remote_frames:
            out["(error and remote frames)"] = {ERROR_FRAME: self.error_frames,
                                                REMOTE: self.remote_frames}
        return out


def _raw_bounds(sl: _Slot) -> tuple[int, int] | None:
    """The physical range [lo, hi] of a slot as raw integer bounds, None for no range."""
    if not (math.isfinite(sl.lo) or math.isfinite(sl.hi)):
        return None
    raw_min = -(1 << (sl.length - 1)) if sl.signed else 0
    raw_max = (1 << (sl.length - 1)) - 1 if sl.signed else (1 << sl.length) - 1

    def raw(x: float) -> float:  # physical -> raw, +-inf stay infinite
        return (x - sl.phys_offset) / sl.scale

    a, b = raw(sl.lo), raw(sl.hi)
    lo, hi = (a, b) if sl.scale > 0 else (b, a)
    lo_i = math.ceil(lo - 1e-9 * max(1.0, abs(lo))) if math.isfinite(lo) else raw_min
    hi_i = math.floor(hi + 1e-9 * max(1.0, abs(hi))) if math.isfinite(hi) else raw_max
    return max(lo_i, raw_min), min(hi_i, raw_max)


_SATURATING = frozenset(name for names in TORQUE_INPUTS.values() for name in names)
"""Inputs whose value at the signal's range limit means a saturated sensor (a torque at
8191.75 Nm is no measurement): the frame is used, the input is not valid."""


def _saturation_codes(sl: _Slot) -> tuple[int, ...]:
    """The raw codes at which a torque slot is saturated: the ends of its range (the
    profile's, the DBC's, or the signal's whole code range), except one that is 0 Nm."""
    if sl.name not in _SATURATING:
        return ()
    bounds = _raw_bounds(sl)
    if bounds is None:
        raw_min = -(1 << (sl.length - 1)) if sl.signed else 0
        raw_max = (1 << (sl.length - 1)) - 1 if sl.signed else (1 << sl.length) - 1
        bounds = (raw_min, raw_max)
    return tuple(code for code in bounds if code * sl.scale + sl.phys_offset != 0.0)


def _show_key(key: int) -> str:
    return f"0x{key & ~EXTENDED_KEY:08X}x" if key & EXTENDED_KEY else f"0x{key:03X}"
