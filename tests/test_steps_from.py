"""``tireforce replay --steps-from RUN.csv``: its errors, one line each, exit 2. (That a
live run's in-log replayed so gives its CSV and frames again: tests/test_daemon.py over
python-can's virtual bus, tests/test_socketcan.py on vcan0.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import CONFIG
from tireforce.cli import main
from tireforce.replay import CSV_HEADER, read_step_times

ROW = ("1.000000" + ",0.000" * 11 + ",0,0,1024" + ",0.000" * 5 + ",1600.00,0.00" + ",0.0" * 6
       + ",0" + ",0.000" * 6 + "\n")


def test_the_times_and_bus_faults_are_read(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    path.write_text(CSV_HEADER + ROW + ROW.replace("1.000000", "1.010000").replace(
        ",1024,", ",0,"))
    assert read_step_times(path) == ([1.0, 1.01], [True, False])


@pytest.mark.parametrize(("text", "where", "rule"), [
    ("t,fx_fl\n1,2\n", "", "not a CSV of replay's columns (tireforce run --csv)"),
    (CSV_HEADER + ROW + ROW, ":3", "t 1.000000 not after 1.000000"),
    (CSV_HEADER + "1.0,2\n", ":2", "2 fields, not 35"),
    (CSV_HEADER + ROW.replace("1.000000", "x"), ":2", "could not convert string to float"),
    (CSV_HEADER + ROW.replace("1.000000", "inf"), ":2", "t inf is not finite"),
    (CSV_HEADER + ROW.replace("1.000000", "nan"), ":2", "t nan is not finite"),
    (CSV_HEADER, "", "(rows): no steps"),
])
def test_a_bad_steps_file_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                             text: str, where: str, rule: str) -> None:
    path = tmp_path / "run.csv"
    path.write_text(text)
    (tmp_path / "in.log").write_text("(1.000000) can0 130#0000000000000000\n")
    assert main(["replay", str(tmp_path / "in.log"), "--config", str(CONFIG),
                 "--steps-from", str(path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{path}{where}: --steps-from: ")
    assert rule in lines[0]


def test_steps_from_takes_one_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "run.csv"
    path.write_text(CSV_HEADER + ROW)
    assert main(["replay", str(path), str(path), "--config", str(CONFIG),
                 "--steps-from", str(path)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"tireforce replay: --steps-from: {path}: takes one log (the run's --in-log)")


def test_steps_that_end_before_the_log_are_not_its_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "run.csv"
    path.write_text(CSV_HEADER + ROW)
    log = tmp_path / "in.log"
    log.write_text("".join(f"({0.5 + 0.01 * k:.6f}) can0 130#0000000000000000\n"
                           for k in range(100)))  # 0.5 .. 1.49 s: 49 after the step at 1 s
    assert main(["replay", str(log), "--config", str(CONFIG), "--steps-from", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == (
        f"tireforce replay: {log}: 49 frames after the last step of --steps-from {path} "
        "(fed, never stepped): the steps are not this log's run")
    assert err[1] == (f"tireforce replay: {log}: nothing estimated: all 100 frames of the "
                      "profile's messages were rejected")  # zeros: a bad CRC-8, also said


@pytest.mark.parametrize(("argv", "line"), [
    (["replay", "{log}", "--csv", "{log}"],
     "tireforce replay: --csv: {log}: the same file as LOG {log}"),
    (["replay", "{log}", "--csv", "{d}/x", "--out-log", "{d}/x"],
     "tireforce replay: --out-log: {d}/x: the same file as --csv"),
    (["run", "--interface", "virtual", "--channel", "x", "--csv", "{d}/x", "--in-log", "{d}/x"],
     "tireforce run: --in-log: {d}/x: the same file as --csv"),
])
def test_an_output_on_an_input_or_another_output_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], line: str) -> None:
    log = tmp_path / "in.log"
    log.write_text("(1.000000) can0 130#0000000000000000\n")
    before = log.read_text()
    args = [a.format(log=log, d=tmp_path) for a in argv] + ["--config", str(CONFIG)]
    assert main(args) == 2
    assert capsys.readouterr().err.strip() == line.format(log=log, d=tmp_path)
    assert log.read_text() == before and not (tmp_path / "x").exists()
