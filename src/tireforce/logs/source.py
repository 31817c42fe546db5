"""A log file opened once and streamed: :func:`open_source`.

Whatever the log is -- a regular file, a FIFO, ``/dev/stdin``, ``<(zcat x.gz)`` -- it is
opened once, unbuffered, and read forward in chunks: the first bytes (decompressed, for a
gzip file) decide the format and are handed to the reader again, so nothing is lost and
nothing is read twice. Memory stays bounded by the chunk size whatever the log's size.

Limits (:mod:`tireforce.limits`): a gzip stream that expands more than
:data:`~tireforce.limits.GZIP_MAX_RATIO` times its compressed size, once more than
:data:`~tireforce.limits.GZIP_RATIO_AFTER_BYTES` have come out, is a decompression bomb:
:class:`LogError` at that point (the frames before it were read).

A read that blocks (a FIFO whose writer is silent; the ``open`` of a FIFO that has no writer)
is *interruptible*: while :data:`BLOCKING` is set, a signal handler may raise
(:func:`interrupt_blocked_read`), and the read or open ends with :class:`ReadInterruptedError`.
"""

from __future__ import annotations

import io
import os
import stat
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from tireforce.limits import GZIP_MAX_RATIO, GZIP_RATIO_AFTER_BYTES
from tireforce.logs.frames import LogError

__all__ = ["BLOCKING", "CHUNK", "GZIP_MAGIC", "LogSource", "ReadInterruptedError",
           "clear_interrupt", "interrupt_blocked_read", "open_source"]

GZIP_MAGIC = b"\x1f\x8b"
CHUNK = 1 << 20
"""Bytes read from the file (and decompressed) at a time."""
SNIFF_BYTES = 1 << 16
"""Bytes of (decompressed) content looked at to decide the format."""


class ReadInterruptedError(BaseException):
    """A signal came while the log was being opened or read (``args[0]``: the signal). A
    BaseException, like KeyboardInterrupt: no reader's ``except Exception`` takes it for a
    broken line."""


class _Blocking:
    """``on`` while a read or open of a log may block: a signal handler may then raise;
    ``requested``: the signal that asked for a stop (checked before each blocking call,
    for a signal that came before it)."""

    on = False
    requested = 0


BLOCKING = _Blocking()


def interrupt_blocked_read(signum: int) -> None:
    """For a signal handler: end a log read or open that is under way (it raises
    :class:`ReadInterruptedError` out of it), or the next one."""
    BLOCKING.requested = signum
    if BLOCKING.on:
        BLOCKING.on = False
        raise ReadInterruptedError(signum)


def clear_interrupt() -> None:
    """Forget a stop asked for before (a new command)."""
    BLOCKING.requested = 0


@contextmanager
def _blocking() -> Iterator[None]:
    BLOCKING.on = True
    try:
        if BLOCKING.requested:  # the signal came before this call: it would never end
            raise ReadInterruptedError(BLOCKING.requested)
        yield
    finally:
        BLOCKING.on = False


class _Raw:
    """The file's bytes: the ones already read first, then the file, read unbuffered."""

    def __init__(self, file: BinaryIO, prefix: bytes) -> None:
        self._file = file
        self._prefix = prefix
        self.consumed = 0  # bytes handed out

    def read(self, n: int) -> bytes:
        if self._prefix:
            out, self._prefix = self._prefix[:n], self._prefix[n:]
        else:
            with _blocking():
                out = self._file.read(n)
        self.consumed += len(out)
        return out


class _Gunzip:
    """A gzip stream's content, read on as far as it decompresses (one or more members,
    zero padding after them); a break raises :class:`OSError` on the read after the last
    good bytes (``gzip.GzipFile.read`` drops what a read decompressed before it broke off),
    a decompression bomb :class:`LogError`."""

    def __init__(self, raw: _Raw, path: str) -> None:
        self._raw = raw
        self._path = path
        self._dec = zlib.decompressobj(wbits=31)
        self._error = ""
        self.out = 0  # decompressed bytes handed out

    def read(self, n: int) -> bytes:
        out: list[bytes] = []
        size = 0
        while size < n:
            if self._dec.eof:  # another member, zero padding, or the end
                rest = self._dec.unused_data.lstrip(b"\x00") or self._raw.read(CHUNK)
                while rest and not rest.lstrip(b"\x00"):  # padding across reads
                    rest = self._raw.read(CHUNK).lstrip(b"\x00")
                rest = rest.lstrip(b"\x00")
                if not rest:
                    break
                if rest[:2] != GZIP_MAGIC:
                    self._error = f"garbage after the gzip stream ({len(rest)} bytes or more)"
                    break
                self._dec = zlib.decompressobj(wbits=31)
                piece = self._decompress(rest, n - size)
            else:
                more = self._dec.unconsumed_tail or self._raw.read(CHUNK)
                if not more:
                    self._error = "gzip stream truncated"
                    break
                piece = self._decompress(more, n - size)
            if piece is None:
                break
            out.append(piece)
            size += len(piece)
        self.out += size
        if self.out > GZIP_RATIO_AFTER_BYTES and self.out > GZIP_MAX_RATIO * max(
                1, self._raw.consumed - len(self._dec.unconsumed_tail)):
            raise LogError(self._path, f"a decompression bomb: more than {GZIP_MAX_RATIO} "
                           f"times its compressed size ({self.out} bytes from "
                           f"{self._raw.consumed}): refused")
        if not out and self._error:
            raise OSError(self._error)
        return b"".join(out)

    def _decompress(self, data: bytes, limit: int) -> bytes | None:
        try:
            return self._dec.decompress(data, limit)
        except zlib.error as exc:
            self._error = f"corrupt gzip data ({exc})"
            return None


