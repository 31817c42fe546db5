"""Sensor-noise presets of the simulator, in one place (``tireforce simulate --noise NAME``,
``tireforce validate --noise NAME``; :data:`NOISE_PRESETS`).

Each signal's noise is white, 1 sigma ``white + relative * |value|`` in the signal's unit,
on top of a bias drawn once per drive (per run and seed): normal with 1 sigma ``bias``, or
uniform in [-``bias``, +``bias``] (``bias_uniform``). Everything goes on top of the DBC's
quantisation (the frames are encoded by cantools at the DBC's resolution in every preset).
The draws come from the run's one generator in a fixed order (the biases first, in
:data:`SIGNALS` order, then per frame its timing jitter and its signals' noise), so a seed
gives the same frames every time, and ``nominal`` gives the frames of the simulator before
there were presets, bit for bit.

``none``: no noise and no bias (the values exact up to the DBC's resolution; the frames'
timing jitter stays, it is not sensor noise).

``nominal`` (the default; what the tuning was chosen on): automotive sensor data sheets (MEMS
IMUs of ESC systems, ABS wheel-speed sensors, hub torque transducers):

=====================  ==============  ===========================================
signal                 white noise     bias (normal, 1 sigma)
=====================  ==============  ===========================================
yaw rate               0.1 deg/s       0.1 deg/s
ax, ay (body-fixed)    0.03 m/s^2      0.02 m/s^2
steering-wheel angle   0.05 deg        0
wheel speeds           0.02 km/h       0 (omega x the ABS's conversion radius)
hub torques            2 Nm            0
engine torque          2 Nm            0 (its overshoot is a model error, see powertrain)
brake pressure         0.1 bar         0
GNSS speed             0.05 m/s        0
=====================  ==============  ===========================================

``realistic``: the levels of the independent check in issue 12 (a multi-body model this
project did not write), 1 sigma; where the issue gives none, nominal's:

=====================  ====================  =================================================
signal                 white noise           bias
=====================  ====================  =================================================
yaw rate               0.1 deg/s             0.1 deg/s, normal (nominal's; the issue: none given)
ax, ay (body-fixed)    0.05 m/s^2            uniform in [-0.02, 0.02] m/s^2, each axis (the
                                             issue: "a constant bias of up to 0.02 m/s^2 per
                                             drive")
steering-wheel angle   0.1 deg               0
wheel speeds           0.05 km/h             0
hub torques            2 % of |T| + 2 Nm     0
engine torque          2 % of |T| + 2 Nm     0 (as the hubs': the issue gives none)
brake pressure         0.1 bar               0 (nominal's: the issue gives none)
GNSS speed             0.05 m/s              0 (nominal's: the issue found GNSS unmeasurable)
=====================  ====================  =================================================
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

SIGNALS: tuple[str, ...] = (
    "yaw_rate_degps", "ax_mps2", "ay_mps2", "steering_deg", "wheel_speed_kph", "torque_nm",
    "engine_torque_nm", "brake_bar", "gnss_speed_mps",
)
"""The noisy signals, each in the unit of its name: the order in which biases are drawn."""


@dataclass(frozen=True)
class SignalNoise:
    """One signal's noise (the module docstring's model), in the signal's unit."""

    white: float
    """1 sigma of the white noise's constant part."""
    bias: float = 0.0
    """1 sigma of a normal bias, or the half-width of a uniform one (``bias_uniform``)."""
    bias_uniform: bool = False
    relative: float = 0.0
    """The white noise's part proportional to |value| (a fraction: 0.02 = 2 %)."""

    def draw_bias(self, rng: np.random.Generator) -> float:
        """The drive's bias (no draw when there is none)."""
        if not self.bias:
            return 0.0
        if self.bias_uniform:
            return float(rng.uniform(-self.bias, self.bias))
        return float(rng.normal(0.0, self.bias))

    def std(self, value: float) -> float:
        """1 sigma of the white noise at ``value``."""
        return self.white + self.relative * abs(value)


@dataclass(frozen=True)
class NoisePreset:
    name: str
    description: str
    signals: Mapping[str, SignalNoise]
    """Per :data:`SIGNALS` name; empty: no noise at all (``none``)."""

    @property
    def enabled(self) -> bool:
        return bool(self.signals)


NOISE_PRESETS: dict[str, NoisePreset] = {p.name: p for p in (
    NoisePreset("none", "no sensor noise or bias (the DBC's quantisation only)", {}),
    NoisePreset("nominal", "automotive data sheets (the tuning's): yaw rate 0.1 deg/s, ax, ay "
                "0.03 m/s^2 + a 0.02 bias, wheel speeds 0.02 km/h, torques 2 Nm", {
                    "yaw_rate_degps": SignalNoise(0.1, 0.1),
                    "ax_mps2": SignalNoise(0.03, 0.02),
                    "ay_mps2": SignalNoise(0.03, 0.02),
                    "steering_deg": SignalNoise(0.05),
                    "wheel_speed_kph": SignalNoise(0.02),
                    "torque_nm": SignalNoise(2.0),
                    "engine_torque_nm": SignalNoise(2.0),
                    "brake_bar": SignalNoise(0.1),
                    "gnss_speed_mps": SignalNoise(0.05),
                }),
    NoisePreset("realistic", "issue 12's levels: yaw rate 0.1 deg/s, ax, ay 0.05 m/s^2 + a bias "
                "up to 0.02, wheel speeds 0.05 km/h, steering 0.1 deg, torques 2 % + 2 Nm", {
                    "yaw_rate_degps": SignalNoise(0.1, 0.1),
                    "ax_mps2": SignalNoise(0.05, 0.02, bias_uniform=True),
                    "ay_mps2": SignalNoise(0.05, 0.02, bias_uniform=True),
                    "steering_deg": SignalNoise(0.1),
                    "wheel_speed_kph": SignalNoise(0.05),
                    "torque_nm": SignalNoise(2.0, relative=0.02),
                    "engine_torque_nm": SignalNoise(2.0, relative=0.02),
                    "brake_bar": SignalNoise(0.1),
                    "gnss_speed_mps": SignalNoise(0.05),
                }),
)}
"""The presets by name (the module docstring's tables)."""

DEFAULT_NOISE = "nominal"
