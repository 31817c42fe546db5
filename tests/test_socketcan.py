"""The SocketCAN tier (marker ``socketcan``): the daemon on a real ``vcan0``, as the systemd
unit starts it, with can-utils as the bench's peers.

Runs where ``vcan0`` exists: on a machine with vcan directly, on this project's CI inside a
small virtual machine whose kernel has it (``tests/socketcan_tier.py``, ``make socketcan``).
Everything else skips it with the reason. Two daemon runs, one process each (a process
start costs ~25 s under the VM's software emulation, so the checks share them):

* **Run A** (the drive): ``candump -L vcan0`` records the bus; the daemon starts from
  ``systemd/tireforce@.service``'s ExecStart (``--in-log`` added), without capabilities,
  the unit's watchdog period and a notify socket; background frames of other IDs
  (``cangen``) and ``canplayer -I`` playing a simulated lane change at its real rate; a
  SIGTERM while the frames flow.
* **Run B** (the faults, with the CAN FD estimates of ``config/tireforce_fd.yaml``): a
  saturated burst, an error frame (bus-off), the interface down and up, the interface
  deleted and made again, each while ``canplayer`` loops the drive.

The timings under emulation are loose on purpose: Python runs 22-26x slower there.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import re
import shlex
import shutil
import signal
import statistics
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import can
import cantools
import numpy as np
import pytest

from conftest import CONFIG, REPO
from notify_listener import NotifyListener
from tireforce.bus import open_bus
from tireforce.can.checksums import crc8_sae_j1850
from tireforce.can.signals import compile_signal
from tireforce.cli import main as cli_main
from tireforce.config import TireforceConfig, load_config
from tireforce.estimator.outputs import (
    HEALTH_BUS_FAULT,
    VALID_FY_AXLE,
    VALID_FZ,
    EstimatorOutputs,
)
from tireforce.logs.frames import FLAG_BRS, FLAG_ERROR, FLAG_FD, LogFrame
from tireforce.logs.readers import iter_log
from tireforce.pipeline import Pipeline
from tireforce.replay import (
    CSV_COLUMNS,
    load_estimates_db,
    load_replay_profile,
    read_step_times,
    replay_log,
)
from tireforce.sim import simulate, write_log
from tireforce.sim.sensors import CHANNEL as SIM_CHANNEL

pytestmark = pytest.mark.socketcan

VCAN = os.environ.get("TIREFORCE_VCAN", "vcan0")
UNIT = REPO / "systemd" / "tireforce@.service"
FD_CONFIG = REPO / "config" / "tireforce_fd.yaml"
"""Run B's configuration: the estimates as one CAN FD frame (ID :data:`FD_ID`) per step."""
FD_ID = 0x610
ESTIMATE_IDS = tuple(range(0x600, 0x608))
BACKGROUND = (("7A5", False, 10), ("1ABCDE00", True, 20))
"""cangen's background frames: ID, extended, gap [ms] (100 + 50 frames/s: under the VM's
emulation more starves the guest's CPU; the kernel filters' work does not depend on it)."""
PLAY_S = 5.0
"""Run A: seconds of the lane change played before the SIGTERM (the turn is in them)."""
BURST = 2000
"""Run B: frames sent at once (2.9 s of the reference car's inputs; the default receive
buffer of 212 KB keeps about 280)."""
BURST_ID = 0x130
RECEIVE_BUFFER = 2 * 1024 * 1024
"""What the daemon asks for; without capabilities only up to net.core.rmem_max."""
RMEM_OK = int(Path("/proc/sys/net/core/rmem_max").read_text()) >= RECEIVE_BUFFER
"""The units' sysctl drop-in (systemd/60-tireforce-rmem.conf) is in force (the VM applies
it; a bench machine should have it)."""
START_TIMEOUT_S = 180.0
"""The daemon's READY=1 (imports take ~25 s under emulation, longer on a cold cache)."""


def _tool(name: str) -> str:
    path = shutil.which(name)
    assert path is not None, name
    return path


def _problem() -> str | None:
    if not Path("/sys/class/net", VCAN).exists():
        return (f"no {VCAN}: the SocketCAN tier runs in a VM (`make socketcan`, "
                "tests/socketcan_tier.py) or where vcan0 exists")
    for tool in ("candump", "canplayer", "cangen", "ip", "setpriv"):
        if shutil.which(tool) is None:
            return f"{tool} not found (can-utils, iproute2, util-linux)"
    return None


@pytest.fixture(scope="module", autouse=True)
def _need_vcan() -> None:
    problem = _problem()
    if problem is not None:
        pytest.skip(problem)


# -- the unit's command -------------------------------------------------------------------


def unit_command(out: Path, invocation: str, notify: Path,
                 config: Path) -> tuple[list[str], dict[str, str]]:
    """The instance ``tireforce@vcan0``'s ExecStart and environment, moved to this checkout:
    its binary, configuration and directories replaced (each replacement must apply, so a
    change of the unit shows here), WATCHDOG_USEC from WatchdogSec=."""
    text = UNIT.read_text().replace("\\\n", " ")
    exec_start = next(ln.split("=", 1)[1] for ln in text.splitlines()
                      if ln.startswith("ExecStart="))
    watchdog = next(ln.split("=", 1)[1] for ln in text.splitlines()
                    if ln.startswith("WatchdogSec="))
    match = re.fullmatch(r"(\d+)s", watchdog.strip())
    assert match is not None, watchdog
    replacements = {
        "%I": VCAN, "${INVOCATION_ID}": invocation,
        "/opt/tireforce/bin/tireforce": str(Path(sys.executable).parent / "tireforce"),
        f"/etc/tireforce/{VCAN}.yaml": str(config),
        "/var/log/tireforce/": f"{out}/log/", "/var/lib/tireforce/": f"{out}/lib/",
    }
    for old, new in replacements.items():
        assert old in exec_start, (old, exec_start)
        exec_start = exec_start.replace(old, new)
    (out / "log").mkdir()
    (out / "lib").mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("WATCHDOG_PID", "JOURNAL_STREAM")}
    env.update(WATCHDOG_USEC=str(int(match.group(1)) * 1_000_000), INVOCATION_ID=invocation,
               NOTIFY_SOCKET=str(notify), PYTHONDONTWRITEBYTECODE="1")
    return shlex.split(exec_start), env


