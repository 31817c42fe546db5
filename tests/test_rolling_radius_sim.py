"""The rolling radius from the GNSS speed against the simulator's truth (issue 8's targets):
with the estimator's Re 2 % off (the cases ``rolling_radius_+-2pct``), Re within 0.5 % and
Fx1, Fx2 of Fig. 5's straight acceleration back at the correct-parameter level.

Measured (seed 0, default tuning; docs/explanation/validation.md "Rolling radius from GNSS"): the
rear axle's
estimate in use from 0.78 s in every scenario, within 0.5 % from then on; at the end
+0.022 % (straight acceleration), +0.015 % (cruise and free rolling); the front (the rear's
until its own qualifies) +0.022 % / -0.012 %. Fx1 / Fx2 NRMSE on the straight acceleration:
nominal 2.90 / 2.90 %; +2 % 3.47 / 3.48 % and -2 % 3.57 / 3.56 % with the estimation off,
2.90 / 2.90 % with it on. The pins below have a small margin.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from conftest import CONFIG
from tireforce.config import load_config
from tireforce.estimator.outputs import ADAPT_RADIUS_FRONT, ADAPT_RADIUS_REAR, EstimatorOutputs
from tireforce.params import TireforceConfig
from tireforce.replay import load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import SimResult, simulate
from tireforce.validation.perturb import NOMINAL_CASE, SENSITIVITY_CASES, Case, case_config
from tireforce.validation.run import run_case

TRUE_RADIUS_M = 0.327
WRONG = ("rolling_radius_+2pct", "rolling_radius_-2pct")


@pytest.fixture(scope="module")
def config() -> TireforceConfig:
    return load_config(CONFIG)


@pytest.fixture(scope="module")
def sims(config: TireforceConfig) -> dict[str, SimResult]:
    return {s: simulate(s, config, seed=0)
            for s in ("straight_acceleration", "cruise_free_rolling")}


def radii(config: TireforceConfig, sim: SimResult, case: Case) -> np.ndarray:
    """Per step: t, Re front, Re rear, their std, adapt."""
    cc = case_config(config, case)
    rows: list[tuple[float, ...]] = []

    def on_step(o: EstimatorOutputs) -> None:
        rows.append((o.t_s, o.rolling_radius_front_m, o.rolling_radius_rear_m,
                     o.std_rolling_radius_front_m, o.std_rolling_radius_rear_m, o.adapt))

    replay_log(cc, load_replay_profile(cc), load_estimates_db(cc), Path("sim.log"),
               csv_out=None, frames=iter(sim.frames), on_step=on_step)
    return np.array(rows)


@pytest.mark.parametrize("scenario", ["straight_acceleration", "cruise_free_rolling"])
@pytest.mark.parametrize("case", WRONG)
def test_re_within_half_a_percent_after_one_second(config: TireforceConfig,
                                                   sims: dict[str, SimResult], scenario: str,
                                                   case: str) -> None:
    a = radii(config, sims[scenario], SENSITIVITY_CASES[case])
    believed = TRUE_RADIUS_M * (1.02 if "+" in case else 0.98)
    early = a[a[:, 0] < 0.5]
    assert np.all(early[:, 1:3] == pytest.approx(believed))  # the configured one first
    late = a[a[:, 0] >= 1.0]
    both = ADAPT_RADIUS_FRONT | ADAPT_RADIUS_REAR
    assert np.all(late[:, 5].astype(int) & both == both)
    for column in (1, 2):  # front, rear
        assert np.max(np.abs(late[:, column] / TRUE_RADIUS_M - 1.0)) <= 0.005
        assert abs(late[-1, column] / TRUE_RADIUS_M - 1.0) <= 0.001
    assert np.all(late[:, 3:5] > 0.0) and np.all(late[-1, 3:5] < 2e-4)


def test_fx_of_fig5_back_at_the_nominal_level(config: TireforceConfig,
                                              sims: dict[str, SimResult]) -> None:
    sim = sims["straight_acceleration"]
    db = load_estimates_db(config)
    nominal = run_case(case_config(config, NOMINAL_CASE), sim, NOMINAL_CASE, db, config)
    tuning = config.tuning
    off = dataclasses.replace(config, tuning=dataclasses.replace(
        tuning, rolling_radius=dataclasses.replace(tuning.rolling_radius, enabled=False)))
    for name in WRONG:
        case = SENSITIVITY_CASES[name]
        on = run_case(case_config(config, case), sim, case, db, config)
        without = run_case(case_config(off, case), sim, case, db, config)
        for column in ("fx_fl", "fx_fr"):
            level = nominal.metrics[column].nrmse  # 2.90 %
            assert level <= 0.03
            assert on.metrics[column].nrmse <= level + 0.0005, (name, column)
            assert without.metrics[column].nrmse >= level + 0.004, (name, column)  # 3.47-3.57 %
