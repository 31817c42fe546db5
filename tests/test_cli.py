"""The CLI's main job on the built-in default, and the purity of the estimator core."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import CONFIG
from tireforce.cli import main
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
