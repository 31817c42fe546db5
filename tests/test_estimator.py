"""The whole step: convergence to known forces, validity, input health, faults."""

from __future__ import annotations

import math

import pytest

from conftest import hand_vehicle, tuning, with_method
from tireforce.config import GRAVITY_MPS2, TireforceConfig, TuningParams, VehicleParams
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.outputs import (
    FLAG_DEGRADED_NO_TORQUE,
    FLAG_FY_WHEEL_APPROXIMATE,
    HEALTH_BRAKE,
    HEALTH_BRAKING,
    HEALTH_TIMING,
    HEALTH_TORQUE,
    HEALTH_YAW_RATE,
    MODE_COMBINED,
    MODE_STRAIGHT,
    VALID_ALL,
    VALID_FX_FRONT,
    VALID_FX_REAR,
    VALID_FY_AXLE,
    VALID_FZ,
)
from tireforce.synthetic import (
    TRUTH_COLUMNS,
    SyntheticRun,
    demo_drive,
    steady_circle,
    straight_acceleration,
    synthesize,
)


def replay(v: VehicleParams, tu: TuningParams, syn: SyntheticRun,
           last: int | None = None) -> tuple[Estimator, EstimatorOutputs]:
    est, inp, out = Estimator(v, tu), EstimatorInputs(), EstimatorOutputs()
    n = len(syn.t_s) if last is None else last + 1
    for k in range(n):
        syn.fill(k, inp)
        est.step(float(syn.t_s[k]), inp, out)
    return est, out


def assert_within(out: EstimatorOutputs, syn: SyntheticRun, k: int, rel: float,
                  floor_n: float) -> None:
    """Every force within ``rel`` of the truth, or of ``floor_n`` for small forces."""
    for column in TRUTH_COLUMNS:
        truth = float(syn.truth[column][k])
        got = getattr(out, column + "_n")
        assert abs(got - truth) <= rel * max(abs(truth), floor_n), (column, got, truth)


def test_steady_state_cornering_converges(rls_config: TireforceConfig) -> None:
    """Steady circle R = 100 m at 0.6 g, 30/70 drive split: every force to 0.5 %
    (in fact to 1e-6 relative: the synthetic car follows the estimator's model). The RLS;
    the kalman method's: tests/test_kalman.py."""
    config = rls_config
    syn = synthesize(config.vehicle, config.tuning.sample_rate_hz, steady_circle())
    _, out = replay(config.vehicle, config.tuning, syn)
    assert out.mode == MODE_COMBINED
    assert out.valid == VALID_ALL | FLAG_FY_WHEEL_APPROXIMATE
    assert_within(out, syn, len(syn.t_s) - 1, 0.005, 0.0)
    assert_within(out, syn, len(syn.t_s) - 1, 1e-6, 1.0)
    assert out.fy_front_n + out.fy_rear_n == pytest.approx(
        config.vehicle.mass_kg * 0.6 * GRAVITY_MPS2, rel=0.01)


def test_straight_acceleration_converges(rls_config: TireforceConfig) -> None:
    """1.5 m/s^2 from 15 m/s: the drag grows with v^2, so the forces ramp and the RLS with
    forgetting lags by ~ lambda / (1 - lambda) samples. Within 0.5 % of each force, or of
    0.1 m g for the small ones (FxR, the rear rolling resistance of ~ -100 N)."""
    config = rls_config
    syn = synthesize(config.vehicle, config.tuning.sample_rate_hz, straight_acceleration())
    _, out = replay(config.vehicle, config.tuning, syn)
    assert out.mode == MODE_STRAIGHT
    assert out.valid & (VALID_FX_FRONT | VALID_FY_AXLE | VALID_FX_REAR | VALID_FZ) == (
        VALID_FX_FRONT | VALID_FY_AXLE | VALID_FX_REAR | VALID_FZ)
    assert_within(out, syn, len(syn.t_s) - 1, 0.005, 0.1 * config.vehicle.mass_kg * 9.81)


def test_torque_delay_lines_the_torque_up() -> None:
    v = hand_vehicle(drive={"torque_delay_s": 0.07})
    syn = synthesize(v, 100.0, steady_circle())
    _, out = replay(v, tuning(), syn)
    assert_within(out, syn, len(syn.t_s) - 1, 1e-6, 1.0)
    # In a transient, with almost no forgetting memory (Fx = y / Re each step), only the
    # configured delay gives the true Fx; the undelayed torque is 0.07 s early.
    tu = tuning(wheel_force_rls__forgetting_factor=0.01)
    syn_d = synthesize(v, 100.0, demo_drive())
    k = 350  # the acceleration fades out between 3 and 4 s
    _, good = replay(v, tu, syn_d, last=k)
    _, bad = replay(hand_vehicle(), tu, syn_d, last=k)
    truth = float(syn_d.truth["fx_fr"][k])
    assert abs(good.fx_fr_n - truth) < 1e-3 * abs(truth)  # 1 % memory of the last step
    assert abs(bad.fx_fr_n - truth) > 10.0


