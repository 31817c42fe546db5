"""Benchmark: replay throughput on the real RAV4 log, and decode/encode per frame.

Run on demand (``make bench``). Prints medians over repeated runs and ratios against a
baseline measured in the same run:

* replay end to end with CSV output (``tireforce.replay.replay_log``: its candump reader,
  the profile's compiled decoder, the estimator, the compiled encoder, the CSV), in frames
  per second and times real time;
* the baseline: python-can's ``LogReader`` + cantools ``decode_message`` per frame of a
  profile ID + the same estimator and step clock + the same CSV lines (what one would write
  first with the libraries);
* decode of one input frame and encode of one step's estimate frames: the fast path vs
  cantools.

Targets (issue 3): replay >= 2x the baseline and >= 500 k frames/s.
"""

from __future__ import annotations

import argparse
import io
import statistics
import sys
import time
from pathlib import Path
from typing import Any, TextIO

import can

from tireforce.can.estimate_frames import EstimateEncoder
from tireforce.can.input_frames import InputDecoder
from tireforce.config import load_config
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.pipeline import StepClock
from tireforce.replay import (
    CSV_HEADER,
    csv_line,
    load_estimates_db,
    load_replay_profile,
    replay_log,
)

REPO = Path(__file__).resolve().parent.parent
LOG = REPO / "tests" / "data" / "toyota_rav4" / "toyota_rav4_2017_comma2k19_seg40.log"
CONFIG = REPO / "config" / "toyota_rav4.yaml"


def baseline(config: Any, profile: Any, log: Path, csv_file: TextIO) -> int:
    """python-can LogReader + cantools decode_message + the same estimator."""
    db = profile.database
    wanted = {db.get_message_by_name(m.layout.message).frame_id for m in profile.inputs.values()}
    mappings = list(profile.inputs.values())
    latest: dict[str, tuple[float, float]] = {}
    est = Estimator(config.vehicle, config.tuning)
    inp = EstimatorInputs()
    out = EstimatorOutputs()
    csv_file.write(CSV_HEADER)

    def run_step(t: float) -> None:
        for m in mappings:
            if m.name in latest:
                value, _ = latest[m.name]
                if m.name == "brake_active":
                    inp.brake_active = value != 0.0
                else:
                    setattr(inp, m.name, value)
        fresh = {m.name: m.name in latest and t - latest[m.name][1] <= m.timeout_s
                 for m in mappings}
        inp.yaw_rate_valid = fresh.get("yaw_rate_radps", False)
        inp.ax_valid = fresh.get("ax_mps2", False)
        inp.ay_valid = fresh.get("ay_mps2", False)
        inp.steering_valid = fresh.get("steering_wheel_angle_rad", False)
        inp.wheel_speed_valid = all(fresh.get(f"wheel_speed_{w}_radps", False)
                                    for w in ("fl", "fr", "rl", "rr"))
        inp.torque_valid = False
        inp.brake_valid = fresh.get("brake_active", False)
        est.step(t, inp, out)
        csv_file.write(csv_line(out))

    clock = StepClock(config.tuning.sample_time_s, run_step)
    n = 0
    for msg in can.LogReader(str(log)):
        n += 1
        if msg.channel != profile.log_channel or msg.arbitration_id not in wanted:
            continue
        t = msg.timestamp
        clock.frame(t)
        decoded = db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
        name = db.get_message_by_frame_id(msg.arbitration_id).name
        for m in mappings:
            if m.layout.message == name:
                latest[m.name] = ((decoded[m.layout.name] - m.offset) * m.factor, t)
    clock.finish()
    return n


