"""The CAN bus: the one module that creates a :class:`can.BusABC`, and frames to and from it.

:func:`open_bus` opens a python-can bus from explicit arguments only (``ignore_config=True``:
no ``can.conf``, no ``CAN_*`` environment variables); a bus that cannot be opened is a
:class:`BusError`, one line. :func:`receive_filters` builds the filters that pass exactly
the frames a profile decodes. :func:`frame_to_message` and :func:`message_to_frame` convert
between python-can messages and the project's :data:`~tireforce.logs.frames.LogFrame`
tuples, and :func:`recv_frames` reads a bus as an iterator of frames, the shape the
pipeline's drivers (replay, the demo, the daemon) take.

Timestamps: a frame read from a real bus carries the interface's receive time. python-can's
``virtual`` bus replaces the timestamp of a sent message with ``time.time()`` unless the
*sending* bus was opened with ``preserve_timestamps=True`` (an interface option, passed
through :func:`open_bus`).
"""

from __future__ import annotations

import inspect
import logging
import re
import select
import socket
import sys
from collections.abc import Callable, Iterator
from typing import Any

import can
from can.interfaces import VALID_INTERFACES
from can.interfaces.socketcan import SocketcanBus
from can.interfaces.udp_multicast import UdpMulticastBus
from can.typechecking import CanFilter

from tireforce.can.input_frames import EXTENDED_KEY, InputDecoder
from tireforce.config import ConfigError, ConfigProblem
from tireforce.daemon import rawcan
from tireforce.daemon.rawcan import RawCan
from tireforce.logs.frames import (
    FLAG_BRS,
    FLAG_ERROR,
    FLAG_ESI,
    FLAG_EXTENDED,
    FLAG_FD,
    FLAG_REMOTE,
    LogFrame,
)
from tireforce.logs.readers import message_to_frame

__all__ = [
    "EXTENDED_ID_MASK",
    "STANDARD_ID_MASK",
    "BusError",
    "FixedFrames",
    "frame_to_message",
    "message_to_frame",
    "open_bus",
    "open_raw_can",
    "receive_filters",
    "recv_frames",
    "set_receive_buffer",
    "udp_endpoint",
    "valid_bus_options",
]

log = logging.getLogger(__name__)

STANDARD_ID_MASK = 0x7FF
EXTENDED_ID_MASK = 0x1FFFFFFF
_LITTLE = sys.byteorder == "little"
SO_RCVBUFFORCE = 33
"""Linux's socket option (not in Python's socket module): SO_RCVBUF beyond rmem_max."""


class BusError(ConfigError):
    """A bus could not be opened: an unknown interface, a channel that does not exist or
    cannot be opened, a missing driver. A :class:`~tireforce.config.ConfigError` (the CLI
    gives exit code 2 and one line), distinct so that a daemon can tell it apart from a bad
    configuration file (e.g. to retry an interface that is not up yet)."""

    def __init__(self, where: str, key: str, value: str, rule: str) -> None:
        super().__init__([ConfigProblem(where, key, value, rule)])


_OPEN_KWARGS = re.compile(r"kwargs\s*(?:\.get|\.pop|\[|\.items|\.keys|\.setdefault)|in kwargs")
_FACTORY_KWARGS = frozenset({"interface", "bustype", "channel", "bitrate", "can_filters",
                             "receive_own_messages", "ignore_config", "context",
                             "config_context"})


def valid_bus_options(interface: str) -> frozenset[str] | None:
    """The keyword arguments python-can's ``interface`` takes (the parameters of its bus
    class's constructor, by :func:`inspect.signature`), without those tireforce sets
    itself; None where that cannot be known, and then every option is passed on: the
    interface cannot be imported here (a vendor driver), or its constructor reads options
    out of ``**kwargs`` (kvaser, pcan, vector, ...)."""
    try:
        from can.interface import _get_class_for_interface  # noqa: PLC0415 - python-can's

        cls = _get_class_for_interface(interface)
        init = cls.__init__
        params = inspect.signature(init).parameters
        source = inspect.getsource(init)
    except Exception:  # a backend that cannot be imported: not checked
        return None
    if _OPEN_KWARGS.search(source):
        return None
    names = {n for n, p in params.items()
             if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and n != "self"}
    return frozenset(names - _FACTORY_KWARGS)


