"""CAN log readers: candump (against python-can), ASC/BLF via python-can, broken files."""

from __future__ import annotations

import gzip
import math
import random
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tireforce.logs import (
    FLAG_BRS,
    FLAG_ERROR,
    FLAG_ESI,
    FLAG_EXTENDED,
    FLAG_FD,
    FLAG_REMOTE,
    BadLine,
    LogError,
    LogFrame,
    iter_candump,
    iter_log,
)
from tireforce.logs.candump import HEAD_LINES, _parse_line
from tireforce.logs.readers import message_to_frame

RAV4 = (Path(__file__).resolve().parent.parent / "tests" / "data" / "toyota_rav4"
        / "toyota_rav4_2017_comma2k19_seg40.log")
RAV4_LINES = 98_800
FD_LENGTHS = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64]
TS0 = 1_700_000_000.0  # epoch seconds: BLF keeps absolute times only after 1990

# hypothesis tests reuse one tmp_path per test (each example overwrites its file)
TMP_PATH_OK: dict[str, Any] = {
    "deadline": None,
    "suppress_health_check": [HealthCheck.function_scoped_fixture],
}

needs_rav4 = pytest.mark.skipif(not RAV4.exists(), reason="real RAV4 log not present")


def seeded(seed: int) -> random.Random:
    return random.Random(seed)  # noqa: S311  (reproducible test data, not cryptography)


def read_all(
    reader: Callable[[Path, Callable[[BadLine], None]], object], path: Path
) -> tuple[list[LogFrame], list[BadLine]]:
    bad: list[BadLine] = []
    frames = list(reader(path, bad.append))  # type: ignore[call-overload]
    return frames, bad


def no_bad_lines(line: BadLine) -> None:
    raise AssertionError(f"unexpected bad line {line}")


def rav4_head(n: int) -> str:
    with RAV4.open() as f:
        return "".join(next(f) for _ in range(n))


# --- the real log against python-can ---------------------------------------------------


@needs_rav4
def test_rav4_log_matches_python_can_frame_for_frame() -> None:
    ours = list(iter_candump(RAV4, no_bad_lines))
    theirs = list(can.CanutilsLogReader(RAV4))
    assert len(ours) == len(theirs) == RAV4_LINES
    for i, (frame, msg) in enumerate(zip(ours, theirs, strict=True)):
        expected = (
            msg.timestamp,
            msg.arbitration_id,
            message_to_frame(msg)[2],
            bytes(msg.data),
            str(msg.channel),
        )
        assert frame == expected, f"frame {i}"
        assert type(frame[0]) is float and type(frame[3]) is bytes and type(frame[4]) is str
    assert {f[4] for f in ours} == {"can0", "can1"}


@needs_rav4
def test_iter_log_dispatches_rav4_to_candump() -> None:
    assert list(iter_log(RAV4, no_bad_lines)) == list(iter_candump(RAV4, no_bad_lines))


# --- round trips through python-can's writers ------------------------------------------


@st.composite
def messages(draw: st.DrawFn) -> list[can.Message]:
    n = draw(st.integers(1, 25))
    stamps = sorted(draw(st.lists(st.floats(0, 2e9), min_size=n, max_size=n)))
    out = []
    for ts in stamps:
        kind = draw(st.sampled_from(["classic", "remote", "fd", "error"]))
        extended = draw(st.booleans())
        can_id = draw(st.integers(0, 0x1FFFFFFF if extended else 0x7FF))
        channel = draw(st.sampled_from(["can0", "can1", "vcan3", "any_bus", None, 2]))
        common: dict[str, Any] = {
            "timestamp": ts,
            "arbitration_id": can_id,
            "is_extended_id": extended,
            "channel": channel,
            "is_rx": draw(st.booleans()),
        }
        if kind == "classic":
            msg = can.Message(data=draw(st.binary(max_size=8)), **common)
        elif kind == "remote":
            msg = can.Message(is_remote_frame=True, dlc=draw(st.integers(0, 8)), **common)
        elif kind == "fd":
            size = draw(st.sampled_from(FD_LENGTHS))
            msg = can.Message(
                is_fd=True,
                bitrate_switch=draw(st.booleans()),
                error_state_indicator=draw(st.booleans()),
                data=draw(st.binary(min_size=size, max_size=size)),
                **common,
            )
        else:
            msg = can.Message(is_error_frame=True, data=draw(st.binary(max_size=8)), **common)
        out.append(msg)
    return out


