"""Replay of recorded logs through the pipeline, as fast as possible or in real time.

The log's timestamps drive the fixed step (:class:`~tireforce.pipeline.StepClock`), so two
runs give identical output. Outputs: a CSV with one row per step (:data:`CSV_COLUMNS`, a
contract) and a candump ``-L`` log of the estimate frames (python-can's writer).
"""

from __future__ import annotations

import logging
import math
import operator
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import can
import cantools
from tqdm import tqdm

from tireforce.can.profile import Profile, load_profile
from tireforce.config import ConfigError, ConfigProblem
from tireforce.estimator.outputs import EstimatorOutputs
from tireforce.logs.frames import BadLine, LogFrame
from tireforce.logs.readers import iter_log
from tireforce.params import TireforceConfig
from tireforce.pipeline import ClockStats, Pipeline, StepClock

log = logging.getLogger(__name__)

CSV_COLUMNS = (
    "t", "fx_fl", "fx_fr", "fy_front", "fy_rear", "fx_rear", "fz_fl", "fz_fr", "fz_rl",
    "fz_rr", "fy_fl", "fy_fr", "mode", "valid", "input_health", "std_fx_fl", "std_fx_fr",
    "std_fy_front", "std_fy_rear", "std_fx_rear",
)
"""The replay CSV's columns: t [s] (the log's clock), forces and their standard deviations
in N (ISO 8855, front wheel forces in the wheel frame), mode (0 straight, 1 combined,
2 to combined, 3 to straight), valid and input_health bit fields (see the README)."""

_ROW_ATTRS = ("t_s", *(f"{c}_n" for c in CSV_COLUMNS[1:12]), "mode", "valid", "input_health",
              *(f"{c}_n" for c in CSV_COLUMNS[15:]))
_ROW_VALUES = operator.attrgetter(*_ROW_ATTRS)
_ROW_FORMAT = "%.6f," + "%.3f," * 11 + "%d,%d,%d," + ",".join(["%.3f"] * 5) + "\n"
CSV_HEADER = ",".join(CSV_COLUMNS) + "\n"


def csv_line(out: EstimatorOutputs) -> str:
    """One CSV line of the outputs (time to 1 us, forces to 1 mN)."""
    line: str = _ROW_FORMAT % _ROW_VALUES(out)
    return line


@dataclass
class ReplayResult:
    path: Path
    frames: int = 0
    bad_lines: int = 0
    steps: int = 0
    invalid_steps: int = 0
    saturated_steps: int = 0
    encoded: bool = False
    """Estimate frames were encoded (for --out-log): saturated_steps is meaningful."""
    seconds: float = 0.0
    log_span_s: float = 0.0
    by_message: dict[str, dict[str, int]] = field(default_factory=dict)
    clock: ClockStats = field(default_factory=ClockStats)
    error: str | None = None

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def load_estimates_db(config: TireforceConfig) -> Any:
    if config.estimates_dbc_path is None:
        raise ConfigError([ConfigProblem(str(config.path), "estimates_dbc", "missing",
                                         "required to send or write estimate frames")])
    return cantools.database.load_file(str(config.estimates_dbc_path), strict=True)


def load_replay_profile(config: TireforceConfig) -> Profile:
    if config.profile_path is None:
        raise ConfigError([ConfigProblem(str(config.path), "profile", "missing",
                                         "required to decode frames")])
    return load_profile(config.profile_path, config.vehicle)


class _OutLog:
    """The estimate frames as a candump -L log, through python-can's writer."""

    def __init__(self, path: Path, channel: str) -> None:
        self.writer = can.CanutilsLogWriter(str(path), channel=channel)
        self.channel = channel

    def write(self, t_s: float, frames: list[tuple[int, bytearray]]) -> None:
        for arbitration_id, buf in frames:
            self.writer.on_message_received(can.Message(
                timestamp=t_s, arbitration_id=arbitration_id, data=bytes(buf),
                is_extended_id=arbitration_id > 0x7FF, channel=self.channel))

    def close(self) -> None:
        self.writer.stop()


