"""The one pipeline: frames -> decoded inputs -> estimator step -> estimates -> frames.

Replay, the live daemon and the tests drive the same :class:`Pipeline`; they differ only in
where frames come from and where time comes from. :class:`StepClock` turns frame timestamps
into fixed steps (the log's time for a replay, the monotonic clock for a bus): step k runs
at t0 + k dt with every frame whose timestamp is <= that time already fed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from tireforce.can.estimate_frames import EstimateEncoder
from tireforce.can.input_frames import InputDecoder
from tireforce.can.profile import Profile
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.outputs import (
    FLAG_DEGRADED_NO_TORQUE,
    HEALTH_BUS_FAULT,
    HEALTH_FRAME_REJECTED,
    HEALTH_OTHER_SENDER,
    VALID_ALL,
    VALID_FX_FRONT,
    VALID_FX_REAR,
    VALID_FY_AXLE,
    VALID_FY_WHEEL,
    VALID_FZ,
)
from tireforce.params import TireforceConfig

StepSink = Callable[[EstimatorOutputs, list[tuple[int, bytearray]]], None]
"""Called after every step with the outputs and the estimate frames (buffers reused)."""

_NO_FRAMES: list[tuple[int, bytearray]] = []

VALID_GROUPS = (("Fx1 Fx2", VALID_FX_FRONT), ("FyF FyR", VALID_FY_AXLE), ("FxR", VALID_FX_REAR),
                ("Fz1-4", VALID_FZ), ("Fy1 Fy2", VALID_FY_WHEEL),
                ("degraded", FLAG_DEGRADED_NO_TORQUE))
"""The output groups of ``valid`` by name, for summaries."""

MAX_FRAME_GAP_S = 1.0
"""A forward jump of the frame time larger than this is not filled with steps: the clock
jumps (counted), so an hour-long gap in a log does not become 360,000 steps."""
MAX_TIMESTAMP_S = 1.0e11
"""A frame time beyond +-this (about 3,000 years of Unix time) is not a time: a float that
large cannot count steps of 10 ms (the clock counts it with the non-finite ones)."""


class Pipeline:
    """Decoder, estimator and encoder of one vehicle; ``feed`` frames, ``step`` at times."""

    def __init__(self, config: TireforceConfig, profile: Profile, estimates_db: object) -> None:
        self.config = config
        self.decoder = InputDecoder(profile, config.vehicle)
        self.estimator = Estimator(config.vehicle, config.tuning)
        self.encoder = EstimateEncoder(estimates_db)
        self.inputs = EstimatorInputs()
        self.outputs = EstimatorOutputs()
        # Counters are floats: an int past 256 is a new object every step (the step
        # allocates nothing in steady state, tests/test_alloc_calls.py).
        self.steps_f = 0.0
        self.invalid_steps_f = 0.0
        self.valid_patterns: dict[int, float] = {}
        """Steps by their ``valid`` bit field (see :meth:`valid_steps`)."""
        self.health_patterns: dict[int, float] = {}
        """Steps by their ``input_health`` bit field (what was wrong on every step, for
        :func:`tireforce.diagnosis.nothing_estimated`)."""

    def feed(self, t_s: float, arbitration_id: int, flags: int, data: bytes | bytearray,
             channel: str = "") -> str:
        return self.decoder.feed(t_s, arbitration_id, flags, data, channel)

    def step(self, t_s: float, encode: bool = True, bus_fault: bool = False,
             other_sender: bool = False, one_bus_fault: bool = False
             ) -> list[tuple[int, bytearray]]:
        """One estimator step at ``t_s`` on the latest inputs; with ``encode`` the estimate
        frames (the same buffers every step), else no frames (nobody to send them to).
        ``bus_fault`` (the live daemon: the bus had a fault since the previous step) sets
        HEALTH_BUS_FAULT and flags every output of this step invalid; the estimator runs on
        as usual (its inputs time out by themselves if frames stop). ``other_sender`` (the
        daemon: frames of the estimate IDs it did not send were on the bus) sets
        HEALTH_OTHER_SENDER. ``one_bus_fault`` (several buses: one had a fault, its inputs
        flagged by :meth:`InputDecoder.invalidate_bus`) sets HEALTH_BUS_FAULT alone: the
        outputs that do not need that bus's inputs stay valid."""
        rejected = self.decoder.fill(t_s, self.inputs)
        out = self.outputs
        self.estimator.step(t_s, self.inputs, out)
        if rejected:
            out.input_health |= HEALTH_FRAME_REJECTED
        if bus_fault:
            out.input_health |= HEALTH_BUS_FAULT
            out.valid = 0
        if other_sender:
            out.input_health |= HEALTH_OTHER_SENDER
        if one_bus_fault:
            out.input_health |= HEALTH_BUS_FAULT
        self.steps_f += 1.0
        valid = out.valid
        if valid & VALID_ALL != VALID_ALL:
            self.invalid_steps_f += 1.0
        patterns = self.valid_patterns
        patterns[valid] = patterns.get(valid, 0.0) + 1.0
        health = self.health_patterns
        bits = out.input_health
        health[bits] = health.get(bits, 0.0) + 1.0
        return self.encoder.encode(out) if encode else _NO_FRAMES

    @property
    def steps(self) -> int:
        """Steps run."""
        return int(self.steps_f)

    @property
    def invalid_steps(self) -> int:
        """Steps after which not every output group was valid."""
        return int(self.invalid_steps_f)

    def valid_steps(self) -> dict[str, int]:
        """Steps on which each output group of :data:`VALID_GROUPS` was valid (or flagged)."""
        return {name: int(sum(n for v, n in self.valid_patterns.items() if v & bit))
                for name, bit in VALID_GROUPS}


