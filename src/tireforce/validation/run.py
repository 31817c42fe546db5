"""The validation run: the scenario library per car, tyre, noise preset and seed simulated
once (:mod:`tireforce.validation.matrix`), replayed through the pipeline per estimation
method with the nominal estimator configuration and each perturbed one, compared with the
truth.

The simulator always drives the true vehicle (each car's configuration); only the
estimator's vehicle changes between cases, and its tuning's ``method:`` between methods
(``dataclasses.replace(tuning, method=NAME)``: a name added to
``tireforce.params.METHODS`` is validated beside the others with no change here). The wheel
speeds' km/h are omega x the ABS's conversion radius (the profile's ``radius_m``) on both
sides, so a case's wrong rolling radius reaches the estimator as a wrong Re in eq. 4 and vx,
which the GNSS speed can reveal; a profile without ``radius_m`` converts through the case's
own radii (and the error cancels in vx).
"""

from __future__ import annotations

import dataclasses
import logging
import operator
import re
import sys
import time
from collections.abc import Callable, Collection, Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tireforce.config import ConfigError, ConfigProblem
from tireforce.estimator.outputs import FORCE_STDS, EstimatorOutputs
from tireforce.params import METHODS, TireforceConfig
from tireforce.replay import load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import DEFAULT_NOISE, DEFAULT_TIRE, NOISE_PRESETS, SCENARIOS, TIRES, SimResult
from tireforce.validation.matrix import Plan, run_matrix, tasks
from tireforce.validation.metrics import FORCE_BITS, compare, confidence
from tireforce.validation.perturb import NOMINAL_CASE, Case, case_config, changed_fields
from tireforce.validation.plots import require_matplotlib
from tireforce.validation.report import write_report
from tireforce.validation.results import (
    PARAMETER_ATTRS,
    CarInfo,
    CaseRun,
    Condition,
    RunKey,
    RunSummary,
    Trace,
    Truth,
    ValidationResult,
)

log = logging.getLogger(__name__)

FORCE_COLUMNS: tuple[str, ...] = tuple(FORCE_BITS)
"""The force columns compared (the replay CSV's names), in the CSV's order."""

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
    # Fx3, Fx4 only where the car publishes them (a driven rear axle: eq. 4)
    never = () if config.vehicle.drive.rear_driven else ("fx_rl", "fx_rr")
    stds = {c: table[:, first_std + i] for i, c in enumerate(STD_COLUMNS) if c not in never}
    first_parameter = first_std + len(STD_COLUMNS)
    parameters = {a: table[:, first_parameter + i] for i, a in enumerate(PARAMETER_ATTRS)}
    metrics = compare(t_s, estimates, valid, sim.truth_t_s, sim.truth)
    calibration = confidence(t_s, estimates, stds, valid, sim.truth_t_s, sim.truth)
    return CaseRun(case=case, changes=changed_fields(nominal.vehicle, config.vehicle),
                   t_s=t_s, estimates=estimates, valid=valid, mode=mode, metrics=metrics,
                   stds=stds, confidence=calibration, parameters=parameters)


