"""The validation report: in one directory, ``report.md``, ``metrics.json`` and a PNG per
scenario and case (:func:`plot_name`: ``<scenario>.png`` for the nominal case,
``<scenario>.<case>.png`` for the others).

``metrics.json`` (schema version 2; every number SI, NaN written as null)::

    {
      "schema_version": 2,
      "config": "<the top-level configuration file>",
      "seed": <the simulator's seed>,
      "cases": {"<case>": {"description": "...",
                           "changes": {"<vehicle field>": [<true value>, <estimator's>]}}},
      "scenarios": {
        "<scenario>": {
          "description": "...",
          "cases": {
            "<case>": {
              "<force column>": {"rmse_n": .., "nrmse": .., "max_error_n": ..,
                                 "lag_s": .., "valid_share": ..}
            },
            "confidence": {"<case>": {"<force column with a std>": <confidence>}},
            "parameters": {"<case>": <parameters>}
          }
        }
      },
      "confidence_pooled": {"<case>": {"<force column with a std>": <confidence>}},
      "true_parameters": {"mass_kg": .., "cog_to_front_axle_m": ..,
                          "rolling_radius_front_m": .., "rolling_radius_rear_m": ..}
    }

with ``<confidence>`` = ``{"z_mean": .., "z_var": .., "z_mean_square": ..,
"coverage_1std": .., "coverage_2std": .., "n": ..}``: the normalised errors z = (estimate -
truth) / published std over the used steps (:class:`~tireforce.validation.metrics.
ConfidenceMetrics`): mean, population variance, mean of z^2, shares with |z| <= 1 and <= 2
(fractions), the number of steps; ``confidence_pooled`` is the same over the union of every
scenario's used steps. ``<parameters>`` (:func:`parameter_summary`): the vehicle parameters
the estimator used at the scenario's end (``mass_kg_end``, ``std_mass_kg_end``,
``cog_to_front_axle_m_end``, ``rolling_radius_front_m_end``, ``rolling_radius_rear_m_end``),
the mass 60 s after the start (``mass_kg_at_60s``, null for a shorter scenario) and the shares
of steps with the online mass, the rear rolling radius and the brake torque in use
(``mass_share``, ``radius_rear_share``, ``brake_torque_share``); ``true_parameters`` the
simulated car's (radii: axle means). Version 2 added ``confidence``, ``confidence_pooled``,
``parameters`` and ``true_parameters``.

Force columns are the replay CSV's (``fx_fl`` .. ``fy_fr``); ``nrmse`` and ``valid_share``
are fractions (the report shows them in %); the metrics are defined in
:mod:`tireforce.validation.metrics`. The case ``nominal`` is the configuration's own vehicle;
``rolling_radius_m`` changes are [fl, fr, rl, rr] lists.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tireforce.estimator.outputs import ADAPT_BRAKE_TORQUE, ADAPT_MASS, ADAPT_RADIUS_REAR
from tireforce.params import DriveLayout, VehicleParams, WheelValues
from tireforce.validation.metrics import (
    FORCE_SYMBOLS,
    ConfidenceMetrics,
    ForceMetrics,
    pool_confidence,
)
from tireforce.validation.perturb import NOMINAL
from tireforce.validation.plots import plot_forces
from tireforce.validation.results import CaseRun, ScenarioRun, ValidationResult

SCHEMA_VERSION = 2

SENSITIVITY_FORCES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("FyF", ("fy_front",)),
    ("FyR", ("fy_rear",)),
    ("Fx1", ("fx_fl",)),
    ("Fx2", ("fx_fr",)),
    ("Fz", ("fz_fl", "fz_fr", "fz_rl", "fz_rr")),
)
"""The sensitivity table's columns: (heading, force columns); a column of several forces
shows the mean of their NRMSEs."""


def plot_name(scenario: str, case: str) -> str:
    """``<scenario>.png`` for the nominal case, ``<scenario>.<case>.png`` for the others."""
    return f"{scenario}.png" if case == NOMINAL else f"{scenario}.{case}.png"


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


def metrics_document(result: ValidationResult) -> dict[str, Any]:
    """The content of ``metrics.json`` (the module docstring's schema)."""
    cases: dict[str, Any] = {}
    for scenario in result.scenarios.values():
        for name, run in scenario.cases.items():
            cases.setdefault(name, {
                "description": run.case.description,
                "changes": {k: [_json_value(a), _json_value(b)]
                            for k, (a, b) in run.changes.items()}})
    return {
        "schema_version": SCHEMA_VERSION,
        "config": str(result.config_path),
        "seed": result.seed,
        "cases": cases,
        "scenarios": {
            name: {
                "description": scenario.description,
                "cases": {
                    case: {column: {k: _json_number(v)
                                    for k, v in dataclasses.asdict(m).items() if k != "column"}
                           for column, m in run.metrics.items()}
                    for case, run in scenario.cases.items()},
                "confidence": {case: {column: _confidence_json(m)
                                      for column, m in run.confidence.items()}
                               for case, run in scenario.cases.items()},
                "parameters": {case: {k: _json_number(v)
                                      for k, v in parameter_summary(run).items()}
                               for case, run in scenario.cases.items()},
            }
            for name, scenario in result.scenarios.items()
        },
        "confidence_pooled": {case: {column: _confidence_json(m) for column, m in
                                     pooled_confidence(result, case).items()}
                              for case in result.case_names},
        "true_parameters": ({k: _json_number(v) for k, v in true_parameters(
            result.true_vehicle).items()} if result.true_vehicle is not None else None),
    }


PARAMETER_AT_S = 60.0
"""The mass is also reported this long after the scenario's start (issue 8's target)."""


def true_parameters(v: VehicleParams) -> dict[str, float]:
    """The simulated car's values of the adapted parameters (axle means of the radii)."""
    re = v.rolling_radius_m
    return {"mass_kg": v.mass_kg, "cog_to_front_axle_m": v.cog_to_front_axle_m,
            "rolling_radius_front_m": 0.5 * (re.fl + re.fr),
            "rolling_radius_rear_m": 0.5 * (re.rl + re.rr)}


def parameter_summary(run: CaseRun) -> dict[str, float]:
    """The parameters the estimator used: at the end (with the mass's std), the mass at
    PARAMETER_AT_S (NaN for a shorter scenario), and the share of steps each adaptation
    was in use (``adapt`` bits)."""
    p = run.parameters
    if not p or not run.t_s.size:
        return {}
    adapt = p["adapt"].astype(np.int64)
    t = run.t_s - run.t_s[0]
    at = int(np.searchsorted(t, PARAMETER_AT_S))
    return {
        "mass_kg_end": float(p["mass_kg"][-1]), "std_mass_kg_end": float(p["std_mass_kg"][-1]),
        f"mass_kg_at_{PARAMETER_AT_S:g}s": float(p["mass_kg"][at]) if at < t.size else math.nan,
        "cog_to_front_axle_m_end": float(p["cog_to_front_axle_m"][-1]),
        "rolling_radius_front_m_end": float(p["rolling_radius_front_m"][-1]),
        "rolling_radius_rear_m_end": float(p["rolling_radius_rear_m"][-1]),
        "mass_share": float(np.mean(adapt & ADAPT_MASS != 0)),
        "radius_rear_share": float(np.mean(adapt & ADAPT_RADIUS_REAR != 0)),
        "brake_torque_share": float(np.mean(adapt & ADAPT_BRAKE_TORQUE != 0)),
    }


def parameter_table(result: ValidationResult, scenario: ScenarioRun) -> list[str]:
    """report.md's table of the adapted vehicle parameters of one scenario, every case."""
    if result.true_vehicle is None:
        return []
    true = true_parameters(result.true_vehicle)

    def rel(x: float, ref: float) -> str:
        return f"{x:.4g} ({100.0 * (x / ref - 1.0):+.2f} %)" if math.isfinite(x) else "-"

    lines = ["| case | m at 60 s [kg] | m at the end [kg] (std) | lf [m] | Re front [m] | "
             "Re rear [m] | m / Re rear / brake torque in use |", "|---|---|---|---|---|---|---|"]
    for case, run in scenario.cases.items():
        s = parameter_summary(run)
        if not s:
            continue
        lines.append(
            f"| {case} | {rel(s['mass_kg_at_60s'], true['mass_kg'])} | "
            f"{rel(s['mass_kg_end'], true['mass_kg'])} ({s['std_mass_kg_end']:.0f}) | "
            f"{rel(s['cog_to_front_axle_m_end'], true['cog_to_front_axle_m'])} | "
            f"{rel(s['rolling_radius_front_m_end'], true['rolling_radius_front_m'])} | "
            f"{rel(s['rolling_radius_rear_m_end'], true['rolling_radius_rear_m'])} | "
            f"{100 * s['mass_share']:.0f} / {100 * s['radius_rear_share']:.0f} / "
            f"{100 * s['brake_torque_share']:.0f} % |")
    return lines


def _confidence_json(m: ConfidenceMetrics) -> dict[str, Any]:
    return {k: (v if isinstance(v, int) else _json_number(v))
            for k, v in dataclasses.asdict(m).items() if k != "column"}


def pooled_confidence(result: ValidationResult, case: str) -> dict[str, ConfidenceMetrics]:
    """Per force column with a std, the confidence metrics of ``case`` pooled over the
    scenarios (the union of their used steps)."""
    runs = [s.cases[case] for s in result.scenarios.values() if case in s.cases]
    columns = list(runs[0].confidence) if runs else []
    return {c: pool_confidence([r.confidence[c] for r in runs if c in r.confidence])
            for c in columns}


def confidence_table(result: ValidationResult, case: str) -> list[str]:
    """The markdown "Confidence" table of one case: per scenario and force, and pooled."""
    lines = ["| scenario | force | var(z) | mean(z^2) | mean(z) | within 1 std [%] "
             "| within 2 std [%] | n |", "|---|---|--:|--:|--:|--:|--:|--:|"]

    def row(label: str, m: ConfidenceMetrics) -> str:
        return (f"| {label} | {FORCE_SYMBOLS[m.column]} | {_fmt(m.z_var, 1, 2)} "
                f"| {_fmt(m.z_mean_square, 1, 2)} | {_fmt(m.z_mean, 1, 2)} "
                f"| {_fmt(m.coverage_1std, 100)} | {_fmt(m.coverage_2std, 100)} | {m.n} |")

    for name, scenario in result.scenarios.items():
        run = scenario.cases.get(case)
        if run is not None:
            lines += [row(name, m) for m in run.confidence.values()]
    lines += [row("**all (pooled)**", m) for m in pooled_confidence(result, case).values()]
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


def force_table(run: CaseRun) -> list[str]:
    """The markdown table of one case's metrics, a row per force."""
    lines = ["| force | RMSE [N] | NRMSE [%] | max error [N] | lag [ms] | valid share [%] |",
             "|---|--:|--:|--:|--:|--:|"]
    for column, m in run.metrics.items():
        lines.append(f"| {FORCE_SYMBOLS[column]} | {_fmt(m.rmse_n)} | {_fmt(m.nrmse, 100, 2)} "
                     f"| {_fmt(m.max_error_n)} | {_fmt(m.lag_s, 1000, 0)} "
                     f"| {_fmt(m.valid_share, 100)} |")
    return lines


def sensitivity_rows(cases: dict[str, CaseRun]) -> list[tuple[str, list[str]]]:
    """(case, cells) of the sensitivity table: NRMSE [%] of each SENSITIVITY_FORCES column
    with, for the perturbed cases, the difference to the nominal case in percentage
    points."""
    nominal = cases[NOMINAL].metrics
    rows: list[tuple[str, list[str]]] = []
    for name, run in cases.items():
        cells = []
        for _, columns in SENSITIVITY_FORCES:
            value = group_nrmse(run.metrics, columns)
            if name == NOMINAL:
                cells.append(_fmt(value, 100, 2))
            else:
                cells.append(_fmt_delta(value, group_nrmse(nominal, columns)))
        rows.append((name, cells))
    return rows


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


def report_markdown(result: ValidationResult) -> str:
    """The text of ``report.md``."""
    out = ["# tireforce validation", "",
           f"Configuration `{result.config_path}`, simulator seed {result.seed}. Each scenario "
           "is simulated once with the configuration's (true) vehicle and replayed through the "
           "pipeline with the estimator's vehicle of each case. Metrics over the steps where "
           "the output is flagged valid, truth interpolated at the step times: RMSE; NRMSE = "
           "RMSE / RMS of the truth over the same steps; max |error|; lag = the shift "
           "(+-0.5 s, positive = estimate late) of highest normalised cross-correlation of "
           "the mean-removed estimate and truth (- when under 1 s of valid data or a constant "
           "truth); valid share = steps flagged valid / all steps.", ""]
    first = next(iter(result.scenarios.values()), None)
    if first is not None:
        out += ["## Cases", "", "| case | what the estimator believes | vehicle fields |",
                "|---|---|---|"]
        for name, run in first.cases.items():
            out.append(f"| {name} | {run.case.description} | "
                       f"{_change_text(run.changes) or '(as configured)'} |")
        out.append("")
    for name, scenario in result.scenarios.items():
        out += [f"## {name}", "", scenario.description, ""]
        out += [f"![{name}, nominal]({plot_name(name, NOMINAL)})", ""]
        if len(scenario.cases) > 1:
            out += ["### Sensitivity", "",
                    "NRMSE [%] of each case (in brackets: its difference to the nominal "
                    "case in percentage points; Fz: the mean of Fz1..Fz4).", "",
                    "| case | " + " | ".join(h for h, _ in SENSITIVITY_FORCES) + " | plot |",
                    "|---|" + "--:|" * len(SENSITIVITY_FORCES) + "---|"]
            for case, cells in sensitivity_rows(scenario.cases):
                out.append(f"| {case} | " + " | ".join(cells)
                           + f" | [png]({plot_name(name, case)}) |")
            out.append("")
        params = parameter_table(result, scenario)
        if params:
            out += ["### Adapted vehicle parameters", "",
                    "What the estimator used (issue 8's online mass, load position and rolling "
                    "radii), against the simulated car's values (in brackets: the error); a "
                    "std of 0 = the configured value in use.", "", *params, ""]
        for case, run in scenario.cases.items():
            out += [f"### {name}: {case}", ""]
            if case != NOMINAL:
                out += [f"{run.case.description}. [Plot]({plot_name(name, case)}).", ""]
            out += [*force_table(run), ""]
    if result.scenarios:
        out += ["## Confidence", "",
                "Whether each published standard deviation means what it says: the "
                "normalised errors z = (estimate - truth) / std over the valid steps; "
                "calibrated: var(z) and mean(z^2) near 1, 68 % within 1 std, 95 % within 2 "
                "(Gaussian). The nominal case; the last rows pool every scenario's steps.", "",
                *confidence_table(result, NOMINAL), ""]
    return "\n".join(out)


def summary_lines(result: ValidationResult) -> list[str]:
    """A short plain-text summary: per scenario, the NRMSE [%] of the sensitivity columns
    of every case ("-": undefined, e.g. a truth that is 0 throughout)."""
    lines: list[str] = []
    headings = [h for h, _ in SENSITIVITY_FORCES]
    for name, scenario in result.scenarios.items():
        lines.append(f"{name}: {scenario.description}")
        width = max(len("case"), *(len(c) for c in scenario.cases))
        lines.append(f"  {'case':<{width}}" + "".join(f"{h + ' NRMSE':>16}" for h in headings))
        for case, run in scenario.cases.items():
            values = [group_nrmse(run.metrics, cols) for _, cols in SENSITIVITY_FORCES]
            cells = [f"{v * 100:.2f} %" if math.isfinite(v) else "-" for v in values]
            lines.append(f"  {case:<{width}}" + "".join(f"{c:>16}" for c in cells))
    return lines


def write_plots(result: ValidationResult) -> list[Path]:
    """A PNG of estimates and truth per (scenario, case) into ``result.out_dir``."""
    written = []
    for name, scenario in result.scenarios.items():
        for case, run in scenario.cases.items():
            written.append(plot_forces(
                result.out_dir / plot_name(name, case), run.t_s, run.estimates, run.valid,
                scenario.truth_t_s, scenario.truth,
                f"{name}: {scenario.description} - case {case}"))
    return written


def write_report(result: ValidationResult) -> list[Path]:
    """Write the PNGs, ``report.md`` and ``metrics.json`` into ``result.out_dir`` (which
    must exist); returns the paths written, in that order."""
    written = write_plots(result)
    report = result.out_dir / "report.md"
    report.write_text(report_markdown(result), encoding="utf-8")
    metrics = result.out_dir / "metrics.json"
    metrics.write_text(json.dumps(metrics_document(result), indent=2, allow_nan=False) + "\n",
                       encoding="utf-8")
    return [*written, report, metrics]
