"""The validation report: in one directory, ``report.md``, ``metrics.json`` and a PNG per
scenario, car, tyre, noise preset and case (:func:`plot_name`:
``<scenario>.<car>.<tyre>.<noise>.png`` for the nominal case,
``<scenario>.<car>.<tyre>.<noise>.<case>.png`` for the others), each with every method's
estimate against the truth on the first seed.

``metrics.json`` (schema version 3; every number SI, NaN written as null; the same for the
same matrix, whatever ``--jobs``)::

    {
      "schema_version": 3,
      "scenarios": {"<scenario>": "<description>"},
      "cars": {"<car>": {"config": "<top-level file>", "vehicle": "<vehicle name>",
                         "true_parameters": {"mass_kg": .., "cog_to_front_axle_m": ..,
                                             "rolling_radius_front_m": ..,
                                             "rolling_radius_rear_m": ..}}},
      "tires": ["<tyre>", ...], "noise": ["<preset>", ...], "seeds": [<seed>, ...],
      "methods": ["<method>", ...], "reference_method": "<the first method>",
      "cases": {"<case>": {"description": "...",
                           "changes": {"<car>": {"<vehicle field>": [<true>, <estimator's>]}}}},
      "runs": [{"scenario": .., "car": .., "tire": .., "noise": .., "seed": .., "method": ..,
                "case": .., "forces": {"<force column>": <metrics>},
                "confidence": {"<force column with a std>": <confidence>},
                "parameters": <parameters>}, ...],
      "worst_over_seeds": [{"scenario": .., "car": .., "tire": .., "noise": .., "method": ..,
                            "case": .., "forces": {"<force column>": <metrics>},
                            "nrmse_ratio": {"<force column>": ..}}, ...],
      "confidence_pooled": [{"car": .., "tire": .., "noise": .., "seed": .., "method": ..,
                             "case": .., "forces": {"<force column with a std>":
                                                    <confidence>}}, ...]
    }

``runs`` has one entry per replay (scenario x car x tyre x noise x seed x method x case, in
that nesting order). ``<metrics>`` = ``{"rmse_n": .., "nrmse": .., "max_error_n": ..,
"lag_s": .., "valid_share": ..}`` (:class:`~tireforce.validation.metrics.ForceMetrics`; in
``worst_over_seeds`` each the worst over the seeds,
:func:`~tireforce.validation.metrics.worst_over_seeds`: the largest RMSE, NRMSE and max
error, the lag of largest magnitude, the smallest valid share). ``nrmse_ratio``: the
method's worst NRMSE over the reference method's (the first of ``methods``; 1 for itself).
``<confidence>`` = ``{"z_mean": .., "z_var": .., "z_mean_square": .., "coverage_1std": ..,
"coverage_2std": .., "n": ..}``: the normalised errors z = (estimate - truth) / published
std over the used steps (:class:`~tireforce.validation.metrics.ConfidenceMetrics`): mean,
population variance, mean of z^2, shares with |z| <= 1 and <= 2 (fractions), the number of
steps; ``confidence_pooled`` is the same over the union of every scenario's used steps of one
car, tyre, noise, seed, method and case. ``<parameters>``
(:func:`~tireforce.validation.results.parameter_summary`): the vehicle parameters the
estimator used at the scenario's end (``mass_kg_end``, ``std_mass_kg_end``,
``cog_to_front_axle_m_end``, ``rolling_radius_front_m_end``, ``rolling_radius_rear_m_end``),
the mass 60 s after the start (``mass_kg_at_60s``, null for a shorter scenario) and the
shares of steps with the online mass, the rear rolling radius and the brake torque in use
(``mass_share``, ``radius_rear_share``, ``brake_torque_share``); ``true_parameters`` the
simulated car's (radii: axle means). Version 2 added ``confidence``, ``confidence_pooled``,
``parameters`` and ``true_parameters``; version 3 the matrix (cars, tyres, noise presets,
seeds, methods): the flat ``runs``, ``worst_over_seeds`` and ``confidence_pooled`` lists in
place of version 2's ``scenarios`` -> ``cases`` nesting and its single ``config`` and
``seed``.

Force columns are the replay CSV's (``fx_fl`` .. ``fy_fr``); ``nrmse`` and ``valid_share``
are fractions (the report shows them in %); the metrics are defined in
:mod:`tireforce.validation.metrics`. The case ``nominal`` is each car's own vehicle;
``rolling_radius_m`` changes are [fl, fr, rl, rr] lists.
"""

