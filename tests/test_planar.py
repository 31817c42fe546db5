"""The two-track RLS rows (eq. 12-16) by hand, and the mode logic with its blend."""

from __future__ import annotations

import itertools
import math

from conftest import hand_vehicle, tuning
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.outputs import (
    MODE_COMBINED,
    MODE_STRAIGHT,
    MODE_TO_COMBINED,
    MODE_TO_STRAIGHT,
    VALID_FY_AXLE,
)
from tireforce.estimator.planar import PlanarForces
from tireforce.sim.scenarios import smooth
from tireforce.synthetic import Manoeuvre, synthesize


def test_rows_hand_worked_without_steering() -> None:
    # Conftest vehicle: m = 1000 kg, Iz = 1500 kg m^2, lf = 1.0 m, lr = 1.5 m, 0.5 rho CdA = 0.3.
    # d = 0: H1 = [0, 0, 1], H2 = [1, 1, 0], H3 = [lf, -lr, 0].
    # ax = 0.5, vx = 20 m/s: drag = 0.3 * 400 = 120 N; Fx1 = Fx2 = 200 N
    #   Y1 = 1000 * 0.5 + 120 - 400 = 220 N                    -> FxR = 220 N
    # ay = 4: Y2 = 4000 N = FyF + FyR
    # dr/dt = 0.2: Y3 = 1500 * 0.2 = 300 Nm = 1.0 FyF - 1.5 FyR -> FyR = 1480 N, FyF = 2520 N
    p = PlanarForces(hand_vehicle(), tuning())
    for k in range(300):  # ay = 4 keeps it in combined mode (no steering)
        p.update(k * 0.01, 0.5, 4.0, 0.2, 0.0, 0.0, 20.0, 200.0, 200.0, 3000.0, 3000.0, 0.0)
    assert p.mode == MODE_COMBINED
    assert abs(p.fyf - 2520.0) < 1e-6
    assert abs(p.fyr - 1480.0) < 1e-6
    assert abs(p.fxr - 220.0) < 1e-6


def test_rows_hand_worked_with_steering_and_torque_vectoring() -> None:
    # d = 0.1 rad, Fx1 = 100 N, Fx2 = 300 N, Fz1 = 2000 N, Fz2 = 4000 N -> k = -1/3.
    # Chosen theta = (FyF, FyR, FxR) = (3000, 2000, -100); the measurements it implies:
    d, fyf, fyr, fxr = 0.1, 3000.0, 2000.0, -100.0
    sd, cd = math.sin(d), math.cos(d)
    m, iz, lf, lr, hs, drag = 1000.0, 1500.0, 1.0, 1.5, 0.75, 0.3 * 25.0**2
    k = (2000.0 - 4000.0) / 6000.0
    ax = (400.0 * cd + fxr - fyf * sd - drag) / m  # eq. 5
    ay = (fyf * cd + fyr + 400.0 * sd) / m  # eq. 6
    yaw_acc = (fyf * lf * cd + k * fyf * hs * sd - fyr * lr + 200.0 * hs * cd
               + 400.0 * lf * sd) / iz  # eq. 7 with Fy1 - Fy2 = k FyF
    p = PlanarForces(hand_vehicle(), tuning())
    for i in range(300):
        p.update(i * 0.01, ax, ay, yaw_acc, 10.0 * d, d, 25.0, 100.0, 300.0, 2000.0, 4000.0,
                 0.0)
    assert p.mode == MODE_COMBINED
    assert abs(p.fyf - fyf) < 1e-6
    assert abs(p.fyr - fyr) < 1e-6
    assert abs(p.fxr - fxr) < 1e-6


def corner_then_straight(split_left: float) -> Manoeuvre:
    """Accelerating at 2 m/s^2 from 15 m/s: straight, a left corner of R = 80 m from 2 to
    6 s, straight again to 14 s."""
    def curvature(t: float) -> float:
        return (smooth(t, 2.0, 3.0) - smooth(t, 5.0, 6.0)) / 80.0
    return Manoeuvre(name="corner", description="corner", duration_s=14.0,
                     speed_mps=lambda t: 15.0 + 2.0 * t, accel_mps2=lambda t: 2.0,
                     curvature_pm=curvature, split_left=split_left)


