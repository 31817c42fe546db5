"""The car's ECUs for any profile: the simulation record -> the frames of the profile's DBC.

The reference car's DBC has its own sender (:mod:`tireforce.sim.sensors`, every message of
``dbc/tireforce_inputs.dbc``, unchanged). Any other car (a real car's DBC: opendbc's, a
maker's) is sent through its *profile*: each message an input of the profile comes from
goes out with

* each mapped input's signal: the true quantity with the preset's noise (in the noise
  table's units, :mod:`tireforce.sim.noise`), turned back through the profile's mapping
  (``physical = value_SI / factor + offset``: its unit, sign, scale, offset and a wheel
  speed's conversion radius), quantised to the signal's raw code (round half away from
  zero), clipped to the profile's range (an explicit one overrides a DBC's wrong range, as
  in the decoder) and to the signal's codes, and moved off the profile's
  ``invalid_values`` (a wheel speed's SNA code at the top of its range) by one code
  toward zero;
* the input's ``valid`` signal at its (first) valid code, a ``fault`` signal at 0; a flag
  input (``brake_active``) at its first ``active_values`` code when active, else the lowest
  code that is neither active nor invalid;
* the message's rolling ``counter`` (any width) and ``checksum`` (any spec of
  :mod:`tireforce.can.checksums`, computed by the reference :meth:`ChecksumSpec.compute`,
  written most significant byte first at its positions);
* every other signal 0;
* on its bus's channel (the profile's ``buses:``), else the profile's ``log_channel``, else
  ``can0``; a frame over 8 bytes as a CAN FD frame with bit rate switch.

Timing: the DBC's ``GenMsgCycleTime`` of the message, else :data:`DEFAULT_PERIOD_S` (opendbc's
DBCs have none; 100 Hz is the reference car's chassis rate); it must be under half the
shortest ``timeout_s`` of the message's inputs. Every message has the chassis latency of
:data:`tireforce.sim.sensors.CHASSIS_LATENCY_S` (a real car's torque is not known to lead:
its vehicle file has ``torque_delay_s: 0``), a phase of 1 ms + 0.7 ms per message (in the
order of the DBC) within its period, and the reference sender's 0.1 ms jitter.

Inputs the simulator has no truth for (the per-wheel brake torques) are a
:class:`tireforce.config.ConfigError` naming them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tireforce.can.profile import InputMapping, Profile
from tireforce.can.signals import SignalLayout
from tireforce.config import ConfigError, ConfigProblem
from tireforce.logs.frames import FLAG_BRS, FLAG_EXTENDED, FLAG_FD, LogFrame
from tireforce.sim.noise import NoisePreset
from tireforce.sim.run import Record
from tireforce.sim.sensors import BRAKE_ACTIVE_BAR, CHANNEL, CHASSIS_LATENCY_S, JITTER_S, _Signals

DEFAULT_PERIOD_S = 0.01
"""A message's period where its DBC gives no ``GenMsgCycleTime``."""

# input -> (noise key, SI value -> the noise key's unit, and back)
_DEG = (math.degrees, math.radians)
_KPH = (lambda v: v * 3.6, lambda v: v / 3.6)
_ONE = (lambda v: v, lambda v: v)
_NOISE: dict[str, tuple[str, tuple[object, object]]] = {
    "yaw_rate_radps": ("yaw_rate_degps", _DEG),
    "ax_mps2": ("ax_mps2", _ONE),
    "ay_mps2": ("ay_mps2", _ONE),
    "steering_wheel_angle_rad": ("steering_deg", _DEG),
    "torque_fl_nm": ("torque_nm", _ONE), "torque_fr_nm": ("torque_nm", _ONE),
    "torque_rl_nm": ("torque_nm", _ONE), "torque_rr_nm": ("torque_nm", _ONE),
    "axle_torque_front_nm": ("torque_nm", _ONE), "axle_torque_rear_nm": ("torque_nm", _ONE),
    "engine_torque_nm": ("engine_torque_nm", _ONE),
    "brake_pressure_bar": ("brake_bar", _ONE),
    "gnss_speed_mps": ("gnss_speed_mps", _ONE),
}
_RECORD = {"torque_fl_nm": "torque_fl", "torque_fr_nm": "torque_fr",
           "torque_rl_nm": "torque_rl", "torque_rr_nm": "torque_rr",
           "axle_torque_front_nm": "axle_torque_front",
           "axle_torque_rear_nm": "axle_torque_rear", "engine_torque_nm": "engine_reported",
           "gear": "gear", "brake_pressure_bar": "brake_bar"}
