"""Effective rolling radius Re per axle from the GNSS speed and the wheel speeds (issue 8).

Measurement model, per axle, at each new GNSS sample k taken in free rolling::

    v_k = Re * w_k*,      v_gnss,k = v_k + e_k,      w_k = w_k* + u_k

with w the mean of the axle's two wheel speeds [rad/s], e ~ (0, sigma_v^2) the GNSS speed
noise and u ~ (0, sigma_w^2) the wheel-speed noise (the ABS's noise and quantisation, halved
in variance by the mean of two wheels). Both variables are noisy, so ordinary least squares
is biased (errors in variables: regressing v on w shrinks Re by sigma_w^2 / mean(w*^2),
regressing w on v inflates it by sigma_v^2 / mean(v^2); Carlson and Gerdes 2005). Deming
regression through the origin with the known variance ratio delta = sigma_v^2 / sigma_w^2
is the maximum-likelihood estimate (total least squares after scaling w by sqrt(delta)); on
exponentially forgotten sums (weight lambda^(n-k) for sample k of n)::

    S_ww = sum lambda^(n-k) w_k^2,  S_vv = sum lambda^(n-k) v_k^2,  S_wv = sum lambda^(n-k) w_k v_k
    b = S_vv - delta S_ww,  Re = (b + sqrt(b^2 + 4 delta S_wv^2)) / (2 S_wv)

(delta -> inf: S_wv / S_ww, OLS of v on w; delta -> 0: S_vv / S_wv, OLS of w on v).

Standard deviation (first order in the noise, valid for sigma_w^2 << w^2, which the speed gate
ensures: at 5 m/s, sigma_w^2 / w^2 ~ 1e-6): the residual r = v - Re w has variance sigma_r^2 =
sigma_v^2 + Re^2 sigma_w^2, and the weighted estimate's variance is the sandwich
``var(Re) = sigma_r^2 * sum lambda^(2(n-k)) w_k^2 / S_ww^2`` (exact for weighted least
squares with known regressors; it tends to sigma_r^2 / S_ww when lambda = 1). sigma_r^2 is the
larger of the noise model's value and the weighted residual mean square
``(S_vv - 2 Re S_wv + Re^2 S_ww) / (S_1 - sum lambda^(2(n-k)) w_k^2 / S_ww)``: the sensors'
noise is a floor, and model errors the sums can see (slip, timing, a GNSS glitch that passed
the gates) only widen it.

Gates (per axle, all of them for ``hold_s`` before a sample is taken): GNSS valid, a new GNSS
sample (its value changed since the previous step: a repeated value is skipped, which loses
about 2 % of the samples and biases nothing), wheel speeds, yaw rate, accelerations and
steering healthy with regular timing, |steering-wheel angle|, |yaw rate|, |ay| and |ax| small
(straight: the GNSS speed is the CoG's, the wheels' the axle's; |ax|: the GNSS speed's latency
against the wheel speeds turns acceleration into speed error, ax tau), GNSS speed above a
minimum, no friction braking, and for the driven front axle |T| small on both wheels (slip
under drive torque biases Re by Fx / K_slip), and the sample's ratio v / (Re_configured w)
within ``max_deviation`` of 1 (wheel spin or lock, a GNSS outlier).

Use: an axle's estimate replaces the configured Re (in eq. 4 and vx = omega Re for drag)
once it has ``min_samples`` samples and its std is at most ``use_std_max_m``. The front wheels
of a front-wheel-drive car are rarely at low torque: until the front's own estimate qualifies
it takes the rear's, scaled by the configured front / rear ratio (``front_from_rear``). Per
wheel, the used radius is the configured one x (axle estimate / configured axle mean), so a
configured left/right difference is kept.

Pure: no clock, no I/O; a step allocates nothing that outlives an expression.
"""

from __future__ import annotations

import math

from tireforce.estimator.outputs import ADAPT_RADIUS_FRONT, ADAPT_RADIUS_REAR
from tireforce.params import RollingRadiusTuning, VehicleParams

_NAN = math.nan


