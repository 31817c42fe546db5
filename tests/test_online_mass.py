"""The online mass (estimator/mass.py): the regression by hand, the load's position by the
parallel-axis theorem, the gates and the switch, and issue 8's targets on the simulator."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tireforce.config import ConfigError, load_config, parse_tuning, read_yaml_mapping
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.mass import OnlineMass
from tireforce.estimator.outputs import ADAPT_LOAD_POSITION, ADAPT_MASS
from tireforce.estimator.vertical import VerticalLoads
from tireforce.params import GRAVITY_MPS2, MassTuning, TireforceConfig, VehicleParams
from tireforce.replay import load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import simulate
from tireforce.synthetic import straight_acceleration, synthesize
from tireforce.validation.perturb import NOMINAL_CASE, SENSITIVITY_CASES, case_config
from tireforce.validation.run import run_case

REPO = Path(__file__).resolve().parents[1]
ON = MassTuning(enabled=True)


def balance(v: VehicleParams, m_kg: float, fx_mps2: float, speed_mps: float) -> float:
    """Fx1 + Fx2 that a car of mass m needs for specific force f_x on a level road, worked
    out from the balance: m f_x + F_drag + rear rolling resistance + rear wheel inertia."""
    re_r = v.rolling_radius_m.rl
    fz_rear = m_kg * (GRAVITY_MPS2 * v.cog_to_front_axle_m + fx_mps2 * v.cog_height_m) / (
        v.wheelbase_m)
    return (m_kg * fx_mps2 + 0.5 * v.air_density_kgpm3 * v.drag_area_m2 * speed_mps ** 2
            + fz_rear * v.rolling_resistance_offset_m / re_r
            + 2.0 * v.wheel_inertia_kgm2 / re_r ** 2 * fx_mps2)


def on_level_road(mass: OnlineMass, t_s: float, fx_mps2: float, force_n: float,
                  speed_mps: float) -> bool:
    """One update on a level road: the rear wheels' speed rising at dv/dt = f_x."""
    mass.track_speed(t_s - 0.01, speed_mps - 0.01 * fx_mps2, True)
    mass.track_speed(t_s, speed_mps, True)
    return mass.update(t_s, fx_mps2, force_n, speed_mps)


def test_a_hand_worked_balance_gives_the_mass(config: TireforceConfig) -> None:
    v = config.vehicle
    # 1800 kg at 1.5 m/s^2 and 20 m/s: 2700 N + drag 0.5 * 1.225 * 0.66 * 400 = 161.7 N
    # + rear rolling resistance 1800 (9.80665 * 1.08 + 1.5 * 0.55) / 2.78 * 0.0033 / 0.327
    # = 74.6 N + 2 * 1.2 / 0.327^2 * 1.5 = 33.7 N: 2970.0 N.
    assert balance(v, 1800.0, 1.5, 20.0) == pytest.approx(2970.0, abs=0.2)
    mass = OnlineMass(v, ON)
    for k in range(400):
        assert on_level_road(mass, 0.01 * k, 1.5 if k % 2 else -1.0, balance(v, 1800.0, 1.5 if k % 2
                                                                       else -1.0, 20.0), 20.0)
    assert mass.mass_kg == pytest.approx(1800.0, rel=1e-5) and mass.used
    # No noise: only the accelerometer-bias term, m sigma_b / phi_rms, is left in the std.
    assert mass.std_kg() == pytest.approx(1800.0 * 0.02 / math.sqrt((1.5 ** 2 + 1.0) / 2),
                                          rel=0.02)


@settings(max_examples=30, deadline=None)
@given(dm=st.floats(-300.0, 400.0), x=st.floats(0.0, 3.5))
def test_the_load_moves_lf_and_iz_as_a_point_mass_would(config: TireforceConfig, dm: float,
                                                        x: float) -> None:
    """The composition of the configured car and a point mass dm at x, checked against the
    inverse composition (the true car minus the point mass gives the configured one)."""
    v = config.vehicle
    mass = OnlineMass(v, dataclasses.replace(ON, load_from_front_axle_m=x, min_updates=1,
                                             use_below_std_frac=0.99))
    for k in range(50):
        on_level_road(mass, 0.01 * k, 2.0, balance(v, v.mass_kg + dm, 2.0, 10.0), 10.0)
    assert mass.used and abs(mass.mass_kg - v.mass_kg - dm) < 0.01 * v.mass_kg
    m1, lf1, iz1 = mass.mass_kg, mass.lf_m, mass.iz_kgm2
    dm = m1 - v.mass_kg  # the load as estimated
    # Removing the point mass from (m1, lf1, Iz1) must give back the configured car.
    m0 = m1 - dm
    lf0 = (m1 * lf1 - dm * x) / m0
    iz0 = iz1 - m0 * (lf0 - lf1) ** 2 - dm * (x - lf1) ** 2
    assert lf0 == pytest.approx(v.cog_to_front_axle_m, abs=1e-9)
    assert iz0 == pytest.approx(v.yaw_inertia_kgm2, rel=1e-9)


