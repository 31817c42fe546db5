"""Signal profiles: which DBC signal carries each estimator input, and how to convert it.

A profile (YAML, under ``config/profiles/``) makes a new vehicle a matter of configuration::

    dbc: ../../dbc/tireforce_inputs.dbc     # relative to the profile
    dbc_strict: true                        # cantools' strict loading
    log_channel: can0                       # optional: replay only frames of this channel
    # or, for inputs spread over several buses (instead of log_channel):
    # buses: {chassis: can0, vehicle: can1}  # each message's bus: below, its log channel
    messages:                               # optional per-message frame checks
      IMU_DATA: {counter: COUNTER, checksum: {signal: CHECKSUM, algorithm: crc8_sae_j1850}}
    inputs:
      yaw_rate_radps: {signal: IMU_DATA.YAW_RATE, unit: deg/s, sign: 1, timeout_s: 0.05,
                       fault: IMU_DATA.IMU_FAULT}

Per input: ``signal`` (MESSAGE.SIGNAL), ``unit`` (the DBC signal's unit, converted to the
input's SI unit; a wheel speed in a linear unit goes through its ``radius_m``, see below),
``sign`` (+1 or -1: the vehicle's axis convention against ISO 8855), ``timeout_s``, and
optionally ``offset`` (in the signal's unit, subtracted before conversion), ``range``
([lo, hi] in the signal's unit; default the DBC's range, ``none`` for no check), ``valid``
(a signal of the same message that is ``valid_value``, default 1, or one of
``valid_values`` when the value is valid) or ``fault`` (a signal of the same
message that is non-zero on a fault), ``invalid_values`` (raw codes meaning "not available":
the input has no value and is not valid at such a frame), ``active_values`` (a flag's raw
codes meaning active, e.g. an enum brake state's "pedal" and "by the cruise control"),
``scale`` (a multiplier on the decoded value: 0.5 for one wheel's half of an axle torque),
and ``stuck_s``: the input counts as missing once its decoded value has not changed for
that long while its frames keep coming (a sensor frozen behind a live counter and
checksum). Only for signals whose noise moves them every few frames (an IMU's
accelerations): a coarse steering angle or a quantised yaw rate is constant for seconds on
a straight road.

value_SI = sign * scale * (raw * dbc_scale + dbc_offset - offset) * unit_factor

A wheel speed in a linear unit (km/h, m/s, mph) is the ABS's omega x *its own* conversion
radius, a fixed number in the ABS's software, not the tyre's current effective radius:
``radius_m`` (optional, only on those inputs) is that sender's radius, and the input is
``omega = v / radius_m``. Without it the vehicle file's rolling radius of that wheel is taken
(right only when the ABS converts with the same number; a wrong configured radius then
cancels in vx = omega Re and the GNSS speed cannot see it, see
:mod:`tireforce.estimator.rolling_radius`).

Inputs a profile leaves out are missing for good: without torque signals the estimator runs
in its degraded mode (docs/explanation/can.md, "The degraded mode"), without a brake signal the
outputs that need "no
friction braking" are invalid.
"""

from __future__ import annotations

import difflib
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from tireforce.can.checksums import ID_MODES, PRESETS, ChecksumSpec
from tireforce.can.dbcfile import DbcError, load_dbc, message_is_fd
from tireforce.can.signals import LayoutError, SignalLayout, compile_signal
from tireforce.config_file import ConfigError, ConfigProblem, Section, read_yaml_mapping
from tireforce.params import DriveLayout, VehicleParams

log = logging.getLogger(__name__)

# Quantities and the units each accepts, with the factor to the SI unit.
_ANGLE = {"rad": 1.0, "deg": math.pi / 180.0}
_RATE = {"rad/s": 1.0, "deg/s": math.pi / 180.0, "rpm": 2.0 * math.pi / 60.0}
_ACCEL = {"m/s^2": 1.0, "m/s2": 1.0, "g": 9.80665}
_LINEAR_SPEED = {"m/s": 1.0, "km/h": 1.0 / 3.6, "mph": 0.44704}
_TORQUE = {"Nm": 1.0, "kNm": 1000.0}
_COUNT = {"": 1.0, "count": 1.0}
_FLAG = {"": 1.0, "bool": 1.0}
_PRESSURE = {"bar": 1.0, "kPa": 0.01, "MPa": 10.0, "Pa": 1e-5}

GROUPS: dict[str, tuple[str, ...]] = {
    "yaw_rate_valid": ("yaw_rate_radps",),
    "ax_valid": ("ax_mps2",),
    "ay_valid": ("ay_mps2",),
    "steering_valid": ("steering_wheel_angle_rad",),
    "wheel_speed_valid": ("wheel_speed_fl_radps", "wheel_speed_fr_radps",
                          "wheel_speed_rl_radps", "wheel_speed_rr_radps"),
    "brake_valid": ("brake_active",),
    "brake_pressure_valid": ("brake_pressure_bar",),
    "brake_torque_valid": ("brake_torque_fl_nm", "brake_torque_fr_nm", "brake_torque_rl_nm",
                           "brake_torque_rr_nm"),
    "gnss_speed_valid": ("gnss_speed_mps",),
}
"""Validity flag of :class:`EstimatorInputs` -> the inputs it needs (torque: by source)."""

TORQUE_INPUTS = {"measured": ("torque_fl_nm", "torque_fr_nm", "torque_rl_nm", "torque_rr_nm"),
                 "axle": ("axle_torque_front_nm", "axle_torque_rear_nm"),
                 "engine": ("engine_torque_nm", "gear")}
"""Every torque input of each torque source (:func:`torque_inputs`: those a layout needs)."""


def torque_inputs(drive: DriveLayout) -> tuple[str, ...]:
    """The torque inputs the vehicle's drive needs: per driven wheel (``measured``), per
    driven axle (``axle``), or the engine's torque and gear."""
    if drive.torque_source == "engine":
        return TORQUE_INPUTS["engine"]
    front = drive.front_driven
    rear = drive.rear_driven
    if drive.torque_source == "axle":
        return (("axle_torque_front_nm",) if front else ()) + (
            ("axle_torque_rear_nm",) if rear else ())
    return (("torque_fl_nm", "torque_fr_nm") if front else ()) + (
        ("torque_rl_nm", "torque_rr_nm") if rear else ())


