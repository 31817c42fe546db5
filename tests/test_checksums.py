"""Frame checks as data (issue 14): CRC-8 and CRC-16 by their catalogue parameters, byte
sums, the presets; each against the CRC catalogue's published check values (the CRC of
"123456789"), the generated hot path against the bit-by-bit reference on random frames, and
the profile's checksum keys."""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import pytest

from conftest import REPO, hand_vehicle
from tireforce.can.checksums import PRESETS, ChecksumSpec, checksum_code, toyota
from tireforce.can.input_frames import CHECKSUM, USED, InputDecoder
from tireforce.can.profile import load_profile
from tireforce.config import ConfigError

CHECK = b"123456789"
CATALOGUE = [  # (name, parameters, check value): reveng.sourceforge.io/crc-catalogue
    ("CRC-8/SAE-J1850", PRESETS["crc8_sae_j1850"], 0x4B),
    ("CRC-8/AUTOSAR", PRESETS["crc8_autosar"], 0xDF),
    ("CRC-8/SMBUS", PRESETS["crc8_smbus"], 0xF4),
    ("CRC-16/CCITT-FALSE", PRESETS["crc16_ccitt_false"], 0x29B1),
    ("CRC-16/ARC", PRESETS["crc16_arc"], 0xBB3D),
    ("CRC-16/XMODEM", PRESETS["crc16_xmodem"], 0x31C3),
    ("CRC-8/MAXIM-DOW", ChecksumSpec("crc", 8, poly=0x31, reflect_in=True, reflect_out=True),
     0xA1),
    ("CRC-8/ROHC", ChecksumSpec("crc", 8, poly=0x07, init=0xFF, reflect_in=True,
                                reflect_out=True), 0xD0),
    ("CRC-8/GSM-A", ChecksumSpec("crc", 8, poly=0x1D), 0x37),
    ("CRC-16/KERMIT", ChecksumSpec("crc", 16, poly=0x1021, reflect_in=True,
                                   reflect_out=True), 0x2189),
    ("CRC-16/MODBUS", ChecksumSpec("crc", 16, poly=0x8005, init=0xFFFF, reflect_in=True,
                                   reflect_out=True), 0x4B37),
    ("CRC-16/GENIBUS", ChecksumSpec("crc", 16, poly=0x1021, init=0xFFFF, xor_out=0xFFFF),
     0xD64E),
    ("CRC-16/X-25", ChecksumSpec("crc", 16, poly=0x1021, init=0xFFFF, reflect_in=True,
                                 reflect_out=True, xor_out=0xFFFF), 0x906E),
]


def _compiled(spec: ChecksumSpec, ident: int, length: int,
              positions: tuple[int, ...]) -> Any:
    ns: dict[str, Any] = {}
    code = ["def check(data):", *checksum_code(spec, ident, length, positions, ns,
                                               "return False"), "    return True"]
    exec("\n".join(code), ns)  # noqa: S102 - the decoder's own way
    return ns["check"]


@pytest.mark.parametrize(("name", "spec", "value"), CATALOGUE, ids=[c[0] for c in CATALOGUE])
def test_catalogue_check_values_both_paths(name: str, spec: ChecksumSpec, value: int) -> None:
    assert spec.over(CHECK) == value, name
    width = spec.width // 8
    frame = bytearray(CHECK + value.to_bytes(width, "big"))
    check = _compiled(spec, 0, len(frame), tuple(range(9, 9 + width)))
    assert check(frame)
    for i in range(len(frame)):  # any one bit wrong is caught
        bad = bytearray(frame)
        bad[i] ^= 0x10
        assert not check(bad), (name, i)


def test_presets_of_earlier_versions_are_unchanged() -> None:
    assert toyota(0xB4, bytes.fromhex("000000001D0B7A5E"), 7) == 0x5E  # a real RAV4 frame
    kin = bytes.fromhex("01fe01d541f980bb")  # the RAV4's KINEMATICS (0x24): its last byte
    assert PRESETS["toyota"].compute(0x24, kin, (7,)) == kin[7]


