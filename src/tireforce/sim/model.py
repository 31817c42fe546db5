"""The reference vehicle: a two-track model richer than the estimator's, integrated with RK4.

What it has that the estimator's model (the paper's eq. 1-16) neglects or simplifies:

* body roll and pitch as spring-damper dynamics (the estimator: steady-state load transfer,
  eq. 1-3), so load transfer lags and overshoots in transients (the paper's Fig. 8);
* Magic Formula tires with combined slip and load-dependent stiffness and friction
  (:mod:`tireforce.sim.tire`), so the left/right split of an axle's lateral force is not the
  estimator's eq. 8;
* compliance steer: the front road-wheel angle falls by ``compliance_steer_radpn`` per newton
  of front lateral force (the estimator takes steering-wheel angle / ratio);
* road bank and grade, and the gravity they put into the accelerometers;
* rear wheels with their own inertia and tire slip, a differential (open, biased split or
  locked), friction brakes per wheel, rolling resistance ``Fz e`` (as eq. 4), drag.

States (ISO 8855 body axes on the road plane, wheels 1 fl, 2 fr, 3 rl, 4 rr):
``vx, vy, r, phi, phi_dot, theta, theta_dot, omega1..4, x, y, psi, LT_f, LT_r, delta_c``;
roll ``phi`` positive leaning right (left side up, as in a left turn), pitch ``theta``
positive nose down.

Equations (f = specific force at the CoG in road axes, f = a - g):

* planar: ``m (vx' - r vy) = sum Fx_b - F_drag - m g sin(grade)``,
  ``m (vy' + r vx) = sum Fy_b - m g sin(bank) cos(grade)``,
  ``Iz r' = sum (x_i Fy_b,i - y_i Fx_b,i)``;
* roll about the roll axis: ``Ixx phi'' = m h' (f_y cos phi + f_z sin phi) - c phi - d phi'``
  (steady state: the estimator's roll angle, eq. 1's c_f + c_r - m g h');
* pitch: ``Iyy theta'' = -m h (f_x cos theta - f_z sin theta) - k theta - d theta'``;
* loads: axle load from the static share, ``+- (k theta + d theta') / L`` longitudinally;
  across axle j, ``dFz_j = (c_j phi + d_j phi') / s_j + LT_j`` (springs and dampers, plus
  the roll-centre share of the axle's lateral force, ``LT_j' = (Fy_j h_rc,j / s_j - LT_j) /
  tau_lt``: a state, so that the algebraic loop Fz -> Fy -> Fz is broken independently of
  the step, with the 10 ms a tire's side force takes to build up anyway);
* compliance steer as a state too: ``delta_c' = (k_cs FyF - delta_c) / tau_cs``;
* wheels: ``Iw omega' = T_drive - T_brake - Fx Re - Fz e`` (the brake and rolling-resistance
  torques oppose the rotation).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from tireforce.params import GRAVITY_MPS2, VehicleParams
from tireforce.sim.tire import TireParams, tire_forces

N_STATES = 17
(VX, VY, R, PHI, PHI_D, THETA, THETA_D, W1, W2, W3, W4, X, Y, PSI, LT_F, LT_R,
 STEER_C) = range(N_STATES)


@dataclass(frozen=True)
class SimVehicleParams:
    """What the simulator needs beyond the estimator's :class:`VehicleParams` (which holds the
    true values of everything the estimator is told). Defaults: the mid-size sedan."""

    roll_inertia_kgm2: float = 550.0
    """Ixx of the body about its roll axis (sedans 450-650 kg m^2)."""
    roll_damping_ratio: float = 0.35
    """Of the body roll mode (passenger cars 0.3-0.5); split front/rear like the stiffness."""
    pitch_inertia_kgm2: float = 2500.0
    """Iyy of the body (sedans 2000-3000 kg m^2); :func:`sim_vehicle_params` scales it by
    m L^2 for other cars."""
    pitch_stiffness_nmprad: float = 320000.0
    """For a pitch gradient of about 1.5 deg/g (m h / k); :func:`sim_vehicle_params` takes
    the vehicle file's ``pitch_stiffness_nmprad`` where it has one."""
    pitch_damping_ratio: float = 0.4
    rear_wheel_inertia_kgm2: float = 1.0
    """Iw of a rear wheel (no driveline)."""
    compliance_steer_radpn: float = math.radians(0.1) / 1000.0
    """Road-wheel angle lost per newton of front lateral force: 0.1 deg/kN (understeer)."""
    compliance_steer_lag_s: float = 0.02
    load_transfer_lag_s: float = 0.01
    """Of the roll-centre share of the lateral load transfer (module docstring)."""
    lock_damping_nmsprad: float = 300.0
    """Locked differential: the coupling torque per rad/s of left/right speed difference."""
    brake_gain_front_nmpbar: float = 30.0
    """Brake torque per wheel per bar of brake pressure, front (60/40 front/rear balance);
    :func:`sim_vehicle_params` takes it from the vehicle file's ``brakes:`` where given."""
    brake_gain_rear_nmpbar: float = 20.0
    tire: TireParams = field(default_factory=TireParams)