class DemingThroughOrigin:
    """Unbiased v = Re w with noise in v and w: Deming regression through the origin on
    exponentially forgotten sums; :attr:`radius_m`, :attr:`std_m` after each :meth:`add`."""

    __slots__ = (
        "delta",
        "lam",
        "lam2",
        "n",
        "radius_m",
        "s1",
        "s2ww",
        "std_m",
        "svv",
        "swv",
        "sww",
        "var_v",
        "var_w",
    )

    def __init__(self, forgetting: float, speed_std_mps: float, omega_std_radps: float) -> None:
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"forgetting factor {forgetting} outside (0, 1]")
        if not (speed_std_mps > 0.0 and omega_std_radps > 0.0):
            raise ValueError("noise standard deviations must be > 0")
        self.lam = forgetting
        self.lam2 = forgetting * forgetting
        self.var_v = speed_std_mps * speed_std_mps
        self.var_w = omega_std_radps * omega_std_radps
        self.delta = self.var_v / self.var_w  # delta = sigma_v^2 / sigma_w^2 [m^2]
        self.n = 0.0  # samples (a float: a growing int allocates every sample)
        self.s1 = self.sww = self.svv = self.swv = self.s2ww = 0.0
        self.radius_m = _NAN
        self.std_m = math.inf

    def add(self, omega_radps: float, speed_mps: float) -> None:
        """One sample (w, v); updates the estimate and its std."""
        lam = self.lam
        lam2 = self.lam2
        w = omega_radps
        v = speed_mps
        self.s1 = lam * self.s1 + 1.0  # S_1 = sum lambda^(n-k)
        self.sww = lam * self.sww + w * w  # S_ww = sum lambda^(n-k) w^2
        self.svv = lam * self.svv + v * v  # S_vv = sum lambda^(n-k) v^2
        self.swv = lam * self.swv + w * v  # S_wv = sum lambda^(n-k) w v
        self.s2ww = lam2 * self.s2ww + w * w  # S2_ww = sum lambda^(2(n-k)) w^2
        self.n += 1.0
        self._solve()

    def _solve(self) -> None:
        swv = self.swv
        sww = self.sww
        if not (swv > 0.0 and sww > 0.0):
            self.radius_m = _NAN
            self.std_m = math.inf
            return
        delta = self.delta
        b = self.svv - delta * sww  # b = S_vv - delta S_ww
        root = math.sqrt(b * b + 4.0 * delta * swv * swv)  # sqrt(b^2 + 4 delta S_wv^2)
        # Re = (b + root) / (2 S_wv); for b < 0 the same as 2 delta S_wv / (root - b),
        # without the cancellation of b + root
        re = (b + root) / (2.0 * swv) if b >= 0.0 else 2.0 * delta * swv / (root - b)
        q = self.svv - 2.0 * re * swv + re * re * sww  # sum lambda^(n-k) (v - Re w)^2
        dof = self.s1 - self.s2ww / sww  # E[q] = sigma_r^2 dof (trace of the hat matrix: 1)
        var_r = self.var_v + re * re * self.var_w  # sigma_r^2 = sigma_v^2 + Re^2 sigma_w^2
        if dof > 1e-9 and q > var_r * dof:
            var_r = q / dof  # the residuals say the noise is larger than modelled
        self.radius_m = re
        self.std_m = math.sqrt(var_r * self.s2ww) / sww  # sqrt(sigma_r^2 S2_ww) / S_ww


class AxleGate:
    """The time since which one axle's gates have held (NaN: not holding)."""

    __slots__ = ("since_s",)

    def __init__(self) -> None:
        self.since_s = _NAN

    def held(self, t_s: float, open_now: bool, hold_s: float) -> bool:
        """Record this step's gate; True when it has been open for at least ``hold_s``."""
        if not open_now:
            self.since_s = _NAN
            return False
        if self.since_s != self.since_s:  # NaN: opens now
            self.since_s = t_s
        return t_s - self.since_s >= hold_s


