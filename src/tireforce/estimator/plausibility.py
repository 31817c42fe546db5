"""Physical cross-checks, so that wrong inputs never make valid outputs.

Two calls a step from :class:`~tireforce.estimator.core.Estimator` (pure Python, no new
object a step: only floats and the bits it returns):

* :meth:`Plausibility.check_inputs`, with the inputs' health: a measured wheel torque that
  no tyre can take (``|T| > Re mu_max m g``, the whole car's weight on one wheel) is a bad
  torque; the wheel speeds are checked against each other, the yaw rate, ay and the GNSS
  speed (when it is valid):

  - spread: ``max(v_i) - min(v_i) <= 3 m/s + 0.5 max|v_i|`` (v_i = omega_i Re_i);
  - yaw: above 5 m/s, ``|(v_rr - v_rl) / s_r - r| <= 0.15 rad/s + 0.5 |r| + 0.06 |v| / s_r``
    (the last term: the rear wheels' radii may differ by a few per cent);
  - ay: with ``|r| >= 0.05 rad/s``, ``|ay - v r| <= 2 m/s^2 + 0.8 |v r|`` (v the mean of
    the four; steady cornering has ay = v r, a transient adds dvy/dt);
  - GNSS: above 2 m/s, ``|v - v_gnss| <= 2 m/s + 0.2 v_gnss``.

  A failed check sets the input's health bit and :data:`HEALTH_CROSS_CHECK`, for
  :data:`HOLD_S` after the last failure (a wheel speed that is wrong now was probably wrong
  a moment ago, when nothing could tell).
* :meth:`Plausibility.check_outputs`, on the outputs: a force beyond what the tyres can give
  (``|Fx_i| > K Fz_i + F0``, ``|FyF| > K (Fz1 + Fz2) + F0``, ``|FyR|``, ``|FxR|`` against
  the rear axle, ``|Fy_i|`` against its wheel, K = mu_max (1 + margin)) or a vertical load
  below ``-F0`` clears the group's VALID bit and sets :data:`HEALTH_CROSS_CHECK`.

Straight driving at a steady speed has no yaw rate and no ay: there, wheel speeds that are
wrong together (all four 0 at 80 km/h) can only be told by the GNSS speed; without GNSS
they are not detected there (the forces they feed are then nearly right: eq. 4 uses
d omega / dt, the planar balance the speed only for the drag).

Each threshold's margin on clean data is in docs/explanation/reliability.md; :attr:`worst`
records, when :attr:`record` is set, the largest share of each threshold reached.
"""

from __future__ import annotations

from tireforce.estimator.inputs import EstimatorInputs
from tireforce.estimator.outputs import (
    HEALTH_CROSS_CHECK,
    HEALTH_TORQUE,
    HEALTH_WHEEL_SPEED,
    VALID_FX_FRONT,
    VALID_FX_REAR,
    VALID_FX_REAR_WHEELS,
    VALID_FY_AXLE,
    VALID_FY_WHEEL,
    VALID_FZ,
    EstimatorOutputs,
)
from tireforce.params import GRAVITY_MPS2, TuningParams, VehicleParams

__all__ = ["CHECKS", "HOLD_S", "MU_MAX", "Plausibility"]

MU_MAX = 1.3
"""The largest friction coefficient of a passenger car's tyre on a dry road (about 1.1-1.2,
plus headroom)."""
FORCE_MARGIN = 0.25
"""An output force may exceed mu_max Fz by this share (the estimates' noise and lag)..."""
FORCE_FLOOR_N = 500.0
"""... and by this many newtons (small Fz, e.g. an unloaded wheel in a corner)."""
FZ_NOISE_N = 200.0
"""A vertical load below -this is no load (a wheel off the ground has Fz = 0)."""
SPREAD_ABS_MPS, SPREAD_REL = 3.0, 0.5
YAW_MIN_SPEED_MPS, YAW_ABS_RADPS, YAW_REL, YAW_SPEED_REL = 5.0, 0.15, 0.5, 0.06
AY_MIN_YAW_RADPS, AY_ABS_MPS2, AY_REL = 0.05, 2.0, 0.8
GNSS_MIN_SPEED_MPS, GNSS_ABS_MPS, GNSS_REL = 2.0, 2.0, 0.2
HOLD_S = 0.1
"""A failed wheel-speed check keeps them unhealthy this long after the last failure."""
CHECKS = ("torque", "spread", "yaw", "ay", "gnss", "fx_front", "fy_axle", "fx_rear",
          "fy_wheel", "fz")
"""The checks, by the names of :attr:`Plausibility.worst`."""


