"""The ``kalman`` method through the estimator: hand-worked cases of its parts (the dynamic
roll, the torque's alignment, eq. 4 with the filtered wheel acceleration, the axle-force
algebra), convergence on the synthetic manoeuvres that follow the estimator's own model,
and its behaviour at gaps, NaN and restarts."""

from __future__ import annotations

import dataclasses
import math

import pytest

from conftest import hand_vehicle, tuning
from tireforce.config import GRAVITY_MPS2, TireforceConfig, TuningParams, VehicleParams
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.kalman import KalmanPlanar
from tireforce.estimator.kalman_wheels import KalmanWheelForces
from tireforce.estimator.outputs import (
    MODE_COMBINED,
    VALID_FX_FRONT,
    VALID_FX_REAR,
    VALID_FY_AXLE,
    VALID_FZ,
)
from tireforce.estimator.roll import DynamicVerticalLoads
from tireforce.estimator.vertical import VerticalLoads
from tireforce.synthetic import (
    TRUTH_COLUMNS,
    SyntheticRun,
    steady_circle,
    straight_acceleration,
    synthesize,
)


def kalman(tu: TuningParams, **changes: object) -> TuningParams:
    return dataclasses.replace(tu, method="kalman",
                               kalman=dataclasses.replace(tu.kalman, **changes))


def replay(v: VehicleParams, tu: TuningParams, syn: SyntheticRun,
           last: int | None = None) -> tuple[Estimator, EstimatorOutputs]:
    est, inp, out = Estimator(v, tu), EstimatorInputs(), EstimatorOutputs()
    n = len(syn.t_s) if last is None else last + 1
    for k in range(n):
        syn.fill(k, inp)
        est.step(float(syn.t_s[k]), inp, out)
    return est, out


def test_the_method_is_selected_by_the_tuning(config: TireforceConfig) -> None:
    est = Estimator(config.vehicle, kalman(config.tuning))
    assert isinstance(est.planar, KalmanPlanar)
    assert isinstance(est.wheels, KalmanWheelForces)
    assert isinstance(est.vertical, DynamicVerticalLoads)  # the vehicle has a roll damping
    rls = Estimator(config.vehicle, dataclasses.replace(config.tuning, method="rls"))
    assert type(rls.vertical) is VerticalLoads
    no_damping = dataclasses.replace(config.vehicle, roll_damping_nmsprad=None)
    assert type(Estimator(no_damping, kalman(config.tuning)).vertical) is VerticalLoads


# --- dynamic roll --------------------------------------------------------------------


def test_the_roll_model_settles_on_eq1s_steady_state(config: TireforceConfig) -> None:
    """Held at a constant reading, the roll model comes to rest at c phi = m h' ay_meas
    exactly, which is eq. 1's steady state to first order in phi (eq. 1 takes the gravity
    moment as m g h' phi, the body's is m g h' sin phi and the lateral force's m ay h' cos
    phi): at 6.5 m/s^2 (3.3 deg) the roll angle, ay and the loads agree to 0.2 %."""
    v = config.vehicle
    dyn, ss = DynamicVerticalLoads(v, 0.01), VerticalLoads(v)
    ay_meas = 6.5
    ay_ss = ss.correct_ay(ay_meas)
    ss.update(0.5, ay_ss)
    dyn.correct_ay(0.0)  # from rest at 0
    for _ in range(1000):  # 10 s, the roll mode's time constant is about 0.1 s
        ay = dyn.correct_ay(ay_meas)
    dyn.update(0.5, ay)
    c = v.roll_stiffness_front_nmprad + v.roll_stiffness_rear_nmprad
    assert c * dyn.phi == pytest.approx(v.mass_kg * v.cog_above_roll_axis_m * ay_meas,
                                        rel=1e-9)
    assert dyn.phi_rate == pytest.approx(0.0, abs=1e-12)
    assert dyn.phi == pytest.approx(ss.roll_gain_radpmps2 * ay_ss, rel=2e-3)
    assert ay == pytest.approx(ay_ss, rel=2e-3)
    for wheel in ("fz1", "fz2", "fz3", "fz4"):
        assert getattr(dyn, wheel) == pytest.approx(getattr(ss, wheel), rel=2e-3)