NO_CAPABILITIES = ["setpriv", "--inh-caps=-all", "--bounding-set=-all", "--no-new-privs"]
"""The unit's CapabilityBoundingSet= (empty) and NoNewPrivileges=yes: SO_RCVBUFFORCE is
refused, the receive buffer is capped by net.core.rmem_max (the sysctl drop-in raises it)."""


class Bench:
    """One daemon run on vcan0 with candump recording the bus."""

    def __init__(self, out: Path, sockets: Path, config: Path = CONFIG) -> None:
        self.out = out
        self.invocation = uuid.uuid4().hex
        self.notify = sockets / "notify"  # a socket: not on the VM's 9p results directory
        self.argv, self.env = unit_command(out, self.invocation, self.notify, config)
        self.argv += ["--in-log", str(out / "in.log")]
        self.procs: list[subprocess.Popen[bytes]] = []
        self.daemon: subprocess.Popen[bytes] | None = None
        self.listener: NotifyListener | None = None
        self.rc: int | None = None

    @property
    def csv(self) -> Path:
        return self.out / "lib" / f"{VCAN}-{self.invocation}.csv"

    @property
    def out_log(self) -> Path:
        return self.out / "log" / f"{VCAN}-{self.invocation}.log"

    def start(self, stack: contextlib.ExitStack) -> None:
        recording = (self.out / "bus.log").open("wb")
        stack.callback(recording.close)
        self.spawn(["candump", "-L", "-r", str(8 << 20), VCAN], stdout=recording)
        self.listener = stack.enter_context(NotifyListener(self.notify))
        err = (self.out / "daemon.err").open("wb")
        stack.callback(err.close)
        self.daemon = subprocess.Popen([*NO_CAPABILITIES, *self.argv], env=self.env,
                                       stdout=err, stderr=subprocess.STDOUT)
        stack.callback(self._kill_daemon)
        self.wait_for(lambda: self.notified("READY=1"), START_TIMEOUT_S, "READY=1")

    def spawn(self, argv: list[str], **kwargs: Any) -> subprocess.Popen[bytes]:
        proc = subprocess.Popen(argv, **kwargs)
        self.procs.append(proc)
        return proc

    def notified(self, text: str) -> bool:
        assert self.listener is not None
        return any(m.split("\n")[0] == text for _, m in self.listener.messages)

    def wait_for(self, condition: Any, timeout_s: float, what: str) -> None:
        end = time.monotonic() + timeout_s
        while not condition():
            assert self.daemon is not None
            if self.daemon.poll() is not None:
                pytest.fail(f"the daemon exited ({self.daemon.returncode}) waiting for {what}:"
                            f"\n{(self.out / 'daemon.err').read_text()}")
            if time.monotonic() > end:
                pytest.fail(f"timed out waiting for {what}:\n"
                            f"{(self.out / 'daemon.err').read_text()}")
            time.sleep(0.05)

    def stop(self) -> None:
        """SIGTERM the daemon (while the peers still run), then the peers."""
        assert self.daemon is not None
        self.daemon.send_signal(signal.SIGTERM)
        self.rc = self.daemon.wait(120)
        candump, peers = self.procs[0], self.procs[1:]
        for group in (peers, [candump]):
            for proc in group:
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)  # candump flushes its output on SIGINT
            for proc in group:
                try:
                    proc.wait(20)
                except subprocess.TimeoutExpired:
                    proc.kill()
            if group is peers:
                self._settle(self.out / "bus.log")

    @staticmethod
    def _settle(path: Path, quiet_s: float = 3.0, timeout_s: float = 120.0) -> None:
        """Wait until candump has read what is queued for it (it drops that at SIGINT; under
        emulation it lags by seconds): its file has not grown for ``quiet_s``."""
        end = time.monotonic() + timeout_s
        size, since = -1, time.monotonic()
        while time.monotonic() < end:
            now_size = path.stat().st_size
            if now_size != size:
                size, since = now_size, time.monotonic()
            elif time.monotonic() - since >= quiet_s:
                return
            time.sleep(0.1)

    def _kill_daemon(self) -> None:
        for proc in (self.daemon, *self.procs):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()

    def err(self) -> str:
        return (self.out / "daemon.err").read_text()

    def totals(self) -> dict[str, int]:
        """The numbers of the daemon's last line ("stopped (...): ...")."""
        line = next(ln for ln in self.err().splitlines() if "stopped (" in ln)
        fields = {}
        for key in ("steps", "skipped", "rx", "fed", "rejected", "queue drops", "tx",
                    "tx dropped", "error frames", "bus-off", "bus lost", "reopened",
                    "write errors", "bus fault"):
            match = re.search(rf"(?:^|[ (,;]){key} (\d+)", line.split(": ", 1)[1])
            assert match is not None, (key, line)
            fields[key] = int(match.group(1))
        return fields

    def rows(self) -> list[list[str]]:
        lines = self.csv.read_text().splitlines()
        assert lines[0] == ",".join(CSV_COLUMNS)
        rows = [ln.split(",") for ln in lines[1:]]
        assert all(len(r) == len(CSV_COLUMNS) for r in rows)
        return rows


