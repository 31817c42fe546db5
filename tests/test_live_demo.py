"""The demo over python-can's virtual bus, end to end in one process, and the bus module.

No timing assertions: the player runs as fast as possible (speedup inf) or fast enough, and
every check is on counts and values, which do not depend on how the threads are scheduled.
"""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import can
import can.interfaces.virtual
import numpy as np
import pytest

from conftest import CONFIG
from tireforce import live_demo
from tireforce.bus import (
    EXTENDED_ID_MASK,
    STANDARD_ID_MASK,
    BusError,
    frame_to_message,
    message_to_frame,
    open_bus,
    receive_filters,
    recv_frames,
)
from tireforce.bus_player import FramePlayer
from tireforce.can.input_frames import InputDecoder
from tireforce.can.profile import Profile, load_profile
from tireforce.cli import main
from tireforce.config import ConfigError, TireforceConfig
from tireforce.live_demo import StepRecorder, format_row, stream_sim, summary_lines
from tireforce.logs.frames import FLAG_BRS, FLAG_ERROR, FLAG_EXTENDED, FLAG_FD, FLAG_REMOTE
from tireforce.replay import load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import SimResult, simulate

SCENARIO = "lane_change"  # short: 10 s, about 6,000 frames


@pytest.fixture(scope="module")
def setup(config: TireforceConfig) -> tuple[TireforceConfig, Profile, Any, SimResult]:
    return (config, load_replay_profile(config), load_estimates_db(config),
            simulate(SCENARIO, config))


def test_every_sent_frame_is_received_with_its_timestamp(
        setup: tuple[TireforceConfig, Profile, Any, SimResult]) -> None:
    config, profile, db, sim = setup
    steps: list[float] = []
    result = stream_sim(config, profile, db, sim, speedup=float("inf"),
                        on_step=lambda out: steps.append(out.t_s))
    decoder = InputDecoder(profile, config.vehicle)
    for_profile = sum(1 for f in sim.frames if f[1] in decoder.frame_ids)
    assert for_profile < len(sim.frames)  # the car sends more than the profile decodes
    assert result.frames_sent == len(sim.frames)
    assert result.frames_for_profile == for_profile
    assert result.frames_received == for_profile
    assert result.frames_lost == 0
    assert sum(n for counts in result.replay.by_message.values() for n in counts.values()) \
        == for_profile  # and the decoder saw each of them once, no other
    # Stepped on the sim's timestamps (kept by the virtual bus), not on the wall clock.
    assert sim.frames[0][0] <= steps[0] < sim.frames[0][0] + config.tuning.sample_time_s
    assert steps[-1] <= sim.frames[-1][0] < steps[-1] + config.tuning.sample_time_s
    assert result.replay.clock.out_of_order == 0 and result.replay.clock.time_jumps == 0
    assert result.channel not in can.interfaces.virtual.channels  # both buses shut down


def test_live_estimates_equal_a_replay_of_the_same_frames(
        setup: tuple[TireforceConfig, Profile, Any, SimResult]) -> None:
    config, profile, db, sim = setup
    # The bus filters the frames of other IDs out, a replay of the list feeds them (they are
    # only counted): the same steps as long as the first frame is one of the profile's, which
    # starts the clock (a log replay filters like the bus: iter_log(keep=...)).
    assert sim.frames[0][1] in InputDecoder(profile, config.vehicle).frame_ids
    live = StepRecorder()
    result = stream_sim(config, profile, db, sim, speedup=200.0, on_step=live.on_step)
    replayed = StepRecorder()
    replay = replay_log(config, profile, db, Path("sim"), frames=iter(sim.frames),
                        on_step=replayed.on_step)
    assert replay.steps == result.replay.steps == len(live.t_s) > 900
    assert live.t_s == replayed.t_s
    assert live.mode == replayed.mode
    assert live.valid == replayed.valid
    assert live.input_health == replayed.input_health
    for column, values in live.forces.items():
        assert values == replayed.forces[column], column  # exactly, float for float
    # The result's arrays are the same steps, and the estimator got where it should.
    assert np.array_equal(result.t_s, np.asarray(replayed.t_s))
    assert set(result.metrics) == set(live.forces)
    assert np.isfinite(result.metrics["fz_fl"].rmse_n)


