"""The live daemon (``tireforce run``) in one process over python-can's ``virtual`` bus, its
parts (schedule, reader, logs, configuration) and the CLI as a subprocess.

The daemon runs in a thread on the real monotonic clock; the checks are on what it did (the
frames it fed, the steps it ran, the frames it sent), which it reports exactly, not on how
the threads happened to be scheduled.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import can
import pytest
import yaml

from conftest import CONFIG, HAND_VEHICLE, REPO, shipped_tuning_data
from notify_listener import NotifyListener
from tireforce.bus import BusError, open_bus
from tireforce.bus_player import FramePlayer
from tireforce.cli import main as cli_main
from tireforce.config import ConfigError, TireforceConfig, load_config
from tireforce.daemon.journal import JournalFormatter, stderr_is_journal
from tireforce.daemon.notify import Notifier
from tireforce.daemon.options import RunOptions, check_runnable, resolve_bus
from tireforce.daemon.reader import FrameReader
from tireforce.daemon.scheduler import StepSchedule, step_us
from tireforce.daemon.service import CAN_ERR_BUSOFF, Daemon
from tireforce.daemon.steplogs import StepLogs
from tireforce.estimator.outputs import (
    HEALTH_AX,
    HEALTH_AY,
    HEALTH_BUS_FAULT,
    HEALTH_OTHER_SENDER,
    HEALTH_YAW_RATE,
    VALID_FX_FRONT,
    VALID_FZ,
    EstimatorOutputs,
)
from tireforce.logs.frames import LogFrame
from tireforce.logs.readers import iter_log
from tireforce.params import BusParams
from tireforce.pipeline import Pipeline
from tireforce.replay import CSV_HEADER, csv_line, load_estimates_db, load_replay_profile
from tireforce.sim import SimResult, simulate

ESTIMATE_FILTERS: Any = [{"can_id": i, "can_mask": 0x7FF, "extended": False}
                         for i in range(0x600, 0x608)]
IMU_ID = 0x130
DT_S = 0.01


@pytest.fixture(scope="module")
def setup(config: TireforceConfig) -> tuple[TireforceConfig, Any, Any, SimResult]:
    return (config, load_replay_profile(config), load_estimates_db(config),
            simulate("lane_change", config))


def _channel() -> str:
    return f"tireforce-test-{uuid.uuid4().hex[:12]}"


def _wait(condition: Callable[[], bool], timeout_s: float = 10.0) -> None:
    end = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > end:
            raise AssertionError("timed out")
        time.sleep(0.005)


@contextlib.contextmanager
def running(daemon: Daemon) -> Iterator[threading.Thread]:
    """The daemon's loop in a thread, stopped and joined on the way out."""
    errors: list[BaseException] = []

    def target() -> None:
        try:
            daemon.run()
        except BaseException as exc:
            errors.append(exc)

    thread = threading.Thread(target=target, name="daemon-under-test")
    thread.start()
    try:
        _wait(lambda: daemon.schedule.stats.steps > 0 or bool(errors))
        yield thread
    finally:
        daemon.request_stop("test")
        thread.join(20.0)
    assert not thread.is_alive()
    if errors:
        raise errors[0]


class Recorder:
    """Every frame fed (with the number of steps before it) and every step's outputs."""

    def __init__(self) -> None:
        self.frames: list[tuple[int, LogFrame]] = []
        self.steps: list[tuple[float, int, int]] = []

    def on_frame(self, frame: LogFrame) -> None:
        self.frames.append((len(self.steps), frame))

    def on_step(self, out: EstimatorOutputs) -> None:
        self.steps.append((out.t_s, out.valid, out.input_health))


def _play(channel: str, frames: list[LogFrame]) -> None:
    """``frames`` onto the virtual ``channel`` at the real rate (blocks until done)."""
    with open_bus("virtual", channel) as tx:
        player = FramePlayer(tx, frames, 1.0)
        player.start()
        player.join()
        assert player.error is None and player.sent == len(frames)


def _daemon(setup: tuple[TireforceConfig, Any, Any, SimResult], channel: str,
            tmp_path: Path | None = None, recorder: Recorder | None = None,
            **options: Any) -> Daemon:
    config, profile, db, _ = setup
    opts = RunOptions(bus=BusParams("virtual", channel),
                      csv_path=tmp_path / "d.csv" if tmp_path else None,
                      out_log_path=tmp_path / "d.log" if tmp_path else None,
                      in_log_path=tmp_path / "in.log" if tmp_path else None,
                      stats_interval_s=options.pop("stats_interval_s", 0.5), **options)
    return Daemon(config, profile, db, opts, Notifier(None),
                  on_frame=recorder.on_frame if recorder else None,
                  on_step=recorder.on_step if recorder else None)


