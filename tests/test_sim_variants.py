"""The simulator's variants: the second tyre set, the soft compact car, the scenarios added
for issue 12 (cruise with small steering, fast damped sine, quick lane change at 20 m/s)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import CONFIG, REPO, hand_vehicle
from tireforce.config import check_file, load_config
from tireforce.params import GRAVITY_MPS2, TireforceConfig
from tireforce.sim import DEFAULT_TIRE, LIBRARY, TIRES
from tireforce.sim.model import (
    PHI,
    Forces,
    Inputs,
    SimVehicleParams,
    VehicleModel,
    sim_vehicle_params,
)
from tireforce.sim.powertrain import PowertrainParams
from tireforce.sim.run import run_dynamics
from tireforce.sim.tire import TireParams, tire_forces
from tireforce.validation.metrics import estimate_lag_s

SOFT = REPO / "config" / "compact_soft.yaml"
COMPACT = TIRES["compact_205_60r15"]
TOURING = TIRES[DEFAULT_TIRE]


# --- the tyres ----------------------------------------------------------------------------

def test_the_default_tyre_is_the_one_before_there_were_two() -> None:
    assert TireParams() == TOURING
    assert SimVehicleParams().tire == TOURING


def _cornering_stiffness(p: TireParams) -> float:
    return p.k_alpha * p.nominal_load_n * math.sin(2.0 * math.atan(1.0 / p.k_alpha_load))


def test_the_compact_tyre_is_softer_in_cornering() -> None:
    """At Fz0 = 4000 N: 15.32 * 4000 * sin(2 atan(1 / 1.715)) = 53.3 kN/rad against the
    touring tyre's 18 * 4000 * sin(2 atan(1 / 1.6)) = 64.7 kN/rad."""
    compact, touring = _cornering_stiffness(COMPACT), _cornering_stiffness(TOURING)
    assert compact == pytest.approx(53_330.0, rel=1e-3)
    assert touring == pytest.approx(64_720.0, rel=1e-3)
    for p, k in ((COMPACT, compact), (TOURING, touring)):
        assert tire_forces(p, 4000.0, 0.0, 1e-5, 1.0)[1] == pytest.approx(-k * 1e-5, rel=1e-5)
    assert tire_forces(COMPACT, 4000.0, 1e-5, 0.0, 1.0)[0] == pytest.approx(
        21.69 * 4000.0 * 1e-5, rel=1e-5)


def _peaks(p: TireParams, fz: float, mu: float = 1.0) -> tuple[float, float]:
    slips = np.linspace(0.0, 0.6, 1201)
    return (max(tire_forces(p, fz, k, 0.0, mu)[0] for k in slips),
            max(abs(tire_forces(p, fz, 0.0, a, mu)[1]) for a in slips))


@pytest.mark.parametrize("fz", [2000.0, 4000.0, 7000.0])
def test_the_compact_tyres_peaks_and_load_sensitivity(fz: float) -> None:
    """Peak = scale x mu_road x (1 + s dfz) x Fz: x 1.042, y 0.879, s = -0.0645 (touring:
    1, 1, -0.08): less lateral grip, more longitudinal, less loss with load."""
    dfz = (fz - 4000.0) / 4000.0
    px, py = _peaks(COMPACT, fz)
    assert px == pytest.approx(1.042 * (1.0 - 0.0645 * dfz) * fz, rel=2e-3)
    assert py == pytest.approx(0.879 * (1.0 - 0.0645 * dfz) * fz, rel=2e-3)
    tx, ty = _peaks(TOURING, fz)
    assert ty == pytest.approx((1.0 - 0.08 * dfz) * fz, rel=2e-3)
    assert tx == pytest.approx(ty, rel=2e-3)
    assert py < ty


