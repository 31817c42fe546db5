"""The DBC-compiled decoder and encoder against cantools, frame checks, profiles."""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Any

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import CONFIG, REPO
from tireforce.can.checksums import crc8_sae_j1850, toyota
from tireforce.can.estimate_frames import SOURCES, EstimateEncoder, load_estimates_database
from tireforce.can.input_frames import (
    CHECKSUM,
    COUNTER,
    ERROR_FRAME,
    LENGTH,
    RANGE,
    REMOTE,
    UNKNOWN_ID,
    USED,
    InputDecoder,
)
from tireforce.can.profile import Profile, load_profile
from tireforce.can.signals import LayoutError, compile_signal
from tireforce.can.vehicle_frames import VehicleFrameEncoder
from tireforce.config import load_config
from tireforce.estimator import EstimatorInputs, EstimatorOutputs
from tireforce.logs.frames import FLAG_ERROR, FLAG_REMOTE

DBCS = [
    (REPO / "dbc" / "tireforce_inputs.dbc", True),
    (REPO / "dbc" / "tireforce_estimates.dbc", True),
    (REPO / "dbc" / "tireforce_estimates_fd.dbc", True),
    (REPO / "tests" / "data" / "toyota_rav4" / "toyota_new_mc_pt_generated.dbc", False),
]


def all_signals() -> list[tuple[Any, Any]]:
    out = []
    for path, strict in DBCS:
        db = cantools.database.load_file(str(path), strict=strict)
        for msg in db.messages:
            for sig in msg.signals:
                out.append((msg, sig))
    return out


SIGNALS = all_signals()


def test_shipped_dbcs_load_strictly() -> None:
    for name in ("tireforce_inputs.dbc", "tireforce_estimates.dbc"):
        db = cantools.database.load_file(str(REPO / "dbc" / name), strict=True)
        assert db.messages
    est = cantools.database.load_file(str(REPO / "dbc" / "tireforce_estimates.dbc"))
    for msg in est.messages:  # +-20 kN at <= 1 N for every force
        for sig in msg.signals:
            if sig.unit == "N" and not sig.name.startswith("STD_"):
                assert sig.scale <= 1.0 and sig.minimum <= -20000 and sig.maximum >= 20000


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(range(len(SIGNALS))), st.binary(min_size=64, max_size=64))
def test_every_signal_of_every_shipped_dbc_decodes_like_cantools(index: int,
                                                                 payload: bytes) -> None:
    msg, sig = SIGNALS[index]
    data = payload[:msg.length]
    try:
        ref = msg.decode(data, decode_choices=False, allow_excess=True)
    except cantools.database.errors.DecodeError:
        return  # a DBC message cantools itself cannot decode at its declared length
    layout = compile_signal(msg, sig)
    if sig.name in ref:
        assert layout.physical(data) == pytest.approx(ref[sig.name], rel=1e-12, abs=1e-12)


def test_big_endian_signed_and_odd_positions_are_covered() -> None:
    kinds = {(s.byte_order, bool(s.is_signed), s.start % 8 != 0 or s.length % 8 != 0)
             for _, s in SIGNALS}
    assert ("big_endian", True, True) in kinds
    assert ("little_endian", True, False) in kinds
    assert ("big_endian", False, True) in kinds


@pytest.fixture(scope="module")
def reference() -> tuple[Any, Profile]:
    cfg = load_config(CONFIG)
    assert cfg.profile_path is not None
    return cfg, load_profile(cfg.profile_path, cfg.vehicle)


def sample_inputs() -> EstimatorInputs:
    inp = EstimatorInputs()
    inp.yaw_rate_radps = 0.3
    inp.ax_mps2 = -1.25
    inp.ay_mps2 = 4.5
    inp.steering_wheel_angle_rad = -0.7
    inp.wheel_speed_fl_radps = 60.0
    inp.wheel_speed_fr_radps = 61.0
    inp.wheel_speed_rl_radps = 59.0
    inp.wheel_speed_rr_radps = 62.0
    inp.torque_fl_nm = 250.0
    inp.torque_fr_nm = -130.25
    inp.brake_active = False
    inp.brake_pressure_bar = 12.5
    inp.brake_pressure_valid = True
    inp.gnss_speed_mps = 19.25
    inp.gnss_speed_valid = True
    return inp


