"""Recursive least squares with exponential forgetting and per-row weights.

The estimate after n steps minimises (Astrom & Wittenmark, Adaptive Control, ch. 2.2)::

    J(theta) = lambda^n (theta - theta0)' P0^-1 (theta - theta0)
               + sum_k lambda^(n-k) sum_rows w_r (y_kr - h_kr' theta)^2

Forgetting is applied once per time step (to the first row of a step); the other rows of the
same step are processed one at a time with no forgetting, which gives the same minimiser as
processing them together. The covariance keeps only its unique entries and is updated as
``P <- (P - K (P h)') / lambda`` with ``K = w P h / (lambda + w h' P h)``: since ``K`` is a
multiple of ``P h`` the update is symmetric by construction.

Wind-up protection: with forgetting and no excitation P grows as lambda^-n. After each
update, trace(P) is kept in [trace_min, trace_max] by scaling P with a positive scalar
(this keeps P symmetric positive definite and leaves the gain direction unchanged). The
estimate equals batch least squares exactly while the bound is not active.

Faults: a non-finite y or h skips the update (``nonfinite_inputs``); a non-finite or
indefinite result restores theta0, P0 (``resets``), so one bad sample never poisons the state.

Uncertainty: the parameter covariance is ``s2 * P * f`` with ``f = (1 + lambda^n) / (1 + lambda)``:
for exponentially weighted least squares with stationary regressors,
cov = sigma^2 P (sum lambda^2j) (sum lambda^j)^-1 (exact for lambda = 1). ``s2`` estimates
sigma^2 relative to the row weights: the a-priori residual eps of a row has variance
sigma^2 (1 / w + h' P h f), so ``w eps^2 / (1 + q f)`` with ``q = w h' P h`` is an unbiased
sample; ``s2`` is their mean over the first 1 / (1 - lambda) steps, then their exponentially
weighted mean with the filter's own memory. With row weights 1 / sigma_row^2 it is near 1
for a well-tuned filter. One s2 is shared by the rows: if one row's weight is wrong, the
stds of the parameters it informs are off (calibration: issue 8).

Everything is hand-unrolled on floats held in ``__slots__``: an update allocates nothing
that outlives an expression.
"""

from __future__ import annotations

import math


class ScalarRls:
    """RLS for one parameter: y = phi * theta + noise."""

    __slots__ = (
        "bound_hits",
        "lam",
        "lam_n",
        "n",
        "nonfinite_inputs",
        "p",
        "p0",
        "resets",
        "s2",
        "theta",
        "theta0",
        "trace_max",
        "trace_min",
        "weight",
    )

    def __init__(self, lam: float, weight: float, theta0: float, std0: float,
                 trace_min: float, trace_max: float) -> None:
        if not 0.0 < lam <= 1.0:
            raise ValueError(f"forgetting factor {lam} outside (0, 1]")
        self.lam = lam
        self.weight = weight
        self.theta0 = theta0
        self.p0 = std0 * std0
        self.trace_min = trace_min
        self.trace_max = trace_max
        self.resets = 0
        self.nonfinite_inputs = 0
        self.bound_hits = 0.0
        self.theta = theta0
        self.p = self.p0
        self.s2 = 1.0
        self.n = 0.0  # a float: a growing int allocates every step
        self.lam_n = 1.0
        self.restart(theta0)

    def restart(self, theta: float) -> None:
        """Start again from ``theta`` with the initial covariance (a planned restart)."""
        self.theta = theta
        self.p = self.p0
        self.s2 = 1.0
        self.n = 0.0  # a float: a growing int allocates every step
        self.lam_n = 1.0

    def update(self, y: float, phi: float) -> bool:
        """One measurement with forgetting; False if it was skipped or caused a reset."""
        if not (math.isfinite(y) and math.isfinite(phi)):
            self.nonfinite_inputs += 1
            return False
        lam = self.lam
        w = self.weight
        p = self.p
        eps = y - phi * self.theta  # a-priori residual: eps = y - phi theta
        denom = lam + w * phi * p * phi  # lambda + w phi P phi
        gain = w * p * phi / denom  # K = w P phi / (lambda + w phi P phi)
        theta = self.theta + gain * eps  # theta <- theta + K eps
        p = p / denom  # P <- (P - K phi P) / lambda, which for one parameter is P / denom
        if not (math.isfinite(theta + p + denom) and denom > 0.0):
            self.resets += 1
            self.restart(self.theta0)
            return False
        if p > self.trace_max:  # wind-up bound: trace(P) <= trace_max
            p = self.trace_max
            self.bound_hits += 1.0
        elif p < self.trace_min:  # alertness bound: trace(P) >= trace_min
            p = self.trace_min
            self.bound_hits += 1.0
        n = self.n + 1.0  # a float: an int past 256 would be allocated every step
        alpha = 1.0 / n if n * (1.0 - lam) < 1.0 else 1.0 - lam  # mean, then EWMA
        # Var(eps) = sigma^2 / w (1 + q f), q = w phi P phi, f = (1 + lam^n) / (1 + lam)
        f = (1.0 + self.lam_n) / (1.0 + lam)
        self.s2 += alpha * (w * eps * eps / (1.0 + (denom - lam) * f) - self.s2)
        self.theta = theta
        self.p = p
        self.n = n
        self.lam_n *= lam
        return True

    def std(self) -> float:
        """Standard deviation of theta: sqrt(s2 P (1 + lambda^n) / (1 + lambda))."""
        return math.sqrt(self.s2 * self.p * (1.0 + self.lam_n) / (1.0 + self.lam))