def replay_log(config: TireforceConfig, profile: Profile, estimates_db: Any, path: Path,
               csv_file: TextIO | None = None, out_log: Path | None = None,
               realtime: bool = False, progress: bool = False,
               frames: Iterator[LogFrame] | None = None,
               on_step: Callable[[EstimatorOutputs], None] | None = None) -> ReplayResult:
    """Replay one log with a fresh estimator; returns counts and timing."""
    result = ReplayResult(path=path)
    pipeline = Pipeline(config, profile, estimates_db)
    write_csv = csv_file.write if csv_file is not None else None
    if write_csv is not None:
        write_csv(CSV_HEADER)
    outlog = _OutLog(out_log, profile.log_channel or "can0") if out_log is not None else None
    out = pipeline.outputs

    encode = outlog is not None  # frames only when they go somewhere
    result.encoded = encode

    def run_step(t_s: float) -> None:
        frames_out = pipeline.step(t_s, encode)
        if encode and pipeline.encoder.saturated:
            result.saturated_steps += 1
        if write_csv is not None:
            write_csv(csv_line(out))
        if outlog is not None:
            outlog.write(t_s, frames_out)
        if on_step is not None:
            on_step(out)

    clock = StepClock(config.tuning.sample_time_s, run_step)

    def on_bad_line(bad: BadLine) -> None:
        result.bad_lines += 1
        if result.bad_lines <= 20:
            log.warning("%s:%d: %s: %r", bad.path, bad.line_no, bad.reason, bad.text)
        elif result.bad_lines == 21:
            log.warning("%s: more bad lines; counting them without a report", bad.path)

    decoder = pipeline.decoder  # IDs the profile does not use are dropped unread, counted
    unread: dict[int, int] = {}
    source = frames if frames is not None else iter_log(path, on_bad_line,
                                                        keep=frozenset(decoder.handlers),
                                                        dropped=unread)
    bar = _progress(path) if progress else None
    pace = _Pacer() if realtime else None
    started = time.perf_counter()
    last_t = -math.inf
    feed = pipeline.decoder.feed
    advance = clock.advance
    out_of_order = 0
    n = 0
    try:
        for t_s, arbitration_id, flags, data, channel in source:
            if pace is not None:
                pace.wait(t_s)
            if t_s > clock.next_t:
                if t_s >= last_t:
                    advance(t_s)
                    last_t = t_s
                else:
                    out_of_order += 1
            elif t_s >= last_t:
                last_t = t_s
            else:
                out_of_order += 1
            feed(t_s, arbitration_id, flags, data, channel)
            n += 1
            if bar is not None and not n & 0x3FFF:
                bar(n)
        clock.finish(last_t)
    finally:
        for can_id, count in unread.items():
            decoder.unknown[can_id] = decoder.unknown.get(can_id, 0) + count
        result.frames = n + sum(unread.values())
        result.seconds = time.perf_counter() - started
        if outlog is not None:
            outlog.close()
        if bar is not None:
            bar(n, done=True)
    clock.stats.out_of_order = out_of_order
    result.steps = pipeline.steps
    result.invalid_steps = pipeline.invalid_steps
    result.by_message = pipeline.decoder.summary()
    result.clock = clock.stats
    if clock.t0 == clock.t0:
        result.log_span_s = last_t - clock.t0
    return result


class _Pacer:
    """Sleeps so that frames are handed on at the pace of their timestamps."""

    def __init__(self) -> None:
        self.wall0 = 0.0
        self.t0: float | None = None

    def wait(self, t_s: float) -> None:
        if self.t0 is None:
            self.t0 = t_s
            self.wall0 = time.monotonic()
            return
        delay = self.wall0 + (t_s - self.t0) - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)


def _progress(path: Path) -> Callable[..., None] | None:
    """A tqdm bar on a terminal, none otherwise."""
    if not sys.stderr.isatty():
        return None
    bar = tqdm(desc=path.name, unit=" frames", unit_scale=True, file=sys.stderr, leave=False)
    state = {"n": 0}

    def update(n: int, done: bool = False) -> None:
        bar.update(n - state["n"])
        state["n"] = n
        if done:
            bar.close()

    return update


def format_summary(r: ReplayResult) -> list[str]:
    """The end-of-replay summary, one line each."""
    lines = [f"{r.path}: {r.frames} frames in {r.seconds:.3f} s ({r.frames_per_s:,.0f} frames/s"
             + (f", {r.log_span_s / r.seconds:,.0f}x real time" if r.seconds > 0 else "") + ")",
             f"  steps {r.steps}, not all outputs valid in {r.invalid_steps}, "
             + (f"saturated in {r.saturated_steps}" if r.encoded else "no frames encoded")
             + f"; bad log lines {r.bad_lines}; frames out of "
             f"order {r.clock.out_of_order}; time jumps {r.clock.time_jumps} "
             f"({r.clock.skipped_steps} steps skipped)"]
    for name, counts in r.by_message.items():
        if name == "(not in the profile)":
            total = sum(counts.values())
            lines.append(f"  IDs not in the profile: {total} frames of {len(counts)} IDs "
                         "dropped unread:")
            items = [f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1])]
            for i in range(0, len(items), 8):
                lines.append("    " + ", ".join(items[i:i + 8]))
        else:
            lines.append(f"  {name}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    return lines