def open_bus(interface: str, channel: str, *, bitrate: int | None = None,
             receive_own_messages: bool = False, filters: list[CanFilter] | None = None,
             where: str = "bus", **options: Any) -> can.BusABC:
    """Open ``channel`` of python-can ``interface`` with exactly these arguments.

    :param bitrate: passed only when given (many interfaces take the bus as configured).
    :param filters: python-can receive filters (:func:`receive_filters`); None = every frame.
    :param where: names the source of the arguments in the error line (a configuration
        file, ``--interface``, ...).
    :param options: interface-specific keyword arguments, passed unchanged (e.g. the
        virtual bus's ``preserve_timestamps`` and ``rx_queue_size``).
    :raises BusError: the interface is unknown or the bus cannot be opened (one line).
    """
    if interface not in VALID_INTERFACES:
        raise BusError(where, "interface", repr(interface),
                       "not a python-can interface (one of: "
                       + ", ".join(sorted(VALID_INTERFACES)) + ")")
    kwargs: dict[str, Any] = dict(options)
    if bitrate is not None:
        kwargs["bitrate"] = bitrate
    try:
        bus = can.Bus(channel=channel, interface=interface, ignore_config=True,
                      receive_own_messages=receive_own_messages, can_filters=filters,
                      **kwargs)
    except Exception as exc:
        # Backends raise what they like: CanInitializationError, CanInterfaceNotImplementedError
        # (a missing driver or module), OSError (socketcan: no such device), ValueError,
        # TypeError, even NameError (kvaser without canlib). Each means: not opened.
        log.debug("opening %s channel %r failed", interface, channel, exc_info=True)
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BusError(where, f"{interface} channel", repr(channel),
                       f"cannot be opened: {reason}") from exc
    log.info("opened %s channel %r (%s)", interface, channel, bus.channel_info)
    return bus


def receive_filters(decoder: InputDecoder, bus: str | None = None) -> list[CanFilter]:
    """Filters that pass exactly the frames of the decoder's profile: one per message, the
    whole 11-bit or 29-bit ID, and the ID type (an extended frame with the bits of a
    standard ID does not pass). Sorted by ID, standard IDs first. ``bus``: only the
    messages of that bus of a profile with ``buses:``."""
    filters: list[CanFilter] = []
    for key in sorted(decoder.messages, key=lambda k: (bool(k & EXTENDED_KEY), k)):
        if bus is not None and decoder.bus_of(decoder.messages[key].name) != bus:
            continue
        extended = bool(key & EXTENDED_KEY)
        filters.append({"can_id": key & ~EXTENDED_KEY,
                        "can_mask": EXTENDED_ID_MASK if extended else STANDARD_ID_MASK,
                        "extended": extended})
    return filters


def frame_to_message(frame: LogFrame) -> can.Message:
    """The python-can message of a :data:`LogFrame` (the inverse of
    :func:`message_to_frame`; the channel ``''`` becomes None)."""
    t_s, arbitration_id, flags, data, channel = frame
    fd = bool(flags & FLAG_FD)
    return can.Message(
        timestamp=t_s, arbitration_id=arbitration_id, data=data,
        is_extended_id=bool(flags & FLAG_EXTENDED), is_remote_frame=bool(flags & FLAG_REMOTE),
        is_error_frame=bool(flags & FLAG_ERROR), is_fd=fd,
        bitrate_switch=fd and bool(flags & FLAG_BRS),
        error_state_indicator=fd and bool(flags & FLAG_ESI), channel=channel or None)
    # No check=True: it rejects negative timestamps, which a simulation's clock may have.


def recv_frames(bus: can.BusABC, timeout_s: float,
                until: Callable[[], bool]) -> Iterator[LogFrame]:
    """The frames read from ``bus`` until ``until()`` is true; it is asked before every read
    and reads wait at most ``timeout_s`` (``recv(timeout_s)``), so a quiet bus does not
    delay the stop.

    A ``None`` from ``recv`` is no proof that nothing is queued: with software filters
    (the virtual bus), frames that do not pass can use up the timeout while frames that do
    wait behind them. A source that ends must be drained by counting (see
    :mod:`tireforce.live_demo`), not by waiting for a timeout."""
    recv = bus.recv
    while not until():
        msg = recv(timeout_s)
        if msg is not None:
            yield message_to_frame(msg)


