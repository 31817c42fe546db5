"""The systemd notify protocol (``sd_notify(3)``) without libsystemd.

A :class:`Notifier` sends newline-separated assignments (``READY=1``, ``STATUS=...``,
``WATCHDOG=1``, ``STOPPING=1``) as one datagram on an ``AF_UNIX`` ``SOCK_DGRAM`` socket to
the address in ``$NOTIFY_SOCKET``: a filesystem path (``/run/systemd/notify``) or, with a
leading ``@``, a name in Linux's abstract namespace (the ``@`` becomes a NUL byte). The
configuration is read only from the mapping given to :meth:`Notifier.from_environ` (the
daemon passes ``os.environ``); nothing else is consulted.

The watchdog follows ``sd_watchdog_enabled(3)``: ``$WATCHDOG_USEC`` (a positive integer of
microseconds) enables it, unless ``$WATCHDOG_PID`` is set and names another process.
:attr:`Notifier.watchdog_interval_s` is half the timeout, the period systemd recommends for
``WATCHDOG=1``; the step loop calls :meth:`Notifier.watchdog_if_due` (or
:meth:`Notifier.watchdog` on its own schedule), so a hung loop stops the pings and systemd
restarts the service.

Notification never fails the daemon: without ``$NOTIFY_SOCKET`` every method is a cheap
no-op; sends are non-blocking; any :class:`OSError` is logged once per kind (exception type
and errno, so a dead receiver does not log on every step) and swallowed.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Mapping

__all__ = ["Notifier", "notify_address"]

_WATCHDOG = b"WATCHDOG=1"

log = logging.getLogger(__name__)

_MICROSECONDS_PER_SECOND = 1_000_000


def notify_address(value: str) -> str | bytes | None:
    """The socket address for a ``$NOTIFY_SOCKET`` value, or None if it is not one.

    ``/path`` is a filesystem socket, ``@name`` the abstract name ``\\0name`` (returned as
    bytes). Other forms (relative paths, ``vsock:`` addresses) are not supported.
    """
    if value.startswith("/"):
        return value
    if value.startswith("@") and len(value) > 1:
        return b"\0" + value[1:].encode()
    return None


def _single_line(text: str) -> str:
    """``text`` without line breaks: a newline would start a new assignment."""
    return " ".join(text.splitlines())


class Notifier:
    """Sends systemd notifications; disabled (every call a no-op) without a socket."""

    def __init__(
        self,
        address: str | bytes | None,
        watchdog_usec: int | None = None,
    ) -> None:
        self._address = address
        self._watchdog_interval_s = (
            watchdog_usec / _MICROSECONDS_PER_SECOND / 2
            if address is not None and watchdog_usec is not None and watchdog_usec > 0
            else None
        )
        self._socket: socket.socket | None = None
        self._ping_socket: socket.socket | None = None
        self._logged: set[tuple[str, int | None]] = set()
        self._last_watchdog: float | None = None

    @classmethod
    def from_environ(cls, environ: Mapping[str, str], *, pid: int | None = None) -> Notifier:
        """A notifier configured by ``NOTIFY_SOCKET``, ``WATCHDOG_USEC`` and ``WATCHDOG_PID``.

        ``pid`` is this process's id (``os.getpid()`` by default), compared with
        ``WATCHDOG_PID``. A malformed value is logged and disables what it configures.
        """
        raw_socket = environ.get("NOTIFY_SOCKET", "")
        address = notify_address(raw_socket) if raw_socket else None
        if raw_socket and address is None:
            log.warning("systemd notify: unsupported NOTIFY_SOCKET %r; notifications off",
                        raw_socket)
        return cls(address, _watchdog_usec(environ, os.getpid() if pid is None else pid))

    @property
    def enabled(self) -> bool:
        """Whether notifications are sent (``$NOTIFY_SOCKET`` is a supported address)."""
        return self._address is not None

    @property
    def watchdog_interval_s(self) -> float | None:
        """Seconds between ``WATCHDOG=1`` pings (half of ``$WATCHDOG_USEC``), None if off."""
        return self._watchdog_interval_s

    def ready(self, status: str | None = None) -> None:
        """``READY=1`` (start-up finished), with an optional ``STATUS=`` line."""
        lines = ["READY=1"]
        if status is not None:
            lines.append(f"STATUS={_single_line(status)}")
        self._send(lines)

    def status(self, text: str) -> None:
        """``STATUS=text``: the one-line status ``systemctl status`` shows."""
        self._send([f"STATUS={_single_line(text)}"])

    def watchdog(self) -> None:
        """``WATCHDOG=1`` now; a no-op when the watchdog is off."""
        if self._watchdog_interval_s is not None:
            self._send(["WATCHDOG=1"])

    def watchdog_if_due(self, now: float) -> bool:
        """``WATCHDOG=1`` if :attr:`watchdog_interval_s` has passed since the last ping.

        ``now`` is a monotonic time in seconds (``time.monotonic()``); the first call pings.
        Returns whether a ping was sent.
        """
        interval = self._watchdog_interval_s
        if interval is None:
            return False
        last = self._last_watchdog
        if last is not None and now - last < interval:
            return False
        self._last_watchdog = now
        self._ping()
        return True

    def _ping(self) -> None:
        """``WATCHDOG=1`` on a socket connected once: a ``sendto`` converts its address
        every time (objects made each ping); a failure drops the socket (reconnected at
        the next ping: a restarted manager)."""
        address = self._address
        if address is None:
            return
        try:
            sock = self._ping_socket
            if sock is None:
                sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                sock.setblocking(False)
                self._ping_socket = sock
                sock.connect(address)
            sock.send(_WATCHDOG)
        except OSError as exc:
            if self._ping_socket is not None:
                self._ping_socket.close()
                self._ping_socket = None
            self._log_failure(exc)

    def stopping(self) -> None:
        """``STOPPING=1``: the service is shutting down."""
        self._send(["STOPPING=1"])

    def close(self) -> None:
        """Close the socket (a later notification opens a new one)."""
        if self._socket is not None:
            self._socket.close()
            self._socket = None
        if self._ping_socket is not None:
            self._ping_socket.close()
            self._ping_socket = None

    def _send(self, lines: list[str]) -> None:
        address = self._address
        if address is None:
            return
        payload = "\n".join(lines).encode()
        try:
            if self._socket is None:
                sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                sock.setblocking(False)
                self._socket = sock
            self._socket.sendto(payload, address)
        except OSError as exc:
            self._log_failure(exc)

    def _log_failure(self, exc: OSError) -> None:
        kind = (type(exc).__name__, exc.errno)
        if kind in self._logged:
            return
        self._logged.add(kind)
        log.warning("systemd notify to %r failed (%s; not logged again for this error)",
                    self._address, exc)


def _watchdog_usec(environ: Mapping[str, str], pid: int) -> int | None:
    """``$WATCHDOG_USEC`` if the watchdog is on for ``pid`` (``sd_watchdog_enabled(3)``)."""
    raw_usec = environ.get("WATCHDOG_USEC")
    if raw_usec is None:
        return None
    try:
        usec = int(raw_usec)
    except ValueError:
        usec = 0
    if usec <= 0:
        log.warning("systemd notify: invalid WATCHDOG_USEC %r; watchdog off", raw_usec)
        return None
    raw_pid = environ.get("WATCHDOG_PID")
    if raw_pid is not None:
        try:
            watchdog_pid = int(raw_pid)
        except ValueError:
            watchdog_pid = 0
        if watchdog_pid <= 0:
            log.warning("systemd notify: invalid WATCHDOG_PID %r; watchdog off", raw_pid)
            return None
        if watchdog_pid != pid:
            log.debug("systemd notify: WATCHDOG_PID %d is not this process (%d); watchdog off",
                      watchdog_pid, pid)
            return None
    return usec
