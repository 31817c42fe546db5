"""Fast reader of candump ``-L`` text logs (plain or gzip-compressed).

One frame per line::

    (1436509052.249713) vcan0 12345678#112233
    (1436509052.249713) vcan0 123#R5
    (1436509052.249713) vcan0 123##1112233

* timestamp: seconds (float) in parentheses;
* channel: the interface name, kept as written;
* frame: ``ID#DATA`` with a 3-hex-digit standard ID (<= 0x7FF) or an 8-hex-digit extended
  ID (<= 0x1FFFFFFF); ``ID#R`` / ``ID#R<dlc>`` remote frames (no data); ``ID##<f><DATA>``
  CAN FD with one hex flags digit ``f`` (bit 0 BRS, bit 1 ESI); an 8-digit ID with
  ``CAN_ERR_FLAG`` (0x20000000) is an error frame, reported with :data:`FLAG_ERROR` and the
  ID without the flag. DATA is hex, 2 digits a byte, optionally with ``.`` between bytes;
  at most 8 bytes classic, 0-8/12/16/20/24/32/48/64 bytes CAN FD.
* An optional 4th field ``R``/``T`` (direction, written by python-can) is ignored.

The file is read once, in blocks of whole lines (about 1 MiB: memory does not grow with the
log); a line in the common shape goes through a short path of ``str.split``, ``float``, a
dict of already-seen IDs and ``bytes.fromhex``. Anything else falls through to
:func:`_parse_line`, which alone defines what is valid: the short path accepts a line only
if :func:`_parse_line` would give the same frame.

Errors:

* a malformed line is reported through ``on_bad_line`` (1-based line number, reason) and
  skipped; blank lines are ignored;
* a last line without a terminating newline is reported as incomplete and skipped (a log
  cut in the middle of a line could otherwise yield a frame with part of its data);
* a file that is not a candump log -- NUL bytes or undecodable UTF-8 in its first 50
  non-blank lines, or no valid frame among them -- raises :class:`LogError` when
  :func:`iter_candump` is called, before any frame or bad line is delivered; a missing
  file too. An empty file yields nothing;
* a gzip stream that breaks off: what decompressed is read as above, then
  :class:`LogError` is raised at the end of the iteration, naming the line it broke in
  (that line is not reported on its own).
"""

from __future__ import annotations

import logging
import math
import operator
from collections.abc import Callable, Collection, Iterator
from pathlib import Path

from tireforce.limits import LINE_MAX_BYTES
from tireforce.logs.frames import (
    FLAG_BRS,
    FLAG_ERROR,
    FLAG_ESI,
    FLAG_EXTENDED,
    FLAG_FD,
    FLAG_REMOTE,
    BadLine,
    LogError,
    LogFrame,
)
from tireforce.logs.source import CHUNK, GZIP_MAGIC, LogSource, open_source

__all__ = ["DROPPED_IDS_MAX", "GZIP_MAGIC", "HEAD_LINES", "count_dropped", "is_candump_line",
           "iter_candump"]

_log = logging.getLogger(__name__)

#: Non-blank lines at the start of a file that must hold at least one valid frame.
HEAD_LINES = 50


_CAN_ERR_FLAG = 0x20000000
_CAN_EFF_MASK = 0x1FFFFFFF
_CAN_SFF_MASK = 0x7FF
_CLASSIC_MAX = 8
_FD_LENGTHS = frozenset((0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64))
_HEX = frozenset("0123456789abcdefABCDEF")
_DIRECTIONS = frozenset(("R", "T", "r", "t"))
_TEXT_MAX = 120  # characters of a bad line kept in BadLine.text
_HEAD_BLOCK_LINES = 1 << 16  # lines read at most to find the head's non-blank lines
_ID_CACHE_MAX = 1 << 16  # distinct ID strings remembered by the short path

# (can_id, flags) of the ID strings already parsed, for the short path; error IDs excluded.
_IdCache = dict[str, tuple[int, int]]


class _BadLineError(Exception):
    """A malformed line; ``args[0]`` is the reason."""


