"""Fx of a driven axle's wheels, ``kalman`` method (eq. 4 without a differentiated wheel
speed; wheels 1, 2, or 3, 4 with the rear wheels' Iw where the rear axle is driven).

    Iw d(omega_i)/dt = T_i - T_brake,i - Fx_i Re_i - Fz_i e        (i = 1, 2; or 3, 4)

``Fx_i = (T_i - T_brake,i - Iw d omega_i/dt - Fz_i e) / Re_i`` with d omega_i/dt the rate
state of a Kalman filter on the wheel speed (:class:`tireforce.estimator.filters.Chain3Filter`),
extrapolated to the step's time by the sample's age, and T_i the drive torque *at the time
it acts*: the torque signal leads the chassis signals by the vehicle's ``torque_delay_s``,
so the ring buffer that delays it holds samples on both sides of that time. The torque is
interpolated there from the samples' time stamps (the newest sample's age places the
others, one step apart) and averaged over ``2 n + 1`` samples centred on it (``kalman.
torque_window_half_width``, fewer where the delay leaves fewer newer samples): a zero-phase
average, the torque noise reduced by sqrt(2 n + 1) without a lag. The brake torque and the
rolling-resistance moment follow the direction of rotation as in
:mod:`tireforce.estimator.wheel_forces`, whose torque sources (measured per wheel, engine x
ratio x split) this shares.
"""

from __future__ import annotations

import math

from tireforce.estimator.filters import Chain3Filter, sample_age_s
from tireforce.estimator.wheel_forces import FrontWheelForces, TorqueDelay
from tireforce.params import TuningParams, VehicleParams

_NAN = math.nan


