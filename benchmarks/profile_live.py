"""Where the live loop's CPU goes, per step and per frame (issue 16): each part of
``tireforce run`` timed alone on this machine, in this process, with the daemon's own
objects (the reference car's profile and estimates, a simulated drive's frames), over a
real udp_multicast group (the host's loopback multicast) where the part is a bus call.

Each part is timed in CPU time of this thread (``time.thread_time_ns``: a wake-up's cost is
the CPU the woken thread spends, not the wall time it sleeps), median of ``--repeats``
rounds of ``--n`` calls. The table gives the cost of one call and, with the counts of one
10 ms step of the unloaded feed (6 input frames, 8 estimate frames, 8 echoes of them read
back on udp_multicast, 2 reader-thread wake-ups and the step's own), its share of a step
on python-can's generic path and on the daemon's current paths.

Usage: ``.venv/bin/python benchmarks/profile_live.py [--n 2000] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tireforce.bus import FixedFrames, frame_to_message, message_to_frame, open_bus, udp_endpoint
from tireforce.config import load_config
from tireforce.daemon import rawcan
from tireforce.daemon.reader import FrameReader
from tireforce.daemon.stats import Samples
from tireforce.logs.writer import CandumpWriter
from tireforce.pipeline import Pipeline
from tireforce.replay import csv_line, load_estimates_db, load_replay_profile
from tireforce.sim import simulate

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config" / "tireforce.yaml"
GROUP = "239.74.163.11"
FRAMES_PER_STEP = 6
SENT_PER_STEP = 8


def _cpu_us(fn: Callable[[], Any], n: int, repeats: int) -> float:
    """Median CPU time of one call [us]."""
    times = []
    for _ in range(repeats):
        t0 = time.thread_time_ns()
        for _ in range(n):
            fn()
        times.append((time.thread_time_ns() - t0) / n / 1000)
    return statistics.median(times)


def _wakeup_us(n: int, repeats: int) -> float:
    """CPU of one wake-up of a sleeping thread (a sleep of 1 ms, its CPU less the loop's)."""
    out: list[float] = []

    def sleeper() -> None:
        for _ in range(repeats):
            t0 = time.thread_time_ns()
            for _ in range(n // 10):
                time.sleep(0.001)
            out.append((time.thread_time_ns() - t0) / (n // 10) / 1000)

    t = threading.Thread(target=sleeper)
    t.start()
    t.join()
    return statistics.median(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    n, rep = args.n, args.repeats
    config = load_config(CONFIG)
    profile = load_replay_profile(config)
    db = load_estimates_db(config)
    pipeline = Pipeline(config, profile, db)
    decoder = pipeline.decoder
    decoder.channel = None
    sim = simulate("steady_circle", config, seed=0)
    inputs = [f for f in sim.frames if f[1] in decoder.frame_ids][:2000]
    raws = [rawcan.build_frame(f[1], f[2], f[3]) for f in inputs]
    handlers = decoder.raw_handlers
    rows: list[tuple[str, str, float]] = []  # (part, per what, us)

    k = [0]

    def feed() -> None:
        i = k[0] = (k[0] + 1) % len(inputs)
        f = inputs[i]
        decoder.feed(f[0], f[1], f[2], f[3], "")

    def feed_raw() -> None:
        i = k[0] = (k[0] + 1) % len(raws)
        r = raws[i]
        h = handlers.get(rawcan.key_of(r))
        if h is not None:
            h(inputs[i][0], r)

    t = [sim.frames[0][0]]
    by_step: list[list[Any]] = []  # the drive's input frames, a step's at a time
    for f in sim.frames:
        if f[1] not in decoder.frame_ids:
            continue
        k_step = int((f[0] - sim.frames[0][0]) / 0.01)
        while len(by_step) <= k_step:
            by_step.append([])
        by_step[k_step].append(f)
    s_k = [0]

    def step_noenc() -> None:  # a step of the drive: its frames fed, then the step
        i = s_k[0] = (s_k[0] + 1) % len(by_step)
        if i == 0:  # the drive again: its clock goes on
            t[0] += 0.01 * len(by_step)
        for f in by_step[i]:
            decoder.feed(t[0] + f[0] - sim.frames[0][0], f[1], f[2], f[3], "")
        pipeline.step(t[0] + 0.01 * (i + 1), encode=False)

    def encode() -> None:
        pipeline.encoder.encode(pipeline.outputs)

    messages = [frame_to_message(f) for f in inputs[:64]]

    def to_frame() -> None:
        i = k[0] = (k[0] + 1) % len(messages)
        message_to_frame(messages[i])

    out_log_path = Path("/dev/null")
    writer = CandumpWriter(out_log_path, "can0")
    frames_out = pipeline.encoder.frames

    def step_logs() -> None:
        csv_line(pipeline.outputs)
        writer.write(t[0], frames_out)

    lag, lat = Samples(1100), Samples(1100)

    def stats() -> None:
        lag.add(120.0)
        lat.add(300.0)
        if lag.n >= 1000:
            lag.clear()
            lat.clear()

    rows += [("decode: `InputDecoder.feed` (LogFrame)", "frame", _cpu_us(feed, n, rep)),
             ("decode: raw handler on the kernel struct", "frame", _cpu_us(feed_raw, n, rep)),
             ("python-can `Message` -> LogFrame", "frame", _cpu_us(to_frame, n, rep)),
             ("a step's ~6 frames decoded + estimator, fill, counters (no encoding)", "step",
              _cpu_us(step_noenc, n, rep)),
             ("encoding the 8 estimate frames", "step", _cpu_us(encode, n, rep)),
             ("step logs: CSV line + out-log (8 frames)", "step", _cpu_us(step_logs, n, rep)),
             ("statistics: lag + latency samples", "step", _cpu_us(stats, n, rep)),
             ("thread wake-up (a 1 ms sleep's CPU)", "wake-up", _wakeup_us(n, rep))]

    try:
        tx = open_bus("udp_multicast", GROUP)
        rx = open_bus("udp_multicast", GROUP, filters=[
            {"can_id": i, "can_mask": 0x7FF, "extended": False} for i in sorted(
                decoder.frame_ids)])
    except Exception as exc:  # no multicast on this host
        print(f"udp_multicast not available here ({exc}): the bus rows are left out")
        tx = rx = None
    if tx is not None and rx is not None:
        msg = messages[0]
        fixed = FixedFrames(pipeline.encoder.frames)
        end = udp_endpoint(tx)
        assert end is not None

        stop = threading.Event()

        def sink(sock: Any) -> None:  # the datagrams sent, read away in another thread
            sock.settimeout(0.1)
            while not stop.is_set():
                try:
                    sock.recv(4096)
                except OSError:
                    continue

        sinks = [threading.Thread(target=sink, args=(udp_endpoint(b).socket,), daemon=True)
                 for b in (tx,)]  # type: ignore[union-attr]
        for th in sinks:
            th.start()

        def pc_send() -> None:
            tx.send(msg)

        def pc_recv() -> None:  # 8 datagrams sent, then read by python-can
            for _ in range(SENT_PER_STEP):
                tx.send(msg)
            for _ in range(SENT_PER_STEP):
                rx.recv(0.1)

        def send_udp() -> None:
            fixed.send_udp(end, 0)

        reader = FrameReader(lambda: rx)
        reader.open()
        got: list[Any] = []

        def direct_recv() -> None:  # 8 datagrams sent, then one drain
            for _ in range(SENT_PER_STEP):
                tx.send(msg)
            reader._drain_udp(reader.udp, SENT_PER_STEP)  # type: ignore[arg-type]
            reader.take(1e12, got)
            got.clear()

        send_us = _cpu_us(pc_send, n, rep)
        send_udp_us = _cpu_us(send_udp, n, rep)
        stop.set()
        for th in sinks:
            th.join()
        udp_endpoint(tx).socket.settimeout(None)  # type: ignore[union-attr]
        rows += [("udp: python-can `bus.send` (msgpack of a Message)", "frame", send_us),
                 ("udp: `FixedFrames.send_udp` (datagram packed once)", "frame", send_udp_us),
                 ("udp: python-can `bus.recv` (select, recvmsg, checked Message)", "frame",
                  _cpu_us(pc_recv, n // 8, rep) / SENT_PER_STEP - send_us),
                 ("udp: direct drain of 8 (recvmsg, msgpack -> LogFrame, queue)", "frame",
                  _cpu_us(direct_recv, n // 8, rep) / SENT_PER_STEP - send_us)]
        tx.shutdown()
    width = max(len(r[0]) for r in rows)
    print(f"CPU per call, this thread, median of {rep} x {n} (python {sys.version.split()[0]})")
    print(f"{'part':<{width}}  {'per':>8}  {'us':>8}")
    for part, per, us in rows:
        print(f"{part:<{width}}  {per:>8}  {us:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
