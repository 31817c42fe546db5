"""The units in systemd/: `systemd-analyze verify` clean, `security` exposure <= 2.0.

Both checks need ``systemd-analyze`` (Debian package ``systemd``; ``.ci/run`` installs it
where it is missing); without it they are skipped. ``verify`` fails a unit whose
executable does not exist, and the units start ``/opt/tireforce/bin/tireforce``, where a
logger installs tireforce but no test machine does: the test verifies copies in which that
one path is replaced by a stub executable of its own, everything else as shipped.
"""

from __future__ import annotations

import argparse
import configparser
import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

from tireforce.cli import _parser

SYSTEMD_DIR = Path(__file__).resolve().parent.parent / "systemd"
INSTALLED_BINARY = "/opt/tireforce/bin/tireforce"
MAX_EXPOSURE = 2.0
# The tireforce services and the instance each template is checked as.
DAEMON_UNITS = {
    "tireforce.service": "tireforce.service",
    "tireforce@.service": "tireforce@vcan0.service",
    "tireforce-udp-multicast.service": "tireforce-udp-multicast.service",
}
HELPER_UNITS = {"tireforce-vcan@.service": "tireforce-vcan@vcan0.service"}

SYSTEMD_ANALYZE = shutil.which("systemd-analyze")
needs_systemd_analyze = pytest.mark.skipif(
    SYSTEMD_ANALYZE is None,
    reason="systemd-analyze is not installed (Debian package systemd; .ci/run installs it)",
)


def _unit_copies(tmp_path: Path) -> Path:
    """The units (and each template's instance) in ``tmp_path``, ExecStart on a stub."""
    stub = tmp_path / "bin" / "tireforce"
    stub.parent.mkdir()
    stub.write_text("#!/bin/sh\nexit 0\n")
    stub.chmod(0o755)
    units = tmp_path / "units"
    units.mkdir()
    for name, instance in {**DAEMON_UNITS, **HELPER_UNITS}.items():
        text = (SYSTEMD_DIR / name).read_text().replace(INSTALLED_BINARY, str(stub))
        for copy in {name, instance}:
            (units / copy).write_text(text)
    return units


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    assert SYSTEMD_ANALYZE is not None
    return subprocess.run([SYSTEMD_ANALYZE, *args], capture_output=True, text=True,
                          timeout=120, check=False)


@needs_systemd_analyze
@pytest.mark.parametrize(("name", "instance"), sorted({**DAEMON_UNITS, **HELPER_UNITS}.items()))
def test_verify_is_clean(name: str, instance: str, tmp_path: Path) -> None:
    """The unit as shipped (a template as a template) and, for a template, an instance."""
    units = _unit_copies(tmp_path)
    result = _run("verify", "--man=no", *sorted({str(units / name), str(units / instance)}))
    assert result.returncode == 0, result.stderr
    assert result.stdout + result.stderr == ""


@needs_systemd_analyze
@pytest.mark.parametrize("name", sorted(DAEMON_UNITS.values()))
def test_security_exposure_at_most_two(name: str, tmp_path: Path) -> None:
    unit = _unit_copies(tmp_path) / name
    # --threshold= is in tenths (0..100): 20 is an exposure of 2.0.
    result = _run("security", "--offline=true", f"--threshold={round(MAX_EXPOSURE * 10)}",
                  str(unit))
    match = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", result.stdout)
    assert match, result.stdout + result.stderr
    assert float(match.group(1)) <= MAX_EXPOSURE, result.stdout
    assert result.returncode == 0, result.stdout + result.stderr


def _service(name: str) -> dict[str, str]:
    parser = configparser.ConfigParser(strict=False, interpolation=None, delimiters=("=",))
    parser.optionxform = str
    parser.read_string((SYSTEMD_DIR / name).read_text().replace("\\\n", " "))
    return dict(parser["Service"])


@pytest.mark.parametrize("name", sorted(DAEMON_UNITS))
def test_daemon_units_are_notify_services_with_a_watchdog(name: str) -> None:
    service = _service(name)
    assert service["Type"] == "notify"
    assert service["NotifyAccess"] == "main"
    assert service["WatchdogSec"] == "2s"
    assert service["Restart"] == "on-failure"
    assert service["DynamicUser"] == "yes"
    assert service["CapabilityBoundingSet"] == ""
    assert "PrivateNetwork" not in service  # it would hide the CAN interface
    families = set(service["RestrictAddressFamilies"].split())
    ip_families = {"AF_INET", "AF_INET6"}
    if "udp_multicast" in service["ExecStart"]:
        assert families == {"AF_INET", "AF_INET6", "AF_UNIX", "AF_NETLINK"}
    else:
        assert families == {"AF_CAN", "AF_UNIX", "AF_NETLINK"}
        assert not families & ip_families
    assert service["IPAddressDeny"] == "any"


def _run_command(name: str) -> argparse.Namespace:
    """The unit's ExecStart parsed by tireforce's own command line (instance ``vcan0``)."""
    argv = shlex.split(_service(name)["ExecStart"])
    assert argv[0] == INSTALLED_BINARY
    args = [a.replace("%I", "vcan0").replace("%i", "vcan0")
            .replace("${INVOCATION_ID}", "0123456789abcdef0123456789abcdef") for a in argv[1:]]
    parser = _parser()
    return parser.parse_args(args)


@pytest.mark.parametrize("name", sorted(DAEMON_UNITS))
def test_exec_start_is_a_valid_run_command(name: str) -> None:
    args = _run_command(name)
    assert str(args.config).startswith("/etc/tireforce/")
    assert str(args.out_log).startswith("/var/log/tireforce/")  # LogsDirectory=tireforce
    assert str(args.csv).startswith("/var/lib/tireforce/")  # StateDirectory=tireforce


def _networkd(name: str) -> configparser.ConfigParser:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str
    parser.read_string((SYSTEMD_DIR / name).read_text())
    return parser


def test_networkd_files_set_up_can0_and_vcan0() -> None:
    can0 = _networkd("80-tireforce-can0.network")
    assert can0["Match"]["Name"] == "can0"
    assert can0["CAN"]["BitRate"] == "500K"
    netdev = _networkd("80-tireforce-vcan0.netdev")
    assert dict(netdev["NetDev"]) == {"Name": "vcan0", "Kind": "vcan"}
    assert _networkd("80-tireforce-vcan0.network")["Match"]["Name"] == "vcan0"