def test_input_frames_round_trip(reference: tuple[Any, Profile]) -> None:
    cfg, profile = reference
    frames = VehicleFrameEncoder(profile).encode(sample_inputs())
    dec = InputDecoder(profile, cfg.vehicle)
    for fid, data in frames:
        assert dec.feed(0.0, fid, 0, data) == USED
    got = EstimatorInputs()
    dec.fill(0.01, got)
    want = sample_inputs()
    resolution = {"yaw_rate_radps": math.radians(0.005), "ax_mps2": 0.001, "ay_mps2": 0.001,
                  "steering_wheel_angle_rad": math.radians(0.1), "torque_fl_nm": 0.25,
                  "torque_fr_nm": 0.25, "brake_pressure_bar": 0.01,
                  "gnss_speed_mps": 0.01 / 3.6}
    for name in profile.inputs:
        if name.startswith("wheel_speed"):
            tol = 0.01 / 3.6 / cfg.vehicle.rolling_radius_m.fl
        else:
            tol = resolution.get(name, 0.0)
        assert getattr(got, name) == pytest.approx(getattr(want, name), abs=tol / 2 + 1e-12)
    for flag in ("yaw_rate_valid", "ax_valid", "ay_valid", "steering_valid",
                 "wheel_speed_valid", "torque_valid", "brake_valid", "brake_pressure_valid",
                 "gnss_speed_valid"):
        assert getattr(got, flag), flag
    dec.fill(0.051 + 0.01, got)  # all inputs older than their 0.05 s timeout
    assert not got.yaw_rate_valid and not got.wheel_speed_valid and not got.torque_valid


def test_bad_frames_are_dropped_and_counted(reference: tuple[Any, Profile]) -> None:
    cfg, profile = reference
    enc = VehicleFrameEncoder(profile)
    dec = InputDecoder(profile, cfg.vehicle)
    frames = dict(enc.encode(sample_inputs()))
    imu = 0x130
    good = frames[imu]
    assert dec.feed(0.0, imu, 0, good) == USED
    assert dec.feed(0.01, imu, 0, good) == COUNTER  # the same counter again: stuck sender
    bad = bytearray(enc.encode(sample_inputs())[0][1])
    bad[7] ^= 0xFF
    assert dec.feed(0.02, imu, 0, bytes(bad)) == CHECKSUM
    assert dec.feed(0.03, imu, 0, good[:7]) == LENGTH
    assert dec.feed(0.04, imu, FLAG_REMOTE, b"") == REMOTE
    assert dec.feed(0.05, imu, FLAG_ERROR, good) == ERROR_FRAME
    assert dec.feed(0.06, 0x7FF, 0, good) == UNKNOWN_ID
    summary = dec.summary()
    assert summary["IMU_DATA (0x130)"][COUNTER] == 1 and summary["IMU_DATA (0x130)"][CHECKSUM] == 1
    assert summary["(not in the profile)"] == {"0x7FF": 1}
    # counter jumps (lost frames) are counted but the frame is used
    for _ in range(3):
        enc.encode(sample_inputs())
    assert dec.feed(0.07, imu, 0, dict(enc.encode(sample_inputs()))[imu]) == USED
    assert dec.summary()["IMU_DATA (0x130)"]["counter_jumps"] == 1


def test_out_of_range_values_reject_the_whole_frame(tmp_path: Path,
                                                    reference: tuple[Any, Profile]) -> None:
    cfg, _ = reference
    text = (REPO / "config/profiles/reference.yaml").read_text().replace(
        "unit: deg/s, sign: 1, timeout_s: 0.05,", "unit: deg/s, sign: 1, timeout_s: 0.05, "
        "range: [-100, 100],")
    (tmp_path / "p.yaml").write_text(text.replace("../../dbc/", f"{REPO}/dbc/"))
    profile = load_profile(tmp_path / "p.yaml", cfg.vehicle)
    dec = InputDecoder(profile, cfg.vehicle)
    inp = sample_inputs()
    inp.yaw_rate_radps = math.radians(120.0)
    frames = dict(VehicleFrameEncoder(profile).encode(inp))
    assert dec.feed(0.0, 0x130, 0, frames[0x130]) == RANGE
    got = EstimatorInputs()
    dec.fill(0.0, got)
    assert not got.yaw_rate_valid and not got.ax_valid  # nothing of the frame was used