from __future__ import annotations

import dataclasses
import json
import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tireforce.params import DriveLayout, WheelValues
from tireforce.sim import NOISE_PRESETS, SCENARIOS
from tireforce.validation.metrics import (
    FORCE_SYMBOLS,
    ConfidenceMetrics,
    ForceMetrics,
    pool_confidence,
)
from tireforce.validation.perturb import NOMINAL
from tireforce.validation.plots import Estimate, plot_methods
from tireforce.validation.results import (
    Condition,
    RunKey,
    Trace,
    Truth,
    ValidationResult,
    true_parameters,
)
from tireforce.validation.targets import TARGET_METHOD, TARGET_NOISE, TARGETS, check

SCHEMA_VERSION = 3

SENSITIVITY_FORCES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("FyF", ("fy_front",)),
    ("FyR", ("fy_rear",)),
    ("Fx1", ("fx_fl",)),
    ("Fx2", ("fx_fr",)),
    ("Fz", ("fz_fl", "fz_fr", "fz_rl", "fz_rr")),
)
"""The sensitivity table's columns: (heading, force columns); a column of several forces
shows the mean of their NRMSEs."""

SUMMARY_FORCES: tuple[str, ...] = ("fy_front", "fy_rear", "fx_fl", "fz_fl")
"""The forces of report.md's summary table (FyF, FyR, Fx1, Fz1)."""


def condition_label(c: Condition) -> str:
    return f"{c.car} / {c.tire} / {c.noise}"


def plot_name(scenario: str, condition: Condition, case: str) -> str:
    """``<scenario>.<car>.<tyre>.<noise>.png`` for the nominal case, with ``.<case>`` before
    the suffix for the others."""
    stem = f"{scenario}.{condition.car}.{condition.tire}.{condition.noise}"
    return f"{stem}.png" if case == NOMINAL else f"{stem}.{case}.png"