def _csv_rows(path: Path) -> list[str]:
    lines = path.read_text().splitlines(keepends=True)
    assert lines[0] == CSV_HEADER
    return lines[1:]


# -- end to end over the virtual bus ------------------------------------------------------


def test_estimates_sent_equal_a_replay_of_the_frames_fed(
        setup: tuple[TireforceConfig, Any, Any, SimResult], tmp_path: Path) -> None:
    config, profile, db, sim = setup
    channel = _channel()
    recorder = Recorder()
    daemon = _daemon(setup, channel, tmp_path, recorder)
    frames = [f for f in sim.frames if f[0] < 2.5]
    with open_bus("virtual", channel, filters=ESTIMATE_FILTERS) as rx:
        with running(daemon):
            _play(channel, frames)
            time.sleep(0.05)
        received = []
        while (msg := rx.recv(0.1)) is not None:
            received.append((msg.arbitration_id, bytes(msg.data)))
    c = daemon.counters
    for_profile = sum(1 for f in frames if f[1] in daemon.pipeline.decoder.frame_ids)
    assert c.frames_received == c.frames_fed == len(recorder.frames) == for_profile
    assert c.queue_dropped == 0 and c.fault_steps == 0 and c.tx_dropped == 0
    rows = _csv_rows(tmp_path / "d.csv")
    assert len(rows) == c.steps == len(recorder.steps)
    assert c.tx_frames == 8 * c.steps == len(received)
    # Each step fed exactly the frames received at or before its time (and after the last).
    times = [t for t, _, _ in recorder.steps]
    for k, frame in recorder.frames:
        assert frame[0] <= times[k] and (k == 0 or frame[0] > times[k - 1])
    # The same frames through a fresh pipeline at the same times: the same numbers.
    replay = Pipeline(config, profile, db)
    replay.decoder.channel = None
    by_step: list[list[LogFrame]] = [[] for _ in times]
    for k, frame in recorder.frames:
        by_step[k].append(frame)
    out_log = (tmp_path / "d.log").read_text().splitlines()
    assert len(out_log) == 8 * len(rows)
    # --in-log holds the frames fed, on the step clock: the run is reproducible from files.
    in_log = [f[:4] for f in iter_log(tmp_path / "in.log", lambda bad: pytest.fail(str(bad)))]
    assert in_log == [f[:4] for _, f in recorder.frames]
    for k, t in enumerate(times):
        for frame in by_step[k]:
            replay.feed(*frame)
        sent = replay.step(t)
        assert csv_line(replay.outputs) == rows[k]
        assert [(i, bytes(b)) for i, b in sent] == received[8 * k:8 * k + 8]
        assert out_log[8 * k].startswith(f"({t:.6f}) ")
    # Steps at t0 + k dt on the monotonic clock (a deadline is skipped only by a stall of a
    # whole step, counted), the last after the last frame.
    t0_us = round(times[0] * 1e6)
    offsets = [round(t * 1e6) - t0_us for t in times]
    assert all(o % 10_000 == 0 for o in offsets)
    assert offsets[-1] // 10_000 + 1 - len(offsets) == c.skipped_steps
    assert times[-1] >= recorder.frames[-1][1][0]
    assert c.invalid_steps < c.steps  # the inputs came: most steps valid
    assert c.invalid_steps > 0
    # And through the command line: its in-log replayed at its steps gives its files again.
    assert cli_main(["replay", str(tmp_path / "in.log"), "--config", str(CONFIG),
                     "--steps-from", str(tmp_path / "d.csv"), "--csv", str(tmp_path / "r.csv"),
                     "--out-log", str(tmp_path / "r.log")]) == 0
    assert (tmp_path / "r.csv").read_text() == (tmp_path / "d.csv").read_text()
    assert (tmp_path / "r.log").read_text() == (tmp_path / "d.log").read_text()


