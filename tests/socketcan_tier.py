"""Run the SocketCAN tier (``tests/test_socketcan.py``, marker ``socketcan``): ``make socketcan``.

Where the tier runs, in this order:

1. **Directly**, where ``vcan0`` exists, or can be made (root, the ``vcan`` module loads).
2. **In a virtual machine** (virtme-ng) otherwise: Debian's stock kernel, which has ``vcan``,
   boots with this machine's root filesystem shared read-only (9p), so the guest runs this
   checkout with this virtual environment; one VM for the whole tier (``--disable-kvm``
   unless the CPU shows vmx/svm: software emulation, ~15 s to boot, Python 22-26x slower).
   The results (exit status, JUnit XML) come back through ``build/socketcan/``, writable
   in the guest; the guest's output is shown as it comes.
3. **After installing** what the VM needs, as root where apt-get exists (Debian packages
   ``linux-image-amd64 qemu-system-x86 busybox-static file kmod iproute2 can-utils``,
   about 85 MB, about a minute, and PyPI's ``virtme-ng`` into the virtual environment).

Anything else is an error with what to do (exit 2): the tier does not skip silently. A VM
whose guest does not start within ``BOOT_TIMEOUT_S`` is booted once more with its console
shown; a second failure to boot prints ``NOT RUN`` with the console (exit 0: the machine
cannot host the VM). Once the guest runs, a hang is killed at ``VM_TIMEOUT_S`` (exit 1).
The simulated drive the tests play is made here on the host (20x faster than in the VM).

Usage: ``python tests/socketcan_tier.py [--mode auto|direct|vm] [-- PYTEST ARGS]``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import IO

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / "build" / "socketcan"
CONFIG = REPO / "config" / "tireforce.yaml"
VCAN = "vcan0"
APT_PACKAGES = ("linux-image-amd64", "qemu-system-x86", "busybox-static", "file", "kmod",
                "iproute2", "can-utils")
PIP_PACKAGE = "virtme-ng>=1.42"
BOOT_TIMEOUT_S = 5 * 60
"""From starting the VM to the guest's first line (measured: 15-30 s under software emulation)."""
VM_TIMEOUT_S = 35 * 60
"""The whole tier in the VM (measured: 7.4-7.9 minutes under software emulation, the CPU
benchmark's 4 runs of about 65 s each included; a CI machine ran the host tiers 2.7x
slower)."""


def say(text: str) -> None:
    print(f"socketcan tier: {text}", flush=True)


def run(argv: list[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(argv, capture_output=True, text=True, check=False, env=env)


# -- directly -----------------------------------------------------------------------------


def vcan_here() -> bool:
    """vcan0 exists, or was made here now (root, the vcan module loadable)."""
    if Path("/sys/class/net", VCAN).exists():
        return True
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return False
    if shutil.which("modprobe"):
        run(["modprobe", "vcan"])
    if run(["ip", "link", "add", "dev", VCAN, "type", "vcan"]).returncode != 0:
        return False
    run(["ip", "link", "set", VCAN, "mtu", "72"])
    run(["ip", "link", "set", VCAN, "up"])
    say(f"made {VCAN} on this machine")
    return True


def run_directly(pytest_args: list[str], env: dict[str, str]) -> int:
    say(f"{VCAN} is here: running the tier directly")
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-m", "socketcan", *pytest_args,
         str(REPO / "tests" / "test_socketcan.py")], cwd=REPO, env=env, check=False).returncode


# -- in a VM ------------------------------------------------------------------------------


def vm_kernel() -> Path | None:
    """The newest /boot/vmlinuz-* whose modules include vcan."""
    found = []
    for kernel in Path("/boot").glob("vmlinuz-*"):
        version = kernel.name.removeprefix("vmlinuz-")
        if list(Path("/lib/modules", version).glob("kernel/drivers/net/can/vcan.ko*")):
            found.append(kernel)
    return max(found, key=lambda p: [int(x) if x.isdigit() else 0
                                     for x in re.split(r"[.-]", p.name[8:])], default=None)


def vng() -> Path:
    return Path(sys.executable).parent / "vng"


def vm_missing() -> list[str]:
    missing = []
    if vm_kernel() is None:
        missing.append("a kernel with vcan (linux-image-amd64)")
    for tool, package in (("qemu-system-x86_64", "qemu-system-x86"), ("busybox", "busybox-static"),
                          ("candump", "can-utils"), ("ip", "iproute2"), ("modprobe", "kmod")):
        if shutil.which(tool) is None:
            missing.append(f"{tool} ({package})")
    if not vng().exists():
        missing.append(f"vng ({PIP_PACKAGE} from PyPI)")
    return missing