def _json_number(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _json_value(value: object) -> Any:
    if isinstance(value, WheelValues):
        return [value.fl, value.fr, value.rl, value.rr]
    if isinstance(value, float):
        return _json_number(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):  # e.g. DriveLayout
        return {f.name: _json_value(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple):
        return [_json_value(x) for x in value]
    return value


def _metrics_json(metrics: dict[str, ForceMetrics]) -> dict[str, Any]:
    return {column: {k: _json_number(v) for k, v in dataclasses.asdict(m).items()
                     if k != "column"} for column, m in metrics.items()}


def _confidence_json(m: ConfidenceMetrics) -> dict[str, Any]:
    return {k: (v if isinstance(v, int) else _json_number(v))
            for k, v in dataclasses.asdict(m).items() if k != "column"}


def _axes(c: Condition) -> dict[str, Any]:
    return {"car": c.car, "tire": c.tire, "noise": c.noise}


Changes = dict[str, tuple[object, object]]
"""Vehicle field -> (true, estimator's) value."""


def case_changes(result: ValidationResult, case: str) -> dict[str, Changes]:
    """Per car, the vehicle fields ``case`` changed (true, estimator's)."""
    out: dict[str, Changes] = {}
    scenario = next(iter(result.scenarios))
    for car in result.cars:
        key = RunKey(scenario, Condition(car, result.tires[0], result.noises[0]),
                     result.seeds[0], result.reference_method, case)
        out[car] = result.runs[key].changes
    return out


def nrmse_ratio(value: ForceMetrics | None, reference: ForceMetrics | None) -> float:
    """value's NRMSE over reference's (NaN when either is missing, NaN or 0)."""
    if value is None or reference is None:
        return math.nan
    if not (math.isfinite(value.nrmse) and math.isfinite(reference.nrmse)) or (
            reference.nrmse == 0.0):
        return math.nan
    return value.nrmse / reference.nrmse


def metrics_document(result: ValidationResult) -> dict[str, Any]:
    """The content of ``metrics.json`` (the module docstring's schema)."""
    runs: list[dict[str, Any]] = []
    worst: list[dict[str, Any]] = []
    for scenario in result.scenarios:
        for condition in result.conditions:
            for seed in result.seeds:
                for method in result.methods:
                    for case in result.cases:
                        run = result.runs[RunKey(scenario, condition, seed, method, case)]
                        runs.append({
                            "scenario": scenario, **_axes(condition), "seed": seed,
                            "method": method, "case": case,
                            "forces": _metrics_json(run.metrics),
                            "confidence": {c: _confidence_json(m)
                                           for c, m in run.confidence.items()},
                            "parameters": {k: _json_number(v)
                                           for k, v in run.parameters.items()}})
            for case in result.cases:
                reference = result.worst(scenario, condition, result.reference_method, case)
                for method in result.methods:
                    w = result.worst(scenario, condition, method, case)
                    worst.append({
                        "scenario": scenario, **_axes(condition), "method": method,
                        "case": case, "forces": _metrics_json(w),
                        "nrmse_ratio": {c: _json_number(nrmse_ratio(m, reference.get(c)))
                                        for c, m in w.items()}})
    pooled: list[dict[str, Any]] = []
    for condition in result.conditions:
        for seed in result.seeds:
            for method in result.methods:
                for case in result.cases:
                    pooled.append({**_axes(condition), "seed": seed, "method": method,
                                   "case": case, "forces": {
                                       c: _confidence_json(m) for c, m in pooled_confidence(
                                           result, condition, seed, method, case).items()}})
    return {
        "schema_version": SCHEMA_VERSION,
        "scenarios": dict(result.scenarios),
        "cars": {name: {"config": str(car.config_path), "vehicle": car.vehicle.name,
                        "true_parameters": {k: _json_number(v) for k, v in
                                            true_parameters(car.vehicle).items()}}
                 for name, car in result.cars.items()},
        "tires": list(result.tires), "noise": list(result.noises), "seeds": list(result.seeds),
        "methods": list(result.methods), "reference_method": result.reference_method,
        "cases": {name: {"description": case.description,
                         "changes": {car: {k: [_json_value(a), _json_value(b)]
                                           for k, (a, b) in changes.items()}
                                     for car, changes in case_changes(result, name).items()}}
                  for name, case in result.cases.items()},
        "runs": runs,
        "worst_over_seeds": worst,
        "confidence_pooled": pooled,
    }


def pooled_confidence(result: ValidationResult, condition: Condition, seed: int, method: str,
                      case: str = NOMINAL) -> dict[str, ConfidenceMetrics]:
    """Per force column with a std, the confidence metrics of one car, tyre, noise, seed,
    method and case pooled over the scenarios (the union of their used steps)."""
    runs = [result.runs[RunKey(s, condition, seed, method, case)] for s in result.scenarios]
    columns = list(runs[0].confidence) if runs else []
    return {c: pool_confidence([r.confidence[c] for r in runs if c in r.confidence])
            for c in columns}


def confidence_table(result: ValidationResult) -> list[str]:
    """The markdown "Confidence" table: per car, tyre, noise, method and seed, the nominal
    case's normalised errors pooled over the scenarios."""
    lines = ["| car | tyre | noise | method | seed | force | var(z) | mean(z^2) | mean(z) "
             "| within 1 std [%] | within 2 std [%] | n |",
             "|---|---|---|---|--:|---|--:|--:|--:|--:|--:|--:|"]
    for condition in result.conditions:
        for method in result.methods:
            for seed in result.seeds:
                for m in pooled_confidence(result, condition, seed, method).values():
                    lines.append(
                        f"| {condition.car} | {condition.tire} | {condition.noise} | {method} "
                        f"| {seed} | {FORCE_SYMBOLS[m.column]} | {_fmt(m.z_var, 1, 2)} "
                        f"| {_fmt(m.z_mean_square, 1, 2)} | {_fmt(m.z_mean, 1, 2)} "
                        f"| {_fmt(m.coverage_1std, 100)} | {_fmt(m.coverage_2std, 100)} "
                        f"| {m.n} |")
    return lines


def parameter_table(result: ValidationResult, scenario: str, condition: Condition) -> list[str]:
    """report.md's table of the adapted vehicle parameters of one scenario and condition,
    per method and case, on the first seed."""
    true = true_parameters(result.cars[condition.car].vehicle)

    def rel(x: float, ref: float) -> str:
        return f"{x:.4g} ({100.0 * (x / ref - 1.0):+.2f} %)" if math.isfinite(x) else "-"

    lines = ["| method | case | m at 60 s [kg] | m at the end [kg] (std) | lf [m] | "
             "Re front [m] | Re rear [m] | m / Re rear / brake torque in use |",
             "|---|---|---|---|---|---|---|---|"]
    for method in result.methods:
        for case in result.cases:
            s = result.runs[RunKey(scenario, condition, result.seeds[0], method, case)].parameters
            if not s:
                continue
            lines.append(
                f"| {method} | {case} | {rel(s['mass_kg_at_60s'], true['mass_kg'])} | "
                f"{rel(s['mass_kg_end'], true['mass_kg'])} ({s['std_mass_kg_end']:.0f}) | "
                f"{rel(s['cog_to_front_axle_m_end'], true['cog_to_front_axle_m'])} | "
                f"{rel(s['rolling_radius_front_m_end'], true['rolling_radius_front_m'])} | "
                f"{rel(s['rolling_radius_rear_m_end'], true['rolling_radius_rear_m'])} | "
                f"{100 * s['mass_share']:.0f} / {100 * s['radius_rear_share']:.0f} / "
                f"{100 * s['brake_torque_share']:.0f} % |")
    return lines


def group_nrmse(metrics: dict[str, ForceMetrics], columns: Sequence[str]) -> float:
    """The mean NRMSE of ``columns`` (NaN when any is NaN or missing)."""
    values = [metrics[c].nrmse if c in metrics else math.nan for c in columns]
    return sum(values) / len(values) if values else math.nan


def _fmt(value: float, scale: float = 1.0, digits: int = 1) -> str:
    return f"{value * scale:.{digits}f}" if math.isfinite(value) else "-"


def _fmt_delta(value: float, nominal: float) -> str:
    if not (math.isfinite(value) and math.isfinite(nominal)):
        return "-"
    return f"{value * 100:.2f} ({(value - nominal) * 100:+.2f})"


def _nrmse_lag(m: ForceMetrics | None) -> str:
    if m is None or not math.isfinite(m.nrmse):
        return "-"
    lag = f" ({m.lag_s * 1000:.0f} ms)" if math.isfinite(m.lag_s) else ""
    return f"{m.nrmse * 100:.1f} %{lag}"


def methods_table(result: ValidationResult, scenario: str, condition: Condition,
                  case: str = NOMINAL) -> list[str]:
    """The markdown table of one scenario, condition and case with the methods side by side:
    per force and method the worst over the seeds of NRMSE, lag, max error and valid share,
    and each further method's NRMSE over the reference method's."""
    worst = {m: result.worst(scenario, condition, m, case) for m in result.methods}
    others = result.methods[1:]
    head = "| force |"
    rule = "|---|"
    for m in result.methods:
        head += (f" {m} NRMSE [%] | {m} lag [ms] | {m} max error [N] | {m} valid [%] |")
        rule += "--:|--:|--:|--:|"
    for m in others:
        head += f" {m} / {result.reference_method} NRMSE |"
        rule += "--:|"
    lines = [head, rule]
    reference = worst[result.reference_method]
    for column in reference:
        row = f"| {FORCE_SYMBOLS[column]} |"
        for m in result.methods:
            x = worst[m].get(column)
            if x is None:
                row += " - | - | - | - |"
                continue
            row += (f" {_fmt(x.nrmse, 100, 2)} | {_fmt(x.lag_s, 1000, 0)} "
                    f"| {_fmt(x.max_error_n)} | {_fmt(x.valid_share, 100)} |")
        for m in others:
            row += f" {_fmt(nrmse_ratio(worst[m].get(column), reference.get(column)), 1, 2)} |"
        lines.append(row)
    return lines


def seed_table(result: ValidationResult, scenario: str, condition: Condition,
               case: str = NOMINAL) -> list[str]:
    """NRMSE [%] of each seed (in :attr:`ValidationResult.seeds` order) per force and
    method."""
    per_method = {m: result.seed_metrics(scenario, condition, m, case) for m in result.methods}
    seeds = " / ".join(str(s) for s in result.seeds)
    lines = ["| force | " + " | ".join(f"{m} NRMSE [%], seeds {seeds}" for m in result.methods)
             + " |", "|---|" + "---|" * len(result.methods)]
    for column in per_method[result.reference_method][0]:
        cells = [" / ".join(_fmt(r[column].nrmse, 100, 2) if column in r else "-" for r in runs)
                 for runs in per_method.values()]
        lines.append(f"| {FORCE_SYMBOLS[column]} | " + " | ".join(cells) + " |")
    return lines


def sensitivity_rows(cases: dict[str, dict[str, ForceMetrics]]) -> list[tuple[str, list[str]]]:
    """(case, cells) of the sensitivity table from each case's metrics (the nominal case's
    among them): NRMSE [%] of each SENSITIVITY_FORCES column with, for the perturbed cases,
    the difference to the nominal case in percentage points."""
    nominal = cases[NOMINAL]
    rows: list[tuple[str, list[str]]] = []
    for name, metrics in cases.items():
        cells = []
        for _, columns in SENSITIVITY_FORCES:
            value = group_nrmse(metrics, columns)
            if name == NOMINAL:
                cells.append(_fmt(value, 100, 2))
            else:
                cells.append(_fmt_delta(value, group_nrmse(nominal, columns)))
        rows.append((name, cells))
    return rows


def summary_forces(result: ValidationResult) -> tuple[str, ...]:
    """SUMMARY_FORCES, with Fx3 after Fx1 when a car of ``result`` drives its rear axle."""
    if any(car.vehicle.drive.rear_driven for car in result.cars.values()):
        i = SUMMARY_FORCES.index("fx_fl") + 1
        return (*SUMMARY_FORCES[:i], "fx_rl", *SUMMARY_FORCES[i:])
    return SUMMARY_FORCES


def summary_table(result: ValidationResult) -> list[str]:
    """report.md's summary: per scenario and condition, NRMSE (lag) of SUMMARY_FORCES per
    method, the nominal case, worst over the seeds; and each further method's NRMSE ratio.
    With a car whose rear axle is driven, Fx3 (its eq. 4 wheel) after Fx1."""
    forces = summary_forces(result)
    symbols = [FORCE_SYMBOLS[c] for c in forces]
    others = result.methods[1:]
    head = "| scenario | car | tyre | noise |" + "".join(
        f" {s} {m} |" for m in result.methods for s in symbols) + "".join(
        f" {s} {m} / {result.reference_method} |" for m in others for s in symbols)
    width = len(symbols) * (len(result.methods) + len(others))
    lines = [head, "|---|---|---|---|" + "--:|" * width]
    for scenario in result.scenarios:
        for condition in result.conditions:
            worst = {m: result.worst(scenario, condition, m) for m in result.methods}
            row = f"| {scenario} | {condition.car} | {condition.tire} | {condition.noise} |"
            for m in result.methods:
                row += "".join(f" {_nrmse_lag(worst[m].get(c))} |" for c in forces)
            reference = worst[result.reference_method]
            for m in others:
                row += "".join(f" {_fmt(nrmse_ratio(worst[m].get(c), reference.get(c)), 1, 2)} |"
                               for c in forces)
            lines.append(row)
    return lines


def targets_table(result: ValidationResult) -> list[str]:
    """report.md's targets (:mod:`tireforce.validation.targets`): per condition, each target
    of the car's drive layout whose scenario ran, per method the worst over the seeds (the
    largest NRMSE of the target's forces, the lag of largest magnitude) and whether it is
    met; no lines when no target's scenario ran."""
    head = "| car | layout | tyre | noise | scenario | forces | limit |" + "".join(
        f" {m} |" for m in result.methods)
    lines = [head, "|---|---|---|---|---|---|---|" + "---|" * len(result.methods)]
    for condition in result.conditions:
        layout = result.cars[condition.car].vehicle.drive.layout
        for target in TARGETS.get(layout, ()):
            if target.scenario not in result.scenarios:
                continue
            limit = f"{target.nrmse_max * 100:g} %"
            if math.isfinite(target.lag_max_s):
                limit += f", \\|lag\\| {target.lag_max_s * 1000:g} ms"
            row = (f"| {condition.car} | {layout} | {condition.tire} | {condition.noise} | "
                   f"{target.scenario} | "
                   + ", ".join(FORCE_SYMBOLS[c] for c in target.forces) + f" | {limit} |")
            for method in result.methods:
                c = check(target, result.worst(target.scenario, condition, method))
                value = _fmt(c.nrmse, 100)
                if math.isfinite(target.lag_max_s):
                    value += f" ({_fmt(c.lag_s, 1000, 0)} ms)"
                row += f" {value} {'met' if c.met else '**not met**'} |"
            lines.append(row)
    whys = dict.fromkeys(t.why for targets in TARGETS.values() for t in targets if t.why)
    notes = [f"* {why}." for why in whys if any(
        why == t.why and t.scenario in result.scenarios
        for c in result.conditions
        for t in TARGETS.get(result.cars[c.car].vehicle.drive.layout, ()))]
    if len(lines) == 2:
        return []
    if notes:
        lines += ["", "Where a limit differs from the reference car's:", "", *notes]
    return lines


def _change_text(changes: dict[str, tuple[object, object]]) -> str:
    def show(value: object) -> str:
        if isinstance(value, WheelValues):
            same = value.fl == value.fr == value.rl == value.rr
            return f"{value.fl:.6g}" if same else (
                f"{value.fl:.6g}/{value.fr:.6g}/{value.rl:.6g}/{value.rr:.6g}")
        if isinstance(value, DriveLayout):
            return f"torque source {value.torque_source}, delay {value.torque_delay_s:g} s"
        return f"{value:.6g}" if isinstance(value, float) else str(value)
    return "; ".join(f"`{k}` {show(a)} -> {show(b)}" for k, (a, b) in changes.items())


def _matrix_lines(result: ValidationResult) -> list[str]:
    cars = ", ".join(f"`{name}` ({car.config_path}, vehicle {car.vehicle.name})"
                     for name, car in result.cars.items())
    noises = ", ".join(f"{n} ({NOISE_PRESETS[n].description})" for n in result.noises)
    seeds = ", ".join(str(s) for s in result.seeds)
    wall = f"{result.wall_time_s:.0f} s" if math.isfinite(result.wall_time_s) else "-"
    return ["## Matrix", "", "| axis | values |", "|---|---|",
            f"| scenarios | {len(result.scenarios)}: " + ", ".join(result.scenarios) + " |",
            f"| cars | {cars} |",
            f"| tyres | {', '.join(result.tires)} |",
            f"| noise presets | {noises} |",
            f"| seeds | {seeds} (every table: the worst over them; the plots: seed "
            f"{result.seeds[0]}) |",
            f"| methods | {', '.join(result.methods)} (the tuning's `method:`; ratios are to "
            f"{result.reference_method}) |",
            f"| cases | {', '.join(result.cases)} |",
            f"| run | {len(result.runs)} replays of {len(result.truths)} drives x "
            f"{len(result.noises) * len(result.seeds)} noise draws, {result.jobs} job(s), "
            f"wall time {wall} |", ""]


def report_markdown(result: ValidationResult) -> str:
    """The text of ``report.md``."""
    out = ["# tireforce validation", "",
           "Each scenario is simulated once per car (its configuration's, true, vehicle), tyre, "
           "noise preset and seed, and replayed through the pipeline per method with the "
           "estimator's vehicle of each case. Metrics over the steps where the output is "
           "flagged valid, truth interpolated at the step times: NRMSE = RMSE / RMS of the "
           "truth over the same steps; max |error|; lag = the shift (+-0.5 s, positive = "
           "estimate late) of highest normalised cross-correlation of the mean-removed "
           "estimate and truth (- when under 1 s of valid data, a constant truth or the best "
           "shift at the window's edge); valid share = steps flagged valid / all steps. With "
           "several seeds each figure is the worst over them (the largest NRMSE and max "
           "error, the lag of largest magnitude, the smallest valid share).", "",
           *_matrix_lines(result),
           "## Summary", "",
           "NRMSE (lag) of FyF, FyR, Fx1, Fz1 (and Fx3 with a rear-driven car), the nominal "
           "case, worst over the seeds.", "",
           *summary_table(result), ""]
    targets = targets_table(result)
    if targets:
        out += ["## Targets", "",
                "Per drive layout (`validation/targets.py`, docs/explanation/drive_layouts.md): "
                f"set for "
                f"the {TARGET_NOISE} noise preset and the {TARGET_METHOD} method; every "
                "condition and method is shown against them. Each cell: the worst over the "
                "seeds of the largest NRMSE [%] of the forces (and the lag of largest "
                "magnitude), the nominal case.", "", *targets, ""]
    if len(result.cases) > 1:
        out += ["## Cases", "", "| case | what the estimator believes | vehicle fields |",
                "|---|---|---|"]
        for name, spec in result.cases.items():
            fields = "; ".join(f"{car}: {_change_text(ch) or '(as configured)'}"
                               for car, ch in case_changes(result, name).items())
            out.append(f"| {name} | {spec.description} | {fields} |")
        out.append("")
    for scenario, description in result.scenarios.items():
        out += [f"## {scenario}", "", description, ""]
        for condition in result.conditions:
            label = condition_label(condition)
            out += [f"### {scenario}: {label}", "",
                    f"![{scenario}, {label}]({plot_name(scenario, condition, NOMINAL)})", ""]
            if len(result.cases) > 1:
                for method in result.methods:
                    out += [f"Sensitivity, {method}: NRMSE [%] of each case (in brackets: its "
                            "difference to the nominal case in percentage points; Fz: the "
                            "mean of Fz1..Fz4).", "",
                            "| case | " + " | ".join(h for h, _ in SENSITIVITY_FORCES)
                            + " | plot |", "|---|" + "--:|" * len(SENSITIVITY_FORCES) + "---|"]
                    rows = sensitivity_rows({c: result.worst(scenario, condition, method, c)
                                             for c in result.cases})
                    for name, cells in rows:
                        out.append(f"| {name} | " + " | ".join(cells)
                                   + f" | [png]({plot_name(scenario, condition, name)}) |")
                    out.append("")
            params = parameter_table(result, scenario, condition)
            if len(params) > 2:
                out += ["Adapted vehicle parameters (seed "
                        f"{result.seeds[0]}): what the estimator used (issue 8's online mass, "
                        "load position and rolling radii), against the simulated car's values "
                        "(in brackets: the error); a std of 0 = the configured value in use.",
                        "", *params, ""]
            for name, spec in result.cases.items():
                out += [f"#### {scenario}: {label}: {name}", ""]
                if name != NOMINAL:
                    out += [f"{spec.description}. "
                            f"[Plot]({plot_name(scenario, condition, name)}).", ""]
                out += [*methods_table(result, scenario, condition, name), ""]
                if len(result.seeds) > 1:
                    out += [*seed_table(result, scenario, condition, name), ""]
    out += ["## Confidence", "",
            "Whether each published standard deviation means what it says: the normalised "
            "errors z = (estimate - truth) / std over the valid steps, pooled over the "
            "scenarios; calibrated: var(z) and mean(z^2) near 1, 68 % within 1 std, 95 % "
            "within 2 (Gaussian). The nominal case; per scenario in metrics.json.", "",
            *confidence_table(result), ""]
    return "\n".join(out)


def summary_lines(result: ValidationResult) -> list[str]:
    """A short plain-text summary: per scenario, condition and method, the NRMSE [%] of the
    sensitivity columns of every case, worst over the seeds ("-": undefined, e.g. a truth
    that is 0 throughout)."""
    lines: list[str] = []
    headings = [h for h, _ in SENSITIVITY_FORCES]
    width = max(len("case"), *(len(c) for c in result.cases))
    for scenario, description in result.scenarios.items():
        lines.append(f"{scenario}: {description}")
        for condition in result.conditions:
            for method in result.methods:
                lines.append(f" {condition_label(condition)}, {method}:")
                lines.append(f"  {'case':<{width}}"
                             + "".join(f"{h + ' NRMSE':>16}" for h in headings))
                for case in result.cases:
                    worst = result.worst(scenario, condition, method, case)
                    values = [group_nrmse(worst, cols) for _, cols in SENSITIVITY_FORCES]
                    cells = [f"{v * 100:.2f} %" if math.isfinite(v) else "-" for v in values]
                    lines.append(f"  {case:<{width}}" + "".join(f"{c:>16}" for c in cells))
    wall = f"{result.wall_time_s:.1f} s" if math.isfinite(result.wall_time_s) else "-"
    lines.append(f"{len(result.runs)} replays of {len(result.truths)} drives, "
                 f"{result.jobs} job(s), wall time {wall}")
    return lines


PLOT_TITLE_CHARS = 110
"""A plot's title shows this much of the scenario's description at most."""


def plot_condition(out_dir: Path, scenario: str, condition: Condition, seed: int,
                   truth: Truth, traces: dict[tuple[str, str], Trace]) -> list[Path]:
    """The PNGs of one scenario and condition (:func:`plot_name`), one per case, each with
    every method's estimate (``traces`` by (method, case), in method order) on ``seed``,
    into ``out_dir``."""
    written = []
    cases = list(dict.fromkeys(case for _, case in traces))
    for case in cases:
        methods = {method: Estimate(t.t_s, t.estimates, t.valid)
                   for (method, c), t in traces.items() if c == case}
        written.append(plot_methods(
            out_dir / plot_name(scenario, condition, case), methods, truth.t_s, truth.forces,
            f"{scenario}: {textwrap.shorten(SCENARIOS[scenario], PLOT_TITLE_CHARS)}\n"
            f"{condition_label(condition)}, seed {seed}, case {case}"))
    return written


def write_report(result: ValidationResult) -> list[Path]:
    """Write ``report.md`` and ``metrics.json`` into ``result.out_dir`` (which must exist;
    the PNGs are the matrix's tasks', :func:`plot_condition`); returns the paths written,
    in that order."""
    report = result.out_dir / "report.md"
    report.write_text(report_markdown(result), encoding="utf-8")
    metrics = result.out_dir / "metrics.json"
    metrics.write_text(json.dumps(metrics_document(result), indent=2, allow_nan=False) + "\n",
                       encoding="utf-8")
    return [report, metrics]