def test_the_roll_models_step_response_has_its_damping_ratio(
        config: TireforceConfig) -> None:
    """A step of the reading: the overshoot of phi is exp(-zeta pi / sqrt(1 - zeta^2)) with
    zeta = d / (2 sqrt(c Ixx)), c = c_f + c_r (the reading holds the gravity term); the
    period of the oscillation 2 pi / (omega_n sqrt(1 - zeta^2))."""
    v = config.vehicle
    dyn = DynamicVerticalLoads(v, 0.001)
    c = v.roll_stiffness_front_nmprad + v.roll_stiffness_rear_nmprad
    ixx = v.roll_inertia_used_kgm2
    assert v.roll_damping_nmsprad is not None
    zeta = v.roll_damping_nmsprad / (2.0 * math.sqrt(c * ixx))
    final = v.mass_kg * v.cog_above_roll_axis_m * 1.0 / c  # c phi = m h' ay_meas
    dyn.correct_ay(0.0)
    phis = []
    for _ in range(3000):
        dyn.correct_ay(1.0)
        phis.append(dyn.phi)
    peak = max(phis)
    assert peak / final - 1.0 == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(
        1.0 - zeta * zeta)), rel=1e-3)
    t_peak = (phis.index(peak) + 1) * 0.001
    omega_d = math.sqrt(c / ixx) * math.sqrt(1.0 - zeta * zeta)
    assert t_peak == pytest.approx(math.pi / omega_d, abs=0.0015)


def test_the_roll_model_follows_the_simulators_body(config: TireforceConfig) -> None:
    """On the simulator's damped sine without noise (its body rolls by the same equation,
    with the vehicle file's roll inertia and damping), the model's roll angle is within 2 %
    of the body's peak roll at every step, where the steady-state roll is 10-20 % off."""
    import numpy as np

    from tireforce.sim import simulate
    from tireforce.sim.sensors import CHASSIS_LATENCY_S

    sim = simulate("damped_sine", config, seed=0, noise="none")
    rec = sim.record
    steady = VerticalLoads(config.vehicle)
    dyn = DynamicVerticalLoads(config.vehicle, rec.step_s)
    imu_ay = rec.data["f_y"] * np.cos(rec.data["phi"]) + rec.data["f_z"] * np.sin(
        rec.data["phi"])  # what the body-fixed accelerometer reads
    dyn.correct_ay(float(imu_ay[0]))
    err_dyn, err_ss = [], []
    for k in range(1, len(imu_ay)):
        ay = dyn.correct_ay(float(imu_ay[k]))
        phi_true = float(rec.data["phi"][k])
        err_dyn.append(dyn.phi - phi_true)
        err_ss.append(steady.roll_angle(steady.correct_ay(float(imu_ay[k]))) - phi_true)
        assert math.isfinite(ay)
    peak = float(np.max(np.abs(rec.data["phi"])))
    assert max(abs(e) for e in err_dyn) < 0.02 * peak
    assert max(abs(e) for e in err_ss) > 0.1 * peak
    assert CHASSIS_LATENCY_S > 0.0  # the truth's time base (not needed here: same record)


# --- the drive torque at the time it acts -------------------------------------------


def _wheels(delay_s: float, half_width: int) -> KalmanWheelForces:
    v = hand_vehicle(drive={"torque_delay_s": delay_s})
    return KalmanWheelForces(v, kalman(tuning(), torque_window_half_width=half_width),
                             round(delay_s / 0.01))


def test_the_torque_is_interpolated_at_the_time_it_acts() -> None:
    """Torque samples of a ramp T = 100 + 1000 t (Nm) stamped 9 ms before each step, the
    delay 70 ms: the torque used at step t is the ramp's value at t - 0.07 exactly (a
    window of a ramp averages to its centre), not the sample 7 steps back (9 ms older)."""
    for half_width in (0, 2):
        w = _wheels(0.07, half_width)
        for k in range(40):
            t = k * 0.01
            stamp = t - 0.009
            ok = w.wheel_torques(100.0 + 1000.0 * stamp, 50.0 + 1000.0 * stamp, 0.0, 1, True,
                                 t, stamp)
        assert ok
        assert w.torque_fl_nm == pytest.approx(100.0 + 1000.0 * (t - 0.07), abs=1e-9)
        assert w.torque_fr_nm == pytest.approx(50.0 + 1000.0 * (t - 0.07), abs=1e-9)