_WHEELS = ("fl", "fr", "rl", "rr")
UNSUPPORTED = ("brake_torque_fl_nm", "brake_torque_fr_nm", "brake_torque_rl_nm",
               "brake_torque_rr_nm")
"""Inputs the simulator has no truth for."""


@dataclass(frozen=True)
class _Field:
    """One signal written into a message: its layout and what goes in."""

    layout: SignalLayout
    mapping: InputMapping | None
    """The input whose value it carries; None: a constant (``constant``)."""
    constant: int = 0
    """The raw code of a validity, fault or other fixed signal."""


def check_profile(profile: Profile) -> None:
    """A :class:`ConfigError` for inputs the simulator cannot produce."""
    bad = [n for n in profile.inputs if n in UNSUPPORTED]
    if bad:
        raise ConfigError([ConfigProblem(
            str(profile.path), f"inputs.{name}", "mapped",
            "the simulator has no truth for a per-wheel brake torque: simulate with a "
            "profile without it (the estimator does not use it yet)") for name in bad])


def _period_s(msg: object, mappings: list[InputMapping], profile: Profile) -> float:
    cycle = getattr(msg, "cycle_time", None)
    period = cycle / 1000.0 if cycle else DEFAULT_PERIOD_S
    shortest = min(m.timeout_s for m in mappings)
    if period > shortest / 2:
        raise ConfigError([ConfigProblem(
            str(profile.path), f"inputs.{mappings[0].name}.timeout_s", f"{shortest:g}",
            f"the simulator sends {getattr(msg, 'name', '?')} every {period * 1000:g} ms (the "
            "DBC's GenMsgCycleTime or 10 ms): a timeout of at least two periods is needed")])
    return period


def _raw(lay: SignalLayout, physical: float, m: InputMapping) -> int:
    """The raw code of ``physical`` in ``lay``, within the profile's range (its own, else
    the DBC's: the decoder's) and off the invalid codes."""
    lo, hi = m.range_lo, m.range_hi
    x = min(max(physical, lo), hi)
    q = (x - lay.offset) / lay.scale
    raw = math.floor(abs(q) + 0.5) * (1 if q >= 0 else -1)
    # the clipped value's code may round outside the range: step back into it
    low_raw = math.ceil((lo - lay.offset) / lay.scale - 1e-9) if math.isfinite(lo) else None
    high_raw = math.floor((hi - lay.offset) / lay.scale + 1e-9) if math.isfinite(hi) else None
    if lay.scale < 0:
        low_raw, high_raw = high_raw, low_raw
    if low_raw is not None:
        raw = max(raw, int(low_raw))
    if high_raw is not None:
        raw = min(raw, int(high_raw))
    raw = min(max(raw, lay.raw_min), lay.raw_max)
    while raw in m.invalid_raw:
        raw += -1 if raw > 0 else 1
    return raw


def _pack(fields: list[tuple[SignalLayout, int]], length: int) -> bytearray:
    little = big = 0
    for lay, raw in fields:
        bits = (raw & lay.mask) << lay.shift
        if lay.big_endian:
            big |= bits
        else:
            little |= bits
    a = little.to_bytes(length, "little")
    b = big.to_bytes(length, "big")
    return bytearray(x | y for x, y in zip(a, b, strict=True))