def candump_expected(msg: can.Message) -> LogFrame:
    """What CanutilsLogWriter writes: 6-decimal timestamps, 'can<n>' for numbered channels,
    'vcan0' for none, error frames as ID 0x20000080, remote frames without DLC."""
    ts = float(f"{msg.timestamp:f}")
    raw = msg.channel
    channel = "vcan0" if raw is None else f"can{raw}" if isinstance(raw, int) else str(raw)
    if msg.is_error_frame:
        return (ts, 0x80, FLAG_ERROR, bytes(msg.data), channel)
    flags = FLAG_EXTENDED if msg.is_extended_id else 0
    if msg.is_remote_frame:
        return (ts, msg.arbitration_id, flags | FLAG_REMOTE, b"", channel)
    if msg.is_fd:
        flags |= FLAG_FD
        flags |= FLAG_BRS if msg.bitrate_switch else 0
        flags |= FLAG_ESI if msg.error_state_indicator else 0
    return (ts, msg.arbitration_id, flags, bytes(msg.data), channel)


def write_candump(path: Path, msgs: list[can.Message]) -> None:
    writer = can.CanutilsLogWriter(path)
    for msg in msgs:
        writer.on_message_received(msg)
    writer.stop()


@settings(max_examples=150, **TMP_PATH_OK)
@given(msgs=messages())
def test_candump_round_trip_through_python_can_writer(
    tmp_path: Path, msgs: list[can.Message]
) -> None:
    path = tmp_path / "drive.log"
    write_candump(path, msgs)
    assert list(iter_candump(path, no_bad_lines)) == [candump_expected(m) for m in msgs]


def fixed_messages() -> list[can.Message]:
    """One of each kind, for the ASC and BLF round trips."""
    return [
        can.Message(timestamp=TS0 + 0.25, arbitration_id=0x123, is_extended_id=False,
                    data=b"\x01\x02\x03", channel=0),
        can.Message(timestamp=TS0 + 0.5, arbitration_id=0x1ABCDEF0 & 0x1FFFFFFF,
                    is_extended_id=True, data=bytes(range(8)), channel=1),
        can.Message(timestamp=TS0 + 0.75, arbitration_id=0x7FF, is_extended_id=False,
                    data=b"", channel=0),
        can.Message(timestamp=TS0 + 1.0, arbitration_id=0x10, is_extended_id=False,
                    is_remote_frame=True, dlc=4, channel=0),
        can.Message(timestamp=TS0 + 1.25, arbitration_id=0x321, is_extended_id=False,
                    is_fd=True, bitrate_switch=True, data=bytes(range(12)), channel=1),
        can.Message(timestamp=TS0 + 1.5, arbitration_id=0x12345, is_extended_id=True,
                    is_fd=True, error_state_indicator=True, data=bytes(range(64)), channel=0),
        can.Message(timestamp=TS0 + 1.75, arbitration_id=0x55, is_extended_id=False,
                    is_fd=True, data=b"", channel=0),
        can.Message(timestamp=TS0 + 2.0, arbitration_id=0x80, is_extended_id=False,
                    is_error_frame=True, data=b"\x04\x00", channel=1),
    ]


def assert_frames_close(got: list[LogFrame], want: list[LogFrame], abs_s: float) -> None:
    assert len(got) == len(want)
    for i, (g, w) in enumerate(zip(got, want, strict=True)):
        assert g[1:] == w[1:], f"frame {i}"
        assert g[0] == pytest.approx(w[0], abs=abs_s), f"frame {i} timestamp"


def python_can_frames(msgs: list[can.Message], t0: float = 0.0) -> list[LogFrame]:
    """The frames of the messages, channel as the number, time from ``t0``."""
    out = []
    for m in msgs:
        f = message_to_frame(m)
        out.append((f[0] - t0, f[1], f[2], f[3], str(m.channel)))
    return out


