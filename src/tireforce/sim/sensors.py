"""The car's sensors and ECUs: the simulation record -> the frames of dbc/tireforce_inputs.dbc.

Every message of the DBC goes out at its own cycle time (``GenMsgCycleTime``) with a fixed
phase per message and a 0.1 ms (1 sigma) jitter, encoded by cantools exactly as the DBC says
(scaling, so the DBC's resolution quantises each value; values beyond a signal's range are
clipped to it), with its rolling counter and CRC-8 SAE J1850 checksum where the DBC has them.

Timing: the chassis signals (IMU, wheel speeds, steering, brake, engine, GNSS) reach the bus
``CHASSIS_LATENCY_S`` after they were measured; the torque-hub signals (DRIVE_TORQUE) reach it
at once, i.e. they lead the others by that much (the paper's 70 ms; the reference vehicle
file's ``torque_delay_s``). The truth is written on the chassis signals' time base: the truth
row at bus time t is the car's state at t - CHASSIS_LATENCY_S.

Noise and bias: a preset of :mod:`tireforce.sim.noise` (``nominal`` by default), whose
docstring has each preset's table and sources.

The accelerometers are body-fixed at the CoG: they read the specific force f = a - g turned
by the body's roll phi and pitch theta relative to the road, so gravity enters through roll,
pitch, bank and grade: ``ay_imu = f_y cos phi + f_z sin phi``, ``ax_imu = f_x cos theta -
(f_z cos phi - f_y sin phi) sin theta``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from tireforce.can.checksums import crc8_sae_j1850
from tireforce.logs.frames import LogFrame
from tireforce.sim.noise import DEFAULT_NOISE, NOISE_PRESETS, SIGNALS, NoisePreset
from tireforce.sim.run import Record

FloatArray = npt.NDArray[np.float64]

CHASSIS_LATENCY_S = 0.07
"""How much later than the torque hubs' the chassis signals reach the bus (the paper: 70 ms)."""
JITTER_S = 1e-4
PHASE_S = {"IMU_DATA": 0.0010, "WHEEL_SPEEDS": 0.0030, "STEERING": 0.0050,
           "DRIVE_TORQUE": 0.0070, "ENGINE": 0.0080, "BRAKE": 0.0090, "GNSS_SPEED": 0.0045,
           "DRIVE_TORQUE_REAR": 0.0072, "MOTOR_TORQUE": 0.0075}
"""Send phase of each message within its cycle [s]."""
LEADING = frozenset({"DRIVE_TORQUE", "DRIVE_TORQUE_REAR", "MOTOR_TORQUE"})
"""Messages without the chassis latency."""
CHANNEL = "can0"

BRAKE_ACTIVE_BAR = 0.5
"""The brake switch closes above this pressure."""


class _Signals:
    """Noisy physical values of every DBC signal at a record index."""

    def __init__(self, rec: Record, rng: np.random.Generator, noise: NoisePreset) -> None:
        d = rec.data
        self.d = d
        self.rng = rng
        self.noise = noise.signals
        self.bias = {k: self.noise[k].draw_bias(rng) if k in self.noise else 0.0
                     for k in SIGNALS}
        # body-fixed specific force (IMU at the CoG)
        sp, cp = np.sin(d["phi"]), np.cos(d["phi"])
        st, ct = np.sin(d["theta"]), np.cos(d["theta"])
        f_y_rolled = d["f_y"] * cp + d["f_z"] * sp
        f_z_rolled = d["f_z"] * cp - d["f_y"] * sp
        self.ax_imu = d["f_x"] * ct - f_z_rolled * st
        self.ay_imu = f_y_rolled
        self.steer_rate_degps = np.degrees(np.gradient(d["steering_wheel_rad"], rec.step_s))
        speed = np.hypot(d["vx"], d["vy"])
        self.speed_mps = speed
        self.course_deg = np.degrees(d["psi"] + np.arctan2(d["vy"], d["vx"])) % 360.0

    def noisy(self, key: str, value: float) -> float:
        model = self.noise.get(key)
        if model is None:
            return value
        return value + self.bias[key] + float(self.rng.normal(0.0, model.std(value)))

    def values(self, name: str, i: int, re_m: tuple[float, ...]) -> dict[str, float]:
        d = self.d
        if name == "IMU_DATA":
            return {"YAW_RATE": self.noisy("yaw_rate_degps", math.degrees(d["r"][i])),
                    "ACCEL_X": self.noisy("ax_mps2", float(self.ax_imu[i])),
                    "ACCEL_Y": self.noisy("ay_mps2", float(self.ay_imu[i])), "IMU_FAULT": 0}
        if name == "WHEEL_SPEEDS":
            return {f"WHEEL_SPEED_{w}": max(0.0, self.noisy(
                "wheel_speed_kph", float(d[f"w{j + 1}"][i]) * re_m[j] * 3.6))
                for j, w in enumerate(("FL", "FR", "RL", "RR"))}
        if name == "STEERING":
            return {"STEER_ANGLE": self.noisy("steering_deg",
                                              math.degrees(d["steering_wheel_rad"][i])),
                    "STEER_RATE": float(self.steer_rate_degps[i]), "STEER_FAULT": 0}
        if name == "DRIVE_TORQUE":
            return {"TORQUE_FL": self.noisy("torque_nm", float(d["torque_fl"][i])),
                    "TORQUE_FR": self.noisy("torque_nm", float(d["torque_fr"][i])),
                    "TORQUE_VALID": 1}
        if name == "DRIVE_TORQUE_REAR":
            return {"TORQUE_RL": self.noisy("torque_nm", float(d["torque_rl"][i])),
                    "TORQUE_RR": self.noisy("torque_nm", float(d["torque_rr"][i])),
                    "TORQUE_VALID": 1}
        if name == "MOTOR_TORQUE":
            return {"AXLE_TORQUE_FRONT": self.noisy("torque_nm",
                                                    float(d["axle_torque_front"][i])),
                    "AXLE_TORQUE_REAR": self.noisy("torque_nm", float(d["axle_torque_rear"][i])),
                    "MOTOR_TORQUE_VALID": 1}
        if name == "ENGINE":
            return {"ENGINE_TORQUE": self.noisy("engine_torque_nm",
                                                float(d["engine_reported"][i])),
                    "GEAR": int(d["gear"][i]), "ENGINE_TORQUE_VALID": 1}
        if name == "BRAKE":
            pressure = float(d["brake_bar"][i])
            return {"BRAKE_PRESSURE": max(0.0, self.noisy("brake_bar", pressure)),
                    "BRAKE_ACTIVE": int(pressure > BRAKE_ACTIVE_BAR), "BRAKE_FAULT": 0}
        if name == "GNSS_SPEED":
            return {"SPEED": max(0.0, self.noisy("gnss_speed_mps",
                                                 float(self.speed_mps[i]))) * 3.6,
                    "COURSE": float(self.course_deg[i]), "FIX_VALID": 1}
        raise KeyError(name)


