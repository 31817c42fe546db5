"""Eq. 1-3 and the roll correction of ay, against hand-worked numbers."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from conftest import hand_vehicle
from tireforce.config import GRAVITY_MPS2
from tireforce.estimator.vertical import VerticalLoads

# Hand-worked with the conftest vehicle: m = 1000 kg, L = 2.5 m, lf = 1.0 m, lr = 1.5 m,
# s = 1.5 m, h = 0.5 m, roll centres 0.1 m front and rear, c_f = 30000, c_r = 20000 Nm/rad.
#   h' = 0.5 - 0.1 = 0.4 m
#   c = 30000 + 20000 - 1000 * 9.80665 * 0.4 = 46077.34 Nm/rad
# ay = 5 m/s^2, ax = 2 m/s^2:
#   dFz_y,f = 1000 * 5 / 1.5 * (30000 * 0.4 / 46077.34 + 1.5 / 2.5 * 0.1)
#           = 3333.333 * (0.2604326 + 0.06) = 1068.1057 N
#   dFz_y,r = 3333.333 * (20000 * 0.4 / 46077.34 + 1.0 / 2.5 * 0.1)
#           = 3333.333 * (0.1736217 + 0.04) = 712.0704 N
#   dFz_x   = 1000 * 2 * 0.5 / (2 * 2.5) = 200 N
#   static front per wheel 1000 * 9.80665 * 1.5 / 5 = 2941.995 N, rear 1961.33 N
HAND_FZ = (1673.8893, 3810.1007, 1449.2596, 2873.4004)


def test_eq1_to_3_hand_worked() -> None:
    loads = VerticalLoads(hand_vehicle())
    loads.update(2.0, 5.0)
    got = (loads.fz1, loads.fz2, loads.fz3, loads.fz4)
    for g, e in zip(got, HAND_FZ, strict=True):
        assert abs(g - e) < 1e-3


def test_given_h_prime_overrides_the_derived_one() -> None:
    assert hand_vehicle().cog_above_roll_axis_m == 0.4
    assert hand_vehicle(cog_above_roll_axis_m=0.3).cog_above_roll_axis_m == 0.3


@given(st.floats(-12.0, 12.0), st.floats(-12.0, 12.0))
def test_load_transfer_keeps_weight_and_moments(ax: float, ay: float) -> None:
    v = hand_vehicle()
    loads = VerticalLoads(v)
    loads.update(ax, ay)
    fz = (loads.fz1, loads.fz2, loads.fz3, loads.fz4)
    m, g = v.mass_kg, GRAVITY_MPS2
    assert math.isclose(sum(fz), m * g, rel_tol=1e-12)
    # Pitch moment about the CoG: rear minus front load transfer balances m ax h.
    front, rear = fz[0] + fz[1], fz[2] + fz[3]
    # Pitch: the rear axle's load above its static share, times L, balances m ax h.
    rear_transfer = rear - m * g * v.cog_to_front_axle_m / v.wheelbase_m
    assert math.isclose(rear_transfer * v.wheelbase_m, m * ax * v.cog_height_m,
                        rel_tol=1e-9, abs_tol=1e-6)
    assert math.isclose(front + rear, m * g, rel_tol=1e-12)
    # Left turn (ay > 0) loads the right-hand wheels.
    if ay > 1e-6:
        assert fz[1] > fz[0] and fz[3] > fz[2]


def test_roll_angle_sign_and_value() -> None:
    loads = VerticalLoads(hand_vehicle())
    # K = m h' / c = 1000 * 0.4 / 46077.34 = 0.0086811 rad per m/s^2
    assert abs(loads.roll_gain_radpmps2 - 0.0086811) < 1e-7
    assert loads.roll_angle(5.0) > 0.0  # left turn: body rolls to the right (+x rotation)


def test_accelerometer_reads_more_than_true_ay_in_a_rolled_body() -> None:
    loads = VerticalLoads(hand_vehicle())
    # phi = 0.0434053 rad; ay_meas = 5 cos(phi) + 9.80665 sin(phi) = 5.420817
    assert abs(loads.measured_ay(5.0) - 5.420817) < 1e-6
    assert abs(loads.correct_ay(5.420817469009605) - 5.0) < 1e-12


@given(st.floats(-15.0, 15.0))
def test_roll_correction_inverts_the_sensor_model(ay: float) -> None:
    loads = VerticalLoads(hand_vehicle(roll_stiffness_front_nmprad=8000.0,
                                      roll_stiffness_rear_nmprad=4000.0))
    assert abs(loads.correct_ay(loads.measured_ay(ay)) - ay) <= 1e-9 * max(1.0, abs(ay))