def test_fault_and_valid_signals(reference: tuple[Any, Profile]) -> None:
    cfg, profile = reference
    inp = sample_inputs()
    inp.torque_valid = False
    inp.yaw_rate_valid = False
    dec = InputDecoder(profile, cfg.vehicle)
    for fid, data in VehicleFrameEncoder(profile).encode(inp):
        dec.feed(0.0, fid, 0, data)
    got = EstimatorInputs()
    dec.fill(0.0, got)
    assert not got.torque_valid and not got.yaw_rate_valid and got.steering_valid


def test_checksum_algorithms() -> None:
    assert crc8_sae_j1850(b"123456789\x00", 9) == 0x4B  # the AUTOSAR check value
    assert toyota(0xB4, bytes.fromhex("000000001D0B7A5E"), 7) == 0x5E  # a real RAV4 frame


def estimate_outputs() -> EstimatorOutputs:
    out = EstimatorOutputs()
    for i, name in enumerate(a for sigs in SOURCES.values() for a in sigs.values()
                             if not a.startswith(":")):
        setattr(out, name, (-1) ** i * 1234.5678 * (i + 1) if name.endswith("_n") else i)
        if name.startswith("std_"):
            setattr(out, name, 12.25 * (i + 1))
    out.mode = 2
    out.valid = 0x9B
    out.input_health = 0x121
    out.adapt = 0x15
    out.mass_kg, out.std_mass_kg = 1834.56, 21.37
    out.cog_to_front_axle_m, out.std_cog_to_front_axle_m = 1.1234, 0.0456
    out.rolling_radius_front_m, out.rolling_radius_rear_m = 0.32712, 0.32544
    out.std_rolling_radius_front_m, out.std_rolling_radius_rear_m = 0.000812, 0.000433
    return out


def test_estimate_frames_decode_with_cantools() -> None:
    db = cantools.database.load_file(str(REPO / "dbc" / "tireforce_estimates.dbc"), strict=True)
    enc = EstimateEncoder(db)
    out = estimate_outputs()
    frames = enc.encode(out)
    assert len(frames) == len(SOURCES)
    for fid, buf in frames:
        msg = db.get_message_by_frame_id(fid)
        decoded = msg.decode(bytes(buf), decode_choices=False)
        for sig_name, attr in SOURCES[msg.name].items():
            if attr.startswith(":"):
                continue
            assert decoded[sig_name] == pytest.approx(getattr(out, attr),
                                                      abs=msg.get_signal_by_name(
                                                          sig_name).scale / 2 + 1e-9)
    status = dict(frames)[0x605]
    assert status[7] == crc8_sae_j1850(status, 7)
    assert enc.saturated == 0
    first_counter = status[6]
    enc.encode(out)
    assert dict(enc.frames)[0x605][6] == (first_counter + 1) & 0xFF


def test_the_fd_variant_carries_the_classic_frames_values_in_one_frame() -> None:
    """dbc/tireforce_estimates_fd.dbc: the same numbers as the eight classic frames decode
    to, in one 64-byte CAN FD frame with its counter and CRC-8 at the end."""
    classic_db = cantools.database.load_file(str(REPO / "dbc" / "tireforce_estimates.dbc"),
                                             strict=True)
    fd_db = cantools.database.load_file(str(REPO / "dbc" / "tireforce_estimates_fd.dbc"),
                                        strict=True)
    classic, fd = EstimateEncoder(classic_db), EstimateEncoder(fd_db)
    assert (classic.is_fd, fd.is_fd) == (False, True)
    out = estimate_outputs()
    out.fy_front_n = 1e6  # saturated in both
    expected: dict[str, float] = {}
    for fid, buf in classic.encode(out):
        expected.update(classic_db.get_message_by_frame_id(fid).decode(
            bytes(buf), decode_choices=False))
    [(fid, buf)] = fd.encode(out)
    message = fd_db.get_message_by_frame_id(fid)
    assert (fid, len(buf), message.is_fd) == (0x610, 64, True)
    got = message.decode(bytes(buf), decode_choices=False)
    assert buf[63] == crc8_sae_j1850(buf, 63) and got["COUNTER"] == 0
    assert got["SATURATED"] == 1 and expected["SATURATED"] == 0b10  # its one message
    for name in ("SATURATED", "CHECKSUM", "COUNTER"):
        del got[name], expected[name]
    assert got == expected
    fd.encode(out)
    assert fd.frames[0][1][62] == 1  # the counter, one per step


