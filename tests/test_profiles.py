"""Signal profiles: the shipped ones load; every rule with a broken one gives one line."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from conftest import REPO, hand_vehicle
from tireforce.can.profile import load_profile
from tireforce.cli import main
from tireforce.config import ConfigError, load_config

REFERENCE = REPO / "config" / "profiles" / "reference.yaml"


def test_shipped_profiles_load() -> None:
    for top in ("tireforce.yaml", "toyota_rav4.yaml"):
        cfg = load_config(REPO / "config" / top)
        assert cfg.profile_path is not None and cfg.estimates_dbc_path is not None
        profile = load_profile(cfg.profile_path, cfg.vehicle)
        assert "yaw_rate_radps" in profile.inputs
    rav4 = load_config(REPO / "config" / "toyota_rav4.yaml")
    assert rav4.profile_path is not None
    assert not load_profile(rav4.profile_path, rav4.vehicle).has_torque
    assert main(["check-config", str(REPO / "config" / "toyota_rav4.yaml")]) == 0


def broken(tmp_path: Path, edit: str, value: object) -> Path:
    data = yaml.safe_load(REFERENCE.read_text())
    data["dbc"] = str(REPO / "dbc" / "tireforce_inputs.dbc")
    node = data
    *parents, last = edit.split(".")
    for p in parents:
        node = node[p]
    if value is None:
        del node[last]
    else:
        node[last] = value
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


CASES = [
    ("inputs.yaw_rate_radps.signal", "IMU_DAT.YAW_RATE", "inputs.yaw_rate_radps.signal",
     "no message 'IMU_DAT' in the DBC (did you mean 'IMU_DATA'?)"),
    ("inputs.yaw_rate_radps.signal", "IMU_DATA.YAWRATE", "inputs.yaw_rate_radps.signal",
     "no signal 'YAWRATE' in message IMU_DATA (did you mean 'YAW_RATE'?)"),
    ("inputs.yaw_rate_radps.signal", "YAW_RATE", "inputs.yaw_rate_radps.signal",
     "must be MESSAGE.SIGNAL"),
    ("inputs.yaw_rate_radps.unit", "m/s^2", "inputs.yaw_rate_radps.unit",
     "must be one of rad/s, deg/s, rpm"),
    ("inputs.yaw_rate_radps.sign", None, "inputs.yaw_rate_radps.sign", "required key"),
    ("inputs.yaw_rate_radps.sign", 2, "inputs.yaw_rate_radps.sign", "must be 1 or -1"),
    ("inputs.yaw_rate_radps.timeout_s", 0, "inputs.yaw_rate_radps.timeout_s",
     "must be in (0, 10] s"),
    ("inputs.yaw_rate_radps.fault", "STEERING.STEER_FAULT", "inputs.yaw_rate_radps.fault",
     "must be a signal of the same message (IMU_DATA)"),
    ("inputs.yaw_rate_radps.range", [5, 1], "inputs.yaw_rate_radps.range", "lo < hi"),
    ("inputs.yaw_rate_radps.stuck_s", 0, "inputs.yaw_rate_radps.stuck_s",
     "must be in (0, 600] s"),
    ("inputs.yaw_rate_radps.stuck_s", "1 s", "inputs.yaw_rate_radps.stuck_s",
     "must be a number"),
    ("inputs.yaw_rate_radps.stuck_s", 0.05, "inputs.yaw_rate_radps.stuck_s",
     "must be > timeout_s (0.05): a value holds until its next frame"),
    ("inputs.yaw_rate", {"signal": "IMU_DATA.YAW_RATE"}, "inputs.yaw_rate",
     "unknown input (did you mean 'yaw_rate_radps'?); every input, key and rule: "
     "docs/reference/profile.md or `tireforce reference profile`"),
    ("inputs.torque_fr_nm", None, "inputs.torque_fr_nm",
     "torque_source 'measured' needs torque_fl_nm and torque_fr_nm"),
    ("inputs.engine_torque_nm", {"signal": "ENGINE.ENGINE_TORQUE", "unit": "Nm", "sign": 1,
                                 "timeout_s": 0.05}, "inputs.engine_torque_nm",
     "the vehicle's drive is front_wheel_drive with torque_source 'measured'"),
    ("messages.ENGINE", {"counter": "GEAR"}, "messages.ENGINE",
     "no mapped input comes from this message"),
    ("messages.IMU_DATA.checksum.algorithm", "crc16", "messages.IMU_DATA.checksum.algorithm",
     "must be one of crc8_sae_j1850, crc8_autosar"),
    ("messages.IMU_DATA.checksum.signal", "YAW_RATE", "messages.IMU_DATA.checksum.signal",
     "must be one whole byte"),
    ("dbc", "missing.dbc", "dbc", "file not found"),
    ("inputs.wheel_speed_fl_radps.radius_m", 327, "inputs.wheel_speed_fl_radps.radius_m",
     "must be in [0.1, 1] m (the sender's conversion radius)"),
    ("inputs.wheel_speed_fl_radps.radius_m", "0.327 m", "inputs.wheel_speed_fl_radps.radius_m",
     "must be a number"),
    ("inputs.yaw_rate_radps.radius_m", 0.327, "inputs.yaw_rate_radps.radius_m",
     "only for a wheel speed in a linear unit (m/s, km/h, mph), not 'deg/s'"),
]


@pytest.mark.parametrize(("edit", "value", "key", "rule"), CASES,
                         ids=[f"{c[0]}={c[1]!r}"[:50] for c in CASES])
def test_bad_profile(tmp_path: Path, edit: str, value: object, key: str, rule: str) -> None:
    path = broken(tmp_path, edit, value)
    with pytest.raises(ConfigError) as err:
        load_profile(path, hand_vehicle())
    lines = str(err.value).splitlines()
    assert any(ln.startswith(f"{path}: {key}: ") and rule in ln for ln in lines), lines


def test_a_wrong_signal_is_one_line_not_also_its_fault_key(tmp_path: Path) -> None:
    path = broken(tmp_path, "inputs.yaw_rate_radps.signal", "IMU_DATA.YAWRATE")
    with pytest.raises(ConfigError) as err:
        load_profile(path, hand_vehicle())
    assert str(err.value).splitlines() == [
        f"{path}: inputs.yaw_rate_radps.signal: 'IMU_DATA.YAWRATE': no signal 'YAWRATE' in "
        "message IMU_DATA (did you mean 'YAW_RATE'?)"]


def test_an_unloadable_dbc_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "bad.dbc").write_text("BO_ 1 X: 8 Y\n SG_ A : 0|99@1+ (1,0) [0|1] \"\" Y\n")
    path = broken(tmp_path, "dbc", str(tmp_path / "bad.dbc"))
    with pytest.raises(ConfigError) as err:
        load_profile(path, hand_vehicle())
    assert "dbc" in str(err.value) and "cantools cannot load it" in str(err.value)
    assert len(str(err.value).splitlines()) == 1


def test_a_bad_estimates_dbc_is_one_line_exit_2(tmp_path: Path) -> None:
    import subprocess
    import sys

    top = (REPO / "config" / "toyota_rav4.yaml").read_text()
    top = top.replace("vehicles/", f"{REPO}/config/vehicles/").replace(
        "tuning/", f"{REPO}/config/tuning/").replace("profiles/", f"{REPO}/config/profiles/")
    for name, dbc in (("inputs", f"{REPO}/dbc/tireforce_inputs.dbc"),
                      ("garbage", str(tmp_path / "garbage.dbc"))):
        (tmp_path / "garbage.dbc").write_text("BO_ nonsense\n")
        path = tmp_path / f"top_{name}.yaml"
        path.write_text(top.replace("../dbc/tireforce_estimates.dbc", dbc))
        for command in (["check-config", str(path)],
                        ["replay", str(REPO / "tests/data/toyota_rav4/SOURCES.md"),
                         "--config", str(path)]):
            proc = subprocess.run([sys.executable, "-m", "tireforce.cli", *command],
                                  capture_output=True, text=True, check=False)
            assert proc.returncode == 2, (name, command, proc.stderr)
            assert "Traceback" not in proc.stderr
            lines = proc.stderr.strip().splitlines()
            assert len(lines) == 1 and "estimates DBC" in lines[0], lines


def test_vehicle_file_with_a_misspelled_mass_is_still_checked_as_a_vehicle(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = yaml.safe_load((REPO / "config/vehicles/midsize_fwd.yaml").read_text())
    data["mass_kgg"] = data.pop("mass_kg")
    data["cog_to_front_axle_m"] = 3.0
    path = tmp_path / "car.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["check-config", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: mass_kgg: unknown key (did you mean 'mass_kg'?)" in err
    assert f"{path}: cog_to_front_axle_m: 3.0: must be < wheelbase_m (2.78)" in err
    assert f"{path}: mass_kg: missing: required key" in err


def test_a_wheel_speed_in_km_h_is_converted_with_the_senders_radius(tmp_path: Path) -> None:
    """radius_m is the ABS's conversion radius, not the vehicle's: a vehicle believed 2 %
    larger still gets omega = v / 0.327 from the reference profile; without the key the
    vehicle's radius of that wheel is taken (the RAV4 profile's case)."""
    vehicle = hand_vehicle(rolling_radius_m=0.3335)
    profile = load_profile(REFERENCE, vehicle)
    fl = profile.inputs["wheel_speed_fl_radps"]
    assert fl.radius_m == 0.327
    assert fl.factor == pytest.approx(1.0 / 3.6 / 0.327, rel=1e-12)
    assert profile.inputs["yaw_rate_radps"].radius_m is None
    path = broken(tmp_path, "inputs.wheel_speed_rr_radps.radius_m", None)
    rr = load_profile(path, vehicle).inputs["wheel_speed_rr_radps"]
    assert rr.radius_m == 0.3335
    assert rr.factor == pytest.approx(1.0 / 3.6 / 0.3335, rel=1e-12)


def test_a_wheel_speed_in_rad_s_takes_no_radius(tmp_path: Path) -> None:
    path = broken(tmp_path, "inputs.wheel_speed_fl_radps.unit", "rad/s")
    with pytest.raises(ConfigError) as err:
        load_profile(path, hand_vehicle())
    assert str(err.value).splitlines() == [
        f"{path}: inputs.wheel_speed_fl_radps.radius_m: 0.327: only for a wheel speed in a "
        "linear unit (m/s, km/h, mph), not 'rad/s'"]
