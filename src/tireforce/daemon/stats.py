"""The daemon's counters and its one-line statistics.

:class:`Counters` are totals since the start; a statistics line shows what changed over
its interval (:func:`format_stats`), with the lag and latency percentiles of that
interval's steps (:class:`Samples`, preallocated: recording a step allocates nothing).
"""

from __future__ import annotations

import dataclasses
import math
from array import array
from dataclasses import dataclass, field

from tireforce.estimator.outputs import MODE_NAMES


@dataclass
class Counters:
    """Totals since the start (the daemon fills them in)."""

    steps: int = 0
    late_steps: int = 0
    """Started more than scheduler.LATE_FRACTION of a step after their deadline."""
    skipped_steps: int = 0
    """Deadlines passed by a whole step without their step."""
    invalid_steps: int = 0
    """Steps after which not every output group was valid."""
    fault_steps: int = 0
    """Steps with HEALTH_BUS_FAULT (every output invalid)."""
    frames_received: int = 0
    """Frames read from the bus (after its receive filters)."""
    frames_fed: int = 0
    fed_late: int = 0
    """Frames a step found stamped at or before the step before it (they had not been read
    from the kernel in time): fed with it, stamped 1 us after that earlier step."""
    queue_dropped: int = 0
    """Frames dropped by the full receive queue."""
    restamped: int = 0
    """Polled frames whose kernel stamp was not believed (stamped on receipt instead)."""
    reordered: int = 0
    """Polled frames stamped before the frame before them (given that frame's stamp)."""
    frames_rejected: int = 0
    """Input frames the decoder did not use (checksum, counter, length, range, type)."""
    error_frames: int = 0
    bus_off: int = 0
    """Error frames that reported bus-off."""
    bus_lost: int = 0
    """Reads that raised: the bus was shut down and reopened."""
    bus_reopened: int = 0
    tx_frames: int = 0
    """Estimate frames sent."""
    tx_dropped: int = 0
    """Estimate frames not sent: a full transmit buffer or a send error (the rest of that
    step's frames with it), or no bus."""
    write_errors: int = 0
    """Failed writes of --csv or --out-log (that output stops)."""
    other_sender: int = 0
    """Frames with an estimate frame's ID that this daemon did not send (another sender of
    them on the bus: INPUT_HEALTH bit 11 on the next step)."""
    own_echoes: int = 0
    """Frames with an estimate frame's ID that are this daemon's own (a bus that echoes)."""
    by_message: dict[str, int] = field(default_factory=dict)
    """Input frames fed per message name (used or not)."""

    def copy(self) -> Counters:
        return dataclasses.replace(self, by_message=dict(self.by_message))


class Samples:
    """Up to ``capacity`` lags or latencies [us] for one interval's percentiles.

    Kept in rows of :data:`ROW` with two small indices: an index over 256 would be an
    integer object made per step."""

    ROW = 200

    def __init__(self, capacity: int) -> None:
        rows = max(1, -(-capacity // self.ROW))
        self.rows = [array("d", bytes(8 * self.ROW)) for _ in range(rows)]
        self.capacity = capacity
        self._last_row, self._last_col = divmod(capacity, self.ROW)
        """Where the capacity ends (two small indices: no product per add)."""
        self._row = 0
        self._col = 0
        self._full = False

    @property
    def n(self) -> int:
        return min(self.capacity, self._row * self.ROW + self._col)

    def add(self, value: float) -> None:
        if self._full:
            return
        col = self._col
        self.rows[self._row][col] = value
        col += 1
        if col == self.ROW:
            col = 0
            self._row += 1
        self._col = col
        if self._row == self._last_row and col >= self._last_col:
            self._full = True

    def clear(self) -> None:
        self._row = 0
        self._col = 0
        self._full = False

    @property
    def values(self) -> list[float]:
        out: list[float] = []
        for row in self.rows:
            out.extend(row)
        return out[:self.n]

    def percentile_ms(self, q: float) -> float:
        """The ``q`` quantile (nearest rank) in ms; NaN without samples."""
        n = self.n
        if not n:
            return math.nan
        ordered = sorted(self.values)
        rank = min(n - 1, max(0, math.ceil(q * n) - 1))
        return ordered[rank] / 1000.0

    def max_ms(self) -> float:
        return max(self.values) / 1000.0 if self.n else math.nan


def format_stats(span_s: float, now: Counters, before: Counters, lag: Samples,
                 latency: Samples, mode: int, valid: int, input_health: int, *,
                 bus_open: bool = True) -> str:
    """The statistics line of an interval of ``span_s`` seconds (``now`` - ``before``);
    the bus's losses and reopenings also as totals since the start, and whether the bus is
    open now (the systemd STATUS= line: ``systemctl status`` shows the last one)."""
    d = {f.name: getattr(now, f.name) - getattr(before, f.name)
         for f in dataclasses.fields(Counters) if f.name != "by_message"}
    span = span_s if span_s > 0 else math.nan
    rates = ", ".join(f"{name} {(n - before.by_message.get(name, 0)) / span:.0f}/s"
                      for name, n in now.by_message.items())
    mode_name = MODE_NAMES[mode] if 0 <= mode < len(MODE_NAMES) else str(mode)
    return (
        f"{span_s:.1f} s: steps {d['steps']} (late {d['late_steps']}, skipped "
        f"{d['skipped_steps']}; lag p50 {lag.percentile_ms(0.5):.2f} p99 "
        f"{lag.percentile_ms(0.99):.2f} max {lag.max_ms():.2f} ms; latency p50 "
        f"{latency.percentile_ms(0.5):.2f} p99 {latency.percentile_ms(0.99):.2f} ms), "
        f"invalid {d['invalid_steps']}, bus fault {d['fault_steps']}; rx {d['frames_received']}"
        f" ({rates or 'no inputs'}), rejected {d['frames_rejected']}, queue drops "
        f"{d['queue_dropped']}, restamped {d['restamped']}, reordered {d['reordered']}; tx "
        f"{d['tx_frames']}, tx dropped {d['tx_dropped']}; error "
        f"frames {d['error_frames']} (bus-off {d['bus_off']}), bus lost {d['bus_lost']}, "
        f"reopened {d['bus_reopened']} (since start: lost {now.bus_lost}, reopened "
        f"{now.bus_reopened}); write errors {d['write_errors']} (since start "
        f"{now.write_errors}); other sender {d['other_sender']}; now {mode_name}, valid "
        f"0x{valid:02x}, health 0x{input_health:03x}, bus "
        f"{'open' if bus_open else 'lost (reopening)'}")
