"""The daemon across processes on python-can's ``udp_multicast`` bus, as on a bench.

Run inside a private network namespace (``unshare -n``): ``run`` brings the loopback up,
routes IPv4 multicast over it, and starts ``tireforce run`` as a real subprocess, a
receiver of its estimate frames and, once the daemon steps, a feeder of a candump log at the
real rate (optionally a load generator of other IDs, for the benchmark); then SIGTERM to the
daemon, and a JSON report. ``feed``, ``receive`` and ``load`` are those peer processes.
Used by ``tests/test_daemon_netns.py`` and ``benchmarks/bench_daemon.py``; no traffic
leaves the namespace (hop limit 1, the only route is the loopback).

Files in ``--out DIR``: ``daemon.csv``, ``daemon.log`` (the out-log), ``daemon.err``,
``received.txt`` (receiver: ``mono_us id hexdata`` per estimate frame), ``sent.txt``
(feeder: ``mono_us id`` per frame, with ``--align``), ``feeder.json``, ``load.json`` (with
``--load-fps``), ``driver.json`` (exit codes, the SIGTERM time, the daemon's CPU time).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

GROUP = "239.74.163.2"
"""python-can's default IPv4 group (administratively scoped); hop limit 1."""
ESTIMATE_IDS = (0x600, 0x601, 0x602, 0x603, 0x604, 0x605, 0x606, 0x607)
STATUS_ID = 0x605
"""TF_STATUS: the last frame of every step."""
LOAD_IDS = tuple(range(0x300, 0x340))
"""The load generator's IDs: none of the profile's, none of the estimates'."""
_stop = False


def _on_term(signum: int, frame: object) -> None:
    global _stop  # noqa: PLW0603 -- the signal handler's flag
    _stop = True


def mono_us() -> int:
    return time.monotonic_ns() // 1000


# -- peers --------------------------------------------------------------------------------


def receive(args: argparse.Namespace) -> int:
    """Write every estimate frame with the time it reached this process's socket (the
    kernel's stamp, moved to the monotonic clock: not delayed by this process) until
    SIGTERM."""
    from tireforce.bus import open_bus

    signal.signal(signal.SIGTERM, _on_term)
    filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in ESTIMATE_IDS]
    lines = []
    offset_us = (time.time_ns() - time.monotonic_ns()) // 1000
    with open_bus("udp_multicast", args.channel, filters=filters, where="receiver") as bus:
        Path(args.ready).touch()
        while not _stop:
            msg = bus.recv(0.05)
            if msg is not None:
                t_us = round(msg.timestamp * 1e6) - offset_us
                lines.append(f"{t_us} {msg.arbitration_id} {bytes(msg.data).hex()}\n")
    Path(args.out).write_text("".join(lines))
    return 0


def _first_step_s(csv: Path, timeout_s: float) -> float:
    """The daemon's first step time (its CSV's first row), waiting for it."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if csv.exists():
            rows = csv.read_text().splitlines()
            if len(rows) >= 2:
                return float(rows[1].split(",", 1)[0])
        time.sleep(0.01)
    raise SystemExit(f"no step in {csv} after {timeout_s} s")


def feed(args: argparse.Namespace) -> int:
    """The frames of a candump log at their real rate: each frame at mono0 + (t - t0); with
    ``--align-csv`` each 10 ms cycle of frames in one burst ``--lead-us`` before one of the
    daemon's deadlines (the benchmark: the last input of a step arrives just before it)."""
    import can

    from tireforce.bus import frame_to_message, open_bus
    from tireforce.logs.readers import iter_log

    frames = [f for f in iter_log(Path(args.log), lambda bad: None)]
    t_first = frames[0][0]
    frames = [f for f in frames if f[0] < t_first + args.seconds]
    messages = [frame_to_message(f) for f in frames]
    dt_us = 10_000
    if args.align_csv:
        t0_us = round(_first_step_s(Path(args.align_csv), 20.0) * 1e6)
        k0 = (mono_us() + 200_000 - t0_us) // dt_us + 1
        base_us = t0_us + k0 * dt_us - args.lead_us
        due = [base_us + int((f[0] - t_first) * 100) * dt_us for f in frames]
    else:
        base_us = mono_us() + 100_000
        due = [base_us + round((f[0] - t_first) * 1e6) for f in frames]
    sent_us = [0] * len(frames)
    with open_bus("udp_multicast", args.channel, where="feeder") as bus:
        if not args.align_csv:  # the schedule from now: the bus is open
            base_us = mono_us() + 100_000
            due = [base_us + round((f[0] - t_first) * 1e6) for f in frames]
        if args.ready:  # the driver times its faults from the first frame's time
            Path(args.ready).write_text(str(base_us))
        send = bus.send
        spin_s = 0.0003 if args.align_csv else 0.0  # the bursts' time to the microsecond
        for i, msg in enumerate(messages):
            wait = (due[i] - mono_us()) / 1e6
            if wait > spin_s:
                time.sleep(wait - spin_s)
            while spin_s and mono_us() < due[i]:
                pass
            try:
                send(msg, 0.01)
            except can.CanError:
                continue
            sent_us[i] = mono_us()
    Path(args.report).write_text(json.dumps({
        "mono0_us": base_us, "sim0_s": t_first, "frames": len(frames),
        "first_sent_us": sent_us[0], "last_sent_us": sent_us[-1]}))
    if args.record_sends:
        Path(args.record_sends).write_text("".join(
            f"{s} {f[1]}\n" for s, f in zip(sent_us, frames, strict=True) if s))
    return 0


