"""Signal profiles: which DBC signal carries each estimator input, and how to convert it.

A profile (YAML, under ``config/profiles/``) makes a new vehicle a matter of configuration::

    dbc: ../../dbc/tireforce_inputs.dbc     # relative to the profile
    dbc_strict: true                        # cantools' strict loading
    log_channel: can0                       # optional: replay only frames of this channel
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
in its degraded mode (see the README), without a brake signal the outputs that need "no
friction braking" are invalid.
"""

from __future__ import annotations

import difflib
import logging
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from tireforce.can.checksums import ID_MODES, PRESETS, ChecksumSpec
from tireforce.can.dbcfile import DbcError, load_dbc, message_is_fd
from tireforce.can.signals import LayoutError, SignalLayout, compile_signal
from tireforce.config import ConfigError, ConfigProblem, Section, read_yaml_mapping
from tireforce.params import VehicleParams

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

INPUTS: dict[str, tuple[str, dict[str, float]]] = {
    "yaw_rate_radps": ("angular rate", _RATE),
    "ax_mps2": ("acceleration", _ACCEL),
    "ay_mps2": ("acceleration", _ACCEL),
    "steering_wheel_angle_rad": ("angle", _ANGLE),
    "wheel_speed_fl_radps": ("wheel speed", _RATE | _LINEAR_SPEED),
    "wheel_speed_fr_radps": ("wheel speed", _RATE | _LINEAR_SPEED),
    "wheel_speed_rl_radps": ("wheel speed", _RATE | _LINEAR_SPEED),
    "wheel_speed_rr_radps": ("wheel speed", _RATE | _LINEAR_SPEED),
    "torque_fl_nm": ("torque", _TORQUE),
    "torque_fr_nm": ("torque", _TORQUE),
    "engine_torque_nm": ("torque", _TORQUE),
    "gear": ("count", _COUNT),
    "brake_active": ("flag", _FLAG),
    "brake_pressure_bar": ("pressure", _PRESSURE),
    "brake_torque_fl_nm": ("brake torque", _TORQUE),
    "brake_torque_fr_nm": ("brake torque", _TORQUE),
    "brake_torque_rl_nm": ("brake torque", _TORQUE),
    "brake_torque_rr_nm": ("brake torque", _TORQUE),
    "gnss_speed_mps": ("speed", _LINEAR_SPEED),
}
"""Every input a profile can map (names of :class:`EstimatorInputs`), its quantity, units."""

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

TORQUE_INPUTS = {"measured": ("torque_fl_nm", "torque_fr_nm"),
                 "engine": ("engine_torque_nm", "gear")}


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

