"""Faults the live daemon must survive, made for real where this machine can make them.

* **The bus disappearing and coming back**, across processes on python-can's
  ``udp_multicast`` bus inside a private network namespace (``tests/netns_driver.py
  faults``): the loopback taken down (its routes with it: every send fails with
  ENETUNREACH, nothing arrives, no socket can be opened) and brought back up, then every UDP
  socket of the namespace destroyed (``ss -K``: reads fail with ECONNABORTED). The daemon
  loses the bus, reopens it with backoff, keeps its watchdog, resumes its estimates, and
  says so in the systemd STATUS= line.
* **A full disk** under ``--csv``, ``--out-log`` and ``--in-log`` (a tmpfs of 2 MiB in the
  namespace's own mount namespace, filled up while the daemon runs): each output stops
  alone, logged, counted, cut back to whole lines; the estimates keep going out on the bus.
* **Time stamps that cannot be right** on the live bus (in one process: a polled bus whose
  frames carry the stamps a device clock would give, and the ``virtual`` bus with
  ``preserve_timestamps``): stamps an hour back or ahead, two seconds back, duplicated,
  two messages out of order: counted exactly, no step burst, the estimates valid.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable
from typing import Any

import can
import cantools
import pytest

from conftest import CONFIG, REPO
from notify_listener import NotifyListener
from test_daemon import running
from test_daemon_netns import namespace_problem
from tireforce.bus import open_bus
from tireforce.config import TireforceConfig
from tireforce.daemon.notify import Notifier
from tireforce.daemon.options import RunOptions
from tireforce.daemon.service import Daemon
from tireforce.estimator.outputs import VALID_FZ, EstimatorOutputs
from tireforce.logs.frames import LogFrame
from tireforce.params import BusParams
from tireforce.replay import CSV_COLUMNS, load_estimates_db, load_replay_profile
from tireforce.sim import simulate, write_log

DRIVER = REPO / "tests" / "netns_driver.py"
WATCHDOG_USEC = 400_000
FEED_S = 8.0
"""Seconds of feeding: the faults' recoveries are judged on 0.5 s after each, and on a
loaded machine ``ss -K`` alone has taken 1.35 s (the last window must still be fed)."""
JUDGED_S = 0.5
DOWN_S, UP_S, KILL_S, FILL_S = 1.0, 2.0, 3.7, 4.7
"""Seconds after the feeding starts: loopback down, up again, sockets destroyed, disk full."""
CANDUMP_LINE = re.compile(r"^\(\d+\.\d{6}\) \w+ [0-9A-F]{3,8}#[0-9A-F]*( [RT])?$")


def _namespace_problem() -> str | None:
    return namespace_problem(("-n", "-m"), ("ip", "ss", "mount"))  # the tmpfs: a mount one


@pytest.fixture(scope="module")
def outage(config: TireforceConfig, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One run of the driver's faults: its files, its report and the notify datagrams."""
    problem = _namespace_problem()
    if problem is not None:
        pytest.skip(problem)
    tmp = tmp_path_factory.mktemp("faults")
    log_path = tmp / "lane_change.log"
    write_log(simulate("lane_change", config), log_path)
    notify_path = tmp / "notify"
    out = tmp / "out"
    env = {k: v for k, v in os.environ.items() if k not in ("WATCHDOG_PID", "JOURNAL_STREAM")}
    env.update(NOTIFY_SOCKET=str(notify_path), WATCHDOG_USEC=str(WATCHDOG_USEC))
    with NotifyListener(notify_path) as listener:
        messages = listener.messages
        proc = subprocess.run(
            [shutil.which("unshare") or "unshare", "-n", "-m", sys.executable, str(DRIVER),
             "faults", "--config", str(CONFIG), "--log", str(log_path), "--out", str(out),
             "--seconds", str(FEED_S), "--down-s", str(DOWN_S), "--up-s", str(UP_S),
             "--kill-s", str(KILL_S), "--fill-s", str(FILL_S), "--tmpfs-kb", "2048"],
            env=env, cwd=REPO, capture_output=True, text=True, timeout=180, check=False)
        time.sleep(0.1)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    err = (out / "daemon.err").read_text()
    totals = next(ln for ln in err.splitlines() if "stopped (SIGTERM)" in ln)
    received = [(int(t), int(i), bytes.fromhex(d)) for t, i, d in
                (ln.split() for ln in (out / "received.txt").read_text().splitlines())]
    return {"out": out, "messages": messages, "err": err, "totals": totals,
            "report": json.loads((out / "driver.json").read_text()), "received": received}


