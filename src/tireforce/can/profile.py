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
(a signal of the same message that is ``valid_value``, default 1, when the value is valid)
or ``fault`` (a signal of the same message that is non-zero on a fault), and ``stuck_s``: the
input counts as missing once its decoded value has not changed for that long while its
frames keep coming (a sensor frozen behind a live counter and checksum). Only for signals
whose noise moves them every few frames (an IMU's accelerations): a coarse steering angle
or a quantised yaw rate is constant for seconds on a straight road.

value_SI = sign * (raw * scale + dbc_offset - offset) * unit_factor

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
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tireforce.can.checksums import ALGORITHMS
from tireforce.can.dbcfile import DbcError, load_dbc
from tireforce.can.signals import LayoutError, SignalLayout, compile_signal
from tireforce.config import ConfigError, ConfigProblem, Section, read_yaml_mapping
from tireforce.params import DriveLayout, VehicleParams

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
    "torque_rl_nm": ("torque", _TORQUE),
    "torque_rr_nm": ("torque", _TORQUE),
    "axle_torque_front_nm": ("torque", _TORQUE),
    "axle_torque_rear_nm": ("torque", _TORQUE),
    "engine_torque_nm": ("torque", _TORQUE),
    "gear": ("count", _COUNT),
    "brake_active": ("flag", _FLAG),
    "brake_pressure_bar": ("pressure", _PRESSURE),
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


@dataclass(frozen=True)
class MessageChecks:
    counter: SignalLayout | None
    checksum: SignalLayout | None
    checksum_algorithm: str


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
    s = Section(file, data, "", problems)
    dbc_name = s.text("dbc")
    strict = s.data.get("dbc_strict", True)
    s.used.add("dbc_strict")
    if not isinstance(strict, bool):
        s.problem("dbc_strict", strict, "must be true or false")
        strict = True
    channel = None
    if s.has("log_channel"):
        channel = s.text("log_channel") or None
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
                    mapping = _input(sub, name, database, vehicle)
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
    return Profile(path=path, dbc_path=dbc_path, database=database, log_channel=channel,
                   inputs=inputs, checks=checks)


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


def _input(sec: Section, name: str, database: Any, vehicle: VehicleParams) -> InputMapping | None:
    quantity, units = INPUTS[name]
    layout = _layout(sec, "signal", sec.get("signal"), database)
    unit = sec.text("unit", tuple(units))
    sign = sec.number("sign", lambda v: v in (1.0, -1.0), "must be 1 or -1")
    timeout = sec.number("timeout_s", lambda v: 0.0 < v <= 10.0, "must be in (0, 10] s")
    offset = sec.number("offset", required=False) if sec.has("offset") else 0.0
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
    if sec.has("range"):
        raw_range = sec.get("range")
        if raw_range == "none" or raw_range is None:
            lo, hi = -math.inf, math.inf
        else:
            pair = sec.numbers("range", 2, lambda v: True, "")
            if len(pair) == 2 and all(math.isfinite(v) for v in pair):
                lo, hi = pair
                if lo >= hi:
                    sec.problem("range", list(pair), "must be [lo, hi] with lo < hi")
    flag: SignalLayout | None = None
    ok_value: int | None = None
    if sec.has("valid") and sec.has("fault"):
        sec.problem("fault", sec.data["fault"], "give either valid or fault, not both")
    if layout is not None:
        if sec.has("valid"):
            flag = _layout(sec, "valid", sec.get("valid"), database, layout.message)
            ok_value = 1
            if sec.has("valid_value"):
                v = sec.number("valid_value", lambda x: x == int(x), "must be an integer")
                ok_value = int(v) if math.isfinite(v) else 1
        elif sec.has("fault"):
            flag = _layout(sec, "fault", sec.get("fault"), database, layout.message)
        if math.isnan(lo):  # the DBC's range, unless it is the "unspecified" [0|0]
            dmin, dmax = layout.minimum, layout.maximum
            if dmin is None or dmax is None or dmin >= dmax:
                lo, hi = -math.inf, math.inf
            else:
                lo, hi = dmin, dmax
    sec.used.add("valid_value")
    if layout is None:  # valid/fault name signals of a message that is not known: not checked
        sec.used.update(("valid", "fault"))
    sec.finish()
    unit_ok = isinstance(sec.data.get("unit"), str) and sec.data["unit"] in units  # "" is one
    if layout is None or not unit_ok or not all(math.isfinite(v)
                                                 for v in (sign, timeout, offset)) \
            or math.isnan(stuck):
        return None
    if sec.has("radius_m") and not math.isfinite(radius):
        return None
    factor = sign * units[unit]
    if linear_wheel_speed:
        factor /= radius  # omega = v / r_conversion
    return InputMapping(name=name, layout=layout, factor=factor, offset=offset, range_lo=lo,
                        range_hi=hi, timeout_s=timeout, flag=flag, flag_ok_value=ok_value,
                        stuck_s=stuck, radius_m=radius if linear_wheel_speed else None)


def _message_checks(sec: Section, name: str, database: Any) -> MessageChecks | None:
    counter = checksum = None
    algorithm = ""
    if sec.has("counter"):
        counter = _layout(sec, "counter", sec.get("counter"), database, name)
    if sec.has("checksum"):
        c = sec.section("checksum")
        if c is not None:
            checksum = _layout(c, "signal", c.get("signal"), database, name)
            algorithm = c.text("algorithm", tuple(ALGORITHMS))
            c.finish()
            if checksum is not None and (checksum.length != 8 or checksum.shift % 8):
                c.problem("signal", c.data.get("signal"), "must be one whole byte")
                checksum = None
    sec.finish()
    if (sec.has("counter") and counter is None) or (sec.has("checksum") and checksum is None):
        return None
    if sec.has("checksum") and not algorithm:
        return None
    return MessageChecks(counter=counter, checksum=checksum, checksum_algorithm=algorithm)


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
        fd = bool(msg.is_fd)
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
