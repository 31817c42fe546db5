"""The systemd notify protocol against a real AF_UNIX datagram socket the test binds."""

from __future__ import annotations

import errno
import itertools
import logging
import os
import socket
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from tireforce.daemon.notify import Notifier, notify_address

NOTIFY_LOGGER = "tireforce.daemon.notify"


def _receiver(address: str | bytes) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(address)
    sock.settimeout(2.0)
    return sock


def _messages(sock: socket.socket) -> list[dict[str, str]]:
    """Every datagram waiting on ``sock``, each parsed into its assignments."""
    received = []
    sock.setblocking(False)
    try:
        while True:
            data = sock.recv(4096)
            fields = {}
            for line in data.decode().split("\n"):
                key, sep, value = line.partition("=")
                assert sep == "=", f"not an assignment: {line!r}"
                fields[key] = value
            received.append(fields)
    except BlockingIOError:
        pass
    finally:
        sock.settimeout(2.0)
    return received


@pytest.fixture
def path_socket(tmp_path: Path) -> Iterator[tuple[str, socket.socket]]:
    path = str(tmp_path / "notify")
    sock = _receiver(path)
    yield path, sock
    sock.close()


@pytest.fixture
def abstract_socket() -> Iterator[tuple[str, socket.socket]]:
    name = f"tireforce-test-{uuid.uuid4().hex}"
    sock = _receiver(b"\0" + name.encode())
    yield "@" + name, sock
    sock.close()


def _warnings(caplog: pytest.LogCaptureFixture) -> list[logging.LogRecord]:
    return [r for r in caplog.records if r.name == NOTIFY_LOGGER and r.levelno >= logging.WARNING]


@pytest.mark.parametrize("which", ["path_socket", "abstract_socket"])
def test_ready_status_stopping_reach_the_socket(which: str,
                                                request: pytest.FixtureRequest) -> None:
    env_value, sock = request.getfixturevalue(which)
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": env_value})
    assert notifier.enabled
    notifier.ready("bus open on can0")
    notifier.status("1000 steps\n0 lost")  # a newline would start another assignment
    notifier.stopping()
    notifier.close()
    assert _messages(sock) == [
        {"READY": "1", "STATUS": "bus open on can0"},
        {"STATUS": "1000 steps 0 lost"},
        {"STOPPING": "1"},
    ]


def test_ready_without_status(path_socket: tuple[str, socket.socket]) -> None:
    env_value, sock = path_socket
    Notifier.from_environ({"NOTIFY_SOCKET": env_value}).ready()
    assert _messages(sock) == [{"READY": "1"}]


def test_watchdog_interval_is_half_of_watchdog_usec() -> None:
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": "/run/x", "WATCHDOG_USEC": "2000000"})
    assert notifier.watchdog_interval_s == pytest.approx(1.0)


def test_watchdog_pid_of_this_process_keeps_the_watchdog() -> None:
    env = {"NOTIFY_SOCKET": "/run/x", "WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(os.getpid())}
    assert Notifier.from_environ(env).watchdog_interval_s == pytest.approx(0.25)


def test_watchdog_pid_of_another_process_disables_the_watchdog(
        path_socket: tuple[str, socket.socket]) -> None:
    env_value, sock = path_socket
    env = {"NOTIFY_SOCKET": env_value, "WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"}
    notifier = Notifier.from_environ(env, pid=4242)
    assert notifier.enabled
    assert notifier.watchdog_interval_s is None
    notifier.watchdog()
    assert not notifier.watchdog_if_due(0.0)
    notifier.stopping()  # the other notifications still go out
    assert _messages(sock) == [{"STOPPING": "1"}]


@pytest.mark.parametrize("env", [
    {"NOTIFY_SOCKET": "/run/x"},
    {"NOTIFY_SOCKET": "/run/x", "WATCHDOG_USEC": "0"},
    {"NOTIFY_SOCKET": "/run/x", "WATCHDOG_USEC": "soon"},
    {"NOTIFY_SOCKET": "/run/x", "WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "-3"},
    {"WATCHDOG_USEC": "1000000"},  # no socket to ping
])
def test_no_watchdog(env: dict[str, str]) -> None:
    assert Notifier.from_environ(env, pid=7).watchdog_interval_s is None


def test_watchdog_pings_at_the_interval(abstract_socket: tuple[str, socket.socket]) -> None:
    env_value, sock = abstract_socket
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": env_value, "WATCHDOG_USEC": "1000000"})
    assert notifier.watchdog_interval_s == pytest.approx(0.5)
    # A 10 ms step loop over 2.05 s: pings at 0, 0.5, 1.0, 1.5, 2.0 and never in between.
    sent = [t for t in (i * 0.01 for i in range(206)) if notifier.watchdog_if_due(t)]
    assert sent == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0])
    assert _messages(sock) == [{"WATCHDOG": "1"}] * 5


