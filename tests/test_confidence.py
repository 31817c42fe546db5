"""Calibrated confidence (issue 8): the normalised-error metrics on hand-worked arrays, the
fit on errors of known size, the tuning's switch, and the shipped calibration on the
simulator (a subset of the library, seed 1: not the fit's seed 0)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from conftest import CONFIG, with_method
from tireforce.config import TireforceConfig, load_config
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.outputs import (
    FORCE_STDS,
    MODE_COMBINED,
    MODE_STRAIGHT,
    VALID_FX_FRONT,
    VALID_FY_AXLE,
)
from tireforce.params import ConfidenceTuning, StdCalibration
from tireforce.synthetic import demo_drive, synthesize
from tireforce.validation.confidence import (
    coverage_scale,
    fit_scale_and_floor,
    pooled_confidence,
    replay_library,
    straight_std_n,
    with_confidence,
)
from tireforce.validation.metrics import (
    ConfidenceMetrics,
    confidence,
    confidence_of,
    normalised_errors,
    pool_confidence,
)

# --------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------


def test_the_normalised_errors_and_their_statistics_by_hand() -> None:
    """Errors 1, -2, 3, 0.5 with stds 1, 1, 1, 0.5: z = 1, -2, 3, 1; mean 3/4, mean(z^2)
    15/4, var 15/4 - 9/16 = 51/16; |z| <= 1 twice, <= 2 three times of four."""
    t = np.arange(6) * 0.01
    truth = np.array([10.0, 20.0, 30.0, 40.0, 50.0, 60.0])
    est = truth + np.array([1.0, -2.0, 3.0, 0.5, 100.0, 100.0])
    std = np.array([1.0, 1.0, 1.0, 0.5, 1.0, 0.0])
    valid = np.array([VALID_FX_FRONT] * 4 + [VALID_FY_AXLE, VALID_FX_FRONT])  # 5th: not
    # its bit, 6th: no std -- neither is used
    z = normalised_errors(t, est, std, valid, VALID_FX_FRONT, t, truth)
    assert z.tolist() == [1.0, -2.0, 3.0, 1.0]
    m = confidence(t, {"fx_fl": est}, {"fx_fl": std}, valid, t, {"fx_fl": truth})["fx_fl"]
    assert m.n == 4
    assert m.z_mean == pytest.approx(0.75)
    assert m.z_mean_square == pytest.approx(3.75)
    assert m.z_var == pytest.approx(51.0 / 16.0)
    assert m.coverage_1std == pytest.approx(0.5)
    assert m.coverage_2std == pytest.approx(0.75)


def test_gaussian_errors_with_their_true_std_are_calibrated() -> None:
    rng = np.random.default_rng(5)
    n = 200_000
    std = rng.uniform(10.0, 100.0, n)
    m = confidence_of("fy_front", rng.normal(0.0, std) / std)
    assert m.z_var == pytest.approx(1.0, abs=0.01)
    assert m.coverage_1std == pytest.approx(0.6827, abs=0.005)
    assert m.coverage_2std == pytest.approx(0.9545, abs=0.005)
    half = confidence_of("fy_front", rng.normal(0.0, std) / (2.0 * std))  # std twice too big
    assert half.z_var == pytest.approx(0.25, abs=0.01)


def test_pooling_is_the_statistics_of_the_union() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.normal(0.3, 1.0, 500), rng.normal(-1.0, 2.0, 300)
    pooled = pool_confidence([confidence_of("fx_rear", a), confidence_of("fx_rear", b),
                              confidence_of("fx_rear", np.zeros(0))])
    union = confidence_of("fx_rear", np.concatenate([a, b]))
    for field in ("z_mean", "z_var", "z_mean_square", "coverage_1std", "coverage_2std"):
        assert getattr(pooled, field) == pytest.approx(getattr(union, field)), field
    assert pooled.n == 800
    empty = confidence_of("fx_rear", np.zeros(0))
    assert empty.n == 0 and math.isnan(empty.z_var)
    with pytest.raises(ValueError, match="one column"):
        pool_confidence([confidence_of("fx_fl", a), confidence_of("fx_rear", b)])


# --------------------------------------------------------------------------------------
# The fit
# --------------------------------------------------------------------------------------


def test_the_fit_recovers_a_known_scale_and_floor() -> None:
    """Errors drawn with std sqrt((1.6 s)^2 + 40^2): the fit finds a ~ 1.6, b ~ 40 N."""
    rng = np.random.default_rng(7)
    s = rng.uniform(5.0, 150.0, 40_000)
    e = rng.normal(0.0, np.sqrt((1.6 * s) ** 2 + 40.0**2))
    a, b = fit_scale_and_floor(e, s)
    assert a == pytest.approx(1.6, rel=0.05)
    assert b == pytest.approx(40.0, rel=0.1)
    assert straight_std_n(np.array([3.0, -4.0])) == pytest.approx(math.sqrt(12.5))


def test_the_coverage_scale_puts_the_asked_share_within_two_std() -> None:
    """Heavy-tailed errors (Student t, 4 degrees of freedom, var 2 s^2): the factor k on
    (a, b) = (1, 0) puts 95 % of them within 2 k s, unless that leaves mean(z^2) over its
    bound; a Gaussian's k ~ 1 (95.4 % at 2)."""
    rng = np.random.default_rng(3)
    s = rng.uniform(5.0, 150.0, 100_000)
    e = s * rng.standard_t(4, s.size)
    k = coverage_scale(e, s, 1.0, 0.0, 0.95, max_mean_square=3.0)
    assert float(np.mean(np.abs(e) <= 2.0 * k * s)) == pytest.approx(0.95, abs=1e-3)
    assert k == pytest.approx(2.776 / 2.0, rel=0.02)  # t(4)'s 97.5 % point
    assert float(np.mean((e / (k * s)) ** 2)) < 1.2  # t(4), var 2: within the bound
    # 5 % outliers 10x as large (var 5.95): 95 % within 2 k would leave mean(z^2) at 3.5;
    # k keeps it at 1.2 (more than 95 % within 2 k)
    o = s * np.where(rng.uniform(size=s.size) < 0.05, 10.0, 1.0) * rng.standard_normal(s.size)
    k = coverage_scale(o, s, 1.0, 0.0, 0.95)
    assert float(np.mean((o / (k * s)) ** 2)) == pytest.approx(1.2, rel=1e-9)
    assert float(np.mean(np.abs(o) <= 2.0 * k * s)) > 0.96
    g = s * rng.standard_normal(s.size)
    assert coverage_scale(g, s, 1.0, 0.0, 0.9545) == pytest.approx(1.0, abs=0.01)
    assert coverage_scale(np.array([]), np.array([]), 1.0, 0.0, 0.95) == 1.0


