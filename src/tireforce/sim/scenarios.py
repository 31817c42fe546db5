"""The scenario library: the paper's manoeuvres and a few more, one entry each.

A scenario gives the driver's targets as functions of time: a speed target (the driver's
pedal and brake follow it) or an open-loop engine torque; a steering-wheel angle (open loop)
or a yaw-rate target (the driver steers to it, e.g. r = v / R on a circle); the road's
friction, bank and grade; and the differential.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

Signal = Callable[[float], float]


def _zero(_t: float) -> float:
    return 0.0


def smooth(t: float, t0: float, t1: float) -> float:
    """0 before t0, 1 after t1, a half cosine between."""
    if t <= t0:
        return 0.0
    if t >= t1:
        return 1.0
    return 0.5 - 0.5 * math.cos(math.pi * (t - t0) / (t1 - t0))


def smooth_rate(t: float, t0: float, t1: float) -> float:
    """d/dt of :func:`smooth`."""
    if t <= t0 or t >= t1:
        return 0.0
    return 0.5 * math.pi / (t1 - t0) * math.sin(math.pi * (t - t0) / (t1 - t0))


@dataclass(frozen=True)
class Knots:
    """A piecewise-smooth signal through ``(t, value)`` knots, half-cosine between them."""

    points: tuple[tuple[float, float], ...]

    def __call__(self, t: float) -> float:
        p = self.points
        value = p[0][1]
        for (t0, v0), (t1, v1) in itertools.pairwise(p):
            if t > t0:
                value = v0 + (v1 - v0) * smooth(t, t0, t1)
        return value

    def rate(self, t: float) -> float:
        p = self.points
        for (t0, v0), (t1, v1) in itertools.pairwise(p):
            if t0 < t < t1:
                return (v1 - v0) * smooth_rate(t, t0, t1)
        return 0.0


@dataclass(frozen=True)
class SpeedRamp:
    """A speed change from ``v0_mps`` to ``v1_mps`` at a constant ``accel_mps2`` (magnitude)
    from ``t0_s``, the acceleration itself rising and falling as a half cosine over
    ``jerk_time_s`` at either end (a driver's brake application and release). Held before
    and after. Each end's ramp of the acceleration integrates to A tau / 2, so the constant
    part ends at ``t0 + |v1 - v0| / A`` and the speed arrives exactly at ``v1``."""

    v0_mps: float
    v1_mps: float
    t0_s: float
    accel_mps2: float
    jerk_time_s: float

    @property
    def _end_s(self) -> float:
        return self.t0_s + abs(self.v1_mps - self.v0_mps) / self.accel_mps2

    def _signed_accel(self) -> float:
        return self.accel_mps2 if self.v1_mps >= self.v0_mps else -self.accel_mps2

    def _integral(self, t: float, start_s: float) -> float:
        """The integral of smooth(u, start, start + tau) du up to t."""
        tau = self.jerk_time_s
        x = t - start_s
        if x <= 0.0:
            return 0.0
        if x >= tau:
            return x - 0.5 * tau
        return 0.5 * x - tau / (2.0 * math.pi) * math.sin(math.pi * x / tau)

    def __call__(self, t: float) -> float:
        return self.v0_mps + self._signed_accel() * (
            self._integral(t, self.t0_s) - self._integral(t, self._end_s))

    def rate(self, t: float) -> float:
        tau = self.jerk_time_s
        end = self._end_s
        return self._signed_accel() * (smooth(t, self.t0_s, self.t0_s + tau)
                                       - smooth(t, end, end + tau))


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    paper: str
    """Where the paper has this case, or ''."""
    duration_s: float
    initial_speed_mps: float
    speed_mps: Knots | SpeedRamp | None = None
    """Speed target; the driver's pedal and brakes follow it. None: ``engine_torque_nm``."""
    engine_torque_nm: Signal | None = None
    """Open-loop engine torque command (a tip-in), when there is no speed target."""
    steering_wheel_deg: Signal | None = None
    """Open-loop steering-wheel angle, positive left."""
    curvature_pm: Signal | None = None
    """Path curvature target [1/m] (positive left): the driver steers to r = v kappa."""
    mu: float = 1.0
    """Tire-road friction coefficient (1.0 dry asphalt, 0.35 packed snow)."""
    bank_deg: Signal = _zero
    """Positive: left side up."""
    grade_deg: Signal = _zero
    """Positive: uphill."""
    differential: str = "open"
    """``open``, ``split`` (torque vectoring with ``split_left``) or ``locked``."""
    split_left: float = 0.5
    neutral_from_s: float | None = None
    """From this time on the gearbox is in neutral: the car rolls freely."""


def _sine_steer(t0: float, period_s: float, amplitude_deg: float,
                decay_1ps: float = 0.0) -> Signal:
    def steer(t: float) -> float:
        x = t - t0
        if x <= 0.0 or (decay_1ps == 0.0 and x >= period_s):
            return 0.0
        return amplitude_deg * math.exp(-decay_1ps * x) * math.sin(2.0 * math.pi * x / period_s)
    return steer


def _tip_in(t: float) -> float:
    """Engine torque command of the straight acceleration: tip-in, lift-off, a second one."""
    return (40.0 + 190.0 * (smooth(t, 1.0, 1.1) - smooth(t, 7.0, 7.1))
            + 120.0 * (smooth(t, 9.0, 9.1) - smooth(t, 11.0, 11.3)))


LANE_KEEPING_DEG = ((3.0, 0.13, 0.0), (2.0, 0.31, 1.0), (1.5, 0.57, 2.0))
"""The lane-keeping corrections of ``cruise_small_steering``: (steering-wheel amplitude
[deg], frequency [Hz], phase [rad]) of each sine."""


def _lane_keeping(t: float) -> float:
    """Gentle steering-wheel corrections [deg]: three sines (LANE_KEEPING_DEG) faded in over
    1-3 s, at most 6.5 deg together."""
    x = t - 1.0
    return smooth(t, 1.0, 3.0) * sum(a * math.sin(2.0 * math.pi * f * x + p)
                                     for a, f, p in LANE_KEEPING_DEG)


def _lane_keeping_x2(t: float) -> float:
    """The corrections of :func:`_lane_keeping` twice as large: at most 13 deg."""
    return 2.0 * _lane_keeping(t)


def _mixed_curvature(t: float) -> float:
    left = smooth(t, 20.0, 24.0) - smooth(t, 34.0, 38.0)
    right = smooth(t, 50.0, 53.0) - smooth(t, 60.0, 63.0)
    left_2 = smooth(t, 110.0, 113.0) - smooth(t, 125.0, 128.0)
    lane = (smooth(t, 80.0, 81.5) - 2.0 * smooth(t, 81.5, 83.0) + smooth(t, 83.0, 84.5))
    return left / 150.0 - right / 120.0 + left_2 / 80.0 + lane / 250.0


LIBRARY: dict[str, Scenario] = {s.name: s for s in (
    Scenario(
        name="steady_circle",
        description="left circle R = 100 m, speed 12 -> 28 m/s (0.15 -> 0.8 g) over 30 s, "
                    "high mu, torque vectoring 30/70 left/right",
        paper="Fig. 3", duration_s=36.0, initial_speed_mps=12.0,
        speed_mps=Knots(((0.0, 12.0), (5.0, 12.0), (35.0, 28.0))),
        curvature_pm=lambda t: smooth(t, 0.0, 3.0) / 100.0,
        differential="split", split_left=0.3,
    ),
    Scenario(
        name="lane_change",
        description="lane change at 80 km/h: one steering-wheel sine of 60 deg over 3 s, "
                    "high mu",
        paper="Fig. 4", duration_s=10.0, initial_speed_mps=22.2,
        speed_mps=Knots(((0.0, 22.2),)),
        steering_wheel_deg=_sine_steer(2.0, 3.0, 60.0),
    ),
    Scenario(
        name="straight_acceleration",
        description="straight line from 8 m/s: engine tip-in to 230 Nm for 6 s (up-shifts), "
                    "lift-off, a second tip-in to 160 Nm; high mu, open differential",
        paper="Fig. 5", duration_s=13.0, initial_speed_mps=8.0,
        engine_torque_nm=_tip_in,
    ),
    Scenario(
        name="damped_sine",
        description="aggressive damped-sine steering at 80 km/h: 90 deg, 0.5 Hz, decaying "
                    "over 6 s; high mu",
        paper="Fig. 6-8", duration_s=11.0, initial_speed_mps=22.2,
        speed_mps=Knots(((0.0, 22.2),)),
        steering_wheel_deg=_sine_steer(2.0, 2.0, 90.0, decay_1ps=0.5),
    ),
    Scenario(
        name="banked_corner",
        description="right-hand bend R = 400 m at 12 m/s on a test-track bowl banked 25 deg "
                    "(left side up): the driver steers left while the car turns right",
        paper="Fig. 9", duration_s=16.0, initial_speed_mps=12.0,
        speed_mps=Knots(((0.0, 12.0),)),
        curvature_pm=lambda t: -(smooth(t, 4.0, 6.0) - smooth(t, 11.0, 13.0)) / 400.0,
        bank_deg=lambda t: 25.0 * (smooth(t, 2.0, 5.0) - smooth(t, 11.0, 14.0)),
    ),
    Scenario(
        name="cruise_free_rolling",
        description="straight cruise at 25 m/s for 8 s, then free rolling in neutral for "
                    "12 s",
        paper="", duration_s=20.0, initial_speed_mps=25.0,
        speed_mps=Knots(((0.0, 25.0),)), neutral_from_s=8.0,
    ),
    Scenario(
        name="low_mu_lane_change",
        description="lane change at 60 km/h on packed snow (mu 0.35): 45 deg steering-wheel "
                    "sine over 3.5 s, near the friction limit",
        paper="", duration_s=11.0, initial_speed_mps=16.7,
        speed_mps=Knots(((0.0, 16.7),)), mu=0.35,
        steering_wheel_deg=_sine_steer(2.0, 3.5, 45.0),
    ),
    Scenario(
        name="cruise_small_steering",
        description="cruise at 25 m/s with small lane-keeping corrections: three "
                    "steering-wheel sines (6, 4, 3 deg at 0.13, 0.31, 0.57 Hz), ay 0.8 m/s^2 "
                    "RMS, up to about 1.6; high mu",
        paper="", duration_s=30.0, initial_speed_mps=25.0,
        speed_mps=Knots(((0.0, 25.0),)), steering_wheel_deg=_lane_keeping_x2,
    ),
    Scenario(
        name="cruise_gentle_steering",
        description="cruise at 25 m/s with gentle lane-keeping corrections: three "
                    "steering-wheel sines (3, 2, 1.5 deg at 0.13, 0.31, 0.57 Hz), ay a few "
                    "tenths of a m/s^2 up to about 0.8; high mu",
        paper="", duration_s=30.0, initial_speed_mps=25.0,
        speed_mps=Knots(((0.0, 25.0),)), steering_wheel_deg=_lane_keeping,
    ),
    Scenario(
        name="fast_damped_sine",
        description="fast damped-sine steering at 25 m/s: 60 deg, 0.7 Hz, decaying over 6 s; "
                    "high mu",
        paper="", duration_s=10.0, initial_speed_mps=25.0,
        speed_mps=Knots(((0.0, 25.0),)),
        steering_wheel_deg=_sine_steer(2.0, 1.0 / 0.7, 60.0, decay_1ps=0.5),
    ),
    Scenario(
        name="lane_change_20",
        description="quick single lane change at 20 m/s: one steering-wheel sine of 50 deg "
                    "over 2.5 s, high mu",
        paper="", duration_s=8.0, initial_speed_mps=20.0,
        speed_mps=Knots(((0.0, 20.0),)),
        steering_wheel_deg=_sine_steer(2.0, 2.5, 50.0),
    ),
    Scenario(
        name="mixed_drive",
        description="three minutes of mixed driving: accelerations, braking to 15 m/s, "
                    "left and right corners, a lane change, a 6 % hill, a banked bend",
        paper="", duration_s=180.0, initial_speed_mps=12.0,
        speed_mps=Knots(((0.0, 12.0), (5.0, 12.0), (15.0, 22.0), (40.0, 22.0),
                         (45.0, 16.0), (66.0, 16.0), (76.0, 25.0), (95.0, 25.0),
                         (100.0, 15.0), (105.0, 15.0), (108.0, 18.0), (135.0, 18.0),
                         (145.0, 27.0), (165.0, 27.0), (172.0, 20.0), (180.0, 20.0))),
        curvature_pm=_mixed_curvature,
        grade_deg=lambda t: 3.4 * (smooth(t, 135.0, 140.0) - smooth(t, 150.0, 155.0)),
        bank_deg=lambda t: 5.0 * (smooth(t, 108.0, 111.0) - smooth(t, 127.0, 130.0)),
    ),
    Scenario(
        name="straight_braking",
        description="straight-line braking from 25 to 5 m/s at 5.5 m/s^2 (brake pressure "
                    "up to about 28 bar, applied and released over 0.3 s), then 5 m/s; "
                    "high mu",
        paper="", duration_s=9.0, initial_speed_mps=25.0,
        speed_mps=SpeedRamp(25.0, 5.0, 2.0, 5.5, 0.3),
    ),
    Scenario(
        name="brake_in_turn",
        description="left circle R = 100 m at 20 m/s (0.4 g), braking to 12 m/s at "
                    "3.5 m/s^2 in the turn, then on around the circle; high mu",
        paper="", duration_s=13.0, initial_speed_mps=20.0,
        speed_mps=SpeedRamp(20.0, 12.0, 6.0, 3.5, 0.3),
        curvature_pm=lambda t: smooth(t, 0.0, 3.0) / 100.0,
    ),
)}

SCENARIOS: dict[str, str] = {name: s.description for name, s in LIBRARY.items()}
"""Scenario name -> one-line description."""
