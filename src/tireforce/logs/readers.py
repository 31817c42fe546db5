"""One entry point for every CAN log format the replay reads: :func:`iter_log`.

The format is decided by the file's content first, its name second:

* gzip (magic bytes ``1f 8b``): the format of the decompressed content, then the name
  without ``.gz`` (``x.log.gz``, ``x.asc.gz``, ``x.blf.gz``);
* BLF signature ``LOGG`` -> python-can's :class:`can.BLFReader` (whatever the name);
* ``.log`` -> :func:`~tireforce.logs.candump.iter_candump`; ``.asc`` -> python-can's
  :class:`can.ASCReader`; ``.blf`` without the signature -> :class:`LogError`;
* any other name: a candump frame line among the first 50 non-blank lines -> candump, an
  ASC header or event line -> ASC, else :class:`LogError`.

python-can's messages become :data:`LogFrame` tuples with :func:`message_to_frame`. ASC
timestamps are python-can's default: seconds since the start of the measurement (the
absolute start in an ASC file is local wall-clock time to the millisecond only). BLF
timestamps are epoch seconds (header start time + object offset).

python-can's readers stop at the first broken object or line: the frames before it are
yielded, then :class:`LogError` is raised naming the position (BLF: byte offset in the
(decompressed) file; ASC: line number). A BLF file that ends early without python-can
noticing -- an incomplete object left at the end, or a file shorter than its header
says -- raises :class:`LogError` after the last frame too. ``on_bad_line`` is only used by
the candump reader: python-can skips the lines it does not understand silently.
"""

from __future__ import annotations

import gzip
import logging
import re
import zlib
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import IO, BinaryIO, TextIO, cast

import can
from can.io.blf import FILE_HEADER_STRUCT

from tireforce.logs.candump import GZIP_MAGIC, HEAD_LINES, is_candump_line, iter_candump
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

__all__ = ["filter_ids", "iter_log", "message_flags", "message_to_frame"]

_log = logging.getLogger(__name__)

_SNIFF_BYTES = 1 << 16  # bytes of (decompressed) content looked at to decide the format
_BLF_MAGIC = b"LOGG"
_BLF_FILE_SIZE_FIELD = 10  # index of "file size" in python-can's FILE_HEADER_STRUCT
_ASC_HEADER_WORDS = (
    "date ",
    "base ",
    "begin triggerblock",
    "internal events logged",
    "no internal events logged",
)
_ASC_EVENT = re.compile(r"\d+\.\d+\s+(\d+|CANFD)\s", re.ASCII | re.IGNORECASE)


def iter_log(path: Path, on_bad_line: Callable[[BadLine], None],
             keep: Collection[int] | None = None,
             dropped: dict[int, int] | None = None) -> Iterator[LogFrame]:
    """Read a CAN log of any supported format frame by frame.

    The format is decided (and a candump file read and checked) when this function is
    called: a file that is missing or of no known format raises :class:`LogError` here.

    :param path: the log file (candump ``-L`` text, Vector ASC, Vector BLF, or any of them
        gzip-compressed).
    :param on_bad_line: called with each malformed line of a candump log.
    :param keep: if given, only frames of these IDs (and error frames) are yielded, the
        others counted per ID into ``dropped``.
    :returns: an iterator of ``(timestamp_s, arbitration_id, flags, data, channel)``.
    :raises LogError: missing, unreadable, unknown or broken file (a broken file after the
        frames before the break).
    """
    path = Path(path)
    kind, compressed, head = _detect(path)
    if kind == "candump":
        return iter_candump(path, on_bad_line, keep, dropped)
    frames = _asc_frames(path, compressed) if kind == "asc" else _blf_frames(path, compressed,
                                                                                head)
    if keep is None:
        return frames
    return filter_ids(frames, keep, dropped if dropped is not None else {})


def filter_ids(frames: Iterator[LogFrame], keep: Collection[int],
              dropped: dict[int, int]) -> Iterator[LogFrame]:
    """The frames whose ID is in ``keep`` (and error frames); the others counted per ID
    into ``dropped``."""
    for frame in frames:
        if frame[1] in keep or frame[2] & FLAG_ERROR:
            yield frame
        else:
            dropped[frame[1]] = dropped.get(frame[1], 0) + 1


