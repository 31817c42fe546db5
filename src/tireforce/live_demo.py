"""The default demo: a simulated drive streamed over python-can's ``virtual`` bus.

A :class:`~tireforce.bus_player.FramePlayer` thread sends the scenario's frames onto a
virtual channel at ``speedup`` x real time, each message carrying its frame's time; this
side reads the channel (:func:`~tireforce.bus.recv_frames`) and drives the replay's loop
(:func:`~tireforce.replay.replay_log`: the same :class:`~tireforce.pipeline.Pipeline` and
:class:`~tireforce.pipeline.StepClock`) with those sim timestamps, so the estimates are
identical to a replay of the same frames, however the threads are scheduled. Only where the
frames come from differs.

Pure apart from the bus: it returns rows (handed to ``on_row`` as they come, every
``row_interval_s`` of sim time), counts and metrics; the CLI prints them
(:func:`table_header`, :func:`format_row`, :func:`summary_lines`) and writes the plot
(:func:`write_plot`).
"""

from __future__ import annotations

import logging
import math
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tireforce.bus import open_bus, receive_filters, recv_frames
from tireforce.bus_player import FramePlayer
from tireforce.can.input_frames import EXTENDED_KEY, InputDecoder
from tireforce.can.profile import Profile
from tireforce.demo import FORCES, DemoRow, output_value
from tireforce.estimator.outputs import MODE_NAMES, EstimatorOutputs
from tireforce.logs.frames import FLAG_EXTENDED, LogFrame
from tireforce.params import TireforceConfig
from tireforce.replay import ReplayResult, load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import SimResult, simulate
from tireforce.validation.metrics import ForceMetrics, compare

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

DEFAULT_SCENARIO = "lane_change"
"""The scenario `tireforce demo` streams by default (a name of ``tireforce.sim.SCENARIOS``)."""
DEFAULT_SPEEDUP = 10.0
ROW_INTERVAL_S = 0.5
"""Sim time between two rows of the live table."""
TABLE_FORCES = ("fx_fl", "fx_fr", "fy_front", "fy_rear", "fz_fl")
"""The force columns of the live table (the summary has every force)."""
VIRTUAL_INTERFACE = "virtual"
RECV_TIMEOUT_S = 0.05
"""The reader's ``recv`` timeout: how often it looks whether the player has finished."""
QUIET_READS = 40
"""Should frames be lost, the reader stops after this many reads in a row that timed out
(RECV_TIMEOUT_S each) once the player has finished; it stops at once when every frame that
passes its filters has come. Reads, not wall time: a reader held up by its own output (a
paused pager) does not give up on frames that are queued."""

_SYMBOLS = {column: symbol for column, symbol, _ in FORCES}
_BITS = {column: bit for column, _, bit in FORCES}


class StepRecorder:
    """Collects every step's time, mode, ``valid``, ``input_health`` and forces (an
    ``on_step`` callback of :func:`~tireforce.replay.replay_log`)."""

    def __init__(self) -> None:
        self.t_s: list[float] = []
        self.mode: list[int] = []
        self.valid: list[int] = []
        self.input_health: list[int] = []
        self.forces: dict[str, list[float]] = {column: [] for column, _, _ in FORCES}

    def on_step(self, out: EstimatorOutputs) -> None:
        self.t_s.append(out.t_s)
        self.mode.append(out.mode)
        self.valid.append(out.valid)
        self.input_health.append(out.input_health)
        for column, values in self.forces.items():
            values.append(output_value(out, column))

    def estimates(self) -> dict[str, FloatArray]:
        return {c: np.asarray(v, dtype=np.float64) for c, v in self.forces.items()}

    def valid_array(self) -> IntArray:
        return np.asarray(self.valid, dtype=np.int64)

    def t_array(self) -> FloatArray:
        return np.asarray(self.t_s, dtype=np.float64)


class _RowMaker:
    """Makes a :class:`DemoRow` at the first step, at the first step at or after each
    multiple of the interval and (``finish``) at the last step, with the truth interpolated
    at the step's time."""

    def __init__(self, sim: SimResult, interval_s: float,
                 on_row: Callable[[DemoRow], None] | None) -> None:
        self.truth_t_s = sim.truth_t_s
        self.truth = sim.truth
        self.interval_s = interval_s
        self.on_row = on_row
        self.next_t = math.nan
        self.rows: list[DemoRow] = []
        self.last: EstimatorOutputs | None = None
        self.last_t_s = math.nan

    def on_step(self, out: EstimatorOutputs) -> None:
        t = out.t_s
        self.last = out
        self.last_t_s = t
        first = self.next_t != self.next_t
        if not first and t < self.next_t - 1e-9:
            return
        self.next_t = (math.floor(t / self.interval_s + 1e-9) + 1) * self.interval_s
        if first and self.next_t - t < 0.5 * self.interval_s:
            self.next_t += self.interval_s  # no second row just after the first
        self._row(out)

    def finish(self) -> None:
        """A row of the last step, if it has none (the outputs still hold that step)."""
        if self.last is not None and (not self.rows or self.rows[-1].t_s != self.last_t_s):
            self._row(self.last)

    def _row(self, out: EstimatorOutputs) -> None:
        t = out.t_s
        row = DemoRow(
            t_s=t, mode=MODE_NAMES[out.mode], valid=out.valid,
            estimate={c: output_value(out, c) for c, _, _ in FORCES},
            truth={c: float(np.interp(t, self.truth_t_s, self.truth[c]))
                   for c, _, _ in FORCES if c in self.truth})
        self.rows.append(row)
        if self.on_row is not None:
            self.on_row(row)


