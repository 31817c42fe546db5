"""``tireforce replay --steps-from RUN.csv``: its errors, one line each, exit 2. (That a
live run's in-log replayed so gives its CSV and frames again: tests/test_daemon.py over
python-can's virtual bus, tests/test_socketcan.py on vcan0.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import CONFIG
from tireforce.cli import main
from tireforce.replay import CSV_HEADER, read_step_times

ROW = "1.000000" + ",0.000" * 11 + ",0,0,1024" + ",0.000" * 5 + "\n"


def test_the_times_and_bus_faults_are_read(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    path.write_text(CSV_HEADER + ROW + ROW.replace("1.000000", "1.010000").replace(
        ",1024,", ",0,"))
    assert read_step_times(path) == ([1.0, 1.01], [True, False])


@pytest.mark.parametrize(("text", "where", "rule"), [
    ("t,fx_fl\n1,2\n", "", "not a CSV of replay's columns (tireforce run --csv)"),
    (CSV_HEADER + ROW + ROW, ":3", "t 1.000000 not after 1.000000"),
    (CSV_HEADER + "1.0,2\n", ":2", "2 fields, not 20"),
    (CSV_HEADER + ROW.replace("1.000000", "x"), ":2", "could not convert string to float"),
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
