"""The ``kalman`` method: state-space filters for FyF, FyR, FxR and Fx1, Fx2 that never
differentiate a noisy measurement (the paper's RLS takes backward differences of the yaw
rate and the wheel speeds, which at 100 Hz turn 0.1 deg/s of yaw-rate noise into 700 Nm of
yaw-moment noise a sample).

The two-track balances of eq. 5-7 (``../shared/paper/EQUATIONS.md``) split into what the
accelerometer and what the yaw-rate sensor measure. With d the road-wheel angle,
``S = FyF cos d + FyR`` (the axle lateral forces' share of m ay) and
``M = a FyF - lr FyR``, ``a = lf cos d + k (s_f/2) sin d`` (eq. 8's k, the lateral forces'
yaw moment):

    eq. 6:  m ay    = S + (Fx1 + Fx2) sin d
    eq. 7:  Iz dr/dt = M + M_x,   M_x = (Fx1 + Fx2) lf sin d + (Fx2 - Fx1)(s_f/2) cos d + M_rr

and, solved for the axle forces (the paper's Y2, Y3 rows with the accelerations filtered):

    FyF = (lr S + M) / (lr cos d + a),     FyR = S - cos d FyF.

Each measured signal has its own time-invariant Kalman filter (steady-state gains from
:mod:`tireforce.estimator.statespace`, computed once at start-up), in the signal's own units
so that the gains do not depend on m or Iz:

* **ay** (roll-corrected, the road frame's): an integrated random walk [ay, d ay/dt],
  measured directly. Its gains blend between a fast and a slow set by the *excitation*, a
  low-passed |steering-wheel rate| scaled to [0, 1] that falls back slowly after the
  steering stops: transients are followed without lag, a straight or gently steered road is
  smoothed.
* **yaw rate**: a triple integrator [r, dr/dt, d2r/dt2] measured by the yaw-rate sensor, so
  dr/dt is a state, never a difference. While the car is steered gently, a second
  measurement comes from a linear tyre model: with FyF = Cf af, FyR = Cr ar and the
  kinematic slip-angle difference ``af - ar = d - L r / vx`` (no side-slip angle needed),
  ``M = c1 S + c2 (d - L r / vx) + c0`` (c1 = L Cf / (Cf + Cr) - lr, c2 = L Cf Cr / (Cf + Cr),
  c0 what the sensors' offsets add), whose coefficients a 3-parameter RLS (eq. of
  :mod:`tireforce.estimator.rls`) fits online to the moment of a second, fast yaw filter
  that sees the yaw rate only. The model's moment has none of the differentiated yaw rate's
  noise; the fit follows the tyres (load, friction, wear) with its 10 s memory; near the
  limit, where the linear tyre is wrong, the steering is fast and the excitation gives the
  yaw-rate-only gains.
* **wheel speeds** (Fx1, Fx2, eq. 4): a triple integrator per front wheel, so d omega/dt is
  a state; ``Fx_i = (T_i - T_brake,i - Iw d omega_i/dt - Fz_i e) / Re_i``. The drive torque
  leads the chassis signals by the configured torque delay, so the buffer that delays it
  also holds samples *after* the time it acts: the torque is taken at that time from the
  samples' own time stamps (interpolated) and averaged over a window centred on it
  (zero phase: its noise averaged, no lag).
* **FxR** from the longitudinal balance (eq. 5, the paper's Y1 row), exponentially
  smoothed.

Drive layouts (docs/explanation/drive_layouts.md): front-wheel drive as above. Rear-wheel drive:
Fx3,
Fx4 from eq. 4 (the core's), FxR = Fx3 + Fx4 known, and the roles swap: the front axle's
FxF from eq. 5, ``FxF = (m ax + F_drag - FxR + FyF sin d) / cos d`` (FyF of the previous
step), smoothed like FxR, shared evenly by the front wheels; ``M_x = FxF lf sin d +
(Fx4 - Fx3) s_r/2 + the front rolling resistance's``. All-wheel drive: all four Fx known,
the front-wheel-drive form with FxR known; eq. 5 then only measures its own residual.

Each estimate is extrapolated from its measurement's time to the step's (its rate state
times the data's age) when the inputs carry their sample times. Standard deviations come
from the filters' steady-state covariances (calibrated like the RLS's: ``kalman.confidence``).
Pure computation, standard library only, nothing allocated per step.
"""

from __future__ import annotations

import math

