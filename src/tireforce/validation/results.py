"""What a validation run holds: per scenario the truth, per case the estimator's steps and
their metrics (:mod:`tireforce.validation.run` makes them, :mod:`.report` writes them)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tireforce.params import VehicleParams
from tireforce.validation.metrics import ConfidenceMetrics, ForceMetrics
from tireforce.validation.perturb import Case

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class CaseRun:
    """The estimator's steps over one scenario with one case's configuration."""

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
class ScenarioRun:
    scenario: str
    description: str
    truth_t_s: FloatArray
    truth: dict[str, FloatArray]
    cases: dict[str, CaseRun]
    """By case name, the nominal case first."""


@dataclass(frozen=True)
class ValidationResult:
    config_path: Path
    seed: int
    out_dir: Path
    scenarios: dict[str, ScenarioRun]
    case_names: tuple[str, ...]
    """Every case run, the nominal one first."""
    files: tuple[Path, ...] = field(default=())
    """Every file written, in order: the PNGs, report.md, metrics.json."""
    true_vehicle: VehicleParams | None = None
    """The simulated car (the configuration's): the truth of the adapted parameters."""
