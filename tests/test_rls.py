"""RLS with forgetting against batch weighted least squares, hand-worked cases, faults."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tireforce.estimator.rls import Rls3, ScalarRls

finite = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False)
weights = st.floats(min_value=0.1, max_value=10.0)
lams = st.floats(min_value=0.8, max_value=1.0)


def batch_wls(steps: list[list[tuple[float, list[float], float]]], lam: float,
              theta0: np.ndarray, p0: np.ndarray) -> np.ndarray:
    """argmin lam^n (t - t0)' P0^-1 (t - t0) + sum_k lam^(n-k) sum_rows w (y - h't)^2."""
    n = len(steps)
    info = lam ** n * np.linalg.inv(p0)
    vec = info @ theta0
    for k, rows in enumerate(steps, start=1):
        f = lam ** (n - k)
        for y, h, w in rows:
            hv = np.asarray(h)
            info = info + f * w * np.outer(hv, hv)
            vec = vec + f * w * hv * y
    return np.linalg.solve(info, vec)


@st.composite
def regression3(draw: st.DrawFn) -> tuple[float, list[list[tuple[float, list[float], float]]]]:
    lam = draw(lams)
    n_steps = draw(st.integers(min_value=1, max_value=40))
    steps = []
    for _ in range(n_steps):
        n_rows = draw(st.integers(min_value=1, max_value=3))
        rows = []
        for _ in range(n_rows):
            h = [draw(finite) for _ in range(3)]
            rows.append((draw(finite), h, draw(weights)))
        steps.append(rows)
    return lam, steps


@settings(max_examples=300, deadline=None)
@given(regression3())
def test_rls3_equals_batch_weighted_least_squares(case: tuple[float, list[list[tuple[
        float, list[float], float]]]]) -> None:
    lam, steps = case
    theta0 = np.array([1.0, -2.0, 0.5])
    std0 = (3.0, 2.0, 4.0)
    rls = Rls3(lam, (1.0, -2.0, 0.5), std0, trace_min=1e-300, trace_max=1e300)
    for rows in steps:
        for i, (y, h, w) in enumerate(rows):
            assert rls.update_row(y, h[0], h[1], h[2], w, i == 0)
    expected = batch_wls(steps, lam, theta0, np.diag(np.square(std0)))
    got = np.array([rls.t0, rls.t1, rls.t2])
    scale = max(1.0, float(np.max(np.abs(expected))))
    assert np.max(np.abs(got - expected)) / scale <= 1e-9
    # P stays the inverse of the information matrix, symmetric by construction.
    p = np.array([[rls.p00, rls.p01, rls.p02], [rls.p01, rls.p11, rls.p12],
                  [rls.p02, rls.p12, rls.p22]])
    assert np.all(np.linalg.eigvalsh(p) > 0.0)


@settings(max_examples=300, deadline=None)
@given(lams, st.lists(st.tuples(finite, st.floats(min_value=0.05, max_value=5.0)),
                      min_size=1, max_size=60), weights)
def test_scalar_rls_equals_batch(lam: float, data: list[tuple[float, float]], w: float) -> None:
    rls = ScalarRls(lam, w, theta0=0.7, std0=2.0, trace_min=1e-300, trace_max=1e300)
    for y, phi in data:
        assert rls.update(y, phi)
    expected = batch_wls([[(y, [phi], w)] for y, phi in data], lam, np.array([0.7]),
                         np.array([[4.0]]))[0]
    assert abs(rls.theta - expected) / max(1.0, abs(expected)) <= 1e-9


def test_scalar_hand_worked() -> None:
    # theta0 = 0, P0 = 100, lambda = 1, w = 1, one sample y = 10, phi = 2:
    # K = P phi w / (lambda + w phi^2 P) = 200 / 401; theta = 2000 / 401; P = 100 / 401.
    rls = ScalarRls(1.0, 1.0, theta0=0.0, std0=10.0, trace_min=1e-9, trace_max=1e9)
    rls.update(10.0, 2.0)
    assert math.isclose(rls.theta, 2000.0 / 401.0, rel_tol=1e-15)
    assert math.isclose(rls.p, 100.0 / 401.0, rel_tol=1e-15)
    # Forgetting: with lambda = 0.5 the second sample counts twice as much as the first.
    rls = ScalarRls(0.5, 1.0, theta0=0.0, std0=1e6, trace_min=1e-9, trace_max=1e30)
    rls.update(1.0, 1.0)
    rls.update(4.0, 1.0)
    # argmin 0.5 (t - 1)^2 + (t - 4)^2 = (0.5 + 4) / 1.5 = 3 (the prior is negligible)
    assert math.isclose(rls.theta, 3.0, rel_tol=1e-9)


def test_rls3_hand_worked_exact_system() -> None:
    # Three rows that determine theta = (1, 2, 3) exactly, with a vague prior.
    rls = Rls3(1.0, (0.0, 0.0, 0.0), (1e6, 1e6, 1e6), trace_min=1e-12, trace_max=1e13)
    rls.update_row(1.0, 1.0, 0.0, 0.0, 1.0, True)  # t0 = 1
    rls.update_row(5.0, 1.0, 2.0, 0.0, 1.0, False)  # t0 + 2 t1 = 5
    rls.update_row(3.0, 0.0, -1.5, 2.0, 1.0, False)  # -1.5 t1 + 2 t2 = 3
    assert abs(rls.t0 - 1.0) < 1e-9
    assert abs(rls.t1 - 2.0) < 1e-9
    assert abs(rls.t2 - 3.0) < 1e-9


def test_no_windup_without_excitation() -> None:
    rls = Rls3(0.9, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), trace_min=0.01, trace_max=10.0)
    for _ in range(100_000):  # regressor with no excitation in t1, t2 directions
        rls.update_row(0.0, 1.0, 0.0, 0.0, 1.0, True)
    assert rls.p00 + rls.p11 + rls.p22 <= 10.0 * (1 + 1e-12)
    assert rls.bound_hits > 0
    assert all(math.isfinite(x) for x in (rls.t0, rls.t1, rls.t2))
    # The bound is a scaling: P stays positive definite and symmetric.
    p = np.array([[rls.p00, rls.p01, rls.p02], [rls.p01, rls.p11, rls.p12],
                  [rls.p02, rls.p12, rls.p22]])
    assert np.all(np.linalg.eigvalsh(p) > 0.0)


def test_lower_trace_bound_keeps_the_filter_alert() -> None:
    s = ScalarRls(1.0, 1.0, theta0=0.0, std0=1.0, trace_min=0.5, trace_max=2.0)
    for _ in range(100):
        s.update(1.0, 1.0)
    assert s.p == 0.5


def test_nonfinite_input_is_skipped_and_state_kept() -> None:
    s = ScalarRls(0.95, 1.0, theta0=0.0, std0=10.0, trace_min=1e-6, trace_max=1e6)
    for _ in range(50):
        s.update(5.0, 1.0)
    theta, p = s.theta, s.p
    assert not s.update(math.nan, 1.0)
    assert not s.update(1.0, math.inf)
    assert (s.theta, s.p) == (theta, p)
    assert s.nonfinite_inputs == 2
    assert s.resets == 0
    r = Rls3(0.95, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 1e-6, 1e6)
    assert not r.update_row(1.0, math.nan, 0.0, 0.0, 1.0, True)
    assert r.nonfinite_inputs == 1


def test_overflow_resets_to_the_prior_and_is_counted() -> None:
    s = ScalarRls(0.95, 1.0, theta0=0.5, std0=10.0, trace_min=1e-6, trace_max=1e300)
    s.update(1.0, 1.0)
    assert not s.update(1e308, 1e308)  # finite inputs, non-finite result
    assert s.resets == 1
    assert s.theta == 0.5
    assert s.p == 100.0
    r = Rls3(0.95, (1.0, 2.0, 3.0), (1.0, 1.0, 1.0), 1e-6, 1e300)
    assert not r.update_row(1e308, 1e200, 1e200, 0.0, 1.0, True)
    assert r.resets == 1
    assert (r.t0, r.t1, r.t2) == (1.0, 2.0, 3.0)


def test_std_matches_the_spread_of_estimates() -> None:
    """Monte Carlo: the published std is the spread of theta over noise realisations."""
    rng = np.random.default_rng(1)
    lam, sigma = 0.95, 2.0
    estimates, stds = [], []
    for _ in range(400):
        s = ScalarRls(lam, 1.0 / sigma**2, theta0=0.0, std0=100.0, trace_min=1e-9,
                      trace_max=1e9)
        for y in 3.0 + sigma * rng.standard_normal(300):
            s.update(float(y), 1.0)
        estimates.append(s.theta)
        stds.append(s.std())
    spread = float(np.std(estimates))
    assert 0.8 < float(np.median(stds)) / spread < 1.25


def test_rls3_agrees_with_padasip_over_a_long_run() -> None:
    """padasip's FilterRLS (same forgetting, P0 = I / eps) as the library oracle."""
    import padasip

    rng = np.random.default_rng(3)
    h = rng.standard_normal((5000, 3))
    y = h @ np.array([1500.0, -800.0, 120.0]) + 5.0 * rng.standard_normal(5000)
    ours = Rls3(0.99, (0.0, 0.0, 0.0), (1e3**0.5,) * 3, trace_min=1e-300, trace_max=1e300)
    ref = padasip.filters.FilterRLS(3, mu=0.99, eps=1e-3, w="zeros")
    for hk, yk in zip(h, y, strict=True):
        ours.update_row(float(yk), float(hk[0]), float(hk[1]), float(hk[2]), 1.0, True)
        ref.adapt(float(yk), hk)
    got = np.array([ours.t0, ours.t1, ours.t2])
    assert np.max(np.abs(got - ref.w)) / np.max(np.abs(ref.w)) <= 1e-9