def bus_frames(path: Path) -> list[LogFrame]:
    """candump's recording, each frame with its kernel stamp (wall clock)."""
    return list(iter_log(path, lambda bad: pytest.fail(f"{path}: {bad}")))


def replay_channel_map(log_path: Path) -> str:
    """canplayer's ``-I log`` interface assignment: the log's channel onto vcan0."""
    del log_path  # every log played here is the simulator's or in its channel
    return f"{VCAN}={SIM_CHANNEL}"


# -- run A: the drive ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def drive_log(config: TireforceConfig, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The simulated lane change as a candump log (made by the tier's runner on the host,
    where the simulator is 20x faster, else here)."""
    given = os.environ.get("TIREFORCE_SOCKETCAN_LOG")
    if given:
        return Path(given)
    path = tmp_path_factory.mktemp("drive") / "lane_change.log"
    write_log(simulate("lane_change", config), path)
    return path


def bench_dir(name: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run's files: under TIREFORCE_SOCKETCAN_OUT when set (the VM's results directory,
    kept for a look after a failure), else a temporary directory."""
    base = os.environ.get("TIREFORCE_SOCKETCAN_OUT")
    if not base:
        return tmp_path_factory.mktemp(name)
    out = Path(base, name)
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    return out


@pytest.fixture(scope="module")
def run_a(drive_log: Path, tmp_path_factory: pytest.TempPathFactory) -> Bench:
    out = bench_dir("run_a", tmp_path_factory)
    bench = Bench(out, tmp_path_factory.mktemp("run_a_sockets"))
    with contextlib.ExitStack() as stack:
        bench.start(stack)
        for ident, extended, gap_ms in BACKGROUND:
            bench.spawn(["cangen", VCAN, "-I", ident, "-L", "8", "-D", "i", "-g", str(gap_ms),
                         *(["-e"] if extended else [])])
        bench.spawn(["canplayer", "-I", str(drive_log), replay_channel_map(drive_log)])
        time.sleep(PLAY_S)
        bench.stop()
    return bench


