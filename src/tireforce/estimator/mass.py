"""Online vehicle mass from the longitudinal dynamics, and the load's effect on lf and Iz.

Beyond the paper (its conclusions: m, Iz and lf vary by journey and should be estimated).
In the spirit of Vahidi, Stefanopoulou and Peng (2005), a scalar RLS with forgetting on the
longitudinal balance during traction (and, with the brake torque known, braking) phases.

**The regression.** A body-fixed accelerometer reads the specific force
``f_x = dv/dt + g sin(grade) + g theta`` (theta the pitch angle, nose up positive here), so
the balance of the body on a grade,

    m dv/dt = Fx1 + Fx2 + Fx3 + Fx4 - F_drag - m g sin(grade),

becomes ``m f_x' = Fx1 + Fx2 + Fx3 + Fx4 - F_drag``: **the grade cancels** (it is in f_x
as much as in the balance), with ``f_x'`` the specific force less the pitch angle's gravity.
Steady-state pitch under the same assumptions as the roll (``theta (k - m g h) = m h f_x``)
gives ``f_x' = f_x (1 - m g h / k)`` with ``k`` the vehicle file's pitch stiffness
(``pitch_stiffness_nmprad``; without it no correction: about 3 % of m for a pitch gradient of
1.5 deg/g): the caller passes f_x' (:meth:`VerticalLoads.correct_ax`). The front forces
Fx1 + Fx2 come from eq. 4 (contact-patch forces: the front
wheels' inertia and rolling resistance are in them). The rear wheels of this front-wheel-drive
car roll freely (but for their brake force, known with the brake model, which the caller adds
to Fx1 + Fx2): ``Fx3 + Fx4 = -(Fz3 + Fz4) e / Re - 2 Iw (dv/dt) / Re^2`` with eq. 2-3's
``Fz3 + Fz4 = m (g lf + f_x h) / L``. Collecting what multiplies m::

    y   = Fx1 + Fx2 - F_drag - 2 Iw (dv/dt) / Re_r^2                       [N]
    phi = f_x' + (g lf + f_x' h) e / (L Re_r)                              [m/s^2]
    y   = m phi

(lf the one in use: the configured, or the load's, below; dv/dt the backward difference of
the rear wheels' speed, not f_x', which also holds the grade: on a 6 % climb that would be
22 kg of error).

**Drive layouts.** The undriven axle is the one that rolls freely: the front on a
rear-wheel-drive car (``Fz1 + Fz2 = m (g lr - f_x h) / L``, the front radius and Iw, so
``phi = f_x' + (g lr - f_x' h) e / (L Re_f)``, and the caller passes Fx3 + Fx4 plus the
front brake force); none on an all-wheel-drive car (``phi = f_x'``, all four Fx known).
An axle torque source (a motor's) is measured torque too: its rotor's inertia is in the
vehicle file's wheel inertia, so in eq. 4's Fx.

**Gates** (an update only where the regression holds and is informative): Fx1, Fx2 valid at
this step (eq. 4 held: no friction braking without its torque, healthy inputs and timing),
straight driving (|steering-wheel angle| and |ay| below the mode thresholds: the lateral
forces' components stay out of the balance), speed above ``min_speed_mps``, |f_x'| above
``min_accel_mps2`` (excitation: near zero, drag and rolling-resistance errors are all there
is), and no gear change within ``shift_hold_s`` (the engine torque source's inertia torques).

**Standard deviation.** The RLS's own (from its residuals) describes the noise only; a
constant accelerometer bias b (a sensor specification, ``accel_bias_std_mps2``) makes the
estimate wrong by about m b / phi over one-signed excitation, so the published one is

    std_m = sqrt(std_rls^2 + (m sigma_b / phi_rms)^2)

with phi_rms the RMS of the regressor over the same forgetting (conservative when traction
and braking both excite: the bias then partly cancels).

**Torque source.** Only with measured wheel torques (torque hubs, e-motors): from the engine's
torque estimate, eq. 4's Fx also carries the engine's and gearbox's inertia torque,
``J_e i_g^2 / Re^2 x dv/dt``, which the balance cannot tell from mass (measured: the
simulator's straight acceleration gave 1721 kg for 1600, with a std of 18 kg). With
``torque_source: engine`` the configured m is used.

**Use.** The estimate replaces the configured m once ``min_updates`` updates were made, its
standard deviation (std_m above) is below ``use_below_std_frac`` of it, and it lies within
[0.5, 1.5] x the configured m and below 0.9 x what the roll and pitch stiffnesses can hold
(``c_f + c_r > m g h'``, ``k > m g h``: the steady-state roll and pitch need it); until then,
and whenever the switch ``enabled`` is off, the configured values.

**The load's position.** lf is *not* observable from these signals: each step's three planar
rows (eq. 12-15) are solved exactly by [FyF, FyR, FxR] for any lf, and the longitudinal balance
does not involve it. So the extra mass ``dm = m_hat - m`` is placed at a configured position
``load_from_front_axle_m`` (default: the configured CoG, lf unchanged), as a point mass, and lf
and Iz follow by the composition of two bodies (the parallel-axis theorem):

    lf'  = (m lf + dm x) / m'                                m' = m + dm
    Iz'  = Iz + m (lf' - lf)^2 + dm (x - lf')^2

which holds for dm < 0 as well (the configured car is then the true one plus the point mass).
Pure computation, no allocation per step.
"""

