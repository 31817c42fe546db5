"""Hostile and broken input, round two (issue 13): each case as a real process under a
timeout and a memory limit (``RLIMIT_AS``), checked for one line on stderr, the exit code,
no traceback, and, where it matters, that nothing was lost or overwritten.

Big cases are small here (a 20 MiB ``/dev/zero`` read, a 3 MB decompression bomb); the
full-size ones are in ``benchmarks/bench_replay_memory.py``.
"""

from __future__ import annotations

import gzip
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from conftest import CONFIG, REPO
from tireforce.config import load_config
from tireforce.replay import CSV_COLUMNS
from tireforce.sim import simulate, write_log

MEMORY_LIMIT = 1 << 30  # bytes of address space: the interpreter with numpy needs ~600 MB
TIMEOUT_S = 60


def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


LIMITED: dict[str, Any] = {"preexec_fn": _limit}
"""subprocess arguments: the child under the memory limit (the tests start no threads)."""


def tireforce(*args: str, stdin: bytes | None = None,
              timeout: float = TIMEOUT_S) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([sys.executable, "-m", "tireforce.cli", *args], input=(
        stdin.decode() if stdin is not None else None), capture_output=True, text=True,
        timeout=timeout, **LIMITED, cwd=REPO, check=False)
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


def one_line(proc: subprocess.CompletedProcess[str], code: int, *words: str) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == code, proc.stderr
    assert len(lines) == 1, lines
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("hostile") / "lane_change.log"
    write_log(simulate("lane_change", load_config(CONFIG)), path)
    return path


