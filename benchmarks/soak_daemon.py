"""Soak: an hour of bus time of a saturated 500 kbit/s bus through the live daemon, as fast
as the machine runs it, with memory, gc, queue and frame accounting.

What is real and what is simulated:

* **Real**: the daemon's step loop (:meth:`tireforce.daemon.service.Daemon.run`: schedule,
  fault handling, sending, statistics, ``--csv``/``--out-log``/``--in-log`` through
  :class:`~tireforce.daemon.steplogs.StepLogs`), the whole pipeline (decoder with its
  checks and counters, estimator, encoder), the reader's polled drain and bounded queue
  (:class:`~tireforce.daemon.reader.FrameReader`: stamp conversion and checks, drop-oldest
  queue) and python-can's receive path (``BusABC.recv`` with the daemon's software receive
  filters, one ``can.Message`` per frame, as ``udp_multicast`` makes them).
* **Simulated**: the clock (the schedule's sleep moves a simulated monotonic clock to the
  deadline at once, so an hour of steps runs back to back); the bus (:class:`SoakBus`: a
  python-can bus whose frames "arrive" when the simulated clock passes their bus time, each
  stamped with that time on the wall clock as a kernel would, readable through a real file
  descriptor); and, with it, no reader thread (the step's own drain, the same
  ``FrameReader._drain`` the thread runs, reads every frame: at most 256 a step, the bus
  brings about 43). Estimate frames are "sent" to the simulated bus (counted).
* **The load**: the reference car's frames of a simulated drive (``--scenario``, repeated
  back to back; about 610 frames/s: six messages at 100 Hz, one at 10 Hz) plus frames of 64
  other IDs (0x300-0x33F, 8 bytes, evenly spaced) filling the bus to ``--fps`` (4,300
  frames/s: a 500 kbit/s bus with 8-byte standard frames of about 115 bits each,
  stuffing included, is saturated at about 4,350/s). The receive filters pass only the
  profile's IDs, as they do on a live bus.

Measured every simulated minute: the resident set size (``/proc/self/statm``), the
collector's counts and collections per generation (``gc.get_count()``, ``gc.get_stats()``),
the objects it tracks (``gc.get_objects()``, by type, but the soak's own records; the
start-up's objects are frozen by the daemon), the receive queue's length. At the end:
every frame put on the bus accounted for: sent = filtered out by the receive filters +
received; received = fed + dropped by the full queue + left in the queue; fed = used +
flagged + rejected by cause + unknown, per message and in total (the daemon's counters and
the decoder's per-message counts).

Usage: ``nice .venv/bin/python benchmarks/soak_daemon.py [--bus-seconds 3600]
[--scenario mixed_drive] [--out-dir DIR] [--json FILE]`` (the outputs go to /dev/null
unless ``--out-dir``). A shortened run (five minutes of bus time) is in ``make test``
(``tests/test_soak.py``).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import socket
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import can

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from tireforce.config import load_config  # noqa: E402
from tireforce.daemon.notify import Notifier  # noqa: E402
from tireforce.daemon.options import RunOptions  # noqa: E402
from tireforce.daemon.service import Daemon  # noqa: E402
from tireforce.estimator.outputs import EstimatorOutputs  # noqa: E402
from tireforce.params import BusParams  # noqa: E402
from tireforce.replay import load_estimates_db, load_replay_profile  # noqa: E402
from tireforce.sim import simulate  # noqa: E402

CONFIG = REPO / "config" / "tireforce.yaml"
BACKGROUND_IDS = tuple(range(0x300, 0x340))
BUS_FPS = 4300.0
WARMUP_S = 300.0
"""Memory is compared from this much bus time on (the first allocations of every path
done, the caches filled)."""
SAMPLE_EVERY_S = 60.0
PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_bytes() -> int:
    with open("/proc/self/statm", encoding="ascii") as f:
        return int(f.read().split()[1]) * PAGE


class SimClock:
    """The simulated monotonic clock [us]: only a sleep moves it (at once, by the time
    asked), and the bus delivers what became due."""

    def __init__(self, start_us: int) -> None:
        self.now_us = start_us
        self.bus: SoakBus | None = None

    def clock(self) -> int:
        return self.now_us

    def sleep(self, seconds: float) -> None:
        self.now_us += max(1, round(seconds * 1e6))
        if self.bus is not None:
            self.bus.arrive(self.now_us)


class SoakBus(can.BusABC):
    """The simulated bus: one period of frames (``times_us`` from the start, ``ids``,
    ``data``) repeated back to back; a frame arrives when the clock passes its time, stamped
    with that time on the wall clock (as the kernel stamps a datagram). Readable (its file
    descriptor, a socket pair) while frames wait."""

    def __init__(self, times_us: list[int], ids: list[int], data: list[bytes],
                 period_us: int, start_us: int, wall_offset_us: int,
                 filters: Any) -> None:
        self.times_us, self.ids, self.data = times_us, ids, data
        self.period_us = period_us
        self.start_us = start_us
        self.wall_offset_us = wall_offset_us
        self.r, self.w = socket.socketpair()
        self.r.setblocking(False)
        self.pending: deque[tuple[int, int, bytes]] = deque()
        self.index = 0
        self.cycle = 0
        self.sent_by_id: dict[int, int] = {}
        """Frames put on the bus by ID (arrived at the daemon's socket)."""
        self.tx = 0
        self.filtered_out = 0
        """Frames python-can's receive filters (the daemon's) did not pass."""
        self.readable = False
        super().__init__(channel="soak", can_filters=filters)

    def arrive(self, now_us: int) -> None:
        """Every frame due by ``now_us`` to the socket."""
        times, n = self.times_us, len(self.times_us)
        sent = self.sent_by_id
        pending = self.pending
        while True:
            base = self.start_us + self.cycle * self.period_us
            i = self.index
            if i >= n:
                self.index = 0
                self.cycle += 1
                continue
            t = base + times[i]
            if t > now_us:
                break
            ident = self.ids[i]
            pending.append((t, ident, self.data[i]))
            sent[ident] = sent.get(ident, 0) + 1
            self.index = i + 1
        if pending and not self.readable:
            self.w.send(b"x")
            self.readable = True

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        pending = self.pending
        if not pending:
            if self.readable:
                self.r.recv(16)
                self.readable = False
            return None, False
        t_us, ident, data = pending.popleft()
        if not pending:
            self.r.recv(16)
            self.readable = False
        return can.Message(timestamp=(t_us + self.wall_offset_us) / 1e6, arbitration_id=ident,
                           data=data, is_extended_id=False), False

    def _matches_filters(self, msg: can.Message) -> bool:
        ok = super()._matches_filters(msg)
        if not ok:
            self.filtered_out += 1
        return ok

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.tx += 1

    def fileno(self) -> int:
        return self.r.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self.r.close()
        self.w.close()


def _tracked(samples: list[dict[str, Any]]) -> dict[str, int]:
    """The objects the collector tracks (the unfrozen ones) by type, but the soak's own
    records (``samples``, what they hold, and this function's frame)."""
    own = {id(samples)}
    for sample in samples:
        own.update(id(v) for v in sample.values())
        own.add(id(sample))
    counts: dict[str, int] = {}
    for obj in gc.get_objects():
        if id(obj) in own:
            continue
        name = type(obj).__name__
        counts[name] = counts.get(name, 0) + 1
    return counts


def one_period(scenario: str, fps: float) -> tuple[list[int], list[int], list[bytes], int]:
    """One period of the load: the scenario's frames and the background, in time order."""
    config = load_config(CONFIG)
    frames = simulate(scenario, config).frames
    t0 = frames[0][0]
    period_us = (int((frames[-1][0] - t0) * 100) + 1) * 10_000  # whole 10 ms cycles
    merged = [(round((f[0] - t0) * 1e6), f[1], bytes(f[3])) for f in frames]
    background = max(0.0, fps - len(frames) / (period_us / 1e6))
    n_bg = int(background * period_us / 1e6)
    for k in range(n_bg):
        ident = BACKGROUND_IDS[k % len(BACKGROUND_IDS)]
        merged.append((int(k * period_us / n_bg) + 37, ident,
                       bytes((k + j) & 0xFF for j in range(8))))
    merged.sort(key=lambda f: f[0])
    return [f[0] for f in merged], [f[1] for f in merged], [f[2] for f in merged], period_us


def soak(bus_seconds: float, scenario: str = "mixed_drive", fps: float = BUS_FPS,
         out_dir: Path | None = None, warmup_s: float = WARMUP_S,
         sample_every_s: float = SAMPLE_EVERY_S) -> dict[str, Any]:
    """Run the soak; the figures as a dict (see the module docstring)."""
    config = load_config(CONFIG)
    profile = load_replay_profile(config)
    db = load_estimates_db(config)
    times_us, ids, data, period_us = one_period(scenario, fps)
    null = Path(os.devnull)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    paths = {name: (out_dir / name if out_dir is not None else null)
             for name in ("soak.csv", "soak.log", "in.log")}
    options = RunOptions(bus=BusParams("soak", "soak"), csv_path=paths["soak.csv"],
                         out_log_path=paths["soak.log"], in_log_path=paths["in.log"],
                         stats_interval_s=60.0)
    start_us = 1_000_000_000
    clock = SimClock(start_us)
    wall_offset_us = (time.time_ns() - time.monotonic_ns()) // 1000
    holder: dict[str, SoakBus] = {}

    def opener() -> can.BusABC:
        bus = SoakBus(times_us, ids, data, period_us, start_us, wall_offset_us,
                      daemon.filters)
        clock.bus = bus
        holder["bus"] = bus
        return bus

    steps_per_sample = max(1, round(sample_every_s * config.tuning.sample_rate_hz))
    total_steps = round(bus_seconds * config.tuning.sample_rate_hz)
    samples: list[dict[str, Any]] = []
    state = {"k": 0, "max_queue": 0}
    wall0 = time.perf_counter()

    def on_step(out: EstimatorOutputs) -> None:
        k = state["k"] = state["k"] + 1
        queued = len(daemon.reader.queue)
        state["max_queue"] = max(state["max_queue"], queued)
        if k % steps_per_sample == 0 or k >= total_steps:
            stats = gc.get_stats()
            tracked = _tracked(samples)
            samples.append({
                "bus_s": k / config.tuning.sample_rate_hz,
                "wall_s": time.perf_counter() - wall0,
                "rss": rss_bytes(),
                "gc_count": list(gc.get_count()),
                "gc_collections": [s["collections"] for s in stats],
                "gc_objects": sum(tracked.values()),
                "gc_types": tracked,
                "queue": queued,
            })
        if k >= total_steps:
            daemon.request_stop("soak done")

    daemon = Daemon(config, profile, db, options, Notifier(None), opener=opener,
                    on_step=on_step, clock_us=clock.clock, sleep_s=clock.sleep,
                    reader_thread=False)
    counters = daemon.run()
    wall_s = time.perf_counter() - wall0
    bus = holder["bus"]
    reader = daemon.reader
    decoder = daemon.pipeline.decoder
    sent_total = sum(bus.sent_by_id.values())
    profile_ids = set(decoder.frame_ids) if hasattr(decoder, "frame_ids") else set()
    passed = sum(n for i, n in bus.sent_by_id.items() if i in profile_ids)
    in_bus = len(bus.pending)
    fed_by_message = dict(counters.by_message)
    unknown = sum(decoder.unknown.values())
    per_message: dict[str, dict[str, int]] = {}
    for dec in decoder.messages.values():
        counts = {"used": dec.used, "flagged": dec.flagged, **{k: v for k, v in
                                                               dec.counts.items() if v}}
        per_message[dec.name] = counts
    warm = [s for s in samples if s["bus_s"] >= warmup_s] or samples[-1:]
    first, last = warm[0], samples[-1]
    return {
        "bus_seconds": counters.steps / config.tuning.sample_rate_hz,
        "wall_seconds": wall_s,
        "scenario": scenario,
        "steps": counters.steps,
        "skipped_steps": counters.skipped_steps,
        "frames_on_bus": sent_total,
        "frames_per_bus_second": sent_total / (counters.steps / config.tuning.sample_rate_hz),
        "filtered_out": bus.filtered_out,
        "profile_frames_on_bus": passed,
        "left_in_bus": in_bus,
        "received": counters.frames_received,
        "fed": counters.frames_fed,
        "queue_dropped": counters.queue_dropped,
        "left_in_queue": len(reader.queue),
        "fed_by_message": fed_by_message,
        "unknown": unknown,
        "per_message": per_message,
        "rejected": counters.frames_rejected,
        "restamped": counters.restamped,
        "reordered": counters.reordered,
        "tx_frames": counters.tx_frames,
        "tx_on_bus": bus.tx,
        "tx_dropped": counters.tx_dropped,
        "write_errors": counters.write_errors,
        "queue_max": state["max_queue"],
        "queue_size": reader.queue_size,
        "rss_warm": first["rss"],
        "rss_end": last["rss"],
        "rss_growth": last["rss"] - first["rss"],
        "rss_max_after_warmup": max(s["rss"] for s in warm),
        "gc_objects_warm": first["gc_objects"],
        "gc_objects_end": last["gc_objects"],
        "gc_types_growth": {k: v - first["gc_types"].get(k, 0)
                            for k, v in last["gc_types"].items()
                            if v != first["gc_types"].get(k, 0)},
        "gc_collections_warm": first["gc_collections"],
        "gc_collections_end": last["gc_collections"],
        "samples": samples,
        "sent_by_id": {hex(k): v for k, v in sorted(bus.sent_by_id.items())},
    }


def accounting_problems(r: dict[str, Any]) -> list[str]:
    """Every frame accounted for (module docstring); the equations that do not hold."""
    problems = []
    if r["profile_frames_on_bus"] != r["received"] + r["left_in_bus"]:
        problems.append("the profile's frames on the bus != received + left in the bus")
    if r["frames_on_bus"] != r["filtered_out"] + r["received"] + r["left_in_bus"]:
        problems.append("frames on the bus != filtered out + received + left in the bus")
    if r["received"] != r["fed"] + r["queue_dropped"] + r["left_in_queue"]:
        problems.append("received != fed + queue drops + left in the queue")
    by_cause = sum(sum(c.values()) for c in r["per_message"].values())
    if r["fed"] != by_cause + r["unknown"]:
        problems.append(f"fed {r['fed']} != used + flagged + rejected by cause "
                        f"{by_cause} + unknown {r['unknown']}")
    if r["fed"] != sum(r["fed_by_message"].values()) + r["unknown"]:
        problems.append("fed != the sum of the per-message counts")
    if r["tx_frames"] != r["tx_on_bus"] or r["tx_frames"] != 8 * r["steps"]:
        problems.append("estimate frames sent != 6 a step")
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bus-seconds", type=float, default=3600.0)
    parser.add_argument("--scenario", default="mixed_drive")
    parser.add_argument("--fps", type=float, default=BUS_FPS)
    parser.add_argument("--out-dir", type=Path)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    r = soak(args.bus_seconds, args.scenario, args.fps, args.out_dir)
    if args.json:
        args.json.write_text(json.dumps(r, indent=1))
    mb = 1024 * 1024
    print(f"soak: {r['bus_seconds']:.0f} s of bus time ({r['scenario']} + background, "
          f"{r['frames_per_bus_second']:,.0f} frames/s) in {r['wall_seconds']:.0f} s")
    print(f"  frames on the bus {r['frames_on_bus']:,}: filtered out {r['filtered_out']:,}, "
          f"received {r['received']:,} (fed {r['fed']:,}, queue drops {r['queue_dropped']}, "
          f"left in queue {r['left_in_queue']}), left in the bus {r['left_in_bus']}")
    for name, counts in r["per_message"].items():
        print(f"    {name}: " + ", ".join(f"{k} {v:,}" for k, v in counts.items()))
    print(f"  steps {r['steps']:,} (skipped {r['skipped_steps']}), estimate frames sent "
          f"{r['tx_frames']:,}, write errors {r['write_errors']}")
    print(f"  RSS {r['rss_warm'] / mb:.2f} MB after warm-up ({WARMUP_S:.0f} s) -> "
          f"{r['rss_end'] / mb:.2f} MB at the end: growth {r['rss_growth'] / 1024:+.0f} KiB "
          f"(max {r['rss_max_after_warmup'] / mb:.2f} MB)")
    print(f"  gc: tracked objects {r['gc_objects_warm']:,} -> {r['gc_objects_end']:,}; "
          f"collections per generation {r['gc_collections_warm']} -> "
          f"{r['gc_collections_end']}")
    print(f"  receive queue: at most {r['queue_max']} frames after a step's take (bounded "
          f"at {r['queue_size']})")
    problems = accounting_problems(r)
    print("  accounting: " + ("every frame accounted for" if not problems
                              else "; ".join(problems)))
    ok = not problems and r["rss_growth"] <= mb
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
