"""Physically impossible but well-formed inputs (issue 7, bad input).

The simulated lane change (80 km/h, the steering sine from 2 to 5 s) is run clean and with
one input corrupted over a window in the middle of the manoeuvre, through the whole
pipeline (frames -> decoder -> estimator). Two ways of corrupting:

* in the frames (the DBC can carry the value: the frame is re-encoded by cantools with its
  counter and checksum intact, so only the estimator can catch it);
* after decoding (values no DBC signal of ours can carry: 10^4 rad/s, 50 g, NaN and inf;
  our DBCs have no float signal and a profile cannot map one, see
  ``test_a_float_signal_is_refused``): the decoder's ``fill`` is wrapped to overwrite
  the input it has just filled.

Checked for every class: on every step of the window the input's health bit is set and the
output groups that depend on it are flagged invalid; no RLS saw a non-finite row or reset;
after the window the estimates come back to those of the clean run (every force of every
valid group within 1 % of its peak, 10 N at least, with the same valid bits) within
RECOVERY_LIMIT_S, and stay there to the end.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import hand_vehicle
from tireforce.can.checksums import ALGORITHMS
from tireforce.can.input_frames import COUNTER
from tireforce.config import ConfigError, load_config
from tireforce.estimator import core
from tireforce.estimator.inputs import EstimatorInputs
from tireforce.estimator.outputs import (
    HEALTH_AX,
    HEALTH_AY,
    HEALTH_STEERING,
    HEALTH_TORQUE,
    HEALTH_WHEEL_SPEED,
    HEALTH_YAW_RATE,
    VALID_FX_FRONT,
    VALID_FX_REAR,
    VALID_FY_AXLE,
    VALID_FY_WHEEL,
    VALID_FZ,
)
from tireforce.logs.frames import LogFrame
from tireforce.params import TireforceConfig
from tireforce.pipeline import Pipeline, StepClock
from tireforce.replay import load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import simulate

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config" / "tireforce.yaml"
FORCES = ("fx_fl_n", "fx_fr_n", "fy_front_n", "fy_rear_n", "fx_rear_n", "fz_fl_n", "fz_fr_n",
          "fz_rl_n", "fz_rr_n", "fy_fl_n", "fy_fr_n")
GROUP_OF = {"fx_fl_n": VALID_FX_FRONT, "fx_fr_n": VALID_FX_FRONT, "fy_front_n": VALID_FY_AXLE,
            "fy_rear_n": VALID_FY_AXLE, "fx_rear_n": VALID_FX_REAR, "fz_fl_n": VALID_FZ,
            "fz_fr_n": VALID_FZ, "fz_rl_n": VALID_FZ, "fz_rr_n": VALID_FZ,
            "fy_fl_n": VALID_FY_WHEEL, "fy_fr_n": VALID_FY_WHEEL}
WINDOW = (3.0, 3.5)
"""The corrupted stretch [s]: the middle of the lane change (steering from 2 to 5 s)."""
RECOVERY_LIMIT_S = 0.6
PLANAR = VALID_FY_AXLE | VALID_FX_REAR | VALID_FY_WHEEL
ALL_FORCE_GROUPS = VALID_FX_FRONT | PLANAR | VALID_FZ


@dataclass
class Run:
    t: np.ndarray
    forces: dict[str, np.ndarray]
    valid: np.ndarray
    health: np.ndarray
    pipeline: Pipeline


_CACHE: dict[str, Any] = {}


def setup(steer_limit: float | None = None) -> tuple[TireforceConfig, Any, Any, list[LogFrame]]:
    if "sim" not in _CACHE:
        config = load_config(CONFIG)
        _CACHE["sim"] = (config, load_replay_profile(config), load_estimates_db(config),
                         simulate("lane_change", config, seed=0).frames)
    config, profile, db, frames = _CACHE["sim"]
    if steer_limit is not None:
        vehicle = dataclasses.replace(config.vehicle, max_steering_wheel_angle_rad=steer_limit)
        config = dataclasses.replace(config, vehicle=vehicle)
    return config, profile, db, frames


def drive(frames: list[LogFrame], corrupt: Callable[[float, EstimatorInputs], None] | None = None,
          steer_limit: float | None = None) -> Run:
    """The replay's loop over ``frames``; ``corrupt(t, inputs)`` after each decoder fill."""
    config, profile, db, _ = setup(steer_limit)
    pipeline = Pipeline(config, profile, db)
    if corrupt is not None:
        fill = pipeline.decoder.fill

        def corrupted_fill(t_s: float, inp: EstimatorInputs) -> int:
            rejected = fill(t_s, inp)
            corrupt(t_s, inp)
            return rejected

        pipeline.decoder.fill = corrupted_fill  # type: ignore[method-assign]
    rows: list[tuple[float, ...]] = []
    out = pipeline.outputs

    def step(t_s: float) -> None:
        pipeline.step(t_s, True)
        rows.append((out.t_s, *(getattr(out, f) for f in FORCES), out.valid, out.input_health))

    clock = StepClock(config.tuning.sample_time_s, step)
    for t_s, ident, flags, data, channel in frames:
        if clock.frame(t_s):
            pipeline.feed(t_s, ident, flags, data, channel)
    clock.finish()
    a = np.array(rows)
    return Run(t=a[:, 0], forces={f: a[:, 1 + i] for i, f in enumerate(FORCES)},
               valid=a[:, -2].astype(int), health=a[:, -1].astype(int), pipeline=pipeline)


