"""The live daemon (``tireforce run``): the bus in, the pipeline at a fixed step, estimates out.

One :class:`Daemon` runs the replay's :class:`~tireforce.pipeline.Pipeline` on a live bus:

* **Receiving** (:class:`~tireforce.daemon.reader.FrameReader`): a thread reads the bus,
  opened with explicit arguments only (:func:`tireforce.bus.open_bus`), receive filters for
  exactly the profile's IDs (kernel filters on SocketCAN, with a receive buffer of
  :data:`RECEIVE_BUFFER_BYTES`), each frame with its receive time on the monotonic clock
  (the kernel's stamp where the bus has one), into a bounded queue (drop-oldest, counted).
  The profile may not use an estimate frame's ID (checked at start,
  :func:`~tireforce.daemon.options.check_runnable`), so the daemon's own frames never pass
  the filters, also where the bus echoes them (``udp_multicast`` delivers a sender's
  datagrams to its own socket).
* **Stepping** (:class:`~tireforce.daemon.scheduler.StepSchedule`): step k at the absolute
  deadline t0 + k dt on the monotonic clock; it takes the queued frames received at or
  before its time (later ones wait for the next step), feeds them to the decoder (the
  latest value of each input wins; its timeouts count on the same clock) and steps. A step
  after a bus fault (error frame, bus-off, the bus lost, frames dropped by the queue) has
  every output flagged invalid (``HEALTH_BUS_FAULT``).
* **Sending**: the step's estimate frames, TF_STATUS last (mode, validity, input health),
  each with a send timeout (:data:`~tireforce.daemon.options.SEND_TIMEOUT_S`); a frame the
  bus does not take drops the rest of that step's frames (counted) and the next step goes
  on. A send that fails because the bus is gone (:func:`~tireforce.daemon.reader.bus_gone`:
  the network or the device is down) also loses the bus, which the reader reopens.
* ``--csv`` and ``--out-log`` (:class:`~tireforce.daemon.steplogs.StepLogs`) get every
  step, flushed every :data:`FLUSH_INTERVAL_S` and at the stop; a write that fails (a full
  disk) stops that output alone (logged, counted), the steps and the sending go on.
* A stop (:meth:`Daemon.request_stop`, which the SIGTERM and SIGINT handlers call) ends
  the loop after the current step; the bus and the logs are closed. A statistics line
  every ``stats_interval_s`` (also the systemd STATUS=); READY=1 after the bus is open and
  the first step ran; WATCHDOG=1 from the step loop; STOPPING=1 on the way out.
"""

from __future__ import annotations

import dataclasses
import gc
import logging
import math
import signal
import sys
import time
from collections import deque
from collections.abc import Callable
from types import FrameType
from typing import Any, Protocol

import can

from tireforce.bus import FixedFrames, open_bus, open_raw_can, receive_filters, set_receive_buffer
from tireforce.can.profile import Profile
from tireforce.daemon import rawcan
from tireforce.daemon.notify import Notifier
from tireforce.daemon.options import WHERE, RunOptions, check_runnable, with_fd
from tireforce.daemon.rawloop import RawReader
from tireforce.daemon.reader import (
    BACKOFF_MAX_S,
    BACKOFF_MIN_S,
    CLOCK_STEP_US,
    MAX_STAMP_AGE_S,
    FrameReader,
    _wall_offset_us,
    bus_gone,
)
from tireforce.daemon.scheduler import StepSchedule, monotonic_us, set_timer_slack
from tireforce.daemon.stats import Counters, Samples, format_stats
from tireforce.daemon.steplogs import StepLogs
from tireforce.diagnosis import nothing_estimated
from tireforce.estimator.outputs import EstimatorOutputs
from tireforce.logs.frames import FLAG_ERROR, FLAG_EXTENDED, LogFrame
from tireforce.params import BusParams, TireforceConfig
from tireforce.pipeline import Pipeline

log = logging.getLogger(__name__)

RECEIVE_BUFFER_BYTES = 2 * 1024 * 1024
"""The SocketCAN socket's receive buffer: the kernel charges about 1 KiB a frame, so about
0.5 s (50 steps) of a saturated 500 kbit/s bus, should the reader thread be held up."""
LONG_FEED = 512
"""A step feeding more frames than this (a burst after a stall) keeps the watchdog going
while it feeds (on a slow CPU thousands of frames can take longer than WatchdogSec)."""
SENT_KEPT = 16
"""Steps of sent estimate frames remembered to tell an echo of them from another sender's."""
FLUSH_INTERVAL_S = 0.1
"""--csv and --out-log are flushed to the operating system this often (and at the stop)."""
SWITCH_INTERVAL_S = 0.0005
"""The interpreter's thread switch interval while the daemon runs (default 5 ms): a busy
reader thread holds the step back by at most this long."""
THREADLESS_DRAIN = 1024
"""Frames a step reads at most from a bus without a reader thread (udp_multicast)."""
MAX_RAW_DRAIN = 1024
"""Frames the raw path reads at one deadline at most (a burst after a stall: the rest
stays in the kernel's buffer for the next steps, fed late, counted)."""
CAN_ERR_BUSOFF = 0x40
"""Bit of an error frame's class (its ID): the controller went bus-off."""
CAN_ERR_RESTARTED = 0x100
"""Bit of an error frame's class: the controller restarted after bus-off."""


