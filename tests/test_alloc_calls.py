"""Allocator calls per step, counted by an allocator hook (``tests/tools/alloccount.c``, the
project's shared tool: every call into CPython's PyMem RAW/MEM/OBJ allocators). A net
count of blocks (``test_allocation.py``) misses an object that is allocated and freed within
a step, such as an int counter past 256 replaced every step or a ``round()`` that allocates
its bound method; this counts every call.

Steady state, both methods, each drive layout (the reference front-wheel-drive car, the
electric rear- and all-wheel-drive sedans: eq. 4 on the rear wheels, the axle torques, the
rear-drive rows): 0 calls per step of ``Estimator.step`` over a simulated drive's
decoded inputs (with their sample times, braking, the online mass adapting) and of
``Pipeline.step`` without encoding (the decoder's fill, the step, the counters). The
measured loop's own calls (an empty loop over the same data) are subtracted.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import shutil
import subprocess
import sysconfig
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from conftest import REPO
from tireforce.config import TireforceConfig, load_config
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.pipeline import Pipeline, StepClock
from tireforce.replay import load_estimates_db, load_replay_profile
from tireforce.sim import simulate

SOURCE = REPO / "tests" / "tools" / "alloccount.c"


@pytest.fixture(scope="module")
def alloccount(tmp_path_factory: pytest.TempPathFactory) -> ModuleType:
    """The hook, built with the build line of its header, installed once."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc, gcc) to build the allocator hook")
    out = tmp_path_factory.mktemp("alloccount") / (
        "alloccount" + str(sysconfig.get_config_var("EXT_SUFFIX")))
    subprocess.run([cc, "-shared", "-fPIC", "-O2", f"-I{sysconfig.get_paths()['include']}",
                    f"-I{np.get_include()}", str(SOURCE), "-o", str(out)],
                   check=True, capture_output=True, timeout=120)
    spec = importlib.util.spec_from_file_location("alloccount", out)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.install()
    return module


def calls(hook: ModuleType, before: tuple[int, ...], after: tuple[int, ...]) -> int:
    return sum(b - a for a, b in zip(before[:3], after[:3], strict=True))


CARS = ("tireforce", "sedan_rwd_electric", "sedan_awd_electric")
"""The cars (top-level files in config/): one of each drive layout."""


@pytest.fixture(scope="module", params=CARS)
def config(request: pytest.FixtureRequest) -> TireforceConfig:
    """Each car's shipped configuration (overrides conftest's reference car)."""
    return load_config(REPO / "config" / f"{request.param}.yaml")


@pytest.fixture(scope="module")
def drive(config: TireforceConfig) -> tuple[list[Any], list[float], list[EstimatorInputs]]:
    """The simulated mixed drive's frames, and the decoded inputs of each step (braking,
    corners, a lane change, the online mass in use): copies of what the pipeline fed."""
    sim = simulate("mixed_drive", config, seed=0)
    pipeline = Pipeline(config, load_replay_profile(config), load_estimates_db(config))
    times: list[float] = []
    inputs: list[EstimatorInputs] = []

    def step(t_s: float) -> None:
        pipeline.decoder.fill(t_s, pipeline.inputs)
        copy = EstimatorInputs()
        for name in EstimatorInputs.__slots__:
            setattr(copy, name, getattr(pipeline.inputs, name))
        times.append(t_s)
        inputs.append(copy)

    clock = StepClock(config.tuning.sample_time_s, step)
    for t_s, arbitration_id, flags, data, channel in sim.frames:
        if clock.frame(t_s):
            pipeline.feed(t_s, arbitration_id, flags, data, channel)
    return sim.frames, times, inputs


