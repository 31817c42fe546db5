"""Time anomalies in logs and replays (issue 7, bad input: time).

The simulated lane change is replayed through the replay's own loop (``replay_log`` with
the frames given, so the ID filter, the StepClock and the summary are the real ones) clean
and with its timestamps broken: a frame late, the clock going back by an hour, jumping
forward by hours, every frame duplicated, the messages out of order between each other
(a log merged from two sources), and timestamps that are no time (NaN, +-inf, 1e300).
Checked: no crash, the anomaly counted where the summary shows it (``ClockStats``, per
message counts), the number of steps that of the clean run (no burst: an hour's gap skips
its 360,000 steps), and the estimates back to the clean run's after the anomaly.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tireforce.can.input_frames import COUNTER
from tireforce.config import load_config
from tireforce.estimator.outputs import (
    HEALTH_AX,
    HEALTH_FRAME_REJECTED,
    HEALTH_TIMING,
    VALID_FY_AXLE,
    EstimatorOutputs,
)
from tireforce.logs.frames import LogFrame
from tireforce.pipeline import MAX_TIMESTAMP_S, StepClock
from tireforce.replay import (
    ReplayResult,
    format_summary,
    load_estimates_db,
    load_replay_profile,
    replay_log,
)
from tireforce.sim import simulate

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config" / "tireforce.yaml"
FORCES = ("fx_fl_n", "fx_fr_n", "fy_front_n", "fy_rear_n", "fx_rear_n", "fz_fl_n", "fy_fl_n")
RECOVERY_LIMIT_S = 1.0
_CACHE: dict[str, Any] = {}


def _setup() -> tuple[Any, Any, Any, list[LogFrame]]:
    if "sim" not in _CACHE:
        config = load_config(CONFIG)
        _CACHE["sim"] = (config, load_replay_profile(config), load_estimates_db(config),
                         simulate("lane_change", config, seed=0).frames)
    return _CACHE["sim"]  # type: ignore[no-any-return]


def replay(frames: list[LogFrame]) -> tuple[ReplayResult, np.ndarray]:
    """Replay ``frames``; returns the result and one row per step: t, valid, input_health,
    then FORCES."""
    config, profile, db, _ = _setup()
    rows: list[tuple[float, ...]] = []

    def on_step(out: EstimatorOutputs) -> None:
        rows.append((out.t_s, out.valid, out.input_health, *(getattr(out, f) for f in FORCES)))

    result = replay_log(config, profile, db, Path("anomalies.log"), frames=iter(frames),
                        on_step=on_step)
    a = np.array(rows)
    assert np.all(np.isfinite(a))
    return result, a


def clean() -> tuple[ReplayResult, np.ndarray]:
    if "clean" not in _CACHE:
        _CACHE["clean"] = replay(_setup()[3])
    return _CACHE["clean"]  # type: ignore[no-any-return]


def differs_after(rows: np.ndarray, ref: np.ndarray, shift_s: float = 0.0) -> float:
    """The last step time (in the clean run's time) at which a force differs from the clean
    run by more than 1 % of its peak (10 N at least) or the valid bits differ; -inf if
    none. Steps are matched by time (minus ``shift_s``)."""
    t = np.round((rows[:, 0] - shift_s) * 100).astype(np.int64)
    t_ref = np.round(ref[:, 0] * 100).astype(np.int64)
    common, i, j = np.intersect1d(t, t_ref, return_indices=True)
    assert len(common) > 0.9 * len(rows)
    bad = rows[i, 1] != ref[j, 1]
    for c in range(3, rows.shape[1]):
        tol = max(10.0, 0.01 * float(np.max(np.abs(ref[:, c]))))
        bad |= np.abs(rows[i, c] - ref[j, c]) > tol
    return float(ref[j[bad], 0].max()) if bad.any() else -math.inf


def test_clean_run_counts_nothing() -> None:
    result, rows = clean()
    assert result.clock.out_of_order == result.clock.time_jumps == result.clock.non_finite == 0
    assert result.steps == len(rows) > 990
    assert not np.any(rows[1:, 2].astype(int) & HEALTH_TIMING)


def test_a_frame_older_than_the_one_before() -> None:
    frames = list(_setup()[3])
    ref_result, ref = clean()
    k = next(i for i, f in enumerate(frames) if f[0] > 4.0 and f[1] == 0x130)
    old = (frames[k][0] - 0.5, *frames[k][1:])  # an IMU frame replayed 0.5 s too early...
    frames.insert(k + 20, old)  # ...arriving after newer ones: out of order
    result, rows = replay(frames)
    assert result.clock.out_of_order == 1 and result.clock.time_jumps == 0
    assert result.steps == ref_result.steps
    # its repeated counter, or its values: not used, or used and flagged by the timeout
    assert differs_after(rows, ref) < frames[k + 20][0] + RECOVERY_LIMIT_S


@pytest.mark.parametrize("gap_h", [1.0, 30.0, 1e5])
def test_time_jumping_forward_by_hours(gap_h: float) -> None:
    """The recorder's clock jumps forward by ``gap_h`` hours at 4 s: one time jump, the
    hour's 360,000 steps skipped, not run; one timing fault; the estimates after it those
    of the clean run (shifted by the gap) within RECOVERY_LIMIT_S."""
    frames = _setup()[3]
    ref_result, ref = clean()
    gap = gap_h * 3600.0
    jumped = [(t + gap if t >= 4.0 else t, *rest) for t, *rest in frames]
    result, rows = replay(jumped)  # type: ignore[arg-type]
    assert result.clock.time_jumps == 1
    dt = 0.01
    assert abs(result.clock.skipped_steps - gap / dt) <= 1
    assert abs(result.steps - ref_result.steps) <= 1
    assert np.sum(rows[1:, 2].astype(int) & HEALTH_TIMING > 0) == 1
    after = rows[rows[:, 0] > 4.0 + gap]
    assert differs_after(after, ref, shift_s=gap) < 4.0 + RECOVERY_LIMIT_S


def test_time_going_back_by_an_hour() -> None:
    """A clock reset at 4 s by -1 h: counted once, the steps restart at the new time, the
    estimates after it those of the clean run (shifted) within RECOVERY_LIMIT_S."""
    frames = _setup()[3]
    ref_result, ref = clean()
    back = [(t - 3600.0 if t >= 4.0 else t, *rest) for t, *rest in frames]
    result, rows = replay(back)  # type: ignore[arg-type]
    assert result.clock.time_jumps == 1 and result.clock.out_of_order == 0
    assert abs(result.steps - ref_result.steps) <= 1
    after = rows[rows[:, 0] < 0.0]
    assert len(after) > 590
    assert differs_after(after, ref, shift_s=-3600.0) < 4.0 + RECOVERY_LIMIT_S


def test_every_frame_duplicated() -> None:
    """A logger that writes every frame twice: the copies of messages with a rolling
    counter are rejected (repeated counter, counted, INPUT_HEALTH bit 9), the others used
    again; the forces are identical to the clean run's, float for float."""
    frames = _setup()[3]
    ref_result, ref = clean()
    doubled = [f for frame in frames for f in (frame, frame)]
    result, rows = replay(doubled)
    _, profile, _, _ = _setup()
    with_counter = {profile.database.get_message_by_name(n).frame_id for n in profile.checks}
    copies = sum(1 for f in frames if f[1] in with_counter)
    rejected = sum(c.get(COUNTER, 0) for c in result.by_message.values())
    assert rejected == copies > 2000
    assert result.frames == 2 * len(frames)
    assert result.clock.out_of_order == 0 and result.steps == ref_result.steps
    assert np.array_equal(rows[:, 3:], ref[:, 3:]) and np.array_equal(rows[:, 1], ref[:, 1])
    assert np.all(rows[5:, 2].astype(int) & HEALTH_FRAME_REJECTED)


def test_messages_out_of_order_between_each_other() -> None:
    """Frames shuffled within 5 ms (a log merged from sources with their own buffering):
    out of order frames counted, no crash, the same number of steps, and FyF within 2 % of
    its peak of the clean run (a step may get a frame one period older)."""
    frames = list(_setup()[3])
    ref_result, ref = clean()
    rng = np.random.default_rng(3)
    key = [f[0] + 0.005 * rng.random() for f in frames]
    shuffled = [frames[i] for i in np.argsort(key, kind="stable")]
    result, rows = replay(shuffled)
    assert result.clock.out_of_order > 500
    assert result.clock.time_jumps == 0
    assert result.steps == ref_result.steps
    both = (rows[:, 1].astype(int) & ref[:, 1].astype(int) & VALID_FY_AXLE) > 0
    assert both.mean() > 0.9
    c = 3 + FORCES.index("fy_front_n")
    err = np.max(np.abs(rows[both, c] - ref[both, c])) / np.max(np.abs(ref[:, c]))
    assert err < 0.05
    rms = np.sqrt(np.mean((rows[both, c] - ref[both, c]) ** 2)) / np.max(np.abs(ref[:, c]))
    assert rms < 0.02


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e300, -1e300])
def test_timestamps_that_are_no_time(bad: float) -> None:
    """Three frames stamped NaN, +-inf or +-1e300: counted (``frames with a bad time`` in the
    summary), not fed, the rest of the log replayed as if they had been lost."""
    frames = list(_setup()[3])
    ref_result, ref = clean()
    idx = [next(i for i, f in enumerate(frames) if f[0] > t and f[1] == 0x130)
           for t in (0.5, 3.0, 6.0)]
    for i in idx:
        frames[i] = (bad, *frames[i][1:])
    result, rows = replay(frames)
    assert result.clock.non_finite == 3
    assert result.clock.time_jumps == 0 and result.clock.out_of_order == 0
    assert result.steps == ref_result.steps
    fed = sum(v for c in result.by_message.values() for k, v in c.items()
              if k not in ("counter_jumps", "torque_saturated"))
    assert fed == len(frames) - 3
    assert "frames with a bad time 3 (not fed)" in "\n".join(format_summary(result))
    assert differs_after(rows, ref) < 6.0 + RECOVERY_LIMIT_S