@dataclass
class Inputs:
    """Held constant over one integration step."""

    road_wheel_angle_rad: float = 0.0
    """At the step's start, before compliance steer."""
    road_wheel_rate_radps: float = 0.0
    """Its rate over the step (an open-loop steering input is linear within a step)."""
    axle_torque_nm: float = 0.0
    """The gearbox's output torque before the driveline's own inertia: engine torque x
    ratio."""
    split_left: float = 0.5
    """Share of the axle torque on the front left wheel (0.5: open differential)."""
    driveline_inertia_kgm2: float = 0.0
    """Engine and gearbox inertia seen at the differential carrier: I_e ratio^2 (0 in
    neutral)."""
    front_share: float = 1.0
    """Share of ``axle_torque_nm`` (and of the driveline inertia) on the front axle, the rest
    on the rear: 1 front-, 0 rear-wheel drive, between for all-wheel drive (a motor per axle
    driven in that ratio, or a centre differential)."""
    split_left_rear: float = 0.5
    """Share of the rear axle's torque on the rear left wheel."""
    locked: bool = False
    """Add the locked differential's coupling torque to the two drive torques."""
    brake_pressure_bar: float = 0.0
    mu: float = 1.0
    bank_rad: float = 0.0
    """Road bank: positive = left side up (gravity pulls the car to the right)."""
    grade_rad: float = 0.0
    """Road grade: positive = uphill."""


@dataclass
class Forces:
    """What one evaluation of the dynamics found at a state (for the records and truth)."""

    fx_w: list[float] = field(default_factory=lambda: [0.0] * 4)
    """Longitudinal tire forces in the wheel frames [N]."""
    fy_w: list[float] = field(default_factory=lambda: [0.0] * 4)
    """Lateral tire forces in the wheel frames [N]."""
    fz: list[float] = field(default_factory=lambda: [0.0] * 4)
    torque_nm: list[float] = field(default_factory=lambda: [0.0] * 4)
    """Drive torque at each wheel hub, what a torque hub measures (after the driveline's
    inertia, with the locked coupling) [Nm]."""
    road_wheel_angle_rad: float = 0.0
    """After compliance steer."""
    specific_force: tuple[float, float, float] = (0.0, 0.0, GRAVITY_MPS2)
    """f = a - g at the CoG in road axes [m/s^2]."""
    fy_axle_body: tuple[float, float] = (0.0, 0.0)
    """Front and rear axle lateral force in body axes [N] (for the roll-centre share)."""


REFERENCE_MASS_KG = 1600.0
REFERENCE_WHEELBASE_M = 2.78
"""The mid-size sedan's m and L, which :class:`SimVehicleParams`'s pitch inertia is of."""


