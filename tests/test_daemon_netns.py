"""The daemon across processes, as on a bench: ``tireforce run`` as a real subprocess on
python-can's ``udp_multicast`` bus inside a private network namespace (``unshare -n``,
loopback up, IPv4 multicast routed over it), fed by a second process at the real rate, its
estimate frames received by a third (``tests/netns_driver.py``); SIGTERM -> exit 0 with
complete logs; the systemd notify protocol against a real AF_UNIX datagram socket bound
here. Skipped, with the reason, only where a network namespace cannot be created.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import cantools
import numpy as np
import pytest

from conftest import CONFIG, REPO
from notify_listener import NotifyListener
from tireforce.can.input_frames import InputDecoder
from tireforce.config import TireforceConfig
from tireforce.estimator.outputs import VALID_FY_AXLE, VALID_FZ, EstimatorOutputs
from tireforce.logs.readers import iter_log
from tireforce.replay import CSV_COLUMNS, load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import simulate, write_log

DRIVER = REPO / "tests" / "netns_driver.py"
FEED_S = 3.0
WATCHDOG_USEC = 400_000


def namespace_problem(flags: tuple[str, ...] = ("-n",),
                      tools: tuple[str, ...] = ("ip",)) -> str | None:
    """Why ``unshare FLAGS`` cannot make the namespaces a tier needs here (None: it can)."""
    unshare = shutil.which("unshare")
    if unshare is None:
        return "no unshare command (util-linux): cannot create a network namespace"
    for tool in tools:
        if shutil.which(tool) is None:
            return f"no {tool} command: cannot set the namespace up"
    proc = subprocess.run([unshare, *flags, "true"], capture_output=True, text=True,
                          check=False)
    if proc.returncode != 0:
        return (f"cannot create the namespaces (unshare {' '.join(flags)}: "
                f"{proc.stderr.strip() or proc.returncode}); needs root or CAP_SYS_ADMIN")
    return None


@pytest.fixture(scope="module")
def bench_run(config: TireforceConfig, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One run of the driver: its files, its report and the notify datagrams."""
    problem = namespace_problem()
    if problem is not None:
        pytest.skip(problem)
    tmp = tmp_path_factory.mktemp("netns")
    log_path = tmp / "lane_change.log"
    write_log(simulate("lane_change", config), log_path)
    notify_path = tmp / "notify"
    out = tmp / "out"
    env = {k: v for k, v in os.environ.items() if k not in ("WATCHDOG_PID", "JOURNAL_STREAM")}
    env.update(NOTIFY_SOCKET=str(notify_path), WATCHDOG_USEC=str(WATCHDOG_USEC))
    with NotifyListener(notify_path) as listener:
        messages = listener.messages
        proc = subprocess.run(
            [shutil.which("unshare") or "unshare", "-n", sys.executable, str(DRIVER), "run",
             "--config", str(CONFIG), "--log", str(log_path), "--out", str(out), "--seconds",
             str(FEED_S)], env=env, cwd=REPO, capture_output=True, text=True, timeout=180,
            check=False)
        time.sleep(0.1)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return {"out": out, "log": log_path, "messages": messages,
            "report": json.loads((out / "driver.json").read_text()),
            "feeder": json.loads((out / "feeder.json").read_text())}


def _rows(out: Path) -> list[list[str]]:
    lines = (out / "daemon.csv").read_text().splitlines()
    assert lines[0] == ",".join(CSV_COLUMNS)
    return [line.split(",") for line in lines[1:]]


