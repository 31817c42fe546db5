"""Fit the calibration of the published standard deviations and check it (issues 8, 12).

    .venv/bin/python benchmarks/fit_confidence.py --config config/tireforce.yaml \\
        --config config/compact_soft.yaml --method kalman --noise realistic \\
        --seeds 0-4 --check-seeds 5-9 --jobs 2

1. replays the scenario library of every car (``--config``, repeatable), simulated with
   each of ``--seeds`` and the ``--noise`` preset, with the raw stds of ``--method``
   (its calibration disabled, whatever the tuning file says);
2. fits the model of ``tireforce.validation.confidence`` on all of them pooled (maximum
   likelihood; FxR's floor with m x the preset's accelerometer bias std) and prints the
   section to paste into the tuning file (``confidence:``, or ``kalman:``'s);
3. replays the library with the fitted calibration on each of ``--check-seeds`` (other
   noise draws, never fitted on) and prints per seed and force, pooled over the cars and
   scenarios, var(z), mean(z^2), mean(z) and the 1 / 2-std coverage, against the raw stds
   and the tuning file's own calibration when it has another one.

About 15 minutes for the whole library, two cars, 5 + 5 seeds and two jobs.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing
import sys
from pathlib import Path

from tireforce.config import load_config
from tireforce.params import METHODS, ConfidenceTuning, TireforceConfig
from tireforce.sim import NOISE_PRESETS, SCENARIOS
from tireforce.validation.confidence import (
    LibraryRun,
    bias_floor_n,
    confidence_yaml,
    fit_confidence,
    method_confidence,
    pooled_confidence,
    replay_library,
    with_confidence,
)
from tireforce.validation.metrics import FORCE_SYMBOLS, ConfidenceMetrics

REPO = Path(__file__).resolve().parent.parent
KALMAN_COVERAGE = 0.95
"""The kalman method's stds: scaled to 95 % within 2 std (issue 12: 93-97 %; the
maximum-likelihood pair alone gives about 97.5 %, its errors being heavy-tailed)."""


def seeds(text: str) -> list[int]:
    """``N`` or ``A-B``."""
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def _replay(job: tuple[TireforceConfig, str, int, str]) -> list[LibraryRun]:
    config, scenario, seed, noise = job
    return replay_library(config, [scenario], seed, noise)


def library(configs: list[TireforceConfig], scenarios: list[str], seed_list: list[int],
            noise: str, jobs: int) -> dict[int, list[LibraryRun]]:
    """Every (car, scenario, seed) replayed, by seed."""
    work = [(c, s, k, noise) for k in seed_list for c in configs for s in scenarios]
    if jobs > 1:
        with multiprocessing.get_context("fork").Pool(jobs) as pool:
            results = pool.map(_replay, work, chunksize=1)
    else:
        results = [_replay(w) for w in work]
    out: dict[int, list[LibraryRun]] = {k: [] for k in seed_list}
    for (_, _, k, _), runs in zip(work, results, strict=True):
        out[k].extend(runs)
    return out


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, action="append",
                        help="a car's top-level file (repeatable; default "
                             "config/tireforce.yaml); the first one's tuning is fitted")
    parser.add_argument("--method", choices=METHODS, help="default: the tuning's")
    parser.add_argument("--noise", choices=list(NOISE_PRESETS), default="nominal")
    parser.add_argument("--seeds", type=seeds, default=[0], help="fit seeds: N or A-B")
    parser.add_argument("--check-seeds", type=seeds, default=[1], help="N or A-B")
    parser.add_argument("--scenario", action="append", choices=list(SCENARIOS),
                        help="a scenario of the library (repeatable; default: all)")
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args(argv)
    scenarios = args.scenario or list(SCENARIOS)
    configs = [load_config(p) for p in (args.config or [REPO / "config" / "tireforce.yaml"])]
    if args.method:
        configs = [dataclasses.replace(c, tuning=dataclasses.replace(c.tuning,
                                                                     method=args.method))
                   for c in configs]
    method = configs[0].tuning.method
    shipped = method_confidence(configs[0])
    raw = [with_confidence(c, ConfidenceTuning()) for c in configs]
    print(f"fitting {method} on {len(scenarios)} scenarios x {len(configs)} cars, seeds "
          f"{args.seeds}, noise {args.noise} ...", file=sys.stderr)
    fit_runs = library(raw, scenarios, args.seeds, args.noise, args.jobs)
    pooled_runs = [r for runs in fit_runs.values() for r in runs]
    fitted = fit_confidence([r.arrays for r in pooled_runs],
                            max(bias_floor_n(c, args.noise) for c in configs),
                            straight_mode=method == "rls",
                            coverage_2std=KALMAN_COVERAGE if method == "kalman" else None)
    target = f"{configs[0].tuning_path}" + (", section kalman:" if method == "kalman" else "")
    print(f"# paste into {target}:")
    print(confidence_yaml(fitted, "  " if method == "kalman" else ""))
    calibrated = [with_confidence(c, fitted) for c in configs]
    check_raw = library(raw, scenarios, args.check_seeds, args.noise, args.jobs)
    check_fit = library(calibrated, scenarios, args.check_seeds, args.noise, args.jobs)
    check_shipped = (library(configs, scenarios, args.check_seeds, args.noise, args.jobs)
                     if shipped.enabled and shipped != fitted else None)
    print("\n".join(table(f"Fit seeds {args.seeds}, pooled:",
                          {"raw": pooled_confidence(pooled_runs)})))
    print()
    for seed in args.check_seeds:
        rows = {"raw": pooled_confidence(check_raw[seed]),
                "fitted": pooled_confidence(check_fit[seed])}
        if check_shipped is not None:
            rows["tuning file"] = pooled_confidence(check_shipped[seed])
        print("\n".join(table(f"Check seed {seed}, pooled over cars and scenarios:", rows)))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