def test_the_torque_window_averages_noise_without_a_lag() -> None:
    """An alternating +-a sequence (the worst white noise): over 2 n + 1 samples its average
    is a / (2 n + 1); without a delay there is no newer sample, so no window."""
    w = _wheels(0.07, 2)
    for k in range(40):
        w.wheel_torques(100.0 + (5.0 if k % 2 else -5.0), 0.0, 0.0, 1, True, k * 0.01,
                        k * 0.01)
    assert abs(w.torque_fl_nm - 100.0) == pytest.approx(1.0)  # 5 / 5
    assert w.tq_samples == 5.0
    w = _wheels(0.0, 2)
    for k in range(40):
        w.wheel_torques(100.0 + k, 0.0, 0.0, 1, True, k * 0.01, k * 0.01)
    assert w.torque_fl_nm == pytest.approx(139.0)  # the newest sample
    assert w.tq_samples == 1.0


def test_an_invalid_torque_sample_invalidates_the_window_it_is_in() -> None:
    w = _wheels(0.07, 2)
    oks = []
    for k in range(60):
        oks.append(w.wheel_torques(100.0, 100.0, 0.0, 1, k != 30, k * 0.01, k * 0.01))
    # the sample of step 30 acts at step 37; the window of +-2 spans steps 35..39
    assert [k for k, ok in enumerate(oks) if not ok and k > 10] == [35, 36, 37, 38, 39]


def test_eq4_with_the_filtered_wheel_acceleration_by_hand() -> None:
    """A wheel accelerating at a constant 5 rad/s^2 under 300 Nm: Fx = (T - Iw dw/dt -
    Fz e) / Re, with dw/dt the filter's, exact on the ramp."""
    w = _wheels(0.0, 0)
    v = hand_vehicle()
    for k in range(600):
        t = k * 0.01
        w.wheel_torques(300.0, 300.0, 0.0, 1, True, t, t)
        omega = 50.0 + 5.0 * t
        ok = w.update(omega, omega, 5.0, 5.0, 3000.0, 3200.0, 0.0, t, t)
    assert ok
    iw, e, re = v.wheel_inertia_kgm2, v.rolling_resistance_offset_m, v.rolling_radius_m.fl
    assert w.fx_fl_n == pytest.approx((300.0 - iw * 5.0 - 3000.0 * e) / re, rel=1e-9)
    assert w.fx_fr_n == pytest.approx((300.0 - iw * 5.0 - 3200.0 * e) / re, rel=1e-9)


# --- the axle forces ------------------------------------------------------------------


def test_the_axle_forces_from_s_and_m_by_hand() -> None:
    """Given FyF, FyR and the front drive forces, eq. 6 and 7 give ay and dr/dt; fed as a
    constant ay and a yaw rate ramping at dr/dt, the filters return FyF and FyR exactly."""
    v = hand_vehicle()
    tu = kalman(tuning(), predict_to_step=False)
    p = KalmanPlanar(v, tu)
    fyf, fyr, fx1, fx2, d = 3000.0, 2000.0, 150.0, 250.0, 0.04
    fz1, fz2 = 2400.0, 3100.0
    m, iz, lf, lr = v.mass_kg, v.yaw_inertia_kgm2, v.cog_to_front_axle_m, v.cog_to_rear_axle_m
    hs = 0.5 * v.track_front_m
    k = (fz1 - fz2) / (fz1 + fz2)  # eq. 8
    ay = (fyf * math.cos(d) + fyr + (fx1 + fx2) * math.sin(d)) / m  # eq. 6
    m_rr = 12.0
    yaw_acc = (fyf * lf * math.cos(d) + k * fyf * hs * math.sin(d) - fyr * lr  # eq. 7
               + (fx1 + fx2) * lf * math.sin(d) + (fx2 - fx1) * hs * math.cos(d) + m_rr) / iz
    for j in range(3000):
        t = j * 0.01
        p.update(t, 0.0, ay, yaw_acc, 0.6, d, 20.0, fx1, fx2, fz1, fz2, m_rr, 0.0,
                 0.1 + yaw_acc * t, t, t)
    assert p.valid
    assert p.mode == MODE_COMBINED
    assert p.fyf == pytest.approx(fyf, rel=1e-6)
    assert p.fyr == pytest.approx(fyr, rel=1e-6)
    assert p.std_fyf > 0.0 and p.std_fyr > 0.0


