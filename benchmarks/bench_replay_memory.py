"""Replay memory does not grow with the log: a big candump log (default 1 GB, made on the
fly in a temporary directory from the simulated lane change, repeated with its times moved
on) replayed by ``tireforce replay`` as a subprocess; prints the peak RSS above that of the
same replay of the one-drive log (the process's start-up: python, numpy, the estimator).

    .venv/bin/python benchmarks/bench_replay_memory.py [--mb 1000] [--gzip]
"""

from __future__ import annotations

import argparse
import gzip
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tireforce.config import load_config
from tireforce.sim import simulate, write_log

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config/tireforce.yaml"


# The replay in a child that reports its own peak RSS as it ends: VmHWM of its own address
# space, which exec starts afresh (RUSAGE_CHILDREN's ru_maxrss would also count the fork of
# this benchmark before the exec, tens of MiB holding the drive it repeats).
_CHILD = ("import sys\n"
          "from tireforce.cli import main\n"
          "try:\n"
          "    rc = main(sys.argv[1:])\n"
          "finally:\n"
          "    hwm = open('/proc/self/status').read().split('VmHWM:')[1].split()[0]\n"
          "    print('peak-rss-kib', hwm, file=sys.stderr)\n"
          "sys.exit(rc)\n")


def peak_rss_kb(log: Path) -> tuple[int, float, str]:
    """Peak RSS [KiB] of ``tireforce replay LOG``, its wall time and the summary's line."""
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _CHILD, "replay", str(log),  # noqa: S603
                           "--config", str(CONFIG)], capture_output=True, text=True,
                          check=True, cwd=REPO)
    seconds = time.perf_counter() - started
    peak = [ln.split()[1] for ln in proc.stderr.splitlines() if ln.startswith("peak-rss-kib ")]
    return int(peak[-1]), seconds, proc.stdout.splitlines()[0]


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--mb", type=float, default=1000.0, help="log size in MB (1e6 bytes)")
    parser.add_argument("--gzip", action="store_true", help="the big log gzip-compressed")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        small = Path(tmp) / "drive.log"
        write_log(simulate("lane_change", load_config(CONFIG)), small)
        lines = small.read_text().splitlines()
        parsed = [(float(ln[1:ln.index(")")]), ln[ln.index(")") + 1:]) for ln in lines]
        span = parsed[-1][0] - parsed[0][0] + 0.01
        big = Path(tmp) / ("big.log.gz" if args.gzip else "big.log")
        target = int(args.mb * 1e6)
        written = 0
        k = 0
        opener = gzip.open if args.gzip else open
        with opener(big, "wt") as f:
            while written < target:
                chunk = "".join(f"({t + k * span:.6f}){rest}\n" for t, rest in parsed)
                f.write(chunk)
                written += len(chunk)
                k += 1
        base_kb, _, _ = peak_rss_kb(small)
        big_kb, seconds, summary = peak_rss_kb(big)
        print(f"log: {written / 1e6:,.0f} MB of candump text ({k} drives)"
              + (f", {big.stat().st_size / 1e6:,.0f} MB gzip" if args.gzip else ""))
        print(f"replay of the small log: peak RSS {base_kb / 1024:.1f} MiB")
        print(f"replay of the big log:   peak RSS {big_kb / 1024:.1f} MiB "
              f"({(big_kb - base_kb) / 1024:+.1f} MiB above the small log's), {seconds:.0f} s")
        print(f"  {summary}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
