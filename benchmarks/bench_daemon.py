"""The live daemon's latency, jitter and CPU over udp_multicast, on demand (root: it makes a
network namespace).

``tireforce run`` at 100 Hz as a real process in a private network namespace
(``tests/netns_driver.py``), fed the reference car's frames of a simulated drive at the
real rate, each 10 ms cycle of them in one burst LEAD_US before one of the daemon's
deadlines (so the last input of a step arrives just before it: the latency of the daemon,
not of the car's phase), a third process receiving the estimates, and, for the loaded run,
a fourth sending frames of other IDs so that the bus carries about 4,400 frames/s (a
saturated 500 kbit/s bus). All times on the one monotonic clock of the machine:

* latency: the last input frame of a step sent -> that step's TF_STATUS (its last frame)
  at the receiving socket (the kernel's stamp), p50 and p99 (target p99 <= 1 ms); it
  includes the LEAD_US the frames wait for their deadline;
* step jitter: TF_STATUS received - the step's deadline, p99 of its deviation from the
  median (target <= 0.5 ms); and the p99 deviation of the period from 10 ms;
* CPU: the daemon's user + system time over the fed span (target <= 3 % of one core);
* steal: the share of the machine's CPU time its hypervisor gave to others during the run
  (/proc/stat): on a shared virtual machine the latency's tail follows it.

Then the baseline (issue 16): the daemon (no file outputs) and the peer of
``benchmarks/live_peer.py`` (the loop a user would write with python-can and cantools
around the same estimator), each alone in a fresh namespace on the same unaligned feed
(the profile's frames at their real rate, unloaded), CPU per step run: the user + system
time from /proc/PID/stat over the feed divided by the steps it ran then (its TF_STATUS
frames at a receiver of their own: a loop that falls behind its 100 Hz runs fewer)
(``--pairs`` runs of each, alternating): medians, and the ratio peer/daemon.

``--rt`` runs the daemon of the latency runs under SCHED_FIFO (``chrt -f 50``), as a unit's
``CPUSchedulingPolicy=fifo`` would.

Usage: ``.venv/bin/python benchmarks/bench_daemon.py [--seconds 20] [--pairs 3] [--rt]``.
"""

from __future__ import annotations

import argparse
import bisect
import itertools
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from tireforce.can.input_frames import InputDecoder
from tireforce.config import load_config
from tireforce.replay import load_replay_profile
from tireforce.sim import simulate, write_log

REPO = Path(__file__).resolve().parent.parent
DRIVER = REPO / "tests" / "netns_driver.py"
CONFIG = REPO / "config" / "tireforce.yaml"
SCENARIO = "steady_circle"  # 30 s of drive
LEAD_US = 300
LOAD_FPS = 3700.0
"""Frames of other IDs per second; with the car's ~700 the bus carries about 4,400."""
ON_TIME_US = 1000
"""A step's latency is measured when its last input was sent at most LEAD_US + this before
its deadline; a burst the feeder sent later (held up on this 2-core machine) belongs to the
next step and is counted instead."""
DT_US = 10_000
STATUS_ID = 0x605


def _cpu_times() -> list[int]:
    """The machine's CPU times so far (/proc/stat's ``cpu`` line, in ticks)."""
    return [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]


def _steal_percent(before: list[int], after: list[int]) -> float:
    """The share of the CPUs' time the hypervisor gave to others between two readings (a
    virtual machine's vCPUs not running: every wake-up then waits)."""
    spent = [b - a for a, b in zip(before, after, strict=True)]
    return 100.0 * spent[7] / max(1, sum(spent[:8]))


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