def _count(totals: str, name: str) -> int:
    match = re.search(rf"{name} (\d+)", totals)
    assert match is not None, (name, totals)
    return int(match.group(1))


def test_the_bus_lost_twice_is_reopened_with_backoff(outage: dict[str, Any]) -> None:
    report, err, totals = outage["report"], outage["err"], outage["totals"]
    assert (report["daemon_rc"], report["feeder_rc"], report["receiver_rc"]) == (0, 0, 0)
    assert report["killed_sockets"] >= 3  # the daemon's, the receiver's, the feeder's
    # Loopback down: the first send fails with ENETUNREACH, which loses the bus; no socket
    # can be opened until it is up again: the reopening backs off 0.1, 0.2, 0.4 s, ...
    assert "lost: failed to send via socket" in err
    waits = [float(w) for w in re.findall(r"bus not reopened: .*?; next try in ([\d.]+) s", err)]
    assert len(waits) >= 3 and waits[:3] == [0.1, 0.2, 0.4], waits
    # The sockets destroyed: the read fails (ECONNABORTED); a new socket opens at once
    # (ss destroys one socket a call, so the daemon's new socket may be destroyed again).
    assert "lost: [Errno 103] Software caused connection abort" in err
    lost = _count(totals, "bus lost")
    assert lost >= 2 and _count(totals, "reopened") == lost
    assert _count(totals, "bus fault") >= 80  # the second of the loopback's outage at least
    assert "Traceback" not in err


def test_the_watchdog_kept_its_period_through_the_outages(outage: dict[str, Any]) -> None:
    report = outage["report"]
    watchdog = [t for t, m in outage["messages"] if m == "WATCHDOG=1"]
    gaps = [b - a for a, b in itertools.pairwise(watchdog)]
    period = WATCHDOG_USEC // 2
    assert all(0.9 * period <= g <= 1.3 * period for g in gaps), gaps
    during = [t for t in watchdog if report["down_us"] <= t <= report["up_done_us"]]
    assert len(during) >= 4  # 1 s without a bus: still every 200 ms


def test_status_shows_the_bus_lost_and_the_counts_since_the_start(
        outage: dict[str, Any]) -> None:
    status = [m for _, m in outage["messages"] if m.startswith("STATUS=") and "steps" in m]
    assert any(m.endswith("bus lost (reopening)") for m in status)
    lost = _count(outage["totals"], "bus lost")
    assert status[-1].endswith("bus open")
    assert f"(since start: lost {lost}, reopened {lost})" in status[-1]
    assert f"write errors 0 (since start {3})" in status[-1]


def test_the_estimates_stop_during_the_outage_and_resume(
        outage: dict[str, Any], config: TireforceConfig) -> None:
    report, received = outage["report"], outage["received"]
    db = cantools.database.load_file(str(config.estimates_dbc_path), strict=True)
    status = [(t, db.decode_message(0x605, d, decode_choices=False)) for t, i, d in received
              if i == 0x605]
    # Nothing can be sent while the loopback is down (the last datagram before it went).
    assert not [t for t, _ in status if report["down_done_us"] < t < report["up_us"]]
    fed_us = (report["feed_start_us"] + 0.5e6, report["feed_start_us"] + FEED_S * 1e6)
    before = [s for t, s in status if fed_us[0] < t < report["down_us"]]
    # Each recovery judged on JUDGED_S from 1 s after the fault's end (not up to the next
    # event: a fault that took long to make, such as ss -K on a loaded machine, would
    # leave too little of the window), within the feeding.
    windows = [(report["up_done_us"] + 1e6, report["kill_us"]),
               (report["kill_done_us"] + 1e6, fed_us[1])]
    for lo, hi in windows:
        assert lo + JUDGED_S * 1e6 <= hi, (lo, hi)  # the driver's timing left a window
    after_up, after_kill = ([s for t, s in status if lo < t < lo + JUDGED_S * 1e6]
                            for lo, _ in windows)
    for part in (before, after_up, after_kill):
        assert len(part) >= 40
        assert sum(1 for s in part if s["VALID"] & VALID_FZ) >= 0.9 * len(part)
    counters = [s["COUNTER"] for _, s in status]
    assert len(set(counters)) == 256  # the step counter ran on through the outages