def load(args: argparse.Namespace) -> int:
    """Frames of other IDs at ``--fps`` until SIGTERM, 8 random bytes each, in 1 ms slots."""
    from tireforce.bus import open_bus

    signal.signal(signal.SIGTERM, _on_term)
    import can

    rng = random.Random(1)  # noqa: S311 -- filler bytes, not secrets
    messages = [can.Message(arbitration_id=i, data=rng.randbytes(8), is_extended_id=False)
                for i in LOAD_IDS]
    per_ms = args.fps / 1000.0
    with open_bus("udp_multicast", args.channel, where="load") as bus:
        start = mono_us()
        n = 0
        while not _stop:
            target = int((mono_us() - start) / 1000.0 * per_ms)
            while n < target:
                bus.send(messages[n % len(messages)], 0.01)
                n += 1
            time.sleep(0.001)
        span_s = (mono_us() - start) / 1e6
    if args.report:
        Path(args.report).write_text(json.dumps({"frames": n, "seconds": span_s}))
    return 0


def receive_robust(args: argparse.Namespace) -> int:
    """``receive`` that survives its bus: a read that raises (its socket destroyed) reopens
    it (every 50 ms until it opens); the estimate frames, with the kernel's stamp on the
    monotonic clock, and the reopenings, until SIGTERM."""
    import can

    from tireforce.bus import BusError, open_bus

    signal.signal(signal.SIGTERM, _on_term)
    filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in ESTIMATE_IDS]
    lines = []
    reopened = 0
    offset_us = (time.time_ns() - time.monotonic_ns()) // 1000
    bus = open_bus("udp_multicast", args.channel, filters=filters, where="receiver")
    Path(args.ready).touch()
    while not _stop:
        try:
            msg = bus.recv(0.05)
        except (can.CanError, OSError):
            bus.shutdown()
            while not _stop:
                try:
                    bus = open_bus("udp_multicast", args.channel, filters=filters,
                                   where="receiver")
                    reopened += 1
                    break
                except BusError:
                    time.sleep(0.05)
            continue
        if msg is not None:
            t_us = round(msg.timestamp * 1e6) - offset_us
            lines.append(f"{t_us} {msg.arbitration_id} {bytes(msg.data).hex()}\n")
    bus.shutdown()
    Path(args.out).write_text("".join(lines))
    Path(args.out + ".json").write_text(json.dumps({"reopened": reopened}))
    return 0


# -- the driver ---------------------------------------------------------------------------