# --------------------------------------------------------------------------------------
# The switch
# --------------------------------------------------------------------------------------


def _stds(config: TireforceConfig, conf: ConfidenceTuning, steps: int = 1700,
          ) -> tuple[np.ndarray, np.ndarray]:
    """Per step of the synthetic demo drive (all modes): the published stds (in
    FORCE_STDS order) and the mode."""
    tuning = dataclasses.replace(config.tuning, confidence=conf)
    est = Estimator(config.vehicle, tuning)
    syn = synthesize(config.vehicle, tuning.sample_rate_hz, demo_drive())
    inp, out = EstimatorInputs(), EstimatorOutputs()
    rows, modes = [], []
    for k in range(steps):
        syn.fill(k, inp)
        est.step(k * tuning.sample_time_s, inp, out)
        rows.append([getattr(out, a) for a in FORCE_STDS.values()])
        modes.append(out.mode)
    return np.array(rows), np.array(modes)


def test_switched_off_the_raw_rls_stds_are_published(rls_config: TireforceConfig) -> None:
    config = rls_config
    raw, modes = _stds(config, ConfidenceTuning())
    assert {MODE_STRAIGHT, 1} <= set(modes.tolist())
    group = StdCalibration(std_scale=3.0, std_floor_n=50.0, straight_std_n=7.0)
    off = ConfidenceTuning(False, group, group, group, group)  # values there, but off
    assert np.array_equal(_stds(config, off)[0], raw)
    identity = StdCalibration(1.0, 0.0)
    on = ConfidenceTuning(True, identity, identity, identity, identity)
    assert np.array_equal(_stds(config, on)[0], raw)  # a = 1, b = 0: the raw std


def test_switched_on_each_std_is_scaled_and_floored(rls_config: TireforceConfig) -> None:
    config = rls_config
    raw, modes = _stds(config, ConfidenceTuning())
    conf = ConfidenceTuning(True, StdCalibration(2.0, 3.0), StdCalibration(0.5, 40.0, 12.0),
                            StdCalibration(0.7, 30.0, 9.0), StdCalibration(1.5, 60.0))
    cal, _ = _stds(config, conf)
    columns = list(FORCE_STDS)
    assert columns[:5] == ["fx_fl", "fx_fr", "fy_front", "fy_rear", "fx_rear"]
    # a front-wheel-drive car's FxF = Fx1 + Fx2: its std from theirs, calibrated
    fxf = columns.index("fx_front")
    assert np.allclose(cal[:, fxf], cal[:, 0] + cal[:, 1], rtol=1e-12)  # s1 + s2 (correlated)
    raw, cal = raw[:, :5], cal[:, :5]
    a = np.array([2.0, 2.0, 0.5, 0.7, 1.5])
    b = np.array([3.0, 3.0, 40.0, 30.0, 60.0])
    expected = np.sqrt((a * raw) ** 2 + b**2)
    straight = modes == MODE_STRAIGHT
    combined = modes == MODE_COMBINED  # (a blend mixes in the straight mode's own std)
    assert np.count_nonzero(combined) > 500
    assert np.allclose(cal[:, [0, 1, 4]], expected[:, [0, 1, 4]], rtol=1e-12)
    assert np.allclose(cal[combined][:, 2:4], expected[combined][:, 2:4], rtol=1e-12)
    # straight driving's FyF = FyR = 0: the assumption's own std, as configured
    assert np.all(cal[straight][:, 2] == 12.0) and np.all(cal[straight][:, 3] == 9.0)