def message_flags(msg: can.Message) -> int:
    """The :data:`LogFrame` flags of a python-can message (a CAN FD frame is never a remote
    frame: python-can's ASC reader marks FD frames without data as remote)."""
    flags = 0
    if msg.is_extended_id:
        flags |= FLAG_EXTENDED
    if msg.is_error_frame:
        flags |= FLAG_ERROR
    if msg.is_fd:
        flags |= FLAG_FD
        if msg.bitrate_switch:
            flags |= FLAG_BRS
        if msg.error_state_indicator:
            flags |= FLAG_ESI
    elif msg.is_remote_frame:
        flags |= FLAG_REMOTE
    return flags


def message_to_frame(msg: can.Message) -> LogFrame:
    """The :data:`LogFrame` of a python-can message.

    Remote frames get empty data (python-can's BLF reader gives ``dlc`` zero bytes); the
    flags as :func:`message_flags` gives them. The channel becomes a string, ``''`` if
    ``None``.
    """
    flags = message_flags(msg)
    data = b"" if flags & FLAG_REMOTE else bytes(msg.data)
    channel = "" if msg.channel is None else str(msg.channel)
    return (float(msg.timestamp), int(msg.arbitration_id), flags, data, channel)


def _detect(path: Path) -> tuple[str, bool, bytes]:
    """``(kind, gzip-compressed, first bytes of the content)``; kind: candump, asc, blf."""
    try:
        with path.open("rb") as f:
            raw = f.read(_SNIFF_BYTES)
    except FileNotFoundError:
        raise LogError(path, "file not found") from None
    except IsADirectoryError:
        raise LogError(path, "is a directory, not a log file") from None
    except OSError as exc:
        raise LogError(path, f"cannot read: {exc.strerror or exc}") from None
    compressed = raw[:2] == GZIP_MAGIC
    head = raw
    if compressed:
        try:
            head = zlib.decompressobj(wbits=31).decompress(raw, _SNIFF_BYTES)
        except zlib.error as exc:
            raise LogError(path, f"corrupt gzip data ({exc})") from None
    suffixes = [s.lower() for s in path.suffixes]
    if suffixes and suffixes[-1] == ".gz":
        suffixes.pop()
    ext = suffixes[-1] if suffixes else ""
    if head[:4] == _BLF_MAGIC:
        return "blf", compressed, head
    if ext == ".blf":
        raise LogError(path, "not a BLF file (no 'LOGG' signature)")
    if ext == ".log":
        return "candump", compressed, head
    if b"\x00" in head:
        raise LogError(path, f"binary data of no known log format (extension {ext!r})")
    lines = _head_lines(head)
    if ext == ".asc":
        if lines and not _looks_like_asc(lines):
            raise LogError(
                path, f"not an ASC log: no ASC header or event in the first {len(lines)} lines"
            )
        return "asc", compressed, head
    if not lines:
        raise LogError(path, f"empty file of unknown format (extension {ext!r})")
    if any(is_candump_line(line) for line in lines):
        return "candump", compressed, head
    if _looks_like_asc(lines):
        return "asc", compressed, head
    raise LogError(path, f"unrecognised log format (extension {ext!r})")


def _head_lines(head: bytes) -> list[str]:
    """The first :data:`HEAD_LINES` non-blank lines of a text prefix, stripped."""
    text = head.decode("utf-8", errors="replace")
    lines: list[str] = []
    for line in text.splitlines():
        stripped = line.strip()
        if stripped:
            lines.append(stripped)
            if len(lines) == HEAD_LINES:
                break
    return lines


def _looks_like_asc(lines: list[str]) -> bool:
    return any(
        line.lower().startswith(_ASC_HEADER_WORDS) or _ASC_EVENT.match(line) for line in lines
    )


