"""Why a replay or a run estimated nothing: the lines it says on stderr (issue 14).

A replay or a run that saw no frame of the profile's messages, ran no step, or had no
output group valid on any step ends with :data:`EXIT_NOTHING_ESTIMATED` and these lines:
what happened first, then the likely causes that the counts can tell apart:

* no frame of a profile ID at all: a log (or bus) of another car, or another bus of this
  one (the IDs the log did have are counted);
* the profile's IDs only on channels other than the one replayed: those channels, by name
  and count, and the option that takes them (``--channel``, the profile's ``log_channel``);
* every frame of the profile's IDs rejected: the top reason (and the message it hit most),
  with what it usually means;
* steps ran but no output was ever valid: the inputs that were unhealthy on every step,
  the frames rejected, the physical cross-checks.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from typing import Any

from tireforce.can.input_frames import (
    CHECKSUM,
    COUNTER,
    FLAGGED,
    LENGTH,
    RANGE,
    USED,
    WRONG_TYPE,
    InputDecoder,
)
from tireforce.estimator.outputs import (
    FLAG_DEGRADED_NO_TORQUE,
    HEALTH_AX,
    HEALTH_AY,
    HEALTH_BRAKE,
    HEALTH_BRAKING,
    HEALTH_BUS_FAULT,
    HEALTH_CROSS_CHECK,
    HEALTH_FRAME_REJECTED,
    HEALTH_STEERING,
    HEALTH_TORQUE,
    HEALTH_WHEEL_SPEED,
    HEALTH_YAW_RATE,
)
from tireforce.pipeline import VALID_GROUPS

__all__ = ["EXIT_NOTHING_ESTIMATED", "nothing_estimated"]

EXIT_NOTHING_ESTIMATED = 3
"""The exit code of a replay or a run that estimated nothing (documented in the CLI)."""

_CAUSE_HINTS = {
    CHECKSUM: "another car's frames on the profile's IDs, or the wrong checksum in the "
              "profile's messages: section",
    COUNTER: "a sender stuck on one counter value, or the wrong counter signal in the "
             "profile's messages: section",
    LENGTH: "another car's frames on the profile's IDs (the DBC's length is not theirs), or "
            "the DBC's message length is wrong",
    WRONG_TYPE: "standard (11-bit) frames for a DBC message with an extended (29-bit) ID, "
                "or the reverse",
    RANGE: "values outside the signal's range: another car's frames on the profile's IDs, "
           "or a wrong range, unit or DBC (the profile's range: overrides the DBC's)",
}

_INPUT_BITS = ((HEALTH_YAW_RATE, "yaw rate"), (HEALTH_AX, "ax"), (HEALTH_AY, "ay"),
               (HEALTH_STEERING, "steering angle"), (HEALTH_WHEEL_SPEED, "wheel speeds"),
               (HEALTH_TORQUE, "torque"), (HEALTH_BRAKE, "brake signal"),
               (HEALTH_BRAKING, "braking"), (HEALTH_FRAME_REJECTED, "frames rejected"),
               (HEALTH_BUS_FAULT, "bus fault"), (HEALTH_CROSS_CHECK, "cross-checks failed"))


def nothing_estimated(decoder: InputDecoder, steps: int, valid_steps: Mapping[str, int],
                      health_patterns: Mapping[int, float], *, what: str = "the log",
                      channel_option: str = "--channel") -> list[str]:
    """[] when something was estimated; else the lines that say what and why (first: what
    happened). ``what`` names the source ("the log", "the bus"); ``channel_option`` the
    option that picks a log's channel."""
    profile = decoder.profile
    seen: Counter[str] = Counter()
    by_message: dict[str, Counter[str]] = {}
    for dec in decoder.messages.values():
        counts = Counter(dec.counts)
        counts[USED] = dec.used
        counts[FLAGGED] = dec.flagged
        by_message[dec.name] = counts
        seen.update(counts)
    total = sum(seen.values())
    taken = seen[USED] + seen[FLAGGED]
    ids = ", ".join(f"0x{m.frame_id:03X} {name}" for name, m in _messages(decoder))
    lines: list[str] = []
    if total == 0:
        others = decoder.other_channels
        if decoder.wrong_bus and decoder.buses:
            return _wrong_buses(decoder, what, channel_option)
        if others:
            wanted = decoder.channel
            channels = ", ".join(f"{c or '(none)'!r} ({n} frames)" for c, n in
                                 sorted(others.items(), key=lambda kv: -kv[1]))
            best = max(others, key=lambda c: others[c])
            lines += [f"nothing estimated: no frame of the profile's messages on channel "
                      f"{wanted!r} of {what}",
                      f"  the profile's IDs came on channel {channels}: replay with "
                      f"{channel_option} {best or 'all'} (or 'all'), or set log_channel: "
                      f"{best or 'none'} in {profile.path}"]
        else:
            unknown = decoder.unknown
            seen_other = (f"{sum(unknown.values())} frames of {len(unknown)} other IDs"
                          if unknown else "no other frames either (a bus passes only the "
                          "profile's IDs through its receive filters)")
            lines += [f"nothing estimated: none of the profile's IDs ({ids}) in {what}",
                      f"  {seen_other}: {what} of another car, or of another bus of this "
                      f"car, than the profile's DBC {profile.dbc_path.name} describes"]
        return lines
    if taken == 0:
        cause, n = max(((c, k) for c, k in seen.items() if c not in (USED, FLAGGED)),
                       key=lambda ck: ck[1])
        worst = max(by_message, key=lambda m: by_message[m][cause])
        lines += [f"nothing estimated: all {total} frames of the profile's messages were "
                  f"rejected",
                  f"  top reason {cause}: {n} frames (most in {worst}, "
                  f"{by_message[worst][cause]}): {_CAUSE_HINTS.get(cause, cause)}"]
        return lines
    if steps == 0:
        return [f"nothing estimated: no step ran ({taken} frames of the profile's messages "
                f"used: {what} is shorter than one step?)"]
    if any(n for name, n in valid_steps.items()
           if name != _DEGRADED):
        return []
    lines.append(f"nothing estimated: no output group was valid on any of the {steps} steps")
    always = -1
    for bits in health_patterns:
        always &= bits
    bad = [name for bit, name in _INPUT_BITS if always & bit]
    if bad:
        lines.append("  unhealthy on every step: " + ", ".join(bad))
    never = [flag for flag, slots in decoder.groups if slots is None]
    if never:
        lines.append("  inputs the profile does not map (missing for good): "
                     + ", ".join(never))
    rejected = {c: k for c, k in seen.items() if c not in (USED, FLAGGED) and k}
    if rejected:
        cause = max(rejected, key=lambda c: rejected[c])
        lines.append(f"  {sum(rejected.values())} of {total} frames of the profile's "
                     f"messages rejected, top reason {cause} ({rejected[cause]}): "
                     + _CAUSE_HINTS.get(cause, cause))
    if seen[FLAGGED]:
        lines.append(f"  {seen[FLAGGED]} frames flagged invalid by their valid/fault signal")
    if always & HEALTH_CROSS_CHECK:
        lines.append("  the physical cross-checks failed on every step: the values are not "
                     "this car's (another car's frames on the profile's IDs, or a wrong "
                     "sign, unit or signal)")
    return lines