@dataclass
class ClockStats:
    out_of_order: int = 0
    """Frames older than the latest frame time by up to MAX_FRAME_GAP_S (fed anyway: the
    latest value wins; no step runs for them)."""
    time_jumps: int = 0
    """Forward jumps over MAX_FRAME_GAP_S (the clock moves on without the missing steps)
    and backward ones (the clock restarts at the new time), each counted."""
    skipped_steps: int = 0
    after_last_step: int = 0
    """:class:`GivenSteps`: frames stamped after the last given step. A run's in-log has
    none (each of its frames was fed at a step): these say the steps are not its run."""
    non_finite: int = 0
    """Frames with a timestamp that is not finite or beyond +-MAX_TIMESTAMP_S: not fed at
    all (``frame`` returns False), since a value stamped +inf would look fresh forever."""


class StepClock:
    """Fixed steps from frame timestamps. Before feeding a frame of time t, call
    ``frame(t)`` whenever ``t > next_t or t < last_t or t - t != 0.0`` (cheap to test
    inline; nothing is due otherwise but ``last_t = t``) and feed the frame only if it
    returns True (False: a non-finite or absurd timestamp, counted). It runs every step due
    before t, counts frames older than the last one, and restarts the steps at t after a
    jump back of more than MAX_FRAME_GAP_S (a clock reset in the log), so no later part of
    a log is lost.
    ``finish()`` runs the steps up to the last frame's time.

    The first step is half a step after the first frame. Steps on the first frame's own
    times would make the frames of that message (often the IMU, first in its cycle) fall
    on the step boundaries, so that bus jitter of a few microseconds decides whether a step
    gets the newest frame or one a whole period old; half a step away, it never does."""

    def __init__(self, dt_s: float, run_step: Callable[[float], None]) -> None:
        self.dt_s = dt_s
        self.run_step = run_step
        self.t0 = math.nan
        self.k = 0
        self.next_t = -math.inf
        """Time of the next step (-inf before the first frame)."""
        self.last_t = -MAX_TIMESTAMP_S
        """The latest frame time seen (before the first: the lowest time accepted, so that
        the inline test sends a first frame at -inf to ``frame``)."""
        self.stats = ClockStats()

    def frame(self, t_s: float) -> bool:
        """Account for a frame of time ``t_s``; False: do not feed it (a bad time)."""
        if not -MAX_TIMESTAMP_S <= t_s <= MAX_TIMESTAMP_S:  # also NaN
            self.stats.non_finite += 1
            return False
        if t_s < self.last_t:
            if self.last_t - t_s <= MAX_FRAME_GAP_S:
                self.stats.out_of_order += 1
                return True
            self.stats.time_jumps += 1  # a jump back: start again from this time
            self.t0 = self.next_t = t_s + 0.5 * self.dt_s
            self.k = 0
            self.last_t = t_s
            return True
        self.last_t = t_s
        if self.t0 != self.t0:  # first frame: the first step half a step later (class doc)
            self.t0 = self.next_t = t_s + 0.5 * self.dt_s
            return True
        dt = self.dt_s
        if t_s - self.next_t > MAX_FRAME_GAP_S:
            skip = math.floor((t_s - self.next_t) / dt)
            self.k += skip
            self.next_t = self.t0 + self.k * dt
            self.stats.time_jumps += 1
            self.stats.skipped_steps += skip
        while self.next_t < t_s:
            self.run_step(self.next_t)
            self.k += 1
            self.next_t = self.t0 + self.k * dt  # no accumulated rounding
        return True

    def finish(self) -> None:
        """Run the steps due up to the last frame's time, inclusive."""
        if self.t0 != self.t0:
            return
        while self.next_t <= self.last_t:
            self.run_step(self.next_t)
            self.k += 1
            self.next_t = self.t0 + self.k * self.dt_s


class GivenSteps:
    """Steps at given times instead of a fixed grid, each with its bus-fault flag: a live
    run reproduced offline (``tireforce replay --steps-from``: the daemon's ``--csv`` gives
    its step times and its HEALTH_BUS_FAULT, its ``--in-log`` the frames it fed). The same
    interface as :class:`StepClock`: a step takes the frames stamped at or before its time,
    as the daemon's did; ``finish()`` runs the steps after the last frame."""

    def __init__(self, times_s: list[float], faults: list[bool],
                 run_step: Callable[[float, bool], None]) -> None:
        self.times_s = times_s
        self.faults = faults
        self.run_step = run_step
        self.k = 0
        self.next_t = times_s[0] if times_s else math.inf
        self.t0 = self.next_t
        self.last_t = -MAX_TIMESTAMP_S
        self.stats = ClockStats()

    def frame(self, t_s: float) -> bool:
        """As :meth:`StepClock.frame`; a frame older than the last is fed (counted)."""
        if not -MAX_TIMESTAMP_S <= t_s <= MAX_TIMESTAMP_S:  # also NaN
            self.stats.non_finite += 1
            return False
        if t_s < self.last_t:
            self.stats.out_of_order += 1
            return True
        self.last_t = t_s
        times = self.times_s
        while self.k < len(times) and self.next_t < t_s:
            self.run_step(self.next_t, self.faults[self.k])
            self.k += 1
            # After the last step next_t stays at its time: later frames still come here.
            self.next_t = times[self.k] if self.k < len(times) else times[-1]
        if self.k == len(times) and t_s > times[-1]:
            self.stats.after_last_step += 1
        return True

    def finish(self) -> None:
        """Run the remaining steps (the run went on after its last frame)."""
        times = self.times_s
        while self.k < len(times):
            self.run_step(times[self.k], self.faults[self.k])
            self.k += 1
