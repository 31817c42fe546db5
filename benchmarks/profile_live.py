"""Where the live loop's CPU goes, per step and per frame (issue 16): each part of
``tireforce run`` timed alone on this machine, in this process, with the daemon's own
objects (the reference car's profile and estimates, a simulated drive's frames), over a
real udp_multicast group (the host's loopback multicast) where the part is a bus call.

Each part is timed in CPU time of this thread (``time.thread_time_ns``: a wake-up's cost is
the CPU the woken thread spends, not the wall time it sleeps; what a timed call needs first,
such as the datagrams a timed receive reads, is done untimed before it), two ways:

* **back to back**: ``--n`` calls in a row, median of ``--repeats`` rounds: the part's cost
  with its code and data in the CPU's caches;
* **once a step**: one call after each 10 ms sleep, ``--n-step`` calls (median of
  ``--repeats``), as the live loop calls it: after 10 ms asleep the caches hold other
  processes' data, and the same call costs several times more (on this machine's
  virtual CPUs: 4-5x for the estimator's step). The loop's real cost is this column's.

The three ways of sending a step's 8 frames on udp_multicast are timed in turns, call by
call (the machine's speed drifts from second to second; apart, their order can flip).

The table gives the cost of one call and the counts of one 10 ms step of the unloaded feed
(6 input frames, 8 estimate frames, 8 echoes of them read back on udp_multicast, 2 reader-
thread wake-ups and the step's own). ``--loop`` also runs the daemon's whole raw loop
(``Daemon._loop_raw`` on :class:`~tireforce.daemon.rawcan.RawCan` over an ``AF_UNIX``
socket pair fed by ``tests/raw_feeder.py``, as ``tests/test_raw_loop_alloc.py``) and prints
its CPU per step beside the estimator's step alone once a step, in the same run.

Usage: ``.venv/bin/python benchmarks/profile_live.py [--n 2000] [--n-step 300] [--repeats 5]
[--loop]``.
"""

from __future__ import annotations

import argparse
import select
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


def _cpu_us(fn: Callable[[], Any], n: int, repeats: int,
            before: Callable[[], Any] | None = None, pause_s: float = 0.0) -> float:
    """Median over ``repeats`` rounds of the CPU time of one call [us]: ``n`` calls back to
    back, or, with ``before`` (untimed, before each call) or ``pause_s`` (a sleep before each
    call), each call timed alone (:func:`_interleaved_us` of the one call)."""
    if before is not None or pause_s:
        return _interleaved_us([fn], n, repeats, before, pause_s)[0]
    clock = time.thread_time_ns
    times = []
    for _ in range(repeats):
        t0 = clock()
        for _ in range(n):
            fn()
        times.append((clock() - t0) / n / 1000)
    return statistics.median(times)


def _interleaved_us(fns: list[Callable[[], Any]], n: int, repeats: int,
                    before: Callable[[], Any] | None, pause_s: float = 0.0) -> list[float]:
    """The CPU time of one call of each of ``fns`` [us], each call timed alone less an empty
    call's timing, after ``pause_s`` asleep and ``before()`` (untimed); the calls taken in
    turns (so that the machine's drift from second to second falls on each alike): each's
    median over ``repeats`` rounds of ``n``."""
    clock = time.thread_time_ns
    out: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        totals = [0] * len(fns)
        for _ in range(n):
            for k, fn in enumerate(fns):
                if pause_s:
                    time.sleep(pause_s)
                if before is not None:
                    before()
                t0 = clock()
                t1 = clock()
                fn()
                t2 = clock()
                totals[k] += (t2 - t1) - (t1 - t0)
        for k in range(len(fns)):
            out[k].append(totals[k] / n / 1000)
    return [statistics.median(v) for v in out]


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


def _drain(sock: Any) -> None:
    """Read away what a socket holds (the loopback's copies of a sender's datagrams count
    against its send buffer until read)."""
    sock.setblocking(False)
    while True:
        try:
            sock.recv(4096)
        except OSError:
            break
    sock.setblocking(True)