def iter_candump(path: Path, on_bad_line: Callable[[BadLine], None],
                 keep: Collection[int] | None = None,
                 dropped: dict[int, int] | None = None,
                 source: LogSource | None = None) -> Iterator[LogFrame]:
    """Read a candump ``-L`` log (plain or gzip, told by the magic bytes) frame by frame.

    The file is opened once and streamed in chunks of whole lines (memory does not grow
    with the log); its head is read and checked when this function is called, so a file
    that is not a candump log raises :class:`LogError` here, before anything is yielded.

    :param path: the log file.
    :param on_bad_line: called with each malformed line, in file order, interleaved with
        the frames yielded around it.
    :param keep: if given, only frames with these IDs (and error frames) are yielded; the
        others are counted per ID into ``dropped`` as soon as their ID is read, without
        parsing their timestamp and data (a replay drops them unread anyway).
    :param source: the log already opened (:func:`~tireforce.logs.source.open_source`).
    :returns: an iterator of ``(timestamp_s, arbitration_id, flags, data, channel)``.
    :raises LogError: file missing or unreadable, not a candump log, or (during the
        iteration) a gzip stream that breaks off or a line longer than
        :data:`~tireforce.limits.LINE_MAX_BYTES`.
    """
    name = str(path)
    src = source if source is not None else open_source(Path(path))
    blocks = _blocks(name, src)
    try:
        lines, partial, late_error = _head_block(blocks)
    except BaseException:
        src.close()
        raise
    ids: _IdCache = {}
    try:
        head, start = _scan_head(name, lines, partial, ids)
    except BaseException:
        src.close()
        raise
    return _frames(name, src, blocks, lines, start, head, partial, late_error, ids,
                   on_bad_line, keep, dropped if dropped is not None else {})


class _Block:
    """Whole lines of the file (without their newlines), the text they came from checked
    for the careful path, and the number of the line before the first."""

    __slots__ = ("base", "careful", "error", "lines", "partial")

    def __init__(self, lines: list[str], careful: bool, base: int) -> None:
        self.lines = lines
        self.careful = careful
        self.base = base
        self.partial = ""  # at the end: a last line without its newline
        self.error: str | None = None  # at the end: why the file could not be read on


def _blocks(path: str, src: LogSource) -> Iterator[_Block]:
    """The file in blocks of whole lines; the last block has the partial line and the
    error, if any (a gzip stream that breaks off)."""
    carry = b""
    base = 0
    first = True
    while True:
        error: str | None = None
        try:
            chunk = src.read(CHUNK)
        except OSError as exc:
            chunk = b""
            error = f"{exc} after {src.decompressed} decompressed bytes" if src.compressed \
                else f"cannot read: {exc.strerror or exc}"
        if not chunk:
            text = _decode(carry, first)
            block = _Block([], False, base)
            block.partial = text
            block.error = error
            yield block
            return
        data = carry + chunk if carry else chunk
        cut = data.rfind(b"\n")
        if cut < 0:
            carry = data
            if len(carry) > LINE_MAX_BYTES:
                raise LogError(path, f"line {base + 1}: longer than {LINE_MAX_BYTES} bytes "
                               "without a newline: not a candump log")
            continue
        carry = data[cut + 1:]
        if len(carry) > LINE_MAX_BYTES:
            line_no = base + data.count(b"\n", 0, cut) + 2
            raise LogError(path, f"line {line_no}: longer than "
                           f"{LINE_MAX_BYTES} bytes without a newline: not a candump log")
        text = _decode(data[:cut], first)
        first = False
        lines = text.split("\n")
        yield _Block(lines, _needs_careful_path(text), base)
        base += len(lines)


def _decode(raw: bytes, first: bool) -> str:
    # Undecodable bytes become lone surrogates: non-ASCII, so they fail the line they are
    # in (a LogError if that line is in the head, see _scan_head).
    text = raw.decode("utf-8", errors="surrogateescape")
    if first and text.startswith("\ufeff"):
        text = text[1:]
    return text


def _head_block(blocks: Iterator[_Block]) -> tuple[list[str], str, str | None]:
    """The lines of the first blocks, enough for the head (:data:`HEAD_LINES` non-blank
    lines, or the whole file), the partial last line if the file ends there, and the
    error at its end, if any."""
    lines: list[str] = []
    non_blank = 0
    for block in blocks:
        if block.error is not None or block.partial or not block.lines:
            return lines, block.partial, block.error
        lines.extend(block.lines)
        non_blank += sum(1 for line in block.lines if line and not line.isspace())
        if non_blank >= HEAD_LINES or len(lines) > _HEAD_BLOCK_LINES:
            return lines, "", None
    return lines, "", None  # not reached: the last block ends the iteration


def is_candump_line(line: str) -> bool:
    """Whether one line (without its newline) is a valid candump ``-L`` frame line."""
    try:
        return _parse_line(line, {}) is not None
    except _BadLineError:
        return False


