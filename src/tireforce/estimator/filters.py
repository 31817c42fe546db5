"""The ``kalman`` method's filters: time-invariant Kalman filters on chains of integrators,
each in its measured signal's own units, with steady-state gains computed once at start-up
(:mod:`tireforce.estimator.statespace`). The step costs a few multiplications per state
(they are alpha-beta and alpha-beta-gamma filters with optimal gains) and allocates nothing.

A chain of n integrators ``x = [y, y', ..., y^(n-1)]`` whose last state is driven by white
noise of power spectral density q (an integrated random walk for n = 2) is measured at its
first state with white noise sigma: the smaller q / sigma^2, the more the filter smooths
and the more it lags. The chain's higher states are the signal's derivatives, estimated
without differencing the measurement.
"""

from __future__ import annotations

import math

from tireforce.estimator.statespace import integrated_noise, steady_state_gain

_NAN = math.nan
MAX_SAMPLE_AGE_S = 0.2
"""A sample older than this at a step (or with no time, or from the future) is used without
extrapolation: its time is not to be trusted."""


def sample_age_s(t_s: float, sample_t_s: float) -> float:
    """How old a sample stamped ``sample_t_s`` is at ``t_s``; 0 when it has no plausible
    time (NaN, never received, beyond MAX_SAMPLE_AGE_S or in the future)."""
    age = t_s - sample_t_s
    return age if 0.0 <= age <= MAX_SAMPLE_AGE_S else 0.0


def _chain(n: int, dt_s: float) -> list[list[float]]:
    """The transition of n integrators over dt: x_i += sum_j dt^(j-i) / (j-i)! x_j."""
    return [[dt_s ** (j - i) / math.factorial(j - i) if j >= i else 0.0 for j in range(n)]
            for i in range(n)]


def chain_gain(n: int, dt_s: float, psd: float, noise: float) -> tuple[list[float], list[float]]:
    """Steady-state gain and posterior stds of a chain of n integrators measured at its first
    state with white noise ``noise``, its last state driven by white noise of ``psd``."""
    k, p = steady_state_gain(_chain(n, dt_s), [[1.0] + [0.0] * (n - 1)],
                             integrated_noise(n, dt_s, psd), [[noise * noise]])
    return [row[0] for row in k], [math.sqrt(p[i][i]) for i in range(n)]


class AccelFilter:
    """[ay, d ay/dt] as an integrated random walk, measured directly; gains blended between a
    fast and a slow set by the excitation w in [0, 1]: K = w K_fast + (1 - w) K_slow."""

    __slots__ = ("a", "a_rate", "dt_s", "fk0", "fk1", "fstd", "sk0", "sk1", "sstd", "started",
                 "std")

    def __init__(self, dt_s: float, noise: float, psd_fast: float, psd_slow: float) -> None:
        self.dt_s = dt_s
        (self.fk0, self.fk1), (self.fstd, _) = chain_gain(2, dt_s, psd_fast, noise)
        (self.sk0, self.sk1), (self.sstd, _) = chain_gain(2, dt_s, psd_slow, noise)
        self.a = 0.0
        self.a_rate = 0.0
        self.std = self.fstd
        self.started = False

    def restart(self) -> None:
        self.started = False

    def update(self, z: float, new: bool, w: float) -> None:
        """Predict one step; with a new sample ``z`` the update blended by ``w``."""
        if not self.started:
            self.a = z  # from the first sample, at rest
            self.a_rate = 0.0
            self.started = True
            return
        a = self.a + self.dt_s * self.a_rate  # x- = F x: a + dt a'
        if new:
            e = z - a  # innovation
            v = 1.0 - w
            a += (w * self.fk0 + v * self.sk0) * e  # x = x- + K e
            self.a_rate += (w * self.fk1 + v * self.sk1) * e
            self.std = w * self.fstd + v * self.sstd
        self.a = a