def sim_vehicle_params(vehicle: VehicleParams, tire: TireParams | None = None) -> SimVehicleParams:
    """The simulator's parameters for ``vehicle`` on ``tire`` (None: :class:`TireParams`'s
    defaults): the defaults, with the brake gains, the roll inertia, the roll damping and the
    pitch stiffness of the vehicle file where it has them, so the true car and the
    configuration agree by construction (a roll damping without a roll inertia is of the
    inertia the estimator assumes, ``roll_inertia_used_kgm2``), and the pitch inertia scaled
    from the sedan's by
    m L^2 (a body's Iyy = m k^2 with its radius of gyration k in proportion to the wheelbase;
    the reference car: exactly the default)."""
    scale = (vehicle.mass_kg / REFERENCE_MASS_KG) * (
        vehicle.wheelbase_m / REFERENCE_WHEELBASE_M) ** 2
    sim = SimVehicleParams()
    sim = dataclasses.replace(sim, pitch_inertia_kgm2=sim.pitch_inertia_kgm2 * scale,
                              tire=TireParams() if tire is None else tire)
    if vehicle.pitch_stiffness_nmprad is not None:
        sim = dataclasses.replace(sim, pitch_stiffness_nmprad=vehicle.pitch_stiffness_nmprad)
    if vehicle.rear_wheel_inertia_kgm2 is not None:  # the true car's, where the file has it
        sim = dataclasses.replace(sim, rear_wheel_inertia_kgm2=vehicle.rear_wheel_inertia_kgm2)
    if vehicle.roll_inertia_kgm2 is not None or vehicle.roll_damping_nmsprad is not None:
        # the Ixx the vehicle file means (its key, else config's estimate, as the estimator's
        # dynamic roll model takes it): a damping given without it is of that Ixx
        sim = dataclasses.replace(sim, roll_inertia_kgm2=vehicle.roll_inertia_used_kgm2)
    if vehicle.roll_damping_nmsprad is not None:  # d = 2 zeta sqrt(c_net Ixx)
        zeta = vehicle.roll_damping_nmsprad / (
            2.0 * math.sqrt(vehicle.roll_stiffness_net_nmprad * sim.roll_inertia_kgm2))
        sim = dataclasses.replace(sim, roll_damping_ratio=zeta)
    if vehicle.brakes is None:
        return sim
    return dataclasses.replace(sim, brake_gain_front_nmpbar=vehicle.brakes.gain_front_nmpbar,
                               brake_gain_rear_nmpbar=vehicle.brakes.gain_rear_nmpbar)


def _axle_accels(iw_l: float, iw_r: float, s_l: float, s_r: float, j_kgm2: float,
                 b_l: float, b_r: float, general: bool = False) -> tuple[float, float]:
    """d omega/dt of an axle's two wheels with the net torques b and the driveline inertia
    J at the carrier, w_c = (w_l + w_r) / 2: (Iw + a_i) dw_i + a_i dw_j = b_i, a_i = s_i J/2
    (``general``: the 2x2 solution even with J = 0, as the front axle always had)."""
    if j_kgm2 == 0.0 and not general:
        return b_l / iw_l, b_r / iw_r
    a1 = 0.5 * s_l * j_kgm2
    a2 = 0.5 * s_r * j_kgm2
    det = (iw_l + a1) * (iw_r + a2) - a1 * a2
    return ((iw_r + a2) * b_l - a1 * b_r) / det, ((iw_l + a1) * b_r - a2 * b_l) / det