class Rls3:
    """RLS for three parameters, one measurement row at a time: y = h' theta + noise.

    ``P`` is held as its six unique entries p00, p01, p02, p11, p12, p22.
    """

    __slots__ = (
        "bound_hits",
        "inv_1p_lam",
        "lam",
        "lam_n",
        "mean_rows",
        "n",
        "nonfinite_inputs",
        "p0",
        "p00",
        "p01",
        "p02",
        "p11",
        "p12",
        "p22",
        "resets",
        "row_alpha",
        "rows",
        "s2",
        "t0",
        "t1",
        "t2",
        "theta0",
        "trace_max",
        "trace_min",
    )

    def __init__(self, lam: float, theta0: tuple[float, float, float],
                 std0: tuple[float, float, float], trace_min: float,
                 trace_max: float, rows_per_step: int = 1) -> None:
        if not 0.0 < lam <= 1.0:
            raise ValueError(f"forgetting factor {lam} outside (0, 1]")
        self.lam = lam
        self.inv_1p_lam = 1.0 / (1.0 + lam)
        # The residual variance: a plain mean over the first 1 / (1 - lambda) steps' rows,
        # then an EWMA giving each of a step's rows_per_step rows (1 - lambda) / rows_per_step.
        self.mean_rows = rows_per_step / (1.0 - lam) if lam < 1.0 else math.inf
        self.row_alpha = (1.0 - lam) / rows_per_step
        self.theta0 = theta0
        self.p0 = (std0[0] * std0[0], std0[1] * std0[1], std0[2] * std0[2])
        self.trace_min = trace_min
        self.trace_max = trace_max
        self.resets = 0
        self.nonfinite_inputs = 0
        self.bound_hits = 0.0
        self.t0 = self.t1 = self.t2 = 0.0
        self.p00 = self.p01 = self.p02 = self.p11 = self.p12 = self.p22 = 0.0
        self.s2 = 1.0
        self.n = 0.0  # counters are floats: a growing int allocates every step
        self.rows = 0.0
        self.lam_n = 1.0
        self.restart(theta0[0], theta0[1], theta0[2])

    def restart(self, t0: float, t1: float, t2: float) -> None:
        """Start again from theta = (t0, t1, t2) with P = P0 (a planned restart)."""
        self.t0 = t0
        self.t1 = t1
        self.t2 = t2
        self.p00, self.p11, self.p22 = self.p0
        self.p01 = self.p02 = self.p12 = 0.0
        self.s2 = 1.0
        self.n = 0.0  # counters are floats: a growing int allocates every step
        self.rows = 0.0
        self.lam_n = 1.0

    def update_row(self, y: float, h0: float, h1: float, h2: float, w: float,
                   first: bool) -> bool:
        """Process one row with weight ``w``. ``first`` marks the first row of a time step,
        which applies the forgetting factor; the step's other rows pass False.
        Returns False if the row was skipped (non-finite input) or caused a reset."""
        lam = self.lam if first else 1.0
        p00 = self.p00
        p01 = self.p01
        p02 = self.p02
        p11 = self.p11
        p12 = self.p12
        p22 = self.p22
        a0 = p00 * h0 + p01 * h1 + p02 * h2  # a = P h
        a1 = p01 * h0 + p11 * h1 + p12 * h2
        a2 = p02 * h0 + p12 * h1 + p22 * h2
        denom = lam + w * (h0 * a0 + h1 * a1 + h2 * a2)  # lambda + w h' P h
        g = w / denom  # K = g a
        t0 = self.t0
        t1 = self.t1
        t2 = self.t2
        eps = y - (h0 * t0 + h1 * t1 + h2 * t2)  # eps = y - h' theta
        ge = g * eps
        t0 += a0 * ge  # theta <- theta + K eps
        t1 += a1 * ge
        t2 += a2 * ge
        il = 1.0 / lam
        b0 = g * il * a0  # b = g a / lambda
        b1 = g * il * a1
        b2 = g * il * a2
        p00 = p00 * il - b0 * a0  # P <- (P - g a a') / lambda = P / lambda - b a'
        p01 = p01 * il - b0 * a1
        p02 = p02 * il - b0 * a2
        p11 = p11 * il - b1 * a1
        p12 = p12 * il - b1 * a2
        p22 = p22 * il - b2 * a2
        trace = p00 + p11 + p22  # tr(P)
        if not (math.isfinite(t0 + t1 + t2 + trace + denom) and denom > 0.0 and p00 > 0.0
                and p11 > 0.0 and p22 > 0.0):
            if not math.isfinite(y + h0 + h1 + h2):  # a bad input: skip, keep the state
                self.nonfinite_inputs += 1
                return False
            self.resets += 1  # a bad state: back to the prior
            self.restart(self.theta0[0], self.theta0[1], self.theta0[2])
            return False
        if trace > self.trace_max or trace < self.trace_min:
            scale = (self.trace_max if trace > self.trace_min else self.trace_min) / trace
            p00 *= scale  # P <- P * bound / tr(P)
            p01 *= scale
            p02 *= scale
            p11 *= scale
            p12 *= scale
            p22 *= scale
            self.bound_hits += 1.0
        self.t0 = t0
        self.t1 = t1
        self.t2 = t2
        self.p00 = p00
        self.p01 = p01
        self.p02 = p02
        self.p11 = p11
        self.p12 = p12
        self.p22 = p22
        if first:  # a new time step
            self.n += 1.0
            self.lam_n *= lam
        # s2 <- mean over the rows, then EWMA with weight (1 - lambda) per step shared by its
        # rows, of w eps^2 / (1 + q f): Var(eps) = sigma^2 / w (1 + q f), q = w h' P h,
        # f = (1 + lambda^n) / (1 + lambda). (w eps^2 = ge eps denom.)
        sample = ge * eps * denom / (1.0 + (denom - lam) * (1.0 + self.lam_n) * self.inv_1p_lam)
        if self.rows < self.mean_rows:
            self.rows += 1.0
            self.s2 += (sample - self.s2) / self.rows
        else:
            self.s2 += self.row_alpha * (sample - self.s2)
        return True

    def cov_scale(self) -> float:
        """s2 (1 + lambda^n) / (1 + lambda): multiplies P to give the parameter covariance."""
        return self.s2 * (1.0 + self.lam_n) / (1.0 + self.lam)
