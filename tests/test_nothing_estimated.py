"""Nothing silent (issue 14): a replay that estimated nothing says what and why on stderr and
exits 3; ASC and BLF channel numbers are channel names; a wrong car whose IDs collide with
the profile's gives no valid output (frame checks, lengths, plausibility), both ways."""

from __future__ import annotations

import re
from pathlib import Path

import can
import pytest

from conftest import REPO
from tireforce.can.input_frames import InputDecoder, channel_aliases
from tireforce.cli import main
from tireforce.config import load_config
from tireforce.diagnosis import EXIT_NOTHING_ESTIMATED
from tireforce.replay import load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import simulate

RAV4_LOG = REPO / "tests" / "data" / "toyota_rav4" / "toyota_rav4_2017_comma2k19_seg40.log"
RAV4_DBC = REPO / "tests" / "data" / "toyota_rav4" / "toyota_new_mc_pt_generated.dbc"
CONFIG = REPO / "config" / "tireforce.yaml"
RAV4 = REPO / "config" / "toyota_rav4.yaml"


def _stderr_lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [ln for ln in capsys.readouterr().err.splitlines()
            if ln.split(" ", 1)[0] not in ("DEBUG", "INFO", "WARNING", "ERROR")]


def test_exit_codes_are_in_the_help(capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("replay", "run"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "exit codes: 0" in text and "3 " in text and "nothing estimated" in text


def test_another_cars_log_is_no_silent_success(capsys: pytest.CaptureFixture[str]) -> None:
    """The RAV4's log against the reference car's profile: none of its IDs."""
    assert main(["replay", str(RAV4_LOG), "--config", str(CONFIG)]) == EXIT_NOTHING_ESTIMATED
    err = _stderr_lines(capsys)
    assert err[0] == (f"tireforce replay: {RAV4_LOG}: nothing estimated: none of the "
                      "profile's IDs (0x130 IMU_DATA, 0x140 WHEEL_SPEEDS, 0x150 STEERING, "
                      "0x160 DRIVE_TORQUE, 0x180 BRAKE, 0x3A0 GNSS_SPEED) in the log")
    assert err[1].startswith("  98800 frames of 125 other IDs: the log of another car, or of "
                             "another bus of this car")


def test_the_wrong_channel_names_the_right_one_and_the_option(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(RAV4_LOG), "--config", str(RAV4), "--channel", "2"]) == 3
    err = _stderr_lines(capsys)
    assert err[0].endswith("nothing estimated: no frame of the profile's messages on "
                           "channel '2' of the log")
    assert err[1].startswith("  the profile's IDs came on channel 'can0' (17409 frames), "
                             "'can1' (1200 frames): replay with --channel can0")


def test_every_frame_rejected_gives_the_top_reason(tmp_path: Path) -> None:
    config = load_config(CONFIG)
    profile = load_replay_profile(config)
    frames = [(t, i, f, d[:7], c) for t, i, f, d, c in simulate("lane_change", config, 0).frames]
    result = replay_log(config, profile, load_estimates_db(config), Path("cut"),
                        frames=iter(frames))
    assert result.nothing[0].startswith("nothing estimated: all ")
    assert result.nothing[0].endswith(" frames of the profile's messages were rejected")
    assert result.nothing[1].startswith("  top reason wrong_length: ")
    assert "another car's frames on the profile's IDs" in result.nothing[1]


def test_a_clean_replay_says_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(RAV4_LOG), "--config", str(RAV4)]) == 0
    assert "nothing estimated" not in capsys.readouterr().err


def test_asc_and_blf_channel_numbers_are_channel_names(tmp_path: Path) -> None:
    assert channel_aliases("can0") == {"can0", "0"} and channel_aliases("1") == {"1", "can1"}
    assert channel_aliases("vcan0") == {"vcan0"}
    config = load_config(CONFIG)
    frames = simulate("lane_change", config, 0).frames
    for suffix, writer in ((".asc", can.ASCWriter), (".blf", can.BLFWriter)):
        path = tmp_path / f"drive{suffix}"
        with writer(str(path)) as out:  # type: ignore[abstract]
            for t, ident, _flags, data, _channel in frames:
                out.on_message_received(can.Message(timestamp=t, arbitration_id=ident,
                                                    is_extended_id=False, data=data,
                                                    channel=0))
        profile = load_replay_profile(config)
        for channel in ("can0", "0"):
            decoder = InputDecoder(profile, config.vehicle)
            decoder.channel = channel
            result = replay_log(config, profile, load_estimates_db(config), path,
                                channel=channel)
            assert result.nothing == [] and result.valid_steps["Fz1-4"] > 0, (suffix, channel)
        wrong = replay_log(config, profile, load_estimates_db(config), path, channel="can1")
        assert wrong.nothing[1].startswith("  the profile's IDs came on channel '0' "), suffix


