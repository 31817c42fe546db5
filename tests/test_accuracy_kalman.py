"""Issue 12's targets for the kalman method on the simulator, pinned on a report seed.

The realistic noise preset, both cars (the reference sedan and the soft compact), seed 5 (the
tuning used seeds 0-4; docs/explanation/validation.md's table has seeds 5-9): FyF, FyR NRMSE <= 3 %
on the
steady circle, <= 4 % on the lane change, <= 5 % on the damped sine and the small-steering
cruise, |lag| <= 5 ms on the transients; Fx1, Fx2 <= 2 % on the straight acceleration and
<= 4 % in the circle; Fz <= 3 %; on every transient scenario at least 1.5x lower NRMSE than
the paper's RLS in the same run. Each limit is the target itself; the measured figures are
in docs/explanation/validation.md.
"""

from __future__ import annotations

import pytest

from conftest import REPO, with_method
from tireforce.config import load_config
from tireforce.replay import load_estimates_db
from tireforce.sim import simulate
from tireforce.validation.metrics import ForceMetrics
from tireforce.validation.perturb import NOMINAL_CASE
from tireforce.validation.run import run_case

CARS = {"reference": REPO / "config" / "tireforce.yaml",
        "soft": REPO / "config" / "compact_soft.yaml"}
SEED = 5
SCENARIOS = ("steady_circle", "lane_change", "damped_sine", "cruise_small_steering",
             "straight_acceleration")
TRANSIENTS = ("lane_change", "damped_sine", "cruise_small_steering")
AXLE_LIMIT = {"steady_circle": 0.03, "lane_change": 0.04, "damped_sine": 0.05,
              "cruise_small_steering": 0.05}
Metrics = dict[str, ForceMetrics]


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, str, str], Metrics]:
    """(car, scenario, method) -> the metrics of each force."""
    out: dict[tuple[str, str, str], Metrics] = {}
    for car, path in CARS.items():
        config = load_config(path)
        db = load_estimates_db(config)
        for scenario in SCENARIOS:
            sim = simulate(scenario, config, SEED, noise="realistic")
            for method in ("rls", "kalman"):
                cfg = with_method(config, method)
                out[car, scenario, method] = run_case(cfg, sim, NOMINAL_CASE, db, cfg).metrics
    return out


@pytest.mark.parametrize("car", list(CARS))
@pytest.mark.parametrize("scenario", list(AXLE_LIMIT))
def test_axle_lateral_forces(runs: dict[tuple[str, str, str], Metrics], car: str,
                             scenario: str) -> None:
    m = runs[car, scenario, "kalman"]
    for column in ("fy_front", "fy_rear"):
        assert m[column].nrmse <= AXLE_LIMIT[scenario], (column, m[column].nrmse)
        assert m[column].valid_share > 0.95
        if scenario in TRANSIENTS:
            assert abs(m[column].lag_s) <= 0.005, (column, m[column].lag_s)


@pytest.mark.parametrize("car", list(CARS))
def test_front_longitudinal_forces(runs: dict[tuple[str, str, str], Metrics],
                                   car: str) -> None:
    for scenario, limit in (("straight_acceleration", 0.02), ("steady_circle", 0.04)):
        m = runs[car, scenario, "kalman"]
        for column in ("fx_fl", "fx_fr"):
            assert m[column].nrmse <= limit, (scenario, column, m[column].nrmse)


@pytest.mark.parametrize("car", list(CARS))
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_vertical_forces(runs: dict[tuple[str, str, str], Metrics], car: str,
                         scenario: str) -> None:
    m = runs[car, scenario, "kalman"]
    for column in ("fz_fl", "fz_fr", "fz_rl", "fz_rr"):
        assert m[column].nrmse <= 0.03, (column, m[column].nrmse)


@pytest.mark.parametrize("car", list(CARS))
@pytest.mark.parametrize("scenario", TRANSIENTS)
def test_at_least_1_5x_better_than_the_papers_rls(runs: dict[tuple[str, str, str], Metrics],
                                                   car: str, scenario: str) -> None:
    k, r = runs[car, scenario, "kalman"], runs[car, scenario, "rls"]
    for column in ("fy_front", "fy_rear", "fx_fl", "fx_fr"):
        assert r[column].nrmse >= 1.5 * k[column].nrmse, (column, r[column].nrmse,
                                                          k[column].nrmse)