from tireforce.estimator.filters import AccelFilter, Chain3Filter, YawFilter, sample_age_s
from tireforce.estimator.outputs import MODE_COMBINED
from tireforce.estimator.rls import Rls3
from tireforce.params import KalmanTuning, TuningParams, VehicleParams

_NAN = math.nan

class KalmanPlanar:
    """FyF, FyR, FxR (and their stds) with the interface of
    :class:`tireforce.estimator.planar.PlanarForces`: one mode (combined) that is always on."""

    __slots__ = (
        "accel",
        "alpha_fxr",
        "ay_t_prev",
        "drag_coef_kgpm",
        "exc",
        "exc_decay",
        "exc_full",
        "exc_lp",
        "front_unknown",
        "fxr",
        "fxr_rest",
        "fxr_started",
        "fyf",
        "fyr",
        "half_track_f_m",
        "lf_m",
        "lr_m",
        "mass_kg",
        "min_speed_mps",
        "min_updates",
        "mode",
        "model",
        "model_updates",
        "nonfinite_inputs",
        "predict",
        "rate_lp",
        "resets",
        "run",
        "sigma_ax_n",
        "std_fxr",
        "std_fxr_gain",
        "std_fyf",
        "std_fyr",
        "steer_lp",
        "steer_prev",
        "t_prev_s",
        "warmup_steps",
        "weight",
        "yaw",
        "yaw_fast",
        "yaw_inertia_kgm2",
        "yaw_t_prev",
    )

    def __init__(self, v: VehicleParams, t: TuningParams) -> None:
        k: KalmanTuning = t.kalman
        dt = t.sample_time_s
        self.accel = AccelFilter(dt, k.lateral_accel_noise_mps2, k.lateral_accel_psd_fast,
                                 k.lateral_accel_psd_slow)
        model_noise = k.yaw_model_noise_nm / v.yaw_inertia_kgm2  # [Nm] -> [rad/s^2]
        self.yaw = YawFilter(dt, k.yaw_rate_noise_radps, k.yaw_psd_fast, k.yaw_psd_slow,
                             k.yaw_psd_model, model_noise)
        self.yaw_fast = Chain3Filter(dt, k.yaw_rate_noise_radps, k.yaw_psd_fast)  # r alone
        # The model M = c1 S + c2 (d - L r / vx) + c0 in kN, mrad and Nm: all O(100).
        self.model = Rls3(k.yaw_model_forgetting_factor, (0.0, 0.0, 0.0),
                          (1000.0, 1000.0, 1000.0), 1e-6, 1e8, rows_per_step=1)
        self.model_updates = 0.0
        self.min_updates = float(k.yaw_model_min_updates)
        self.min_speed_mps = k.yaw_model_min_speed_mps
        self.exc_full = k.steer_rate_full_radps
        self.steer_lp = dt / (k.steer_angle_lowpass_s + dt)  # first-order low-passes
        self.exc_lp = dt / (k.steer_rate_lowpass_s + dt)
        self.exc_decay = math.exp(-dt / k.excitation_hold_s)
        self.alpha_fxr = dt / (k.fx_rear_time_constant_s + dt)
        # FxR's smoothing passes sqrt(alpha / (2 - alpha)) of the row's white noise
        self.std_fxr_gain = math.sqrt(self.alpha_fxr / (2.0 - self.alpha_fxr))
        self.sigma_ax_n = v.mass_kg * k.lateral_accel_noise_mps2  # Y1's noise ~ m sigma_a
        self.predict = k.predict_to_step
        self.mass_kg = v.mass_kg
        self.yaw_inertia_kgm2 = v.yaw_inertia_kgm2
        self.lf_m = v.cog_to_front_axle_m
        self.lr_m = v.cog_to_rear_axle_m
        self.half_track_f_m = 0.5 * v.track_front_m
        self.drag_coef_kgpm = 0.5 * v.air_density_kgpm3 * v.drag_area_m2  # eq. 16: 0.5 rho CdA
        self.front_unknown = not v.drive.front_driven  # rear-wheel drive: FxF from eq. 5
        self.warmup_steps = round(t.warmup_s * t.sample_rate_hz)
        self.mode = MODE_COMBINED
        self.weight = 1.0  # one estimator, always in the output
        self.run = 0  # consecutive updated steps, up to warmup_steps
        self.exc = 1.0
        self.rate_lp = 0.0
        self.steer_prev = _NAN
        self.t_prev_s = _NAN
        self.yaw_t_prev = _NAN
        self.ay_t_prev = _NAN
        self.fyf = self.fyr = self.fxr = 0.0
        self.fxr_rest = 0.0
        self.fxr_started = False
        self.std_fyf = self.std_fyr = self.std_fxr = 0.0
        self.resets = 0
        self.nonfinite_inputs = 0

    def set_mass(self, mass_kg: float, lf_m: float, iz_kgm2: float) -> None:
        """m, lf (lr = L - lf) and Iz: the configured ones or the online estimates."""
        wheelbase_m = self.lf_m + self.lr_m
        self.mass_kg = mass_kg
        self.lf_m = lf_m
        self.lr_m = wheelbase_m - lf_m
        self.yaw_inertia_kgm2 = iz_kgm2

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
        """This step could not update: the filters start again from the next measurement
        (their state is stale), the warm-up with them; the estimates hold."""
        self.run = 0
        self.accel.restart()
        self.yaw.restart()
        self.yaw_fast.restart()
        self.fxr_started = False
        self.steer_prev = _NAN

    def update(self, t_s: float, ax_mps2: float, ay_mps2: float, yaw_accel_radps2: float,
               steer_rad: float, delta_rad: float, speed_mps: float, fx1_n: float,
               fx2_n: float, fz1_n: float, fz2_n: float, rear_rr_moment_nm: float,
               fxr_known_n: float = 0.0, yaw_rate_radps: float = _NAN,
               yaw_t_s: float = _NAN, ay_t_s: float = _NAN, fxr_n: float = 0.0) -> None:
        """One step: excitation, the filters, the axle forces (module docstring).

        The arguments as :meth:`tireforce.estimator.planar.PlanarForces.update`'s: on a
        rear-wheel-drive car ``fxr_n`` is FxR = Fx3 + Fx4, ``fxr_known_n`` the front brake
        force, and Fx1, Fx2 come from eq. 5 here.

        ``yaw_accel_radps2`` (the core's backward difference, for its plausibility check) is
        not used; ``yaw_t_s`` and ``ay_t_s`` are the samples' times (NaN: unknown, every step
        a new sample at the step's time)."""
        # Excitation: the rate of the low-passed steering-wheel angle, |rate| low-passed,
        # scaled, held with a slow decay.
        prev = self.steer_prev  # NaN after a restart
        known = prev - prev == 0.0  # not NaN
        steer_f = prev + self.steer_lp * (steer_rad - prev) if known else steer_rad
        self.steer_prev = steer_f
        rate = abs(steer_f - prev) / self.accel.dt_s if known else self.rate_lp
        self.rate_lp += self.exc_lp * (rate - self.rate_lp)  # x += a (u - x)
        now = self.rate_lp / self.exc_full
        held = self.exc * self.exc_decay  # w(t) = max(now, w(t - dt) exp(-dt / hold))
        w = now if now > held else held
        if w > 1.0:
            w = 1.0
        self.exc = w
        # A missed step (the core takes derivatives over up to 2.5 sample times): the
        # filters predict over it first.
        since = t_s - self.t_prev_s
        self.t_prev_s = t_s
        if 1.5 * self.accel.dt_s < since <= 2.5 * self.accel.dt_s:
            self.accel.update(ay_mps2, False, w)
            self.yaw_fast.update(yaw_rate_radps, False)
            self.yaw.update(yaw_rate_radps, False, _NAN, w)
        # New samples: a time that moved on (NaN compares unequal: always new).
        new_ay = ay_t_s != self.ay_t_prev
        self.ay_t_prev = ay_t_s
        new_yaw = yaw_t_s != self.yaw_t_prev
        self.yaw_t_prev = yaw_t_s
        age_ay = sample_age_s(t_s, ay_t_s) if self.predict else 0.0
        age_yaw = sample_age_s(t_s, yaw_t_s) if self.predict else 0.0
        sd = math.sin(delta_rad)
        cd = math.cos(delta_rad)
        m = self.mass_kg
        iz = self.yaw_inertia_kgm2
        lf = self.lf_m
        lr = self.lr_m
        hs = self.half_track_f_m
        drag = self.drag_coef_kgpm * speed_mps * abs(speed_mps)  # eq. 16: 0.5 rho CdA vx|vx|
        if self.front_unknown:  # FxF = (m ax + F_drag - FxR + FyF sin d) / cos d (eq. 5)
            y1 = (m * ax_mps2 + drag - fxr_n + self.fyf * sd) / cd - fxr_known_n
            if self.fxr_started:
                self.fxr_rest += self.alpha_fxr * (y1 - self.fxr_rest)  # smoothed, less FxF_b
            else:
                self.fxr_rest = y1
                self.fxr_started = True
            fx1_n = fx2_n = 0.5 * (self.fxr_rest + fxr_known_n)  # Fx1 = Fx2 = FxF / 2
        fx_sum = fx1_n + fx2_n
        # Lateral: S = m ay - (Fx1 + Fx2) sin d (eq. 6), ay from its filter at the step time.
        acc = self.accel
        acc.update(ay_mps2, new_ay, w)
        s_lat = m * (acc.a + age_ay * acc.a_rate) - fx_sum * sd  # S = m ay - Fx sin d
        # Yaw: the known moments of eq. 7 (the front drive forces', the rear rolling
        # resistance's M_rr), so that M = Iz dr/dt - M_x.
        m_x = fx_sum * lf * sd + (fx2_n - fx1_n) * hs * cd + rear_rr_moment_nm
        fast = self.yaw_fast
        fast.update(yaw_rate_radps, new_yaw)
        m_dyn = iz * fast.d1 - m_x  # the yaw-rate-only M: the model's target
        # The tyre model: M = c1 S + c2 (d - L r / vx) + c0, fitted online (module doc).
        model_acc = _NAN
        rls = self.model
        if speed_mps > self.min_speed_mps:
            slip_mrad = 1000.0 * (delta_rad - (lf + lr) * yaw_rate_radps / speed_mps)  # d - L r/v
            s_kn = 0.001 * s_lat
            if self.model_updates >= self.min_updates:
                m_model = rls.t0 * s_kn + rls.t1 * slip_mrad + rls.t2  # M = c1 S + c2 da + c0
                model_acc = (m_model + m_x) / iz  # the model's dr/dt
            if new_yaw and fast.started and rls.update_row(m_dyn, s_kn, slip_mrad, 1.0,
                                                           1.0, True):
                self.model_updates += 1.0
        yaw = self.yaw
        yaw.update(yaw_rate_radps, new_yaw, model_acc, w)
        m_lat = iz * (yaw.r_acc + age_yaw * yaw.r_jerk) - m_x  # M = Iz dr/dt - M_x (eq. 7)
        # The axle forces (module docstring): k of eq. 8 for Fy1 - Fy2.
        fz_front = fz1_n + fz2_n
        k = (fz1_n - fz2_n) / fz_front if fz_front > 0.0 else 0.0
        a = lf * cd + k * hs * sd  # a = lf cos d + k s_f/2 sin d (eq. 15's H3)
        den = lr * cd + a
        fyf = (lr * s_lat + m_lat) / den  # FyF = (lr S + M) / (lr cos d + a)
        fyr = s_lat - cd * fyf  # FyR = S - cos d FyF
        # FxR: eq. 5 (Y1 of eq. 13), less the known rear brake force, smoothed.
        y1 = m * ax_mps2 + drag - fx_sum * cd + fyf * sd - fxr_known_n  # FxR - FxR_b
        if self.front_unknown:
            pass  # FxF was smoothed above
        elif self.fxr_started:
            self.fxr_rest += self.alpha_fxr * (y1 - self.fxr_rest)
        else:
            self.fxr_rest = y1
            self.fxr_started = True
        if not math.isfinite(fyf + fyr + self.fxr_rest):  # never publish a non-finite state
            self.nonfinite_inputs += 1
            self.skip()
            return
        self.fyf = fyf
        self.fyr = fyr
        self.fxr = self.fxr_rest + fxr_known_n  # FxR = FxR_b + the estimated rest
        # Stds: S and M independent, from the filters' steady-state covariances.
        sig_s = m * acc.std
        sig_m = iz * yaw.std
        self.std_fyf = math.sqrt(lr * lr * sig_s * sig_s + sig_m * sig_m) / den
        b_s = 1.0 - cd * lr / den  # FyR = b_s S - (cos d / den) M
        b_m = cd / den
        self.std_fyr = math.sqrt(b_s * b_s * sig_s * sig_s + b_m * b_m * sig_m * sig_m)
        self.std_fxr = self.sigma_ax_n * self.std_fxr_gain
        if self.run < self.warmup_steps:
            self.run += 1

    @property
    def valid(self) -> bool:
        """Warmed up: warmup_s of consecutive updates since the last restart."""
        return self.run >= self.warmup_steps
