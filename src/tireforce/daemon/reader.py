"""The receiving side of the daemon: a reader thread, a bounded queue, the bus's life.

:class:`FrameReader` owns the bus and a thread that reads it into a bounded queue; the step
takes the frames received at or before its time (:meth:`FrameReader.collect`). Neither
side waits for the other beyond a lock held for microseconds: a full queue drops its
*oldest* frame (the newest values matter most) and counts it (:attr:`FrameReader.dropped`),
never blocks.

**Time stamps.** Every frame carries its receive time on the daemon's time base
(:mod:`~tireforce.daemon.scheduler`: the monotonic clock in whole microseconds), by one of
two modes, chosen by the bus:

* *Polled* (a bus with a file descriptor: ``socketcan``, ``udp_multicast``): the kernel
  stamps each frame on arrival (``SO_TIMESTAMPNS``, on the wall clock); the stamp is moved
  to the monotonic clock by the offset between the two clocks (re-measured when the wall
  clock is stepped). The thread drains the socket twice a step, half a step after each
  deadline and :data:`POLL_LEAD_US` before the next (:meth:`FrameReader.align`; every
  :data:`POLL_INTERVAL_S` before that), and the step drains it once more at its deadline,
  so a step gets the frames that had arrived by its time, however late the thread ran (but
  for more than :data:`MAX_STEP_DRAIN` waiting at once, or those the thread is reading at
  that moment: the step does not wait for it; they go to the next step, which counts them
  as fed late), its own drain is short, and the thread wakes twice a step
  rather than once per frame (a wake-up costs more CPU than decoding a frame). A stamp
  that cannot be a kernel's (in the future, or older than :data:`MAX_STAMP_AGE_S`: an
  interface with a clock of its own) is replaced by the receive time and counted
  (:attr:`FrameReader.restamped`). A stamp
  older than the frame before it (a device clock going back, frames of two messages
  stamped out of order, the wall clock stepped back by less than MAX_STAMP_AGE_S) is
  raised to that frame's stamp and counted (:attr:`FrameReader.reordered`): the kernel
  stamps in the queue stay in time order. Duplicated stamps are kept. (A restamped frame
  carries its receive time, which may be later than the stamps of the frames read after it
  in the same drain: they are compared with the last believed stamp only, so one bad stamp
  does not count its neighbours.) The steps never follow the stamps (they run on the
  schedule), so no stamp, however wrong, makes a burst of steps or a gap.
* *Blocking* (a bus without one: ``virtual``, most vendor drivers): the thread waits in
  ``recv`` and stamps each frame on receipt under :attr:`FrameReader.lock`, so a frame
  stamped before a step's time is in the queue when that step looks.

**Losing the bus.** A read that raises (the interface went down or away, a socket error:
in the thread or in the step's own drain) or a send that fails because the network or the
device is gone (:func:`bus_gone`: ``ENETDOWN``, ``ENETUNREACH``, ``ENODEV``, ...; not a
full transmit buffer) loses the bus: counted (:attr:`FrameReader.lost`), logged, shut
down and reopened with exponential backoff (:data:`BACKOFF_MIN_S` doubling up to
:data:`BACKOFF_MAX_S`, reset once frames come again) by the same thread, while the step
loop runs on (outputs flagged, nothing sent) and keeps the watchdog.
:attr:`FrameReader.bus` is the open bus or None; the step loop sends through it under
:attr:`FrameReader.bus_lock`, which the thread takes to swap it.
"""

from __future__ import annotations

import errno
import logging
import select
import socket
import struct
import threading
import time
from collections import deque
from collections.abc import Callable

import can

from tireforce.bus import BusError, UdpEndpoint, udp_endpoint
from tireforce.daemon.scheduler import monotonic_us
from tireforce.logs.frames import (
    FLAG_BRS,
    FLAG_ERROR,
    FLAG_ESI,
    FLAG_EXTENDED,
    FLAG_FD,
    FLAG_REMOTE,
    LogFrame,
)
from tireforce.logs.readers import message_flags

log = logging.getLogger(__name__)

