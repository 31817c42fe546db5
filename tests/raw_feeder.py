"""The far end of a socket pair standing in for vcan0 (``tests/test_raw_loop_alloc.py``): a
process of its own (the allocator hook counts the whole process it is in) that sends a
recorded drive's frames as the kernel's ``can_frame``/``canfd_frame`` structs at their own
times, looped, like ``canplayer -I log -l i``, and reads and drops what the daemon sends.

Usage: ``python tests/raw_feeder.py FD FRAMES_FILE``: FD the inherited socket; the file
holds records of (``<d`` the frame's time [s], ``<H`` the struct's length, the struct)
(:func:`write_frames`). Runs until SIGTERM or the daemon's end is closed.
"""

from __future__ import annotations

import select
import signal
import socket
import struct
import sys
import time
from pathlib import Path

HEAD = struct.Struct("<dH")


def write_frames(frames: list[tuple[float, bytes | bytearray]], path: Path) -> None:
    path.write_bytes(b"".join(HEAD.pack(t, len(raw)) + bytes(raw) for t, raw in frames))


def read_frames(path: Path) -> list[tuple[float, bytes]]:
    blob = path.read_bytes()
    out: list[tuple[float, bytes]] = []
    at = 0
    while at < len(blob):
        t, n = HEAD.unpack_from(blob, at)
        at += HEAD.size
        out.append((t, blob[at:at + n]))
        at += n
    return out


def main() -> int:
    sock = socket.socket(fileno=int(sys.argv[1]))
    frames = read_frames(Path(sys.argv[2]))
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    first = frames[0][0]
    period = frames[-1][0] - first + 0.01
    start = time.monotonic()
    lap = 0
    while True:
        for t, raw in frames:
            due = start + lap * period + (t - first)
            while True:  # drain the daemon's frames until this one is due
                wait = due - time.monotonic()
                if wait <= 0:
                    break
                ready, _, _ = select.select([sock], [], [], wait)
                if ready:
                    sock.recv(128)
            sock.send(raw)
        lap += 1


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (ConnectionResetError, BrokenPipeError):  # the daemon closed its end: done
        sys.exit(0)