def _measure(out: Path, profile_ids: frozenset[int]) -> dict[str, Any]:
    rows = (out / "daemon.csv").read_text().splitlines()[1:]
    steps = [round(float(r.split(",", 1)[0]) * 1e6) for r in rows]
    status = [int(t) for t, i, _ in (ln.split() for ln in
                                      (out / "received.txt").read_text().splitlines())
              if int(i) == STATUS_ID]
    sent = [(int(t), int(i)) for t, i in (ln.split() for ln in
                                          (out / "sent.txt").read_text().splitlines())]
    sends = sorted(t for t, i in sent if i in profile_ids)
    report = json.loads((out / "driver.json").read_text())
    first, last = sends[0], sends[-1]
    latency, offset = [], []
    late_inputs = 0
    arrival: dict[int, int] = {}
    for r in status:
        k = bisect.bisect_right(steps, r) - 1  # the step whose frames these are
        if k >= 0 and steps[k] not in arrival:
            arrival[steps[k]] = r
    for t in steps:
        if t not in arrival or not first <= t <= last + DT_US:
            continue
        offset.append((arrival[t] - t) / 1000)
        j = bisect.bisect_right(sends, t) - 1  # the last input sent before the deadline
        if j >= 0 and t - sends[j] <= LEAD_US + ON_TIME_US:
            latency.append((arrival[t] - sends[j]) / 1000)
        else:
            late_inputs += 1  # the feeder was held up: its burst missed this deadline
    median = statistics.median(offset)
    fed = [t for t in steps if first <= t <= last]
    periods = [(arrival[b] - arrival[a] - DT_US) / 1000
               for a, b in itertools.pairwise(fed) if a in arrival and b in arrival]
    result: dict[str, Any] = {
        "steps": len(fed), "late_inputs": late_inputs,
        "latency_p50_ms": _percentile(latency, 50),
        "latency_p99_ms": _percentile(latency, 99),
        "status_after_deadline_p50_ms": median,
        "status_after_deadline_p99_ms": _percentile(offset, 99),
        "jitter_p99_ms": _percentile([abs(x - median) for x in offset], 99),
        "period_jitter_p99_ms": _percentile([abs(p) for p in periods], 99),
        "cpu_percent": 100 * report["daemon_cpu_s"] / report["cpu_wall_s"],
        "bus_fps": 0.0,
    }
    load = out / "load.json"
    extra = json.loads(load.read_text()) if load.exists() else {"frames": 0, "seconds": 1.0}
    span_s = (last - first) / 1e6
    result["bus_fps"] = len(sent) / span_s + extra["frames"] / extra["seconds"]
    err = (out / "daemon.err").read_text().splitlines()
    result["daemon_totals"] = next((ln for ln in reversed(err) if "stopped (" in ln), "?")
    result["daemon_stats"] = [ln.split(" stats ", 1)[1] for ln in err if " stats " in ln]
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="fed span per run")
    parser.add_argument("--verbose", action="store_true", help="the daemon's statistics too")
    parser.add_argument("--pairs", type=int, default=3,
                        help="daemon/peer CPU runs of each (0: none)")
    parser.add_argument("--only-cpu", action="store_true",
                        help="only the daemon/peer CPU comparison")
    parser.add_argument("--nice", type=int, default=0,
                        help="the latency runs with the daemon at this nice value (as a unit's "
                             "Nice=; default 0)")
    parser.add_argument("--rt", action="store_true",
                        help="the latency runs with the daemon under SCHED_FIFO 50 (chrt -f)")
    args = parser.parse_args()
    unshare = shutil.which("unshare")
    probe = subprocess.run([unshare or "unshare", "-n", "true"],  # noqa: S603
                           capture_output=True, check=False) if unshare else None
    if probe is None or probe.returncode != 0:
        print("bench_daemon: cannot create a network namespace (unshare -n; needs root): "
              "not run")
        return 0
    config = load_config(CONFIG)
    profile_ids = InputDecoder(load_replay_profile(config), config.vehicle).frame_ids
    results = {}
    with tempfile.TemporaryDirectory(prefix="tireforce-bench-daemon-") as tmp:
        log_path = Path(tmp) / f"{SCENARIO}.log"
        write_log(simulate(SCENARIO, config), log_path)
        cpu: dict[str, list[float]] = {"daemon": [], "peer": []}
        steps: dict[str, list[int]] = {"daemon": [], "peer": []}
        for k in range(args.pairs):
            for who in ("daemon", "peer"):
                out = Path(tmp) / f"cpu_{who}_{k}.json"
                subprocess.run([unshare or "unshare", "-n", sys.executable, str(DRIVER),  # noqa: S603
                                "cpu", "--who", who, "--config", str(CONFIG), "--log",
                                str(log_path), "--out", str(out), "--seconds",
                                str(args.seconds)], check=True, timeout=args.seconds + 180)
                r = json.loads(out.read_text())
                if not 0 < r["steps"] <= r["wall_s"] * 1e6 / DT_US + 2:
                    raise SystemExit(f"{who}: {r['steps']} steps counted in {r['wall_s']} s")
                cpu[who].append(1e6 * r["cpu_s"] / r["steps"])  # CPU per step run
                steps[who].append(r["steps"])
        if args.pairs:
            d, p = statistics.median(cpu["daemon"]), statistics.median(cpu["peer"])
            print(f"CPU per step run over udp_multicast, unloaded, {args.pairs} runs of "
                  f"{args.seconds:g} s each: daemon {d:.0f} us "
                  f"({', '.join(f'{x:.0f}' for x in cpu['daemon'])}; steps "
                  f"{', '.join(str(x) for x in steps['daemon'])}), python-can + cantools "
                  f"peer {p:.0f} us ({', '.join(f'{x:.0f}' for x in cpu['peer'])}; steps "
                  f"{', '.join(str(x) for x in steps['peer'])}): "
                  f"peer/daemon {p / d:.2f}x (target >= 1.5x)")
        if args.only_cpu:
            return 0
        for name, load in (("loaded", LOAD_FPS), ("unloaded", 0.0)):
            out = Path(tmp) / name
            cmd = [unshare or "unshare", "-n", sys.executable, str(DRIVER), "run",
                   "--config", str(CONFIG), "--log", str(log_path), "--out", str(out),
                   "--seconds", str(args.seconds), "--align", "--lead-us", str(LEAD_US),
                   "--stats-interval", "5"]
            if load:
                cmd += ["--load-fps", str(load)]
            if args.rt:
                cmd.append("--rt")
            if args.nice:
                cmd += ["--nice", str(args.nice)]
            before = _cpu_times()
            subprocess.run(cmd, check=True, timeout=args.seconds + 120)  # noqa: S603
            results[name] = _measure(out, profile_ids)
            results[name]["steal_percent"] = _steal_percent(before, _cpu_times())
    loaded, unloaded = results["loaded"], results["unloaded"]
    print(f"tireforce run at 100 Hz over udp_multicast in a network namespace, {args.seconds:g} s"
          f" of {SCENARIO} per run; inputs in bursts {LEAD_US} us before the deadlines")
    print(f"{'':34}{'loaded':>16}{'unloaded':>16}{'target':>12}")
    lines = [
        ("bus [frames/s]", "bus_fps", "{:,.0f}", "~4,400"),
        ("steps measured", "steps", "{:.0f}", ""),
        ("  of which inputs came late", "late_inputs", "{:.0f}", ""),
        ("latency p50 [ms]", "latency_p50_ms", "{:.3f}", ""),
        ("latency p99 [ms]", "latency_p99_ms", "{:.3f}", "<= 1"),
        ("deadline -> status p50 [ms]", "status_after_deadline_p50_ms", "{:.3f}", ""),
        ("deadline -> status p99 [ms]", "status_after_deadline_p99_ms", "{:.3f}", ""),
        ("step jitter p99 [ms]", "jitter_p99_ms", "{:.3f}", "<= 0.5"),
        ("period jitter p99 [ms]", "period_jitter_p99_ms", "{:.3f}", ""),
        ("CPU [% of one core]", "cpu_percent", "{:.1f}", "<= 3"),
        ("steal [% of the CPUs' time]", "steal_percent", "{:.1f}", ""),
    ]
    for label, key, fmt, target in lines:
        print(f"{label:34}{fmt.format(loaded[key]):>16}{fmt.format(unloaded[key]):>16}"
              f"{target:>12}")
    for name, r in results.items():
        print(f"{name}: {r['daemon_totals'].split(': ', 1)[-1]}")
        if args.verbose:
            for line in r["daemon_stats"]:
                print(f"  {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
