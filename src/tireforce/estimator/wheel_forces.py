"""Longitudinal tire forces of a driven axle from the wheel dynamics (eq. 4).

    Iw d(omega_i)/dt = T_i - T_brake_i - Fx_i Re_i - Fz_i e        (i = 1, 2; or 3, 4)

The paper's front axle (wheels 1, 2, the front wheels' Iw); a driven rear axle (wheels 3,
4) the same with the rear wheels' Iw, radii and brake gain: one object per driven axle.

is the regression ``y = phi theta`` with ``y = T_i - T_brake_i - Iw d(omega_i)/dt - Fz_i e``,
``phi = Re_i`` and ``theta = Fx_i``, estimated by one scalar RLS per wheel. ``T_brake_i``
is the friction brake's torque (brake pressure x the vehicle's front gain; 0 when the brakes
are off, the paper's case): like the rolling-resistance moment it opposes the rotation, so
its sign is that of the wheel speed, and it is zero at standstill. ``d(omega)/dt`` is
the first-order backward difference of the wheel speed. The drive torque is the measured
torque of that wheel, or the engine torque x the total ratio of the engaged gear x the
configured left/right split (and, on an all-wheel-drive car, the axle's share of it), or
one axle torque (a motor per axle) x the split; it passes a fixed-size ring buffer that
delays it by the configured torque delay (a whole number of steps) so that it lines up with
the other signals.
"""

from __future__ import annotations

import math

from tireforce.estimator.rls import ScalarRls
from tireforce.params import RlsTuning, VehicleParams

_NAN = math.nan


class TorqueDelay:
    """Ring buffer delaying the two front wheel torques by ``steps`` pushes.

    Invalid samples are stored as NaN, so validity is delayed together with the value.
    """

    __slots__ = ("index", "left", "right", "steps")

    def __init__(self, steps: int) -> None:
        if steps < 0:
            raise ValueError("delay steps must be >= 0")
        self.steps = steps
        self.left = [_NAN] * (steps + 1)
        self.right = [_NAN] * (steps + 1)
        self.index = 0

    def push(self, left_nm: float, right_nm: float) -> None:
        """Store the newest sample; :attr:`out_left` / :attr:`out_right` then give the one
        ``steps`` pushes old (NaN until that many pushes have been made)."""
        i = self.index + 1
        if i > self.steps:
            i = 0
        self.index = i
        self.left[i] = left_nm
        self.right[i] = right_nm

    @property
    def oldest(self) -> int:
        """The ring position of the sample pushed ``steps`` pushes ago: the one after the
        newest (never a negative int: those below -5 are allocated every time)."""
        j = self.index + 1
        return j if j <= self.steps else 0

    @property
    def out_left(self) -> float:
        return self.left[self.oldest]

    @property
    def out_right(self) -> float:
        return self.right[self.oldest]


