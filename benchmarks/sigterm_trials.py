"""SIGTERM at random moments of ``tireforce replay`` and of ``tireforce run``, each a real
process, with every output checked to its last byte.

* **replay**: ``tireforce replay LOG --csv --out-log`` of a simulated drive (the lane
  change repeated back to back to ``--log-seconds`` of log time, so a replay runs about a
  second), SIGTERM a uniformly random time after its CSV appears (0 to 1.2 times a full
  replay's duration: some trials end before the signal). Expected: exit 0, with "stopped
  by SIGTERM" on stderr when it was cut short (complete outputs), without when it had
  finished; the summary's ``steps N`` equals the CSV's rows and the out-log's steps (6
  frames each, the same times); every line complete; no traceback.
* **run**: ``tireforce run`` on ``udp_multicast`` inside a private network namespace
  (``unshare -n``; nothing leaves it) with ``--csv``, ``--out-log`` and ``--in-log``, fed
  the reference car's frames at the real rate by this process, SIGTERM a uniformly random
  time (0 to ``--daemon-window`` s) after its CSV appears (from opening its outputs and the
  bus, through the first step, to steady stepping). Expected: exit 0; ``stopped
  (SIGTERM)`` with ``steps N ... fed M``; the CSV has N rows, the out-log 6 N frames at the
  same times, the in-log M frames; every line complete; no traceback.

The window starts when the CSV exists because the signal handlers are installed before
the outputs are opened: a SIGTERM before that (while Python imports) ends the process by
the default action, before it has written anything.

Usage: ``nice .venv/bin/python benchmarks/sigterm_trials.py [--replay 50] [--daemon 50]
[--seed 1] [--json FILE]`` (root, for the namespace; ``--daemon 0`` without). A short run
(a few trials of each) is in ``make test`` (``tests/test_sigterm.py``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

import can  # noqa: E402

from tireforce.bus import frame_to_message, open_bus  # noqa: E402
from tireforce.config import load_config  # noqa: E402
from tireforce.logs.writer import CandumpWriter  # noqa: E402
from tireforce.replay import CSV_COLUMNS  # noqa: E402
from tireforce.sim import simulate  # noqa: E402

CONFIG = REPO / "config" / "tireforce.yaml"
GROUP = "239.74.163.2"
CSV_FIELDS = len(CSV_COLUMNS)
CANDUMP_LINE = re.compile(r"^\((\d+\.\d{6})\) \w+ [0-9A-F]{3,8}#[0-9A-F]*( [RT])?$")


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID")}
    env["PYTHONPATH"] = str(REPO / "src") + os.pathsep + env.get("PYTHONPATH", "")
    return env


def make_log(path: Path, seconds: float) -> int:
    """The simulated lane change repeated back to back for ``seconds``: its frame count."""

    frames = simulate("lane_change", load_config(CONFIG)).frames
    span = frames[-1][0] - frames[0][0] + 0.01
    writer = CandumpWriter(path, "can0")
    n = 0
    for k in range(max(1, int(seconds / span))):
        for t, ident, flags, data, _ in frames:
            writer.write_frames([(t + k * span, ident, flags, data, "can0")])
            n += 1
    writer.close()
    return n


def check_csv(path: Path) -> tuple[list[str], list[str]]:
    """The CSV's step times; problems (a line not complete)."""
    problems = []
    text = path.read_text()
    if not text.endswith("\n"):
        problems.append(f"{path.name}: the last line is not complete")
    lines = text.split("\n")[:-1]
    times = []
    for i, line in enumerate(lines[1:], 2):
        fields = line.split(",")
        if len(fields) != CSV_FIELDS:
            problems.append(f"{path.name}:{i}: {len(fields)} fields")
            continue
        times.append(fields[0])
    return times, problems


def check_candump(path: Path) -> tuple[list[str], list[str]]:
    """The candump log's frame times; problems (a line not complete)."""
    problems = []
    text = path.read_text()
    if text and not text.endswith("\n"):
        problems.append(f"{path.name}: the last line is not complete")
    times = []
    for i, line in enumerate(text.splitlines(), 1):
        m = CANDUMP_LINE.match(line)
        if m is None:
            problems.append(f"{path.name}:{i}: {line!r}")
            continue
        times.append(m.group(1))
    return times, problems


# -- replay -------------------------------------------------------------------------------