def test_an_infinite_timestamp_does_not_keep_a_value_fresh() -> None:
    """An IMU frame stamped +inf, then the IMU silent for 0.5 s: its inputs time out as
    usual (before, the frame was fed with t = inf and looked fresh for ever)."""
    frames = list(_setup()[3])
    k = next(i for i, f in enumerate(frames) if f[0] > 3.0 and f[1] == 0x130)
    frames[k] = (math.inf, *frames[k][1:])
    frames = [f for f in frames if not (f[1] == 0x130 and 3.0 < f[0] < 3.5)]
    _, rows = replay(frames)
    window = (rows[:, 0] > 3.1) & (rows[:, 0] < 3.5)
    assert np.all(rows[window, 2].astype(int) & HEALTH_AX)
    assert not np.any(rows[window, 1].astype(int) & VALID_FY_AXLE)


def test_step_clock_directly() -> None:
    steps: list[float] = []
    clock = StepClock(0.01, steps.append)
    assert clock.frame(10.0)
    assert clock.frame(10.1) and len(steps) == 10
    assert not clock.frame(math.nan) and not clock.frame(MAX_TIMESTAMP_S * 2)
    assert clock.frame(10.1)  # a duplicate time: nothing due
    assert clock.frame(10.1 + 7200.0)  # two hours forward: skipped, counted
    # (the steps to just before the new time skipped, the one due before it run)
    assert clock.stats.time_jumps == 1 and len(steps) == 11
    assert clock.stats.skipped_steps == 7200 * 100 - 1
    assert clock.frame(-5.0)  # back by two hours: restart
    assert clock.stats.time_jumps == 2
    assert clock.frame(-4.9) and steps[-1] == pytest.approx(-4.905)
    assert clock.stats.non_finite == 2