@dataclass
class LiveDemoResult:
    scenario: str
    description: str
    channel: str
    """The virtual bus channel the frames went over."""
    speedup: float
    frames_sent: int
    """Frames the player sent (every frame of the scenario unless stopped)."""
    frames_for_profile: int
    """Of those, the frames of IDs the profile decodes (the receive filters pass these)."""
    frames_received: int
    """Frames read from the bus and fed to the pipeline."""
    wall_s: float
    replay: ReplayResult
    """The replay loop's counts: steps, valid steps, frames per message and cause, clock."""
    rows: list[DemoRow]
    t_s: FloatArray
    estimates: dict[str, FloatArray]
    valid: IntArray
    truth_t_s: FloatArray
    truth: dict[str, FloatArray]
    metrics: dict[str, ForceMetrics] = field(default_factory=dict)

    @property
    def frames_lost(self) -> int:
        return self.frames_for_profile - self.frames_received


def _passes(decoder: InputDecoder, frame: LogFrame) -> bool:
    key = frame[1] | (EXTENDED_KEY if frame[2] & FLAG_EXTENDED else 0)
    return key in decoder.messages


class _EndOfPlay:
    """The reader's stop condition (asked before every read): the player has finished and
    every frame it sent that passes the receive filters has been read, or QUIET_READS reads
    in a row since have come back empty (frames lost: counted and reported). Counting is
    exact however the threads run; one empty read is not (see
    :func:`~tireforce.bus.recv_frames`)."""

    def __init__(self, player: FramePlayer, passing: list[bool]) -> None:
        self.player = player
        self.passing_before = [0]
        """passing_before[i]: frames among the first i that pass the filters."""
        for p in passing:
            self.passing_before.append(self.passing_before[-1] + p)
        self.received = 0
        self._received_at_last_ask = 0
        self.empty_reads = 0

    def expected(self) -> int:
        return self.passing_before[self.player.sent]

    def count(self, frames: Iterator[LogFrame]) -> Iterator[LogFrame]:
        for frame in frames:
            self.received += 1
            yield frame

    def __call__(self) -> bool:
        empty = self.received == self._received_at_last_ask  # the read since the last ask
        self._received_at_last_ask = self.received
        if not self.player.finished.is_set():
            return False
        if self.received >= self.expected():
            return True
        self.empty_reads = self.empty_reads + 1 if empty else 0
        return self.empty_reads >= QUIET_READS


def stream_sim(config: TireforceConfig, profile: Profile, estimates_db: Any, sim: SimResult,
               *, speedup: float = DEFAULT_SPEEDUP, row_interval_s: float = ROW_INTERVAL_S,
               on_row: Callable[[DemoRow], None] | None = None,
               on_step: Callable[[EstimatorOutputs], None] | None = None,
               channel: str | None = None) -> LiveDemoResult:
    """Stream ``sim.frames`` over a fresh ``virtual`` bus channel (``channel``, default a
    unique name) through the pipeline; rows to ``on_row``, every step's outputs to
    ``on_step``. The player thread is stopped and joined and both buses are shut down on
    every way out (KeyboardInterrupt included, which propagates)."""
    if not row_interval_s > 0:
        raise ValueError(f"row_interval_s must be > 0, not {row_interval_s}")
    channel = channel or f"tireforce-demo-{uuid.uuid4().hex[:12]}"
    recorder = StepRecorder()
    rows = _RowMaker(sim, row_interval_s, on_row)

    def each_step(out: EstimatorOutputs) -> None:
        recorder.on_step(out)
        rows.on_step(out)
        if on_step is not None:
            on_step(out)

    decoder = InputDecoder(profile, config.vehicle)  # as the pipeline's: for the filters
    where = "tireforce demo"
    started = time.perf_counter()
    # The reader is on the channel before the first frame is sent: nothing is missed.
    with open_bus(VIRTUAL_INTERFACE, channel, filters=receive_filters(decoder),
                  where=where) as rx_bus, \
            open_bus(VIRTUAL_INTERFACE, channel, preserve_timestamps=True,
                     where=where) as tx_bus:
        player = FramePlayer(tx_bus, sim.frames, speedup)
        end = _EndOfPlay(player, [_passes(decoder, f) for f in sim.frames])
        player.start()
        try:
            replay = replay_log(
                config, profile, estimates_db, Path(f"{VIRTUAL_INTERFACE}:{channel}"),
                frames=end.count(recv_frames(rx_bus, RECV_TIMEOUT_S, end)),
                on_step=each_step, channel=None)  # a bus is one channel
        finally:
            player.stop()
            player.join()
    rows.finish()
    wall_s = time.perf_counter() - started
    if player.error is not None:
        raise player.error
    for_profile = end.expected()
    result = LiveDemoResult(
        scenario=sim.scenario, description=sim.description, channel=channel, speedup=speedup,
        frames_sent=player.sent, frames_for_profile=for_profile,
        frames_received=replay.frames, wall_s=wall_s, replay=replay, rows=rows.rows,
        t_s=recorder.t_array(), estimates=recorder.estimates(), valid=recorder.valid_array(),
        truth_t_s=sim.truth_t_s, truth=sim.truth)
    if result.frames_lost:
        log.warning("%d of %d frames sent were not received", result.frames_lost, for_profile)
    if result.t_s.size:
        result.metrics = compare(result.t_s, result.estimates, result.valid, sim.truth_t_s,
                                 sim.truth)
    return result