def _replay_once(log: Path, out: Path, delay_s: float | None) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    csv, out_log = out / "r.csv", out / "r.log"
    for p in (csv, out_log):
        p.unlink(missing_ok=True)
    proc = subprocess.Popen(  # noqa: S603 -- our own command line
        [sys.executable, "-m", "tireforce.cli", "replay", str(log), "--config", str(CONFIG),
         "--csv", str(csv), "--out-log", str(out_log)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=REPO)
    end = time.monotonic() + 60.0
    while not csv.exists() and proc.poll() is None and time.monotonic() < end:
        time.sleep(0.001)
    t_csv = time.monotonic()
    if delay_s is not None:
        time.sleep(delay_s)
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60.0)
    took = time.monotonic() - t_csv
    trial: dict[str, Any] = {"delay_s": delay_s, "rc": proc.returncode, "run_s": took,
                             "problems": []}
    problems = trial["problems"]
    m = re.search(r"steps (\d+),", stdout)
    if m is None:
        problems.append(f"no summary: {stdout[-300:]!r} {stderr[-300:]!r}")
        return trial
    steps = int(m.group(1))
    trial["steps"] = steps
    csv_times, p1 = check_csv(csv)
    log_times, p2 = check_candump(out_log)
    problems += p1 + p2
    if len(csv_times) != steps:
        problems.append(f"summary steps {steps}, CSV rows {len(csv_times)}")
    if len(log_times) != 8 * steps or log_times[7::8] != csv_times:
        problems.append(f"out-log {len(log_times)} frames for {steps} steps")
    if "Traceback" in stderr:
        problems.append("traceback: " + stderr[-500:])
    stopped = "stopped by SIGTERM" in stderr
    trial["stopped"] = stopped
    if proc.returncode != 0:
        problems.append(f"exit {proc.returncode}, stopped message {stopped}: {stderr[-300:]!r}")
    return trial


def replay_trials(n: int, rng: random.Random, work: Path,
                  log_seconds: float = 200.0) -> list[dict[str, Any]]:
    log = work / "drive.log"
    make_log(log, log_seconds)
    full = _replay_once(log, work / "full", None)
    if full["problems"] or full["rc"] != 0:
        raise SystemExit(f"the replay without a signal failed: {full}")
    trials = [full | {"kind": "replay without a signal"}]
    for i in range(n):
        delay = rng.uniform(0.0, 1.2 * full["run_s"])
        trials.append(_replay_once(log, work / f"replay{i}", delay) | {"kind": "replay"})
    return trials


# -- the daemon ---------------------------------------------------------------------------


def _feed_forever(stop: threading.Event) -> None:
    """The reference car's frames on the namespace's udp_multicast bus at the real rate,
    over and over, until ``stop``."""

    frames = simulate("lane_change", load_config(CONFIG)).frames
    messages = [frame_to_message(f) for f in frames]
    with open_bus("udp_multicast", GROUP, where="feeder") as bus:
        while not stop.is_set():
            base = time.monotonic() - frames[0][0]
            for f, msg in zip(frames, messages, strict=True):
                wait = base + f[0] - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                if stop.is_set():
                    return
                with contextlib.suppress(can.CanError):
                    bus.send(msg, 0.01)


def _daemon_once(out: Path, delay_s: float, *, starting: bool = False) -> dict[str, Any]:
    """One daemon, SIGTERM ``delay_s`` after its first step (``starting``: as soon as its
    CSV is made, before the bus is open: the stop is kept and it stops after one step)."""
    out.mkdir(parents=True, exist_ok=True)
    csv, out_log, in_log = out / "d.csv", out / "d.log", out / "in.log"
    for p in (csv, out_log, in_log):
        p.unlink(missing_ok=True)
    with (out / "err.txt").open("w") as err:
        proc = subprocess.Popen(  # noqa: S603 -- our own command line
            [sys.executable, "-m", "tireforce.cli", "run", "--config", str(CONFIG),
             "--interface", "udp_multicast", "--channel", GROUP, "--csv", str(csv),
             "--out-log", str(out_log), "--in-log", str(in_log), "--log-level", "INFO"],
            stderr=err, env=_env(), cwd=REPO)
        end = time.monotonic() + 60.0
        def started() -> bool:
            return csv.exists() if starting else "ready:" in (out / "err.txt").read_text()

        while not started() and proc.poll() is None and time.monotonic() < end:
            time.sleep(0.0005)
        time.sleep(delay_s)
        proc.send_signal(signal.SIGTERM)
        try:
            rc = proc.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = "killed after 30 s"
    stderr = (out / "err.txt").read_text()
    trial: dict[str, Any] = {"kind": "run", "delay_s": delay_s, "rc": rc, "problems": []}
    problems = trial["problems"]
    m = re.search(r"stopped \(SIGTERM\): .*? steps (\d+) .*? fed (\d+),", stderr)
    if m is None:
        problems.append(f"no 'stopped (SIGTERM)' line: {stderr[-500:]!r}")
        return trial
    steps, fed = int(m.group(1)), int(m.group(2))
    trial.update(steps=steps, fed=fed)
    csv_times, p1 = check_csv(csv)
    log_times, p2 = check_candump(out_log)
    in_times, p3 = check_candump(in_log)
    problems += p1 + p2 + p3
    if len(csv_times) != steps:
        problems.append(f"steps {steps}, CSV rows {len(csv_times)}")
    if len(log_times) != 8 * steps or log_times[7::8] != csv_times:
        problems.append(f"out-log {len(log_times)} frames for {steps} steps")
    if len(in_times) != fed:
        problems.append(f"fed {fed}, in-log {len(in_times)} frames")
    trial["nothing"] = "nothing estimated" in stderr
    if rc != 0 and not (rc == 3 and trial["nothing"]):  # 3: stopped before any valid output
        problems.append(f"exit {rc}")
    if "Traceback" in stderr:
        problems.append("traceback: " + stderr[-500:])
    return trial


