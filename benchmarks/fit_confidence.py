"""Fit the calibration of the published standard deviations and check it (issue 8).

    .venv/bin/python benchmarks/fit_confidence.py --config config/tireforce.yaml \\
        --seed 0 --check-seed 1

1. replays the scenario library (simulated with ``--seed``) with the raw RLS stds
   (``confidence.enabled`` false, whatever the tuning file says);
2. fits the model of ``tireforce.validation.confidence`` (maximum likelihood; FxR's floor
   with m x the accelerometer's bias std) and prints the ``confidence:``
   section to paste into the tuning file;
3. replays the library with the fitted calibration on ``--seed`` and ``--check-seed`` (a
   different noise draw) and prints, per force pooled over the library, var(z), mean(z^2)
   and the 1 / 2-std coverage, raw against calibrated; and the same of the tuning file's
   own calibration when it has one (what ``tests/test_confidence.py`` checks).

About 2 minutes (four or six replays of the library on one core).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tireforce.config import load_config
from tireforce.params import ConfidenceTuning, TireforceConfig
from tireforce.sim import SCENARIOS
from tireforce.validation.confidence import (
    bias_floor_n,
    confidence_yaml,
    fit_confidence,
    pooled_confidence,
    replay_library,
    with_confidence,
)
from tireforce.validation.metrics import FORCE_SYMBOLS, ConfidenceMetrics

REPO = Path(__file__).resolve().parent.parent


def table(title: str, rows: dict[str, dict[str, ConfidenceMetrics]]) -> list[str]:
    """A markdown table: per force, per labelled run, var(z), mean(z^2), coverages, n."""
    lines = [f"{title}", "",
             "| force | run | var(z) | mean(z^2) | mean(z) | within 1 std | within 2 std | n |",
             "|---|---|--:|--:|--:|--:|--:|--:|"]
    columns = next(iter(rows.values())).keys()
    for column in columns:
        for label, metrics in rows.items():
            m = metrics[column]
            lines.append(
                f"| {FORCE_SYMBOLS[column]} | {label} | {m.z_var:.2f} | {m.z_mean_square:.2f} "
                f"| {m.z_mean:+.2f} | {m.coverage_1std * 100:.1f} % "
                f"| {m.coverage_2std * 100:.1f} % | {m.n} |")
    return lines


def pooled(config: TireforceConfig, scenarios: list[str],
           seed: int) -> dict[str, ConfidenceMetrics]:
    return pooled_confidence(replay_library(config, scenarios, seed))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=REPO / "config" / "tireforce.yaml")
    parser.add_argument("--seed", type=int, default=0, help="the fit's simulator seed")
    parser.add_argument("--check-seed", type=int, default=1, help="the check's seed")
    parser.add_argument("--scenario", action="append", choices=list(SCENARIOS),
                        help="a scenario of the library (repeatable; default: all)")
    args = parser.parse_args(argv)
    scenarios = args.scenario or list(SCENARIOS)
    config = load_config(args.config)
    shipped = config.tuning.confidence
    raw = with_confidence(config, ConfidenceTuning())
    print(f"fitting on {', '.join(scenarios)} (seed {args.seed}) ...", file=sys.stderr)
    fit_runs = replay_library(raw, scenarios, args.seed)
    fitted = fit_confidence([r.arrays for r in fit_runs], bias_floor_n(config))
    print(f"# paste into {config.tuning_path}:")
    print(confidence_yaml(fitted))
    calibrated = with_confidence(config, fitted)
    for seed in (args.seed, args.check_seed):
        rows = {"raw": pooled_confidence(fit_runs) if seed == args.seed
                else pooled(raw, scenarios, seed),
                "fitted": pooled(calibrated, scenarios, seed)}
        if shipped.enabled and shipped != fitted:
            rows["tuning file"] = pooled(config, scenarios, seed)
        role = "fit" if seed == args.seed else "check"
        print("\n".join(table(f"Seed {seed} ({role}), pooled over the library:", rows)))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
