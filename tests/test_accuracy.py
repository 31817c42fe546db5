"""Accuracy pinned against the simulator's truth: the estimator with correct parameters and
the documented sensor noise, and the directions of the paper's sensitivity findings.

The thresholds are what the default tuning achieves (seed 0, as `tireforce validate`) with
a small margin, so that a change that makes the estimates worse fails here;
docs/explanation/validation.md
"Validation" has the table and the issue's targets beside it.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from conftest import CONFIG, REPO, with_method
from tireforce.config import BrakeTuning, load_config
from tireforce.replay import load_estimates_db
from tireforce.sim import simulate
from tireforce.validation.metrics import ForceMetrics
from tireforce.validation.perturb import (
    NOMINAL_CASE,
    SENSITIVITY_CASES,
    case_config,
    config_case,
)
from tireforce.validation.run import run_case

SCENARIOS = ("steady_circle", "lane_change", "damped_sine", "straight_acceleration")
CASES = ("rear_mass_-200kg", "cog_height_x2", "yaw_inertia_+20pct", "mass_+15pct",
         "mass_-15pct", "rolling_radius_+2pct")

Metrics = dict[str, ForceMetrics]


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, str], Metrics]:
    config = with_method(load_config(CONFIG), "rls")  # the paper's, its pinned figures
    db = load_estimates_db(config)
    engine = config_case(with_method(load_config(REPO / "config" / "tireforce_engine.yaml"),
                                     "rls"))
    out: dict[tuple[str, str], Metrics] = {}
    for scenario in SCENARIOS:
        sim = simulate(scenario, config, seed=0)
        for case in (NOMINAL_CASE, engine, *(SENSITIVITY_CASES[c] for c in CASES)):
            if case is engine and scenario != "straight_acceleration":
                continue
            run = run_case(case_config(config, case), sim, case, db, config)
            out[scenario, case.name] = run.metrics
    return out


def nrmse(runs: dict[tuple[str, str], Metrics], scenario: str, case: str, column: str) -> float:
    value = runs[scenario, case][column].nrmse
    assert math.isfinite(value), (scenario, case, column)
    return value


# Achieved (seed 0): steady 2.4 / 3.5 %, lane change 5.1 / 6.3 %, damped sine 7.7 / 9.5 %
# (FyF / FyR). The issue asked for <= 5 % on the lane change: not met
# (docs/explanation/validation.md).
AXLE_LIMITS = {"steady_circle": (0.03, 0.04), "lane_change": (0.06, 0.07),
               "damped_sine": (0.085, 0.10)}


@pytest.mark.parametrize("scenario", list(AXLE_LIMITS))
def test_axle_lateral_forces_with_correct_parameters(runs, scenario: str) -> None:  # type: ignore[no-untyped-def]
    front, rear = AXLE_LIMITS[scenario]
    assert nrmse(runs, scenario, "nominal", "fy_front") <= front
    assert nrmse(runs, scenario, "nominal", "fy_rear") <= rear
    for column in ("fy_front", "fy_rear"):
        assert runs[scenario, "nominal"][column].valid_share > 0.9


def test_front_longitudinal_forces_with_measured_torque(runs) -> None:  # type: ignore[no-untyped-def]
    # achieved: straight acceleration 2.9 %, steady circle 2.3 / 1.7 %
    for column in ("fx_fl", "fx_fr"):
        assert nrmse(runs, "straight_acceleration", "nominal", column) <= 0.03
        assert nrmse(runs, "steady_circle", "nominal", column) <= 0.03
        assert runs["straight_acceleration", "nominal"][column].lag_s < 0.03


def test_engine_torque_estimate_costs_fx_accuracy_in_transients(runs) -> None:  # type: ignore[no-untyped-def]
    """Fig. 5: the engine's torque estimate overshoots in the tip-in and does not see the
    driveline's inertia; Fx from it is worse than from the torque hubs, but still follows
    (achieved 14 %)."""
    hubs = nrmse(runs, "straight_acceleration", "nominal", "fx_fl")
    engine = nrmse(runs, "straight_acceleration", "tireforce_engine", "fx_fl")
    assert 2.0 * hubs < engine <= 0.16


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_vertical_forces(runs, scenario: str) -> None:  # type: ignore[no-untyped-def]
    # achieved 0.5-1.4 % (the issue: <= 10 %)
    for column in ("fz_fl", "fz_fr", "fz_rl", "fz_rr"):
        assert nrmse(runs, scenario, "nominal", column) <= 0.02


@pytest.mark.parametrize("scenario", list(AXLE_LIMITS))
def test_wrong_mass_or_yaw_inertia_gives_a_large_rear_force_error(runs, scenario: str) -> None:  # type: ignore[no-untyped-def]
    """The paper's Fig. 6: 200 kg less on the rear axle (m, lf, Iz wrong) -> a large FyR
    error; so do +-15 % mass, and +20 % yaw inertia (in proportion to the yaw dynamics)."""
    nominal = nrmse(runs, scenario, "nominal", "fy_rear")
    assert nrmse(runs, scenario, "rear_mass_-200kg", "fy_rear") > 3.0 * nominal
    for case in ("mass_+15pct", "mass_-15pct"):
        both = nrmse(runs, scenario, case, "fy_front") + nrmse(runs, scenario, case, "fy_rear")
        assert both > 1.5 * (nominal + nrmse(runs, scenario, "nominal", "fy_front"))
    assert nrmse(runs, scenario, "yaw_inertia_+20pct", "fy_rear") > 1.15 * nominal


@pytest.mark.parametrize("scenario", list(AXLE_LIMITS))
def test_cog_height_x2_barely_changes_the_axle_lateral_forces(runs, scenario: str) -> None:  # type: ignore[no-untyped-def]
    """The paper's Fig. 7: the axle lateral forces are robust to a doubled CoG height, the
    vertical forces are not (Fig. 8)."""
    for column in ("fy_front", "fy_rear"):
        nominal = nrmse(runs, scenario, "nominal", column)
        assert nrmse(runs, scenario, "cog_height_x2", column) == pytest.approx(nominal, rel=0.02)
    if scenario == "steady_circle":
        assert nrmse(runs, scenario, "cog_height_x2", "fz_fl") > 3.0 * nrmse(
            runs, scenario, "nominal", "fz_fl")


def test_a_wrong_rolling_radius_is_corrected_from_the_gnss_speed(runs) -> None:  # type: ignore[no-untyped-def]
    """Fig. 5's case with Re 2 % too large: the rolling radius from the GNSS speed is in use
    from 0.8 s, and Fx1, Fx2 are back at the nominal 2.90 % (3.47 / 3.48 % with the
    estimation off: tests/test_rolling_radius_sim.py)."""
    for column in ("fx_fl", "fx_fr"):
        nominal = nrmse(runs, "straight_acceleration", "nominal", column)
        assert nrmse(runs, "straight_acceleration", "rolling_radius_+2pct", column) <= (
            nominal + 0.0005)


# --------------------------------------------------------------------------------------
# Friction brakes (docs/explanation/validation.md "Friction brakes")
# --------------------------------------------------------------------------------------

BRAKING_SCENARIOS = ("straight_braking", "brake_in_turn")


@pytest.fixture(scope="module")
def braking_runs() -> dict[tuple[str, str], Metrics]:
    """Each braking scenario with the brake model (the default tuning) and without it
    (``brakes.use_pressure: false``)."""
    config = with_method(load_config(CONFIG), "rls")
    off = dataclasses.replace(config, tuning=dataclasses.replace(
        config.tuning, brakes=BrakeTuning(use_pressure=False)))
    db = load_estimates_db(config)
    out: dict[tuple[str, str], Metrics] = {}
    for scenario in BRAKING_SCENARIOS:
        sim = simulate(scenario, config, seed=0)
        for label, cfg in (("brakes", config), ("no_brakes", off)):
            out[scenario, label] = run_case(cfg, sim, NOMINAL_CASE, db, config).metrics
    return out


# Achieved (seed 0) with the brake model: straight braking Fx1, Fx2 1.5 %, FxR 7.9 %;
# brake in turn Fx1, Fx2 2.3 / 2.2 %, FyF 4.0 %, FyR 6.1 %, FxR 8.3 %; valid 98-99 %.
BRAKING_LIMITS = {
    "straight_braking": {"fx_fl": 0.02, "fx_fr": 0.02, "fx_rear": 0.09},
    "brake_in_turn": {"fx_fl": 0.028, "fx_fr": 0.028, "fy_front": 0.045, "fy_rear": 0.07,
                      "fx_rear": 0.095},
}


@pytest.mark.parametrize("scenario", BRAKING_SCENARIOS)
def test_braking_with_the_brake_pressure(braking_runs, scenario: str) -> None:  # type: ignore[no-untyped-def]
    for column, limit in BRAKING_LIMITS[scenario].items():
        assert nrmse(braking_runs, scenario, "brakes", column) <= limit, column
        assert braking_runs[scenario, "brakes"][column].valid_share > 0.95, column


@pytest.mark.parametrize("scenario", BRAKING_SCENARIOS)
def test_without_the_brake_model_braking_is_flagged_invalid(braking_runs, scenario: str) -> None:  # type: ignore[no-untyped-def]
    """The switch off: the braking steps are invalid (56 % and 79 % of the steps valid), not
    estimated wrongly; the lateral forces on the remaining steps as good as with it."""
    for column in ("fx_fl", "fx_rear"):
        on = braking_runs[scenario, "brakes"][column].valid_share
        assert braking_runs[scenario, "no_brakes"][column].valid_share < on - 0.15
    if scenario == "brake_in_turn":
        for column in ("fy_front", "fy_rear"):
            assert nrmse(braking_runs, scenario, "no_brakes", column) <= 0.07
