"""Built-in synthetic manoeuvres whose true tire forces are known.

A manoeuvre prescribes the speed v(t) and the path curvature kappa(t) of a car driving with
zero sideslip; from them this module derives, at the estimator's sample times, the sensor
signals and the tire forces that produce them *exactly* under the estimator's own model
(two-track balances eq. 5-7 including the rear Fx4 - Fx3 term the estimator neglects,
steady-state load transfer eq. 1-3, the eq. 8 left/right split, wheel dynamics eq. 4 with
the same backward differences the estimator takes). The estimator must converge to these
forces: this is the check of its algebra, and the demo. Validation against a richer
simulator (transient load transfer, tyre model, noise) is a different thing.

Per sample, the unknowns FyF, FyR and the drive torque T solve the linear balances eq.
5-7, with T on the axles by the vehicle's drive (front-wheel drive: all on the front axle;
rear-wheel drive: all on the rear; all-wheel drive: ``front_share`` q on the front, 1 - q on
the rear), each axle's share split left/right by the manoeuvre's (or the engine's, or the
axle source's) split, each driven Fx_i = (T_i - Fz_i e - Iw dw_i/dt) / Re_i affine in T (eq.
4, the rear wheels with their own Iw), and the undriven wheels free rolling, Fx_i = -(Fz_i e
+ Iw dw_i/dt) / Re_i.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tireforce.estimator.inputs import EstimatorInputs
from tireforce.estimator.vertical import VerticalLoads
from tireforce.params import VehicleParams
from tireforce.sim.scenarios import smooth

FloatArray = npt.NDArray[np.float64]

UNDERSTEER_GRADIENT_RADPMPS2 = 0.0025
"""Road-wheel angle per lateral acceleration on top of the kinematic angle L kappa
(about 1.4 deg/g, a mildly understeering passenger car)."""

TRUTH_COLUMNS = (
    "fx_fl", "fx_fr", "fy_front", "fy_rear", "fx_rear", "fz_fl", "fz_fr", "fz_rl", "fz_rr",
    "fy_fl", "fy_fr",
)
"""Truth columns [N] every layout estimates, named as the replay CSV names the estimates."""
LAYOUT_TRUTH_COLUMNS = ("fx_rl", "fx_rr", "fx_front")
"""Further truth columns [N]: Fx3, Fx4 (estimated where the rear axle is driven), FxF."""


@dataclass(frozen=True)
class Manoeuvre:
    """Speed [m/s] and path curvature [1/m, positive = left] as functions of time [s]."""

    name: str
    description: str
    duration_s: float
    speed_mps: Callable[[float], float]
    accel_mps2: Callable[[float], float]
    curvature_pm: Callable[[float], float]
    split_left: float = 0.5
    """Share of the front axle's drive torque on the left wheel (0.3 = the paper's 70/30)."""


@dataclass(frozen=True)
class SyntheticRun:
    """Sample-by-sample signals (estimator units) and true forces of a manoeuvre."""

    manoeuvre: Manoeuvre
    t_s: FloatArray
    signals: dict[str, FloatArray]
    truth: dict[str, FloatArray]

    def fill(self, k: int, inp: EstimatorInputs) -> None:
        """Copy the k-th sample's signals into ``inp`` (all inputs valid but the GNSS
        speed, which a synthetic drive does not have)."""
        s = self.signals
        inp.yaw_rate_radps = float(s["yaw_rate_radps"][k])
        inp.ax_mps2 = float(s["ax_mps2"][k])
        inp.ay_mps2 = float(s["ay_mps2"][k])
        inp.steering_wheel_angle_rad = float(s["steering_wheel_angle_rad"][k])
        inp.wheel_speed_fl_radps = float(s["wheel_speed_fl_radps"][k])
        inp.wheel_speed_fr_radps = float(s["wheel_speed_fr_radps"][k])
        inp.wheel_speed_rl_radps = float(s["wheel_speed_rl_radps"][k])
        inp.wheel_speed_rr_radps = float(s["wheel_speed_rr_radps"][k])
        inp.torque_fl_nm = float(s["torque_fl_nm"][k])
        inp.torque_fr_nm = float(s["torque_fr_nm"][k])
        inp.torque_rl_nm = float(s["torque_rl_nm"][k])
        inp.torque_rr_nm = float(s["torque_rr_nm"][k])
        inp.axle_torque_front_nm = float(s["axle_torque_front_nm"][k])
        inp.axle_torque_rear_nm = float(s["axle_torque_rear_nm"][k])
        inp.engine_torque_nm = float(s["engine_torque_nm"][k])
        inp.gear = 1
        inp.brake_active = False
        inp.brake_pressure_bar = 0.0  # no braking; no GNSS (gnss_speed_valid stays False)
        inp.yaw_rate_valid = inp.ax_valid = inp.ay_valid = inp.steering_valid = True
        inp.wheel_speed_valid = inp.torque_valid = inp.brake_valid = True
        inp.brake_pressure_valid = True


def straight_acceleration(v0_mps: float = 15.0, accel_mps2: float = 1.5,
                          duration_s: float = 8.0) -> Manoeuvre:
    """Straight line, constant acceleration from v0 (paper Fig. 5 without the engine)."""
    return Manoeuvre(
        name="straight_acceleration",
        description=f"straight line, {accel_mps2:g} m/s^2 from {v0_mps:g} m/s",
        duration_s=duration_s,
        speed_mps=lambda t: v0_mps + accel_mps2 * t,
        accel_mps2=lambda t: accel_mps2,
        curvature_pm=lambda t: 0.0,
    )


def steady_circle(radius_m: float = 100.0, ay_g: float = 0.6, split_left: float = 0.3,
                  duration_s: float = 8.0) -> Manoeuvre:
    """Steady-state left circle at constant speed, torque split 30/70 left/right (Fig. 3)."""
    v = math.sqrt(ay_g * 9.80665 * radius_m)
    return Manoeuvre(
        name="steady_circle",
        description=f"left circle R = {radius_m:g} m at {v:.1f} m/s ({ay_g:g} g), "
                    f"front drive split {split_left:.0%} left",
        duration_s=duration_s,
        speed_mps=lambda t: v,
        accel_mps2=lambda t: 0.0,
        curvature_pm=lambda t: 1.0 / radius_m,
        split_left=split_left,
    )


def demo_drive() -> Manoeuvre:
    """Accelerate straight, turn into a 100 m left circle, hold it, straighten, cruise."""
    v0, a = 15.0, 1.5  # the acceleration fades out smoothly between 3 and 4 s

    def accel(t: float) -> float:
        return a * (1.0 - smooth(t, 3.0, 4.0))

    def speed(t: float) -> float:
        if t <= 3.0:
            return v0 + a * t
        x = min(t, 4.0) - 3.0  # integral of the fading acceleration
        return v0 + 3.0 * a + a * (0.5 * x + 0.5 / math.pi * math.sin(math.pi * x))

    def curvature(t: float) -> float:
        return (smooth(t, 5.0, 7.0) - smooth(t, 12.0, 14.0)) / 100.0

    return Manoeuvre(
        name="demo",
        description=f"0-4 s straight from {v0:g} m/s at up to {a:g} m/s^2 to "
                    f"{speed(4.0):.2f} m/s, 5-7 s turn into a left circle R = 100 m, hold to "
                    "12 s, straighten by 14 s, cruise to 18 s; front drive split 30/70 "
                    "left/right",
        duration_s=18.0,
        speed_mps=speed,
        accel_mps2=accel,
        curvature_pm=curvature,
        split_left=0.3,
    )


MANOEUVRES: dict[str, Callable[[], Manoeuvre]] = {
    "demo": demo_drive,
    "straight_acceleration": straight_acceleration,
    "steady_circle": steady_circle,
}


def synthesize(vehicle: VehicleParams, sample_rate_hz: float, man: Manoeuvre) -> SyntheticRun:
    """Signals and true forces of ``man`` for ``vehicle`` at the estimator's sample rate."""
    v = vehicle
    dt = 1.0 / sample_rate_hz
    n = round(man.duration_s * sample_rate_hz) + 1
    t: FloatArray = np.arange(n, dtype=np.float64) * dt
    m, iz, lf, lr = v.mass_kg, v.yaw_inertia_kgm2, v.cog_to_front_axle_m, v.cog_to_rear_axle_m
    hs_f, hs_r = 0.5 * v.track_front_m, 0.5 * v.track_rear_m
    re = v.rolling_radius_m
    e, iw = v.rolling_resistance_offset_m, v.wheel_inertia_kgm2
    loads = VerticalLoads(v)
    drag_coef = 0.5 * v.air_density_kgpm3 * v.drag_area_m2

    speed = np.array([man.speed_mps(x) for x in t])
    ax = np.array([man.accel_mps2(x) for x in t])
    kappa = np.array([man.curvature_pm(x) for x in t])
    yaw = speed * kappa  # r = v kappa (no sideslip)
    ay = speed * yaw  # ay = v r
    delta = v.wheelbase_m * kappa + UNDERSTEER_GRADIENT_RADPMPS2 * ay
    # Wheel centre speeds along each wheel's heading (vy = 0 at the CoG).
    w_fl = ((speed - yaw * hs_f) * np.cos(delta) + yaw * lf * np.sin(delta)) / re.fl
    w_fr = ((speed + yaw * hs_f) * np.cos(delta) + yaw * lf * np.sin(delta)) / re.fr
    w_rl = (speed - yaw * hs_r) / re.rl
    w_rr = (speed + yaw * hs_r) / re.rr

    def ddt(x: FloatArray) -> FloatArray:
        d = np.zeros_like(x)
        d[1:] = np.diff(x) / dt  # the estimator's first-order backward difference
        return d

    yaw_accel = ddt(yaw)
    truth = {c: np.zeros(n) for c in TRUTH_COLUMNS + LAYOUT_TRUTH_COLUMNS}
    torque_fl = np.zeros(n)
    torque_fr = np.zeros(n)
    torque_rl = np.zeros(n)
    torque_rr = np.zeros(n)
    dw = {"fl": ddt(w_fl), "fr": ddt(w_fr), "rl": ddt(w_rl), "rr": ddt(w_rr)}
    engine = v.drive.engine
    # The split is of the drive torque (the paper's 70/30 torque vectoring, or the engine's
    # differential); with an engine or an axle torque as source it is the vehicle's own.
    sl = engine.split_left if engine is not None else (
        v.drive.split_left if v.drive.torque_source == "axle" else man.split_left)
    sr = 1.0 - sl
    q = v.drive.front_share  # of T on the front axle
    iw_r = v.rear_wheel_inertia_kgm2 if v.drive.rear_driven and v.rear_wheel_inertia_kgm2 \
        else iw  # (a front-wheel-drive car's rear wheels: the estimator has no rear Iw)
    a1, a2 = sl / re.fl, sr / re.fr  # Fx_i = a_i T_axle + b_i (eq. 4 solved for Fx_i)
    c3, c4 = sl * (1.0 - q) / re.rl, sr * (1.0 - q) / re.rr  # the rear's Fx_i = c_i T + b_i
    if q != 1.0:
        a1 *= q
        a2 *= q
    for k in range(n):
        loads.update(float(ax[k]), float(ay[k]))
        fz1, fz2, fz3, fz4 = loads.fz1, loads.fz2, loads.fz3, loads.fz4
        # Undriven rear wheels roll freely: Iw dw/dt = -Fx Re - Fz e.
        b3 = -(fz3 * e + iw_r * dw["rl"][k]) / re.rl
        b4 = -(fz4 * e + iw_r * dw["rr"][k]) / re.rr
        fx3, fx4 = b3, b4
        fxr = fx3 + fx4
        b1 = -(fz1 * e + iw * dw["fl"][k]) / re.fl
        b2 = -(fz2 * e + iw * dw["fr"][k]) / re.fr
        d = float(delta[k])
        sd, cd = math.sin(d), math.cos(d)
        kk = (fz1 - fz2) / (fz1 + fz2)
        drag = drag_coef * speed[k] * abs(speed[k])
        # Unknowns FyF, FyR and the axle drive torque T; eq. 5, 6, 7 with eq. 8.
        if q == 1.0:  # front-wheel drive (the paper's car)
            a_mat = np.array([
                [-sd, 0.0, cd * (a1 + a2)],
                [cd, 1.0, sd * (a1 + a2)],
                [lf * cd + kk * hs_f * sd, -lr, hs_f * cd * (a2 - a1) + lf * sd * (a1 + a2)],
            ])
        else:  # the rear's share c_i T in FxR and in (Fx4 - Fx3) s_r/2
            a_mat = np.array([
                [-sd, 0.0, cd * (a1 + a2) + c3 + c4],
                [cd, 1.0, sd * (a1 + a2)],
                [lf * cd + kk * hs_f * sd, -lr, hs_f * cd * (a2 - a1) + lf * sd * (a1 + a2)
                 + hs_r * (c4 - c3)],
            ])
        b_vec = np.array([
            m * ax[k] + drag - fxr - cd * (b1 + b2),
            m * ay[k] - sd * (b1 + b2),
            iz * yaw_accel[k] - (fx4 - fx3) * hs_r - hs_f * cd * (b2 - b1)
            - lf * sd * (b1 + b2),
        ])
        fyf, fyr, t_axle = np.linalg.solve(a_mat, b_vec)
        fx1, fx2 = a1 * t_axle + b1, a2 * t_axle + b2
        if q != 1.0:
            fx3, fx4 = c3 * t_axle + b3, c4 * t_axle + b4
            fxr = fx3 + fx4
        torque_fl[k] = sl * q * t_axle if q != 1.0 else sl * t_axle
        torque_fr[k] = sr * q * t_axle if q != 1.0 else sr * t_axle
        torque_rl[k] = sl * (1.0 - q) * t_axle
        torque_rr[k] = sr * (1.0 - q) * t_axle
        row = (fx1, fx2, fyf, fyr, fxr, fz1, fz2, fz3, fz4,
               fyf * fz1 / (fz1 + fz2), fyf * fz2 / (fz1 + fz2), fx3, fx4, fx1 + fx2)
        for name, value in zip(TRUTH_COLUMNS + LAYOUT_TRUTH_COLUMNS, row, strict=True):
            truth[name][k] = value

    # The torque signal leads the others by the configured delay.
    lead = round(v.drive.torque_delay_s * sample_rate_hz)
    if lead:
        torque_fl = np.concatenate([torque_fl[lead:], np.full(lead, torque_fl[-1])])
        torque_fr = np.concatenate([torque_fr[lead:], np.full(lead, torque_fr[-1])])
        torque_rl = np.concatenate([torque_rl[lead:], np.full(lead, torque_rl[-1])])
        torque_rr = np.concatenate([torque_rr[lead:], np.full(lead, torque_rr[-1])])
    if engine is not None:  # engine torque in gear 1 that gives these wheel torques
        engine_torque = (torque_fl + torque_fr + torque_rl + torque_rr) / engine.gear_ratios[0]
    else:
        engine_torque = np.zeros(n)
    ay_meas = np.array([loads.measured_ay(float(x)) for x in ay])
    signals = {
        "yaw_rate_radps": yaw,
        "ax_mps2": ax / loads.pitch_factor,  # the pitch's gravity in the reading
        "ay_mps2": ay_meas,
        "steering_wheel_angle_rad": delta * v.steering_ratio,
        "wheel_speed_fl_radps": w_fl,
        "wheel_speed_fr_radps": w_fr,
        "wheel_speed_rl_radps": w_rl,
        "wheel_speed_rr_radps": w_rr,
        "torque_fl_nm": torque_fl,
        "torque_fr_nm": torque_fr,
        "torque_rl_nm": torque_rl,
        "torque_rr_nm": torque_rr,
        "axle_torque_front_nm": torque_fl + torque_fr,
        "axle_torque_rear_nm": torque_rl + torque_rr,
        "engine_torque_nm": engine_torque,
    }
    return SyntheticRun(manoeuvre=man, t_s=t, signals=signals, truth=truth)