def daemon_trials_here(n: int, rng: random.Random, work: Path,
                       window_s: float) -> list[dict[str, Any]]:
    """The daemon's trials in this (already private) network namespace."""
    ip = shutil.which("ip") or "ip"
    subprocess.run([ip, "link", "set", "lo", "up"], check=True)  # noqa: S603
    subprocess.run([ip, "route", "add", "224.0.0.0/4", "dev", "lo"],  # noqa: S603
                   check=True)
    stop = threading.Event()
    feeder = threading.Thread(target=_feed_forever, args=(stop,), daemon=True)
    feeder.start()
    try:
        trials = [_daemon_once(work / f"run{i}", rng.uniform(0.0, window_s))
                  for i in range(n)]
        trials.append(_daemon_once(work / "starting", 0.0, starting=True)
                      | {"kind": "run while starting"})
        return trials
    finally:
        stop.set()
        feeder.join(5.0)


def daemon_trials(n: int, seed: int, work: Path, window_s: float) -> list[dict[str, Any]]:
    """The daemon's trials in a private network namespace (``unshare -n``)."""
    report = work / "daemon_trials.json"
    unshare = shutil.which("unshare") or "unshare"
    proc = subprocess.run(  # noqa: S603 -- our own command line
        [unshare, "-n", sys.executable, str(Path(__file__).resolve()), "_daemon-here",
         "--daemon", str(n), "--seed", str(seed), "--work", str(work),
         "--daemon-window", str(window_s), "--json", str(report)],
        capture_output=True, text=True, check=False, env=_env(), timeout=60 + 30 * n)
    if proc.returncode != 0:
        raise SystemExit(f"the daemon's trials failed: {proc.stdout[-1000:]}"
                         f"{proc.stderr[-2000:]}")
    result: list[dict[str, Any]] = json.loads(report.read_text())
    return result


def summary(trials: list[dict[str, Any]]) -> list[str]:
    lines = []
    for kind in ("replay", "run", "run while starting"):
        part = [t for t in trials if t["kind"] == kind]
        if not part:
            continue
        codes: dict[str, int] = {}
        for t in part:
            codes[str(t["rc"])] = codes.get(str(t["rc"]), 0) + 1
        bad = [t for t in part if t["problems"]]
        steps = [t.get("steps", 0) for t in part]
        lines.append(f"{kind}: {len(part)} trials, exit codes "
                     + ", ".join(f"{c}: {k}" for c, k in sorted(codes.items()))
                     + f"; steps at the stop {min(steps)}..{max(steps)}; outputs complete "
                     f"and matching the counts in {len(part) - len(bad)}")
        for t in bad:
            lines.append(f"  delay {t['delay_s']:.3f} s: " + "; ".join(t["problems"]))
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("command", nargs="?", default="all", choices=("all", "_daemon-here"))
    parser.add_argument("--replay", type=int, default=50)
    parser.add_argument("--daemon", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--daemon-window", type=float, default=1.5)
    parser.add_argument("--work", type=Path)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    rng = random.Random(args.seed)  # noqa: S311 -- trial times, not secrets
    if args.command == "_daemon-here":
        trials = daemon_trials_here(args.daemon, rng, args.work, args.daemon_window)
        args.json.write_text(json.dumps(trials))
        return 0
    with tempfile.TemporaryDirectory(prefix="tireforce-sigterm-") as tmp:
        work = args.work or Path(tmp)
        trials = []
        if args.replay:
            trials += replay_trials(args.replay, rng, work)
        if args.daemon:
            trials += daemon_trials(args.daemon, args.seed, work, args.daemon_window)
    if args.json:
        args.json.write_text(json.dumps(trials, indent=1))
    for line in summary(trials):
        print(line)
    return 1 if any(t["problems"] for t in trials) else 0


if __name__ == "__main__":
    sys.exit(main())