@dataclass(frozen=True)
class InputMapping:
    name: str
    layout: SignalLayout
    factor: float
    """sign * unit factor: value_SI = (physical - offset) * factor."""
    offset: float
    range_lo: float
    range_hi: float
    timeout_s: float
    flag: SignalLayout | None
    """The validity or fault signal, if any."""
    flag_ok_value: int | None
    """Raw value of ``flag`` meaning valid; None: ``flag`` is a fault signal (0 = ok)."""
    stuck_s: float = math.inf
    """The input counts as missing once its value has not changed for this long while its
    frames keep coming (a sensor frozen behind a live counter); inf: not checked."""
    radius_m: float | None = None
    """A wheel speed in a linear unit: the sender's conversion radius [m] the factor
    divides by (the profile's ``radius_m``, else the vehicle's rolling radius of that
    wheel); None for every other input."""
    invalid_raw: tuple[int, ...] = ()
    """Raw codes (as the decoder reads them: signed for a signed signal) meaning "not
    available": at such a frame the input has no value (NaN) and is not valid."""
    active_raw: tuple[int, ...] = ()
    """A flag input's raw codes meaning active (1.0; any other code 0.0); (): non-zero."""
    flag_ok_values: tuple[int, ...] = ()
    """Raw values of ``flag`` meaning valid (a validity signal); (): a fault signal."""
    scale: float = 1.0
    """The profile's ``scale``, folded into ``factor`` (kept for the record)."""


GOOD_FRAMES = 3
"""Frames in a row that must pass a checked message's checks (checksum, counter, length,
range) before its inputs count as valid again, at the start and after any rejection: a
frame of another car that passes a CRC-8 by chance (1 in 256) is never taken."""

@dataclass(frozen=True)
class InputSpec:
    """One input a profile can map: the table that validates the ``inputs:`` names and
    units, and documents them (docs/reference/profile.md, ``tireforce reference profile``)."""

    quantity: str
    si_unit: str
    units: dict[str, float]
    """The units a profile may give (the DBC signal's), each with its factor to ``si_unit``."""
    doc: str
    signed: bool = False
    """The quantity takes either sign: ``check-config`` warns where the signal or its DBC
    range cannot give one of them (every right turn dropped as out of range)."""


_WHEEL = "the wheel's angular speed, positive rolling forward; in a linear unit: see radius_m"
_BRAKE_TORQUE = ("friction brake torque at the wheel, >= 0 (it opposes the rotation). Decoded "
                 "and carried, not yet used: eq. 4 takes the brake torque from "
                 "brake_pressure_bar and the vehicle's gains")
INPUTS: dict[str, InputSpec] = {
    "yaw_rate_radps": InputSpec("angular rate", "rad/s", _RATE, "yaw rate, positive "
                                "counter-clockwise seen from above", signed=True),
    "ax_mps2": InputSpec("acceleration", "m/s^2", _ACCEL, "longitudinal acceleration of the "
                         "body-fixed accelerometer, positive forward", signed=True),
    "ay_mps2": InputSpec("acceleration", "m/s^2", _ACCEL, "lateral acceleration of the "
                         "body-fixed accelerometer, positive left", signed=True),
    "steering_wheel_angle_rad": InputSpec("angle", "rad", _ANGLE, "steering-wheel angle, "
                                          "positive left (counter-clockwise)", signed=True),
    "wheel_speed_fl_radps": InputSpec("wheel speed", "rad/s", _RATE | _LINEAR_SPEED, _WHEEL),
    "wheel_speed_fr_radps": InputSpec("wheel speed", "rad/s", _RATE | _LINEAR_SPEED, _WHEEL),
    "wheel_speed_rl_radps": InputSpec("wheel speed", "rad/s", _RATE | _LINEAR_SPEED, _WHEEL),
    "wheel_speed_rr_radps": InputSpec("wheel speed", "rad/s", _RATE | _LINEAR_SPEED, _WHEEL),
    "torque_fl_nm": InputSpec("torque", "Nm", _TORQUE, "drive torque at the front left wheel, "
                              "positive driving forward (torque_source: measured)", signed=True),
    "torque_fr_nm": InputSpec("torque", "Nm", _TORQUE, "drive torque at the front right wheel "
                              "(torque_source: measured)", signed=True),
    "torque_rl_nm": InputSpec("torque", "Nm", _TORQUE, "drive torque at the rear left wheel "
                              "(torque_source: measured, a rear-driven axle)", signed=True),
    "torque_rr_nm": InputSpec("torque", "Nm", _TORQUE, "drive torque at the rear right wheel "
                              "(torque_source: measured, a rear-driven axle)", signed=True),
    "axle_torque_front_nm": InputSpec("torque", "Nm", _TORQUE, "drive torque of the front "
                                      "axle, both wheels (torque_source: axle; left/right by "
                                      "its split_left)", signed=True),
    "axle_torque_rear_nm": InputSpec("torque", "Nm", _TORQUE, "drive torque of the rear axle, "
                                     "both wheels (torque_source: axle; left/right by its "
                                     "split_left)", signed=True),
    "engine_torque_nm": InputSpec("torque", "Nm", _TORQUE, "engine torque (torque_source: "
                                  "engine, with gear)", signed=True),
    "gear": InputSpec("count", "", _COUNT, "engaged gear, 1-based index into the vehicle's "
                      "gear_ratios; 0 neutral (torque_source: engine)"),
    "brake_active": InputSpec("flag", "", _FLAG, "friction brakes applied: non-zero, or one "
                              "of active_values"),
    "brake_pressure_bar": InputSpec("pressure", "bar", _PRESSURE, "brake pressure (the "
                                    "vehicle's brake gains x it: the brake torque of eq. 4)"),
    "brake_torque_fl_nm": InputSpec("brake torque", "Nm", _TORQUE, _BRAKE_TORQUE),
    "brake_torque_fr_nm": InputSpec("brake torque", "Nm", _TORQUE, _BRAKE_TORQUE),
    "brake_torque_rl_nm": InputSpec("brake torque", "Nm", _TORQUE, _BRAKE_TORQUE),
    "brake_torque_rr_nm": InputSpec("brake torque", "Nm", _TORQUE, _BRAKE_TORQUE),
    "gnss_speed_mps": InputSpec("speed", "m/s", _LINEAR_SPEED, "speed over the ground from "
                                "GNSS (the rolling radii)"),
}
"""Every input a profile can map (names of :class:`EstimatorInputs`), its quantity, units."""

