"""The daemon's direct udp_multicast paths against python-can's own (the oracle), over a
real multicast group on this host (skipped where multicast cannot loop back here):
``FixedFrames.send_udp``'s datagrams (one ``sendto`` each, or all of a step's in one
``sendmmsg``: ``send_udp_all``) are the messages python-can's bus receives, and
``FrameReader``'s direct drain reads what python-can's bus sent, with its filters, flags,
order and kernel stamps."""

from __future__ import annotations

import socket
import time

import can
import pytest

from tireforce.bus import FixedFrames, open_bus
from tireforce.daemon import rawcan
from tireforce.daemon.reader import FrameReader
from tireforce.logs.frames import FLAG_BRS, FLAG_EXTENDED, FLAG_FD

GROUP = "239.74.163.9"


def _bus(filters: list[dict[str, object]] | None = None) -> can.BusABC:
    try:
        return open_bus("udp_multicast", GROUP, filters=filters)  # type: ignore[arg-type]
    except Exception as exc:  # no multicast here
        pytest.skip(f"udp_multicast cannot be opened here: {exc}")


def _received(bus: can.BusABC, n: int, timeout_s: float = 2.0) -> list[can.Message]:
    out: list[can.Message] = []
    end = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < end:
        msg = bus.recv(0.1)
        if msg is not None:
            out.append(msg)
    return out


@pytest.mark.parametrize("batched", [False, True], ids=["sendto", "sendmmsg"])
def test_send_udp_and_send_udp_all_are_what_python_can_receives(batched: bool) -> None:
    """One ``sendto`` a frame (``send_udp``) or a step's frames in one ``sendmmsg``
    (``send_udp_all``): python-can receives the frames, in order, with their data and flags."""
    frames = [(0x600, bytearray(8)), (0x605, bytearray(8)), (0x610, bytearray(64)),
              (0x18DAF110, bytearray(8))]
    fixed = FixedFrames(frames)
    with _bus() as tx, _bus() as rx:
        end = fixed.udp_end(tx)
        assert end is not None and fixed.udp_end(tx) is end  # one endpoint per bus
        if not _probe(tx, rx):
            pytest.skip("multicast does not loop back on this host")
        for step in range(3):
            for k, (_, buf) in enumerate(frames):
                buf[:] = bytes((step * 13 + k * 5 + j) % 256 for j in range(len(buf)))
            if batched:
                assert fixed.send_udp_all(end) == len(frames)
            else:
                for k in range(len(frames)):
                    fixed.send_udp(end, k)
            got = _received(rx, len(frames))
            assert [(m.arbitration_id, bytes(m.data), m.is_extended_id, m.is_fd,
                     m.bitrate_switch) for m in got] == [
                (aid, bytes(buf), aid > 0x7FF, len(buf) > 8, len(buf) > 8)
                for aid, buf in frames]


@pytest.mark.parametrize("family,host", [(socket.AF_INET, "127.0.0.1"),
                                         (socket.AF_INET6, "::1")])
def test_sockaddr_is_the_kernels_address(family: int, host: str) -> None:
    """The ``msg_name`` of a batch: a receiver sees the datagrams come to its address, and
    the packed sockaddr's port and address read back as Python's."""
    try:
        rx = socket.socket(family, socket.SOCK_DGRAM)
        rx.bind((host, 0))
    except OSError as exc:
        pytest.skip(f"{host} not usable here: {exc}")
    with rx, socket.socket(family, socket.SOCK_DGRAM) as tx:
        dest = rx.getsockname()
        raw = rawcan.sockaddr(family, dest)
        assert len(raw) == (16 if family == socket.AF_INET else 28)
        assert int.from_bytes(raw[2:4], "big") == dest[1]
        at = 4 if family == socket.AF_INET else 8
        assert socket.inet_ntop(family, raw[at:at + (4 if family == socket.AF_INET else 16)]
                                ) == host
        buffers = [bytearray(bytes([k]) * (10 + k)) for k in range(8)]
        batch = rawcan.UdpBatch(tx, buffers, dest)
        assert batch.send() == 8
        buffers[3][0] = 0xEE  # contents change between calls, sizes not
        assert batch.send() == 8
        rx.settimeout(2.0)
        got = [rx.recv(100) for _ in range(16)]
        assert got[:8] == [bytes([k]) * (10 + k) for k in range(8)]
        assert got[8 + 3] == b"\xee" + bytes([3]) * 12


