"""The signal profile's reference (docs/reference/profile.md) is generated from the tables that
validate profiles, and "did you mean" draws on every valid name, not the file's."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import REPO, hand_vehicle
from tireforce.can.profile import (
    CHECKSUM_RULES,
    INPUT_KEYS,
    INPUTS,
    MESSAGE_RULES,
    PARAM_RULES,
    TOP_KEYS,
    load_profile,
)
from tireforce.can.profile_reference import reference_text
from tireforce.cli import main
from tireforce.config import ConfigError

DOC = REPO / "docs" / "reference" / "profile.md"


def test_the_committed_reference_is_the_generated_one() -> None:
    assert DOC.read_text() == reference_text(), (
        "docs/reference/profile.md is stale: "
        "tireforce reference profile > docs/reference/profile.md")


def test_the_cli_and_the_module_print_it(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reference", "profile"]) == 0
    assert capsys.readouterr().out == reference_text()
    proc = subprocess.run([sys.executable, "-m", "tireforce.can.profile_reference"],
                          capture_output=True, text=True, check=True, timeout=120)
    assert proc.stdout == reference_text()


def test_every_input_unit_key_and_rule_is_in_it() -> None:
    text = reference_text()
    for name, spec in INPUTS.items():
        row = next(ln for ln in text.splitlines() if ln.startswith(f"| `{name}` |"))
        assert spec.quantity in row and all(f"`{u}`" in row for u in spec.units if u)
    for table in (TOP_KEYS, INPUT_KEYS, MESSAGE_RULES, CHECKSUM_RULES, PARAM_RULES):
        for key in table.values():
            assert f"| `{key.name}` |" in text
            assert key.rule.replace("|", "\\|") in text


def test_a_number_keys_error_is_its_tables_rule(tmp_path: Path) -> None:
    """The rule an error line gives is the reference's, not a second copy of it."""
    data = yaml.safe_load((REPO / "config/profiles/reference.yaml").read_text())
    data["dbc"] = str(REPO / "dbc" / "tireforce_inputs.dbc")
    data["inputs"]["yaw_rate_radps"].update(timeout_s=11, scale=0, stuck_s=-1)
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_profile(path, hand_vehicle())
    lines = str(err.value).splitlines()
    for key in ("timeout_s", "scale", "stuck_s"):
        assert f"{path}: inputs.yaw_rate_radps.{key}: " in "\n".join(lines)
        assert any(ln.endswith(INPUT_KEYS[key].rule) for ln in lines), (key, lines)


@pytest.mark.parametrize(("where", "name", "line"), [
    ("inputs", "brake_torque_fl", "inputs.brake_torque_fl: unknown input (did you mean "
     "'brake_torque_fl_nm'?); every input, key and rule: docs/reference/profile.md or "
     "`tireforce reference profile`"),
    ("inputs", "engine_torque", "inputs.engine_torque: unknown input (did you mean "
     "'engine_torque_nm'?)"),
    ("inputs.yaw_rate_radps", "invalid_value", "inputs.yaw_rate_radps.invalid_value: "
     "unknown key (did you mean 'invalid_values'?)"),
    ("inputs.yaw_rate_radps", "scal", "inputs.yaw_rate_radps.scal: unknown key (did you "
     "mean 'scale'?)"),
    ("", "log_chanel", "log_chanel: unknown key (did you mean 'log_channel'?)"),
    ("messages", "IMU_DAT", "messages.IMU_DAT: 1: no message 'IMU_DAT' in the DBC (did you "
     "mean 'IMU_DATA'?)"),
    ("messages.IMU_DATA", "good_frame", "messages.IMU_DATA.good_frame: unknown key (did you "
     "mean 'good_frames'?)"),
])
def test_did_you_mean_draws_on_every_valid_name(tmp_path: Path, where: str, name: str,
                                                line: str) -> None:
    """The names suggested are not in the file: engine_torque_nm, invalid_values, scale,
    log_channel and good_frames appear nowhere in the reference profile."""
    data = yaml.safe_load((REPO / "config/profiles/reference.yaml").read_text())
    data["dbc"] = str(REPO / "dbc" / "tireforce_inputs.dbc")
    node = data
    for part in where.split(".") if where else []:
        node = node[part]
    node[name] = {"signal": "IMU_DATA.YAW_RATE"} if where == "inputs" else 1
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_profile(path, hand_vehicle())
    assert any(ln.startswith(f"{path}: {line}") for ln in str(err.value).splitlines()), \
        str(err.value)