def test_rls3_std_matches_the_spread_with_three_rows_per_step() -> None:
    """Three rows per step with their own noise levels and weights 1 / sigma^2."""
    rng = np.random.default_rng(5)
    lam = 0.95
    sigmas = (100.0, 100.0, 500.0)
    theta = np.array([3000.0, 2000.0, -100.0])
    rows_h = np.array([[-0.05, 0.0, 1.0], [1.0, 1.0, 0.05], [1.1, -1.6, 0.0]])
    estimates, stds = [], []
    for _ in range(300):
        r = Rls3(lam, (0.0, 0.0, 0.0), (1e4, 1e4, 1e4), 1e-9, 1e12, rows_per_step=3)
        for _ in range(200):
            h = rows_h + 0.05 * rng.standard_normal((3, 3))
            y = h @ theta + np.array(sigmas) * rng.standard_normal(3)
            for i in range(3):
                r.update_row(float(y[i]), float(h[i, 0]), float(h[i, 1]), float(h[i, 2]),
                             1.0 / sigmas[i] ** 2, i == 0)
        estimates.append((r.t0, r.t1, r.t2))
        s = r.cov_scale()
        stds.append((math.sqrt(s * r.p00), math.sqrt(s * r.p11), math.sqrt(s * r.p22)))
    spread = np.std(np.array(estimates), axis=0)
    ratio = np.median(np.array(stds), axis=0) / spread
    assert np.all((ratio > 0.85) & (ratio < 1.15)), ratio
