"""The baseline of the live benchmarks: the live loop a user would write with python-can and
cantools around the same :class:`~tireforce.estimator.Estimator` (issue 16's peer).

A ``can.Notifier`` thread with a ``can.Listener`` that decodes every frame with cantools'
``decode_message`` and keeps the latest signals; a 100 Hz loop of ``time.sleep`` to the next
step that maps the profile's signals to the estimator's inputs (each input valid while its
message is younger than its timeout), steps the estimator, and sends each estimate frame
with cantools' ``encode_message`` and ``bus.send``. Run as its own process for
``--seconds`` on ``--interface``/``--channel``; it writes ``{"steps": N}`` to ``--out`` at
the end, and the caller reads its CPU time from ``/proc/PID/stat`` (benchmarks/bench_daemon.py,
tests/test_socketcan.py).

Usage: ``python benchmarks/live_peer.py --config config/tireforce.yaml --interface
socketcan --channel vcan0 --seconds 20 --out peer.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import can
import cantools

from tireforce.bus import receive_filters
from tireforce.can.estimate_frames import SOURCES
from tireforce.can.input_frames import InputDecoder
from tireforce.can.profile import GROUPS
from tireforce.config import load_config
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.replay import load_replay_profile


class Latest(can.Listener):
    """The latest decoded signals of each message, and when they came."""

    def __init__(self, db: Any) -> None:
        self.db = db
        self.values: dict[str, tuple[float, dict[str, Any]]] = {}
        self.lock = threading.Lock()

    def on_message_received(self, msg: can.Message) -> None:
        try:
            message = self.db.get_message_by_frame_id(msg.arbitration_id)
            decoded = self.db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
        except (KeyError, ValueError, cantools.database.errors.DecodeError):
            return
        with self.lock:
            self.values[message.name] = (time.monotonic(), decoded)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, required=True)
    parser.add_argument("--interface", default="socketcan")
    parser.add_argument("--channel", default="vcan0")
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    config = load_config(args.config)
    profile = load_replay_profile(config)
    db = profile.database
    estimates = cantools.database.load_file(str(config.estimates_dbc_path))
    filters = receive_filters(InputDecoder(profile, config.vehicle))
    from tireforce.bus import open_bus  # noqa: PLC0415 - the one opener of buses

    options: dict[str, Any] = {}
    bus = open_bus(args.interface, args.channel, filters=filters, **options)
    latest = Latest(db)
    notifier = can.Notifier(bus, [latest], timeout=0.05)
    estimator = Estimator(config.vehicle, config.tuning)
    inp = EstimatorInputs()
    out = EstimatorOutputs()
    mappings = list(profile.inputs.values())
    dt = config.tuning.sample_time_s
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    steps = 0
    t0 = time.monotonic()
    next_t = t0
    end = t0 + args.seconds
    while not stop.is_set() and next_t < end:
        next_t += dt
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        now = time.monotonic()
        with latest.lock:
            values = dict(latest.values)
        fresh: set[str] = set()
        for m in mappings:
            got = values.get(m.layout.message)
            if got is None:
                continue
            t_msg, decoded = got
            phys = float(decoded[m.layout.name])
            setattr(inp, m.name, (phys - m.offset) * m.factor if m.name != "gear"
                    else round(phys))
            if now - t_msg <= m.timeout_s:
                fresh.add(m.name)
        for flag, names in GROUPS.items():
            setattr(inp, flag, all(n in fresh for n in names))
        inp.torque_valid = bool(fresh)
        estimator.step(now, inp, out)
        for name, signals in SOURCES.items():
            message = estimates.get_message_by_name(name)
            data = {sig: (getattr(out, attr) if not attr.startswith(":") else 0)
                    for sig, attr in signals.items()}
            data = {k: (v if math.isfinite(v) else 0) for k, v in data.items()}
            payload = estimates.encode_message(message.frame_id, data, strict=False)
            with contextlib.suppress(can.CanError):
                bus.send(can.Message(arbitration_id=message.frame_id, data=payload,
                                     is_extended_id=False), timeout=0.002)
        steps += 1
    notifier.stop()
    bus.shutdown()
    args.out.write_text(json.dumps({"steps": steps, "seconds": time.monotonic() - t0}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