class FrontWheelForces:
    """Two scalar RLS (eq. 4) with the torque delay, for one axle (``axle``: ``front``, the
    paper's wheels 1, 2, or ``rear``, wheels 3, 4): ``fx_fl_n`` / ``fx_fr_n`` and
    ``radius_fl_m`` / ``radius_fr_m`` are of the axle's left and right wheel."""

    __slots__ = (
        "axle_source",
        "delay",
        "engine",
        "gear_ratios",
        "inertia_kgm2",
        "offset_m",
        "radius_fl_m",
        "radius_fr_m",
        "rls_fl",
        "rls_fr",
        "share",
        "split_left",
        "split_right",
        "updated",
    )

    def __init__(self, v: VehicleParams, tuning: RlsTuning, delay_steps: int,
                 axle: str = "front") -> None:
        def make() -> ScalarRls:
            return ScalarRls(tuning.forgetting_factor, tuning.row_weights[0], 0.0,
                             tuning.initial_std[0], tuning.covariance_trace_min,
                             tuning.covariance_trace_max)

        self.rls_fl = make()
        self.rls_fr = make()
        self.delay = TorqueDelay(delay_steps)
        rear = axle == "rear"
        if rear and v.rear_wheel_inertia_kgm2 is None:
            raise ValueError("eq. 4 on the rear wheels needs rear_wheel_inertia_kgm2")
        self.inertia_kgm2 = (v.rear_wheel_inertia_kgm2 if rear and v.rear_wheel_inertia_kgm2
                             else v.wheel_inertia_kgm2)  # Iw of this axle's wheels
        self.radius_fl_m = v.rolling_radius_m.rl if rear else v.rolling_radius_m.fl
        self.radius_fr_m = v.rolling_radius_m.rr if rear else v.rolling_radius_m.fr
        self.offset_m = v.rolling_resistance_offset_m
        eng = v.drive.engine
        self.engine = eng is not None
        self.axle_source = v.drive.torque_source == "axle"  # one torque for the axle
        self.gear_ratios = eng.gear_ratios if eng is not None else ()
        split = eng.split_left if eng is not None else v.drive.split_left
        self.split_left = split
        self.split_right = 1.0 - split
        # the engine's torque share of this axle (all-wheel drive: the centre split)
        # (front 1, rear 0 on a one-axle drive: each driven axle then gets all of it)
        front = eng.front_share if eng is not None else 1.0
        self.share = 1.0 - front if rear else front
        self.updated = False

    def push_source_torques(self, delay: TorqueDelay, torque_fl_nm: float,
                            torque_fr_nm: float, engine_torque_nm: float, gear: int,
                            valid: bool) -> None:
        """Push this step's wheel torques of the axle from the configured source into
        ``delay`` (NaN when invalid): measured per wheel (``torque_fl_nm``, ``torque_fr_nm``:
        the axle's left and right), one axle torque (``torque_fl_nm``) x split, or engine
        torque x ratio x the axle's share x split."""
        if not valid:
            delay.push(_NAN, _NAN)
        elif self.engine:
            if gear == 0:  # neutral: no drive torque reaches the wheels
                delay.push(0.0, 0.0)
            elif 0 < gear <= len(self.gear_ratios):
                axle_nm = engine_torque_nm * self.gear_ratios[gear - 1]  # T_axle = T_eng i_g
                if self.share != 1.0:
                    axle_nm *= self.share  # T_axle = T_eng i_g q (the centre split)
                delay.push(axle_nm * self.split_left, axle_nm * self.split_right)
            else:  # a gear the vehicle file does not know
                delay.push(_NAN, _NAN)
        elif self.axle_source:  # T_l = s_l T_axle, T_r = (1 - s_l) T_axle
            delay.push(torque_fl_nm * self.split_left, torque_fl_nm * self.split_right)
        else:
            delay.push(torque_fl_nm, torque_fr_nm)

    @property
    def torque_fl_nm(self) -> float:
        """The (delayed) drive torque of the front left wheel this step uses [Nm]."""
        return self.delay.out_left

    @property
    def torque_fr_nm(self) -> float:
        return self.delay.out_right

    @property
    def fx_fl_n(self) -> float:
        return self.rls_fl.theta

    @property
    def fx_fr_n(self) -> float:
        return self.rls_fr.theta

    def std_fl_n(self) -> float:
        return self.rls_fl.std()

    def std_fr_n(self) -> float:
        return self.rls_fr.std()

    @property
    def resets(self) -> int:
        return self.rls_fl.resets + self.rls_fr.resets

    @property
    def nonfinite_inputs(self) -> int:
        return self.rls_fl.nonfinite_inputs + self.rls_fr.nonfinite_inputs

    def wheel_torques(self, torque_fl_nm: float, torque_fr_nm: float, engine_torque_nm: float,
                      gear: int, valid: bool, t_s: float = _NAN,
                      torque_t_s: float = _NAN) -> bool:
        """Push this step's wheel torques (from the configured source) into the delay;
        returns whether the delayed torque this step uses is valid. (The times are the
        ``kalman`` method's; this one delays by whole steps.)"""
        self.push_source_torques(self.delay, torque_fl_nm, torque_fr_nm, engine_torque_nm,
                                 gear, valid)
        delay = self.delay
        j = delay.oldest
        return delay.left[j] + delay.right[j] == delay.left[j] + delay.right[j]  # not NaN

    def update(self, w_fl_radps: float, w_fr_radps: float, dw_fl_radps2: float,
               dw_fr_radps2: float, fz1_n: float, fz2_n: float,
               brake_nm: float = 0.0, t_s: float = _NAN, wheel_t_s: float = _NAN) -> bool:
        """One RLS step per wheel with the delayed torque; False if the torque is invalid.

        ``brake_nm`` (>= 0) is the friction brake's torque of each front wheel. It and the
        rolling-resistance moment Fz e oppose the rotation: their sign is that of the wheel
        speed, and they are zero at standstill. The brake pressure is not delayed: it comes
        with the chassis signals (the wheel speeds), not with the leading drive torque.
        """
        delay = self.delay
        j = delay.oldest  # the sample pushed ``steps`` pushes ago
        t1 = delay.left[j]
        t2 = delay.right[j]
        if not (math.isfinite(t1) and math.isfinite(t2)):
            self.updated = False
            return False
        iw = self.inertia_kgm2
        e = self.offset_m
        rr1 = fz1_n * e if w_fl_radps > 0.0 else (-fz1_n * e if w_fl_radps < 0.0 else 0.0)
        rr2 = fz2_n * e if w_fr_radps > 0.0 else (-fz2_n * e if w_fr_radps < 0.0 else 0.0)
        tb1 = brake_nm if w_fl_radps > 0.0 else (-brake_nm if w_fl_radps < 0.0 else 0.0)
        tb2 = brake_nm if w_fr_radps > 0.0 else (-brake_nm if w_fr_radps < 0.0 else 0.0)
        y1 = t1 - tb1 - iw * dw_fl_radps2 - rr1  # eq. 4: Fx1 Re1 = T1 - Tb1 - Iw dw1/dt - Fz1 e
        y2 = t2 - tb2 - iw * dw_fr_radps2 - rr2  # eq. 4: Fx2 Re2 = T2 - Tb2 - Iw dw2/dt - Fz2 e
        ok1 = self.rls_fl.update(y1, self.radius_fl_m)
        ok2 = self.rls_fr.update(y2, self.radius_fr_m)
        self.updated = ok1 and ok2
        return self.updated
