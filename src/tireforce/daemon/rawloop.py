"""The SocketCAN bus of the daemon's lean path: its raw socket, lost and reopened.

:class:`RawReader` stands where a :class:`~tireforce.daemon.reader.FrameReader` stands for
the statistics (``received``, ``dropped``, ``restamped``, ``reordered``, ``lost``,
``reopened``, ``bus``), without a thread: the step loop
(:meth:`tireforce.daemon.service.Daemon._loop_raw`) reads the socket itself at each
deadline. Its counts are floats (an int over 255 is an object made per frame); the
daemon's statistics take them as ints.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from tireforce.bus import BusError
from tireforce.daemon.rawcan import RawCan

log = logging.getLogger(__name__)


class RawReader:
    """The raw socket of one SocketCAN bus, its losses and reopens (module docstring)."""

    def __init__(self, opener: Callable[[], RawCan], name: str, *, backoff_min_s: float,
                 backoff_max_s: float) -> None:
        self.opener = opener
        self.name = name
        self.channel = ""
        self.bus: RawCan | None = None
        self.received = 0.0
        self.dropped = 0.0
        """Frames the kernel dropped (its receive buffer full: SO_RXQ_OVFL)."""
        self.kernel_drops = -1.0
        """The socket's drop count last read (-1: none reported yet)."""
        self.restamped = 0.0
        self.reordered = 0.0
        self.lost = 0
        self.reopened = 0
        self.failed_opens = 0
        self.last_error = ""
        self.backoff_min_s = backoff_min_s
        self.backoff_max_s = backoff_max_s
        self._delay_s = backoff_min_s
        self._next_try_s = 0.0

    def open(self) -> None:
        """:raises BusError: at start, the caller's error."""
        self.bus = self.opener()

    def lose(self, exc: BaseException) -> None:
        """The socket failed: close it; reopened by :meth:`retry` with backoff."""
        bus = self.bus
        self.bus = None
        self.lost += 1
        self.kernel_drops = -1.0
        self.last_error = str(exc).strip().splitlines()[0] if str(exc).strip() else type(
            exc).__name__
        log.warning("bus %s lost: %s; reopening in %.1f s", self.name, self.last_error,
                    self._delay_s)
        self._next_try_s = time.monotonic() + self._delay_s
        if bus is not None:
            try:
                bus.close()
            except OSError as err:
                log.debug("closing %s: %s", self.name, err)

    def retry(self, now_s: float) -> bool:
        """Reopen a lost socket when its backoff has passed; whether it is open."""
        if self.bus is not None:
            return True
        if now_s < self._next_try_s:
            return False
        try:
            bus = self.opener()
        except BusError as exc:
            self.failed_opens += 1
            self.last_error = str(exc)
            self._delay_s = min(2.0 * self._delay_s, self.backoff_max_s)
            self._next_try_s = now_s + self._delay_s
            log.warning("bus not reopened: %s; next try in %.1f s", self.last_error,
                        self._delay_s)
            return False
        self.bus = bus
        self.reopened += 1
        self._delay_s = self.backoff_min_s
        log.warning("bus %s reopened (lost %d times so far)", self.name, self.lost)
        return True

    def close(self) -> None:
        bus, self.bus = self.bus, None
        if bus is not None:
            bus.close()
