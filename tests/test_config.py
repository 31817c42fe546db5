"""Every configuration rule with a bad file: one line naming file, key, value and rule."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from conftest import CONFIG, HAND_VEHICLE, REPO, shipped_tuning_data
from tireforce.cli import main
from tireforce.config import ConfigError, check_file, load_config, load_tuning, load_vehicle

DELETE = object()


def edited(base: dict[str, Any], path: str, value: object) -> dict[str, Any]:
    data = copy.deepcopy(base)
    *parents, last = path.split(".")
    node = data
    for p in parents:
        node = node[p]
    if value is DELETE:
        del node[last]
    else:
        node[last] = value
    return data


def write(tmp_path: Path, name: str, data: object) -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return path


# (key path, new value, key named in the message, words of the rule)
VEHICLE_CASES = [
    ("mass_kg", DELETE, "mass_kg", "required key"),
    ("mass_kg", -1500.0, "mass_kg", "must be > 0"),
    ("mass_kg", "1600", "mass_kg", "must be a number"),
    ("mass_kg", True, "mass_kg", "must be a number"),
    ("mass_kg", float("nan"), "mass_kg", "must be finite"),
    ("yaw_inertia_kgm2", float("inf"), "yaw_inertia_kgm2", "must be finite"),
    ("cog_to_front_axle_m", 2.5, "cog_to_front_axle_m", "must be < wheelbase_m"),
    ("cog_to_front_axle_m", 0.0, "cog_to_front_axle_m", "must be > 0"),
    ("track_front_m", 0.0, "track_front_m", "must be > 0"),
    ("drag_area_m2", -0.1, "drag_area_m2", "must be >= 0"),
    ("rolling_radius_m", {"fl": 0.3, "fr": 0.3, "rl": 0.3}, "rolling_radius_m.rr",
     "required key"),
    ("rolling_radius_m", {"fl": 0.3, "fr": 0.3, "rl": 0.3, "rr": -0.3}, "rolling_radius_m.rr",
     "must be > 0"),
    ("rolling_resistance_offset_m", 0.5, "rolling_resistance_offset_m",
     "smaller than the rolling radius"),
    ("roll_centre_height_front_m", 1.0, "cog_height_m", "above the roll axis"),
    ("roll_centre_height_rear_m", 0.6, "roll_centre_height_rear_m", "below cog_height_m"),
    ("cog_above_roll_axis_m", -0.1, "cog_above_roll_axis_m", "above the roll axis"),
    ("mass_kg", 20000.0, "roll_stiffness_front_nmprad", "m*g*h'"),
    ("steering_ratio", 0.0, "steering_ratio", "must be > 0"),
    ("mass_kgg", 1600.0, "mass_kgg", "unknown key (did you mean 'mass_kg'?)"),
    ("drive.layout", "rear_wheel_drve", "drive.layout", "must be one of front_wheel_drive, "
     "rear_wheel_drive, all_wheel_drive (did you mean 'rear_wheel_drive'?)"),
    ("drive.layout", "rear_wheel_drive", "rear_wheel_inertia_kgm2", "required key"),
    ("drive.torque_source", "hub", "drive.torque_source",
     "must be one of measured, axle, engine"),
    ("drive.split_left", 0.4, "drive.split_left", "only with torque_source: axle"),
    ("drive.front_share", 0.4, "drive.front_share", "only for all_wheel_drive"),
    ("drive.torque_delay_s", -0.01, "drive.torque_delay_s", "must be in [0, 1] s"),
    ("drive.torque_source", "engine", "drive.engine", "required key"),
    ("drive.engine", {"gear_ratios": [10.0], "split_left": 0.5}, "drive.engine",
     "only allowed with torque_source: engine"),
    ("drive", "fwd", "drive", "must be a mapping"),
]


@pytest.mark.parametrize(("path", "value", "key", "rule"), VEHICLE_CASES,
                         ids=[f"{c[0]}={c[1]!r}"[:40] for c in VEHICLE_CASES])
def test_bad_vehicle_file(tmp_path: Path, path: str, value: object, key: str,
                          rule: str) -> None:
    file = write(tmp_path, "vehicle.yaml", edited(HAND_VEHICLE, path, value))
    with pytest.raises(ConfigError) as err:
        load_vehicle(file)
    lines = str(err.value).splitlines()
    match = [ln for ln in lines if ln.startswith(f"{file}: {key}: ")]
    assert match, lines
    assert rule in match[0]
    # file: key: value: rule; an unknown key's value is never shown: file: key: rule
    assert len(match[0].split(": ")) >= (3 if rule.startswith("unknown key") else 4)


ENGINE = {"layout": "front_wheel_drive", "torque_source": "engine", "torque_delay_s": 0.0,
          "engine": {"gear_ratios": [12.0, 8.0], "split_left": 0.5}}
ENGINE_CASES = [
    ("drive.engine.gear_ratios", [], "drive.engine.gear_ratios", "non-empty list"),
    ("drive.engine.gear_ratios", [12.0, -1.0], "drive.engine.gear_ratios[1]", "must be > 0"),
    ("drive.engine.split_left", 1.5, "drive.engine.split_left", "must be in [0, 1]"),
    ("drive.engine.splitleft", 0.5, "drive.engine.splitleft", "unknown key"),
]


@pytest.mark.parametrize(("path", "value", "key", "rule"), ENGINE_CASES)
def test_bad_engine_drive(tmp_path: Path, path: str, value: object, key: str,
                          rule: str) -> None:
    base = edited(HAND_VEHICLE, "drive", ENGINE)
    file = write(tmp_path, "vehicle.yaml", edited(base, path, value))
    with pytest.raises(ConfigError) as err:
        load_vehicle(file)
    assert any(ln.startswith(f"{file}: {key}: ") and rule in ln
               for ln in str(err.value).splitlines()), str(err.value)


TUNING_CASES = [
    ("sample_rate_hz", 0.0, "sample_rate_hz", "must be in [1, 10000] Hz"),
    ("warmup_s", -1.0, "warmup_s", "must be >= 0"),
    ("wheel_force_rls.forgetting_factor", 1.5, "wheel_force_rls.forgetting_factor",
     "must be in (0, 1]"),
    ("combined_rls.forgetting_factor", 0.0, "combined_rls.forgetting_factor",
     "must be in (0, 1]"),
    ("combined_rls.row_weights", [1.0, 1.0], "combined_rls.row_weights",
     "exactly 3 entries"),
    ("combined_rls.row_weights", [1.0, 0.0, 1.0], "combined_rls.row_weights[1]",
     "must be > 0"),
    ("straight_rls.initial_std", [-1.0], "straight_rls.initial_std[0]", "must be > 0"),
    ("straight_rls.covariance_trace_min", 1.0e9, "straight_rls.covariance_trace_min",
     "must be < covariance_trace_max"),
    ("straight_rls.covariance_trace_max", 10.0, "straight_rls.initial_std",
     "must be <= covariance_trace_max"),
    ("modes.overlap_s", -0.3, "modes.overlap_s", "must be >= 0"),
    ("modes.straight_hold", 2.0, "modes.straight_hold",
     "unknown key (did you mean 'straight_hold_s'?)"),
    ("modes", DELETE, "modes", "required key"),
]


@pytest.mark.parametrize(("path", "value", "key", "rule"), TUNING_CASES,
                         ids=[f"{c[0]}={c[1]!r}"[:40] for c in TUNING_CASES])
def test_bad_tuning_file(tmp_path: Path, path: str, value: object, key: str,
                         rule: str) -> None:
    file = write(tmp_path, "tuning.yaml", edited(shipped_tuning_data(), path, value))
    with pytest.raises(ConfigError) as err:
        load_tuning(file)
    assert any(ln.startswith(f"{file}: {key}: ") and rule in ln
               for ln in str(err.value).splitlines()), str(err.value)


def top_level(tmp_path: Path, vehicle: object = None, tuning: object = None,
              **extra: object) -> Path:
    v = write(tmp_path, "vehicle.yaml", vehicle if vehicle is not None else HAND_VEHICLE)
    t = write(tmp_path, "tuning.yaml", tuning if tuning is not None else shipped_tuning_data())
    data: dict[str, object] = {"vehicle": v.name, "tuning": t.name, **extra}
    return write(tmp_path, "tireforce.yaml", data)


def test_top_level_paths_are_relative_to_the_file(tmp_path: Path) -> None:
    cfg = load_config(top_level(tmp_path))
    assert cfg.vehicle.mass_kg == HAND_VEHICLE["mass_kg"]
    assert cfg.vehicle_path == (tmp_path / "vehicle.yaml").resolve()


def test_top_level_missing_file_and_unknown_key(tmp_path: Path) -> None:
    path = top_level(tmp_path)
    data = yaml.safe_load(path.read_text())
    data["vehicle"] = "nope.yaml"
    data["logging"] = {"level": "INFO"}
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_config(path)
    text = str(err.value)
    assert f"{path}: vehicle: 'nope.yaml': file not found" in text
    assert f"{path}: logging: " in text and "unknown key" in text


def test_torque_delay_must_be_whole_steps(tmp_path: Path) -> None:
    vehicle = edited(HAND_VEHICLE, "drive.torque_delay_s", 0.075)
    with pytest.raises(ConfigError) as err:
        load_config(top_level(tmp_path, vehicle=vehicle))
    assert "drive.torque_delay_s: 0.075: must be a whole number of sample times" in str(err.value)


def test_problems_in_several_files_are_all_reported(tmp_path: Path) -> None:
    vehicle = edited(HAND_VEHICLE, "mass_kg", -1.0)
    tuning = edited(shipped_tuning_data(), "sample_rate_hz", -5.0)
    with pytest.raises(ConfigError) as err:
        load_config(top_level(tmp_path, vehicle=vehicle, tuning=tuning))
    assert len(err.value.problems) == 2


@pytest.mark.parametrize(("text", "rule"), [
    ("mass_kg: [1, 2", "not YAML"),
    ("", "must be a mapping"),
    ("- 1\n- 2\n", "must be a mapping"),
    ("mass_kg: 1\nmass_kg: 2\n", "duplicate key 'mass_kg'"),
    (b"\xff\xfe\x00", "unreadable"),
])
def test_unreadable_files(tmp_path: Path, text: str | bytes, rule: str) -> None:
    path = tmp_path / "bad.yaml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    with pytest.raises(ConfigError) as err:
        check_file(path)
    assert str(err.value).startswith(f"{path}: ")
    assert rule in str(err.value)


def test_yaml_12_exponent_floats_are_numbers(tmp_path: Path) -> None:
    data = shipped_tuning_data()
    text = yaml.safe_dump(data).replace("100000000.0", "1e8")
    assert "1e8" in text
    assert load_tuning(write(tmp_path, "t.yaml", text)).straight_rls.covariance_trace_max == 1e8


def test_check_config_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = [CONFIG, REPO / "config/vehicles/midsize_fwd.yaml", REPO / "config/tuning/default.yaml"]
    assert main(["check-config", *map(str, good)]) == 0
    out = capsys.readouterr().out
    assert "ok (top-level configuration)" in out and "ok (vehicle)" in out
    bad = write(tmp_path, "v.yaml", edited(HAND_VEHICLE, "mass_kg", -1.0))
    assert main(["check-config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err == f"{bad}: mass_kg: -1.0: must be > 0\n"


def test_cli_bad_config_exit_2_without_traceback(tmp_path: Path) -> None:
    bad = top_level(tmp_path, vehicle=edited(HAND_VEHICLE, "cog_to_front_axle_m", 3.0))
    for command in (["check-config", str(bad)], ["demo", "--config", str(bad)]):
        proc = subprocess.run([sys.executable, "-m", "tireforce.cli", *command],
                              capture_output=True, text=True, check=False)
        assert proc.returncode == 2
        assert "Traceback" not in proc.stderr
        assert proc.stderr.strip().splitlines() == [
            f"{(tmp_path / 'vehicle.yaml').resolve()}: cog_to_front_axle_m: 3.0: "
            "must be < wheelbase_m (2.5)"]


def test_the_roll_dynamics_keys_reach_the_simulator_and_default_to_an_estimate() -> None:
    """``roll_inertia_kgm2`` and ``roll_damping_nmsprad`` (optional): the simulator takes
    them from the vehicle file (the reference car's give its damping ratio of 0.35); without
    the inertia it is m ((s/4)^2 + h'^2), by hand for the hand-worked car."""
    from tireforce.sim.model import sim_vehicle_params

    car = load_config(CONFIG).vehicle
    assert car.roll_inertia_kgm2 == 550.0
    sim = sim_vehicle_params(car)
    assert sim.roll_inertia_kgm2 == 550.0
    assert abs(sim.roll_damping_ratio - 0.35) < 1e-4
    from conftest import hand_vehicle

    hand = hand_vehicle()
    assert hand.roll_inertia_kgm2 is None and hand.roll_damping_nmsprad is None
    # h' = 0.5 - 0.1 = 0.4; (1.5 / 4)^2 = 0.140625; 1000 (0.140625 + 0.16) = 300.625
    assert abs(hand.roll_inertia_used_kgm2 - 300.625) < 1e-9
    # c_net = 50000 - 1000 g 0.4 = 46077.34
    assert abs(hand.roll_stiffness_net_nmprad - (50000.0 - 1000.0 * 9.80665 * 0.4)) < 1e-9