def test_the_fd_variant_must_be_alone_in_its_dbc(tmp_path: Path) -> None:
    fd = (REPO / "dbc" / "tireforce_estimates_fd.dbc").read_text()
    extra = "BO_ 1600 OTHER: 8 TIREFORCE\n SG_ X : 0|8@1+ (1,0) [0|255] \"\" CONSUMER\n\n"
    (tmp_path / "e.dbc").write_text(fd.replace("BO_ 1552 TF", extra + "BO_ 1552 TF", 1))
    with pytest.raises(LayoutError, match="must have no other message"):
        EstimateEncoder(cantools.database.load_file(str(tmp_path / "e.dbc")))


def test_encoding_saturates_and_flags_never_wraps() -> None:
    db = cantools.database.load_file(str(REPO / "dbc" / "tireforce_estimates.dbc"), strict=True)
    enc = EstimateEncoder(db)
    out = estimate_outputs()
    out.fy_front_n = 1e6
    out.fz_fl_n = -40000.0
    out.fx_fl_n = math.nan
    frames = dict(enc.encode(out))
    axle = db.get_message_by_name("TF_AXLE").decode(bytes(frames[0x601]))
    assert axle["FY_FRONT"] == 32767
    fz = db.get_message_by_name("TF_FZ").decode(bytes(frames[0x603]))
    assert fz["FZ_FL"] == -32768
    fx = db.get_message_by_name("TF_FX_FRONT").decode(bytes(frames[0x600]))
    assert fx["FX_FL"] == 0
    status = db.get_message_by_name("TF_STATUS").decode(bytes(frames[0x605]),
                                                       decode_choices=False)
    assert status["SATURATED"] == 0b1011  # TF_FX_FRONT, TF_AXLE, TF_FZ


def test_the_encoder_refuses_a_layout_it_cannot_pack(tmp_path: Path) -> None:
    text = (REPO / "dbc" / "tireforce_estimates.dbc").read_text().replace(
        "SG_ FX_FL : 0|16@1-", "SG_ FX_FL : 0|15@1-")
    (tmp_path / "e.dbc").write_text(text)
    with pytest.raises(LayoutError, match=r"TF_FX_FRONT\.FX_FL"):
        EstimateEncoder(cantools.database.load_file(str(tmp_path / "e.dbc")))


def test_struct_packing_matches_cantools_encode() -> None:
    db = cantools.database.load_file(str(REPO / "dbc" / "tireforce_estimates.dbc"), strict=True)
    enc = EstimateEncoder(db)
    out = estimate_outputs()
    for fid, buf in enc.encode(out):
        msg = db.get_message_by_frame_id(fid)
        values = msg.decode(bytes(buf), decode_choices=False, scaling=False)
        assert msg.encode(values, scaling=False) == bytes(buf)
        assert struct.calcsize(enc.messages[[m.arbitration_id for m in enc.messages]
                                            .index(fid)].struct.format) == msg.length


def _profile_with(tmp_path: Path, dbc_text: str, inputs: str) -> Profile:
    (tmp_path / "x.dbc").write_text(dbc_text)
    (tmp_path / "p.yaml").write_text(f"dbc: x.dbc\ndbc_strict: true\ninputs:\n{inputs}")
    return load_profile(tmp_path / "p.yaml", load_config(CONFIG).vehicle)


_DBC_HEAD = 'VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: A\n\n'