class _LineCounter:
    """A text file's line iterator that counts the lines handed out.

    python-can's ASCReader only iterates its file (and closes it): this tells the line
    where it failed.
    """

    def __init__(self, file: IO[str]) -> None:
        self._file = file
        self.line_no = 0

    def __iter__(self) -> _LineCounter:
        return self

    def __next__(self) -> str:
        line = next(self._file)
        self.line_no += 1
        return line

    def close(self) -> None:
        self._file.close()

    @property
    def closed(self) -> bool:
        return self._file.closed


def _open_text(path: Path, compressed: bool) -> IO[str]:
    """The file as UTF-8 text (undecodable bytes kept as surrogates: ASC comments)."""
    if compressed:
        return gzip.open(path, "rt", encoding="utf-8", errors="surrogateescape")
    return path.open(encoding="utf-8", errors="surrogateescape")


def _open_binary(path: Path, compressed: bool) -> BinaryIO:
    if compressed:
        return cast(BinaryIO, gzip.open(path, "rb"))
    return path.open("rb")


def _asc_frames(path: Path, compressed: bool) -> Iterator[LogFrame]:
    """Frames of an ASC file through python-can's ASCReader."""
    with _open_text(path, compressed) as file:
        counter = _LineCounter(file)
        messages = iter(can.ASCReader(cast(TextIO, counter)))
        count = 0
        while True:
            try:
                msg = next(messages)
            except StopIteration:
                break
            # python-can raises assorted types on a broken line (ValueError, IndexError,
            # TypeError, ...) and gzip EOFError / OSError: all mean "broken file here".
            except Exception as exc:
                raise LogError(
                    path,
                    f"python-can's ASCReader failed at line {counter.line_no} "
                    f"after {count} frames: {type(exc).__name__}: {exc}",
                ) from exc
            count += 1
            yield message_to_frame(msg)


def _blf_frames(path: Path, compressed: bool, head: bytes) -> Iterator[LogFrame]:
    """Frames of a BLF file through python-can's BLFReader, with truncation checks.

    :param head: the first bytes of the (decompressed) file, for the header's file size.
    """
    if len(head) < FILE_HEADER_STRUCT.size:
        raise LogError(path, f"truncated BLF file header ({len(head)} bytes)")
    declared_size = int(FILE_HEADER_STRUCT.unpack_from(head)[_BLF_FILE_SIZE_FIELD])
    actual_size = None if compressed else path.stat().st_size
    return _blf_generator(path, compressed, declared_size, actual_size)


def _blf_generator(
    path: Path, compressed: bool, declared_size: int, actual_size: int | None
) -> Iterator[LogFrame]:
    with _open_binary(path, compressed) as file:
        count = 0

        def broken(exc: Exception) -> LogError:
            try:
                where = f"near byte {file.tell()}"
            except (OSError, ValueError):
                where = "at an unknown position"
            what = "decompressed " if compressed else ""
            return LogError(
                path,
                f"broken BLF object {where} of the {what}file after {count} frames: "
                f"{type(exc).__name__}: {exc}",
            )

        # python-can raises struct.error, BLFParseError, zlib.error (and gzip EOFError)
        # on a broken file: all mean "broken file here".
        try:
            reader = can.BLFReader(file)
        except Exception as exc:
            raise broken(exc) from exc
        messages = iter(reader)
        while True:
            try:
                msg = next(messages)
            except StopIteration:
                break
            except Exception as exc:
                raise broken(exc) from exc
            count += 1
            yield message_to_frame(msg)
        # python-can stops silently at the end of the file: an object cut off at the end is
        # left in the reader's carry-over buffer (python-can 4.x: ``_tail``).
        tail = getattr(reader, "_tail", b"")
        if isinstance(tail, bytes | bytearray) and b"LOBJ" in tail:
            raise LogError(
                path,
                f"truncated BLF file: incomplete object at the end ({len(tail)} bytes) "
                f"after {count} frames",
            )
        if actual_size is not None and actual_size < declared_size:
            raise LogError(
                path,
                f"truncated BLF file: {actual_size} bytes, the header says {declared_size} "
                f"(after {count} frames)",
            )