def test_an_input_that_stops_flips_health_and_validity_and_recovers(
        setup: tuple[TireforceConfig, Any, Any, SimResult]) -> None:
    _, profile, _, sim = setup
    gap = (1.5, 2.5)
    frames = [f for f in sim.frames if f[0] < 3.5 and not (f[1] == IMU_ID and
                                                           gap[0] <= f[0] < gap[1])]
    timeout_s = profile.inputs["ax_mps2"].timeout_s
    channel = _channel()
    recorder = Recorder()
    daemon = _daemon(setup, channel, recorder=recorder)
    with running(daemon):
        _play(channel, frames)
        time.sleep(0.2)
    imu = [f[0] for _, f in recorder.frames if f[1] == IMU_ID]
    last = max(t for t in imu if t < imu[0] + gap[0] - sim.frames[0][0])  # before the gap
    back = min(t for t in imu if t > last + 0.5)
    imu_bits = HEALTH_AX | HEALTH_AY | HEALTH_YAW_RATE
    before = [s for s in recorder.steps if last - 0.3 <= s[0] <= last]
    # Valid before the gap (a frame held up on a busy machine may cost a step or two).
    bad = [(round(t - last, 3), hex(v), hex(h)) for t, v, h in before
           if not (v & VALID_FZ and v & VALID_FX_FRONT and not h & imu_bits)]
    assert len(bad) <= 0.1 * len(before), bad
    flagged = next(s for s in recorder.steps if s[0] > last and s[2] & imu_bits)
    assert flagged[0] - last <= 2 * timeout_s
    assert not flagged[1] & (VALID_FZ | VALID_FX_FRONT)
    gap_steps = [s for s in recorder.steps if flagged[0] <= s[0] < back]
    assert all(s[2] & imu_bits == imu_bits and not s[1] & VALID_FZ for s in gap_steps)
    recovered = next(s for s in recorder.steps
                     if s[0] >= back and not s[2] & imu_bits and s[1] & VALID_FZ
                     and s[1] & VALID_FX_FRONT)
    assert recovered[0] - back <= 1.0
    assert daemon.counters.fault_steps == 0  # an input timing out is no bus fault


def test_a_full_transmit_buffer_is_counted_and_the_steps_go_on(
        setup: tuple[TireforceConfig, Any, Any, SimResult]) -> None:
    channel = _channel()
    daemon = _daemon(setup, channel, send_timeout_s=0.001)
    # A listener that never reads, with room for one frame: sends time out.
    with open_bus("virtual", channel, rx_queue_size=1), running(daemon):
        time.sleep(0.5)
    c = daemon.counters
    assert c.steps >= 30
    assert c.tx_dropped >= 8 * (c.steps - 2)
    assert c.tx_frames + c.tx_dropped == 8 * c.steps


def test_a_lost_bus_is_reopened_with_backoff_and_the_steps_go_on(
        setup: tuple[TireforceConfig, Any, Any, SimResult], tmp_path: Path,
        caplog: pytest.LogCaptureFixture) -> None:
    _, _, _, sim = setup
    channel = _channel()
    failures = {"left": 0}

    def opener() -> can.BusABC:
        if failures["left"] > 0:
            failures["left"] -= 1
            raise BusError("test", "virtual channel", channel, "cannot be opened: not yet")
        return open_bus("virtual", channel, filters=daemon.filters)

    recorder = Recorder()
    config, profile, db, _ = setup
    daemon = Daemon(config, profile, db,
                    RunOptions(bus=BusParams("virtual", channel), csv_path=tmp_path / "d.csv",
                               stats_interval_s=0.5),
                    Notifier(None), opener=opener, on_frame=recorder.on_frame,
                    on_step=recorder.on_step)
    daemon.reader.backoff_min_s = 0.05
    frames = [f for f in sim.frames if f[0] < 2.5]
    with caplog.at_level(logging.WARNING), running(daemon):
        player = threading.Thread(target=_play, args=(channel, frames))
        player.start()
        _wait(lambda: daemon.reader.received > 100)
        failures["left"] = 2
        bus = daemon.reader.bus
        assert bus is not None
        bus.shutdown()  # the interface goes away under the reader
        _wait(lambda: daemon.reader.reopened == 1)
        received = daemon.reader.received
        _wait(lambda: daemon.reader.received > received + 50)  # frames come again
        player.join()
    r = daemon.reader
    assert (r.lost, r.failed_opens, r.reopened) == (1, 2, 1)
    faulted = [s for s in recorder.steps if s[2] & HEALTH_BUS_FAULT]
    assert len(faulted) >= 5  # 0.05 + 0.1 s of backoff at least
    assert all(valid == 0 for _, valid, _ in faulted)
    assert daemon.counters.fault_steps == len(faulted)
    assert not recorder.steps[-1][2] & HEALTH_BUS_FAULT  # and cleared again
    times = [round(t * 1e6) for t, _, _ in recorder.steps]
    missing = sum((b - a) // 10_000 - 1 for a, b in itertools.pairwise(times))
    assert missing == daemon.counters.skipped_steps  # no gap but a stall's
    text = caplog.text
    assert "lost" in text and "not reopened" in text and "reopened" in text


def test_frames_that_missed_their_step_are_fed_with_the_next_stamped_after_the_one_before(
        setup: tuple[TireforceConfig, Any, Any, SimResult]) -> None:
    daemon = _daemon(setup, _channel())
    pending: list[LogFrame] = [(0.995, 1, 0, b"a", ""), (1.0, 2, 0, b"b", ""),
                               (1.004, 3, 0, b"c", "")]
    daemon._restamp_late(pending, 1.0)
    assert pending == [(1.000001, 1, 0, b"a", ""), (1.000001, 2, 0, b"b", ""),
                       (1.004, 3, 0, b"c", "")]
    assert daemon.counters.fed_late == 2
    assert f"{pending[0][0]:.6f}" == "1.000001"  # the in-log's stamp: after the step at 1.0


def test_error_frames_flag_the_outputs_and_bus_off_lasts_until_frames_return(
        setup: tuple[TireforceConfig, Any, Any, SimResult]) -> None:
    _, _, _, sim = setup
    channel = _channel()
    recorder = Recorder()
    config, profile, db, _ = setup
    daemon = Daemon(config, profile, db,
                    RunOptions(bus=BusParams("virtual", channel), stats_interval_s=0.5),
                    Notifier(None), opener=lambda: open_bus("virtual", channel),
                    on_frame=recorder.on_frame, on_step=recorder.on_step)
    with running(daemon), open_bus("virtual", channel) as tx:
        time.sleep(0.1)
        tx.send(can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True, dlc=8,
                            data=bytes(8)))
        time.sleep(0.1)  # no data frames: bus-off stays
        _play(channel, [f for f in sim.frames if f[0] < 0.3])
        time.sleep(0.05)
    c = daemon.counters
    assert (c.error_frames, c.bus_off) == (1, 1)
    error_step = next(k for k, f in recorder.frames if f[2] & 4)
    faulted = [k for k, s in enumerate(recorder.steps) if s[2] & HEALTH_BUS_FAULT]
    first_data = next(k for k, f in recorder.frames if not f[2] & 4)
    assert faulted == list(range(error_step, first_data))
    assert len(faulted) >= 5
    assert not recorder.steps[-1][2] & HEALTH_BUS_FAULT