def validate(cars: Sequence[TireforceConfig], scenarios: Sequence[str], cases: Sequence[Case],
             out_dir: Path, *, seeds: Sequence[int] = (0,),
             noises: Sequence[str] = (DEFAULT_NOISE,), tires: Sequence[str] = (DEFAULT_TIRE,),
             methods: Sequence[str] = METHODS, jobs: int = 1,
             progress: bool = False) -> ValidationResult:
    """Simulate each of ``scenarios`` once per car of ``cars`` (top-level configurations,
    each the true car and its estimator's configuration), tyre, noise preset and seed, and
    replay it per method with the nominal configuration and with each of ``cases`` (the
    nominal case is always run first and need not be in ``cases``); write the report into
    ``out_dir`` (created): :func:`tireforce.validation.report.write_report`. ``jobs``: the
    processes of :func:`tireforce.validation.matrix.run_matrix`. Returns every run's metrics,
    the plotted steps and the files written. ``progress``: a tqdm bar on a terminal.

    Raises ConfigError for a case whose vehicle breaks a rule, two cars of one name or a
    ``--case-config`` case with several cars (before anything runs), ValidationError for an
    unknown scenario, noise preset, tyre or method, no car or seed, or a replay without
    steps, PlotsUnavailableError without matplotlib."""
    _check_names("scenario", scenarios, SCENARIOS)
    _check_names("noise preset", noises, NOISE_PRESETS)
    _check_names("tyre", tires, TIRES)
    _check_names("method", methods, METHODS)
    if not cars or not seeds or not scenarios or not noises or not tires or not methods:
        raise ValidationError("nothing to validate: every axis (cars, scenarios, seeds, noise "
                              "presets, tyres, methods) needs a value")
    require_matplotlib()
    all_cases = [NOMINAL_CASE, *(c for c in cases if c.name != NOMINAL_CASE.name)]
    names = [c.name for c in all_cases]
    if len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise ConfigError([ConfigProblem("validate", "case", twice, "given twice")])
    by_name = _cars_by_name(cars)
    if len(by_name) > 1:
        own = [c.name for c in all_cases if c.estimator_config is not None]
        if own:
            raise ConfigError([ConfigProblem(
                "validate", "--case-config", own[0],
                "needs one car (one --config): its estimator's vehicle is another file's, "
                "not a change of each car's")])
    method_list = list(dict.fromkeys(methods))
    configs: dict[tuple[str, str, str], TireforceConfig] = {}
    for car, config in by_name.items():
        for case in all_cases:  # every vehicle checked up front
            case_cfg = case_config(config, case)
            _check_decodes(config, case_cfg, case)
            for method in method_list:
                configs[car, method, case.name] = dataclasses.replace(
                    case_cfg, tuning=dataclasses.replace(case_cfg.tuning, method=method))
    plan = Plan(scenarios=tuple(dict.fromkeys(scenarios)), cars=by_name,
                estimates_dbs={car: load_estimates_db(c) for car, c in by_name.items()},
                tires=tuple(dict.fromkeys(tires)), noises=tuple(dict.fromkeys(noises)),
                seeds=tuple(dict.fromkeys(seeds)), methods=tuple(method_list),
                cases={c.name: c for c in all_cases}, configs=configs, out_dir=Path(out_dir))
    plan.out_dir.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    bar = _progress(len(tasks(plan)) + 1) if progress else None
    try:
        done = run_matrix(plan, jobs, on_done=(lambda t: bar(f"{t.scenario} {t.car} {t.tire}"))
                          if bar is not None else None)
        if bar is not None:
            bar("report")
        runs: dict[RunKey, RunSummary] = {}
        traces: dict[RunKey, Trace] = {}
        truths: dict[tuple[str, str, str], Truth] = {}
        plots: dict[tuple[str, Condition], list[Path]] = {}
        for r in done:
            runs.update(r.runs)
            traces.update(r.traces)
            truths[r.task.scenario, r.task.car, r.task.tire] = r.truth
            plots.update({(r.task.scenario, c): paths for c, paths in r.plots.items()})
        result = ValidationResult(
            out_dir=plan.out_dir, scenarios={s: SCENARIOS[s] for s in plan.scenarios},
            cars={car: CarInfo(car, c.path, c.vehicle) for car, c in by_name.items()},
            tires=plan.tires, noises=plan.noises, seeds=plan.seeds, methods=plan.methods,
            cases=plan.cases, runs=runs, traces=traces, truths=truths,
            wall_time_s=time.monotonic() - started, jobs=max(1, jobs))
        pngs = [p for s in plan.scenarios for c in result.conditions for p in plots[s, c]]
        return dataclasses.replace(result, files=(*pngs, *write_report(result)))
    finally:
        if bar is not None:
            bar(None)


def car_name(config: TireforceConfig) -> str:
    """A car's name in the report: its top-level file's name without the suffix, safe in
    file names (``config/compact_soft.yaml`` -> ``compact_soft``)."""
    return re.sub(r"[^A-Za-z0-9_+,\-]", "_", config.path.stem)


def _cars_by_name(cars: Sequence[TireforceConfig]) -> dict[str, TireforceConfig]:
    out: dict[str, TireforceConfig] = {}
    for config in cars:
        name = car_name(config)
        if name in out:
            if out[name].path.resolve() == config.path.resolve():
                continue  # the same file twice
            raise ConfigError([ConfigProblem(
                "validate", "--config", str(config.path),
                f"two cars named {name!r} ({out[name].path}): the report names a car by its "
                "file's name")])
        out[name] = config
    return out


def _check_names(what: str, given: Sequence[str], known: Collection[str]) -> None:
    unknown = [g for g in given if g not in known]
    if unknown:
        raise ValidationError(f"unknown {what} {unknown[0]!r} (one of " + ", ".join(known) + ")")


def _check_decodes(config: TireforceConfig, case_cfg: TireforceConfig, case: Case) -> None:
    """The case's profile must decode the frames the simulated car sends."""
    sent = {m.name: m.frame_id for m in load_replay_profile(config).database.messages}
    profile = load_replay_profile(case_cfg)  # the profile's rules with each case's radii
    used = {m.layout.message for m in profile.inputs.values()}
    foreign = sorted(n for n in used
                     if sent.get(n) != profile.database.get_message_by_name(n).frame_id)
    if foreign:  # the estimator would see none of its frames
        raise ConfigError([ConfigProblem(
            str(case_cfg.profile_path), "inputs", ", ".join(foreign),
            f"case {case.name}: the simulated car ({config.profile_path}) sends no such "
            "message: the case's profile must decode the reference car's frames")])


def _progress(total: int) -> Callable[[str | None], None] | None:
    """A tqdm bar of the matrix's tasks (scenario, car, tyre) and the report on a terminal, none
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