class VehicleModel:
    """``derivative(state, inputs, out)``; :meth:`step` advances one RK4 step in place."""

    def __init__(self, vehicle: VehicleParams, sim: SimVehicleParams) -> None:
        v = vehicle
        self.v = v
        self.sim = sim
        g = GRAVITY_MPS2
        self.m = v.mass_kg
        self.iz = v.yaw_inertia_kgm2
        self.lf = v.cog_to_front_axle_m
        self.lr = v.cog_to_rear_axle_m
        self.wheelbase = v.wheelbase_m
        self.half_track = (0.5 * v.track_front_m, 0.5 * v.track_front_m,
                           0.5 * v.track_rear_m, 0.5 * v.track_rear_m)
        self.re = (v.rolling_radius_m.fl, v.rolling_radius_m.fr, v.rolling_radius_m.rl,
                   v.rolling_radius_m.rr)
        self.iw = (v.wheel_inertia_kgm2, v.wheel_inertia_kgm2, sim.rear_wheel_inertia_kgm2,
                   sim.rear_wheel_inertia_kgm2)
        self.e = v.rolling_resistance_offset_m
        self.drag = 0.5 * v.air_density_kgpm3 * v.drag_area_m2
        self.h = v.cog_height_m
        self.hp = v.cog_above_roll_axis_m
        c_f, c_r = v.roll_stiffness_front_nmprad, v.roll_stiffness_rear_nmprad
        self.c_f, self.c_r = c_f, c_r
        c_eff = c_f + c_r - self.m * g * self.hp  # what holds the body against roll
        d_roll = 2.0 * sim.roll_damping_ratio * math.sqrt(c_eff * sim.roll_inertia_kgm2)
        self.d_f = d_roll * c_f / (c_f + c_r)
        self.d_r = d_roll * c_r / (c_f + c_r)
        self.ixx = sim.roll_inertia_kgm2
        self.iyy = sim.pitch_inertia_kgm2
        self.k_pitch = sim.pitch_stiffness_nmprad
        k_eff = self.k_pitch - self.m * g * self.h
        self.d_pitch = 2.0 * sim.pitch_damping_ratio * math.sqrt(k_eff * self.iyy)
        self.h_rc_f = v.roll_centre_height_front_m
        self.h_rc_r = v.roll_centre_height_rear_m
        self.tire = sim.tire
        self.rc_f = self.h_rc_f / v.track_front_m  # roll-centre transfer per N of Fy
        self.rc_r = self.h_rc_r / v.track_rear_m

    def derivative(self, s: list[float], u: Inputs, out: Forces | None,
                   tau_s: float = 0.0) -> list[float]:
        """The state's derivative ``tau_s`` into the step (``out``: the forces found)."""
        g = GRAVITY_MPS2
        m, lf, lr = self.m, self.lf, self.lr
        vx, vy, r = s[VX], s[VY], s[R]
        phi, phi_d, theta, theta_d = s[PHI], s[PHI_D], s[THETA], s[THETA_D]
        omega = (s[W1], s[W2], s[W3], s[W4])
        sb, cb = math.sin(u.bank_rad), math.cos(u.bank_rad)
        sg, cg = math.sin(u.grade_rad), math.cos(u.grade_rad)
        # Loads: static share, pitch springs and dampers, roll springs, dampers, roll centres.
        gz = g * cb * cg
        pitch_n = (self.k_pitch * theta + self.d_pitch * theta_d) / self.wheelbase
        axle_f = m * gz * lr / self.wheelbase + pitch_n
        axle_r = m * gz * lf / self.wheelbase - pitch_n
        d_lat_f = (self.c_f * phi + self.d_f * phi_d) / (2.0 * self.half_track[0]) + s[LT_F]
        d_lat_r = (self.c_r * phi + self.d_r * phi_d) / (2.0 * self.half_track[2]) + s[LT_R]
        fz = (0.5 * axle_f - d_lat_f, 0.5 * axle_f + d_lat_f,
              0.5 * axle_r - d_lat_r, 0.5 * axle_r + d_lat_r)
        # Steering with compliance: less road-wheel angle per newton of front lateral force.
        delta = u.road_wheel_angle_rad + u.road_wheel_rate_radps * tau_s - s[STEER_C]
        sd, cd = math.sin(delta), math.cos(delta)
        # Drive torques: T_i = s_i (T_axle - J dw_c/dt), the carrier's speed w_c = (w1 + w2)/2
        # (solved with the wheel equations below); the locked differential adds a coupling.
        s_l = u.split_left
        s_r = 1.0 - s_l
        q = u.front_share
        t_front = q * u.axle_torque_nm if q != 1.0 else u.axle_torque_nm
        t_rear = (1.0 - q) * u.axle_torque_nm
        r_l = u.split_left_rear
        r_r = 1.0 - r_l
        coupling = 0.0
        if u.locked:
            coupling = self.sim.lock_damping_nmsprad * (omega[1] - omega[0])
        torques = [s_l * t_front + coupling, s_r * t_front - coupling, r_l * t_rear, r_r * t_rear]
        brake = (u.brake_pressure_bar * self.sim.brake_gain_front_nmpbar,
                 u.brake_pressure_bar * self.sim.brake_gain_front_nmpbar,
                 u.brake_pressure_bar * self.sim.brake_gain_rear_nmpbar,
                 u.brake_pressure_bar * self.sim.brake_gain_rear_nmpbar)
        sum_fx = sum_fy = yaw_moment = 0.0
        fy_f_body = fy_r_body = 0.0
        d_omega = [0.0, 0.0, 0.0, 0.0]
        v_min = self.tire.min_speed_mps
        for i in range(4):
            xi = lf if i < 2 else -lr
            yi = self.half_track[i] if i % 2 == 0 else -self.half_track[i]
            vxi = vx - r * yi  # wheel centre velocity, body axes
            vyi = vy + r * xi
            if i < 2:
                v_long = vxi * cd + vyi * sd
                v_lat = -vxi * sd + vyi * cd
            else:
                v_long, v_lat = vxi, vyi
            denom = max(abs(v_long), v_min)
            kappa = (omega[i] * self.re[i] - v_long) / denom
            alpha = math.atan(v_lat / denom)
            fx_w, fy_w = tire_forces(self.tire, fz[i], kappa, alpha, u.mu)
            if i < 2:
                fx_b = fx_w * cd - fy_w * sd
                fy_b = fx_w * sd + fy_w * cd
                fy_f_body += fy_b
            else:
                fx_b, fy_b = fx_w, fy_w
                fy_r_body += fy_b
            sum_fx += fx_b
            sum_fy += fy_b
            yaw_moment += xi * fy_b - yi * fx_b
            # Iw omega' = T - T_brake - Fx Re - Fz e; brake and rolling resistance oppose the
            # rotation (smoothly through zero speed).
            turning = math.tanh(omega[i] / 0.5)
            resist = (brake[i] + max(fz[i], 0.0) * self.e) * turning
            d_omega[i] = torques[i] - resist - fx_w * self.re[i]  # the wheel's net torque
            if out is not None:
                out.fx_w[i] = fx_w
                out.fy_w[i] = fy_w
                out.fz[i] = fz[i]
        # Each driven axle's wheels with its driveline inertia J (the 2x2 system
        # (Iw + a_i) dw_i + a_i dw_j = b_i, a_i = s_i J / 2); J by the axles' torque shares.
        j_front = q * u.driveline_inertia_kgm2 if q != 1.0 else u.driveline_inertia_kgm2
        j_rear = (1.0 - q) * u.driveline_inertia_kgm2
        dw1, dw2 = _axle_accels(self.iw[0], self.iw[1], s_l, s_r, j_front, d_omega[0],
                                d_omega[1], general=True)
        dw3, dw4 = _axle_accels(self.iw[2], self.iw[3], r_l, r_r, j_rear, d_omega[2],
                                d_omega[3])
        d_omega[0], d_omega[1], d_omega[2], d_omega[3] = dw1, dw2, dw3, dw4
        if out is not None:
            inertia = j_front * 0.5 * (dw1 + dw2)  # J dw_c/dt
            out.torque_nm[0] = torques[0] - s_l * inertia
            out.torque_nm[1] = torques[1] - s_r * inertia
            inertia_r = j_rear * 0.5 * (dw3 + dw4)
            out.torque_nm[2] = torques[2] - r_l * inertia_r
            out.torque_nm[3] = torques[3] - r_r * inertia_r
        drag = self.drag * vx * abs(vx)
        ax = (sum_fx - drag) / m - g * sg  # road-frame acceleration of the CoG
        ay = sum_fy / m - g * sb * cg
        f_x = ax + g * sg  # specific force (what an accelerometer on the road plane reads)
        f_y = ay + g * sb * cg
        f_z = gz
        sp, cp = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        phi_dd = (m * self.hp * (f_y * cp + f_z * sp) - (self.c_f + self.c_r) * phi
                  - (self.d_f + self.d_r) * phi_d) / self.ixx
        theta_dd = (-m * self.h * (f_x * ct - f_z * st) - self.k_pitch * theta
                    - self.d_pitch * theta_d) / self.iyy
        psi = s[PSI]
        if out is not None:
            out.road_wheel_angle_rad = delta
            out.specific_force = (f_x, f_y, f_z)
            out.fy_axle_body = (fy_f_body, fy_r_body)
        return [
            ax + r * vy,  # vx' = ax + r vy
            ay - r * vx,  # vy' = ay - r vx
            yaw_moment / self.iz,
            phi_d, phi_dd, theta_d, theta_dd,
            d_omega[0], d_omega[1], d_omega[2], d_omega[3],
            vx * math.cos(psi) - vy * math.sin(psi),
            vx * math.sin(psi) + vy * math.cos(psi),
            r,
            (fy_f_body * self.rc_f - s[LT_F]) / self.sim.load_transfer_lag_s,
            (fy_r_body * self.rc_r - s[LT_R]) / self.sim.load_transfer_lag_s,
            (self.sim.compliance_steer_radpn * fy_f_body - s[STEER_C])
            / self.sim.compliance_steer_lag_s,
        ]

    def step(self, s: list[float], u: Inputs, dt_s: float, out: Forces) -> list[float]:
        """One classical RK4 step; ``out`` gets the forces at the step's start state."""
        k1 = self.derivative(s, u, out)
        h2 = 0.5 * dt_s
        k2 = self.derivative([a + h2 * b for a, b in zip(s, k1, strict=True)], u, None, h2)
        k3 = self.derivative([a + h2 * b for a, b in zip(s, k2, strict=True)], u, None, h2)
        k4 = self.derivative([a + dt_s * b for a, b in zip(s, k3, strict=True)], u, None, dt_s)
        h6 = dt_s / 6.0
        new = [a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
               for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)]
        return new

    def initial_state(self, speed_mps: float) -> list[float]:
        """Straight, free rolling at ``speed_mps``, body level."""
        s = [0.0] * N_STATES
        s[VX] = speed_mps
        for i, w in enumerate((W1, W2, W3, W4)):
            s[w] = speed_mps / self.re[i]
        return s
