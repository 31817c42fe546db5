"""The frame record shared by every log reader, its flag bits, and the reader errors.

A frame is a plain tuple (cheap to build in the hot loop of a reader):

``(timestamp_s, arbitration_id, flags, data, channel)``

* ``timestamp_s`` -- float, seconds, as written in the log (candump: the recording
  device's clock, often epoch seconds; BLF: epoch seconds; ASC: seconds since the start
  of the measurement);
* ``arbitration_id`` -- int, the 11-bit or 29-bit CAN ID without any flag bits (for an
  error frame: the error class bits, without ``CAN_ERR_FLAG``);
* ``flags`` -- int, an OR of the ``FLAG_*`` constants below;
* ``data`` -- bytes, the payload (empty for remote frames), 0..8 bytes classic,
  0..64 bytes CAN FD;
* ``channel`` -- str, the interface name or number as written in the log (``''`` when
  the log has none).
"""

from __future__ import annotations

import os
from typing import NamedTuple

__all__ = [
    "FLAG_BRS",
    "FLAG_ERROR",
    "FLAG_ESI",
    "FLAG_EXTENDED",
    "FLAG_FD",
    "FLAG_REMOTE",
    "BadLine",
    "LogError",
    "LogFrame",
]

#: ``(timestamp_s, arbitration_id, flags, data, channel)``; see the module docstring.
LogFrame = tuple[float, int, int, bytes, str]

FLAG_EXTENDED = 1  #: 29-bit identifier
FLAG_REMOTE = 2  #: remote transmission request (no data)
FLAG_ERROR = 4  #: error frame
FLAG_FD = 8  #: CAN FD frame
FLAG_BRS = 16  #: CAN FD bit rate switch
FLAG_ESI = 32  #: CAN FD error state indicator


class LogError(Exception):
    """The file is not a readable log (or it broke off in a way the reader cannot skip).

    :ivar path: the file, as a string.
    :ivar reason: what is wrong, one line.
    """

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        self.path = os.fspath(path)
        self.reason = reason
        super().__init__(self.path, reason)

    def __str__(self) -> str:
        return f"{self.path}: {self.reason}"


class BadLine(NamedTuple):
    """One malformed line of a text log, or one broken object of a BLF file, skipped by the
    reader and reported to the caller (the reader goes on after it).

    ``str()`` is the one-line report: ``FILE:LINE: REASON: 'TEXT'`` for a line,
    ``FILE: byte OFFSET: REASON`` for a BLF object.
    """

    path: str
    line_no: int  # 1-based; 0 for a BLF object
    text: str  # the line, truncated to 120 characters ('' for a BLF object)
    reason: str
    byte_offset: int | None = None  # BLF: where the broken object starts in the file

    def __str__(self) -> str:
        if self.byte_offset is not None:
            return f"{self.path}: byte {self.byte_offset}: {self.reason}"
        return f"{self.path}:{self.line_no}: {self.reason}: {self.text!r}"