def _wrong_buses(decoder: InputDecoder, what: str, channel_option: str) -> list[str]:
    """Every frame of a multi-bus profile's messages came on another bus's channel."""
    buses = decoder.buses or {}
    profile = decoder.profile
    mapping = ", ".join(f"{bus}: {channel}" for bus, channel in buses.items())
    lines = [f"nothing estimated: no frame of the profile's messages on its bus's channel "
             f"in {what} (the profile's buses: {{{mapping}}})"]
    seen_on: dict[str, Counter[str]] = {}
    for (message, channel), n in decoder.wrong_bus.items():
        seen_on.setdefault(decoder.bus_of(message), Counter())[channel] += n
        bus = decoder.bus_of(message)
        lines.append(f"  {message} (bus {bus}, channel {buses.get(bus)!r}) came on channel "
                     f"{channel or '(none)'!r} ({n} frames)")
    fix = []
    for bus, counts in seen_on.items():
        channel = max(counts, key=lambda c: counts[c])
        fix.append((bus, channel))
    lines.append("  the buses' channels are swapped or others in this "
                 + ("log" if what == "the log" else "run") + ": "
                 + (f"replay with {' '.join(f'{channel_option} {b}={c}' for b, c in fix)}, or "
                    if channel_option else "")
                 + "set buses: {" + ", ".join(f"{b}: {c}" for b, c in
                                              {**buses, **dict(fix)}.items())
                 + f"}} in {profile.path} (a message is taken only from its bus's channel)")
    return lines


_DEGRADED = next(name for name, bit in VALID_GROUPS if bit == FLAG_DEGRADED_NO_TORQUE)


def _messages(decoder: InputDecoder) -> list[tuple[str, Any]]:
    db = decoder.profile.database
    out = []
    for dec in decoder.messages.values():
        out.append((dec.name, db.get_message_by_name(dec.name)))
    return sorted(out, key=lambda nm: int(nm[1].frame_id))
