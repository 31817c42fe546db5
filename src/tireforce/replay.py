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

from tqdm import tqdm

from tireforce.can.estimate_frames import load_estimates_database
from tireforce.can.profile import Profile, load_profile
from tireforce.config import ConfigError, ConfigProblem
from tireforce.diagnosis import nothing_estimated
from tireforce.estimator.outputs import HEALTH_BUS_FAULT, EstimatorOutputs
from tireforce.limits import STEPS_MAX_BYTES, InputTooLargeError, read_limited
from tireforce.logs.frames import BadLine, LogError, LogFrame
from tireforce.logs.readers import filter_ids, iter_log
from tireforce.logs.source import ReadInterruptedError
from tireforce.params import TireforceConfig
from tireforce.pipeline import MAX_FRAME_GAP_S, ClockStats, GivenSteps, Pipeline, StepClock

log = logging.getLogger(__name__)

CSV_COLUMN_DOCS: tuple[tuple[str, str], ...] = (
    ("t", "step time [s], the log's clock (tireforce run: CLOCK_MONOTONIC)"),
    ("fx_fl", "Fx1 [N], front left longitudinal force in the wheel frame (eq. 4)"),
    ("fx_fr", "Fx2 [N], front right (eq. 4)"),
    ("fy_front", "FyF [N], front axle lateral force"),
    ("fy_rear", "FyR [N], rear axle lateral force"),
    ("fx_rear", "FxR [N], rear axle longitudinal force"),
    ("fz_fl", "Fz1 [N], front left vertical force (eq. 1-3)"),
    ("fz_fr", "Fz2 [N], front right"),
    ("fz_rl", "Fz3 [N], rear left"),
    ("fz_rr", "Fz4 [N], rear right"),
    ("fy_fl", "Fy1 [N], front left lateral force, approximate (eq. 8)"),
    ("fy_fr", "Fy2 [N], front right, approximate (eq. 8)"),
    ("mode", "0 straight, 1 combined, 2 to combined, 3 to straight"),
    ("valid", "the validity bits (VALID_*, FLAG_*)"),
    ("input_health", "the input health bits (HEALTH_*, set = bad)"),
    ("std_fx_fl", "standard deviation of Fx1 [N]"),
    ("std_fx_fr", "standard deviation of Fx2 [N]"),
    ("std_fy_front", "standard deviation of FyF [N]"),
    ("std_fy_rear", "standard deviation of FyR [N]"),
    ("std_fx_rear", "standard deviation of FxR [N]"),
    ("mass", "the mass the estimator used [kg]"),
    ("std_mass", "its standard deviation [kg] (0: the configured mass)"),
    ("lf", "lf used [m] (the configured one, or from the load's position)"),
    ("std_lf", "its standard deviation [m] (0: not estimated)"),
    ("re_front", "rolling radius used, front axle [m]"),
    ("re_rear", "rolling radius used, rear axle [m]"),
    ("std_re_front", "its standard deviation [m] (0: configured)"),
    ("std_re_rear", "its standard deviation [m] (0: configured)"),
    ("adapt", "the adaptation bits (ADAPT_*, TF_STATUS.ADAPT)"),
    ("fx_rl", "Fx3 [N] (eq. 4 on a driven rear axle; 0 on a front-wheel-drive car, never "
              "valid there)"),
    ("fx_rr", "Fx4 [N] (as Fx3)"),
    ("fx_front", "FxF = Fx1 + Fx2 [N]"),
    ("std_fx_rl", "standard deviation of Fx3 [N]"),
    ("std_fx_rr", "standard deviation of Fx4 [N]"),
    ("std_fx_front", "standard deviation of FxF [N]"),
)
"""The replay CSV's columns in order, each with its meaning: the one source of
:data:`CSV_COLUMNS` and of docs/reference/csv.md (``tireforce reference csv``). Forces in N,
ISO 8855 axes, front wheel forces in the wheel frame; the bit fields are
docs/reference/bits.md."""
CSV_COLUMNS = tuple(name for name, _ in CSV_COLUMN_DOCS)
"""The replay CSV's columns (:data:`CSV_COLUMN_DOCS` without the meanings)."""

