"""The estimator: one fixed-step ``step(t, inputs, outputs)`` over the parts of the paper.

Order within a step (Fig. 1 of the paper):

1. timing: h = t - t_prev; derivatives need 0 < h <= 2.5 sample times, else they restart;
2. input health: the caller's ``*_valid`` flags and a finiteness check of every value;
3. roll correction of ay and vertical forces (eq. 1-3);
4. front longitudinal forces from the wheel dynamics (eq. 4);
5. mode decision and the planar RLS for FyF, FyR, FxR (eq. 5-16), and Fy1, Fy2 (eq. 8);
6. with ``confidence.enabled`` in the tuning, the calibration of the published stds;
7. outputs with validity bits, input health bits and standard deviations.

The RLS covariance describes only the measurement noise its row weights stand for (and the
residual variance s2 it estimates, shared by the rows); the error it does not see (lag,
model error, bias: FxR's accelerometer bias and pitch, eq. 8's load split) is taken as an
independent error of constant size per output group, added in quadrature, with a scale of
the RLS part for a misjudged noise level: ``std_pub = sqrt((a std_rls)^2 + b^2)``. a and b
are fitted on the simulator's scenario library (``tireforce.validation.confidence``). In
straight driving FyF = FyR = 0 is an assumption, not an estimate: its std is the tuning's
``straight_std_n`` as it is (the planar part's), not scaled.

An output group is valid only when every input it depends on is healthy at this step, its
RLS was updated at this step and has warmed up. Otherwise the group holds its last value
and its bit is clear. Friction braking (or a missing brake signal) invalidates eq. 4 and
the planar balance (paper section 2.1), unless the brake torque is known: the tuning's
``brakes.use_pressure`` on, the vehicle's brake gains given, the brake pressure valid and
plausible and the front wheels turning. Then ``T_brake = gain x pressure`` enters eq. 4, the
rear brake force is a known part of FxR (:mod:`tireforce.estimator.planar`), and
``ADAPT_BRAKE_TORQUE`` is set in ``adapt``; ``HEALTH_BRAKING`` still reports the brake
switch. Pure computation: no clock, no I/O, no allocation
in steady state (see ``tests/test_allocation.py``).
"""

from __future__ import annotations

import math

from tireforce.estimator.inputs import EstimatorInputs
from tireforce.estimator.kalman import KalmanPlanar
from tireforce.estimator.kalman_wheels import KalmanWheelForces
from tireforce.estimator.mass import OnlineMass
from tireforce.estimator.outputs import (
    ADAPT_BRAKE_TORQUE,
    ADAPT_LOAD_POSITION,
    ADAPT_MASS,
    FLAG_DEGRADED_NO_TORQUE,
    FLAG_FY_WHEEL_APPROXIMATE,
    HEALTH_AX,
    HEALTH_AY,
    HEALTH_BRAKE,
    HEALTH_BRAKING,
    HEALTH_STEERING,
    HEALTH_TIMING,
    HEALTH_TORQUE,
    HEALTH_WHEEL_SPEED,
    HEALTH_YAW_RATE,
    VALID_FX_FRONT,
    VALID_FX_REAR,
    VALID_FX_REAR_WHEELS,
    VALID_FY_AXLE,
    VALID_FY_WHEEL,
    VALID_FZ,
    EstimatorOutputs,
)
from tireforce.estimator.planar import PlanarForces
from tireforce.estimator.plausibility import Plausibility
from tireforce.estimator.roll import DynamicVerticalLoads
from tireforce.estimator.rolling_radius import RollingRadii
from tireforce.estimator.vertical import VerticalLoads
from tireforce.estimator.wheel_forces import FrontWheelForces
from tireforce.params import DEFAULT_MAX_STEERING_WHEEL_ANGLE_RAD, TuningParams, VehicleParams

MAX_STEP_GAP = 2.5
"""Largest time between steps, in sample times, over which derivatives are still taken."""

# Plausibility: a finite value beyond these is no measurement of a car on its tyres and is
# treated like a missing input (health bit set), so it cannot poison an RLS.
MAX_ACCEL_MPS2 = 30.0
"""|ax|, |ay| [m/s^2]: about 3 g, twice what tyres can give."""
MAX_YAW_RATE_RADPS = 5.0
"""|r| [rad/s]: about 290 deg/s, beyond a spinning car's."""
MAX_STEERING_WHEEL_RAD = DEFAULT_MAX_STEERING_WHEEL_ANGLE_RAD
"""|steering-wheel angle| [rad] when the vehicle file has no ``max_steering_wheel_angle_rad``:
two turns, beyond the lock of passenger cars (about 1.5)."""
MAX_WHEEL_SPEED_RADPS = 500.0
"""|omega| [rad/s]: 540 km/h on a 0.3 m wheel."""
MAX_WHEEL_TORQUE_NM = 20000.0
"""|T| per wheel [Nm], measured source."""
MAX_ENGINE_TORQUE_NM = 3000.0
"""|T_engine| [Nm], engine source."""
# Rates: a signal that changes faster than this between two steps has jumped (a glitch, a
# bit error the frame checks missed, a sensor re-zeroing): that step's input counts as
# missing, and so does the next one's derivative (taken from the jumped value).
MAX_WHEEL_ACCEL_RADPS2 = 2000.0
"""|d omega/dt| of a front wheel [rad/s^2]: 600 m/s^2 at the tread of a 0.3 m wheel, about
4x the fastest ABS or wheel-spin transient (a 20 rad/s jump within one 10 ms step)."""
MAX_YAW_ACCEL_RADPS2 = 25.0
"""|dr/dt| [rad/s^2]: about 5x what a passenger car reaches in a limit manoeuvre (a
0.25 rad/s = 14 deg/s jump within one 10 ms step)."""
MAX_BRAKE_PRESSURE_BAR = 300.0
"""brake pressure [bar]: beyond a passenger car's ABS pump (about 200); a reading outside
[0, 300] while braking counts as no pressure (the brake torque unknown)."""
MAX_STEERING_RATE_RADPS = 30.0
"""|d steering-wheel angle/dt| [rad/s]: 1700 deg/s, beyond a driver's fastest (about 1000)."""