MESSAGE_KEYS = ("counter", "checksum", "good_frames")
CHECKSUM_KEYS = ("signal", "byte", "algorithm", "crc", "sum", "bytes", "frame_id",
                 "frame_id_bytes", "frame_id_order", "length")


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
        s.problem("dbc_strict", strict, "must be true or false")
        strict = True
    channel = None
    if s.has("log_channel"):
        raw_channel = s.get("log_channel")
        if isinstance(raw_channel, int) and not isinstance(raw_channel, bool) \
                and 0 <= raw_channel < 1000:
            channel = str(raw_channel)  # an ASC or BLF channel number (0-based)
        elif isinstance(raw_channel, str) and raw_channel:
            channel = raw_channel
        else:
            s.problem("log_channel", raw_channel, "must be a channel name (can0) or an ASC "
                      "or BLF channel number (0, 1, ...; can0 and 0 are the same channel)")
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
    msec = s.section("messages", required=False)
    isec = s.section("inputs")
    if database is not None:
        if msec is not None:
            for name in list(msec.data):
                sub = msec.section(name)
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
        isec.used.update(n for n in isec.data if n in INPUTS)
        isec.finish()
    if msec is not None:
        msec.finish()
    s.finish()
    used_messages = {m.layout.message for m in inputs.values()}
    if database is not None:
        _check_lengths(s, database, used_messages, isec)
    for name in checks:
        if name not in used_messages and msec is not None:
            msec.problem(name, msec.data[name], "no mapped input comes from this message")
    if problems or database is None:
        raise ConfigError(problems)
    for warning in warnings:
        log.warning("%s", warning)
    return Profile(path=path, dbc_path=dbc_path, database=database, log_channel=channel,
                   inputs=inputs, checks=checks, warnings=tuple(warnings))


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
    quantity, units = INPUTS[name]
    layout = _layout(sec, "signal", sec.get("signal"), database)
    unit = sec.text("unit", tuple(units))
    sign = sec.number("sign", lambda v: v in (1.0, -1.0), "must be 1 or -1")
    timeout = sec.number("timeout_s", lambda v: 0.0 < v <= 10.0, "must be in (0, 10] s")
    offset = sec.number("offset", required=False) if sec.has("offset") else 0.0
    scale = (sec.number("scale", lambda v: 0.0 < v <= 1000.0, SCALE_RULE)
             if sec.has("scale") else 1.0)
    stuck = (sec.number("stuck_s", lambda v: 0.0 < v <= 600.0, "must be in (0, 600] s")
             if sec.has("stuck_s") else math.inf)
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
            radius = sec.number("radius_m", lambda v: 0.1 <= v <= 1.0,
                                "must be in [0.1, 1] m (the sender's conversion radius)")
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
                    f"({', '.join(n for n, (q, _) in INPUTS.items() if q == 'flag')}), "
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
    sec.finish()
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


SCALE_RULE = ("must be in (0, 1000]: a multiplier on the decoded value (0.5: one wheel's "
              "half of an axle's torque); sign gives the direction")

SIGNED_INPUTS = frozenset({"yaw_rate_radps", "ax_mps2", "ay_mps2", "steering_wheel_angle_rad",
                           "torque_fl_nm", "torque_fr_nm", "engine_torque_nm"})
"""Inputs whose quantity takes either sign: ``check-config`` warns where the signal or its
DBC range cannot give one of them (every right turn dropped as out of range)."""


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
        g = sec.number("good_frames", lambda v: v == int(v) and 1 <= v <= 100,
                       "must be a whole number in [1, 100]")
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
        width = p.number("width", lambda v: v in (8, 16), "must be 8 or 16")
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
            p.finish()
            if not math.isfinite(width) or min(poly, init, xor_out) < 0:
                return None, ""
            if not poly & 1:
                p.problem("poly", poly, "must be odd (the catalogue's poly, without the top bit)")
                return None, ""
            spec = ChecksumSpec("crc", w, poly=poly, init=init, reflect_in=refin,
                                reflect_out=refout, xor_out=xor_out)
        else:
            init, xor_out = word("init", 0), word("xor_out", 0)
            p.finish()
            if not math.isfinite(width) or min(init, xor_out) < 0:
                return None, ""
            spec = ChecksumSpec("sum", w, init=init, xor_out=xor_out)
    changes: dict[str, Any] = {}
    if c.has("bytes"):
        pair = c.numbers("bytes", 2, lambda v: v == int(v) and 0 <= v < 64,
                         "must be a byte index in [0, 63]")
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
        n = c.number("frame_id_bytes", lambda v: v in (1, 2, 4), "must be 1, 2 or 4")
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
    source = vehicle.drive.torque_source
    other = "engine" if source == "measured" else "measured"
    for name in TORQUE_INPUTS[other]:
        if name in sec.data:
            sec.problem(name, sec.data[name], f"the vehicle's torque_source is {source!r}: "
                        f"map {' and '.join(TORQUE_INPUTS[source])} instead")
    mine = [n for n in TORQUE_INPUTS[source] if n in sec.data]
    if mine and len(mine) != len(TORQUE_INPUTS[source]):
        missing = next(n for n in TORQUE_INPUTS[source] if n not in sec.data)
        sec.problem(missing, "missing", f"torque_source {source!r} needs "
                    f"{' and '.join(TORQUE_INPUTS[source])} (or none of them: degraded mode)")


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