# --------------------------------------------------------------------------------------
# The shipped calibration on the simulator
# --------------------------------------------------------------------------------------

CHECK_SCENARIOS = ("lane_change", "steady_circle", "straight_acceleration")
CHECK_SEED = 1  # the rls fit's is 0 (benchmarks/fit_confidence.py)
KALMAN_SCENARIOS = ("lane_change", "steady_circle", "straight_acceleration",
                    "cruise_small_steering", "damped_sine")
KALMAN_SEED = 5  # the kalman fit's are 0-4 (realistic noise, both cars)


@pytest.fixture(scope="module")
def shipped() -> dict[str, ConfidenceMetrics]:
    """The shipped rls calibration per force, pooled over CHECK_SCENARIOS (seed 1,
    nominal noise: what it was fitted on)."""
    config = with_method(load_config(CONFIG), "rls")
    assert config.tuning.confidence.enabled  # the shipped tuning is calibrated
    return pooled_confidence(replay_library(config, CHECK_SCENARIOS, CHECK_SEED))


@pytest.fixture(scope="module")
def shipped_kalman() -> dict[str, ConfidenceMetrics]:
    """The shipped kalman calibration per force, pooled over KALMAN_SCENARIOS (seed 5,
    realistic noise, the reference car)."""
    config = load_config(CONFIG)
    assert config.tuning.method == "kalman" and config.tuning.kalman.confidence.enabled
    return pooled_confidence(replay_library(config, KALMAN_SCENARIOS, KALMAN_SEED,
                                            "realistic"))


FXR_BIASED = pytest.mark.xfail(strict=True, reason=(
    "FxR is biased by the accelerometer's bias x m (seed 1: mean(z) +0.85): on this subset "
    "89 % within 2 std, var(z) 0.76; a constant floor fitted on the library cannot cover a "
    "bias drawn once per run (docs/explanation/validation.md 'Confidence')"))


@pytest.mark.parametrize("column", [
    "fx_fl", "fx_fr", "fy_front", "fy_rear", pytest.param("fx_rear", marks=FXR_BIASED)])
def test_the_shipped_stds_mean_what_they_say_on_the_simulator(
        shipped: dict[str, ConfidenceMetrics], column: str) -> None:
    """The rls: issue 8's criterion per published force, pooled over a subset of the library
    (seed 1, the fit's is 0): var(z) in [0.5, 2] and 90-99 % of the errors within 2 std."""
    m = shipped[column]
    assert m.n > 3000
    assert 0.5 <= m.z_var <= 2.0, m
    assert 0.90 <= m.coverage_2std <= 0.99, m


@pytest.mark.parametrize("column", ["fx_fl", "fx_fr", "fy_front", "fy_rear"])
def test_the_kalman_stds_mean_what_they_say_on_the_simulator(
        shipped_kalman: dict[str, ConfidenceMetrics], column: str) -> None:
    """The kalman method: issue 12's criterion, var(z) in [0.7, 1.4] and 93-97 % of the
    errors within 2 std, pooled over a subset of the library on a seed it was not fitted on
    (FxR: docs/explanation/validation.md's "Confidence" says why it is not met)."""
    m = shipped_kalman[column]
    assert m.n > 3000
    assert 0.7 <= m.z_var <= 1.4, m
    assert 0.93 <= m.coverage_2std <= 0.97, m


def test_the_raw_stds_fail_that_criterion() -> None:
    """So that the test above checks the calibration, not an estimator that happens to be
    calibrated: the raw RLS stds fail it (FxR's bias, the straight mode's FyF bound)."""
    config = with_confidence(with_method(load_config(CONFIG), "rls"), ConfidenceTuning())
    raw = pooled_confidence(replay_library(config, ("straight_acceleration",), CHECK_SEED))
    assert raw["fx_rear"].coverage_2std < 0.9 or raw["fx_rear"].z_var > 2.0
    assert raw["fy_front"].z_var < 0.5