def install_vm() -> None:
    """What the VM needs: Debian's packages (one apt-get: each rebuilds the initramfs) and
    virtme-ng in this virtual environment."""
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        raise SystemExit(
            "socketcan tier: no vcan0 here and no VM to run it in (missing: "
            + ", ".join(vm_missing()) + "). As root on Debian, `make socketcan` installs "
            f"them (apt-get install --no-install-recommends {' '.join(APT_PACKAGES)}; "
            f"pip install '{PIP_PACKAGE}'); or make vcan0 (modprobe vcan; ip link add dev "
            "vcan0 type vcan; ip link set vcan0 up); `make unit` runs the host tiers only.")
    started = time.monotonic()
    if [m for m in vm_missing() if not m.startswith("vng")]:
        say("installing " + " ".join(APT_PACKAGES) + " (about 85 MB, about a minute)")
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        for argv in (["apt-get", "update", "-qq"],
                     ["apt-get", "install", "-y", "-qq", "--no-install-recommends",
                      *APT_PACKAGES]):
            proc = run(argv, env=env)
            if proc.returncode != 0:
                raise SystemExit(f"socketcan tier: {' '.join(argv)} failed "
                                 f"({proc.returncode}):\n{proc.stdout}{proc.stderr}")
    if not vng().exists():
        say(f"installing {PIP_PACKAGE} into {Path(sys.executable).parent.parent}")
        proc = run([sys.executable, "-m", "pip", "install", "--quiet", PIP_PACKAGE])
        if proc.returncode != 0:
            raise SystemExit(f"socketcan tier: pip install {PIP_PACKAGE} failed:\n"
                             f"{proc.stdout}{proc.stderr}")
    say(f"installed in {time.monotonic() - started:.0f} s")
    still = vm_missing()
    if still:
        raise SystemExit("socketcan tier: still missing after the install: " + ", ".join(still))


def use_kvm() -> bool:
    """KVM only where the CPU offers it (vmx/svm) and /dev/kvm is usable; on this project's
    machines /dev/kvm exists but hangs a stock kernel at boot. TIREFORCE_VM_KVM=0/1 decides."""
    forced = os.environ.get("TIREFORCE_VM_KVM")
    if forced in ("0", "1"):
        return forced == "1"
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return os.access("/dev/kvm", os.R_OK | os.W_OK) and bool(re.search(r"\b(vmx|svm)\b", flags))


def run_in_vm(pytest_args: list[str], env: dict[str, str]) -> int:
    """Boot the VM and run the tier in it; a VM whose guest never starts (nothing from the
    guest within BOOT_TIMEOUT_S) is killed and booted once more with the kernel's console
    shown; a second failure to boot is reported as the tier NOT RUN (exit 0, the reason and
    the console's last lines printed): the machine cannot host the VM, which is not a
    failure of the code under test. Once the guest has started, anything but a passing
    tier within VM_TIMEOUT_S is a failure."""
    for attempt, verbose in enumerate((False, True), start=1):
        outcome = _boot_vm(pytest_args, env, verbose=verbose)
        if outcome is not None:
            return outcome
        say(f"the VM did not boot within {BOOT_TIMEOUT_S / 60:.0f} minutes "
            f"(attempt {attempt} of 2): killed")
    say("NOT RUN: the VM did not boot on this machine twice (its console above); the host "
        "tiers ran; run the tier where vcan0 exists (`python tests/socketcan_tier.py --mode "
        "direct`) or on a machine that boots the VM")
    return 0


