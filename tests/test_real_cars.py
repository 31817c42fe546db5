"""The real cars of docs/explanation/cars.md: each one's top-level file checks, the simulator
drives it
in the car's own DBC (its IDs, counters, checksums, buses, CAN FD lengths), and the drive
replays with the accuracy its layout promises, every frame taken; a broken checksum is
rejected; each maker's checksum as the profile states it equals the maker's algorithm as
opendbc implements it (written again here from opendbc's description, not imported).

The drives: ``lane_change`` and ``steady_circle``, the realistic noise preset, seed 5 (the
layout targets' seed, tests/test_accuracy_layouts.py), the default method (kalman). The
targets are the layout's of ``tireforce.validation.targets`` for those two scenarios
(docs/explanation/drive_layouts.md: FyF, FyR <= 4 % on the lane change, 3 % in the circle, Fz <= 3
%,
the driven wheels' Fx <= 4 % in the circle); the Ioniq 5 has no torque on the bus (degraded
mode: its Fx are invalid by design, so it has the FyF, FyR and Fz targets only).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO
from tireforce.can.profile import Profile
from tireforce.cli import main
from tireforce.config import TireforceConfig, load_config
from tireforce.logs.frames import FLAG_FD, LogFrame
from tireforce.replay import ReplayResult, load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import SimResult, simulate
from tireforce.validation.metrics import ForceMetrics
from tireforce.validation.perturb import NOMINAL_CASE
from tireforce.validation.run import run_case
from tireforce.validation.targets import AXLE, FZ, TARGETS, check

CARS = {"tesla_model3_rwd": REPO / "config" / "tesla_model3_rwd.yaml",
        "tesla_model3_awd": REPO / "config" / "tesla_model3_awd.yaml",
        "hyundai_ioniq5_rwd": REPO / "config" / "hyundai_ioniq5_rwd.yaml"}
DEGRADED = {"hyundai_ioniq5_rwd"}
"""Cars without a torque signal in their DBC."""
SCENARIOS = ("lane_change", "steady_circle")
SEED = 5


@dataclass
class Run:
    config: TireforceConfig
    profile: Profile
    sim: SimResult
    replay: ReplayResult
    metrics: dict[str, ForceMetrics]


def _replay(config: TireforceConfig, profile: Profile, frames: list[LogFrame],
            name: str) -> ReplayResult:
    return replay_log(config, profile, load_estimates_db(config), Path(f"{name}.log"),
                      frames=iter(frames))


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, str], Run]:
    out: dict[tuple[str, str], Run] = {}
    for car, path in CARS.items():
        config = load_config(path)
        profile = load_replay_profile(config)
        db = load_estimates_db(config)
        for scenario in SCENARIOS:
            sim = simulate(scenario, config, SEED, noise="realistic")
            replay = _replay(config, profile, sim.frames, scenario)
            metrics = run_case(config, sim, NOMINAL_CASE, db, config).metrics
            out[car, scenario] = Run(config, profile, sim, replay, metrics)
    return out


@pytest.mark.parametrize("car", list(CARS))
def test_check_config_of_each_car_is_ok(car: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check-config", str(CARS[car])]) == 0
    assert "ok" in capsys.readouterr().out


@pytest.mark.parametrize("car", list(CARS))
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_simulated_frame_is_taken(runs: dict[tuple[str, str], Run], car: str,
                                        scenario: str) -> None:
    r = runs[car, scenario]
    assert r.replay.error is None and not r.replay.nothing
    assert r.replay.frames == len(r.sim.frames) > 0
    used = {m.layout.message for m in r.profile.inputs.values()}
    assert len(r.replay.by_message) == len(used)
    for message, counts in r.replay.by_message.items():
        rejected = {k: v for k, v in counts.items() if v and k != "used"}
        assert not rejected, (message, rejected)
        assert counts["used"] > 0, message
    assert sum(c["used"] for c in r.replay.by_message.values()) == len(r.sim.frames)


@pytest.mark.parametrize("car", list(CARS))
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_the_layouts_targets_are_met(runs: dict[tuple[str, str], Run], car: str,
                                     scenario: str) -> None:
    r = runs[car, scenario]
    targets = [t for t in TARGETS[r.config.vehicle.drive.layout] if t.scenario == scenario
               and (car not in DEGRADED or t.forces in (AXLE, FZ))]
    assert targets
    missed = [(t.forces, c.nrmse, c.lag_s) for t in targets if not (c := check(t, r.metrics)).met]
    assert not missed, missed
    for column in AXLE:
        assert r.metrics[column].valid_share > 0.9, (column, r.metrics[column].valid_share)


@pytest.mark.parametrize("car", sorted(DEGRADED))
def test_a_car_without_torque_runs_degraded(runs: dict[tuple[str, str], Run], car: str) -> None:
    """No torque in the DBC: FyF, FyR valid, no longitudinal force
    (docs/explanation/drive_layouts.md)."""
    m = runs[car, "lane_change"].metrics
    assert not runs[car, "lane_change"].profile.has_torque
    for column in ("fx_fl", "fx_fr", "fx_rl", "fx_rr", "fx_rear"):
        assert m[column].valid_share == 0.0, column


def test_the_frames_are_the_cars_own(runs: dict[tuple[str, str], Run]) -> None:
    """The Teslas' frames on their two buses as the profile names them, the Ioniq's CAN FD
    frames of 16-32 bytes flagged FD, every ID one of the profile's messages."""
    for car in CARS:
        r = runs[car, "lane_change"]
        db = r.profile.database
        for _t, frame_id, flags, data, channel in r.sim.frames[:500]:
            msg = db.get_message_by_frame_id(frame_id)
            assert len(data) == msg.length
            assert bool(flags & FLAG_FD) == (msg.length > 8)
            bus = r.profile.message_bus.get(msg.name)
            assert channel == (r.profile.buses[bus] if bus else r.profile.log_channel)
    tesla = runs["tesla_model3_awd", "lane_change"]
    assert {f[4] for f in tesla.sim.frames} == {"can0", "can1"}
    assert {len(f[3]) for f in runs["hyundai_ioniq5_rwd", "lane_change"].sim.frames} == {
        16, 24, 32}