QUEUE_SIZE = 4096
"""Frames the queue holds: 0.9 s of a saturated 500 kbit/s bus (about 4,400 frames/s) if
every frame passed the receive filters, about 6 s of the reference car's inputs; a step
takes them every 10 ms."""
RECV_TIMEOUT_S = 0.05
"""The longest a blocking read waits: how soon the thread sees a stop."""
POLL_INTERVAL_S = 0.005
"""How often the thread drains a polled bus until :meth:`FrameReader.align`."""
POLL_LEAD_US = 500
"""The thread's last drain before a deadline is this long before it: the step's own drain
reads only what came since."""
MAX_DRAIN = 64
"""Frames one drain of the thread reads under :attr:`FrameReader.read_lock` at most: a full
drain is followed at once by the next, so a burst is read in chunks (the step does not
wait for the lock: see :meth:`FrameReader.collect`)."""
MAX_STEP_DRAIN = 256
"""Frames the step's own drain reads at most (about 2 ms): should the thread fall behind in
a flood, the step is not held up; what is left goes to the next step."""
MAX_STAMP_AGE_S = 5.0
"""A kernel stamp older than this is not believed (the receive time is used)."""
CLOCK_STEP_US = 1000
"""A change of the wall-clock-to-monotonic offset beyond this is a step of the wall clock:
the offset is measured again (NTP's slewing moves both clocks alike)."""
BACKOFF_MIN_S = 0.1
BACKOFF_MAX_S = 5.0
"""Reopening a lost bus waits BACKOFF_MIN_S, then twice as long after each failure, at
most BACKOFF_MAX_S."""

BusOpener = Callable[[], can.BusABC]
"""Opens the bus with the daemon's explicit arguments; raises BusError when it cannot."""


def _wall_offset_us() -> int:
    """Wall clock minus monotonic clock [us]: the wall clock read between two readings of
    the monotonic clock, the tightest of up to three tries (a thread preempted between two
    readings would otherwise look like a step of the wall clock)."""
    best_us = 1 << 62
    offset_ns = 0
    for _ in range(3):
        m1 = time.monotonic_ns()
        w = time.time_ns()
        m2 = time.monotonic_ns()
        spread_us = (m2 - m1) // 1000
        if spread_us < best_us:
            best_us = spread_us
            offset_ns = w - (m1 + m2) // 2
        if spread_us < CLOCK_STEP_US // 10:
            break
    return offset_ns // 1000


GONE_ERRNOS = frozenset({errno.ENETDOWN, errno.ENETUNREACH, errno.ENODEV, errno.ENXIO,
                         errno.EBADF, errno.ECONNABORTED, errno.EPIPE, errno.ENOTCONN,
                         errno.EHOSTUNREACH})
"""A send failing with one of these means the bus is gone, not busy."""


def bus_gone(exc: BaseException) -> bool:
    """Whether a failed send says the bus is gone (:data:`GONE_ERRNOS`, in the exception,
    its ``error_code`` (python-can) or its cause), not that it is full for now."""
    seen: BaseException | None = exc
    for _ in range(4):
        if seen is None:
            return False
        code = seen.errno if isinstance(seen, OSError) else getattr(seen, "error_code", None)
        if code in GONE_ERRNOS:
            return True
        seen = seen.__cause__ or seen.__context__
    return False


def _fileno(bus: can.BusABC) -> int:
    """The bus's file descriptor, -1 without one."""
    try:
        fd = bus.fileno()
    except (NotImplementedError, OSError, AttributeError, ValueError):
        return -1
    return fd if isinstance(fd, int) else -1


_TIMESPEC = struct.Struct("@ll")
_ANC_SIZE = socket.CMSG_SPACE(_TIMESPEC.size)
"""SO_TIMESTAMPNS's ``struct timespec`` (python-can's udp_multicast sets it)."""
WATCHED_MAX = 1024
"""Frames of the watched IDs kept between two steps (the oldest dropped beyond)."""


