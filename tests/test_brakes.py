"""Friction brakes (issue 8): the brake torque from pressure x gain in eq. 4, the rear brake
force as a known part of FxR, the outputs flagged invalid while braking without a usable
pressure, the switch in the tuning file, the config keys and the simulator's gains."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import REPO, hand_vehicle, shipped_tuning_data, tuning
from tireforce.config import (
    BrakeGains,
    BrakeTuning,
    TireforceConfig,
    TuningParams,
    VehicleParams,
    parse_tuning,
)
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.outputs import (
    ADAPT_BRAKE_TORQUE,
    HEALTH_BRAKING,
    VALID_FX_FRONT,
    VALID_FX_REAR,
    VALID_FY_AXLE,
    VALID_FZ,
)
from tireforce.estimator.vertical import VerticalLoads
from tireforce.estimator.wheel_forces import FrontWheelForces
from tireforce.replay import load_estimates_db
from tireforce.sim import simulate
from tireforce.sim.model import SimVehicleParams, sim_vehicle_params
from tireforce.validation.perturb import NOMINAL_CASE, vehicle_mapping
from tireforce.validation.run import run_case

BRAKED = VALID_FX_FRONT | VALID_FY_AXLE | VALID_FX_REAR
"""The output groups that depend on eq. 4 and the planar balance."""


# --------------------------------------------------------------------------------------
# Eq. 4 with the brake torque, by hand
# --------------------------------------------------------------------------------------


def converged_fx(brake_nm: float, w_radps: float, dw_radps2: float, torque_nm: float = 100.0,
                 fz_n: float = 4000.0) -> float:
    """Fx1 of the eq. 4 RLS after 50 identical steps on the hand-worked vehicle (Iw 1 kg m^2,
    Re 0.3 m, e 0.003 m, no torque delay)."""
    wheels = FrontWheelForces(hand_vehicle(), tuning().wheel_force_rls, 0)
    for _ in range(50):
        assert wheels.wheel_torques(torque_nm, torque_nm, 0.0, 1, True)
        assert wheels.update(w_radps, w_radps, dw_radps2, dw_radps2, fz_n, fz_n, brake_nm)
    return wheels.rls_fl.theta


def test_eq4_with_the_brake_torque_by_hand() -> None:
    # 20 bar x 30 Nm/bar = 600 Nm of brake torque, T = 100 Nm, Fz = 4000 N, e = 0.003 m:
    # rolling forward, decelerating at 10 rad/s^2:
    #   Fx Re = 100 - 600 - 1.0 x (-10) - 4000 x 0.003 = -502 Nm, Fx = -502 / 0.3 = -1673.33 N
    assert converged_fx(600.0, 50.0, -10.0) == pytest.approx(-1673.333, abs=1e-3)
    # rolling backwards (reversing) and slowing down: brake and rolling resistance push +:
    #   Fx Re = 100 + 600 - 1.0 x 10 + 12 = 702 Nm, Fx = 2340 N
    assert converged_fx(600.0, -50.0, 10.0) == pytest.approx(2340.0, abs=1e-3)
    # at standstill neither opposes a rotation: Fx Re = 100 Nm
    assert converged_fx(600.0, 0.0, 0.0) == pytest.approx(333.333, abs=1e-3)
    # no brake torque: the paper's eq. 4, Fx Re = 100 + 10 - 12 = 98 Nm
    assert converged_fx(0.0, 50.0, -10.0) == pytest.approx(326.667, abs=1e-3)


@settings(max_examples=60, deadline=None)
@given(brake_nm=st.floats(0.0, 3000.0), w_radps=st.floats(0.5, 200.0),
       dw_radps2=st.floats(-100.0, 100.0), torque_nm=st.floats(-2000.0, 2000.0))
def test_eq4_brake_torque_opposes_the_rotation(brake_nm: float, w_radps: float,
                                               dw_radps2: float, torque_nm: float) -> None:
    """Fx Re = T - sign(w) (T_brake + Fz e) - Iw dw/dt, and mirror-symmetric in reverse."""
    forward = converged_fx(brake_nm, w_radps, dw_radps2, torque_nm)
    expected = (torque_nm - brake_nm - 1.0 * dw_radps2 - 4000.0 * 0.003) / 0.3
    assert forward == pytest.approx(expected, rel=1e-9, abs=1e-6)
    backward = converged_fx(brake_nm, -w_radps, -dw_radps2, -torque_nm)
    assert backward == pytest.approx(-forward, rel=1e-9, abs=1e-6)


# --------------------------------------------------------------------------------------
# The whole step: a braking car that follows the estimator's own model
# --------------------------------------------------------------------------------------

DECEL_MPS2 = 5.0
V0_MPS = 25.0
BRAKE_FROM_S = 1.0
STEPS = 400  # 4 s at 100 Hz: 25 -> 10 m/s


@dataclasses.dataclass
class Braking:
    """Straight-line braking at DECEL_MPS2 from BRAKE_FROM_S, no drive torque, no slip: the
    brake pressure that makes eq. 4, eq. 2-3 and the longitudinal balance (eq. 5) hold
    exactly, with the rear wheels' inertia taken as the front's."""

    v: VehicleParams
    t_s: np.ndarray
    pressure_bar: np.ndarray
    speed_mps: np.ndarray
    ax_mps2: np.ndarray
    fx1_n: np.ndarray
    fxr_n: np.ndarray


def braking(v: VehicleParams) -> Braking:
    assert v.brakes is not None
    t = np.arange(STEPS) * 0.01
    braking_now = t >= BRAKE_FROM_S
    ax = np.where(braking_now, -DECEL_MPS2, 0.0)
    speed = V0_MPS - DECEL_MPS2 * np.maximum(t - BRAKE_FROM_S + 0.01, 0.0)
    re = v.rolling_radius_m.fl
    dw = np.where(braking_now, -DECEL_MPS2 / re, 0.0)  # the backward difference's value
    loads = VerticalLoads(v)
    fz = np.empty((STEPS, 4))
    for k in range(STEPS):
        loads.update(float(ax[k]), 0.0)
        fz[k] = (loads.fz1, loads.fz2, loads.fz3, loads.fz4)
    iw, e = v.wheel_inertia_kgm2, v.rolling_resistance_offset_m
    drag = 0.5 * v.air_density_kgpm3 * v.drag_area_m2 * speed**2
    # per wheel Fx_i = (-g_i p - Iw dw - Fz_i e) / Re; sum = m ax + drag -> p
    g_f, g_r = v.brakes.gain_front_nmpbar, v.brakes.gain_rear_nmpbar
    fixed = (-4.0 * iw * dw - fz.sum(axis=1) * e) / re
    p = np.maximum((fixed - (v.mass_kg * ax + drag)) * re / (2.0 * (g_f + g_r)), 0.0)
    fx1 = (-g_f * p - iw * dw - fz[:, 0] * e) / re
    fxr = (-2.0 * g_r * p - 2.0 * iw * dw - (fz[:, 2] + fz[:, 3]) * e) / re
    return Braking(v, t, p, speed, ax, fx1, fxr)


def run(b: Braking, tu: TuningParams, pressure_valid: bool = True,
        pressure: float | None = None, wheel_speed: float | None = None,
        vehicle: VehicleParams | None = None) -> list[tuple[int, int, int, float, float]]:
    """(valid, input_health, adapt, Fx1, FxR) of every step."""
    v = vehicle or b.v
    est, inp, out = Estimator(v, tu), EstimatorInputs(), EstimatorOutputs()
    loads = VerticalLoads(v)
    re = v.rolling_radius_m.fl
    seen = []
    for k, t in enumerate(b.t_s):
        w = float(b.speed_mps[k]) / re if wheel_speed is None else wheel_speed
        inp.wheel_speed_fl_radps = inp.wheel_speed_fr_radps = w
        inp.wheel_speed_rl_radps = inp.wheel_speed_rr_radps = w
        inp.ax_mps2 = loads.measured_ax(float(b.ax_mps2[k]))  # with the pitch's gravity
        inp.ay_mps2 = inp.yaw_rate_radps = inp.steering_wheel_angle_rad = 0.0
        inp.torque_fl_nm = inp.torque_fr_nm = 0.0
        inp.brake_active = t >= BRAKE_FROM_S
        inp.brake_pressure_bar = float(b.pressure_bar[k]) if pressure is None else pressure
        inp.brake_pressure_valid = pressure_valid
        est.step(float(t), inp, out)
        seen.append((out.valid, out.input_health, out.adapt, out.fx_fl_n, out.fx_rear_n))
    return seen


@pytest.fixture(scope="module")
def car(config: TireforceConfig) -> Braking:
    return braking(config.vehicle)


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_braking_with_pressure_keeps_the_forces_valid_and_true(
        car: Braking, config: TireforceConfig, method: str) -> None:
    """(The kalman method's wheel acceleration is a filter state, which takes 0.3 s to
    settle after this test's step of the deceleration: its Fx1 is checked from then on.)"""
    assert 20.0 < car.pressure_bar[-1] < 30.0  # 5 m/s^2 takes about 25 bar on this car
    tu = dataclasses.replace(config.tuning, method=method)
    seen = run(car, tu)
    warm = round(config.tuning.warmup_s * 100) if method == "rls" else 30
    braked = [k for k, t in enumerate(car.t_s) if t >= BRAKE_FROM_S]
    assert len(braked) > 250
    for k in braked[warm:]:
        valid, health, adapt, fx1, fxr = seen[k]
        assert health == HEALTH_BRAKING  # the switch is reported, nothing is missing
        assert adapt & ADAPT_BRAKE_TORQUE
        assert valid & BRAKED == BRAKED
        # eq. 4 holds exactly here: only the RLS's quarter-sample lag behind the pressure,
        # which follows the drag, is left
        assert fx1 == pytest.approx(car.fx1_n[k], rel=1e-4 if method == "rls" else 2e-3)
    for k in braked[50:]:
        # FxR: the rear brake force known, the rest (rolling resistance, the rear wheels'
        # inertia, which steps in with the brake) by the straight RLS, 0.2 s memory
        fxr = seen[k][4]
        assert fxr == pytest.approx(car.fxr_n[k], abs=0.01 * abs(car.fxr_n[k]))
    assert all(not adapt for _, _, adapt, _, _ in seen[: int(BRAKE_FROM_S * 100)])


@pytest.mark.parametrize("case", ["pressure invalid", "NaN", "negative", "beyond 300 bar",
                                  "switch off", "no gains", "standstill"])
def test_braking_without_a_usable_pressure_flags_what_eq4_feeds(
        car: Braking, config: TireforceConfig, case: str) -> None:
    """The behaviour without the brake model: HEALTH_BRAKING, and Fx1, Fx2, FyF, FyR, FxR
    invalid on every braking step (Fz stays valid)."""
    off = dataclasses.replace(config.tuning, brakes=BrakeTuning(use_pressure=False))
    kwargs: dict[str, object] = {
        "pressure invalid": {"pressure_valid": False},
        "NaN": {"pressure": math.nan},
        "negative": {"pressure": -1.0},
        "beyond 300 bar": {"pressure": 400.0},
        "switch off": {"tu": off},
        "no gains": {"vehicle": dataclasses.replace(car.v, brakes=None)},
        "standstill": {"wheel_speed": 0.0},
    }[case]
    tu = kwargs.pop("tu", config.tuning)
    seen = run(car, tu, **kwargs)  # type: ignore[arg-type]
    first = int(BRAKE_FROM_S * 100)
    for valid, health, adapt, _, _ in seen[first:]:
        assert health & HEALTH_BRAKING
        assert not valid & BRAKED
        assert not adapt & ADAPT_BRAKE_TORQUE
        assert valid & VALID_FZ
    assert seen[first - 1][0] & BRAKED == BRAKED  # valid up to the brake


def test_the_switch_off_is_the_estimator_without_brake_gains(
        car: Braking, config: TireforceConfig) -> None:
    """Switch off == a vehicle file without ``brakes:`` (the estimator before issue 8), step
    for step; and without braking the brake model changes nothing."""
    off = dataclasses.replace(config.tuning, brakes=BrakeTuning(use_pressure=False))
    no_gains = dataclasses.replace(car.v, brakes=None)
    assert run(car, off) == run(car, config.tuning, vehicle=no_gains)
    rolling = dataclasses.replace(car, ax_mps2=np.zeros(STEPS),
                                  speed_mps=np.full(STEPS, V0_MPS))
    cruise_on = run(rolling, config.tuning, pressure=0.0)[: int(BRAKE_FROM_S * 100)]
    cruise_off = run(rolling, off, pressure=0.0)[: int(BRAKE_FROM_S * 100)]
    assert cruise_on == cruise_off and cruise_on[-1][0] & BRAKED == BRAKED


# --------------------------------------------------------------------------------------
# Simulated braking through the CAN frames
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def braking_sim(config: TireforceConfig):  # type: ignore[no-untyped-def]
    return simulate("straight_braking", config, seed=0)


def _valid_while_braking(config: TireforceConfig, sim, bit: int) -> float:  # type: ignore[no-untyped-def]
    run_ = run_case(config, sim, NOMINAL_CASE, load_estimates_db(config), config)
    braking_now = (run_.t_s > 2.5) & (run_.t_s < 5.5)  # full braking (about 28 bar)
    return float(np.mean((run_.valid[braking_now] & bit) != 0))


def test_simulated_braking_is_valid_with_the_pressure(config: TireforceConfig,
                                                      braking_sim) -> None:  # type: ignore[no-untyped-def]
    assert _valid_while_braking(config, braking_sim, VALID_FX_FRONT) == 1.0
    assert _valid_while_braking(config, braking_sim, VALID_FX_REAR) == 1.0


def test_simulated_braking_with_a_profile_without_pressure_is_invalid(
        config: TireforceConfig, braking_sim, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    data = yaml.safe_load((REPO / "config" / "profiles" / "reference.yaml").read_text())
    del data["inputs"]["brake_pressure_bar"]
    data["dbc"] = str(REPO / "dbc" / "tireforce_inputs.dbc")
    profile = tmp_path / "no_pressure.yaml"
    profile.write_text(yaml.safe_dump(data))
    no_pressure = dataclasses.replace(config, profile_path=profile)
    assert _valid_while_braking(no_pressure, braking_sim, VALID_FX_FRONT) == 0.0
    assert _valid_while_braking(no_pressure, braking_sim, VALID_FY_AXLE) == 0.0
    assert _valid_while_braking(no_pressure, braking_sim, VALID_FX_REAR) == 0.0


# --------------------------------------------------------------------------------------
# Configuration and the simulator's gains
# --------------------------------------------------------------------------------------


def test_brake_sections_are_optional(config: TireforceConfig) -> None:
    assert hand_vehicle().brakes is None
    data = shipped_tuning_data()
    assert data["brakes"] == {"use_pressure": True}
    del data["brakes"]
    assert parse_tuning(data, "old tuning").brakes == BrakeTuning(use_pressure=True)
    assert config.tuning.brakes.use_pressure
    assert tuning(brakes={"use_pressure": False}).brakes.use_pressure is False


def test_the_reference_vehicles_have_the_simulated_cars_brakes(config: TireforceConfig) -> None:
    """The true car's defaults (the simulator's) and the shipped files agree."""
    from tireforce.config import load_config

    engine = load_config(REPO / "config" / "tireforce_engine.yaml").vehicle
    defaults = SimVehicleParams()
    for v in (config.vehicle, engine):
        assert v.brakes == BrakeGains(defaults.brake_gain_front_nmpbar,
                                      defaults.brake_gain_rear_nmpbar)


def test_the_simulator_takes_the_vehicle_files_brake_gains() -> None:
    v = hand_vehicle(brakes={"gain_front_nmpbar": 41.0, "gain_rear_nmpbar": 17.0})
    sim = sim_vehicle_params(v)
    assert (sim.brake_gain_front_nmpbar, sim.brake_gain_rear_nmpbar) == (41.0, 17.0)
    plain = sim_vehicle_params(hand_vehicle())  # no brakes section: the defaults' gains
    defaults = SimVehicleParams()
    assert (plain.brake_gain_front_nmpbar, plain.brake_gain_rear_nmpbar) == (
        defaults.brake_gain_front_nmpbar, defaults.brake_gain_rear_nmpbar)


def test_a_vehicle_with_brakes_survives_the_mapping_form() -> None:
    """Perturbed cases rebuild the vehicle from its mapping form: the gains stay."""
    from tireforce.config import parse_vehicle

    v = hand_vehicle(brakes={"gain_front_nmpbar": 41.0, "gain_rear_nmpbar": 17.0})
    assert parse_vehicle(vehicle_mapping(v), "again") == v
    assert parse_vehicle(vehicle_mapping(hand_vehicle()), "again").brakes is None

