"""The baseline of the whole-process replay (``benchmarks/bench_fleet.py``): one log through
python-can's ``LogReader`` + cantools ``decode_message`` + the same estimator, step clock
and CSV lines as ``tireforce replay`` (``bench_replay.baseline``: what one would write first
with the libraries), as a process of its own, start-up and imports included.

    .venv/bin/python benchmarks/replay_baseline.py LOG --config CONFIG --csv OUT.csv
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from bench_replay import baseline
from tireforce.config import load_config
from tireforce.replay import load_replay_profile


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path)
    parser.add_argument("--config", type=Path, required=True)
    parser.add_argument("--csv", type=Path, required=True)
    args = parser.parse_args()
    config = load_config(args.config)
    profile = load_replay_profile(config)
    started = time.perf_counter()
    with args.csv.open("w") as f:
        frames = baseline(config, profile, args.log, f)
    seconds = time.perf_counter() - started
    print(f"{frames} frames in {seconds:.3f} s ({frames / seconds:,.0f} frames/s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
