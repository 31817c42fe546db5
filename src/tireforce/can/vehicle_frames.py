"""Estimator inputs -> the vehicle's own sensor frames, as its ECUs would send them.

The inverse of a profile: each mapped input is converted back to its DBC signal's unit and
axis convention, the frame is encoded with cantools (the reference; not a hot path), its
rolling counter advanced and its checksum computed. Used to turn synthetic or simulated
drives into logs and bus traffic that the real pipeline then decodes.
"""

from __future__ import annotations

from typing import Any

from tireforce.can.profile import GROUPS, Profile
from tireforce.estimator.inputs import EstimatorInputs


class VehicleFrameEncoder:
    """``encode(inputs)`` -> [(arbitration_id, data)] for every message the profile maps."""

    def __init__(self, profile: Profile) -> None:
        self.profile = profile
        db = profile.database
        self.messages: list[tuple[Any, list[Any]]] = []
        by_name: dict[str, list[Any]] = {}
        for m in profile.inputs.values():
            by_name.setdefault(m.layout.message, []).append(m)
        for name, mappings in by_name.items():
            self.messages.append((db.get_message_by_name(name), mappings))
        self.counters: dict[str, int] = dict.fromkeys(by_name, 0)

    def encode(self, inp: EstimatorInputs) -> list[tuple[int, bytes]]:
        frames = []
        for msg, mappings in self.messages:
            values: dict[str, float] = {s.name: 0 for s in msg.signals}
            flags: dict[str, tuple[int | None, bool]] = {}
            for m in mappings:
                x = getattr(inp, m.name)
                if m.name == "brake_active":
                    x = 1.0 if x else 0.0
                if m.active_raw:  # an enum: its first active code, or its first other one
                    lay = m.layout
                    code = m.active_raw[0] if x else next(
                        c for c in range(lay.raw_min, lay.raw_max + 1)
                        if c not in m.active_raw and c not in m.invalid_raw)
                    values[lay.name] = code * lay.scale + lay.offset
                else:
                    values[m.layout.name] = float(x) / m.factor + m.offset  # SI -> signal unit
                if m.flag is not None:  # a flag shared by inputs is bad if any of them is
                    before = flags.get(m.flag.name, (m.flag_ok_value, True))[1]
                    flags[m.flag.name] = (m.flag_ok_value, before and _input_valid(inp, m.name))
            for flag_name, (ok_value, valid) in flags.items():
                if ok_value is None:  # a fault signal: 0 = no fault
                    values[flag_name] = 0 if valid else 1
                else:
                    values[flag_name] = ok_value if valid else (0 if ok_value else 1)
            checks = self.profile.checks.get(msg.name)
            if checks is not None and checks.counter is not None:
                values[checks.counter.name] = self.counters[msg.name]
                self.counters[msg.name] = (self.counters[msg.name] + 1) & checks.counter.mask
            data = bytearray(msg.encode(values, scaling=True, strict=False))
            if checks is not None and checks.checksum_spec is not None:
                where = checks.checksum_positions
                value = checks.checksum_spec.compute(msg.frame_id, data, where)
                for k, index in enumerate(reversed(where)):  # least significant byte first
                    data[index] = (value >> (8 * k)) & 0xFF
            frames.append((msg.frame_id, bytes(data)))
        return frames


_FLAG_OF = {name: flag for flag, names in GROUPS.items() for name in names}


def _input_valid(inp: EstimatorInputs, name: str) -> bool:
    if name.startswith("torque") or name in ("engine_torque_nm", "gear"):
        return inp.torque_valid
    valid: bool = getattr(inp, _FLAG_OF[name])
    return valid
