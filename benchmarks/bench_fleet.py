"""Benchmark of ``tireforce batch`` (issue 15) and of the single-log replay as a whole process.

Run on demand (``make bench-fleet``, a few minutes; not a test: the machine is shared and
noisy, so each figure is a median of interleaved runs and each ratio is against a baseline
measured in the same run). Prints:

* **workers**: frames per second of a batch over a synthetic fleet with a ``LocalCluster``
  of 1 and of 2 worker processes (baseline: 1 worker; target: 2 workers >= 1.8x). The
  fleet: ``--logs`` (default 200) simulated drives of three cars (``config/tireforce.yaml``,
  ``config/tireforce_engine.yaml``, ``config/compact_soft.yaml``; each log 1-3 of the car's
  simulated manoeuvres one after the other, seeds varied) and ``--rav4`` (default 10) copies
  of the real RAV4 log. Timed from the first task submitted to the last result (the
  cluster's start-up is printed apart). The simulated drives are made once into
  ``--fleet-dir`` (default ``build/bench_fleet``) and reused;
* **task overhead** per log: a batch of ``--tiny`` (default 100) logs of 0.3 s each on 1
  worker; the wall time per log minus the replay's own time in the task (the baseline:
  ``replay_s`` of the summary), and of that the part inside the task (hashing the input,
  the Parquet file, the row: ``wall_s - replay_s``);
* **memory per task**: the peak RSS of a process running one task (``run_job``) on the RAV4
  log and on it repeated ``--mem-repeat`` (default 30) times (baseline: the one log);
* **whole process**: ``tireforce replay LOG --config ... --csv OUT`` against
  ``benchmarks/replay_baseline.py`` (python-can ``LogReader`` + cantools ``decode_message``
  + the same estimator and CSV lines) on the RAV4 log repeated 10 times, both as processes
  from start-up to exit (target: >= 2x), their start-up alone, and ``replay_log`` in-process
  (target: >= 500,000 frames/s).

    .venv/bin/python benchmarks/bench_fleet.py [--repeats 3] [--logs 200] [--rav4 10]
"""

from __future__ import annotations

import argparse
import logging
import os
import random
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from tireforce.config import load_config
from tireforce.fleet import batch
from tireforce.fleet.manifest import load_manifest
from tireforce.fleet.summary import read_summary
from tireforce.replay import load_estimates_db, load_replay_profile, replay_log

REPO = Path(__file__).resolve().parent.parent
RAV4_LOG = REPO / "tests" / "data" / "toyota_rav4" / "toyota_rav4_2017_comma2k19_seg40.log"
RAV4_CONFIG = REPO / "config" / "toyota_rav4.yaml"
CARS = {"ref": REPO / "config" / "tireforce.yaml",
        "engine": REPO / "config" / "tireforce_engine.yaml",
        "soft": REPO / "config" / "compact_soft.yaml"}
MANOEUVRES = ("lane_change", "damped_sine", "straight_braking", "lane_change_20")
SEEDS = (0, 1)


def _lines(path: Path) -> list[tuple[float, str]]:
    out = []
    with path.open() as f:
        for line in f:
            close = line.index(")")
            out.append((float(line[1:close]), line[close + 1:]))
    return out


def concatenate(parts: list[list[tuple[float, str]]], path: Path) -> int:
    """The drives one after the other (each one's times moved on past the last); frames."""
    n = 0
    offset = 0.0
    with path.open("w") as f:
        for part in parts:
            shift = offset - part[0][0]
            f.writelines(f"({t + shift:.6f}){rest}" for t, rest in part)
            offset = part[-1][0] + shift + 0.01
            n += len(part)
    return n