_ROW_ATTRS = ("t_s", *(f"{c}_n" for c in CSV_COLUMNS[1:12]), "mode", "valid", "input_health",
              *(f"{c}_n" for c in CSV_COLUMNS[15:20]), "mass_kg", "std_mass_kg",
              "cog_to_front_axle_m", "std_cog_to_front_axle_m", "rolling_radius_front_m",
              "rolling_radius_rear_m", "std_rolling_radius_front_m", "std_rolling_radius_rear_m",
              "adapt", *(f"{c}_n" for c in CSV_COLUMNS[29:35]))
_ROW_VALUES = operator.attrgetter(*_ROW_ATTRS)
row_values: Callable[[EstimatorOutputs], tuple[float, ...]] = _ROW_VALUES
"""The values of one step in :data:`CSV_COLUMNS` order (the CSV's numbers before they are
formatted; ``tireforce batch`` stores them in Parquet)."""
_ROW_FORMAT = ("%.6f," + "%.3f," * 11 + "%d,%d,%d," + "%.3f," * 5 + "%.2f,%.2f,"
               + "%.5f," * 2 + "%.6f," * 4 + "%d," + "%.3f," * 5 + "%.3f\n")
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
    valid_steps: dict[str, int] = field(default_factory=dict)
    """Steps on which each output group was valid, by group (pipeline.VALID_GROUPS)."""
    saturated_steps: int = 0
    encoded: bool = False
    """Estimate frames were encoded (for --out-log): saturated_steps is meaningful."""
    seconds: float = 0.0
    log_span_s: float = 0.0
    by_message: dict[str, dict[str, int]] = field(default_factory=dict)
    clock: ClockStats = field(default_factory=ClockStats)
    error: str | None = None
    opened: bool = False
    """The outputs were opened (not when a signal came before the log could be read)."""
    write_errors: int = 0
    """Outputs that could not be written to the end (each logged with its option and file,
    and cut back to its last whole step)."""
    nothing: list[str] = field(default_factory=list)
    """Empty when something was estimated; else what was not and its likely causes
    (:func:`tireforce.diagnosis.nothing_estimated`), one line each."""
    stopped_by: int = 0
    """The signal (SIGTERM, SIGINT) that stopped the replay before its end (:data:`STOP`),
    0 if it ran to the end."""

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


@dataclass
class StopRequest:
    """Set by a signal handler (the CLI's, for SIGTERM, SIGINT and SIGHUP): a running replay ends
    before its next step, its outputs complete up to the step before (whole lines, flushed
    and closed), :attr:`ReplayResult.stopped_by` says why."""

    signum: int = 0


STOP = StopRequest()

FLUSH_STEPS = 10
"""Steps between two flushes of ``--csv`` and ``--out-log`` (each a whole number of steps,
fewer bytes than the files' buffers: nothing reaches the file between two flushes)."""


class OutputError(OSError):
    """An output that cannot be opened or written; ``str()`` names the option and the file."""

    def __str__(self) -> str:
        return str(self.args[0])


class _StoppedError(Exception):
    """Raised in the step callback when :data:`STOP` is set (before the step runs)."""


def load_estimates_db(config: TireforceConfig) -> Any:
    """The estimates DBC of the configuration, checked by compiling the encoder from it."""
    if config.estimates_dbc_path is None:
        raise ConfigError([ConfigProblem(str(config.path), "estimates_dbc", "missing",
                                         "required to send or write estimate frames")])
    return load_estimates_database(config.estimates_dbc_path)