def test_engine_torque_source() -> None:
    v = hand_vehicle(drive={"torque_source": "engine",
                            "engine": {"gear_ratios": [12.0], "split_left": 0.5}})
    syn = synthesize(v, 100.0, steady_circle(split_left=0.5))
    _, out = replay(v, tuning(), syn)
    assert_within(out, syn, len(syn.t_s) - 1, 1e-6, 1.0)


def test_first_step_and_warm_up(config: TireforceConfig) -> None:
    syn = synthesize(config.vehicle, 100.0, steady_circle())
    est, inp, out = Estimator(config.vehicle, config.tuning), EstimatorInputs(), EstimatorOutputs()
    syn.fill(0, inp)
    est.step(0.0, inp, out)
    delay = round(config.vehicle.drive.torque_delay_s * 100)
    # no previous step: no derivatives; no torque yet out of the delay line
    assert out.input_health == HEALTH_TIMING | (HEALTH_TORQUE if delay else 0)
    assert out.valid == VALID_FZ
    # Fx updates from the step the delay line gives its first torque (not before step 1,
    # which has the first derivatives), and is valid after warmup_s of updates.
    warm = max(1, delay) + round(config.tuning.warmup_s * 100) - 1
    for k in range(1, warm):
        syn.fill(k, inp)
        est.step(float(syn.t_s[k]), inp, out)
        assert not out.valid & VALID_FX_FRONT
    for k in range(warm, warm + 5):
        syn.fill(k, inp)
        est.step(float(syn.t_s[k]), inp, out)
    assert out.valid & VALID_FX_FRONT
    assert est.timing_faults == 0


class Drive:
    """A steady-circle run that a test can disturb step by step."""

    def __init__(self, config: TireforceConfig) -> None:
        self.syn = synthesize(config.vehicle, 100.0, steady_circle(duration_s=20.0))
        self.est = Estimator(config.vehicle, config.tuning)
        self.inp = EstimatorInputs()
        self.out = EstimatorOutputs()
        self.k = 0

    def steps(self, n: int, t_offset: float = 0.0, **override: object) -> list[tuple[int, int]]:
        seen = []
        for _ in range(n):
            self.syn.fill(self.k, self.inp)
            for name, value in override.items():
                setattr(self.inp, name, value)
            self.est.step(float(self.syn.t_s[self.k]) + t_offset, self.inp, self.out)
            seen.append((self.out.valid, self.out.input_health))
            self.k += 1
        return seen


METHODS = ("rls", "kalman")


def settled(method: str) -> float:
    """How close a disturbed run comes back to the clean one: the RLS to rounding; the
    kalman method's tyre model is fitted on what it saw, disturbance included (10 s of
    memory), and its filters restart after the gap."""
    return 1e-6 if method == "rls" else 5e-3


@pytest.mark.parametrize("method", METHODS)
def test_missing_torque_invalidates_what_depends_on_it(config: TireforceConfig,
                                                       method: str) -> None:
    config = with_method(config, method)
    d = Drive(config)
    d.steps(300)
    # The torque in use is torque_delay_s old: the dropout shows that much later (the
    # kalman method averages over +-h samples around that time: h earlier, h later).
    h = config.tuning.kalman.torque_window_half_width if method == "kalman" else 0
    delay = round(config.vehicle.drive.torque_delay_s * 100)
    seen = d.steps(50, torque_valid=False)
    assert all(v == VALID_ALL | FLAG_FY_WHEEL_APPROXIMATE and h == 0
               for v, h in seen[:delay - h])
    for valid, health in seen[delay - h:]:
        assert health & HEALTH_TORQUE
        assert not valid & (VALID_FX_FRONT | VALID_FX_REAR)
        assert valid & VALID_FZ
        # the axle lateral forces go on in the degraded mode, flagged as such
        assert valid & VALID_FY_AXLE and valid & FLAG_DEGRADED_NO_TORQUE
    # Recovers by itself after the delay and warmup_s of consecutive updates, not before
    # (the kalman method's wheel filters restart at the first update: one step more).
    warm = round(config.tuning.warmup_s * 100) + (1 if method == "kalman" else 0)
    seen = d.steps(delay + h + warm + 1)
    assert all(hh & HEALTH_TORQUE and v & FLAG_DEGRADED_NO_TORQUE
               for v, hh in seen[:delay + h])
    assert all(hh == 0 for _, hh in seen[delay + h:])
    assert all(not v & VALID_FX_FRONT for v, _ in seen[:delay + h + warm - 1])
    assert seen[-1][0] == VALID_ALL | FLAG_FY_WHEEL_APPROXIMATE