def test_the_compact_tyres_combined_slip_weighting_by_hand() -> None:
    """Fy(kappa, alpha) / Fy(0, alpha) = cos(C atan(B k - E (B k - atan(B k)))), B = r_by1
    cos(atan(r_by2 alpha)): with C = 1.059, E = 0.315 the compact tyre's, with C = 1, E = 0
    the touring tyre's cos(atan(B k))."""
    kappa, alpha = 0.05, 0.05
    for p in (COMPACT, TOURING):
        b = p.r_by1 * math.cos(math.atan(p.r_by2 * alpha))
        bk = b * kappa
        g = math.cos(p.r_cy1 * math.atan(bk - p.r_ey1 * (bk - math.atan(bk))))
        ratio = tire_forces(p, 4000.0, kappa, alpha, 1.0)[1] / tire_forces(
            p, 4000.0, 0.0, alpha, 1.0)[1]
        assert ratio == pytest.approx(g, rel=1e-12)
    b = TOURING.r_by1 * math.cos(math.atan(TOURING.r_by2 * alpha))
    assert tire_forces(TOURING, 4000.0, kappa, alpha, 1.0)[1] / tire_forces(
        TOURING, 4000.0, 0.0, alpha, 1.0)[1] == pytest.approx(math.cos(math.atan(b * kappa)))
    compact = tire_forces(COMPACT, 4000.0, kappa, alpha, 1.0)[1] / tire_forces(
        COMPACT, 4000.0, 0.0, alpha, 1.0)[1]
    # compact: B = 10.62 cos(atan(0.391)) = 9.891, B k = 0.4945, atan 0.4592, with E 0.4834,
    # atan 0.4503, x C 0.4769: cos = 0.8884; touring: B k = 0.4642, cos(atan 0.4642) = 0.9070
    assert compact == pytest.approx(0.8884, abs=1e-4)
    assert tire_forces(TOURING, 4000.0, kappa, alpha, 1.0)[1] / tire_forces(
        TOURING, 4000.0, 0.0, alpha, 1.0)[1] == pytest.approx(0.9070, abs=1e-4)


@settings(max_examples=150, deadline=None)
@given(fz=st.floats(200.0, 12000.0), kappa=st.floats(-1.0, 1.0), alpha=st.floats(-0.8, 0.8),
       mu=st.floats(0.1, 1.3))
def test_the_compact_tyre_is_bounded_odd_and_reduced_by_combined_slip(
        fz: float, kappa: float, alpha: float, mu: float) -> None:
    p = COMPACT
    fx, fy = tire_forces(p, fz, kappa, alpha, mu)
    d = mu * (1.0 + p.mu_load_sensitivity * (fz - p.nominal_load_n) / p.nominal_load_n) * fz
    assert abs(fx) <= p.mu_x_scale * d * (1 + 1e-12)
    assert abs(fy) <= p.mu_y_scale * d * (1 + 1e-12)
    assert tire_forces(p, fz, -kappa, -alpha, mu) == pytest.approx((-fx, -fy), abs=1e-9)
    assert abs(fx) <= abs(tire_forces(p, fz, kappa, 0.0, mu)[0]) + 1e-9
    assert abs(fy) <= abs(tire_forces(p, fz, 0.0, alpha, mu)[1]) + 1e-9


# --- the soft compact car -----------------------------------------------------------------

@pytest.fixture(scope="module")
def soft() -> TireforceConfig:
    return load_config(SOFT)


def test_the_soft_car_passes_check_config_with_the_reference_profile(soft) -> None:  # type: ignore[no-untyped-def]
    assert check_file(SOFT) == "top-level configuration"
    reference = load_config(CONFIG)
    assert soft.profile_path == reference.profile_path
    assert soft.tuning == reference.tuning
    v = soft.vehicle
    assert v.mass_kg == 1230.0
    assert v.roll_inertia_kgm2 == 420.0 and v.roll_damping_nmsprad == 2278.0
    # roll gradient m g h' / (c_f + c_r - m g h') = 9.0 deg/g (the file's arithmetic)
    gradient = v.mass_kg * GRAVITY_MPS2 * v.cog_above_roll_axis_m / v.roll_stiffness_net_nmprad
    assert math.degrees(gradient) == pytest.approx(9.0, abs=0.05)
    zeta = v.roll_damping_nmsprad / (2.0 * math.sqrt(v.roll_stiffness_net_nmprad * 420.0))
    assert zeta == pytest.approx(0.30, abs=0.005)


