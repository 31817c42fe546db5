"""Fuzzing the pipeline: random frames through decode -> step -> encode (issue 7, bad input).

Two drivers over the shipped profiles (the reference car and the real RAV4):

* a plain-random one (numpy, seeded) for volume: ``--fuzz-frames N`` frames per profile
  (default 20,000 in ``make test``; the documented long run is 10^6, see below);
* hypothesis property tests on short frame lists through the replay loop itself
  (``replay_log(frames=...)``, with its CSV writer and the ID pre-filter).

Frame kinds (volume driver): near-valid frames of the profile's messages (right ID, type and
length, a random payload with the rolling counter advanced and the checksum fixed, so that
they pass the frame checks and reach the range checks and the estimator), real frames
(simulated for the reference car, the RAV4 log for the RAV4) with 1-3 bits flipped, with and
without the checksum fixed; the profile's IDs with a random length (DLC 0-8 and the CAN FD
lengths), type and payload; random 11-bit and 29-bit IDs; CAN FD frames; remote and error
frames; the RAV4 also gets frames of its IDs on its other channel. Timestamps advance by
about 1 ms, with some duplicated, some going back a little and a few jumps.

Checked: no exception escapes; every output that goes into an estimate frame or a CSV line
is finite at every step; every estimate frame decodes (cantools, every ``DECODE_EVERY``-th
step in the long run) to finite values; every frame is accounted for by exactly one cause
and the decoder's counts equal the causes ``feed`` returned: frames in = used + flagged +
rejected by cause + not in the profile + other channel + error + remote frames.

Long run (prints the frames fuzzed and the counts by cause)::

    nice .venv/bin/python -m pytest tests/test_fuzz.py --fuzz-frames 1000000 -s -q
"""

from __future__ import annotations

import io
import itertools
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cantools
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tireforce.can import input_frames as codes
from tireforce.can.input_frames import EXTENDED_KEY, InputDecoder
from tireforce.config import load_config
from tireforce.estimator.outputs import EstimatorOutputs
from tireforce.logs.frames import FLAG_BRS, FLAG_ERROR, FLAG_EXTENDED, FLAG_FD, FLAG_REMOTE
from tireforce.logs.readers import iter_log
from tireforce.params import TireforceConfig
from tireforce.pipeline import MAX_TIMESTAMP_S, Pipeline, StepClock
from tireforce.replay import csv_line, load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import simulate

REPO = Path(__file__).resolve().parent.parent
RAV4_LOG = REPO / "tests" / "data" / "toyota_rav4" / "toyota_rav4_2017_comma2k19_seg40.log"
PROFILES = {"reference": REPO / "config" / "tireforce.yaml",
            "toyota_rav4": REPO / "config" / "toyota_rav4.yaml"}
FD_LENGTHS = (12, 16, 20, 24, 32, 48, 64)
OUTPUT_FIELDS = ("fx_fl_n", "fx_fr_n", "fy_front_n", "fy_rear_n", "fx_rear_n", "fz_fl_n",
                 "fz_fr_n", "fz_rl_n", "fz_rr_n", "fy_fl_n", "fy_fr_n", "std_fx_fl_n",
                 "std_fx_fr_n", "std_fy_front_n", "std_fy_rear_n", "std_fx_rear_n", "t_s")
"""Every float output that goes into an estimate frame or a CSV line."""
DECODE_EVERY = 50
"""In runs of more than 10^5 frames, the estimate frames of every DECODE_EVERY-th step are
decoded by cantools (every step's outputs are checked for finiteness all the same)."""
KINDS = ("near_valid", "real_mutated", "real_mutated_fixed", "profile_id_random",
         "random_std", "random_ext", "fd", "remote", "error", "other_channel")
KIND_P = np.array([0.25, 0.12, 0.12, 0.12, 0.14, 0.08, 0.05, 0.04, 0.04, 0.04])
ALL_CAUSES = (codes.USED, codes.FLAGGED, codes.UNKNOWN_ID, codes.OTHER_CHANNEL, codes.REMOTE,
              codes.ERROR_FRAME, codes.WRONG_TYPE, codes.LENGTH, codes.CHECKSUM,
              codes.COUNTER, codes.RANGE)


@dataclass
class Setup:
    name: str
    config: TireforceConfig
    profile: Any
    db: Any
    real: list[tuple[int, int, bytes]]
    """Real frames of the profile's IDs: (ID, flags, data)."""
    channel: str


_SETUPS: dict[str, Setup] = {}


