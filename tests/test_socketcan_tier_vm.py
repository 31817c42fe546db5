"""The SocketCAN tier's VM runner (tests/socketcan_tier.py) against a stand-in for vng: a
guest that never starts is killed (with everything it started) and booted once more with
its console shown, then reported NOT RUN; a guest that starts and hangs fails at the tier's
time limit; a guest's status is the tier's."""

from __future__ import annotations

import importlib.util
import os
import stat
import time
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def tier(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    spec = importlib.util.spec_from_file_location("socketcan_tier_under_test",
                                                  REPO / "tests" / "socketcan_tier.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    results = tmp_path / "results"
    results.mkdir()
    monkeypatch.setattr(module, "RESULTS", results)
    monkeypatch.setattr(module, "BOOT_TIMEOUT_S", 3.0)
    monkeypatch.setattr(module, "VM_TIMEOUT_S", 6.0)
    monkeypatch.setattr(module, "vm_kernel", lambda: tmp_path / "vmlinuz-test")
    monkeypatch.setattr(module, "use_kvm", lambda: False)
    return module


def fake_vng(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, tier: ModuleType,
             body: str) -> Path:
    """A vng that records its arguments and runs BODY (sh) with RESULTS in $results."""
    script = tmp_path / "vng"
    script.write_text(f"#!/bin/sh\nresults={tier.RESULTS}\necho \"$@\" >> {tmp_path}/argv\n"
                      f"{body}\n")
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setattr(tier, "vng", lambda: script)
    return script


def alive(pid: int) -> bool:
    """Running (a zombie left to an init that does not reap is dead)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


def test_a_guest_that_never_starts_is_killed_retried_with_its_console_then_not_run(
        tier: ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # Silent, as qemu stuck in the kernel's boot; its child must die with it.
    fake_vng(tmp_path, monkeypatch, tier,
             f"sleep 600 & echo $! >> {tmp_path}/children\nwait")
    started = time.monotonic()
    assert tier.run_in_vm([], dict(os.environ)) == 0
    assert time.monotonic() - started < 2 * 3.0 + 5
    out = capsys.readouterr().out
    assert out.count("did not boot within") == 2
    assert "NOT RUN" in out
    calls = (tmp_path / "argv").read_text().splitlines()
    assert len(calls) == 2
    assert "--verbose" not in calls[0].split() and "--verbose" in calls[1].split()
    time.sleep(0.2)
    children = [int(x) for x in (tmp_path / "children").read_text().split()]
    assert children and not any(alive(pid) for pid in children)


def test_a_guest_that_starts_then_hangs_fails_at_the_time_limit(
        tier: ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    fake_vng(tmp_path, monkeypatch, tier, "echo 'guest: kernel test, 2 CPUs'\nexec sleep 600")
    started = time.monotonic()
    assert tier.run_in_vm([], dict(os.environ)) == 1
    assert 6.0 <= time.monotonic() - started < 6.0 + 5
    out = capsys.readouterr().out
    assert "vm| guest: kernel test" in out and "ran over" in out
    assert len((tmp_path / "argv").read_text().splitlines()) == 1


@pytest.mark.parametrize("status", [0, 3])
def test_the_guests_status_is_the_tiers(
        tier: ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, status: int) -> None:
    fake_vng(tmp_path, monkeypatch, tier,
             f"echo 'guest: kernel test, 2 CPUs'\necho {status} > $results/status")
    assert tier.run_in_vm([], dict(os.environ)) == status


def test_a_guest_that_starts_then_ends_without_a_status_fails(
        tier: ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fake_vng(tmp_path, monkeypatch, tier, "echo 'guest: kernel test, 2 CPUs'\nexit 0")
    assert tier.run_in_vm([], dict(os.environ)) == 1


def test_a_vm_that_ends_before_its_guest_starts_fails_with_a_stale_status_on_disk(
        tier: ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # vng refusing its arguments is an error of ours, not a machine that cannot boot.
    (tier.RESULTS / "status").write_text("0\n")
    fake_vng(tmp_path, monkeypatch, tier, "echo 'vng: error: unrecognized arguments' >&2\nexit 2")
    assert tier.run_in_vm([], dict(os.environ)) == 1
    out = capsys.readouterr().out
    assert "unrecognized arguments" in out and "NOT RUN" not in out
