"""The daemon's time base and its fixed-step schedule on the monotonic clock.

**Time base.** Every time the daemon hands the pipeline (frame receive times, step times,
and so the decoder's input timeouts) is ``CLOCK_MONOTONIC`` in whole microseconds, as
float seconds (:func:`monotonic_us`, :func:`seconds`): it never jumps (NTP, a wall-clock
change), it is the clock the steps sleep on, and a microsecond count divided by 1e6 is
written exactly by ``%.6f`` (the CSV's ``t``, the candump log's timestamps), so a step's
time and its frames' times read back from the logs are the very floats the pipeline saw.

**Schedule.** Step k is due at ``t0 + k dt`` (absolute deadlines in integer microseconds:
no drift however long it runs). :meth:`StepSchedule.wait` sleeps until the next deadline
and returns it; a step that starts more than :data:`LATE_FRACTION` of a step after its
deadline is counted late, with its lag. When the deadline is a whole step or more in the
past (the process was stopped, the machine stalled), the overdue steps are skipped
(counted), not run in a burst, and the schedule waits for the next deadline in the future.
"""

from __future__ import annotations

import ctypes
import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

log = logging.getLogger(__name__)

LATE_FRACTION = 0.2
"""A step that starts more than this fraction of a step after its deadline is late."""


TIMER_SLACK_NS = 1000
"""The step thread's timer slack (Linux's default is 50 us, added to every sleep)."""
_PR_SET_TIMERSLACK = 29


def set_timer_slack(slack_ns: int = TIMER_SLACK_NS) -> bool:
    """Make the calling thread's sleeps end within ``slack_ns`` of their time (Linux's
    ``prctl(PR_SET_TIMERSLACK)``); False where that is not possible (nothing changes)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        ok = bool(libc.prctl(_PR_SET_TIMERSLACK, slack_ns, 0, 0, 0) == 0)
    except (OSError, AttributeError):
        ok = False
    if not ok:
        log.debug("timer slack not set")
    return ok


def monotonic_us() -> int:
    """``CLOCK_MONOTONIC`` in whole microseconds."""
    return time.monotonic_ns() // 1000


def seconds(t_us: int) -> float:
    """Microseconds as float seconds (the nearest float to the 6-decimal value)."""
    return t_us / 1e6


def step_us(sample_rate_hz: float) -> int | None:
    """The step of ``sample_rate_hz`` in whole microseconds, None if it is not whole."""
    exact_us = 1e6 / sample_rate_hz
    dt_us = round(exact_us)
    if dt_us <= 0 or abs(dt_us - exact_us) > 1e-6:
        return None
    return dt_us


@dataclass
class ScheduleStats:
    steps: int = 0
    """Steps run."""
    late: int = 0
    """Steps that started more than LATE_FRACTION of a step after their deadline."""
    skipped: int = 0
    """Deadlines passed by a whole step or more without their step (not run later)."""
    max_lag_us: int = 0
    """The largest lag of a step that ran [us]."""


class StepSchedule:
    """Deadlines ``t0 + k dt`` on the monotonic clock (see the module docstring).

    ``clock_us`` and ``sleep_s`` are the clock and the sleep (tests pass their own)."""

    def __init__(self, dt_us: int, *, clock_us: Callable[[], int] = monotonic_us,
                 sleep_s: Callable[[float], None] = time.sleep) -> None:
        if dt_us <= 0:
            raise ValueError(f"dt_us must be > 0, not {dt_us}")
        self.dt_us = dt_us
        self.late_us = int(LATE_FRACTION * dt_us)
        self.clock_us = clock_us
        self.sleep_s = sleep_s
        self.t0_us = 0
        self.k = 0
        self.lag_us = 0
        """The lag of the step :meth:`wait` returned last [us]."""
        self.stats = ScheduleStats()

    def start(self, t0_us: int) -> None:
        """The first deadline (step 0) at ``t0_us``."""
        self.t0_us = t0_us
        self.k = 0

    def wait(self) -> int:
        """Sleep until the next step's deadline and return it [us] (see the class doc)."""
        clock = self.clock_us
        dt = self.dt_us
        deadline = self.t0_us + self.k * dt
        now = clock()
        while now < deadline:
            self.sleep_s((deadline - now) / 1e6)
            now = clock()
        lag = now - deadline
        if lag >= dt:  # a whole step or more behind: skip to the next future deadline
            overdue = lag // dt + 1
            self.stats.skipped += overdue
            self.k += overdue
            deadline += overdue * dt
            while now < deadline:
                self.sleep_s((deadline - now) / 1e6)
                now = clock()
            lag = now - deadline
        self.k += 1
        stats = self.stats
        stats.steps += 1
        if lag > self.late_us:
            stats.late += 1
        stats.max_lag_us = max(stats.max_lag_us, lag)
        self.lag_us = lag
        return deadline
