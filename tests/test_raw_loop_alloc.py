"""The lean SocketCAN loop (``Daemon._loop_raw``: receive, decode, step, encode, send, the
lag and latency samples, the watchdog) makes no allocator call per step, on any host: the
loop runs as the daemon runs it on vcan0, on the raw socket's own code
(:class:`tireforce.daemon.rawcan.RawCan`: ``recvmmsg`` into the preallocated
``canfd_frame`` buffers with the kernel's stamps, ``sendmmsg`` of the estimate structs),
over an ``AF_UNIX`` ``SOCK_SEQPACKET`` socket pair instead of ``AF_CAN`` (the same
datagrams: one struct each; ``SO_TIMESTAMP`` stamps them when sent, as vcan's). The far
end is a process of its own (``tests/raw_feeder.py``), which plays the steady circle's
frames at their times, looped, and reads the daemon's frames.

Counted with ``tests/tools/alloccount.c`` over 1,000 steps of steady state: exactly 0
calls from the loop, the readings' own (two back to back at each end of the window)
subtracted. The hook counts every thread's calls, so the count runs in a process of its
own, as the daemon does (a pytest process that has run the rest of the suite keeps other
libraries' threads alive, which allocate while the window is open): the test re-runs
itself in a fresh interpreter. The SocketCAN tier counts the same on vcan0
(``tests/test_socketcan.py``).
"""

from __future__ import annotations

import os
import socket
import struct
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest

from conftest import CONFIG, REPO
from raw_feeder import write_frames
from raw_loop_counting import Window, build_hook
from tireforce.config import load_config
from tireforce.daemon import rawcan
from tireforce.daemon.notify import Notifier
from tireforce.daemon.options import RunOptions
from tireforce.daemon.service import Daemon
from tireforce.params import BusParams
from tireforce.replay import load_estimates_db, load_replay_profile
from tireforce.sim import simulate

FIRST, LAST = 1250, 2250
"""The steps counted (the tier's): after the first statistics line (step 1201; the float
free list refilled there) and before the second (2401), every path of the loop run."""
STATS_INTERVAL_S = 12.0


def passes(filters: list[Any], key: int) -> bool:
    """The kernel's CAN_RAW_FILTER on a struct's ``can_id``, as the daemon sets it
    (:func:`tireforce.daemon.rawcan.pack_filters`): a socket pair has none."""
    for can_id, mask in struct.iter_unpack("=II", rawcan.pack_filters(filters)):
        if key & mask == can_id & mask:
            return True
    return False


def structs_file(scenario: str, path: Path, filters: list[Any]) -> Path:
    """The scenario's simulated frames that the daemon's receive filters pass, as
    (time, kernel struct) records for the feeder."""
    sim = simulate(scenario, load_config(CONFIG))
    structs = [(t, rawcan.build_frame(aid, flags, data))
               for t, aid, flags, data, _ in sim.frames]
    write_frames([(t, raw) for t, raw in structs if passes(filters, rawcan.frame_key(raw))],
                 path)
    return path


def raw_daemon() -> Daemon:
    """The daemon of the reference car as on vcan0 (its raw path), a statistics line every
    STATS_INTERVAL_S."""
    config = load_config(CONFIG)
    options = RunOptions(bus=BusParams(interface="socketcan", channel="pair"),
                         stats_interval_s=STATS_INTERVAL_S)
    daemon = Daemon(config, load_replay_profile(config), load_estimates_db(config), options,
                    Notifier(None))
    assert daemon.raw and daemon.raw_reader is not None
    return daemon


def run_over_pair(daemon: Daemon, frames_file: Path, hook: object,
                  where: object = None) -> Window:
    """The daemon's raw loop in this process, its socket one end of a socket pair, the
    feeder on the other; the counting window's result."""
    assert daemon.raw_reader is not None
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    ours.setsockopt(socket.SOL_SOCKET, rawcan.SO_TIMESTAMP, 1)
    ours.setsockopt(socket.SOL_SOCKET, rawcan.SO_RXQ_OVFL, 1)
    ours.setblocking(False)
    # the seam: the reader opens this socket instead of AF_CAN's (bus.open_raw_can)
    daemon.raw_reader.opener = lambda: rawcan.RawCan(ours, "pair")
    window = Window(daemon, hook, FIRST, LAST, where)  # type: ignore[arg-type]
    daemon.on_step = window
    feeder = subprocess.Popen([sys.executable, str(REPO / "tests" / "raw_feeder.py"),
                               str(theirs.fileno()), str(frames_file)],
                              pass_fds=(theirs.fileno(),),
                              env={**os.environ, "PYTHONPATH": ""})
    theirs.close()
    try:
        if where is not None:
            where.install()  # type: ignore[attr-defined]
        else:
            hook.install()  # type: ignore[attr-defined]
        daemon.run()
    finally:
        feeder.terminate()
        feeder.wait(30)
    assert window.done, "the daemon did not reach the window's last step"
    return window


NAME = "test_the_raw_live_loop_makes_no_allocator_call_over_a_socket_pair"
CHILD = "TIREFORCE_RAW_ALLOC_CHILD"
"""Set in the fresh interpreter that does the counting."""


@pytest.mark.skipif(not rawcan.LITTLE_ENDIAN, reason="the raw path is little-endian only")
def test_the_raw_live_loop_makes_no_allocator_call_over_a_socket_pair(
        tmp_path: Path) -> None:
    if os.environ.get(CHILD) != "1":
        node = f"{Path(__file__).resolve()}::{NAME}"
        proc = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-s", node],
            env={**os.environ, CHILD: "1"}, cwd=REPO, capture_output=True, text=True,
            timeout=600, check=False)
        assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
        assert "1 passed" in proc.stdout, proc.stdout[-4000:]
        return
    assert threading.active_count() == 1, [t.name for t in threading.enumerate()]
    hook = build_hook("alloccount", tmp_path)
    daemon = raw_daemon()
    frames = structs_file("steady_circle", tmp_path / "steady.frames", daemon.filters)
    window = run_over_pair(daemon, frames, hook)
    steps = LAST - FIRST
    assert window.frames >= 5 * steps, window.frames  # about 6 a step: every step has some
    start, end = window.readings
    assert start == end, (start, end)  # a reading costs the same at both ends
    assert window.calls == 0, f"{window.calls} allocator calls in {steps} steps"