def test_rows_and_summary(setup: tuple[TireforceConfig, Profile, Any, SimResult]) -> None:
    config, profile, db, sim = setup
    seen: list[str] = []
    result = stream_sim(config, profile, db, sim, speedup=float("inf"), row_interval_s=2.0,
                        on_row=lambda row: seen.append(format_row(row)))
    # Rows at the first step, the first steps at or after 2, 4, 6, 8 s, and the last step.
    first, last = result.t_s[0], result.t_s[-1]
    assert [r.t_s for r in result.rows] == [
        first, *(result.t_s[result.t_s >= k - 1e-9][0] for k in range(2, int(last) + 1, 2)),
        last]
    assert seen == [format_row(r) for r in result.rows]  # each handed on as it came
    assert any("combined" in line for line in seen)
    assert all(line.count("/") == 5 for line in seen)
    text = "\n".join(summary_lines(result))
    assert f"{len(sim.frames)} sent" in text
    assert f"{result.frames_for_profile} received" in text
    assert "0 lost" in text and "FyF" in text and "Fz4" in text


def test_keyboard_interrupt_stops_the_player_and_shuts_the_buses(
        setup: tuple[TireforceConfig, Profile, Any, SimResult]) -> None:
    config, profile, db, sim = setup
    channels = set(can.interfaces.virtual.channels)
    before = threading.active_count()

    def interrupt(_row: object) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        stream_sim(config, profile, db, sim, speedup=5.0, row_interval_s=0.5,
                   on_row=interrupt)
    assert set(can.interfaces.virtual.channels) == channels
    assert threading.active_count() == before