def make_fleet(root: Path, logs: int, rav4: int) -> tuple[Path, int]:
    """The fleet's manifest (made once per size, the simulations cached); frames in all."""
    base = root / "base"
    base.mkdir(parents=True, exist_ok=True)
    drives: dict[str, list[list[tuple[float, str]]]] = {}
    for car, config_path in CARS.items():
        config = None
        for name in MANOEUVRES:
            for seed in SEEDS:
                path = base / f"{car}-{name}-{seed}.log"
                if not path.exists():
                    from tireforce.sim import simulate, write_log  # noqa: PLC0415

                    config = config or load_config(config_path)
                    print(f"  simulating {car} {name} seed {seed}", file=sys.stderr)
                    write_log(simulate(name, config, seed), path)
                drives.setdefault(car, []).append(_lines(path))
    fleet = root / f"fleet-{logs}-{rav4}"
    manifest = fleet / "manifest.csv"
    if manifest.exists():
        frames = int((fleet / "frames").read_text())
        return manifest, frames
    shutil.rmtree(fleet, ignore_errors=True)
    rng = random.Random(15)  # noqa: S311 - which drives make a log, not a secret
    rows = ["log,config,vehicle,drive"]
    frames = 0
    cars = list(CARS)
    for i in range(logs):
        car = cars[i % len(cars)]
        (fleet / car).mkdir(parents=True, exist_ok=True)
        parts = rng.sample(drives[car], rng.randint(1, 3))
        frames += concatenate(parts, fleet / car / f"d{i:04d}.log")
        rows.append(f"{car}/d{i:04d}.log,{CARS[car]},{car},d{i:04d}")
    (fleet / "rav4").mkdir(exist_ok=True)
    rav4_frames = sum(1 for _ in RAV4_LOG.open())
    for i in range(rav4):
        shutil.copyfile(RAV4_LOG, fleet / "rav4" / f"seg40-{i:02d}.log")
        rows.append(f"rav4/seg40-{i:02d}.log,{RAV4_CONFIG},rav4,seg40-{i:02d}")
        frames += rav4_frames
    manifest.write_text("\n".join(rows) + "\n")
    (fleet / "frames").write_text(str(frames))
    return manifest, frames


def run_batch(manifest: Path, out: Path, client: Any) -> batch.BatchResult:
    shutil.rmtree(out, ignore_errors=True)
    the_plan = batch.plan(load_manifest(manifest), out)
    with batch.open_output(out):
        result = batch.run_plan(the_plan, client, out)
    if result.failed:
        raise SystemExit(f"{len(result.failed)} logs failed: {result.failed[0].get('error')}")
    return result


def make_tiny(root: Path, n: int) -> Path:
    """``n`` logs of the RAV4's first 0.3 s."""
    tiny = root / f"tiny-{n}"
    manifest = tiny / "manifest.csv"
    if manifest.exists():
        return manifest
    tiny.mkdir(parents=True, exist_ok=True)
    lines = []
    with RAV4_LOG.open() as f:
        for line in f:
            lines.append(line)
            if len(lines) >= 500:
                break
    rows = ["log,config,vehicle,drive"]
    for i in range(n):
        (tiny / f"t{i:03d}.log").write_text("".join(lines))
        rows.append(f"t{i:03d}.log,{RAV4_CONFIG},rav4,t{i:03d}")
    manifest.write_text("\n".join(rows) + "\n")
    return manifest


