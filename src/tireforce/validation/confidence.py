"""Fitting the calibration of the published standard deviations (issue 8) on the simulator.

The model (``tireforce.estimator.core``, ``params.StdCalibration``), per output group::

    std_pub = sqrt((a * std_rls)^2 + b^2)

The RLS covariance describes the measurement noise its row weights stand for; ``a`` corrects
a misjudged noise level, ``b`` [N] is the error the covariance does not see (lag, model
error, bias), independent of the noise and of constant size. FyF and FyR in straight
driving are not estimated but assumed 0: their std there is ``straight_std_n``, the size of
the true axle force when the estimator assumes none, published without a and b.

The fit, from the raw stds (``confidence.enabled`` false) of a validation run, per group,
over its used steps pooled over the scenarios (each step counts once):

1. ``a`` and ``b`` over the steps whose std comes from an RLS (for FyF, FyR: not in straight
   mode): the maximum-likelihood pair for zero-mean Gaussian errors with those stds, i.e.
   the minimum of mean(log(a^2 s^2 + b^2) + e^2 / (a^2 s^2 + b^2)) (a grid, then a finer
   one around its best). It weighs the steps where the RLS std is large against those
   where it is small, which a fit of mean(z^2) = 1 alone (one equation, two unknowns)
   cannot; the variance and the coverage are then checks, not targets.
   ``coverage_2std`` (the ``kalman`` method: 0.95): its errors are heavier-tailed than
   Gaussian (the largest at the onsets of transients, the smallest in steady driving), so
   the maximum-likelihood pair, var(z) about 1, puts about 97.5 % of them within 2 std; the
   pair is then scaled by one factor, the 0.95 quantile of |z| over the fit's steps / 2, so
   that 95 % are (the 2-std band is what engineers read), but by no less than leaves
   mean(z^2) at 1.2 (Fx1, Fx2, the most heavy-tailed: 95 % would take var(z) to 1.6; at 1.2
   about 96.5 % are within 2 std).
2. FxR: the accelerometer's bias is drawn once per run (``sim.sensors``), the same for
   every scenario of a seed, so a seed's library shows one draw of it, not its spread: the
   data sheet's share, m x (ax bias std), is added to b in quadrature
   (``bias_floor_n``; on a car: its IMU's data sheet).
3. FyF, FyR: ``straight_std_n``, the RMS of the true force over the straight-mode steps
   (the error of the assumption FyF = FyR = 0). It is published as it is in straight mode
   (the scale and floor describe the RLS, which has no weight there).

Pure numpy on the arrays of :class:`~tireforce.validation.results.CaseRun`;
``benchmarks/fit_confidence.py`` runs the library, fits, prints the YAML and checks the fit
on another seed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from tireforce.estimator.outputs import MODE_STRAIGHT
from tireforce.params import (
    CONFIDENCE_GROUP_COLUMNS,
    CONFIDENCE_GROUPS,
    ConfidenceTuning,
    StdCalibration,
    TireforceConfig,
)
from tireforce.replay import load_estimates_db
from tireforce.sim import simulate
from tireforce.sim.noise import NOISE_PRESETS
from tireforce.validation.metrics import (
    FORCE_BITS,
    ConfidenceMetrics,
    FloatArray,
    pool_confidence,
)
from tireforce.validation.perturb import NOMINAL_CASE
from tireforce.validation.run import run_case

STRAIGHT_GROUPS = ("fy_front", "fy_rear")
"""The groups whose straight-mode output is an assumption (FyF = FyR = 0)."""


@dataclass(frozen=True)
class GroupSamples:
    """One group's used steps, pooled over runs (the fit's input)."""

    error_n: FloatArray
    """estimate - truth [N]."""
    raw_std_n: FloatArray
    """The published (raw) std [N]."""
    straight: np.ndarray
    """True where the step was in straight mode (mode 0)."""
    truth_n: FloatArray
    """The truth [N] (for the straight-mode assumption)."""


@dataclass(frozen=True)
class RunArrays:
    """What the fit needs of one replay: the estimator's steps and the truth."""

    t_s: FloatArray
    estimates: Mapping[str, FloatArray]
    stds: Mapping[str, FloatArray]
    valid: np.ndarray
    mode: np.ndarray
    truth_t_s: FloatArray
    truth: Mapping[str, FloatArray]


@dataclass(frozen=True)
class LibraryRun:
    """One scenario replayed with the nominal case: its arrays and confidence metrics."""

    scenario: str
    arrays: RunArrays
    confidence: dict[str, ConfidenceMetrics]


def replay_library(config: TireforceConfig, scenarios: Sequence[str],
                   seed: int, noise: str = "nominal") -> list[LibraryRun]:
    """Simulate each scenario with ``seed`` and the ``noise`` preset and replay it with
    ``config`` (nominal case: the estimator's vehicle is the true one, its method the
    tuning's); no report is written."""
    db = load_estimates_db(config)
    out: list[LibraryRun] = []
    for scenario in scenarios:
        sim = simulate(scenario, config, seed, noise=noise)
        run = run_case(config, sim, NOMINAL_CASE, db, config)
        arrays = RunArrays(run.t_s, run.estimates, run.stds, run.valid, run.mode,
                           sim.truth_t_s, sim.truth)
        out.append(LibraryRun(scenario, arrays, run.confidence))
    return out