@pytest.mark.parametrize("seed", range(3))
def test_the_generated_check_is_the_reference_on_random_frames(seed: int) -> None:
    """Random parameters, byte ranges, ID modes and frames: the hot path accepts exactly
    the frames whose checksum the bit-by-bit reference computes."""
    rng = random.Random(seed)  # noqa: S311 - reproducible test data
    for _ in range(300):
        kind = rng.choice(("crc", "sum"))
        width = rng.choice((8, 16))
        top = (1 << width) - 1
        length = rng.choice((8, 12, 16, 64))
        first = rng.randrange(0, 3)
        spec = ChecksumSpec(kind, width, poly=rng.randrange(1, top + 1) | 1,
                            init=rng.randrange(0, top + 1), reflect_in=rng.random() < 0.5,
                            reflect_out=rng.random() < 0.5, xor_out=rng.randrange(0, top + 1),
                            first=first, last=rng.randrange(first + 2, length),
                            frame_id=rng.choice(("none", "before", "after")),
                            frame_id_bytes=rng.choice((1, 2, 4)),
                            frame_id_order=rng.choice(("little", "big")),
                            length=rng.random() < 0.5)
        ident = rng.randrange(0, 1 << 29)
        at = rng.randrange(0, length - width // 8 + 1)
        positions = tuple(range(at, at + width // 8))
        data = bytearray(rng.randbytes(length))
        value = spec.compute(ident, data, positions)
        for k, i in enumerate(reversed(positions)):
            data[i] = (value >> (8 * k)) & 0xFF
        check = _compiled(spec, ident, length, positions)
        assert check(data), spec
        covered = spec.covered(length, positions)
        bad = bytearray(data)
        bad[rng.choice(covered)] ^= 1 << rng.randrange(8)
        assert check(bad) == (spec.compute(ident, bad, positions) == value), spec


_DBC = ('VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: A\n\n'
        'BO_ 256 IMU: 8 A\n SG_ YAW : 0|16@1- (0.01,0) [-300|300] "deg/s" A\n'
        ' SG_ CRC : 55|16@0+ (1,0) [0|65535] "" A\n\n')


def _profile(tmp_path: Path, checks: str) -> Path:
    (tmp_path / "x.dbc").write_text(_DBC)
    (tmp_path / "p.yaml").write_text(
        "dbc: x.dbc\nmessages:\n  IMU: " + checks + "\ninputs:\n  yaw_rate_radps: "
        "{signal: IMU.YAW, unit: deg/s, sign: 1, timeout_s: 0.1}\n")
    return tmp_path / "p.yaml"


def test_a_crc16_by_parameters_in_a_profile(tmp_path: Path) -> None:
    """CRC-16/CCITT-FALSE over bytes 0-5 with the ID in front (big-endian), in a Motorola
    16-bit signal at bytes 6-7; 3 frames in a row after a rejection."""
    path = _profile(tmp_path, "{checksum: {signal: CRC, crc: {width: 16, poly: 0x1021, "
                    "init: 0xFFFF}, bytes: [0, 5], frame_id: before, frame_id_order: big}}")
    profile = load_profile(path, hand_vehicle())
    spec = profile.checks["IMU"].checksum_spec
    assert spec is not None and profile.checks["IMU"].checksum_positions == (6, 7)
    assert profile.checks["IMU"].good_frames == 3
    dec = InputDecoder(profile, hand_vehicle())

    def frame(yaw: int) -> bytes:
        data = bytearray(yaw.to_bytes(2, "little", signed=True) + bytes(6))
        crc = PRESETS["crc16_ccitt_false"].over(bytes([0x01, 0x00]) + bytes(data[:6]))
        data[6:8] = crc.to_bytes(2, "big")
        return bytes(data)

    assert dec.feed(0.0, 0x100, 0, frame(1000)) == USED
    assert dec.slots["yaw_rate_radps"].ok  # the first frame counts
    bad = bytearray(frame(1000))
    bad[7] ^= 1
    assert dec.feed(0.01, 0x100, 0, bytes(bad)) == CHECKSUM
    oks = []
    for k in range(3):
        assert dec.feed(0.02 + k / 100, 0x100, 0, frame(1000 + k)) == USED
        oks.append(dec.slots["yaw_rate_radps"].ok)
    assert oks == [False, False, True]


@pytest.mark.parametrize(("checks", "key", "rule"), [
    ("{checksum: {signal: CRC, algorithm: crc8_sae_j1850}}", "messages.IMU.checksum.signal",
     "must be one whole byte (a 8-bit checksum; the signal has 16 bits"),
    ("{checksum: {signal: CRC, crc: {width: 12, poly: 3}}}",
     "messages.IMU.checksum.crc.width", "must be 8 or 16"),
    ("{checksum: {signal: CRC, crc: {width: 16, poly: 0x1020}}}",
     "messages.IMU.checksum.crc.poly", "must be odd"),
    ("{checksum: {byte: 9, algorithm: toyota}}", "messages.IMU.checksum.byte",
     "must be a byte index of the 8-byte message (0-7)"),
    ("{checksum: {byte: 6, algorithm: crc16_arc}}", "messages.IMU.checksum.byte",
     "a 16-bit checksum needs its signal"),
    ("{checksum: {signal: CRC, algorithm: crc16_arc, crc: {width: 16, poly: 5}}}",
     "messages.IMU.checksum.algorithm", "give one of algorithm"),
    ("{checksum: {signal: CRC, algorithm: crc16_arc, byts: [0, 5]}}",
     "messages.IMU.checksum.byts", "unknown key (did you mean 'bytes'?)"),
    ("{checksum: {signal: CRC, algorithm: crc16_arc}, good_frame: 2}",
     "messages.IMU.good_frame", "unknown key (did you mean 'good_frames'?)"),
    ("{checksum: {signal: CRC, algorithm: crc16_arc, bytes: [6, 7]}}",
     "messages.IMU.checksum.bytes", "covers no data byte"),
])
def test_bad_checksum_keys(tmp_path: Path, checks: str, key: str, rule: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_profile(_profile(tmp_path, checks), hand_vehicle())
    lines = str(err.value).splitlines()
    assert any(f": {key}: " in ln and rule in ln for ln in lines), lines


def test_the_shipped_profiles_checks_pass_on_their_own_frames() -> None:
    """The RAV4's Toyota checksum by byte: no frame of the real log is rejected."""
    from tireforce.config import load_config
    from tireforce.replay import load_estimates_db, load_replay_profile, replay_log

    config = load_config(REPO / "config" / "toyota_rav4.yaml")
    profile = load_replay_profile(config)
    assert set(profile.checks) == {"KINEMATICS", "STEER_ANGLE_SENSOR"}
    result = replay_log(config, profile, load_estimates_db(config), REPO / "tests" / "data"
                        / "toyota_rav4" / "toyota_rav4_2017_comma2k19_seg40.log")
    assert result.by_message["KINEMATICS (0x024)"] == {"used": 4974}
    assert result.by_message["STEER_ANGLE_SENSOR (0x025)"] == {"used": 4974}