def test_200_kg_on_the_rear_axle_gives_the_true_car_back(config: TireforceConfig) -> None:
    """The validation case rear_mass_-200kg: the estimator believes the car without 200 kg
    on the rear axle (m 1400, lf 0.837, Iz 2139); told that the load sits at the rear axle,
    the online mass 1600 kg gives back lf 1.08 m and Iz 2800 kg m^2 exactly."""
    believed = case_config(config, SENSITIVITY_CASES["rear_mass_-200kg"]).vehicle
    assert believed.mass_kg == pytest.approx(1400.0)
    mass = OnlineMass(believed, dataclasses.replace(
        ON, load_from_front_axle_m=believed.wheelbase_m, min_updates=1,
        use_below_std_frac=0.99))
    for k in range(500):
        on_level_road(mass, 0.01 * k, 1.0, balance(config.vehicle, 1600.0, 1.0, 15.0), 15.0)
    assert mass.mass_kg == pytest.approx(1600.0, rel=1e-3)
    assert mass.lf_m == pytest.approx(config.vehicle.cog_to_front_axle_m, rel=2e-3)
    assert mass.iz_kgm2 == pytest.approx(config.vehicle.yaw_inertia_kgm2, rel=2e-3)


def test_the_gates(config: TireforceConfig) -> None:
    v = config.vehicle
    mass = OnlineMass(v, ON)
    assert not on_level_road(mass, 0.0, 0.1, balance(v, 1600.0, 0.1, 20.0), 20.0)  # no excitation
    assert not on_level_road(mass, 0.0, 1.0, balance(v, 1600.0, 1.0, 2.0), 2.0)  # too slow
    mass.gear(0.0, 2)
    mass.gear(1.0, 3)  # a shift: no update for shift_hold_s
    assert not on_level_road(mass, 1.2, 1.0, balance(v, 1600.0, 1.0, 20.0), 20.0)
    assert on_level_road(mass, 1.6, 1.0, balance(v, 1600.0, 1.0, 20.0), 20.0)
    off = OnlineMass(v, MassTuning(enabled=False))
    assert not on_level_road(off, 0.0, 1.0, balance(v, 1600.0, 1.0, 20.0), 20.0)
    assert off.mass_kg == v.mass_kg and off.std_kg() == 0.0


def test_pitch_correction_inverts_the_reading(config: TireforceConfig) -> None:
    v = config.vehicle
    loads = VerticalLoads(v)
    k = v.pitch_stiffness_nmprad
    assert k is not None
    factor = 1.0 - v.mass_kg * GRAVITY_MPS2 * v.cog_height_m / k  # 1 - 8633 / 320000
    assert loads.pitch_factor == pytest.approx(0.973032, abs=1e-6) == factor
    assert loads.correct_ax(loads.measured_ax(2.5)) == pytest.approx(2.5, rel=1e-12)
    no_pitch = VerticalLoads(dataclasses.replace(v, pitch_stiffness_nmprad=None))
    assert no_pitch.correct_ax(2.5) == 2.5


def test_the_estimator_adapts_on_a_straight_acceleration(config: TireforceConfig) -> None:
    """The synthetic car (the estimator's own model) at 1.5 m/s^2, the estimator told 15 %
    more mass: the estimate in use, flagged, and every force back to the truth."""
    wrong = dataclasses.replace(config.vehicle, mass_kg=1.15 * config.vehicle.mass_kg)
    syn = synthesize(config.vehicle, config.tuning.sample_rate_hz, straight_acceleration())
    est, inp, out = Estimator(wrong, config.tuning), EstimatorInputs(), EstimatorOutputs()
    for k in range(len(syn.t_s)):
        syn.fill(k, inp)
        est.step(float(syn.t_s[k]), inp, out)
    assert out.adapt & ADAPT_MASS and not out.adapt & ADAPT_LOAD_POSITION
    assert out.mass_kg == pytest.approx(config.vehicle.mass_kg, rel=1e-3)
    assert 0.0 < out.std_mass_kg < 0.04 * out.mass_kg
    assert out.fz_fl_n == pytest.approx(float(syn.truth["fz_fl"][-1]), rel=2e-3)
    off = dataclasses.replace(config.tuning, online_mass=MassTuning(enabled=False))
    est, out = Estimator(wrong, off), EstimatorOutputs()
    for k in range(len(syn.t_s)):
        syn.fill(k, inp)
        est.step(float(syn.t_s[k]), inp, out)
    assert out.adapt == 0 and out.mass_kg == wrong.mass_kg and out.std_mass_kg == 0.0


