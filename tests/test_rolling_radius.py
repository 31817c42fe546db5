"""The effective rolling radius from the GNSS speed (issue 8): the Deming regression, its
standard deviation, the gates, the switch, and the estimator's use of the estimate."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import CONFIG, hand_vehicle
from tireforce.config import load_config, parse_tuning, read_yaml_mapping
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.outputs import ADAPT_RADIUS_FRONT, ADAPT_RADIUS_REAR
from tireforce.estimator.rolling_radius import DemingThroughOrigin, RollingRadii
from tireforce.params import RollingRadiusTuning, TuningParams, VehicleParams

TUNING = RollingRadiusTuning(enabled=True)


def deming(omega: np.ndarray, speed: np.ndarray, lam: float, sv: float,
           sw: float) -> DemingThroughOrigin:
    est = DemingThroughOrigin(lam, sv, sw)
    for w, v in zip(omega, speed, strict=True):
        est.add(float(w), float(v))
    return est


def test_a_hand_worked_case() -> None:
    """(w, v) = (1, 2), (2, 3), delta = 1, no forgetting: S_vv = 13, S_ww = 5, S_wv = 8,
    b = 8, Re = (8 + sqrt(64 + 256)) / 16 = (1 + sqrt 5) / 2 (the golden ratio)."""
    est = deming(np.array([1.0, 2.0]), np.array([2.0, 3.0]), 1.0, 1.0, 1.0)
    assert est.radius_m == pytest.approx((1.0 + math.sqrt(5.0)) / 2.0, rel=1e-14)


@given(seed=st.integers(0, 2**32 - 1), lam=st.floats(0.9, 1.0),
       delta_log10=st.floats(-3.0, 3.0), n=st.integers(3, 300))
@settings(max_examples=50, deadline=None)
def test_equals_batch_weighted_tls_by_svd(seed: int, lam: float, delta_log10: float,
                                          n: int) -> None:
    """Oracle: the smallest right singular vector of [sqrt(delta) w, v], rows weighted by
    sqrt(lambda^(n-k)): total least squares through the origin after scaling w."""
    rng = np.random.default_rng(seed)
    omega = rng.uniform(20.0, 80.0, n) + rng.normal(0.0, 2.0, n)
    speed = 0.33 * omega + rng.normal(0.0, 0.5, n)
    delta = 10.0 ** delta_log10
    est = deming(omega, speed, lam, math.sqrt(delta), 1.0)
    weights = np.sqrt(lam ** np.arange(n - 1, -1, -1, dtype=np.float64))
    a = np.column_stack((math.sqrt(delta) * omega, speed)) * weights[:, None]
    vt = np.linalg.svd(a)[2]
    x, y = vt[-1]  # x sqrt(delta) w + y v = 0 for the fitted line
    assert est.radius_m == pytest.approx(-x / y * math.sqrt(delta), rel=1e-9)


@given(seed=st.integers(0, 2**32 - 1), radius=st.floats(0.25, 0.45),
       noise=st.floats(0.2, 0.4), ratio=st.floats(0.5, 2.0))
@settings(max_examples=30, deadline=None)
def test_ols_is_biased_and_deming_is_not(seed: int, radius: float, noise: float,
                                         ratio: float) -> None:
    """Noise in both variables, comparable to the spread of the true speeds (a low-speed
    stretch): OLS of v on w shrinks Re by about sigma_w^2 / mean(w*^2) (here 3.7-14 %; a run
    of hypothesis found one 2.7 % short, so: at least half of it; 0 of 300 seeds below that
    at the smallest noise); the Deming fit with the known variance ratio stays within 3 %."""
    rng = np.random.default_rng(seed)
    n = 4000
    true_omega = rng.uniform(10.0, 30.0, n)
    sw = noise * 20.0  # rad/s
    sv = ratio * radius * sw  # m/s
    omega = true_omega + rng.normal(0.0, sw, n)
    speed = radius * true_omega + rng.normal(0.0, sv, n)
    ols = float(np.sum(omega * speed) / np.sum(omega * omega))
    est = deming(omega, speed, 1.0, sv, sw)
    shrink = sw * sw / float(np.mean(true_omega * true_omega))  # OLS: Re / (1 + shrink)
    assert ols < radius * (1.0 - 0.5 * shrink)  # at least half the theory's bias (>= 1.8 %)
    assert est.radius_m == pytest.approx(radius, rel=0.03)


@pytest.mark.parametrize(("true_factor", "lam"), [(1.0, 0.99), (1.0, 1.0), (3.0, 0.99)],
                         ids=["modelled-noise", "no-forgetting", "noise-3x-the-model"])
def test_the_std_is_calibrated(true_factor: float, lam: float) -> None:
    """Monte Carlo, the simulator's noise (GNSS 0.05 m/s, the axle mean of the wheel
    speeds 0.012 rad/s) at 15-25 m/s, 300 samples: the errors divided by the reported std
    have a std of about 1 and 95 % of them are within 2. With noise 3x the modelled one the
    residuals widen the std (the model's value is only its floor)."""
    rng = np.random.default_rng(7)
    radius = 0.327
    sv, sw = 0.05, 0.012
    z = []
    for _ in range(400):
        true_omega = rng.uniform(15.0, 25.0, 300) / radius
        omega = true_omega + rng.normal(0.0, true_factor * sw, 300)
        speed = radius * true_omega + rng.normal(0.0, true_factor * sv, 300)
        est = deming(omega, speed, lam, sv, sw)
        z.append((est.radius_m - radius) / est.std_m)
    z_arr = np.array(z)
    assert 0.9 <= float(np.std(z_arr)) <= 1.1
    assert 0.92 <= float(np.mean(np.abs(z_arr) <= 2.0)) <= 0.98


# --- the gates ------------------------------------------------------------------------

STEP_S = 0.01


def drive(radii: RollingRadii, steps: int, *, speed_mps: float = 20.0, gnss_factor: float = 1.0,
          changes: dict[str, object] | None = None, t0_s: float = 0.0) -> None:
    """Straight driving at ``speed_mps``: wheel speeds v / Re_configured, a 10 Hz GNSS speed
    of gnss_factor x v whose value changes at every sample; ``changes`` overrides inputs."""
    args: dict[str, object] = {
        "gnss_valid": True, "inputs_ok": True, "steer_rad": 0.0, "yaw_rate_radps": 0.0,
        "ax_mps2": 0.0, "ay_mps2": 0.0, "torque_l_nm": 0.0, "torque_r_nm": 0.0,
        "not_braking": True}
    args.update(changes or {})
    for k in range(steps):
        sample = k // 10
        v = speed_mps * (1.0 + 1e-4 * (sample % 7))  # a new value every 10 steps
        w_f = v / radii.cfg_front_m
        w_r = v / radii.cfg_rear_m
        radii.update(t0_s + k * STEP_S, gnss_factor * v, w_fl_radps=w_f, w_fr_radps=w_f,
                     w_rl_radps=w_r, w_rr_radps=w_r, **args)  # type: ignore[arg-type]


def test_straight_free_rolling_takes_one_sample_per_gnss_value_after_the_hold() -> None:
    radii = RollingRadii(hand_vehicle(), TUNING)
    drive(radii, 200)  # 2 s: 20 GNSS values, the first 0.2 s held back
    assert radii.rear.n == radii.front.n == 18
    assert radii.radius_rear_m == pytest.approx(0.3, rel=1e-9)
    assert radii.adapt == ADAPT_RADIUS_FRONT | ADAPT_RADIUS_REAR


GATES = [
    ("steering", {"steer_rad": 0.05}, 0, 0),
    ("yaw rate", {"yaw_rate_radps": -0.03}, 0, 0),
    ("lateral acceleration", {"ay_mps2": 0.6}, 0, 0),
    ("longitudinal acceleration", {"ax_mps2": -1.2}, 0, 0),
    ("braking", {"not_braking": False}, 0, 0),
    ("GNSS invalid", {"gnss_valid": False}, 0, 0),
    ("an input unhealthy", {"inputs_ok": False}, 0, 0),
    ("front drive torque", {"torque_l_nm": 80.0}, 18, 0),
    ("front torque invalid", {"torque_r_nm": math.nan}, 18, 0),
]


@pytest.mark.parametrize(("what", "changes", "rear", "front"), GATES,
                         ids=[g[0] for g in GATES])
def test_each_gate_stops_the_samples(what: str, changes: dict[str, object], rear: int,
                                     front: int) -> None:
    radii = RollingRadii(hand_vehicle(), TUNING)
    drive(radii, 200, changes=changes)
    assert (radii.rear.n, radii.front.n) == (rear, front), what


def test_slow_driving_and_implausible_ratios_give_no_sample() -> None:
    radii = RollingRadii(hand_vehicle(), TUNING)
    drive(radii, 200, speed_mps=4.0)  # below min_speed_mps
    drive(radii, 200, gnss_factor=1.15, t0_s=2.0)  # wheel spin or a GNSS outlier: 15 %
    assert radii.rear.n == radii.front.n == 0
    drive(radii, 200, gnss_factor=1.05, t0_s=4.0)  # 5 % is a radius (the gates held on)
    assert radii.rear.n == 20


def test_a_repeated_gnss_value_is_not_a_new_sample() -> None:
    """The GNSS speed is held between its 10 Hz frames: only a changed value is a sample
    (here the only new one, the first, comes before the gates have held for hold_s)."""
    radii = RollingRadii(hand_vehicle(), TUNING)
    w = 20.0 / 0.3
    for k in range(200):
        radii.update(k * STEP_S, 20.0, True, True, w, w, w, w, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                     True)
    assert radii.rear.n == 0


def test_the_front_takes_the_rears_estimate_until_its_own_qualifies() -> None:
    vehicle = hand_vehicle(rolling_radius_m={"fl": 0.31, "fr": 0.31, "rl": 0.30, "rr": 0.30})
    radii = RollingRadii(vehicle, TUNING)
    drive(radii, 300, gnss_factor=1.02, changes={"torque_l_nm": 300.0, "torque_r_nm": 300.0})
    assert radii.front.n == 0
    assert radii.radius_rear_m == pytest.approx(0.306, rel=1e-6)
    assert radii.radius_front_m == pytest.approx(0.3162, rel=1e-6)  # 0.306 x 0.31 / 0.30
    assert radii.radius_fl_m == radii.radius_fr_m == pytest.approx(0.3162, rel=1e-6)
    assert radii.adapt == ADAPT_RADIUS_FRONT | ADAPT_RADIUS_REAR
    assert radii.std_front_m == pytest.approx(radii.std_rear_m * 0.31 / 0.30)
    alone = RollingRadii(vehicle, dataclasses.replace(TUNING, front_from_rear=False))
    drive(alone, 300, gnss_factor=1.02, changes={"torque_l_nm": 300.0, "torque_r_nm": 300.0})
    assert alone.radius_front_m == 0.31
    assert alone.std_front_m == 0.0
    assert alone.adapt == ADAPT_RADIUS_REAR


def test_an_estimate_is_used_only_once_it_qualifies() -> None:
    strict = dataclasses.replace(TUNING, min_samples=40, use_std_max_m=1e-4)
    radii = RollingRadii(hand_vehicle(), strict)
    drive(radii, 300, gnss_factor=1.02)  # 28 samples
    assert radii.adapt == 0
    assert radii.radius_rear_m == 0.3 and radii.std_rear_m == 0.0
    assert radii.rear.radius_m == pytest.approx(0.306, rel=1e-6)
    drive(radii, 300, gnss_factor=1.02, t0_s=3.0)
    assert radii.adapt == ADAPT_RADIUS_FRONT | ADAPT_RADIUS_REAR


# --- the switch and the estimator ---------------------------------------------------------


def cruise(vehicle: VehicleParams, tuning: TuningParams, true_radius_m: float,
           steps: int = 600) -> tuple[Estimator, EstimatorOutputs]:
    """A straight cruise at 20 m/s with 100 Nm of drive torque per front wheel; the wheel
    speeds are the true omega = v / true_radius_m, the GNSS speed v at 10 Hz."""
    est = Estimator(vehicle, tuning)
    out = EstimatorOutputs()
    inp = EstimatorInputs()
    inp.gnss_speed_valid = True
    for k in range(steps):
        v = 20.0 + 0.001 * (k // 10 % 5)
        w = v / true_radius_m
        inp.wheel_speed_fl_radps = inp.wheel_speed_fr_radps = w
        inp.wheel_speed_rl_radps = inp.wheel_speed_rr_radps = w
        inp.torque_fl_nm = inp.torque_fr_nm = 100.0
        inp.gnss_speed_mps = v
        est.step(k * STEP_S, inp, out)
    return est, out


def test_the_estimator_uses_the_estimate_in_eq4_and_for_vx() -> None:
    config = load_config(CONFIG)
    believed = hand_vehicle(rolling_radius_m=0.306)  # 2 % above the true 0.3 m
    est, out = cruise(believed, config.tuning, 0.3)
    assert out.adapt == ADAPT_RADIUS_FRONT | ADAPT_RADIUS_REAR
    assert out.rolling_radius_rear_m == pytest.approx(0.3, rel=1e-4)
    assert out.rolling_radius_front_m == pytest.approx(0.3, rel=1e-4)
    assert 0.0 < out.std_rolling_radius_rear_m < config.tuning.rolling_radius.use_std_max_m
    assert est.wheels.radius_fl_m == pytest.approx(0.3, rel=1e-4)
    assert out.speed_mps == pytest.approx(20.0, rel=1e-3)
    # eq. 4 at constant speed: Fx = (T - Fz e) / Re, with the estimated Re
    e = believed.rolling_resistance_offset_m
    assert out.fx_fl_n == pytest.approx((100.0 - out.fz_fl_n * e) / 0.3, rel=1e-3)


def test_switched_off_the_configured_radii_are_used() -> None:
    config = load_config(CONFIG)
    off = dataclasses.replace(config.tuning, rolling_radius=dataclasses.replace(
        config.tuning.rolling_radius, enabled=False))
    believed = hand_vehicle(rolling_radius_m=0.306)
    est, out = cruise(believed, off, 0.3)
    assert out.adapt == 0
    assert out.rolling_radius_rear_m == out.rolling_radius_front_m == 0.306
    assert out.std_rolling_radius_rear_m == out.std_rolling_radius_front_m == 0.0
    assert est.wheels.radius_fl_m == 0.306
    assert out.speed_mps == pytest.approx(20.0 * 0.306 / 0.3, rel=1e-3)


def test_a_tuning_file_without_the_section_keeps_it_off() -> None:
    data = dict(read_yaml_mapping(CONFIG.parent / "tuning" / "default.yaml"))
    assert data["rolling_radius"]["enabled"] is True
    del data["rolling_radius"]
    tuning = parse_tuning(data, "old.yaml")
    assert tuning.rolling_radius == RollingRadiusTuning()
    assert not tuning.rolling_radius.enabled