def run(man: Manoeuvre, **tuning_changes: float) -> tuple[list[int], list[float], list[float]]:
    v = hand_vehicle()
    tu = tuning(**tuning_changes)
    syn = synthesize(v, tu.sample_rate_hz, man)
    est, inp, out = Estimator(v, tu), EstimatorInputs(), EstimatorOutputs()
    modes, fyf, fxr = [], [], []
    for k, t in enumerate(syn.t_s):
        syn.fill(k, inp)
        est.step(float(t), inp, out)
        modes.append(out.mode)
        fyf.append(out.fy_front_n)
        fxr.append(out.fx_rear_n)
    return modes, fyf, fxr


def test_mode_sequence_with_hold_and_overlap_times() -> None:
    modes, fyf, _ = run(corner_then_straight(0.5))
    dt = 0.01
    first = {m: modes.index(m) * dt for m in (MODE_TO_COMBINED, MODE_COMBINED,
                                              MODE_TO_STRAIGHT)}
    # Steering passes the threshold shortly after 2 s; +0.05 s hold; then the restarted
    # combined RLS warms up for warmup_s.
    assert 2.0 < first[MODE_TO_COMBINED] < 2.3
    warmup_s = tuning().warmup_s
    assert abs(first[MODE_COMBINED] - first[MODE_TO_COMBINED] - warmup_s) < 0.015
    # Back to straight 2 s after the excitation ends (a little before 6 s), over 0.3 s.
    assert 7.5 < first[MODE_TO_STRAIGHT] < 8.1
    straight_again = modes.index(MODE_STRAIGHT, modes.index(MODE_TO_STRAIGHT))
    assert abs((straight_again - modes.index(MODE_TO_STRAIGHT)) * dt - 0.3) < 0.015
    assert modes[-1] == MODE_STRAIGHT
    assert all(f == 0.0 for f, m in zip(fyf, modes, strict=True) if m == MODE_STRAIGHT)


def test_blend_has_no_discontinuity() -> None:
    # With a 30/70 split the car needs FyF ~ -300 N in a straight line (the torque's yaw
    # moment): the straight mode's FyF = 0 differs from the combined estimate.
    modes, fyf, _ = run(corner_then_straight(0.3))
    switch = modes.index(MODE_TO_STRAIGHT)
    before = abs(fyf[switch - 1])
    assert before > 200.0
    jumps = [abs(b - a) for a, b in zip(fyf[switch - 1:switch + 40], fyf[switch:switch + 41],
                                        strict=True)]
    assert max(jumps) <= before / 30.0 * 1.1  # spread over the 0.3 s = 30 steps of overlap
    modes0, fyf0, _ = run(corner_then_straight(0.3), modes__overlap_s=0.0)
    s0 = next(i for i in range(1, len(modes0))
              if modes0[i] == MODE_STRAIGHT and modes0[i - 1] == MODE_COMBINED)
    assert abs(fyf0[s0] - fyf0[s0 - 1]) > 200.0  # without the overlap: a jump


def test_lateral_acceleration_keeps_combined_mode_on_a_banked_road() -> None:
    v = hand_vehicle()
    est, inp, out = Estimator(v, tuning()), EstimatorInputs(), EstimatorOutputs()
    for w in ("fl", "fr", "rl", "rr"):
        setattr(inp, f"wheel_speed_{w}_radps", 60.0)
    inp.steering_wheel_angle_rad = 0.0
    inp.ay_mps2 = 1.0  # turning without steering: road banking
    for k in range(500):
        est.step(k * 0.01, inp, out)
    assert out.mode == MODE_COMBINED
    inp.ay_mps2 = 0.0
    for k in range(500, 1000):
        est.step(k * 0.01, inp, out)
    assert out.mode == MODE_STRAIGHT