@pytest.mark.parametrize("car", list(CARS))
def test_a_frame_with_a_broken_checksum_is_rejected(runs: dict[tuple[str, str], Run],
                                                    car: str) -> None:
    """One frame of each checked message with its checksum's last byte flipped: that frame
    is rejected as bad_checksum (its counter then jumps by two: counted, the frame used),
    nothing else."""
    r = runs[car, "lane_change"]
    checked = {name: c for name, c in r.profile.checks.items() if c.checksum_spec is not None}
    assert checked
    ids = {r.profile.database.get_message_by_name(n).frame_id: c for n, c in checked.items()}
    seen: dict[int, int] = {}
    frames: list[LogFrame] = []
    for t, frame_id, flags, data, channel in r.sim.frames:
        payload = data
        if frame_id in ids:
            seen[frame_id] = seen.get(frame_id, 0) + 1
            if seen[frame_id] == 200:
                broken = bytearray(data)
                broken[ids[frame_id].checksum_positions[-1]] ^= 0x01
                payload = bytes(broken)
        frames.append((t, frame_id, flags, payload, channel))
    result = _replay(r.config, r.profile, frames, "broken")
    for message, counts in result.by_message.items():
        name = message.split(" ")[0]
        rejected = {k: v for k, v in counts.items() if v and k != "used"}
        expected = {"bad_checksum": 1} if name in checked else {}
        if name in checked and checked[name].counter is not None:
            expected["counter_jumps"] = 1
        assert rejected == expected, (message, counts)


def _tesla(frame_id: int, data: bytes, checksum_byte: int) -> int:
    """Tesla's checksum as opendbc describes it (opendbc/car/tesla/teslacan.py)."""
    return ((frame_id & 0xFF) + ((frame_id >> 8) & 0xFF)
            + sum(b for i, b in enumerate(data) if i != checksum_byte)) & 0xFF


def _hyundai_canfd(frame_id: int, data: bytes) -> int:
    """Hyundai's CAN FD checksum as opendbc describes it (opendbc/car/hyundai/
    hyundaicanfd.py): CRC-16/XMODEM over bytes 2.., then the ID's low and high byte, XOR a
    constant of the length."""
    crc = 0
    for b in [*data[2:], frame_id & 0xFF, (frame_id >> 8) & 0xFF]:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc ^ {8: 0x5F29, 16: 0x041D, 24: 0x819D, 32: 0x9F5B}[len(data)]


@pytest.mark.parametrize("car", list(CARS))
def test_the_profiles_checksums_are_the_makers(runs: dict[tuple[str, str], Run],
                                               car: str) -> None:
    """Random payloads and the simulated frames: the profile's checksum spec computes what
    the maker's algorithm does, at the bytes the DBC's signal occupies."""
    r = runs[car, "lane_change"]
    rng = np.random.default_rng(14)
    for name, c in r.profile.checks.items():
        if c.checksum_spec is None:
            continue
        msg = r.profile.database.get_message_by_name(name)
        for _ in range(50):
            data = rng.integers(0, 256, msg.length, dtype=np.uint8).tobytes()
            got = c.checksum_spec.compute(msg.frame_id, data, c.checksum_positions)
            if car.startswith("tesla"):
                assert c.checksum is not None
                assert c.checksum_positions == (msg.get_signal_by_name(
                    c.checksum.name).start // 8,)
                assert got == _tesla(msg.frame_id, data, c.checksum_positions[0])
            else:
                assert c.checksum_positions == (1, 0)  # little-endian in bytes 0-1
                assert got == _hyundai_canfd(msg.frame_id, data)
        sent = [f[3] for f in r.sim.frames if f[1] == msg.frame_id][:50]
        for data in sent:
            stored = int.from_bytes(bytes(data[p] for p in c.checksum_positions), "big")
            expected = (_tesla(msg.frame_id, data, c.checksum_positions[0])
                        if car.startswith("tesla") else _hyundai_canfd(msg.frame_id, data))
            assert stored == expected


def test_simulate_writes_the_cars_log(tmp_path: Path) -> None:
    """`tireforce simulate` on the CAN FD car: the candump log (FD frames) replays with
    every frame taken."""
    out = tmp_path / "sim"
    assert main(["simulate", "lane_change", "--config", str(CARS["hyundai_ioniq5_rwd"]),
                 "--out", str(out), "--seed", "1"]) == 0
    log = out / "lane_change.log"
    assert "##" in log.read_text()[:2000]  # candump's CAN FD separator
    config = load_config(CARS["hyundai_ioniq5_rwd"])
    result = replay_log(config, load_replay_profile(config), load_estimates_db(config), log)
    assert result.error is None and result.steps > 900
    for message, counts in result.by_message.items():
        assert {k: v for k, v in counts.items() if v and k != "used"} == {}, message