def load_replay_profile(config: TireforceConfig) -> Profile:
    if config.profile_path is None:
        raise ConfigError([ConfigProblem(str(config.path), "profile", "missing",
                                         "required to decode frames")])
    return load_profile(config.profile_path, config.vehicle)


def replay_channels(values: list[str] | None,
                    profile: Profile) -> str | dict[str, str] | None:
    """``--channel`` (repeatable) -> :func:`replay_log`'s ``channel``: none given, the
    profile's; ``all``, every channel; a one-bus profile takes one NAME, a profile with
    ``buses:`` ``BUS=CHANNEL`` for the buses whose channel differs in this log.

    :raises ConfigError: one line, what to write."""
    if not values:
        return "profile"
    if values == ["all"]:
        return None
    where = "tireforce replay"
    if not profile.buses:
        if len(values) > 1 or "=" in values[0]:
            raise ConfigError([ConfigProblem(where, "--channel", " ".join(values), (
                f"the profile {profile.path} has one bus: give one channel name (can0, 0, "
                "...) or all"))])
        return values[0]
    out: dict[str, str] = {}
    for value in values:
        bus, sep, channel = value.partition("=")
        if not sep or bus not in profile.buses or not channel:
            raise ConfigError([ConfigProblem(where, "--channel", value, (
                f"the profile {profile.path} has buses ({', '.join(profile.buses)}): give "
                "BUS=CHANNEL for each bus whose channel in the log is not the profile's "
                f"(e.g. --channel {next(iter(profile.buses))}=can2), or all"))])
        out[bus] = channel
    return out


def replay_log(config: TireforceConfig, profile: Profile, estimates_db: Any, path: Path,
               csv_out: TextIO | Path | None = None, out_log: Path | None = None,
               realtime: bool = False, progress: bool = False,
               frames: Iterator[LogFrame] | None = None,
               on_step: Callable[[EstimatorOutputs], None] | None = None,
               channel: str | dict[str, str] | None = "profile",
               steps: tuple[list[float], list[bool]] | None = None) -> ReplayResult:
    """Replay one log with a fresh estimator; returns counts and timing.

    ``csv_out`` (a path is opened only once the log has been found readable) and
    ``out_log`` receive the steps. ``channel``: frames of other channels are dropped;
    "profile" = the profile's ``log_channel`` (or its ``buses:``: each message from its
    bus's channel), None = all channels for every message, a mapping = the profile's buses
    with these channels instead (:func:`replay_channels`). A log that breaks off
    (a truncated gzip or BLF) keeps everything before the break: the steps up to there run,
    the outputs are complete up to there, and ``result.error`` says what broke. ``steps``
    (times and bus-fault flags, :func:`read_step_times`) replaces the fixed step grid: a
    live run's in-log replayed at its step times gives its CSV and frames again."""
    result = ReplayResult(path=path)
    pipeline = Pipeline(config, profile, estimates_db)
    decoder = pipeline.decoder
    if isinstance(channel, dict):
        decoder.buses = {**profile.buses, **channel}
    elif channel is None:
        decoder.buses = None
        decoder.channel = None
    elif channel != "profile":
        decoder.channel = channel

    def on_bad_line(bad: BadLine) -> None:
        result.bad_lines += 1
        if result.bad_lines <= 20:
            log.warning("%s", bad)  # FILE:LINE: reason: text, or FILE: byte N: reason
        elif result.bad_lines == 21:
            log.warning("%s: more bad lines; counting them without a report", bad.path)

    unread: dict[int, int] = {}  # IDs the profile does not use: dropped unread, counted
    # Given frames pass the same ID filter as a log's (the first kept frame starts the clock).
    try:
        source = (filter_ids(frames, decoder.frame_ids, unread) if frames is not None
                  else iter_log(path, on_bad_line, keep=decoder.frame_ids, dropped=unread))
    except ReadInterruptedError as exc:  # a signal while a FIFO was opened or first read
        result.stopped_by = int(exc.args[0])
        return result
    return _run(pipeline, result, source, unread, csv_out, out_log, realtime, progress,
                on_step, config.tuning.sample_time_s, profile, steps)


