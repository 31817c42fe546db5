"""Signal semantics in a profile (issue 14): "not available" codes, enum values meaning
active or valid, a scale, per-wheel brake torques, a range overriding a DBC's wrong one and
the warning where a signed quantity's signal or DBC range cannot take both signs. Each at the
decoder on a small DBC of a made-up car, and through a whole replay."""

from __future__ import annotations

import io
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from conftest import CONFIG, REPO, hand_vehicle, without_stuck_checks
from tireforce.can.input_frames import NOT_AVAILABLE, RANGE, USED, InputDecoder
from tireforce.can.profile import Profile, load_profile
from tireforce.can.vehicle_frames import VehicleFrameEncoder
from tireforce.config import ConfigError, load_config
from tireforce.estimator import EstimatorInputs, EstimatorOutputs
from tireforce.estimator.outputs import HEALTH_STEERING, HEALTH_WHEEL_SPEED
from tireforce.logs.frames import LogFrame
from tireforce.replay import load_estimates_db, replay_log
from tireforce.synthetic import demo_drive, synthesize

# A made-up car: 13-bit wheel speeds in 0.04 km/h with 0x1FFF "not available" (327.64 km/h,
# inside the DBC's range), a 2-bit brake state (0 released, 1 pedal, 2 by the cruise control,
# 3 not available), an axle torque with a 2-bit status (1 and 2 valid), a signed steering
# angle whose DBC range is [0|255], an unsigned yaw rate, four brake torques.
DBC = """VERSION ""

NS_ :

BS_:

BU_: ESC EPS EDU

BO_ 256 WHEELS: 8 ESC
 SG_ WS_FL : 0|13@1+ (0.04,0) [0|327.64] "km/h" Vector__XXX
 SG_ WS_FR : 13|13@1+ (0.04,0) [0|327.64] "km/h" Vector__XXX
 SG_ WS_RL : 26|13@1+ (0.04,0) [0|327.64] "km/h" Vector__XXX
 SG_ WS_RR : 39|13@1+ (0.04,0) [0|300] "km/h" Vector__XXX
 SG_ BRAKE_STATE : 52|2@1+ (1,0) [0|3] "" Vector__XXX

BO_ 257 AXLE: 8 EDU
 SG_ AXLE_TORQUE : 0|16@1- (0.5,0) [-16384|16383.5] "Nm" Vector__XXX
 SG_ TORQUE_STATUS : 16|2@1+ (1,0) [0|3] "" Vector__XXX
 SG_ STEER : 24|16@1- (0.1,0) [0|255] "deg" Vector__XXX
 SG_ YAW : 40|16@1+ (0.01,0) [0|655.35] "deg/s" Vector__XXX

BO_ 258 BRAKE_TORQUES: 8 ESC
 SG_ BT_FL : 0|16@1+ (1,0) [0|65535] "Nm" Vector__XXX
 SG_ BT_FR : 16|16@1+ (1,0) [0|65535] "Nm" Vector__XXX
 SG_ BT_RL : 32|16@1+ (1,0) [0|65535] "Nm" Vector__XXX
 SG_ BT_RR : 48|16@1+ (1,0) [0|65535] "Nm" Vector__XXX
"""

WHEELS = {f"wheel_speed_{w}_radps": {"signal": f"WHEELS.WS_{w.upper()}", "unit": "km/h",
                                     "sign": 1, "timeout_s": 0.05, "radius_m": 0.3,
                                     "invalid_values": [0x1FFF]}
          for w in ("fl", "fr", "rl", "rr")}


