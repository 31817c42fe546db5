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

Modes (paper section 2.1):

* straight driving: only Y1, with FyF = FyR = 0, i.e. a scalar RLS for FxR. It runs in every
  mode (fed ``Y1 + sin d FyF`` with the current FyF estimate) so it is ready at a switch.
* combined: the three rows, a 3-parameter RLS. It is frozen in straight driving and
  restarted at the switch to combined from theta = [0, 0, FxR] (the car was going straight:
  the lateral forces are near zero) with P = P0.
* "excited" = |steering-wheel angle| > steer_threshold or |roll-corrected ay| > ay_threshold
  (the second keeps combined mode on a banked road, where the car turns without steering).
  Excited for combined_hold_s -> combined; not excited for straight_hold_s -> straight.
* at a switch both run for overlap_s and the output blends linearly from the old estimate to
  the new one (no discontinuity); no new switch is decided during the blend.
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
        "blend_start_s",
        "combined",
        "combined_hold_s",
        "combined_steps",
        "combined_valid",
        "drag_coef_kgpm",
        "excited_since_s",
        "fxr",
        "fyf",
        "fyr",
        "half_track_f_m",
        "lf_m",
        "lr_m",
        "mass_kg",
        "mode",
        "overlap_s",
        "quiet_since_s",
        "std_fxr",
        "std_fyf",
        "std_fyr",
        "steer_threshold_rad",
        "straight",
        "straight_hold_s",
        "straight_std_fyf",
        "straight_std_fyr",
        "straight_valid",
        "w1",
        "w2",
        "w3",
        "w_straight",
        "warmup_steps",
        "yaw_inertia_kgm2",
    )

    def __init__(self, v: VehicleParams, t: TuningParams) -> None:
        c = t.combined_rls
        s = t.straight_rls
        self.combined = Rls3(c.forgetting_factor, (0.0, 0.0, 0.0),
                             (c.initial_std[0], c.initial_std[1], c.initial_std[2]),
                             c.covariance_trace_min, c.covariance_trace_max)
        self.straight = ScalarRls(s.forgetting_factor, s.row_weights[0], 0.0, s.initial_std[0],
                                  s.covariance_trace_min, s.covariance_trace_max)
        self.w1, self.w2, self.w3 = c.row_weights
        self.w_straight = s.row_weights[0]
        self.mass_kg = v.mass_kg
        self.yaw_inertia_kgm2 = v.yaw_inertia_kgm2
        self.lf_m = v.cog_to_front_axle_m
        self.lr_m = v.cog_to_rear_axle_m
        self.half_track_f_m = 0.5 * v.track_front_m
        self.drag_coef_kgpm = 0.5 * v.air_density_kgpm3 * v.drag_area_m2  # eq. 16: 0.5 rho CdA
        m = t.modes
        self.steer_threshold_rad = m.steer_threshold_rad
        self.ay_threshold_mps2 = m.ay_threshold_mps2
        self.straight_hold_s = m.straight_hold_s
        self.combined_hold_s = m.combined_hold_s
        self.overlap_s = m.overlap_s
        self.warmup_steps = round(t.warmup_s * t.sample_rate_hz)
        # In straight driving |m ay| < m ay_threshold, shared by the axles as lr/L : lf/L:
        # half of that bound is the standard deviation reported for the assumed FyF = FyR = 0.
        bound = v.mass_kg * m.ay_threshold_mps2 / v.wheelbase_m
        self.straight_std_fyf = 0.5 * bound * v.cog_to_rear_axle_m
        self.straight_std_fyr = 0.5 * bound * v.cog_to_front_axle_m
        self.mode = MODE_STRAIGHT
        self.blend_start_s = 0.0
        self.excited_since_s = math.nan
        self.quiet_since_s = math.nan
        self.fyf = self.fyr = self.fxr = 0.0
        self.std_fyf = self.straight_std_fyf
        self.std_fyr = self.straight_std_fyr
        self.std_fxr = self.straight.std()
        self.combined_valid = False
        self.straight_valid = False
        self.combined_steps = 0

    def decide_mode(self, t_s: float, steer_rad: float, ay_mps2: float) -> None:
        """Mode switching from the steering-wheel angle and the roll-corrected ay."""
        excited = abs(steer_rad) > self.steer_threshold_rad or abs(ay_mps2) > self.ay_threshold_mps2
        if excited:
            self.quiet_since_s = math.nan
            if self.excited_since_s != self.excited_since_s:  # NaN: excitation starts now
                self.excited_since_s = t_s
        else:
            self.excited_since_s = math.nan
            if self.quiet_since_s != self.quiet_since_s:
                self.quiet_since_s = t_s
        mode = self.mode
        if mode == MODE_STRAIGHT:
            if excited and t_s - self.excited_since_s >= self.combined_hold_s:
                self.combined.restart(0.0, 0.0, self.straight.theta)
                self.mode = MODE_TO_COMBINED
                self.blend_start_s = t_s
        elif mode == MODE_COMBINED and not excited and (
                t_s - self.quiet_since_s >= self.straight_hold_s):
            self.mode = MODE_TO_STRAIGHT
            self.blend_start_s = t_s

    def update(self, t_s: float, ax_mps2: float, ay_mps2: float, yaw_accel_radps2: float,
               delta_rad: float, speed_mps: float, fx1_n: float, fx2_n: float, fz1_n: float,
               fz2_n: float, rear_rr_moment_nm: float) -> None:
        """One step of the RLS that the mode runs, then the (blended) output."""
        sd = math.sin(delta_rad)
        cd = math.cos(delta_rad)
        fx_sum = fx1_n + fx2_n
        m = self.mass_kg
        drag = self.drag_coef_kgpm * speed_mps * abs(speed_mps)  # eq. 16: 0.5 rho CdA vx|vx|
        y1 = m * ax_mps2 + drag - fx_sum * cd  # eq. 13
        mode = self.mode
        # Straight estimator, always: Y1 = FxR - sin d FyF, with FyF taken from the output.
        straight = self.straight
        straight.update(y1 + sd * self.fyf, 1.0)
        self.straight_valid = straight.n >= self.warmup_steps  # n restarts at a fault reset
        if mode != MODE_STRAIGHT:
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
            # Warm-up counts every combined step since the start or the last fault reset (a
            # planned restart at a switch keeps it: it starts from a good prior).
            if not ok:
                self.combined_steps = 0
            elif self.combined_steps < self.warmup_steps:
                self.combined_steps += 1
            self.combined_valid = self.combined_steps >= self.warmup_steps
        self._output(t_s)

    def _output(self, t_s: float) -> None:
        mode = self.mode
        st = self.straight
        if mode == MODE_STRAIGHT:
            self.fyf = 0.0
            self.fyr = 0.0
            self.fxr = st.theta
            self.std_fyf = self.straight_std_fyf
            self.std_fyr = self.straight_std_fyr
            self.std_fxr = st.std()
            return
        c = self.combined
        scale = c.cov_scale()  # cov(theta) = scale * P
        if mode == MODE_COMBINED:
            self.fyf = c.t0
            self.fyr = c.t1
            self.fxr = c.t2
            self.std_fyf = math.sqrt(scale * c.p00)
            self.std_fyr = math.sqrt(scale * c.p11)
            self.std_fxr = math.sqrt(scale * c.p22)
            return
        # Overlap: alpha goes 0 -> 1 over overlap_s; weight alpha on the estimator switched to.
        alpha = (t_s - self.blend_start_s) / self.overlap_s if self.overlap_s > 0.0 else 1.0
        if alpha >= 1.0:
            alpha = 1.0
            self.mode = MODE_COMBINED if mode == MODE_TO_COMBINED else MODE_STRAIGHT
        a = alpha if mode == MODE_TO_COMBINED else 1.0 - alpha  # weight of the combined one
        b = 1.0 - a
        self.fyf = a * c.t0  # straight driving: FyF = 0
        self.fyr = a * c.t1  # straight driving: FyR = 0
        self.fxr = a * c.t2 + b * st.theta
        self.std_fyf = a * math.sqrt(scale * c.p00) + b * self.straight_std_fyf
        self.std_fyr = a * math.sqrt(scale * c.p11) + b * self.straight_std_fyr
        self.std_fxr = a * math.sqrt(scale * c.p22) + b * st.std()

    @property
    def valid(self) -> bool:
        """The estimators contributing to the output are warmed up."""
        mode = self.mode
        if mode == MODE_STRAIGHT:
            return self.straight_valid
        if mode == MODE_COMBINED:
            return self.combined_valid
        return self.straight_valid and self.combined_valid