SIGNED_INPUTS = frozenset(name for name, spec in INPUTS.items() if spec.signed)


@dataclass(frozen=True)
class Key:
    """One key of a profile's mapping: the rule the validator applies and reports (its
    ``rule`` is the error line's RULE) and the reference documents, written once."""

    name: str
    value: str
    """What it takes, for the reference."""
    doc: str
    rule: str = ""
    """The error's rule where a fixed one applies ("": the checks the doc describes)."""
    required: bool = False
    test: Callable[[float], bool] | None = None
    """A number's test (with ``rule``)."""


def _table(*keys: Key) -> dict[str, Key]:
    return {k.name: k for k in keys}


TOP_KEYS = _table(
    Key("dbc", "path", "the DBC the inputs come from, relative to the profile",
        "file not found / cantools cannot load it", required=True),
    Key("dbc_strict", "true or false", "cantools' strict loading (default true; false for a "
        "DBC with overlapping signals in a message the profile does not use)",
        "must be true or false"),
    Key("log_channel", "name or number", "replay only frames of this channel (can0, or an ASC "
        "or BLF channel number: 0 and can0 are the same channel); default every channel",
        "must be a channel name (can0) or an ASC or BLF channel number (0, 1, ...; can0 and 0 "
        "are the same channel)"),
    Key("buses", "mapping NAME: channel", "inputs spread over several buses (e.g. chassis: "
        "can0, vehicle: can1): each bus's log channel (a name or an ASC or BLF number); every "
        "message an input comes from then names its bus (messages: NAME: {bus: chassis}), is "
        "taken from that channel only (the same ID on another channel is another message), and "
        "the daemon opens one bus each (the top-level file's bus.buses or --bus); instead of "
        "log_channel", "a mapping of bus names to distinct channels (can0, or 0, 1 in an ASC or "
        "BLF log), not with log_channel"),
    Key("messages", "mapping", "per message (by its DBC name): its bus and its frame checks, "
        "the keys of a message below"),
    Key("inputs", "mapping", "per input (the names below): its signal and conversion, the "
        "keys of an input below", required=True),
)

INPUT_KEYS = _table(
    Key("signal", "MESSAGE.SIGNAL", "the DBC signal carrying the input", "must be "
        "MESSAGE.SIGNAL", required=True),
    Key("unit", "text", "the DBC signal's unit: one of the input's units (the inputs' table); "
        "converted to its SI unit", required=True),
    Key("sign", "1 or -1", "the vehicle's axis convention against ISO 8855 (x forward, y left, "
        "z up, yaw counter-clockwise)", "must be 1 or -1", required=True,
        test=lambda v: v in (1.0, -1.0)),
    Key("timeout_s", "number", "the input is missing once its last frame is older",
        "must be in (0, 10] s", required=True, test=lambda v: 0.0 < v <= 10.0),
    Key("offset", "number", "in the signal's unit, subtracted before the conversion "
        "(default 0)", "must be a number"),
    Key("scale", "number", "a multiplier on the decoded value, after the offset (default 1); "
        "the range is checked before it",
        "must be in (0, 1000]: a multiplier on the decoded value (0.5: one wheel's half of an "
        "axle's torque); sign gives the direction", test=lambda v: 0.0 < v <= 1000.0),
    Key("range", "[lo, hi] or none", "the plausible values in the signal's unit (before "
        "scale); a frame outside is rejected (out_of_range). Default the DBC's (none where it "
        "is [0|0]); give one where the DBC's is wrong", "must be [lo, hi] with lo < hi, and "
        "some raw value of the signal must decode into it"),
    Key("invalid_values", "list of raw codes", "the signal's \"not available\" codes (before "
        "the DBC's scale and offset; a signed signal's as its bits, 0x8000, or its value, "
        "-32768): the input has no value and is not valid at such a frame, whatever the range "
        "(counted as not_available)", "must be a list of whole numbers, raw values of the "
        "signal"),
    Key("active_values", "list of raw codes", "only brake_active: the codes meaning braking "
        "(default any non-zero)", "only for a flag input; must not share a value with "
        "invalid_values"),
    Key("valid", "SIGNAL", "a signal of the same message saying the value is valid "
        "(valid_value, or one of valid_values)", "must be a signal of the same message"),
    Key("valid_value", "raw code", "the valid signal's value meaning valid (default 1)",
        "a raw value of the valid signal; only with valid"),
    Key("valid_values", "list of raw codes", "the valid signal's values meaning valid (an "
        "enum: [1, 2]); for a fault enum, name it as valid with its good codes",
        "raw values of the valid signal; only with valid, not with valid_value"),
    Key("fault", "SIGNAL", "a signal of the same message, non-zero on a fault (instead of "
        "valid)", "give either valid or fault, not both"),
    Key("stuck_s", "number", "the input is missing once its value has not changed for this "
        "long while its frames keep coming (a frozen sensor); only for noisy signals (an "
        "IMU's accelerations), never a coarse steering angle", "must be in (0, 600] s and > "
        "timeout_s", test=lambda v: 0.0 < v <= 600.0),
    Key("radius_m", "number", "only a wheel speed in a linear unit (m/s, km/h, mph): the "
        "sender's conversion radius, omega = v / radius_m (default the vehicle's rolling "
        "radius of that wheel)", "must be in [0.1, 1] m (the sender's conversion radius)",
        test=lambda v: 0.1 <= v <= 1.0),
)

MESSAGE_RULES = _table(
    Key("bus", "bus name", "the bus the message comes on: one of the profile's buses: (required "
        "for every message an input comes from when there are buses:)",
        "one of the profile's buses: names"),
    Key("counter", "SIGNAL", "a rolling counter of the message (any width): a repeated value "
        "drops the frame, a jump is counted", "must be a signal of the message"),
    Key("checksum", "mapping", "the message's checksum, the keys of a checksum below"),
    Key("good_frames", "whole number", "frames in a row that must pass the checks before the "
        f"inputs count as valid, at the start and after a rejection (default {GOOD_FRAMES} "
        "with a counter or checksum, else 1)", "must be a whole number in [1, 100]",
        test=lambda v: v == int(v) and 1 <= v <= 100),
)

