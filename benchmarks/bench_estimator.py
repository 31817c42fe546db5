"""Benchmark: the estimator step and the RLS update, against padasip and plain numpy.

Run on demand (``make bench``); prints medians over repeated runs and ratios against the
baselines measured in the same run. Not a test: the machines are shared and noisy.

* full step: ``Estimator.step`` over the built-in demo drive (all modes, blends), median
  us per step, with each method (the paper's ``rls``, issue 12's ``kalman``) and the
  tuning's adaptations, and the RLS with issue 8's adaptations off (the baseline,
  interleaved in the same run: the ratios are what the adaptations and the method cost);
* RLS update: the same 3-parameter regression problem (one row per update, forgetting
  0.99) through ``Rls3.update_row``, a plain numpy RLS, and padasip's ``FilterRLS``;
  the three must give the same estimates (checked before timing).

Targets: the kalman step <= 20 us on this machine (issue 12; the RLS's <= 10 us, issue 2);
RLS update >= 10x padasip.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path

import numpy as np
import numpy.typing as npt
import padasip

from tireforce.config import load_config
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.rls import Rls3
from tireforce.params import ConfidenceTuning, MassTuning, TuningParams
from tireforce.synthetic import demo_drive, synthesize

REPO = Path(__file__).resolve().parent.parent
LAM = 0.99
EPS = 1e-3  # padasip's initial R = I / eps


class NumpyRls:
    """The textbook RLS in numpy, with the usual re-symmetrisation of P (without it the
    rounding asymmetry of P - k (P h)' grows as lambda^-n and the estimate drifts after a
    few thousand updates at lambda = 0.99)."""

    def __init__(self, n: int, lam: float, p0: float) -> None:
        self.theta = np.zeros(n)
        self.p = np.eye(n) * p0
        self.lam = lam

    def update(self, y: float, h: npt.NDArray[np.float64]) -> None:
        ph = self.p @ h
        k = ph / (self.lam + h @ ph)
        self.theta = self.theta + k * (y - h @ self.theta)
        p = (self.p - np.outer(k, ph)) / self.lam
        self.p = 0.5 * (p + p.T)


def regression(n: int, seed: int = 7) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    rng = np.random.default_rng(seed)
    h = rng.standard_normal((n, 3))
    y = h @ np.array([1500.0, -800.0, 120.0]) + 5.0 * rng.standard_normal(n)
    return h, y


def per_call_us(fn: Callable[[int], None], n: int, repeats: int) -> list[float]:
    """Time ``fn(n)`` (which makes n calls) ``repeats`` times; us per call of each run."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        out.append((time.perf_counter() - t0) / n * 1e6)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=REPO / "config" / "tireforce.yaml")
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    config = load_config(args.config)
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, "
          f"padasip {version('padasip')}; medians of {args.repeats} runs")

    # --- full step -------------------------------------------------------------------
    syn = synthesize(config.vehicle, config.tuning.sample_rate_hz, demo_drive())
    samples = []
    for k in range(len(syn.t_s)):
        inp = EstimatorInputs()
        syn.fill(k, inp)
        samples.append(inp)
    m = len(samples)
    # The same drive with issue 8's adaptations off (online mass, rolling radius, calibrated
    # stds): the paper's estimator, the baseline of what the adaptations cost.
    paper_only = dataclasses.replace(
        config.tuning, online_mass=MassTuning(enabled=False), confidence=ConfidenceTuning(),
        rolling_radius=dataclasses.replace(config.tuning.rolling_radius, enabled=False))

    def stepper(tuning: TuningParams) -> Callable[[int], None]:
        est = Estimator(config.vehicle, tuning)
        out = EstimatorOutputs()
        clock = [0]

        def steps(n: int) -> None:
            k0 = clock[0]
            step = est.step
            for k in range(k0, k0 + n):
                step(k * 0.01, samples[k % m], out)
            clock[0] = k0 + n

        steps(3 * m)  # warm-up
        return steps

    rls = dataclasses.replace(config.tuning, method="rls")
    kalman = dataclasses.replace(config.tuning, method="kalman")
    steppers = {"rls": stepper(rls), "kalman": stepper(kalman),
                "paper": stepper(dataclasses.replace(paper_only, method="rls"))}
    step_runs: dict[str, list[float]] = {k: [] for k in steppers}
    for _ in range(args.repeats):  # interleaved, so that the machine's load hits all
        for name, fn in steppers.items():
            step_runs[name] += per_call_us(fn, m, 1)
    full = statistics.median(step_runs["rls"])
    full_kalman = statistics.median(step_runs["kalman"])
    full_paper = statistics.median(step_runs["paper"])

    # --- RLS on one regression problem ----------------------------------------------
    n = 5000
    h, y = regression(n)
    hl = h.tolist()
    yl = y.tolist()

    ours = Rls3(LAM, (0.0, 0.0, 0.0), (EPS**-0.5,) * 3, trace_min=1e-300, trace_max=1e300)
    ref_np = NumpyRls(3, LAM, 1.0 / EPS)
    ref_pa = padasip.filters.FilterRLS(3, mu=LAM, eps=EPS, w="zeros")
    for i in range(n):
        ours.update_row(yl[i], hl[i][0], hl[i][1], hl[i][2], 1.0, True)
        ref_np.update(float(y[i]), h[i])
        ref_pa.adapt(float(y[i]), h[i])
    got = np.array([ours.t0, ours.t1, ours.t2])
    for name, ref in (("numpy", ref_np.theta), ("padasip", ref_pa.w)):
        rel = float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))
        if rel > 1e-9:
            print(f"estimates differ from {name}: relative {rel:.2e}", file=sys.stderr)
            return 1

    rows = [(yl[i], *hl[i]) for i in range(n)]  # each caller gets its inputs ready-made
    h_rows = list(h)

    def run_ours(count: int) -> None:
        r = Rls3(LAM, (0.0, 0.0, 0.0), (EPS**-0.5,) * 3, 1e-300, 1e300)
        upd = r.update_row
        for yk, h0, h1, h2 in rows[:count]:
            upd(yk, h0, h1, h2, 1.0, True)

    def run_numpy(count: int) -> None:
        r = NumpyRls(3, LAM, 1.0 / EPS)
        for yk, hk in zip(yl[:count], h_rows[:count], strict=True):
            r.update(yk, hk)

    def run_padasip(count: int) -> None:
        r = padasip.filters.FilterRLS(3, mu=LAM, eps=EPS, w="zeros")
        for yk, hk in zip(yl[:count], h_rows[:count], strict=True):
            r.adapt(yk, hk)

    # Interleaved, so that a change of load on the machine hits all three alike.
    runs: dict[str, list[float]] = {"ours": [], "numpy": [], "padasip": []}
    for _ in range(args.repeats):
        runs["ours"] += per_call_us(run_ours, n, 1)
        runs["numpy"] += per_call_us(run_numpy, n // 5, 1)
        runs["padasip"] += per_call_us(run_padasip, n // 5, 1)
    t_ours, t_np, t_pa = (statistics.median(runs[k]) for k in ("ours", "numpy", "padasip"))

    print()
    print(f"{'what':<44}{'median us':>11}{'ratio':>10}")
    print(f"{'estimator step, kalman (demo drive)':<44}{full_kalman:>11.2f}"
          f"{full_kalman / full_paper:>9.2f}x   target <= 20 us: "
          f"{'met' if full_kalman <= 20.0 else 'NOT met'}; {full_kalman / full:.2f}x the rls")
    print(f"{'estimator step, rls (demo drive)':<44}{full:>11.2f}"
          f"{full / full_paper:>9.2f}x   target <= 10 us: {'met' if full <= 10.0 else 'NOT met'}")
    print(f"{'  rls, adaptations off (baseline)':<44}{full_paper:>11.2f}{1.0:>9.2f}x"
          "   (issue 8's online mass, rolling radius, calibrated stds)")
    print(f"{'RLS update, 3 parameters: tireforce Rls3':<44}{t_ours:>11.2f}{1.0:>9.1f}x")
    print(f"{'RLS update, plain numpy (baseline)':<44}{t_np:>11.2f}{t_np / t_ours:>9.1f}x")
    print(f"{'RLS update, padasip FilterRLS (baseline)':<44}{t_pa:>11.2f}{t_pa / t_ours:>9.1f}x"
          f"   target >= 10x: {'met' if t_pa / t_ours >= 10.0 else 'NOT met'}")
    print("ratio = baseline time / tireforce time, same problem, same run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
