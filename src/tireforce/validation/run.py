"""The validation run: every scenario simulated once, replayed through the pipeline with the
nominal estimator configuration and each perturbed one, compared with the truth.

The simulator always drives the true vehicle (the configuration's); only the estimator's
vehicle changes between cases. The wheel speeds' km/h are omega x the ABS's conversion
radius (the profile's ``radius_m``) on both sides, so a case's wrong rolling radius reaches
the estimator as a wrong Re in eq. 4 and vx, which the GNSS speed can reveal; a profile
without ``radius_m`` converts through the case's own radii (and the error cancels in vx).
"""

from __future__ import annotations

import dataclasses
import logging
import operator
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tireforce.config import ConfigError, ConfigProblem
from tireforce.estimator.outputs import FORCE_STDS, EstimatorOutputs
from tireforce.params import TireforceConfig
from tireforce.replay import load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import SCENARIOS, SimResult, simulate
from tireforce.validation.metrics import FORCE_BITS, compare, confidence
from tireforce.validation.perturb import NOMINAL_CASE, Case, case_config, changed_fields
from tireforce.validation.plots import require_matplotlib
from tireforce.validation.report import write_report
from tireforce.validation.results import (
    PARAMETER_ATTRS,
    CaseRun,
    ScenarioRun,
    ValidationResult,
)

log = logging.getLogger(__name__)

FORCE_COLUMNS: tuple[str, ...] = tuple(FORCE_BITS)
"""The force columns compared (the replay CSV's names), in the README's order."""

STD_COLUMNS: tuple[str, ...] = tuple(c for c in FORCE_COLUMNS if c in FORCE_STDS)
"""The force columns with a published standard deviation (recorded per step)."""

_STEP_ATTRS = ("t_s", "valid", "mode", *(f"{c}_n" for c in FORCE_COLUMNS),
               *(FORCE_STDS[c] for c in STD_COLUMNS), *PARAMETER_ATTRS)
_STEP_VALUES = operator.attrgetter(*_STEP_ATTRS)


class ValidationError(RuntimeError):
    """A scenario could not be validated (unknown scenario, a replay without steps)."""


def run_case(config: TireforceConfig, sim: SimResult, case: Case, estimates_db: object,
             nominal: TireforceConfig) -> CaseRun:
    """Replay ``sim``'s frames through the pipeline with ``config`` (the case's), compare."""
    rows: list[tuple[float, ...]] = []
    append = rows.append

    def on_step(out: EstimatorOutputs) -> None:
        append(_STEP_VALUES(out))

    result = replay_log(config, load_replay_profile(config), estimates_db,
                        Path(f"{sim.scenario}.log"), csv_out=None, frames=iter(sim.frames),
                        on_step=on_step)
    if result.error:
        raise ValidationError(f"scenario {sim.scenario}, case {case.name}: {result.error}")
    if not rows:
        raise ValidationError(f"scenario {sim.scenario}, case {case.name}: the replay ran "
                              f"no step ({result.frames} frames)")
    table = np.array(rows, dtype=np.float64)
    t_s = table[:, 0]
    valid = table[:, 1].astype(np.int64)
    mode = table[:, 2].astype(np.int64)
    estimates = {c: table[:, 3 + i] for i, c in enumerate(FORCE_COLUMNS)}
    first_std = 3 + len(FORCE_COLUMNS)
    stds = {c: table[:, first_std + i] for i, c in enumerate(STD_COLUMNS)}
    first_parameter = first_std + len(STD_COLUMNS)
    parameters = {a: table[:, first_parameter + i] for i, a in enumerate(PARAMETER_ATTRS)}
    metrics = compare(t_s, estimates, valid, sim.truth_t_s, sim.truth)
    calibration = confidence(t_s, estimates, stds, valid, sim.truth_t_s, sim.truth)
    return CaseRun(case=case, changes=changed_fields(nominal.vehicle, config.vehicle),
                   t_s=t_s, estimates=estimates, valid=valid, mode=mode, metrics=metrics,
                   stds=stds, confidence=calibration, parameters=parameters)