def _assert_within(out: EstimatorOutputs, syn: SyntheticRun, k: int, rel: float,
                   floor_n: float) -> None:
    for column in TRUTH_COLUMNS:
        truth = float(syn.truth[column][k])
        got = getattr(out, column + "_n")
        assert abs(got - truth) <= rel * max(abs(truth), floor_n), (column, got, truth)


@pytest.mark.parametrize(("roll", "rel"), [("steady", 1e-4), ("dynamic", 3e-3)])
def test_steady_state_cornering_converges(config: TireforceConfig, roll: str,
                                          rel: float) -> None:
    """The synthetic steady circle (R = 100 m at 0.6 g, 30/70 drive split), which follows
    the estimator's own model: with eq. 1's steady roll, every force to 1e-4 (the filters'
    steady state is exact on constant signals and ramps; the tyre model, fitted on the
    run-in, still pulls dr/dt by a few 1e-4 rad/s^2 at 8 s); with the dynamic roll, whose
    steady state is eq. 1's to first order only (test_the_roll_model_settles_...), to
    0.3 %."""
    v = config.vehicle
    if roll == "steady":
        v = dataclasses.replace(v, roll_damping_nmsprad=None)
    syn = synthesize(v, config.tuning.sample_rate_hz, steady_circle())
    _, out = replay(v, kalman(config.tuning), syn)
    assert out.mode == MODE_COMBINED
    assert out.valid & (VALID_FX_FRONT | VALID_FY_AXLE | VALID_FX_REAR | VALID_FZ) == (
        VALID_FX_FRONT | VALID_FY_AXLE | VALID_FX_REAR | VALID_FZ)
    _assert_within(out, syn, len(syn.t_s) - 1, rel, 200.0)  # FxR (-62 N) within 0.02 N
    assert out.fy_front_n + out.fy_rear_n == pytest.approx(
        v.mass_kg * 0.6 * GRAVITY_MPS2, rel=0.01)


def test_straight_acceleration_converges(config: TireforceConfig) -> None:
    """1.5 m/s^2 from 15 m/s: within 0.5 % of each force, or of 0.1 m g for the small ones
    (the RLS's bound; the filters follow the ramps without its lag)."""
    syn = synthesize(config.vehicle, config.tuning.sample_rate_hz, straight_acceleration())
    _, out = replay(config.vehicle, kalman(config.tuning), syn)
    assert out.valid & (VALID_FX_FRONT | VALID_FY_AXLE | VALID_FX_REAR | VALID_FZ) == (
        VALID_FX_FRONT | VALID_FY_AXLE | VALID_FX_REAR | VALID_FZ)
    _assert_within(out, syn, len(syn.t_s) - 1, 0.005, 0.1 * config.vehicle.mass_kg * 9.81)


def test_a_gap_restarts_the_filters_and_the_warm_up(config: TireforceConfig) -> None:
    """A yaw-rate dropout of 0.2 s in the circle: the axle forces are invalid through it and
    for the warm-up after it, then back to the truth; nothing non-finite is published."""
    syn = synthesize(config.vehicle, 100.0, steady_circle(duration_s=20.0))
    est, inp, out = Estimator(config.vehicle, kalman(config.tuning)), EstimatorInputs(), (
        EstimatorOutputs())
    valid = []
    for k in range(len(syn.t_s)):
        syn.fill(k, inp)
        if 1500 <= k < 1520:
            inp.yaw_rate_valid = False
        if 1510 <= k < 1515:
            inp.yaw_rate_radps = math.nan
        est.step(float(syn.t_s[k]), inp, out)
        assert all(math.isfinite(getattr(out, c + "_n")) for c in TRUTH_COLUMNS)
        valid.append(bool(out.valid & VALID_FY_AXLE))
    assert not any(valid[1500:1520])
    warm = round(config.tuning.warmup_s * 100)
    assert not any(valid[1520:1520 + warm - 1]) and all(valid[1520 + warm:1540])
    assert valid[1499]
    _assert_within(out, syn, len(syn.t_s) - 1, 3e-3, 1.0)
    assert est.rls_resets == 0