def clean() -> Run:
    if "clean" not in _CACHE:
        _CACHE["clean"] = drive(setup()[3])
    run: Run = _CACHE["clean"]
    return run


def in_window(t_s: float) -> bool:
    return WINDOW[0] <= t_s < WINDOW[1]


def recovery_s(run: Run, ref: Run, after_s: float) -> float:
    """Time after ``after_s`` from which every force of every valid group is within 1 % of
    its peak (10 N at least) of ``ref`` with the same valid bits, to the end; inf if never."""
    assert np.array_equal(run.t, ref.t)
    ok = run.valid == ref.valid
    for f in FORCES:
        tol = max(10.0, 0.01 * float(np.max(np.abs(ref.forces[f]))))
        same = np.abs(run.forces[f] - ref.forces[f]) <= tol
        ok &= same | ((ref.valid & GROUP_OF[f]) == 0)
    bad = np.nonzero(~ok & (run.t >= after_s))[0]
    if len(bad) == 0:
        return 0.0
    last = bad[-1]
    return math.inf if last == len(run.t) - 1 else float(run.t[last + 1] - after_s)


def check(run: Run, health_bit: int, invalid: int, window: tuple[float, float] = WINDOW,
          start_s: float | None = None) -> float:
    """The checks of the module docstring over ``window``, the run identical to the clean
    one before ``start_s`` (default: the window's start); returns the recovery time [s]."""
    ref = clean()
    w = (run.t >= window[0]) & (run.t < window[1])
    assert w.sum() == round((window[1] - window[0]) * 100)
    assert np.all(run.health[w] & health_bit), "health bit not set in the window"
    assert np.all(run.valid[w] & invalid == 0), "a dependent group flagged valid"
    # Before the window identical to the clean run.
    before = run.t < (window[0] if start_s is None else start_s)
    assert before.sum() > 250
    for f in FORCES:
        assert np.array_equal(run.forces[f][before], ref.forces[f][before])
    # The clean run has these groups valid over most of the window: the test sees a change.
    assert np.mean(ref.valid[w] & invalid == invalid) > 0.9
    est = run.pipeline.estimator
    assert est.rls_nonfinite_inputs == 0 and est.rls_resets == 0
    rec = recovery_s(run, ref, window[1])
    assert rec <= RECOVERY_LIMIT_S, f"recovered only after {rec} s"
    return rec