def set_receive_buffer(bus: can.BusABC, size_bytes: int) -> int | None:
    """Ask the kernel for a receive buffer of ``size_bytes`` on a SocketCAN bus's socket;
    returns the size the kernel reports (it doubles the request for its bookkeeping), or
    None for a bus without a socket of its own (virtual, udp_multicast, vendor drivers).

    ``SO_RCVBUFFORCE`` (root or CAP_NET_ADMIN) goes beyond ``net.core.rmem_max``; without
    the privilege ``SO_RCVBUF`` is capped at it (logged when the cap is below the request)."""
    sock = getattr(bus, "socket", None)
    if not isinstance(sock, socket.socket):
        return None
    return _set_rcvbuf(sock, size_bytes, str(bus.channel_info))


def _set_rcvbuf(sock: socket.socket, size_bytes: int, name: str) -> int:
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, size_bytes)
    except OSError:
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size_bytes)
        except OSError as exc:
            log.warning("cannot set the receive buffer of %s: %s", name, exc)
    got: int = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    if got < size_bytes:
        log.warning("receive buffer of %s: %d bytes, asked for %d (raise net.core.rmem_max)",
                    name, got, size_bytes)
    return got


CAN_EFF_FLAG = 0x80000000
"""Linux <linux/can.h>: the can_id bit of a 29-bit identifier."""
CANFD_BRS = 0x01
CANFD_FDF = 0x04
"""canfd_frame.flags: bit rate switch; "this is a CAN FD frame" (set by the kernel too)."""
CAN_MTU = 16
CANFD_MTU = 72
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


class UdpEndpoint:
    """python-can's ``udp_multicast`` bus's own socket, for the daemon's direct reads and
    sends (the same datagrams: python-can's msgpack of a message; python-can is the
    tests' oracle): ``socket``, ``destination`` (the group and port), ``max_buffer``, and
    the exact IDs its receive filters pass (``standard``, ``extended``; None: all)."""

    def __init__(self, sock: socket.socket, destination: Any, max_buffer: int,
                 standard: frozenset[int] | None, extended: frozenset[int] | None,
                 fd: bool) -> None:
        self.socket = sock
        self.destination = destination
        self.max_buffer = max_buffer
        self.standard = standard
        self.extended = extended
        self.fd = fd


def udp_endpoint(bus: can.BusABC) -> UdpEndpoint | None:
    """The socket of a python-can ``udp_multicast`` bus with kernel nanosecond stamps and
    exact-ID (or no) filters; None for any other bus (python-can's own path then)."""
    if not isinstance(bus, UdpMulticastBus):
        return None
    multicast = getattr(bus, "_multicast", None)
    sock = getattr(multicast, "_socket", None)
    if not isinstance(sock, socket.socket) or not getattr(multicast, "timestamp_nanosecond",
                                                          False):
        return None
    filters = bus.filters
    standard: set[int] | None = None
    extended: set[int] | None = None
    if filters:
        standard, extended = set(), set()
        for f in filters:
            ext = f.get("extended")
            mask = f["can_mask"]
            if ext is None or mask != (EXTENDED_ID_MASK if ext else STANDARD_ID_MASK):
                return None  # a general mask: python-can's own matching
            (extended if ext else standard).add(f["can_id"])
    return UdpEndpoint(sock, getattr(multicast, "_send_destination", None),
                       int(getattr(multicast, "max_buffer", 4096)),
                       None if standard is None else frozenset(standard),
                       None if extended is None else frozenset(extended),
                       bool(getattr(bus, "_can_protocol", None) is can.CanProtocol.CAN_FD))