def timed(fn: Any, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    config = load_config(CONFIG)
    profile = load_replay_profile(config)
    est_db = load_estimates_db(config)
    frames = sum(1 for _ in LOG.open())
    span = 60.0

    def ours() -> None:
        replay_log(config, profile, est_db, LOG, io.StringIO())

    def base() -> None:
        baseline(config, profile, LOG, io.StringIO())

    runs: dict[str, list[float]] = {"ours": [], "base": []}
    for _ in range(args.repeats):  # interleaved: load changes hit both alike
        runs["ours"] += timed(ours, 1)
        runs["base"] += timed(base, 1)
    t_ours = statistics.median(runs["ours"])
    t_base = statistics.median(runs["base"])
    print(f"RAV4 log: {frames} frames, {span:.0f} s of driving; medians of {args.repeats} runs")
    print(f"{'replay with CSV':<48}{'frames/s':>12}{'x real time':>13}{'ratio':>8}")
    print(f"{'tireforce replay':<48}{frames / t_ours:>12,.0f}{span / t_ours:>13,.0f}"
          f"{t_base / t_ours:>7.1f}x")
    print(f"{'baseline: LogReader + cantools + estimator':<48}{frames / t_base:>12,.0f}"
          f"{span / t_base:>13,.0f}{1.0:>7.1f}x")
    print(f"targets: >= 2x the baseline ({'met' if t_base / t_ours >= 2 else 'NOT met'}), "
          f">= 500k frames/s ({'met' if frames / t_ours >= 500_000 else 'NOT met'})")

    # --- per frame ------------------------------------------------------------------
    dec = InputDecoder(profile, config.vehicle)
    kin = profile.database.get_message_by_name("KINEMATICS")
    data = next(bytes.fromhex(line.split()[2].split("#")[1]) for line in LOG.open()
                if " can0 024#" in line)
    n = 20000

    def ours_decode() -> None:
        feed = dec.feed
        for _ in range(n):
            feed(0.0, 0x24, 0, data, "can0")

    def cantools_decode() -> None:
        decode = kin.decode
        for _ in range(n):
            decode(data, decode_choices=False)

    enc = EstimateEncoder(est_db)
    out = EstimatorOutputs()
    est_msgs = [est_db.get_message_by_frame_id(fid) for fid, _ in enc.frames]
    values = [m.decode(bytes(buf), decode_choices=False) for m, (_, buf) in
              zip(est_msgs, enc.encode(out), strict=True)]

    per_step = len(enc.frames)

    def ours_encode() -> None:
        encode = enc.encode
        for _ in range(n // per_step):
            encode(out)

    def cantools_encode() -> None:
        for _ in range(n // per_step):
            for m, v in zip(est_msgs, values, strict=True):
                m.encode(v)

    per: dict[str, float] = {}
    cases = (("ours_decode", ours_decode, n), ("cantools_decode", cantools_decode, n),
             ("ours_encode", ours_encode, n // per_step * per_step),
             ("cantools_encode", cantools_encode, n // per_step * per_step))
    for name, fn, count in cases:
        per[name] = statistics.median(timed(fn, args.repeats)) / count * 1e6
    print()
    print(f"{'per frame':<48}{'median us':>12}{'ratio':>8}")
    print(f"{'decode KINEMATICS: tireforce InputDecoder.feed':<48}{per['ours_decode']:>12.2f}"
          f"{per['cantools_decode'] / per['ours_decode']:>7.1f}x")
    print(f"{'decode KINEMATICS: cantools Message.decode':<48}{per['cantools_decode']:>12.2f}"
          f"{1.0:>7.1f}x")
    print(f"{'encode estimates: tireforce EstimateEncoder':<48}{per['ours_encode']:>12.2f}"
          f"{per['cantools_encode'] / per['ours_encode']:>7.1f}x")
    print(f"{'encode estimates: cantools Message.encode':<48}{per['cantools_encode']:>12.2f}"
          f"{1.0:>7.1f}x")
    print("ratio = cantools (baseline) time / tireforce time, same frames, same run; the "
          "tireforce encoder's figure includes the CRC-8 and counter of TF_STATUS")
    return 0


if __name__ == "__main__":
    sys.exit(main())
