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

What is broken is reported and skipped, and the rest read (``on_bad_line``, a
:class:`BadLine` each): a candump line (:mod:`~tireforce.logs.candump`); an ASC line that
python-can's ASCReader fails on (a fresh reader with the old one's header state goes on
after it), a message line with less data than its DLC, a line of binary data, an event line
cut off at the end of the file (FILE:LINE); a BLF object with a bad signature or size or a
log container that does not decompress (skipped to the next plausible container header),
an object inside a container that python-can's parser fails on or that does not advance it
(skipped to the next object signature) (a byte offset in the (decompressed) file). A file
that breaks off -- a gzip stream, a BLF object cut off at the end, a file shorter than its
BLF header says, no container after a broken one -- raises :class:`LogError` with the
position after the last frame. python-can skips the ASC lines it does not recognise
silently (comments, statistics, other events).
"""

from __future__ import annotations

import io
import logging
import re
import struct
import zlib
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import IO, Any, BinaryIO, TextIO, cast

import can
from can.io.blf import FILE_HEADER_STRUCT

from tireforce.limits import LINE_MAX_BYTES
from tireforce.logs.candump import HEAD_LINES, count_dropped, is_candump_line, iter_candump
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
from tireforce.logs.source import CHUNK, LogSource, open_source

__all__ = ["filter_ids", "iter_log", "message_flags", "message_to_frame"]

_log = logging.getLogger(__name__)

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
_ASC_TIMESTAMP = re.compile(r"\s*\d", re.ASCII)  # an event line starts with its time
_CONTROL_CHARS = re.compile(r"[\x00-\x08\x0e-\x1f\x7f]")  # binary data in a text line
_TEXT_MAX = 120  # characters of a bad line kept in BadLine.text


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
    source = open_source(path)
    try:
        kind = _detect(path, source.head)
        if kind == "candump":
            return iter_candump(path, on_bad_line, keep, dropped, source=source)
        if kind == "asc":
            frames = _asc_frames(path, source, on_bad_line)
        else:
            frames = _blf_frames(path, source, on_bad_line)
    except BaseException:
        source.close()
        raise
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
            count_dropped(dropped, frame[1])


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


def _detect(path: Path, head: bytes) -> str:
    """The kind of log, from the first bytes of its (decompressed) content and its name:
    candump, asc or blf."""
    suffixes = [s.lower() for s in path.suffixes]
    if suffixes and suffixes[-1] == ".gz":
        suffixes.pop()
    ext = suffixes[-1] if suffixes else ""
    if head[:4] == _BLF_MAGIC:
        return "blf"
    if ext == ".blf":
        raise LogError(path, "not a BLF file (no 'LOGG' signature)")
    lines = _head_lines(head)
    if ext == ".log":
        if (b"\x00" not in head and lines and not any(is_candump_line(ln) for ln in lines)
                and _looks_like_asc(lines)):
            _log.info("%s: read as a Vector ASC log (its content is ASC, not candump)", path)
            return "asc"
        return "candump"
    if ext == ".asc":  # binary garbage in its lines is the ASC reader's to report
        if lines and not _looks_like_asc(lines):
            raise LogError(
                path, f"not an ASC log: no ASC header or event in the first {len(lines)} lines"
            )
        return "asc"
    if b"\x00" in head:
        raise LogError(path, f"binary data of no known log format (extension {ext!r})")
    if not lines:
        raise LogError(path, f"empty file of unknown format (extension {ext!r})")
    if any(is_candump_line(line) for line in lines):
        return "candump"
    if _looks_like_asc(lines):
        return "asc"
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


class _ReadFailedError(Exception):
    """The file itself could not be read on (a gzip stream that breaks off, an I/O error)."""


class _AscLines:
    """A text file's line iterator for python-can's ASCReader, which only iterates its file.

    It counts the lines handed out (the line where the reader failed), keeps the last one
    (for the report), reports and withholds lines that python-can would skip silently or
    misread -- binary data, an event line cut off at the end of the file -- and turns read
    errors into :class:`_ReadFailedError`. :meth:`push` puts a line back in front (for a resumed
    reader's header scan).
    """

    def __init__(self, file: IO[str], path: str, on_bad_line: Callable[[BadLine], None]) -> None:
        self._file = file
        self._path = path
        self._on_bad_line = on_bad_line
        self._pushed: list[str] = []
        self.line_no = 0
        self.last = ""

    def __iter__(self) -> _AscLines:
        return self

    def push(self, line: str) -> None:
        self._pushed.append(line)

    def bad(self, reason: str, line_no: int | None = None, text: str | None = None) -> None:
        line = self.last if text is None else text
        self._on_bad_line(BadLine(self._path, self.line_no if line_no is None else line_no,
                                  line.rstrip("\r\n")[:_TEXT_MAX], reason))

    def __next__(self) -> str:
        if self._pushed:
            return self._pushed.pop()
        while True:
            try:
                line = self._file.readline(LINE_MAX_BYTES + 1)
            except (OSError, EOFError, zlib.error) as exc:  # gzip: truncated or corrupt
                raise _ReadFailedError(f"{type(exc).__name__}: {exc}") from exc
            if not line:
                raise StopIteration
            self.line_no += 1
            if len(line) > LINE_MAX_BYTES:
                raise LogError(self._path, f"line {self.line_no}: longer than "
                               f"{LINE_MAX_BYTES} characters: not an ASC log")
            if _CONTROL_CHARS.search(line):
                self.bad("binary data (control characters) in the line", text=line)
                continue
            if not line.endswith("\n") and _ASC_TIMESTAMP.match(line):
                self.bad("incomplete last line (no newline at end of file)", text=line)
                raise StopIteration
            self.last = line
            return line

    def close(self) -> None:
        self._file.close()

    @property
    def closed(self) -> bool:
        return self._file.closed


def _open_text(source: LogSource) -> IO[str]:
    """The log as UTF-8 text (undecodable bytes kept as surrogates: ASC comments)."""
    return io.TextIOWrapper(io.BufferedReader(source, CHUNK), encoding="utf-8",
                            errors="surrogateescape")


# python-can's ASCReader state that a resumed reader takes over (header: base, start time)
_ASC_STATE = ("base", "_converted_base", "relative_timestamp", "date", "start_time",
              "timestamps_format", "internal_events_logged")


def _asc_frames(path: Path, source: LogSource,
                on_bad_line: Callable[[BadLine], None]) -> Iterator[LogFrame]:
    """Frames of an ASC file through python-can's ASCReader.

    A line python-can fails on is reported through ``on_bad_line`` and skipped: a new
    ASCReader takes over the old one's header state and goes on with the next line. A
    message line whose data is shorter than its DLC is reported and skipped too (python-can
    yields it short). A read error (a gzip stream that breaks off) raises :class:`LogError`
    after the frames before it.
    """
    name = str(path)
    with _open_text(source) as file:
        lines = _AscLines(file, name, on_bad_line)
        reader = can.ASCReader(cast(TextIO, lines))
        count = 0
        while True:
            try:
                for msg in reader:
                    short = _short_data(msg)
                    if short:
                        lines.bad(short)
                        continue
                    count += 1
                    yield message_to_frame(msg)
                return
            except _ReadFailedError as exc:
                raise LogError(path, f"line {lines.line_no}: the file breaks off after {count} "
                                     f"frames ({exc})") from None
            except LogError:  # a line beyond the limit, a decompression bomb: the end
                raise
            # python-can raises assorted types on a broken line (ValueError, IndexError,
            # TypeError, ...): the line is skipped, a fresh reader goes on after it.
            except Exception as exc:
                lines.bad(f"python-can's ASCReader cannot read it ({type(exc).__name__}: "
                          f"{exc})"[:200])
                state = {key: getattr(reader, key) for key in _ASC_STATE if hasattr(reader, key)}
                reader = can.ASCReader(cast(TextIO, lines))
                for key, value in state.items():
                    setattr(reader, key, value)
                lines.push("\n")  # the header scan of the new reader stops at (and eats) it


def _short_data(msg: can.Message) -> str:
    """Why a data frame read from ASC has less data than its DLC says ('' if it has not)."""
    if msg.is_remote_frame or msg.is_error_frame:
        return ""
    want = msg.dlc if msg.is_fd else min(msg.dlc, 8)
    if len(msg.data) < want:
        return f"{len(msg.data)} data bytes, the DLC says {msg.dlc}"
    return ""


# --------------------------------------------------------------------------------------
# BLF
# --------------------------------------------------------------------------------------

_BLF_OBJ = struct.Struct("<4sHHLL")  # python-can's OBJ_HEADER_BASE_STRUCT
_BLF_CONTAINER = struct.Struct("<H6xL4x")  # python-can's LOG_CONTAINER_STRUCT
_BLF_LOG_CONTAINER = 10
_BLF_NO_COMPRESSION = 0
_BLF_ZLIB = 2
_BLF_CONTAINER_MAX = 1 << 26
"""Bytes: a top-level object (a log container, 128 KiB of data as written by python-can
and Vector's tools) declared larger than this is corrupt."""
_BLF_OBJECT_MAX = 1 << 20
"""Bytes: an object inside the containers declared larger than this is corrupt (CAN and CAN
FD objects have about 50-150 bytes)."""
_BLF_CHUNK = 1 << 20
_BLF_CONTAINER_DATA_MAX = 1 << 24
"""Bytes: a log container whose data decompresses to more than this is broken (python-can
and Vector's tools write 128 KiB a container)."""


class _StuckError(Exception):
    """python-can's object parser did not advance (an object size of 0)."""


class _ByteStream:
    """A binary file read forward through a buffer, with going back within what was last
    read (a resynchronisation scans the bytes of an object that turned out to be bad)."""

    def __init__(self, file: BinaryIO) -> None:
        self._file = file
        self._buf = b""
        self._start = 0  # file offset of _buf[0]
        self._i = 0
        self.error = ""  # why the file could not be read on (a gzip stream that breaks off)

    def tell(self) -> int:
        return self._start + self._i

    def _fill(self, n: int) -> None:
        """Have ``n`` bytes from the position in the buffer, or all that is left."""
        while len(self._buf) - self._i < n and not self.error:
            try:
                chunk = self._file.read(max(_BLF_CHUNK, n - (len(self._buf) - self._i)))
            except (OSError, EOFError, zlib.error) as exc:  # gzip: truncated or corrupt
                self.error = str(exc) or type(exc).__name__
                return
            if not chunk:
                return
            self._buf = self._buf[self._i:] + chunk
            self._start += self._i
            self._i = 0

    def peek(self, n: int) -> bytes:
        self._fill(n)
        return self._buf[self._i : self._i + n]

    def read(self, n: int) -> bytes:
        self._fill(n)
        out = self._buf[self._i : self._i + n]
        self._i += len(out)
        return out

    def seek_back(self, offset: int) -> None:
        """Go to ``offset``, which must be within the bytes read since the last refill."""
        if not self._start <= offset <= self._start + len(self._buf):
            raise ValueError(f"cannot go back to byte {offset}")
        self._i = offset - self._start

    def find_container(self, offset: int) -> int | None:
        """Go to the first plausible log container header at or after ``offset``; its
        offset, or None (and the position at the end) if there is none."""
        self.seek_back(offset)
        while True:
            self._fill(_BLF_OBJ.size)
            at = self._buf.find(b"LOBJ", self._i)
            if at < 0:
                self._i = max(self._i, len(self._buf) - 3)  # a signature across a refill
                before = len(self._buf) - self._i
                self._fill(before + _BLF_CHUNK)
                if len(self._buf) - self._i <= before:  # the end of the file
                    self._i = len(self._buf)
                    return None
                continue
            self._i = at
            head = self.peek(_BLF_OBJ.size)
            if len(head) < _BLF_OBJ.size:
                self._i = len(self._buf)
                return None
            _, _, _, size, kind = _BLF_OBJ.unpack(head)
            if kind == _BLF_LOG_CONTAINER and _plausible_container(size):
                return self.tell()
            self._i += 1


def _plausible_container(size: int) -> bool:
    return _BLF_OBJ.size + _BLF_CONTAINER.size <= size <= _BLF_CONTAINER_MAX


def _blf_frames(path: Path, source: LogSource,
                on_bad_line: Callable[[BadLine], None]) -> Iterator[LogFrame]:
    """Frames of a BLF file through python-can's BLF object parser, with recovery."""
    head = source.head
    compressed = source.compressed
    if len(head) < FILE_HEADER_STRUCT.size:
        raise LogError(path, f"truncated BLF file header ({len(head)} bytes)")
    fields = FILE_HEADER_STRUCT.unpack_from(head)
    header_size = int(fields[1])
    if not FILE_HEADER_STRUCT.size <= header_size <= len(head):
        raise LogError(path, f"broken BLF file header (header size {header_size})")
    declared_size = int(fields[_BLF_FILE_SIZE_FIELD])
    actual_size = None if compressed else source.size
    # python-can's reader, made from the header alone: its object parser and start time
    reader = can.BLFReader(io.BytesIO(head[:header_size]))
    return _blf_generator(path, source, header_size, declared_size, actual_size, reader,
                          on_bad_line)


def _blf_generator(path: Path, source: LogSource, header_size: int, declared_size: int,
                   actual_size: int | None, reader: Any,
                   on_bad_line: Callable[[BadLine], None]) -> Iterator[LogFrame]:
    """The log containers of the file, one by one; what is broken is reported and skipped.

    Top level: an object with a bad signature or size, or a container that does not
    decompress, is skipped to the next plausible log container header. Inside: python-can's
    parser; an object it cannot parse is skipped to the next object signature. An object
    cut off by the end of the file raises :class:`LogError` after the frames before it.
    """
    name = str(path)
    where = " of the decompressed content" if source.compressed else ""
    objects = _Objects(reader, name, on_bad_line, where)

    def skipped(offset: int, problem: str, stream: _ByteStream) -> bool:
        """Report a broken top-level object and go to the next container; False if none."""
        found = stream.find_container(offset + 1)
        if found is None:
            return False
        objects.lost()
        on_bad_line(BadLine(name, 0, "", f"broken BLF object ({problem}): resumed at the "
                            f"next log container, byte {found}{where}", offset))
        return True

    def broke_off(offset: int, what: str) -> LogError:
        why = f"the gzip stream breaks off ({stream.error})" if stream.error else (
            "truncated BLF file")
        return LogError(path, f"byte {offset}{where}: {why}: {what} after {objects.count} "
                              "frames")

    with source:
        stream = _ByteStream(cast(BinaryIO, source))
        stream.read(header_size)
        while True:
            offset = stream.tell()
            base = stream.peek(_BLF_OBJ.size)
            if not base:
                if stream.error:
                    raise broke_off(offset, "no more objects")
                break
            if len(base) < _BLF_OBJ.size:
                raise broke_off(offset, f"incomplete object header ({len(base)} bytes)")
            signature, _, _, size, kind = _BLF_OBJ.unpack(base)
            problem = ""
            if signature != b"LOBJ":
                problem = f"bad object signature {signature!r}"
            elif size < _BLF_OBJ.size or (kind == _BLF_LOG_CONTAINER
                                          and not _plausible_container(size)):
                problem = f"bad object size {size}"
            if problem:
                if not skipped(offset, problem, stream):
                    raise LogError(path, f"byte {offset}{where}: broken BLF object ({problem}) "
                                   f"and no log container after it, after {objects.count} "
                                   "frames")
                continue
            # the whole object with its padding (as python-can reads it) from its start:
            # the stream can go back to any byte of it
            whole = stream.read(size + size % 4)
            body = whole[_BLF_OBJ.size : size]
            cut = len(whole) < size
            if cut and skipped(offset, f"bad object size {size}: beyond the end of the file",
                               stream):
                continue
            if kind != _BLF_LOG_CONTAINER:  # python-can ignores other top-level objects
                if cut:
                    raise broke_off(offset, f"the object is cut off ({len(whole)} of {size} "
                                            "bytes)")
                continue
            data, problem = _container_data(body)
            if problem and not cut:
                if not skipped(offset, problem, stream):
                    raise LogError(path, f"byte {offset}{where}: broken log container "
                                   f"({problem}) and no log container after it, after "
                                   f"{objects.count} frames")
                continue
            yield from objects.feed(data, offset)
            if cut:
                raise broke_off(offset, f"the log container is cut off ({len(whole)} of "
                                        f"{size} bytes)")
        # python-can stops silently at the end of the file: an object cut off at the end
        # is left over in the carry-over buffer.
        if b"LOBJ" in objects.tail:
            raise LogError(path, f"truncated BLF file: incomplete object at the end "
                           f"({len(objects.tail)} bytes) after {objects.count} frames")
        if actual_size is not None and actual_size < declared_size:
            raise LogError(path, f"truncated BLF file: {actual_size} bytes, the header says "
                           f"{declared_size} (after {objects.count} frames)")


def _container_data(body: bytes) -> tuple[bytes, str]:
    """The (decompressed) data of a log container's body, and '' or what is wrong with it
    (with what could be decompressed, for a container cut off at the end of the file)."""
    if len(body) < _BLF_CONTAINER.size:
        return b"", "log container shorter than its header"
    method, _ = _BLF_CONTAINER.unpack_from(body)
    payload = body[_BLF_CONTAINER.size:]
    if method == _BLF_NO_COMPRESSION:
        return payload, ""
    if method != _BLF_ZLIB:
        return b"", f"unknown compression method {method}"
    dec = zlib.decompressobj()
    try:
        data = dec.decompress(payload, _BLF_CONTAINER_DATA_MAX)
    except zlib.error as exc:
        return b"", f"bad compressed data: {exc}"
    if dec.unconsumed_tail:  # a decompression bomb in one container
        return b"", f"decompresses to more than {_BLF_CONTAINER_DATA_MAX} bytes"
    if not dec.eof:
        return data, "compressed data incomplete"
    return data, ""


class _Objects:
    """python-can's parser of the objects in the log containers' data, with recovery.

    Objects run on from one container into the next (python-can's writer splits them): the
    rest of the last one is carried over (:attr:`tail`). After a container was lost the next
    one starts inside an object: its data is scanned for the first object signature.
    """

    def __init__(self, reader: Any, path: str, on_bad_line: Callable[[BadLine], None],
                 where: str) -> None:
        self._reader = reader
        self._where = where
        self._path = path
        self._on_bad_line = on_bad_line
        self.tail = b""
        self._resync = False
        self.count = 0

    def lost(self) -> None:
        """A container was skipped: the carry-over is worthless, the next data starts
        anywhere."""
        self.tail = b""
        self._resync = True

    def _bad(self, offset: int, at: int, size: int, problem: str, resume: int) -> None:
        then = "the rest of the container skipped" if resume < 0 else f"resumed at byte {resume}"
        self._on_bad_line(BadLine(
            self._path, 0, "", f"broken BLF object in the log container's {size} bytes of "
            f"data at byte {at} ({problem}): {then} (the container at byte {offset}"
            f"{self._where})", offset))

    def feed(self, data: bytes, offset: int) -> Iterator[LogFrame]:
        """The frames of one container's data (``offset``: the container's, for reports)."""
        if self.tail:
            data = self.tail + data
            self.tail = b""
        start = 0
        if self._resync:
            self._resync = False
            start = data.find(b"LOBJ")
            if start < 0:
                self._resync = True
                return
        reader = self._reader
        while True:
            chunk = data[start:] if start else data
            last = -1
            try:
                for msg in reader._parse_data(chunk):
                    pos = int(reader._pos)  # python-can 4.x: the object just parsed
                    if pos <= last:
                        raise _StuckError
                    last = pos
                    self.count += 1
                    yield message_to_frame(msg)
            except struct.error:  # python-can: not enough data left to unpack a struct
                pass
            except Exception as exc:  # BLFParseError, _StuckError, anything of a corrupt object
                at = start + int(reader._pos)
                problem = (f"{type(exc).__name__}: {exc}" if str(exc) else
                           "object size 0" if isinstance(exc, _StuckError) else
                           f"{type(exc).__name__}")
                # the object before (if any) may be the broken one (its size led here):
                # the objects after its start that python-can jumped over are kept
                after = data.find(b"LOBJ", (start + last if last >= 0 else at) + 1)
                self._bad(offset, at, len(data), problem, after)
                if after < 0:
                    self._resync = True
                    return
                start = after
                continue
            tail = chunk[int(reader._pos):]  # python-can 4.x: an object continuing
            if len(tail) >= _BLF_OBJ.size and tail[:4] == b"LOBJ":
                size = _BLF_OBJ.unpack_from(tail)[3]
                if size > _BLF_OBJECT_MAX:
                    at = len(data) - len(tail)
                    after = data.find(b"LOBJ", at + 1)
                    self._bad(offset, at, len(data), f"bad object size {size}", after)
                    if after < 0:
                        self._resync = True
                        return
                    start = after
                    continue
            self.tail = tail if len(tail) <= _BLF_OBJECT_MAX else b""
            return
