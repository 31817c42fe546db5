"""Eq. 4: front longitudinal forces from the wheel dynamics, torque sources and delay."""

from __future__ import annotations

import math

import pytest

from conftest import hand_vehicle, tuning
from tireforce.estimator.wheel_forces import FrontWheelForces, TorqueDelay


def converge(fw: FrontWheelForces, t1: float, t2: float, dw: float, fz: float,
             w: float = 50.0, steps: int = 400) -> None:
    for _ in range(steps):
        fw.wheel_torques(t1, t2, 0.0, 1, True)
        assert fw.update(w, w, dw, dw, fz, fz)


def test_eq4_hand_worked() -> None:
    # Iw = 1.0, Re = 0.3, e = 0.003: T = 300 Nm, dw/dt = 10 rad/s^2, Fz = 4000 N
    # Fx = (300 - 1.0 * 10 - 4000 * 0.003) / 0.3 = (300 - 10 - 12) / 0.3 = 926.667 N
    fw = FrontWheelForces(hand_vehicle(), tuning().wheel_force_rls, 0)
    converge(fw, 300.0, 300.0, 10.0, 4000.0)
    assert abs(fw.rls_fl.theta - 926.6667) < 1e-3
    assert abs(fw.rls_fr.theta - 926.6667) < 1e-3


def test_rolling_resistance_follows_the_direction_of_rotation() -> None:
    fw = FrontWheelForces(hand_vehicle(), tuning().wheel_force_rls, 0)
    converge(fw, 0.0, 0.0, 0.0, 4000.0, w=-5.0)  # rolling backwards: Fx = +4000 e / Re
    assert abs(fw.rls_fl.theta - 40.0) < 1e-6
    fw = FrontWheelForces(hand_vehicle(), tuning().wheel_force_rls, 0)
    converge(fw, 0.0, 0.0, 0.0, 4000.0, w=0.0)  # standstill: no rolling resistance
    assert abs(fw.rls_fl.theta) < 1e-6


def test_engine_torque_through_gear_and_split() -> None:
    v = hand_vehicle(drive={"torque_source": "engine",
                            "engine": {"gear_ratios": [12.0, 7.5], "split_left": 0.4}})
    fw = FrontWheelForces(v, tuning().wheel_force_rls, 0)
    fw.wheel_torques(0.0, 0.0, 100.0, 2, True)  # 100 Nm x 7.5 = 750 Nm: 300 left, 450 right
    assert fw.delay.left[fw.delay.index] == pytest.approx(300.0)
    assert fw.delay.right[fw.delay.index] == pytest.approx(450.0)
    fw.wheel_torques(0.0, 0.0, 100.0, 0, True)  # neutral
    assert fw.delay.left[fw.delay.index] == 0.0
    fw.wheel_torques(0.0, 0.0, 100.0, 3, True)  # a gear the vehicle does not have
    assert math.isnan(fw.delay.left[fw.delay.index])
    assert not fw.update(50.0, 50.0, 0.0, 0.0, 4000.0, 4000.0)


def test_torque_delay_ring_buffer() -> None:
    d = TorqueDelay(3)
    out = []
    for k in range(8):
        d.push(float(k), -float(k))
        j = d.index - d.steps
        out.append(d.left[j])
    assert all(math.isnan(x) for x in out[:3])
    assert out[3:] == [0.0, 1.0, 2.0, 3.0, 4.0]
    d0 = TorqueDelay(0)
    d0.push(5.0, 6.0)
    assert (d0.out_left, d0.out_right) == (5.0, 6.0)


def test_delayed_invalid_torque_stays_invalid_for_the_delay() -> None:
    fw = FrontWheelForces(hand_vehicle(), tuning().wheel_force_rls, 2)
    for _ in range(5):
        fw.wheel_torques(100.0, 100.0, 0.0, 1, True)
    fw.wheel_torques(0.0, 0.0, 0.0, 1, False)
    results = []
    for _ in range(4):
        results.append(fw.update(50.0, 50.0, 0.0, 0.0, 4000.0, 4000.0))
        fw.wheel_torques(100.0, 100.0, 0.0, 1, True)
    # the invalid sample arrives two pushes later: update 3 of 4 is refused
    assert results == [True, True, False, True]
