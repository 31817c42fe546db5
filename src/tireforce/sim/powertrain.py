"""Engine, gearbox and differential of the simulated car, and the engine's own torque estimate.

The car is the paper's test car in kind: a front-wheel-drive car with a combustion engine whose
wheel torques are also measured by torque hubs. Per 1 ms step:

* the engine delivers its command through a first-order lag ``engine_lag_s`` (manifold
  filling, turbo), limited to [``min_torque_nm``, ``max_torque_nm``];
* the gearbox shifts up above ``upshift_rpm`` and down below ``downshift_rpm``; a shift cuts
  the torque to zero and back over ``shift_s`` (half cosine), the gear changing half-way;
* the engine control unit's torque *estimate* (the ENGINE frame) is the actual torque plus
  ``overshoot_gain`` times its difference from a ``overshoot_lag_s`` low-pass of itself: it
  overshoots in fast transients and agrees in steady state (the paper's Fig. 5);
* the differential is open (equal torques), a biased split (torque vectoring, e.g. the
  paper's 30/70), or locked (equal torques plus a coupling on the speed difference, in the
  vehicle model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

GEAR_RATIOS = (13.6, 8.2, 5.6, 4.3, 3.5, 2.9)
"""Gearbox x final drive per gear (a six-speed sedan): the engine vehicle file's values."""


@dataclass(frozen=True)
class PowertrainParams:
    gear_ratios: tuple[float, ...] = GEAR_RATIOS
    max_torque_nm: float = 320.0
    min_torque_nm: float = -40.0
    """Engine braking."""
    engine_lag_s: float = 0.08
    upshift_rpm: float = 4500.0
    downshift_rpm: float = 1400.0
    shift_s: float = 0.3
    overshoot_gain: float = 0.6
    overshoot_lag_s: float = 0.2


class Powertrain:
    """:meth:`update` once per step; then ``engine_torque_nm``, ``reported_torque_nm``,
    ``gear`` and ``axle_torque_nm`` hold the step's values."""

    def __init__(self, p: PowertrainParams, speed_radps: float) -> None:
        self.p = p
        self.gear = self._gear_for(speed_radps, 2)
        self.engine_torque_nm = 0.0
        self.reported_torque_nm = 0.0
        self._slow_nm = 0.0
        self._shift_t = -1.0
        self._shift_to = self.gear
        self.axle_torque_nm = 0.0
        self.delivered_nm = 0.0
        """The engine torque after the shift cut [Nm]."""

    def settle(self, torque_nm: float) -> None:
        """Start in steady state at ``torque_nm`` (no transient from zero at t = 0)."""
        self.engine_torque_nm = self._slow_nm = self.delivered_nm = torque_nm
        self.reported_torque_nm = torque_nm

    def _rpm(self, wheel_radps: float, gear: int) -> float:
        return wheel_radps * self.p.gear_ratios[gear - 1] * 60.0 / (2.0 * math.pi)

    def _gear_for(self, wheel_radps: float, start: int) -> int:
        gear = start
        while gear < len(self.p.gear_ratios) and self._rpm(wheel_radps, gear) > self.p.upshift_rpm:
            gear += 1
        while gear > 1 and self._rpm(wheel_radps, gear) < self.p.downshift_rpm:
            gear -= 1
        return gear

    def update(self, dt_s: float, command_nm: float, wheel_radps: float) -> None:
        p = self.p
        cmd = min(max(command_nm, p.min_torque_nm), p.max_torque_nm)
        self.engine_torque_nm += (cmd - self.engine_torque_nm) * dt_s / p.engine_lag_s
        cut = 1.0
        if self._shift_t < 0.0:
            target = self._gear_for(wheel_radps, self.gear)
            if target != self.gear:
                self._shift_t = 0.0
                self._shift_to = target
        if self._shift_t >= 0.0:
            x = self._shift_t / p.shift_s
            cut = 0.5 + 0.5 * math.cos(2.0 * math.pi * x)  # 1 -> 0 -> 1
            if x >= 0.5:
                self.gear = self._shift_to
            self._shift_t += dt_s
            if self._shift_t >= p.shift_s:
                self._shift_t = -1.0
                cut = 1.0
        delivered = self.engine_torque_nm * cut
        self._slow_nm += (delivered - self._slow_nm) * dt_s / p.overshoot_lag_s
        self.reported_torque_nm = delivered + p.overshoot_gain * (delivered - self._slow_nm)
        self.axle_torque_nm = delivered * p.gear_ratios[self.gear - 1]
        self.delivered_nm = delivered

    def ratio(self) -> float:
        return self.p.gear_ratios[self.gear - 1]
