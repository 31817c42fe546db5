"""Error metrics of force estimates against the simulator's truth. Pure numpy, no I/O.

Every metric of a force column is taken over the *used* steps of that column: the estimate
steps whose validity bit for the column's output group is set
(``tireforce.estimator.outputs.FORCES`` maps columns to bits), whose estimate is finite
and whose time lies within the truth's time span. The truth is linearly interpolated at
the estimate times (``np.interp``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tireforce.estimator.outputs import FORCE_STDS, FORCES

FloatArray = npt.NDArray[np.float64]

LAG_WINDOW_S = 0.5
"""The lag is searched within +-LAG_WINDOW_S."""

LAG_MIN_VALID_S = 1.0
"""Below this much valid data (used steps x sample time) the lag is NaN."""

FORCE_BITS: dict[str, int] = {column: bit for column, _, bit in FORCES}
"""Force column -> the ``valid`` bit of its output group."""

FORCE_SYMBOLS: dict[str, str] = {column: symbol for column, symbol, _ in FORCES}
"""Force column -> the paper's symbol (Fx1, FyF, ...)."""


@dataclass(frozen=True)
class ForceMetrics:
    """The errors of one force column over its used steps (module docstring); NaN when
    there are none (and see :func:`compare` for each formula)."""

    column: str
    rmse_n: float
    """sqrt(mean(e^2)), e = estimate - truth [N]."""
    nrmse: float
    """rmse_n / sqrt(mean(truth^2)), a fraction (x100 for %); NaN when the truth is all 0."""
    max_error_n: float
    """max |e| [N]."""
    lag_s: float
    """Delay of the estimate behind the truth [s] (positive = estimate late)."""
    valid_share: float
    """Share of all estimate steps whose validity bit for this column is set, in [0, 1]."""


def compare(est_t_s: np.ndarray, estimates: dict[str, np.ndarray], valid: np.ndarray,
            truth_t_s: np.ndarray, truth: dict[str, np.ndarray]) -> dict[str, ForceMetrics]:
    """Metrics of every force column present in both ``estimates`` and ``truth``.

    ``est_t_s`` (N), each ``estimates[c]`` (N) and ``valid`` (N, the ``valid`` bit field of
    each step) are the estimator's steps; ``truth_t_s`` (M, increasing) and ``truth[c]`` (M)
    the truth. Columns are returned in ``FORCES`` order. With the truth interpolated at the
    estimate times, u_i the truth and x_i the estimate at used step i (n used steps of N):

    * ``rmse_n`` = sqrt(sum (x_i - u_i)^2 / n)
    * ``nrmse`` = rmse_n / sqrt(sum u_i^2 / n) (RMSE relative to the RMS of the truth over
      the same steps; NaN when that is 0)
    * ``max_error_n`` = max |x_i - u_i|
    * ``valid_share`` = (steps with the bit set) / N
    * ``lag_s``: see :func:`estimate_lag_s`.
    """
    t = np.asarray(est_t_s, dtype=np.float64)
    tt = np.asarray(truth_t_s, dtype=np.float64)
    bits = np.asarray(valid).astype(np.int64)
    if bits.shape != t.shape:
        raise ValueError(f"valid has shape {bits.shape}, est_t_s {t.shape}")
    n_steps = t.size
    in_span = (t >= tt[0] - 1e-9) & (t <= tt[-1] + 1e-9) if tt.size else np.zeros(n_steps, bool)
    dt_s = float(np.median(np.diff(t))) if n_steps > 1 else math.nan
    result: dict[str, ForceMetrics] = {}
    for column, _, bit in FORCES:
        if column not in estimates or column not in truth:
            continue
        x = np.asarray(estimates[column], dtype=np.float64)
        if x.shape != t.shape:
            raise ValueError(f"estimates[{column!r}] has shape {x.shape}, est_t_s {t.shape}")
        flagged = (bits & bit) != 0
        u = np.interp(t, tt, np.asarray(truth[column], dtype=np.float64)) if tt.size else t * 0
        used = flagged & in_span & np.isfinite(x) & np.isfinite(u)
        share = float(np.count_nonzero(flagged)) / n_steps if n_steps else math.nan
        if not used.any():
            result[column] = ForceMetrics(column, math.nan, math.nan, math.nan, math.nan, share)
            continue
        err = x[used] - u[used]
        rmse = float(np.sqrt(np.mean(err * err)))
        rms_truth = float(np.sqrt(np.mean(u[used] ** 2)))
        nrmse = rmse / rms_truth if rms_truth > 0.0 else math.nan
        result[column] = ForceMetrics(
            column=column, rmse_n=rmse, nrmse=nrmse, max_error_n=float(np.max(np.abs(err))),
            lag_s=estimate_lag_s(x, u, used, dt_s), valid_share=share)
    return result