class FixedFrames:
    """A fixed set of frames sent again and again (the daemon's estimate frames: the same
    IDs and lengths every step, the data filled in place by the encoder): ``send(bus, i,
    timeout_s)`` sends frame ``i``.

    On SocketCAN the kernel's ``can_frame``/``canfd_frame`` of each frame is built once and
    only its data is copied in at each send, then one ``select`` for room and one ``send``:
    python-can's ``send`` builds the struct anew each time (a generator to find the length,
    a logger lookup, a new ``bytes``): ``build_can_frame`` alone takes 1.9 us here, 42 us
    under the SocketCAN tier's emulated CPU, where python-can's ``send`` was 41 % of the
    daemon's step loop (cProfile of the daemon on vcan0).
    python-can's ``build_can_frame`` is the oracle (``tests/test_bus.py``); any other bus
    gets python-can's ``send`` of messages made once. Errors as python-can's:
    :class:`can.CanOperationError`, its ``error_code`` the errno."""

    def __init__(self, frames: list[tuple[int, bytearray]]) -> None:
        self.data = [buf for _, buf in frames]
        self.messages = [can.Message(arbitration_id=aid, data=buf,
                                     is_extended_id=aid > STANDARD_ID_MASK,
                                     is_fd=len(buf) > 8, bitrate_switch=len(buf) > 8)
                         for aid, buf in frames]
        """One python-can message per frame, carrying its buffer (any bus but SocketCAN)."""
        self._udp_bus: can.BusABC | None = None
        self._udp_end: UdpEndpoint | None = None
        self.raw: list[bytearray] = []
        """The kernel struct of each frame (SocketCAN); its data at bytes 8.."""
        self.udp: list[bytearray] = []
        """Each frame as python-can's udp_multicast datagram, made once (:meth:`send_udp`)."""
        self.udp_data_at: list[int] = []
        self._udp_batch: rawcan.UdpBatch | None = None
        self._udp_batch_end: UdpEndpoint | None = None
        for aid, buf in frames:
            fd = len(buf) > 8
            if len(buf) not in FD_LENGTHS or not 0 <= aid <= EXTENDED_ID_MASK:
                raise ValueError(f"frame 0x{aid:X} of {len(buf)} bytes: not a CAN frame")
            raw = bytearray(CANFD_MTU if fd else CAN_MTU)
            can_id = aid | CAN_EFF_FLAG if aid > STANDARD_ID_MASK else aid
            raw[0:4] = can_id.to_bytes(4, "little" if _LITTLE else "big")
            raw[4] = len(buf)
            raw[5] = CANFD_FDF | CANFD_BRS if fd else 0
            raw[7] = len(buf)  # len8_dlc: python-can writes the DLC (the kernel ignores 8)
            self.raw.append(raw)

    def send(self, bus: can.BusABC, i: int, timeout_s: float) -> None:
        """Frame ``i`` with its buffer's current data, waiting at most ``timeout_s`` for
        room in the transmit queue."""
        sock = getattr(bus, "socket", None)
        if isinstance(bus, SocketcanBus) and isinstance(sock, socket.socket):
            self.send_raw(sock, i, timeout_s)
            return
        end = self.udp_end(bus)
        if end is not None:
            self.send_udp(end, i)
        else:
            bus.send(self.messages[i], timeout_s)

    def _udp_of(self, bus: can.BusABC) -> UdpEndpoint | None:
        self._udp_bus = bus
        self._udp_end = udp_endpoint(bus)
        return self._udp_end

    def udp_end(self, bus: can.BusABC) -> UdpEndpoint | None:
        """The bus's udp_multicast endpoint (:func:`udp_endpoint`), None for any other bus."""
        return self._udp_end if self._udp_bus is bus else self._udp_of(bus)

    def _datagrams(self) -> list[bytearray]:
        """Each frame as python-can's udp_multicast datagram, packed once (its data copied
        in before each send)."""
        if not self.udp:
            from can.interfaces.udp_multicast.utils import pack_message  # noqa: PLC0415

            for k, msg in enumerate(self.messages):
                n = len(self.data[k])
                marker = bytes((7 * j + 101) % 256 for j in range(n))
                packed = bytearray(pack_message(can.Message(
                    arbitration_id=msg.arbitration_id, data=marker,
                    is_extended_id=msg.is_extended_id, is_fd=msg.is_fd,
                    bitrate_switch=msg.bitrate_switch)))
                at = packed.find(bytes((0xC4, n)) + marker) + 2  # msgpack bin 8: the data
                if at < 2 or packed.find(marker, at + 1) >= 0:
                    raise ValueError(f"frame {k}: its data not found once in the datagram")
                self.udp.append(packed)
                self.udp_data_at.append(at)
        return self.udp

    def send_udp(self, end: UdpEndpoint, i: int) -> None:
        """Frame ``i`` as python-can's udp_multicast datagram (python-can's ``send`` packs
        a new msgpack dict every time): the datagram is packed once, its data at a known
        length, then only the data is copied in; never blocking (a full send buffer is
        python-can's ``CanOperationError``)."""
        packed = self._datagrams()[i]
        buf = self.data[i]
        at = self.udp_data_at[i]
        packed[at:at + len(buf)] = buf
        try:
            end.socket.sendto(packed, socket.MSG_DONTWAIT, end.destination)
        except BlockingIOError as exc:
            raise can.CanOperationError("Transmit buffer full", exc.errno) from exc
        except OSError as exc:
            raise can.CanOperationError(f"failed to send via socket: {exc.strerror}",
                                        exc.errno) from exc

    def send_udp_all(self, end: UdpEndpoint) -> int:
        """Every frame, in order, as :meth:`send_udp` makes it, in one ``sendmmsg`` (one
        system call a step instead of one a frame); never blocking. Returns how many were
        sent: fewer when the send buffer was full (the rest not sent).

        :raises can.CanOperationError: a send error other than a full buffer."""
        datagrams = self._datagrams()
        batch = self._udp_batch
        if batch is None or self._udp_batch_end is not end:
            batch = self._udp_batch = rawcan.UdpBatch(end.socket, datagrams, end.destination)
            self._udp_batch_end = end
        data = self.data
        at = self.udp_data_at
        for i in range(len(datagrams)):
            buf = data[i]
            datagrams[i][at[i]:at[i] + len(buf)] = buf
        try:
            return batch.send()
        except OSError as exc:
            raise can.CanOperationError(f"failed to send via socket: {exc.strerror}",
                                        exc.errno) from exc

    def send_raw(self, sock: socket.socket, i: int, timeout_s: float) -> None:
        """Frame ``i`` as the kernel's struct on a SocketCAN raw socket."""
        raw = self.raw[i]
        buf = self.data[i]
        raw[8:8 + len(buf)] = buf
        try:
            if not select.select((), (sock,), (), timeout_s)[1]:
                raise can.CanOperationError("Transmit buffer full")
            sent = sock.send(raw)
        except OSError as exc:
            raise can.CanOperationError(f"Failed to transmit: {exc.strerror}",
                                        exc.errno) from exc
        if sent != len(raw):
            raise can.CanOperationError(f"Failed to transmit: {sent} of {len(raw)} bytes")


