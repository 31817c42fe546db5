"""The CLI's main job on the built-in default, and the purity of the estimator core."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import CONFIG, REPO
from tireforce.cli import COMMANDS, _command_of, _parser, main
from tireforce.synthetic import MANOEUVRES


@pytest.mark.parametrize("manoeuvre", sorted(MANOEUVRES))
def test_demo_prints_estimates_beside_truth(manoeuvre: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--config", str(CONFIG), "--synthetic", manoeuvre]) == 0
    out = capsys.readouterr().out
    assert "estimate / truth [N]" in out
    header = next(line for line in out.splitlines() if line.lstrip().startswith("t [s]"))
    for symbol in ("Fx1", "Fx2", "FyF", "FyR", "FxR", "Fz1", "Fz4"):
        assert symbol in header
    summary = out.split("errors over the steps where each output is valid:")[1]
    assert "Fy1" in summary and "NRMSE" in summary


def test_demo_summary_numbers(capsys: pytest.CaptureFixture[str]) -> None:
    """On the steady circle every force converges: the RMS errors are small (the vertical
    forces to 0.5 %: the kalman method's dynamic roll settles on eq. 1-3's steady state to
    first order in the roll angle, tests/test_kalman.py)."""
    assert main(["demo", "--config", str(CONFIG), "--synthetic", "steady_circle"]) == 0
    summary = capsys.readouterr().out.split("NRMSE")[1].strip().splitlines()
    for line in summary:
        symbol, valid, _rms, _max, _truth, nrmse = line.split()
        if symbol.startswith("Fz"):
            assert float(nrmse.rstrip("%")) < 0.5
        assert valid.endswith("%")


def test_demo_rejects_a_bad_interval(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--config", str(CONFIG), "--every", "0"]) == 2
    assert "--every" in capsys.readouterr().err


def test_config_is_required() -> None:
    with pytest.raises(SystemExit) as exc:
        main(["demo"])
    assert exc.value.code == 2


def test_estimator_core_imports_only_numpy_and_the_standard_library() -> None:
    code = (
        "import sys, tireforce.estimator, tireforce.estimator.core;"
        "bad = sorted({m.split('.')[0] for m in sys.modules} & "
        "{'yaml', 'can', 'cantools', 'numpy', 'tqdm', 'matplotlib'});"
        "print(','.join(bad))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert proc.stdout.strip() == ""


def test_the_core_import_path_does_not_import_the_fleet_extra() -> None:
    """`tireforce replay` and the rest need no dask, distributed or pyarrow: only `batch`
    imports them (tireforce[fleet]); the manifest and the hashes neither."""
    code = ("import sys, tireforce.cli, tireforce.replay, tireforce.fleet, "
            "tireforce.fleet.manifest, tireforce.fleet.fingerprint;"
            "print(','.join(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'dask', 'distributed', 'pyarrow', 'duckdb', 'tornado', 'cloudpickle'})))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert proc.stdout.strip() == ""


def test_console_script_runs() -> None:
    proc = subprocess.run([sys.executable, "-m", "tireforce.cli", "--version"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0
    assert proc.stdout.startswith("tireforce ")


def _command_parsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


@pytest.mark.parametrize("command", COMMANDS)
def test_a_command_alone_parses_as_the_whole_parser_does(command: str) -> None:
    """`_parser(command)`, what `main` uses (the other commands' arguments and imports left
    out), has that command's whole parser: the same help, every option."""
    alone = _command_parsers(_parser(command))
    whole = _command_parsers(_parser())
    assert list(alone) == list(whole) == list(COMMANDS)
    assert alone[command].format_help() == whole[command].format_help()
    others = [c for c in COMMANDS if c != command]
    assert all(len(alone[c]._actions) == 2 for c in others)  # -h, --log-level only


@pytest.mark.parametrize(("argv", "command"), [
    (["replay", "x.log", "--config", "c.yaml"], "replay"),
    (["--log-level", "INFO", "batch", "m.csv"], "batch"),
    (["--log-level=DEBUG", "check-config", "a.yaml"], "check-config"),
    (["--version"], ""), (["--help"], ""), ([], ""), (["replya", "x"], ""),
    (["--log-level", "replay"], ""),  # a bad level (argparse says so), not the command
])
def test_the_command_is_found_before_parsing(argv: list[str], command: str) -> None:
    assert _command_of(argv) == command


def test_replay_imports_none_of_the_other_commands(tmp_path: Path) -> None:
    """The whole-process start-up of `tireforce replay` (issue 15): no simulator, numpy,
    daemon service, validation, plots or fleet extra."""
    log = tmp_path / "short.log"
    rav4 = REPO / "tests" / "data" / "toyota_rav4" / "toyota_rav4_2017_comma2k19_seg40.log"
    with rav4.open() as f:
        log.write_text("".join(next(f) for _ in range(2000)))
    code = ("import sys; from tireforce.cli import main;"
            f"status = main(['replay', {str(log)!r}, '--config', "
            f"{str(REPO / 'config' / 'toyota_rav4.yaml')!r}]);"
            "mods = {m for m in sys.modules if m.startswith(('tireforce.sim', "
            "'tireforce.validation', 'tireforce.daemon.service', 'tireforce.demo', "
            "'tireforce.live_demo', 'tireforce.synthetic', 'tireforce.fleet'))};"
            "mods |= {m.split('.')[0] for m in sys.modules} & {'numpy', 'matplotlib', "
            "'dask', 'distributed', 'pyarrow'};"
            "print(status, ','.join(sorted(mods)))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert proc.stdout.splitlines()[-1] == "0 "


def test_without_the_fleet_extra_batch_says_so_and_the_rest_works(tmp_path: Path) -> None:
    """The core install (no tireforce[fleet]): dask, distributed and pyarrow made
    unimportable; `batch` is one line and exit 1, `check-config` and `replay` work."""
    code = ("import sys\n"
            "for name in ('dask', 'distributed', 'pyarrow'): sys.modules[name] = None\n"
            "from tireforce.cli import main\n"
            "sys.exit(main(sys.argv[1:]))\n")
    rav4 = REPO / "config" / "toyota_rav4.yaml"
    batch = subprocess.run([sys.executable, "-c", code, "batch", str(tmp_path / "m.csv"),
                            "--out", str(tmp_path / "out")], capture_output=True, text=True,
                           check=False)
    assert batch.returncode == 1
    assert batch.stderr.startswith("tireforce batch: needs the fleet extra (pip install "
                                   "'tireforce[fleet]')")
    assert len(batch.stderr.splitlines()) == 1
    assert not (tmp_path / "out").exists()
    check = subprocess.run([sys.executable, "-c", code, "check-config", str(rav4)],
                           capture_output=True, text=True, check=False)
    assert check.returncode == 0, check.stderr
    log = tmp_path / "short.log"
    with (REPO / "tests" / "data" / "toyota_rav4"
          / "toyota_rav4_2017_comma2k19_seg40.log").open() as f:
        log.write_text("".join(next(f) for _ in range(2000)))
    replay = subprocess.run([sys.executable, "-c", code, "replay", str(log), "--config",
                             str(rav4), "--csv", str(tmp_path / "out.csv")],
                            capture_output=True, text=True, check=False)
    assert replay.returncode == 0, replay.stderr
    assert (tmp_path / "out.csv").read_text().startswith("t,")