def pooled_confidence(runs: Sequence[LibraryRun]) -> dict[str, ConfidenceMetrics]:
    """Per force column, the confidence metrics pooled over ``runs``."""
    columns = [c for c in runs[0].confidence] if runs else []
    return {c: pool_confidence([r.confidence[c] for r in runs]) for c in columns}


def group_samples(runs: Sequence[RunArrays], group: str) -> GroupSamples:
    """The used steps of ``group``'s columns (validity bit set, all values finite, within
    the truth's span, std > 0) over ``runs``, concatenated."""
    errors, stds, straight, truths = [], [], [], []
    for run in runs:
        t = np.asarray(run.t_s, dtype=np.float64)
        tt = np.asarray(run.truth_t_s, dtype=np.float64)
        if tt.size == 0:
            continue
        in_span = (t >= tt[0] - 1e-9) & (t <= tt[-1] + 1e-9)
        for column in CONFIDENCE_GROUP_COLUMNS[group]:
            x = np.asarray(run.estimates[column], dtype=np.float64)
            s = np.asarray(run.stds[column], dtype=np.float64)
            u = np.interp(t, tt, np.asarray(run.truth[column], dtype=np.float64))
            used = ((np.asarray(run.valid) & FORCE_BITS[column]) != 0) & in_span & (
                np.isfinite(x) & np.isfinite(u) & np.isfinite(s) & (s > 0.0))
            errors.append(x[used] - u[used])
            stds.append(s[used])
            straight.append(np.asarray(run.mode)[used] == MODE_STRAIGHT)
            truths.append(u[used])
    if not errors:
        empty = np.zeros(0)
        return GroupSamples(empty, empty, np.zeros(0, dtype=bool), empty)
    return GroupSamples(np.concatenate(errors), np.concatenate(stds),
                        np.concatenate(straight), np.concatenate(truths))


def _negative_log_likelihood(e2: FloatArray, s2: FloatArray, a: np.ndarray,
                             b: np.ndarray) -> np.ndarray:
    """mean(log(v) + e^2 / v), v = a^2 s^2 + b^2, for each pair of the grids ``a``, ``b``
    (the Gaussian's negative log-likelihood per step, less a constant)."""
    out = np.empty((a.size, b.size))
    for i, ai in enumerate(a):
        for j, bj in enumerate(b):
            v = ai * ai * s2 + bj * bj
            out[i, j] = float(np.mean(np.log(v) + e2 / v))
    return out


def fit_scale_and_floor(error_n: FloatArray, raw_std_n: FloatArray) -> tuple[float, float]:
    """(a, b [N]) of ``std_pub = sqrt((a std)^2 + b^2)`` by maximum likelihood (module
    docstring, step 1). (1, 0) without data."""
    e = np.asarray(error_n, dtype=np.float64)
    s = np.asarray(raw_std_n, dtype=np.float64)
    if e.size == 0:
        return 1.0, 0.0
    e2 = e * e
    s2 = s * s
    rms = math.sqrt(float(np.mean(e2)))
    a_grid = np.geomspace(0.05, 20.0, 49)
    b_grid = np.linspace(0.0, 2.0 * rms, 41)
    for _ in range(3):  # a coarse grid, then two finer ones around the best point
        nll = _negative_log_likelihood(e2, s2, a_grid, b_grid)
        flat = int(np.nanargmin(nll))
        i, j = flat // nll.shape[1], flat % nll.shape[1]
        a_best, b_best = float(a_grid[i]), float(b_grid[j])
        a_step = float(a_grid[min(i + 1, a_grid.size - 1)] / a_grid[max(i - 1, 0)])
        b_step = float(b_grid[1] - b_grid[0])
        a_grid = np.geomspace(a_best / math.sqrt(a_step), a_best * math.sqrt(a_step), 21)
        b_grid = np.linspace(max(b_best - b_step, 0.0), b_best + b_step, 21)
    if a_best * a_best * float(np.min(s2)) + b_best * b_best <= 0.0:
        return 1.0, 0.0
    return a_best, b_best


MAX_MEAN_SQUARE_Z = 1.2
"""The largest mean(z^2) the coverage scale may leave (issue 12 allows var(z) up to 1.4;
the margin is for the seeds not fitted on)."""


