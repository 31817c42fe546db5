"""SocketCAN's raw socket without python-can: the kernel's frame structs in buffers made once.

The daemon's lean SocketCAN path (``tireforce run --socketcan-io raw``, the default on
``socketcan``). :func:`tireforce.bus.open_raw_can` opens the socket (``AF_CAN``/``CAN_RAW``,
kernel receive filters ``CAN_RAW_FILTER``, error frames ``CAN_RAW_ERR_FILTER``,
``CAN_RAW_FD_FRAMES`` where the frames are CAN FD, kernel receive stamps ``SO_TIMESTAMP``,
the kernel's drop count ``SO_RXQ_OVFL``) and hands it to :class:`RawCan`, which

* receives in batches: one ``recvmmsg(2)`` reads up to :data:`BATCH` frames, each into its
  own preallocated ``canfd_frame`` buffer with its own control buffer (the kernel's
  ``struct timeval`` stamp, the drop count);
* sends the step's estimate frames in one ``sendmmsg(2)`` from their preallocated structs
  (:class:`tireforce.bus.FixedFrames`' ``raw``).

Both are called through :mod:`ctypes` with arguments made once (``ctypes.byref`` objects,
small integers, None): such a call makes no Python object (a pointer built per call, or
any argument converted by ``argtypes``, would be allocated each time). Nothing here makes
an integer over 255 per frame: the stamp is read from its bytes as a float
(:func:`stamp_us`), the frame's ID as a float key (:func:`key_of`); python-can's own
``build_can_frame`` and ``pack_filters`` are the test oracles of the layouts
(``tests/test_rawcan.py``, on any host); the socket itself only in the SocketCAN tier.

Layouts: ``struct can_frame``/``canfd_frame`` (``<linux/can.h>``): ``can_id`` (the ID with
``CAN_EFF_FLAG`` bit 31, ``CAN_RTR_FLAG`` bit 30, ``CAN_ERR_FLAG`` bit 29) in host byte
order, ``len`` at byte 4, the FD ``flags`` at 5, the data from byte 8; 16 bytes
(``CAN_MTU``) or 72 (``CANFD_MTU``). ``mmsghdr``, ``msghdr``, ``iovec``, ``cmsghdr`` and
``timeval`` from their C declarations with the native sizes and alignment (:data:`LAYOUT`).
The float readers assume a little-endian host (x86, ARM); the daemon takes python-can's
path on any other.
"""

from __future__ import annotations

import ctypes
import errno
import os
import socket
import struct
import sys
from dataclasses import dataclass
from typing import Any

from tireforce.logs.frames import (
    FLAG_BRS,
    FLAG_ERROR,
    FLAG_ESI,
    FLAG_EXTENDED,
    FLAG_FD,
    FLAG_REMOTE,
)

CAN_EFF_FLAG = 0x80000000
CAN_RTR_FLAG = 0x40000000
CAN_ERR_FLAG = 0x20000000
CAN_EFF_MASK = 0x1FFFFFFF
CAN_SFF_MASK = 0x7FF
CAN_ERR_MASK = 0x1FFFFFFF
CANFD_BRS = 0x01
CANFD_ESI = 0x02
CANFD_FDF = 0x04
CAN_MTU = 16
CANFD_MTU = 72
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
SOL_CAN_RAW = 101
"""SOL_CAN_BASE (100) + CAN_RAW (1)."""
CAN_RAW_FILTER = 1
CAN_RAW_ERR_FILTER = 2
CAN_RAW_LOOPBACK = 3
CAN_RAW_RECV_OWN_MSGS = 4
CAN_RAW_FD_FRAMES = 5
SOL_SOCKET = socket.SOL_SOCKET
SO_TIMESTAMP = getattr(socket, "SO_TIMESTAMP", 29)
SCM_TIMESTAMP = SO_TIMESTAMP
SO_RXQ_OVFL = 40
MSG_DONTWAIT = 0x40
POLLOUT = 0x004
BATCH = 64
"""Frames one recvmmsg reads at most (a small integer: the count is one of CPython's shared
ones)."""
CONTROL_BYTES = 64
"""Each frame's control buffer: the stamp's cmsg (32 bytes on LP64), the drop count's."""
LITTLE_ENDIAN = sys.byteorder == "little"


