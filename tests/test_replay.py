"""Replay end to end: the real RAV4 log, synthetic drives as frames, bad logs, the CLI."""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import cantools
import numpy as np
import pytest

from conftest import CONFIG, REPO, without_stuck_checks
from tireforce.can.profile import load_profile
from tireforce.can.vehicle_frames import VehicleFrameEncoder
from tireforce.cli import main
from tireforce.config import load_config
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.outputs import (
    FLAG_DEGRADED_NO_TORQUE,
    HEALTH_TORQUE,
    MODE_COMBINED,
    MODE_TO_COMBINED,
    VALID_FX_FRONT,
    VALID_FX_REAR,
    VALID_FY_AXLE,
    VALID_FZ,
)
from tireforce.logs.frames import LogFrame
from tireforce.replay import (
    CSV_COLUMNS,
    load_estimates_db,
    load_replay_profile,
    replay_log,
)
from tireforce.synthetic import demo_drive, steady_circle, synthesize
from tireforce.validation.metrics import estimate_lag_s

RAV4_DIR = REPO / "tests" / "data" / "toyota_rav4"
RAV4_LOG = RAV4_DIR / "toyota_rav4_2017_comma2k19_seg40.log"
RAV4_CONFIG = REPO / "config" / "toyota_rav4.yaml"

STEP_FIELDS = ("t_s", "mode", "valid", "input_health", "fy_front_n", "fy_rear_n",
               "ay_corrected_mps2", "fx_fl_n", "fx_fr_n", "fx_rear_n")


def run(config_path: Path, log: Path, frames: list[LogFrame] | None = None,
        out_log: Path | None = None, channel: str | None = "profile",
        noise_free: bool = False, method: str | None = None) -> tuple[Any, str, np.ndarray]:
    """``noise_free``: synthetic frames, without the profile's stuck-signal checks;
    ``method``: the tuning's, replaced."""
    cfg = load_config(config_path)
    if method is not None:
        cfg = dataclasses.replace(cfg, tuning=dataclasses.replace(cfg.tuning, method=method))
    steps: list[tuple[float, ...]] = []

    def on_step(o: EstimatorOutputs) -> None:
        steps.append(tuple(float(getattr(o, f)) for f in STEP_FIELDS))

    buf = io.StringIO()
    profile = load_replay_profile(cfg)
    if noise_free:
        profile = without_stuck_checks(profile)
    result = replay_log(cfg, profile, load_estimates_db(cfg), log, buf,
                        out_log=out_log, frames=iter(frames) if frames is not None else None,
                        on_step=on_step, channel=channel)
    return result, buf.getvalue(), np.array(steps)


@pytest.fixture(scope="module")
def rav4(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, str, np.ndarray, Path]:
    out_log = tmp_path_factory.mktemp("rav4") / "estimates.log"
    result, text, steps = run(RAV4_CONFIG, RAV4_LOG, out_log=out_log)
    return result, text, steps, out_log


def test_rav4_replays_end_to_end(rav4: tuple[Any, str, np.ndarray, Path]) -> None:
    result, text, _steps, _ = rav4
    assert result.frames == 98_800
    assert result.bad_lines == 0
    assert 5990 <= result.steps <= 6010  # 60 s at 100 Hz
    assert result.by_message["KINEMATICS (0x024)"]["used"] == 4974
    assert result.by_message["(other channel)"]["other_channel"] == 1200  # can1's 0x224
    rows = list(csv.reader(io.StringIO(text)))
    assert tuple(rows[0]) == CSV_COLUMNS
    values = np.array([[float(x) for x in r] for r in rows[1:]])
    assert np.all(np.isfinite(values))