def test_a_full_disk_stops_each_output_alone_and_the_frames_go_on(
        outage: dict[str, Any]) -> None:
    out, err, report, totals = outage["out"], outage["err"], outage["report"], outage["totals"]
    assert report["filled_bytes"] > 1_000_000
    for flag in ("csv", "out-log", "in-log"):
        assert re.search(rf"--{flag} \S+: \[Errno 28\] No space left on device", err), flag
    assert _count(totals, "write errors") == 3
    # Each file parses to its end: whole lines only (cut back to the last complete flush).
    csv_lines = (out / "daemon.csv").read_text().split("\n")
    assert csv_lines[-1] == "" and csv_lines[0] == ",".join(CSV_COLUMNS)
    rows = [ln.split(",") for ln in csv_lines[1:-1]]
    assert rows and all(len(r) == len(CSV_COLUMNS) for r in rows)
    last_row_us = round(float(rows[-1][0]) * 1e6)
    assert report["fill_us"] - 1e6 < last_row_us < report["fill_done_us"] + 1e6
    for name in ("daemon.log", "in.log"):
        text = (out / name).read_text()
        assert text.endswith("\n")
        assert all(CANDUMP_LINE.match(ln) for ln in text.splitlines()), name
    out_log = (out / "daemon.log").read_text().splitlines()
    assert out_log[-1].split()[2].startswith("605#")  # a whole step: TF_STATUS is last
    # The daemon kept estimating and sending after its outputs stopped.
    later = [t for t, i, _ in outage["received"] if i == 0x605 and t > last_row_us + 1e6]
    assert len(later) >= 90  # >= 1 s of steps (the feeding ran 1.5 s more, the tail 0.5 s)


# -- time stamps on the live bus, in one process ------------------------------------------


class StampedBus(can.BusABC):
    """A polled bus (a file descriptor readable while frames wait, like SocketCAN's) whose
    frames carry the stamps the test gives them, as an interface with its own clock would."""

    def __init__(self) -> None:
        self.r, self.w = socket.socketpair()
        self.pending: deque[can.Message] = deque()
        self.lock = threading.Lock()
        self.sent = 0
        super().__init__(channel="stamped")

    def push(self, msg: can.Message) -> None:
        with self.lock:
            self.pending.append(msg)
        self.w.send(b"x")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        with self.lock:
            if not self.pending:
                return None, False
            self.r.recv(1)
            return self.pending.popleft(), False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent += 1

    def fileno(self) -> int:
        return self.r.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self.r.close()
        self.w.close()


class _Recorder:
    def __init__(self) -> None:
        self.frames: list[tuple[int, LogFrame]] = []
        self.steps: list[tuple[float, int]] = []

    def on_frame(self, frame: LogFrame) -> None:
        self.frames.append((len(self.steps), frame))

    def on_step(self, out: EstimatorOutputs) -> None:
        self.steps.append((out.t_s, out.valid))


def _live_daemon(config: TireforceConfig, opener: Callable[[], can.BusABC],
                 recorder: _Recorder) -> Daemon:
    return Daemon(config, load_replay_profile(config), load_estimates_db(config),
                  RunOptions(bus=BusParams("virtual", "unused"), stats_interval_s=0.5),
                  Notifier(None), opener=opener, on_frame=recorder.on_frame,
                  on_step=recorder.on_step)