# -- the parts --------------------------------------------------------------------------


class FakeClock:
    """A monotonic clock in us that only a sleep moves, by the time asked plus an
    overshoot."""

    def __init__(self, overshoot: Callable[[int], int]) -> None:
        self.now_us = 1_000_000
        self.overshoot = overshoot
        self.n = 0

    def clock(self) -> int:
        return self.now_us

    def sleep(self, s: float) -> None:
        self.n += 1
        self.now_us += round(s * 1e6) + self.overshoot(self.n)


def test_schedule_keeps_absolute_deadlines_over_hours() -> None:
    clock = FakeClock(lambda n: (n * 7919) % 1500)  # up to 1.5 ms late, never 2 ms
    schedule = StepSchedule(10_000, clock_us=clock.clock, sleep_s=clock.sleep)
    schedule.start(clock.now_us)
    steps = 360_000  # an hour at 100 Hz
    for k in range(steps):
        assert schedule.wait() == 1_000_000 + 10_000 * k
    s = schedule.stats
    assert (s.steps, s.late, s.skipped) == (steps, 0, 0)
    assert s.max_lag_us < 1500


def test_schedule_counts_late_steps_and_skips_missed_ones_without_a_burst() -> None:
    clock = FakeClock(lambda n: 0)
    schedule = StepSchedule(10_000, clock_us=clock.clock, sleep_s=clock.sleep)
    schedule.start(clock.now_us)
    assert schedule.wait() == 1_000_000
    clock.now_us += 15_000  # the step took 15 ms: step 1 (due at +10 ms) is 5 ms late
    assert schedule.wait() == 1_010_000
    assert (schedule.lag_us, schedule.stats.late, schedule.stats.skipped) == (5_000, 1, 0)
    clock.now_us += 35_000  # stalled: now +50 ms; steps 2..5 (due at +20..+50 ms) missed
    assert schedule.wait() == 1_060_000  # the next deadline in the future, not a burst
    assert schedule.stats.skipped == 4
    assert schedule.wait() == 1_070_000
    assert (schedule.stats.steps, schedule.stats.late) == (4, 1)


def test_step_in_whole_microseconds() -> None:
    assert (step_us(100.0), step_us(1000.0), step_us(250.0)) == (10_000, 1_000, 4_000)
    assert step_us(300.0) is None and step_us(7.0) is None