def _raw_loop_us(steps: int) -> tuple[float, float]:
    """The daemon's raw loop over a socket pair: its thread's CPU per step over ``steps``
    steps after 300 of start-up, and the wall time per step."""
    sys.path.insert(0, str(REPO / "tests"))
    import test_raw_loop_alloc as pair  # noqa: PLC0415 - the tests' socket-pair harness

    result: list[float] = []

    class Window:  # the harness's counting window, timing instead of counting
        def __init__(self, daemon: Any, first: int, last: int) -> None:
            self.daemon, self.first, self.last = daemon, first, last
            self.k, self.done, self.frames = 0, False, 0.0
            self.t0 = self.w0 = 0.0

        def __call__(self, out: Any) -> None:
            self.k += 1
            if self.k == self.first:
                self.t0, self.w0 = time.thread_time(), time.monotonic()
            elif self.k == self.last:
                n = self.last - self.first
                result.extend([(time.thread_time() - self.t0) / n * 1e6,
                               (time.monotonic() - self.w0) / n * 1e6])
                self.done = True
                self.daemon.request_stop("measured")

    import tempfile  # noqa: PLC0415

    daemon = pair.raw_daemon()
    with tempfile.TemporaryDirectory(prefix="tireforce-profile-live-") as tmp:
        frames = pair.structs_file("steady_circle", Path(tmp) / "steady.frames",
                                   daemon.filters)
        pair.Window = lambda d, hook, first, last, where=None: Window(d, 300, 300 + steps)
        pair.run_over_pair(daemon, frames, type("NoHook", (), {"install": lambda self: None})())
    return result[0], result[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--n-step", type=int, default=300,
                        help="calls timed once a step (each after a 10 ms sleep)")
    parser.add_argument("--loop", action="store_true",
                        help="also the daemon's raw loop over a socket pair")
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

    def per_step(fn: Callable[[], Any], count: int) -> Callable[[], Any]:
        def calls() -> None:
            for _ in range(count):
                fn()
        return calls

    def timed(part: str, per: str, fn: Callable[[], Any], count: int = 1,
              before: Callable[[], Any] | None = None) -> tuple[str, str, float, float]:
        """Back to back, and once a step (a step's ``count`` calls after a 10 ms sleep)."""
        together = per_step(fn, count)
        hot = _cpu_us(together, n if before is None else args.n_step, rep, before) / count
        cold = _cpu_us(together, args.n_step, rep, before, pause_s=0.01) / count
        return part, per, hot, cold

    rows += [timed("decode: `InputDecoder.feed` (LogFrame)", "frame", feed, FRAMES_PER_STEP),
             timed("decode: raw handler on the kernel struct", "frame", feed_raw,
                   FRAMES_PER_STEP),
             timed("python-can `Message` -> LogFrame", "frame", to_frame, FRAMES_PER_STEP),
             timed("a step's ~6 frames decoded + estimator, fill, counters (no encoding)",
                   "step", step_noenc),
             timed("encoding the 8 estimate frames", "step", encode),
             timed("step logs: CSV line + out-log (8 frames)", "step", step_logs),
             timed("statistics: lag + latency samples", "step", stats)]
    wake = _wakeup_us(n, rep)
    rows.append(("thread wake-up (a 1 ms sleep's CPU)", "wake-up", wake, wake))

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
        rx_end = udp_endpoint(rx)
        assert end is not None and rx_end is not None

        def pc_send() -> None:
            tx.send(msg)

        def send_udp() -> None:
            fixed.send_udp(end, 0)

        def drained() -> None:  # untimed, before each timed step's calls
            _drain(end.socket)
            _drain(rx_end.socket)
            select.select([], [end.socket], [], 0.1)  # room in the send buffer again

        def sent() -> None:  # untimed: the 8 datagrams a timed receive reads
            drained()
            for _ in range(SENT_PER_STEP):
                tx.send(msg)
            _drain(end.socket)  # the sender's own copies

        def send_all() -> None:  # the step's 8 frames in one sendmmsg
            fixed.send_udp_all(end)

        sends = [("udp: python-can `bus.send` (msgpack of a Message)", per_step(pc_send, 8)),
                 ("udp: `FixedFrames.send_udp` (datagram packed once)", per_step(send_udp, 8)),
                 ("udp: `FixedFrames.send_udp_all` (the 8 in one sendmmsg), per frame",
                  send_all)]
        hot = _interleaved_us([fn for _, fn in sends], args.n_step, rep, drained)
        cold = _interleaved_us([fn for _, fn in sends], args.n_step, rep, drained, 0.01)
        rows += [(part, "frame", h / SENT_PER_STEP, c / SENT_PER_STEP)
                 for (part, _), h, c in zip(sends, hot, cold, strict=True)]

        def pc_recv() -> None:  # python-can reads the 8 waiting datagrams
            for _ in range(SENT_PER_STEP):
                rx.recv(0.1)

        reader = FrameReader(lambda: rx)
        reader.open()
        got: list[Any] = []

        def direct_recv() -> None:  # the daemon's drain of the 8 waiting datagrams
            reader._drain_udp(reader.udp, SENT_PER_STEP)  # type: ignore[arg-type]
            reader.take(1e12, got)
            got.clear()

        for part, fn in (("udp: python-can `bus.recv` (select, recvmsg, checked Message)",
                          pc_recv),
                         ("udp: direct drain of 8 (recvmsg, msgpack -> LogFrame, queue)",
                          direct_recv)):
            _, _, hot, cold = timed(part, "frame", fn, before=sent)
            rows.append((part, "frame", hot / SENT_PER_STEP, cold / SENT_PER_STEP))
        tx.shutdown()
        rx.shutdown()
    width = max(len(r[0]) for r in rows)
    print(f"CPU per call [us], this thread, median of {rep} rounds (python "
          f"{sys.version.split()[0]}): back to back ({n} calls) and once a step (a step's "
          f"calls after a 10 ms sleep, {args.n_step} steps)")
    print(f"{'part':<{width}}  {'per':>8}  {'b2b':>8}  {'a step':>8}")
    for part, per, hot, cold in rows:
        print(f"{part:<{width}}  {per:>8}  {hot:8.2f}  {cold:8.2f}")
    if args.loop:
        loop_us, wall_us = _raw_loop_us(args.n_step * 4)
        alone = _cpu_us(per_step(step_noenc, 1), args.n_step, rep, pause_s=0.01)
        print(f"the daemon's raw loop over a socket pair (steady circle, {args.n_step * 4} "
              f"steps of {wall_us:.0f} us): {loop_us:.1f} us of CPU a step; the step alone "
              f"once a step (decode, estimator, fill; no encoding) {alone:.1f} us: "
              f"{loop_us / alone:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
