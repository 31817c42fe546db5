"""SIGTERM at random moments, shortened (``benchmarks/sigterm_trials.py``: 50 + 50 by
default): ``tireforce replay`` exits 0 with complete outputs that match its summary, saying
it was stopped (or finished before the signal), ``tireforce run`` on udp_multicast in a
private network namespace exits 0 (3 when stopped before any output was valid: nothing
estimated) with a CSV, out-log and in-log complete and matching its
counts."""

from __future__ import annotations

import random
import shutil
import subprocess
from pathlib import Path
from types import ModuleType

import pytest

from conftest import load_benchmark


def _trials_module() -> ModuleType:
    return load_benchmark("sigterm_trials")


def test_replay_stops_on_sigterm_with_complete_outputs(tmp_path: Path) -> None:
    trials = _trials_module()
    results = trials.replay_trials(4, random.Random(7),  # noqa: S311
                                   tmp_path, log_seconds=80.0)
    assert len(results) == 5
    assert [t["problems"] for t in results] == [[]] * 5
    stopped = [t for t in results[1:] if t["stopped"]]
    assert all(t["rc"] == 0 for t in results[1:])
    assert stopped and all(t["steps"] < results[0]["steps"] for t in stopped)


def test_the_daemon_stops_on_sigterm_with_complete_outputs(tmp_path: Path) -> None:
    trials = _trials_module()
    unshare = shutil.which("unshare")
    if unshare is None or subprocess.run([unshare, "-n", "true"], check=False).returncode:
        pytest.skip("cannot create a network namespace (unshare -n: needs root)")
    results = trials.daemon_trials(4, 7, tmp_path, 1.5)
    assert len(results) == 5  # the last: SIGTERM while it starts (its outputs made)
    assert [t["problems"] for t in results] == [[]] * 5
    # exit 0, or 3 (documented: nothing estimated) for a stop before any output was valid
    assert all(t["rc"] == (3 if t["nothing"] else 0) for t in results)
    assert all(t["steps"] >= 1 for t in results)
    assert sum(t["fed"] for t in results) > 0