def test_rav4_runs_in_the_degraded_mode_and_says_so(
        rav4: tuple[Any, str, np.ndarray, Path]) -> None:
    _, _, steps, _ = rav4
    valid = steps[:, 2].astype(int)
    health = steps[:, 3].astype(int)
    assert np.all(health & HEALTH_TORQUE)  # no torque on this car's bus, every step
    assert not np.any(valid & (VALID_FX_FRONT | VALID_FX_REAR))
    lateral = (valid & VALID_FY_AXLE) > 0
    # Invalid only in the first warm-up and in the warm-up after each switch to combined.
    warmup = round(load_config(RAV4_CONFIG).tuning.warmup_s * 100)
    mode = steps[:, 1].astype(int)
    assert np.all(lateral[warmup + 1:] | (mode[warmup + 1:] == MODE_TO_COMBINED))
    assert lateral.mean() > 0.98
    assert np.all(valid[lateral] & FLAG_DEGRADED_NO_TORQUE)
    result, _, _, _ = rav4
    assert result.valid_steps == {
        "Fx1 Fx2": 0, "FyF FyR": int(lateral.sum()), "FxR": 0,
        "Fz1-4": int(np.count_nonzero(valid & VALID_FZ)),
        "Fy1 Fy2": int(lateral.sum()), "degraded": int(lateral.sum())}


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_rav4_estimates_are_physically_plausible(method: str) -> None:
    """The real drive (a highway, its ay 0.16 m/s^2 RMS of which about 0.11 is the
    accelerometer's sample noise): FyF + FyR balances m ay as each method sees it, FyF / FyR
    near lr / lf in steady cornering, the forces well under what the tyres can give."""
    cfg = load_config(RAV4_CONFIG)
    _, _, steps = run(RAV4_CONFIG, RAV4_LOG, method=method)
    m = cfg.vehicle.mass_kg
    mode, valid = steps[:, 1], steps[:, 2].astype(int)
    fyf, fyr, ay = steps[:, 4], steps[:, 5], steps[:, 6]
    combined = (mode == MODE_COMBINED) & ((valid & VALID_FY_AXLE) > 0)
    assert combined.sum() > 1000  # the highway has curves
    if method == "rls":
        # FyF + FyR balances m ay as the RLS sees it (its memory: an EWMA with lambda).
        lam = cfg.tuning.combined_rls.forgetting_factor
        smoothed = np.zeros_like(ay)
        acc = 0.0
        for i, x in enumerate(m * ay):
            acc = lam * acc + (1.0 - lam) * x
            smoothed[i] = acc
        resid = (fyf + fyr - smoothed)[combined]
        # measured 0.6 % and 0.99998
        assert np.sqrt(np.mean(resid**2)) < 0.03 * np.sqrt(np.mean(smoothed[combined] ** 2))
        assert np.corrcoef((fyf + fyr)[combined], smoothed[combined])[0, 1] > 0.999
    else:
        # The filter's slow gains (the steering barely moves) smooth ay's noise: against m ay
        # averaged over a centred 0.25 s, correlation 0.88 and a lag of 35 ms (measured).
        smoothed = np.convolve(m * ay, np.ones(25) / 25, mode="same")
        inner = combined.copy()
        inner[:25] = inner[-25:] = False
        assert np.corrcoef((fyf + fyr)[inner], smoothed[inner])[0, 1] > 0.85
        assert abs(estimate_lag_s(fyf + fyr, smoothed, inner, 0.01)) < 0.06
    # In (near) steady cornering the yaw balance gives FyF / FyR = lr / lf (rls 1.31, kalman
    # 1.16 against 1.44).
    loaded = combined & (np.abs(fyr) > 100.0)
    ratio = float(np.median(fyf[loaded] / fyr[loaded]))
    v = cfg.vehicle
    assert ratio == pytest.approx(v.cog_to_rear_axle_m / v.cog_to_front_axle_m, rel=0.25)
    # a highway drive: lateral forces well under what the tyres could give
    assert np.max(np.abs(fyf + fyr)) < 0.3 * m * 9.81


def test_replay_is_deterministic() -> None:
    _, first, _ = run(RAV4_CONFIG, RAV4_LOG)
    _, second, _ = run(RAV4_CONFIG, RAV4_LOG)
    assert first == second


