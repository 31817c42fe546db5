"""Benchmark: reading a candump ``-L`` log, tireforce's iter_candump against python-can.

Run on demand; prints the median lines/s over repeated runs (default 7) of each reader over
the real RAV4 log (98,800 lines), and the ratio. Each run reads the file from the start
(page cache warm) and consumes every frame. Both readers must give the same frames
(checked before timing). Not a test: the machines are shared and noisy.

Target (logs reader brief): iter_candump >= 1,000,000 lines/s on this machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path

import can

from tireforce.logs import BadLine, iter_candump
from tireforce.logs.readers import message_to_frame

RAV4 = (Path(__file__).resolve().parent.parent / "tests" / "data" / "toyota_rav4"
        / "toyota_rav4_2017_comma2k19_seg40.log")


def _ours(path: Path) -> int:
    def on_bad_line(line: BadLine) -> None:
        raise RuntimeError(f"bad line in the benchmark log: {line}")

    n = 0
    for _ in iter_candump(path, on_bad_line):
        n += 1
    return n


def _python_can(path: Path) -> int:
    n = 0
    for _ in can.CanutilsLogReader(path):
        n += 1
    return n


def _median_rate(read: Callable[[Path], int], path: Path, lines: int, runs: int) -> float:
    """Median lines per second of ``read(path)`` over ``runs`` runs."""
    rates = []
    for _ in range(runs):
        t0 = time.perf_counter()
        n = read(path)
        dt = time.perf_counter() - t0
        if n != lines:
            raise RuntimeError(f"{read.__name__} read {n} frames, the file has {lines} lines")
        rates.append(lines / dt)
    return statistics.median(rates)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log", type=Path, default=RAV4, help="candump -L log to read")
    parser.add_argument("--runs", type=int, default=7, help="runs per reader (median)")
    args = parser.parse_args()
    path: Path = args.log
    lines = sum(1 for line in path.read_text().splitlines() if line.strip())
    print(f"python {sys.version.split()[0]}, python-can {version('python-can')}")
    print(f"log: {path} ({lines} lines, {path.stat().st_size / 1e6:.1f} MB), {args.runs} runs")

    ours = list(iter_candump(path, lambda b: None))
    theirs = [message_to_frame(m) for m in can.CanutilsLogReader(path)]
    if ours != theirs:
        print("iter_candump and CanutilsLogReader give different frames", file=sys.stderr)
        return 1

    rate_ours = _median_rate(_ours, path, lines, args.runs)
    rate_pc = _median_rate(_python_can, path, lines, args.runs)
    print()
    print(f"{'reader':<40}{'median lines/s':>16}{'ratio':>9}")
    print(f"{'tireforce iter_candump':<40}{rate_ours:>16,.0f}{rate_ours / rate_pc:>8.1f}x")
    print(f"{'python-can CanutilsLogReader':<40}{rate_pc:>16,.0f}{1.0:>8.1f}x")
    print("ratio = reader's lines/s / python-can's lines/s, same file, same run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