def test_the_reader_queue_is_bounded_drops_the_oldest_and_counts() -> None:
    channel = _channel()
    reader = FrameReader(lambda: open_bus("virtual", channel), queue_size=10)
    reader.open()
    assert not reader.polled  # the virtual bus has no file descriptor
    reader.start()
    try:
        with open_bus("virtual", channel) as tx:
            for i in range(50):
                tx.send(can.Message(arbitration_id=0x130, data=bytes([i]), is_extended_id=False))
            _wait(lambda: reader.received == 50)
    finally:
        reader.close()
    assert reader.dropped == 40
    taken: list[LogFrame] = []
    reader.take(time.monotonic() + 1.0, taken)
    assert [f[3][0] for f in taken] == list(range(40, 50))  # the newest ten
    assert [f[0] for f in taken] == sorted(f[0] for f in taken)
    assert reader.bus is None


class PolledBus(can.BusABC):
    """A bus with a file descriptor (readable while messages wait), like SocketCAN's."""

    def __init__(self, messages: list[can.Message]) -> None:
        self.r, self.w = socket.socketpair()
        self.messages = list(messages)
        self.w.send(b"x" * len(self.messages))
        super().__init__(channel="polled")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self.messages:
            return None, False
        self.r.recv(1)
        return self.messages.pop(0), False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def fileno(self) -> int:
        return self.r.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self.r.close()
        self.w.close()


def test_a_polled_bus_gives_the_kernel_stamps_on_the_monotonic_clock() -> None:
    wall = time.time()
    bus = PolledBus([can.Message(timestamp=stamp, arbitration_id=0x130, data=bytes([i]),
                                 is_extended_id=False)
                     for i, stamp in enumerate((wall - 0.2, wall - 0.1, 12.5, wall + 60.0))])
    reader = FrameReader(lambda: bus)
    reader.open()
    assert reader.polled
    now = time.monotonic()
    first: list[LogFrame] = []
    reader.collect(now - 0.15, first)  # drains the socket in the caller, hands over <= t
    assert [f[3][0] for f in first] == [0]
    assert abs(first[0][0] - (now - 0.2)) < 0.005  # the kernel's time, not the read's
    rest: list[LogFrame] = []
    reader.collect(time.monotonic() + 1.0, rest)
    assert [f[3][0] for f in rest] == [1, 2, 3]
    assert abs(rest[0][0] - (now - 0.1)) < 0.005
    # A device clock (12.5 s) and a stamp in the future are not believed: receive times.
    assert reader.restamped == 2 and all(now <= f[0] <= time.monotonic() for f in rest[1:])
    assert reader.received == 4
    reader.close()


def test_the_step_does_not_wait_for_the_threads_drain() -> None:
    # The read lock is not fair: a step waiting for it waited for a whole burst's drain
    # (2.25 s without a watchdog ping in the emulated SocketCAN tier). While the thread
    # drains, the step takes what is queued and leaves the socket to the thread.
    wall = time.time()
    bus = PolledBus([can.Message(timestamp=wall - 0.1, arbitration_id=0x130,
                                 data=bytes([i]), is_extended_id=False) for i in range(3)])
    reader = FrameReader(lambda: bus)
    reader.open()
    reader.queue.append((time.monotonic() - 1.0, 0x131, 0, b"\x07", ""))
    taken: list[LogFrame] = []
    try:
        with reader.read_lock:  # the thread, draining
            done = threading.Event()
            worker = threading.Thread(
                target=lambda: (reader.collect(time.monotonic(), taken), done.set()))
            worker.start()
            assert done.wait(5.0), "collect waited for the thread's drain"
            assert [f[1] for f in taken] == [0x131]  # the queue only; the socket untouched
            assert reader.received == 0
        reader.collect(time.monotonic(), taken)  # the lock free: the step drains
        assert [f[3][0] for f in taken[1:]] == [0, 1, 2] and reader.received == 3
    finally:
        reader.close()


def test_the_reader_hands_over_only_frames_up_to_the_step_time() -> None:
    reader = FrameReader(lambda: open_bus("virtual", _channel()))
    for i, t in enumerate((1.0, 2.0, 2.0, 3.0)):
        reader.queue.append((t, 0x130, 0, bytes([i]), ""))
    taken: list[LogFrame] = []
    reader.take(2.0, taken)
    assert [f[3][0] for f in taken] == [0, 1, 2] and len(reader.queue) == 1