@dataclass(frozen=True)
class ConfidenceMetrics:
    """How well one force column's published standard deviation describes its errors:
    statistics of the normalised errors z_i = (x_i - u_i) / s_i over the used steps (the
    module docstring's, and a finite s_i > 0), x the estimate, u the truth, s the published
    std. A calibrated std gives mean ~ 0, var ~ 1, mean_square ~ 1 and, for Gaussian
    errors, coverage_1std ~ 0.683 and coverage_2std ~ 0.954. NaN (n = 0) without used steps.
    """

    column: str
    z_mean: float
    """mean(z)."""
    z_var: float
    """var(z) = mean((z - mean z)^2), the population variance (so that pooling is exact)."""
    z_mean_square: float
    """mean(z^2), the scalar normalised (NIS-like) error statistic: var + mean^2."""
    coverage_1std: float
    """Share of the used steps with |z| <= 1, in [0, 1]."""
    coverage_2std: float
    """Share of the used steps with |z| <= 2, in [0, 1]."""
    n: int
    """Used steps."""


def normalised_errors(est_t_s: np.ndarray, estimate: np.ndarray, std: np.ndarray,
                      valid: np.ndarray, bit: int, truth_t_s: np.ndarray,
                      truth: np.ndarray) -> FloatArray:
    """z = (estimate - truth) / std over the used steps of one column (validity ``bit``
    set, estimate, truth and std finite, std > 0, within the truth's time span; truth
    interpolated at the estimate times), in step order."""
    t = np.asarray(est_t_s, dtype=np.float64)
    tt = np.asarray(truth_t_s, dtype=np.float64)
    x = np.asarray(estimate, dtype=np.float64)
    s = np.asarray(std, dtype=np.float64)
    bits = np.asarray(valid).astype(np.int64)
    if not x.shape == s.shape == bits.shape == t.shape:
        raise ValueError(f"estimate {x.shape}, std {s.shape}, valid {bits.shape} and "
                         f"est_t_s {t.shape} must have one shape")
    if tt.size == 0:
        return np.zeros(0)
    u = np.interp(t, tt, np.asarray(truth, dtype=np.float64))
    in_span = (t >= tt[0] - 1e-9) & (t <= tt[-1] + 1e-9)
    used = ((bits & bit) != 0) & in_span & np.isfinite(x) & np.isfinite(u) & (
        np.isfinite(s) & (s > 0.0))
    return np.asarray((x[used] - u[used]) / s[used], dtype=np.float64)


def confidence_of(column: str, z: np.ndarray) -> ConfidenceMetrics:
    """The statistics of the normalised errors ``z`` (:class:`ConfidenceMetrics`)."""
    z = np.asarray(z, dtype=np.float64)
    if z.size == 0:
        return ConfidenceMetrics(column, math.nan, math.nan, math.nan, math.nan, math.nan, 0)
    mean = float(np.mean(z))
    size = np.abs(z)
    return ConfidenceMetrics(
        column=column, z_mean=mean, z_var=float(np.mean((z - mean) ** 2)),
        z_mean_square=float(np.mean(z * z)),
        coverage_1std=float(np.count_nonzero(size <= 1.0)) / z.size,
        coverage_2std=float(np.count_nonzero(size <= 2.0)) / z.size, n=int(z.size))


def confidence(est_t_s: np.ndarray, estimates: dict[str, np.ndarray],
               stds: dict[str, np.ndarray], valid: np.ndarray, truth_t_s: np.ndarray,
               truth: dict[str, np.ndarray]) -> dict[str, ConfidenceMetrics]:
    """:class:`ConfidenceMetrics` of every column with a published std
    (``tireforce.estimator.outputs.FORCE_STDS``) present in ``estimates``, ``stds`` and
    ``truth``, in ``FORCES`` order; the arrays as for :func:`compare`, ``stds[c]`` the
    std [N] published with each step's estimate."""
    result: dict[str, ConfidenceMetrics] = {}
    for column, _, bit in FORCES:
        if column in FORCE_STDS and column in estimates and column in stds and column in truth:
            z = normalised_errors(est_t_s, estimates[column], stds[column], valid, bit,
                                  truth_t_s, truth[column])
            result[column] = confidence_of(column, z)
    return result


def pool_confidence(parts: list[ConfidenceMetrics]) -> ConfidenceMetrics:
    """The statistics of the union of the used steps of ``parts`` (one column, e.g. over
    scenarios), exactly: means and shares weighted by n, var = mean_square - mean^2."""
    if not parts:
        raise ValueError("nothing to pool")
    column = parts[0].column
    if any(p.column != column for p in parts):
        raise ValueError("the parts must be of one column")
    used = [p for p in parts if p.n > 0]
    n = sum(p.n for p in used)
    if n == 0:
        return ConfidenceMetrics(column, math.nan, math.nan, math.nan, math.nan, math.nan, 0)

    def mean_of(values: list[float]) -> float:
        return sum(v * p.n for v, p in zip(values, used, strict=True)) / n

    mean = mean_of([p.z_mean for p in used])
    square = mean_of([p.z_mean_square for p in used])
    return ConfidenceMetrics(
        column=column, z_mean=mean, z_var=max(square - mean * mean, 0.0),
        z_mean_square=square, coverage_1std=mean_of([p.coverage_1std for p in used]),
        coverage_2std=mean_of([p.coverage_2std for p in used]), n=n)