class YawFilter:
    """[r, dr/dt, d2r/dt2] measured by the yaw-rate sensor and, when there is one, by a
    model's dr/dt. Three gain sets: fast and slow with the yaw rate alone, blended by the
    excitation w as w K_fast + (1 - w) K_slow; with the model's dr/dt, w K_fast + (1 - w)
    K_model (the model's column only in the second)."""

    __slots__ = ("dt_s", "fk0", "fk1", "fk2", "fstd", "mk00", "mk01", "mk10", "mk11", "mk20",
                 "mk21", "mstd", "r", "r_acc", "r_jerk", "sk0", "sk1", "sk2", "sstd",
                 "started", "std")

    def __init__(self, dt_s: float, noise: float, psd_fast: float, psd_slow: float,
                 psd_model: float, model_noise: float) -> None:
        self.dt_s = dt_s
        (self.fk0, self.fk1, self.fk2), (_, self.fstd, _) = chain_gain(3, dt_s, psd_fast, noise)
        (self.sk0, self.sk1, self.sk2), (_, self.sstd, _) = chain_gain(3, dt_s, psd_slow, noise)
        k, p = steady_state_gain(_chain(3, dt_s), [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                                 integrated_noise(3, dt_s, psd_model),
                                 [[noise * noise, 0.0], [0.0, model_noise * model_noise]])
        (self.mk00, self.mk01), (self.mk10, self.mk11), (self.mk20, self.mk21) = (
            (k[0][0], k[0][1]), (k[1][0], k[1][1]), (k[2][0], k[2][1]))
        self.mstd = math.sqrt(p[1][1])
        self.r = 0.0
        self.r_acc = 0.0
        self.r_jerk = 0.0
        self.std = self.fstd
        self.started = False

    def restart(self) -> None:
        self.started = False

    def update(self, r_meas: float, new: bool, model_acc: float, w: float) -> None:
        """Predict one step; with a new yaw-rate sample the update, with the model's dr/dt
        ``model_acc`` (NaN: none) weighted by 1 - w."""
        if not self.started:
            self.r = r_meas
            self.r_acc = 0.0
            self.r_jerk = 0.0
            self.started = True
            return
        dt = self.dt_s
        jerk = self.r_jerk
        acc = self.r_acc + dt * jerk  # x- = F x
        r = self.r + dt * self.r_acc + 0.5 * dt * dt * jerk
        if new:
            e = r_meas - r  # innovation of the yaw rate
            v = 1.0 - w
            if model_acc - model_acc == 0.0:  # not NaN: the model's dr/dt too
                em = model_acc - acc
                r += (w * self.fk0 + v * self.mk00) * e + v * self.mk01 * em  # x = x- + K e
                acc += (w * self.fk1 + v * self.mk10) * e + v * self.mk11 * em
                jerk += (w * self.fk2 + v * self.mk20) * e + v * self.mk21 * em
                self.std = w * self.fstd + v * self.mstd
            else:
                r += (w * self.fk0 + v * self.sk0) * e  # x = x- + K e
                acc += (w * self.fk1 + v * self.sk1) * e
                jerk += (w * self.fk2 + v * self.sk2) * e
                self.std = w * self.fstd + v * self.sstd
        self.r = r
        self.r_acc = acc
        self.r_jerk = jerk


class Chain3Filter:
    """[y, y', y''] measured at y: wheel speeds (omega, d omega/dt) and the yaw rate alone."""

    __slots__ = ("d1", "d2", "dt_s", "k0", "k1", "k2", "started", "std1", "y")

    def __init__(self, dt_s: float, noise: float, psd: float) -> None:
        self.dt_s = dt_s
        (self.k0, self.k1, self.k2), (_, self.std1, _) = chain_gain(3, dt_s, psd, noise)
        self.y = 0.0
        self.d1 = 0.0
        self.d2 = 0.0
        self.started = False

    def restart(self) -> None:
        self.started = False

    def update(self, z: float, new: bool) -> None:
        """Predict one step; with a new sample ``z`` the update."""
        if not self.started:
            self.y = z  # from the first sample, at rest
            self.d1 = 0.0
            self.d2 = 0.0
            self.started = True
            return
        dt = self.dt_s
        d2 = self.d2
        d1 = self.d1 + dt * d2  # x- = F x
        y = self.y + dt * self.d1 + 0.5 * dt * dt * d2
        if new:
            e = z - y  # innovation
            y += self.k0 * e  # x = x- + K e
            d1 += self.k1 * e
            d2 += self.k2 * e
        self.y = y
        self.d1 = d1
        self.d2 = d2