def test_sigterm_exits_0_with_every_step_in_both_logs(bench_run: dict[str, Any]) -> None:
    report, out = bench_run["report"], bench_run["out"]
    assert (report["daemon_rc"], report["feeder_rc"], report["receiver_rc"]) == (0, 0, 0)
    rows = _rows(out)
    times = [round(float(r[0]) * 1e6) for r in rows]
    err = (out / "daemon.err").read_text()
    match = re.search(r"stopped \(SIGTERM\): .*?skipped (\d+)", err)
    assert match is not None, err
    skipped = int(match.group(1))
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert all(g % 10_000 == 0 and g > 0 for g in gaps)  # every step that ran is there:
    assert sum(g // 10_000 - 1 for g in gaps) == skipped  # only a stall skips a deadline
    # Up to the stop: the step running when SIGTERM came is the last.
    assert report["sigterm_us"] - 10_000 <= times[-1] <= report["daemon_exited_us"]
    assert len(rows) >= (FEED_S + 0.3) * 100
    log_lines = (out / "daemon.log").read_text().splitlines()
    assert len(log_lines) == 8 * len(rows)
    assert [ln.split(")")[0][1:] for ln in log_lines[7::8]] == [r[0] for r in rows]
    assert "stopped (SIGTERM)" in err and err.count(" stats ") >= 3
    assert "Traceback" not in err


def test_every_input_is_fed_once_and_none_of_its_own_frames(
        bench_run: dict[str, Any], config: TireforceConfig) -> None:
    # udp_multicast delivers the daemon's datagrams to its own socket too: the receive
    # filters keep exactly the profile's frames, so the daemon feeds what the feeder sent
    # of those and nothing else.
    decoder = InputDecoder(load_replay_profile(config), config.vehicle)
    frames = list(iter_log(bench_run["log"], lambda bad: None))
    t0 = frames[0][0]
    sent = sum(1 for f in frames if f[0] < t0 + FEED_S and f[1] in decoder.frame_ids)
    assert bench_run["feeder"]["frames"] == sum(1 for f in frames if f[0] < t0 + FEED_S)
    totals = next(ln for ln in (bench_run["out"] / "daemon.err").read_text().splitlines()
                  if "stopped (SIGTERM)" in ln)
    assert f"rx {sent}, fed {sent}, rejected 0, queue drops 0" in totals, totals


def test_the_frames_on_the_bus_are_the_logged_ones_and_carry_the_status(
        bench_run: dict[str, Any], config: TireforceConfig) -> None:
    out = bench_run["out"]
    logged = []
    for line in (out / "daemon.log").read_text().splitlines():
        frame = line.split()[2]
        ident, data = frame.split("#")
        logged.append((int(ident, 16), data.lower()))
    received = [(int(i), d) for _, i, d in
                (ln.split() for ln in (out / "received.txt").read_text().splitlines())]
    assert received == logged  # every frame sent reached the third process, in order
    db = cantools.database.load_file(str(config.estimates_dbc_path), strict=True)
    status = [db.decode_message(0x605, bytes.fromhex(d), decode_choices=False)
              for i, d in logged if i == 0x605]
    rows = _rows(out)
    col = {c: CSV_COLUMNS.index(c) for c in ("mode", "valid", "input_health")}
    assert [(s["MODE"], s["VALID"], s["INPUT_HEALTH"]) for s in status] == [
        (int(r[col["mode"]]), int(r[col["valid"]]), int(r[col["input_health"]])) for r in rows]
    assert [s["COUNTER"] for s in status] == [k % 256 for k in range(len(status))]


def test_the_estimates_are_consistent_with_a_replay_of_the_frames(
        bench_run: dict[str, Any], config: TireforceConfig) -> None:
    out, feeder = bench_run["out"], bench_run["feeder"]
    profile = load_replay_profile(config)
    db = load_estimates_db(config)
    rec: dict[str, list[float]] = {"t": [], "fz": [], "fy": [], "valid": []}

    def on_step(o: EstimatorOutputs) -> None:
        rec["t"].append(o.t_s)
        rec["fz"].append(o.fz_fl_n)
        rec["fy"].append(o.fy_front_n)
        rec["valid"].append(o.valid)

    replay_log(config, profile, db, bench_run["log"], on_step=on_step)
    t_replay = np.asarray(rec["t"])
    valid_replay = np.asarray(rec["valid"], dtype=np.int64)
    rows = _rows(out)
    mono0_s = feeder["mono0_us"] / 1e6
    compared = {"fz_fl": 0, "fy_front": 0}
    for column, bit, key, tolerance in (("fz_fl", VALID_FZ, "fz", 0.01),
                                        ("fy_front", VALID_FY_AXLE, "fy", 0.03)):
        i = CSV_COLUMNS.index(column)
        v = CSV_COLUMNS.index("valid")
        sim_t, live = [], []
        for r in rows:
            s = feeder["sim0_s"] + float(r[0]) - mono0_s  # the daemon's step on the sim clock
            if int(r[v]) & bit and t_replay[0] < s < feeder["sim0_s"] + FEED_S - 0.05:
                sim_t.append(s)
                live.append(float(r[i]))
        ok = valid_replay & bit != 0
        reference = np.interp(sim_t, t_replay[ok], np.asarray(rec[key])[ok])
        error = np.asarray(live) - reference
        rms = math.sqrt(float(np.mean(reference ** 2)))
        assert len(live) > 150, column
        # Measured 0.07 % (Fz1) and 0.5 % (FyF): the steps fall at other times of the
        # frames' cycle than a replay's, the rest is the same pipeline.
        assert math.sqrt(float(np.mean(error ** 2))) < tolerance * rms, column
        compared[column] = len(live)
    assert compared["fy_front"] > 100  # the lane change's turn is in the first 3 s


def test_systemd_notify_ready_watchdog_status_stopping(bench_run: dict[str, Any]) -> None:
    messages, report, out = bench_run["messages"], bench_run["report"], bench_run["out"]
    first_step_us = round(float(_rows(out)[0][0]) * 1e6)
    kinds = [m.split("\n")[0] for _, m in messages]
    assert kinds[0] == "READY=1" and kinds.count("READY=1") == 1
    assert messages[0][0] >= first_step_us  # after the bus was open and the first step ran
    assert kinds[-1] == "STOPPING=1" and messages[-1][0] >= report["sigterm_us"]
    watchdog = [t for t, m in messages if m == "WATCHDOG=1"]
    gaps = [b - a for a, b in itertools.pairwise(watchdog)]
    period = WATCHDOG_USEC // 2
    assert len(watchdog) >= 3 / (period / 1e6)
    assert all(0.9 * period <= g <= 1.3 * period for g in gaps), gaps
    assert sum(1 for k in kinds if k.startswith("STATUS=") and "steps" in k) >= 3