def profile_frames(rec: Record, profile: Profile, re_m: tuple[float, ...], seed: int,
                   noise: NoisePreset) -> list[LogFrame]:
    """Every message an input of ``profile`` comes from, over the record, in time order."""
    check_profile(profile)
    rng = np.random.default_rng(seed)
    signals = _Signals(rec, rng, noise)
    d = rec.data
    end_s = float(rec.t_s[-1])
    by_message: dict[str, list[InputMapping]] = {}
    for m in profile.inputs.values():
        by_message.setdefault(m.layout.message, []).append(m)
    frames: list[LogFrame] = []
    order = [msg for msg in profile.database.messages if msg.name in by_message]
    for index, msg in enumerate(order):
        mappings = by_message[msg.name]
        period = _period_s(msg, mappings, profile)
        phase = (0.001 + 0.0007 * index) % period
        length = int(msg.length)
        checks = profile.checks.get(msg.name)
        fields: list[_Field] = []
        for m in mappings:
            fields.append(_Field(m.layout, m))
            if m.flag is not None:
                fields.append(_Field(m.flag, None, m.flag_ok_values[0] if m.flag_ok_values
                                     else 0))
        bus = profile.message_bus.get(msg.name)
        channel = (profile.buses[bus] if bus is not None else
                   profile.log_channel or CHANNEL)
        flags = (FLAG_FD | FLAG_BRS if length > 8 else 0) | (
            FLAG_EXTENDED if msg.is_extended_frame else 0)
        k = 0
        while True:
            t_bus = CHASSIS_LATENCY_S + phase + k * period
            t_bus += min(max(float(rng.normal(0.0, JITTER_S)), -3 * JITTER_S), 3 * JITTER_S)
            t_measured = t_bus - CHASSIS_LATENCY_S
            if t_measured > end_s:
                break
            i = int(t_measured / rec.step_s)
            packed: list[tuple[SignalLayout, int]] = []
            for f in fields:
                if f.mapping is None:
                    packed.append((f.layout, f.constant))
                    continue
                packed.append((f.layout, _code(f.mapping, signals, d, i, re_m)))
            if checks is not None and checks.counter is not None:
                packed.append((checks.counter, k & checks.counter.mask))
            data = _pack(packed, length)
            if checks is not None and checks.checksum_spec is not None:
                value = checks.checksum_spec.compute(msg.frame_id, data,
                                                     checks.checksum_positions)
                n = len(checks.checksum_positions)
                for j, pos in enumerate(checks.checksum_positions):
                    data[pos] = (value >> (8 * (n - 1 - j))) & 0xFF
            frames.append((round(t_bus, 6), msg.frame_id, flags, bytes(data), channel))
            k += 1
    frames.sort(key=lambda f: f[0])
    return frames


def _code(m: InputMapping, s: _Signals, d: dict[str, np.ndarray], i: int,
          re_m: tuple[float, ...]) -> int:
    """The raw code of input ``m`` at record index ``i``."""
    name = m.name
    lay = m.layout
    if name == "brake_active":
        active = float(d["brake_bar"][i]) > BRAKE_ACTIVE_BAR
        if m.active_raw:
            if active:
                return m.active_raw[0]
            return next(c for c in range(lay.raw_min, lay.raw_max + 1)
                        if c not in m.active_raw and c not in m.invalid_raw)
        return 1 if active else 0
    if name.startswith("wheel_speed_"):
        j = _WHEELS.index(name.split("_")[2])
        omega = float(d[f"w{j + 1}"][i])
        # the noise is the ABS's, in km/h at its conversion radius (as the reference car's)
        kph = max(0.0, s.noisy("wheel_speed_kph", omega * re_m[j] * 3.6))
        si = kph / 3.6 / re_m[j]
    elif name in _NOISE:
        key, (to_unit, from_unit) = _NOISE[name]
        if name == "yaw_rate_radps":
            true = float(d["r"][i])
        elif name == "ax_mps2":
            true = float(s.ax_imu[i])
        elif name == "ay_mps2":
            true = float(s.ay_imu[i])
        elif name == "steering_wheel_angle_rad":
            true = float(d["steering_wheel_rad"][i])
        elif name == "gnss_speed_mps":
            true = float(s.speed_mps[i])
        else:
            true = float(d[_RECORD[name]][i])
        si = from_unit(s.noisy(key, to_unit(true)))  # type: ignore[operator]
        if name in ("brake_pressure_bar", "gnss_speed_mps"):
            si = max(0.0, si)
    else:  # gear
        si = float(d[_RECORD[name]][i])
    physical = si / m.factor + m.offset
    return _raw(lay, physical, m)
