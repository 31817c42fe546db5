"""Input frames -> the latest value of each estimator input, with its age and validity.

:class:`InputDecoder` is compiled from a :class:`~tireforce.can.profile.Profile` at start-up.
``feed`` takes one frame: IDs the profile does not use are dropped before any decoding; a
frame of the wrong length, with a bad checksum, a repeated rolling counter or a value
outside its signal's range is not used at all; each cause is counted per message. Nothing
raises. A value at one of its profile's ``invalid_values`` (a "not available" code, range
or not) leaves that input without a value (NaN) and not valid at that frame; a flag with
``active_values`` is 1.0 at those codes and 0.0 at any other. ``fill`` copies the latest
values into :class:`EstimatorInputs` and sets each validity flag: the input's last frame is
younger than its timeout, its validity/fault signal said valid, and (with the profile's
``stuck_s``) its value changed within that time.

Rolling counters: a repeated value means a stuck sender and the frame is dropped; a jump
means frames were lost on the way and is counted (``counter_jumps``), the frame is used.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Callable
from typing import Any

from tireforce.can.checksums import ChecksumSpec, checksum_code
from tireforce.can.codegen import compiled
from tireforce.can.dbcfile import message_is_fd
from tireforce.can.profile import GROUPS, TORQUE_INPUTS, InputMapping, Profile, torque_inputs
from tireforce.can.signals import SignalLayout
from tireforce.estimator.inputs import EstimatorInputs
from tireforce.logs.frames import FLAG_ERROR, FLAG_EXTENDED, FLAG_REMOTE
from tireforce.params import VehicleParams

_FLOAT_BYTES = 6
"""A raw handler reads a signal spanning at most this many bytes as a float (exact)."""
EXTENDED_KEY = 1 << 31
"""Added to a 29-bit frame ID in the decoder's keys (IDs are below 2^29)."""
_TYPE_FLAGS = FLAG_EXTENDED | FLAG_REMOTE | FLAG_ERROR
"""The flags that make a frame another type. FD, BRS and ESI do not: a frame is CAN FD by
itself (its length over 8, its FD flag), whatever the DBC's attributes say (opendbc's CAN FD
DBCs have no ``VFrameFormat``), and a message of 8 bytes or fewer may come as a classic or
an FD frame (a CAN FD bus sends both); only its length must be the DBC's."""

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
NOT_AVAILABLE = "not_available"
"""Used, but a value was one of its ``invalid_values`` (counted per value): that input has
no value (NaN) and is not valid at that frame."""


class _Slot:
    """One input: how to get it out of its frame, and its latest value."""

    __slots__ = ("active", "big", "changed", "factor", "flag_big", "flag_mask", "flag_oks",
                 "flag_shift", "hi", "invalid", "length", "lo", "mask", "name", "offset", "ok",
                 "phys_offset", "scale", "shift", "signed", "stuck", "t", "timeout", "value")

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
        self.flag_oks = m.flag_ok_values  # (): a fault signal, 0 = ok
        self.invalid = m.invalid_raw
        """Raw codes meaning "not available": no value (NaN), not valid."""
        self.active = m.active_raw
        """A flag's raw codes meaning active (1.0, else 0.0); (): non-zero is active."""
        self.value = math.nan
        self.t = -math.inf
        self.ok = False


class _Message:
    __slots__ = ("algorithm", "checksum_byte", "counter", "counter_jumps", "counts",
                 "extended", "fd", "flagged", "good", "last_counter", "length", "name",
                 "need", "needs_big", "needs_little", "positions", "saturated", "slots",
                 "source", "unavailable", "used")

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
        """The checksum's (last) byte index, -1: none."""
        self.positions: tuple[int, ...] = ()
        """The checksum's byte indices, most significant first."""
        self.algorithm: ChecksumSpec | None = None
        self.need = 1
        """Frames in a row that must pass the checks before the inputs count as valid."""
        self.good = 0
        """Frames in a row that passed them (up to ``need``; at the start ``need`` - 1: a
        first frame that passes counts, as a car's first frame always did)."""
        self.needs_big = False
        self.needs_little = False
        self.counts: Counter[str] = Counter()
        self.used = 0
        self.flagged = 0
        self.saturated = 0
        """Frames whose torque value was at its signal's range limit (used, not valid)."""
        self.unavailable = 0
        """Values at one of their ``invalid_values`` (used, that input not valid)."""
        self.source = ""