def test_watchdog_pings_in_real_time(path_socket: tuple[str, socket.socket]) -> None:
    """A loop stepping every 5 ms for 0.35 s with a 0.2 s timeout pings every 0.1 s."""
    env_value, sock = path_socket
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": env_value, "WATCHDOG_USEC": "200000"})
    pings = []
    start = time.monotonic()
    while (now := time.monotonic()) - start < 0.35:
        if notifier.watchdog_if_due(now):
            pings.append(now - start)
        time.sleep(0.005)
    arrivals = []
    while True:
        sock.settimeout(0.05)
        try:
            assert sock.recv(64) == b"WATCHDOG=1"
        except TimeoutError:
            break
        arrivals.append(time.monotonic())
    assert len(arrivals) == len(pings)
    assert 3 <= len(pings) <= 4  # at 0, 0.1, 0.2, 0.3 s, less a late one on a loaded machine
    assert all(b - a >= 0.1 for a, b in itertools.pairwise(pings))


def test_watchdog_call_sends_each_time(path_socket: tuple[str, socket.socket]) -> None:
    env_value, sock = path_socket
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": env_value, "WATCHDOG_USEC": "4000000"})
    notifier.watchdog()
    notifier.watchdog()
    assert _messages(sock) == [{"WATCHDOG": "1"}] * 2


def test_without_notify_socket_nothing_happens(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger=NOTIFY_LOGGER)
    for env in ({}, {"NOTIFY_SOCKET": ""}):
        notifier = Notifier.from_environ(env)
        assert not notifier.enabled
        assert notifier.watchdog_interval_s is None
        notifier.ready("x")
        notifier.status("y")
        notifier.watchdog()
        assert not notifier.watchdog_if_due(0.0)
        notifier.stopping()
        notifier.close()
    assert caplog.records == []


def test_unsupported_notify_socket_is_logged_and_off(caplog: pytest.LogCaptureFixture) -> None:
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": "relative/notify"})
    assert not notifier.enabled
    notifier.ready()
    assert len(_warnings(caplog)) == 1


def test_address_forms() -> None:
    assert notify_address("/run/systemd/notify") == "/run/systemd/notify"
    assert notify_address("@name") == b"\0name"
    assert notify_address("@") is None
    assert notify_address("vsock:2:1234") is None


def test_missing_socket_path_is_logged_once(tmp_path: Path,
                                            caplog: pytest.LogCaptureFixture) -> None:
    env = {"NOTIFY_SOCKET": str(tmp_path / "absent"), "WATCHDOG_USEC": "1000000"}
    notifier = Notifier.from_environ(env)
    notifier.ready()
    for step in range(100):
        notifier.watchdog_if_due(step * 1.0)
        notifier.status(f"step {step}")
    notifier.stopping()
    warnings = _warnings(caplog)
    assert len(warnings) == 1
    assert "absent" in warnings[0].getMessage()


def test_closed_receiver_is_logged_once(path_socket: tuple[str, socket.socket],
                                        caplog: pytest.LogCaptureFixture) -> None:
    env_value, sock = path_socket
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": env_value})
    notifier.ready()
    assert _messages(sock) == [{"READY": "1"}]
    sock.close()  # the path stays, nobody listens: ECONNREFUSED
    for _ in range(50):
        notifier.status("still running")
    notifier.stopping()
    assert len(_warnings(caplog)) == 1


def test_a_full_receiver_never_blocks(path_socket: tuple[str, socket.socket],
                                      caplog: pytest.LogCaptureFixture) -> None:
    """A receiver that never reads fills its queue; sends fail at once (EAGAIN), logged once."""
    env_value, _sock = path_socket
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": env_value, "WATCHDOG_USEC": "1000000"})
    start = time.monotonic()
    for _ in range(5000):
        notifier.watchdog()
    assert time.monotonic() - start < 2.0
    warnings = _warnings(caplog)
    assert len(warnings) == 1
    assert f"[Errno {errno.EAGAIN}]" in warnings[0].getMessage()
