"""Dynamic roll (the ``kalman`` method): the body's roll angle from a second-order model
instead of eq. 1's steady state, for the roll correction of ay and the lateral load transfer.

The body rolls about the roll axis, h' below the CoG, held by the springs' and anti-roll
bars' stiffness c = c_phi_f + c_phi_r and the dampers' d (the vehicle file's
``roll_damping_nmsprad``), driven by the moment of the lateral specific force at the CoG.
A body-fixed accelerometer there reads exactly that force along its rolled y axis,
``ay_meas = ay cos(phi) + g sin(phi)`` (:mod:`tireforce.estimator.vertical`), so the model
is linear in the measurement and needs no estimate of ay:

    Ixx phi'' + d phi' + c phi = m h' ay_meas

(Ixx the vehicle file's ``roll_inertia_kgm2``, or its estimate). In steady state
``c phi = m h' (ay + g phi)``, i.e. eq. 1's ``phi = m h' ay / (c - m g h')``. Discretised
exactly for ay_meas held over a sample time (:func:`tireforce.estimator.statespace.zoh`).
Then, as in eq. 1-3 but with the dampers:

    ay = (ay_meas - g sin phi) / cos phi
    dFz_y,i = (c_phi_i phi + d_i phi') / s_i + m ay (l_other / L) h_i / s_i,
    d_i = d c_phi_i / (c_phi_f + c_phi_r)

(the springs' and dampers' share, then the roll centre's). The accelerometer noise reaches
phi through the body's own low-pass (its natural frequency, 1-2 Hz).
"""

from __future__ import annotations

import math

from tireforce.estimator.statespace import zoh
from tireforce.estimator.vertical import VerticalLoads
from tireforce.params import GRAVITY_MPS2, VehicleParams


class DynamicVerticalLoads(VerticalLoads):
    """:class:`VerticalLoads` with the roll angle from the dynamic model (module docstring).
    ``gap()`` after a step without the accelerations: the next starts from steady state."""

    __slots__ = (
        "damp_front",
        "damp_rear",
        "dt_s",
        "fresh",
        "g00",
        "g01",
        "g10",
        "g11",
        "in0",
        "in1",
        "phi",
        "phi_rate",
        "rc_front_kg",
        "rc_rear_kg",
        "roll_damping_nmsprad",
        "roll_inertia_kgm2",
        "stiff_front",
        "stiff_rear",
        "unit0",
        "unit1",
    )

    def __init__(self, v: VehicleParams, dt_s: float) -> None:
        if v.roll_damping_nmsprad is None:
            raise ValueError("the dynamic roll model needs the vehicle's roll_damping_nmsprad")
        self.dt_s = dt_s
        self.roll_inertia_kgm2 = v.roll_inertia_used_kgm2
        self.roll_damping_nmsprad = v.roll_damping_nmsprad
        c = v.roll_stiffness_front_nmprad + v.roll_stiffness_rear_nmprad
        self.stiff_front = v.roll_stiffness_front_nmprad / v.track_front_m  # c_phi_f / s_f
        self.stiff_rear = v.roll_stiffness_rear_nmprad / v.track_rear_m
        d = v.roll_damping_nmsprad
        self.damp_front = d * v.roll_stiffness_front_nmprad / c / v.track_front_m  # d_f / s_f
        self.damp_rear = d * v.roll_stiffness_rear_nmprad / c / v.track_rear_m
        ixx = self.roll_inertia_kgm2
        phi_m, gamma = zoh([[0.0, 1.0], [-c / ixx, -d / ixx]], [0.0, 1.0], dt_s)
        (self.g00, self.g01), (self.g10, self.g11) = phi_m
        self.unit0, self.unit1 = gamma  # the input column for u = 1 rad/s^2
        self.in0 = self.in1 = 0.0
        self.rc_front_kg = self.rc_rear_kg = 0.0
        self.phi = 0.0
        self.phi_rate = 0.0
        self.fresh = True
        super().__init__(v)

    def set_mass(self, mass_kg: float, lf_m: float) -> None:
        VerticalLoads.set_mass(self, mass_kg, lf_m)  # (super() would allocate its proxy)
        v = self.vehicle
        # the input column of the zero-order hold for u = m h' ay_meas / Ixx
        gain = mass_kg * v.cog_above_roll_axis_m / self.roll_inertia_kgm2
        self.in0 = self.unit0 * gain
        self.in1 = self.unit1 * gain
        lr = v.wheelbase_m - lf_m
        # the roll centres' share of eq. 1: m (l_other / L) h_i / s_i
        self.rc_front_kg = mass_kg * lr / v.wheelbase_m * v.roll_centre_height_front_m / (
            v.track_front_m)
        self.rc_rear_kg = mass_kg * lf_m / v.wheelbase_m * v.roll_centre_height_rear_m / (
            v.track_rear_m)

    def gap(self) -> None:
        self.fresh = True

    def correct_ay(self, ay_meas_mps2: float) -> float:
        """One step of the roll model on the reading, then the road-frame ay."""
        if self.fresh:  # start from the steady state of this reading, at rest
            ay = VerticalLoads.correct_ay(self, ay_meas_mps2)
            self.phi = self.roll_gain_radpmps2 * ay  # phi = K ay (eq. 1's)
            self.phi_rate = 0.0
            self.fresh = False
            return ay
        phi = self.phi
        rate = self.phi_rate
        self.phi = self.g00 * phi + self.g01 * rate + self.in0 * ay_meas_mps2  # x = Phi x + G u
        self.phi_rate = self.g10 * phi + self.g11 * rate + self.in1 * ay_meas_mps2
        phi = self.phi
        return (ay_meas_mps2 - GRAVITY_MPS2 * math.sin(phi)) / math.cos(phi)  # ay (road)

    def roll_angle(self, ay_mps2: float) -> float:
        """The model's current roll angle [rad] (``ay_mps2`` not needed)."""
        return self.phi

    def update(self, ax_mps2: float, ay_mps2: float) -> None:
        """Eq. 1-3 with the model's roll angle and rate (module docstring)."""
        dy_f = self.stiff_front * self.phi + self.damp_front * self.phi_rate + (
            self.rc_front_kg * ay_mps2)  # (c_f phi + d_f phi') / s_f + roll centre
        dy_r = self.stiff_rear * self.phi + self.damp_rear * self.phi_rate + (
            self.rc_rear_kg * ay_mps2)
        dx = self.long_kg * ax_mps2  # eq. 2
        self.fz1 = self.static_front_n - dy_f - dx  # eq. 3, front left
        self.fz2 = self.static_front_n + dy_f - dx  # eq. 3, front right
        self.fz3 = self.static_rear_n - dy_r + dx  # eq. 3, rear left
        self.fz4 = self.static_rear_n + dy_r + dx  # eq. 3, rear right