def test_cli_demo_prints_table_summary_and_plot(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    plot = tmp_path / "out" / "forces.png"
    assert main(["demo", "--config", str(CONFIG), "--scenario", SCENARIO, "--speedup", "inf",
                 "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert "virtual bus" in out
    header = next(line for line in out.splitlines() if line.lstrip().startswith("t [s]"))
    for symbol in ("Fx1", "Fx2", "FyF", "FyR", "Fz1"):
        assert symbol in header
    rows = [line for line in out.splitlines() if line.count("/") == 5]
    assert len(rows) >= 20  # every 0.5 s of a 10 s drive
    assert "accuracy over the steps where each output is valid:" in out
    assert " 0 lost" in out
    assert f"plot: {plot}" in out
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_demo_rejects_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--config", str(CONFIG), "--speedup", "0"]) == 2
    assert "--speedup" in capsys.readouterr().err
    assert main(["demo", "--config", str(CONFIG), "--synthetic", "demo", "--seed", "1"]) == 2
    assert "--seed: not with --synthetic" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["demo", "--config", str(CONFIG), "--synthetic", "demo", "--scenario", "demo"])


def test_open_bus_unknown_interface_is_one_line() -> None:
    with pytest.raises(BusError) as exc:
        open_bus("no_such_interface", "can0")
    assert isinstance(exc.value, ConfigError)  # the CLI's exit code 2
    text = str(exc.value)
    assert "\n" not in text
    assert "'no_such_interface'" in text and "virtual" in text


def test_open_bus_unopenable_channel_is_one_line() -> None:
    # socketcan needs AF_CAN and the device: neither is there (a container) or the device
    # is not; either way the bus cannot be opened. A missing driver is the same error.
    with pytest.raises(BusError) as exc:
        open_bus("socketcan", "tireforce_no_such_can9", where="--channel")
    text = str(exc.value)
    assert "\n" not in text
    assert text.startswith("--channel: socketcan channel: 'tireforce_no_such_can9': "
                           "cannot be opened: ")


def test_open_bus_passes_only_explicit_arguments(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, Any] = {}

    def fake_bus(**kwargs: Any) -> can.BusABC:
        seen.update(kwargs)
        return can.interfaces.virtual.VirtualBus("tireforce-test-explicit")

    monkeypatch.setenv("CAN_INTERFACE", "socketcan")  # must not be looked at
    monkeypatch.setattr(can, "Bus", fake_bus)
    with open_bus("virtual", "x", bitrate=500_000, rx_queue_size=10):
        pass
    assert seen == {"channel": "x", "interface": "virtual", "ignore_config": True,
                    "receive_own_messages": False, "can_filters": None, "bitrate": 500_000,
                    "rx_queue_size": 10}


def test_receive_filters_pass_exactly_the_profiles_ids(
        setup: tuple[TireforceConfig, Profile, Any, SimResult]) -> None:
    config, profile, _, _ = setup
    decoder = InputDecoder(profile, config.vehicle)
    filters = receive_filters(decoder)
    assert {f["can_id"] for f in filters} == set(decoder.frame_ids)
    assert all(f["can_mask"] == STANDARD_ID_MASK and f["extended"] is False for f in filters)
    used = sorted(decoder.frame_ids)
    with open_bus("virtual", "tireforce-test-filters", filters=filters) as rx, \
            open_bus("virtual", "tireforce-test-filters") as tx:
        unused = next(i for i in range(used[0] + 1, 0x800) if i not in decoder.frame_ids)
        for arbitration_id, extended in ((used[0], False), (unused, False), (used[0], True),
                                         (0x7FF, False), (used[-1], False)):
            tx.send(can.Message(arbitration_id=arbitration_id, is_extended_id=extended,
                                data=b"\x00" * 8))
        got = [(m.arbitration_id, m.is_extended_id) for m in iter(lambda: rx.recv(0.2), None)]
    assert got == [(used[0], False), (used[-1], False)]


def test_receive_filters_tell_extended_from_standard_ids(tmp_path: Path,
                                                       config: TireforceConfig) -> None:
    # A standard and an extended message with the same bare ID 0x100, and an FD message.
    (tmp_path / "x.dbc").write_text(
        'VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: A\n\n'
        'BO_ 256 STD: 8 A\n SG_ YAW : 0|16@1- (0.01,0) [-300|300] "deg/s" A\n\n'
        'BO_ 2147483904 EXT: 8 A\n SG_ AX : 0|16@1- (0.001,0) [-30|30] "m/s^2" A\n\n'
        'BO_ 2566844672 EXT2: 8 A\n SG_ AY : 0|16@1- (0.001,0) [-30|30] "m/s^2" A\n\n')
    (tmp_path / "p.yaml").write_text(
        "dbc: x.dbc\ndbc_strict: true\ninputs:\n"
        "  yaw_rate_radps: {signal: STD.YAW, unit: deg/s, sign: 1, timeout_s: 0.1}\n"
        "  ax_mps2: {signal: EXT.AX, unit: m/s^2, sign: 1, timeout_s: 0.1}\n"
        "  ay_mps2: {signal: EXT2.AY, unit: m/s^2, sign: 1, timeout_s: 0.1}\n")
    decoder = InputDecoder(load_profile(tmp_path / "p.yaml", config.vehicle), config.vehicle)
    filters = receive_filters(decoder)
    assert filters == [
        {"can_id": 0x100, "can_mask": STANDARD_ID_MASK, "extended": False},
        {"can_id": 0x100, "can_mask": EXTENDED_ID_MASK, "extended": True},
        {"can_id": 0x18FEF100, "can_mask": EXTENDED_ID_MASK, "extended": True},
    ]
    sent = [(0x100, False), (0x100, True), (0x101, True), (0x18FEF100, True),
            (0x100 | 1 << 28, True), (0x101, False)]
    with open_bus("virtual", "tireforce-test-ext", filters=filters) as rx, \
            open_bus("virtual", "tireforce-test-ext") as tx:
        for arbitration_id, extended in sent:
            tx.send(can.Message(arbitration_id=arbitration_id, is_extended_id=extended,
                                data=b"\x00" * 8))
        got = [(m.arbitration_id, m.is_extended_id) for m in iter(lambda: rx.recv(0.2), None)]
    assert got == [(0x100, False), (0x100, True), (0x18FEF100, True)]


@pytest.mark.parametrize("frame", [
    (-0.002, 0x130, 0, b"\x01\x02", "can0"),
    (12.5, 0x18FEF100, FLAG_EXTENDED, bytes(range(8)), ""),
    (1.0, 0x7FF, FLAG_REMOTE, b"", "vcan0"),
    (2.0, 0x123, FLAG_FD | FLAG_BRS, bytes(range(64)), "can1"),
    (3.0, 0x4, FLAG_ERROR, b"\x00" * 8, "can0"),
])
def test_frame_message_round_trip(frame: tuple[float, int, int, bytes, str]) -> None:
    assert message_to_frame(frame_to_message(frame)) == frame


def test_virtual_bus_replaces_timestamps_unless_preserved() -> None:
    """What the demo relies on: python-can's virtual bus stamps a sent message with
    time.time() unless the *sending* bus has preserve_timestamps=True."""
    with open_bus("virtual", "tireforce-test-ts") as rx, \
            open_bus("virtual", "tireforce-test-ts") as plain, \
            open_bus("virtual", "tireforce-test-ts", preserve_timestamps=True) as keeping:
        plain.send(can.Message(timestamp=1.25, arbitration_id=1, is_extended_id=False))
        keeping.send(can.Message(timestamp=1.25, arbitration_id=2, is_extended_id=False))
        first, second = rx.recv(1.0), rx.recv(1.0)
    assert first is not None and first.timestamp != 1.25
    assert second is not None and second.timestamp == 1.25


def test_recv_frames_reads_until_told_to_stop() -> None:
    frames = [(0.01 * i, 0x130, 0, bytes([i % 256]), "") for i in range(500)]
    got: list[tuple[float, int, int, bytes, str]] = []
    with open_bus("virtual", "tireforce-test-recv") as rx, \
            open_bus("virtual", "tireforce-test-recv", preserve_timestamps=True) as tx:
        player = FramePlayer(tx, frames, float("inf"))
        player.start()
        for frame in recv_frames(rx, 0.01, lambda: len(got) == 500):
            got.append(frame)
        player.join()
        assert list(recv_frames(rx, 10.0, lambda: True)) == []  # asked before the first read
    assert player.sent == 500 and player.finished.is_set()
    assert [(t, i, f, d) for t, i, f, d, _ in got] == [(t, i, f, d) for t, i, f, d, _ in frames]
    assert {c for *_, c in got} == {"tireforce-test-recv"}  # the bus's own channel name


def test_a_recv_timeout_is_no_proof_of_an_empty_queue() -> None:
    """Why the demo stops by counting: with software filters, python-can's recv gives up
    when non-passing frames use up the timeout, though a passing frame waits behind them."""
    with open_bus("virtual", "tireforce-test-none", filters=[
            {"can_id": 0x130, "can_mask": STANDARD_ID_MASK, "extended": False}]) as rx, \
            open_bus("virtual", "tireforce-test-none") as tx:
        tx.send(can.Message(arbitration_id=0x170, is_extended_id=False))
        tx.send(can.Message(arbitration_id=0x130, is_extended_id=False))
        assert rx.recv(0) is None
        msg = rx.recv(0)
    assert msg is not None and msg.arbitration_id == 0x130


def test_ctrl_c_stops_the_cli_demo_cleanly() -> None:
    """SIGINT once the table is streaming: exit 130 with one line, no traceback, no hang."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "tireforce.cli", "demo", "--config", str(CONFIG),
         "--scenario", SCENARIO, "--speedup", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.count("/") == 5:  # the first row: the player is sending
                break
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130
    assert err.strip().splitlines()[-1] == "tireforce demo: interrupted"
    assert "Traceback" not in err


def test_lost_frames_are_counted_and_the_reader_still_stops(
        setup: tuple[TireforceConfig, Profile, Any, SimResult],
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The virtual bus loses nothing; a player that drops every 50th frame (and counts it
    as sent) stands in for a bus that does."""
    config, profile, db, sim = setup

    class LossyPlayer(FramePlayer):
        def _play(self) -> None:
            for i, frame in enumerate(self.frames):
                if i % 50:
                    self.bus.send(frame_to_message(frame))
                self.sent += 1

    monkeypatch.setattr(live_demo, "FramePlayer", LossyPlayer)
    monkeypatch.setattr(live_demo, "QUIET_READS", 3)
    short = dataclasses.replace(sim, frames=sim.frames[:1000])
    result = stream_sim(config, profile, db, short, speedup=float("inf"))
    decoder = InputDecoder(profile, config.vehicle)
    dropped = sum(1 for i, f in enumerate(short.frames) if not i % 50
                  and f[1] in decoder.frame_ids)
    assert dropped > 0
    assert result.frames_sent == 1000
    assert result.frames_lost == dropped
    assert f"{dropped} lost" in "\n".join(summary_lines(result))