class FrameReader:
    """The bus, its reader thread and the queue of received frames (module docstring)."""

    def __init__(self, opener: BusOpener, *, queue_size: int = QUEUE_SIZE,
                 recv_timeout_s: float = RECV_TIMEOUT_S,
                 poll_interval_s: float = POLL_INTERVAL_S,
                 backoff_min_s: float = BACKOFF_MIN_S,
                 backoff_max_s: float = BACKOFF_MAX_S,
                 clock_us: Callable[[], int] = monotonic_us, name: str = "",
                 channel: str = "") -> None:
        if queue_size <= 0:
            raise ValueError(f"queue_size must be > 0, not {queue_size}")
        self.opener = opener
        self.name = name
        """How the log lines name the bus (its ``channel_info`` if empty)."""
        self.channel = channel
        """The channel every frame read is tagged with (a profile's log channel of this
        bus, with several buses; "" with one)."""
        self.queue_size = queue_size
        self.recv_timeout_s = recv_timeout_s
        self.poll_interval_s = poll_interval_s
        self.backoff_min_s = backoff_min_s
        self.backoff_max_s = backoff_max_s
        self.clock_us = clock_us
        self.queue: deque[LogFrame] = deque(maxlen=queue_size)
        self.lock = threading.Lock()
        """Held while frames are stamped and queued, and while the step takes them."""
        self.read_lock = threading.Lock()
        """Held while a polled bus is drained (by the thread or by the step)."""
        self.bus_lock = threading.Lock()
        """Held to send on :attr:`bus` and to swap it."""
        self.bus: can.BusABC | None = None
        self.fd = -1
        """The bus's file descriptor (polled mode), -1 in blocking mode or without a bus."""
        self.udp: UdpEndpoint | None = None
        """python-can's udp_multicast socket, read directly (:meth:`_drain_udp`)."""
        self._reads = 0
        """Reads of the last drain (frames and python-can's filtered ones)."""
        self.received = 0
        """Frames read from the bus (those that passed its receive filters), but for those
        of :attr:`watch`."""
        self.watch: frozenset[int] = frozenset()
        """Standard IDs whose frames are not inputs but go to :attr:`watched` (the
        estimate frames' IDs: the daemon's own, echoed by some buses, or another sender's)."""
        self.watched: deque[LogFrame] = deque(maxlen=WATCHED_MAX)
        """The latest frames of :attr:`watch` (taken by the step, under :attr:`lock`)."""
        self.dropped = 0
        """Frames dropped because the queue was full (the oldest in it)."""
        self.restamped = 0
        """Polled frames whose kernel stamp was not believed (stamped on receipt)."""
        self.reordered = 0
        """Polled frames stamped before the frame before them (given that frame's stamp)."""
        self.lost = 0
        """Times the bus was lost (a read raised)."""
        self.reopened = 0
        """Times a lost bus was opened again."""
        self.failed_opens = 0
        self.last_error = ""
        self._offset_us = _wall_offset_us()
        self._last_us = -(1 << 62)
        """The latest kernel stamp believed [us]."""
        self._fault: tuple[can.BusABC, BaseException] | None = None
        """A failure the step saw on :attr:`bus` (its drain, a send): the thread loses it."""
        self._phases_us: tuple[int, ...] = ()
        self._t0_us = 0
        self._dt_us = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tireforce-reader", daemon=True)
        self.threaded = False
        """Whether the thread runs (else the step drains and :meth:`service` keeps the bus)."""
        self._delay_s = backoff_min_s
        self._next_try_s = 0.0

    # -- the caller's side --------------------------------------------------------------

    def open(self) -> None:
        """Open the bus in the caller's thread (start-up: a bus that cannot be opened is
        the caller's error to report).

        :raises BusError: from the opener."""
        self._install(self.opener())

    def start(self) -> None:
        self._thread.start()
        self.threaded = True

    def service(self, now_s: float) -> None:
        """Without the thread (the step drains the bus itself: :attr:`threaded` False): lose
        a bus that failed (:meth:`report_fault`), reopen a lost one once its backoff has
        passed; never waits (the thread's :meth:`_lose` and :meth:`_reopen` sleep)."""
        fault = self._fault
        bus = self.bus
        if fault is not None:
            self._fault = None
            if bus is not None and fault[0] is bus:
                self.lost += 1
                self.last_error = _one_line(fault[1])
                log.warning("bus %s lost: %s; reopening in %.1f s", self.name or bus.channel_info,
                            self.last_error, self._delay_s)
                with self.bus_lock:
                    self.bus = None
                    self.fd = -1
                    self.udp = None
                _shutdown(bus)
                self._next_try_s = now_s + self._delay_s
            return
        if bus is not None or now_s < self._next_try_s:
            return
        try:
            bus = self.opener()
        except BusError as exc:
            self.failed_opens += 1
            self.last_error = _one_line(exc)
            log.warning("bus not reopened: %s; next try in %.1f s", self.last_error,
                        self._delay_s)
            self._next_try_s = now_s + self._delay_s
            self._delay_s = min(2.0 * self._delay_s, self.backoff_max_s)
            return
        self._install(bus)
        self.reopened += 1
        self._delay_s = self.backoff_min_s
        log.warning("bus %s reopened (lost %d times so far)", self.name or bus.channel_info,
                    self.lost)

    def stop(self) -> None:
        """Ask the thread to stop (within RECV_TIMEOUT_S, or its backoff wait)."""
        self._stop.set()

    def join(self, timeout_s: float | None = None) -> None:
        if self._thread.is_alive():
            self._thread.join(timeout_s)

    def close(self) -> None:
        """Stop and join the thread, then shut the bus down."""
        self.stop()
        self.join()
        with self.bus_lock:
            bus, self.bus, self.fd = self.bus, None, -1
        if bus is not None:
            _shutdown(bus)

    @property
    def polled(self) -> bool:
        return self.fd >= 0

    def align(self, t0_us: int, dt_us: int) -> None:
        """Drain a polled bus at fixed phases of the steps ``t0_us + k dt_us``: half a step
        after each deadline and POLL_LEAD_US before the next."""
        phases = {dt_us // 2, max(dt_us // 2, dt_us - POLL_LEAD_US)}
        self._t0_us, self._dt_us = t0_us, dt_us
        self._phases_us = tuple(sorted(phases))

    def _poll_wait(self) -> None:
        """Sleep until the next drain (see :meth:`align`)."""
        phases = self._phases_us
        if not phases:
            time.sleep(self.poll_interval_s)  # cheaper than an Event's timed wait
            return
        now = self.clock_us()
        dt = self._dt_us
        base = self._t0_us + (now - self._t0_us) // dt * dt
        for phase in (*phases, dt + phases[0]):
            if base + phase > now:
                time.sleep((base + phase - now) / 1e6)
                return

    def collect(self, t_s: float, into: list[LogFrame], limit: int = 0) -> None:
        """Move every frame received at or before ``t_s`` to ``into``, in order (a polled
        bus is drained first, unless the thread is draining it); later ones stay for the
        next step."""
        bus = self.bus
        # Not waiting for the thread: if it is draining now, what it reads goes to the next
        # step (fed late). A waiting step would wait for the whole burst, not for one
        # chunk: the lock is not fair, the thread takes it again at once (measured: a step
        # waited 150-225 ms of a 250 ms drain of 20,000 frames; 2.25 s without a watchdog
        # ping in the emulated SocketCAN tier).
        if bus is not None and self.fd >= 0 and self.read_lock.acquire(blocking=False):
            try:
                if self.bus is bus:
                    try:
                        self._drain(bus, self.fd, limit or MAX_STEP_DRAIN)
                    except Exception as exc:  # the error is read once: the thread must know
                        log.debug("drain at the step failed", exc_info=True)
                        self.report_fault(bus, exc)
            finally:
                self.read_lock.release()
        self.take(t_s, into)

    def report_fault(self, bus: can.BusABC, exc: BaseException) -> None:
        """``bus`` failed in the caller (a drain, a send that says the bus is gone): the
        thread loses it and reopens (at its next wake-up, within a read timeout)."""
        if bus is self.bus and self._fault is None:
            self._fault = (bus, exc)

    def take_watched(self, into: list[LogFrame]) -> None:
        """Move the frames of :attr:`watch` read so far to ``into``."""
        watched = self.watched
        if watched:
            with self.lock:
                into.extend(watched)
                watched.clear()

    def take(self, t_s: float, into: list[LogFrame]) -> None:
        """Move the queued frames received at or before ``t_s`` to ``into`` (in order)."""
        queue = self.queue
        with self.lock:
            while queue and queue[0][0] <= t_s:
                into.append(queue.popleft())

    # -- the thread ---------------------------------------------------------------------

    def _install(self, bus: can.BusABC) -> None:
        fd = _fileno(bus)
        udp = udp_endpoint(bus)
        with self.bus_lock:
            self.bus = bus
            self.fd = fd
            self.udp = udp
        log.debug("reading %s %s", bus.channel_info,
                  f"polled (fd {fd})" if fd >= 0 else "blocking")

    def _run(self) -> None:
        stop = self._stop
        delay = self.backoff_min_s
        while not stop.is_set():
            bus = self.bus
            if bus is None:
                if not self._reopen(delay):
                    delay = min(2.0 * delay, self.backoff_max_s)
                continue
            fault = self._fault
            if fault is not None:
                self._fault = None
                if fault[0] is bus:
                    self._lose(bus, fault[1], delay)
                    continue
            try:
                if self.fd >= 0:
                    with self.read_lock:
                        got = self._drain(bus, self.fd, MAX_DRAIN)
                    if self._reads < MAX_DRAIN:  # else more waits: the next chunk at once
                        self._poll_wait()
                else:
                    got = self._read(bus)
            except Exception as exc:  # any failure of a read loses the bus
                self._lose(bus, exc, delay)
                continue
            if got:
                delay = self.backoff_min_s  # frames again: the next loss starts short

    def _drain(self, bus: can.BusABC, fd: int, limit: int) -> int:
        """Read what the kernel holds (at most ``limit`` frames), each with its kernel
        stamp on the monotonic clock; the number of frames read. Call with read_lock."""
        udp = self.udp
        if udp is not None:
            return self._drain_udp(udp, limit)
        recv = bus.recv
        ready = select.select
        fds = [fd]
        queue = self.queue
        maxlen = self.queue_size
        now_us = self.clock_us()
        offset_us = self._checked_offset_us()
        oldest_us = now_us - int(MAX_STAMP_AGE_S * 1e6)
        got = 0
        reads = 0
        while reads < limit and ready(fds, (), (), 0.0)[0]:
            reads += 1
            msg = recv(0.0)
            if msg is None:  # filtered out by python-can's software filters
                continue
            t_us = round(msg.timestamp * 1e6) - offset_us
            if t_us > now_us + CLOCK_STEP_US:  # arrived after the drain began?
                now_us = self.clock_us()
            if not oldest_us <= t_us <= now_us + CLOCK_STEP_US:
                t_us = self.clock_us()
                self.restamped += 1
            elif t_us < self._last_us:
                t_us = self._last_us
                self.reordered += 1
            else:
                self._last_us = t_us
            flags = message_flags(msg)
            frame = (t_us / 1e6, msg.arbitration_id, flags, bytes(msg.data), self.channel)
            if frame[1] in self.watch and not flags & FLAG_EXTENDED:
                with self.lock:  # an estimate frame's ID: not an input
                    self.watched.append(frame)
                continue
            with self.lock:
                if len(queue) == maxlen:
                    self.dropped += 1  # the append drops the oldest
                queue.append(frame)
                self.received += 1  # here: a read that raises later keeps the count right
            got += 1
        self._reads = reads
        return got

    def _checked_offset_us(self) -> int:
        """The wall clock's offset from the monotonic one, by which kernel stamps (wall
        time) move to the step clock; a step of the wall clock (NTP, an operator) beyond
        CLOCK_STEP_US is logged and taken."""
        offset_us = _wall_offset_us()
        if abs(offset_us - self._offset_us) > CLOCK_STEP_US:
            log.warning("the wall clock was stepped by %.3f s", (offset_us - self._offset_us)
                        / 1e6)
            self._offset_us = offset_us
        return self._offset_us

    def _drain_udp(self, end: UdpEndpoint, limit: int) -> int:
        """:meth:`_drain` on python-can's udp_multicast socket itself: one non-blocking
        ``recvmsg`` per datagram, python-can's msgpack dict unpacked straight into the
        frame, its receive filters as exact-ID sets (python-can's ``recv`` waits in a
        ``select`` and builds a checked ``Message`` per datagram: the daemon's echoes of
        its own 8 frames every step too). The same frames, stamps and filters as
        python-can's (``tests/test_daemon_netns.py``, ``tests/test_bus_udp.py``)."""
        import msgpack  # type: ignore[import-untyped]  # noqa: PLC0415 - python-can's udp dep

        recvmsg = end.socket.recvmsg
        unpackb = msgpack.unpackb
        size = end.max_buffer
        anc_size = _ANC_SIZE
        dontwait = socket.MSG_DONTWAIT
        standard, extended, fd_bus = end.standard, end.extended, end.fd
        watch = self.watch
        queue = self.queue
        maxlen = self.queue_size
        channel = self.channel
        now_us = self.clock_us()
        offset_us = self._checked_offset_us()
        oldest_us = now_us - int(MAX_STAMP_AGE_S * 1e6)
        got = 0
        reads = 0
        while reads < limit:
            try:
                raw, ancdata, _, _ = recvmsg(size, anc_size, dontwait)
            except BlockingIOError:
                break
            reads += 1
            d = unpackb(raw, raw=False)
            aid = d["arbitration_id"]
            ext = d["is_extended_id"]
            if ext:
                if extended is not None and aid not in extended:
                    continue
            elif standard is not None and aid not in standard:
                continue
            fd = d["is_fd"]
            if fd and not fd_bus:
                continue
            flags = (FLAG_EXTENDED if ext else 0) | (FLAG_ERROR if d["is_error_frame"] else 0)
            if fd:
                flags |= FLAG_FD | (FLAG_BRS if d["bitrate_switch"] else 0) | (
                    FLAG_ESI if d["error_state_indicator"] else 0)
            elif d["is_remote_frame"]:
                flags |= FLAG_REMOTE
            if ancdata:
                sec, ns = _TIMESPEC.unpack_from(ancdata[0][2])
                t_us = round((sec + ns * 1.0e-9) * 1e6) - offset_us  # as python-can's stamp
            else:
                t_us = self.clock_us()
            if t_us > now_us + CLOCK_STEP_US:
                now_us = self.clock_us()
            if not oldest_us <= t_us <= now_us + CLOCK_STEP_US:
                t_us = self.clock_us()
                self.restamped += 1
            elif t_us < self._last_us:
                t_us = self._last_us
                self.reordered += 1
            else:
                self._last_us = t_us
            frame = (t_us / 1e6, aid, flags, bytes(d["data"]), channel)
            if aid in watch and not ext:
                with self.lock:
                    self.watched.append(frame)
                continue
            with self.lock:
                if len(queue) == maxlen:
                    self.dropped += 1
                queue.append(frame)
                self.received += 1
            got += 1
        self._reads = reads
        return got

    def _read(self, bus: can.BusABC) -> bool:
        """Blocking mode: read until a read times out or the stop; True if any frame came."""
        recv = bus.recv
        timeout = self.recv_timeout_s
        stop = self._stop
        queue = self.queue
        lock = self.lock
        clock = self.clock_us
        maxlen = self.queue_size
        channel = self.channel
        got = False
        while not stop.is_set() and self._fault is None:
            msg = recv(timeout)
            if msg is None:
                return got
            got = True
            flags = message_flags(msg)
            arbitration_id = msg.arbitration_id
            data = bytes(msg.data)
            if arbitration_id in self.watch and not flags & FLAG_EXTENDED:
                with lock:  # an estimate frame's ID: not an input
                    self.watched.append((clock() / 1e6, arbitration_id, flags, data, channel))
                continue
            with lock:
                t_s = clock() / 1e6  # stamped under the lock: see FrameReader.lock
                if len(queue) == maxlen:
                    self.dropped += 1  # the append drops the oldest
                queue.append((t_s, arbitration_id, flags, data, channel))
            self.received += 1
        return got

    def _lose(self, bus: can.BusABC, exc: BaseException, delay_s: float) -> None:
        self.lost += 1
        self.last_error = _one_line(exc)
        log.warning("bus %s lost: %s; reopening in %.1f s", self.name or bus.channel_info,
                    self.last_error, delay_s)
        with self.bus_lock:
            self.bus = None
            self.fd = -1
            self.udp = None
        with self.read_lock:  # no drain of the step is still on it
            _shutdown(bus)
        self._stop.wait(delay_s)

    def _reopen(self, delay_s: float) -> bool:
        try:
            bus = self.opener()
        except BusError as exc:
            self.failed_opens += 1
            self.last_error = _one_line(exc)
            log.warning("bus not reopened: %s; next try in %.1f s", self.last_error, delay_s)
            self._stop.wait(delay_s)
            return False
        if self._stop.is_set():
            _shutdown(bus)
            return True
        self._install(bus)
        self.reopened += 1
        log.warning("bus %s reopened (lost %d times so far)", self.name or bus.channel_info,
                    self.lost)
        return True


def _shutdown(bus: can.BusABC) -> None:
    try:
        bus.shutdown()
    except Exception as exc:  # a bus that is gone may fail to close
        log.debug("shutting %s down: %s", bus.channel_info, exc)


def _one_line(exc: BaseException) -> str:
    """The first line of the exception's text, with its cause's (python-can wraps the
    OSError that says what happened)."""
    text = str(exc).strip()
    line = text.splitlines()[0] if text else type(exc).__name__
    cause = exc.__cause__
    for _ in range(3):
        if cause is None:
            break
        more = str(cause).strip()
        if more and more.splitlines()[0] not in line:
            line += f" ({more.splitlines()[0]})"
        cause = cause.__cause__
    return line