def _vehicle_with(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "vehicle.yaml"
    path.write_text(text)
    return path


# -- configuration ----------------------------------------------------------------------

ALIAS_BOMB = ("a: &a [x, x, x, x, x, x, x, x, x]\n"
              + "".join(f"{chr(98 + i)}: &{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 9)
                        + "]\n" for i in range(8)) + "mass_kg: *i\n")


@pytest.mark.parametrize(("text", "words"), [
    (ALIAS_BOMB, ("more than 100000 nodes",)),
    ("mass_kg: " + "1" * 5000 + "\n", ("an integer of 5000 digits",)),
    ("a: " + "[" * 100_000 + "\n", ("nested more than 50 deep",)),
    ("a: " + "{a: " * 3000 + "1" + "}" * 3000 + "\n", ("nested more than 50 deep",)),
    ("? [a, b]\n: 1\n", ("a key must be a plain value",)),
], ids=["alias bomb", "5000 digits", "100000 [", "3000-deep mapping", "complex key"])
def test_configuration_bombs_are_one_line(tmp_path: Path, text: str,
                                          words: tuple[str, ...]) -> None:
    path = _vehicle_with(tmp_path, text)
    for command in (["check-config", str(path)], ["replay", "x.log", "--config", str(path)]):
        one_line(tireforce(*command), 2, str(path), *words)


def test_dev_zero_as_configuration_stops_at_the_limit() -> None:
    for command in (["check-config", "/dev/zero"], ["replay", "x.log", "--config", "/dev/zero"]):
        one_line(tireforce(*command), 2, "/dev/zero", "larger than the limit")


def test_yaml_1_2_numbers_and_secrets(tmp_path: Path) -> None:
    path = _vehicle_with(tmp_path, "mass_kg: 26:40\nwheelbase_m: 1_600\n"
                                   "db_password: 'hunter2'\n")
    proc = tireforce("check-config", str(path))
    assert proc.returncode == 2
    assert "mass_kg: '26:40': must be a number" in proc.stderr  # a string, not 1600
    assert "wheelbase_m: '1_600': must be a number" in proc.stderr
    assert "db_password: unknown key" in proc.stderr
    assert "hunter2" not in proc.stderr


def test_a_message_of_200_bytes_fails_check_config(tmp_path: Path) -> None:
    dbc = (REPO / "dbc/tireforce_inputs.dbc").read_text().replace(
        " IMU_DATA: 8 ", " IMU_DATA: 200 ")
    (tmp_path / "inputs.dbc").write_text(dbc)
    profile = (REPO / "config/profiles/reference.yaml").read_text().replace(
        "../../dbc/tireforce_inputs.dbc", str(tmp_path / "inputs.dbc"))
    (tmp_path / "profile.yaml").write_text(profile)
    top = (REPO / "config/tireforce.yaml").read_text()
    for key in ("vehicles/", "tuning/", "../dbc/"):
        top = top.replace(f": {key}", f": {REPO}/config/{key}")
    top = top.replace("profiles/reference.yaml", str(tmp_path / "profile.yaml"))
    (tmp_path / "top.yaml").write_text(top)
    one_line(tireforce("check-config", str(tmp_path / "top.yaml")), 2, "IMU_DATA is 200 bytes")


def test_a_broken_dbc_line_is_not_echoed_whole(tmp_path: Path) -> None:
    (tmp_path / "big.dbc").write_text('VERSION ""\n\nBO_ 1 X: 8 Y\n SG_ A : 0|8@1+ (1,0) [0|1] "'
                                      + "A" * 100_000 + "\n")
    (tmp_path / "profile.yaml").write_text(f"dbc: {tmp_path / 'big.dbc'}\ninputs: {{}}\n")
    top = (REPO / "config/tireforce.yaml").read_text()
    for key in ("vehicles/", "tuning/", "../dbc/"):
        top = top.replace(f": {key}", f": {REPO}/config/{key}")
    top = top.replace("profiles/reference.yaml", str(tmp_path / "profile.yaml"))
    (tmp_path / "top.yaml").write_text(top)
    proc = tireforce("check-config", str(tmp_path / "top.yaml"))
    assert proc.returncode == 2
    assert max(len(ln) for ln in proc.stderr.splitlines()) < 1000


def test_unknown_bus_options_are_refused_with_the_valid_ones() -> None:
    line = one_line(tireforce("run", "--config", str(CONFIG), "--interface", "virtual",
                              "--channel", "x", "--bus-option", "secret=hunter2",
                              "--log-level", "ERROR"), 2, "--bus-option secret",
                    "preserve_timestamps")
    assert "hunter2" not in line


# -- logs -------------------------------------------------------------------------------


def test_stdin_and_a_pipe_lose_nothing(sim_log: Path) -> None:
    whole = tireforce("replay", str(sim_log), "--config", str(CONFIG))
    frames = whole.stdout.split()[1]
    piped = tireforce("replay", "/dev/stdin", "--config", str(CONFIG),
                      stdin=sim_log.read_bytes())
    assert piped.returncode == 0, piped.stderr
    assert piped.stdout.split()[1] == frames


def test_a_fifo_whose_writer_finished_ends(sim_log: Path, tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    writer = subprocess.Popen(["/bin/sh", "-c", f"cat {sim_log} > {fifo}"])
    proc = tireforce("replay", str(fifo), "--config", str(CONFIG), "--csv",
                     str(tmp_path / "out.csv"))
    writer.wait(timeout=TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr
    assert len((tmp_path / "out.csv").read_text().splitlines()) == 1001


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_a_fifo_without_a_writer_stops_on_a_signal(tmp_path: Path, sig: int) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    proc = subprocess.Popen([sys.executable, "-m", "tireforce.cli", "replay", str(fifo),
                             "--config", str(CONFIG)], stderr=subprocess.PIPE, text=True,
                            **LIMITED, cwd=REPO)
    try:
        _wait_for_handler(proc.pid, signal.SIGHUP)  # the last of the three installed
        time.sleep(0.5)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=TIMEOUT_S)
    finally:
        proc.kill()  # nothing left behind when it failed
        proc.wait()
    assert proc.returncode == 0, err
    assert f"stopped by {signal.Signals(sig).name}" in err and "Traceback" not in err


def _wait_for_handler(pid: int, sig: int) -> None:
    """Until the process catches ``sig`` (its handler installed: SigCgt in /proc)."""
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        status = Path(f"/proc/{pid}/status").read_text()
        caught = int(next(ln for ln in status.splitlines() if ln.startswith("SigCgt:"))
                     .split()[1], 16)
        if caught >> (sig - 1) & 1 and "tireforce" in Path(f"/proc/{pid}/cmdline").read_text():
            return
        time.sleep(0.05)
    raise AssertionError(f"no handler of signal {sig} in {TIMEOUT_S} s")


def test_dev_zero_as_a_log_and_long_lines(tmp_path: Path) -> None:
    one_line(tireforce("replay", "/dev/zero", "--config", str(CONFIG)), 2, "binary data")
    long = tmp_path / "long.log"
    long.write_bytes(b"a" * (1 << 17))
    one_line(tireforce("replay", str(long), "--config", str(CONFIG)), 2, "longer than")


def test_a_decompression_bomb_stops_at_the_limit(tmp_path: Path, sim_log: Path) -> None:
    bomb = tmp_path / "bomb.log.gz"
    with gzip.open(bomb, "wb", compresslevel=9) as f:
        f.write(sim_log.read_bytes())
        junk = (b"x" * 1023 + b"\n") * 1024  # bad lines (counted), 1000x compressible
        for _ in range(80):  # 80 MiB: about 80 KB compressed
            f.write(junk)
    proc = tireforce("replay", str(bomb), "--config", str(CONFIG))
    assert proc.returncode == 2
    last = proc.stderr.splitlines()[-1]  # after the bad lines' reports
    assert "a decompression bomb" in last and "(the frames before it were replayed)" in last


def test_an_asc_log_named_log_is_read_as_asc(tmp_path: Path, sim_log: Path) -> None:
    import can

    asc = tmp_path / "drive.asc"
    with can.ASCWriter(str(asc)) as w, can.LogReader(str(sim_log)) as r:
        for i, msg in enumerate(r):
            w.on_message_received(msg)
            if i > 3000:
                break
    named = tmp_path / "drive.log"
    named.write_bytes(asc.read_bytes())
    proc = tireforce("replay", str(named), "--config", str(CONFIG), "--channel", "all")
    assert proc.returncode == 0, proc.stderr


# -- outputs ----------------------------------------------------------------------------


def test_outputs_never_overwrite_inputs(tmp_path: Path, sim_log: Path) -> None:
    link = tmp_path / "hard.log"
    os.link(sim_log, link)
    before = sim_log.read_bytes()
    one_line(tireforce("replay", str(sim_log), "--config", str(CONFIG), "--csv", str(link)),
             2, "the same file as LOG")
    vehicle = REPO / "config/vehicles/midsize_fwd.yaml"
    text = vehicle.read_text()
    one_line(tireforce("replay", str(sim_log), "--config", str(CONFIG), "--out-log",
                       str(vehicle)), 2, "the same file as vehicle")
    assert sim_log.read_bytes() == before and vehicle.read_text() == text


def test_stdout_full_and_closed_are_one_line(sim_log: Path) -> None:
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "tireforce.cli", "replay", str(sim_log),
                               "--config", str(CONFIG)], stdout=full, stderr=subprocess.PIPE,
                              text=True, timeout=TIMEOUT_S, **LIMITED, cwd=REPO,
                              check=False)
    one_line(proc, 1, "standard output", "No space left")
    demo = subprocess.Popen([sys.executable, "-m", "tireforce.cli", "demo", "--config",
                             str(CONFIG), "--speedup", "inf"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, **LIMITED, cwd=REPO)
    assert demo.stdout is not None and demo.stderr is not None
    demo.stdout.readline()
    demo.stdout.close()  # | head -1
    err = demo.stderr.read().decode()
    assert demo.wait(timeout=TIMEOUT_S) == 1
    assert "Broken pipe" in err and "Traceback" not in err


def test_replay_onto_a_full_disk_exits_1_naming_the_file(tmp_path: Path, sim_log: Path) -> None:
    proc = tireforce("replay", str(sim_log), "--config", str(CONFIG), "--csv", "/dev/full")
    assert proc.returncode == 1, proc.stderr
    assert "--csv /dev/full: [Errno 28] No space left on device" in proc.stderr


def test_sighup_stops_a_realtime_replay_with_whole_steps(tmp_path: Path, sim_log: Path) -> None:
    csv = tmp_path / "out.csv"
    proc = subprocess.Popen([sys.executable, "-m", "tireforce.cli", "replay", str(sim_log),
                             "--config", str(CONFIG), "--realtime", "--csv", str(csv)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **LIMITED, cwd=REPO)
    deadline = time.monotonic() + TIMEOUT_S
    while (not csv.exists() or csv.stat().st_size < 5000) and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGHUP)
    out, err = proc.communicate(timeout=TIMEOUT_S)
    assert proc.returncode == 0, err
    assert "stopped by SIGHUP" in err
    lines = csv.read_text().split("\n")
    fields = len(CSV_COLUMNS)
    assert lines[-1] == "" and all(len(ln.split(",")) == fields for ln in lines[:-1])
    assert f"steps {len(lines) - 2}," in out


def test_two_runs_on_one_bus_the_second_refused(tmp_path: Path) -> None:
    csv = tmp_path / "run.csv"
    first = subprocess.Popen([sys.executable, "-m", "tireforce.cli", "run", "--config",
                              str(CONFIG), "--interface", "virtual", "--channel",
                              f"lock-{os.getpid()}", "--csv", str(csv), "--log-level", "ERROR"],
                             stderr=subprocess.PIPE, text=True, **LIMITED, cwd=REPO)
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while (not csv.exists() or csv.stat().st_size < 1000) and time.monotonic() < deadline:
            time.sleep(0.05)
        second = tireforce("run", "--config", str(CONFIG), "--interface", "virtual",
                           "--channel", f"lock-{os.getpid()}", "--log-level", "ERROR")
        one_line(second, 2, f"PID {first.pid}", "--force")
        third = tireforce("run", "--config", str(CONFIG), "--interface", "virtual",
                          "--channel", f"other-{os.getpid()}", "--csv", str(csv),
                          "--log-level", "ERROR")
        one_line(third, 2, f"--csv {csv}", f"PID {first.pid}")
    finally:
        first.send_signal(signal.SIGHUP)
        _, err = first.communicate(timeout=TIMEOUT_S)
    assert first.returncode == 3, err  # a bus without the profile's frames: said, exit 3
    assert "nothing estimated: none of the profile's IDs" in err


def test_log_level_before_and_after_the_command() -> None:
    for args in (["--log-level", "DEBUG", "check-config", str(CONFIG)],
                 ["check-config", str(CONFIG), "--log-level", "DEBUG"]):
        proc = tireforce(*args)
        assert proc.returncode == 0, proc.stderr
        assert "DEBUG" in proc.stderr or proc.stdout.endswith("(top-level configuration)\n")


# -- wrong numbers flagged valid --------------------------------------------------------


def _reencoded(tmp_path: Path, message: str, values: dict[str, float]) -> Path:
    """The simulated lane change (80 km/h) with ``values`` in every frame of ``message``."""
    from tireforce.can.checksums import ALGORITHMS
    from tireforce.can.profile import load_profile
    from tireforce.logs.readers import iter_log

    config = load_config(CONFIG)
    assert config.profile_path is not None
    profile = load_profile(config.profile_path, config.vehicle)
    db: Any = profile.database
    msg = db.get_message_by_name(message)
    checks = profile.checks.get(message)
    sim = tmp_path / "clean.log"
    write_log(simulate("lane_change", config), sim)
    out = tmp_path / f"{message}.log"
    lines = []
    for t, ident, _flags, frame_data, channel in iter_log(sim, lambda bad: None):
        data = frame_data
        if ident == msg.frame_id:
            decoded = db.decode_message(ident, data, decode_choices=False)
            decoded.update(values)
            raw = bytearray(msg.encode(decoded, scaling=True, strict=False))
            if checks is not None and checks.checksum is not None:
                i = checks.checksum.shift // 8
                raw[i] = ALGORITHMS[checks.checksum_algorithm](ident, raw, i)
            data = bytes(raw)
        lines.append(f"({t:.6f}) {channel or 'can0'} {ident:03X}#{data.hex().upper()}\n")
    out.write_text("".join(lines))
    return out


def _valid_counts(csv: Path) -> tuple[int, dict[int, int]]:
    rows = [ln.split(",") for ln in csv.read_text().splitlines()[1:]]
    bits = {b: sum(1 for r in rows if int(r[13]) & b) for b in (1, 2, 4, 8, 16)}
    return len(rows), bits


def test_torques_at_the_dbc_maximum_make_no_valid_forces(tmp_path: Path) -> None:
    log = _reencoded(tmp_path, "DRIVE_TORQUE", {"TORQUE_FL": 8191.75, "TORQUE_FR": 8191.75})
    csv = tmp_path / "out.csv"
    proc = tireforce("replay", str(log), "--config", str(CONFIG), "--csv", str(csv))
    assert proc.returncode == 0, proc.stderr
    steps, valid = _valid_counts(csv)
    assert steps > 900
    assert valid[1] == 0 and valid[4] == 0  # Fx1, Fx2 and FxR never valid
    assert "torque_saturated" in proc.stdout


def test_wheel_speeds_of_zero_at_80_kmh_make_no_valid_forces(tmp_path: Path) -> None:
    log = _reencoded(tmp_path, "WHEEL_SPEEDS", {f"WHEEL_SPEED_{w}": 0.0
                                                for w in ("FL", "FR", "RL", "RR")})
    clean = tmp_path / "clean.csv"
    tireforce("replay", str(tmp_path / "clean.log"), "--config", str(CONFIG), "--csv",
              str(clean))
    csv = tmp_path / "out.csv"
    proc = tireforce("replay", str(log), "--config", str(CONFIG), "--csv", str(csv))
    assert proc.returncode == 0, proc.stderr
    rows = [ln.split(",") for ln in csv.read_text().splitlines()[1:]]
    ref = [ln.split(",") for ln in clean.read_text().splitlines()[1:]]
    # the GNSS speed (the reference car has one) and, in the lane change, ay = v r tell:
    # every step flagged, every output that needs the wheel speeds invalid
    flagged = [r for r in rows if int(r[14]) & 0x1000]
    assert len(flagged) == len(rows) == len(ref)
    assert all(not int(r[13]) & 0x07 for r in flagged)  # Fx1/2, FyF/FyR, FxR not valid
    assert sum(1 for r in rows if int(r[13]) & 1) < sum(1 for r in ref if int(r[13]) & 1)
