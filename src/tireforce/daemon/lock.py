"""One ``tireforce run`` per bus and per output file: advisory locks (``flock``).

A run takes, before it opens anything, an exclusive lock on one file per bus (interface and
channel) and one per output (``--csv``, ``--out-log``, ``--in-log``, by its device and inode:
a hard link or another path to the same file is the same output; the CLI makes a missing
output file first) in the lock directory, and writes its PID into each. A second run on
the same bus or with the same output is refused with the first one's PID (exit 2), unless
``--force`` (then it only warns). The locks go with the process: the kernel drops them
when it ends, however it ends (no stale lock after a crash or SIGKILL).

The lock directory: ``$RUNTIME_DIRECTORY`` (systemd's ``RuntimeDirectory=``), else
``/run/lock/tireforce`` where ``/run/lock`` is writable (root), else
``$XDG_RUNTIME_DIR/tireforce`` (a user's session), else ``<temp dir>/tireforce-<uid>``
(mode 0700). Runs that share no lock directory (different users, a private /tmp) do not see
each other's locks.
"""

from __future__ import annotations

import fcntl
import hashlib
import logging
import os
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path

from tireforce.config import ConfigError, ConfigProblem

__all__ = ["RunLocks", "lock_dir"]

log = logging.getLogger(__name__)


def lock_dir(environ: Mapping[str, str]) -> Path:
    """The lock directory (see the module docstring), created if need be."""
    candidates: list[Path] = []
    if environ.get("RUNTIME_DIRECTORY"):
        candidates.append(Path(environ["RUNTIME_DIRECTORY"].split(":")[0]))
    if os.access("/run/lock", os.W_OK):
        candidates.append(Path("/run/lock/tireforce"))
    if environ.get("XDG_RUNTIME_DIR"):
        candidates.append(Path(environ["XDG_RUNTIME_DIR"]) / "tireforce")
    candidates.append(Path(tempfile.gettempdir()) / f"tireforce-{os.getuid()}")
    for path in candidates:
        try:
            path.mkdir(mode=0o700, parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(path, os.W_OK | os.X_OK):
            return path
    raise OSError(f"no writable lock directory (tried {', '.join(map(str, candidates))})")


def _name(text: str) -> str:
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", text)[:80]
    return f"{safe}-{hashlib.sha256(text.encode()).hexdigest()[:12]}.lock"


class RunLocks:
    """The locks of one run (kept open until :meth:`release` or the process's end)."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self._fds: list[int] = []

    def take(self, what: str, key: str, force: bool) -> None:
        """Lock ``key`` (``what`` names it in the messages).

        :raises ConfigError: another process holds it (and not ``force``)."""
        path = self.directory / _name(key)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                other = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            finally:
                os.close(fd)
            message = (f"in use by another tireforce run (PID {other}; lock {path})")
            if force:
                log.warning("%s: %s; going on (--force)", what, message)
                return
            raise ConfigError([ConfigProblem("tireforce run", what, "", message
                                             + "; --force to run all the same")]) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fds.append(fd)

    def release(self) -> None:
        for fd in self._fds:
            os.close(fd)
        self._fds.clear()