def run_live_demo(config: TireforceConfig, scenario: str = DEFAULT_SCENARIO, *,
                  speedup: float = DEFAULT_SPEEDUP, seed: int = 0,
                  row_interval_s: float = ROW_INTERVAL_S,
                  on_row: Callable[[DemoRow], None] | None = None) -> LiveDemoResult:
    """Simulate ``scenario`` for ``config``'s vehicle and stream it (:func:`stream_sim`)."""
    profile = load_replay_profile(config)
    estimates_db = load_estimates_db(config)
    sim = simulate(scenario, config, seed)
    log.info("streaming %s: %d frames over %s at %gx", scenario, len(sim.frames),
             VIRTUAL_INTERFACE, speedup)
    return stream_sim(config, profile, estimates_db, sim, speedup=speedup,
                      row_interval_s=row_interval_s, on_row=on_row)


def write_plot(result: LiveDemoResult, path: Path) -> Path:
    """The estimates against the truth as a PNG at ``path`` (its directory is made);
    raises :class:`~tireforce.validation.plots.PlotsUnavailableError` without matplotlib."""
    from tireforce.validation.plots import plot_forces  # noqa: PLC0415 -- the optional extra

    path.parent.mkdir(parents=True, exist_ok=True)
    return plot_forces(path, result.t_s, result.estimates, result.valid, result.truth_t_s,
                       result.truth, f"tireforce demo: {result.scenario} over the "
                       f"{VIRTUAL_INTERFACE} bus at {result.speedup:g}x")


# --------------------------------------------------------------------------------------
# Text (the CLI prints these)
# --------------------------------------------------------------------------------------

_CELL = 14


def table_header() -> str:
    return f"{'t [s]':>6} {'mode':<11}" + "".join(f"{_SYMBOLS[c]:>{_CELL}}"
                                                  for c in TABLE_FORCES)


def _newtons(value: float) -> str:
    """To 1 N, without a '-0' for a small negative value."""
    text = f"{value:.0f}"
    return "0" if text == "-0" else text


def format_row(row: DemoRow) -> str:
    """``t mode estimate/truth ...``; ``*`` marks an output flagged invalid."""
    cells = []
    for c in TABLE_FORCES:
        flag = " " if row.valid & _BITS[c] else "*"
        truth = row.truth.get(c, math.nan)
        cells.append(f"{_newtons(row.estimate[c]):>6}/{_newtons(truth):<6}{flag}")
    return f"{row.t_s:>6.2f} {row.mode:<11}" + "".join(f"{x:>{_CELL}}" for x in cells)


def summary_lines(result: LiveDemoResult) -> list[str]:
    """Frames sent and received, steps, and the accuracy of every force."""
    r = result.replay
    lines = [
        f"frames: {result.frames_sent} sent, {result.frames_for_profile} of the profile's IDs, "
        f"{result.frames_received} received, {result.frames_lost} lost; "
        f"{r.clock.out_of_order} out of order, {r.clock.time_jumps} time jumps",
        f"steps: {r.steps}, every output valid in {r.steps - r.invalid_steps}; "
        f"{result.wall_s:.2f} s wall time for {r.log_span_s:.2f} s of drive",
        "",
        "accuracy over the steps where each output is valid:",
        f"{'force':<6}{'valid':>8}{'RMSE [N]':>12}{'NRMSE':>9}{'max error [N]':>15}"
        f"{'lag [s]':>9}",
    ]
    for column, metrics in result.metrics.items():
        lines.append(f"{_SYMBOLS[column]:<6}{metrics.valid_share:>8.0%}{metrics.rmse_n:>12.1f}"
                     f"{metrics.nrmse:>9.2%}{metrics.max_error_n:>15.1f}{metrics.lag_s:>9.3f}")
    return lines