class LogSource(io.RawIOBase):
    """The (decompressed) content of a log from its first byte, opened once.

    :ivar head: the first :data:`SNIFF_BYTES` (or fewer, at the end) bytes of the content.
    :ivar compressed: the file is gzip.
    :ivar regular: the file is a regular file (it has a size).
    :ivar size: the file's size in bytes, for a regular file (else None).
    """

    def __init__(self, path: Path, file: BinaryIO) -> None:
        super().__init__()
        self.path = path
        self._file = file
        st = os.fstat(file.fileno())
        self.regular = stat.S_ISREG(st.st_mode)
        self.size: int | None = st.st_size if self.regular else None
        raw_head = _read_at_least(file, SNIFF_BYTES)
        self.compressed = raw_head[:2] == GZIP_MAGIC
        raw = _Raw(file, raw_head if self.compressed else b"")  # plain: the head is pending
        self._gunzip = _Gunzip(raw, str(path)) if self.compressed else None
        self._reader: _Raw | _Gunzip = self._gunzip if self._gunzip is not None else raw
        self._pending = b""
        self.head = b""
        if self.compressed:
            try:
                self.head = self._read_upto(SNIFF_BYTES)
            except OSError as exc:
                if not self.head:
                    raise LogError(path, str(exc)) from None
        else:
            self.head = raw_head
        self._pending = self.head
        self._pos = 0

    def _read_upto(self, n: int) -> bytes:
        chunks: list[bytes] = []
        size = 0
        while size < n:
            try:
                chunk = self._reader.read(n - size)
            except OSError:
                if not chunks:
                    raise
                break  # raised again by the next read, after these bytes
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        return b"".join(chunks)

    def read(self, size: int = -1) -> bytes:
        """Up to ``size`` bytes of content (fewer only at the end, or before an error)."""
        n = CHUNK if size is None or size < 0 else size
        if self._pending:
            out, self._pending = self._pending[:n], self._pending[n:]
        else:
            out = self._reader.read(n)
        self._pos += len(out)
        return out

    def readinto(self, buffer: bytearray | memoryview) -> int:  # type: ignore[override]
        data = self.read(len(buffer))
        buffer[: len(data)] = data
        return len(data)

    def readable(self) -> bool:
        return True

    def tell(self) -> int:
        return self._pos

    @property
    def decompressed(self) -> int:
        """Content bytes handed out so far."""
        return self._pos

    def close(self) -> None:
        if not self.closed:
            self._file.close()
        super().close()


def _read_at_least(file: BinaryIO, n: int) -> bytes:
    """``n`` bytes, or fewer at the end of the file (a pipe gives what is there a read)."""
    chunks: list[bytes] = []
    size = 0
    while size < n:
        with _blocking():
            chunk = file.read(n - size)
        if not chunk:
            break
        chunks.append(chunk)
        size += len(chunk)
    return b"".join(chunks)


def open_source(path: Path) -> LogSource:
    """Open a log once and read its first bytes (:attr:`LogSource.head`).

    :raises LogError: missing, a directory, unreadable, or a gzip file whose start does
        not decompress.
    :raises ReadInterruptedError: a signal while the open or the first read blocked.
    """
    try:
        with _blocking():
            file = open(path, "rb", buffering=0)  # noqa: SIM115 - kept open
    except FileNotFoundError:
        raise LogError(path, "file not found") from None
    except IsADirectoryError:
        raise LogError(path, "is a directory, not a log file") from None
    except OSError as exc:
        raise LogError(path, f"cannot read: {exc.strerror or exc}") from None
    try:
        return LogSource(Path(path), file)
    except IsADirectoryError:
        file.close()
        raise LogError(path, "is a directory, not a log file") from None
    except OSError as exc:
        file.close()
        raise LogError(path, f"cannot read: {exc.strerror or exc}") from None
    except BaseException:
        file.close()
        raise