def set_input(name: str, value: float) -> Callable[[float, EstimatorInputs], None]:
    def corrupt(t_s: float, inp: EstimatorInputs) -> None:
        if in_window(t_s):
            setattr(inp, name, value)
    return corrupt


WHEELS = ("wheel_speed_fl_radps", "wheel_speed_fr_radps", "wheel_speed_rl_radps",
          "wheel_speed_rr_radps")
DECODED = [
    # (input, value, health bit, groups that must be invalid)
    ("wheel_speed_fl_radps", 1e4, HEALTH_WHEEL_SPEED, VALID_FX_FRONT | PLANAR),
    ("wheel_speed_rr_radps", -1e4, HEALTH_WHEEL_SPEED, VALID_FX_FRONT | PLANAR),
    ("ax_mps2", 50 * 9.80665, HEALTH_AX, ALL_FORCE_GROUPS),
    ("ay_mps2", -50 * 9.80665, HEALTH_AY, ALL_FORCE_GROUPS),
    ("yaw_rate_radps", 10.0, HEALTH_YAW_RATE, PLANAR),
    ("steering_wheel_angle_rad", 20.0, HEALTH_STEERING, PLANAR),
    ("torque_fl_nm", 1e5, HEALTH_TORQUE, VALID_FX_FRONT | VALID_FX_REAR),
]
NON_FINITE = [(name, value, bit, groups) for name, _, bit, groups in DECODED
              for value in (math.nan, math.inf, -math.inf)]


@pytest.mark.parametrize(("name", "value", "bit", "groups"), DECODED + NON_FINITE,
                         ids=[f"{d[0]}={d[1]:g}" for d in DECODED + NON_FINITE])
def test_impossible_decoded_value(name: str, value: float, bit: int, groups: int) -> None:
    window = WINDOW
    start_s = None
    if name.startswith("torque"):  # the torque is used torque_delay_s later
        config = setup()[0]
        delay = config.vehicle.drive.torque_delay_s
        window = (WINDOW[0] + delay, WINDOW[1] + delay)
        if config.tuning.method == "kalman":  # averaged over +-h samples around the time
            # it acts, which the samples' age (9 ms) puts up to a step nearer than the delay
            start_s = window[0] - (config.tuning.kalman.torque_window_half_width + 1) * 0.01
    run = drive(setup()[3], set_input(name, value))
    check(run, bit, groups, window, start_s)


# --- in the frames: re-encoded with the DBC, counter and checksum kept ----------------------

def reencode(frames: list[LogFrame], message: str, changes: dict[str, float],
             window: tuple[float, float] = WINDOW, hold: bool = False) -> list[LogFrame]:
    """The frames with ``message``'s signals set to ``changes`` in ``window``; ``hold``
    instead keeps the signals at their values of the window's first frame (a stuck sensor
    behind a live counter and checksum)."""
    _, profile, _, _ = setup()
    db = profile.database
    msg = db.get_message_by_name(message)
    checks = profile.checks.get(message)
    crc = ALGORITHMS[checks.checksum_algorithm] if checks and checks.checksum else None
    out: list[LogFrame] = []
    held: dict[str, float] | None = None
    for frame in frames:
        t, ident, flags, data, channel = frame
        if ident == msg.frame_id and window[0] <= t < window[1]:
            values = db.decode_message(ident, data, decode_choices=False, scaling=True)
            if hold:
                held = held or {k: values[k] for k in changes}
                values.update(held)
            else:
                values.update(changes)
            new = bytearray(db.encode_message(ident, values, strict=True))
            if crc is not None:
                i = len(new) - 1
                new[i] = crc(ident, new, i)
            out.append((t, ident, flags, bytes(new), channel))
        else:
            out.append(frame)
    return out


