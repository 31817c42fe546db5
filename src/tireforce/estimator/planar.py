"""The planar (two-track) estimator of FyF, FyR, FxR (eq. 5-16) and its two modes.

With Fx1, Fx2 from eq. 4, drag F_drag = 0.5 rho CdA vx |vx| (eq. 16), d the road-wheel
angle and k = (Fz1 - Fz2) / (Fz1 + Fz2) from eq. 8, the rows of eq. 12-15 are
``Y = H theta`` with theta = [FyF, FyR, FxR]::

    Y1 = m ax + F_drag - (Fx1 + Fx2) cos d             H1 = [-sin d,                      0,   1]
    Y2 = m ay - (Fx1 + Fx2) sin d                      H2 = [ cos d,                      1,   0]
    Y3 = Iz dr/dt - (Fx1 + Fx2) lf sin d
         - (Fx2 - Fx1) (s_f / 2) cos d - M_rr          H3 = [lf cos d + k (s_f/2) sin d, -lr,  0]

For a front-wheel-drive car the paper neglects Fx4 - Fx3 in the yaw balance. Here its known
part, the rear wheels' rolling resistance -Fz_i e / Re_i (from the estimated Fz3, Fz4), is
moved to the left of Y3 as ``M_rr = (Fx4 - Fx3)_rr s_r / 2``; the rest (rear inertia,
braking) stays neglected. Without it a steady circle at 0.6 g is biased by about 0.2 %.

Friction brakes (the paper's future work: "FxR collects the error"). While the rear brakes'
torque is known (brake pressure x the vehicle's rear gain, see the core), its force
``FxR_b = -(T_b3 / Re3 + T_b4 / Re4)`` (by the direction of rotation) is a known part of FxR:
it is moved to the left of Y1 and only the rest, ``FxR - FxR_b`` (rolling resistance, the
rear wheels' inertia, the model's errors), is estimated by the RLS; the output FxR is the
sum. Measured against estimating all of FxR by the RLS, as the paper's "FxR collects the
error" would have it (docs/explanation/validation.md "Friction brakes", seed 0): FxR's NRMSE 7.9 %
instead of
20.7 % on the straight braking, 8.3 % instead of 8.9 % on the brake in a turn, 14.9 %
instead of 18.8 % on the mixed drive. The straight-driving RLS (memory about 0.2 s) lags the
brake force's ramps, while the rest changes slowly; in combined mode (memory one sample)
the gain is small. Fx1, Fx2, FyF, FyR are the same either way (Y2, Y3 do not hold FxR).
The rear wheels' inertia is left in the rest (the vehicle file has no rear Iw; about 100 N
at 5.5 m/s^2), and so is what dominates the remaining error, the pitch angle's share of
gravity in the measured ax (about 230 N at 5.5 m/s^2). The left/right brake forces are
equal (one pressure), so the yaw moment gets nothing from them.

Drive layouts. The third parameter is the longitudinal force of the axle whose wheels eq. 4
does not cover, ``theta = [FyF, FyR, X]`` (docs/explanation/drive_layouts.md derives each):

* front-wheel drive (the paper): X = FxR, the rows above;
* rear-wheel drive: Fx3, Fx4 known from eq. 4, X = FxF (the front axle's, in the wheel
  frame, shared evenly by its wheels); with FxR = Fx3 + Fx4 and M_x = (Fx4 - Fx3) s_r/2 +
  the front rolling-resistance moment::

    Y1 = m ax + F_drag - FxR               H1 = [-sin d,                      0,   cos d]
    Y2 = m ay                              H2 = [ cos d,                      1,   sin d]
    Y3 = Iz dr/dt - M_x                    H3 = [lf cos d + k (s_f/2) sin d, -lr,  lf sin d]

  (the known part of FxF, the front brake force, moved to the left as ``H[:, 2] FxF_b``);
* all-wheel drive: all four Fx known; the front-wheel-drive rows with FxR known
  (``fxr_known_n``) leave X the longitudinal balance's residual (accelerometer bias, grade,
  drag error): estimated, so that it does not reach FyF through Y1's 1 / sin d.

Modes (paper section 2.1). Everything here advances only on steps that update (the caller
calls :meth:`skip` on the others), so a gap in the inputs neither completes a switch nor
leaves a stale estimate flagged valid:

* straight driving: only Y1, with FyF = FyR = 0, i.e. a scalar RLS for FxR. It runs in every
  mode (fed ``Y1 + sin d FyF`` with the current FyF estimate) so it is ready at a switch.
* combined: the three rows, a 3-parameter RLS, frozen in straight driving.
* "excited" = |steering-wheel angle| > steer_threshold or |roll-corrected ay| > ay_threshold
  (the second keeps combined mode on a banked road, where the car turns without steering).
  Excited for combined_hold_s -> combined; not excited for straight_hold_s -> straight.
* output = w * combined + (1 - w) * straight, with the combined estimator's weight w:
  - to combined from straight driving, the combined RLS restarts from the straight output
    theta = [0, 0, FxR] (continuous by construction) with P = P0, and w = 1 at once: a blend
    from FyF = 0 would only add lag at every turn-in. The lateral outputs are flagged invalid
    until the restarted RLS has warmed up (mode "to_combined");
  - to straight driving, w falls linearly to 0 over overlap_s (mode "to_straight"), both
    estimators running, so the output has no step from the combined estimate to FyF = 0;
  - excitation during that blend turns w back up at the same rate, without a restart.
"""