def profile_inputs(**inputs: Any) -> dict[str, Any]:
    """The made-up car's profile's inputs, with these ones replaced (None: left out)."""
    mapped: dict[str, Any] = dict(WHEELS)
    mapped.update({
        "brake_active": {"signal": "WHEELS.BRAKE_STATE", "unit": "", "sign": 1,
                         "timeout_s": 0.05, "active_values": [1, 2], "invalid_values": [3]},
        "torque_fl_nm": {"signal": "AXLE.AXLE_TORQUE", "unit": "Nm", "sign": 1,
                         "timeout_s": 0.05, "scale": 0.5, "valid": "AXLE.TORQUE_STATUS",
                         "valid_values": [1, 2]},
        "torque_fr_nm": {"signal": "AXLE.AXLE_TORQUE", "unit": "Nm", "sign": 1,
                         "timeout_s": 0.05, "scale": 0.5, "valid": "AXLE.TORQUE_STATUS",
                         "valid_values": [1, 2]},
        "steering_wheel_angle_rad": {"signal": "AXLE.STEER", "unit": "deg", "sign": 1,
                                     "timeout_s": 0.05, "range": [-780, 780]},
    })
    mapped.update({f"brake_torque_{w}_nm": {"signal": f"BRAKE_TORQUES.BT_{w.upper()}",
                                            "unit": "Nm", "sign": 1, "timeout_s": 0.05}
                   for w in ("fl", "fr", "rl", "rr")})
    for name, value in inputs.items():
        if value is None:
            mapped.pop(name, None)
        else:
            mapped[name] = value
    return mapped