from __future__ import annotations

import math

from tireforce.estimator.rls import ScalarRls
from tireforce.params import GRAVITY_MPS2, MassTuning, VehicleParams


class OnlineMass:
    """The mass RLS and the vehicle parameters it implies (module docstring)."""

    __slots__ = (
        "bias_std_mps2",
        "coef_rr",
        "cog_height_m",
        "configured_kg",
        "drag_coef_kgpm",
        "enabled",
        "front_free",
        "gear_prev",
        "iz_kgm2",
        "iz_nominal_kgm2",
        "lf_m",
        "lf_nominal_m",
        "load_x_m",
        "max_kg",
        "min_accel_mps2",
        "min_kg",
        "min_speed_mps",
        "min_updates",
        "phi2_sum",
        "rear_inertia_kg",
        "rls",
        "shift_hold_s",
        "shift_t_s",
        "speed_prev_mps",
        "std_used_kg",
        "t_prev_s",
        "use_below_std_frac",
        "used",
        "weight_sum",
        "wheel_accel_mps2",
        "wheelbase_m",
    )

    def __init__(self, v: VehicleParams, t: MassTuning) -> None:
        m = v.mass_kg
        # Measured wheel torques only (module docstring, "Torque source").
        self.enabled = t.enabled and v.drive.torque_source in ("measured", "axle")
        self.configured_kg = m
        self.lf_nominal_m = v.cog_to_front_axle_m
        self.iz_nominal_kgm2 = v.yaw_inertia_kgm2
        self.cog_height_m = v.cog_height_m
        self.wheelbase_m = v.wheelbase_m
        self.load_x_m = (t.load_from_front_axle_m if t.load_from_front_axle_m is not None
                         else v.cog_to_front_axle_m)
        re_r = 0.5 * (v.rolling_radius_m.rl + v.rolling_radius_m.rr)
        self.coef_rr = v.rolling_resistance_offset_m / (v.wheelbase_m * re_r)  # e / (L Re_r)
        self.rear_inertia_kg = 2.0 * v.wheel_inertia_kgm2 / (re_r * re_r)  # 2 Iw / Re_r^2
        self.front_free = not v.drive.front_driven  # rear-wheel drive: the front rolls freely
        if self.front_free:
            re_f = 0.5 * (v.rolling_radius_m.fl + v.rolling_radius_m.fr)
            self.coef_rr = v.rolling_resistance_offset_m / (v.wheelbase_m * re_f)  # e/(L Re_f)
            self.rear_inertia_kg = 2.0 * v.wheel_inertia_kgm2 / (re_f * re_f)  # 2 Iw_f/Re_f^2
        elif v.drive.rear_driven:  # all-wheel drive: no free-rolling wheel
            self.coef_rr = 0.0
            self.rear_inertia_kg = 0.0
        self.drag_coef_kgpm = 0.5 * v.air_density_kgpm3 * v.drag_area_m2  # eq. 16
        self.min_speed_mps = t.min_speed_mps
        self.min_accel_mps2 = t.min_accel_mps2
        self.shift_hold_s = t.shift_hold_s
        self.min_updates = t.min_updates
        self.use_below_std_frac = t.use_below_std_frac
        self.rls = ScalarRls(t.forgetting_factor, 1.0 / (t.row_std_n * t.row_std_n), m,
                             t.initial_std_kg, 1e-6, 1e12)
        self.bias_std_mps2 = t.accel_bias_std_mps2
        self.phi2_sum = 0.0  # sum lambda^k phi_k^2
        self.weight_sum = 0.0  # sum lambda^k
        self.gear_prev = -1
        self.shift_t_s = -math.inf
        g = GRAVITY_MPS2
        self.min_kg = 0.5 * m
        self.max_kg = min(1.5 * m, 0.9 * (v.roll_stiffness_front_nmprad
                                          + v.roll_stiffness_rear_nmprad)
                          / (g * v.cog_above_roll_axis_m))  # c_f + c_r > m g h'
        if v.pitch_stiffness_nmprad:
            self.max_kg = min(self.max_kg, 0.9 * v.pitch_stiffness_nmprad
                              / (g * v.cog_height_m))  # k > m g h
        self.speed_prev_mps = math.nan
        self.t_prev_s = math.nan
        self.wheel_accel_mps2 = math.nan
        self.std_used_kg = 0.0
        self.used = False
        """Whether :meth:`values` gives the estimate (else the configured m, lf, Iz)."""
        self.lf_m = self.lf_nominal_m
        self.iz_kgm2 = self.iz_nominal_kgm2

    def gear(self, t_s: float, gear: int) -> None:
        """Note the engaged gear (engine torque source): a change starts the shift hold."""
        if gear != self.gear_prev:
            if self.gear_prev >= 0:
                self.shift_t_s = t_s
            self.gear_prev = gear

    def track_speed(self, t_s: float, speed_mps: float, ok: bool) -> None:
        """Every step: the rear wheels' speed (``ok`` False: not healthy, or no regular
        timing), for dv/dt = its backward difference."""
        h = t_s - self.t_prev_s  # NaN on the first step
        if ok and h > 0.0:
            self.wheel_accel_mps2 = (speed_mps - self.speed_prev_mps) / h  # dv/dt
            self.speed_prev_mps = speed_mps
            self.t_prev_s = t_s
        elif ok:  # the first step, or a step without time: the next one differentiates
            self.speed_prev_mps = speed_mps
            self.t_prev_s = t_s
            self.wheel_accel_mps2 = math.nan
        else:
            self.speed_prev_mps = self.wheel_accel_mps2 = math.nan

    def update(self, t_s: float, ax_mps2: float, fx_known_n: float, speed_mps: float) -> bool:
        """One gated step (the caller checked Fx valid and straight driving) with the
        pitch-corrected specific force ``ax_mps2`` and the known longitudinal forces
        ``fx_known_n`` (Fx1 + Fx2, plus the rear brake force while braking): the RLS on the
        balance; whether it updated. Then :attr:`used`, :attr:`lf_m`, :attr:`iz_kgm2`."""
        if not self.enabled:
            return False
        f_x = ax_mps2  # f_x', the pitch's gravity already removed
        if (speed_mps < self.min_speed_mps or -self.min_accel_mps2 < f_x < self.min_accel_mps2
                or t_s - self.shift_t_s < self.shift_hold_s
                or not math.isfinite(self.wheel_accel_mps2)):
            return False
        drag = self.drag_coef_kgpm * speed_mps * speed_mps  # eq. 16: 0.5 rho CdA vx^2
        y = fx_known_n - drag - self.rear_inertia_kg * self.wheel_accel_mps2  # - 2 Iw dv/dt/Re^2
        if self.front_free:  # Fz1 + Fz2 = m (g lr - f_x h) / L
            lr = self.wheelbase_m - self.lf_m
            phi = f_x + (GRAVITY_MPS2 * lr - f_x * self.cog_height_m) * self.coef_rr
        else:
            phi = f_x + (GRAVITY_MPS2 * self.lf_m + f_x * self.cog_height_m) * self.coef_rr
        if not self.rls.update(y, phi):  # y = m phi
            return False
        rls = self.rls
        self.phi2_sum = rls.lam * self.phi2_sum + phi * phi  # sum lambda^k phi^2
        self.weight_sum = rls.lam * self.weight_sum + 1.0  # sum lambda^k
        m_hat = rls.theta
        std = self.total_std_kg()
        self.used = (rls.n >= self.min_updates and self.min_kg <= m_hat <= self.max_kg
                     and std < self.use_below_std_frac * m_hat)
        self.std_used_kg = std if self.used else 0.0
        if self.used and self.load_x_m != self.lf_nominal_m:
            m = self.configured_kg
            lf = self.lf_nominal_m
            dm = m_hat - m  # the load the configuration does not know
            x = self.load_x_m
            lf_new = (m * lf + dm * x) / m_hat  # lf' = (m lf + dm x) / m'
            self.lf_m = lf_new
            # Iz' = Iz + m (lf' - lf)^2 + dm (x - lf')^2
            self.iz_kgm2 = self.iz_nominal_kgm2 + m * (lf_new - lf) ** 2 + dm * (x - lf_new) ** 2
        else:
            self.lf_m = self.lf_nominal_m
            self.iz_kgm2 = self.iz_nominal_kgm2
        return True

    @property
    def mass_kg(self) -> float:
        """The mass in use: the estimate when :attr:`used`, else the configured one."""
        return self.rls.theta if self.used else self.configured_kg

    def total_std_kg(self) -> float:
        """std_m = sqrt(std_rls^2 + (m sigma_b / phi_rms)^2) [kg] (module docstring)."""
        std_rls = self.rls.std()
        if self.phi2_sum <= 0.0:
            return math.inf
        phi_rms = math.sqrt(self.phi2_sum / self.weight_sum)  # forgotten RMS of phi
        bias_kg = self.rls.theta * self.bias_std_mps2 / phi_rms  # m sigma_b / phi_rms
        return math.sqrt(std_rls * std_rls + bias_kg * bias_kg)

    def std_kg(self) -> float:
        """Standard deviation of the estimate in use [kg] (0 while the configured m is), as
        of the last update."""
        return self.std_used_kg
