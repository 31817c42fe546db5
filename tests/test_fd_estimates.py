"""The CAN FD variant of the estimates (``dbc/tireforce_estimates_fd.dbc``,
``config/tireforce_fd.yaml``): replay's out-log and the daemon's frames on a bus, decoded by
cantools; the daemon refuses a SocketCAN bus not opened for CAN FD. (The FD frames on a real
vcan0 are in the SocketCAN tier, ``tests/test_socketcan.py``.)"""

from __future__ import annotations

import dataclasses
import time
import uuid
from pathlib import Path

import cantools
import pytest

from conftest import REPO
from test_daemon import running
from tireforce.bus import open_bus
from tireforce.bus_player import FramePlayer
from tireforce.can.input_frames import InputDecoder
from tireforce.can.profile import load_profile
from tireforce.config import ConfigError, load_config
from tireforce.daemon import options as options_module
from tireforce.daemon.notify import Notifier
from tireforce.daemon.options import RunOptions, check_runnable, with_fd
from tireforce.daemon.service import Daemon
from tireforce.logs.frames import FLAG_BRS, FLAG_FD
from tireforce.logs.readers import iter_log
from tireforce.params import BusParams
from tireforce.pipeline import Pipeline
from tireforce.replay import csv_line, load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import simulate, write_log

FD_CONFIG = REPO / "config" / "tireforce_fd.yaml"


def test_replay_writes_one_fd_frame_per_step_that_cantools_decodes(tmp_path: Path) -> None:
    config = load_config(FD_CONFIG)
    log = tmp_path / "drive.log"
    write_log(simulate("lane_change", config), log)
    db = load_estimates_db(config)
    result = replay_log(config, load_replay_profile(config), db, log, tmp_path / "out.csv",
                        tmp_path / "out.log")
    frames = list(iter_log(tmp_path / "out.log", lambda bad: pytest.fail(str(bad))))
    assert len(frames) == result.steps > 500
    assert all(f[1] == 0x610 and len(f[3]) == 64 and f[2] & FLAG_FD and f[2] & FLAG_BRS
               for f in frames)
    rows = (tmp_path / "out.csv").read_text().splitlines()[1:]
    message = db.get_message_by_frame_id(0x610)
    for frame, row in zip(frames, rows, strict=True):
        decoded = message.decode(frame[3], decode_choices=False)
        fields = row.split(",")
        assert abs(decoded["FZ_FL"] - float(fields[6])) <= 0.5 + 1e-9
        assert (decoded["MODE"], decoded["VALID"], decoded["INPUT_HEALTH"]) == (
            int(fields[12]), int(fields[13]), int(fields[14]))


def test_the_daemon_sends_the_fd_frame_on_a_bus(tmp_path: Path) -> None:
    config = load_config(FD_CONFIG)
    profile, db = load_replay_profile(config), load_estimates_db(config)
    channel = f"tireforce-fd-{uuid.uuid4().hex[:12]}"
    options = RunOptions(bus=BusParams("virtual", channel), csv_path=tmp_path / "d.csv",
                         in_log_path=tmp_path / "in.log")
    daemon = Daemon(config, profile, db, options, Notifier(None))
    frames = [f for f in simulate("lane_change", config).frames if f[0] < 1.5]
    with open_bus("virtual", channel, filters=[
            {"can_id": 0x610, "can_mask": 0x7FF, "extended": False}]) as rx:
        with running(daemon), open_bus("virtual", channel) as tx:
            player = FramePlayer(tx, frames, 1.0)
            player.start()
            player.join()
            time.sleep(0.05)
        received = []
        while (msg := rx.recv(0.1)) is not None:
            received.append(msg)
    assert len(received) == daemon.counters.steps == daemon.counters.tx_frames > 100
    assert all(m.is_fd and m.bitrate_switch and len(m.data) == 64 for m in received)
    # The same frames as a fresh pipeline gives at the daemon's steps on its in-log.
    replay = Pipeline(config, profile, db)
    replay.decoder.channel = None
    rows = (tmp_path / "d.csv").read_text().splitlines(keepends=True)[1:]
    fed = iter(iter_log(tmp_path / "in.log", lambda bad: pytest.fail(str(bad))))
    pending = next(fed, None)
    for row, msg in zip(rows, received, strict=True):
        t_s = float(row.split(",", 1)[0])
        while pending is not None and pending[0] <= t_s:
            replay.feed(*pending[:4])
            pending = next(fed, None)
        [(fid, buf)] = replay.step(t_s)
        assert csv_line(replay.outputs) == row
        assert (fid, bytes(buf)) == (msg.arbitration_id, bytes(msg.data))
    decoded = cantools.database.load_file(str(config.estimates_dbc_path)).decode_message(
        0x610, bytes(received[-1].data), decode_choices=False)
    assert decoded["COUNTER"] == (len(received) - 1) % 256