class InputDecoder:
    """Frames in, latest input values out (see the module docstring)."""

    def __init__(self, profile: Profile, vehicle: VehicleParams) -> None:
        self.profile = profile
        self._channel: str | None = None
        self._channels: frozenset[str] | None = None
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
                               message_is_fd(msg))
                self.messages[key] = dec
            slot = _Slot(mapping)
            dec.slots.append(slot)
            self.slots[mapping.name] = slot
        for dec in self.messages.values():
            checks = profile.checks.get(dec.name)
            if checks is not None:
                dec.counter = checks.counter
                dec.need = checks.good_frames
                dec.good = dec.need - 1  # the first frame counts; after a rejection, need
                if checks.checksum_spec is not None:
                    dec.positions = checks.checksum_positions
                    dec.checksum_byte = dec.positions[-1]
                    dec.algorithm = checks.checksum_spec
            layouts = [s.big for s in dec.slots] + [s.flag_big for s in dec.slots if s.flag_mask]
            if dec.counter is not None:
                layouts.append(dec.counter.big_endian)
            dec.needs_big = any(layouts)
            dec.needs_little = not all(layouts)
        needed = torque_inputs(vehicle.drive)
        # Inputs whose sample time the estimator gets (EstimatorInputs.*_t_s): the torque's
        # is the first torque input of the drive's.
        self.timed = {"yaw_rate_radps": "yaw_rate_t_s", "ay_mps2": "ay_t_s",
                      "wheel_speed_fl_radps": "wheel_speed_t_s", needed[0]: "torque_t_s"}
        groups = dict(GROUPS)
        groups["torque_valid"] = needed
        self.groups: list[tuple[str, list[_Slot] | None]] = []
        for flag, names in groups.items():
            have = [self.slots[n] for n in names if n in self.slots]
            self.groups.append((flag, have if len(have) == len(names) else None))
        self.unknown: dict[int, int] = {}
        """Frames of IDs the profile does not use, by key (ID | EXTENDED_KEY if 29-bit)."""
        self.other_channel = 0
        self.other_channels: dict[str, int] = {}
        """Frames of the profile's IDs dropped for their channel, by channel."""
        self.error_frames = 0
        self.remote_frames = 0
        self.rejected_since_fill = 0
        self.frame_id_of = {dec.name: key & ~EXTENDED_KEY for key, dec in self.messages.items()}
        self.handlers = {key: self._generate(dec) for key, dec in self.messages.items()}
        self._raw_handlers: dict[float, Callable[..., str]] | None = None
        self.standard = {k: h for k, h in self.handlers.items() if not k & EXTENDED_KEY}
        self.extended = {k & ~EXTENDED_KEY: h for k, h in self.handlers.items()
                         if k & EXTENDED_KEY}
        self.frame_ids = frozenset(k & ~EXTENDED_KEY for k in self.handlers)
        """The bare IDs of the profile's messages (a log reader's pre-filter)."""
        self._fill = self._generate_fill()
        self._accept: dict[Callable[..., str], frozenset[str]] | None = None
        self._message_of = {self.handlers[key]: dec for key, dec in self.messages.items()}
        self.wrong_bus: dict[tuple[str, str], int] = {}
        """Frames of a message of a multi-bus profile on another channel than its bus's,
        by (message, channel): dropped (that ID there is another message), counted."""
        self._buses: dict[str, str] | None = None
        if profile.buses:
            self.buses = dict(profile.buses)

    @property
    def buses(self) -> dict[str, str] | None:
        """Bus name -> the channel its messages are taken from (a profile's ``buses:``);
        None: one channel (:attr:`channel`) or every channel for every message."""
        return self._buses

    @buses.setter
    def buses(self, channels: dict[str, str] | None) -> None:
        self._buses = channels
        if channels is None:
            self._accept = None
            return
        self.channel = None
        bus_of = self.profile.message_bus
        self._accept = {handler: channel_aliases(channels[bus_of[dec.name]])
                        for handler, dec in self._message_of.items()}

    def bus_of(self, message: str) -> str:
        """The bus of a message of the profile ("" for a one-bus profile)."""
        return self.profile.message_bus.get(message, "")

    def invalidate_bus(self, bus: str) -> None:
        """The inputs of ``bus``'s messages are not valid until their next frames (that bus
        had a fault: lost, an error frame, bus-off, frames dropped), as many good frames
        in a row as after a rejected one."""
        for dec in self.messages.values():
            if self.profile.message_bus.get(dec.name) == bus:
                dec.good = 0
                for slot in dec.slots:
                    slot.ok = False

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
        channels = self._channels
        if channels is not None and channel not in channels:
            self.other_channel += 1
            others = self.other_channels
            others[channel] = others.get(channel, 0) + 1
            return OTHER_CHANNEL
        accept = self._accept
        if accept is not None and channel not in accept[handler]:
            return self._on_wrong_bus(handler, channel)
        result: str = handler(t_s, arbitration_id, flags, data)
        return result

    @property
    def channel(self) -> str | None:
        """The one channel whose frames are used (None: every channel); it matches a log's
        channel by name or by number (:func:`channel_aliases`)."""
        return self._channel

    @channel.setter
    def channel(self, name: str | None) -> None:
        self._channel = name
        self._channels = None if name is None else channel_aliases(name)

    def _on_wrong_bus(self, handler: Callable[..., str], channel: str) -> str:
        key = (self._message_of[handler].name, channel)
        self.wrong_bus[key] = self.wrong_bus.get(key, 0) + 1
        self.other_channel += 1
        others = self.other_channels
        others[channel] = others.get(channel, 0) + 1
        return OTHER_CHANNEL

    def _reject(self, dec: _Message, cause: str) -> str:
        if cause is not COUNTER:  # a repeat (a logger's duplicate, a stuck sender) is no
            dec.good = 0  # foreign frame: else the next frames must pass, dec.need in a row
        dec.counts[cause] += 1
        self.rejected_since_fill += 1
        return cause

    @property
    def raw_handlers(self) -> dict[float, Callable[..., str]]:
        """Handlers of the kernel's ``can_frame``/``canfd_frame`` structs, by the struct's
        ``can_id`` (the ID, :data:`EXTENDED_KEY` = ``CAN_EFF_FLAG`` for a 29-bit one):
        ``handler(t_s, frame)`` with ``frame`` the struct's bytes (its length byte at 4,
        the data from 8), the same checks, values and counts as :meth:`feed`, made at the
        first use. They make no integer over 255 (each is an object, allocated and freed
        per frame): a signal is read from its bytes as a float (exact: at most 6 bytes,
        below 2^53), the counts are floats (the SocketCAN daemon's path,
        :mod:`tireforce.daemon.rawloop`). A float key finds its handler (``256.0 ==
        256``, the same hash)."""
        if self._raw_handlers is None:
            self._raw_handlers = {float(key): self._generate(dec, raw=True)
                                  for key, dec in self.messages.items()}
        return self._raw_handlers

    def _generate(self, dec: _Message, raw: bool = False) -> Callable[..., str]:
        """Straight-line Python for one message, compiled at start-up: the checks, one
        ``int.from_bytes`` per byte order, shift/mask/scale per signal with the profile's
        conversion folded in, the range checks, then the stores. ``raw``: the handler of
        a kernel struct (:attr:`raw_handlers`), each signal from its bytes as a float."""
        ns: dict[str, Any] = {"dec": dec, "reject": self._reject, "check": self._check,
                              "raw_check": self._raw_check,
                              "from_bytes": int.from_bytes, "USED": USED, "FLAGGED": FLAGGED,
                              "RANGE": RANGE, "COUNTER": COUNTER, "CHECKSUM": CHECKSUM,
                              "WRONG_TYPE": WRONG_TYPE, "NAN": math.nan}
        expected = FLAG_EXTENDED if dec.extended else 0  # FD or not: from the frame
        length = dec.length
        spans = [(s.big, s.shift, s.length) for s in dec.slots]
        spans += [(s.flag_big, s.flag_shift, 1) for s in dec.slots if s.flag_mask]
        if dec.counter is not None:
            spans.append((dec.counter.big_endian, dec.counter.shift, dec.counter.length))
        floats = raw and all((sh + n - 1) // 8 - sh // 8 < _FLOAT_BYTES for _, sh, n in spans)
        """Every signal read from its bytes as a float (else the frame's integers)."""
        if raw:  # the kernel's struct: can_id (EFF/RTR/ERR flags in byte 3), len at 4
            code = [
                "def feed(t, frame):",
                f"    if frame[3] & 224 != {0x80 if dec.extended else 0} or frame[4] != "
                f"{length}:",
                "        return reject(dec, raw_check(dec, frame))",
            ]
        else:
            code = [
                "def feed(t, arbitration_id, flags, data):",
                f"    if flags & {_TYPE_FLAGS} != {expected} or len(data) != {length}:",
                "        return reject(dec, check(dec, arbitration_id, flags, data) or "
                "WRONG_TYPE)",
            ]
        if dec.algorithm is not None:  # table-driven, straight-line: nothing allocated
            lines = checksum_code(dec.algorithm, self.frame_id_of[dec.name], length,
                                  dec.positions, ns, "return reject(dec, CHECKSUM)")
            if raw:  # the data from byte 8 of the struct
                lines = [re.sub(r"\bdata\[(\d+)\]", lambda m: f"frame[{8 + int(m[1])}]", ln)
                         for ln in lines]
            code += lines
        if raw and not floats:
            code.append(f"    data = bytes(frame[8:{8 + length}])")
        if not floats:
            if dec.needs_big:
                code.append("    big = from_bytes(data, 'big')")
            if dec.needs_little:
                code.append("    little = from_bytes(data, 'little')")
        one = "1.0" if raw else "1"
        """A count's step: the raw handlers' counts are floats (no int over 255)."""

        def extract(var: str, word: str, shift: int, mask: int, signed: bool, n: int) -> None:
            if floats:  # the bytes the signal spans, as one float, then its bits
                big = word == "big"
                lo, hi = shift // 8, (shift + n - 1) // 8
                terms = []
                for q in range(lo, hi + 1):  # q: the byte's place in the frame's integer
                    byte = 8 + (length - 1 - q if big else q)
                    terms.append(f"frame[{byte}]" + (f" * {float(256 ** (q - lo))!r}"
                                                     if q > lo else ""))
                x = " + ".join(terms)
                sh = shift - 8 * lo
                if sh:
                    x = f"({x}) // {float(1 << sh)!r}"
                if sh + n < 8 * (hi - lo + 1):
                    x = f"({x}) % {float(mask + 1)!r}"
                code.append(f"    {var} = {x}")
                if signed:
                    code.extend([f"    if {var} >= {float(1 << (n - 1))!r}:",
                                 f"        {var} -= {float(mask + 1)!r}"])
                return
            code.append(f"    {var} = ({word} >> {shift}) & {mask}" if shift
                        else f"    {var} = {word} & {mask}")
            if signed:
                code.extend([f"    if {var} >> {n - 1}:", f"        {var} -= {mask + 1}"])

        if dec.counter is not None:
            c = dec.counter
            extract("c", "big" if c.big_endian else "little", c.shift, c.mask, False, c.length)
            code += ["    last = dec.last_counter",
                     "    if c == last:",
                     "        return reject(dec, COUNTER)",
                     f"    if last >= 0 and c != (last + 1) % {c.mask + 1}:",
                     f"        dec.counter_jumps += {one}",
                     "    dec.last_counter = c"]
        for i, sl in enumerate(dec.slots):
            ns[f"s{i}"] = sl
            extract(f"v{i}", "big" if sl.big else "little", sl.shift, sl.mask, sl.signed,
                    sl.length)
            bounds = _raw_bounds(sl)
            if sl.invalid:  # "not available": a code that is no value, whatever the range
                code.append(f"    na{i} = v{i} in {sl.invalid!r}")
            if bounds is not None:  # the range on the raw integer: exact, no float edge
                na = f"not na{i} and " if sl.invalid else ""
                code += [f"    if {na}not {bounds[0]} <= v{i} <= {bounds[1]}:",
                         "        return reject(dec, RANGE)"]
            if sl.active:  # the flag's codes that mean active
                code.append(f"    p{i} = 1.0 if v{i} in {sl.active!r} else 0.0  # active")
            else:
                code.append(f"    p{i} = v{i} * {sl.scale!r} + {sl.phys_offset!r}  # DBC "
                            "physical")
        oks = []
        fresh = ""
        if dec.need > 1:  # dec.need frames in a row must pass before the values count
            fresh = " and fresh"
            code += ["    g = dec.good", f"    if g < {dec.need}:", "        g += 1",
                     "        dec.good = g", f"    fresh = g >= {dec.need}"]
        for i, sl in enumerate(dec.slots):
            if sl.flag_mask:
                extract(f"f{i}", "big" if sl.flag_big else "little", sl.flag_shift,
                        sl.flag_mask, False, 1)
                code.append(f"    ok{i} = f{i} in {sl.flag_oks!r}" if sl.flag_oks
                            else f"    ok{i} = f{i} == 0")
                oks.append(f"ok{i}")
            else:
                code.append(f"    ok{i} = True")
            limits = _saturation_codes(sl)
            if limits:  # a torque at its range limit is a saturated sensor, not a value
                code += [f"    if v{i} in {limits!r}:", f"        ok{i} = False",
                         f"        dec.saturated += {one}"]
            si = (f"p{i}" if sl.active else f"(p{i} - {sl.offset!r}) * {sl.factor!r}"
                  "  # SI, ISO 8855")
            pad = ""
            if sl.invalid:  # not available: no value at this frame
                pad = "    "
                code += [f"    if na{i}:", f"        ok{i} = False", f"        s{i}.value = NAN",
                         f"        dec.unavailable += {one}", "    else:"]
            if math.isfinite(sl.stuck):  # a frozen value: when did it last change?
                code += [f"{pad}    x{i} = {si}", f"{pad}    if x{i} != s{i}.value:",
                         f"{pad}        s{i}.changed = t", f"{pad}        s{i}.value = x{i}"]
            else:
                code.append(f"{pad}    s{i}.value = {si}")
            code += [f"    s{i}.t = t", f"    s{i}.ok = ok{i}{fresh}"]
        if oks:
            code += [f"    if not ({' and '.join(oks)}):", f"        dec.flagged += {one}",
                     "        return USED"]
        code += [f"    dec.used += {one}", "    return USED"]
        source = "\n".join(code) + "\n"
        name = f"<tireforce {'raw ' if raw else ''}decoder {dec.name}>"
        exec(compiled(source, name, "exec"), ns)  # noqa: S102
        if not raw:
            dec.source = source
        handler: Callable[..., str] = ns["feed"]
        return handler

    @staticmethod
    def _raw_check(dec: _Message, frame: bytes | bytearray) -> str:
        """The cause a kernel struct does not fit its message (the rare path)."""
        flag_byte = frame[3]
        flags = ((FLAG_EXTENDED if flag_byte & 0x80 else 0) | (FLAG_REMOTE if flag_byte & 0x40
                                                                else 0)
                 | (FLAG_ERROR if flag_byte & 0x20 else 0))
        data = bytes(frame[8:8 + frame[4]])
        return InputDecoder._check(dec, 0, flags, data) or WRONG_TYPE

    @staticmethod
    def _check(dec: _Message, arbitration_id: int, flags: int,
               data: bytes | bytearray) -> str | None:
        if flags & FLAG_REMOTE:
            return REMOTE
        if flags & FLAG_ERROR:
            return ERROR_FRAME
        if bool(flags & FLAG_EXTENDED) != dec.extended:
            return WRONG_TYPE
        if len(data) != dec.length:
            return LENGTH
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
            if dec.used:  # int(): a raw handler counts in floats
                counts[USED] = int(dec.used)
            if dec.flagged:
                counts[FLAGGED] = int(dec.flagged)
            if dec.saturated:
                counts[SATURATED] = int(dec.saturated)
            if dec.unavailable:
                counts[NOT_AVAILABLE] = int(dec.unavailable)
            if dec.counter_jumps:
                counts["counter_jumps"] = int(dec.counter_jumps)
            out[f"{dec.name} ({_show_key(key)})"] = counts
        if self.unknown:
            out["(not in the profile)"] = {_show_key(k): v for k, v in sorted(self.unknown.items())}
        if self.other_channel:
            out["(other channel)"] = {OTHER_CHANNEL: self.other_channel}
        if self.error_frames or self.remote_frames:
            out["(error and remote frames)"] = {ERROR_FRAME: self.error_frames,
                                                REMOTE: self.remote_frames}
        return out


def channel_aliases(name: str) -> frozenset[str]:
    """The channel names a log may give one channel: ``can0`` and ``0`` (ASC and BLF
    number their channels from 0 as python-can reads them; candump names them), ``can1``
    and ``1``, ... A name that is neither (``vcan0``, ``ch_a``) is only itself."""
    name = str(name)
    if name.isdigit():
        return frozenset({name, f"can{int(name)}"})
    if name.startswith("can") and name[3:].isdigit():
        return frozenset({name, str(int(name[3:]))})
    return frozenset({name})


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
    return tuple(code for code in bounds
                 if code * sl.scale + sl.phys_offset != 0.0 and code not in sl.invalid)


def _show_key(key: int) -> str:
    return f"0x{key & ~EXTENDED_KEY:08X}x" if key & EXTENDED_KEY else f"0x{key:03X}"
