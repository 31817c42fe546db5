"""Plays recorded or simulated frames onto a CAN bus from a thread, paced by their own
timestamps at ``speedup`` x real time: the car's side of the virtual-bus demo and of the
end-to-end tests.

Each message carries its frame's timestamp; on a ``virtual`` bus it arrives unchanged only
if the sending bus was opened with ``preserve_timestamps=True`` (see :mod:`tireforce.bus`).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Sequence

import can

from tireforce.bus import frame_to_message
from tireforce.logs.frames import LogFrame

log = logging.getLogger(__name__)

MIN_SLEEP_S = 0.002
"""Frames due within this wall time are sent without sleeping (a step's frames go out in
one burst; the pacing error stays below this)."""


class FramePlayer:
    """Sends ``frames`` (in their order) onto ``bus`` from a daemon thread.

    ``start()`` begins; :attr:`finished` is set after the last send, after ``stop()`` and
    after a send error (:attr:`error`); :attr:`sent` counts the frames sent. ``join()``
    waits for the thread. The bus stays the caller's to shut down."""

    def __init__(self, bus: can.BusABC, frames: Sequence[LogFrame], speedup: float, *,
                 send_timeout_s: float = 1.0) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, not {speedup}")
        self.bus = bus
        self.frames = frames
        self.speedup = speedup
        """Sim seconds per wall second; ``math.inf`` = as fast as the bus takes them."""
        self.send_timeout_s = send_timeout_s
        self.sent = 0
        self.error: Exception | None = None
        self.finished = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tireforce-frame-player",
                                        daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Ask the thread to stop after the frame it is sending (it wakes from its sleep)."""
        self._stop.set()

    def join(self, timeout_s: float | None = None) -> None:
        self._thread.join(timeout_s)

    def is_alive(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        try:
            self._play()
        except Exception as exc:  # handed to the reader through .error, not lost
            self.error = exc
            log.error("frame player stopped after %d frames: %s", self.sent, exc)
        finally:
            self.finished.set()

    def _play(self) -> None:
        frames = self.frames
        if not frames:
            return
        paced = not math.isinf(self.speedup)
        scale = 1.0 / self.speedup
        t0 = frames[0][0]
        wall0 = time.monotonic()
        send = self.bus.send
        stop = self._stop
        timeout = self.send_timeout_s
        for frame in frames:
            if stop.is_set():
                return
            if paced:
                delay = wall0 + (frame[0] - t0) * scale - time.monotonic()
                if delay > MIN_SLEEP_S and stop.wait(delay):
                    return
            send(frame_to_message(frame), timeout)
            self.sent += 1