def test_degraded_mode_without_torque_estimates_the_axle_lateral_forces(
        config: TireforceConfig) -> None:
    """No torque signal at all (a car like the RAV4 in ../shared/real): FyF, FyR from the
    degraded mode; with an open differential (even split) they are right to 0.5 %."""
    syn = synthesize(config.vehicle, 100.0, steady_circle(split_left=0.5))
    est, inp, out = Estimator(config.vehicle, config.tuning), EstimatorInputs(), EstimatorOutputs()
    for k in range(len(syn.t_s)):
        syn.fill(k, inp)
        inp.torque_valid = False
        est.step(float(syn.t_s[k]), inp, out)
    k = len(syn.t_s) - 1
    assert out.valid & FLAG_DEGRADED_NO_TORQUE and out.valid & VALID_FY_AXLE
    assert not out.valid & (VALID_FX_FRONT | VALID_FX_REAR)
    for column in ("fy_front", "fy_rear", "fy_fl", "fy_fr"):
        truth = float(syn.truth[column][k])
        assert getattr(out, column + "_n") == pytest.approx(truth, rel=0.005), column
    # the assumed drive force is published (flagged invalid), not silently zero
    assert out.fx_fl_n == pytest.approx(out.fx_fr_n)
    assert out.fx_fl_n + out.fx_fr_n == pytest.approx(
        float(syn.truth["fx_fl"][k] + syn.truth["fx_fr"][k]), rel=0.05)


@pytest.mark.parametrize("method", METHODS)
def test_nan_yaw_rate_does_not_poison_the_state(config: TireforceConfig, method: str) -> None:
    config = with_method(config, method)
    clean = Drive(config)
    clean.steps(900)
    d = Drive(config)
    d.steps(300)
    seen = d.steps(100, yaw_rate_radps=math.nan)
    assert all(h & HEALTH_YAW_RATE and not v & VALID_FY_AXLE for v, h in seen)
    assert d.est.rls_resets == 0
    d.steps(500)
    assert d.out.fy_front_n == pytest.approx(clean.out.fy_front_n, rel=settled(method))
    assert d.out.fy_rear_n == pytest.approx(clean.out.fy_rear_n, rel=settled(method))
    assert d.out.valid == VALID_ALL | FLAG_FY_WHEEL_APPROXIMATE


def test_inf_torque_is_an_unhealthy_input() -> None:
    v = hand_vehicle()
    est, inp, out = Estimator(v, tuning()), EstimatorInputs(), EstimatorOutputs()
    inp.torque_fl_nm = math.inf
    for k in range(50):
        est.step(k * 0.01, inp, out)
    assert out.input_health & HEALTH_TORQUE
    assert not out.valid & VALID_FX_FRONT
    assert all(math.isfinite(getattr(out, c + "_n")) for c in TRUTH_COLUMNS)


def test_braking_invalidates_eq4_and_the_planar_balance(config: TireforceConfig) -> None:
    d = Drive(config)
    d.steps(300)
    for valid, health in d.steps(20, brake_active=True, brake_pressure_valid=False):
        assert health & HEALTH_BRAKING
        assert not valid & (VALID_FX_FRONT | VALID_FY_AXLE | VALID_FX_REAR)
        assert valid & VALID_FZ
    for valid, health in d.steps(20, brake_valid=False):
        assert health & HEALTH_BRAKE
        assert not valid & VALID_FX_FRONT
    assert d.steps(25)[-1][0] & VALID_FX_FRONT


def test_time_jumps_are_counted_and_skip_derivatives(config: TireforceConfig) -> None:
    d = Drive(config)
    d.steps(300)
    seen = d.steps(1, t_offset=3600.0)  # an hour forward
    assert seen[0][1] & HEALTH_TIMING
    assert not seen[0][0] & VALID_FX_FRONT
    assert d.steps(1, t_offset=3600.0)[0][1] == 0  # regular again from the new time base
    seen = d.steps(1)  # back by an hour
    assert seen[0][1] & HEALTH_TIMING
    assert d.est.timing_faults == 2
    assert d.steps(25)[-1][0] == VALID_ALL | FLAG_FY_WHEEL_APPROXIMATE
    assert all(math.isfinite(getattr(d.out, c + "_n")) for c in TRUTH_COLUMNS)