MASS_APPLY_STEP_KG = 0.1
"""The online mass is applied (eq. 1-3 and 12-15 recomputed) when it has moved by this much
since it last was: 6e-5 of a car's mass, a thousandth of its std; most steps skip the work."""

_NAN = math.nan
_isfinite = math.isfinite


class Estimator:
    """Tire force estimator of the paper for one vehicle and one tuning."""

    __slots__ = (
        "axle_source",
        "brake_front_fx_npbar",
        "brake_front_nmpbar",
        "brake_model",
        "brake_rear_nmpbar",
        "brake_rear_npbar",
        "calibrated",
        "dt_s",
        "floor2_fx_front",
        "floor2_fx_rear",
        "floor2_fy_front",
        "floor2_fy_rear",
        "front_driven",
        "front_share",
        "fx_run",
        "gears",
        "half_track_f_m",
        "half_track_r_m",
        "inv_half_track_r",
        "inv_steering_ratio",
        "kalman",
        "mass",
        "mass_applied_kg",
        "max_gap_s",
        "max_steer_rad",
        "planar",
        "plausibility",
        "radii",
        "rear_driven",
        "rear_radius_l_m",
        "rear_radius_r_m",
        "rr_front_l",
        "rr_front_r",
        "rr_rear_l",
        "rr_rear_r",
        "scale2_fx_front",
        "scale2_fx_rear",
        "scale2_fy_front",
        "scale2_fy_rear",
        "steer_prev",
        "steps",
        "t_prev",
        "timing_faults",
        "torque_limit",
        "tuning",
        "vehicle",
        "vertical",
        "w_fl_prev",
        "w_fr_prev",
        "w_rl_prev",
        "w_rr_prev",
        "warmup_steps",
        "wheels",
        "wheels_front",
        "wheels_rear",
        "yaw_prev",
    )

    def __init__(self, vehicle: VehicleParams, tuning: TuningParams) -> None:
        self.vehicle = vehicle
        self.tuning = tuning
        self.dt_s = tuning.sample_time_s
        self.max_gap_s = MAX_STEP_GAP * self.dt_s
        delay_steps = round(vehicle.drive.torque_delay_s / self.dt_s)
        if abs(delay_steps * self.dt_s - vehicle.drive.torque_delay_s) > 1e-6 * self.dt_s:
            raise ValueError("torque_delay_s must be a whole number of sample times")
        # The method (tuning's method:): the paper's RLS, or the state-space filters of
        # estimator/kalman.py, with the dynamic roll model where the vehicle has a damping.
        self.kalman = tuning.method == "kalman"
        self.vertical: VerticalLoads
        self.wheels: FrontWheelForces
        self.planar: PlanarForces | KalmanPlanar
        # The drive layout: eq. 4 on each driven axle (vehicle's drive:,
        # docs/explanation/drive_layouts.md)
        drive = vehicle.drive
        self.front_driven = drive.front_driven
        self.rear_driven = drive.rear_driven
        self.axle_source = drive.torque_source == "axle"
        self.front_share = drive.front_share  # of the drive force, for the degraded mode
        axles = (("front",) if self.front_driven else ()) + (
            ("rear",) if self.rear_driven else ())
        made: dict[str, FrontWheelForces] = {}
        if self.kalman:
            self.vertical = (DynamicVerticalLoads(vehicle, self.dt_s)
                             if vehicle.roll_damping_nmsprad is not None
                             else VerticalLoads(vehicle))
            for axle in axles:
                made[axle] = KalmanWheelForces(vehicle, tuning, delay_steps, axle)
            self.planar = KalmanPlanar(vehicle, tuning)
        else:
            self.vertical = VerticalLoads(vehicle)
            for axle in axles:
                made[axle] = FrontWheelForces(vehicle, tuning.wheel_force_rls, delay_steps,
                                              axle)
            self.planar = PlanarForces(vehicle, tuning)
        self.wheels_front = made.get("front")
        self.wheels_rear = made.get("rear")
        self.wheels = made[axles[0]]  # the first driven axle (its source, for the checks)
        self.half_track_f_m = 0.5 * vehicle.track_front_m
        self.half_track_r_m = 0.5 * vehicle.track_rear_m
        self.mass = OnlineMass(vehicle, tuning.online_mass)
        self.mass_applied_kg = vehicle.mass_kg
        self.inv_steering_ratio = 1.0 / vehicle.steering_ratio
        self.radii = RollingRadii(vehicle, tuning.rolling_radius)
        self.rear_radius_l_m = vehicle.rolling_radius_m.rl  # Re3, Re4 of vx (from radii)
        self.rear_radius_r_m = vehicle.rolling_radius_m.rr
        e_half_track = vehicle.rolling_resistance_offset_m * 0.5 * vehicle.track_rear_m
        self.rr_rear_l = e_half_track / vehicle.rolling_radius_m.rl  # e (s_r/2) / Re3
        self.rr_rear_r = e_half_track / vehicle.rolling_radius_m.rr  # e (s_r/2) / Re4
        e_half_front = vehicle.rolling_resistance_offset_m * 0.5 * vehicle.track_front_m
        self.rr_front_l = e_half_front / vehicle.rolling_radius_m.fl  # e (s_f/2) / Re1
        self.rr_front_r = e_half_front / vehicle.rolling_radius_m.fr  # e (s_f/2) / Re2
        self.inv_half_track_r = 2.0 / vehicle.track_rear_m
        self.warmup_steps = round(tuning.warmup_s * tuning.sample_rate_hz)
        self.torque_limit = (MAX_ENGINE_TORQUE_NM if vehicle.drive.torque_source == "engine"
                             else MAX_WHEEL_TORQUE_NM)
        self.gears = len(vehicle.drive.engine.gear_ratios) if vehicle.drive.engine else 0
        self.fx_run = 0  # consecutive steps with Fx1, Fx2 updated, up to warmup_steps
        self.steps = 0.0  # a float: an int past 256 would be allocated every step
        self.timing_faults = 0
        self.t_prev = _NAN
        self.w_fl_prev = _NAN
        self.w_fr_prev = _NAN
        self.w_rl_prev = _NAN
        self.w_rr_prev = _NAN
        self.yaw_prev = _NAN
        self.steer_prev = _NAN
        self.max_steer_rad = vehicle.max_steering_wheel_angle_rad
        self.plausibility = Plausibility(vehicle, tuning)  # physical cross-checks
        # The brake model (off: braking invalidates eq. 4 as in the paper).
        gains = vehicle.brakes
        self.brake_model = gains is not None and tuning.brakes.use_pressure
        self.brake_front_nmpbar = 0.0
        self.brake_rear_npbar = 0.0
        self.brake_rear_nmpbar = 0.0
        self.brake_front_fx_npbar = 0.0
        if gains is not None:
            # the front brake force per bar, (1/Re1 + 1/Re2) gain_f: FxF_b = -it x p
            self.brake_front_fx_npbar = gains.gain_front_nmpbar * (
                1.0 / vehicle.rolling_radius_m.fl + 1.0 / vehicle.rolling_radius_m.fr)
            self.brake_front_nmpbar = gains.gain_front_nmpbar  # T_brake_1,2 = gain_f p
            self.brake_rear_nmpbar = gains.gain_rear_nmpbar  # T_brake_3,4 = gain_r p
            # the rear brake force per bar, (1/Re3 + 1/Re4) gain_r: FxR_b = -it x p
            self.brake_rear_npbar = gains.gain_rear_nmpbar * (
                1.0 / vehicle.rolling_radius_m.rl + 1.0 / vehicle.rolling_radius_m.rr)
        # std_pub = sqrt(a^2 std^2 + b^2): a^2 and b^2 per group, the method's own
        conf = tuning.kalman.confidence if self.kalman else tuning.confidence
        self.calibrated = conf.enabled
        self.scale2_fx_front = conf.fx_front.std_scale ** 2
        self.floor2_fx_front = conf.fx_front.std_floor_n ** 2
        self.scale2_fy_front = conf.fy_front.std_scale ** 2
        self.floor2_fy_front = conf.fy_front.std_floor_n ** 2
        self.scale2_fy_rear = conf.fy_rear.std_scale ** 2
        self.floor2_fy_rear = conf.fy_rear.std_floor_n ** 2
        self.scale2_fx_rear = conf.fx_rear.std_scale ** 2
        self.floor2_fx_rear = conf.fx_rear.std_floor_n ** 2

    def _input_faults(self, inp: EstimatorInputs, yaw: float, ax: float, ay: float,
                      steer: float, t_a: float, t_b: float, t_c: float = 0.0,
                      t_d: float = 0.0) -> int:
        """Health bits of the inputs that are flagged invalid, not finite or implausible
        (a comparison with NaN is False, so the range checks also catch NaN and inf)."""
        health = 0
        if not (inp.yaw_rate_valid and -MAX_YAW_RATE_RADPS <= yaw <= MAX_YAW_RATE_RADPS):
            health |= HEALTH_YAW_RATE
        if not (inp.ax_valid and -MAX_ACCEL_MPS2 <= ax <= MAX_ACCEL_MPS2):
            health |= HEALTH_AX
        if not (inp.ay_valid and -MAX_ACCEL_MPS2 <= ay <= MAX_ACCEL_MPS2):
            health |= HEALTH_AY
        lim_s = self.max_steer_rad
        if not (inp.steering_valid and -lim_s <= steer <= lim_s):
            health |= HEALTH_STEERING
        lim = MAX_WHEEL_SPEED_RADPS
        if not (inp.wheel_speed_valid and -lim <= inp.wheel_speed_fl_radps <= lim
                and -lim <= inp.wheel_speed_fr_radps <= lim
                and -lim <= inp.wheel_speed_rl_radps <= lim
                and -lim <= inp.wheel_speed_rr_radps <= lim):
            health |= HEALTH_WHEEL_SPEED
        lim_t = self.torque_limit
        if not (inp.torque_valid and -lim_t <= t_a <= lim_t and -lim_t <= t_b <= lim_t
                and -lim_t <= t_c <= lim_t and -lim_t <= t_d <= lim_t):
            health |= HEALTH_TORQUE
        return health

    @property
    def rls_resets(self) -> int:
        """Resets of any RLS (or filter) after a non-finite or indefinite result."""
        return self.wheels.resets + self.planar.resets

    @property
    def rls_nonfinite_inputs(self) -> int:
        """Rows any RLS skipped (or filter steps dropped) for a non-finite value."""
        return self.wheels.nonfinite_inputs + self.planar.nonfinite_inputs

    def step(self, t_s: float, inp: EstimatorInputs, out: EstimatorOutputs) -> None:
        """Run one step at time ``t_s`` [s] on ``inp``; fill ``out`` in place."""
        self.steps += 1.0
        # 1. Timing: derivatives over h = t - t_prev.
        h = t_s - self.t_prev  # NaN on the first step
        self.t_prev = t_s
        timing_ok = 0.0 < h <= self.max_gap_s
        health = 0
        if not timing_ok:
            health |= HEALTH_TIMING
            if self.steps > 1.0:
                self.timing_faults += 1

        # 2. Input health: one check on the common path, the details only when it fails.
        yaw = inp.yaw_rate_radps
        ax = inp.ax_mps2
        ay_meas = inp.ay_mps2
        steer = inp.steering_wheel_angle_rad
        w_fl = inp.wheel_speed_fl_radps
        w_fr = inp.wheel_speed_fr_radps
        w_rl = inp.wheel_speed_rl_radps
        w_rr = inp.wheel_speed_rr_radps
        # The torque inputs of the driven axles: t_a, t_b the front (or the engine's), t_c,
        # t_d the rear; per wheel, or one per axle (t_a, t_c), or the engine torque (t_a).
        t_c = t_d = 0.0
        if self.wheels.engine:  # an engaged gear the vehicle does not have: no torque
            t_a = inp.engine_torque_nm if 0 <= inp.gear <= self.gears else _NAN
            t_b = 0.0
        elif self.axle_source:
            t_a = inp.axle_torque_front_nm if self.front_driven else 0.0
            t_b = 0.0
            if self.rear_driven:
                t_c = inp.axle_torque_rear_nm
        else:
            t_a = inp.torque_fl_nm if self.front_driven else 0.0
            t_b = inp.torque_fr_nm if self.front_driven else 0.0
            if self.rear_driven:
                t_c = inp.torque_rl_nm
                t_d = inp.torque_rr_nm
        lim_t = self.torque_limit
        lim_w = MAX_WHEEL_SPEED_RADPS
        lim_a = MAX_ACCEL_MPS2
        lim_s = self.max_steer_rad
        if not (inp.yaw_rate_valid and inp.ax_valid and inp.ay_valid and inp.steering_valid
                and inp.wheel_speed_valid and inp.torque_valid
                and -MAX_YAW_RATE_RADPS <= yaw <= MAX_YAW_RATE_RADPS
                and -lim_a <= ax <= lim_a and -lim_a <= ay_meas <= lim_a
                and -lim_s <= steer <= lim_s
                and -lim_w <= w_fl <= lim_w and -lim_w <= w_fr <= lim_w
                and -lim_w <= w_rl <= lim_w and -lim_w <= w_rr <= lim_w
                and -lim_t <= t_a <= lim_t and -lim_t <= t_b <= lim_t
                and -lim_t <= t_c <= lim_t and -lim_t <= t_d <= lim_t):
            health |= self._input_faults(inp, yaw, ax, ay_meas, steer, t_a, t_b, t_c, t_d)
        health |= self.plausibility.check_inputs(inp, health, t_a, t_b, not self.wheels.engine,
                                                 t_c, t_d, self.axle_source)
        torque_ok = not health & HEALTH_TORQUE
        # Friction brakes: known while applied only with the model on (a finite gain), a
        # valid, plausible pressure and both front wheels turning (at standstill the brake
        # holds with any torque up to gain x p).
        brake_nm = 0.0  # T_brake of each front wheel
        brake_rear_nm = 0.0  # T_brake of each rear wheel (eq. 4 on a driven rear axle)
        fxr_brake_n = 0.0  # FxR_b, the rear brake force
        fxf_brake_n = 0.0  # FxF_b, the front brake force (known part of a rear-drive's FxF)
        brake_known = True
        if not inp.brake_valid:
            health |= HEALTH_BRAKE
            brake_known = False
        elif inp.brake_active:
            health |= HEALTH_BRAKING
            p_bar = inp.brake_pressure_bar
            brake_known = (self.brake_model and inp.brake_pressure_valid
                           and 0.0 <= p_bar <= MAX_BRAKE_PRESSURE_BAR
                           and w_fl != 0.0 and w_fr != 0.0
                           and not (self.rear_driven and (w_rl == 0.0 or w_rr == 0.0)))
            if brake_known:
                brake_nm = self.brake_front_nmpbar * p_bar  # T_brake_i = gain_f p (eq. 4)
                if self.rear_driven:
                    brake_rear_nm = self.brake_rear_nmpbar * p_bar  # T_brake_3,4 (eq. 4)
                else:
                    rear_n = self.brake_rear_npbar * p_bar  # (T_b3/Re3 + T_b4/Re4), same p
                    fxr_brake_n = -rear_n if w_rl + w_rr > 0.0 else (
                        rear_n if w_rl + w_rr < 0.0 else 0.0)  # FxR_b opposes the rotation
                if not self.front_driven:
                    front_n = self.brake_front_fx_npbar * p_bar  # T_b1/Re1 + T_b2/Re2
                    fxf_brake_n = -front_n if w_fl + w_fr > 0.0 else (
                        front_n if w_fl + w_fr < 0.0 else 0.0)  # FxF_b opposes the rotation

        # Derivatives: first-order backward differences (NaN when not available). A rate
        # beyond MAX_* is a jump: the input counts as missing at this step, and its previous
        # value is forgotten so that the next step takes no derivative from the jumped one.
        # (NaN, after a missing value, compares False: no jump.)
        wheels_ok = not health & HEALTH_WHEEL_SPEED
        if timing_ok and wheels_ok:
            dw_fl = (w_fl - self.w_fl_prev) / h  # d(omega_1)/dt
            dw_fr = (w_fr - self.w_fr_prev) / h  # d(omega_2)/dt
            lim_dw = MAX_WHEEL_ACCEL_RADPS2
            if dw_fl > lim_dw or dw_fl < -lim_dw or dw_fr > lim_dw or dw_fr < -lim_dw:
                health |= HEALTH_WHEEL_SPEED
                wheels_ok = False
                dw_fl = dw_fr = _NAN
        else:
            dw_fl = dw_fr = _NAN
        dw_rl = dw_rr = 0.0  # d(omega_3,4)/dt: only where eq. 4 runs on the rear wheels
        if self.rear_driven:
            if timing_ok and wheels_ok:
                dw_rl = (w_rl - self.w_rl_prev) / h  # d(omega_3)/dt
                dw_rr = (w_rr - self.w_rr_prev) / h  # d(omega_4)/dt
                lim_dw = MAX_WHEEL_ACCEL_RADPS2
                if dw_rl > lim_dw or dw_rl < -lim_dw or dw_rr > lim_dw or dw_rr < -lim_dw:
                    health |= HEALTH_WHEEL_SPEED
                    wheels_ok = False
                    dw_fl = dw_fr = dw_rl = dw_rr = _NAN
            else:
                dw_rl = dw_rr = _NAN
        if wheels_ok:
            self.w_fl_prev = w_fl
            self.w_fr_prev = w_fr
            self.w_rl_prev = w_rl
            self.w_rr_prev = w_rr
        else:
            self.w_fl_prev = self.w_fr_prev = self.w_rl_prev = self.w_rr_prev = _NAN
        yaw_ok = not health & HEALTH_YAW_RATE
        yaw_accel = (yaw - self.yaw_prev) / h if timing_ok and yaw_ok else _NAN  # dr/dt
        if yaw_accel > MAX_YAW_ACCEL_RADPS2 or yaw_accel < -MAX_YAW_ACCEL_RADPS2:
            health |= HEALTH_YAW_RATE
            yaw_ok = False
            yaw_accel = _NAN
        self.yaw_prev = yaw if yaw_ok else _NAN
        if not health & HEALTH_STEERING:
            steer_rate = (steer - self.steer_prev) / h if timing_ok else _NAN
            if steer_rate > MAX_STEERING_RATE_RADPS or steer_rate < -MAX_STEERING_RATE_RADPS:
                health |= HEALTH_STEERING
                self.steer_prev = _NAN
            else:
                self.steer_prev = steer
        else:
            self.steer_prev = _NAN

        valid = 0
        # 3. Roll correction and vertical forces (eq. 1-3).
        vert = self.vertical
        fz_ok = not health & (HEALTH_AX | HEALTH_AY)
        if fz_ok:
            if not timing_ok:
                vert.gap()  # a dynamic roll restarts from steady state
            ax = vert.correct_ax(ax)  # pitch's gravity removed (see vertical.py)
            ay = vert.correct_ay(ay_meas)
            vert.update(ax, ay)
            out.ay_corrected_mps2 = ay
            out.roll_angle_rad = vert.roll_angle(ay)  # phi = K ay, or the roll model's
            valid |= VALID_FZ
        else:
            vert.gap()
            ay = out.ay_corrected_mps2
        fz1 = vert.fz1
        fz2 = vert.fz2
        out.fz_fl_n = fz1
        out.fz_fr_n = fz2
        out.fz_rl_n = vert.fz3
        out.fz_rr_n = vert.fz4

        # 4. Longitudinal forces of the driven wheels (eq. 4), with the brake torque when it
        # is known: wheels 1, 2 (front- and all-wheel drive), 3, 4 (rear- and all-wheel).
        not_braking = not health & (HEALTH_BRAKE | HEALTH_BRAKING)
        adapt = 0
        wf = self.wheels_front
        wr = self.wheels_rear
        # The torque this step uses is the one pushed torque_delay_s ago: its health is what
        # counts (a dropout shows torque_delay_s late, and so does the recovery).
        delayed_ok = True
        if wf is not None:
            delayed_ok = wf.wheel_torques(t_a if self.axle_source else inp.torque_fl_nm,
                                          inp.torque_fr_nm, inp.engine_torque_nm, inp.gear,
                                          torque_ok, t_s, inp.torque_t_s)
        if wr is not None:
            rear_ok = wr.wheel_torques(t_c if self.axle_source else inp.torque_rl_nm,
                                       inp.torque_rr_nm, inp.engine_torque_nm, inp.gear,
                                       torque_ok, t_s, inp.torque_t_s)
            delayed_ok = delayed_ok and rear_ok
        if delayed_ok != torque_ok:
            health ^= HEALTH_TORQUE
            torque_ok = delayed_ok
        # Effective rolling radii from the GNSS speed (issue 8): eq. 4 and vx use them.
        radii = self.radii
        radii.update(t_s, inp.gnss_speed_mps, inp.gnss_speed_valid,
                     timing_ok and fz_ok and wheels_ok and not health & (
                         HEALTH_YAW_RATE | HEALTH_STEERING),
                     w_fl, w_fr, w_rl, w_rr, steer, yaw, ax, ay,
                     wf.torque_fl_nm if wf is not None else 0.0,
                     wf.torque_fr_nm if wf is not None else 0.0, not_braking)
        if wf is not None:
            wf.radius_fl_m = radii.radius_fl_m
            wf.radius_fr_m = radii.radius_fr_m
        if wr is not None:
            wr.radius_fl_m = radii.radius_rl_m  # (the rear axle's left and right wheels)
            wr.radius_fr_m = radii.radius_rr_m
        self.rear_radius_l_m = radii.radius_rl_m
        self.rear_radius_r_m = radii.radius_rr_m
        fx_ok = False
        if fz_ok and brake_known and _isfinite(dw_fl + dw_fr + dw_rl + dw_rr):
            fx_ok = True
            if wf is not None:
                fx_ok = wf.update(w_fl, w_fr, dw_fl, dw_fr, fz1, fz2, brake_nm, t_s,
                                  inp.wheel_speed_t_s)
            if wr is not None:  # eq. 4 on wheels 3, 4: Iw_r, Re3, Re4, Fz3, Fz4, gain_r p
                rear_fx_ok = wr.update(w_rl, w_rr, dw_rl, dw_rr, vert.fz3, vert.fz4,
                                       brake_rear_nm, t_s, inp.wheel_speed_t_s)
                fx_ok = fx_ok and rear_fx_ok
            if not not_braking:
                adapt |= ADAPT_BRAKE_TORQUE
        fx1 = out.fx_fl_n
        fx2 = out.fx_fr_n
        fx3 = out.fx_rl_n
        fx4 = out.fx_rr_n
        if wf is not None:
            fx1 = wf.fx_fl_n
            fx2 = wf.fx_fr_n
            out.fx_fl_n = fx1
            out.fx_fr_n = fx2
            out.std_fx_fl_n = wf.std_fl_n()
            out.std_fx_fr_n = wf.std_fr_n()
        if wr is not None:
            fx3 = wr.fx_fl_n  # Fx3, Fx4 (eq. 4)
            fx4 = wr.fx_fr_n
            out.fx_rl_n = fx3
            out.fx_rr_n = fx4
            out.std_fx_rl_n = wr.std_fl_n()
            out.std_fx_rr_n = wr.std_fr_n()
        # Valid after warmup_s of consecutive updates: a gap leaves a stale estimate.
        if not fx_ok:
            self.fx_run = 0
        elif self.fx_run < self.warmup_steps:
            self.fx_run += 1
        fx_warm = fx_ok and self.fx_run >= self.warmup_steps
        if fx_warm:
            if wf is not None:
                valid |= VALID_FX_FRONT
            if wr is not None:
                valid |= VALID_FX_REAR_WHEELS | VALID_FX_REAR

        # 5. Planar forces (eq. 5-16) and the mode.
        planar = self.planar
        steer_ok = not health & HEALTH_STEERING
        if steer_ok:
            out.road_wheel_angle_rad = steer * self.inv_steering_ratio  # delta
        if wheels_ok:  # rear axle speed, for drag
            out.speed_mps = 0.5 * (w_rl * self.rear_radius_l_m + w_rr * self.rear_radius_r_m)
        # Without a healthy torque signal (a car with none on the bus, or a dropout), the
        # degraded mode keeps the axle lateral forces: the drive force from the longitudinal
        # balance, on the configured axle(s) (front_share), the other free rolling, each axle
        # split evenly left/right.
        degraded = not fx_ok and not torque_ok and fz_ok and not_braking and wheels_ok and (
            timing_ok)
        # Online mass (estimator/mass.py): on straight steps with the driven wheels' Fx valid;
        # the estimate, once good, replaces m (and lf, Iz) in eq. 12-15 from this step on and
        # in eq. 1-3 from the next (this step's Fz are computed).
        mass = self.mass
        if mass.enabled:
            mass.track_speed(t_s, out.speed_mps, wheels_ok and timing_ok)
            if self.wheels.engine:
                mass.gear(t_s, inp.gear)
            modes = self.tuning.modes
            if (fx_ok and steer_ok and fz_ok and wheels_ok
                    and -modes.steer_threshold_rad < steer < modes.steer_threshold_rad
                    and -modes.ay_threshold_mps2 < ay < modes.ay_threshold_mps2):
                if wr is None:
                    mass.update(t_s, ax, fx1 + fx2 + fxr_brake_n, out.speed_mps)
                elif wf is None:
                    mass.update(t_s, ax, fx3 + fx4 + fxf_brake_n, out.speed_mps)
                else:
                    mass.update(t_s, ax, fx1 + fx2 + fx3 + fx4, out.speed_mps)
            m_used = mass.mass_kg
            if not -MASS_APPLY_STEP_KG < m_used - self.mass_applied_kg < MASS_APPLY_STEP_KG:
                self.mass_applied_kg = m_used
                vert.set_mass(m_used, mass.lf_m)
                planar.set_mass(m_used, mass.lf_m, mass.iz_kgm2)
        if (fx_ok or degraded) and steer_ok and _isfinite(yaw_accel):
            delta = out.road_wheel_angle_rad
            vx = out.speed_mps
            # Rear rolling-resistance yaw moment (Fx4 - Fx3) s_r / 2, Fx_i = -Fz_i e / Re_i.
            m_rr = (vert.fz3 * self.rr_rear_l - vert.fz4 * self.rr_rear_r) if vx > 0.0 else (
                (vert.fz4 * self.rr_rear_r - vert.fz3 * self.rr_rear_l) if vx < 0.0 else 0.0)
            # ... and the front's, (Fx2 - Fx1) s_f / 2 cos d (the rear-drive rows' M_x)
            m_rr_f = (vert.fz1 * self.rr_front_l - vert.fz2 * self.rr_front_r) if vx > 0.0 else (
                (vert.fz2 * self.rr_front_r - vert.fz1 * self.rr_front_l) if vx < 0.0 else 0.0)
            if degraded and self.front_share == 1.0:  # front-wheel drive: the paper's car
                # FxR assumed = rear rolling resistance -(Fz3/Re3 + Fz4/Re4) e (by direction)
                fxr_rr = -(vert.fz3 * self.rr_rear_l + vert.fz4 * self.rr_rear_r) * (
                    self.inv_half_track_r)
                if vx < 0.0:
                    fxr_rr = -fxr_rr
                elif vx == 0.0:
                    fxr_rr = 0.0
                fx_front = planar.front_force_from_balance(ax, delta, vx, fxr_rr)
                fx1 = fx2 = 0.5 * fx_front
                out.fx_fl_n = fx1
                out.fx_fr_n = fx2
                if wr is not None:  # (an all-wheel-drive car configured all to the front)
                    out.fx_rl_n = out.fx_rr_n = 0.5 * fxr_rr
                planar.update(t_s, ax, ay, yaw_accel, steer, delta, vx, fx1, fx2, fz1, fz2,
                              m_rr, 0.0 if wr is None else fxr_rr, yaw, inp.yaw_rate_t_s,
                              inp.ay_t_s)
            elif degraded:
                # The drive force D on the axles by front_share q, the rolling resistances
                # RR_F, RR_R known: FxF = RR_F + q D, FxR = RR_R + (1 - q) D and eq. 5,
                # FxF cos d + FxR = B  ->  D = (B - RR_F cos d - RR_R) / (q cos d + 1 - q).
                sgn = 1.0 if vx > 0.0 else (-1.0 if vx < 0.0 else 0.0)
                rr3 = -sgn * vert.fz3 * self.rr_rear_l * self.inv_half_track_r  # -Fz3 e/Re3
                rr4 = -sgn * vert.fz4 * self.rr_rear_r * self.inv_half_track_r
                inv_half_f = 1.0 / self.half_track_f_m
                rr1 = -sgn * vert.fz1 * self.rr_front_l * inv_half_f  # -Fz1 e / Re1
                rr2 = -sgn * vert.fz2 * self.rr_front_r * inv_half_f
                cd = math.cos(delta)
                q = self.front_share
                drive_n = (planar.balance_n(ax, delta, vx) - (rr1 + rr2) * cd - rr3 - rr4) / (
                    q * cd + 1.0 - q)  # D
                fx1 = rr1 + 0.5 * q * drive_n  # Fx1 = RR1 + q D / 2
                fx2 = rr2 + 0.5 * q * drive_n
                fx3 = rr3 + 0.5 * (1.0 - q) * drive_n  # Fx3 = RR3 + (1 - q) D / 2
                fx4 = rr4 + 0.5 * (1.0 - q) * drive_n
                out.fx_fl_n = fx1
                out.fx_fr_n = fx2
                out.fx_rl_n = fx3
                out.fx_rr_n = fx4
                m_rear = (fx4 - fx3) * self.half_track_r_m  # (Fx4 - Fx3) s_r / 2
                if wf is None:  # rear-wheel drive: the rear-drive rows, FxR known
                    planar.update(t_s, ax, ay, yaw_accel, steer, delta, vx, fx1, fx2, fz1,
                                  fz2, m_rear + m_rr_f * cd, 0.0, yaw, inp.yaw_rate_t_s,
                                  inp.ay_t_s, fx3 + fx4)
                else:  # all-wheel drive: the front-drive rows with FxR known
                    planar.update(t_s, ax, ay, yaw_accel, steer, delta, vx, fx1, fx2, fz1,
                                  fz2, m_rear, fx3 + fx4, yaw, inp.yaw_rate_t_s, inp.ay_t_s)
            elif wr is None:  # front-wheel drive (the paper's): theta = [FyF, FyR, FxR]
                planar.update(t_s, ax, ay, yaw_accel, steer, delta, vx, fx1, fx2, fz1, fz2,
                              m_rr, fxr_brake_n, yaw, inp.yaw_rate_t_s, inp.ay_t_s)
            elif wf is None:  # rear-wheel drive: theta = [FyF, FyR, FxF], Fx3, Fx4 known
                m_rear = (fx4 - fx3) * self.half_track_r_m  # (Fx4 - Fx3) s_r / 2
                planar.update(t_s, ax, ay, yaw_accel, steer, delta, vx, 0.0, 0.0, fz1, fz2,
                              m_rear + m_rr_f * math.cos(delta), fxf_brake_n, yaw,
                              inp.yaw_rate_t_s, inp.ay_t_s, fx3 + fx4)
            else:  # all-wheel drive: four Fx known; the third parameter eq. 5's residual
                m_rear = (fx4 - fx3) * self.half_track_r_m  # (Fx4 - Fx3) s_r / 2
                planar.update(t_s, ax, ay, yaw_accel, steer, delta, vx, fx1, fx2, fz1, fz2,
                              m_rear, fx3 + fx4, yaw, inp.yaw_rate_t_s, inp.ay_t_s)
            if planar.valid:
                if degraded:
                    valid |= VALID_FY_AXLE | FLAG_DEGRADED_NO_TORQUE
                elif wf is None:  # the front axle's force from the balance
                    valid |= VALID_FY_AXLE | VALID_FX_FRONT if fx_warm else VALID_FY_AXLE
                elif wr is None:
                    valid |= VALID_FY_AXLE | VALID_FX_REAR
                else:
                    valid |= VALID_FY_AXLE
        else:
            planar.skip()
        fyf = planar.fyf
        out.fy_front_n = fyf
        out.fy_rear_n = planar.fyr
        if wr is None:  # FxR the planar's third parameter
            out.fx_rear_n = planar.fxr
            out.std_fx_rear_n = planar.std_fxr
        else:  # FxR = Fx3 + Fx4 (eq. 4)
            out.fx_rear_n = out.fx_rl_n + out.fx_rr_n
            out.std_fx_rear_n = out.std_fx_rl_n + out.std_fx_rr_n  # <= s3 + s4: as FxF's
        if wf is None and not degraded:  # FxF the planar's third parameter, shared evenly
            out.fx_fl_n = out.fx_fr_n = 0.5 * planar.fxr
            out.std_fx_fl_n = out.std_fx_fr_n = 0.5 * planar.std_fxr
            out.fx_front_n = planar.fxr
            out.std_fx_front_n = planar.std_fxr
        else:
            out.fx_front_n = out.fx_fl_n + out.fx_fr_n  # FxF = Fx1 + Fx2
            # std(Fx1 + Fx2) <= s1 + s2: their errors correlate (one torque split, the
            # shared rolling resistance and wheel-speed filter model; measured on the
            # simulator's library: correlation ~0.5, var(z) 1.9 with sqrt(s1^2 + s2^2))
            out.std_fx_front_n = out.std_fx_fl_n + out.std_fx_fr_n
        out.std_fy_front_n = planar.std_fyf
        out.std_fy_rear_n = planar.std_fyr
        out.mode = planar.mode

        # Individual front lateral forces, eq. 8 (approximate).
        fz_front = fz1 + fz2
        if valid & VALID_FY_AXLE and fz_ok and fz_front > 0.0:
            out.fy_fl_n = fyf * fz1 / fz_front  # eq. 8: Fy1 = FyF Fz1 / (Fz1 + Fz2)
            out.fy_fr_n = fyf * fz2 / fz_front  # eq. 8: Fy2 = FyF Fz2 / (Fz1 + Fz2)
            valid |= VALID_FY_WHEEL | FLAG_FY_WHEEL_APPROXIMATE

        # 6. Status, and the vehicle parameters used.
        out.mass_kg = planar.mass_kg
        out.std_mass_kg = mass.std_kg()
        out.cog_to_front_axle_m = planar.lf_m
        out.std_cog_to_front_axle_m = 0.0  # not observable: from the configured load position
        out.yaw_inertia_kgm2 = planar.yaw_inertia_kgm2
        out.rolling_radius_front_m = radii.radius_front_m
        out.rolling_radius_rear_m = radii.radius_rear_m
        out.std_rolling_radius_front_m = radii.std_front_m
        out.std_rolling_radius_rear_m = radii.std_rear_m
        adapt |= radii.adapt
        if mass.used:
            adapt |= ADAPT_MASS
            if mass.lf_m != mass.lf_nominal_m:
                adapt |= ADAPT_LOAD_POSITION
        out.adapt = adapt
        # 7. Calibrated stds (module docstring): std_pub = sqrt((a std_rls)^2 + b^2).
        # By layout: fx_front's calibration is eq. 4's (every driven wheel's), fx_rear's
        # the planar balance's (the undriven axle's force: FxR, or a rear drive's FxF).
        if self.calibrated:
            if wf is not None:  # eq. 4 on wheels 1, 2
                s = out.std_fx_fl_n
                out.std_fx_fl_n = math.sqrt(self.scale2_fx_front * s * s
                                            + self.floor2_fx_front)  # sqrt(a^2 s^2 + b^2)
                s = out.std_fx_fr_n
                out.std_fx_fr_n = math.sqrt(self.scale2_fx_front * s * s
                                            + self.floor2_fx_front)  # sqrt(a^2 s^2 + b^2)
                out.std_fx_front_n = out.std_fx_fl_n + out.std_fx_fr_n  # std(Fx1 + Fx2), as above
            else:  # the rear-drive rows' FxF, shared evenly
                s = out.std_fx_front_n
                s = math.sqrt(self.scale2_fx_rear * s * s + self.floor2_fx_rear)  # std(FxF)
                out.std_fx_front_n = s
                out.std_fx_fl_n = out.std_fx_fr_n = 0.5 * s  # std(FxF / 2)
            if planar.weight > 0.0:  # straight driving's FyF = FyR = 0: its own std
                s = out.std_fy_front_n
                out.std_fy_front_n = math.sqrt(self.scale2_fy_front * s * s
                                               + self.floor2_fy_front)  # sqrt(a^2 s^2 + b^2)
                s = out.std_fy_rear_n
                out.std_fy_rear_n = math.sqrt(self.scale2_fy_rear * s * s
                                              + self.floor2_fy_rear)  # sqrt(a^2 s^2 + b^2)
            if wr is None:  # the front-drive rows' FxR
                s = out.std_fx_rear_n
                out.std_fx_rear_n = math.sqrt(self.scale2_fx_rear * s * s
                                              + self.floor2_fx_rear)  # sqrt(a^2 s^2 + b^2)
            else:  # eq. 4 on wheels 3, 4, with eq. 4's calibration
                s = out.std_fx_rl_n
                out.std_fx_rl_n = math.sqrt(self.scale2_fx_front * s * s
                                            + self.floor2_fx_front)  # sqrt(a^2 s^2 + b^2)
                s = out.std_fx_rr_n
                out.std_fx_rr_n = math.sqrt(self.scale2_fx_front * s * s
                                            + self.floor2_fx_front)  # sqrt(a^2 s^2 + b^2)
                out.std_fx_rear_n = out.std_fx_rl_n + out.std_fx_rr_n  # std(Fx3 + Fx4), as FxF's

        out.t_s = t_s
        out.valid = valid
        out.input_health = health
        out.steps = self.steps
        out.timing_faults = self.timing_faults
        self.plausibility.check_outputs(out)  # outputs beyond physics: not valid
