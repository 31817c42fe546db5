"""What ``tireforce run`` runs with: the bus from the command line and the configuration,
the options of a run, and the rules a live run adds to the configuration's."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from tireforce.bus import CANFD_MTU, valid_bus_options
from tireforce.can.dbcfile import message_is_fd
from tireforce.can.input_frames import EXTENDED_KEY
from tireforce.can.profile import Profile
from tireforce.config import RESERVED_BUS_OPTIONS, ConfigError, ConfigProblem
from tireforce.daemon.reader import QUEUE_SIZE
from tireforce.daemon.scheduler import step_us
from tireforce.params import BusOption, BusParams, TireforceConfig

log = logging.getLogger(__name__)

SEND_TIMEOUT_S = 0.002
"""How long one estimate frame may wait for room in the transmit buffer."""
STATS_INTERVAL_S = 10.0
WHERE = "tireforce run"
"""Names the command line in error lines."""


@dataclass(frozen=True)
class RunOptions:
    bus: BusParams
    csv_path: Path | None = None
    out_log_path: Path | None = None
    in_log_path: Path | None = None
    stats_interval_s: float = STATS_INTERVAL_S
    send_timeout_s: float = SEND_TIMEOUT_S
    queue_size: int = QUEUE_SIZE
    buses: tuple[tuple[str, BusParams], ...] = ()
    """A profile with ``buses:``: each of its buses by name (one reader each); ``bus`` is
    then the one of :attr:`estimates_bus`. Empty: the one bus ``bus``."""
    estimates_bus: str = ""
    socketcan_io: str = "raw"
    """``raw``: a socketcan bus is read and written through its raw socket
    (:mod:`tireforce.daemon.rawcan`, one bus only); ``python-can``: through python-can."""
    """The bus of :attr:`buses` the estimate frames are sent on."""


def resolve_buses(config: TireforceConfig, profile: Profile, given: Sequence[str],
                  estimates_bus: str | None, one_bus: bool
                  ) -> tuple[tuple[tuple[str, BusParams], ...], str]:
    """The buses of a profile with ``buses:``: the top-level file's ``bus: buses:`` with
    each ``--bus NAME=INTERFACE:CHANNEL`` replacing that bus's entry (its bitrate and
    options too: those of another interface), and the estimates' bus (``--estimates-bus``
    over ``bus: estimates:``). Every bus of the profile needs one, explicitly; ``one_bus``:
    --interface, --channel, --bitrate or --bus-option was given (for one bus only).

    :raises ConfigError: one line per problem, what to write."""
    problems: list[ConfigProblem] = []
    names = list(profile.buses)
    if not names:
        if given or estimates_bus is not None or config.buses:
            what = ("--bus" if given else "--estimates-bus" if estimates_bus is not None
                    else f"bus.buses of {config.path}")
            problems.append(ConfigProblem(WHERE, what, "", (
                f"the profile {profile.path} has one bus (no buses:): give --interface and "
                "--channel, or a bus: section with interface and channel")))
        if problems:
            raise ConfigError(problems)
        return (), ""
    if one_bus:
        problems.append(ConfigProblem(WHERE, "--interface/--channel", "", (
            f"the profile {profile.path} has buses ({', '.join(names)}): give --bus "
            f"NAME=INTERFACE:CHANNEL for each (e.g. --bus {names[0]}=socketcan:can0), or "
            "bus: buses: in the top-level file")))
    buses = dict(config.buses)
    for item in given:
        name, sep, rest = item.partition("=")
        interface, sep2, channel = rest.partition(":")
        if not sep or not sep2 or not interface or not channel:
            problems.append(ConfigProblem(WHERE, "--bus", repr(item),
                                          "must be NAME=INTERFACE:CHANNEL, e.g. "
                                          f"{names[0]}=socketcan:can0"))
            continue
        buses[name] = BusParams(interface=interface, channel=channel)
    for name in buses:
        if name not in names:
            problems.append(ConfigProblem(WHERE, f"--bus {name} (or bus.buses.{name})", "",
                                          f"not a bus of the profile {profile.path} (its "
                                          f"buses: {', '.join(names)})"))
    for name in names:
        if name not in buses:
            problems.append(ConfigProblem(WHERE, f"bus {name}", "missing", (
                f"give --bus {name}=INTERFACE:CHANNEL or bus: buses: {name}: {{interface, "
                f"channel}} in {config.path}")))
    chosen = estimates_bus if estimates_bus is not None else config.estimates_bus
    if chosen is None and len(names) == 1:
        chosen = names[0]
    if chosen is None:
        problems.append(ConfigProblem(WHERE, "--estimates-bus", "missing", (
            f"give the bus the estimate frames are sent on: --estimates-bus NAME or bus: "
            f"estimates: NAME in {config.path} (one of {', '.join(names)})")))
    elif chosen not in names:
        problems.append(ConfigProblem(WHERE, "--estimates-bus", repr(chosen),
                                      f"must be one of the profile's buses: {', '.join(names)}"))
    seen: dict[tuple[str, str], str] = {}
    for name in names:
        p = buses.get(name)
        if p is None:
            continue
        key = (p.interface, p.channel)
        if key in seen:
            problems.append(ConfigProblem(WHERE, f"bus {name}", f"{p.interface}:{p.channel}",
                                          f"the same bus as {seen[key]}: each bus has its own"))
        seen[key] = name
        valid = valid_bus_options(p.interface) if p.options else None
        for key_name, _ in p.options:
            if valid is not None and key_name not in valid:
                problems.append(ConfigProblem(str(config.path), f"bus.buses.{name}.options."
                                              f"{key_name}", "", f"not an option of "
                                              f"python-can's {p.interface} interface"))
    if problems:
        raise ConfigError(problems)
    assert chosen is not None  # noqa: S101 -- checked
    return tuple((name, buses[name]) for name in names), chosen


def resolve_bus(config: TireforceConfig, interface: str | None, channel: str | None,
                bitrate_bps: int | None, options: Sequence[str] = ()) -> BusParams:
    """The bus from the command line over the configuration's ``bus:`` section.

    An ``interface`` other than the section's drops the whole section (its channel,
    bitrate and options belong to the other interface). ``options`` are ``KEY=VALUE``
    strings, VALUE a YAML scalar. With neither a section nor ``interface`` and ``channel``
    there is no bus: a :class:`ConfigError`, one line."""
    base = config.bus
    other: BusParams | None = None
    if base is not None and interface is not None and interface != base.interface:
        log.info("--interface %s: the bus section of %s (%s) is not used", interface,
                 config.path, base.interface)
        base, other = None, base
    problems: list[ConfigProblem] = []
    extra: dict[str, BusOption] = dict(base.options) if base is not None else {}
    given: set[str] = set()  # the keys of --bus-option (the others are bus.options')
    for item in options:
        key, sep, text = item.partition("=")
        if not sep or not key.isidentifier():
            problems.append(ConfigProblem(WHERE, "--bus-option", repr(item), "must be KEY=VALUE"))
            continue
        if key in RESERVED_BUS_OPTIONS:
            problems.append(ConfigProblem(WHERE, f"--bus-option {key}", repr(text),
                                          "set by tireforce (--interface, --channel, "
                                          "--bitrate), not an option"))
            continue
        try:
            value = yaml.safe_load(text) if text else ""
        except yaml.YAMLError:
            value = text
        if not isinstance(value, str | int | float | bool):
            problems.append(ConfigProblem(WHERE, f"--bus-option {key}", repr(text),
                                          "must be a string, number or boolean"))
            continue
        extra[key] = value
        given.add(key)
    final_interface = interface if interface is not None else (base.interface if base else None)
    final_channel = channel if channel is not None else (base.channel if base else None)
    if other is not None and final_channel is None:
        problems.append(ConfigProblem(
            WHERE, "--interface", repr(interface), f"the bus section of {config.path} is for "
            f"{other.interface}: give --channel (and --bitrate, --bus-option) too"))
    elif final_interface is None or final_channel is None:
        missing = " and ".join(name for name, v in (("--interface", final_interface),
                                                    ("--channel", final_channel)) if v is None)
        problems.append(ConfigProblem(
            str(config.path), "bus", "missing",
            f"no bus: give {missing} or a bus: section with interface and channel"))
    if final_interface is not None and extra:
        valid = valid_bus_options(final_interface)
        for key in [k for k in extra if valid is not None and k not in valid]:
            where = (WHERE, f"--bus-option {key}") if key in given else (
                str(config.path), f"bus.options.{key}")
            problems.append(ConfigProblem(
                where[0], where[1], "", f"not an option of python-can's {final_interface} "
                "interface (its options: " + (", ".join(sorted(valid or ())) or "none") + ")"))
    if bitrate_bps is not None and bitrate_bps <= 0:
        problems.append(ConfigProblem(WHERE, "--bitrate", str(bitrate_bps), "must be > 0"))
    if problems:
        raise ConfigError(problems)
    assert final_interface is not None and final_channel is not None  # noqa: S101 -- checked
    return BusParams(interface=final_interface, channel=final_channel,
                     bitrate_bps=bitrate_bps if bitrate_bps is not None
                     else (base.bitrate_bps if base else None),
                     options=tuple(extra.items()))


def _mtu(channel: str) -> int | None:
    """A network interface's MTU from sysfs; None where it cannot be read (no such
    interface yet: opening the bus says so)."""
    try:
        return int(Path("/sys/class/net", channel, "mtu").read_text())
    except (OSError, ValueError):
        return None


def fd_messages(config: TireforceConfig, profile: Profile,
                estimates_db: Any) -> list[tuple[str, list[str]]]:
    """The CAN FD messages the estimates send and the profile's inputs come in (by the
    DBC's attribute or, whatever the DBC says, a length over 8: opendbc's FD DBCs have no
    ``VFrameFormat``), each with what needs them."""
    used = {m.layout.message for m in profile.inputs.values()}
    return [(f"the estimates DBC {config.estimates_dbc_path}",
             [m.name for m in estimates_db.messages if message_is_fd(m)]),
            (f"the profile {profile.path}",
             [m.name for m in profile.database.messages if m.name in used
              and message_is_fd(m)])]


def with_fd(config: TireforceConfig, profile: Profile, estimates_db: Any,
            bus: BusParams) -> BusParams:
    """``bus`` opened for CAN FD (``fd: true``) where the profile or the estimates need it
    and the interface takes an ``fd`` option (SocketCAN, PCAN, Kvaser, Vector, ...; an
    interface whose options cannot be known gets it too); an ``fd`` given stays (false with
    FD frames is refused by :func:`check_runnable`). The virtual and UDP buses carry FD
    frames without it."""
    options = dict(bus.options)
    if "fd" in options or not any(frames for _, frames in
                                  fd_messages(config, profile, estimates_db)):
        return bus
    valid = valid_bus_options(bus.interface)
    if valid is not None and "fd" not in valid:
        return bus
    log.info("opening %s:%s for CAN FD (fd: true): CAN FD frames in the profile or the "
             "estimates", bus.interface, bus.channel)
    options["fd"] = True
    return BusParams(interface=bus.interface, channel=bus.channel,
                     bitrate_bps=bus.bitrate_bps, options=tuple(options.items()))


def check_runnable(config: TireforceConfig, profile: Profile, estimates_db: Any,
                   bus: BusParams | None = None) -> int:
    """The rules of a live run; returns the step in whole microseconds.

    :raises ConfigError: the sample time is not a whole number of microseconds, the
        profile uses an estimate frame's ID (the daemon would read its own frames), or the
        estimates or the profile's inputs are CAN FD frames on a bus given ``fd: false``
        or a SocketCAN interface whose MTU is not CAN FD's."""
    problems = []
    if bus is not None:
        given = dict(bus.options)
        mtu = _mtu(bus.channel) if bus.interface == "socketcan" else None
        for what, frames in fd_messages(config, profile, estimates_db):
            if frames and "fd" in given and not given["fd"]:
                problems.append(ConfigProblem(
                    str(config.path), "bus.options.fd (or --bus-option fd)", repr(given["fd"]),
                    f"{what} has CAN FD frames ({', '.join(frames)}): the bus must be "
                    "opened for CAN FD (remove fd: false: tireforce opens it with fd: true "
                    "by itself)"))
            elif frames and mtu is not None and mtu < CANFD_MTU:
                problems.append(ConfigProblem(
                    WHERE, "--channel", bus.channel,
                    f"{what} has CAN FD frames ({', '.join(frames)}): the interface's MTU is "
                    f"{mtu}, CAN FD needs {CANFD_MTU} (ip link set {bus.channel} mtu 72)"))
    dt_us = step_us(config.tuning.sample_rate_hz)
    if dt_us is None:
        problems.append(ConfigProblem(
            str(config.tuning_path), "sample_rate_hz", f"{config.tuning.sample_rate_hz:g}",
            "the live daemon needs a sample time of whole microseconds (e.g. 100, 200, 500 Hz)"))
    own = {m.frame_id | (EXTENDED_KEY if m.is_extended_frame else 0): m.name
           for m in estimates_db.messages}
    for message in profile.database.messages:
        key = message.frame_id | (EXTENDED_KEY if message.is_extended_frame else 0)
        if key in own and any(m.layout.message == message.name
                              for m in profile.inputs.values()):
            problems.append(ConfigProblem(
                str(profile.path), f"inputs ({message.name})", f"0x{message.frame_id:X}",
                f"the ID of the estimate frame {own[key]}: the daemon would read its own "
                "frames"))
    if problems or dt_us is None:
        raise ConfigError(problems)
    return dt_us
