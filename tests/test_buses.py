"""Several buses (issue 14, item 4): a profile's ``buses:`` and each message's ``bus:``,
replay taking each message from its bus's channel, the daemon reading one bus each on one
clock, the loss of one bus flagging its inputs only, and the diagnosis of swapped channels."""

from __future__ import annotations

import threading
import time
import uuid
from pathlib import Path
from typing import Any

import pytest
import yaml

from conftest import REPO
from test_daemon import Recorder, _csv_rows, _play, _wait, running
from tireforce.cli import main as cli_main
from tireforce.config import ConfigError, TireforceConfig, load_config
from tireforce.daemon.notify import Notifier
from tireforce.daemon.options import RunOptions, resolve_buses
from tireforce.daemon.service import Daemon
from tireforce.estimator.outputs import HEALTH_BUS_FAULT, VALID_FX_FRONT, VALID_FZ
from tireforce.logs.frames import LogFrame
from tireforce.logs.readers import iter_log
from tireforce.logs.writer import CandumpWriter
from tireforce.params import BusParams
from tireforce.replay import load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import SimResult, simulate

TWO = REPO / "config" / "tireforce_two_buses.yaml"
ONE = REPO / "config" / "tireforce.yaml"
PROFILE = REPO / "config" / "profiles" / "reference_two_buses.yaml"


@pytest.fixture(scope="module")
def two() -> TireforceConfig:
    return load_config(TWO)


@pytest.fixture(scope="module")
def sim(two: TireforceConfig) -> SimResult:
    return simulate("lane_change", two)


def _on_buses(frames: list[LogFrame], two: TireforceConfig,
              channels: dict[str, str]) -> list[LogFrame]:
    """Each frame on the channel of its message's bus (``channels``: bus -> channel)."""
    profile = load_replay_profile(two)
    bus_of_id = {int(profile.database.get_message_by_name(m).frame_id): b
                 for m, b in profile.message_bus.items()}
    return [(t, i, f, d, channels[bus_of_id[i]]) for t, i, f, d, _ in frames if i in bus_of_id]


def _write(path: Path, frames: list[LogFrame]) -> Path:
    writer = CandumpWriter(path, "can0")
    writer.write_frames(frames)
    writer.close()
    return path


def test_the_two_bus_profile_names_each_messages_bus(two: TireforceConfig) -> None:
    profile = load_replay_profile(two)
    assert profile.buses == {"chassis": "can0", "vehicle": "can1"}
    assert profile.bus_messages("vehicle") == ["DRIVE_TORQUE", "GNSS_SPEED"]
    assert profile.bus_messages("chassis") == ["BRAKE", "IMU_DATA", "STEERING", "WHEEL_SPEEDS"]
    one = load_replay_profile(load_config(ONE))  # today's single-bus profiles: unchanged
    assert one.buses == {} and one.message_bus == {}


def _profile_error(tmp_path: Path, two: TireforceConfig, change: Any) -> str:
    data = yaml.safe_load(PROFILE.read_text())
    data["dbc"] = str(REPO / "dbc" / "tireforce_inputs.dbc")
    change(data)
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(data))
    from tireforce.can.profile import load_profile

    with pytest.raises(ConfigError) as info:
        load_profile(path, two.vehicle)
    return str(info.value)


@pytest.mark.parametrize(("change", "text"), [
    (lambda d: d["messages"]["GNSS_SPEED"].update(bus="vehicel"),
     "messages.GNSS_SPEED.bus: 'vehicel': must be one of the profile's buses: chassis, "
     "vehicle (did you mean 'vehicle'?)"),
    (lambda d: d["messages"].pop("WHEEL_SPEEDS"),
     "messages.WHEEL_SPEEDS.bus: missing: the profile has buses: (chassis, vehicle): say "
     "which bus WHEEL_SPEEDS comes on"),
    (lambda d: d.update(log_channel="can0"), "give either buses:"),
    (lambda d: d.update(buses={"chassis": "can0", "vehicle": 0}),
     "buses.vehicle: 0: the same channel as bus chassis"),
    (lambda d: d.pop("buses"), "messages.IMU_DATA.bus: 'chassis': the profile has no buses:"),
])
def test_bad_buses_are_one_line_each(tmp_path: Path, two: TireforceConfig, change: Any,
                                     text: str) -> None:
    assert text in _profile_error(tmp_path, two, change)