def profile_file(tmp_path: Path, **inputs: Any) -> Path:
    """A profile of the made-up car with these inputs (None: left out), YAML text as a user
    writes it (0x1FFF in hex)."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    (tmp_path / "car.dbc").write_text(DBC)
    text = yaml.safe_dump({"dbc": "car.dbc", "inputs": profile_inputs(**inputs)},
                          sort_keys=False)
    path = tmp_path / "car.yaml"
    path.write_text(text.replace("- 8191", "- 0x1FFF"))
    return path


def wheels_frame(fl: int = 1000, fr: int = 1000, rl: int = 1000, rr: int = 1000,
                 brake: int = 0) -> bytes:
    word = fl | fr << 13 | rl << 26 | rr << 39 | brake << 52
    return word.to_bytes(8, "little")


def axle_frame(torque_raw: int = 0, status: int = 1, steer_raw: int = 0,
               yaw_raw: int = 0) -> bytes:
    word = (torque_raw & 0xFFFF) | status << 16 | (steer_raw & 0xFFFF) << 24 | yaw_raw << 40
    return word.to_bytes(8, "little")


def decoded(profile: Profile, frames: list[tuple[int, bytes]]) -> tuple[InputDecoder,
                                                                        EstimatorInputs,
                                                                        list[str]]:
    dec = InputDecoder(profile, hand_vehicle())
    results = [dec.feed(0.001 * k, fid, 0, data) for k, (fid, data) in enumerate(frames)]
    inp = EstimatorInputs()
    dec.fill(0.001 * len(frames), inp)
    return dec, inp, results


def test_the_made_up_cars_profile_loads_and_decodes(tmp_path: Path) -> None:
    profile = load_profile(profile_file(tmp_path), hand_vehicle())
    _, inp, results = decoded(profile, [(256, wheels_frame(brake=1)),
                                        (257, axle_frame(800, steer_raw=-300)),
                                        (258, (10 | 20 << 16 | 30 << 32 | 40 << 48)
                                         .to_bytes(8, "little"))])
    assert results == [USED] * 3
    assert inp.wheel_speed_valid and inp.wheel_speed_fl_radps == pytest.approx(40 / 3.6 / 0.3)
    assert inp.brake_valid and inp.brake_active
    assert inp.torque_valid and inp.torque_fl_nm == inp.torque_fr_nm == 200.0  # 400 / 2
    assert inp.steering_valid and inp.steering_wheel_angle_rad == pytest.approx(
        math.radians(-30.0))
    assert inp.brake_torque_valid
    assert (inp.brake_torque_fl_nm, inp.brake_torque_fr_nm, inp.brake_torque_rl_nm,
            inp.brake_torque_rr_nm) == (10.0, 20.0, 30.0, 40.0)


def test_a_not_available_code_is_no_value_and_not_valid_at_that_frame(tmp_path: Path) -> None:
    """0x1FFF (327.64 km/h, inside the DBC's range) is "not available": without the key it is
    taken as a speed; with it the input has no value and the group is not valid at that frame,
    and is again at the next good one. Out of the DBC's range (the rear right's [0|300]) the
    code would reject the whole frame without the key: with it the frame is used."""
    profile = load_profile(profile_file(tmp_path), hand_vehicle())
    dec, inp, results = decoded(profile, [(256, wheels_frame(fl=0x1FFF))])
    assert results == [USED]
    assert math.isnan(inp.wheel_speed_fl_radps) and not inp.wheel_speed_valid
    assert inp.wheel_speed_fr_radps == pytest.approx(40 / 3.6 / 0.3)
    assert inp.brake_valid  # another input of the same frame keeps its value
    assert dec.summary()["WHEELS (0x100)"][NOT_AVAILABLE] == 1
    dec.feed(0.01, 256, 0, wheels_frame())
    dec.fill(0.011, inp)
    assert inp.wheel_speed_valid and inp.wheel_speed_fl_radps == pytest.approx(40 / 3.6 / 0.3)
    _, inp, results = decoded(profile, [(256, wheels_frame(rr=0x1FFF))])
    assert results == [USED] and not inp.wheel_speed_valid
    plain = load_profile(profile_file(tmp_path, **{
        name: {k: v for k, v in m.items() if k != "invalid_values"}
        for name, m in WHEELS.items()}), hand_vehicle())
    _, inp, results = decoded(plain, [(256, wheels_frame(fl=0x1FFF))])
    assert results == [USED] and inp.wheel_speed_valid
    assert inp.wheel_speed_fl_radps == pytest.approx(327.64 / 3.6 / 0.3)
    _, inp, results = decoded(plain, [(256, wheels_frame(rr=0x1FFF))])
    assert results == [RANGE] and not inp.wheel_speed_valid


@pytest.mark.parametrize(("code", "active", "valid"),
                         [(0, False, True), (1, True, True), (2, True, True), (3, False, False)])
def test_an_enum_brake_state_by_its_active_values(tmp_path: Path, code: int, active: bool,
                                                  valid: bool) -> None:
    profile = load_profile(profile_file(tmp_path), hand_vehicle())
    _, inp, _ = decoded(profile, [(256, wheels_frame(brake=code))])
    assert (inp.brake_active, inp.brake_valid) == (active, valid)


def test_without_active_values_any_non_zero_code_is_braking(tmp_path: Path) -> None:
    profile = load_profile(profile_file(tmp_path, brake_active={
        "signal": "WHEELS.BRAKE_STATE", "unit": "", "sign": 1, "timeout_s": 0.05}),
        hand_vehicle())
    _, inp, _ = decoded(profile, [(256, wheels_frame(brake=3))])
    assert inp.brake_active and inp.brake_valid


@pytest.mark.parametrize(("status", "valid"), [(0, False), (1, True), (2, True), (3, False)])
def test_a_status_enum_by_its_valid_values(tmp_path: Path, status: int, valid: bool) -> None:
    profile = load_profile(profile_file(tmp_path), hand_vehicle())
    _, inp, _ = decoded(profile, [(257, axle_frame(800, status=status))])
    assert inp.torque_valid == valid
    one = {"signal": "AXLE.AXLE_TORQUE", "unit": "Nm", "sign": 1, "timeout_s": 0.05,
           "valid": "AXLE.TORQUE_STATUS", "valid_value": 2}
    profile = load_profile(profile_file(tmp_path, torque_fl_nm=one, torque_fr_nm=one),
                           hand_vehicle())
    _, inp, _ = decoded(profile, [(257, axle_frame(800, status=status))])
    assert inp.torque_valid == (status == 2)
    assert inp.torque_fl_nm == 400.0  # no scale: the whole axle's


def test_a_range_overrides_the_dbcs_wrong_one_and_the_dbcs_draws_a_warning(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """STEER is signed with a DBC range of [0|255] deg: every right turn would be rejected.
    The profile's range decodes it; without one, loading warns (check-config shows it) and
    the frame is rejected as out of range. The unsigned yaw rate warns whatever the range."""
    with caplog.at_level(logging.WARNING, "tireforce.can.profile"):
        profile = load_profile(profile_file(tmp_path), hand_vehicle())
    assert not profile.warnings and not caplog.records
    steer = {"signal": "AXLE.STEER", "unit": "deg", "sign": 1, "timeout_s": 0.05}
    path = profile_file(tmp_path, steering_wheel_angle_rad=steer)
    with caplog.at_level(logging.WARNING, "tireforce.can.profile"):
        wrong = load_profile(path, hand_vehicle())
    assert [str(w) for w in wrong.warnings] == [
        f"{path}: inputs.steering_wheel_angle_rad.signal: 'AXLE.STEER': the DBC's range "
        "[0, 255] deg excludes negative values: every frame with a negative "
        "steering_wheel_angle_rad would be rejected (out_of_range); give the input its own "
        "range: [lo, hi] (or range: none)"]
    assert [r.getMessage() for r in caplog.records] == [str(w) for w in wrong.warnings]
    _, inp, results = decoded(wrong, [(257, axle_frame(800, steer_raw=-300))])
    assert results == [RANGE] and not inp.steering_valid
    _, inp, results = decoded(profile, [(257, axle_frame(800, steer_raw=-300))])
    assert results == [USED] and inp.steering_valid
    yaw = {"signal": "AXLE.YAW", "unit": "deg/s", "sign": 1, "timeout_s": 0.05,
           "range": "none"}
    path = profile_file(tmp_path, yaw_rate_radps=yaw)
    warned = load_profile(path, hand_vehicle()).warnings
    assert len(warned) == 1 and str(warned[0]).startswith(
        f"{path}: inputs.yaw_rate_radps.signal: 'AXLE.YAW': yaw_rate_radps takes either sign, "
        "but the signal can only be >= 0 ([0, 655.35] deg/s: unsigned, offset 0 in the DBC)")


def test_the_shipped_profiles_draw_no_warning(caplog: pytest.LogCaptureFixture) -> None:
    for top in ("tireforce.yaml", "toyota_rav4.yaml"):
        cfg = load_config(REPO / "config" / top)
        assert cfg.profile_path is not None
        assert not load_profile(cfg.profile_path, cfg.vehicle).warnings


def test_the_check_config_warning_is_on_stderr_and_the_exit_is_0(tmp_path: Path) -> None:
    import subprocess
    import sys

    steer = {"signal": "AXLE.STEER", "unit": "deg", "sign": 1, "timeout_s": 0.05}
    path = profile_file(tmp_path, steering_wheel_angle_rad=steer)
    top = (REPO / "config" / "tireforce.yaml").read_text()
    top = top.replace("vehicles/", f"{REPO}/config/vehicles/").replace(
        "tuning/", f"{REPO}/config/tuning/").replace("../dbc/", f"{REPO}/dbc/")
    top = top.replace("profiles/reference.yaml", str(path))
    (tmp_path / "top.yaml").write_text(top)
    proc = subprocess.run([sys.executable, "-m", "tireforce.cli", "check-config",
                           str(tmp_path / "top.yaml")], capture_output=True, text=True,
                          check=False, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "inputs.steering_wheel_angle_rad.signal: 'AXLE.STEER': the DBC's range [0, 255] " \
           "deg excludes negative values" in proc.stderr
    assert proc.stderr.count("\n") == 1


@pytest.mark.parametrize(("edit", "value", "key", "rule"), [
    ("wheel_speed_fl_radps.invalid_values", "0x1FFF", "wheel_speed_fl_radps.invalid_values",
     "must be a list of whole numbers, raw values of the signal before its scale and offset, "
     "e.g. [0x1FFF] (WHEELS.WS_FL: 13 bits, unsigned, 0..8191)"),
    ("wheel_speed_fl_radps.invalid_values", [8192], "wheel_speed_fl_radps.invalid_values",
     "8192 is not a raw value of WHEELS.WS_FL: 13 bits, unsigned, 0..8191"),
    ("wheel_speed_fl_radps.invalid_values", [327.64], "wheel_speed_fl_radps.invalid_values",
     "must be a list of whole numbers"),
    ("steering_wheel_angle_rad.invalid_values", [0x10000],
     "steering_wheel_angle_rad.invalid_values",
     "65536 is not a raw value of AXLE.STEER: 16 bits, signed, -32768..32767 or 0..0xFFFF"),
    ("wheel_speed_fl_radps.active_values", [1], "wheel_speed_fl_radps.active_values",
     "only for a flag input (brake_active), not a wheel speed"),
    ("brake_active.active_values", [3], "brake_active.active_values",
     "must not share a value with invalid_values"),
    ("brake_active.valid_values", [1], "brake_active.valid_values",
     "only with valid (the validity signal it is a value of)"),
    ("torque_fl_nm.valid_values", [4], "torque_fl_nm.valid_values",
     "4 is not a raw value of AXLE.TORQUE_STATUS: 2 bits, unsigned, 0..3"),
    ("torque_fl_nm.valid_value", 1, "torque_fl_nm.valid_values",
     "give either valid_value or valid_values, not both"),
    ("torque_fl_nm.scale", 0, "torque_fl_nm.scale", "must be in (0, 1000]: a multiplier"),
    ("torque_fl_nm.scale", -0.5, "torque_fl_nm.scale", "sign gives the direction"),
    ("torque_fl_nm.scale", "1/2", "torque_fl_nm.scale", "must be a number"),
    ("steering_wheel_angle_rad.range", [4000, 5000], "steering_wheel_angle_rad.range",
     "no raw value of AXLE.STEER decodes into it (the signal spans [-3276.8, 3276.7] deg)"),
    ("brake_torque_fl_nm.unit", "bar", "brake_torque_fl_nm.unit", "must be one of Nm, kNm"),
])
def test_bad_signal_semantics_are_one_line_each(tmp_path: Path, edit: str, value: object,
                                                key: str, rule: str) -> None:
    name, sub = edit.split(".")
    path = profile_file(tmp_path)
    data = yaml.safe_load(path.read_text())
    data["inputs"][name][sub] = value
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_profile(path, hand_vehicle())
    lines = str(err.value).splitlines()
    assert any(ln.startswith(f"{path}: inputs.{key}: ") and rule in ln for ln in lines), lines


def test_a_signed_signals_not_available_code_as_bits_or_value(tmp_path: Path) -> None:
    for given in (0x8000, -32768):
        steer = {"signal": "AXLE.STEER", "unit": "deg", "sign": 1, "timeout_s": 0.05,
                 "range": [-780, 780], "invalid_values": [given]}
        profile = load_profile(profile_file(tmp_path, steering_wheel_angle_rad=steer),
                               hand_vehicle())
        assert profile.inputs["steering_wheel_angle_rad"].invalid_raw == (-32768,)
        _, inp, results = decoded(profile, [(257, axle_frame(800, steer_raw=-32768))])
        assert results == [USED] and not inp.steering_valid  # not out of range: unavailable


# --- through a whole replay ----------------------------------------------------------

def reference_frames(profile: Profile) -> list[LogFrame]:
    """The synthetic demo drive as the reference car's frames, encoded through ``profile``."""
    cfg = load_config(CONFIG)
    syn = synthesize(cfg.vehicle, cfg.tuning.sample_rate_hz, demo_drive())
    enc = VehicleFrameEncoder(profile)
    inp = EstimatorInputs()
    frames: list[LogFrame] = []
    for k, t in enumerate(syn.t_s):
        syn.fill(k, inp)
        for i, (fid, data) in enumerate(enc.encode(inp)):
            frames.append((float(t) - 0.002 + 1e-4 * i, fid, 0, data, "can0"))
    return frames