def setup_for(name: str) -> Setup:
    if name not in _SETUPS:
        config = load_config(PROFILES[name])
        profile = load_replay_profile(config)
        db = load_estimates_db(config)
        ids = InputDecoder(profile, config.vehicle).frame_ids
        if name == "reference":
            frames = simulate("lane_change", config).frames
            real = [(i, f, bytes(d)) for _t, i, f, d, _c in frames[:20000] if i in ids]
        else:
            real = []
            for _t, i, f, d, c in iter_log(RAV4_LOG, lambda _bad: None, keep=ids,
                                           dropped={}):
                if c == profile.log_channel:
                    real.append((i, f, bytes(d)))
                if len(real) >= 20000:
                    break
        _SETUPS[name] = Setup(name, config, profile, db, real, profile.log_channel or "")
    return _SETUPS[name]


@dataclass
class FuzzResult:
    frames: int = 0
    steps: int = 0
    causes: Counter[str] = field(default_factory=Counter)
    """As returned by ``feed``."""
    kinds: Counter[str] = field(default_factory=Counter)
    near_valid_bad: Counter[str] = field(default_factory=Counter)
    """Causes of near-valid frames other than used/flagged/out of range (must stay empty)."""
    decoded_steps: int = 0
    csv_lines: int = 0
    valid_steps: int = 0
    """Steps with at least one output group valid."""


def _set_bits(data: bytearray, layout: Any, value: int) -> None:
    """Write ``value`` into the signal ``layout`` of a frame (the decoder's own conventions:
    shift and mask on the whole payload as one big- or little-endian integer)."""
    order = "big" if layout.big_endian else "little"
    word = int.from_bytes(data, order)
    word = (word & ~(layout.mask << layout.shift)) | ((value & layout.mask) << layout.shift)
    data[:] = word.to_bytes(len(data), order)