CHECKSUM_RULES = _table(
    Key("signal", "SIGNAL", "the checksum's DBC signal (one or two whole bytes)",
        "give either signal (a DBC signal of the message) or byte (the index of an 8-bit "
        "checksum)"),
    Key("byte", "byte index", "the index of an 8-bit checksum the DBC does not declare",
        "must be a byte index of the message"),
    Key("algorithm", "preset name", "a preset: " + ", ".join(PRESETS),
        "give one of algorithm (a preset), crc: {...} or sum: {...}"),
    Key("crc", "mapping", "a CRC by its parameters: the keys of crc: below"),
    Key("sum", "mapping", "a byte sum by its parameters: the keys of sum: below"),
    Key("bytes", "[first, last]", "the bytes covered (default every byte but the checksum's)",
        "must be a byte index in [0, 63]", test=lambda v: v == int(v) and 0 <= v < 64),
    Key("frame_id", "mode", "the frame ID mixed in: " + ", ".join(ID_MODES)),
    Key("frame_id_bytes", "1, 2 or 4", "the ID's bytes mixed in", "must be 1, 2 or 4",
        test=lambda v: v in (1, 2, 4)),
    Key("frame_id_order", "little or big", "the ID's byte order mixed in"),
    Key("length", "true or false", "the frame's length mixed in", "must be true or false"),
)

PARAM_RULES = _table(
    Key("width", "8 or 16", "bits (crc and sum)", "must be 8 or 16", required=True,
        test=lambda v: v in (8, 16)),
    Key("poly", "number", "crc only: the catalogue's polynomial without the top bit (odd)",
        "must be odd, a whole number of the width's bits", required=True),
    Key("init", "number", "the register's initial value (default 0)",
        "a whole number of the width's bits"),
    Key("reflect_in", "true or false", "crc only: bytes reflected in (default false)"),
    Key("reflect_out", "true or false", "crc only: the result reflected (default false)"),
    Key("xor_out", "number", "XORed into the result (default 0)",
        "a whole number of the width's bits"),
)

MESSAGE_KEYS = tuple(MESSAGE_RULES)
CHECKSUM_KEYS = tuple(CHECKSUM_RULES)


def _number(sec: Section, key: Key) -> float:
    """A number key by its table entry (its test and rule)."""
    return sec.number(key.name, key.test, key.rule, required=key.required)


@dataclass(frozen=True)
class MessageChecks:
    counter: SignalLayout | None
    checksum: SignalLayout | None
    """The checksum's DBC signal (None: none, or given by ``byte``)."""
    checksum_algorithm: str
    """The preset's name, ``crc`` or ``sum`` (given by parameters), or "" (no checksum)."""
    checksum_spec: ChecksumSpec | None = None
    checksum_positions: tuple[int, ...] = ()
    """The checksum's byte indices in the frame, most significant first."""
    good_frames: int = 1
    """Frames in a row that must pass the checks before the inputs count as valid."""


@dataclass(frozen=True)
class Profile:
    path: Path
    dbc_path: Path
    database: Any
    """The cantools Database the profile was checked against."""
    log_channel: str | None
    inputs: dict[str, InputMapping]
    checks: dict[str, MessageChecks]
    """By message name."""
    warnings: tuple[ConfigProblem, ...] = ()
    """What loads but is likely wrong (logged at loading: ``check-config`` shows it)."""
    buses: dict[str, str] = field(default_factory=dict)
    """Bus name -> its log channel (the profile's ``buses:``); empty: one bus, the
    ``log_channel``'s (or every channel)."""
    message_bus: dict[str, str] = field(default_factory=dict)
    """Message name -> its bus (with :attr:`buses`: every message an input comes from)."""

    def bus_messages(self, bus: str) -> list[str]:
        """The messages an input comes from on ``bus``."""
        used = {m.layout.message for m in self.inputs.values()}
        return sorted(n for n in used if self.message_bus.get(n) == bus)

    @property
    def has_torque(self) -> bool:
        return any(n in self.inputs for names in TORQUE_INPUTS.values() for n in names)