def test_steplogs_flush_while_running_and_a_failed_output_stops_alone(tmp_path: Path) -> None:
    out = EstimatorOutputs()
    out.t_s = 12.5
    frames = [(0x600, bytearray(8)), (0x605, bytearray(8))]
    logs = StepLogs(tmp_path / "a.csv", tmp_path / "a.log", "can0", flush_every=2)
    logs.write(out, frames)
    assert (tmp_path / "a.csv").read_text() == CSV_HEADER  # not yet flushed
    logs.write(out, frames)
    assert len((tmp_path / "a.csv").read_text().splitlines()) == 3  # without a close
    assert len((tmp_path / "a.log").read_text().splitlines()) == 4
    logs.close()
    logs.close()
    full = Path("/dev/full")
    if not full.exists():
        return
    with pytest.raises(OSError):
        StepLogs(full, None, "can0")  # the header cannot be written: fails at start
    logs = StepLogs(tmp_path / "b.csv", full, "can0", flush_every=1)
    logs.write(out, frames)
    logs.write(out, frames)
    assert logs.write_errors == 1  # logged once, then that output is off
    assert len((tmp_path / "b.csv").read_text().splitlines()) == 3  # the other goes on
    logs.close()


def test_pipeline_step_with_a_bus_fault_flags_every_output(config: TireforceConfig) -> None:
    profile = load_replay_profile(config)
    pipeline = Pipeline(config, profile, load_estimates_db(config))
    pipeline.step(0.0)
    frames = pipeline.step(0.01, bus_fault=True)
    assert pipeline.outputs.valid == 0 and pipeline.outputs.input_health & HEALTH_BUS_FAULT
    assert pipeline.invalid_steps == 2 and len(frames) == 8


def test_journal_format_and_its_detection(tmp_path: Path) -> None:
    record = logging.LogRecord("tireforce.daemon", logging.WARNING, __file__, 1,
                               "two\nlines", None, None)
    assert JournalFormatter().format(record) == "<4>tireforce.daemon: two\n<4>lines"
    with (tmp_path / "err").open("w") as stream:
        st = os.fstat(stream.fileno())
        assert stderr_is_journal({"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"}, stream)
        assert not stderr_is_journal({"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino + 1}"},
                                     stream)
        assert not stderr_is_journal({}, stream)


# -- configuration ------------------------------------------------------------------------


def _top_level(tmp_path: Path, bus: object) -> Path:
    (tmp_path / "v.yaml").write_text(yaml.safe_dump(HAND_VEHICLE))
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(shipped_tuning_data()))
    path = tmp_path / "top.yaml"
    path.write_text(yaml.safe_dump({"vehicle": "v.yaml", "tuning": "t.yaml", "bus": bus}))
    return path


def test_the_bus_section_is_parsed_and_overridden_by_the_command_line(tmp_path: Path) -> None:
    path = _top_level(tmp_path, {"interface": "socketcan", "channel": "can0",
                                 "bitrate": 500000, "options": {"fd": False}})
    config = load_config(path)
    assert config.bus == BusParams("socketcan", "can0", 500000, (("fd", False),))
    assert resolve_bus(config, None, None, None) == config.bus
    assert resolve_bus(config, None, "vcan0", 250000, ["local_loopback=false"]) == BusParams(
        "socketcan", "vcan0", 250000, (("fd", False), ("local_loopback", False)))
    # Another interface: the section's channel, bitrate and options are not carried over.
    with pytest.raises(ConfigError) as err:
        resolve_bus(config, "udp_multicast", None, None)
    assert str(err.value) == ("tireforce run: --interface: 'udp_multicast': the bus section "
                              f"of {path} is for socketcan: give --channel (and --bitrate, "
                              "--bus-option) too")
    assert resolve_bus(config, "udp_multicast", "239.74.163.2", None) == BusParams(
        "udp_multicast", "239.74.163.2")


@pytest.mark.parametrize(("bus", "line"), [
    ({"interface": "socketcann", "channel": "can0"}, "bus.interface: 'socketcann': not a "
     "python-can interface"),
    ({"channel": "can0"}, "bus.interface: missing: required key"),
    ({"interface": "socketcan", "channel": ""}, "bus.channel: '': must not be empty"),
    ({"interface": "socketcan", "channel": "can0", "bitrate": True},
     "bus.bitrate: True: must be a whole number of bit/s"),
    ({"interface": "socketcan", "channel": "can0", "bitrate": 2_000_000},
     "bus.bitrate: 2000000: must be in [5000, 1000000] bit/s"),
    ({"interface": "socketcan", "channel": "can0", "options": {"can_filters": 1}},
     "bus.options.can_filters: 1: set by tireforce"),
    ({"interface": "socketcan", "channel": "can0", "options": {"x": [1]}},
     "bus.options.x: [1]: must be a string, number or boolean"),
    ({"interface": "socketcan", "channel": "can0", "chanel": "can1"},
     "bus.chanel: unknown key (did you mean 'channel'?)"),
    ("can0", "bus: 'can0': must be a mapping"),
])
def test_bad_bus_sections(tmp_path: Path, bus: object, line: str) -> None:
    path = _top_level(tmp_path, bus)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert len(err.value.problems) == 1
    assert str(err.value).startswith(f"{path}: {line}"), str(err.value)


