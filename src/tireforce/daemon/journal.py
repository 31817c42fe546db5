"""Logging to stderr in a form journald files correctly.

Under systemd, stderr is a stream to the journal and ``$JOURNAL_STREAM`` names it
(``device:inode``); each line then starts with its syslog priority, ``<3>`` to ``<7>``
(``sd-daemon(3)``), and carries no timestamp (the journal has its own). Elsewhere (a
terminal, a test) lines are ``LEVEL logger: message`` as for the other commands.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from typing import TextIO

PRIORITIES = {logging.CRITICAL: 2, logging.ERROR: 3, logging.WARNING: 4, logging.INFO: 6,
              logging.DEBUG: 7}
"""Python's levels as syslog priorities (crit, err, warning, info, debug)."""

PLAIN_FORMAT = "%(levelname)s %(name)s: %(message)s"


class JournalFormatter(logging.Formatter):
    """``<priority>logger: message``; every line of a multi-line record (a traceback)
    gets the prefix, so the journal keeps them at the record's priority."""

    def format(self, record: logging.LogRecord) -> str:
        prefix = f"<{PRIORITIES.get(record.levelno, 6)}>"
        text = f"{record.name}: {super().format(record)}"
        return "\n".join(prefix + line for line in text.splitlines())


def stderr_is_journal(environ: Mapping[str, str], stream: TextIO) -> bool:
    """Whether ``stream`` is the journal stream ``$JOURNAL_STREAM`` names."""
    value = environ.get("JOURNAL_STREAM", "")
    device, sep, inode = value.partition(":")
    if not sep:
        return False
    try:
        st = os.fstat(stream.fileno())
        return (st.st_dev, st.st_ino) == (int(device), int(inode))
    except (OSError, ValueError):
        return False


def configure_logging(level: str, environ: Mapping[str, str], stream: TextIO) -> None:
    """Log at ``level`` to ``stream``: priority prefixes when it is the journal."""
    handler = logging.StreamHandler(stream)
    handler.setFormatter(JournalFormatter() if stderr_is_journal(environ, stream)
                         else logging.Formatter(PLAIN_FORMAT))
    logging.basicConfig(level=level, handlers=[handler], force=True)