def replayed(profile: Profile, frames: list[LogFrame]) -> tuple[Any, np.ndarray]:
    cfg = load_config(CONFIG)
    rows: list[tuple[float, ...]] = []

    def on_step(o: EstimatorOutputs) -> None:
        rows.append((o.t_s, o.valid, o.input_health, o.fy_front_n, o.fx_fl_n))

    result = replay_log(cfg, without_stuck_checks(profile), load_estimates_db(cfg),
                        Path("synthetic.log"), io.StringIO(), frames=iter(frames),
                        on_step=on_step)
    return result, np.array(rows)


def reference_profile(tmp_path: Path, dbc: str | None = None,
                      **inputs: dict[str, Any]) -> Profile:
    data = yaml.safe_load((REPO / "config" / "profiles" / "reference.yaml").read_text())
    data["dbc"] = str(REPO / "dbc" / "tireforce_inputs.dbc")
    if dbc is not None:
        (tmp_path / "inputs.dbc").write_text(dbc)
        data["dbc"] = str(tmp_path / "inputs.dbc")
    for name, changes in inputs.items():
        data["inputs"][name].update(changes)
    path = tmp_path / "reference.yaml"
    path.write_text(yaml.safe_dump(data))
    cfg = load_config(CONFIG)
    return load_profile(path, cfg.vehicle)


