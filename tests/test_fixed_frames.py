"""``bus.FixedFrames``: the estimate frames' SocketCAN structs built once, checked against
python-can's ``build_can_frame`` (the oracle) and sent over a datagram socket pair (this
kernel has no AF_CAN; the SocketCAN tier sends them on a real vcan0)."""

from __future__ import annotations

import errno
import socket
import uuid

import can
import pytest
from can.interfaces.socketcan.socketcan import build_can_frame
from hypothesis import given
from hypothesis import strategies as st

from tireforce.bus import FD_LENGTHS, FixedFrames, open_bus

FRAMES = [(0x600, 8), (0x605, 4), (0x1ABCDE00, 8), (0x610, 48), (0x18FF0000, 64), (0x7FF, 0)]


@given(st.lists(st.binary(min_size=64, max_size=64), min_size=len(FRAMES),
                max_size=len(FRAMES)))
def test_the_structs_are_python_cans(payloads: list[bytes]) -> None:
    frames = [(aid, bytearray(n)) for aid, n in FRAMES]
    fixed = FixedFrames(frames)
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    with a, b:
        for i, ((_, buf), payload) in enumerate(zip(frames, payloads, strict=True)):
            buf[:] = payload[:len(buf)]  # the encoder fills its buffer in place
            fixed.send_raw(a, i, 0.1)
            assert b.recv(100) == build_can_frame(fixed.messages[i])
            assert bytes(fixed.messages[i].data) == bytes(buf)


def test_a_full_queue_times_out_and_errors_carry_their_errno() -> None:
    fixed = FixedFrames([(0x600, bytearray(8))])
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    with a, b:
        a.setblocking(False)
        with pytest.raises(BlockingIOError):
            while True:
                a.send(bytes(16))
        a.setblocking(True)
        with pytest.raises(can.CanOperationError, match="Transmit buffer full"):
            fixed.send_raw(a, 0, 0.01)
    c, d = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    d.close()
    with c, pytest.raises(can.CanOperationError) as err:
        fixed.send_raw(c, 0, 0.01)
    assert err.value.error_code in (errno.ECONNREFUSED, errno.ENOTCONN, errno.EPIPE)


def test_other_buses_get_python_cans_send_of_the_same_buffers() -> None:
    buf = bytearray(48)
    fixed = FixedFrames([(0x610, buf)])
    channel = f"fixed-{uuid.uuid4().hex[:8]}"
    with open_bus("virtual", channel) as tx, open_bus("virtual", channel) as rx:
        buf[:] = bytes(range(48))
        fixed.send(tx, 0, 0.1)
        msg = rx.recv(1.0)
    assert msg is not None and msg.is_fd and msg.bitrate_switch
    assert bytes(msg.data) == bytes(range(48))


@pytest.mark.parametrize("frame", [(0x600, 9), (0x600, 65), (0x20000000, 8), (-1, 8)])
def test_what_is_no_can_frame_is_refused(frame: tuple[int, int]) -> None:
    assert frame[1] not in FD_LENGTHS or frame[0] < 0 or frame[0] > 0x1FFFFFFF
    with pytest.raises(ValueError, match="not a CAN frame"):
        FixedFrames([(frame[0], bytearray(frame[1]))])