def test_fd_and_extended_messages_and_foreign_frames(tmp_path: Path) -> None:
    from tireforce.logs.frames import FLAG_BRS, FLAG_EXTENDED, FLAG_FD

    dbc = (_DBC_HEAD
           + "BO_ 256 STD: 8 A\n SG_ YAW : 0|16@1- (0.01,0) [-300|300] \"deg/s\" A\n\n"
           + "BO_ 2147483904 EXT: 8 A\n SG_ AX : 0|16@1- (0.001,0) [-30|30] \"m/s^2\" A\n\n"
           + "BO_ 512 FD: 16 A\n SG_ AY : 64|16@1- (0.001,0) [-30|30] \"m/s^2\" A\n\n"
           + 'BA_DEF_ BO_ "VFrameFormat" ENUM "StandardCAN","ExtendedCAN","reserved",'
           + '"J1939PG","reserved","reserved","reserved","reserved","reserved","reserved",'
           + '"reserved","reserved","reserved","reserved","StandardCAN_FD","ExtendedCAN_FD";\n'
           + 'BA_DEF_DEF_ "VFrameFormat" "StandardCAN";\nBA_ "VFrameFormat" BO_ 512 14;\n')
    inputs = ("  yaw_rate_radps: {signal: STD.YAW, unit: deg/s, sign: 1, timeout_s: 0.1}\n"
              "  ax_mps2: {signal: EXT.AX, unit: m/s^2, sign: 1, timeout_s: 0.1}\n"
              "  ay_mps2: {signal: FD.AY, unit: m/s^2, sign: 1, timeout_s: 0.1}\n")
    profile = _profile_with(tmp_path, dbc, inputs)
    dec = InputDecoder(profile, load_config(CONFIG).vehicle)
    eight = struct.pack("<h6x", 1000)
    assert dec.feed(0.0, 0x100, 0, eight) == USED  # STD: 10 deg/s
    assert dec.feed(0.0, 0x100, FLAG_EXTENDED, struct.pack("<h6x", 2000)) == USED  # EXT: 2
    assert dec.feed(0.0, 0x101, FLAG_EXTENDED, eight) == UNKNOWN_ID
    assert dec.feed(0.0, 0x100, FLAG_REMOTE, b"") == REMOTE  # not an input rejection
    assert dec.feed(0.0, 0x100, FLAG_ERROR, eight) == ERROR_FRAME  # its ID is an error class
    assert dec.rejected_since_fill == 0
    sixteen = struct.pack("<8xh6x", -2500)
    assert dec.feed(0.0, 0x200, FLAG_FD | FLAG_BRS, sixteen) == USED
    # CAN FD is the frame's own (its length, its flag): a log that lost the flag is read too
    assert dec.feed(0.0, 0x200, 0, sixteen) == USED
    assert dec.feed(0.0, 0x100, FLAG_FD, eight) == USED  # an 8-byte message as an FD frame
    assert dec.feed(0.0, 0x200, FLAG_FD, sixteen[:12]) == "wrong_length"
    assert dec.feed(0.0, 0x101, FLAG_EXTENDED | FLAG_FD, eight) == UNKNOWN_ID
    assert dec.rejected_since_fill == 1
    got = EstimatorInputs()
    dec.fill(0.0, got)
    assert got.yaw_rate_radps == pytest.approx(math.radians(10.0))
    assert got.ax_mps2 == pytest.approx(2.0)
    assert got.ay_mps2 == pytest.approx(-2.5)
    summary = dec.summary()
    assert summary["(not in the profile)"] == {"0x00000101x": 2}
    assert summary["(error and remote frames)"] == {ERROR_FRAME: 1, REMOTE: 1}
    assert summary["EXT (0x00000100x)"] == {USED: 1}


def test_range_check_is_exact_at_the_dbcs_limit(reference: tuple[Any, Profile]) -> None:
    """raw 32767 x 0.1 deg is 3276.7000000000003 in floats, inside [-3276.8|3276.7]."""
    cfg, profile = reference
    dec = InputDecoder(profile, cfg.vehicle)
    msg = profile.database.get_message_by_name("STEERING")
    data = bytearray(msg.encode({"STEER_ANGLE": 3276.7, "STEER_RATE": 0, "STEER_FAULT": 0,
                                 "COUNTER": 0, "CHECKSUM": 0}, scaling=True))
    data[7] = crc8_sae_j1850(data, 7)
    assert dec.feed(0.0, msg.frame_id, 0, bytes(data)) == USED


def test_unit_given_as_empty_string_maps_gear_and_brake(tmp_path: Path,
                                                       reference: tuple[Any, Profile]) -> None:
    cfg, _ = reference
    text = (REPO / "config/profiles/reference.yaml").read_text()
    text = text.replace("unit: bool", 'unit: ""').replace("../../dbc/", f"{REPO}/dbc/")
    (tmp_path / "p.yaml").write_text(text)
    profile = load_profile(tmp_path / "p.yaml", cfg.vehicle)
    assert "brake_active" in profile.inputs


def test_the_generated_codecs_are_compiled_once_per_process(
        reference: tuple[Any, Profile]) -> None:
    """Each pipeline of a batch (issue 15) executes the same code objects again."""
    from tireforce.can.codegen import compiled

    config, profile = reference
    InputDecoder(profile, config.vehicle)
    EstimateEncoder(load_estimates_database(config.estimates_dbc_path))
    before = compiled.cache_info()
    InputDecoder(profile, config.vehicle)
    EstimateEncoder(load_estimates_database(config.estimates_dbc_path))
    after = compiled.cache_info()
    assert after.misses == before.misses and after.hits > before.hits