def test_out_log_decodes_like_the_csv(rav4: tuple[Any, str, np.ndarray, Path]) -> None:
    _, text, _, out_log = rav4
    db = cantools.database.load_file(str(REPO / "dbc" / "tireforce_estimates.dbc"))
    rows = list(csv.DictReader(io.StringIO(text)))
    proc = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line",
                           str(REPO / "dbc" / "tireforce_estimates.dbc")],
                          input=out_log.read_text().splitlines()[5000 * 6 + 1] + "\n",
                          capture_output=True, text=True, check=True)
    assert "TF_AXLE(" in proc.stdout  # the cantools CLI reads the log
    by_time: dict[str, dict[str, float]] = {}
    for line in out_log.read_text().splitlines():
        stamp, _channel, frame = line.split()[:3]
        fid, data = frame.split("#")
        decoded = db.decode_message(int(fid, 16), bytes.fromhex(data), decode_choices=False)
        by_time.setdefault(stamp.strip("()"), {}).update(decoded)
    assert len(by_time) == len(rows)
    for row in rows[::97]:
        frame = by_time[row["t"]]
        assert frame["FY_FRONT"] == pytest.approx(float(row["fy_front"]), abs=0.5)
        assert frame["FZ_RR"] == pytest.approx(float(row["fz_rr"]), abs=0.5)
        assert frame["STD_FY_FRONT"] == pytest.approx(float(row["std_fy_front"]), abs=0.25)
        assert frame["VALID"] == int(row["valid"])
        assert frame["INPUT_HEALTH"] == int(row["input_health"]) & 0xFFFF


def synthetic_frames(manoeuvre: Any) -> tuple[list[LogFrame], Any]:
    """A synthetic drive as the reference car's frames, 2 ms before each step."""
    cfg = load_config(CONFIG)
    assert cfg.profile_path is not None
    profile = load_profile(cfg.profile_path, cfg.vehicle)
    syn = synthesize(cfg.vehicle, cfg.tuning.sample_rate_hz, manoeuvre)
    enc = VehicleFrameEncoder(profile)
    inp = EstimatorInputs()
    frames: list[LogFrame] = []
    for k, t in enumerate(syn.t_s):
        syn.fill(k, inp)
        for i, (fid, data) in enumerate(enc.encode(inp)):
            frames.append((float(t) - 0.002 + 1e-4 * i, fid, 0, data, "can0"))
    return frames, syn


def test_synthetic_drive_through_frames_matches_the_estimator() -> None:
    """Frames encoded with dbc/tireforce_inputs.dbc, decoded by the profile: in steady
    cornering the replay gives the truth to 0.5 % despite the DBC's quantisation."""
    frames, syn = synthetic_frames(steady_circle())
    _, text, _steps = run(CONFIG, Path("synthetic.log"), frames=frames, noise_free=True)
    rows = list(csv.DictReader(io.StringIO(text)))
    last = rows[-1]
    k = len(syn.t_s) - 1
    for column in ("fx_fl", "fx_fr", "fy_front", "fy_rear", "fz_fl", "fz_rr", "fy_fl"):
        truth = float(syn.truth[column][k])
        assert float(last[column]) == pytest.approx(truth, rel=0.005), column
    assert int(last["valid"]) & 0x1F == 0x1F
    assert int(last["input_health"]) == 0


def test_synthetic_demo_through_frames_follows_the_direct_run() -> None:
    frames, syn = synthetic_frames(demo_drive())
    _, _, steps = run(CONFIG, Path("synthetic.log"), frames=frames, noise_free=True)
    cfg = load_config(CONFIG)
    est, inp, out = Estimator(cfg.vehicle, cfg.tuning), EstimatorInputs(), EstimatorOutputs()
    direct = []
    for k, t in enumerate(syn.t_s):
        syn.fill(k, inp)
        est.step(float(t) - 0.002, inp, out)
        direct.append(out.fy_front_n)
    # replay step j runs at t0 + j dt with the frames of sample j: compare in steady phases
    steady = slice(900, 1150)  # 9 to 11.5 s, in the circle
    replayed = steps[1:, 4][steady]
    assert np.max(np.abs(replayed - np.array(direct)[steady])) < 0.005 * np.max(np.abs(direct))


