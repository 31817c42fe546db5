"""Writing candump ``-L`` logs, through python-can's writer."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import can

from tireforce.bus import frame_to_message
from tireforce.logs.frames import LogFrame


class CandumpWriter:
    """Frames as a candump ``-L`` log that ``cantools decode`` and ``canplayer`` read."""

    def __init__(self, path: Path, channel: str) -> None:
        self.writer = can.CanutilsLogWriter(str(path), channel=channel)
        self.channel = channel

    def write(self, t_s: float, frames: Iterable[tuple[int, bytes | bytearray]]) -> None:
        """Frames sent at ``t_s``; an ID above 0x7FF is written as an extended frame, data
        over 8 bytes as a CAN FD frame with bit rate switch (as the daemon sends it)."""
        for arbitration_id, buf in frames:
            fd = len(buf) > 8
            self.writer.on_message_received(can.Message(
                timestamp=t_s, arbitration_id=arbitration_id, data=bytes(buf),
                is_extended_id=arbitration_id > 0x7FF, is_fd=fd, bitrate_switch=fd,
                channel=self.channel))

    def write_frames(self, frames: Iterable[LogFrame]) -> None:
        """Frames as they were received, each at its own time, with its flags (error,
        remote and CAN FD frames as candump writes them); each on its own channel, or the
        writer's where it has none."""
        on_message = self.writer.on_message_received
        default = self.channel
        for t_s, arbitration_id, flags, data, channel in frames:
            on_message(frame_to_message((t_s, arbitration_id, flags, data,
                                         channel or default)))

    def flush(self) -> None:
        """Hand what was written to the operating system (it survives the process)."""
        self.writer.file.flush()

    def close(self) -> None:
        self.writer.stop()