class Plausibility:
    """See the module docstring."""

    __slots__ = ("fired", "force_k", "half_track_r", "hold", "hold_steps", "inv_track_r",
                 "re_fl", "re_fr", "re_rl", "re_rr", "record", "torque_max_nm", "worst")

    def __init__(self, vehicle: VehicleParams, tuning: TuningParams) -> None:
        r = vehicle.rolling_radius_m
        self.re_fl, self.re_fr, self.re_rl, self.re_rr = r.fl, r.fr, r.rl, r.rr
        self.inv_track_r = 1.0 / vehicle.track_rear_m
        self.half_track_r = 0.5 * vehicle.track_rear_m
        self.torque_max_nm = max(r.fl, r.fr) * MU_MAX * vehicle.mass_kg * GRAVITY_MPS2
        self.force_k = MU_MAX * (1.0 + FORCE_MARGIN)
        self.hold_steps = max(1, round(HOLD_S / tuning.sample_time_s))
        self.hold = 0  # steps left of a wheel-speed failure's hold (<= hold_steps)
        self.fired = 0.0  # steps on which a check fired (a float: no growing int)
        self.record = False
        self.worst = dict.fromkeys(CHECKS, 0.0)
        """The largest share of each threshold reached (with :attr:`record`)."""

    def check_inputs(self, inp: EstimatorInputs, health: int, t_a: float, t_b: float,
                     measured_torque: bool, t_c: float = 0.0, t_d: float = 0.0,
                     axle_torque: bool = False) -> int:
        """The health bits to add (0 when every check passes). ``t_a`` .. ``t_d``: the
        wheel torques (front left, right, rear left, right; 0 where not driven), or with
        ``axle_torque`` the front and rear axle torques in ``t_a``, ``t_c`` (two wheels' cap)."""
        if self.record:
            self._record_inputs(inp, health, t_a, t_b, measured_torque)
        bits = 0
        if measured_torque and not health & HEALTH_TORQUE:
            cap = self.torque_max_nm
            cap_c = cap
            if axle_torque:  # an axle's torque: both its wheels'
                cap_c = cap = cap + cap
            if (t_a > cap or t_a < -cap or t_b > cap or t_b < -cap or t_c > cap_c
                    or t_c < -cap_c or t_d > cap_c or t_d < -cap_c):
                bits = HEALTH_TORQUE | HEALTH_CROSS_CHECK
        if not health & HEALTH_WHEEL_SPEED and self._wheels_disagree(inp, health):
            self.hold = self.hold_steps
        if self.hold:
            self.hold -= 1
            bits |= HEALTH_WHEEL_SPEED | HEALTH_CROSS_CHECK
        if bits:
            self.fired += 1.0
        return bits

    def _wheels_disagree(self, inp: EstimatorInputs, health: int) -> bool:
        """Whether a wheel-speed check fails (comparisons only: no call, no division)."""
        v_fl = inp.wheel_speed_fl_radps * self.re_fl
        v_fr = inp.wheel_speed_fr_radps * self.re_fr
        v_rl = inp.wheel_speed_rl_radps * self.re_rl
        v_rr = inp.wheel_speed_rr_radps * self.re_rr
        hi = v_fl if v_fl > v_fr else v_fr
        lo = v_fr if v_fl > v_fr else v_fl
        hi_r = v_rl if v_rl > v_rr else v_rr
        lo_r = v_rr if v_rl > v_rr else v_rl
        hi = hi_r if hi_r > hi else hi  # no max(): a call costs more than the check
        lo = lo_r if lo_r < lo else lo
        top = hi if hi > -lo else -lo
        if hi - lo > SPREAD_ABS_MPS + SPREAD_REL * top:
            return True
        v = 0.25 * (v_fl + v_fr + v_rl + v_rr)
        speed = v if v > 0.0 else -v
        r = inp.yaw_rate_radps
        if not health & 1:  # HEALTH_YAW_RATE clear
            r_abs = r if r > 0.0 else -r
            if speed > YAW_MIN_SPEED_MPS:
                d = (v_rr - v_rl) * self.inv_track_r - r
                limit = (YAW_ABS_RADPS + YAW_REL * r_abs
                         + YAW_SPEED_REL * speed * self.inv_track_r)
                if d > limit or d < -limit:
                    return True
            if r_abs >= AY_MIN_YAW_RADPS and not health & 4:  # HEALTH_AY clear
                vr = v * r
                d = inp.ay_mps2 - vr
                limit = AY_ABS_MPS2 + AY_REL * (vr if vr > 0.0 else -vr)
                if d > limit or d < -limit:
                    return True
        g = inp.gnss_speed_mps
        if inp.gnss_speed_valid and g > GNSS_MIN_SPEED_MPS:
            d = speed - g
            limit = GNSS_ABS_MPS + GNSS_REL * g
            if d > limit or d < -limit:
                return True
        return False

    def check_outputs(self, out: EstimatorOutputs) -> None:
        """Clear the VALID bits of outputs beyond physics (and set HEALTH_CROSS_CHECK)."""
        if self.record:
            self._record_outputs(out)
        valid = out.valid
        k = self.force_k
        f0 = FORCE_FLOOR_N
        fz1 = out.fz_fl_n
        fz2 = out.fz_fr_n
        fz3 = out.fz_rl_n
        fz4 = out.fz_rr_n
        clear = 0
        if valid & VALID_FZ and (fz1 < -FZ_NOISE_N or fz2 < -FZ_NOISE_N or fz3 < -FZ_NOISE_N
                                 or fz4 < -FZ_NOISE_N):
            clear = VALID_FZ | VALID_FY_WHEEL
        lim1 = k * fz1 + f0 if fz1 > 0.0 else f0
        lim2 = k * fz2 + f0 if fz2 > 0.0 else f0
        if valid & VALID_FX_FRONT:
            x1 = out.fx_fl_n
            x2 = out.fx_fr_n
            if x1 > lim1 or x1 < -lim1 or x2 > lim2 or x2 < -lim2:
                clear |= VALID_FX_FRONT
        rear = fz3 + fz4
        rear_lim = k * rear + f0 if rear > 0.0 else f0
        if valid & VALID_FY_AXLE:
            front = fz1 + fz2
            front_lim = k * front + f0 if front > 0.0 else f0
            yf = out.fy_front_n
            yr = out.fy_rear_n
            if (yf > front_lim or yf < -front_lim or yr > rear_lim or yr < -rear_lim):
                clear |= VALID_FY_AXLE | VALID_FY_WHEEL
        if valid & VALID_FX_REAR:
            xr = out.fx_rear_n
            if xr > rear_lim or xr < -rear_lim:
                clear |= VALID_FX_REAR
        if valid & VALID_FX_REAR_WHEELS:
            lim3 = k * fz3 + f0 if fz3 > 0.0 else f0
            lim4 = k * fz4 + f0 if fz4 > 0.0 else f0
            x3 = out.fx_rl_n
            x4 = out.fx_rr_n
            if x3 > lim3 or x3 < -lim3 or x4 > lim4 or x4 < -lim4:
                clear |= VALID_FX_REAR_WHEELS | VALID_FX_REAR
        if valid & VALID_FY_WHEEL:
            y1 = out.fy_fl_n
            y2 = out.fy_fr_n
            if y1 > lim1 or y1 < -lim1 or y2 > lim2 or y2 < -lim2:
                clear |= VALID_FY_WHEEL
        if clear & valid:
            out.valid = valid & ~clear
            out.input_health |= HEALTH_CROSS_CHECK
            self.fired += 1.0

    # -- measuring the margins (benchmarks/plausibility_margins.py): off the fast path ---

    def _record_inputs(self, inp: EstimatorInputs, health: int, t_a: float, t_b: float,
                       measured_torque: bool) -> None:
        if measured_torque and not health & HEALTH_TORQUE:
            self._note("torque", max(abs(t_a), abs(t_b)) / self.torque_max_nm)
        if health & HEALTH_WHEEL_SPEED:
            return
        v = (inp.wheel_speed_fl_radps * self.re_fl, inp.wheel_speed_fr_radps * self.re_fr,
             inp.wheel_speed_rl_radps * self.re_rl, inp.wheel_speed_rr_radps * self.re_rr)
        top = max(abs(x) for x in v)
        self._note("spread", (max(v) - min(v)) / (SPREAD_ABS_MPS + SPREAD_REL * top))
        mean = sum(v) / 4.0
        r = inp.yaw_rate_radps
        if not health & 1:
            if abs(mean) > YAW_MIN_SPEED_MPS:
                d = (v[3] - v[2]) * self.inv_track_r - r
                self._note("yaw", abs(d) / (YAW_ABS_RADPS + YAW_REL * abs(r) + YAW_SPEED_REL
                                            * abs(mean) * self.inv_track_r))
            if abs(r) >= AY_MIN_YAW_RADPS and not health & 4:
                self._note("ay", abs(inp.ay_mps2 - mean * r)
                           / (AY_ABS_MPS2 + AY_REL * abs(mean * r)))
        g = inp.gnss_speed_mps
        if inp.gnss_speed_valid and g > GNSS_MIN_SPEED_MPS:
            self._note("gnss", abs(abs(mean) - g) / (GNSS_ABS_MPS + GNSS_REL * g))

    def _record_outputs(self, out: EstimatorOutputs) -> None:
        valid = out.valid
        k = self.force_k
        f0 = FORCE_FLOOR_N
        fz = (out.fz_fl_n, out.fz_fr_n, out.fz_rl_n, out.fz_rr_n)

        def lim(f: float) -> float:
            return k * max(f, 0.0) + f0

        if valid & VALID_FZ:
            self._note("fz", -min(fz) / FZ_NOISE_N)
        if valid & VALID_FX_FRONT:
            self._note("fx_front", max(abs(out.fx_fl_n) / lim(fz[0]),
                                       abs(out.fx_fr_n) / lim(fz[1])))
        if valid & VALID_FY_AXLE:
            self._note("fy_axle", max(abs(out.fy_front_n) / lim(fz[0] + fz[1]),
                                      abs(out.fy_rear_n) / lim(fz[2] + fz[3])))
        if valid & VALID_FX_REAR:
            self._note("fx_rear", abs(out.fx_rear_n) / lim(fz[2] + fz[3]))
        if valid & VALID_FY_WHEEL:
            self._note("fy_wheel", max(abs(out.fy_fl_n) / lim(fz[0]),
                                       abs(out.fy_fr_n) / lim(fz[1])))

    def _note(self, name: str, share: float) -> None:
        worst = self.worst
        worst[name] = max(worst[name], share)