def _needs_careful_path(text: str) -> bool:
    """Whether the text has characters that the short path does not check for.

    ``float`` accepts non-ASCII digits and ``_`` separators, and the short path does not
    look at the channel field: such files take :func:`_parse_line` for every line.
    """
    return not text.isascii() or "\x00" in text or "_" in text


def _bad(path: str, line_no: int, line: str, reason: str) -> BadLine:
    return BadLine(path, line_no, line.rstrip("\r")[:_TEXT_MAX], reason)


def _scan_head(
    path: str, lines: list[str], partial: str, ids: _IdCache
) -> tuple[list[LogFrame | BadLine], int]:
    """Parse the first :data:`HEAD_LINES` non-blank lines and decide whether this is a log.

    :returns: the frames and bad lines of the head in file order, and the index in
        ``lines`` where the rest starts.
    :raises LogError: NUL bytes or undecodable text in the head, or no valid frame in it.
    """
    items: list[LogFrame | BadLine] = []
    valid = 0
    seen = 0
    index = 0
    first_bad: BadLine | None = None
    # the partial last line (no newline) counts for the decision but is never a frame
    end = len(lines) + 1 if partial.strip() else len(lines)
    while index < end and seen < HEAD_LINES:
        line = lines[index] if index < len(lines) else partial
        index += 1
        if not line or line.isspace():
            continue
        seen += 1
        if "\x00" in line:
            raise LogError(path, f"binary data (NUL bytes) in line {index}: not a candump log")
        if not line.isascii():
            try:
                line.encode("utf-8")
            except UnicodeEncodeError:
                raise LogError(
                    path, f"undecodable bytes (not UTF-8 text) in line {index}: not a candump log"
                ) from None
        try:
            frame = _parse_line(line, ids)
        except _BadLineError as exc:
            bad = _bad(path, index, line, str(exc))
            first_bad = first_bad or bad
            items.append(bad)
            continue
        if frame is None:  # not reached: the line is not blank
            continue
        valid += 1
        if index <= len(lines):
            items.append(frame)
    if seen and not valid:
        detail = f" (line {first_bad.line_no}: {first_bad.reason})" if first_bad else ""
        raise LogError(
            path, f"not a candump log: no valid frame in the first {seen} non-blank lines{detail}"
        )
    if index > len(lines):  # the partial line was looked at: drop its entry, if any
        index = len(lines)
        if items and isinstance(items[-1], BadLine) and items[-1].line_no > len(lines):
            items.pop()
    return items, index


def _frames(
    path: str,
    src: LogSource,
    blocks: Iterator[_Block],
    lines: list[str],
    start: int,
    head: list[LogFrame | BadLine],
    partial: str,
    late_error: str | None,
    ids: _IdCache,
    on_bad_line: Callable[[BadLine], None],
    keep: Collection[int] | None,
    dropped: dict[int, int],
) -> Iterator[LogFrame]:
    """The frames of the head, then of the rest of the lines, block by block, then the
    end-of-file checks."""
    with src:
        for item in head:
            if isinstance(item, BadLine):
                on_bad_line(item)
            elif keep is None or item[1] in keep or item[2] & FLAG_ERROR:
                yield item
            else:
                count_dropped(dropped, item[1])
        block: _Block | None = _Block(lines, _needs_careful_path("".join(lines)), 0)
        skip = start
        total = 0
        while block is not None:
            total = block.base + len(block.lines)
            rest = iter(block.lines)
            for _ in range(skip):  # skip the head (at most a few hundred lines)
                next(rest)
            skip = 0
            if block.careful:
                for frame in _careful_loop(path, rest, total, ids, on_bad_line):
                    if keep is None or frame[1] in keep or frame[2] & FLAG_ERROR:
                        yield frame
                    else:
                        count_dropped(dropped, frame[1])
            elif keep is None:
                yield from _fast_loop(path, rest, total, ids, on_bad_line)
            else:
                yield from _fast_filtered_loop(path, rest, total, ids, on_bad_line, keep,
                                               dropped)
            if late_error is not None or partial:
                break
            block = next(blocks, None)
            if block is not None and (block.error is not None or block.partial
                                      or not block.lines):
                partial, late_error = block.partial, block.error
                if not block.lines:
                    break
        if late_error is not None:  # the line it broke in is part of this one report
            raise LogError(path, f"line {total + 1}: {late_error}")
        if partial.strip():
            on_bad_line(
                _bad(path, total + 1, partial, "incomplete last line (no newline at end of file)")
            )