def _network() -> None:
    ip = shutil.which("ip")
    if ip is None:
        raise SystemExit("no 'ip' command (iproute2)")
    subprocess.run([ip, "link", "set", "lo", "up"], check=True)
    subprocess.run([ip, "route", "add", "224.0.0.0/4", "dev", "lo"], check=True)


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait_for(path: Path, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while not path.exists():
        if time.monotonic() > end:
            raise SystemExit(f"{path} did not appear in {timeout_s} s")
        time.sleep(0.01)


def run(args: argparse.Namespace) -> int:
    _network()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    me = [sys.executable, str(Path(__file__).resolve())]
    report: dict[str, Any] = {}
    receiver = subprocess.Popen([*me, "receive", "--channel", GROUP, "--out",
                                 str(out / "received.txt"), "--ready", str(out / "rx.ready")])
    _wait_for(out / "rx.ready", 20.0)
    loader = None
    if args.load_fps:
        loader = subprocess.Popen([*me, "load", "--channel", GROUP, "--fps",
                                   str(args.load_fps), "--report", str(out / "load.json")])
    with (out / "daemon.err").open("w") as err:
        rt = [shutil.which("chrt") or "chrt", "-f", "50"] if args.rt else []
        if args.nice:
            rt = [shutil.which("nice") or "nice", "-n", str(args.nice), *rt]
        daemon = subprocess.Popen(
            [*rt, sys.executable, "-m", "tireforce.cli", "run", "--config", args.config,
             "--interface", "udp_multicast", "--channel", GROUP, "--csv",
             str(out / "daemon.csv"), "--out-log", str(out / "daemon.log"),
             "--stats-interval", str(args.stats_interval), "--log-level", "INFO"],
            stderr=err)
        report["daemon_started_us"] = mono_us()
        _first_step_s(out / "daemon.csv", 30.0)
        feeder_cmd = [*me, "feed", "--log", args.log, "--channel", GROUP, "--seconds",
                      str(args.seconds), "--report", str(out / "feeder.json")]
        if args.align:
            feeder_cmd += ["--align-csv", str(out / "daemon.csv"), "--lead-us",
                           str(args.lead_us), "--record-sends", str(out / "sent.txt")]
        cpu0 = _cpu_s(daemon.pid)
        t_cpu0 = time.monotonic()
        feeder = subprocess.run(feeder_cmd, check=False, timeout=args.seconds + 60)
        report["feeder_rc"] = feeder.returncode
        time.sleep(args.tail_s)
        report["daemon_cpu_s"] = _cpu_s(daemon.pid) - cpu0
        report["cpu_wall_s"] = time.monotonic() - t_cpu0
        report["sigterm_us"] = mono_us()
        daemon.send_signal(signal.SIGTERM)
        try:
            report["daemon_rc"] = daemon.wait(timeout=20.0)
        except subprocess.TimeoutExpired:
            daemon.kill()
            report["daemon_rc"] = "killed after 20 s"
        report["daemon_exited_us"] = mono_us()
    if loader is not None:
        loader.send_signal(signal.SIGTERM)
        report["load_rc"] = loader.wait(timeout=20.0)
    time.sleep(0.1)
    receiver.send_signal(signal.SIGTERM)
    report["receiver_rc"] = receiver.wait(timeout=20.0)
    (out / "driver.json").write_text(json.dumps(report))
    return 0


def cpu(args: argparse.Namespace) -> int:
    """The CPU of one live loop over the fed span (issue 16's comparison): ``--who daemon``
    (``tireforce run``, no file outputs) or ``peer`` (``benchmarks/live_peer.py``), started,
    given ``--warm-s`` to settle, fed the log at its real rate for ``--seconds``; its user +
    system time from /proc/PID/stat over the feed and the steps it ran then (its TF_STATUS
    frames at a receiver of their own), to ``--out`` as JSON."""
    _network()
    out = Path(args.out)
    me = [sys.executable, str(Path(__file__).resolve())]
    repo = Path(__file__).resolve().parent.parent
    received = out.with_suffix(".received.txt")
    ready = out.with_suffix(".rx.ready")
    receiver = subprocess.Popen([*me, "receive", "--channel", GROUP, "--out", str(received),
                                 "--ready", str(ready)])
    _wait_for(ready, 20.0)
    if args.who == "daemon":
        cmd = [sys.executable, "-m", "tireforce.cli", "run", "--config", args.config,
               "--interface", "udp_multicast", "--channel", GROUP, "--stats-interval", "3600",
               "--force"]
    else:
        cmd = [sys.executable, str(repo / "benchmarks" / "live_peer.py"), "--config",
               args.config, "--interface", "udp_multicast", "--channel", GROUP, "--seconds",
               "3600", "--out", str(out.with_suffix(".peer.json"))]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(args.warm_s)
        cpu0, t0 = _cpu_s(proc.pid), mono_us()
        subprocess.run([*me, "feed", "--log", args.log, "--channel", GROUP, "--seconds",
                        str(args.seconds), "--report", str(out.with_suffix(".feed.json"))],
                       check=True, timeout=args.seconds + 60)
        cpu1, t1 = _cpu_s(proc.pid), mono_us()
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20.0)
        except subprocess.TimeoutExpired:
            proc.kill()
        receiver.send_signal(signal.SIGTERM)
        receiver.wait(timeout=20.0)
    steps = sum(1 for ln in received.read_text().splitlines()
                if int(ln.split()[1]) == STATUS_ID and t0 <= int(ln.split()[0]) <= t1)
    out.write_text(json.dumps({"cpu_s": cpu1 - cpu0, "wall_s": (t1 - t0) / 1e6,
                               "steps": steps}))
    return 0


