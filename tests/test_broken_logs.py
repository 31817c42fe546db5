"""Broken logs through ``tireforce replay``: one report line per damage with its position
(FILE:LINE for text logs, a byte offset for BLF), the rest of the file replayed, exit 2, no
traceback. Each case: the exact report, the exit code and the number of frames replayed.

The logs are made from the head of the real RAV4 log (candump) and from its frames written
by python-can's ASCWriter and BLFWriter, then broken in tmp_path.
"""

from __future__ import annotations

import gzip
import logging
import re
import struct
import subprocess
import sys
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import can
import pytest

from tireforce.cli import main
from tireforce.logs import LogFrame, iter_log

REPO = Path(__file__).resolve().parent.parent
RAV4_LOG = REPO / "tests" / "data" / "toyota_rav4" / "toyota_rav4_2017_comma2k19_seg40.log"
RAV4_CONFIG = REPO / "config" / "toyota_rav4.yaml"

N = 2000  # frames of every intact log
PER_CONTAINER = 100  # BLF: 48-byte CAN objects, containers of exactly 100 (none split)
BLF_HEADER = 144
LOST = "(the frames before it were replayed)"
GARBAGE = bytes(b for b in range(256) if b != 0x0A)  # binary, no newline


@dataclass(frozen=True)
class Logs:
    lines: list[str]  # candump lines, with newlines
    frames: list[LogFrame]
    asc: list[str]  # ASC lines, with newlines (header first)
    blf: bytes  # zlib-compressed containers
    blf_raw: bytes  # uncompressed containers


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Logs:
    tmp = tmp_path_factory.mktemp("intact")
    lines = RAV4_LOG.read_text().splitlines(keepends=True)[:N]
    (tmp / "intact.log").write_text("".join(lines))
    frames = list(iter_log(tmp / "intact.log", lambda bad: None))
    assert len(frames) == N

    def messages() -> list[can.Message]:
        return [can.Message(timestamp=t, arbitration_id=i, is_extended_id=False, data=d,
                            channel=0) for t, i, _, d, _ in frames]

    asc = can.ASCWriter(tmp / "intact.asc")
    for msg in messages():
        asc.on_message_received(msg)
    asc.stop()
    blfs = []
    for level in (-1, 0):
        path = tmp / f"intact{level}.blf"
        writer = can.BLFWriter(path, max_container_size=48 * PER_CONTAINER,
                               compression_level=level)
        for msg in messages():
            writer.on_message_received(msg)
        writer.stop()
        blfs.append(path.read_bytes())
    return Logs(lines, frames, (tmp / "intact.asc").read_text().splitlines(keepends=True),
                *blfs)


def containers(blf: bytes) -> list[int]:
    """The byte offsets of the top-level objects (log containers), walked by their sizes."""
    offsets = []
    at = BLF_HEADER
    while at < len(blf):
        offsets.append(at)
        size = struct.unpack_from("<L", blf, at + 8)[0]
        at += size + size % 4
    return offsets


def put(data: bytes, at: int, new: bytes) -> bytes:
    return data[:at] + new + data[at + len(new):]


def replay(paths: list[Path], caplog: pytest.LogCaptureFixture,
           capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, list[str], list[str]]:
    """``tireforce replay`` in-process: exit code, stdout lines, and the report lines as
    the CLI shows them on stderr (warnings in its ``LEVEL name: message`` format)."""
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        code = main(["replay", *map(str, paths), "--config", str(RAV4_CONFIG),
                     "--channel", "all", *extra])
    captured = capsys.readouterr()
    reports = [f"{r.levelname} {r.name}: {r.getMessage()}" for r in caplog.records
               if r.levelno >= logging.WARNING]
    reports += captured.err.splitlines()
    return code, captured.out.splitlines(), reports


def frames_replayed(out: list[str], path: Path) -> int | None:
    """The frame count of the summary of ``path`` (None: no summary, nothing replayed)."""
    for line in out:
        m = re.match(rf"{re.escape(str(path))}: (\d+) frames in ", line)
        if m:
            return int(m.group(1))
    return None


# --- the cases ---------------------------------------------------------------------------
# Each makes the broken file in tmp_path and returns its path, the expected report lines
# (a regex each, fullmatch; the path inserted as {p}) and the frames replayed (None: no
# summary, no outputs).

Case = Callable[[Logs, Path], tuple[Path, list[str], int | None]]


def _w(path: Path, data: str | bytes) -> Path:
    if isinstance(data, str):
        path.write_text(data)
    else:
        path.write_bytes(data)
    return path


def _rx(text: str) -> str:
    return re.escape(text)