def test_log_channel_takes_a_number(tmp_path: Path) -> None:
    text = (REPO / "config" / "profiles" / "toyota_rav4.yaml").read_text()
    text = text.replace("log_channel: can0", "log_channel: 0").replace(
        "dbc: ../../tests/data", f"dbc: {REPO}/tests/data")
    (tmp_path / "p.yaml").write_text(text)
    top = (RAV4.read_text().replace("profiles/toyota_rav4.yaml", str(tmp_path / "p.yaml"))
           .replace("vehicles/", f"{REPO}/config/vehicles/").replace(
               "tuning/", f"{REPO}/config/tuning/").replace("../dbc", f"{REPO}/dbc"))
    (tmp_path / "top.yaml").write_text(top)
    config = load_config(tmp_path / "top.yaml")
    profile = load_replay_profile(config)
    assert profile.log_channel == "0"
    result = replay_log(config, profile, load_estimates_db(config), RAV4_LOG)
    assert result.nothing == [] and result.valid_steps["FyF FyR"] > 5900


# --- a wrong car whose IDs collide with the profile's ----------------------------------

def _moved(src: Path, dst: Path, moves: dict[int, int]) -> None:
    """A copy of a DBC with messages moved to other IDs."""
    text = src.read_text(encoding="cp1252")
    for old, new in moves.items():
        text = re.sub(rf"^BO_ {old} ", f"BO_ {new} ", text, flags=re.MULTILINE)
        text = re.sub(rf"((?:BA_ \"\w+\" BO_|VAL_|CM_ SG_|CM_ BO_) ){old} ", rf"\g<1>{new} ",
                      text)
    dst.write_text(text, encoding="cp1252")


def _config(tmp_path: Path, vehicle: str, profile_text: str) -> Path:
    (tmp_path / "profile.yaml").write_text(profile_text)
    conf = REPO / "config"
    top = tmp_path / "top.yaml"
    top.write_text(f"vehicle: {conf}/vehicles/{vehicle}\ntuning: {conf}/tuning/default.yaml\n"
                   f"profile: profile.yaml\nestimates_dbc: {REPO}/dbc/tireforce_estimates.dbc\n")
    return top


def test_the_rav4_log_against_another_car_on_its_ids_gives_no_valid_output(
        tmp_path: Path) -> None:
    """The reference car with its messages on the RAV4's IDs (IMU on KINEMATICS' 0x24, ...):
    its CRC-8 rejects the RAV4's frames, and the 1 in 256 that passes by chance is never
    taken (3 frames in a row must pass after a rejection, ``good_frames``)."""
    _moved(REPO / "dbc" / "tireforce_inputs.dbc", tmp_path / "x.dbc",
           {304: 0x24, 336: 0x25, 320: 0xAA, 384: 0x224, 352: 0xB4})
    text = (REPO / "config" / "profiles" / "reference.yaml").read_text().replace(
        "../../dbc/tireforce_inputs.dbc", "x.dbc")
    config = load_config(_config(tmp_path, "midsize_fwd.yaml", text))
    profile = load_replay_profile(config)
    result = replay_log(config, profile, load_estimates_db(config), RAV4_LOG)
    assert result.steps > 5000
    assert not any(result.valid_steps.values()), result.valid_steps
    assert result.by_message["IMU_DATA (0x024)"]["used"] >= 1  # a chance pass: not taken
    assert result.nothing[0] == ("nothing estimated: no output group was valid on any of "
                                 f"the {result.steps} steps")
    assert any("top reason bad_checksum" in ln for ln in result.nothing)


def test_another_car_on_the_rav4s_ids_gives_no_valid_output(tmp_path: Path) -> None:
    """The reverse: the reference car's simulated drive against the RAV4's profile with the
    RAV4's messages on the reference car's IDs. Lengths (8 bytes both) and ranges let most
    of it through; the Toyota checksum of KINEMATICS and STEER_ANGLE_SENSOR (the profile's
    ``byte: 7``) does not. Without it (the profile before issue 14) Fz was valid on 38 %
    of the steps, from garbage."""
    _moved(RAV4_DBC, tmp_path / "x.dbc", {0x24: 304, 0x25: 336, 0xAA: 320, 0x224: 384})
    text = (REPO / "config" / "profiles" / "toyota_rav4.yaml").read_text().replace(
        "../../tests/data/toyota_rav4/toyota_new_mc_pt_generated.dbc", "x.dbc")
    sim = simulate("lane_change", load_config(CONFIG), 0)
    for checked in (True, False):
        if not checked:
            text = re.sub(r"\nmessages:\n(  .*\n)+", "\n", text)
        config = load_config(_config(tmp_path, "toyota_rav4_2017.yaml", text))
        profile = load_replay_profile(config)
        assert bool(profile.checks) == checked
        result = replay_log(config, profile, load_estimates_db(config), Path("sim"),
                            frames=iter(sim.frames))
        if checked:
            assert not any(result.valid_steps.values()), result.valid_steps
            assert result.nothing[0].startswith("nothing estimated: no output group was valid")
        else:  # what the checksum prevents: a test that can fail
            assert result.valid_steps["Fz1-4"] > 0.2 * result.steps