def test_a_bad_bus_option_on_the_command_line(config: TireforceConfig) -> None:
    with pytest.raises(ConfigError) as err:
        resolve_bus(config, "virtual", "x", None, ["bitrate=5", "novalue", "x=[1]"])
    assert [str(p) for p in err.value.problems] == [
        "tireforce run: --bus-option bitrate: '5': set by tireforce (--interface, --channel, "
        "--bitrate), not an option",
        "tireforce run: --bus-option: 'novalue': must be KEY=VALUE",
        "tireforce run: --bus-option x: '[1]': must be a string, number or boolean"]


def test_what_a_live_run_needs(config: TireforceConfig) -> None:
    profile = load_replay_profile(config)
    db = load_estimates_db(config)
    assert check_runnable(config, profile, db) == 10_000
    own = SimpleNamespace(messages=[SimpleNamespace(frame_id=IMU_ID, is_extended_frame=False,
                                                    name="TF_CLASH")])
    with pytest.raises(ConfigError) as err:
        check_runnable(config, profile, own)
    assert str(err.value) == (f"{profile.path}: inputs (IMU_DATA): 0x130: the ID of the "
                              "estimate frame TF_CLASH: the daemon would read its own frames")
    odd = dataclasses.replace(config, tuning=dataclasses.replace(config.tuning,
                                                                 sample_rate_hz=300.0))
    with pytest.raises(ConfigError) as err:
        check_runnable(odd, profile, db)
    assert str(err.value) == (f"{config.tuning_path}: sample_rate_hz: 300: the live daemon "
                              "needs a sample time of whole microseconds (e.g. 100, 200, 500 "
                              "Hz)")


# -- the command line ---------------------------------------------------------------------


def _tireforce(*args: str, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "tireforce.cli", *args], cwd=REPO,
                            stderr=subprocess.PIPE, text=True, env=env)


def test_run_without_a_bus_or_with_a_bad_one_is_one_line_and_exit_2_or_1() -> None:
    for args, line in (
        ([], f"{CONFIG}: bus: missing: no bus: give --interface and --channel or a bus: "
             "section with interface and channel"),
        (["--interface", "nope", "--channel", "x"], "tireforce run: interface: 'nope': not a "
         "python-can interface"),
        (["--interface", "socketcan", "--channel", "tireforce-no-such-can"],
         "tireforce run: socketcan channel: 'tireforce-no-such-can': cannot be opened"),
        (["--interface", "virtual", "--channel", "x", "--csv", "/nonexistent/d.csv"],
         "tireforce run: [Errno 2] No such file or directory: '/nonexistent/d.csv'"),
    ):
        proc = _tireforce("run", "--config", str(CONFIG), *args)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == (1 if "--csv" in args else 2), err
        lines = [ln for ln in err.splitlines()
                 if ln.split(" ", 1)[0] not in ("DEBUG", "INFO", "WARNING", "ERROR")]
        assert len(lines) == 1 and lines[0].startswith(line), err


