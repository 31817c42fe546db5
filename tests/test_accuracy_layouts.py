"""The rear- and all-wheel-drive cars' targets (``tireforce.validation.targets``) for the
kalman method on the simulator, pinned on a report seed, and the validation report's targets
section with both cars.

The realistic noise preset, seed 5 (docs/explanation/validation.md's table has seeds 5-9), the
electric sedans
of ``config/sedan_rwd_electric.yaml`` (a rear motor) and ``config/sedan_awd_electric.yaml``
(a motor per axle): every target of the car's layout, the limit itself; the paper's RLS
in the same run only where it is pinned below (its measured worst, rounded up:
docs/explanation/validation.md).
"""

from __future__ import annotations

import pytest

from conftest import REPO, with_method
from tireforce.config import load_config
from tireforce.replay import load_estimates_db
from tireforce.sim import simulate
from tireforce.validation.metrics import ForceMetrics
from tireforce.validation.perturb import NOMINAL_CASE
from tireforce.validation.run import run_case, validate
from tireforce.validation.targets import TARGETS, check

CARS = {"rwd": REPO / "config" / "sedan_rwd_electric.yaml",
        "awd": REPO / "config" / "sedan_awd_electric.yaml"}
SEED = 5
Metrics = dict[str, ForceMetrics]


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, str, str], Metrics]:
    """(car, scenario, method) -> the metrics of each force, every target's scenario."""
    out: dict[tuple[str, str, str], Metrics] = {}
    for car, path in CARS.items():
        config = load_config(path)
        db = load_estimates_db(config)
        scenarios = dict.fromkeys(t.scenario for t in TARGETS[config.vehicle.drive.layout])
        for scenario in scenarios:
            sim = simulate(scenario, config, SEED, noise="realistic")
            for method in ("rls", "kalman"):
                cfg = with_method(config, method)
                out[car, scenario, method] = run_case(cfg, sim, NOMINAL_CASE, db, cfg).metrics
    return out


@pytest.mark.parametrize("car", list(CARS))
def test_the_layouts_targets_are_met(runs: dict[tuple[str, str, str], Metrics],
                                     car: str) -> None:
    layout = load_config(CARS[car]).vehicle.drive.layout
    missed = []
    for target in TARGETS[layout]:
        c = check(target, runs[car, target.scenario, "kalman"])
        if not c.met:
            missed.append((target.scenario, target.forces, c.nrmse, c.lag_s))
    assert not missed, missed


@pytest.mark.parametrize("car", list(CARS))
def test_the_driven_wheels_and_the_valid_shares(runs: dict[tuple[str, str, str], Metrics],
                                                car: str) -> None:
    """Eq. 4's wheels valid where the drive is healthy, both methods; the rear-wheel-drive
    car's FxF (the balance's, rolling resistance beside m x the accelerometer bias) valid
    too but without a target."""
    for method in ("rls", "kalman"):
        m = runs[car, "straight_acceleration", method]
        for column in ("fx_rl", "fx_rr", "fx_rear") + (("fx_fl", "fx_fr") if car == "awd"
                                                       else ()):
            assert m[column].valid_share > 0.95, (method, column, m[column].valid_share)
        assert m["fx_front"].valid_share > 0.95


@pytest.mark.parametrize("car", list(CARS))
def test_the_paper_rls_on_the_new_layouts(runs: dict[tuple[str, str, str], Metrics],
                                          car: str) -> None:
    """The paper's method: FyF, FyR as on the reference car (docs/explanation/validation.md: 2.5 /
    3.6 % in the
    circle, 5.2 / 6.4 % on the lane change, realistic), so within its figures + 1 point."""
    for scenario, limit in (("steady_circle", 0.05), ("lane_change", 0.075),
                            ("damped_sine", 0.11)):
        m = runs[car, scenario, "rls"]
        for column in ("fy_front", "fy_rear"):
            assert m[column].nrmse <= limit, (scenario, column, m[column].nrmse)


def test_validate_reports_the_new_layouts_targets(tmp_path: object) -> None:
    """``tireforce validate`` with both cars: the summary with Fx3, the targets section with
    each car's layout and every method."""
    from pathlib import Path
    out = Path(str(tmp_path))
    cars = [load_config(p) for p in CARS.values()]
    validate(cars, ["lane_change"], [], out, seeds=(SEED,), noises=("realistic",))
    text = (out / "report.md").read_text(encoding="utf-8")
    summary = text.split("## Summary")[1].split("\n## ")[0]
    assert "| Fx1 rls | Fx3 rls | Fz1 rls |" in summary
    targets = text.split("## Targets")[1].split("\n## ")[0]
    rows = [line for line in targets.splitlines() if "| lane_change |" in line]
    assert any(r.startswith("| sedan_rwd_electric | rear_wheel_drive |") for r in rows)
    assert any(r.startswith("| sedan_awd_electric | all_wheel_drive |") for r in rows)
    assert all(r.count(" met |") + r.count("**not met** |") == 2 for r in rows), rows