def test_a_replay_takes_not_available_wheel_speeds_as_missing(tmp_path: Path) -> None:
    """The front left wheel speed at 0xFFFF (655.35 km/h, in the DBC's range) for half a
    second: with invalid_values those steps say the wheel speeds are missing and no Fx is
    valid; the rest of the drive is the untouched replay's."""
    plain = reference_profile(tmp_path)
    frames = reference_frames(plain)
    sna = [(t, fid, flags, b"\xff\xff" + data[2:] if fid == 0x140 and 8.0 <= t < 8.5 else data,
            ch) for t, fid, flags, data, ch in frames]
    injected = sum(1 for f in sna if f[1] == 0x140 and 8.0 <= f[0] < 8.5)
    assert injected == 50
    _, clean = replayed(plain, frames)
    marked = reference_profile(tmp_path, wheel_speed_fl_radps={"invalid_values": [0xFFFF]})
    result, steps = replayed(marked, sna)
    assert result.by_message["WHEEL_SPEEDS (0x140)"][NOT_AVAILABLE] == injected
    window = (steps[:, 0] > 8.005) & (steps[:, 0] < 8.5)  # the step after each frame
    assert np.all(steps[window, 2].astype(int) & HEALTH_WHEEL_SPEED)
    assert not np.any(steps[window, 1].astype(int) & 1)  # VALID_FX_FRONT
    before = steps[:, 0] < 7.99
    assert np.array_equal(steps[before], clean[before])
    result, steps = replayed(plain, sna)  # without the key, 655.35 km/h is a wheel speed
    assert NOT_AVAILABLE not in result.by_message["WHEEL_SPEEDS (0x140)"]