def test_wheel_speed_at_the_dbc_maximum_in_frames() -> None:
    """655.35 km/h (the signal's largest value, 607 rad/s): used by the decoder, caught by
    the estimator's 500 rad/s."""
    frames = reencode(setup()[3], "WHEEL_SPEEDS", {"WHEEL_SPEED_FL": 655.35})
    run = drive(frames)
    check(run, HEALTH_WHEEL_SPEED, VALID_FX_FRONT | PLANAR)
    assert run.pipeline.decoder.summary()["WHEEL_SPEEDS (0x140)"].get("out_of_range", 0) == 0


def test_ax_of_3_3_g_in_frames() -> None:
    frames = reencode(setup()[3], "IMU_DATA", {"ACCEL_X": 32.767})
    check(drive(frames), HEALTH_AX, ALL_FORCE_GROUPS)


def test_steering_beyond_lock_in_frames() -> None:
    """600 deg (10.5 rad): beyond the reference car's lock (max_steering_wheel_angle_rad
    9.5 in its vehicle file), within the 4 pi default of a vehicle file without the key."""
    assert setup()[0].vehicle.max_steering_wheel_angle_rad == 9.5
    frames = reencode(setup()[3], "STEERING", {"STEER_ANGLE": 600.0})
    check(drive(frames), HEALTH_STEERING, PLANAR)
    # Without the key (4 pi = 720 deg) the same frames are taken for a steering angle once
    # the jump into them (caught by the rate limit) has passed.
    loose = drive(frames, steer_limit=core.MAX_STEERING_WHEEL_RAD)
    w = (loose.t >= WINDOW[0]) & (loose.t < WINDOW[1])
    assert loose.health[w][0] & HEALTH_STEERING
    assert not np.any(loose.health[w][1:] & HEALTH_STEERING)


def test_max_steering_wheel_angle_is_validated() -> None:
    assert hand_vehicle(max_steering_wheel_angle_rad=8.0).max_steering_wheel_angle_rad == 8.0
    assert hand_vehicle().max_steering_wheel_angle_rad == 4.0 * math.pi
    for bad in (-1.0, 0.0, "9", math.inf):
        with pytest.raises(ConfigError) as err:
            hand_vehicle(max_steering_wheel_angle_rad=bad)
        text = str(err.value)
        assert "max_steering_wheel_angle_rad" in text and "hand_vehicle" in text
        assert len(text.strip().splitlines()) == 1


# --- jumps: one sample off, and a step that stays --------------------------------------------

JUMPS = [
    # (message, signal, change to the physical value, health bit, invalid groups)
    ("WHEEL_SPEEDS", "WHEEL_SPEED_FL", 100.0, HEALTH_WHEEL_SPEED, VALID_FX_FRONT | PLANAR),
    ("IMU_DATA", "YAW_RATE", 30.0, HEALTH_YAW_RATE, PLANAR),
    ("STEERING", "STEER_ANGLE", 120.0, HEALTH_STEERING, PLANAR),
]


@pytest.mark.parametrize(("message", "signal", "jump", "bit", "groups"), JUMPS,
                         ids=[j[1] for j in JUMPS])
def test_a_signal_jumping_for_one_frame(message: str, signal: str, jump: float, bit: int,
                                        groups: int) -> None:
    """One frame (10 ms) off by 100 km/h, 30 deg/s, 120 deg: within every absolute limit,
    beyond the rate limits (2000 rad/s^2, 25 rad/s^2, 30 rad/s): the step that uses it is
    flagged, and so are the next steps' derivatives taken from it."""
    frames = setup()[3]
    _, profile, _, _ = setup()
    ident = profile.database.get_message_by_name(message).frame_id
    first = next(f for f in frames if f[1] == ident and f[0] >= WINDOW[0])
    db = profile.database
    value = db.decode_message(ident, first[3], decode_choices=False)[signal]
    t0 = first[0]
    jumped = reencode(frames, message, {signal: value + jump}, window=(t0, t0 + 1e-6))
    run = drive(jumped)
    ref = clean()
    # The step after the frame is flagged for its input and invalid for its groups.
    k = int(np.searchsorted(run.t, t0))
    assert run.health[k] & bit and not run.valid[k] & groups
    assert not ref.health[k] & bit
    est = run.pipeline.estimator
    assert est.rls_nonfinite_inputs == 0 and est.rls_resets == 0
    rec = recovery_s(run, ref, float(run.t[k]))
    assert rec <= RECOVERY_LIMIT_S