def test_a_full_send_buffer_sends_part_and_tells_how_many() -> None:
    """A receiver that does not read: a batch sends what fits, returns the count and never
    blocks; once read, as many go again (an AF_UNIX datagram pair to its connected peer: its
    datagrams count against the sender's buffer until read, where a UDP receiver's full
    buffer drops them silently)."""
    tx, rx = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    with tx, rx:
        tx.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1)  # the kernel's minimum
        batch = rawcan.UdpBatch(tx, [bytearray(bytes([k]) * 100) for k in range(64)], None)
        t0 = time.monotonic()
        sent = batch.send()
        assert 0 < sent < 64
        assert batch.send() == 0  # still full: nothing, at once
        assert time.monotonic() - t0 < 1.0
        rx.setblocking(False)
        got = []
        while True:
            try:
                got.append(rx.recv(200))
            except BlockingIOError:
                break
        assert got == [bytes([k]) * 100 for k in range(sent)]  # in order, the first ones
        assert batch.send() == sent


def test_a_send_error_other_than_a_full_buffer_raises() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        batch = rawcan.UdpBatch(tx, [bytearray(70000)], ("127.0.0.1", 9))  # over 64 KiB
        with pytest.raises(OSError) as info:
            batch.send()
        assert info.value.errno == 90  # EMSGSIZE


def _probe(tx: can.BusABC, rx: can.BusABC) -> bool:
    tx.send(can.Message(arbitration_id=0x7FF, data=b"probe"))
    return any(m.arbitration_id == 0x7FF for m in _received(rx, 1, 1.0))


def test_the_direct_drain_reads_what_python_can_sent_with_its_filters() -> None:
    filters = [{"can_id": 0x100, "can_mask": 0x7FF, "extended": False},
               {"can_id": 0x101, "can_mask": 0x7FF, "extended": False},
               {"can_id": 0x1ABCDE00, "can_mask": 0x1FFFFFFF, "extended": True}]
    with _bus() as tx:
        reader = FrameReader(lambda: _bus(filters))
        reader.open()
        try:
            assert reader.udp is not None and reader.udp.standard == frozenset({0x100, 0x101})
            std = {"is_extended_id": False}
            sent = [can.Message(arbitration_id=0x100, data=b"\x01\x02", **std),
                    can.Message(arbitration_id=0x200, data=b"\x03", **std),  # filtered out
                    can.Message(arbitration_id=0x100, data=b"\x01", is_extended_id=True),
                    can.Message(arbitration_id=0x1ABCDE00, data=bytes(8), is_extended_id=True),
                    can.Message(arbitration_id=0x101, data=bytes(range(12)), is_fd=True,
                                bitrate_switch=True, **std),
                    can.Message(arbitration_id=0x101, data=b"\xff" * 8, **std)]
            t0 = time.time()
            for msg in sent:
                tx.send(msg)
            time.sleep(0.2)
            assert reader.bus is not None
            reader._drain(reader.bus, reader.fd, 100)
            got: list[tuple[float, int, int, bytes, str]] = []
            reader.take(1e12, got)
            t1 = time.time()
        finally:
            reader.close()
    assert [(aid, flags, data) for _, aid, flags, data, _ in got] == [
        (0x100, 0, b"\x01\x02"), (0x1ABCDE00, FLAG_EXTENDED, bytes(8)),
        (0x101, FLAG_FD | FLAG_BRS, bytes(range(12))), (0x101, 0, b"\xff" * 8)]
    offset_s = time.time() - time.monotonic()
    assert all(t0 - 0.01 <= t + offset_s <= t1 + 0.01 for t, *_ in got)  # kernel stamps
    assert [t for t, *_ in got] == sorted(t for t, *_ in got)