def test_a_two_channel_log_replays_as_the_single_bus_log_of_the_same_frames(
        tmp_path: Path, two: TireforceConfig, sim: SimResult,
        capsys: pytest.CaptureFixture[str]) -> None:
    frames = _on_buses(sim.frames, two, {"chassis": "can0", "vehicle": "can1"})
    split = _write(tmp_path / "two.log", frames)
    merged = _write(tmp_path / "one.log", [(*f[:4], "can0") for f in frames])
    assert {f[4] for f in iter_log(split, lambda bad: pytest.fail(str(bad)))} == {"can0",
                                                                                  "can1"}
    assert cli_main(["replay", str(split), "--config", str(TWO), "--csv",
                     str(tmp_path / "two.csv")]) == 0
    assert cli_main(["replay", str(merged), "--config", str(ONE), "--csv",
                     str(tmp_path / "one.csv")]) == 0
    two_rows = (tmp_path / "two.csv").read_text()
    assert two_rows == (tmp_path / "one.csv").read_text()
    assert len(two_rows.splitlines()) > 100
    # A bus on another channel in this log: --channel BUS=CHANNEL.
    moved = _write(tmp_path / "moved.log",
                   _on_buses(sim.frames, two, {"chassis": "can0", "vehicle": "can7"}))
    assert cli_main(["replay", str(moved), "--config", str(TWO), "--channel", "vehicle=can7",
                     "--csv", str(tmp_path / "moved.csv")]) == 0
    assert (tmp_path / "moved.csv").read_text() == two_rows
    capsys.readouterr()
    assert cli_main(["replay", str(moved), "--config", str(TWO), "--channel", "can7"]) == 2
    assert "give BUS=CHANNEL for each bus" in capsys.readouterr().err


def test_the_same_id_on_the_other_channel_is_another_message(
        tmp_path: Path, two: TireforceConfig, sim: SimResult) -> None:
    """Frames of a chassis message's ID on the vehicle bus's channel are not that message."""
    frames = _on_buses(sim.frames, two, {"chassis": "can0", "vehicle": "can1"})
    imu = int(load_replay_profile(two).database.get_message_by_name("IMU_DATA").frame_id)
    junk = [(f[0] + 1e-4, f[1], f[2], bytes(len(f[3])), "can1") for f in frames if f[1] == imu]
    config, profile = two, load_replay_profile(two)
    db = load_estimates_db(config)
    clean = replay_log(config, profile, db, tmp_path / "x", frames=iter(frames))
    mixed = sorted(frames + junk, key=lambda f: f[0])
    dirty = replay_log(config, profile, db, tmp_path / "x", frames=iter(mixed))
    assert dirty.valid_steps == clean.valid_steps and dirty.steps == clean.steps
    assert dirty.by_message["(other channel)"]["other_channel"] == len(junk)


def test_a_log_with_the_buses_swapped_gives_nothing_valid_and_says_why(
        tmp_path: Path, two: TireforceConfig, sim: SimResult,
        capsys: pytest.CaptureFixture[str]) -> None:
    swapped = _write(tmp_path / "swapped.log",
                     _on_buses(sim.frames, two, {"chassis": "can1", "vehicle": "can0"}))
    assert cli_main(["replay", str(swapped), "--config", str(TWO), "--csv",
                     str(tmp_path / "s.csv")]) == 3
    err = capsys.readouterr().err
    assert "no frame of the profile's messages on its bus's channel" in err
    assert "buses: {chassis: can0, vehicle: can1}" in err
    assert "IMU_DATA (bus chassis, channel 'can0') came on channel 'can1'" in err
    assert "--channel chassis=can1 --channel vehicle=can0" in err
    assert "set buses: {chassis: can1, vehicle: can0}" in err
    rows = _csv_rows(tmp_path / "s.csv")
    assert rows and all(int(r.split(",")[13]) == 0 for r in rows)  # valid: nothing


def test_buses_of_the_command_line_and_the_file(tmp_path: Path, two: TireforceConfig) -> None:
    profile = load_replay_profile(two)
    buses, send = resolve_buses(two, profile, ["chassis=virtual:a", "vehicle=virtual:b"],
                                "vehicle", False)
    assert buses == (("chassis", BusParams("virtual", "a")), ("vehicle", BusParams("virtual", "b")))
    assert send == "vehicle"
    for given, send_bus, one, text in [
            (["chassis=virtual:a"], "chassis", False, "bus vehicle: missing: give --bus "
             "vehicle=INTERFACE:CHANNEL"),
            (["chassis=virtual:a", "vehicle=virtual:b"], None, False,
             "--estimates-bus: missing"),
            (["chassis=virtual"], "chassis", False, "must be NAME=INTERFACE:CHANNEL"),
            (["chassis=virtual:a", "vehicle=virtual:a"], "chassis", False, "the same bus as "
             "chassis"),
            (["chassis=virtual:a", "vehicle=virtual:b", "body=virtual:c"], "chassis", False,
             "not a bus of the profile"),
            (["chassis=virtual:a", "vehicle=virtual:b"], "chassis", True, "give --bus "
             "NAME=INTERFACE:CHANNEL for each")]:
        with pytest.raises(ConfigError) as info:
            resolve_buses(two, profile, given, send_bus, one)
        assert text in str(info.value)
    top = tmp_path / "t.yaml"
    data = yaml.safe_load(TWO.read_text())
    for key in ("vehicle", "tuning", "profile", "estimates_dbc"):
        data[key] = str((TWO.parent / data[key]).resolve())
    data["bus"] = {"buses": {"chassis": {"interface": "virtual", "channel": "a"},
                             "vehicle": {"interface": "virtual", "channel": "b",
                                         "bitrate": 500000}},
                   "estimates": "chassis"}
    top.write_text(yaml.safe_dump(data))
    config = load_config(top)
    buses, send = resolve_buses(config, profile, ["chassis=virtual:c"], None, False)
    assert buses == (("chassis", BusParams("virtual", "c")),
                     ("vehicle", BusParams("virtual", "b", 500000))) and send == "chassis"
    one = load_replay_profile(load_config(ONE))
    with pytest.raises(ConfigError, match="has one bus"):
        resolve_buses(config, one, [], None, False)


