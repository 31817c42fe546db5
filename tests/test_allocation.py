"""The step allocates nothing that outlives an expression (measured, not assumed).

After warm-up, 10,000 steps must leave gc.get_count() and sys.getallocatedblocks()
unchanged, and tracemalloc's peak above the starting level under 1 KiB.
"""

from __future__ import annotations

import gc
import sys
import tracemalloc

import pytest

from tireforce.config import TireforceConfig
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.outputs import ADAPT_RADIUS_REAR
from tireforce.synthetic import demo_drive, straight_acceleration, synthesize


def prefilled(config: TireforceConfig, manoeuvre: str, first: int,
              count: int) -> list[EstimatorInputs]:
    man = {"demo": demo_drive, "straight": straight_acceleration}[manoeuvre]()
    syn = synthesize(config.vehicle, config.tuning.sample_rate_hz, man)
    samples = []
    for k in range(first, first + count):
        inp = EstimatorInputs()
        syn.fill(k, inp)
        samples.append(inp)
    return samples


def measure(est: Estimator, samples: list[EstimatorInputs], out: EstimatorOutputs,
            start: int, n: int) -> tuple[int, int, int]:
    """(gc-tracked allocations, pymalloc blocks, tracemalloc peak bytes) that ``n`` steps
    leave behind, measured so that the measuring itself cancels out."""
    # gc.get_count() returns a tuple: prime the tuple free list so it is not counted.
    gc.get_count()
    gc_before = gc.get_count()[0]
    # The int getallocatedblocks() returns is a block itself: read twice so that both
    # readings see exactly one such int alive.
    blocks_before = sys.getallocatedblocks()
    blocks_before = sys.getallocatedblocks()
    run(est, samples, out, start, n)
    blocks_after = sys.getallocatedblocks()
    gc_after = gc.get_count()[0]
    tracemalloc.start()
    try:
        begin, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        run(est, samples, out, start + n, n)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return gc_after - gc_before, blocks_after - blocks_before, peak - begin


def run(est: Estimator, samples: list[EstimatorInputs], out: EstimatorOutputs, start: int,
        n: int) -> None:
    m = len(samples)
    for k in range(start, start + n):
        est.step(k * 0.01, samples[k % m], out)


@pytest.mark.parametrize(("manoeuvre", "first"), [("demo", 800), ("straight", 100)],
                         ids=["combined-cornering", "straight-driving"])
def test_step_does_not_allocate(config: TireforceConfig, manoeuvre: str, first: int) -> None:
    samples = prefilled(config, manoeuvre, first, 300)  # changing inputs, one mode
    est = Estimator(config.vehicle, config.tuning)
    out = EstimatorOutputs()
    gc.collect()  # this also empties the float and tuple free lists...
    run(est, samples, out, 0, 13_000)  # ...which the warm-up refills; counters pass 256
    gc_objects, blocks, peak = measure(est, samples, out, 13_000, 10_000)
    assert gc_objects == 0
    assert blocks == 0
    assert peak < 1024


def test_mode_switches_do_not_allocate_containers(config: TireforceConfig) -> None:
    """Across the whole demo drive (all modes, blends, restarts), no gc-tracked object
    survives a step and the traced peak stays under 1 KiB. (Blocks may differ by the
    one or two counters that a restart sets back below 256, into the small-int cache.)"""
    samples = prefilled(config, "demo", 1, 1700)
    est = Estimator(config.vehicle, config.tuning)
    out = EstimatorOutputs()
    gc.collect()
    run(est, samples, out, 0, 1700 * 3)
    gc_objects, blocks, peak = measure(est, samples, out, 1700 * 3, 1700 * 6)
    assert gc_objects == 0
    assert abs(blocks) <= 2
    assert peak < 1024


def test_rolling_radius_updates_do_not_allocate(config: TireforceConfig) -> None:
    """Straight driving at 0.5 m/s^2 with a 10 Hz GNSS speed (sample-and-hold, 1 % above the
    rear wheels' v): the rolling-radius estimator takes a sample every 10 steps and its
    estimate is in use during the measured steps."""
    assert config.tuning.rolling_radius.enabled
    man = straight_acceleration(v0_mps=15.0, accel_mps2=0.5, duration_s=30.0)
    syn = synthesize(config.vehicle, config.tuning.sample_rate_hz, man)
    re = config.vehicle.rolling_radius_m
    samples = []
    for k in range(100, 2100):
        inp = EstimatorInputs()
        syn.fill(k, inp)
        inp.gnss_speed_mps = 1.01 * 0.5 * (re.rl + re.rr) * float(  # held for 10 steps
            syn.signals["wheel_speed_rl_radps"][k - k % 10])
        inp.gnss_speed_valid = True
        samples.append(inp)
    est = Estimator(config.vehicle, config.tuning)
    out = EstimatorOutputs()
    gc.collect()
    run(est, samples, out, 0, 13_000)  # at most 1300 GNSS samples
    gc_objects, blocks, peak = measure(est, samples, out, 13_000, 10_000)
    assert est.radii.rear.n > 2000  # (a reference to n before would keep an int alive)
    assert out.adapt & ADAPT_RADIUS_REAR
    assert gc_objects == 0
    assert blocks == 0
    assert peak < 1024