def test_rate_limits_never_fire_on_clean_data() -> None:
    """The clean lane change and damped sine, and the real RAV4 drive: the same health
    and valid bits with the rate limits as without them."""
    import tireforce.estimator.core as c
    from tireforce.replay import replay_log

    def bits(config_path: Path, log: Path | None, scenario: str | None) -> list[tuple[int, int]]:
        config = load_config(config_path)
        rows: list[tuple[int, int]] = []
        frames = iter(simulate(scenario, config).frames) if scenario else None
        replay_log(config, load_replay_profile(config), load_estimates_db(config),
                   log or Path(str(scenario)), frames=frames,
                   on_step=lambda out: rows.append((out.valid, out.input_health)))
        return rows

    cases = [(CONFIG, None, "damped_sine"),
             (REPO / "config" / "toyota_rav4.yaml",
              REPO / "tests" / "data" / "toyota_rav4" / "toyota_rav4_2017_comma2k19_seg40.log",
              None)]
    limits = ("MAX_WHEEL_ACCEL_RADPS2", "MAX_YAW_ACCEL_RADPS2", "MAX_STEERING_RATE_RADPS")
    with_limits = [bits(*case) for case in cases]
    saved = {k: getattr(c, k) for k in limits}
    try:
        for k in limits:
            setattr(c, k, math.inf)
        without = [bits(*case) for case in cases]
    finally:
        for k, v in saved.items():
            setattr(c, k, v)
    assert with_limits == without
    assert all(len(rows) > 500 for rows in with_limits)


# --- stuck signals -----------------------------------------------------------------------------

def test_a_frozen_frame_is_rejected_and_times_out() -> None:
    """The IMU sends the same frame (counter included) over the window: every copy after the
    first is rejected (repeated counter, counted), the inputs time out after 50 ms, and
    everything recovers after the window."""
    frames = setup()[3]
    _, profile, _, _ = setup()
    imu = profile.database.get_message_by_name("IMU_DATA").frame_id
    frozen: bytes | None = None
    stuck: list[LogFrame] = []
    copies = 0
    for t, ident, flags, data, channel in frames:
        if ident == imu and in_window(t):
            if frozen is None:
                frozen = data
            else:
                copies += 1
        stuck.append((t, ident, flags, frozen if ident == imu and in_window(t) and frozen
                       else data, channel))
    run = drive(stuck)
    counts = run.pipeline.decoder.summary()["IMU_DATA (0x130)"]
    assert counts[COUNTER] == copies == 49
    # The 50 ms timeout: invalid from the first step after it to the window's end.
    timeout_end = (WINDOW[0] + 0.06, WINDOW[1])
    check(run, HEALTH_AX | HEALTH_AY | HEALTH_YAW_RATE, ALL_FORCE_GROUPS, timeout_end, WINDOW[0])


def test_a_silent_sender_times_out() -> None:
    frames = setup()[3]
    _, profile, _, _ = setup()
    steering = profile.database.get_message_by_name("STEERING").frame_id
    silent = [f for f in frames if not (f[1] == steering and in_window(f[0]))]
    run = drive(silent)
    check(run, HEALTH_STEERING, PLANAR, (WINDOW[0] + 0.06, WINDOW[1]), WINDOW[0])


@pytest.mark.parametrize(("signal", "health_bit"), [("YAW_RATE", HEALTH_YAW_RATE),
                                                    ("ACCEL_Y", HEALTH_AY)])