def _two_bus_daemon(two: TireforceConfig, tmp_path: Path, recorder: Recorder,
                    channels: dict[str, str]) -> Daemon:
    profile = load_replay_profile(two)
    buses = tuple((name, BusParams("virtual", channels[name])) for name in ("chassis", "vehicle"))
    opts = RunOptions(bus=buses[0][1], buses=buses, estimates_bus="chassis",
                      csv_path=tmp_path / "d.csv", in_log_path=tmp_path / "in.log",
                      stats_interval_s=0.5)
    return Daemon(two, profile, load_estimates_db(two), opts, Notifier(None),
                  on_frame=recorder.on_frame, on_step=recorder.on_step)


def _play_buses(frames: list[LogFrame], channels: dict[str, str]) -> None:
    """The chassis frames (can0) and the vehicle frames (can1) on their virtual buses."""
    players = [threading.Thread(target=_play, args=(
        channels[bus], [f for f in frames if f[4] == log_channel]))
        for bus, log_channel in (("chassis", "can0"), ("vehicle", "can1"))]
    for p in players:
        p.start()
    for p in players:
        p.join()


def test_the_daemon_reads_two_buses_on_one_clock_equal_to_the_replay(
        tmp_path: Path, two: TireforceConfig, sim: SimResult) -> None:
    channels = {b: f"tireforce-test-{uuid.uuid4().hex[:12]}" for b in ("chassis", "vehicle")}
    recorder = Recorder()
    daemon = _two_bus_daemon(two, tmp_path, recorder, channels)
    frames = _on_buses([f for f in sim.frames if f[0] < 2.0], two,
                       {"chassis": "can0", "vehicle": "can1"})
    with running(daemon):
        _play_buses(frames, channels)
        time.sleep(0.05)
    c = daemon.counters
    assert c.frames_fed == len(frames) == len(recorder.frames) and c.fault_steps == 0
    assert len(daemon.readers) == 2
    assert {f[4] for _, f in recorder.frames} == {"can0", "can1"}
    # --in-log records each frame's channel; replayed at the run's steps, the run again.
    in_log = list(iter_log(tmp_path / "in.log", lambda bad: pytest.fail(str(bad))))
    assert [f[4] for f in in_log] == [f[4] for _, f in recorder.frames]
    assert cli_main(["replay", str(tmp_path / "in.log"), "--config", str(TWO), "--steps-from",
                     str(tmp_path / "d.csv"), "--csv", str(tmp_path / "r.csv")]) == 0
    assert (tmp_path / "r.csv").read_text() == (tmp_path / "d.csv").read_text()
    assert c.invalid_steps < c.steps


def test_losing_one_bus_flags_only_its_inputs(tmp_path: Path, two: TireforceConfig,
                                              sim: SimResult) -> None:
    channels = {b: f"tireforce-test-{uuid.uuid4().hex[:12]}" for b in ("chassis", "vehicle")}
    recorder = Recorder()
    daemon = _two_bus_daemon(two, tmp_path, recorder, channels)
    vehicle = daemon.readers[1]
    vehicle.backoff_min_s = 0.2
    frames = _on_buses([f for f in sim.frames if f[0] < 3.0], two,
                       {"chassis": "can0", "vehicle": "can1"})
    with running(daemon):
        player = threading.Thread(target=_play_buses, args=(frames, channels))
        player.start()
        _wait(lambda: vehicle.received > 100)
        bus = vehicle.bus
        assert bus is not None
        bus.shutdown()  # the vehicle bus goes away; the chassis bus goes on
        _wait(lambda: vehicle.reopened == 1)
        player.join()
    faulted = [s for s in recorder.steps if s[2] & HEALTH_BUS_FAULT]
    assert len(faulted) >= 5 and daemon.readers[0].lost == 0 and vehicle.lost == 1
    assert all(not valid & VALID_FX_FRONT for _, valid, _ in faulted)  # the torque's bus
    assert sum(1 for _, valid, _ in faulted if valid & VALID_FZ) >= len(faulted) - 2
    assert not recorder.steps[-1][2] & HEALTH_BUS_FAULT