@pytest.mark.parametrize(("key", "value", "rule"), [
    ("enabled", "yes", "must be true or false"),
    ("forgetting_factor", 1.5, "must be in (0, 1]"),
    ("min_updates", 2.5, "must be a whole number >= 1"),
    ("use_below_std_frac", 1.0, "must be in (0, 1)"),
    ("load_from_front_axle_m", 2780.0, "must be in [-2, 6] m from the front axle"),
    ("row_std_n", 1e-300, "must be in [0.001, 1e5] N"),
    ("accel_bias_std_mps2", -0.1, "must be >= 0"),
])
def test_bad_online_mass_tuning_is_one_line(key: str, value: Any, rule: str) -> None:
    data = dict(read_yaml_mapping(REPO / "config" / "tuning" / "default.yaml"))
    data["online_mass"] = dict(data["online_mass"])
    data["online_mass"][key] = value
    with pytest.raises(ConfigError) as err:
        parse_tuning(data, "t.yaml")
    [problem] = err.value.problems
    assert problem.key == f"online_mass.{key}" and rule in problem.rule


# --------------------------------------------------------------------------------------
# Issue 8's targets on the simulator: mixed driving, a load the configuration does not know
# --------------------------------------------------------------------------------------

CASES = ("mass_+15pct", "mass_-15pct", "rear_mass_-200kg_load_at_rear")


@pytest.fixture(scope="module")
def mixed() -> dict[str, Any]:
    config = load_config(REPO / "config" / "tireforce.yaml")
    sim = simulate("mixed_drive", config, seed=0)
    db = load_estimates_db(config)
    runs: dict[str, Any] = {}
    for name in ("nominal", *CASES):
        case = NOMINAL_CASE if name == "nominal" else SENSITIVITY_CASES[name]
        cfg = case_config(config, case)
        track: list[tuple[float, float, float, int]] = []

        def on_step(out: EstimatorOutputs, track: list[Any] = track) -> None:
            track.append((out.t_s, out.mass_kg, out.std_mass_kg, out.adapt))

        replay_log(cfg, load_replay_profile(cfg), db, Path("mixed_drive.log"), csv_out=None,
                   frames=iter(sim.frames), on_step=on_step)
        runs[name] = (np.array(track), run_case(cfg, sim, case, db, config).metrics)
    return runs


@pytest.mark.parametrize("case", CASES)
def test_the_mass_is_within_3_percent_after_60_s_of_mixed_driving(mixed: dict[str, Any],
                                                                   case: str) -> None:
    track, _ = mixed[case]
    t = track[:, 0] - track[0, 0]
    after = t >= 60.0
    assert np.all(track[after, 3].astype(int) & ADAPT_MASS)  # in use from then on
    assert np.max(np.abs(track[after, 1] / 1600.0 - 1.0)) < 0.03
    # Calibrated: the error within 2 published std.
    assert np.all(np.abs(track[after, 1] - 1600.0) < 2.0 * track[after, 2])


@pytest.mark.parametrize("case", CASES)
def test_the_rear_lateral_force_is_back_within_1_5x_of_the_correct_parameters(
        mixed: dict[str, Any], case: str) -> None:
    nominal = mixed["nominal"][1]["fy_rear"].nrmse
    assert mixed[case][1]["fy_rear"].nrmse <= 1.5 * nominal
    assert mixed[case][1]["fy_front"].nrmse <= 1.5 * mixed["nominal"][1]["fy_front"].nrmse


def test_without_the_load_position_the_rear_load_stays_a_rear_force_error(
        config: TireforceConfig) -> None:
    """lf is not observable: the mass alone does not repair a load on the rear axle."""
    believed = case_config(config, SENSITIVITY_CASES["rear_mass_-200kg"])
    assert believed.tuning.online_mass.load_from_front_axle_m is None
    mass = OnlineMass(believed.vehicle, believed.tuning.online_mass)
    assert mass.load_x_m == believed.vehicle.cog_to_front_axle_m


def test_not_with_the_engine_torque_estimate() -> None:
    """The engine's and gearbox's inertia in eq. 4's Fx looks like mass (1721 kg for 1600
    measured): with torque_source engine the configured m stays in use."""
    engine = load_config(REPO / "config" / "tireforce_engine.yaml")
    assert engine.vehicle.drive.torque_source == "engine" and engine.tuning.online_mass.enabled
    mass = OnlineMass(engine.vehicle, engine.tuning.online_mass)
    assert not mass.enabled
    assert not on_level_road(mass, 0.0, 1.0, balance(engine.vehicle, 1800.0, 1.0, 20.0), 20.0)