def test_the_simulator_takes_the_vehicle_files_roll_and_pitch(soft) -> None:  # type: ignore[no-untyped-def]
    """The reference car gets the defaults exactly (its frames are unchanged); the soft car
    its file's roll inertia, damping and pitch stiffness, and Iyy = 2500 m L^2 /
    (1600 kg * 2.78^2 m^2) = 1683 kg m^2."""
    reference = sim_vehicle_params(load_config(CONFIG).vehicle)
    assert dataclasses.replace(reference, roll_damping_ratio=0.35) == dataclasses.replace(
        SimVehicleParams(), brake_gain_front_nmpbar=30.0, brake_gain_rear_nmpbar=20.0)
    assert reference.pitch_inertia_kgm2 == 2500.0 and reference.pitch_stiffness_nmprad == 320000.0
    s = sim_vehicle_params(soft.vehicle, COMPACT)
    assert s.roll_inertia_kgm2 == 420.0
    assert s.roll_damping_ratio == pytest.approx(0.30, abs=0.005)
    assert s.pitch_stiffness_nmprad == 189500.0
    assert s.pitch_inertia_kgm2 == pytest.approx(2500.0 * 1230.0 * 2.60**2 / (1600.0 * 2.78**2))
    assert s.tire is COMPACT
    assert (s.brake_gain_front_nmpbar, s.brake_gain_rear_nmpbar) == (22.7, 10.4)


def test_the_soft_cars_steady_state_roll_gradient(soft) -> None:  # type: ignore[no-untyped-def]
    """In a steady corner (6 s settled at 20 m/s) the simulated body rolls >= 8 deg/g
    (the file's 9.0 deg/g)."""
    v = soft.vehicle
    model = VehicleModel(v, sim_vehicle_params(v))
    s = model.initial_state(20.0)
    u = Inputs(road_wheel_angle_rad=math.radians(1.5), axle_torque_nm=150.0)
    out = Forces()
    for _ in range(6000):
        s = model.step(s, u, 1e-3, out)
    ay = out.specific_force[1]
    assert ay > 2.0
    gradient = math.degrees(s[PHI]) / ay * GRAVITY_MPS2
    assert gradient >= 8.0
    assert gradient == pytest.approx(9.0, abs=0.1)


def test_the_soft_cars_roll_lags_and_overshoots_ay(soft) -> None:  # type: ignore[no-untyped-def]
    """On the fast damped sine (0.7 Hz; the first 6 s) the roll angle lags ay by the
    cross-correlation: about 2 zeta / omega_n = 2 * 0.30 / 9.04 rad/s = 66 ms at low
    frequency (measured 87 ms), and its peak exceeds the steady-state K ay's (K = 9.0 deg/g)
    by over 10 % (measured 20 %)."""
    v = soft.vehicle
    sc = dataclasses.replace(LIBRARY["fast_damped_sine"], duration_s=6.0)
    rec = run_dynamics(sc, v, sim_vehicle_params(v), PowertrainParams())
    phi, ay = rec.data["phi"][::10], rec.data["f_y"][::10]
    lag = estimate_lag_s(phi, ay, np.ones(phi.size, dtype=bool), 0.01)
    assert 0.06 <= lag <= 0.12
    k = v.mass_kg * v.cog_above_roll_axis_m / v.roll_stiffness_net_nmprad
    assert float(np.max(np.abs(phi))) > 1.10 * float(np.max(np.abs(k * ay)))


# --- the scenarios of issue 12 --------------------------------------------------------------