def _udp_inodes(ss: str, *extra: str) -> set[str]:
    out = subprocess.run([ss, *extra, "-u", "-a", "-n", "-e"], capture_output=True, text=True,
                         check=True).stdout
    return {w for line in out.splitlines() for w in line.split() if w.startswith("ino:")}


def _kill_udp_sockets() -> int:
    """Destroy every UDP socket the namespace has now (``ss -K``, the kernel's SOCK_DESTROY:
    a blocked or later read fails with ECONNABORTED, as when a device goes away). ss takes
    one of several sockets on a port per call: it is called until those are gone (not the
    ones opened since). Returns how many."""
    ss = shutil.which("ss")
    if ss is None:
        raise SystemExit("no 'ss' command (iproute2)")
    present = _udp_inodes(ss)
    for _ in range(10 * len(present) + 10):
        if not present & _udp_inodes(ss):
            break
        _udp_inodes(ss, "-K")
    return len(present)


def _fill(path: Path) -> int:
    """Write zeros to ``path`` until the file system is full (ENOSPC); the bytes written."""
    written = 0
    block = bytes(65536)
    with path.open("wb", buffering=0) as f:
        while True:
            try:
                n = f.write(block)
            except OSError:
                break
            if not n:
                break
            written += n
    return written


def faults(args: argparse.Namespace) -> int:
    """The daemon through the bus disappearing twice and a full disk, as a subprocess fed at
    the real rate, its frames received by a third process (``receive-robust``):

    * at ``--down-s`` after the feeding starts, the loopback goes down (its routes with it,
      the multicast one too): every send fails (ENETUNREACH), no datagram arrives, no bus
      can be opened; at ``--up-s`` it comes back up and the route is added again;
    * at ``--kill-s`` every UDP socket of the namespace is destroyed (``ss -K``): reads fail
      with ECONNABORTED, a new socket opens at once;
    * with ``--tmpfs-kb`` (run under ``unshare -n -m``) the outputs are on a tmpfs of that
      size, filled up at ``--fill-s`` (ENOSPC for every later write).

    The report (``driver.json``) has the times of each event on the monotonic clock."""
    _network()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    logs = out
    if args.tmpfs_kb:
        logs = out / "tmpfs"
        logs.mkdir(exist_ok=True)
        subprocess.run([shutil.which("mount") or "/bin/mount", "-t", "tmpfs", "-o",
                        f"size={args.tmpfs_kb}k", "tmpfs", str(logs)], check=True)
    ip = shutil.which("ip") or "ip"
    me = [sys.executable, str(Path(__file__).resolve())]
    report: dict[str, Any] = {}
    receiver = subprocess.Popen([*me, "receive-robust", "--channel", GROUP, "--out",
                                 str(out / "received.txt"), "--ready", str(out / "rx.ready")])
    _wait_for(out / "rx.ready", 20.0)
    try:
        with (out / "daemon.err").open("w") as err:
            daemon = subprocess.Popen(
                [sys.executable, "-m", "tireforce.cli", "run", "--config", args.config,
                 "--interface", "udp_multicast", "--channel", GROUP, "--csv",
                 str(logs / "daemon.csv"), "--out-log", str(logs / "daemon.log"),
                 "--in-log", str(logs / "in.log"), "--stats-interval",
                 str(args.stats_interval), "--log-level", "INFO"], stderr=err)
            _first_step_s(logs / "daemon.csv", 30.0)
            feeder = subprocess.Popen([*me, "feed", "--log", args.log, "--channel", GROUP,
                                       "--seconds", str(args.seconds), "--report",
                                       str(out / "feeder.json"), "--ready",
                                       str(out / "feeder.ready")])
            # The faults are timed from the feeder's first frame, not from its start: a
            # loaded machine takes over a second to start it (python, numpy, the log), and
            # a fault before its bus is open would leave the daemon without inputs.
            _wait_for(out / "feeder.ready", 60.0)
            start = int((out / "feeder.ready").read_text())
            report["feed_start_us"] = start
            events = sorted([(args.down_s, "down"), (args.up_s, "up"), (args.kill_s, "kill")]
                            + ([(args.fill_s, "fill")] if args.tmpfs_kb else []))
            for at_s, what in events:
                wait = (start + at_s * 1e6 - mono_us()) / 1e6
                if wait > 0:
                    time.sleep(wait)
                report[f"{what}_us"] = mono_us()
                if what == "down":
                    subprocess.run([ip, "link", "set", "lo", "down"], check=True)
                elif what == "up":
                    subprocess.run([ip, "link", "set", "lo", "up"], check=True)
                    subprocess.run([ip, "route", "add", "224.0.0.0/4", "dev", "lo"],
                                   check=True)
                elif what == "kill":
                    report["killed_sockets"] = _kill_udp_sockets()
                else:
                    report["filled_bytes"] = _fill(logs / "filler")
                report[f"{what}_done_us"] = mono_us()
            report["feeder_rc"] = feeder.wait(timeout=args.seconds + 60)
            time.sleep(args.tail_s)
            report["sigterm_us"] = mono_us()
            daemon.send_signal(signal.SIGTERM)
            try:
                report["daemon_rc"] = daemon.wait(timeout=20.0)
            except subprocess.TimeoutExpired:
                daemon.kill()
                report["daemon_rc"] = "killed after 20 s"
        time.sleep(0.1)
        receiver.send_signal(signal.SIGTERM)
        report["receiver_rc"] = receiver.wait(timeout=20.0)
    finally:
        if args.tmpfs_kb:
            for name in ("daemon.csv", "daemon.log", "in.log"):
                if (logs / name).exists():
                    shutil.copy(logs / name, out / name)
            subprocess.run([shutil.which("umount") or "/bin/umount", str(logs)], check=False)
    (out / "driver.json").write_text(json.dumps(report))
    return 0