class FrameSource:
    """Seeded random frames for one profile (see the module docstring for the kinds)."""

    def __init__(self, setup: Setup, decoder: InputDecoder, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.setup = setup
        self.keys = list(decoder.messages)
        self.messages = decoder.messages
        self.t = 1000.0

    def fix(self, key: int, data: bytearray) -> None:
        """Advance the message's rolling counter and set its checksum, as its sender would."""
        dec = self.messages[key]
        if dec.counter is not None:
            c = (dec.last_counter + 1) & dec.counter.mask  # the next after the last taken
            _set_bits(data, dec.counter, c)
        if dec.algorithm is not None:
            value = dec.algorithm.compute(key & ~EXTENDED_KEY, data, dec.positions)
            for k, i in enumerate(reversed(dec.positions)):
                data[i] = (value >> (8 * k)) & 0xFF

    def chunk(self, n: int) -> list[tuple[str, float, int, int, bytearray, str, int]]:
        """n frames: (kind, t, ID, flags, data, channel, key of the message whose counter
        and checksum ``fix`` must set just before the frame is fed, or -1)."""
        rng = self.rng
        kinds = rng.choice(len(KINDS), size=n, p=KIND_P)
        payload = rng.integers(0, 256, size=(n, 64), dtype=np.uint8)
        lengths = rng.integers(0, 9, size=n)
        fd_len = rng.choice(FD_LENGTHS, size=n)
        std_ids = rng.integers(0, 0x800, size=n)
        ext_ids = rng.integers(0, 1 << 29, size=n)
        pick = rng.integers(0, len(self.keys), size=n)
        real_pick = rng.integers(0, len(self.setup.real), size=n)
        flips = rng.integers(1, 4, size=n)
        bits = rng.integers(0, 64, size=(n, 3))
        dts = rng.exponential(1e-3, size=n)
        times = rng.random(n)
        out = []
        channel = self.setup.channel
        for i in range(n):
            kind = KINDS[kinds[i]]
            flags = 0
            ch = channel
            fix = -1
            if kind == "near_valid":
                key = self.keys[pick[i]]
                dec = self.messages[key]
                data = bytearray(payload[i, :dec.length].tobytes())
                flags = (FLAG_EXTENDED if dec.extended else 0) | (FLAG_FD if dec.fd else 0)
                fix = key
                ident = key & ~EXTENDED_KEY
            elif kind in ("real_mutated", "real_mutated_fixed"):
                ident, flags, raw = self.setup.real[real_pick[i]]
                data = bytearray(raw)
                for j in range(flips[i]):
                    b = int(bits[i, j]) % (8 * len(data)) if data else 0
                    if data:
                        data[b // 8] ^= 1 << (b % 8)
                if kind == "real_mutated_fixed":
                    fix = ident | (EXTENDED_KEY if flags & FLAG_EXTENDED else 0)
            elif kind == "profile_id_random":
                key = self.keys[pick[i]]
                ident = key & ~EXTENDED_KEY
                flags = int(rng.integers(0, 64)) & (FLAG_EXTENDED | FLAG_FD | FLAG_BRS)
                length = int(fd_len[i]) if flags & FLAG_FD and lengths[i] > 4 else int(lengths[i])
                data = bytearray(payload[i, :length].tobytes())
            elif kind == "random_std":
                ident = int(std_ids[i])
                data = bytearray(payload[i, :lengths[i]].tobytes())
            elif kind == "random_ext":
                ident = int(ext_ids[i])
                flags = FLAG_EXTENDED
                data = bytearray(payload[i, :lengths[i]].tobytes())
            elif kind == "fd":
                key = self.keys[pick[i]]
                ident = key & ~EXTENDED_KEY if lengths[i] < 4 else int(std_ids[i])
                flags = FLAG_FD | (FLAG_BRS if lengths[i] & 1 else 0)
                data = bytearray(payload[i, :fd_len[i]].tobytes())
            elif kind == "remote":
                key = self.keys[pick[i]]
                ident = key & ~EXTENDED_KEY if lengths[i] < 5 else int(std_ids[i])
                flags = FLAG_REMOTE
                data = bytearray()
            elif kind == "error":
                ident = int(ext_ids[i]) & 0x1FFFFFFF
                flags = FLAG_ERROR
                data = bytearray(payload[i, :8].tobytes())
            else:  # other_channel: a profile ID on another channel (or none) of the log
                ident, flags, raw = self.setup.real[real_pick[i]]
                data = bytearray(raw)
                ch = "can1" if channel else ""
                if not channel:
                    kind = "real_mutated"  # a profile without a channel takes every channel
            # Time: ~1 ms apart; 1 % duplicated, 1 % back by up to 0.5 s, 0.01 % jumps.
            u = times[i]
            if u < 0.01:
                t = self.t
            elif u < 0.02:
                t = self.t - 0.5 * float(rng.random())
            elif u < 0.0201:
                t = self.t + 5.0
            elif u < 0.0202:
                t = self.t - 5.0
            else:
                t = self.t + float(dts[i])
            if t > self.t or u >= 0.0201:
                self.t = t
            out.append((kind, t, ident, flags, data, ch, fix))
        return out


def check_outputs(out: EstimatorOutputs) -> None:
    for name in OUTPUT_FIELDS:
        value = getattr(out, name)
        assert math.isfinite(value), f"{name} = {value} at step {out.steps}"


def check_frames(frames: list[tuple[int, bytearray]], decode: Any) -> None:
    for arbitration_id, buf in frames:
        values = decode(arbitration_id, bytes(buf), decode_choices=False)
        for name, value in values.items():
            assert math.isfinite(value), f"0x{arbitration_id:X} {name} = {value}"


def fuzz(setup: Setup, n: int, seed: int) -> tuple[FuzzResult, Pipeline, StepClock]:
    """The volume driver: n frames through the replay's loop (StepClock, feed, step with
    encoding, CSV line) with the checks of the module docstring."""
    pipeline = Pipeline(setup.config, setup.profile, setup.db)
    estimates = cantools.database.load_file(str(setup.config.estimates_dbc_path))
    decode = estimates.decode_message
    res = FuzzResult()
    out = pipeline.outputs
    every = 1 if n <= 100_000 else DECODE_EVERY

    def run_step(t_s: float) -> None:
        frames = pipeline.step(t_s, True)
        res.steps += 1
        check_outputs(out)
        line = csv_line(out)
        assert "nan" not in line and "inf" not in line, line
        res.csv_lines += 1
        if out.valid:
            res.valid_steps += 1
        if res.steps % every == 0:
            check_frames(frames, decode)
            res.decoded_steps += 1

    clock = StepClock(setup.config.tuning.sample_time_s, run_step)
    source = FrameSource(setup, pipeline.decoder, seed)
    feed = pipeline.feed
    done = 0
    while done < n:
        batch = source.chunk(min(65536, n - done))
        for kind, t, ident, flags, data, ch, fix in batch:
            if fix >= 0:
                source.fix(fix, data)
            if t > clock.next_t or t < clock.last_t or t - t != 0.0:
                if not clock.frame(t):
                    continue
            else:
                clock.last_t = t
            cause = feed(t, ident, flags, data, ch)
            res.causes[cause] += 1
            res.kinds[kind] += 1
            if kind == "near_valid" and cause not in (codes.USED, codes.FLAGGED, codes.RANGE):
                res.near_valid_bad[cause] += 1
        done += len(batch)
    clock.finish()
    res.frames = done
    return res, pipeline, clock


def decoder_counts(decoder: InputDecoder) -> Counter[str]:
    """The decoder's own counts by cause (summed over messages)."""
    counts: Counter[str] = Counter()
    for dec in decoder.messages.values():
        counts.update(dec.counts)
        counts[codes.USED] += dec.used
        counts[codes.FLAGGED] += dec.flagged
    counts[codes.UNKNOWN_ID] += sum(decoder.unknown.values())
    counts[codes.OTHER_CHANNEL] += decoder.other_channel
    counts[codes.ERROR_FRAME] += decoder.error_frames
    counts[codes.REMOTE] += decoder.remote_frames
    return +counts


def by_cause(decoder: InputDecoder) -> list[tuple[str, int]]:
    counts = decoder_counts(decoder)
    return [(c, counts[c]) for c in ALL_CAUSES] + [
        ("counter_jumps (frames used)", sum(d.counter_jumps for d in decoder.messages.values()))]


def report(name: str, res: FuzzResult, pipeline: Pipeline, clock: StepClock) -> str:
    lines = [f"fuzz {name}: {res.frames} frames, {res.steps} steps ({res.valid_steps} with an "
             f"output group valid), estimate frames of {res.decoded_steps} steps decoded, "
             f"{res.csv_lines} CSV lines; rls resets {pipeline.estimator.rls_resets}, rls "
             f"non-finite rows {pipeline.estimator.rls_nonfinite_inputs}",
             "  by cause: " + ", ".join(f"{c} {n}" for c, n in by_cause(pipeline.decoder)),
             f"  accounted for: {sum(decoder_counts(pipeline.decoder).values())} of "
             f"{res.frames} frames in (used + flagged + rejected by cause + not in the profile"
             " + other channel + remote + error)",
             "  by kind: " + ", ".join(f"{k} {res.kinds[k]}" for k in KINDS),
             f"  clock: {clock.stats}"]
    return "\n".join(lines)


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_random_frames_volume(name: str, fuzz_frames: int) -> None:
    setup = setup_for(name)
    res, pipeline, clock = fuzz(setup, fuzz_frames, seed=7)
    if fuzz_frames > 100_000:  # the documented long run's own output
        print("\n" + report(name, res, pipeline, clock))
    decoder = pipeline.decoder
    # Every frame counted once, and the decoder's counts are the causes feed returned.
    assert sum(res.causes.values()) == res.frames == fuzz_frames
    # (feed returns USED for a flagged frame too: it is used, its values marked invalid)
    counts = decoder_counts(decoder)
    assert counts[codes.USED] + counts[codes.FLAGGED] == res.causes[codes.USED]
    assert counts[codes.FLAGGED] > 0
    assert +Counter({k: v for k, v in counts.items() if k != codes.FLAGGED}) == +Counter(
        {k: v for k, v in res.causes.items() if k != codes.USED}) + Counter(
        {codes.USED: counts[codes.USED]})
    # Exact counts the generator knows: error and remote frames, other channel.
    assert res.causes[codes.ERROR_FRAME] == res.kinds["error"]
    known = set(decoder.handlers)
    assert res.causes[codes.REMOTE] <= res.kinds["remote"]
    assert res.causes[codes.REMOTE] > 0
    if setup.channel:
        assert res.causes[codes.OTHER_CHANNEL] == res.kinds["other_channel"] > 0
    # Near-valid frames pass every frame check: only their values can reject them.
    assert not res.near_valid_bad, res.near_valid_bad
    assert res.causes[codes.USED] + res.causes[codes.FLAGGED] > 0.2 * res.frames
    # Each rejection cause is reached.
    # (wrong_frame_type is not reached any more: CAN FD or not is the frame's own since
    # issue 14, and an ID of the other type is another ID)
    for cause in (codes.UNKNOWN_ID, codes.LENGTH):
        assert res.causes[cause] > 0, cause
    if any(d.algorithm for d in decoder.messages.values()):
        assert res.causes[codes.CHECKSUM] > 0
    if any(d.counter for d in decoder.messages.values()):
        assert res.causes[codes.COUNTER] > 0
    assert any(k & EXTENDED_KEY for k in decoder.unknown)
    assert not known & set(decoder.unknown)
    # Steps ran, every one checked, and the clock counted the time anomalies.
    assert res.steps == pipeline.steps == res.csv_lines > 0
    assert clock.stats.out_of_order > 0 and clock.stats.time_jumps > 0
    # The random values never reached an estimate unflagged as far as the RLS could tell:
    # any reset would mean a non-finite or indefinite result got in.
    assert pipeline.estimator.rls_resets == 0


# --- hypothesis: short frame lists through the replay loop itself --------------------------

def _frame_strategy(setup: Setup) -> st.SearchStrategy[tuple[float, int, int, bytes, str]]:
    decoder = InputDecoder(setup.profile, setup.config.vehicle)
    ids = sorted(decoder.frame_ids)
    ident = st.one_of(st.sampled_from(ids), st.integers(0, 0x7FF), st.integers(0, (1 << 29) - 1))
    flags = st.sampled_from((0, 0, 0, FLAG_EXTENDED, FLAG_FD, FLAG_FD | FLAG_BRS, FLAG_REMOTE,
                             FLAG_ERROR, FLAG_EXTENDED | FLAG_FD))
    length = st.one_of(st.integers(0, 8), st.sampled_from(FD_LENGTHS))
    real = st.sampled_from(setup.real[:2000]).map(lambda f: (f[0], f[1], f[2]))
    random_frame = st.tuples(ident, flags, length.flatmap(lambda n: st.binary(min_size=n,
                                                                                max_size=n)))
    frame = st.one_of(real, random_frame)
    dt = st.one_of(st.just(0.0), st.floats(0.0, 0.02), st.floats(-2.0, 2.0),
                   st.sampled_from((3600.0, -3600.0, math.inf, -math.inf, math.nan)))
    channel = st.sampled_from((setup.channel, setup.channel, "can1"))
    return st.tuples(dt, frame, channel).map(lambda x: (x[0], *x[1], x[2]))  # type: ignore


def _replay_frames(setup: Setup, frames: list[tuple[float, int, int, bytes, str]]) -> None:
    t = 100.0
    timed = []
    for dt, ident, flags, data, ch in frames:
        t_frame = t + dt
        if math.isfinite(t_frame):
            t = t_frame
        timed.append((t_frame, ident, flags, data, ch))
    sink = io.StringIO()
    steps: list[int] = []

    def on_step(out: EstimatorOutputs) -> None:
        check_outputs(out)
        steps.append(out.steps)

    result = replay_log(setup.config, setup.profile, setup.db, Path("fuzz"), csv_out=sink,
                        frames=iter(timed), on_step=on_step)
    lines = sink.getvalue().splitlines()
    assert len(lines) == result.steps + 1 == len(steps) + 1
    assert not any("nan" in line or "inf" in line for line in lines[1:])
    # Every frame is accounted for once (counter jumps are counted frames already used).
    total = sum(v for name, counts in result.by_message.items() for k, v in counts.items()
                if k not in ("counter_jumps", "torque_saturated"))
    ids = InputDecoder(setup.profile, setup.config.vehicle).frame_ids  # the replay's filter
    bad_times = sum(1 for x in timed if not abs(x[0]) <= MAX_TIMESTAMP_S
                    and (x[1] in ids or x[2] & FLAG_ERROR))
    assert result.clock.non_finite == bad_times
    assert total + bad_times == result.frames == len(frames)
    # No burst: a step per sample time of the time the frames span, at most.
    span = [x[0] for x in timed if math.isfinite(x[0])]
    if span:
        limit = sum(min(abs(b - a), 1.0) for a, b in itertools.pairwise(span))
        assert result.steps <= limit / setup.config.tuning.sample_time_s + 2 * len(frames) + 2


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_hypothesis_frames_through_replay(name: str) -> None:
    setup = setup_for(name)

    @settings(max_examples=60, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(st.lists(_frame_strategy(setup), min_size=0, max_size=300))
    def run(frames: list[tuple[float, int, int, bytes, str]]) -> None:
        _replay_frames(setup, frames)

    run()


def test_near_valid_frame_is_used_or_range_rejected() -> None:
    """The generator's near-valid frames pass the frame checks (else the fuzz would not
    reach the estimator): for the reference profile, every message, 200 payloads."""
    setup = setup_for("reference")
    pipeline = Pipeline(setup.config, setup.profile, setup.db)
    source = FrameSource(setup, pipeline.decoder, seed=1)
    rng = np.random.default_rng(2)
    for key, dec in pipeline.decoder.messages.items():
        for _ in range(200):
            data = bytearray(rng.integers(0, 256, dec.length, dtype=np.uint8).tobytes())
            source.fix(key, data)
            cause = pipeline.feed(1.0, key & ~EXTENDED_KEY,
                                  FLAG_EXTENDED if dec.extended else 0, data)
            assert cause in (codes.USED, codes.FLAGGED, codes.RANGE), (dec.name, cause)