def candump_cut_mid_line(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    last = logs.lines[-1][:17]
    path = _w(tmp / "cut.log", "".join(logs.lines[:-1]) + last)
    return path, [_rx(f"WARNING tireforce.replay: {path}:{N}: incomplete last line (no newline "
                      f"at end of file): {last!r}")], N - 1


def candump_garbage_inside(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    raw = "".join(logs.lines[:1000]).encode() + GARBAGE + b"\n" + "".join(
        logs.lines[1000:]).encode()
    path = _w(tmp / "garbage.log", raw)
    text = GARBAGE.decode("utf-8", "surrogateescape").rstrip("\r")[:120]
    return path, [_rx(f"WARNING tireforce.replay: {path}:1001: non-ASCII or undecodable "
                      f"characters: {text!r}")], N


def candump_wrong_fields(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    lines = list(logs.lines)
    bad = {
        100: ("(46408.6) can0", "expected 3 fields '(timestamp) channel ID#DATA', found 2"),
        200: ("(46408.6) can0 12#00", "CAN ID must have 3 (standard) or 8 (extended) hex "
                                      "digits: '12'"),
        300: ("(46408.6) can0 024#0FF", "odd number of hex digits in data (3)"),
        400: ("(4640x8.6) can0 024#00", "bad timestamp '4640x8.6'"),
        500: ("46408.6 can0 024#00", "timestamp not in parentheses: '46408.6'"),
        600: ("(46408.6) can0 024#001122334455667788", "classic CAN data longer than 8 bytes "
                                                       "(9)"),
    }  # (the reader drops the IDs the profile does not use unread: these are profile IDs)
    for i, (line, _) in bad.items():
        lines[i] = line + "\n"
    path = _w(tmp / "fields.log", "".join(lines))
    return path, [_rx(f"WARNING tireforce.replay: {path}:{i + 1}: {why}: {line!r}")
                  for i, (line, why) in bad.items()], N - len(bad)


def candump_garbage_only(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = _w(tmp / "garbage_only.log", b"\x00" + GARBAGE * 50)
    return path, [_rx(f"tireforce replay: {path}: binary data (NUL bytes) in line 1: not a "
                      "candump log")], None


def candump_empty(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = _w(tmp / "empty.log", "")
    return path, [_rx(f"tireforce replay: {path}: empty file (0 bytes)")], None


def candump_blank(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = _w(tmp / "blank.log", "\n \n\t\n")
    return path, [_rx(f"tireforce replay: {path}: no CAN frames in the log")], 0


def candump_gzip_cut(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    packed = gzip.compress("".join(logs.lines).encode())
    cut = packed[: len(packed) // 2]
    path = _w(tmp / "cut.log.gz", cut)
    text = zlib.decompressobj(wbits=31).decompress(cut)
    lines = text.count(b"\n")
    return path, [_rx(f"tireforce replay: {path}: line {lines + 1}: gzip stream truncated after "
                      f"{len(text)} decompressed bytes {LOST}")], lines


def not_a_log_format(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = _w(tmp / "drive.trc", "; a PEAK trace, not read\n")
    return path, [_rx(f"tireforce replay: {path}: unrecognised log format (extension '.trc')")
                  ], None


def missing_file(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = tmp / "missing.log"
    return path, [_rx(f"tireforce replay: {path}: file not found")], None


def _asc_event(logs: Logs) -> int:
    return next(i for i, line in enumerate(logs.asc) if " Rx " in line)


def asc_wrong_fields(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    lines = list(logs.asc)
    first = _asc_event(logs)
    bad = {
        first + 100: (" 0.055373 1  BA              Rx   d 4 02 ZZ 00 E2",
                      "python-can's ASCReader cannot read it (ValueError: invalid literal for "
                      "int() with base 16: 'ZZ')"),
        first + 200: (" 0.110718 1  XYZQ            Rx   d 8 95 FC 64 00 00 04 04 29",
                      "python-can's ASCReader cannot read it (ValueError: invalid literal for "
                      "int() with base 16: 'XYZQ')"),
        first + 300: (" 0.166303 1  223             Rx   d 8 00",
                      "1 data bytes, the DLC says 8"),
        first + 400: (" 0.2 1  223  Rx",
                      "python-can's ASCReader cannot read it (ValueError: not enough values to "
                      "unpack (expected 3, got 2))"),
    }
    for i, (line, _) in bad.items():
        lines[i] = line + "\n"
    path = _w(tmp / "fields.asc", "".join(lines))
    return path, [_rx(f"WARNING tireforce.replay: {path}:{i + 1}: {why}: {line!r}")
                  for i, (line, why) in bad.items()], N - len(bad)


def asc_garbage_inside(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    at = _asc_event(logs) + 500
    raw = ("".join(logs.asc[:at]).encode() + b"\x01\x02\x03 binary \xff\xfe\n"
           + "".join(logs.asc[at:]).encode())
    path = _w(tmp / "garbage.asc", raw)
    text = "\x01\x02\x03 binary \udcff\udcfe"
    return path, [_rx(f"WARNING tireforce.replay: {path}:{at + 1}: binary data (control "
                      f"characters) in the line: {text!r}")], N


def asc_cut_mid_line(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    end = next(i for i in range(len(logs.asc) - 1, 0, -1) if " Rx " in logs.asc[i])
    last = logs.asc[end][:30]
    path = _w(tmp / "cut.asc", "".join(logs.asc[:end]) + last)
    return path, [_rx(f"WARNING tireforce.replay: {path}:{end + 1}: incomplete last line (no "
                      f"newline at end of file): {last!r}")], N - 1


def asc_gzip_cut(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    packed = gzip.compress("".join(logs.asc).encode())
    path = _w(tmp / "cut.asc.gz", packed[: len(packed) // 2])
    # where gzip's reader stops depends on its buffering: the line and the count must agree
    # with the summary (checked in the test through the placeholder -1)
    return path, [_rx(f"tireforce replay: {path}: line ") + r"\d+: the file breaks off after "
                  r"(\d+) frames \(OSError: gzip stream truncated\) " + _rx(LOST)], -1


def asc_empty(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = _w(tmp / "empty.asc", "")
    return path, [_rx(f"tireforce replay: {path}: empty file (0 bytes)")], None


def asc_header_only(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = _w(tmp / "header.asc", "".join(logs.asc[: _asc_event(logs)]))
    return path, [_rx(f"tireforce replay: {path}: no CAN frames in the log")], 0


def _partial(blf: bytes, at: int, end: int) -> int:
    """The CAN objects in what decompresses of a cut container."""
    return len(zlib.decompressobj().decompress(blf[at + 32 : end])) // 48


def blf_cut_mid_object(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    offsets = containers(logs.blf)
    at = offsets[10]
    size = struct.unpack_from("<L", logs.blf, at + 8)[0]
    path = _w(tmp / "cut.blf", logs.blf[: at + size // 2])
    frames = 10 * PER_CONTAINER + _partial(logs.blf, at, at + size // 2)  # what decompresses
    return path, [_rx(f"tireforce replay: {path}: byte {at}: truncated BLF file: the log "
                      f"container is cut off ({size // 2} of {size} bytes) after "
                      f"{frames} frames {LOST}")], frames


def blf_cut_mid_header(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    at = containers(logs.blf)[5]
    path = _w(tmp / "cut_header.blf", logs.blf[: at + 7])
    return path, [_rx(f"tireforce replay: {path}: byte {at}: truncated BLF file: incomplete "
                      f"object header (7 bytes) after {5 * PER_CONTAINER} frames {LOST}")], (
        5 * PER_CONTAINER)


def _skipped(path: Path, at: int, problem: str, next_at: int) -> str:
    return _rx(f"WARNING tireforce.replay: {path}: byte {at}: broken BLF object ({problem}): "
               f"resumed at the next log container, byte {next_at}")


def blf_bad_signature(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    offsets = containers(logs.blf)
    path = _w(tmp / "signature.blf", put(logs.blf, offsets[3], b"XXXX"))
    return path, [_skipped(path, offsets[3], "bad object signature b'XXXX'", offsets[4])], (
        N - PER_CONTAINER)


def blf_bad_size_beyond_end(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    offsets = containers(logs.blf)
    path = _w(tmp / "size.blf", put(logs.blf, offsets[3] + 8, struct.pack("<L", 0xFFFFFF)))
    return path, [_skipped(path, offsets[3], "bad object size 16777215: beyond the end of the "
                           "file", offsets[4])], N - PER_CONTAINER


def blf_bad_size_too_small(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    offsets = containers(logs.blf)
    path = _w(tmp / "small.blf", put(logs.blf, offsets[7] + 8, struct.pack("<L", 20)))
    return path, [_skipped(path, offsets[7], "bad object size 20", offsets[8])], (
        N - PER_CONTAINER)


def blf_bad_compressed_data(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    offsets = containers(logs.blf)
    path = _w(tmp / "zlib.blf", put(logs.blf, offsets[3] + 32, b"\xff" * 16))
    return path, [_skipped(path, offsets[3], "bad compressed data: Error -3 while decompressing "
                           "data: incorrect header check", offsets[4])], N - PER_CONTAINER


def blf_bad_compression_method(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    offsets = containers(logs.blf)
    path = _w(tmp / "method.blf", put(logs.blf, offsets[12] + 16, struct.pack("<H", 7)))
    return path, [_skipped(path, offsets[12], "unknown compression method 7", offsets[13])], (
        N - PER_CONTAINER)


def blf_broken_inner_object(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    offsets = containers(logs.blf_raw)
    data_at = 10 * 48  # the 11th CAN object of the 3rd container
    path = _w(tmp / "inner.blf", put(logs.blf_raw, offsets[2] + 32 + data_at, b"ZZZZ"))
    return path, [_rx(
        f"WARNING tireforce.replay: {path}: byte {offsets[2]}: broken BLF object in the log "
        f"container's {48 * PER_CONTAINER} bytes of data at byte {data_at} (BLFParseError: "
        f"Could not find next object): resumed at byte {data_at + 48} (the container at byte "
        f"{offsets[2]})")], N - 1


def blf_inner_object_size_zero(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    offsets = containers(logs.blf_raw)
    data_at = 20 * 48
    path = _w(tmp / "inner0.blf", put(logs.blf_raw, offsets[4] + 32 + data_at + 8,
                                      struct.pack("<L", 0)))
    # python-can would yield that object forever: it is read once, then skipped
    return path, [_rx(
        f"WARNING tireforce.replay: {path}: byte {offsets[4]}: broken BLF object in the log "
        f"container's {48 * PER_CONTAINER} bytes of data at byte {data_at} (object size 0): "
        f"resumed at byte {data_at + 48} (the container at byte {offsets[4]})")], N


def blf_garbage_between(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    at = containers(logs.blf)[6]
    path = _w(tmp / "garbage.blf", logs.blf[:at] + GARBAGE + logs.blf[at:])
    return path, [_skipped(path, at, f"bad object signature {GARBAGE[:4]!r}",
                           at + len(GARBAGE))], N


def blf_garbage_at_end(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = _w(tmp / "tail.blf", logs.blf + GARBAGE)
    return path, [_rx(f"tireforce replay: {path}: byte {len(logs.blf)}: broken BLF object (bad "
                      f"object signature {GARBAGE[:4]!r}) and no log container after it, after "
                      f"{N} frames {LOST}")], N


def blf_header_only(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = _w(tmp / "header.blf", logs.blf[:BLF_HEADER])
    return path, [_rx(f"tireforce replay: {path}: truncated BLF file: {BLF_HEADER} bytes, the "
                      f"header says {len(logs.blf)} (after 0 frames) {LOST}")], 0


def blf_cut_in_file_header(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = _w(tmp / "head.blf", logs.blf[:40])
    return path, [_rx(f"tireforce replay: {path}: truncated BLF file header (40 bytes)")], None


def blf_gzip_cut(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    offsets = containers(logs.blf)
    packed = gzip.compress(logs.blf)
    cut = packed[: len(packed) // 2]
    size = len(zlib.decompressobj(wbits=31).decompress(cut))
    whole = [i for i, at in enumerate(offsets[1:]) if at <= size]  # containers complete
    at = offsets[len(whole)]
    obj_size = struct.unpack_from("<L", logs.blf, at + 8)[0]
    frames = len(whole) * PER_CONTAINER + _partial(logs.blf, at, size)
    path = _w(tmp / "cut.blf.gz", cut)
    return path, [_rx(f"tireforce replay: {path}: byte {at} of the decompressed content: the "
                      f"gzip stream breaks off (gzip stream truncated): the log container is "
                      f"cut off ({size - at} of {obj_size} bytes) after {frames} frames "
                      f"{LOST}")], frames


def blf_empty(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = _w(tmp / "empty.blf", "")
    return path, [_rx(f"tireforce replay: {path}: empty file (0 bytes)")], None


def blf_not_blf(logs: Logs, tmp: Path) -> tuple[Path, list[str], int | None]:
    path = _w(tmp / "text.blf", "".join(logs.lines[:10]))
    return path, [_rx(f"tireforce replay: {path}: not a BLF file (no 'LOGG' signature)")], None


CASES: list[Case] = [
    candump_cut_mid_line, candump_garbage_inside, candump_wrong_fields, candump_garbage_only,
    candump_empty, candump_blank, candump_gzip_cut, not_a_log_format, missing_file,
    asc_wrong_fields, asc_garbage_inside, asc_cut_mid_line, asc_gzip_cut, asc_empty,
    asc_header_only,
    blf_cut_mid_object, blf_cut_mid_header, blf_bad_signature, blf_bad_size_beyond_end,
    blf_bad_size_too_small, blf_bad_compressed_data, blf_bad_compression_method,
    blf_broken_inner_object, blf_inner_object_size_zero, blf_garbage_between,
    blf_garbage_at_end, blf_header_only, blf_cut_in_file_header, blf_gzip_cut, blf_empty,
    blf_not_blf,
]


@pytest.mark.parametrize("case", CASES, ids=[c.__name__ for c in CASES])
def test_broken_log(case: Case, logs: Logs, tmp_path: Path, caplog: pytest.LogCaptureFixture,
                    capsys: pytest.CaptureFixture[str]) -> None:
    path, expected, frames = case(logs, tmp_path)
    csv = tmp_path / "out.csv"
    code, out, reports = replay([path], caplog, capsys, "--csv", str(csv))
    assert code == 2
    assert len(reports) == len(expected), reports
    for line, pattern in zip(reports, expected, strict=True):
        assert re.fullmatch(pattern, line), (line, pattern)
    got = frames_replayed(out, path)
    if frames == -1:  # the count the report names
        m = re.fullmatch(expected[0], reports[0])
        assert m is not None
        frames = int(m.group(1))
        assert 0 < frames < N
    assert got == frames
    if frames is None:
        assert not csv.exists()  # nothing replayed, no outputs
    else:
        assert csv.read_text().startswith("t,")


def test_intact_logs_replay_with_exit_0(logs: Logs, tmp_path: Path,
                                        caplog: pytest.LogCaptureFixture,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    paths = [_w(tmp_path / "a.log", "".join(logs.lines)), _w(tmp_path / "b.asc",
             "".join(logs.asc)), _w(tmp_path / "c.blf", logs.blf),
             _w(tmp_path / "d.blf", logs.blf_raw), _w(tmp_path / "e.blf.gz",
                                                      gzip.compress(logs.blf))]
    code, out, reports = replay(paths, caplog, capsys)
    assert (code, reports) == (0, [])
    assert [frames_replayed(out, p) for p in paths] == [N] * len(paths)


def test_a_broken_log_does_not_stop_the_others(logs: Logs, tmp_path: Path,
                                               caplog: pytest.LogCaptureFixture,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    good = _w(tmp_path / "good.log", "".join(logs.lines))
    bad, expected, _ = blf_bad_signature(logs, tmp_path)
    code, out, reports = replay([bad, tmp_path / "missing.log", good], caplog, capsys)
    assert code == 2
    assert len(reports) == 2 and re.fullmatch(expected[0], reports[0])
    assert reports[1] == f"tireforce replay: {tmp_path / 'missing.log'}: file not found"
    assert [frames_replayed(out, p) for p in (bad, good)] == [N - PER_CONTAINER, N]


def test_more_than_20_bad_lines_are_counted_not_all_reported(
        logs: Logs, tmp_path: Path, caplog: pytest.LogCaptureFixture,
        capsys: pytest.CaptureFixture[str]) -> None:
    lines = list(logs.lines)
    for i in range(100, 1100, 10):  # 100 bad lines
        lines[i] = "(1.0) can0 XYZ#00\n"
    path = _w(tmp_path / "many.log", "".join(lines))
    code, out, reports = replay([path], caplog, capsys)
    assert code == 2
    assert len(reports) == 21
    assert reports[0] == (f"WARNING tireforce.replay: {path}:101: bad hex digit in CAN ID "
                          "'XYZ': '(1.0) can0 XYZ#00'")
    assert reports[20] == (f"WARNING tireforce.replay: {path}: more bad lines; counting them "
                           "without a report")
    assert frames_replayed(out, path) == N - 100
    assert any("bad log lines 100;" in line for line in out)


@pytest.mark.parametrize("case", [candump_wrong_fields, asc_wrong_fields, blf_bad_signature,
                                  blf_cut_mid_object], ids=lambda c: c.__name__)
def test_broken_log_through_the_console_script(case: Case, logs: Logs,
                                               tmp_path: Path) -> None:
    """The real process: exactly the report lines on stderr, no traceback, exit 2."""
    path, expected, frames = case(logs, tmp_path)
    proc = subprocess.run([sys.executable, "-m", "tireforce.cli", "replay", str(path),
                           "--config", str(RAV4_CONFIG), "--channel", "all"],
                          capture_output=True, text=True, check=False, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == len(expected), lines
    for line, pattern in zip(lines, expected, strict=True):
        assert re.fullmatch(pattern, line), (line, pattern)
    assert frames_replayed(proc.stdout.splitlines(), path) == frames