DROPPED_IDS_MAX = 1 << 16
"""Distinct IDs counted one by one in ``dropped``; the frames of any further ID are
counted under the key -1 (a log of random IDs would otherwise grow the counts without
bound)."""


def count_dropped(dropped: dict[int, int], can_id: int) -> None:
    """Count one dropped frame of ``can_id`` (bounded: :data:`DROPPED_IDS_MAX`)."""
    try:
        dropped[can_id] += 1
    except KeyError:
        if len(dropped) < DROPPED_IDS_MAX:
            dropped[can_id] = 1
        else:
            dropped[-1] = dropped.get(-1, 0) + 1


def _fast_loop(
    path: str,
    rest: Iterator[str],
    total: int,
    ids: _IdCache,
    on_bad_line: Callable[[BadLine], None],
) -> Iterator[LogFrame]:
    """The hot loop: the common line shape inline, everything else via :func:`_parse_line`.

    Line numbers are only needed for bad lines: they come from the list iterator's
    remaining length (``total - remaining`` is the 1-based number of the line just read).
    """
    fromhex = bytes.fromhex
    length_hint = operator.length_hint
    for line in rest:
        try:
            ts, channel, frame = line.split()
            if ts[0] != "(" or ts[-1] != ")":
                raise ValueError
            t = float(ts[1:-1])
            ident, data = frame.split("#", 1)
            can_id, flags = ids[ident]
            payload = fromhex(data)
            if len(payload) > _CLASSIC_MAX or t - t != 0.0:  # t - t: nan for inf and nan
                raise ValueError
        except (ValueError, KeyError, IndexError):
            try:
                parsed = _parse_line(line, ids)
            except _BadLineError as exc:
                on_bad_line(_bad(path, total - length_hint(rest), line, str(exc)))
                continue
            if parsed is not None:
                yield parsed
            continue
        yield (t, can_id, flags, payload, channel)


def _fast_filtered_loop(
    path: str,
    rest: Iterator[str],
    total: int,
    ids: _IdCache,
    on_bad_line: Callable[[BadLine], None],
    keep: Collection[int],
    dropped: dict[int, int],
) -> Iterator[LogFrame]:
    """:func:`_fast_loop` that drops the IDs not in ``keep`` right after reading the ID."""
    fromhex = bytes.fromhex
    length_hint = operator.length_hint
    for line in rest:
        try:
            # single spaces: the exact candump -L shape; anything else takes _parse_line
            ts, channel, frame = line.split(" ")
            if ts[0] != "(" or ts[-1] != ")":
                raise ValueError
            h = frame.find("#")
            if h <= 0:
                raise ValueError
            can_id, flags = ids[frame[:h]]
            if can_id not in keep and not flags & FLAG_ERROR:
                try:
                    dropped[can_id] += 1
                except KeyError:
                    count_dropped(dropped, can_id)
                continue
            t = float(ts[1:-1])
            payload = fromhex(frame[h + 1:])
            if len(payload) > _CLASSIC_MAX or t - t != 0.0:  # t - t: nan for inf and nan
                raise ValueError
        except (ValueError, KeyError, IndexError):
            try:
                parsed = _parse_line(line, ids)
            except _BadLineError as exc:
                on_bad_line(_bad(path, total - length_hint(rest), line, str(exc)))
                continue
            if parsed is None:
                continue
            if parsed[1] in keep or parsed[2] & FLAG_ERROR:
                yield parsed
            else:
                count_dropped(dropped, parsed[1])
            continue
        yield (t, can_id, flags, payload, channel)


def _careful_loop(
    path: str,
    rest: Iterator[str],
    total: int,
    ids: _IdCache,
    on_bad_line: Callable[[BadLine], None],
) -> Iterator[LogFrame]:
    """Every line through :func:`_parse_line` (files with non-ASCII, NUL or ``_``)."""
    length_hint = operator.length_hint
    for line in rest:
        try:
            parsed = _parse_line(line, ids)
        except _BadLineError as exc:
            on_bad_line(_bad(path, total - length_hint(rest), line, str(exc)))
            continue
        if parsed is not None:
            yield parsed