@dataclass(frozen=True)
class Layout:
    """Offsets and sizes of the C structs of the batch calls, native (``struct``'s ``@``
    alignment is the C compiler's)."""

    msg_namelen: int
    msg_iov: int
    msg_iovlen: int
    msg_control: int
    msg_controllen: int
    msg_len: int
    mmsghdr_size: int
    iovec_size: int
    cmsg_level: int
    cmsg_type: int
    cmsg_data: int
    timeval_size: int
    timeval_usec: int


def _layout() -> Layout:
    size = struct.calcsize
    # struct msghdr { void *name; socklen_t namelen; struct iovec *iov; size_t iovlen;
    #                 void *control; size_t controllen; int flags; }
    # struct mmsghdr { struct msghdr hdr; unsigned int len; }
    msghdr = size("PIPNPNi0P")
    cmsghdr = size("Nii0N")  # CMSG_ALIGN: to size_t
    return Layout(msg_namelen=size("P"), msg_iov=size("PI0P"), msg_iovlen=size("PIP"),
                  msg_control=size("PIPN0P"),
                  msg_controllen=size("PIPNP"), msg_len=msghdr,
                  mmsghdr_size=size("PIPNPNi0P" + "I0P"), iovec_size=size("PN"),
                  cmsg_level=size("N"), cmsg_type=size("Ni"), cmsg_data=cmsghdr,
                  timeval_size=size("ll"), timeval_usec=size("l"))


LAYOUT = _layout()


def build_frame(arbitration_id: int, flags: int, data: bytes | bytearray) -> bytearray:
    """The kernel struct of a frame (CAN FD: ``flags`` has FLAG_FD or the data is longer
    than 8 bytes), as python-can's ``build_can_frame`` makes it."""
    fd = bool(flags & FLAG_FD) or len(data) > 8
    if len(data) not in (FD_LENGTHS if fd else FD_LENGTHS[:9]):
        raise ValueError(f"{len(data)} bytes: not a CAN{' FD' if fd else ''} frame length")
    can_id = arbitration_id | (CAN_EFF_FLAG if flags & FLAG_EXTENDED else 0) | (
        CAN_RTR_FLAG if flags & FLAG_REMOTE else 0) | (CAN_ERR_FLAG if flags & FLAG_ERROR else 0)
    raw = bytearray(CANFD_MTU if fd else CAN_MTU)
    fd_flags = (CANFD_FDF | (CANFD_BRS if flags & FLAG_BRS else 0)
                | (CANFD_ESI if flags & FLAG_ESI else 0)) if fd else 0
    struct.pack_into("=IBBBB", raw, 0, can_id, len(data), fd_flags, 0, len(data))
    raw[8:8 + len(data)] = data
    return raw


def parse_frame(raw: bytes | bytearray, nbytes: int) -> tuple[int, int, bytes]:
    """(arbitration ID, LogFrame flags, data) of a received struct of ``nbytes`` (the rare
    path: error frames, other senders' frames, the logs; this makes objects)."""
    (can_id,) = struct.unpack_from("=I", raw, 0)
    fd = nbytes == CANFD_MTU
    flags = (FLAG_EXTENDED if can_id & CAN_EFF_FLAG else 0) | (
        FLAG_REMOTE if can_id & CAN_RTR_FLAG else 0) | (FLAG_ERROR if can_id & CAN_ERR_FLAG else 0)
    if fd:
        flags |= FLAG_FD | (FLAG_BRS if raw[5] & CANFD_BRS else 0) | (
            FLAG_ESI if raw[5] & CANFD_ESI else 0)
    n = raw[4]
    aid = can_id & (CAN_EFF_MASK if can_id & (CAN_EFF_FLAG | CAN_ERR_FLAG) else CAN_SFF_MASK)
    return aid, flags, b"" if flags & FLAG_REMOTE else bytes(raw[8:8 + n])


