"""The daemon's ``--csv``, ``--out-log`` and ``--in-log``: the replay's formats, flushed every
step.

The CSV has the replay's columns and lines (:func:`tireforce.replay.csv_line`), ``t`` the
step time on the daemon's time base; the out-log is a candump ``-L`` log of every step's
estimate frames (:class:`~tireforce.logs.writer.CandumpWriter`), sent or not (a frame the
bus did not take is counted, not left out); the in-log is a candump ``-L`` log of every
frame fed to the estimator, stamped on the same time base as the step that took it (a run
is reproduced offline by feeding the in-log's frames to a
:class:`~tireforce.pipeline.Pipeline` and stepping at the CSV's times). All are flushed to
the operating system every ``flush_every`` steps (the daemon: 0.1 s) and when closed: a
stop loses nothing, a kill or a crash of the process at most the last 0.1 s (a power cut
what the kernel had not yet written). A write that fails (a full disk) is logged once and
stops that output; the daemon goes on. The failed file is cut back to its last complete
flush (a whole number of steps; a full disk may have taken part of a line), so it still
parses to its end.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import TextIO

from tireforce.estimator.outputs import EstimatorOutputs
from tireforce.logs.frames import LogFrame
from tireforce.logs.writer import CandumpWriter
from tireforce.replay import CSV_HEADER, csv_line

log = logging.getLogger(__name__)


class StepLogs:
    """Opens the outputs at construction (an OSError if a path cannot be written)."""

    def __init__(self, csv_path: Path | None, out_log_path: Path | None, channel: str,
                 flush_every: int = 1, in_log_path: Path | None = None) -> None:
        self.csv_path = csv_path
        self.out_log_path = out_log_path
        self.in_log_path = in_log_path
        self.flush_every = max(1, flush_every)
        self.write_errors = 0
        self._unflushed = 0
        self._complete: dict[str, int] = {}
        """Bytes of each output at its last complete flush (a whole number of lines)."""
        self._csv: TextIO | None = None
        self._out_log: CandumpWriter | None = None
        self._in_log: CandumpWriter | None = None
        if csv_path is not None:
            self._csv = csv_path.open("w", newline="", encoding="utf-8")
            try:
                self._csv.write(CSV_HEADER)
                self._csv.flush()
                self._complete["csv"] = self._csv.tell()
            except OSError:
                self._csv.close()
                raise
        if out_log_path is not None:
            try:
                self._out_log = CandumpWriter(out_log_path, channel)
            except OSError:
                self.close()
                raise
        if in_log_path is not None:
            try:
                self._in_log = CandumpWriter(in_log_path, channel)
            except OSError:
                self.close()
                raise

    @property
    def logs_inputs(self) -> bool:
        """Whether :meth:`inputs` writes anything (the loop skips the call otherwise)."""
        return self._in_log is not None

    def inputs(self, frames: list[LogFrame]) -> None:
        """The frames a step fed (flushed with the step's :meth:`write`)."""
        in_log = self._in_log
        if in_log is not None:
            try:
                in_log.write_frames(frames)
            except OSError as exc:
                self._in_log = None
                self._give_up("in-log", self.in_log_path, in_log, exc)

    def write(self, out: EstimatorOutputs, frames: list[tuple[int, bytearray]]) -> None:
        """One step: its CSV line and its frames (flushed every ``flush_every`` steps)."""
        self._unflushed += 1
        flush = self._unflushed >= self.flush_every
        if flush:
            self._unflushed = 0
        csv_file = self._csv
        if csv_file is not None:
            try:
                csv_file.write(csv_line(out))
                if flush:
                    csv_file.flush()
                    self._complete["csv"] = csv_file.tell()
            except OSError as exc:
                self._csv = None
                self._give_up("csv", self.csv_path, csv_file, exc)
        out_log = self._out_log
        if out_log is not None:
            try:
                out_log.write(out.t_s, frames)
                if flush:
                    out_log.flush()
                    self._complete["out-log"] = out_log.writer.file.tell()
            except OSError as exc:
                self._out_log = None
                self._give_up("out-log", self.out_log_path, out_log, exc)
        in_log = self._in_log
        if in_log is not None and flush:
            try:
                in_log.flush()
                self._complete["in-log"] = in_log.writer.file.tell()
            except OSError as exc:
                self._in_log = None
                self._give_up("in-log", self.in_log_path, in_log, exc)

    def _failed(self, what: str, path: Path | None, exc: OSError) -> None:
        self.write_errors += 1
        log.error("--%s %s: %s; no more steps are written to it", what, path, exc)

    def _give_up(self, what: str, path: Path | None, item: TextIO | CandumpWriter,
                 exc: OSError) -> None:
        """A failed write: logged, counted, the output closed and cut back to its last
        complete flush (see the module docstring)."""
        self._failed(what, path, exc)
        _close_quietly(item)
        size = self._complete.get(what, 0)
        if path is None:
            return
        try:
            if os.path.getsize(path) > size:
                os.truncate(path, size)
                log.error("--%s %s: cut back to its last complete step (%d bytes)", what,
                          path, size)
        except OSError as cut:
            log.error("--%s %s: not cut back to its last complete step: %s", what, path, cut)

    def close(self) -> None:
        """Flush and close both (idempotent)."""
        csv_file, self._csv = self._csv, None
        out_log, self._out_log = self._out_log, None
        in_log, self._in_log = self._in_log, None
        for what, path, item in (("csv", self.csv_path, csv_file),
                                 ("out-log", self.out_log_path, out_log),
                                 ("in-log", self.in_log_path, in_log)):
            if item is None:
                continue
            try:
                item.close()
            except OSError as exc:
                self._failed(what, path, exc)


def _close_quietly(item: TextIO | CandumpWriter) -> None:
    try:
        item.close()
    except OSError:
        log.debug("closing after a failed write", exc_info=True)