def test_a_replay_with_a_dbcs_wrong_steering_range_and_the_profiles_range(
        tmp_path: Path) -> None:
    """A car whose steering angle is positive right (sign -1) with the DBC's range [0|255]:
    every frame of the drive's left turn is rejected and steering is missing; the profile's
    range gives the reference car's replay back."""
    _, clean = replayed(reference_profile(tmp_path), reference_frames(
        reference_profile(tmp_path)))
    text = (REPO / "dbc" / "tireforce_inputs.dbc").read_text()
    wrong_dbc = text.replace('(0.1,0) [-3276.8|3276.7] "deg"', '(0.1,0) [0|255] "deg"')
    assert wrong_dbc != text
    right = reference_profile(tmp_path, wrong_dbc, steering_wheel_angle_rad={
        "sign": -1, "range": [-780, 780]})
    frames = reference_frames(right)
    result, steps = replayed(right, frames)
    assert RANGE not in result.by_message["STEERING (0x150)"]
    assert steps.shape == clean.shape
    assert np.allclose(steps[:, 3], clean[:, 3], rtol=1e-9, atol=1e-6)
    wrong = reference_profile(tmp_path, wrong_dbc, steering_wheel_angle_rad={"sign": -1})
    assert len(wrong.warnings) == 1
    result, steps = replayed(wrong, frames)
    assert result.by_message["STEERING (0x150)"][RANGE] > 850  # 5 to 14 s: the left turns
    turning = (clean[:, 0] > 6.0) & (clean[:, 0] < 13.0)
    assert np.all(steps[turning, 2].astype(int) & HEALTH_STEERING)
    assert not np.any(clean[turning, 2].astype(int) & HEALTH_STEERING)