def load_profile(path: Path, vehicle: VehicleParams) -> Profile:
    """Load and check a profile against its DBC and the vehicle; :class:`ConfigError` lists
    every problem, one line each."""
    path = Path(path)
    file = str(path)
    data = read_yaml_mapping(path)
    problems: list[ConfigProblem] = []
    warnings: list[ConfigProblem] = []
    s = Section(file, data, "", problems)
    dbc_name = s.text("dbc")
    strict = s.data.get("dbc_strict", True)
    s.used.add("dbc_strict")
    if not isinstance(strict, bool):
        s.problem("dbc_strict", strict, TOP_KEYS["dbc_strict"].rule)
        strict = True
    channel = None
    if s.has("log_channel"):
        channel = _channel_name(s, "log_channel", s.get("log_channel"),
                                TOP_KEYS["log_channel"].rule)
    buses = _buses(s)
    database = None
    dbc_path = (path.parent / dbc_name).resolve() if dbc_name else path
    if dbc_name:
        if not dbc_path.is_file():
            s.problem("dbc", dbc_name, f"file not found (looked for {dbc_path})")
        else:
            try:
                database = load_dbc(dbc_path, strict=strict)
            except DbcError as exc:
                s.problem("dbc", dbc_name, f"cantools cannot load it (strict={strict}): {exc}")
    inputs: dict[str, InputMapping] = {}
    checks: dict[str, MessageChecks] = {}
    message_bus: dict[str, str] = {}
    msec = s.section("messages", required=False)
    isec = s.section("inputs")
    if database is not None:
        if msec is not None:
            names = [m.name for m in database.messages]
            for name in list(msec.data):
                if name not in names:
                    msec.used.add(name)
                    msec.problem(name, msec.data[name], f"no message {name!r} in the DBC"
                                 f"{_close(str(name), names)}")
                    continue
                sub = msec.section(name)
                if sub is not None and sub.has("bus"):
                    bus = sub.get("bus")
                    sub.used.add("bus")
                    if not buses:
                        sub.problem("bus", bus, "the profile has no buses: (give buses: {NAME: "
                                    "CHANNEL, ...} at its top level, or remove bus:)")
                    elif not isinstance(bus, str) or bus not in buses:
                        sub.problem("bus", bus, "must be one of the profile's buses: "
                                    + ", ".join(buses) + _close(str(bus), list(buses)))
                    else:
                        message_bus[name] = bus
                if sub is not None:
                    mc = _message_checks(sub, name, database)
                    if mc is not None:
                        checks[name] = mc
        if isec is not None:
            for name in list(isec.data):
                if name not in INPUTS:
                    continue  # reported as unknown by finish()
                sub = isec.section(name)
                if sub is not None:
                    mapping = _input(sub, name, database, vehicle, warnings)
                    if mapping is not None:
                        inputs[name] = mapping
            _check_torque_source(isec, inputs, vehicle)
    else:
        for sec in (msec, isec):
            if sec is not None:
                sec.used.update(sec.data)
    if isec is not None:
        for name in isec.data:
            if name not in INPUTS:  # "did you mean" among every input, not the file's
                close = difflib.get_close_matches(str(name), list(INPUTS), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                isec.problems.append(ConfigProblem(file, isec.key(str(name)), "", (
                    f"unknown input{hint}; every input, key and rule: docs/reference/profile.md or "
                    "`tireforce reference profile`")))
        isec.used.update(isec.data)
    if msec is not None:
        msec.finish()
    s.finish(TOP_KEYS)
    used_messages = {m.layout.message for m in inputs.values()}
    if database is not None:
        _check_lengths(s, database, used_messages, isec)
    for name in checks:
        if name not in used_messages and msec is not None:
            msec.problem(name, msec.data[name], "no mapped input comes from this message")
    if buses and database is not None:
        for name in sorted(used_messages):
            if name not in message_bus and not (msec is not None and isinstance(
                    msec.data.get(name), dict) and "bus" in msec.data[name]):
                problems.append(ConfigProblem(file, f"messages.{name}.bus", "missing", (
                    f"the profile has buses: ({', '.join(buses)}): say which bus {name} comes "
                    f"on, messages: {{{name}: {{bus: {next(iter(buses))}}}}}")))
    if problems or database is None:
        raise ConfigError(problems)
    for warning in warnings:
        log.warning("%s", warning)
    return Profile(path=path, dbc_path=dbc_path, database=database, log_channel=channel,
                   inputs=inputs, checks=checks, warnings=tuple(warnings), buses=buses,
                   message_bus=message_bus)


def _channel_name(s: Section, key: str, raw: Any, rule: str) -> str | None:
    """A log channel: a name (can0) or an ASC or BLF channel number (0-based) as text."""
    if isinstance(raw, int) and not isinstance(raw, bool) and 0 <= raw < 1000:
        return str(raw)
    if isinstance(raw, str) and raw:
        return raw
    s.problem(key, raw, rule)
    return None


def _buses(s: Section) -> dict[str, str]:
    """The ``buses:`` mapping, bus name -> log channel (its problems in ``s``)."""
    from tireforce.can.input_frames import channel_aliases  # noqa: PLC0415 - imports this

    if not s.has("buses"):
        return {}
    rule = TOP_KEYS["buses"].rule
    if s.has("log_channel"):
        s.problem("buses", s.data["buses"], "give either buses: (several buses, each message's "
                  "bus: in messages:) or log_channel (one), not both")
        s.used.add("buses")
        return {}
    sec = s.section("buses")
    if sec is None:
        return {}
    sec.used.update(sec.data)
    out: dict[str, str] = {}
    seen: dict[str, str] = {}
    for name, raw in sec.data.items():
        if not isinstance(name, str) or not name.isidentifier():
            sec.problem(str(name), raw, "a bus name must be a word (chassis, vehicle, ...)")
            continue
        channel = _channel_name(sec, name, raw, rule)
        if channel is None:
            continue
        other = next((seen[a] for a in channel_aliases(channel) if a in seen), None)
        if other is not None:
            sec.problem(name, raw, f"the same channel as bus {other}: each bus has its own "
                        "channel")
            continue
        seen.update(dict.fromkeys(channel_aliases(channel), name))
        out[name] = channel
    if not out and not sec.data:
        s.problem("buses", sec.data, "give at least one bus, NAME: CHANNEL")
    return out


def _layout(sec: Section, key: str, ref: Any, database: Any,
            message: str | None = None) -> SignalLayout | None:
    """MESSAGE.SIGNAL (or SIGNAL within ``message``) -> its layout; a problem if absent."""
    if not isinstance(ref, str) or (message is None and ref.count(".") != 1):
        sec.problem(key, ref, "must be MESSAGE.SIGNAL" if message is None else "must be a "
                    "signal name of the message")
        return None
    msg_name, sig_name = ref.split(".") if message is None else (message, ref)
    if message is not None and "." in ref:
        msg_name, sig_name = ref.split(".", 1)
        if msg_name != message:
            sec.problem(key, ref, f"must be a signal of the same message ({message})")
            return None
    try:
        msg = database.get_message_by_name(msg_name)
    except KeyError:
        close = _close(msg_name, [m.name for m in database.messages])
        sec.problem(key, ref, f"no message {msg_name!r} in the DBC{close}")
        return None
    try:
        sig = msg.get_signal_by_name(sig_name)
    except KeyError:
        close = _close(sig_name, [x.name for x in msg.signals])
        sec.problem(key, ref, f"no signal {sig_name!r} in message {msg_name}{close}")
        return None
    try:
        return compile_signal(msg, sig)
    except LayoutError as exc:
        sec.problem(key, ref, str(exc))
        return None


def _close(name: str, options: list[str]) -> str:
    match = difflib.get_close_matches(name, options, n=1)
    return f" (did you mean {match[0]!r}?)" if match else ""


def _input(sec: Section, name: str, database: Any, vehicle: VehicleParams,
           warnings: list[ConfigProblem]) -> InputMapping | None:
    quantity, units = INPUTS[name].quantity, INPUTS[name].units
    k = INPUT_KEYS
    layout = _layout(sec, "signal", sec.get("signal"), database)
    unit = sec.text("unit", tuple(units))
    sign = _number(sec, k["sign"])
    timeout = _number(sec, k["timeout_s"])
    offset = _number(sec, k["offset"]) if sec.has("offset") else 0.0
    scale = _number(sec, k["scale"]) if sec.has("scale") else 1.0
    stuck = _number(sec, k["stuck_s"]) if sec.has("stuck_s") else math.inf
    if math.isfinite(stuck) and math.isfinite(timeout) and stuck <= timeout:
        sec.problem("stuck_s", sec.data["stuck_s"],
                    f"must be > timeout_s ({timeout:g}): a value holds until its next frame")
        stuck = math.nan
    radius = math.nan  # only a wheel speed in a linear unit has one
    linear_wheel_speed = quantity == "wheel speed" and unit in _LINEAR_SPEED
    if sec.has("radius_m"):
        if not linear_wheel_speed:
            sec.used.add("radius_m")
            if unit:  # (an unknown unit is a problem of its own)
                sec.problem("radius_m", sec.data["radius_m"], "only for a wheel speed in a "
                            "linear unit (" + ", ".join(_LINEAR_SPEED) + f"), not {unit!r}")
        else:
            radius = _number(sec, k["radius_m"])
    elif linear_wheel_speed:
        wheel = name.split("_")[2]  # wheel_speed_fl_radps -> fl
        radius = getattr(vehicle.rolling_radius_m, wheel)
    lo = hi = math.nan
    explicit_range = sec.has("range")
    bad = False  # a problem that leaves no mapping
    if explicit_range:
        raw_range = sec.get("range")
        if raw_range == "none" or raw_range is None:
            lo, hi = -math.inf, math.inf
        else:
            pair = sec.numbers("range", 2, lambda v: True, "")
            if len(pair) == 2 and all(math.isfinite(v) for v in pair):
                lo, hi = pair
                if lo >= hi:
                    sec.problem("range", list(pair), "must be [lo, hi] with lo < hi")
                    bad = True
            else:
                bad = True
    flag: SignalLayout | None = None
    ok_values: tuple[int, ...] = ()
    invalid: tuple[int, ...] = ()
    active: tuple[int, ...] = ()
    if sec.has("valid") and sec.has("fault"):
        sec.problem("fault", sec.data["fault"], "give either valid or fault, not both")
    if sec.has("valid_value") and sec.has("valid_values"):
        sec.problem("valid_values", sec.data["valid_values"],
                    "give either valid_value or valid_values, not both")
        bad = True
    for key in ("valid_value", "valid_values"):
        if sec.has(key) and not sec.has("valid"):
            sec.problem(key, sec.data[key], "only with valid (the validity signal it is a "
                        "value of)")
            bad = True
    if sec.has("active_values") and quantity != "flag":
        sec.problem("active_values", sec.data["active_values"], "only for a flag input "
                    f"({', '.join(n for n, i in INPUTS.items() if i.quantity == 'flag')}), "
                    f"not a {quantity}")
        bad = True
    if layout is not None:
        if sec.has("valid"):
            flag = _layout(sec, "valid", sec.get("valid"), database, layout.message)
            ok_values = (1,)
            if flag is not None and sec.has("valid_value") and not sec.has("valid_values"):
                fmask = flag.mask
                v = sec.number("valid_value", lambda x: x == int(x) and 0 <= x <= fmask,
                               f"must be a whole number in [0, {flag.mask}] (a raw value of "
                               f"{flag.name}, {flag.length} bits)")
                ok_values = (int(v),) if math.isfinite(v) else (1,)
                bad = bad or not math.isfinite(v)
            elif flag is not None and sec.has("valid_values"):
                codes = _raw_codes(sec, "valid_values", flag, unsigned=True)
                ok_values = codes or (1,)
                bad = bad or codes is None
        elif sec.has("fault"):
            flag = _layout(sec, "fault", sec.get("fault"), database, layout.message)
        if math.isnan(lo):  # the DBC's range, unless it is the "unspecified" [0|0]
            dmin, dmax = layout.minimum, layout.maximum
            if dmin is None or dmax is None or dmin >= dmax:
                lo, hi = -math.inf, math.inf
            else:
                lo, hi = dmin, dmax
        elif explicit_range and not bad and math.isfinite(lo):
            a, b = _span(layout)
            if hi < a or lo > b:
                sec.problem("range", [lo, hi], f"no raw value of {layout.message}."
                            f"{layout.name} decodes into it (the signal spans [{a:g}, {b:g}]"
                            f"{' ' + layout.unit if layout.unit else ''})")
                bad = True
        if sec.has("invalid_values"):
            codes = _raw_codes(sec, "invalid_values", layout)
            invalid = codes or ()
            bad = bad or codes is None
        if sec.has("active_values") and quantity == "flag":
            codes = _raw_codes(sec, "active_values", layout)
            active = codes or ()
            bad = bad or codes is None
            if codes and set(codes) & set(invalid):
                sec.problem("active_values", sec.data["active_values"],
                            "must not share a value with invalid_values")
                bad = True
        if name in SIGNED_INPUTS:
            _warn_unsigned(sec, name, layout, lo, hi, explicit_range, warnings)
    sec.used.update(("valid_value", "valid_values", "invalid_values", "active_values"))
    if layout is None:  # valid/fault name signals of a message that is not known: not checked
        sec.used.update(("valid", "fault"))
    sec.finish(INPUT_KEYS)
    unit_ok = isinstance(sec.data.get("unit"), str) and sec.data["unit"] in units  # "" is one
    if layout is None or not unit_ok or not all(math.isfinite(v)
                                                 for v in (sign, timeout, offset, scale)) \
            or math.isnan(stuck) or bad:
        return None
    if sec.has("radius_m") and not math.isfinite(radius):
        return None
    factor = sign * units[unit] * scale
    if linear_wheel_speed:
        factor /= radius  # omega = v / r_conversion
    return InputMapping(name=name, layout=layout, factor=factor, offset=offset, range_lo=lo,
                        range_hi=hi, timeout_s=timeout, flag=flag,
                        flag_ok_value=ok_values[0] if ok_values else None,
                        stuck_s=stuck, radius_m=radius if linear_wheel_speed else None,
                        invalid_raw=invalid, active_raw=active, flag_ok_values=ok_values,
                        scale=scale)


def _span(lay: SignalLayout) -> tuple[float, float]:
    """The physical values a signal's raw codes decode to, [lowest, highest]."""
    a = lay.raw_min * lay.scale + lay.offset
    b = lay.raw_max * lay.scale + lay.offset
    return (a, b) if a <= b else (b, a)


def _raw_codes(sec: Section, key: str, lay: SignalLayout,
               unsigned: bool = False) -> tuple[int, ...] | None:
    """A list of the signal's raw codes (whole numbers, as in the frame: before the DBC's
    scale and offset; a signed signal's either as its bit pattern, 0x8000, or its value,
    -32768) -> as the decoder reads them (signed for a signed signal); None: a problem."""
    raw = sec.get(key)
    signed = lay.signed and not unsigned
    lowest, highest = (lay.raw_min, lay.raw_max) if signed else (0, lay.mask)
    what = (f"{lay.message}.{lay.name}: {lay.length} bits, "
            + ("signed" if signed else "unsigned") + f", {lowest}..{highest}"
            + (f" or 0..0x{lay.mask:X}" if signed else ""))
    if not isinstance(raw, list) or not raw or any(
            isinstance(v, bool) or not isinstance(v, int) for v in raw):
        sec.problem(key, raw, f"must be a list of whole numbers, raw values of the signal "
                    f"before its scale and offset, e.g. [0x{lay.mask:X}] ({what})")
        return None
    codes = []
    for v in raw:
        code = v - (lay.mask + 1) if signed and highest < v <= lay.mask else v
        if not lowest <= code <= highest:
            sec.problem(key, raw, f"{v} is not a raw value of {what}")
            return None
        codes.append(code)
    return tuple(sorted(set(codes)))


def _warn_unsigned(sec: Section, name: str, lay: SignalLayout, lo: float, hi: float,
                   explicit: bool, warnings: list[ConfigProblem]) -> None:
    """A signed quantity whose signal or DBC range cannot take one of the signs."""
    a, b = _span(lay)
    ref = f"{lay.message}.{lay.name}"
    unit = f" {lay.unit}" if lay.unit else ""
    if a >= 0.0 or b <= 0.0:
        warnings.append(ConfigProblem(sec.file, sec.key("signal"), repr(ref), (
            f"{name} takes either sign, but the signal can only be "
            f"{'>= 0' if a >= 0.0 else '<= 0'} ([{a:g}, {b:g}]{unit}: "
            f"{'unsigned' if not lay.signed else 'signed'}, offset {lay.offset:g} in the DBC): "
            "is the DBC's sign (@1- / @1+) right?")))
        return
    if explicit or not (lo >= 0.0 or hi <= 0.0):
        return
    side = "negative" if lo >= 0.0 else "positive"
    warnings.append(ConfigProblem(sec.file, sec.key("signal"), repr(ref), (
        f"the DBC's range [{lo:g}, {hi:g}]{unit} excludes {side} values: every frame with a "
        f"{side} {name} would be rejected (out_of_range); give the input its own range: "
        f"[lo, hi] (or range: none)")))


def _message_checks(sec: Section, name: str, database: Any) -> MessageChecks | None:
    counter = checksum = None
    spec: ChecksumSpec | None = None
    algorithm = ""
    positions: tuple[int, ...] = ()
    length = int(database.get_message_by_name(name).length)
    if sec.has("counter"):
        counter = _layout(sec, "counter", sec.get("counter"), database, name)
    ok = True
    if sec.has("checksum"):
        c = sec.section("checksum")
        ok = False
        if c is not None:
            spec, algorithm = _checksum_spec(c, length)
            where = _checksum_place(c, name, database, length, spec)
            if where is not None:
                checksum, positions = where
            c.finish(CHECKSUM_KEYS)
            ok = spec is not None and bool(positions)
            if ok and spec is not None:
                covered = spec.covered(length, positions)
                if spec.last is not None and spec.last >= length:
                    c.problem("bytes", c.data.get("bytes"), f"the message has {length} bytes "
                              f"(0-{length - 1})")
                    ok = False
                elif not covered:
                    c.problem("bytes", c.data.get("bytes"), "covers no data byte")
                    ok = False
    good = 1
    if sec.has("good_frames"):
        g = _number(sec, MESSAGE_RULES["good_frames"])
        good = int(g) if math.isfinite(g) else 1
    elif sec.has("checksum") or sec.has("counter"):
        good = GOOD_FRAMES
    sec.finish(MESSAGE_KEYS)
    if (sec.has("counter") and counter is None) or not ok:
        return None
    return MessageChecks(counter=counter, checksum=checksum, checksum_algorithm=algorithm,
                         checksum_spec=spec, checksum_positions=positions, good_frames=good)


def _checksum_spec(c: Section, length: int) -> tuple[ChecksumSpec | None, str]:
    """The checksum's parameters: a preset (``algorithm``) or ``crc:`` / ``sum:``, and
    ``bytes``, ``frame_id``, ``frame_id_bytes``, ``frame_id_order``, ``length``."""
    given = [k for k in ("algorithm", "crc", "sum") if c.has(k)]
    if len(given) != 1:
        c.problem("algorithm", given or "missing", "give one of algorithm (a preset: "
                  + ", ".join(PRESETS) + "), crc: {width, poly, init, reflect_in, "
                  "reflect_out, xor_out} or sum: {width, init, xor_out}")
        c.used.update(("algorithm", "crc", "sum"))
        return None, ""
    spec: ChecksumSpec | None = None
    name = given[0]
    if name == "algorithm":
        algorithm = c.text("algorithm", tuple(PRESETS))
        if not algorithm:
            return None, ""
        spec = PRESETS[algorithm]
    else:
        p = c.section(name)
        if p is None:
            return None, ""
        algorithm = name
        width = _number(p, PARAM_RULES["width"])
        w = int(width) if math.isfinite(width) else 8
        top = (1 << w) - 1

        def word(key: str, default: int, required: bool = False) -> int:
            if not p.has(key) and not required:
                p.used.add(key)
                return default
            v = p.number(key, lambda x: x == int(x) and 0 <= x <= top,
                         f"must be a whole number in [0, 0x{top:X}] (the width's bits)")
            return int(v) if math.isfinite(v) else -1

        def flag(key: str) -> bool:
            if not p.has(key):
                p.used.add(key)
                return False
            return bool(p.flag(key))

        if name == "crc":
            poly = word("poly", 0, required=True)
            init, xor_out = word("init", 0), word("xor_out", 0)
            refin, refout = flag("reflect_in"), flag("reflect_out")
            p.finish(PARAM_RULES)
            if not math.isfinite(width) or min(poly, init, xor_out) < 0:
                return None, ""
            if not poly & 1:
                p.problem("poly", poly, "must be odd (the catalogue's poly, without the top bit)")
                return None, ""
            spec = ChecksumSpec("crc", w, poly=poly, init=init, reflect_in=refin,
                                reflect_out=refout, xor_out=xor_out)
        else:
            init, xor_out = word("init", 0), word("xor_out", 0)
            p.finish(("width", "init", "xor_out"))
            if not math.isfinite(width) or min(init, xor_out) < 0:
                return None, ""
            spec = ChecksumSpec("sum", w, init=init, xor_out=xor_out)
    changes: dict[str, Any] = {}
    if c.has("bytes"):
        rule = CHECKSUM_RULES["bytes"]
        pair = c.numbers("bytes", 2, rule.test or (lambda v: True), rule.rule)
        if len(pair) == 2 and all(math.isfinite(v) for v in pair):
            if pair[0] > pair[1]:
                c.problem("bytes", list(pair), "must be [first, last] with first <= last")
                return None, ""
            changes["first"], changes["last"] = int(pair[0]), int(pair[1])
        else:
            return None, ""
    if c.has("frame_id"):
        mode = c.text("frame_id", ID_MODES)
        if not mode:
            return None, ""
        changes["frame_id"] = mode
    if c.has("frame_id_bytes"):
        n = _number(c, CHECKSUM_RULES["frame_id_bytes"])
        if not math.isfinite(n):
            return None, ""
        changes["frame_id_bytes"] = int(n)
    if c.has("frame_id_order"):
        order = c.text("frame_id_order", ("little", "big"))
        if not order:
            return None, ""
        changes["frame_id_order"] = order
    if c.has("length"):
        with_length = c.flag("length")
        if with_length is None:
            return None, ""
        changes["length"] = with_length
    return (replace(spec, **changes) if changes and spec is not None else spec), algorithm


def _checksum_place(c: Section, name: str, database: Any, length: int,
                    spec: ChecksumSpec | None) -> tuple[SignalLayout | None,
                                                        tuple[int, ...]] | None:
    """Where the checksum is: a DBC ``signal`` of whole bytes, or ``byte`` (an 8-bit
    checksum the DBC does not declare); its byte indices, most significant first."""
    width = spec.width if spec is not None else 8
    if c.has("signal") == c.has("byte"):
        c.problem("signal", c.data.get("signal", "missing"), "give either signal (a DBC "
                  "signal of the message) or byte (the index of an 8-bit checksum)")
        c.used.update(("signal", "byte"))
        return None
    if c.has("byte"):
        b = c.number("byte", lambda v: v == int(v) and 0 <= v < length,
                     f"must be a byte index of the {length}-byte message (0-{length - 1})")
        if not math.isfinite(b):
            return None
        if width != 8:
            c.problem("byte", int(b), f"a {width}-bit checksum needs its signal")
            return None
        return None, (int(b),)
    lay = _layout(c, "signal", c.get("signal"), database, name)
    if lay is None:
        return None
    if lay.length != width or lay.shift % 8:
        whole = "one whole byte" if width == 8 else "two whole bytes"
        c.problem("signal", c.data.get("signal"), f"must be {whole} (a {width}-bit checksum; "
                  f"the signal has {lay.length} bits from bit {lay.shift})")
        return None
    lsb = lay.shift // 8
    if lay.big_endian:  # byte i is bits 8 (L - 1 - i) of the big-endian integer
        index = length - 1 - lsb
        return lay, tuple(range(index - width // 8 + 1, index + 1))
    return lay, tuple(range(lsb + width // 8 - 1, lsb - 1, -1))


def _check_torque_source(sec: Section, inputs: dict[str, InputMapping],
                         vehicle: VehicleParams) -> None:
    """The torque inputs must be those of the vehicle's drive: all of them, or none
    (degraded mode); any other torque input is a problem that names the right ones."""
    drive = vehicle.drive
    source = drive.torque_source
    needed = torque_inputs(drive)
    need_text = " and ".join(needed)
    every = [n for names in TORQUE_INPUTS.values() for n in names]
    for name in every:
        if name in sec.data and name not in needed:
            sec.problem(name, sec.data[name], f"the vehicle's drive is {drive.layout} with "
                        f"torque_source {source!r}: map {need_text} instead")
    mine = [n for n in needed if n in sec.data]
    if mine and len(mine) != len(needed):
        missing = next(n for n in needed if n not in sec.data)
        sec.problem(missing, "missing", f"torque_source {source!r} needs "
                    f"{need_text} (or none of them: degraded mode)")


_FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


def _check_lengths(s: Section, database: Any, used: set[str], isec: Section | None) -> None:
    """Each message an input comes from must have a length a frame can have (0-8 bytes
    classic, a CAN FD length for an FD message): the decoder takes only frames of exactly
    the DBC's length, so any other would reject every frame (``wrong_length``)."""
    for name in sorted(used):
        msg = database.get_message_by_name(name)
        length = int(msg.length)
        fd = message_is_fd(msg)
        if (fd and length in _FD_LENGTHS) or (not fd and 0 <= length <= 8):
            continue
        rule = ("a CAN FD frame has 0-8, 12, 16, 20, 24, 32, 48 or 64 bytes" if fd else
                "a classic CAN frame has at most 8 bytes")
        where = isec if isec is not None else s
        first = next((n for n, v in where.data.items() if isinstance(v, dict)
                      and str(v.get("signal", "")).split(".")[0] == name), "")
        s.problems.append(ConfigProblem(
            s.file, f"{where.prefix}{first}.signal" if first else "dbc",
            f"{name}", f"message {name} is {length} bytes long in {s.data.get('dbc')}: {rule}, "
            "so every frame would be rejected"))
