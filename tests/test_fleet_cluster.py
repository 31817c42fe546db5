"""``tireforce batch`` on worker processes: an existing cluster (``dask scheduler`` and
``dask worker`` started as separate processes, on 127.0.0.1 only, with timeouts and
cleanup) through ``--scheduler``, and the default ``LocalCluster``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("distributed", reason="the fleet extra (make installs it)")
import pyarrow.parquet as pq

from tireforce.cli import main
from tireforce.fleet.summary import SUMMARY_FILE

REPO = Path(__file__).resolve().parent.parent
RAV4_LOG = REPO / "tests" / "data" / "toyota_rav4" / "toyota_rav4_2017_comma2k19_seg40.log"
RAV4_CONFIG = REPO / "config" / "toyota_rav4.yaml"
DASK = Path(sys.executable).parent / "dask"
START_TIMEOUT_S = 90.0


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two pieces of the RAV4 log and a file that is no log, with their manifest."""
    root = tmp_path_factory.mktemp("logs")
    lines = RAV4_LOG.read_text().splitlines(keepends=True)
    (root / "a.log").write_text("".join(lines[:15_000]))
    (root / "b.log").write_text("".join(lines[15_000:30_000]))
    (root / "c.log").write_text("\x00\x01 binary\n")
    manifest = root / "manifest.csv"
    manifest.write_text(f"log,config\n*.log,{RAV4_CONFIG}\n")
    return manifest


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)  # dask's own clean shutdown
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The address of a `dask scheduler` with one `dask worker` (one process, one thread),
    both on 127.0.0.1 (free ports, the HTTP endpoints too)."""
    tmp = tmp_path_factory.mktemp("cluster")
    file = tmp / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs: list[subprocess.Popen[bytes]] = []
    try:
        procs.append(subprocess.Popen(
            [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(file),
             "--idle-timeout", "600"],
            stdout=subprocess.DEVNULL, stderr=(tmp / "scheduler.err").open("wb"), env=env))
        deadline = time.monotonic() + START_TIMEOUT_S
        while not file.exists() or not file.read_text().strip():
            assert time.monotonic() < deadline, (tmp / "scheduler.err").read_text()
            assert procs[0].poll() is None, (tmp / "scheduler.err").read_text()
            time.sleep(0.2)
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(
            [str(DASK), "worker", "--scheduler-file", str(file), "--host", "127.0.0.1",
             "--nworkers", "1", "--nthreads", "1", "--dashboard-address", "127.0.0.1:0",
             "--death-timeout", "60"],
            stdout=subprocess.DEVNULL, stderr=(tmp / "worker.err").open("wb"), env=env,
            cwd=tmp))  # another working directory than the client's
        from distributed import Client

        with Client(address, timeout=START_TIMEOUT_S) as client:
            client.wait_for_workers(1, timeout=START_TIMEOUT_S)
            workers = client.scheduler_info()["workers"]
            assert all(w.startswith("tcp://127.0.0.1:") for w in workers)
        yield address
    finally:
        for proc in reversed(procs):
            _stop(proc)


def test_batch_on_an_existing_scheduler_and_its_worker_processes(
        logs: Path, scheduler: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["batch", str(logs), "--out", str(out), "--scheduler", scheduler]) == 3
    printed = capsys.readouterr().out
    assert "3 logs: 3 replayed (failed 1, ok 2)" in printed
    rows = {r["drive"]: r for r in pq.read_table(out / SUMMARY_FILE).to_pylist()}
    assert rows["a"]["status"] == rows["b"]["status"] == "ok"
    assert rows["c"]["status"] == "failed" and rows["c"]["error"]
    assert rows["a"]["frames"] == rows["b"]["frames"] == 15_000
    worker_pid = int(rows["a"]["worker"].rsplit(":", 1)[1])
    assert worker_pid != os.getpid()  # replayed in the worker process
    steps = pq.read_table(out / "estimates", columns=["t"]).num_rows
    assert steps == rows["a"]["steps"] + rows["b"]["steps"]
    # the second batch: nothing to do but the failed log (exit 3 again: it still fails)
    assert main(["batch", str(logs), "--out", str(out), "--scheduler", scheduler]) == 3
    assert "3 logs: 1 replayed (failed 1), 2 up to date" in capsys.readouterr().out


def test_an_unreachable_scheduler_is_one_line_and_exit_1(
        logs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("tireforce.fleet.batch.CONNECT_TIMEOUT_S", 2.0)
    port = _free_port()
    assert main(["batch", str(logs), "--out", str(tmp_path / "out"),
                 "--scheduler", f"tcp://127.0.0.1:{port}"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("tireforce batch: ") and len(err.splitlines()) == 1


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def test_batch_on_the_default_local_cluster_as_a_process(logs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    manifest = tmp_path / "ok.csv"
    manifest.write_text(f"log,config\n{logs.parent}/[ab].log,{RAV4_CONFIG}\n")
    with subprocess.Popen(
            [sys.executable, "-m", "tireforce.cli", "batch", str(manifest), "--out", str(out),
             "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True) as proc:
        try:
            stdout, stderr = proc.communicate(timeout=300)
        finally:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert stderr == ""  # no progress bar off a terminal, no cluster chatter
    assert stdout.startswith("2 logs: 2 replayed (ok 2), 0 up to date")
    rows = pq.read_table(out / SUMMARY_FILE).to_pylist()
    assert {r["status"] for r in rows} == {"ok"}
    assert all(int(r["worker"].rsplit(":", 1)[1]) != proc.pid for r in rows)