def test_bad_lines_are_reported_and_the_rest_processed(tmp_path: Path,
                                                       caplog: pytest.LogCaptureFixture) -> None:
    lines = RAV4_LOG.read_text().splitlines()[:3000]
    lines.insert(100, "(46408.6) can0 024#XYZ")
    lines.insert(200, "garbage garbage")
    lines.insert(300, "(notatime) can0 024#0000000000000000")
    text = "\n".join(lines)
    path = tmp_path / "broken.log"
    path.write_text(text[:-7])  # and cut in the middle of the last line
    result, _csv_text, steps = run(RAV4_CONFIG, path)
    assert result.bad_lines == 4
    assert result.frames == 3000 - 1
    assert "broken.log:101" in caplog.text
    assert np.all(np.isfinite(steps))


def test_not_a_log_is_one_line_and_exit_2(tmp_path: Path) -> None:
    path = tmp_path / "notes.log"
    path.write_bytes(b"\x00\x01binary\xff" * 100)
    proc = subprocess.run([sys.executable, "-m", "tireforce.cli", "replay", str(path),
                           "--config", str(RAV4_CONFIG)], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and str(path) in proc.stderr
    assert "Traceback" not in proc.stderr


def _steps_of(frames: list[LogFrame]) -> tuple[Any, np.ndarray]:
    result, _, steps = run(CONFIG, Path("jumps.log"), frames=frames, noise_free=True)
    assert np.all(np.isfinite(steps))
    return result, steps


def test_time_jumps_and_reversals_make_no_burst_and_lose_nothing() -> None:
    frames, _ = synthetic_frames(steady_circle(duration_s=3.0))  # 301 steps' frames
    n = len(frames)
    # an hour forward in the middle: no 360,000 steps, the clock moves on
    jumped = [(t + 3600.0 if i > n // 2 else t, *rest) for i, (t, *rest) in enumerate(frames)]
    result, _ = _steps_of(jumped)  # type: ignore[arg-type]
    assert result.clock.time_jumps == 1 and 290 < result.steps < 320
    # a duplicated frame and one 0.5 s late: out of order, fed, no steps for them
    late = list(frames)
    late.insert(n // 3, late[n // 3])
    late.insert(n // 4, (late[n // 4][0] - 0.5, *late[n // 4][1:]))
    result, _ = _steps_of(late)
    assert result.clock.out_of_order == 1 and result.clock.time_jumps == 0
    assert 295 <= result.steps <= 302
    # one glitched frame 5 s ahead: the rest of the log is not lost
    glitch = list(frames)
    glitch.insert(n // 2, (glitch[n // 2][0] + 5.0, *glitch[n // 2][1:]))
    result, steps = _steps_of(glitch)
    assert result.steps > 280  # was 150 before the clock restarted on jumps back
    assert steps[-1, 0] == pytest.approx(frames[-1][0], abs=0.011)
    # the recording device's clock going back 3 s: the steps go on from the new time
    back = [(t - 3.0 if i > n // 2 else t, *rest) for i, (t, *rest) in enumerate(frames)]
    result, steps = _steps_of(back)  # type: ignore[arg-type]
    assert result.clock.time_jumps == 1 and result.steps > 290
    # the first frame 100 s late
    first_late = [(frames[0][0] + 100.0, *frames[0][1:]), *frames[1:]]
    result, _ = _steps_of(first_late)
    assert result.steps > 290


def test_a_log_that_breaks_off_keeps_what_came_before(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    import gzip

    raw = gzip.compress(("\n".join(RAV4_LOG.read_text().splitlines()[:20000]) + "\n").encode())
    path = tmp_path / "cut.log.gz"
    path.write_bytes(raw[: len(raw) // 2])
    code = main(["replay", str(path), "--config", str(RAV4_CONFIG), "--csv",
                 str(tmp_path / "cut.csv")])
    captured = capsys.readouterr()
    assert code == 2
    assert "broke off" in captured.out and "frames/s" in captured.out
    rows = (tmp_path / "cut.csv").read_text().splitlines()
    assert len(rows) > 100  # the steps up to the break are all there


def test_no_outputs_are_left_for_a_file_that_is_not_a_log(tmp_path: Path) -> None:
    (tmp_path / "notes.log").write_text("this is not a log\n" * 60)
    code = main(["replay", str(tmp_path / "notes.log"), "--config", str(RAV4_CONFIG), "--csv",
                 str(tmp_path / "out.csv"), "--out-log", str(tmp_path / "est.log")])
    assert code == 2
    assert not (tmp_path / "out.csv").exists() and not (tmp_path / "est.log").exists()


def test_logs_with_the_same_name_get_distinct_outputs(tmp_path: Path) -> None:
    lines = RAV4_LOG.read_text().splitlines()
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "drive.log").write_text("\n".join(lines[:3000]) + "\n")
    code = main(["replay", str(tmp_path / "a" / "drive.log"), str(tmp_path / "b" / "drive.log"),
                 "--config", str(RAV4_CONFIG), "--csv", str(tmp_path / "o.csv")])
    assert code == 0
    assert (tmp_path / "o.01-drive.csv").exists() and (tmp_path / "o.02-drive.csv").exists()


def test_cli_replay_writes_csv_and_out_log_per_log(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    lines = RAV4_LOG.read_text().splitlines()
    (tmp_path / "a.log").write_text("\n".join(lines[:5000]) + "\n")
    (tmp_path / "b.log").write_text("\n".join(lines[5000:10000]) + "\n")
    code = main(["replay", str(tmp_path / "a.log"), str(tmp_path / "b.log"), "--config",
                 str(RAV4_CONFIG), "--csv", str(tmp_path / "out.csv"), "--out-log",
                 str(tmp_path / "est.log")])
    assert code == 0
    out = capsys.readouterr().out
    assert "frames/s" in out and "KINEMATICS" in out
    for name in ("a", "b"):
        header = (tmp_path / f"out.{name}.csv").read_text().splitlines()[0]
        assert header == ",".join(CSV_COLUMNS)
        assert (tmp_path / f"est.{name}.log").read_text().count("\n") > 100
    single = main(["replay", str(tmp_path / "a.log"), "--config", str(RAV4_CONFIG),
                   "--csv", str(tmp_path / "single.csv")])
    assert single == 0 and (tmp_path / "single.csv").exists()
    assert math.isfinite(float((tmp_path / "single.csv").read_text().splitlines()[-1]
                               .split(",")[3]))


def test_realtime_paces_the_replay(tmp_path: Path) -> None:
    lines = RAV4_LOG.read_text().splitlines()
    t0 = float(lines[0].split()[0].strip("()"))
    short = [ln for ln in lines if float(ln.split()[0].strip("()")) < t0 + 0.5]
    path = tmp_path / "half_second.log"
    path.write_text("\n".join(short) + "\n")
    cfg = load_config(RAV4_CONFIG)
    result = replay_log(cfg, load_replay_profile(cfg), load_estimates_db(cfg), path,
                        realtime=True)
    assert result.seconds >= 0.45  # the log's 0.5 s, not the fraction of a ms it takes
    assert result.steps >= 49


def test_blf_and_asc_logs_replay_like_the_candump_log(tmp_path: Path) -> None:
    import can

    lines = RAV4_LOG.read_text().splitlines()[:6000]
    (tmp_path / "a.log").write_text("\n".join(lines) + "\n")
    messages = list(can.LogReader(str(tmp_path / "a.log")))
    for suffix in ("blf", "asc"):
        with can.Logger(str(tmp_path / f"a.{suffix}")) as writer:
            for msg in messages:
                writer.on_message_received(msg)
    _, _, ref_steps = run(RAV4_CONFIG, tmp_path / "a.log")
    for suffix in ("blf", "asc"):
        # python-can's ASC and BLF number their channels: replay channel '0' (--channel 0)
        result, _, steps = run(RAV4_CONFIG, tmp_path / f"a.{suffix}", channel="0")
        assert result.frames == 6000, suffix
        n = min(len(steps), len(ref_steps)) - 1
        # the same forces; time bases may differ (ASC: from the start of the measurement)
        assert np.allclose(steps[:n, 4:8], ref_steps[:n, 4:8], rtol=1e-6, atol=0.05), suffix


def test_no_progress_bar_when_stderr_is_not_a_terminal(tmp_path: Path) -> None:
    lines = RAV4_LOG.read_text().splitlines()[:20000]
    (tmp_path / "a.log").write_text("\n".join(lines) + "\n")
    proc = subprocess.run([sys.executable, "-m", "tireforce.cli", "replay",
                           str(tmp_path / "a.log"), "--config", str(RAV4_CONFIG)],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0
    assert proc.stderr == ""
    assert "frames/s" in proc.stdout


def _band_pass(x: np.ndarray, short: int = 40, long: int = 400) -> np.ndarray:
    """Moving average over ``short`` samples minus that over ``long`` (0.5 s to 5 s at 83 Hz)."""
    def mean(n: int) -> np.ndarray:
        return np.convolve(x, np.ones(n) / n, mode="same")
    return (mean(short) - mean(long))[long:-long]


def test_rav4_axes_in_the_profile_are_the_ones_the_log_shows() -> None:
    """The profile's signs, found on the data: decoded with cantools and python-can (not ours),
    high-passed ACCEL_Y is -v r (the kinematic lateral acceleration of a turn) and ACCEL_X
    opposes dv/dt, so both change sign to ISO 8855; YAW_RATE keeps its sign (the reference
    for left/right, as STEER_ANGLE's). A flipped sign in the profile fails here."""
    import can

    cfg = load_config(RAV4_CONFIG)
    profile = load_profile(cfg.profile_path, cfg.vehicle)
    db = profile.database
    kin = db.get_message_by_name("KINEMATICS")
    wheels = db.get_message_by_name("WHEEL_SPEEDS")
    k_rows: list[tuple[float, float, float, float]] = []
    w_rows: list[tuple[float, float]] = []
    for m in can.CanutilsLogReader(RAV4_LOG):
        if m.channel != "can0":
            continue
        if m.arbitration_id == kin.frame_id:
            d = kin.decode(m.data)
            k_rows.append((m.timestamp, d["ACCEL_X"], d["ACCEL_Y"], d["YAW_RATE"]))
        elif m.arbitration_id == wheels.frame_id:
            d = wheels.decode(m.data)
            w_rows.append((m.timestamp, (d["WHEEL_SPEED_RL"] + d["WHEEL_SPEED_RR"]) / 7.2))
    k = np.array(k_rows)
    w = np.array(w_rows)
    t = k[:, 0]
    speed_mps = np.interp(t, w[:, 0], w[:, 1])
    assert speed_mps.min() > 5.0  # always rolling: v r is the lateral acceleration
    yaw_rate_radps = np.radians(k[:, 3]) * math.copysign(
        1.0, profile.inputs["yaw_rate_radps"].factor)
    lateral = _band_pass(speed_mps * yaw_rate_radps)
    accel_y = _band_pass(k[:, 2])
    slope_y = float(lateral @ accel_y / (lateral @ lateral))
    corr_y = float(np.corrcoef(lateral, accel_y)[0, 1])
    assert -1.2 < slope_y < -0.8 and corr_y < -0.7, (slope_y, corr_y)  # measured -0.99, -0.84
    dvdt = _band_pass(np.gradient(speed_mps, t))
    accel_x = _band_pass(k[:, 1])
    corr_x = float(np.corrcoef(dvdt, accel_x)[0, 1])
    assert corr_x < -0.5, corr_x  # measured -0.63
    assert profile.inputs["ay_mps2"].factor < 0 and profile.inputs["ax_mps2"].factor < 0
    assert profile.inputs["yaw_rate_radps"].factor > 0
    # Left is where the car turns when it yaws left: STEER_ANGLE follows the yaw rate.
    steer = db.get_message_by_name("STEER_ANGLE_SENSOR")
    s_rows = [(m.timestamp, steer.decode(m.data)["STEER_ANGLE"])
              for m in can.CanutilsLogReader(RAV4_LOG)
              if m.channel == "can0" and m.arbitration_id == steer.frame_id]
    s = np.array(s_rows)
    steer_deg = _band_pass(np.interp(t, s[:, 0], s[:, 1]))
    corr_s = float(np.corrcoef(steer_deg, _band_pass(k[:, 3]))[0, 1])
    assert corr_s > 0.5, corr_s  # measured 0.83
    assert profile.inputs["steering_wheel_angle_rad"].factor > 0