def test_the_daemon_opens_the_bus_for_fd_when_the_estimates_or_inputs_need_it(
        tmp_path: Path) -> None:
    config = load_config(FD_CONFIG)
    profile, db = load_replay_profile(config), load_estimates_db(config)
    assert config.bus is not None and dict(config.bus.options) == {"fd": True}
    check_runnable(config, profile, db, config.bus)  # as shipped: fine
    classic = dataclasses.replace(config.bus, options=())
    assert dict(with_fd(config, profile, db, classic).options) == {"fd": True}
    check_runnable(config, profile, db, with_fd(config, profile, db, classic))
    refused = dataclasses.replace(config.bus, options=(("fd", False),))
    assert with_fd(config, profile, db, refused) == refused  # given: kept, then refused
    with pytest.raises(ConfigError) as err:
        check_runnable(config, profile, db, refused)
    assert str(err.value) == (
        f"{FD_CONFIG}: bus.options.fd (or --bus-option fd): False: the estimates DBC "
        f"{config.estimates_dbc_path} has CAN FD frames (TF_ESTIMATES_FD): the bus must be "
        "opened for CAN FD (remove fd: false: tireforce opens it with fd: true by itself)")
    check_runnable(config, profile, db, BusParams("virtual", "x"))  # any frame goes there
    assert with_fd(config, profile, db, BusParams("virtual", "x")).options == ()
    # Classic estimates, a profile whose input message is 32 bytes with no VFrameFormat
    # (as opendbc's CAN FD DBCs): FD all the same.
    plain = load_config(REPO / "config" / "tireforce.yaml")
    (tmp_path / "fd.dbc").write_text(
        'VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: A\n\n'
        'BO_ 512 IMU32: 32 A\n SG_ YAW : 64|16@1- (0.01,0) [-300|300] "deg/s" A\n')
    (tmp_path / "p.yaml").write_text(
        "dbc: fd.dbc\ninputs:\n  yaw_rate_radps: {signal: IMU32.YAW, unit: deg/s, sign: 1, "
        "timeout_s: 0.1}\n")
    fd_profile = load_profile(tmp_path / "p.yaml", plain.vehicle)
    plain_db = load_estimates_db(plain)
    socketcan = BusParams("socketcan", "vcan0")
    assert dict(with_fd(plain, fd_profile, plain_db, socketcan).options) == {"fd": True}
    assert with_fd(plain, load_replay_profile(plain), plain_db, socketcan) == socketcan
    decoder = InputDecoder(fd_profile, plain.vehicle)
    assert decoder.feed(0.0, 0x200, FLAG_FD, bytes(32)) == "used"  # from the frame itself


def test_fd_on_socketcan_needs_an_fd_mtu(monkeypatch: pytest.MonkeyPatch) -> None:
    config = load_config(FD_CONFIG)
    profile, db = load_replay_profile(config), load_estimates_db(config)
    assert config.bus is not None
    one = dataclasses.replace(config.bus, options=(("fd", 1),))  # truthy, as python-can takes
    mtu = options_module._mtu
    assert mtu("lo") is not None and mtu("no-such-if") is None
    monkeypatch.setattr(options_module, "_mtu", lambda channel: 72)
    check_runnable(config, profile, db, one)
    monkeypatch.setattr(options_module, "_mtu", lambda channel: 16)
    with pytest.raises(ConfigError) as err:
        check_runnable(config, profile, db, config.bus)
    assert str(err.value) == (
        f"tireforce run: --channel: can0: the estimates DBC {config.estimates_dbc_path} has "
        "CAN FD frames (TF_ESTIMATES_FD): the interface's MTU is 16, CAN FD needs 72 (ip "
        "link set can0 mtu 72)")