def _run(pipeline: Pipeline, result: ReplayResult, source: Iterator[LogFrame],
         unread: dict[int, int], csv_out: TextIO | Path | None, out_log: Path | None,
         realtime: bool, progress: bool, on_step: Callable[[EstimatorOutputs], None] | None,
         dt_s: float, profile: Profile,
         steps: tuple[list[float], list[bool]] | None = None) -> ReplayResult:
    # Files go through the daemon's StepLogs: flushed every FLUSH_STEPS steps and at the
    # end, so a crash, a signal or a full disk leaves them ending at a whole step (a failed
    # write is logged with the option and the file, and the file cut back to its last
    # complete flush). A text stream given by a caller (the tests) is written directly.
    from tireforce.daemon.steplogs import StepLogs  # noqa: PLC0415 - it imports this module

    csv_path = csv_out if isinstance(csv_out, Path) else None
    write_csv = None if csv_out is None or isinstance(csv_out, Path) else csv_out.write
    try:
        logs = (StepLogs(csv_path, out_log, profile.log_channel
                         or next(iter(profile.buses.values()), "can0"),
                         flush_every=FLUSH_STEPS)
                if csv_path is not None or out_log is not None else None)
    except OSError as exc:  # the option and the file in the message
        what, where = (("--out-log", out_log) if out_log is not None
                       and exc.filename == str(out_log) else ("--csv", csv_path))
        raise OutputError(f"{what} {where}: [Errno {exc.errno}] {exc.strerror}") from None
    result.opened = True
    if write_csv is not None:
        write_csv(CSV_HEADER)
    out = pipeline.outputs
    encode = out_log is not None  # frames only when they go somewhere
    result.encoded = encode

    stop = STOP
    write_step = logs.write if logs is not None else None

    def run_step(t_s: float, bus_fault: bool = False) -> None:
        if stop.signum:  # checked once a step: a signal never splits a step's lines
            raise _StoppedError
        frames_out = pipeline.step(t_s, encode, bus_fault)
        if encode and pipeline.encoder.saturated:
            result.saturated_steps += 1
        if write_csv is not None:
            write_csv(csv_line(out))
        if write_step is not None:
            write_step(out, frames_out)
        if on_step is not None:
            on_step(out)

    clock: StepClock | GivenSteps = (StepClock(dt_s, run_step) if steps is None
                                     else GivenSteps(steps[0], steps[1], run_step))
    decoder = pipeline.decoder
    bar = _progress(result.path) if progress else None
    pace = _Pacer() if realtime else None
    started = time.perf_counter()
    feed = decoder.feed
    on_frame = clock.frame
    n = 0
    try:
        for t_s, arbitration_id, flags, data, channel in source:
            if pace is not None:
                pace.wait(t_s)
            if t_s > clock.next_t or t_s < clock.last_t or t_s - t_s != 0.0:
                if not on_frame(t_s):
                    n += 1  # read; a non-finite or absurd time: counted by the clock, not fed
                    continue
            else:
                clock.last_t = t_s
            feed(t_s, arbitration_id, flags, data, channel)
            n += 1
            if bar is not None and not n & 0x3FFF:
                bar(n)
    except LogError as exc:  # broke off: keep what came before
        result.error = str(exc)
    except _StoppedError:
        result.stopped_by = stop.signum
    except ReadInterruptedError as exc:  # a signal while the log's read blocked (a FIFO)
        result.stopped_by = int(exc.args[0])
    finally:
        if not result.stopped_by:
            try:
                clock.finish()
            except _StoppedError:  # the signal came at the end: the steps so far stay
                result.stopped_by = stop.signum
        for key, count in unread.items():
            decoder.unknown[key] = decoder.unknown.get(key, 0) + count
        result.frames = n + sum(unread.values())
        result.seconds = time.perf_counter() - started
        if logs is not None:
            logs.close()
            result.write_errors = logs.write_errors
        if bar is not None:
            bar(n, done=True)
    result.steps = pipeline.steps
    result.invalid_steps = pipeline.invalid_steps
    result.valid_steps = pipeline.valid_steps()
    result.by_message = decoder.summary()
    result.nothing = nothing_estimated(decoder, result.steps, result.valid_steps,
                                       pipeline.health_patterns)
    result.clock = clock.stats
    if clock.t0 == clock.t0:
        result.log_span_s = clock.last_t - clock.t0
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
        if delay > MAX_FRAME_GAP_S or delay < -MAX_FRAME_GAP_S:
            self.t0 = t_s  # a jump in the log's time: no long sleep, pace on from here
            self.wall0 = time.monotonic()
        elif delay > 0.0:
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
             f"  steps {r.steps}, every output valid in {r.steps - r.invalid_steps}, "
             + (f"saturated in {r.saturated_steps}" if r.encoded else "no frames encoded")
             + f"; bad log lines {r.bad_lines}; frames out of "
             f"order {r.clock.out_of_order}; time jumps {r.clock.time_jumps} "
             f"({r.clock.skipped_steps} steps skipped); frames with a bad time "
             f"{r.clock.non_finite} (not fed)"]
    if r.steps:
        lines.append("  valid steps per output: "
                     + ", ".join(f"{k} {v}" for k, v in r.valid_steps.items()))
    for name, counts in r.by_message.items():
        if name == "(not in the profile)":
            total = sum(counts.values())
            lines.append(f"  IDs not in the profile: {total} frames of {len(counts)} IDs "
                         "dropped unread:")
            items = [f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1])]
            for i in range(0, len(items), 8):
                lines.append("    " + ", ".join(items[i:i + 8]))
        else:
            shown = ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "no frames"
            lines.append(f"  {name}: {shown}")
    if r.error:
        lines.append(f"  the log broke off: {r.error}")
    return lines