def coverage_scale(error_n: FloatArray, raw_std_n: FloatArray, a: float, b: float,
                   coverage_2std: float, max_mean_square: float = MAX_MEAN_SQUARE_Z) -> float:
    """The factor k on ``(a, b)`` that puts the share ``coverage_2std`` of the errors
    within 2 k std_pub (the ``coverage_2std`` quantile of |e| / std_pub, / 2), but no
    smaller than leaves mean(z^2) at ``max_mean_square`` (1 without data)."""
    e = np.asarray(error_n, dtype=np.float64)
    if e.size == 0:
        return 1.0
    s = np.asarray(raw_std_n, dtype=np.float64)
    z = np.abs(e) / np.sqrt((a * s) ** 2 + b * b)  # |z| = |e| / sqrt((a s)^2 + b^2)
    k_coverage = float(np.quantile(z, coverage_2std)) / 2.0  # P(|z| <= 2 k) = coverage
    k_variance = math.sqrt(float(np.mean(z * z)) / max_mean_square)  # mean((z/k)^2) = max
    return max(k_coverage, k_variance)


def straight_std_n(truth_n: FloatArray) -> float:
    """The std of straight driving's assumed FyF = FyR = 0: the RMS of the true force over
    the straight-mode steps ``truth_n`` (module docstring, step 3); 0 without any."""
    u = np.asarray(truth_n, dtype=np.float64)
    return math.sqrt(float(np.mean(u * u))) if u.size else 0.0


def bias_floor_n(config: TireforceConfig, noise: str = "nominal") -> float:
    """m x the ``noise`` preset's ax bias std [N] (module docstring, step 2; ``nominal``: a
    normal bias of that std, ``realistic``: uniform in +-b, std b / sqrt(3))."""
    signal = NOISE_PRESETS[noise].signals.get("ax_mps2")
    if signal is None:
        return 0.0
    bias = signal.bias / math.sqrt(3.0) if signal.bias_uniform else signal.bias
    return config.vehicle.mass_kg * bias


def fit_confidence(runs: Sequence[RunArrays], fx_rear_bias_n: float = 0.0,
                   digits: int = 3, straight_mode: bool = True,
                   coverage_2std: float | None = None) -> ConfidenceTuning:
    """The enabled calibration fitted on ``runs`` (replays with raw stds), with
    ``fx_rear_bias_n`` (:func:`bias_floor_n`) added to FxR's floor in quadrature; each
    value rounded to ``digits`` significant digits (as the tuning file holds them).
    ``straight_mode`` False (the ``kalman`` method, which has none): no ``straight_std_n``.
    ``coverage_2std``: the pair then scaled so that this share of the errors is within 2 std
    (module docstring, step 1)."""
    groups: dict[str, StdCalibration] = {}
    for group in CONFIDENCE_GROUPS:
        samples = group_samples(runs, group)
        rls = ~samples.straight if group in STRAIGHT_GROUPS else np.ones_like(samples.straight)
        a, b = fit_scale_and_floor(samples.error_n[rls], samples.raw_std_n[rls])
        if coverage_2std is not None:
            k = coverage_scale(samples.error_n[rls], samples.raw_std_n[rls], a, b,
                               coverage_2std)
            a, b = k * a, k * b
        if group == "fx_rear":
            b = math.hypot(b, fx_rear_bias_n)
        a, b = _round(a, digits), _round(b, digits)
        straight = None
        if group in STRAIGHT_GROUPS and straight_mode:
            straight = _round(straight_std_n(samples.truth_n[samples.straight]), digits)
        groups[group] = StdCalibration(std_scale=a, std_floor_n=b, straight_std_n=straight)
    return ConfidenceTuning(enabled=True, **groups)


def _round(value: float, digits: int) -> float:
    if value == 0.0 or not math.isfinite(value):
        return value
    return float(f"{value:.{digits}g}")


def with_confidence(config: TireforceConfig, confidence: ConfidenceTuning) -> TireforceConfig:
    """``config`` with the calibration of its tuning's method replaced (the top-level
    ``confidence:`` of the ``rls`` method, ``kalman.confidence`` of the ``kalman`` one;
    ``ConfidenceTuning()``: raw)."""
    if config.tuning.method == "kalman":
        kalman = dataclasses.replace(config.tuning.kalman, confidence=confidence)
        tuning = dataclasses.replace(config.tuning, kalman=kalman)
    else:
        tuning = dataclasses.replace(config.tuning, confidence=confidence)
    return dataclasses.replace(config, tuning=tuning)


def method_confidence(config: TireforceConfig) -> ConfidenceTuning:
    """The calibration the configuration's method uses (see :func:`with_confidence`)."""
    if config.tuning.method == "kalman":
        return config.tuning.kalman.confidence
    return config.tuning.confidence


def confidence_yaml(confidence: ConfidenceTuning, indent: str = "") -> str:
    """The ``confidence:`` section of a tuning file holding ``confidence`` (``indent``: in
    the ``kalman:`` section, two spaces)."""
    lines = [f"{indent}confidence:",
             f"{indent}  enabled: {'true' if confidence.enabled else 'false'}"]
    for group in CONFIDENCE_GROUPS:
        g: StdCalibration = getattr(confidence, group)
        cells = [f"std_scale: {g.std_scale:g}", f"std_floor_n: {g.std_floor_n:g}"]
        if g.straight_std_n is not None:
            cells.append(f"straight_std_n: {g.straight_std_n:g}")
        lines.append(f"{indent}  {group}: {{{', '.join(cells)}}}")
    return "\n".join(lines) + "\n"