def _parse_line(line: str, ids: _IdCache) -> LogFrame | None:
    """Parse one line completely; ``None`` for a blank line.

    :raises _BadLineError: with the reason the line is malformed.
    """
    fields = line.split()
    if not fields:
        return None
    if not line.isascii():
        raise _BadLineError("non-ASCII or undecodable characters")
    if "\x00" in line:
        raise _BadLineError("NUL byte in line")
    if len(fields) == 4 and fields[3] in _DIRECTIONS:
        del fields[3]
    if len(fields) != 3:
        raise _BadLineError(
            f"expected 3 fields '(timestamp) channel ID#DATA', found {len(fields)}"
        )
    ts, channel, frame = fields
    if len(ts) < 3 or ts[0] != "(" or ts[-1] != ")":
        raise _BadLineError(f"timestamp not in parentheses: {ts[:40]!r}")
    body = ts[1:-1]
    try:
        if "_" in body:
            raise ValueError
        t = float(body)
    except ValueError:
        raise _BadLineError(f"bad timestamp {body[:40]!r}") from None
    if not math.isfinite(t):
        raise _BadLineError(f"non-finite timestamp {body[:40]!r}")
    ident, sep, data = frame.partition("#")
    if not sep:
        raise _BadLineError(f"no '#' between CAN ID and data in {frame[:40]!r}")
    cached = ids.get(ident)
    if cached is None:
        can_id, flags = _parse_id(ident)
        if not flags & FLAG_ERROR and len(ids) < _ID_CACHE_MAX:
            ids[ident] = (can_id, flags)
    else:
        can_id, flags = cached
    is_error = bool(flags & FLAG_ERROR)
    if data[:1] == "#":
        if is_error:
            raise _BadLineError("error frame marked as CAN FD")
        if len(data) < 2 or data[1] not in _HEX:
            raise _BadLineError(f"missing or bad CAN FD flags digit in {frame[:40]!r}")
        fd_flags = int(data[1], 16)
        payload = _hex(data[2:])
        if len(payload) not in _FD_LENGTHS:
            raise _BadLineError(
                f"bad CAN FD data length {len(payload)} bytes "
                "(must be 0-8, 12, 16, 20, 24, 32, 48 or 64)"
            )
        flags |= FLAG_FD
        if fd_flags & 1:
            flags |= FLAG_BRS
        if fd_flags & 2:
            flags |= FLAG_ESI
    elif data[:1] in ("R", "r"):
        if is_error:
            raise _BadLineError("error frame marked as remote frame")
        dlc = data[1:]
        if len(dlc) > 1 or (dlc and dlc not in _HEX):
            raise _BadLineError(f"bad remote-frame DLC {dlc[:40]!r} (one hex digit)")
        flags |= FLAG_REMOTE
        payload = b""
    else:
        payload = _hex(data)
        if len(payload) > _CLASSIC_MAX:
            raise _BadLineError(f"classic CAN data longer than 8 bytes ({len(payload)})")
    return (t, can_id, flags, payload, channel)


def _parse_id(ident: str) -> tuple[int, int]:
    """``(can_id, flags)`` of an ID field: standard, extended, or error frame.

    :raises _BadLineError: wrong length, bad hex, or out of range.
    """
    if len(ident) not in (3, 8):
        raise _BadLineError(
            f"CAN ID must have 3 (standard) or 8 (extended) hex digits: {ident[:40]!r}"
        )
    if not _HEX.issuperset(ident):
        raise _BadLineError(f"bad hex digit in CAN ID {ident!r}")
    value = int(ident, 16)
    if len(ident) == 3:
        if value > _CAN_SFF_MASK:
            raise _BadLineError(f"standard CAN ID {ident} above 7FF")
        return value, 0
    if value & ~(_CAN_EFF_MASK | _CAN_ERR_FLAG):
        raise _BadLineError(f"extended CAN ID {ident} above 1FFFFFFF")
    if value & _CAN_ERR_FLAG:
        return value & _CAN_EFF_MASK, FLAG_ERROR
    return value, FLAG_EXTENDED


def _hex(digits: str) -> bytes:
    """Data bytes from hex digits, with optional ``.`` between bytes.

    :raises _BadLineError: odd number of digits, a ``.`` inside a byte, or a non-hex digit.
    """
    if "." in digits:
        groups = digits.split(".")
        if any(len(g) % 2 for g in groups):
            raise _BadLineError(f"'.' inside a data byte in {digits[:40]!r}")
        digits = "".join(groups)
    if len(digits) % 2:
        raise _BadLineError(f"odd number of hex digits in data ({len(digits)})")
    try:
        return bytes.fromhex(digits)
    except ValueError:
        raise _BadLineError(f"bad hex digit in data {digits[:40]!r}") from None