def open_raw_can(channel: str, *, filters: list[CanFilter], fd: bool = False,
                 receive_buffer_bytes: int = 0, where: str = "bus") -> RawCan:
    """Open SocketCAN ``channel`` as a raw socket of the daemon's lean path
    (:mod:`tireforce.daemon.rawcan`): kernel receive filters (``CAN_RAW_FILTER``, with the
    ID type), every error frame (``CAN_RAW_ERR_FILTER``, as python-can's socketcan bus),
    ``CAN_RAW_FD_FRAMES`` when ``fd``, kernel receive stamps (``SO_TIMESTAMP``) and drop
    counts (``SO_RXQ_OVFL``), the receive buffer (:func:`set_receive_buffer`'s rules), own
    frames not received back (``CAN_RAW_RECV_OWN_MSGS`` 0, the kernel's default).

    :raises BusError: no AF_CAN here, no such interface, a socket option refused."""
    if not hasattr(socket, "AF_CAN"):
        raise BusError(where, "socketcan channel", repr(channel),
                       "cannot be opened: this Python has no AF_CAN")
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError as exc:
        raise BusError(where, "socketcan channel", repr(channel),
                       f"cannot be opened: no SocketCAN here ({exc.strerror})") from exc
    try:
        sock.setsockopt(rawcan.SOL_CAN_RAW, rawcan.CAN_RAW_FILTER, rawcan.pack_filters(filters))
        sock.setsockopt(rawcan.SOL_CAN_RAW, rawcan.CAN_RAW_ERR_FILTER, rawcan.CAN_ERR_MASK)
        if fd:
            sock.setsockopt(rawcan.SOL_CAN_RAW, rawcan.CAN_RAW_FD_FRAMES, 1)
        sock.setsockopt(socket.SOL_SOCKET, rawcan.SO_TIMESTAMP, 1)
        sock.setsockopt(socket.SOL_SOCKET, rawcan.SO_RXQ_OVFL, 1)
        if receive_buffer_bytes:
            name = f"socketcan channel {channel!r}"
            log.info("receive buffer of %s: %d bytes", name,
                     _set_rcvbuf(sock, receive_buffer_bytes, name))
        sock.bind((channel,))
    except OSError as exc:
        sock.close()
        log.debug("opening raw socketcan %r failed", channel, exc_info=True)
        raise BusError(where, "socketcan channel", repr(channel),
                       f"cannot be opened: {exc.strerror or exc}") from exc
    bus = rawcan.RawCan(sock, channel)
    log.info("opened %s", bus.channel_info)
    return bus