RARE_CALLS = 50
"""At most this many allocator calls over the drive's 18,000 steps (0.003 a step; measured:
RLS 25, kalman 0-1). They are not the step's: they come at the RLS's switch into combined
mode, a branch taken a few times in three minutes, and vanish when the same step runs on a
copy of its state or from a fresh compile of the same source; CPython 3.11's specialising
interpreter re-specialises such rarely taken instructions (and the readings' own calls vary
by one). Before issue 12: 6.6 calls every step (int counters past 256, a negative ring
index below -5, round(), min(), max(), super())."""


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_the_step_makes_no_allocator_call(alloccount: ModuleType, config: TireforceConfig,
                                          drive: Any, method: str) -> None:
    """The drive's steps twice (the second pass continues the clock): every code path ran
    in the first; in the second each step's calls are counted around it, less a pair of
    readings' own."""
    _, times, inputs = drive
    est = Estimator(config.vehicle, dataclasses.replace(config.tuning, method=method))
    out = EstimatorOutputs()
    for t, inp in zip(times, inputs, strict=True):
        est.step(t, inp, out)
    assert out.adapt  # the adaptations ran
    span = times[-1] - times[0] + config.tuning.sample_time_s
    second = [(t + span, inp) for t, inp in zip(times, inputs, strict=True)]
    counts = alloccount.counts
    extra = 0
    for t, inp in second:
        c0 = counts()
        c1 = counts()
        est.step(t, inp, out)
        c2 = counts()
        if t > second[0][0] + 2.0:  # the seam between the passes is a jump of every input
            extra += calls(alloccount, c1, c2) - calls(alloccount, c0, c1)
    limit = RARE_CALLS
    assert extra <= limit, f"{extra} allocator calls in {len(second)} steps ({method})"


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_the_pipelines_step_makes_no_allocator_call(
        alloccount: ModuleType, config: TireforceConfig, drive: Any, method: str) -> None:
    """The decoder's fill, the step and the pipeline's counters (no encoding) on the drive's
    frames, each step's calls counted around it (a pair of readings with nothing between
    them gives the readings' own calls, subtracted). Decoding the frames between the steps
    is not the step (its ints from the payload's bytes are objects)."""
    frames, _, _ = drive
    cfg = dataclasses.replace(config, tuning=dataclasses.replace(config.tuning,
                                                                  method=method))
    pipeline = Pipeline(cfg, load_replay_profile(cfg), load_estimates_db(cfg))
    counts = alloccount.counts
    per_step: list[int] = []
    overhead: list[int] = []

    def run_step(t_s: float) -> None:
        c0 = counts()
        c1 = counts()
        pipeline.step(t_s, encode=False)
        c2 = counts()
        overhead.append(calls(alloccount, c0, c1))
        per_step.append(calls(alloccount, c1, c2))

    clock = StepClock(cfg.tuning.sample_time_s, run_step)
    for t_s, arbitration_id, flags, data, channel in frames:
        if clock.frame(t_s):
            pipeline.feed(t_s, arbitration_id, flags, data, channel)
    steady = slice(6000, None)  # after 60 s
    extra = [a - b for a, b in zip(per_step[steady], overhead[steady], strict=True)]
    assert len(extra) > 10_000
    limit = RARE_CALLS
    assert sum(extra) <= limit, f"{sum(extra)} allocator calls in {len(extra)} steps ({method})"


def test_frame_checks_make_no_allocator_call(alloccount: ModuleType) -> None:
    """Every kind of frame check (CRC-8, CRC-16 either reflection, a byte sum, the ID and
    length mixed in) as the decoder generates it: no allocator call per frame."""
    from tireforce.can.checksums import PRESETS, ChecksumSpec, checksum_code

    specs = [PRESETS[name] for name in ("crc8_sae_j1850", "crc16_ccitt_false", "crc16_arc",
                                        "toyota")]
    specs.append(ChecksumSpec("sum", 16, init=7, xor_out=0x1234, frame_id="after",
                              frame_id_bytes=4))
    specs.append(ChecksumSpec("crc", 16, poly=0x8005, reflect_in=True, reflect_out=False))
    for spec in specs:
        positions = (6, 7) if spec.width == 16 else (7,)
        ns: dict[str, Any] = {}
        source = "\n".join(["def check(data):", *checksum_code(spec, 0x123, 8, positions,
                                                                ns, "return False"),
                            "    return True"])
        exec(source, ns)  # noqa: S102
        check = ns["check"]
        data = bytearray(range(8))
        value = spec.compute(0x123, data, positions)
        for k, i in enumerate(reversed(positions)):
            data[i] = (value >> (8 * k)) & 0xFF
        frame = bytes(data)
        assert check(frame)
        counts = alloccount.counts
        extra = 0
        for _ in range(200):
            c0 = counts()
            c1 = counts()
            check(frame)
            c2 = counts()
            extra += calls(alloccount, c1, c2) - calls(alloccount, c0, c1)
        assert extra <= 0, (spec, extra)