class RollingRadii:
    """Re per axle from the GNSS speed; the radii the estimator uses, per wheel, as
    attributes (``radius_fl_m`` ... ``radius_rr_m``: the configured ones until an estimate
    qualifies), the per-axle radius and std it reports, and the ADAPT_RADIUS_* bits."""

    __slots__ = (
        "adapt",
        "cfg_fl_m",
        "cfg_fr_m",
        "cfg_front_m",
        "cfg_rear_m",
        "cfg_rl_m",
        "cfg_rr_m",
        "enabled",
        "front",
        "front_gate",
        "front_ratio",
        "gnss_prev_mps",
        "radius_fl_m",
        "radius_fr_m",
        "radius_front_m",
        "radius_rear_m",
        "radius_rl_m",
        "radius_rr_m",
        "rear",
        "rear_gate",
        "std_front_m",
        "std_rear_m",
        "tuning",
    )

    def __init__(self, vehicle: VehicleParams, tuning: RollingRadiusTuning) -> None:
        self.tuning = tuning
        self.enabled = tuning.enabled
        re = vehicle.rolling_radius_m
        self.cfg_fl_m = re.fl
        self.cfg_fr_m = re.fr
        self.cfg_rl_m = re.rl
        self.cfg_rr_m = re.rr
        self.cfg_front_m = 0.5 * (re.fl + re.fr)
        self.cfg_rear_m = 0.5 * (re.rl + re.rr)
        self.front_ratio = self.cfg_front_m / self.cfg_rear_m  # configured Re_front / Re_rear
        # The mean of two wheels halves the variance of one wheel's noise.
        omega_std = tuning.wheel_speed_std_radps / math.sqrt(2.0)
        self.front = DemingThroughOrigin(tuning.forgetting_factor, tuning.gnss_speed_std_mps,
                                         omega_std)
        self.rear = DemingThroughOrigin(tuning.forgetting_factor, tuning.gnss_speed_std_mps,
                                        omega_std)
        self.front_gate = AxleGate()
        self.rear_gate = AxleGate()
        self.gnss_prev_mps = _NAN
        self.radius_fl_m = re.fl
        self.radius_fr_m = re.fr
        self.radius_rl_m = re.rl
        self.radius_rr_m = re.rr
        self.radius_front_m = self.cfg_front_m
        self.radius_rear_m = self.cfg_rear_m
        self.std_front_m = 0.0
        self.std_rear_m = 0.0
        self.adapt = 0

    def update(self, t_s: float, gnss_speed_mps: float, gnss_valid: bool, inputs_ok: bool,
               w_fl_radps: float, w_fr_radps: float, w_rl_radps: float, w_rr_radps: float,
               steer_rad: float, yaw_rate_radps: float, ax_mps2: float, ay_mps2: float,
               torque_l_nm: float, torque_r_nm: float, not_braking: bool) -> None:
        """One step: take a sample where the gates hold, then choose the radii to use.

        ``inputs_ok``: wheel speeds, yaw rate, ax, ay and steering healthy, timing regular;
        ``torque_*``: the front wheels' drive torque this step's eq. 4 uses (NaN: invalid).
        """
        if not self.enabled:
            return
        tn = self.tuning
        new_sample = gnss_valid and gnss_speed_mps != self.gnss_prev_mps
        self.gnss_prev_mps = gnss_speed_mps if gnss_valid else _NAN
        straight = (inputs_ok and not_braking and gnss_valid
                    and gnss_speed_mps >= tn.min_speed_mps
                    and abs(steer_rad) <= tn.max_steering_wheel_angle_rad
                    and abs(yaw_rate_radps) <= tn.max_yaw_rate_radps
                    and abs(ay_mps2) <= tn.max_ay_mps2 and abs(ax_mps2) <= tn.max_ax_mps2)
        lim_t = tn.max_front_torque_nm
        front_open = straight and abs(torque_l_nm) <= lim_t and abs(torque_r_nm) <= lim_t
        hold = tn.hold_s
        rear_held = self.rear_gate.held(t_s, straight, hold)
        front_held = self.front_gate.held(t_s, front_open, hold)
        if new_sample:
            max_dev = tn.max_deviation
            if rear_held:
                w_rear = 0.5 * (w_rl_radps + w_rr_radps)  # axle mean
                if abs(gnss_speed_mps - self.cfg_rear_m * w_rear) <= (
                        max_dev * gnss_speed_mps):  # |v / (Re_cfg w) - 1| <= max_deviation
                    self.rear.add(w_rear, gnss_speed_mps)
            if front_held:
                w_front = 0.5 * (w_fl_radps + w_fr_radps)
                if abs(gnss_speed_mps - self.cfg_front_m * w_front) <= (
                        max_dev * gnss_speed_mps):
                    self.front.add(w_front, gnss_speed_mps)
            self._choose()  # the estimates change only with a sample

    def _qualifies(self, axle: DemingThroughOrigin) -> bool:
        return axle.n >= self.tuning.min_samples and axle.std_m <= self.tuning.use_std_max_m

    def _choose(self) -> None:
        adapt = 0
        rear = self.rear
        if self._qualifies(rear):
            re_rear = rear.radius_m
            std_rear = rear.std_m
            adapt |= ADAPT_RADIUS_REAR
        else:
            re_rear = self.cfg_rear_m
            std_rear = 0.0
        front = self.front
        if self._qualifies(front):
            re_front = front.radius_m
            std_front = front.std_m
            adapt |= ADAPT_RADIUS_FRONT
        elif adapt and self.tuning.front_from_rear:
            re_front = re_rear * self.front_ratio  # Re_f = Re_r,est x (Re_f / Re_r)_configured
            std_front = std_rear * self.front_ratio
            adapt |= ADAPT_RADIUS_FRONT
        else:
            re_front = self.cfg_front_m
            std_front = 0.0
        self.adapt = adapt
        self.radius_front_m = re_front
        self.radius_rear_m = re_rear
        self.std_front_m = std_front
        self.std_rear_m = std_rear
        k_front = re_front / self.cfg_front_m  # per wheel: configured x axle estimate / mean
        k_rear = re_rear / self.cfg_rear_m
        self.radius_fl_m = self.cfg_fl_m * k_front
        self.radius_fr_m = self.cfg_fr_m * k_front
        self.radius_rl_m = self.cfg_rl_m * k_rear
        self.radius_rr_m = self.cfg_rr_m * k_rear
