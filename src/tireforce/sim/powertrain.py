"""Engine, gearbox and differential of the simulated car, and the engine's own torque estimate.

The car is the paper's test car in kind: a front-wheel-drive car with a combustion engine whose
wheel torques are also measured by torque hubs. Per 1 ms step:

* the engine delivers its command through a first-order lag ``engine_lag_s`` (manifold
  filling, turbo), limited to [``min_torque_nm``, ``max_torque_nm``];
* the gearbox shifts by load: up above ``upshift_rpm`` + ``upshift_load_rpm`` x the pedal
  (0..1 of the maximum torque), down below ``downshift_rpm`` + ``downshift_load_rpm`` x the
  pedal, at most once per ``min_shift_interval_s``; a shift cuts the torque to zero and back
  over ``shift_s`` (half cosine), the gear changing half-way;
* the engine's and gearbox's inertia ``engine_inertia_kgm2`` acts at the wheels as I_e
  ratio^2 (:mod:`tireforce.sim.model` couples it to the front wheels): the hub torques see
  it, the engine's torque estimate does not (the torque hubs' advantage);
* in neutral (``neutral``) no torque and no inertia reach the wheels, and the gear reads 0;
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
    engine_inertia_kgm2: float = 0.18
    """Engine, flywheel and gearbox input shaft of a 2 l engine (0.15-0.25 kg m^2)."""
    upshift_rpm: float = 1800.0
    upshift_load_rpm: float = 2700.0
    downshift_rpm: float = 1000.0
    downshift_load_rpm: float = 1300.0
    min_shift_interval_s: float = 1.0
    shift_s: float = 0.3
    overshoot_gain: float = 0.6
    overshoot_lag_s: float = 0.2


ELECTRIC_RATIO = 9.0
"""The reduction ratio of the simulated electric motor(s) (single-speed, 8-10 in EVs)."""


def electric_params(max_torque_nm: float = 420.0, min_torque_nm: float = -250.0,
                    ratio: float = ELECTRIC_RATIO) -> PowertrainParams:
    """Electric motor(s): one fixed ratio (no shift), a 20 ms torque response, regenerative
    braking to ``min_torque_nm``, and the inverter's reported torque exact (no overshoot: the
    motor's torque follows its currents). The rotor's inertia is lumped into the wheels'
    (the vehicle file's ``wheel_inertia_kgm2`` with its share of the driveline), so the
    driveline inertia at the carrier is 0."""
    return PowertrainParams(gear_ratios=(ratio,), max_torque_nm=max_torque_nm,
                            min_torque_nm=min_torque_nm, engine_lag_s=0.02,
                            engine_inertia_kgm2=0.0, overshoot_gain=0.0)


def is_electric(torque_source: str, layout: str) -> bool:
    """Whether the simulator drives the car with motors: a torque per axle, or per wheel on
    a car whose rear is driven. The paper's front-wheel-drive car with torque hubs (and the
    engine source) has the combustion engine of :class:`PowertrainParams`."""
    return torque_source == "axle" or (torque_source == "measured"
                                       and layout != "front_wheel_drive")


class Powertrain:
    """:meth:`update` once per step; then ``engine_torque_nm``, ``reported_torque_nm``,
    ``gear`` and ``axle_torque_nm`` hold the step's values."""

    def __init__(self, p: PowertrainParams, speed_radps: float) -> None:
        self.p = p
        self.neutral = False
        self._since_shift_s = math.inf
        self.gear = self._gear_for(speed_radps, min(2, len(p.gear_ratios)), 0.1)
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

    def _gear_for(self, wheel_radps: float, start: int, load: float) -> int:
        p = self.p
        up = p.upshift_rpm + p.upshift_load_rpm * load
        down = p.downshift_rpm + p.downshift_load_rpm * load
        gear = start
        while gear < len(p.gear_ratios) and self._rpm(wheel_radps, gear) > up:
            gear += 1
        while gear > 1 and self._rpm(wheel_radps, gear) < down:
            gear -= 1
        return gear

    def update(self, dt_s: float, command_nm: float, wheel_radps: float) -> None:
        p = self.p
        cmd = min(max(command_nm, p.min_torque_nm), p.max_torque_nm)
        self.engine_torque_nm += (cmd - self.engine_torque_nm) * dt_s / p.engine_lag_s
        cut = 1.0
        self._since_shift_s += dt_s
        if self._shift_t < 0.0 and self._since_shift_s >= p.min_shift_interval_s:
            load = max(cmd, 0.0) / p.max_torque_nm
            target = self._gear_for(wheel_radps, self.gear, load)
            if target != self.gear:
                self._shift_t = 0.0
                self._shift_to = target
                self._since_shift_s = 0.0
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
        self.axle_torque_nm = 0.0 if self.neutral else delivered * p.gear_ratios[self.gear - 1]
        self.delivered_nm = delivered

    def ratio(self) -> float:
        return self.p.gear_ratios[self.gear - 1]

    def driveline_inertia_kgm2(self) -> float:
        """I_e ratio^2 at the differential carrier; 0 in neutral."""
        return 0.0 if self.neutral else self.p.engine_inertia_kgm2 * self.ratio() ** 2

    def gear_signal(self) -> int:
        """What the gearbox reports: the engaged gear, 0 in neutral."""
        return 0 if self.neutral else self.gear
