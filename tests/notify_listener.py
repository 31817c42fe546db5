"""A systemd notify socket for tests: an AF_UNIX datagram socket bound at a path, read by a
thread that keeps every message with its arrival time (monotonic, us)."""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from pathlib import Path
from types import TracebackType


class NotifyListener:
    """``with NotifyListener(path) as n:``; ``n.messages`` is [(t_us, text)]."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.messages: list[tuple[int, str]] = []
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.bind(str(path))
        self._sock.settimeout(0.2)
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._listen)

    def _listen(self) -> None:
        while not self._done.is_set():
            with contextlib.suppress(TimeoutError):
                data = self._sock.recv(4096)
                self.messages.append((time.monotonic_ns() // 1000, data.decode()))

    def __enter__(self) -> NotifyListener:
        self._thread.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._done.set()
        self._thread.join()
        self._sock.close()