@pytest.mark.parametrize("compressed", [False, True])
def test_blf_round_trip(tmp_path: Path, compressed: bool) -> None:
    msgs = fixed_messages()
    plain = tmp_path / "drive.blf"
    writer = can.BLFWriter(plain)
    for m in msgs:
        writer.on_message_received(m)
    writer.stop()
    path = plain
    if compressed:
        path = tmp_path / "drive.blf.gz"
        path.write_bytes(gzip.compress(plain.read_bytes()))
    got = list(iter_log(path, no_bad_lines))
    assert_frames_close(got, python_can_frames(msgs), abs_s=1e-6)
    assert got[3][2] == FLAG_REMOTE and got[3][3] == b""  # python-can: 4 zero bytes
    assert got[7] [1:4] == (0x80, FLAG_ERROR, b"\x04\x00")


@pytest.mark.parametrize("compressed", [False, True])
def test_asc_round_trip(tmp_path: Path, compressed: bool) -> None:
    msgs = fixed_messages()
    plain = tmp_path / "drive.asc"
    writer = can.ASCWriter(plain)
    for m in msgs:
        writer.on_message_received(m)
    writer.stop()
    path = plain
    if compressed:
        path = tmp_path / "drive.asc.gz"
        path.write_bytes(gzip.compress(plain.read_bytes()))
    got = list(iter_log(path, no_bad_lines))
    want = python_can_frames(msgs, t0=msgs[0].timestamp)  # ASC: time since the start
    # ASC keeps no ID, data or ID type of an error frame (python-can's default: extended)
    want[7] = (want[7][0], 0, FLAG_ERROR | FLAG_EXTENDED, b"", want[7][4])
    assert_frames_close(got, want, abs_s=2e-6)
    assert got[6][2] == FLAG_FD  # python-can reads an FD frame without data as remote


@needs_rav4
def test_gzip_round_trip_decided_by_magic_bytes(tmp_path: Path) -> None:
    text = rav4_head(3000)
    plain = tmp_path / "drive.log"
    plain.write_text(text)
    want = list(iter_candump(plain, no_bad_lines))
    assert len(want) == 3000
    for name in ("drive.log.gz", "drive_gz_without_suffix.log", "drive.gz"):
        path = tmp_path / name
        path.write_bytes(gzip.compress(text.encode()))
        assert list(iter_candump(path, no_bad_lines)) == want
        assert list(iter_log(path, no_bad_lines)) == want
    # two gzip members (concatenated files) and zero padding after them
    half = len(text) // 2
    cut = text.index("\n", half) + 1
    path = tmp_path / "members.log.gz"
    path.write_bytes(
        gzip.compress(text[:cut].encode()) + gzip.compress(text[cut:].encode()) + b"\0" * 7
    )
    assert list(iter_candump(path, no_bad_lines)) == want


