"""The limits on everything tireforce reads, in one place (docs/explanation/reliability.md lists
them), and the one way a small input file is read: :func:`read_limited`.

A small input (a configuration file, a DBC, ``--steps-from``) is opened once and read up to
its limit plus one byte, whatever it is: a regular file, a FIFO, ``/dev/stdin``, a
character device such as ``/dev/zero``. Past the limit it is refused, so that nothing read
grows without bound. Logs are streamed (:mod:`tireforce.logs.source`) and have limits of
their own below.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

__all__ = [
    "CONFIG_MAX_BYTES",
    "DBC_MAX_BYTES",
    "GZIP_MAX_RATIO",
    "GZIP_RATIO_AFTER_BYTES",
    "LINE_MAX_BYTES",
    "MANIFEST_MAX_BYTES",
    "STEPS_MAX_BYTES",
    "TEXT_MAX",
    "YAML_MAX_DEPTH",
    "YAML_MAX_INT_DIGITS",
    "YAML_MAX_NODES",
    "InputTooLargeError",
    "cut",
    "file_id",
    "read_limited",
]

CONFIG_MAX_BYTES = 1 << 20
"""A YAML configuration file (top-level, vehicle, tuning, profile): 1 MiB (the shipped ones
have 1-12 KB)."""
DBC_MAX_BYTES = 16 << 20
"""A DBC file: 16 MiB (a whole car's DBC has about 1 MB)."""
STEPS_MAX_BYTES = 1 << 30
"""A ``--steps-from`` CSV: 1 GiB (about 3 days of 100 Hz steps)."""
MANIFEST_MAX_BYTES = 64 << 20
"""A ``tireforce batch`` manifest (CSV or YAML): 64 MiB (a row has about 100-200 bytes: some
300,000 logs; a glob names many logs in one row). A YAML manifest also has the YAML limits
below."""
YAML_MAX_NODES = 100_000
"""YAML nodes of a configuration file, aliases counted with everything they stand for
(the alias bomb's defence): the shipped files have a few hundred."""
YAML_MAX_DEPTH = 50
"""Nested YAML sequences and mappings (the shipped files nest 3 deep)."""
YAML_MAX_INT_DIGITS = 30
"""Digits of a YAML integer (Python refuses more than 4300 with a traceback)."""
LINE_MAX_BYTES = 1 << 16
"""A line of a text log (candump, ASC): 64 KiB (a candump line of a 64-byte CAN FD frame
has about 170 characters). A longer line ends the reading: the data is not a text log."""
GZIP_MAX_RATIO = 100
"""A gzip log that expands more than this many times its compressed size is a
decompression bomb, refused (candump text compresses 5-15x, BLF about 1.5x; gzip's
largest ratio, of repeated bytes, is about 1030x)..."""
GZIP_RATIO_AFTER_BYTES = 64 << 20
"""... once more than 64 MiB have been decompressed (a small file may have any ratio)."""
TEXT_MAX = 200
"""Characters of a quoted value or a library's message in an error line."""


class InputTooLargeError(Exception):
    """An input beyond its limit; ``str()`` is one line (what, the limit)."""


def cut(text: str, limit: int = TEXT_MAX) -> str:
    """``text`` on one line and at most ``limit`` characters (with ``...`` if cut)."""
    one = " ".join(text.split("\n"))
    return one if len(one) <= limit else one[: limit - 3] + "..."


def read_limited(path: Path, limit: int, what: str) -> bytes:
    """The whole content of a small input, read once, at most ``limit`` bytes.

    :raises InputTooLargeError: more than ``limit`` bytes (a regular file by its size,
        before reading; anything else after ``limit`` + 1 bytes).
    :raises OSError: as ``open`` and ``read`` raise it.
    """
    with open(path, "rb", buffering=0) as f:
        st = os.fstat(f.fileno())
        if st.st_size > limit and stat.S_ISREG(st.st_mode):
            raise InputTooLargeError(
                f"{st.st_size} bytes: larger than the limit for {what} ({limit} bytes)")
        chunks: list[bytes] = []
        size = 0
        while size <= limit:
            chunk = f.read(min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    if size > limit:
        raise InputTooLargeError(f"more than {limit} bytes: larger than the limit for {what}")
    return b"".join(chunks)


def file_id(path: Path) -> tuple[int, int] | None:
    """``(st_dev, st_ino)`` of a file (symbolic links followed), None if it does not exist
    or cannot be looked at: how two names are told to be one file (a hard link, a
    symbolic link, ``/dev/fd/N``)."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return (st.st_dev, st.st_ino)