class KalmanWheelForces(FrontWheelForces):
    """The interface of :class:`FrontWheelForces` (which keeps the torque sources; its RLS
    are not used): ``wheel_torques`` then ``update`` each step, ``fx_fl_n``, ``fx_fr_n``."""

    __slots__ = (
        "delay_s",
        "dt_s",
        "filter_fl",
        "filter_fr",
        "fx_l",
        "fx_r",
        "half_width",
        "last_update_s",
        "predict",
        "ring",
        "std_l",
        "std_r",
        "torque_frac",
        "torque_noise",
        "tq_l",
        "tq_r",
        "tq_samples",
        "tq_t",
        "wheel_t_prev",
    )

    def __init__(self, v: VehicleParams, t: TuningParams, delay_steps: int,
                 axle: str = "front") -> None:
        FrontWheelForces.__init__(self, v, t.wheel_force_rls, delay_steps, axle)
        k = t.kalman
        self.dt_s = t.sample_time_s
        self.delay_s = delay_steps * self.dt_s
        self.half_width = k.torque_window_half_width
        # the ring: the delay, the window's newer half and its older half plus one
        self.ring = TorqueDelay(delay_steps + self.half_width + 2)
        self.tq_t = [_NAN] * (self.ring.steps + 1)  # the samples' times, as the ring
        self.filter_fl = Chain3Filter(self.dt_s, k.wheel_speed_noise_radps, k.wheel_psd)
        self.filter_fr = Chain3Filter(self.dt_s, k.wheel_speed_noise_radps, k.wheel_psd)
        self.torque_noise = k.torque_noise_nm
        self.torque_frac = k.torque_noise_fraction
        self.predict = k.predict_to_step
        self.tq_l = self.tq_r = _NAN
        self.tq_samples = 1.0
        self.fx_l = self.fx_r = 0.0
        self.std_l = self.std_r = 0.0
        self.last_update_s = _NAN
        self.wheel_t_prev = _NAN

    @property
    def torque_fl_nm(self) -> float:
        return self.tq_l

    @property
    def torque_fr_nm(self) -> float:
        return self.tq_r

    @property
    def fx_fl_n(self) -> float:
        return self.fx_l

    @property
    def fx_fr_n(self) -> float:
        return self.fx_r

    def std_fl_n(self) -> float:
        return self.std_l

    def std_fr_n(self) -> float:
        return self.std_r

    def wheel_torques(self, torque_fl_nm: float, torque_fr_nm: float, engine_torque_nm: float,
                      gear: int, valid: bool, t_s: float = _NAN,
                      torque_t_s: float = _NAN) -> bool:
        """Push this step's torques and their sample time; the torques at ``t_s -
        torque_delay_s`` (module docstring) become :attr:`torque_fl_nm`, ``_fr_nm``; returns
        whether every sample they are made of is valid."""
        ring = self.ring
        self.push_source_torques(ring, torque_fl_nm, torque_fr_nm, engine_torque_nm, gear,
                                 valid)
        size = ring.steps + 1
        self.tq_t[ring.index] = torque_t_s
        # Where the time t - delay lies, in steps back from the newest sample.
        age = sample_age_s(t_s, torque_t_s) if self.predict else 0.0
        back = (self.delay_s - age) / self.dt_s
        if back < 0.0:
            back = 0.0
        j = math.floor(back + 0.5)  # (round() would allocate its bound method)
        if not -1e-6 < back - j < 1e-6:  # a whole number of steps but for rounding: exact
            j = math.floor(back)
        frac = back - j if back - j > 1e-6 else 0.0
        h = self.half_width if self.half_width <= j else j  # the newer side must exist
        if j + 1 + h > ring.steps:
            j = ring.steps - 1 - h
            frac = 1.0
        # The window average, interpolated between whole-sample positions j and j + 1.
        sum_l = sum_r = 0.0
        near = 1.0 - frac
        i = j - h
        top = j + 1 + h
        left = ring.left
        right = ring.right
        newest = ring.index
        while i <= top:
            idx = newest - i if i <= newest else newest + size - i  # (no negative int)
            if i == top:  # only the far position's window reaches here
                wgt = frac
            elif i == j - h:
                wgt = near
            else:
                wgt = 1.0
            if wgt != 0.0:
                sum_l += wgt * left[idx]
                sum_r += wgt * right[idx]
            i += 1
        n = 2.0 * h + 1.0
        self.tq_l = sum_l / n  # T(t - delay), averaged over 2 h + 1 samples
        self.tq_r = sum_r / n
        self.tq_samples = n
        return self.tq_l + self.tq_r == self.tq_l + self.tq_r  # not NaN

    def update(self, w_fl_radps: float, w_fr_radps: float, dw_fl_radps2: float,
               dw_fr_radps2: float, fz1_n: float, fz2_n: float,
               brake_nm: float = 0.0, t_s: float = _NAN, wheel_t_s: float = _NAN) -> bool:
        """The wheel-speed filters and eq. 4 with the aligned torque; False if the torque is
        invalid. ``dw_*`` (the core's differences, for its plausibility check) are not used.
        The filters restart after a step without an update (their state is stale)."""
        t1 = self.tq_l
        t2 = self.tq_r
        if not (math.isfinite(t1) and math.isfinite(t2)):
            self.updated = False
            return False
        since = t_s - self.last_update_s  # NaN: the first update
        gap = not since < 2.5 * self.dt_s  # the core's MAX_STEP_GAP
        self.last_update_s = t_s
        f1 = self.filter_fl
        f2 = self.filter_fr
        if gap:
            f1.restart()
            f2.restart()
        elif since > 1.5 * self.dt_s:  # a missed step: its prediction
            f1.update(w_fl_radps, False)
            f2.update(w_fr_radps, False)
        new = wheel_t_s != self.wheel_t_prev  # NaN: always new
        self.wheel_t_prev = wheel_t_s
        f1.update(w_fl_radps, new)
        f2.update(w_fr_radps, new)
        age = sample_age_s(t_s, wheel_t_s) if self.predict else 0.0
        dw1 = f1.d1 + age * f1.d2  # d omega_1/dt at the step's time
        dw2 = f2.d1 + age * f2.d2
        iw = self.inertia_kgm2
        e = self.offset_m
        rr1 = fz1_n * e if w_fl_radps > 0.0 else (-fz1_n * e if w_fl_radps < 0.0 else 0.0)
        rr2 = fz2_n * e if w_fr_radps > 0.0 else (-fz2_n * e if w_fr_radps < 0.0 else 0.0)
        tb1 = brake_nm if w_fl_radps > 0.0 else (-brake_nm if w_fl_radps < 0.0 else 0.0)
        tb2 = brake_nm if w_fr_radps > 0.0 else (-brake_nm if w_fr_radps < 0.0 else 0.0)
        re1 = self.radius_fl_m
        re2 = self.radius_fr_m
        # eq. 4: Fx_i = (T_i - Tb_i - Iw d omega_i/dt - Fz_i e) / Re_i
        self.fx_l = (t1 - tb1 - iw * dw1 - rr1) / re1
        self.fx_r = (t2 - tb2 - iw * dw2 - rr2) / re2
        # std: the window's torque noise and the filtered d omega/dt's, independent
        sig_w = iw * f1.std1
        sig_t = (self.torque_noise + self.torque_frac * abs(t1)) / math.sqrt(self.tq_samples)
        self.std_l = math.sqrt(sig_t * sig_t + sig_w * sig_w) / re1
        sig_t = (self.torque_noise + self.torque_frac * abs(t2)) / math.sqrt(self.tq_samples)
        self.std_r = math.sqrt(sig_t * sig_t + sig_w * sig_w) / re2
        self.updated = not gap
        return not gap