def test_the_profiles_signal_semantics_make_no_allocator_call(
        alloccount: ModuleType, tmp_path: Path) -> None:
    """A made-up car's profile with every signal-semantics key (invalid_values on the wheel
    speeds, an enum brake state by its active_values, a torque status by its valid_values,
    an axle torque's scale, a range over the DBC's, four brake torques): the fill makes no
    allocator call, and decoding a frame makes no more than with the keys left out, not at
    a "not available" code either (the ints from the payload are the frame's own)."""
    from conftest import hand_vehicle
    from test_signal_semantics import axle_frame, profile_file, profile_inputs, wheels_frame
    from tireforce.can.input_frames import InputDecoder
    from tireforce.can.profile import load_profile

    keys = ("invalid_values", "active_values", "valid_values", "scale", "range")
    full = load_profile(profile_file(tmp_path / "full"), hand_vehicle())
    bare = load_profile(profile_file(tmp_path / "bare", **{
        name: {k: v for k, v in m.items() if k not in keys}
        for name, m in profile_inputs().items()}), hand_vehicle())
    assert all(full.inputs[n].invalid_raw for n in ("wheel_speed_fl_radps", "brake_active"))
    assert full.inputs["brake_active"].active_raw and full.inputs["torque_fl_nm"].flag
    assert not any(m.invalid_raw or m.active_raw or m.scale != 1.0
                   for m in bare.inputs.values())
    torques = (10 | 20 << 16 | 30 << 32 | 40 << 48).to_bytes(8, "little")
    good = [(0x100, wheels_frame(brake=1)), (0x101, axle_frame(800, steer_raw=300)),
            (0x102, torques)]
    unavailable = [(0x100, wheels_frame(fl=0x1FFF, brake=3)),
                   (0x101, axle_frame(800, steer_raw=300)), (0x102, torques)]
    counts = alloccount.counts

    def per_frame(profile: Any, frames: list[tuple[int, bytes]]) -> tuple[int, int]:
        """Calls of 100 rounds of the frames, and of 100 fills (each message's counters
        stay below 256, CPython's cached ints)."""
        dec = InputDecoder(profile, hand_vehicle())
        inp = EstimatorInputs()
        for k, (fid, data) in enumerate(frames * 10):  # warm-up
            dec.feed(0.001 * k, fid, 0, data)
            dec.fill(0.001 * k, inp)
        feed = fill = 0
        for k in range(100):
            for fid, data in frames:
                c0 = counts()
                c1 = counts()
                dec.feed(0.01 + 0.001 * k, fid, 0, data)
                c2 = counts()
                feed += calls(alloccount, c1, c2) - calls(alloccount, c0, c1)
            c0 = counts()
            c1 = counts()
            dec.fill(0.01 + 0.001 * k, inp)
            c2 = counts()
            fill += calls(alloccount, c1, c2) - calls(alloccount, c0, c1)
        return feed, fill

    for frames in (good, unavailable):
        feed_full, fill_full = per_frame(full, frames)
        feed_bare, fill_bare = per_frame(bare, frames)
        assert fill_full <= 0 and fill_bare <= 0
        # one call per frame would be 300 more; a few are CPython's own (re-specialising
        # a code path, a dict's resize), seen as 0 or 1 from run to run
        assert feed_full <= feed_bare + 10, (feed_full, feed_bare)