def frame_key(raw: bytes | bytearray) -> int:
    """The decoder's key of a struct (the ID, bit 31 for a 29-bit one), as an int."""
    return int(key_of(raw))


def key_of(raw: bytes | bytearray) -> float:
    """The struct's ``can_id`` as a float (no int over 255): the ID with its EFF/RTR/ERR
    bits, the decoder's key for a data frame (:attr:`InputDecoder.raw_handlers`)."""
    return raw[0] + raw[1] * 256.0 + raw[2] * 65536.0 + raw[3] * 16777216.0


def pack_filters(filters: list[Any]) -> bytes:
    """``CAN_RAW_FILTER``'s ``struct can_filter`` array, as python-can packs it (with
    ``extended``: that ID type only)."""
    out = bytearray()
    for f in filters:
        can_id, mask = int(f["can_id"]), int(f["can_mask"])
        if "extended" in f:
            mask |= CAN_EFF_FLAG
            if f["extended"]:
                can_id |= CAN_EFF_FLAG
        out += struct.pack("=II", can_id, mask)
    return bytes(out)


def stamp_us(ctrl: bytes | bytearray) -> float:
    """The kernel's receive stamp in a frame's control buffer (its first cmsg: SOL_SOCKET,
    SCM_TIMESTAMP, a ``struct timeval``) in microseconds of CLOCK_REALTIME, as a float from
    its bytes (exact: below 2^53); -1.0 without one. Little-endian host."""
    lay = LAYOUT
    if ctrl[lay.cmsg_type] != SCM_TIMESTAMP or ctrl[lay.cmsg_level] != SOL_SOCKET:
        return -1.0
    s = lay.cmsg_data
    u = s + lay.timeval_usec
    return ((ctrl[s] + ctrl[s + 1] * 256.0 + ctrl[s + 2] * 65536.0 + ctrl[s + 3] * 16777216.0
             + ctrl[s + 4] * 4294967296.0) * 1e6  # seconds -> us
            + ctrl[u] + ctrl[u + 1] * 256.0 + ctrl[u + 2] * 65536.0)


DROPS_AT = LAYOUT.cmsg_data + (LAYOUT.timeval_size + struct.calcsize("N") - 1) // struct.calcsize(
    "N") * struct.calcsize("N")
"""Where the second cmsg (SO_RXQ_OVFL's) starts after the stamp's."""


def drops(ctrl: bytes | bytearray) -> float:
    """The socket's count of frames the kernel dropped (a full receive buffer), from the
    SO_RXQ_OVFL cmsg after the stamp (present once any was dropped), as a float; -1.0
    without it."""
    lay = LAYOUT
    d = DROPS_AT
    if ctrl[d + lay.cmsg_type] != SO_RXQ_OVFL or ctrl[d + lay.cmsg_level] != SOL_SOCKET:
        return -1.0
    s = d + lay.cmsg_data
    return ctrl[s] + ctrl[s + 1] * 256.0 + ctrl[s + 2] * 65536.0 + ctrl[s + 3] * 16777216.0