def _sim_frames(config: TireforceConfig, seconds: float) -> list[LogFrame]:
    frames = simulate("lane_change", config).frames
    return [f for f in frames if f[0] < frames[0][0] + seconds]


def _check_steps(recorder: _Recorder, daemon: Daemon) -> None:
    """Every step on the schedule (no burst, no gap but a stall's), every frame fed with a
    time of the step that took it, the estimates valid."""
    times = [round(t * 1e6) for t, _ in recorder.steps]
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert all(g > 0 and g % 10_000 == 0 for g in gaps)
    assert sum(g // 10_000 - 1 for g in gaps) == daemon.counters.skipped_steps
    for k, frame in recorder.frames:
        assert recorder.steps[k][0] - 0.06 < frame[0] <= recorder.steps[k][0] + 1e-6, frame
    late = recorder.steps[len(recorder.steps) // 2:]
    assert sum(1 for _, v in late if v & VALID_FZ) >= 0.9 * len(late)


def test_live_stamps_an_hour_off_two_seconds_back_duplicated_or_reordered(
        config: TireforceConfig) -> None:
    bus = StampedBus()
    recorder = _Recorder()
    daemon = _live_daemon(config, lambda: bus, recorder)
    frames = _sim_frames(config, 2.0)
    expected = {"restamped": 0, "reordered": 0, "pushed": 0}
    with running(daemon):
        t_first, wall0 = frames[0][0], time.time()
        last_stamp = wall0
        for i, (t, ident, _, data, _) in enumerate(frames):
            delay = wall0 + (t - t_first) - time.time()
            if delay > 0:
                time.sleep(delay)
            now = time.time()
            kind = i % 50
            stamp = now
            if kind in (7, 17):  # an hour back, an hour ahead: not believed
                stamp = now + (3600.0 if kind == 17 else -3600.0)
                expected["restamped"] += 1
            elif kind == 27:  # two seconds back: before the frame before it
                stamp = now - 2.0
                expected["reordered"] += 1
            elif kind == 47:  # before the previous message's frame: out of order
                stamp = last_stamp - 0.003
                expected["reordered"] += 1
            copies = 2 if kind == 37 else 1  # a duplicated frame, the same stamp twice
            for _ in range(copies):
                bus.push(can.Message(timestamp=stamp, arbitration_id=ident, data=data,
                                     is_extended_id=False))
                expected["pushed"] += 1
            if kind not in (7, 17, 27, 47):
                last_stamp = stamp
        time.sleep(0.1)
    c = daemon.counters
    assert expected["restamped"] >= 10 and expected["reordered"] >= 10
    assert (c.restamped, c.reordered) == (expected["restamped"], expected["reordered"])
    assert c.frames_received == c.frames_fed == expected["pushed"]
    _check_steps(recorder, daemon)
    assert bus.sent == c.tx_frames == 8 * c.steps


def test_virtual_bus_stamps_from_the_sender_are_not_believed(config: TireforceConfig) -> None:
    channel = f"tireforce-faults-{uuid.uuid4().hex[:12]}"
    recorder = _Recorder()
    daemon = _live_daemon(config, lambda: open_bus("virtual", channel), recorder)
    frames = _sim_frames(config, 1.5)
    with running(daemon), can.Bus(interface="virtual", channel=channel,
                                   preserve_timestamps=True) as tx:
        t_first, wall0 = frames[0][0], time.monotonic()
        for i, (t, ident, _, data, _) in enumerate(frames):
            delay = wall0 + (t - t_first) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            stamp = (-3600.0, 3600.0, 0.0, 1e12, t)[i % 5]  # back, ahead, zero, far, log
            tx.send(can.Message(timestamp=stamp, arbitration_id=ident, data=data,
                                is_extended_id=False))
        time.sleep(0.1)
    c = daemon.counters
    assert c.frames_received == c.frames_fed == len(frames)
    assert (c.restamped, c.reordered) == (0, 0)  # blocking mode stamps every frame itself
    fed = [f[0] for _, f in recorder.frames]
    assert fed == sorted(fed)
    _check_steps(recorder, daemon)