def test_the_units_daemon_stops_on_sigterm_with_complete_logs(run_a: Bench) -> None:
    assert run_a.rc == 0, run_a.err()
    err = run_a.err()
    assert "stopped (SIGTERM)" in err and "Traceback" not in err
    rows = run_a.rows()
    times = [round(float(r[0]) * 1e6) for r in rows]
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert all(g > 0 and g % 10_000 == 0 for g in gaps)  # the 100 Hz grid
    totals = run_a.totals()
    # Only a stall skips a deadline, and it is counted (also one before the first step).
    match = re.search(r"from t = ([\d.]+) s", err)
    assert match is not None, err
    before_first = (times[0] - round(float(match.group(1)) * 1e6)) // 10_000
    assert before_first + sum(g // 10_000 - 1 for g in gaps) == totals["skipped"]
    # Under the VM's emulation a step can take longer than 10 ms (74-211 of 500 ran, with
    # the host busy or not): deadlines are skipped (counted above), never bunched.
    assert len(rows) == totals["steps"] >= 20
    assert (times[-1] - times[0]) // 10_000 + 1 == len(rows) + totals["skipped"] - before_first
    out_log = run_a.out_log.read_text().splitlines()
    assert len(out_log) == 8 * len(rows)  # every step's frames, the last step's too
    assert [ln.split(")")[0][1:] for ln in out_log[7::8]] == [r[0] for r in rows]
    # Capabilities none, the buffer as asked: net.core.rmem_max from the sysctl drop-in.
    match = re.search(r"receive buffer of .*?: (\d+) bytes", err)
    assert match is not None, err
    if RMEM_OK:
        assert int(match.group(1)) >= RECEIVE_BUFFER and "raise net.core.rmem_max" not in err
    else:  # said, not hidden
        assert "raise net.core.rmem_max" in err


def test_notify_ready_watchdog_stopping(run_a: Bench) -> None:
    assert run_a.listener is not None
    messages = run_a.listener.messages
    kinds = [m.split("\n")[0] for _, m in messages]
    assert kinds[0] == "READY=1" and kinds.count("READY=1") == 1
    assert kinds[-1] == "STOPPING=1"
    watchdog = [t for t, m in messages if m == "WATCHDOG=1"]
    period_us = int(run_a.env["WATCHDOG_USEC"]) // 2
    assert len(watchdog) >= PLAY_S * 1e6 / period_us - 1
    gaps = [b - a for a, b in itertools.pairwise(watchdog)]
    assert all(0.8 * period_us <= g < 2 * period_us for g in gaps), gaps


def test_kernel_filters_keep_other_ids_away_and_no_frame_is_lost(
        run_a: Bench, drive_log: Path, config: TireforceConfig) -> None:
    profile_ids = load_replay_profile_ids(config)
    bus = bus_frames(run_a.out / "bus.log")
    background = {int(i, 16) for i, _, _ in BACKGROUND}
    assert not background & profile_ids
    on_bus = sum(1 for f in bus if f[1] in background)
    assert on_bus > PLAY_S * 10  # the background was there (cangen is slow when emulated)...
    fed = [f for f in bus_frames(run_a.out / "in.log")]
    assert not [f for f in fed if f[1] not in profile_ids]  # ... and never reached it
    totals = run_a.totals()
    assert totals["fed"] == len(fed)
    assert totals["queue drops"] == 0 and totals["tx dropped"] == 0
    # The frames the daemon received are the inputs canplayer put on the bus, in order,
    # every one of them (those that came after the last step, while the daemon closed its
    # outputs and the bus, were received, not fed).
    played = [(f[1], f[3]) for f in bus if f[1] in profile_ids]
    assert [(f[1], f[3]) for f in fed] == played[:len(fed)]
    assert totals["fed"] <= totals["rx"] <= len(played)
    drive = [f for f in bus_frames(drive_log) if f[1] in profile_ids]
    assert played == [(f[1], f[3]) for f in drive[:len(played)]]  # the log as it is
    # A substantial run (the emulated canplayer keeps 70-75 % of the log's real rate, so
    # the log's own first seconds are no bound): more than half of what came was fed (an
    # emulated VM on a loaded host: 77 %, the rest received while it stopped), more than
    # 100 frames a second of it; the prefix above says none before the last one was lost.
    assert len(fed) >= 0.5 * totals["rx"] and len(fed) > 100 * PLAY_S


def load_replay_profile_ids(config: TireforceConfig) -> set[int]:
    pipeline = Pipeline(config, load_replay_profile(config), load_estimates_db(config))
    return set(pipeline.decoder.frame_ids)


def test_the_run_is_reproduced_exactly_from_its_in_log(
        run_a: Bench, config: TireforceConfig) -> None:
    """``tireforce replay`` of the frames fed (``--in-log``, on the step clock) at the CSV's
    step times (``--steps-from``) gives the daemon's CSV and out-log byte for byte, and the
    frames candump saw on the bus are those."""
    out = run_a.out
    assert cli_main(["replay", str(out / "in.log"), "--config", str(CONFIG), "--steps-from",
                     str(run_a.csv), "--csv", str(out / "replay.csv"), "--out-log",
                     str(out / "replay.log")]) == 0
    assert (out / "replay.csv").read_text() == run_a.csv.read_text()
    assert (out / "replay.log").read_text() == run_a.out_log.read_text()
    sent = [(f[1], f[3]) for f in bus_frames(out / "bus.log") if f[1] in ESTIMATE_IDS]
    assert sent == [(f[1], f[3]) for f in bus_frames(out / "replay.log")]  # all, in order
    result = replay_log(config, load_replay_profile(config), load_estimates_db(config),
                        out / "in.log", steps=read_step_times(run_a.csv))
    rejected = sum(n for counts in result.by_message.values() for cause, n in counts.items()
                   if cause not in ("used", "flagged_invalid", "counter_jumps",
                                    "torque_saturated"))
    assert run_a.totals()["rejected"] == rejected  # the same frames rejected


def test_the_frames_decode_alike_with_cantools_and_our_decoder(
        run_a: Bench, config: TireforceConfig) -> None:
    estimates = run_a.out / "estimates.log"
    estimates.write_text("".join(
        ln + "\n" for ln in (run_a.out / "bus.log").read_text().splitlines()
        if int(ln.split()[2].split("#")[0], 16) in ESTIMATE_IDS))
    cli = subprocess.run(
        [str(Path(sys.executable).parent / "cantools"), "decode", "--single-line",
         "--no-decode-choices", str(config.estimates_dbc_path)],
        stdin=estimates.open("rb"), capture_output=True, text=True, check=True, timeout=300)
    db = cantools.database.load_file(str(config.estimates_dbc_path), strict=True)
    layouts = {m.frame_id: [compile_signal(m, s) for s in m.signals] for m in db.messages}
    decoded_lines = cli.stdout.splitlines()
    frames = bus_frames(estimates)
    assert len(decoded_lines) == len(frames) == 8 * len(run_a.rows())
    ours: list[dict[str, float]] = []
    for line, frame in zip(decoded_lines, frames, strict=True):
        match = re.search(r":: (\w+)\((.*)\)$", line)
        assert match is not None, line
        theirs = {k: float(v.split()[0]) for k, v in
                  (item.split(": ") for item in match.group(2).split(", "))}
        mine = {lay.name: lay.physical(frame[3]) for lay in layouts[frame[1]]}
        assert mine == pytest.approx(theirs, abs=1e-9), line
        ours.append(mine)
    # And they are the CSV's numbers, to the DBC's resolution.
    rows = run_a.rows()
    col = {c: i for i, c in enumerate(CSV_COLUMNS)}
    for k, row in enumerate(rows):
        fz, status = ours[8 * k + 3], ours[8 * k + 7]
        assert abs(fz["FZ_FL"] - float(row[col["fz_fl"]])) <= 0.5 + 1e-9
        assert (status["MODE"], status["VALID"], status["INPUT_HEALTH"]) == (
            int(row[col["mode"]]), int(row[col["valid"]]), int(row[col["input_health"]]))
        assert status["COUNTER"] == k % 256


def test_the_estimates_agree_with_tireforce_replay_of_the_played_log(
        run_a: Bench, drive_log: Path, config: TireforceConfig) -> None:
    """The daemon steps on its own clock, at another phase of the frames' cycle than a
    replay: the same numbers within the step phase's effect (host netns tier: 0.07 % Fz,
    0.5 % FyF). Only where the daemon kept its 100 Hz: a skipped deadline makes the next
    step's derivatives invalid (step timing), so a daemon that cannot keep up has too few
    valid steps to compare; the exact reproduction above holds either way."""
    totals = run_a.totals()
    deadlines = totals["steps"] + totals["skipped"]
    if totals["skipped"] > 0.05 * deadlines:
        pytest.skip(f"the daemon skipped {totals['skipped']} of {deadlines} deadlines (a CPU "
                    "too slow for 100 Hz: the VM's software emulation runs Python 22-26x "
                    "slower); compared where it keeps its steps (KVM, a vcan0 host)")
    rec: dict[str, list[float]] = {"t": [], "fz": [], "fy": [], "valid": []}

    def on_step(o: EstimatorOutputs) -> None:
        rec["t"].append(o.t_s)
        rec["fz"].append(o.fz_fl_n)
        rec["fy"].append(o.fy_front_n)
        rec["valid"].append(o.valid)

    profile = load_replay_profile(config)
    replay_log(config, profile, load_estimates_db(config), drive_log, on_step=on_step)
    # Step times to the drive's clock: the daemon's offset of the wall clock, the first
    # frame's kernel stamp (wall clock) against its time in the log.
    match = re.search(r"([\d.]+) s ahead of CLOCK_MONOTONIC", run_a.err())
    assert match is not None
    offset_s = float(match.group(1))
    ids = load_replay_profile_ids(config)
    first_on_bus = next(f for f in bus_frames(run_a.out / "bus.log") if f[1] in ids)
    first_in_log = next(f for f in bus_frames(drive_log) if f[1] in ids)
    shift_s = offset_s - first_on_bus[0] + first_in_log[0]
    t_replay = np.asarray(rec["t"])
    valid_replay = np.asarray(rec["valid"], dtype=np.int64)
    col = {c: i for i, c in enumerate(CSV_COLUMNS)}
    rows = run_a.rows()
    for column, bit, key, tolerance in (("fz_fl", VALID_FZ, "fz", 0.02),
                                        ("fy_front", VALID_FY_AXLE, "fy", 0.06)):
        t_live, live = [], []
        for r in rows:
            t = float(r[0]) + shift_s
            if int(r[col["valid"]]) & bit and t_replay[0] < t < first_in_log[0] + PLAY_S - 0.2:
                t_live.append(t)
                live.append(float(r[col[column]]))
        ok = valid_replay & bit != 0
        reference = np.interp(t_live, t_replay[ok], np.asarray(rec[key])[ok])
        rms = math.sqrt(float(np.mean(reference ** 2)))
        error = math.sqrt(float(np.mean((np.asarray(live) - reference) ** 2)))
        assert len(live) > 50, column
        assert error < tolerance * rms, (column, error / rms)


# -- run B: the faults --------------------------------------------------------------------


def _ip(*args: str) -> None:
    subprocess.run([_tool("ip"), "link", *args], check=True, timeout=30)


def _make_vcan() -> None:
    _ip("add", "dev", VCAN, "type", "vcan")
    _ip("set", VCAN, "mtu", "72")
    _ip("set", VCAN, "up")


@pytest.fixture(scope="module")
def run_b(drive_log: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = bench_dir("run_b", tmp_path_factory)
    bench = Bench(out, tmp_path_factory.mktemp("run_b_sockets"), FD_CONFIG)
    marks: dict[str, Any] = {"bench": bench}
    burst_log = out / "burst.log"
    burst_log.write_text("".join(f"(0.{k:06d}) {SIM_CHANNEL} {BURST_ID:03X}#{k:016X}\n"
                                 for k in range(BURST)))
    player = ["canplayer", "-I", str(drive_log), "-l", "i", replay_channel_map(drive_log)]

    def wait_valid_after(t_mono_s: float, what: str) -> None:
        def valid() -> bool:
            lines = bench.csv.read_text().splitlines()[1:] if bench.csv.exists() else []
            return any(float(ln.split(",")[0]) > t_mono_s and int(ln.split(",")[13]) != 0
                       for ln in lines if ln.count(",") == len(CSV_COLUMNS) - 1)
        bench.wait_for(valid, 120.0, what)

    with contextlib.ExitStack() as stack:
        bench.start(stack)
        marks["started_at"] = time.monotonic()
        looping = bench.spawn(player)
        wait_valid_after(0.0, "valid estimates")
        # A burst of BURST frames at once, the drive stopped; a socket with the default
        # receive buffer, reading nothing meanwhile, shows how many a burst costs it.
        looping.kill()
        time.sleep(0.5)
        with open_bus("socketcan", VCAN, filters=[{"can_id": BURST_ID, "can_mask": 0x7FF,
                                                   "extended": False}]) as control:
            marks["burst_at"] = time.monotonic()
            subprocess.run([_tool("canplayer"), "-t", "-I", str(burst_log),
                            replay_channel_map(burst_log)], check=True, timeout=300)
            time.sleep(1.0)
            got = 0
            while control.recv(0.2) is not None:
                got += 1
            marks["control_got"] = got
        looping = bench.spawn(player)
        # An error frame: the controller is bus-off, the outputs invalid until frames come.
        marks["error_at"] = time.monotonic()
        with open_bus("socketcan", VCAN) as tx:
            tx.send(can.Message(arbitration_id=0x40, is_error_frame=True, data=bytes(8),
                                is_extended_id=False))
        wait_valid_after(marks["error_at"] + 0.05, "valid estimates after the error frame")
        # The interface down and up (canplayer gives up on a down interface: restarted).
        _ip("set", VCAN, "down")
        marks["down_at"] = time.monotonic()  # once down (starting ip takes 0.3 s here)
        time.sleep(1.5)
        _ip("set", VCAN, "up")
        marks["up_at"] = time.monotonic()
        looping.kill()
        looping = bench.spawn(player)
        wait_valid_after(marks["up_at"], "valid estimates after down/up")
        # The interface gone (an unplugged adapter) and made again.
        looping.kill()
        _ip("delete", VCAN)
        marks["gone_at"] = time.monotonic()
        time.sleep(2.0)
        _make_vcan()
        marks["back_at"] = time.monotonic()
        looping = bench.spawn(player)
        wait_valid_after(marks["back_at"], "valid estimates after the interface came back")
        with open_bus("socketcan", VCAN, fd=True, filters=[{"can_id": FD_ID, "can_mask": 0x7FF,
                                                   "extended": False}]) as rx:
            marks["status_after"] = sum(1 for _ in range(20) if rx.recv(5.0) is not None)
        bench.stop()
    return marks


def test_a_saturated_burst_loses_no_frame(run_b: dict[str, Any]) -> None:
    if not RMEM_OK:
        pytest.skip("net.core.rmem_max < 2 MiB: install systemd/60-tireforce-rmem.conf")
    bench: Bench = run_b["bench"]
    burst = [f for f in bus_frames(bench.out / "in.log") if f[1] == BURST_ID
             and len(f[3]) == 8 and f[3][:2] == b"\x00\x00"
             and int.from_bytes(f[3], "big") < BURST]
    assert [int.from_bytes(f[3], "big") for f in burst] == list(range(BURST))
    assert run_b["control_got"] < BURST / 2  # the default buffer would have lost most
    assert bench.totals()["queue drops"] == 0


def _rows_between(bench: Bench, a_mono_s: float, b_mono_s: float) -> list[list[str]]:
    return [r for r in bench.rows() if a_mono_s <= float(r[0]) <= b_mono_s]


def test_error_frames_and_a_lost_interface_flag_the_outputs_and_the_daemon_recovers(
        run_b: dict[str, Any]) -> None:
    bench: Bench = run_b["bench"]
    assert bench.rc == 0, bench.err()
    totals = bench.totals()
    assert totals["error frames"] >= 1 and totals["bus-off"] >= 1
    assert totals["bus lost"] >= 2 and totals["reopened"] >= 2  # down/up, gone/back
    assert totals["fed"] <= totals["rx"]  # every frame fed was counted as received
    assert totals["bus fault"] > 0 and totals["tx dropped"] > 0
    health = CSV_COLUMNS.index("input_health")
    valid = CSV_COLUMNS.index("valid")
    err = bench.err()
    assert "error frame (class 0x40, bus-off)" in err and "Traceback" not in err
    for a, b in (("down_at", "up_at"), ("gone_at", "back_at")):
        # Steps well inside the outage: every output invalid, the inputs' health bits set;
        # the loss itself (and every step without a bus) flagged as a bus fault.
        rows = _rows_between(bench, run_b[a], run_b[b])
        inside = _rows_between(bench, run_b[a] + 0.3, run_b[b] - 0.1)
        assert len(inside) > 20, (a, b)
        assert all(int(r[valid]) == 0 and int(r[health]) != 0 for r in inside), (
            a, b, [(r[0], r[valid], r[health]) for r in rows])
        assert any(int(r[health]) & HEALTH_BUS_FAULT for r in rows), (a, b)
    after = _rows_between(bench, run_b["back_at"], float("inf"))
    assert any(int(r[valid]) != 0 for r in after)
    assert run_b["status_after"] == 20  # TF_STATUS on the bus again, every step


def test_the_watchdog_never_paused_through_the_faults(run_b: dict[str, Any]) -> None:
    bench: Bench = run_b["bench"]
    assert bench.listener is not None
    watchdog = [t for t, m in bench.listener.messages if m == "WATCHDOG=1"]
    period_us = int(bench.env["WATCHDOG_USEC"]) // 2
    gaps = [b - a for a, b in itertools.pairwise(watchdog)]
    # Within WatchdogSec (2 periods): systemd would not have killed it. (Under the VM's
    # emulation a burst's thousands of frames take a second of a step.)
    events = {k: round(v * 1e6) for k, v in run_b.items() if k.endswith("_at")}
    long_gaps = [(a, b - a, [k for k, t in events.items() if a <= t <= b])
                 for a, b in itertools.pairwise(watchdog) if b - a >= 2 * period_us]
    assert len(watchdog) > 5 and not long_gaps, (long_gaps, events, gaps)
    assert any(run_b["down_at"] * 1e6 < t < run_b["up_at"] * 1e6 for t in watchdog)
    assert any(run_b["gone_at"] * 1e6 < t < run_b["back_at"] * 1e6 for t in watchdog)


def test_the_error_frame_is_in_the_in_log(run_b: dict[str, Any]) -> None:
    # python-can's candump writer gives every error frame the class CAN_ERR_BUSERROR (0x80):
    # the in-log keeps that there was one and when, not its class (the daemon's log has it).
    errors = [f for f in bus_frames(run_b["bench"].out / "in.log") if f[2] & FLAG_ERROR]
    assert len(errors) == 1



def test_the_fd_estimate_frames_on_vcan0_decode_alike_with_cantools_and_ours(
        run_b: dict[str, Any]) -> None:
    bench: Bench = run_b["bench"]
    # candump recorded until the interface was deleted; every FD frame it saw is one the
    # daemon logged (frames of steps without a bus are logged, not sent).
    on_bus = [f for f in bus_frames(bench.out / "bus.log") if f[1] == FD_ID]
    logged = [f[3] for f in bus_frames(bench.out_log)]
    assert len(on_bus) > 20  # until vcan0 went down (candump ends there): 91-600 here
    assert all(f[2] & FLAG_FD and f[2] & FLAG_BRS and len(f[3]) == 64 for f in on_bus)
    position = iter(logged)
    assert all(any(f[3] == data for data in position) for f in on_bus)  # in order
    estimates = bench.out / "estimates.log"
    estimates.write_text("".join(
        ln + "\n" for ln in (bench.out / "bus.log").read_text().splitlines()
        if ln.split()[2].startswith(f"{FD_ID:03X}##")))
    cli = subprocess.run(
        [str(Path(sys.executable).parent / "cantools"), "decode", "--single-line",
         "--no-decode-choices", str(REPO / "dbc" / "tireforce_estimates_fd.dbc")],
        stdin=estimates.open("rb"), capture_output=True, text=True, check=True, timeout=300)
    db = cantools.database.load_file(str(REPO / "dbc" / "tireforce_estimates_fd.dbc"))
    layouts = [compile_signal(db.messages[0], sig) for sig in db.messages[0].signals]
    lines = cli.stdout.splitlines()
    assert len(lines) == len(on_bus)
    for line, frame in zip(lines, on_bus, strict=True):
        match = re.search(r":: TF_ESTIMATES_FD\((.*)\)$", line)
        assert match is not None, line
        theirs = {k: float(v.split()[0]) for k, v in
                  (item.split(": ") for item in match.group(1).split(", "))}
        assert {lay.name: lay.physical(frame[3]) for lay in layouts} == pytest.approx(
            theirs, abs=1e-9)
        assert frame[3][63] == crc8_sae_j1850(frame[3], 63)


# -- issue 16: the lean path's allocations and its CPU beside a python-can peer -------------

ALLOC_FROM, ALLOC_TO = 1250, 2250
"""The steps counted: after the first statistics line (step 1201: the float free list
refilled there) and before the second (2401), every path of the loop run (the host's
test over a socket pair counts the same steps)."""
ALLOC_STATS_INTERVAL_S = 12.0


@pytest.fixture(scope="module")
def steady_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The steady circle as a candump log (made by the tier's runner on the host, else here):
    no manoeuvre, no mode switch, frames every step."""
    given = os.environ.get("TIREFORCE_SOCKETCAN_STEADY_LOG")
    if given:
        return Path(given)
    path = tmp_path_factory.mktemp("steady") / "steady_circle.log"
    write_log(simulate("steady_circle", load_config(CONFIG)), path)
    return path


def test_the_raw_live_loop_makes_no_allocator_call_per_step(
        steady_log: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    """The daemon's raw SocketCAN loop in this process on vcan0 while canplayer loops the
    steady circle (frames every step): every call into CPython's allocators counted by
    ``tests/tools/alloccount.c`` between steps ALLOC_FROM and ALLOC_TO (receive, decode,
    step, encode, send, the lag and latency samples; no file output, no statistics line
    in the window, the float free list refilled at the statistics line before it), less
    the hook's own readings (``tests/raw_loop_counting.py``, as the host's test over a
    socket pair, ``tests/test_raw_loop_alloc.py``): exactly 0. ``tests/tools/allocwhere.c``
    beside it records which steps made a call and where from (``alloc/result.txt``)."""
    from raw_loop_counting import Window, build_hook
    from tireforce.daemon.notify import Notifier
    from tireforce.daemon.options import RunOptions
    from tireforce.daemon.service import Daemon
    from tireforce.params import BusParams
    from tireforce.replay import load_estimates_db, load_replay_profile

    tmp = tmp_path_factory.mktemp("alloc")
    hook = build_hook("alloccount", tmp)
    where = build_hook("allocwhere", tmp)
    config = load_config(CONFIG)
    options = RunOptions(bus=BusParams(interface="socketcan", channel=VCAN),
                         stats_interval_s=ALLOC_STATS_INTERVAL_S)
    daemon = Daemon(config, load_replay_profile(config), load_estimates_db(config), options,
                    Notifier(None))
    assert daemon.raw
    window = Window(daemon, hook, ALLOC_FROM, ALLOC_TO, where)
    daemon.on_step = window
    player = subprocess.Popen([_tool("canplayer"), "-I", str(steady_log), "-l", "i",
                               replay_channel_map(steady_log)])
    try:
        hook.install()
        where.install()
        daemon.run()
    finally:
        player.terminate()
        player.wait(30)
    assert window.done, "the daemon did not reach the last counted step"
    calls = window.calls
    steps = ALLOC_TO - ALLOC_FROM
    line = (f"raw loop on {VCAN} (steady circle): {calls} allocator calls in {steps} steps "
            f"({calls / steps:.3f} per step), readings {window.readings}, "
            f"{window.frames:.0f} frames received")
    (bench_dir("alloc", tmp_path_factory) / "result.txt").write_text(
        line + "\n" + window.report() + "\n")
    print(line)
    assert window.frames >= 5 * steps, "too few frames in the window to count the receive path"
    assert window.readings[0] == window.readings[1], window.readings
    assert calls == 0, f"{calls} allocator calls in {steps} steps"


def _cpu_s(pid: int) -> tuple[float, float]:
    """A process's user and system CPU seconds so far (/proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    tick = os.sysconf("SC_CLK_TCK")
    return int(fields[11]) / tick, int(fields[12]) / tick


CPU_SPAN_S = 20.0
"""The measured span of each run."""
CPU_SETTLE_S = 20.0
"""From a loop's first TF_STATUS on the bus to the span (its start-up: imports took 15-30 s
here under emulation, the first steps run each path's code for the first time)."""
CPU_PAIRS = 2
"""Daemon and peer runs, alternating (the emulated CPU's load varies from minute to minute)."""
STATUS_ID = cantools.database.load_file(
    str(load_config(CONFIG).estimates_dbc_path)).get_message_by_name("TF_STATUS").frame_id


def _status_counter(path: Path) -> subprocess.Popen[bytes]:
    """candump of TF_STATUS (one a step, whoever sends it) to ``path``, each frame with its
    kernel stamp (wall clock): a file, not a pipe (a pipe nobody reads fills at 64 KiB, and
    candump waits)."""
    with path.open("wb") as out:
        return subprocess.Popen([_tool("candump"), "-t", "a", f"{VCAN},{STATUS_ID:03X}:7FF"],
                                stdout=out, stderr=subprocess.DEVNULL)


def _count_frames(proc: subprocess.Popen[bytes], path: Path, start: float, end: float) -> int:
    """The frames candump wrote with stamps in [start, end] (wall clock), once it has ended
    (SIGTERM: it flushes and exits)."""
    proc.terminate()
    proc.wait(30)
    stamps = [float(line.split(b")", 1)[0].lstrip(b" (")) for line in
              path.read_bytes().splitlines() if line.strip()]
    return sum(1 for t in stamps if start <= t <= end)


def _cpu_run(cmd: list[str], drive_log: Path, counted: Path) -> dict[str, float]:
    """One live loop on the looped drive: its user and system CPU seconds over CPU_SPAN_S
    after its start-up, the wall time, and the steps it ran in that span (its TF_STATUS
    frames on the bus: a loop that falls behind its 100 Hz runs fewer steps than the wall
    time has deadlines)."""
    player = subprocess.Popen([_tool("canplayer"), "-I", str(drive_log), "-l", "i",
                               replay_channel_map(drive_log)])
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        first = subprocess.run([_tool("candump"), "-n", "1", f"{VCAN},{STATUS_ID:03X}:7FF"],
                               capture_output=True, timeout=300, check=True)
        assert first.stdout, "no TF_STATUS frame from the loop"
        time.sleep(CPU_SETTLE_S)
        counter = _status_counter(counted)
        time.sleep(0.5)  # candump's socket is open before the span starts
        (u0, s0), w0, r0 = _cpu_s(proc.pid), time.monotonic(), time.time()
        time.sleep(CPU_SPAN_S)
        (u1, s1), w1, r1 = _cpu_s(proc.pid), time.monotonic(), time.time()
        time.sleep(0.5)  # the span's last frames reach candump
        steps = _count_frames(counter, counted, r0, r1)
        assert proc.poll() is None, f"{cmd[1:3]} ended during the span"
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(120)
        except subprocess.TimeoutExpired:
            proc.kill()
        player.terminate()
        player.wait(30)
    return {"user_s": u1 - u0, "sys_s": s1 - s0, "wall_s": w1 - w0, "steps": steps}


def test_cpu_per_step_of_the_daemon_and_of_a_python_can_peer(
        drive_log: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    """A benchmark (no timing asserted): the daemon (raw path) and the peer of
    ``benchmarks/live_peer.py`` (python-can Notifier + cantools, the same estimator),
    CPU_PAIRS times each, alternating, on the same looped drive, each's CPU from
    /proc/PID/stat over the same span after its start-up, and the steps it ran in the span
    (its TF_STATUS frames): CPU per step run (CPU seconds / steps), medians, the ratio
    printed; and beside it CPU per 10 ms of wall time (what a loop that keeps its 100 Hz
    would spend a step)."""
    out = tmp_path_factory.mktemp("cpu_peer")
    daemon_cmd = [sys.executable, "-m", "tireforce.cli", "run", "--config", str(CONFIG),
                  "--interface", "socketcan", "--channel", VCAN, "--stats-interval", "3600",
                  "--force"]
    peer_cmd = [sys.executable, str(REPO / "benchmarks" / "live_peer.py"), "--config",
                str(CONFIG), "--interface", "socketcan", "--channel", VCAN, "--seconds",
                "600", "--out", str(out / "peer.json")]
    runs: dict[str, list[dict[str, float]]] = {"daemon": [], "peer": []}
    for k in range(CPU_PAIRS):
        runs["daemon"].append(_cpu_run(daemon_cmd, drive_log, out / f"daemon_{k}.candump"))
        runs["peer"].append(_cpu_run(peer_cmd, drive_log, out / f"peer_{k}.candump"))
    for who, rs in runs.items():
        for r in rs:
            assert 0 < r["steps"] <= r["wall_s"] * 100 + 2, (who, r)  # at most a step a 10 ms

    def per_step_us(r: dict[str, float]) -> float:
        return 1e6 * (r["user_s"] + r["sys_s"]) / r["steps"]

    def per_10ms_us(r: dict[str, float]) -> float:
        return 1e6 * (r["user_s"] + r["sys_s"]) / (r["wall_s"] * 100)

    def describe(who: str) -> str:
        rs = runs[who]
        return (f"{statistics.median(per_step_us(r) for r in rs):,.0f} us a step run ("
                + "; ".join(f"{per_step_us(r):,.0f} us: {r['user_s']:.2f} s user + "
                            f"{r['sys_s']:.2f} s system, {r['steps']:.0f} steps in "
                            f"{r['wall_s']:.1f} s" for r in rs) + ")")

    d = statistics.median(per_step_us(r) for r in runs["daemon"])
    p = statistics.median(per_step_us(r) for r in runs["peer"])
    d10 = statistics.median(per_10ms_us(r) for r in runs["daemon"])
    p10 = statistics.median(per_10ms_us(r) for r in runs["peer"])
    line = (f"CPU per step on {VCAN} (emulated VM), {CPU_PAIRS} runs each of {CPU_SPAN_S:g} s "
            f"after start-up, alternating: daemon raw path {describe('daemon')}; python-can + "
            f"cantools peer {describe('peer')}: peer/daemon {p / d:.2f}x (target >= 4x). "
            f"CPU per 10 ms of wall time: daemon {d10:,.0f} us, peer {p10:,.0f} us "
            f"({p10 / d10:.2f}x)")
    (bench_dir("cpu", tmp_path_factory) / "result.txt").write_text(line + "\n")
    print(line)