TASK = """
import sys, resource
from pathlib import Path
from tireforce import __version__
from tireforce.config import load_config
from tireforce.fleet.fingerprint import code_hash, config_hash
from tireforce.fleet.manifest import Job
from tireforce.fleet.task import TaskSpec, run_job
from tireforce.replay import load_replay_profile
log, config_path, out = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
config = load_config(config_path)
spec = TaskSpec(Job(log, config_path, "rav4", "mem"), out,
                config_hash(config, load_replay_profile(config)), __version__, code_hash())
row = run_job(spec)
assert row["status"] == "ok", row.get("error")
print(row["frames"], row["steps"], resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def task_peak_rss(log: Path, out: Path) -> tuple[int, int, int]:
    """Frames, steps and the peak RSS [KiB] of a process running one task on ``log``."""
    proc = subprocess.run(  # noqa: S603 - this interpreter, our paths
        [sys.executable, "-c", TASK, str(log), str(RAV4_CONFIG), str(out)],
        capture_output=True, text=True, check=True)
    frames, steps, kb = proc.stdout.split()
    return int(frames), int(steps), int(kb)


def timed_process(argv: list[str]) -> float:
    started = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL,  # noqa: S603 - ours
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - started


def section_workers(args: argparse.Namespace, tmp: Path) -> None:
    from distributed import Client, LocalCluster  # noqa: PLC0415

    logging.getLogger("distributed").setLevel(logging.WARNING)  # its INFO lines otherwise
    root = args.fleet_dir
    manifest, frames = make_fleet(root, args.logs, args.rav4)
    tiny = make_tiny(root, args.tiny)
    n_logs = args.logs + args.rav4
    print(f"fleet: {n_logs} logs ({args.logs} simulated of {len(CARS)} cars, {args.rav4} "
          f"RAV4 copies), {frames:,} frames; medians of {args.repeats} runs, interleaved")
    clusters: dict[int, tuple[Any, Any]] = {}
    startup: dict[int, float] = {}
    for n in (1, 2):
        started = time.perf_counter()
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address="127.0.0.1:0",
                               silence_logs=40)
        client = Client(cluster)
        startup[n] = time.perf_counter() - started
        clusters[n] = (cluster, client)
    try:
        overhead: list[float] = []
        in_task: list[float] = []
        for n in (1, 2):  # warm-up: every worker has imported and loaded its configuration
            run_batch(tiny, tmp / f"warm{n}", clusters[n][1])
        for _ in range(args.repeats):
            out = tmp / "tiny"
            r = run_batch(tiny, out, clusters[1][1])
            rows = list(read_summary(out).values())
            replay = statistics.fmean(row["replay_s"] for row in rows)
            overhead.append(r.seconds / len(rows) - replay)
            in_task.append(statistics.fmean(row["wall_s"] - row["replay_s"] for row in rows))
        rates: dict[int, list[float]] = {1: [], 2: []}
        for _ in range(args.repeats):
            for n in (1, 2):
                r = run_batch(manifest, tmp / f"out{n}", clusters[n][1])
                assert r.frames == frames, (r.frames, frames)
                rates[n].append(r.frames / r.seconds)
    finally:
        for cluster, client in clusters.values():
            client.close()
            cluster.close()
    one, two = statistics.median(rates[1]), statistics.median(rates[2])
    print(f"{'batch, LocalCluster':<44}{'frames/s':>12}{'ratio':>8}   (runs)")
    for n, median in ((1, one), (2, two)):
        runs = ", ".join(f"{x:,.0f}" for x in rates[n])
        print(f"{f'{n} worker process' + ('es' if n > 1 else ''):<44}{median:>12,.0f}"
              f"{median / one:>7.2f}x   ({runs})")
    print(f"target: 2 workers >= 1.8x one ({'met' if two / one >= 1.8 else 'NOT met'}); "
          f"cluster start-up {startup[1]:.1f} s (1 worker), {startup[2]:.1f} s (2)")
    print(f"task overhead per log (1 worker, {args.tiny} logs of 500 frames): "
          f"{statistics.median(overhead) * 1e3:.1f} ms beyond the replay's own time, "
          f"of which {statistics.median(in_task) * 1e3:.1f} ms in the task (hash, Parquet "
          "file, row); the rest is the scheduler's round trip and the client")


def section_memory(args: argparse.Namespace, tmp: Path) -> None:
    big = tmp / "rav4_big.log"
    parts = [_lines(RAV4_LOG)]
    concatenate(parts * args.mem_repeat, big)
    small_frames, _, small_kb = task_peak_rss(RAV4_LOG, tmp / "mem_small")
    big_frames, big_steps, big_kb = task_peak_rss(big, tmp / "mem_big")
    print(f"memory per task (one run_job in a process of its own): RAV4 log {small_frames:,} "
          f"frames: peak RSS {small_kb / 1024:.1f} MiB; repeated {args.mem_repeat}x "
          f"({big_frames:,} frames, {big_steps:,} steps, {big.stat().st_size / 1e6:.0f} MB): "
          f"{big_kb / 1024:.1f} MiB ({(big_kb - small_kb) / 1024:+.1f} MiB)")


def section_process(args: argparse.Namespace, tmp: Path) -> None:
    log = tmp / "rav4_x10.log"
    frames = concatenate([_lines(RAV4_LOG)] * 10, log)
    csv = tmp / "out.csv"
    bin_dir = Path(sys.executable).parent
    ours = [str(bin_dir / "tireforce"), "replay", str(log), "--config", str(RAV4_CONFIG),
            "--csv", str(csv)]
    base = [sys.executable, str(REPO / "benchmarks" / "replay_baseline.py"), str(log),
            "--config", str(RAV4_CONFIG), "--csv", str(csv)]
    start_ours = [str(bin_dir / "tireforce"), "--version"]
    start_base = [sys.executable, "-c", "import sys; sys.path.insert(0, "
                  f"{str(REPO / 'benchmarks')!r}); import replay_baseline"]
    runs: dict[str, list[float]] = {"ours": [], "base": [], "start_ours": [],
                                    "start_base": [], "inproc": []}
    config = load_config(RAV4_CONFIG)
    profile = load_replay_profile(config)
    est_db = load_estimates_db(config)
    for _ in range(args.repeats):
        runs["ours"].append(timed_process(ours))
        runs["base"].append(timed_process(base))
        runs["start_ours"].append(timed_process(start_ours))
        runs["start_base"].append(timed_process(start_base))
        started = time.perf_counter()
        replay_log(config, profile, est_db, log, csv)
        runs["inproc"].append(time.perf_counter() - started)
    med = {k: statistics.median(v) for k, v in runs.items()}
    print(f"single log, the RAV4 log x10 ({frames:,} frames, 600 s), CSV written; "
          f"medians of {args.repeats}")
    print(f"{'':<52}{'seconds':>9}{'frames/s':>12}{'ratio':>8}")
    print(f"{'tireforce replay (whole process)':<52}{med['ours']:>9.2f}"
          f"{frames / med['ours']:>12,.0f}{med['base'] / med['ours']:>7.2f}x")
    print(f"{'baseline: LogReader + cantools (whole process)':<52}{med['base']:>9.2f}"
          f"{frames / med['base']:>12,.0f}{1.0:>7.2f}x")
    print(f"{'  start-up: tireforce --version':<52}{med['start_ours']:>9.2f}")
    print(f"{'  start-up: the baseline imports':<52}{med['start_base']:>9.2f}")
    print(f"{'replay_log in-process':<52}{med['inproc']:>9.2f}{frames / med['inproc']:>12,.0f}")
    ratio = med["base"] / med["ours"]
    print(f"targets: whole process >= 2x ({'met' if ratio >= 2 else 'NOT met'}), in-process "
          f">= 500,000 frames/s ({'met' if frames / med['inproc'] >= 500_000 else 'NOT met'})")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--logs", type=int, default=200, help="simulated logs (default 200)")
    parser.add_argument("--rav4", type=int, default=10, help="copies of the RAV4 log")
    parser.add_argument("--tiny", type=int, default=100, help="logs of the overhead batch")
    parser.add_argument("--mem-repeat", type=int, default=30)
    parser.add_argument("--fleet-dir", type=Path, default=REPO / "build" / "bench_fleet")
    parser.add_argument("--only", choices=("workers", "memory", "process"), action="append")
    args = parser.parse_args()
    print(f"bench_fleet {time.strftime('%Y-%m-%d %H:%M')}, python {sys.version.split()[0]}, "
          f"load average {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    sections = {"workers": section_workers, "memory": section_memory,
                "process": section_process}
    with tempfile.TemporaryDirectory(prefix="bench_fleet-") as tmp:
        for name in args.only or list(sections):
            print()
            sections[name](args, Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
