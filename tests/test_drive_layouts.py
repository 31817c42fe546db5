"""Drive layouts (issue 14): front-, rear- and all-wheel drive with torques per wheel, per
axle or from an engine, for both methods (docs/explanation/drive_layouts.md derives each).

Hand-worked cases: the synthetic manoeuvres (``tireforce.synthetic``) follow the
estimator's own model exactly for any layout (the drive torque on the axles by the
vehicle's ``front_share``, the undriven wheels free rolling), so each method must converge
to their forces; one steady state is also worked by hand below, and the degraded mode's
assumption (the drive on the configured axle) is checked against the wrong one.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from conftest import hand_vehicle, tuning
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.outputs import (
    FLAG_DEGRADED_NO_TORQUE,
    VALID_FX_FRONT,
    VALID_FX_REAR,
    VALID_FX_REAR_WHEELS,
    VALID_FY_AXLE,
)
from tireforce.params import TuningParams, VehicleParams
from tireforce.synthetic import SyntheticRun, steady_circle, straight_acceleration, synthesize

LAYOUTS: dict[str, dict[str, Any]] = {
    "rwd_wheels": {"layout": "rear_wheel_drive", "torque_source": "measured"},
    "rwd_axle": {"layout": "rear_wheel_drive", "torque_source": "axle", "split_left": 0.5},
    "awd_wheels": {"layout": "all_wheel_drive", "torque_source": "measured",
                   "front_share": 0.4},
    "awd_axle": {"layout": "all_wheel_drive", "torque_source": "axle", "front_share": 0.4},
    "awd_engine": {"layout": "all_wheel_drive", "torque_source": "engine",
                   "engine": {"gear_ratios": [12.0, 8.0], "split_left": 0.5,
                              "front_share": 0.3}},
    "fwd_axle": {"layout": "front_wheel_drive", "torque_source": "axle"},
    "rwd_engine": {"layout": "rear_wheel_drive", "torque_source": "engine",
                   "engine": {"gear_ratios": [12.0, 8.0], "split_left": 0.5}},
}


def layout_vehicle(name: str) -> VehicleParams:
    drive = dict(LAYOUTS[name])
    return hand_vehicle(drive=drive, rear_wheel_inertia_kgm2=1.5)


def run(v: VehicleParams, tu: TuningParams, syn: SyntheticRun,
        torque_valid: bool = True) -> EstimatorOutputs:
    est, inp, out = Estimator(v, tu), EstimatorInputs(), EstimatorOutputs()
    for k in range(len(syn.t_s)):
        syn.fill(k, inp)
        inp.torque_valid = torque_valid
        est.step(float(syn.t_s[k]), inp, out)
    return out


def close(got: float, truth: float, rel: float, floor_n: float) -> bool:
    return abs(got - truth) <= rel * max(abs(truth), floor_n)


@pytest.mark.parametrize("method", ["rls", "kalman"])
@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_each_layout_converges_on_the_steady_circle(layout: str, method: str) -> None:
    """Steady circle R = 100 m at 0.6 g (a 50/50 split: the axle source's own): every
    force of the layout to 0.5 % (FxF, FxR of an undriven axle, the rolling resistance's
    60 N, to 5 N)."""
    v = layout_vehicle(layout)
    tu = tuning(method)
    syn = synthesize(v, tu.sample_rate_hz, steady_circle(split_left=0.5))
    out = run(v, tu, syn)
    k = len(syn.t_s) - 1
    expect = VALID_FY_AXLE | VALID_FX_FRONT | VALID_FX_REAR
    if v.drive.rear_driven:
        expect |= VALID_FX_REAR_WHEELS
    assert out.valid & expect == expect, hex(out.valid)
    columns = ["fy_front", "fy_rear", "fx_front", "fx_rear", "fz_fl", "fz_rr"]
    if v.drive.front_driven:
        columns += ["fx_fl", "fx_fr"]
    if v.drive.rear_driven:
        columns += ["fx_rl", "fx_rr"]
    for c in columns:
        truth = float(syn.truth[c][k])
        got = getattr(out, c + "_n")
        assert close(got, truth, 0.005, 1000.0), (layout, method, c, got, truth)


@pytest.mark.parametrize("method", ["rls", "kalman"])
@pytest.mark.parametrize("layout", ["rwd_axle", "awd_axle"])
def test_each_layout_follows_a_straight_acceleration(layout: str, method: str) -> None:
    """1.5 m/s^2 from 15 m/s: the driven wheels' Fx (eq. 4, the wheels' inertia in it)
    and the axle sums to 1 %."""
    v = layout_vehicle(layout)
    tu = tuning(method)
    syn = synthesize(v, tu.sample_rate_hz, straight_acceleration())
    out = run(v, tu, syn)
    k = len(syn.t_s) - 1
    for c in ("fx_rl", "fx_rr", "fx_rear", "fx_front"):
        truth = float(syn.truth[c][k])
        assert close(getattr(out, c + "_n"), truth, 0.01, 500.0), (c, truth)


def test_rear_wheel_drive_by_hand() -> None:
    """A steady state worked by hand for the rear-wheel-drive rows
    (docs/explanation/drive_layouts.md),
    the hand-worked car (m 1000 kg, Iz 1500, lf 1, lr 1.5, s 1.5, Re 0.3, e 0.003, Iw_r 1.5),
    straight at a steady 20 m/s up a 2.9 % grade, so that the accelerometer reads
    ax = g sin(grade) = 0.5 m/s^2: no steering, so FyF = FyR = 0 and
    m ax + F_drag = FxF + FxR with F_drag = 0.5 * 1.2 * 0.5 * 20^2 = 120 N. Fz by eq. 1-3:
    the static 1000 g lr / (2 L) = 2942 N front, 1961 N rear, and m ax h / (2 L) = 50 N
    moved to the rear: Fz1 = Fz2 = 2892 N, Fz3 = Fz4 = 2011 N. Front wheels free rolling:
    FxF = -(Fz1 + Fz2) e / Re = -57.84 N. So FxR = 500 + 120 + 57.84 = 677.84 N, each rear
    wheel 338.92 N, and at a steady speed (d omega/dt = 0) their torque is
    T = Fx Re + Fz e = 101.676 + 6.033 = 107.709 Nm. The estimate of FxF is then the front
    rolling resistance again, -57.84 N."""
    v = layout_vehicle("rwd_wheels")
    fz_front, fz_rear = 2892.0, 2011.0
    assert pytest.approx(fz_front, abs=0.5) == 1000 * 9.80665 * 1.5 / 5.0 - 50.0
    assert pytest.approx(fz_rear, abs=0.5) == 1000 * 9.80665 * 1.0 / 5.0 + 50.0
    fx_front = -2 * fz_front * 0.003 / 0.3
    fx_wheel = 0.5 * (1000 * 0.5 + 120.0 - fx_front)
    torque = fx_wheel * 0.3 + fz_rear * 0.003
    assert torque == pytest.approx(107.709, abs=0.01)
    for method in ("rls", "kalman"):
        tu = tuning(method)
        est, inp, out = Estimator(v, tu), EstimatorInputs(), EstimatorOutputs()
        dt = tu.sample_time_s
        for k in range(400):
            t = k * dt
            speed = 20.0
            for w in ("fl", "fr", "rl", "rr"):
                setattr(inp, f"wheel_speed_{w}_radps", speed / 0.3)
            inp.ax_mps2 = 0.5
            inp.ay_mps2 = inp.yaw_rate_radps = inp.steering_wheel_angle_rad = 0.0
            inp.torque_rl_nm = inp.torque_rr_nm = torque
            inp.brake_active = False
            est.step(t, inp, out)
        assert out.valid & VALID_FX_REAR_WHEELS
        assert out.fx_rl_n == pytest.approx(338.92, abs=0.01), method
        assert out.fx_rr_n == pytest.approx(338.92, abs=0.01), method
        assert out.fx_rear_n == pytest.approx(677.84, abs=0.02), method
        assert out.fx_front_n == pytest.approx(-57.84, abs=0.05), method
        assert out.fx_fl_n == pytest.approx(0.5 * out.fx_front_n), method


@pytest.mark.parametrize("method", ["rls", "kalman"])
@pytest.mark.parametrize("layout", ["rwd_wheels", "awd_axle"])
def test_degraded_mode_assumes_the_configured_axle(layout: str, method: str) -> None:
    """No torque signal: FyF, FyR from the balance with the drive on the configured axle(s)
    (front_share), flagged degraded, to 1 % on the steady circle; the same car described
    as front-wheel drive puts m ax sin d on the wrong axle and misses FyF by more (here
    the circle's drive force is only the drag and rolling resistance: 1.5 % at most)."""
    v = layout_vehicle(layout)
    tu = tuning(method)
    syn = synthesize(v, tu.sample_rate_hz, steady_circle(split_left=0.5))
    out = run(v, tu, syn, torque_valid=False)
    k = len(syn.t_s) - 1
    assert out.valid & (VALID_FY_AXLE | FLAG_DEGRADED_NO_TORQUE) == (
        VALID_FY_AXLE | FLAG_DEGRADED_NO_TORQUE)
    assert not out.valid & (VALID_FX_FRONT | VALID_FX_REAR | VALID_FX_REAR_WHEELS)
    fyf = float(syn.truth["fy_front"][k])
    fyr = float(syn.truth["fy_rear"][k])
    err_right = abs(out.fy_front_n - fyf)
    assert close(out.fy_front_n, fyf, 0.01, 0.0), (out.fy_front_n, fyf)
    assert close(out.fy_rear_n, fyr, 0.01, 0.0), (out.fy_rear_n, fyr)
    wrong = hand_vehicle(rear_wheel_inertia_kgm2=1.5)  # front-wheel drive
    out_wrong = run(wrong, tu, syn, torque_valid=False)
    assert abs(out_wrong.fy_front_n - fyf) > err_right


def test_rear_and_axle_inputs_need_the_drive() -> None:
    """An unknown torque source or layout key says what to write; a rear-driven car needs
    its rear wheels' inertia."""
    with pytest.raises(Exception, match="rear_wheel_inertia_kgm2"):
        hand_vehicle(drive={"layout": "rear_wheel_drive"})
    v = layout_vehicle("awd_engine")
    assert v.drive.engine is not None and math.isclose(v.drive.front_share, 0.3)


def steady_steered(v: VehicleParams, method: str, torques: tuple[float, float, float, float],
                   delta_rad: float = 0.05, steps: int = 1000) -> EstimatorOutputs:
    """Hold one steady state: 20 m/s, every wheel at 20 / 0.3 rad/s (d omega/dt = 0), road
    wheels at ``delta_rad``, ax = ay = 0, no yaw rate (so dr/dt = 0, no load transfer,
    k = 0), the wheel torques T1..T4 per wheel."""
    tu = tuning(method)
    est, inp, out = Estimator(v, tu), EstimatorInputs(), EstimatorOutputs()
    for k in range(steps):
        for w in ("fl", "fr", "rl", "rr"):
            setattr(inp, f"wheel_speed_{w}_radps", 20.0 / 0.3)
        inp.ax_mps2 = inp.ay_mps2 = inp.yaw_rate_radps = 0.0
        inp.steering_wheel_angle_rad = delta_rad * v.steering_ratio
        inp.torque_fl_nm, inp.torque_fr_nm, inp.torque_rl_nm, inp.torque_rr_nm = torques
        inp.brake_active = False
        est.step(k * tu.sample_time_s, inp, out)
    return out


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_all_wheel_drive_rows_by_hand(method: str) -> None:
    """The all-wheel-drive rows (docs/explanation/drive_layouts.md) on a steady state worked by
    hand, the
    hand-worked car with a torque per wheel, T = 60, 120, 90, 180 Nm, steered d = 0.05 rad
    with no ay and no yaw rate: the yaw moment of the drive forces alone. Fz by eq. 1-3
    with ax = ay = 0: 1000 g 1.5 / 5 = 2942.0 N front, 1961.3 N rear, so eq. 4 (d omega/dt
    = 0): Fx_i = (T_i - Fz_i e) / Re = 170.58, 370.58, 280.39, 580.39 N. Y2 = m ay - FxF
    sin d = -541.16 x 0.04998 = -27.05 = cos d FyF + FyR; Y3 = Iz dr/dt - FxF lf sin d -
    (Fx2 - Fx1) s_f/2 cos d - (Fx4 - Fx3) s_r/2 = -(27.05 + 149.81 + 225) = -401.86 = lf cos d
    FyF - lr FyR. So FyF = (-401.86 - 1.5 x 27.05) / (cos d + 1.5 cos d) = -177.2 N and
    FyR = -27.05 + 177.2 cos d = 149.9 N (the rear axle's force against the front's)."""
    v = hand_vehicle(drive={"layout": "all_wheel_drive", "front_share": 0.4},
                     rear_wheel_inertia_kgm2=1.5)
    out = steady_steered(v, method, (60.0, 120.0, 90.0, 180.0))
    fz_f = 1000 * 9.80665 * 1.5 / 5.0
    fz_r = 1000 * 9.80665 * 1.0 / 5.0
    fx = [(t - fz * 0.003) / 0.3 for t, fz in ((60.0, fz_f), (120.0, fz_f), (90.0, fz_r),
                                                (180.0, fz_r))]
    assert fx == pytest.approx([170.58, 370.58, 280.39, 580.39], abs=0.01)
    sd, cd = math.sin(0.05), math.cos(0.05)
    fxf = fx[0] + fx[1]
    y2 = -fxf * sd
    y3 = -(fxf * 1.0 * sd + (fx[1] - fx[0]) * 0.75 * cd + (fx[3] - fx[2]) * 0.75)
    fyf = (y3 + 1.5 * y2) / (1.0 * cd + 1.5 * cd)  # a FyF - lr (y2 - cd FyF) = y3
    fyr = y2 - cd * fyf
    assert (fyf, fyr) == (pytest.approx(-177.2, abs=0.1), pytest.approx(149.9, abs=0.1))
    assert out.valid & VALID_FY_AXLE and out.valid & VALID_FX_REAR_WHEELS
    for got, want in zip((out.fx_fl_n, out.fx_fr_n, out.fx_rl_n, out.fx_rr_n), fx,
                         strict=True):
        assert got == pytest.approx(want, abs=0.05), method
    assert out.fy_front_n == pytest.approx(fyf, abs=0.5), method
    assert out.fy_rear_n == pytest.approx(fyr, abs=0.5), method
    assert out.fx_front_n == pytest.approx(fxf, abs=0.1)
    assert out.fx_rear_n == pytest.approx(fx[2] + fx[3], abs=0.1)


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_rear_wheel_drive_rows_by_hand(method: str) -> None:
    """The rear-wheel-drive rows, theta = [FyF, FyR, FxF] (docs/explanation/drive_layouts.md), on
    the
    same steady state with T3 = 90, T4 = 180 Nm (the front wheels free): Fx3, Fx4 = 280.39,
    580.39 N (eq. 4), FxR = 860.78 N, F_drag = 120 N, M_rr,F = 0 (equal front loads), and
    the three rows, solved here as written in the docs page:
    Y1 = m ax + F_drag - FxR = -740.78 = -sin d FyF + cos d FxF;
    Y2 = m ay = 0 = cos d FyF + FyR + sin d FxF;
    Y3 = Iz dr/dt - (Fx4 - Fx3) s_r/2 = -225 = lf cos d FyF - lr FyR + lf sin d FxF."""
    v = layout_vehicle("rwd_wheels")
    out = steady_steered(v, method, (0.0, 0.0, 90.0, 180.0))
    fz_r = 1000 * 9.80665 * 1.0 / 5.0
    fx3, fx4 = (90.0 - fz_r * 0.003) / 0.3, (180.0 - fz_r * 0.003) / 0.3
    sd, cd = math.sin(0.05), math.cos(0.05)
    h = np.array([[-sd, 0.0, cd], [cd, 1.0, sd], [cd, -1.5, sd]])
    y = np.array([120.0 - fx3 - fx4, 0.0, -(fx4 - fx3) * 0.75])
    fyf, fyr, fxf = np.linalg.solve(h, y)
    assert fxf == pytest.approx(-744.3, abs=0.1)  # the balance: what keeps ax = 0
    assert out.valid & (VALID_FY_AXLE | VALID_FX_FRONT | VALID_FX_REAR_WHEELS) == (
        VALID_FY_AXLE | VALID_FX_FRONT | VALID_FX_REAR_WHEELS)
    assert out.fx_rl_n == pytest.approx(fx3, abs=0.05)
    assert out.fx_rr_n == pytest.approx(fx4, abs=0.05)
    assert out.fy_front_n == pytest.approx(fyf, abs=0.5), method
    assert out.fy_rear_n == pytest.approx(fyr, abs=0.5), method
    assert out.fx_front_n == pytest.approx(fxf, abs=0.5), method
    assert out.fx_fl_n == pytest.approx(0.5 * fxf, abs=0.25)