class _Vector:
    """An ``mmsghdr`` array over preallocated buffers, and the pointers the calls take."""

    def __init__(self, buffers: list[bytearray], controls: list[bytearray] | None,
                 name: bytes | None = None) -> None:
        """``name``: every entry's destination (a ``sockaddr``; None: the socket's own)."""
        lay = LAYOUT
        n = len(buffers)
        self.n = n
        self.mm = bytearray(n * lay.mmsghdr_size)
        self.iov = bytearray(n * lay.iovec_size)
        self.buffers = buffers
        self.controls = controls
        self.name = bytearray(name or b"")
        self._name_view = (ctypes.c_char * len(self.name)).from_buffer(self.name) if name else None
        self._views = [(ctypes.c_char * len(b)).from_buffer(b) for b in buffers]
        self._ctl_views = [(ctypes.c_char * len(c)).from_buffer(c) for c in controls or ()]
        self._mm_view = (ctypes.c_char * len(self.mm)).from_buffer(self.mm)
        self._iov_view = (ctypes.c_char * len(self.iov)).from_buffer(self.iov)
        iov_base = ctypes.addressof(self._iov_view)
        for i, buf in enumerate(buffers):
            struct.pack_into("PN", self.iov, i * lay.iovec_size, ctypes.addressof(self._views[i]),
                             len(buf))
            at = i * lay.mmsghdr_size
            struct.pack_into("P", self.mm, at + lay.msg_iov, iov_base + i * lay.iovec_size)
            struct.pack_into("N", self.mm, at + lay.msg_iovlen, 1)
            if self._name_view is not None:
                struct.pack_into("P", self.mm, at, ctypes.addressof(self._name_view))
                struct.pack_into("I", self.mm, at + lay.msg_namelen, len(self.name))
            if controls is not None:
                struct.pack_into("P", self.mm, at + lay.msg_control,
                                 ctypes.addressof(self._ctl_views[i]))
                struct.pack_into("N", self.mm, at + lay.msg_controllen, len(controls[i]))
        self.refs = [ctypes.byref(self._mm_view, i * lay.mmsghdr_size) for i in range(n)]
        """A pointer to each entry (made once: a byref made per call is an object)."""
        self.len_at = [i * lay.mmsghdr_size + lay.msg_len for i in range(n)]
        """Where the kernel writes each entry's byte count (msg_len, low byte first)."""
        self.ctl_len_at = [i * lay.mmsghdr_size + lay.msg_controllen for i in range(n)]


_libc: Any = None


def _c() -> Any:
    global _libc  # noqa: PLW0603 - loaded once
    if _libc is None:
        _libc = ctypes.CDLL(None, use_errno=True)
    return _libc


def sockaddr(family: int, destination: Any) -> bytes:
    """The C ``sockaddr_in`` (AF_INET: ``(host, port)``) or ``sockaddr_in6`` (AF_INET6:
    ``(host, port[, flowinfo, scope_id])``) of a numeric address, as a ``sendmmsg`` entry's
    ``msg_name``."""
    if family == socket.AF_INET:
        host, port = destination[:2]
        return (struct.pack("=H", family) + struct.pack("!H", port)
                + socket.inet_pton(socket.AF_INET, host) + bytes(8))
    if family == socket.AF_INET6:
        host, port = destination[:2]
        flow, scope = [*destination[2:4], 0, 0][:2]
        return (struct.pack("=H", family) + struct.pack("!HI", port, flow)
                + socket.inet_pton(socket.AF_INET6, host) + struct.pack("=I", scope))
    raise ValueError(f"address family {family}: not IPv4 or IPv6")


class UdpBatch:
    """Datagrams made once, sent to one destination in one ``sendmmsg`` call (the
    udp_multicast bus's estimate frames: one system call a step instead of one a frame);
    never blocking. The buffers' contents may change between calls, their sizes not."""

    def __init__(self, sock: socket.socket, buffers: list[bytearray], destination: Any) -> None:
        """``destination``: an address of the socket's family; None: its connected peer."""
        self.sock = sock
        self.fd = sock.fileno()
        self.vector = _Vector(buffers, None, None if destination is None else sockaddr(
            sock.family, destination))
        libc = _c()
        self._sendmmsg = libc.sendmmsg
        self._get_errno = ctypes.get_errno

    def send(self) -> int:
        """Every datagram, in order, in one call; returns how many went (the rest: the
        socket's send buffer was full).

        :raises OSError: a send error other than a full buffer."""
        vector = self.vector
        n = vector.n
        sent: int = self._sendmmsg(self.fd, vector.refs[0], n, MSG_DONTWAIT)
        if sent < 0:
            code = self._get_errno()
            if code in (errno.EAGAIN, errno.ENOBUFS):
                return 0
            raise OSError(code, os.strerror(code))
        return sent