@pytest.mark.parametrize("method", METHODS)
def test_a_missed_step_is_not_a_fault(config: TireforceConfig, method: str) -> None:
    d = Drive(with_method(config, method))
    d.steps(300)
    d.k += 1  # one step skipped: h = 2 dt, still differentiable
    seen = d.steps(1)
    assert seen[0] == (VALID_ALL | FLAG_FY_WHEEL_APPROXIMATE, 0)


def test_outputs_of_invalid_groups_hold_finite_values() -> None:
    v = hand_vehicle()
    est, inp, out = Estimator(v, tuning()), EstimatorInputs(), EstimatorOutputs()
    inp.ax_valid = False
    for k in range(10):
        est.step(k * 0.01, inp, out)
    assert out.valid == 0
    assert all(math.isfinite(getattr(out, c + "_n")) for c in TRUTH_COLUMNS)


@pytest.mark.parametrize(("name", "value", "bit"), [
    ("wheel_speed_fl_radps", 1e4, "HEALTH_WHEEL_SPEED"),
    ("ax_mps2", 50.0 * 9.81, "HEALTH_AX"),
    ("ay_mps2", -1e305, "HEALTH_AY"),
    ("steering_wheel_angle_rad", 40.0, "HEALTH_STEERING"),
    ("yaw_rate_radps", 20.0, "HEALTH_YAW_RATE"),
    ("torque_fr_nm", 1e6, "HEALTH_TORQUE"),
])
@pytest.mark.parametrize("method", METHODS)
def test_implausible_values_are_unhealthy_and_do_not_poison(
        config: TireforceConfig, name: str, value: float, bit: str, method: str) -> None:
    from tireforce.estimator import outputs as o

    config = with_method(config, method)
    h = config.tuning.kalman.torque_window_half_width if method == "kalman" else 0

    clean = Drive(config)
    clean.steps(700)
    d = Drive(config)
    d.steps(300)
    # A bad torque shows torque_delay_s late (the torque in use is that old).
    late = round(config.vehicle.drive.torque_delay_s * 100) - h if bit == "HEALTH_TORQUE" else 0
    for valid, health in d.steps(50, **{name: value})[late:]:
        assert health & getattr(o, bit)
        if bit in ("HEALTH_AX", "HEALTH_AY"):
            assert not valid & VALID_FZ
        if bit == "HEALTH_TORQUE":  # the degraded mode carries on
            assert not valid & VALID_FX_FRONT and valid & FLAG_DEGRADED_NO_TORQUE
        else:
            assert not valid & VALID_FY_AXLE
    assert all(math.isfinite(getattr(d.out, c + "_n")) for c in TRUTH_COLUMNS)
    d.steps(350)
    assert d.out.fy_front_n == pytest.approx(clean.out.fy_front_n, rel=settled(method))
    assert d.out.fx_fl_n == pytest.approx(clean.out.fx_fl_n, rel=settled(method))
    assert d.out.valid == VALID_ALL | FLAG_FY_WHEEL_APPROXIMATE


def test_unknown_gear_is_an_unhealthy_torque() -> None:
    v = hand_vehicle(drive={"torque_source": "engine",
                            "engine": {"gear_ratios": [12.0, 8.0], "split_left": 0.5}})
    est, inp, out = Estimator(v, tuning()), EstimatorInputs(), EstimatorOutputs()
    inp.gear = 3
    for k in range(5):
        est.step(k * 0.01, inp, out)
    assert out.input_health & HEALTH_TORQUE
    inp.gear = 0  # neutral is a valid gear: no torque
    est.step(0.05, inp, out)
    assert not out.input_health & HEALTH_TORQUE


def test_status_outputs_hold_when_their_inputs_fail() -> None:
    v = hand_vehicle()
    est, inp, out = Estimator(v, tuning()), EstimatorInputs(), EstimatorOutputs()
    inp.steering_wheel_angle_rad = 0.1
    for w in ("fl", "fr", "rl", "rr"):
        setattr(inp, f"wheel_speed_{w}_radps", 50.0)
    est.step(0.0, inp, out)
    inp.steering_wheel_angle_rad = math.nan
    inp.wheel_speed_rl_radps = math.inf
    est.step(0.01, inp, out)
    assert out.road_wheel_angle_rad == pytest.approx(0.01)
    assert out.speed_mps == pytest.approx(50.0 * 0.3)