def read_step_times(path: Path) -> tuple[list[float], list[bool]]:
    """The step times of a CSV of replay's columns (``tireforce run --csv``) and whether
    each step had a bus fault (INPUT_HEALTH bit 10), for ``replay --steps-from``.

    :raises ConfigError: not such a CSV, or times not increasing (one line)."""
    try:
        lines = read_limited(path, STEPS_MAX_BYTES, "--steps-from").decode().splitlines()
    except (OSError, UnicodeDecodeError, InputTooLargeError) as exc:
        raise ConfigError([ConfigProblem(str(path), "--steps-from", "(file)",
                                         f"cannot be read: {exc}")]) from None
    if not lines or lines[0] != CSV_HEADER.strip():
        raise ConfigError([ConfigProblem(str(path), "--steps-from", "(header)",
                                         "not a CSV of replay's columns (tireforce run --csv)")])
    health = CSV_COLUMNS.index("input_health")
    times: list[float] = []
    faults: list[bool] = []
    for number, line in enumerate(lines[1:], start=2):
        fields = line.split(",")
        try:
            if len(fields) != len(CSV_COLUMNS):
                raise ValueError(f"{len(fields)} fields, not {len(CSV_COLUMNS)}")
            t_s = float(fields[0])
            if not math.isfinite(t_s):
                raise ValueError(f"t {fields[0]} is not finite")
            if times and not t_s > times[-1]:
                raise ValueError(f"t {fields[0]} not after {times[-1]:.6f}")
            faults.append(bool(int(fields[health]) & HEALTH_BUS_FAULT))
        except ValueError as exc:
            raise ConfigError([ConfigProblem(f"{path}:{number}", "--steps-from", line[:40],
                                             str(exc))]) from None
        times.append(t_s)
    if not times:
        raise ConfigError([ConfigProblem(str(path), "--steps-from", "(rows)", "no steps")])
    return times, faults
