"""The built-in demo: the estimator over a synthetic manoeuvre, estimates beside truth.

Pure: it returns rows and a summary; the CLI prints them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tireforce.config import TireforceConfig
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.outputs import FORCES, MODE_NAMES
from tireforce.synthetic import Manoeuvre, synthesize

__all__ = ["FORCES", "DemoRow", "ForceError", "output_value", "run_demo"]


def output_value(out: EstimatorOutputs, column: str) -> float:
    """The estimate of ``column`` (a truth column name) in N."""
    value: float = getattr(out, column + "_n")
    return value


@dataclass(frozen=True)
class DemoRow:
    t_s: float
    mode: str
    valid: int
    estimate: dict[str, float]
    truth: dict[str, float]


@dataclass(frozen=True)
class ForceError:
    symbol: str
    rms_error_n: float
    max_error_n: float
    rms_truth_n: float
    valid_share: float


def run_demo(config: TireforceConfig, man: Manoeuvre,
             every_s: float) -> tuple[list[DemoRow], list[ForceError]]:
    """Run the estimator over ``man``; rows every ``every_s`` and errors over valid steps."""
    run = synthesize(config.vehicle, config.tuning.sample_rate_hz, man)
    est = Estimator(config.vehicle, config.tuning)
    inp = EstimatorInputs()
    out = EstimatorOutputs()
    every = max(1, round(every_s * config.tuning.sample_rate_hz))
    rows: list[DemoRow] = []
    sq = {c: 0.0 for c, _, _ in FORCES}
    sq_truth = {c: 0.0 for c, _, _ in FORCES}
    worst = {c: 0.0 for c, _, _ in FORCES}
    count = {c: 0 for c, _, _ in FORCES}
    n = len(run.t_s)
    for k in range(n):
        run.fill(k, inp)
        est.step(float(run.t_s[k]), inp, out)
        for column, _, bit in FORCES:
            if out.valid & bit:
                err = output_value(out, column) - float(run.truth[column][k])
                sq[column] += err * err
                sq_truth[column] += float(run.truth[column][k]) ** 2
                worst[column] = max(worst[column], abs(err))
                count[column] += 1
        if k % every == 0 or k == n - 1:
            rows.append(DemoRow(
                t_s=float(run.t_s[k]), mode=MODE_NAMES[out.mode], valid=out.valid,
                estimate={c: output_value(out, c) for c, _, _ in FORCES},
                truth={c: float(run.truth[c][k]) for c, _, _ in FORCES},
            ))
    errors = [
        ForceError(
            symbol=symbol,
            rms_error_n=math.sqrt(sq[c] / count[c]) if count[c] else math.nan,
            max_error_n=worst[c] if count[c] else math.nan,
            rms_truth_n=math.sqrt(sq_truth[c] / count[c]) if count[c] else math.nan,
            valid_share=count[c] / n,
        )
        for c, symbol, _ in FORCES
    ]
    return rows, errors