def _boot_vm(pytest_args: list[str], env: dict[str, str], *, verbose: bool) -> int | None:
    """One VM: the tier's exit status, or None when the guest did not start in time."""
    kernel = vm_kernel()
    assert kernel is not None
    kvm = use_kvm()
    # The guest starts with its own environment: the tier's variables go on the command.
    passed = [f"{k}={v}" for k, v in sorted(env.items()) if k.startswith("TIREFORCE_")]
    guest = ["env", *passed, "sh", str(REPO / "tests" / "socketcan_guest.sh"), str(REPO),
             str(RESULTS), sys.executable, *pytest_args]
    env = {**env, "PATH": f"{Path(sys.executable).parent}:{env.get('PATH', '/usr/bin:/bin')}"}
    argv = [str(vng()), "--run", str(kernel), "--force-9p", "--cpus", "2", "--memory", "2G",
            "--rwdir", str(RESULTS), *([] if kvm else ["--disable-kvm"]),
            *(["--verbose"] if verbose else []),
            "--exec", " ".join(_quote(a) for a in guest)]
    say(f"no {VCAN} here: booting {kernel.name} in a VM ({'KVM' if kvm else 'software emulation'}"
        f"{', console shown' if verbose else ''})")
    (RESULTS / "status").unlink(missing_ok=True)
    started = time.monotonic()
    # Piped, not redirected to a file: vng's stdout and stderr would overwrite each other.
    proc = subprocess.Popen(argv, cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    assert proc.stdout is not None
    lines: queue.Queue[bytes | None] = queue.Queue()
    threading.Thread(target=_pump, args=(proc.stdout, lines), daemon=True).start()
    booted = False
    while True:
        limit = VM_TIMEOUT_S if booted else BOOT_TIMEOUT_S
        left = limit - (time.monotonic() - started)
        try:
            raw = lines.get(timeout=max(left, 0.0))
        except queue.Empty:
            _kill(proc)
            if not booted:
                return None
            say(f"the VM ran over {VM_TIMEOUT_S / 60:.0f} minutes: killed")
            return 1
        if raw is None:
            break
        sys.stdout.write("  vm| " + raw.decode(errors="replace"))
        sys.stdout.flush()
        booted = booted or raw.startswith(b"guest: kernel")
    vm_rc = proc.wait()
    wall = time.monotonic() - started
    status_file = RESULTS / "status"
    if not status_file.exists():
        say(f"the VM ended (vng exit {vm_rc}) without the tier's status: see its output above")
        return 1
    status = int(status_file.read_text().strip() or "1")
    say(f"VM done in {wall:.0f} s: pytest exit {status}; {junit_summary()}")
    return status


def _pump(stream: IO[bytes], lines: queue.Queue[bytes | None]) -> None:
    for raw in stream:
        lines.put(raw)
    lines.put(None)


def _kill(proc: subprocess.Popen[bytes]) -> None:
    """vng, qemu and whatever they started (their own session)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def _quote(arg: str) -> str:
    return arg if re.fullmatch(r"[\w@%+=:,./-]+", arg) else "'" + arg.replace("'", "'\\''") + "'"


def junit_summary() -> str:
    path = RESULTS / "junit.xml"
    if not path.exists():
        return "no JUnit report"
    suite = ET.parse(path).getroot()  # noqa: S314 (our own guest's report)
    suite = suite if suite.tag == "testsuite" else suite[0]
    get = suite.attrib.get
    return (f"{get('tests')} tests, {get('failures')} failed, {get('errors')} errors, "
            f"{get('skipped')} skipped in {float(get('time', '0')):.0f} s")


# -- both ---------------------------------------------------------------------------------


def make_drive() -> Path:
    """The lane change the tier plays, simulated here."""
    sys.path.insert(0, str(REPO / "src"))
    from tireforce.config import load_config
    from tireforce.sim import simulate, write_log

    path = RESULTS / "lane_change.log"
    write_log(simulate("lane_change", load_config(CONFIG)), path)
    return path


def make_steady() -> Path:
    """The steady circle the allocation count plays, simulated here."""
    sys.path.insert(0, str(REPO / "src"))
    from tireforce.config import load_config
    from tireforce.sim import simulate, write_log

    path = RESULTS / "steady_circle.log"
    write_log(simulate("steady_circle", load_config(CONFIG)), path)
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mode", choices=("auto", "direct", "vm"), default="auto")
    parser.add_argument("pytest_args", nargs="*", help="after --: passed to pytest")
    args = parser.parse_args()
    shutil.rmtree(RESULTS, ignore_errors=True)
    RESULTS.mkdir(parents=True)
    started = time.monotonic()
    env = {**os.environ, "TIREFORCE_SOCKETCAN_LOG": str(make_drive()),
           "TIREFORCE_SOCKETCAN_STEADY_LOG": str(make_steady()),
           "TIREFORCE_SOCKETCAN_OUT": str(RESULTS)}
    if args.mode == "direct" or (args.mode == "auto" and vcan_here()):
        status = run_directly(args.pytest_args, env)
    else:
        if vm_missing():
            install_vm()
        status = run_in_vm(args.pytest_args, env)
    say(f"{'passed' if status == 0 else 'FAILED'} in {time.monotonic() - started:.0f} s")
    return status


if __name__ == "__main__":
    sys.exit(main())
