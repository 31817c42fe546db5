"""The one way a DBC (or another cantools database file) is loaded: read once, at most
:data:`~tireforce.limits.DBC_MAX_BYTES`, then parsed by cantools from the text.

cantools' own ``load_file`` reads the whole file, whatever it is (``/dev/zero`` for ever)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cantools

from tireforce.limits import DBC_MAX_BYTES, InputTooLargeError, cut, read_limited

__all__ = ["DbcError", "load_dbc", "message_is_fd"]

_FORMATS = {"dbc": "cp1252", "sym": "cp1252", "kcd": "utf-8", "arxml": "utf-8"}


class DbcError(Exception):
    """The file cannot be loaded; ``str()`` is one line, cut to a few hundred characters
    (a broken DBC line is not echoed whole)."""


def load_dbc(path: Path, strict: bool = True) -> Any:
    """A cantools database from ``path`` (the format by its extension, as cantools tells
    it; any other extension: every format cantools knows).

    :raises DbcError: unreadable, larger than the limit, or not loadable."""
    try:
        raw = read_limited(path, DBC_MAX_BYTES, "a DBC file")
    except InputTooLargeError as exc:
        raise DbcError(str(exc)) from None
    except OSError as exc:
        raise DbcError(f"cannot read it: {exc.strerror or exc}") from None
    ext = Path(path).suffix[1:].lower()
    encoding = _FORMATS.get(ext, "utf-8")
    text = raw.decode(encoding, errors="replace")
    try:
        return cantools.database.load_string(text, database_format=ext if ext in _FORMATS
                                             else None, strict=strict)
    except Exception as exc:  # cantools raises many kinds; all mean "not loadable"
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DbcError(cut(first)) from None


def message_is_fd(message: Any) -> bool:
    """Whether a DBC message can only be a CAN FD frame: the DBC says so (``VFrameFormat``)
    or it is longer than a classic frame's 8 bytes (opendbc's FD DBCs say nothing)."""
    return bool(getattr(message, "is_fd", False)) or int(message.length) > 8