FLOAT_FREE_LIST = 100
"""The floats CPython 3.11's free list keeps (``PyFloat_MAXFREELIST``)."""


def refill_float_free_list() -> None:
    """Fill CPython's float free list to the top: floats made and dropped at once.

    The raw loop makes and drops a few hundred floats a step; a float made while the free
    list is empty is an allocator call. The list holds what was dropped, so it tracks the
    most floats alive at once so far: a step with one more alive than ever before (the
    estimator's update on a step of a slightly different make-up) makes one call, a few
    times in 1,000 steps. Filled, it has room for about 50 more than a step needs (the
    SocketCAN tier, 2026-12-21); done at each statistics line, where the loop makes
    objects anyway."""
    reserve = [k + 0.5 for k in range(FLOAT_FREE_LIST)]
    del reserve


def _held_stamps(n: int) -> list[float]:
    """The stamps of the frames the raw loop holds for the next step, each slot its own
    float from the start: slots sharing one 0.0 would each keep one more float alive for
    good the first time a step holds that many frames (a late step, a burst), and such a
    float is an allocator call once CPython's float free list has run dry."""
    return [k + 0.5 for k in range(n)]


class Daemon:
    """See the module docstring. ``opener`` replaces the bus of ``options`` (tests);
    ``on_frame`` and ``on_step`` see every frame fed and every step's outputs. ``clock_us``
    and ``sleep_s`` replace the monotonic clock and the sleep of the schedule, the reader's
    stamps and the watchdog (the soak test runs an hour of bus time on a simulated clock);
    ``reader_thread=False`` leaves the bus to the step's own drain (a polled bus only)."""

    def __init__(self, config: TireforceConfig, profile: Profile, estimates_db: Any,
                 options: RunOptions, notifier: Notifier, *,
                 opener: Callable[[], can.BusABC] | None = None,
                 on_frame: Callable[[LogFrame], None] | None = None,
                 on_step: Callable[[EstimatorOutputs], None] | None = None,
                 clock_us: Callable[[], int] = monotonic_us,
                 sleep_s: Callable[[float], None] = time.sleep,
                 reader_thread: bool = True) -> None:
        options = dataclasses.replace(
            options, bus=with_fd(config, profile, estimates_db, options.bus),
            buses=tuple((name, with_fd(config, profile, estimates_db, p))
                        for name, p in options.buses))
        for _, params in options.buses:
            check_runnable(config, profile, estimates_db, params)
        self.dt_us = check_runnable(config, profile, estimates_db,
                                    dict(options.buses).get(options.estimates_bus, options.bus))
        self.clock_us = clock_us
        self.reader_thread = reader_thread
        self.config = config
        self.profile = profile
        self.options = options
        self.notifier = notifier
        self.pipeline = Pipeline(config, profile, estimates_db)
        decoder = self.pipeline.decoder
        decoder.channel = None  # a bus is one channel
        # The estimate frames' IDs are read too, apart from the inputs: another sender of
        # them on the bus is counted and flagged (the daemon's own, echoed, are not).
        own = sorted({int(m.frame_id) for m in estimates_db.messages
                      if not m.is_extended_frame})
        own_filters: list[Any] = [{"can_id": i, "can_mask": 0x7FF, "extended": False}
                                  for i in own]
        self.filters = receive_filters(decoder) + own_filters
        bus = options.bus
        self.raw = (opener is None and not options.buses and bus.interface == "socketcan"
                    and options.socketcan_io == "raw" and rawcan.LITTLE_ENDIAN
                    and set(dict(bus.options)) <= {"fd"})
        """The lean SocketCAN path: the raw socket read by the step loop itself
        (:meth:`_loop_raw`), no reader thread, no python-can."""
        if (bus.interface == "socketcan" and options.socketcan_io == "raw" and not self.raw
                and opener is None):
            log.info("socketcan through python-can (the raw path takes one bus, little-endian,"
                     " no bus options but fd)")
        self.raw_reader: RawReader | None = None
        if self.raw:
            fd = bool(dict(bus.options).get("fd", False))
            raw_filters = list(self.filters)

            def open_raw() -> rawcan.RawCan:
                return open_raw_can(bus.channel, filters=raw_filters, fd=fd,
                                    receive_buffer_bytes=RECEIVE_BUFFER_BYTES, where=WHERE)

            self.raw_reader = RawReader(open_raw, f"{bus.interface}:{bus.channel}",
                                        backoff_min_s=BACKOFF_MIN_S,
                                        backoff_max_s=BACKOFF_MAX_S)
        self.bus_names: list[str] = [name for name, _ in options.buses]
        """The profile's buses, one reader each (empty: one bus, :attr:`reader`)."""
        self.readers: list[FrameReader] = []
        if not options.buses:
            self.reader = FrameReader(opener or self._opener(options.bus, self.filters),
                                      queue_size=options.queue_size, clock_us=clock_us,
                                      name=f"{options.bus.interface}:{options.bus.channel}")
            self.readers.append(self.reader)
        else:
            # Several buses, one clock: each reader tags its frames with its bus's log
            # channel, which the decoder checks (profile.buses) and --in-log records.
            decoder.buses = dict(profile.buses)
            for name, params in options.buses:
                filters = receive_filters(decoder, name) + (
                    own_filters if name == options.estimates_bus else [])
                reader = FrameReader(self._opener(params, filters),
                                     queue_size=options.queue_size, clock_us=clock_us,
                                     name=f"{name} {params.interface}:{params.channel}",
                                     channel=profile.buses[name])
                self.readers.append(reader)
                if name == options.estimates_bus:
                    self.reader = reader
        self.reader.watch = frozenset(own)
        self._own_ids = frozenset(own)
        self.sleep_s = sleep_s
        self._raw_counts = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        """The raw loop's (steps, late, skipped, max lag [us], fed, sent, fed late)."""
        self._raw_bus_off = False
        self._sent: dict[int, deque[bytes]] = {i: deque(maxlen=SENT_KEPT) for i in own}
        """The data of the estimate frames sent in the last SENT_KEPT steps, by ID: a
        frame read back with one of them is this daemon's own (echoed)."""
        self._watched: list[LogFrame] = []
        self._last_other_warning_us = -(1 << 62)
        self.schedule = StepSchedule(self.dt_us, clock_us=clock_us, sleep_s=sleep_s)
        self.counters = Counters()
        self.on_frame = on_frame
        self.on_step = on_step
        self.stop_reason = ""
        self.nothing: list[str] = []
        """After :meth:`run`: empty when something was estimated, else what was not and
        its likely causes (:func:`tireforce.diagnosis.nothing_estimated`)."""
        self._stop = False
        steps_per_interval = int(options.stats_interval_s * 1e6 / self.dt_us) + 2
        self._lag = Samples(steps_per_interval)
        self._latency = Samples(steps_per_interval)
        self._frames = FixedFrames(self.pipeline.encoder.frames)
        """The estimate frames, made once: each carries its encoder buffer (filled in place
        every step); a frame over 8 bytes (the CAN FD estimates DBC) is sent as CAN FD
        with bit rate switch; on SocketCAN the kernel's struct is built once."""
        self._last_tx_warning_us = -(1 << 62)
        self._last_error_warning_us = -(1 << 62)

    # -- bus ----------------------------------------------------------------------------

    def _opener(self, p: BusParams, filters: list[Any]) -> Callable[[], can.BusABC]:
        def open_it() -> can.BusABC:
            bus = open_bus(p.interface, p.channel, bitrate=p.bitrate_bps,
                           receive_own_messages=False, filters=filters,
                           where=WHERE, **dict(p.options))
            size = set_receive_buffer(bus, RECEIVE_BUFFER_BYTES)
            if size is not None:
                log.info("receive buffer of %s: %d bytes", bus.channel_info, size)
            return bus

        return open_it

    def _buses_text(self) -> str:
        return ", ".join(r.name for r in self.readers)

    # -- control ------------------------------------------------------------------------

    def request_stop(self, reason: str = "stop requested") -> None:
        """End the loop after the current step (safe from a signal handler or a thread)."""
        if not self._stop:
            self.stop_reason = reason
        self._stop = True

    def run(self) -> Counters:
        """Open the outputs and the bus, step until a stop, close everything; the totals.

        :raises OSError: an output file cannot be opened.
        :raises BusError: the bus cannot be opened at start (later losses are reopened)."""
        opts = self.options
        logs = StepLogs(opts.csv_path, opts.out_log_path, self.profile.log_channel
                        or self.profile.buses.get(opts.estimates_bus, "can0"),
                        flush_every=max(1, round(FLUSH_INTERVAL_S * 1e6 / self.dt_us)),
                        in_log_path=opts.in_log_path)
        raw = self.raw_reader
        try:
            if raw is not None:
                raw.open()
            else:
                for reader in self.readers:
                    reader.open()
        except BaseException:
            if raw is not None:
                raw.close()
            for reader in self.readers:
                reader.close()
            logs.close()
            raise
        switch = sys.getswitchinterval()
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        gc.collect()
        gc.freeze()  # start-up's objects out of the collector's way
        started_us = self.clock_us()
        try:
            if raw is not None:
                self._loop_raw(logs, raw)
            else:
                for reader in self.readers:
                    # udp_multicast: drained at the deadline only (kernel stamps keep the
                    # times; no thread's wake-ups, no GIL hand-off at the deadline)
                    if self.reader_thread and not (reader.udp is not None and reader.polled):
                        reader.start()
                self._loop(logs, started_us)
        finally:
            self.notifier.stopping()
            if raw is not None:
                raw.close()
            for reader in self.readers:
                if raw is None:
                    reader.close()
            logs.close()
            gc.unfreeze()
            sys.setswitchinterval(switch)
            self._refresh(logs)
            log.info("stopped (%s): %s", self.stop_reason or "error",
                     self._totals(self.clock_us() - started_us))
            pipeline = self.pipeline
            self.nothing = nothing_estimated(pipeline.decoder, pipeline.steps,
                                             pipeline.valid_steps(), pipeline.health_patterns,
                                             what="the bus")
        return self.counters

    # -- the loop -----------------------------------------------------------------------

    def _loop(self, logs: StepLogs, started_us: int) -> None:
        pipeline = self.pipeline
        out = pipeline.outputs
        feed = pipeline.decoder.feed
        reader = self.reader
        decoder = pipeline.decoder
        states = [_BusState(r, name) for r, name in
                  zip(self.readers, self.bus_names or [""], strict=True)]
        by_channel = {st.reader.channel: st for st in states}
        several = len(states) > 1 or bool(self.bus_names)
        schedule = self.schedule
        counters = self.counters
        notifier = self.notifier
        on_frame = self.on_frame
        on_step = self.on_step
        lag_samples = self._lag
        latency_samples = self._latency
        stats_every_us = max(1, round(self.options.stats_interval_s * 1e6))
        pending: list[LogFrame] = []
        clock_us = self.clock_us
        t0_us = clock_us()
        schedule.start(t0_us)
        for st in states:
            st.reader.align(t0_us, self.dt_us)
        set_timer_slack()
        log.info("stepping every %g ms on CLOCK_MONOTONIC from t = %.6f s (wall clock %s, "
                 "%.6f s ahead of CLOCK_MONOTONIC); bus %s", self.dt_us / 1000, t0_us / 1e6,
                 time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                 (time.time_ns() - time.monotonic_ns()) / 1e9, self._buses_text())
        next_stats_us = t0_us + stats_every_us
        stats_from_us = t0_us
        before = counters.copy()
        bus_off = False
        first = True
        prev_t_s = -math.inf
        while True:
            deadline_us = schedule.wait()
            t_s = deadline_us / 1e6
            for st in states:
                r = st.reader
                if not r.threaded:  # the bus kept by the step itself
                    r.service(t_s)
                    r.collect(t_s, pending, THREADLESS_DRAIN)
                else:
                    r.collect(t_s, pending)
            if several and pending:
                pending.sort()  # one clock: the buses' frames in time order
            fault = False
            if pending:
                if pending[0][0] <= prev_t_s:  # some missed their step (read too late)
                    self._restamp_late(pending, prev_t_s)
                long_feed = len(pending) > LONG_FEED
                for frame in pending:
                    flags = frame[2]
                    if flags & FLAG_ERROR:
                        st = by_channel[frame[4]]
                        st.fault = True
                        st.bus_off = self._error_frame(frame[1], deadline_us, st.bus_off)
                        bus_off = bus_off or st.bus_off
                    elif bus_off:
                        st = by_channel[frame[4]]
                        if st.bus_off:
                            st.bus_off = False  # frames again: the controller is back
                            bus_off = any(b.bus_off for b in states)
                    feed(*frame)
                    if on_frame is not None:
                        on_frame(frame)
                    if long_feed:  # a burst after a stall: the loop is busy, not hung
                        notifier.watchdog_if_due(clock_us() / 1e6)
                newest_us = round(pending[-1][0] * 1e6)
                counters.frames_fed += len(pending)
                if logs.logs_inputs:
                    logs.inputs(pending)
                pending.clear()
            else:
                newest_us = -1
            for st in states:
                r = st.reader
                if r.lost != st.lost or r.dropped != st.dropped:
                    st.lost = r.lost
                    st.dropped = r.dropped
                    st.fault = True
                if st.bus_off or r.bus is None:
                    st.fault = True
                if st.fault:
                    st.fault = False
                    fault = True
                    if several:  # that bus's inputs only
                        decoder.invalidate_bus(st.name)
            if fault:
                counters.fault_steps += 1
            reader.take_watched(self._watched)
            other = bool(self._watched) and self._other_sender(deadline_us)
            frames = pipeline.step(t_s, True, fault and not several, other,
                                   fault and several)
            prev_t_s = t_s
            self._send(frames, deadline_us)
            self._remember_sent(frames)
            sent_us = clock_us()
            logs.write(out, frames)
            lag_samples.add(schedule.lag_us)
            if newest_us >= 0:
                latency_samples.add(sent_us - newest_us)
            if on_step is not None:
                on_step(out)
            if first:
                first = False
                notifier.ready(status=f"running: {self._buses_text()}, first step done")
                log.info("ready: the bus is open and the first step ran")
            notifier.watchdog_if_due(sent_us / 1e6)
            if deadline_us >= next_stats_us:
                self._refresh(logs)
                line = format_stats((deadline_us - stats_from_us) / 1e6, counters, before,
                                    lag_samples, latency_samples, out.mode, out.valid,
                                    out.input_health,
                                    bus_open=all(r.bus is not None for r in self.readers))
                log.info("stats %s", line)
                notifier.status(line)
                before = counters.copy()
                lag_samples.clear()
                latency_samples.clear()
                stats_from_us = deadline_us
                next_stats_us += stats_every_us * (
                    1 + max(0, (deadline_us - next_stats_us) // stats_every_us))
            if self._stop:
                break
        self._refresh(logs)
        if self._lag.n:
            log.info("stats %s", format_stats(
                (deadline_us - stats_from_us) / 1e6, counters, before, lag_samples,
                latency_samples, out.mode, out.valid, out.input_health,
                bus_open=all(r.bus is not None for r in self.readers)))

    # -- the raw SocketCAN loop ---------------------------------------------------------

    def _loop_raw(self, logs: StepLogs, rr: RawReader) -> None:
        """The step loop of the lean SocketCAN path: sleep to the deadline, read what the
        kernel holds in batches (each frame with its kernel stamp, into buffers made once),
        feed the frames stamped by the deadline straight from their buffers to the
        decoder's raw handlers (a later one is kept for the next step), step, send the
        estimate frames in one call. No thread, no object per frame or per step: the
        times, counts and lags are floats (an int over 255 is an object), every call takes
        arguments made once (measured: 0 allocator calls in 1,000 steps between statistics
        lines, the SocketCAN tier and tests/test_raw_loop_alloc.py).
        The same step semantics as :meth:`_loop`: late and skipped deadlines, frames fed
        late restamped 1 us after the step before, faults, the watchdog, the statistics;
        ``--in-log`` and ``on_frame`` get LogFrames (made only for them)."""
        pipeline = self.pipeline
        out = pipeline.outputs
        decoder = pipeline.decoder
        get_handler = decoder.raw_handlers.get
        counters = self.counters
        notifier = self.notifier
        on_frame = self.on_frame
        on_step = self.on_step
        lag_add = self._lag.add
        latency_add = self._latency.add
        monotonic = time.monotonic
        wall = time.time
        sleep = self.sleep_s
        stamp_of = rawcan.stamp_us
        drops_of = rawcan.drops
        step = pipeline.step
        fixed = self._frames
        raws = fixed.raw
        datas = fixed.data
        lengths = [len(d) for d in datas]
        nf = len(raws)
        send_timeout_ms = max(1, round(self.options.send_timeout_s * 1000))
        logs_inputs = logs.logs_inputs
        keep = logs_inputs or on_frame is not None
        in_frames: list[LogFrame] = []
        batch = rawcan.BATCH
        held = [bytearray(rawcan.CANFD_MTU) for _ in range(batch)]
        held_n = [0] * batch
        held_t = _held_stamps(batch)
        nheld = 0
        dt = float(self.dt_us)
        late_us = float(self.schedule.late_us)
        max_age_us = MAX_STAMP_AGE_S * 1e6
        clock_step_us = float(CLOCK_STEP_US)
        stats_every_us = float(max(1, round(self.options.stats_interval_s * 1e6)))
        steps = late = skipped = max_lag = fed = tx = fed_late = 0.0
        t0 = float(monotonic_us())
        offset = float(_wall_offset_us())
        set_timer_slack()
        log.info("stepping every %g ms on CLOCK_MONOTONIC from t = %.6f s (wall clock %s, "
                 "%.6f s ahead of CLOCK_MONOTONIC); bus %s (raw socket, no reader thread)",
                 dt / 1000, t0 / 1e6, time.strftime("%Y-%m-%dT%H:%M:%S%z"), offset / 1e6,
                 rr.name)
        next_stats = t0 + stats_every_us
        stats_from = t0
        before = counters.copy()
        seen_lost = rr.lost
        seen_dropped = rr.dropped
        first = True
        deadline = t0
        prev = -1e300
        last_stamp = -1e300
        tx_bus: rawcan.RawCan | None = None
        try:
            while True:
                now = monotonic() * 1e6
                while now < deadline:
                    sleep((deadline - now) / 1e6)
                    now = monotonic() * 1e6
                lag = now - deadline
                if lag >= dt:  # a whole step or more behind: skip to the next deadline
                    overdue = lag // dt + 1.0
                    skipped += overdue
                    deadline += overdue * dt
                    while now < deadline:
                        sleep((deadline - now) / 1e6)
                        now = monotonic() * 1e6
                    lag = now - deadline
                steps += 1.0
                if lag > late_us:
                    late += 1.0
                if lag > max_lag:
                    max_lag = lag
                t_s = deadline / 1e6
                moved = (wall() - monotonic()) * 1e6 - offset
                if moved > clock_step_us or moved < -clock_step_us:  # or preempted between
                    moved = _tight_offset_us(monotonic, wall) - offset
                    if moved > clock_step_us or moved < -clock_step_us:
                        log.warning("the wall clock was stepped by %.3f s", moved / 1e6)
                        offset = float(_wall_offset_us())
                fault = False
                newest = -1.0
                # the frames kept from the last step, then what the kernel holds
                j = 0
                while j < nheld and held_t[j] <= deadline:
                    t_us = held_t[j]
                    if t_us <= prev:  # read before but stamped by the step before
                        t_us = prev + 1.0
                        fed_late += 1.0
                    f = held[j]
                    ts = t_us / 1e6
                    handler = get_handler(f[0] + f[1] * 256.0 + f[2] * 65536.0
                                          + f[3] * 16777216.0)
                    if handler is not None:
                        handler(ts, f)
                        self._raw_bus_off = False
                    elif self._raw_other(f, held_n[j], ts, deadline):
                        fault = True
                    fed += 1.0
                    newest = t_us
                    if keep:
                        self._keep_raw(f, held_n[j], ts, in_frames, on_frame)
                    j += 1
                if j:
                    k = 0
                    while j < nheld:  # those still later than this deadline
                        held[k][:] = held[j]
                        held_n[k] = held_n[j]
                        held_t[k] = held_t[j]
                        k += 1
                        j += 1
                    nheld = k
                bus = rr.bus
                if bus is None and rr.retry(now / 1e6):
                    bus = rr.bus
                if bus is not None and nheld == 0:
                    if bus is not tx_bus:
                        bus.set_tx(raws)
                        tx_bus = bus
                    frames = bus.frames
                    controls = bus.controls
                    total = 0
                    try:
                        while total < MAX_RAW_DRAIN:
                            n = bus.receive()
                            if not n:
                                break
                            total += n
                            oldest = now - max_age_us
                            i = 0
                            while i < n:
                                f = frames[i]
                                t_us = stamp_of(controls[i]) - offset
                                if not oldest <= t_us <= now + clock_step_us:
                                    t_us = monotonic() * 1e6 // 1.0  # no believable stamp
                                    rr.restamped += 1.0
                                elif t_us < last_stamp:
                                    t_us = last_stamp
                                    rr.reordered += 1.0
                                else:
                                    last_stamp = t_us
                                if nheld or t_us > deadline:  # the next step's
                                    held[nheld][:] = f
                                    held_n[nheld] = bus.nbytes(i)
                                    held_t[nheld] = t_us
                                    nheld += 1
                                    i += 1
                                    continue
                                if t_us <= prev:
                                    t_us = prev + 1.0
                                    fed_late += 1.0
                                ts = t_us / 1e6
                                handler = get_handler(f[0] + f[1] * 256.0 + f[2] * 65536.0
                                                      + f[3] * 16777216.0)
                                if handler is not None:
                                    handler(ts, f)
                                    self._raw_bus_off = False
                                elif self._raw_other(f, bus.nbytes(i), ts, deadline):
                                    fault = True
                                fed += 1.0
                                newest = t_us
                                if keep:
                                    self._keep_raw(f, bus.nbytes(i), ts, in_frames, on_frame)
                                i += 1
                            rr.received += n
                            d = drops_of(controls[n - 1])
                            if d > rr.kernel_drops:  # the kernel's buffer overflowed
                                rr.dropped += d - max(rr.kernel_drops, 0.0)
                                rr.kernel_drops = d
                            if nheld or n < batch:
                                break
                            notifier.watchdog_if_due(monotonic())  # a burst: busy, not hung
                    except OSError as exc:
                        rr.lose(exc)
                if rr.lost != seen_lost or rr.dropped != seen_dropped:
                    seen_lost = rr.lost
                    seen_dropped = rr.dropped
                    fault = True
                if self._raw_bus_off or rr.bus is None:
                    fault = True
                if fault:
                    counters.fault_steps += 1
                if logs_inputs and in_frames:
                    logs.inputs(in_frames)
                in_frames.clear()
                other = bool(self._watched) and self._other_sender(round(deadline))
                frames_out = step(t_s, True, fault, other, False)
                prev = deadline
                bus = rr.bus
                if bus is not None:
                    if bus is not tx_bus:
                        bus.set_tx(raws)
                        tx_bus = bus
                    j = 0
                    while j < nf:  # the encoder's data into the structs made once
                        raws[j][8:8 + lengths[j]] = datas[j]
                        j += 1
                    try:
                        sent = bus.send(send_timeout_ms)
                    except OSError as exc:
                        sent = 0
                        self._tx_failed(exc, round(deadline))
                        if bus_gone(exc):
                            rr.lose(exc)
                    if sent < nf:
                        counters.tx_dropped += nf - sent
                        if sent >= 0 and rr.bus is not None:
                            self._tx_failed(can.CanOperationError("Transmit buffer full"),
                                            round(deadline))
                    tx += sent
                else:
                    counters.tx_dropped += nf
                sent_us = monotonic() * 1e6
                logs.write(out, frames_out)
                lag_add(lag)
                if newest >= 0.0:
                    latency_add(sent_us - newest)
                if on_step is not None:
                    on_step(out)
                if first:
                    first = False
                    notifier.ready(status=f"running: {rr.name}, first step done")
                    log.info("ready: the bus is open and the first step ran")
                notifier.watchdog_if_due(sent_us / 1e6)
                if deadline >= next_stats:
                    self._raw_counts = (steps, late, skipped, max_lag, fed, tx, fed_late)
                    self._refresh(logs)
                    line = format_stats((deadline - stats_from) / 1e6, counters, before,
                                        self._lag, self._latency, out.mode, out.valid,
                                        out.input_health, bus_open=rr.bus is not None)
                    log.info("stats %s", line)
                    notifier.status(line)
                    before = counters.copy()
                    self._lag.clear()
                    self._latency.clear()
                    stats_from = deadline
                    next_stats += stats_every_us * (
                        1.0 + max(0.0, (deadline - next_stats) // stats_every_us))
                    refill_float_free_list()
                if self._stop:
                    break
                deadline += dt
        finally:
            self._raw_counts = (steps, late, skipped, max_lag, fed, tx, fed_late)
        self._refresh(logs)
        if self._lag.n:
            log.info("stats %s", format_stats(
                (deadline - stats_from) / 1e6, counters, before, self._lag, self._latency,
                out.mode, out.valid, out.input_health, bus_open=rr.bus is not None))

    def _raw_other(self, f: bytearray, nbytes: int, t_s: float, now_us: float) -> bool:
        """A struct without a decoder handler (the rare path, objects made): an error
        frame (counted, fed; True: this step has a bus fault), an estimate ID (another
        sender's: kept for :meth:`_other_sender`, not fed), any other (fed: counted as
        not the profile's). Returns whether it is a bus fault."""
        aid, flags, data = rawcan.parse_frame(f, nbytes)
        if flags & FLAG_ERROR:
            self._raw_bus_off = self._error_frame(aid, round(now_us), self._raw_bus_off)
            self.pipeline.decoder.feed(t_s, aid, flags, data)
            return True
        if not flags & FLAG_EXTENDED and aid in self._own_ids:
            self._watched.append((t_s, aid, flags, data, ""))
            return False
        self.pipeline.decoder.feed(t_s, aid, flags, data)
        return False

    @staticmethod
    def _keep_raw(f: bytearray, nbytes: int, t_s: float, into: list[LogFrame],
                  on_frame: Callable[[LogFrame], None] | None) -> None:
        """The LogFrame of a fed struct, for --in-log and ``on_frame`` (objects: only
        with them)."""
        aid, flags, data = rawcan.parse_frame(f, nbytes)
        frame = (t_s, aid, flags, data, "")
        into.append(frame)
        if on_frame is not None:
            on_frame(frame)

    def _remember_sent(self, frames: list[tuple[int, bytearray]]) -> None:
        sent = self._sent
        for arbitration_id, buf in frames:
            kept = sent.get(arbitration_id)
            if kept is not None:
                kept.append(bytes(buf))

    def _other_sender(self, now_us: int) -> bool:
        """Whether any of the estimate-ID frames read since the last step was not this
        daemon's (counted, logged once per statistics interval); clears them."""
        counters = self.counters
        other = 0
        for frame in self._watched:
            if frame[3] in self._sent.get(frame[1], ()):
                counters.own_echoes += 1
            else:
                other += 1
        self._watched.clear()
        if not other:
            return False
        counters.other_sender += other
        if now_us - self._last_other_warning_us >= self.options.stats_interval_s * 1e6:
            self._last_other_warning_us = now_us
            log.warning("frames with the estimate frames' IDs that this daemon did not send "
                        "are on the bus (%d so far): another sender of them (another tireforce "
                        "run?); INPUT_HEALTH bit 11 set", counters.other_sender)
        return True

    def _restamp_late(self, pending: list[LogFrame], prev_t_s: float) -> None:
        """Frames stamped at or before the previous step that only reach this one (not read
        from the kernel in time): stamped 1 us after the previous step, as if received
        then, and counted. So each step's frames are those stamped after the step before
        it: ``--in-log`` replayed at the CSV's times (``replay --steps-from``) feeds every
        frame to the step that had it."""
        late_s = prev_t_s + 1e-6
        for i, frame in enumerate(pending):
            if frame[0] <= prev_t_s:
                pending[i] = (late_s, frame[1], frame[2], frame[3], frame[4])
                self.counters.fed_late += 1

    def _error_frame(self, error_class: int, now_us: int, bus_off: bool) -> bool:
        """Count an error frame; returns whether the controller is bus-off."""
        counters = self.counters
        counters.error_frames += 1
        if error_class & CAN_ERR_BUSOFF:
            counters.bus_off += 1
            bus_off = True
        elif error_class & CAN_ERR_RESTARTED:
            bus_off = False
        if now_us - self._last_error_warning_us >= self.options.stats_interval_s * 1e6:
            self._last_error_warning_us = now_us
            log.warning("error frame (class 0x%X%s); outputs flagged invalid (%d error frames "
                        "so far; further ones are counted in the statistics)", error_class,
                        ", bus-off" if bus_off else "", counters.error_frames)
        return bus_off

    def _send(self, frames: list[tuple[int, bytearray]], now_us: int) -> None:
        counters = self.counters
        reader = self.reader
        with reader.bus_lock:
            bus = reader.bus
            if bus is None:
                counters.tx_dropped += len(frames)
                return
            fixed = self._frames
            end = fixed.udp_end(bus) if len(frames) == len(fixed.data) else None
            if end is not None:  # udp_multicast: every frame in one sendmmsg
                try:
                    sent = fixed.send_udp_all(end)
                except can.CanError as exc:
                    counters.tx_dropped += len(frames)
                    self._tx_failed(exc, now_us)
                    if bus_gone(exc):
                        reader.report_fault(bus, exc)
                    return
                counters.tx_frames += sent
                if sent < len(frames):
                    counters.tx_dropped += len(frames) - sent
                    self._tx_failed(can.CanOperationError("Transmit buffer full"), now_us)
                return
            send = fixed.send
            timeout = self.options.send_timeout_s
            for i in range(len(frames)):
                try:
                    send(bus, i, timeout)
                except (can.CanError, OSError, ValueError) as exc:
                    counters.tx_dropped += len(frames) - i
                    counters.tx_frames += i
                    self._tx_failed(exc, now_us)
                    if bus_gone(exc):
                        reader.report_fault(bus, exc)
                    return
        counters.tx_frames += len(frames)

    def _tx_failed(self, exc: Exception, now_us: int) -> None:
        if now_us - self._last_tx_warning_us >= self.options.stats_interval_s * 1e6:
            self._last_tx_warning_us = now_us
            text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            log.warning("estimate frames not sent: %s (%d dropped so far; counted in the "
                        "statistics)", text, self.counters.tx_dropped)

    # -- numbers ------------------------------------------------------------------------

    def _refresh(self, logs: StepLogs) -> None:
        c = self.counters
        s = self.schedule.stats
        readers = self.readers
        rr = self.raw_reader
        if rr is not None:  # the raw loop counts in floats
            steps, late, skipped, max_lag, fed, tx, fed_late = self._raw_counts
            s.steps, s.late, s.skipped = int(steps), int(late), int(skipped)
            s.max_lag_us = int(max_lag)
            c.frames_fed, c.tx_frames, c.fed_late = int(fed), int(tx), int(fed_late)
            counted: list[Any] = [rr]
        else:
            counted = list(readers)
        c.steps = s.steps
        c.late_steps = s.late
        c.skipped_steps = s.skipped
        c.invalid_steps = self.pipeline.invalid_steps
        c.frames_received = int(sum(r.received for r in counted))
        c.queue_dropped = int(sum(r.dropped for r in counted))
        c.restamped = int(sum(r.restamped for r in counted))
        c.reordered = int(sum(r.reordered for r in counted))
        c.bus_lost = sum(r.lost for r in counted)
        c.bus_reopened = sum(r.reopened for r in counted)
        c.write_errors = logs.write_errors
        rejected = 0
        for dec in self.pipeline.decoder.messages.values():
            causes = sum(dec.counts.values())
            rejected += causes
            c.by_message[dec.name] = int(dec.used + dec.flagged) + causes
        c.frames_rejected = rejected

    def _totals(self, span_us: int) -> str:
        c = self.counters
        return (f"{span_us / 1e6:.1f} s, steps {c.steps} (late {c.late_steps}, skipped "
                f"{c.skipped_steps}, max lag {self.schedule.stats.max_lag_us / 1000:.2f} ms), "
                f"invalid {c.invalid_steps}, bus fault {c.fault_steps}; rx {c.frames_received}, "
                f"fed {c.frames_fed}, rejected {c.frames_rejected}, queue drops "
                f"{c.queue_dropped}, restamped {c.restamped}, reordered {c.reordered}; tx "
                f"{c.tx_frames}, tx dropped {c.tx_dropped}; error frames "
                f"{c.error_frames} (bus-off {c.bus_off}), bus lost {c.bus_lost}, reopened "
                f"{c.bus_reopened}; write errors {c.write_errors}; fed late {c.fed_late}; "
                f"other sender {c.other_sender}")


def _tight_offset_us(monotonic: Callable[[], float], wall: Callable[[], float]) -> float:
    """Wall clock minus monotonic clock [us], the wall clock read between two readings of
    the monotonic clock, the tightest of three tries, in floats (the raw loop's check: no
    int made; :func:`~tireforce.daemon.reader._wall_offset_us` is the exact one)."""
    best = 1e300
    offset = 0.0
    k = 0
    while k < 3:
        m1 = monotonic()
        w = wall()
        m2 = monotonic()
        if m2 - m1 < best:
            best = m2 - m1
            offset = (w - 0.5 * (m1 + m2)) * 1e6
        k += 1
    return offset


class _BusState:
    """One bus of the step loop: its reader and what the loop last saw of it."""

    __slots__ = ("bus_off", "dropped", "fault", "lost", "name", "reader")

    def __init__(self, reader: FrameReader, name: str) -> None:
        self.reader = reader
        self.name = name
        self.lost = reader.lost
        self.dropped = reader.dropped
        self.bus_off = False
        self.fault = False


class EarlyStop:
    """A stop signal that comes before the daemon exists (while the configuration loads,
    the locks are taken and the outputs are made): kept, and passed on to the daemon as
    soon as it is made (it then stops after its first step, its outputs complete)."""

    def __init__(self) -> None:
        self.stop_reason = ""

    def request_stop(self, reason: str = "stop requested") -> None:
        if not self.stop_reason:
            self.stop_reason = reason


class _Stoppable(Protocol):
    def request_stop(self, reason: str = ...) -> None: ...


def install_signal_handlers(daemon: _Stoppable) -> Callable[[], None]:
    """SIGTERM, SIGINT and SIGHUP (an ssh hang-up) stop ``daemon`` after its current step
    (main thread only);
    returns a function that puts the previous handlers back."""

    def handler(signum: int, frame: FrameType | None) -> None:
        daemon.request_stop(signal.Signals(signum).name)

    previous = {sig: signal.signal(sig, handler)
                for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)}

    def restore() -> None:
        for sig, old in previous.items():
            signal.signal(sig, old)

    return restore


def run_daemon(config: TireforceConfig, profile: Profile, estimates_db: Any,
               options: RunOptions, notifier: Notifier,
               early: EarlyStop | None = None) -> Daemon:
    """The daemon in the main thread with the signal handlers (the CLI's ``run``); returns
    it, run (its ``counters``, its ``nothing``); a stop already requested in ``early``
    stops it after its first step."""
    daemon = Daemon(config, profile, estimates_db, options, notifier)
    restore = install_signal_handlers(daemon)
    if early is not None and early.stop_reason:
        daemon.request_stop(early.stop_reason)
    try:
        daemon.run()
        return daemon
    finally:
        restore()
        notifier.close()