def test_excitation_during_the_blend_turns_it_back() -> None:
    """Combined -> (quiet 2 s) -> blend to straight -> excited again halfway: the weight
    of the combined estimator goes back up, no restart, no step in the output."""
    p = PlanarForces(hand_vehicle(), tuning())
    args = (0.0, 0.0, 0.0, 20.0, 200.0, 200.0, 3000.0, 3000.0, 0.0)  # yaw acc .. M_rr

    def step(k: int, steer: float, ay: float) -> None:
        p.update(k * 0.01, 0.5, ay, args[0], steer, 0.05 if steer else 0.0, *args[3:])

    k = 0
    for k in range(100):
        step(k, 0.5, 4.0)
    assert p.mode == MODE_COMBINED
    fyf_combined = p.fyf
    assert fyf_combined > 1000.0
    # ay below the threshold (0.3), no steering: after 2 s the blend starts.
    while p.mode != MODE_TO_STRAIGHT:
        k += 1
        step(k, 0.0, 0.1)
    outputs, modes = [p.fyf], []
    for _ in range(15):  # halfway through the 0.3 s blend
        k += 1
        step(k, 0.0, 0.1)
        outputs.append(p.fyf)
        modes.append(p.mode)
    restarts_before = p.combined.n
    for _ in range(40):
        k += 1
        step(k, 0.5, 0.1)
        outputs.append(p.fyf)
        modes.append(p.mode)
    assert MODE_STRAIGHT not in modes
    assert modes[-1] == MODE_COMBINED
    assert p.combined.n > restarts_before  # not restarted: it kept counting
    jumps = [abs(b - a) for a, b in itertools.pairwise(outputs)]
    assert max(jumps) < 0.1 * abs(fyf_combined)


def test_braking_through_a_turn_in_does_not_skip_the_warm_up() -> None:
    """The reviewer's case: braking while the steering turns in, then releasing. The mode
    decision waits for updating steps; the restarted combined RLS must warm up before its
    lateral forces are flagged valid."""
    from tireforce.estimator.outputs import HEALTH_BRAKING, VALID_FY_AXLE

    v = hand_vehicle()
    tu = tuning()
    man = corner_then_straight(0.5)
    syn = synthesize(v, tu.sample_rate_hz, man)
    est, inp, out = Estimator(v, tu), EstimatorInputs(), EstimatorOutputs()
    brake_until = 2.6  # steering crosses its threshold at about 2.1 s, during the braking
    first_valid_after = None
    for k, t in enumerate(syn.t_s):
        syn.fill(k, inp)
        inp.brake_active = 1.5 <= t < brake_until
        est.step(float(t), inp, out)
        if inp.brake_active:
            assert out.input_health & HEALTH_BRAKING
            assert not out.valid & VALID_FY_AXLE
        elif t >= brake_until and first_valid_after is None and out.valid & VALID_FY_AXLE:
            first_valid_after = float(t)
    assert first_valid_after is not None
    warm = tu.warmup_s
    # 0.05 s hold + warm-up from the first updated step after the brake is released
    assert first_valid_after >= brake_until + warm - 0.011


def test_straight_driving_zero_is_not_valid_once_steering_starts() -> None:
    """While the switch to combined waits out combined_hold_s, the car already turns:
    FyF = FyR = 0 must not go out flagged valid (it did before, 7 sigma off in a lane
    change); before the steering reaches its threshold it may."""
    v = hand_vehicle()
    tu = tuning(modes__combined_hold_s=0.1)
    syn = synthesize(v, tu.sample_rate_hz, corner_then_straight(0.5))
    est, inp, out = Estimator(v, tu), EstimatorInputs(), EstimatorOutputs()
    threshold = tu.modes.steer_threshold_rad
    held = 0
    for k, t in enumerate(syn.t_s):
        syn.fill(k, inp)
        est.step(float(t), inp, out)
        steering = abs(inp.steering_wheel_angle_rad) > threshold
        if out.mode == MODE_STRAIGHT and steering:
            held += 1
            assert not out.valid & VALID_FY_AXLE, t
        if 1.0 < t < 2.0:  # straight, before the corner: the zero is valid
            assert out.valid & VALID_FY_AXLE
    assert held >= 5  # the 0.1 s hold was seen
