"""The validation matrix's work: every scenario x car x tyre simulated once (the dynamics and
the truth: :func:`tireforce.sim.drive`), its frames made once per noise preset x seed
(:func:`tireforce.sim.drive_frames`), each replayed with every method x case.

A *task* is one (scenario, car, tyre): its drive is the cache of the noise presets and seeds
(the dynamics are what costs: 4-19x real time), so every (car, tyre, noise, seed, scenario)
is simulated once in a run; the task also draws its plots (a second or two each).
:func:`run_matrix` runs the tasks in this process (``jobs`` 1) or in ``jobs`` worker
processes (``multiprocessing``, forked: the workers read the plan from the parent's memory,
nothing of it is pickled; each returns the metrics of its replays and the first seed's
steps), the longest scenarios first so that the workers finish together. The results do not
depend on ``jobs`` (the seeds make every draw).
"""

from __future__ import annotations

import logging
import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tireforce.params import TireforceConfig
from tireforce.sim import LIBRARY, SimResult, drive, drive_frames
from tireforce.validation.perturb import Case
from tireforce.validation.report import plot_condition
from tireforce.validation.results import (
    Condition,
    RunKey,
    RunSummary,
    Trace,
    Truth,
    parameter_summary,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Plan:
    """Everything the tasks need, checked and loaded before any of them runs."""

    scenarios: tuple[str, ...]
    cars: dict[str, TireforceConfig]
    """Car name -> the simulated car's configuration (the true one)."""
    estimates_dbs: dict[str, object]
    """Car name -> its configuration's estimates DBC."""
    tires: tuple[str, ...]
    noises: tuple[str, ...]
    seeds: tuple[int, ...]
    methods: tuple[str, ...]
    cases: dict[str, Case]
    configs: dict[tuple[str, str, str], TireforceConfig]
    """(car, method, case) -> the estimator's configuration of that replay."""
    out_dir: Path
    """Where the tasks write their plots (exists)."""


@dataclass(frozen=True)
class Task:
    scenario: str
    car: str
    tire: str


@dataclass(frozen=True)
class TaskResult:
    task: Task
    truth: Truth
    runs: dict[RunKey, RunSummary]
    traces: dict[RunKey, Trace]
    plots: dict[Condition, list[Path]]
    """The PNGs written (:func:`tireforce.validation.report.plot_condition`) per condition."""


def tasks(plan: Plan) -> list[Task]:
    """Every (scenario, car, tyre), the longest scenarios first (stable otherwise)."""
    every = [Task(s, car, tire) for s in plan.scenarios for car in plan.cars
             for tire in plan.tires]
    return sorted(every, key=lambda t: -LIBRARY[t.scenario].duration_s)


def run_task(plan: Plan, task: Task) -> TaskResult:
    """Simulate ``task``'s drive once; per noise preset and seed its frames; replay them with
    every method and case (``tireforce.validation.run.run_case``); plot the first seed's
    replays per noise preset and case."""
    from tireforce.validation.run import run_case  # noqa: PLC0415 -- run imports this module

    car = plan.cars[task.car]
    log.info("simulating %s for %s on %s", task.scenario, task.car, task.tire)
    d = drive(task.scenario, car, task.tire)
    runs: dict[RunKey, RunSummary] = {}
    traces: dict[RunKey, Trace] = {}
    for noise in plan.noises:
        condition = Condition(task.car, task.tire, noise)
        for seed in plan.seeds:
            sim = SimResult(d.scenario, d.description, drive_frames(d, car, seed, noise),
                            d.truth_t_s, d.truth, d.record)
            for method in plan.methods:
                for name, case in plan.cases.items():
                    run = run_case(plan.configs[task.car, method, name], sim, case,
                                   plan.estimates_dbs[task.car], car)
                    key = RunKey(task.scenario, condition, seed, method, name)
                    runs[key] = RunSummary(run.metrics, run.confidence, parameter_summary(run),
                                           run.changes)
                    if seed == plan.seeds[0]:
                        traces[key] = Trace(run.t_s, run.estimates, run.valid)
    truth = Truth(d.truth_t_s, d.truth)
    plots: dict[Condition, list[Path]] = {}
    for noise in plan.noises:
        condition = Condition(task.car, task.tire, noise)
        plotted = {(k.method, k.case): t for k, t in traces.items() if k.condition == condition}
        plots[condition] = plot_condition(plan.out_dir, task.scenario, condition,
                                          plan.seeds[0], truth, plotted)
    return TaskResult(task, truth, runs, traces, plots)


_RUNNING: list[Plan] = []
"""The plan of the running matrix, for the forked workers (held only while it runs)."""


def _run_planned(index: int) -> TaskResult:
    if not _RUNNING:
        raise RuntimeError("no matrix is running")
    plan = _RUNNING[0]
    return run_task(plan, tasks(plan)[index])


def run_matrix(plan: Plan, jobs: int = 1,
               on_done: Callable[[Task], None] | None = None) -> list[TaskResult]:
    """Every task of ``plan`` (:func:`tasks`), in ``jobs`` processes (1: this one);
    ``on_done`` is called with each task as it finishes (in the order they finish).
    Results in :func:`tasks` order."""
    todo = tasks(plan)
    results: dict[Task, TaskResult] = {}
    if jobs <= 1 or len(todo) <= 1:
        for task in todo:
            results[task] = run_task(plan, task)
            if on_done is not None:
                on_done(task)
        return [results[t] for t in todo]
    _RUNNING[:] = [plan]
    try:
        context = multiprocessing.get_context("fork")
        with context.Pool(min(jobs, len(todo))) as pool:
            for result in pool.imap_unordered(_run_planned, range(len(todo))):
                results[result.task] = result
                if on_done is not None:
                    on_done(result.task)
    finally:
        _RUNNING.clear()
    return [results[t] for t in todo]