@pytest.mark.parametrize(("name", "peak_deg", "ay_peak", "ay_rms"), [
    ("cruise_gentle_steering", (4.0, 6.5), (0.4, 1.2), (0.15, 0.6)),
    ("cruise_small_steering", (8.0, 13.0), (0.9, 2.2), (0.5, 1.1)),
])
def test_the_cruises_with_small_steering(name: str, peak_deg: tuple[float, float],
                                         ay_peak: tuple[float, float],
                                         ay_rms: tuple[float, float]) -> None:
    """25 m/s, three steering-wheel sines of 3, 2 and 1.5 deg (twice that for the small
    steering) faded in over 1-3 s; on the reference car ay of a few tenths (gentle) or about
    0.8 m/s^2 RMS (small), the first 15 s."""
    sc = LIBRARY[name]
    assert sc.initial_speed_mps == 25.0 and sc.duration_s == 30.0
    assert sc.steering_wheel_deg is not None
    steer = np.array([sc.steering_wheel_deg(t) for t in np.arange(0.0, 30.0, 0.01)])
    assert np.all(steer[:100] == 0.0)
    assert peak_deg[0] < float(np.max(np.abs(steer))) <= peak_deg[1]
    short = dataclasses.replace(sc, duration_s=15.0)
    rec = run_dynamics(short, load_config(CONFIG).vehicle, SimVehicleParams(),
                       PowertrainParams(), 2e-3)
    ay = rec.data["f_y"]
    assert ay_peak[0] < float(np.max(np.abs(ay))) < ay_peak[1]
    assert ay_rms[0] < float(np.sqrt(np.mean(ay[1500:] ** 2))) < ay_rms[1]
    assert rec.data["vx"][-1] == pytest.approx(25.0, abs=0.1)


def test_the_fast_damped_sine_is_at_0_7_hz_and_25_mps() -> None:
    sc = LIBRARY["fast_damped_sine"]
    assert sc.initial_speed_mps == 25.0 and sc.steering_wheel_deg is not None
    half = 0.5 / 0.7  # the steering's zero crossings, from its start at 2 s
    for k in range(1, 6):
        assert sc.steering_wheel_deg(2.0 + k * half) == pytest.approx(0.0, abs=1e-9)
    quarter = 2.0 + 0.25 / 0.7
    assert sc.steering_wheel_deg(quarter) == pytest.approx(60.0 * math.exp(-0.5 * 0.25 / 0.7))
    assert sc.steering_wheel_deg(2.0) == 0.0


def test_the_quick_lane_change_at_20_mps() -> None:
    sc = LIBRARY["lane_change_20"]
    assert sc.initial_speed_mps == 20.0 and sc.steering_wheel_deg is not None
    assert sc.steering_wheel_deg(2.0 + 2.5 / 4) == pytest.approx(50.0)
    assert sc.steering_wheel_deg(2.0 + 3 * 2.5 / 4) == pytest.approx(-50.0)
    assert sc.steering_wheel_deg(4.6) == 0.0  # one sine only
    # faster than lane_change (60 deg over 3 s at 22.2 m/s)
    assert LIBRARY["lane_change"].initial_speed_mps == 22.2


def test_a_roll_damping_without_a_roll_inertia_is_of_the_estimators_inertia() -> None:
    """The hand vehicle (1000 kg, h' 0.4 m, s 1.5 m): Ixx = m ((s / 4)^2 + h'^2) = 1000 *
    (0.140625 + 0.16) = 300.6 kg m^2, config.py's estimate; d = 2 zeta sqrt(c_net Ixx)."""
    v = hand_vehicle(roll_damping_nmsprad=2000.0)
    s = sim_vehicle_params(v)
    assert s.roll_inertia_kgm2 == pytest.approx(300.625)
    assert s.roll_damping_ratio == pytest.approx(
        2000.0 / (2.0 * math.sqrt(v.roll_stiffness_net_nmprad * 300.625)))
    assert sim_vehicle_params(hand_vehicle()).roll_inertia_kgm2 == 550.0  # neither key