def estimate_lag_s(estimate: np.ndarray, truth: np.ndarray, used: np.ndarray,
                   dt_s: float, window_s: float = LAG_WINDOW_S,
                   min_valid_s: float = LAG_MIN_VALID_S) -> float:
    """The delay [s] of ``estimate`` behind ``truth`` (both sampled at the same steps, dt_s
    apart), positive when the estimate is late: the shift k (in steps, |k| dt_s <= window_s)
    that maximises the normalised cross-correlation

        rho(k) = sum x_i u_{i-k} / sqrt(sum x_i^2 sum u_{i-k}^2)

    over the pairs (i, i - k) with both steps used, where x and u are the estimate and the
    truth with their means over the used steps removed; refined below one step by the
    vertex of the parabola through rho(k-1), rho(k), rho(k+1) (not at the window's edge).
    NaN when fewer than ``min_valid_s`` of used steps, when either signal has no variance
    over them, when no shift has enough overlapping pairs, or when the best shift is at the
    window's edge (the signals do not correlate within it: no lag to report).
    """
    if not math.isfinite(dt_s) or dt_s <= 0.0:
        return math.nan
    mask = np.asarray(used, dtype=bool)
    n_used = int(np.count_nonzero(mask))
    if n_used * dt_s < min_valid_s - 1e-9:
        return math.nan
    x = np.where(mask, np.asarray(estimate, dtype=np.float64), 0.0)
    u = np.where(mask, np.asarray(truth, dtype=np.float64), 0.0)
    x = np.where(mask, x - x[mask].mean(), 0.0)
    u = np.where(mask, u - u[mask].mean(), 0.0)
    scale = max(float(np.max(np.abs(x))), float(np.max(np.abs(u))))
    if float(np.ptp(x[mask])) <= 1e-12 * max(scale, 1.0) or \
            float(np.ptp(u[mask])) <= 1e-12 * max(scale, 1.0):
        return math.nan
    k_max = round(window_s / dt_s)
    n = x.size
    shifts = np.arange(-k_max, k_max + 1)
    rho = np.full(shifts.size, np.nan)
    min_pairs = max(2, round(0.5 * min_valid_s / dt_s))
    for j, k in enumerate(shifts):
        if abs(k) >= n:
            continue
        if k >= 0:  # pair x_i with u_{i-k}
            xs, us, ms = x[k:], u[: n - k], mask[k:] & mask[: n - k]
        else:
            xs, us, ms = x[: n + k], u[-k:], mask[: n + k] & mask[-k:]
        if int(np.count_nonzero(ms)) < min_pairs:
            continue
        xa, ua = xs[ms], us[ms]
        denom = math.sqrt(float(np.dot(xa, xa)) * float(np.dot(ua, ua)))
        if denom > 0.0:
            rho[j] = float(np.dot(xa, ua)) / denom
    if not np.isfinite(rho).any():
        return math.nan
    best = int(np.nanargmax(rho))
    if best == 0 or best == shifts.size - 1:
        return math.nan  # the best shift at the window's edge: no lag found within it
    shift = float(shifts[best])
    if 0 < best < shifts.size - 1 and np.isfinite(rho[best - 1]) and np.isfinite(rho[best + 1]):
        left, mid, right = float(rho[best - 1]), float(rho[best]), float(rho[best + 1])
        curvature = left - 2.0 * mid + right
        if curvature < 0.0:
            shift += 0.5 * (left - right) / curvature
    return shift * dt_s


def worst_over_seeds(runs: Sequence[dict[str, ForceMetrics]]) -> dict[str, ForceMetrics]:
    """Per force column of ``runs`` (one metrics dict per seed, the same scenario, car, tyre,
    noise, method and case), the worst over the seeds: the largest ``rmse_n``, ``nrmse`` and
    ``max_error_n``, the ``lag_s`` of largest magnitude (its sign kept) and the smallest
    ``valid_share``, each over the seeds where it is finite (NaN where it is on none).
    Columns in the first run's order."""
    if not runs:
        return {}
    out: dict[str, ForceMetrics] = {}
    for column in runs[0]:
        ms = [r[column] for r in runs if column in r]

        def finite(values: list[float]) -> list[float]:
            return [v for v in values if math.isfinite(v)]

        def largest(values: list[float]) -> float:
            kept = finite(values)
            return max(kept) if kept else math.nan

        lags = finite([m.lag_s for m in ms])
        shares = finite([m.valid_share for m in ms])
        out[column] = ForceMetrics(
            column=column, rmse_n=largest([m.rmse_n for m in ms]),
            nrmse=largest([m.nrmse for m in ms]),
            max_error_n=largest([m.max_error_n for m in ms]),
            lag_s=max(lags, key=abs) if lags else math.nan,
            valid_share=min(shares) if shares else math.nan)
    return out