def _encoder(msg: Any) -> Callable[[dict[str, float], int], bytes]:
    """cantools encoding with the values clipped to the DBC ranges, counter and CRC-8.
    cantools checks the signal set and the ranges (``strict``) on a message's first frame
    (``counter`` 0): the signals :class:`_Signals` gives a message are always the same ones,
    and the values are within the ranges by the clipping (a third of the sensors' time)."""
    names = {s.name for s in msg.signals}
    ranges = {s.name: (s.minimum, s.maximum) for s in msg.signals}
    checksum = next((s for s in msg.signals if s.name == "CHECKSUM"), None)

    def encode(values: dict[str, float], counter: int) -> bytes:
        vals: dict[str, float] = {}
        for key, x in values.items():
            lo, hi = ranges[key]
            vals[key] = min(max(x, lo), hi) if lo is not None and hi is not None else x
        if "COUNTER" in names:
            vals["COUNTER"] = counter & 0xF
        if checksum is not None:
            vals["CHECKSUM"] = 0
        data = bytearray(msg.encode(vals, scaling=True, strict=counter == 0))
        if checksum is not None:
            index = checksum.start // 8
            data[index] = crc8_sae_j1850(data, index)
        return bytes(data)
    return encode


def sends(rec: Record, message: str) -> bool:
    """Whether the simulated car sends ``message``: the rear wheels' torques only where the
    rear axle is driven, the motors' only on an electric car (the paper's car neither)."""
    if message == "DRIVE_TORQUE_REAR":
        return rec.front_share < 1.0
    if message == "MOTOR_TORQUE":
        return rec.electric
    return True


def sensor_frames(rec: Record, database: Any, re_m: tuple[float, ...], seed: int,
                  noise: NoisePreset = NOISE_PRESETS[DEFAULT_NOISE]) -> list[LogFrame]:
    """Every message of ``database`` over the record, in time order, with the sensor noise
    of ``noise`` (``none``: exact values, only quantised by the DBC; the timing jitter
    stays in every preset)."""
    rng = np.random.default_rng(seed)
    signals = _Signals(rec, rng, noise)
    end_s = float(rec.t_s[-1])
    frames: list[LogFrame] = []
    for msg in database.messages:
        if not sends(rec, msg.name):
            continue
        period = msg.cycle_time / 1000.0
        latency = 0.0 if msg.name in LEADING else CHASSIS_LATENCY_S
        encode = _encoder(msg)
        k = 0
        while True:
            # bus time; the first frames go out once the chassis latency has passed
            t_bus = CHASSIS_LATENCY_S + PHASE_S[msg.name] + k * period
            t_bus += min(max(float(rng.normal(0.0, JITTER_S)), -3 * JITTER_S), 3 * JITTER_S)
            t_measured = t_bus - latency
            if t_measured > end_s:
                break
            i = int(t_measured / rec.step_s)
            frames.append((round(t_bus, 6), msg.frame_id, 0,
                           encode(signals.values(msg.name, i, re_m), k), CHANNEL))
            k += 1
    frames.sort(key=lambda f: f[0])
    return frames
