"""What a validation run holds: the matrix it ran (scenarios x cars x tyres x noise presets x
seeds x methods x cases), per run the metrics, per plotted run the estimator's steps, per
simulated drive the truth (:mod:`tireforce.validation.run` makes them, :mod:`.report`
writes them)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tireforce.estimator.outputs import ADAPT_BRAKE_TORQUE, ADAPT_MASS, ADAPT_RADIUS_REAR
from tireforce.params import VehicleParams
from tireforce.validation.metrics import ConfidenceMetrics, ForceMetrics, worst_over_seeds
from tireforce.validation.perturb import NOMINAL, Case

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class CaseRun:
    """The estimator's steps over one simulated drive with one case's configuration."""

    case: Case
    changes: dict[str, tuple[object, object]]
    """Vehicle field -> (true, estimator's) of every field the case changed."""
    t_s: FloatArray
    estimates: dict[str, FloatArray]
    """Force column -> estimate [N] per step."""
    valid: IntArray
    """The ``valid`` bit field per step."""
    mode: IntArray
    """The estimator mode per step (0 straight, 1 combined, 2 to combined, 3 to straight)."""
    metrics: dict[str, ForceMetrics]
    stds: dict[str, FloatArray] = field(default_factory=dict)
    """Force column -> its published standard deviation [N] per step (the columns of
    ``tireforce.estimator.outputs.FORCE_STDS``)."""
    confidence: dict[str, ConfidenceMetrics] = field(default_factory=dict)
    """Force column -> the normalised errors' statistics (the columns of ``stds``)."""
    parameters: dict[str, FloatArray] = field(default_factory=dict)
    """The vehicle parameters the estimator used per step (:data:`PARAMETER_ATTRS`: mass,
    its std, lf, the rolling radii front and rear, the ``adapt`` bits)."""


PARAMETER_ATTRS: tuple[str, ...] = ("mass_kg", "std_mass_kg", "cog_to_front_axle_m",
                                    "rolling_radius_front_m", "rolling_radius_rear_m", "adapt")
"""The :class:`EstimatorOutputs` attributes a validation run records besides the forces."""


@dataclass(frozen=True)
class Condition:
    """What a drive was simulated with, besides the scenario and the seed."""

    car: str
    """The car's name (:attr:`CarInfo.name`)."""
    tire: str
    """A name of :data:`tireforce.sim.TIRES`."""
    noise: str
    """A name of :data:`tireforce.sim.NOISE_PRESETS`."""


@dataclass(frozen=True)
class RunKey:
    """One replay of the matrix."""

    scenario: str
    condition: Condition
    seed: int
    method: str
    """The tuning's ``method:`` the replay ran with."""
    case: str


@dataclass(frozen=True)
class RunSummary:
    """What is kept of every replay: its metrics (no per-step data)."""

    metrics: dict[str, ForceMetrics]
    confidence: dict[str, ConfidenceMetrics]
    parameters: dict[str, float]
    """:func:`tireforce.validation.report.parameter_summary` of the replay."""
    changes: dict[str, tuple[object, object]]
    """As :attr:`CaseRun.changes`."""


@dataclass(frozen=True)
class Trace:
    """The steps of a plotted replay (the first seed's)."""

    t_s: FloatArray
    estimates: dict[str, FloatArray]
    valid: IntArray


@dataclass(frozen=True)
class Truth:
    """The true forces of one scenario driven by one car on one tyre (the same for every
    noise preset and seed)."""

    t_s: FloatArray
    forces: dict[str, FloatArray]


@dataclass(frozen=True)
class CarInfo:
    name: str
    """From the top-level file's name (``config/compact_soft.yaml`` -> ``compact_soft``)."""
    config_path: Path
    vehicle: VehicleParams
    """The simulated car (the configuration's): the truth of the adapted parameters."""


@dataclass(frozen=True)
class ValidationResult:
    out_dir: Path
    scenarios: dict[str, str]
    """Scenario name -> its description, in the order run."""
    cars: dict[str, CarInfo]
    tires: tuple[str, ...]
    noises: tuple[str, ...]
    seeds: tuple[int, ...]
    methods: tuple[str, ...]
    """The first is the reference of the NRMSE ratios."""
    cases: dict[str, Case]
    """By name, the nominal case first."""
    runs: dict[RunKey, RunSummary]
    traces: dict[RunKey, Trace]
    """The first seed's replays (the plots')."""
    truths: dict[tuple[str, str, str], Truth]
    """By (scenario, car, tyre)."""
    wall_time_s: float = float("nan")
    jobs: int = 1
    files: tuple[Path, ...] = field(default=())
    """Every file written, in order: the PNGs, report.md, metrics.json."""

    @property
    def conditions(self) -> list[Condition]:
        """Every (car, tyre, noise) in the order of the axes."""
        return [Condition(car, tire, noise) for car in self.cars for tire in self.tires
                for noise in self.noises]

    @property
    def case_names(self) -> tuple[str, ...]:
        return tuple(self.cases)

    @property
    def reference_method(self) -> str:
        return self.methods[0]

    def seed_metrics(self, scenario: str, condition: Condition, method: str,
                     case: str = NOMINAL) -> list[dict[str, ForceMetrics]]:
        """The metrics of each seed, in :attr:`seeds` order."""
        return [self.runs[RunKey(scenario, condition, seed, method, case)].metrics
                for seed in self.seeds]

    def worst(self, scenario: str, condition: Condition, method: str,
              case: str = NOMINAL) -> dict[str, ForceMetrics]:
        """:func:`~tireforce.validation.metrics.worst_over_seeds` of the seeds' metrics."""
        return worst_over_seeds(self.seed_metrics(scenario, condition, method, case))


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