def main() -> int:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("--config", required=True)
    r.add_argument("--log", required=True, help="the candump log the feeder sends")
    r.add_argument("--out", required=True)
    r.add_argument("--seconds", type=float, default=3.0)
    r.add_argument("--tail-s", type=float, default=0.3,
                   help="how long the daemon runs on after the feeder's last frame")
    r.add_argument("--stats-interval", type=float, default=1.0)
    r.add_argument("--load-fps", type=float, default=0.0)
    r.add_argument("--align", action="store_true")
    r.add_argument("--lead-us", type=int, default=300)
    r.add_argument("--rt", action="store_true", help="the daemon under SCHED_FIFO 50 (chrt)")
    r.add_argument("--nice", type=int, default=0, help="the daemon's nice value (nice -n)")
    f = sub.add_parser("feed")
    f.add_argument("--log", required=True)
    f.add_argument("--channel", required=True)
    f.add_argument("--seconds", type=float, required=True)
    f.add_argument("--report", required=True)
    f.add_argument("--align-csv")
    f.add_argument("--lead-us", type=int, default=300)
    f.add_argument("--record-sends")
    f.add_argument("--ready")
    rc = sub.add_parser("receive")
    rc.add_argument("--channel", required=True)
    rc.add_argument("--out", required=True)
    rc.add_argument("--ready", required=True)
    ld = sub.add_parser("load")
    ld.add_argument("--channel", required=True)
    ld.add_argument("--fps", type=float, required=True)
    ld.add_argument("--report")
    cp = sub.add_parser("cpu")
    cp.add_argument("--who", choices=("daemon", "peer"), required=True)
    cp.add_argument("--config", required=True)
    cp.add_argument("--log", required=True)
    cp.add_argument("--out", required=True)
    cp.add_argument("--seconds", type=float, default=20.0)
    cp.add_argument("--warm-s", type=float, default=3.0)
    fa = sub.add_parser("faults")
    fa.add_argument("--config", required=True)
    fa.add_argument("--log", required=True, help="the candump log the feeder sends")
    fa.add_argument("--out", required=True)
    fa.add_argument("--seconds", type=float, default=6.0)
    fa.add_argument("--down-s", type=float, default=1.0)
    fa.add_argument("--up-s", type=float, default=2.0)
    fa.add_argument("--kill-s", type=float, default=3.5)
    fa.add_argument("--fill-s", type=float, default=4.5)
    fa.add_argument("--tmpfs-kb", type=int, default=0)
    fa.add_argument("--tail-s", type=float, default=0.5)
    fa.add_argument("--stats-interval", type=float, default=0.5)
    rr = sub.add_parser("receive-robust")
    rr.add_argument("--channel", required=True)
    rr.add_argument("--out", required=True)
    rr.add_argument("--ready", required=True)
    args = parser.parse_args()
    return {"run": run, "feed": feed, "receive": receive, "load": load, "faults": faults,
            "cpu": cpu,
            "receive-robust": receive_robust}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
