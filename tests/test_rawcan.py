"""The SocketCAN daemon's pure buffer code, on any host (no AF_CAN needed): the kernel's
``can_frame``/``canfd_frame`` layouts against python-can's own packing, the receive filters,
the batch receive's ``mmsghdr``/``cmsghdr`` layouts, and the decoder's raw-struct handlers
against its ``feed`` (every shipped profile, random payloads): the same values, validity,
times and counts, frame for frame."""

from __future__ import annotations

import contextlib
import random
import struct

import can
import pytest
from can.interfaces.socketcan import utils as sc_utils
from can.interfaces.socketcan.socketcan import build_can_frame

from conftest import REPO
from tireforce.can.input_frames import EXTENDED_KEY, InputDecoder
from tireforce.config import load_config
from tireforce.daemon import rawcan
from tireforce.logs.frames import FLAG_BRS, FLAG_ERROR, FLAG_EXTENDED, FLAG_FD, FLAG_REMOTE
from tireforce.replay import load_replay_profile

CONFIGS = ("tireforce", "tireforce_fd", "toyota_rav4", "tesla_model3_awd", "hyundai_ioniq5_rwd",
           "sedan_rwd_electric", "tireforce_engine")


def test_frames_are_the_kernels_structs_as_python_can_builds_them() -> None:
    rng = random.Random(1)  # noqa: S311
    for _ in range(500):
        fd = rng.random() < 0.5
        ext = rng.random() < 0.5
        n = rng.choice(rawcan.FD_LENGTHS if fd else range(9))
        aid = rng.randrange(1 << 29 if ext else 1 << 11)
        data = bytes(rng.randrange(256) for _ in range(n))
        msg = can.Message(arbitration_id=aid, is_extended_id=ext, is_fd=fd, data=data,
                          bitrate_switch=fd and rng.random() < 0.5)
        flags = (FLAG_EXTENDED if ext else 0) | (FLAG_FD if fd else 0) | (
            FLAG_BRS if msg.bitrate_switch else 0)
        raw = rawcan.build_frame(aid, flags, data)
        oracle = build_can_frame(msg)
        assert bytes(raw[:8 + n]) == oracle[:8 + n]
        assert len(raw) == len(oracle) or (not fd and len(raw) == rawcan.CAN_MTU)
        assert rawcan.parse_frame(raw, len(raw)) == (aid, flags, data)
        assert rawcan.frame_key(raw) == aid | (EXTENDED_KEY if ext else 0)


def test_error_and_remote_frames_parse_with_their_flags() -> None:
    raw = bytearray(rawcan.CAN_MTU)
    struct.pack_into("=I", raw, 0, rawcan.CAN_ERR_FLAG | 0x40)
    raw[4] = 8
    assert rawcan.parse_frame(raw, len(raw))[:2] == (0x40, FLAG_ERROR)
    struct.pack_into("=I", raw, 0, rawcan.CAN_RTR_FLAG | 0x123)
    raw[4] = 0
    assert rawcan.parse_frame(raw, len(raw)) == (0x123, FLAG_REMOTE, b"")


def test_filters_pack_as_python_can_packs_them() -> None:
    filters = [{"can_id": 0x100, "can_mask": 0x7FF, "extended": False},
               {"can_id": 0x18DAF110, "can_mask": 0x1FFFFFFF, "extended": True}]
    assert rawcan.pack_filters(filters) == sc_utils.pack_filters(filters)  # type: ignore[arg-type]
    assert rawcan.pack_filters([]) == b""


def test_batch_layouts_are_cs() -> None:
    """msghdr/mmsghdr/cmsghdr/timeval offsets as glibc's on this machine (LP64 here)."""
    lay = rawcan.LAYOUT
    assert struct.calcsize("P") == 8 or lay.mmsghdr_size == 32
    if struct.calcsize("P") == 8:
        assert (lay.msg_iov, lay.msg_control, lay.msg_controllen, lay.msg_len,
                lay.mmsghdr_size) == (16, 32, 40, 56, 64)
        assert (lay.cmsg_level, lay.cmsg_type, lay.cmsg_data, lay.timeval_usec) == (8, 12, 16, 8)


def test_the_stamp_is_read_from_a_timestamp_cmsg_as_a_float() -> None:
    ctrl = bytearray(rawcan.CONTROL_BYTES)
    lay = rawcan.LAYOUT
    sec, usec = 1_766_300_000, 987_654
    struct.pack_into("Nii", ctrl, 0, lay.cmsg_data + struct.calcsize("ll"),
                     rawcan.SOL_SOCKET, rawcan.SCM_TIMESTAMP)
    struct.pack_into("ll", ctrl, lay.cmsg_data, sec, usec)
    got = rawcan.stamp_us(ctrl)
    assert isinstance(got, float) and got == sec * 1_000_000 + usec
    struct.pack_into("Nii", ctrl, 0, 20, rawcan.SOL_SOCKET, 40)  # not a stamp
    assert rawcan.stamp_us(ctrl) == -1.0


@pytest.mark.parametrize("name", CONFIGS)
def test_raw_handlers_decode_as_feed(name: str) -> None:
    """Random payloads (and each message's real-looking frames with good checksums from
    the simulator where it drives this car) through both paths of two decoders: the same
    result per frame, the same values, validity and counts."""
    config = load_config(REPO / "config" / f"{name}.yaml")
    profile = load_replay_profile(config)
    a = InputDecoder(profile, config.vehicle)
    b = InputDecoder(profile, config.vehicle)
    a.buses = b.buses = None  # one channel, as the raw path (one bus)
    a.channel = b.channel = None
    rng = random.Random(7)  # noqa: S311
    frames = []
    for key, dec in a.messages.items():
        aid = key & ~EXTENDED_KEY
        flags = FLAG_EXTENDED if key & EXTENDED_KEY else 0
        for _ in range(300):
            n = dec.length if rng.random() < 0.9 else rng.choice((0, 4, 7, 8, 12, 64))
            data = bytes(rng.randrange(256) for _ in range(n))
            if n > 8:
                flags |= FLAG_FD
            frames.append((aid, flags, data))
    with contextlib.suppress(Exception):  # a car the simulator does not drive: random only
        from tireforce.sim import simulate
        frames += [(fid, fl, bytes(d)) for _, fid, fl, d, _ in
                   simulate("damped_sine", config, seed=1).frames[:3000]]
    rng.shuffle(frames)
    handlers = b.raw_handlers
    for k, (aid, flags, data) in enumerate(frames):
        t = 0.001 * k
        raw = rawcan.build_frame(aid, flags, data)
        want = a.feed(t, aid, flags, data)
        handler = handlers.get(float(rawcan.frame_key(raw)))
        got = handler(t, raw) if handler is not None else b.feed(t, aid, flags, data)
        assert got == want, (hex(aid), data.hex())
    for slot_a, slot_b in zip(a.slots.values(), b.slots.values(), strict=True):
        assert (slot_a.value == slot_b.value or (slot_a.value != slot_a.value
                and slot_b.value != slot_b.value)), slot_a.name
        assert (slot_a.t, slot_a.ok, slot_a.changed) == (slot_b.t, slot_b.ok, slot_b.changed)
    assert a.summary() == b.summary()
    for dec_a, dec_b in zip(a.messages.values(), b.messages.values(), strict=True):
        assert dec_a.last_counter == dec_b.last_counter and dec_a.good == dec_b.good