def test_a_value_frozen_behind_a_live_counter_is_flagged_after_stuck_s(
        signal: str, health_bit: int) -> None:
    """A sensor that freezes its value while its frames (counter, checksum) go on: the
    profile's ``stuck_s`` (0.2 s for the reference car's IMU signals) flags the input once
    the value has not changed for that long; before, the estimates are wrong and flagged
    valid (the detection's latency); after it they come back to the clean run's."""
    _, profile, _, _ = setup()
    stuck_s = {"YAW_RATE": profile.inputs["yaw_rate_radps"].stuck_s,
               "ACCEL_Y": profile.inputs["ay_mps2"].stuck_s}[signal]
    assert stuck_s == 0.2
    frames = reencode(setup()[3], "IMU_DATA", {signal: 0.0}, hold=True)
    run = drive(frames)
    ref = clean()
    flagged = (run.t >= WINDOW[0] + stuck_s + 0.011) & (run.t < WINDOW[1])
    assert flagged.sum() >= 25
    assert np.all(run.health[flagged] & health_bit)
    assert not np.any(run.valid[flagged] & VALID_FY_AXLE)
    early = (run.t >= WINDOW[0]) & (run.t < WINDOW[0] + stuck_s - 0.011)
    assert not np.any(run.health[early] & health_bit)  # frozen for less than stuck_s
    # Outside the window nothing was flagged for it, and the estimates recover.
    outside = (run.t < WINDOW[0]) | (run.t > WINDOW[1] + 0.05)
    assert not np.any(run.health[outside] & health_bit)
    assert recovery_s(run, ref, WINDOW[1]) <= RECOVERY_LIMIT_S


def test_stuck_detection_never_fires_on_the_clean_drives() -> None:
    """The reference car's simulated scenarios and the real RAV4 drive (ax, ay with
    stuck_s 0.5 s) never trip it: their noise moves the signals every few frames."""
    assert not np.any(clean().health & (HEALTH_YAW_RATE | HEALTH_AX | HEALTH_AY))
    rav4 = load_config(REPO / "config" / "toyota_rav4.yaml")
    profile = load_replay_profile(rav4)
    assert profile.inputs["ax_mps2"].stuck_s == 0.5
    assert profile.inputs["yaw_rate_radps"].stuck_s == math.inf
    health: list[int] = []
    replay_log(rav4, profile, load_estimates_db(rav4),
               REPO / "tests" / "data" / "toyota_rav4" / "toyota_rav4_2017_comma2k19_seg40.log",
               on_step=lambda o: health.append(o.input_health))
    moving = np.asarray(health[200:])  # after the start-up's timeouts
    assert len(moving) > 5000 and not np.any(moving & (HEALTH_AX | HEALTH_AY))


def test_a_float_signal_is_refused(tmp_path: Path) -> None:
    """NaN and inf can only come from a float signal: a profile that maps one is refused at
    start-up, one line naming the signal (so the NaN cases above are injected after
    decoding)."""
    from tireforce.can.profile import load_profile

    dbc = (REPO / "dbc" / "tireforce_inputs.dbc").read_text()
    dbc = dbc.replace("SG_ ACCEL_Y : 32|16@1- (0.001,0) [-32.768|32.767]",
                      "SG_ ACCEL_Y : 32|32@1- (1,0) [-100|100]", 1)
    dbc += "\nSIG_VALTYPE_ 304 ACCEL_Y : 1;\n"  # an IEEE float32 over bytes 4-7
    (tmp_path / "inputs.dbc").write_text(dbc)
    profile = (REPO / "config" / "profiles" / "reference.yaml").read_text()
    profile = profile.replace("../../dbc/tireforce_inputs.dbc", str(tmp_path / "inputs.dbc"))
    path = tmp_path / "profile.yaml"
    path.write_text(profile)
    with pytest.raises(ConfigError) as err:
        load_profile(path, setup()[0].vehicle)
    assert "ACCEL_Y" in str(err.value) and "float" in str(err.value)
