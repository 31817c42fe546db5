"""The daemon's direct udp_multicast paths against python-can's own (the oracle), over a
real multicast group on this host (skipped where multicast cannot loop back here):
``FixedFrames.send_udp``'s datagrams are the messages python-can's bus receives, and
``FrameReader``'s direct drain reads what python-can's bus sent, with its filters, flags,
order and kernel stamps."""

from __future__ import annotations

import time

import can
import pytest

from tireforce.bus import FixedFrames, open_bus, udp_endpoint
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


def test_send_udp_is_what_python_can_receives() -> None:
    frames = [(0x600, bytearray(8)), (0x605, bytearray(8)), (0x610, bytearray(64)),
              (0x18DAF110, bytearray(8))]
    fixed = FixedFrames(frames)
    with _bus() as tx, _bus() as rx:
        end = udp_endpoint(tx)
        assert end is not None
        if not _probe(tx, rx):
            pytest.skip("multicast does not loop back on this host")
        for step in range(3):
            for k, (_, buf) in enumerate(frames):
                buf[:] = bytes((step * 31 + k * 7 + j) % 256 for j in range(len(buf)))
                fixed.send_udp(end, k)
            got = _received(rx, len(frames))
            assert [(m.arbitration_id, bytes(m.data), m.is_extended_id, m.is_fd,
                     m.bitrate_switch) for m in got] == [
                (aid, bytes(buf), aid > 0x7FF, len(buf) > 8, len(buf) > 8)
                for aid, buf in frames]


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