class RawCan:
    """An open SocketCAN raw socket (:func:`tireforce.bus.open_raw_can` makes it): batch
    receive into :attr:`frames`/:attr:`controls`, one send of the estimate frames.

    :meth:`receive` returns how many frames it read (0: none waiting); frame ``i`` is
    ``frames[i]``, ``nbytes(i)`` long (CAN_MTU or CANFD_MTU), its stamp in ``controls[i]``.
    Errors are :class:`OSError` with the errno (the bus gone: ENETDOWN, ENODEV, ...)."""

    def __init__(self, sock: socket.socket, channel: str, batch: int = BATCH) -> None:
        if not 0 < batch <= 256:
            raise ValueError(f"batch must be 1..256, not {batch}")
        self.sock = sock
        self.fd = sock.fileno()
        self.channel = channel
        self.channel_info = f"socketcan channel '{channel}' (raw socket)"
        self.batch = batch
        self.frames = [bytearray(CANFD_MTU) for _ in range(batch)]
        self.controls = [bytearray(CONTROL_BYTES) for _ in range(batch)]
        self._rx = _Vector(self.frames, self.controls)
        self._rx_ref = self._rx.refs[0]
        self._mm = self._rx.mm
        self._len_at = self._rx.len_at
        self._ctl_len_at = self._rx.ctl_len_at
        self._used = 0
        """Entries the last receive filled (their control lengths are reset before the next)."""
        libc = _c()
        self._recvmmsg = libc.recvmmsg
        self._sendmmsg = libc.sendmmsg
        self._poll = libc.poll
        self._get_errno = ctypes.get_errno
        self._tx: _Vector | None = None
        self._pollfd = bytearray(struct.pack("ihh", self.fd, POLLOUT, 0))
        self._pollfd_view = (ctypes.c_char * len(self._pollfd)).from_buffer(self._pollfd)
        self._pollfd_ref = ctypes.byref(self._pollfd_view)

    def fileno(self) -> int:
        return self.fd

    def nbytes(self, i: int) -> int:
        """The size of received frame ``i`` (CAN_MTU, CANFD_MTU)."""
        return self._mm[self._len_at[i]]

    def receive(self) -> int:
        """Read the frames waiting, at most :attr:`batch`; 0 if none."""
        mm = self._mm
        ctl_at = self._ctl_len_at
        i = 0
        used = self._used
        while i < used:  # the kernel wrote the used length: give each its room again
            mm[ctl_at[i]] = CONTROL_BYTES
            i += 1
        n: int = self._recvmmsg(self.fd, self._rx_ref, self.batch, MSG_DONTWAIT, None)
        if n < 0:
            self._used = 0
            code = self._get_errno()
            if code in (errno.EAGAIN, errno.EINTR):
                return 0
            raise OSError(code, os.strerror(code))
        self._used = n
        return n

    def set_tx(self, frames: list[bytearray]) -> None:
        """The structs :meth:`send` sends (the estimate frames, made once)."""
        self._tx = _Vector(frames, None)

    def send(self, timeout_ms: int) -> int:
        """Send every struct of :meth:`set_tx` in one call; a full transmit queue is waited
        for up to ``timeout_ms`` once. Returns how many were sent (the rest were not).

        :raises OSError: a send error other than a full queue (the bus gone)."""
        tx = self._tx
        if tx is None:
            return 0
        n = tx.n
        sent: int = self._sendmmsg(self.fd, tx.refs[0], n, MSG_DONTWAIT)
        if sent == n:
            return n
        if sent < 0:
            code = self._get_errno()
            if code not in (errno.EAGAIN, errno.ENOBUFS):
                raise OSError(code, os.strerror(code))
            sent = 0
        if self._poll(self._pollfd_ref, 1, timeout_ms) > 0:  # room again within the timeout?
            more: int = self._sendmmsg(self.fd, tx.refs[sent], n - sent, MSG_DONTWAIT)
            if more > 0:
                sent += more
            elif more < 0:
                code = self._get_errno()
                if code not in (errno.EAGAIN, errno.ENOBUFS):
                    raise OSError(code, os.strerror(code))
        return sent

    def close(self) -> None:
        self._tx = None
        self.sock.close()