@needs_rav4
def test_truncated_gzip_yields_what_decompressed_then_raises(tmp_path: Path) -> None:
    text = rav4_head(3000)
    packed = gzip.compress(text.encode())
    path = tmp_path / "cut.log.gz"
    path.write_bytes(packed[: len(packed) * 2 // 3])
    frames: list[LogFrame] = []
    bad: list[BadLine] = []
    with pytest.raises(LogError, match="gzip stream truncated"):
        frames.extend(iter_candump(path, bad.append))
    full = list(iter_candump(_write(tmp_path / "full.log", text), no_bad_lines))
    assert 0 < len(frames) < 3000
    assert frames == full[: len(frames)]
    assert len(bad) <= 1  # the line the stream broke in


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# --- malformed lines -----------------------------------------------------------------

GOOD = [
    "(1436509052.249713) vcan0 12345678#112233",
    "(1.000001) can0 123#",
    "(2.5) can0 123#R",
    "(2.6) can0 123#R5",
    "(3.0) can1 7FF#0011223344556677",
    "(3.5) can1 123##1" + "AB" * 12,
    "(3.6) can1 123##3" + "CD" * 64,
    "(3.7) can1 00000123##0",
    "(4.0) can0 20000080#0000000000000000",
    "(4.5) can0 123#11.22.33",
    "(5.0) can0 1FFFFFFF#AA R",
    "(5.5)\tcan0   123#aabb\t",
    "(6) can0 123#11 T",
]
GOOD_FRAMES: list[LogFrame] = [
    (1436509052.249713, 0x12345678, FLAG_EXTENDED, b"\x11\x22\x33", "vcan0"),
    (1.000001, 0x123, 0, b"", "can0"),
    (2.5, 0x123, FLAG_REMOTE, b"", "can0"),
    (2.6, 0x123, FLAG_REMOTE, b"", "can0"),
    (3.0, 0x7FF, 0, bytes.fromhex("0011223344556677"), "can1"),
    (3.5, 0x123, FLAG_FD | FLAG_BRS, b"\xab" * 12, "can1"),
    (3.6, 0x123, FLAG_FD | FLAG_BRS | FLAG_ESI, b"\xcd" * 64, "can1"),
    (3.7, 0x123, FLAG_FD | FLAG_EXTENDED, b"", "can1"),
    (4.0, 0x80, FLAG_ERROR, bytes(8), "can0"),
    (4.5, 0x123, 0, b"\x11\x22\x33", "can0"),
    (5.0, 0x1FFFFFFF, FLAG_EXTENDED, b"\xaa", "can0"),
    (5.5, 0x123, 0, b"\xaa\xbb", "can0"),
    (6.0, 0x123, 0, b"\x11", "can0"),
]
BAD = [  # (line, a word of the reason)
    ("(1.0) can0", "3 fields"),
    ("(1.0) can0 123#11 extra", "3 fields"),
    ("1.0 can0 123#11", "parentheses"),
    ("(1.0 can0 123#11", "parentheses"),
    ("(abc) can0 123#11", "bad timestamp"),
    ("(inf) can0 123#11", "non-finite"),
    ("(nan) can0 123#11", "non-finite"),
    ("(1e999) can0 123#11", "non-finite"),
    ("(1.0) can0 12#11", "3 (standard) or 8 (extended)"),
    ("(1.0) can0 12G#11", "bad hex digit in CAN ID"),
    ("(1.0) can0 800#11", "above 7FF"),
    ("(1.0) can0 4FFFFFFF#11", "above 1FFFFFFF"),
    ("(1.0) can0 12345678", "no '#'"),
    ("(1.0) can0 123#1", "odd number"),
    ("(1.0) can0 123#11GG", "bad hex digit in data"),
    ("(1.0) can0 123#1.122", "'.' inside"),
    ("(1.0) can0 123#112233445566778899", "longer than 8"),
    ("(1.0) can0 123##1" + "00" * 9, "bad CAN FD data length"),
    ("(1.0) can0 123##1" + "00" * 65, "bad CAN FD data length"),
    ("(1.0) can0 123##", "flags digit"),
    ("(1.0) can0 123##G00", "flags digit"),
    ("(1.0) can0 123#R10", "remote-frame DLC"),
    ("(1.0) can0 20000080##100", "error frame"),
]
# lines whose mere presence sends the whole file through the full parser (no short path)
BAD_CAREFUL = [
    ("(1_0.5) can0 123#11", "bad timestamp"),
    ("(1.0) cän0 123#11", "non-ASCII"),
]


@pytest.mark.parametrize("careful", [False, True])
@pytest.mark.parametrize("lead", [0, 2 * HEAD_LINES])  # in the head / after it
def test_malformed_lines_reported_with_line_numbers(
    tmp_path: Path, lead: int, careful: bool
) -> None:
    """Each bad line is reported (number, text, reason) in file order among the frames."""
    lead_frame: LogFrame = (0.5, 0x100, 0, b"\0", "can0")
    lines = ["(0.5) can0 100#00"] * lead
    # the expected events: a frame, or (line number, text, a word of the reason)
    expected: list[LogFrame | tuple[int, str, str]] = [lead_frame] * lead
    rng = seeded(7)
    mixed: list[tuple[str, LogFrame | str]] = [
        *zip(GOOD, GOOD_FRAMES, strict=True),
        *BAD,
        *(BAD_CAREFUL if careful else []),
    ]
    rng.shuffle(mixed)
    if lead == 0:  # the file's first line: a good one, for once
        mixed.insert(0, (GOOD[0], GOOD_FRAMES[0]))
    for text, outcome in mixed:
        if not rng.randrange(4):
            lines.append("")  # blank lines are ignored, but counted
        lines.append(text)
        expected.append((len(lines), text, outcome) if isinstance(outcome, str) else outcome)
    path = _write(tmp_path / "mixed.log", "\n".join(lines) + "\n")
    events: list[LogFrame | BadLine] = []
    for frame in iter_candump(path, events.append):
        events.append(frame)
    assert len(events) == len(expected)
    assert sum(isinstance(e, BadLine) for e in events) >= len(BAD) >= 10
    for got, want in zip(events, expected, strict=True):
        if isinstance(got, BadLine):
            assert len(want) == 3
            line_no, text, word = want
            assert (got.path, got.line_no, got.text) == (str(path), line_no, text[:120])
            assert isinstance(word, str) and word in got.reason, (got, word)
        else:
            assert got == want


def test_bad_line_text_is_truncated_and_crlf_accepted(tmp_path: Path) -> None:
    long_bad = "(1.0) can0 123#" + "0" * 301
    path = _write(tmp_path / "x.log", "(1.0) can0 123#11\r\n" + long_bad + "\r\n")
    frames, bad = read_all(iter_candump, path)
    assert frames == [(1.0, 0x123, 0, b"\x11", "can0")]
    assert [(b.line_no, len(b.text)) for b in bad] == [(2, 120)]
    assert bad[0].text == long_bad[:120]


def test_nul_bytes_after_the_head_are_bad_lines_not_a_broken_file(tmp_path: Path) -> None:
    good = "".join(f"({i}.0) can0 123#{i % 256:02X}\n" for i in range(60))
    path = tmp_path / "zeroed_block.log"
    path.write_bytes(good.encode() + b"\0" * 300 + b"\n" + b"(99.0) can0 123#01\n")
    frames, bad = read_all(iter_candump, path)
    assert len(frames) == 61
    assert [(b.line_no, b.reason) for b in bad] == [(61, "NUL byte in line")]


# --- the fast path against the full parser -------------------------------------------

# ASCII without '_': files of these lines take the short path after the head.
# (usual tokens, odd tokens) per field; a field is usual half of the time.
TOKENS = {
    "ts": (["(1.5)", "(12)", "(1436509052.249713)"],
           ["(1e3)", "(-2.25)", "(inf)", "(nan)", "(-inf)", "1.5", "(1.5", "1.5)", "()",
            "(0x1)", "(1.5))", "((1.5)", "(1.5.)"]),
    "ch": (["can0", "vcan1"], ["x", "can#0", "(1)", "R"]),
    "id": (["123", "7FF", "12345678", "1FFFFFFF"],
           ["800", "7ff", "20000080", "3FFFFFFF", "80000000", "1G3", "12", "0x1", "+12",
            " 123", "", "0123", "123 "]),
    "data": (["", "11", "1122334455667788", "aBcD"],
             ["112233445566778899", "11.22", "1.1", "1", "R", "R5", "RR", "r", "#1",
              "#F" + "00" * 12, "#", "#1" + "00" * 9, "zz", "1 1", "0x11", "+1", "11#"]),
    "tail": ([""], [" R", " T", " X", " R R", " 123#11"]),
}


@st.composite
def candumpish_lines(draw: st.DrawFn) -> str:
    parts = [
        draw(st.sampled_from(usual if draw(st.booleans()) else odd))
        for usual, odd in TOKENS.values()
    ]
    ts, ch, ident, data, tail = parts
    shape = draw(st.integers(0, 9))
    if shape == 0:
        return f"{ts} {ch}"
    if shape == 1:
        return f"{ts} {ch} {ident}{tail}"  # no '#'
    return f"{ts} {ch} {ident}#{data}{tail}"


@settings(max_examples=300, **TMP_PATH_OK)
@given(lines=st.lists(candumpish_lines(), min_size=1, max_size=30))
def test_short_path_agrees_with_the_full_parser(tmp_path: Path, lines: list[str]) -> None:
    """After the head, lines take the short path; they must read as the full parser says."""
    head = ["(0.0) can0 123#00"] * HEAD_LINES
    path = _write(tmp_path / "fuzz.log", "\n".join(head + lines) + "\n")
    events: list[object] = []
    for frame in iter_candump(path, lambda b: events.append(b.line_no)):
        events.append(frame)
    want: list[object] = [(0.0, 0x123, 0, b"\0", "can0")] * HEAD_LINES
    for n, line in enumerate(lines, HEAD_LINES + 1):
        try:
            want.append(_parse_line(line, {}))
        except Exception:
            want.append(n)
    assert events == want


@settings(max_examples=300, **TMP_PATH_OK)
@given(lines=st.lists(candumpish_lines(), min_size=1, max_size=30))
def test_filtered_short_path_agrees_with_the_full_parser(tmp_path: Path,
                                                         lines: list[str]) -> None:
    """With ``keep``, a kept frame reads as the full parser says, a bad line is reported or
    (when its ID is not kept: dropped unread) counted as dropped, and nothing is lost."""
    keep = {0x123, 0x12345678}
    head = ["(0.0) can0 123#00"] * HEAD_LINES
    path = _write(tmp_path / "fuzz.log", "\n".join(head + lines) + "\n")
    frames: list[LogFrame] = []
    bad: list[int] = []
    dropped: dict[int, int] = {}
    for frame in iter_candump(path, lambda b: bad.append(b.line_no), keep, dropped):
        frames.append(frame)
    want_frames: list[LogFrame] = [(0.0, 0x123, 0, b"\0", "can0")] * HEAD_LINES
    want_bad: list[int] = []
    not_kept = 0
    for n, line in enumerate(lines, HEAD_LINES + 1):
        try:
            parsed = _parse_line(line, {})
        except Exception:
            want_bad.append(n)
            continue
        if parsed is None:
            continue
        if parsed[1] in keep or parsed[2] & FLAG_ERROR:
            want_frames.append(parsed)
        else:
            not_kept += 1
    assert frames == want_frames
    assert set(bad) <= set(want_bad)
    assert sum(dropped.values()) == not_kept + len(want_bad) - len(bad)


@settings(max_examples=100, **TMP_PATH_OK)
@given(data=st.binary(max_size=400) | st.text(max_size=400).map(str.encode))
def test_any_content_gives_frames_bad_lines_or_log_error(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "any.log"
    path.write_bytes(data)
    try:
        frames, _ = read_all(iter_candump, path)
    except LogError:
        return
    for t, can_id, flags, payload, channel in frames:
        assert math.isfinite(t) and 0 <= can_id <= 0x1FFFFFFF and 0 <= flags < 64
        assert len(payload) <= 64 and channel


# --- files that are not logs ---------------------------------------------------------

YAML_TEXT = """\
# tireforce configuration (a YAML file, not a log)
vehicle: vehicles/toyota_rav4_2017.yaml
tuning: tuning/default.yaml
can:
  channel: can0
  bitrate: 500000
  ids: [0x260, 0x2C1, 0x0B4]
"""


def test_not_a_log_raises_before_yielding(tmp_path: Path) -> None:
    rng = seeded(1)
    garbage = tmp_path / "garbage.log"
    garbage.write_bytes(bytes(rng.randrange(256) for _ in range(5000)))
    not_utf8 = tmp_path / "latin1.log"
    not_utf8.write_bytes("(1.0) can0 123#11 Grüße\n".encode("latin-1"))
    yaml_file = tmp_path / "config.log"
    yaml_file.write_text(YAML_TEXT)
    sixty_bad = _write(tmp_path / "sixty.log", "".join(f"({i}) can0 12#11\n" for i in range(60))
                       + "(61.0) can0 123#11\n")
    for path, word in [(garbage, "binary"), (not_utf8, "UTF-8"), (yaml_file, "no valid frame"),
                       (sixty_bad, "first 50 non-blank lines")]:
        called: list[BadLine] = []
        with pytest.raises(LogError, match=word) as info:
            iter_candump(path, called.append)  # raised on the call, not on iteration
        assert info.value.path == str(path)
        assert str(info.value) == f"{path}: {info.value.reason}"
        assert not called
        with pytest.raises(LogError):
            iter_log(path, called.append)


def test_valid_frame_in_the_fiftieth_non_blank_line_is_enough(tmp_path: Path) -> None:
    bad = "".join(f"({i}) can0 12#11\n\n" for i in range(HEAD_LINES - 1))
    path = _write(tmp_path / "late.log", bad + "(50.0) can0 123#11\n")
    frames, bad_lines = read_all(iter_candump, path)
    assert frames == [(50.0, 0x123, 0, b"\x11", "can0")]
    assert len(bad_lines) == HEAD_LINES - 1
    assert bad_lines[-1].line_no == 2 * (HEAD_LINES - 1) - 1


def test_missing_file_and_empty_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.log"
    for reader in (iter_candump, iter_log):
        with pytest.raises(LogError) as info:
            reader(missing, no_bad_lines)
        assert info.value.reason == "file not found"
        assert str(info.value) == f"{missing}: file not found"
    empty = _write(tmp_path / "empty.log", "")
    blank = _write(tmp_path / "blank.log", "\n  \n\t\n")
    for path in (empty, blank):
        assert list(iter_candump(path, no_bad_lines)) == []
        assert list(iter_log(path, no_bad_lines)) == []


@needs_rav4
@pytest.mark.parametrize("keep", [1, 5, 17, 22, 24, 30, 35, 39, 40])
def test_truncated_log_reports_the_partial_last_line(tmp_path: Path, keep: int) -> None:
    text = rav4_head(1000)
    last_start = text.rstrip("\n").rindex("\n") + 1
    path = _write(tmp_path / "cut.log", text[: last_start + keep])
    frames, bad = read_all(iter_candump, path)
    full = list(iter_candump(_write(tmp_path / "full.log", text), no_bad_lines))
    assert frames == full[:999]
    assert [(b.line_no, b.text) for b in bad] == [(1000, text[last_start : last_start + keep])]
    assert "incomplete last line" in bad[0].reason


def test_single_line_without_newline_is_a_log_with_an_incomplete_line(tmp_path: Path) -> None:
    path = _write(tmp_path / "one.log", "(1.0) can0 123#11")
    frames, bad = read_all(iter_candump, path)
    assert frames == [] and [b.line_no for b in bad] == [1]


# --- iter_log dispatch and broken BLF --------------------------------------------------


def test_iter_log_sniffs_unknown_extensions(tmp_path: Path) -> None:
    candump = _write(tmp_path / "drive.txt", "(1.0) can0 123#11\n")
    assert list(iter_log(candump, no_bad_lines)) == [(1.0, 0x123, 0, b"\x11", "can0")]
    asc_plain = tmp_path / "drive.asc"
    writer = can.ASCWriter(asc_plain)
    writer.on_message_received(can.Message(timestamp=TS0, arbitration_id=0x10,
                                           is_extended_id=False, data=b"\x01"))
    writer.stop()
    asc_txt = _write(tmp_path / "drive_asc.txt", asc_plain.read_text())
    assert list(iter_log(asc_txt, no_bad_lines)) == [(0.0, 0x10, 0, b"\x01", "0")]
    blf = tmp_path / "drive.blf"
    writer2 = can.BLFWriter(blf)
    writer2.on_message_received(can.Message(timestamp=TS0, arbitration_id=0x10,
                                            is_extended_id=False, data=b"\x01"))
    writer2.stop()
    renamed = tmp_path / "drive.bin"
    renamed.write_bytes(blf.read_bytes())
    assert [f[1:4] for f in iter_log(renamed, no_bad_lines)] == [(0x10, 0, b"\x01")]
    for name, content, word in [
        ("notes.txt", b"hello\nworld\n", "unrecognised"),
        ("data.bin", bytes(range(256)), "binary"),
        ("empty.dat", b"", "empty file"),
        ("fake.blf", b"(1.0) can0 123#11\n", "LOGG"),
        ("config.asc", YAML_TEXT.encode(), "not an ASC"),
    ]:
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(LogError, match=word):
            iter_log(path, no_bad_lines)


def write_blf(path: Path, n: int) -> list[LogFrame]:
    writer = can.BLFWriter(path, max_container_size=4096)
    rng = seeded(3)
    want = []
    for i in range(n):
        msg = can.Message(timestamp=TS0 + i * 1e-3, arbitration_id=rng.randrange(0x800),
                          is_extended_id=False, data=rng.randbytes(rng.randrange(9)), channel=0)
        writer.on_message_received(msg)
        want.append(python_can_frames([msg])[0])
    writer.stop()
    return want


@pytest.mark.parametrize("fraction", [0.3, 0.5, 0.77, 0.999])
def test_truncated_blf_yields_frames_before_the_break_then_raises(
    tmp_path: Path, fraction: float
) -> None:
    whole = tmp_path / "whole.blf"
    want = write_blf(whole, 3000)
    assert_frames_close(list(iter_log(whole, no_bad_lines)), want, abs_s=1e-6)
    data = whole.read_bytes()
    cut = tmp_path / "cut.blf"
    cut.write_bytes(data[: int(len(data) * fraction)])
    got: list[LogFrame] = []
    with pytest.raises(LogError, match="BLF") as info:
        got.extend(iter_log(cut, no_bad_lines))
    assert 0 < len(got) < len(want)
    assert_frames_close(got, want[: len(got)], abs_s=1e-6)
    assert f"after {len(got)} frames" in info.value.reason


def test_blf_with_a_broken_object_signature(tmp_path: Path) -> None:
    whole = tmp_path / "whole.blf"
    want = write_blf(whole, 3000)
    data = bytearray(whole.read_bytes())
    second = data.index(b"LOBJ", data.index(b"LOBJ") + 4)  # the second log container
    data[second : second + 4] = b"XXXX"
    path = tmp_path / "broken.blf"
    path.write_bytes(bytes(data))
    bad: list[BadLine] = []
    got = list(iter_log(path, bad.append))  # reported and skipped: the rest is read
    assert [(b.byte_offset, b.line_no) for b in bad] == [(second, 0)]
    assert re.fullmatch(r"broken BLF object \(bad object signature b'XXXX'\): resumed at the "
                        r"next log container, byte \d+", bad[0].reason)
    assert 0 < len(got) < len(want)
    assert_frames_close(got[:10], want[:10], abs_s=1e-6)
    assert_frames_close(got[-10:], want[-10:], abs_s=1e-6)


def test_blf_truncated_in_the_header_raises_on_the_call(tmp_path: Path) -> None:
    whole = tmp_path / "whole.blf"
    write_blf(whole, 10)
    path = tmp_path / "head.blf"
    path.write_bytes(whole.read_bytes()[:40])
    with pytest.raises(LogError, match="header"):
        iter_log(path, no_bad_lines)


def test_broken_asc_line_is_reported_with_its_line_number(tmp_path: Path) -> None:
    plain = tmp_path / "drive.asc"
    writer = can.ASCWriter(plain)
    for i in range(5):
        writer.on_message_received(can.Message(timestamp=TS0 + i, arbitration_id=0x10 + i,
                                               is_extended_id=False, data=b"\x01\x02"))
    writer.stop()
    lines = plain.read_text().splitlines(keepends=True)
    broken_at = next(i for i, line in enumerate(lines) if "12 " in line and "Rx" in line)
    lines[broken_at] = lines[broken_at].replace(" d 2 ", " d ZZ ")
    path = _write(tmp_path / "broken.asc", "".join(lines))
    bad: list[BadLine] = []
    got = list(iter_log(path, bad.append))  # skipped: the lines after it are read
    assert [f[1] for f in got] == [0x10, 0x11, 0x13, 0x14]
    assert [b.line_no for b in bad] == [broken_at + 1]
    assert "python-can's ASCReader cannot read it (ValueError" in bad[0].reason