@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGINT])
def test_run_as_a_process_stops_cleanly_with_complete_logs_and_notifies(
        tmp_path: Path, stop: signal.Signals) -> None:
    notify_path = tmp_path / "notify"
    env = {**os.environ, "NOTIFY_SOCKET": str(notify_path), "WATCHDOG_USEC": "200000"}
    with NotifyListener(notify_path) as listener:
        messages = listener.messages
        proc = _tireforce("run", "--config", str(CONFIG), "--interface", "virtual",
                          "--channel", _channel(), "--csv", str(tmp_path / "e.csv"),
                          "--out-log", str(tmp_path / "e.log"), "--stats-interval", "0.5",
                          env=env)
        try:
            _wait(lambda: any(m.startswith("READY=1") for _, m in messages), 60.0)
            time.sleep(1.2)
            stopped_us = time.monotonic_ns() // 1000
            proc.send_signal(stop)
            _, err = proc.communicate(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
    # No frame on the bus: stopped cleanly, but nothing estimated (said on stderr, exit 3)
    assert proc.returncode == 3, err
    assert ": nothing estimated: none of the profile's IDs (0x130 IMU_DATA" in err
    assert "no other frames either (a bus passes only the profile's IDs" in err
    rows = _csv_rows(tmp_path / "e.csv")
    times = [round(float(r.split(",", 1)[0]) * 1e6) for r in rows]
    skipped = int(err.split(f"stopped ({stop.name}): ", 1)[1].split("skipped ", 1)[1]
                  .split(",", 1)[0])
    assert all(b - a > 0 and (b - a) % 10_000 == 0 for a, b in itertools.pairwise(times))
    assert sum((b - a) // 10_000 - 1 for a, b in itertools.pairwise(times)) == skipped
    assert stopped_us - 20_000 <= times[-1] <= stopped_us + 20_000  # up to the stop
    assert len((tmp_path / "e.log").read_text().splitlines()) == 8 * len(rows)
    kinds = [m.split("\n")[0] for _, m in messages]
    assert kinds[0] == "READY=1" and kinds[-1] == "STOPPING=1"
    ready_us = messages[0][0]
    assert times[0] <= ready_us  # READY after the first step
    watchdog = [t for t, m in messages if m == "WATCHDOG=1"]
    assert len(watchdog) >= 5
    gaps = [b - a for a, b in itertools.pairwise(watchdog)]
    assert all(80_000 <= g <= 150_000 for g in gaps), gaps  # every 0.1 s: half of 0.2 s
    assert any(m.startswith("STATUS=") and "steps" in m for m in kinds)
    assert "stats " in err and f"stopped ({stop.name})" in err


def test_another_sender_of_the_estimate_ids_is_counted_and_flagged(
        setup: tuple[TireforceConfig, Any, Any, SimResult],
        caplog: pytest.LogCaptureFixture) -> None:
    """Frames with TF_STATUS's ID that the daemon did not send: counted, INPUT_HEALTH bit 11
    on the next step, one warning per statistics interval; the daemon's own frames read
    back (a bus that echoes, here the virtual bus with receive_own_messages) are not."""
    channel = _channel()
    recorder = Recorder()
    config, profile, db, _ = setup

    def opener() -> can.BusABC:
        return open_bus("virtual", channel, filters=daemon.filters,
                        receive_own_messages=True)  # every frame sent comes back

    daemon = Daemon(config, profile, db, RunOptions(bus=BusParams("virtual", channel),
                                                    stats_interval_s=5.0),
                    Notifier(None), opener=opener, on_step=recorder.on_step)
    with caplog.at_level(logging.WARNING), running(daemon):
        _wait(lambda: daemon.counters.own_echoes > 100)
        assert daemon.counters.other_sender == 0
        assert not any(h & HEALTH_OTHER_SENDER for _, _, h in recorder.steps)
        with open_bus("virtual", channel) as other:
            for _ in range(3):
                other.send(can.Message(arbitration_id=0x605, is_extended_id=False,
                                       data=bytes(8)))
                time.sleep(0.05)
        _wait(lambda: daemon.counters.other_sender == 3)
    flagged = [h for _, _, h in recorder.steps if h & HEALTH_OTHER_SENDER]
    assert 1 <= len(flagged) <= 3
    warnings = [r for r in caplog.records if "did not send" in r.getMessage()]
    assert len(warnings) == 1


def test_the_udp_batch_send_counts_what_went_and_what_did_not(
        setup: tuple[TireforceConfig, Any, Any, SimResult],
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    """On udp_multicast a step's frames go in one ``sendmmsg`` (``FixedFrames.send_udp_all``):
    a partial send (a full send buffer) counts the frames sent and the rest dropped and logs
    the transmit failure; a send error drops them all; on any other bus each frame is sent."""
    daemon = _daemon(setup, _channel())
    fixed = daemon._frames
    frames = daemon.pipeline.encoder.frames
    n = len(frames)
    bus = object()
    daemon.reader.bus = bus  # type: ignore[assignment]
    end = object()
    monkeypatch.setattr(fixed, "udp_end", lambda b: end if b is bus else None)
    results: list[Any] = [n, 3, can.CanOperationError("failed to send via socket", 1)]

    def send_all(e: object) -> int:
        assert e is end
        r = results.pop(0)
        if isinstance(r, Exception):
            raise r
        return int(r)

    monkeypatch.setattr(fixed, "send_udp_all", send_all)
    monkeypatch.setattr(fixed, "send", lambda *a: pytest.fail("sent frame by frame"))
    c = daemon.counters
    with caplog.at_level(logging.WARNING):
        daemon._send(frames, 0)
        assert (c.tx_frames, c.tx_dropped) == (n, 0)
        daemon._send(frames, 10_000_000)
        assert (c.tx_frames, c.tx_dropped) == (n + 3, n - 3)
        daemon._send(frames, 20_000_000)
        assert (c.tx_frames, c.tx_dropped) == (n + 3, 2 * n - 3)
    assert not results
    assert "Transmit buffer full" in caplog.text