from __future__ import annotations

import math

from tireforce.estimator.outputs import (
    MODE_COMBINED,
    MODE_STRAIGHT,
    MODE_TO_COMBINED,
    MODE_TO_STRAIGHT,
)
from tireforce.estimator.rls import Rls3, ScalarRls
from tireforce.params import TuningParams, VehicleParams


class PlanarForces:
    """Fills ``fyf``, ``fyr``, ``fxr`` and their std from one step's measurements."""

    __slots__ = (
        "ay_threshold_mps2",
        "blend_rate",
        "combined",
        "combined_hold_s",
        "combined_run",
        "drag_coef_kgpm",
        "excited_since_s",
        "front_unknown",
        "fxr",
        "fyf",
        "fyr",
        "half_track_f_m",
        "hold_eps_s",
        "lf_m",
        "lr_m",
        "mass_kg",
        "mode",
        "quiet_since_s",
        "std_fxr",
        "std_fyf",
        "std_fyr",
        "steer_threshold_rad",
        "steering_excited",
        "straight",
        "straight_hold_s",
        "straight_run",
        "straight_std_fixed",
        "straight_std_fyf",
        "straight_std_fyr",
        "target_combined",
        "w1",
        "w2",
        "w3",
        "warmup_steps",
        "weight",
        "yaw_inertia_kgm2",
    )

    def __init__(self, v: VehicleParams, t: TuningParams) -> None:
        c = t.combined_rls
        s = t.straight_rls
        self.combined = Rls3(c.forgetting_factor, (0.0, 0.0, 0.0),
                             (c.initial_std[0], c.initial_std[1], c.initial_std[2]),
                             c.covariance_trace_min, c.covariance_trace_max, rows_per_step=3)
        self.straight = ScalarRls(s.forgetting_factor, s.row_weights[0], 0.0, s.initial_std[0],
                                  s.covariance_trace_min, s.covariance_trace_max)
        self.w1, self.w2, self.w3 = c.row_weights
        self.mass_kg = v.mass_kg
        self.yaw_inertia_kgm2 = v.yaw_inertia_kgm2
        self.lf_m = v.cog_to_front_axle_m
        self.lr_m = v.cog_to_rear_axle_m
        self.half_track_f_m = 0.5 * v.track_front_m
        self.drag_coef_kgpm = 0.5 * v.air_density_kgpm3 * v.drag_area_m2  # eq. 16: 0.5 rho CdA
        self.front_unknown = not v.drive.front_driven  # rear-wheel drive: X = FxF
        m = t.modes
        self.steer_threshold_rad = m.steer_threshold_rad
        self.ay_threshold_mps2 = m.ay_threshold_mps2
        self.straight_hold_s = m.straight_hold_s
        self.combined_hold_s = m.combined_hold_s
        # Holds are whole steps: compared with a thousandth of a step of slack, so that the
        # rounding of t (large after hours of running) cannot add a step to a hold.
        self.hold_eps_s = 1e-3 / t.sample_rate_hz
        overlap_steps = round(m.overlap_s * t.sample_rate_hz)
        self.blend_rate = 1.0 / overlap_steps if overlap_steps > 0 else 1.0  # of w, per step
        self.warmup_steps = round(t.warmup_s * t.sample_rate_hz)
        # In straight driving |m ay| < m ay_threshold, shared by the axles as lr/L : lf/L:
        # half of that bound is the standard deviation reported for the assumed FyF = FyR = 0.
        bound = v.mass_kg * m.ay_threshold_mps2 / v.wheelbase_m
        self.straight_std_fyf = 0.5 * bound * v.cog_to_rear_axle_m
        self.straight_std_fyr = 0.5 * bound * v.cog_to_front_axle_m
        # A calibrated tuning gives the std of the assumption itself (the true axle force
        # in straight driving, measured on the simulator: tireforce.validation.confidence).
        conf = t.confidence
        self.straight_std_fixed = conf.enabled and (conf.fy_front.straight_std_n is not None
                                                    or conf.fy_rear.straight_std_n is not None)
        if conf.enabled and conf.fy_front.straight_std_n is not None:
            self.straight_std_fyf = conf.fy_front.straight_std_n
        if conf.enabled and conf.fy_rear.straight_std_n is not None:
            self.straight_std_fyr = conf.fy_rear.straight_std_n
        self.mode = MODE_STRAIGHT
        self.target_combined = False
        self.weight = 0.0  # w: weight of the combined estimator in the output
        self.excited_since_s = math.nan
        self.steering_excited = False
        self.quiet_since_s = math.nan
        self.straight_run = 0  # consecutive updated steps, up to warmup_steps
        self.combined_run = 0
        self.fyf = self.fyr = self.fxr = 0.0
        self.std_fyf = self.straight_std_fyf
        self.std_fyr = self.straight_std_fyr
        self.std_fxr = self.straight.std()

    @property
    def resets(self) -> int:
        return self.combined.resets + self.straight.resets

    @property
    def nonfinite_inputs(self) -> int:
        return self.combined.nonfinite_inputs + self.straight.nonfinite_inputs

    def set_mass(self, mass_kg: float, lf_m: float, iz_kgm2: float) -> None:
        """m, lf (lr = L - lf) and Iz of eq. 12-15 and the straight-mode bound: the configured
        ones or the online estimates (estimator/mass.py)."""
        wheelbase_m = self.lf_m + self.lr_m  # L
        self.mass_kg = mass_kg
        self.lf_m = lf_m
        self.lr_m = wheelbase_m - lf_m
        self.yaw_inertia_kgm2 = iz_kgm2
        if not self.straight_std_fixed:  # else the tuning's calibrated straight_std_n
            bound = mass_kg * self.ay_threshold_mps2 / wheelbase_m  # |m ay| < m ay_thr.
            self.straight_std_fyf = 0.5 * bound * self.lr_m
            self.straight_std_fyr = 0.5 * bound * lf_m

    def front_force_from_balance(self, ax_mps2: float, delta_rad: float, speed_mps: float,
                                 fxr_n: float) -> float:
        """Degraded mode (no torque): Fx1 + Fx2 from eq. 5 with FxR assumed and the current
        FyF: (m ax + F_drag - FxR + FyF sin d) / cos d."""
        drag = self.drag_coef_kgpm * speed_mps * abs(speed_mps)  # eq. 16
        return (self.mass_kg * ax_mps2 + drag - fxr_n + self.fyf * math.sin(delta_rad)) / (
            math.cos(delta_rad))

    def balance_n(self, ax_mps2: float, delta_rad: float, speed_mps: float) -> float:
        """Eq. 5 solved for the longitudinal forces, with the current FyF:
        FxF cos d + FxR = m ax + F_drag + FyF sin d [N] (the degraded mode's)."""
        drag = self.drag_coef_kgpm * speed_mps * abs(speed_mps)  # eq. 16
        return self.mass_kg * ax_mps2 + drag + self.fyf * math.sin(delta_rad)

    def skip(self) -> None:
        """This step could not update (an input missing, braking, a time jump): the warm-up
        and the hold timers start again; estimates and the blend hold."""
        self.straight_run = 0
        self.combined_run = 0
        self.excited_since_s = math.nan
        self.steering_excited = False
        self.quiet_since_s = math.nan

    def update(self, t_s: float, ax_mps2: float, ay_mps2: float, yaw_accel_radps2: float,
               steer_rad: float, delta_rad: float, speed_mps: float, fx1_n: float,
               fx2_n: float, fz1_n: float, fz2_n: float, rear_rr_moment_nm: float,
               fxr_known_n: float = 0.0, yaw_rate_radps: float = math.nan,
               yaw_t_s: float = math.nan, ay_t_s: float = math.nan,
               fxr_n: float = 0.0) -> None:
        """Mode decision, one step of the RLS that run, then the (blended) output.

        ``fxr_known_n``: the known part of the third parameter at this step (the rear brake
        force of a front-wheel-drive car, the front one of a rear-wheel-drive car, 0 without
        braking; all-wheel drive: FxR = Fx3 + Fx4); the RLS estimate the rest.
        ``rear_rr_moment_nm``: the known yaw moment of the forces other than Fx1, Fx2 (M_x's
        rear and, rear-wheel drive, front rolling-resistance part). Rear-wheel drive:
        ``fx1_n``, ``fx2_n`` are not used (FxF is the unknown) and ``fxr_n`` is Fx3 + Fx4.
        (The yaw rate and the samples' times are the ``kalman`` method's: this one uses the
        differentiated yaw rate.)"""
        self._decide(t_s, steer_rad, ay_mps2)
        if self.front_unknown:
            self._update_rear_drive(ax_mps2, ay_mps2, yaw_accel_radps2, delta_rad, speed_mps,
                                    fz1_n, fz2_n, rear_rr_moment_nm, fxr_known_n, fxr_n)
            return
        sd = math.sin(delta_rad)
        cd = math.cos(delta_rad)
        fx_sum = fx1_n + fx2_n
        m = self.mass_kg
        drag = self.drag_coef_kgpm * speed_mps * abs(speed_mps)  # eq. 16: 0.5 rho CdA vx|vx|
        y1 = m * ax_mps2 + drag - fx_sum * cd - fxr_known_n  # eq. 13, less the known FxR_b
        warm = self.warmup_steps
        # Straight estimator, always: Y1 = FxR - sin d FyF, with FyF taken from the output.
        if self.straight.update(y1 + sd * self.fyf, 1.0):
            if self.straight_run < warm:
                self.straight_run += 1
        else:
            self.straight_run = 0
        if self.target_combined or self.weight > 0.0:
            lf = self.lf_m
            hs = self.half_track_f_m
            fz_front = fz1_n + fz2_n
            k = (fz1_n - fz2_n) / fz_front if fz_front > 0.0 else 0.0  # eq. 8: Fy1-Fy2 = k FyF
            y2 = m * ay_mps2 - fx_sum * sd  # eq. 14
            y3 = (self.yaw_inertia_kgm2 * yaw_accel_radps2 - fx_sum * lf * sd
                  - (fx2_n - fx1_n) * hs * cd - rear_rr_moment_nm)  # eq. 15
            rls = self.combined
            ok = (rls.update_row(y1, -sd, 0.0, 1.0, self.w1, True)  # H1 = [-sin d, 0, 1]
                  and rls.update_row(y2, cd, 1.0, 0.0, self.w2, False)  # H2 = [cos d, 1, 0]
                  and rls.update_row(y3, lf * cd + k * hs * sd, -self.lr_m, 0.0, self.w3,
                                     False))  # H3 = [lf cos d + k s_f/2 sin d, -lr, 0]
            if not ok:
                self.combined_run = 0
            elif self.combined_run < warm:
                self.combined_run += 1
        self._output()
        self.fxr += fxr_known_n  # FxR = FxR_b + the estimated rest

    def _update_rear_drive(self, ax_mps2: float, ay_mps2: float, yaw_accel_radps2: float,
                           delta_rad: float, speed_mps: float, fz1_n: float, fz2_n: float,
                           moment_nm: float, fxf_known_n: float, fxr_n: float) -> None:
        """The rear-wheel-drive rows (module docstring): theta = [FyF, FyR, FxF]."""
        sd = math.sin(delta_rad)
        cd = math.cos(delta_rad)
        m = self.mass_kg
        lf = self.lf_m
        hs = self.half_track_f_m
        drag = self.drag_coef_kgpm * speed_mps * abs(speed_mps)  # eq. 16: 0.5 rho CdA vx|vx|
        y1 = m * ax_mps2 + drag - fxr_n - cd * fxf_known_n  # eq. 5: FxF cos d - FyF sin d
        warm = self.warmup_steps
        # Straight estimator: Y1 = FxF cos d - FyF sin d with FyF from the output.
        if self.straight.update(y1 + sd * self.fyf, cd):
            if self.straight_run < warm:
                self.straight_run += 1
        else:
            self.straight_run = 0
        if self.target_combined or self.weight > 0.0:
            fz_front = fz1_n + fz2_n
            k = (fz1_n - fz2_n) / fz_front if fz_front > 0.0 else 0.0  # eq. 8: Fy1-Fy2 = k FyF
            y2 = m * ay_mps2 - sd * fxf_known_n  # eq. 6: FyF cos d + FyR + FxF sin d
            y3 = (self.yaw_inertia_kgm2 * yaw_accel_radps2 - moment_nm
                  - lf * sd * fxf_known_n)  # eq. 7: a FyF - lr FyR + lf sin d FxF
            rls = self.combined
            ok = (rls.update_row(y1, -sd, 0.0, cd, self.w1, True)  # H1 = [-sin d, 0, cos d]
                  and rls.update_row(y2, cd, 1.0, sd, self.w2, False)  # H2 = [cos d, 1, sin d]
                  and rls.update_row(y3, lf * cd + k * hs * sd, -self.lr_m, lf * sd, self.w3,
                                     False))  # H3 = [lf cos d + k s_f/2 sin d, -lr, lf sin d]
            if not ok:
                self.combined_run = 0
            elif self.combined_run < warm:
                self.combined_run += 1
        self._output()
        self.fxr += fxf_known_n  # FxF = FxF_b + the estimated rest

    def _decide(self, t_s: float, steer_rad: float, ay_mps2: float) -> None:
        """Hold timers, the target estimator and the blend weight (once per updated step)."""
        steering = abs(steer_rad) > self.steer_threshold_rad
        self.steering_excited = steering
        excited = steering or abs(ay_mps2) > self.ay_threshold_mps2
        if excited:
            self.quiet_since_s = math.nan
            if self.excited_since_s != self.excited_since_s:  # NaN: excitation starts now
                self.excited_since_s = t_s
            if not self.target_combined and t_s - self.excited_since_s >= (
                    self.combined_hold_s - self.hold_eps_s):
                self.target_combined = True
                if self.weight == 0.0:  # from straight driving: restart from its output
                    self.combined.restart(0.0, 0.0, self.straight.theta)
                    self.combined_run = 0
                    self.weight = 1.0
        else:
            self.excited_since_s = math.nan
            if self.quiet_since_s != self.quiet_since_s:
                self.quiet_since_s = t_s
            if self.target_combined and t_s - self.quiet_since_s >= (
                    self.straight_hold_s - self.hold_eps_s):
                self.target_combined = False
        w = self.weight
        if self.target_combined:
            w = w + self.blend_rate if w < 1.0 else 1.0  # back up after a reversed blend
            self.weight = w if w < 1.0 else 1.0
            warm = self.combined_run >= self.warmup_steps
            self.mode = MODE_COMBINED if self.weight == 1.0 and warm else MODE_TO_COMBINED
        else:
            w = w - self.blend_rate
            self.weight = w if w > 0.0 else 0.0
            self.mode = MODE_TO_STRAIGHT if self.weight > 0.0 else MODE_STRAIGHT

    def _output(self) -> None:
        a = self.weight  # of the combined estimator; straight driving has FyF = FyR = 0
        st = self.straight
        if a == 0.0:
            self.fyf = 0.0
            self.fyr = 0.0
            self.fxr = st.theta
            self.std_fyf = self.straight_std_fyf
            self.std_fyr = self.straight_std_fyr
            self.std_fxr = st.std()
            return
        c = self.combined
        scale = c.cov_scale()  # cov(theta) = scale * P
        if a == 1.0:
            self.fyf = c.t0
            self.fyr = c.t1
            self.fxr = c.t2
            self.std_fyf = math.sqrt(scale * c.p00)
            self.std_fyr = math.sqrt(scale * c.p11)
            self.std_fxr = math.sqrt(scale * c.p22)
            return
        b = 1.0 - a
        self.fyf = a * c.t0
        self.fyr = a * c.t1
        self.fxr = a * c.t2 + b * st.theta
        self.std_fyf = a * math.sqrt(scale * c.p00) + b * self.straight_std_fyf
        self.std_fyr = a * math.sqrt(scale * c.p11) + b * self.straight_std_fyr
        self.std_fxr = a * math.sqrt(scale * c.p22) + b * st.std()

    @property
    def valid(self) -> bool:
        """Every estimator with weight in the output has run warmup_s of consecutive steps,
        and straight driving's FyF = FyR = 0 is not published as valid while the steering
        wheel is beyond its threshold (during combined_hold_s the car is already turning).
        Lateral acceleration alone does not invalidate it: a real accelerometer's noise
        crosses ay_threshold for single steps on a straight road, and the zero forces stay
        within the straight mode's published std there."""
        warm = self.warmup_steps
        a = self.weight
        if a == 0.0 and self.steering_excited:  # steering, not switched yet
            return False
        if a < 1.0 and self.straight_run < warm:
            return False
        return not (a > 0.0 and self.combined_run < warm)