def validate(config: TireforceConfig, scenarios: Sequence[str], cases: Sequence[Case],
             out_dir: Path, seed: int = 0, progress: bool = False) -> ValidationResult:
    """Simulate each of ``scenarios`` (with ``seed``) once and replay it with the nominal
    configuration and with each of ``cases`` (the nominal case is always run first and
    need not be in ``cases``); write the report into ``out_dir`` (created):
    :func:`tireforce.validation.report.write_report`. Returns every run with its metrics
    and the files written. ``progress``: a tqdm bar on a terminal.

    Raises ConfigError for a case whose vehicle breaks a rule (before anything runs),
    ValidationError for an unknown scenario or a replay without steps, PlotsUnavailableError
    without matplotlib."""
    unknown = [s for s in scenarios if s not in SCENARIOS]
    if unknown:
        raise ValidationError(f"unknown scenario {unknown[0]!r} (one of "
                              + ", ".join(SCENARIOS) + ")")
    require_matplotlib()
    all_cases = [NOMINAL_CASE, *(c for c in cases if c.name != NOMINAL_CASE.name)]
    names = [c.name for c in all_cases]
    if len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise ConfigError([ConfigProblem("validate", "case", twice, "given twice")])
    configs = [case_config(config, c) for c in all_cases]  # every vehicle checked up front
    estimates_db = load_estimates_db(config)
    sent = {m.name: m.frame_id for m in load_replay_profile(config).database.messages}
    for case, case_cfg in zip(all_cases, configs, strict=True):
        profile = load_replay_profile(case_cfg)  # the profile's rules with each case's radii
        used = {m.layout.message for m in profile.inputs.values()}
        foreign = sorted(n for n in used
                         if sent.get(n) != profile.database.get_message_by_name(n).frame_id)
        if foreign:  # the estimator would see none of its frames
            raise ConfigError([ConfigProblem(
                str(case_cfg.profile_path), "inputs", ", ".join(foreign),
                f"case {case.name}: the simulated car ({config.profile_path}) sends no such "
                "message: the case's profile must decode the reference car's frames")])
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs_by_scenario: dict[str, ScenarioRun] = {}
    bar = _progress(len(scenarios) * len(all_cases) + 1) if progress else None
    try:
        for scenario in scenarios:
            log.info("simulating %s (seed %d)", scenario, seed)
            sim = simulate(scenario, config, seed)
            runs: dict[str, CaseRun] = {}
            for case, case_cfg in zip(all_cases, configs, strict=True):
                if bar is not None:
                    bar(f"{scenario} {case.name}")
                runs[case.name] = run_case(case_cfg, sim, case, estimates_db, config)
            runs_by_scenario[scenario] = ScenarioRun(scenario, sim.description,
                                                     sim.truth_t_s, sim.truth, runs)
        if bar is not None:
            bar("report")
        result = ValidationResult(config_path=config.path, seed=seed, out_dir=out_dir,
                                  true_vehicle=config.vehicle,
                                  scenarios=runs_by_scenario, case_names=tuple(names))
        return dataclasses.replace(result, files=tuple(write_report(result)))
    finally:
        if bar is not None:
            bar(None)


def _progress(total: int) -> Callable[[str | None], None] | None:
    """A tqdm bar of the (scenario, case) runs and the report on a terminal, none
    otherwise; call it with the step about to start, and with None at the end."""
    if not sys.stderr.isatty():
        return None
    bar = tqdm(total=total, desc="validate", unit=" runs", file=sys.stderr, leave=False)
    state = {"started": 0}

    def update(what: str | None) -> None:
        if state["started"]:
            bar.update(1)
        if what is None:
            bar.close()
            return
        state["started"] += 1
        bar.set_postfix_str(what)

    return update
