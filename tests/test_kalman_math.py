"""The ``kalman`` method's maths: the start-up tools (matrix exponential, zero-order hold,
process noise, steady-state gains) against closed forms and independent checks, and the
filters and the axle-force algebra by hand."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tireforce.estimator.filters import (
    AccelFilter,
    Chain3Filter,
    YawFilter,
    chain_gain,
    sample_age_s,
)
from tireforce.estimator.statespace import (
    expm,
    integrated_noise,
    steady_state_gain,
    zoh,
)


def test_expm_of_a_rotation_and_a_diagonal() -> None:
    w = 3.0  # exp([[0, w], [-w, 0]]) = [[cos w, sin w], [-sin w, cos w]]
    e = expm([[0.0, w], [-w, 0.0]])
    assert np.allclose(e, [[math.cos(w), math.sin(w)], [-math.sin(w), math.cos(w)]],
                       atol=1e-12)
    e = expm([[-2.0, 0.0], [0.0, 0.5]])
    assert np.allclose(e, [[math.exp(-2.0), 0.0], [0.0, math.exp(0.5)]], rtol=1e-13)


def test_zoh_of_a_double_integrator_and_of_a_first_order_lag() -> None:
    dt = 0.01  # x'' = u: phi = [[1, dt], [0, 1]], gamma = [dt^2 / 2, dt]
    phi, gamma = zoh([[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0], dt)
    assert np.allclose(phi, [[1.0, dt], [0.0, 1.0]], atol=1e-15)
    assert np.allclose(gamma, [dt * dt / 2.0, dt], atol=1e-15)
    tau = 0.2  # x' = (u - x) / tau: phi = e^(-dt/tau), gamma = 1 - e^(-dt/tau)
    phi, gamma = zoh([[-1.0 / tau]], [1.0 / tau], dt)
    assert phi[0][0] == pytest.approx(math.exp(-dt / tau), rel=1e-13)
    assert gamma[0] == pytest.approx(1.0 - math.exp(-dt / tau), rel=1e-12)


def test_the_process_noise_of_an_integrated_random_walk() -> None:
    q, dt = 7.0, 0.01  # Q = q [[dt^3 / 3, dt^2 / 2], [dt^2 / 2, dt]] (Bar-Shalom 6.2)
    assert np.allclose(integrated_noise(2, dt, q),
                       [[q * dt ** 3 / 3, q * dt ** 2 / 2], [q * dt ** 2 / 2, q * dt]],
                       rtol=1e-14)
    # three integrators: Q_00 = q dt^5 / 20, Q_02 = q dt^3 / 6, Q_22 = q dt
    q3 = integrated_noise(3, dt, q)
    assert q3[0][0] == pytest.approx(q * dt ** 5 / 20)
    assert q3[0][2] == pytest.approx(q * dt ** 3 / 6)
    assert q3[2][2] == pytest.approx(q * dt)


def test_the_steady_state_gain_of_a_random_walk_by_hand() -> None:
    """x+ = x + w (var q), z = x + v (var r): the prior variance M solves
    M = M r / (M + r) + q, i.e. M = (q + sqrt(q^2 + 4 q r)) / 2, and K = M / (M + r)."""
    q, r = 0.3, 2.0
    k, p = steady_state_gain([[1.0]], [[1.0]], [[q]], [[r]])
    m = (q + math.sqrt(q * q + 4.0 * q * r)) / 2.0
    assert k[0][0] == pytest.approx(m / (m + r), rel=1e-10)
    assert p[0][0] == pytest.approx(m * r / (m + r), rel=1e-10)


@settings(max_examples=30, deadline=None)
@given(n=st.sampled_from([2, 3]), log_q=st.floats(-3.0, 6.0), log_r=st.floats(-4.0, 1.0))
def test_the_steady_state_gain_solves_the_riccati_equation(n: int, log_q: float,
                                                           log_r: float) -> None:
    """Whatever the noise levels, the returned P is a fixed point of one Riccati step
    (checked with numpy, independently of the code's own loop) and the error dynamics
    (I - K H) F are stable."""
    dt = 0.01
    f = np.array([[dt ** (j - i) / math.factorial(j - i) if j >= i else 0.0
                   for j in range(n)] for i in range(n)])
    h = np.zeros((1, n))
    h[0, 0] = 1.0
    q = np.array(integrated_noise(n, dt, 10.0 ** log_q))
    r = np.array([[(10.0 ** log_r) ** 2]])
    k, p = steady_state_gain(f.tolist(), h.tolist(), q.tolist(), r.tolist())
    k_np, p_np = np.array(k), np.array(p)
    prior = f @ p_np @ f.T + q
    gain = prior @ h.T @ np.linalg.inv(h @ prior @ h.T + r)
    assert np.allclose(gain, k_np, rtol=1e-6, atol=1e-12)
    assert np.allclose((np.eye(n) - gain @ h) @ prior, p_np, rtol=1e-6,
                       atol=1e-9 * np.abs(p_np).max())
    assert max(abs(np.linalg.eigvals((np.eye(n) - k_np @ h) @ f))) < 1.0


def test_an_integrated_random_walk_follows_a_ramp_without_a_lag() -> None:
    """The IRW filter's steady-state error on a ramp is zero (a type-2 loop): after it has
    settled, the estimate equals the ramp to rounding, and its rate the ramp's slope."""
    f = AccelFilter(0.01, 0.05, 40.0, 0.4)
    for w in (1.0, 0.0):
        f.restart()
        for k in range(3000):
            f.update(0.5 + 2.0 * k * 0.01, True, w)
        assert f.a == pytest.approx(0.5 + 2.0 * 2999 * 0.01, abs=1e-9)
        assert f.a_rate == pytest.approx(2.0, abs=1e-9)


def test_a_chain_of_three_follows_a_parabola_and_gives_its_derivative() -> None:
    f = Chain3Filter(0.01, 0.04, 1000.0)
    for k in range(3000):
        t = k * 0.01
        f.update(10.0 + 3.0 * t + 0.5 * 4.0 * t * t, True)  # y' = 3 + 4 t, y'' = 4
    t = 2999 * 0.01
    assert f.d1 == pytest.approx(3.0 + 4.0 * t, abs=1e-7)
    assert f.d2 == pytest.approx(4.0, abs=1e-7)


def test_the_filtered_noise_has_the_steady_state_covariance() -> None:
    """Monte Carlo: a truth that follows the filter's own model (an integrated random walk
    of the given psd) measured with white noise of sigma: the estimate's error has the std
    that the steady-state P gives (within 5 %), for the fast and the slow gains."""
    rng = np.random.default_rng(7)
    sigma, dt = 0.05, 0.01
    for psd, w in ((40.0, 1.0), (0.4, 0.0)):
        f = AccelFilter(dt, sigma, 40.0, 0.4)
        chol = np.linalg.cholesky(np.array(integrated_noise(2, dt, psd)))
        x = np.zeros(2)
        errors = []
        for k in range(60_000):
            x = np.array([x[0] + dt * x[1], x[1]]) + chol @ rng.normal(size=2)
            f.update(float(x[0] + rng.normal(0.0, sigma)), True, w)
            if k > 2000:
                errors.append(f.a - x[0])
        expected = f.fstd if w else f.sstd
        assert float(np.std(errors)) == pytest.approx(expected, rel=0.05)


def test_the_yaw_filter_takes_the_models_rate_where_the_steering_is_still() -> None:
    """With the model's dr/dt as a second measurement and no excitation, a yaw rate whose
    noise hides its slow change still gives dr/dt close to the model's; with full
    excitation the model has no weight (the yaw-rate-only gains)."""
    rng = np.random.default_rng(3)
    dt = 0.01
    f = YawFilter(dt, 0.00175, 40.0, 0.13, 1.3, 0.025)
    g = YawFilter(dt, 0.00175, 40.0, 0.13, 1.3, 0.025)
    acc = 0.02  # rad/s^2, constant
    err_model, err_fast = [], []
    for k in range(4000):
        r = acc * k * dt + float(rng.normal(0.0, 0.00175))
        f.update(r, True, acc + float(rng.normal(0.0, 0.025)), 0.0)
        g.update(r, True, 123.0, 1.0)  # the model is ignored at w = 1
        if k > 1000:
            err_model.append(f.r_acc - acc)
            err_fast.append(g.r_acc - acc)
    assert float(np.std(err_model)) < 0.3 * float(np.std(err_fast))
    assert abs(float(np.mean(err_fast))) < 0.01  # not pulled to the model's 123 rad/s^2


def test_a_repeated_sample_only_predicts() -> None:
    f = AccelFilter(0.01, 0.05, 40.0, 0.4)
    for k in range(500):
        f.update(1.0 + 0.01 * k, True, 1.0)
    a, rate = f.a, f.a_rate
    f.update(99.0, False, 1.0)  # not a new sample: the value is not used
    assert f.a == pytest.approx(a + 0.01 * rate)
    assert f.a_rate == rate


def test_a_samples_age() -> None:
    assert sample_age_s(10.0, 9.995) == pytest.approx(0.005)
    assert sample_age_s(10.0, math.nan) == 0.0  # no time
    assert sample_age_s(10.0, -math.inf) == 0.0  # never received
    assert sample_age_s(10.0, 10.5) == 0.0  # from the future: not trusted
    assert sample_age_s(10.0, 9.0) == 0.0  # beyond MAX_SAMPLE_AGE_S


def test_chain_gain_shape() -> None:
    k, stds = chain_gain(3, 0.01, 40.0, 0.00175)
    assert len(k) == 3 and len(stds) == 3
    assert 0.0 < k[0] < 1.0 and all(s > 0.0 for s in stds)


def test_the_steady_state_gain_is_solved_once_per_process(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The estimators of a batch (issue 15) share their filters' solutions: the same floats,
    as new lists (a caller may change its own), solved once."""
    from tireforce.estimator import statespace

    calls = []
    solve = statespace._solve_gain

    def counted(*args: Any) -> Any:
        calls.append(args)
        return solve(*args)

    monkeypatch.setattr(statespace, "_GAINS", {})
    monkeypatch.setattr(statespace, "_solve_gain", counted)
    f, h, q, r = [[1.0, 0.01], [0.0, 1.0]], [[1.0, 0.0]], [[1e-6, 0.0], [0.0, 1e-4]], [[0.01]]
    k1, p1 = steady_state_gain(f, h, q, r)
    k1[0][0] = -1.0
    k2, p2 = steady_state_gain(f, h, q, r)
    assert len(calls) == 1
    assert k2 == solve(f, h, q, r, 200_000)[0] and p2 == p1 and k2[0][0] != -1.0
    steady_state_gain(f, h, q, [[0.02]])
    assert len(calls) == 2
