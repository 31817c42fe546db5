"""The soak, shortened: five minutes of bus time of a saturated 500 kbit/s bus (the
reference car's frames and 64 other IDs, 4,300 frames/s) through the live daemon on a
simulated clock (``benchmarks/soak_daemon.py``, which says what is real and what is
simulated; the full hour is its default). Memory, the collector, the queue and every
frame's fate are checked."""

from __future__ import annotations

from types import ModuleType

from conftest import load_benchmark

BUS_SECONDS = 300.0


def _soak_module() -> ModuleType:
    return load_benchmark("soak_daemon")


def test_five_minutes_of_a_saturated_bus_leak_nothing_and_lose_no_frame() -> None:
    soak = _soak_module()
    r = soak.soak(BUS_SECONDS, "lane_change", warmup_s=120.0, sample_every_s=30.0)
    assert r["steps"] == round(BUS_SECONDS * 100) and r["skipped_steps"] == 0
    assert abs(r["frames_per_bus_second"] - 4300) < 20
    assert r["frames_on_bus"] >= 4290 * BUS_SECONDS
    # Every frame accounted for: filtered out (not the profile's), or received; received =
    # fed + dropped by the queue + still queued; fed = used + flagged + rejected by cause.
    assert soak.accounting_problems(r) == []
    assert r["filtered_out"] > 0.8 * r["frames_on_bus"]
    assert r["queue_dropped"] == 0 and r["left_in_queue"] == 0
    assert r["queue_max"] <= r["queue_size"]
    assert r["tx_frames"] == 8 * r["steps"] and r["write_errors"] == 0
    # Memory after the warm-up: flat. The collector tracks no more objects than at the
    # warm-up's end and the oldest generation is not being collected again and again.
    assert r["rss_growth"] <= 256 * 1024, r["rss_growth"]
    assert r["gc_objects_end"] - r["gc_objects_warm"] <= 20
    warm, end = r["gc_collections_warm"], r["gc_collections_end"]
    assert end[2] - warm[2] <= 1, (warm, end)
