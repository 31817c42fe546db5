"""Vertical tire forces from steady-state load transfer (eq. 1-3) and the roll correction of ay.

With ``c = c_phi_f + c_phi_r - m g h'`` (the net roll stiffness):

* eq. 1, lateral transfer on axle i:
  ``dFz_y,i = (m ay / s_i) (c_phi_i h' / c + (l_other / L) h_i)``
* eq. 2, longitudinal transfer per wheel: ``dFz_x = m ax h / (2 L)``
* eq. 3: ``Fz1 = m g lr/(2L) - dFz_y,f - dFz_x``, ``Fz2 = m g lr/(2L) + dFz_y,f - dFz_x``,
  ``Fz3 = m g lf/(2L) - dFz_y,r + dFz_x``, ``Fz4 = m g lf/(2L) + dFz_y,r + dFz_x``
  (ISO 8855: ay > 0 in a left turn moves load to the right wheels 2 and 4).

Roll: the steady-state roll angle under the same assumptions is ``phi = K ay`` with
``K = m h' / c`` [rad per m/s^2]; positive phi (about +x) lowers the right side, as a left
turn does. A body-fixed accelerometer rolled by phi measures the specific force
``(ax, ay, g)`` of the road frame along its own y axis ``(0, cos phi, sin phi)``:
``ay_meas = ay cos(phi) + g sin(phi)``. :meth:`VerticalLoads.correct_ay` solves this for the
road-frame ay (Newton's method from the small-angle solution ``ay_meas / (1 + g K)``, to
1e-12 relative).
Pitch (beyond the paper, which neglects it): the steady-state pitch angle under the same
assumptions, ``theta (k - m g h) = m h f_x`` (k the vehicle file's optional
``pitch_stiffness_nmprad``), tilts the accelerometer's x axis so that it reads
``ax_meas = f_x + g theta = f_x k / (k - m g h)`` to first order; :meth:`correct_ax` gives
``f_x = ax_meas (1 - m g h / k)`` (about 3 % at 1.5 deg/g). Without k, ax is used as read.
"""

from __future__ import annotations

import math

from tireforce.params import GRAVITY_MPS2, VehicleParams


class VerticalLoads:
    """Precomputed coefficients of eq. 1-3; :meth:`update` fills ``fz1..fz4`` in place."""

    __slots__ = (
        "fz1",
        "fz2",
        "fz3",
        "fz4",
        "lat_front_kg",
        "lat_rear_kg",
        "long_kg",
        "pitch_factor",
        "roll_gain_radpmps2",
        "static_front_n",
        "static_rear_n",
        "vehicle",
    )

    def __init__(self, v: VehicleParams) -> None:
        self.vehicle = v
        self.set_mass(v.mass_kg, v.cog_to_front_axle_m)
        self.fz1 = self.fz2 = self.static_front_n
        self.fz3 = self.fz4 = self.static_rear_n

    def set_mass(self, mass_kg: float, lf_m: float) -> None:
        """The coefficients for mass m and CoG position lf (the configured ones, or the
        online estimates: estimator/mass.py); the rest from the vehicle file."""
        v = self.vehicle
        m = mass_kg
        g = GRAVITY_MPS2
        big_l = v.wheelbase_m
        lf = lf_m
        lr = big_l - lf
        hp = v.cog_above_roll_axis_m
        c_net = v.roll_stiffness_front_nmprad + v.roll_stiffness_rear_nmprad - m * g * hp
        if c_net <= 0.0:
            raise ValueError("roll stiffness front + rear must exceed m g h'")
        self.roll_gain_radpmps2 = m * hp / c_net  # K = m h' / (c_f + c_r - m g h')
        # eq. 1: dFz_y,f = ay * m / s_f * (c_f h' / c + lr / L h_f)
        self.lat_front_kg = m / v.track_front_m * (
            v.roll_stiffness_front_nmprad * hp / c_net + lr / big_l * v.roll_centre_height_front_m)
        # eq. 1: dFz_y,r = ay * m / s_r * (c_r h' / c + lf / L h_r)
        self.lat_rear_kg = m / v.track_rear_m * (
            v.roll_stiffness_rear_nmprad * hp / c_net + lf / big_l * v.roll_centre_height_rear_m)
        self.long_kg = m * v.cog_height_m / (2.0 * big_l)  # eq. 2: dFz_x = ax * m h / (2 L)
        self.static_front_n = m * g * lr / (2.0 * big_l)  # eq. 3: m g lr / (2 L)
        self.static_rear_n = m * g * lf / (2.0 * big_l)  # eq. 3: m g lf / (2 L)
        k_pitch = v.pitch_stiffness_nmprad
        # f_x = ax_meas (1 - m g h / k): the steady-state pitch angle's gravity removed
        self.pitch_factor = 1.0 - m * g * v.cog_height_m / k_pitch if k_pitch else 1.0

    def correct_ax(self, ax_meas_mps2: float) -> float:
        """Road-frame specific force f_x from the accelerometer's reading (pitch removed)."""
        return ax_meas_mps2 * self.pitch_factor  # f_x = ax_meas (1 - m g h / k)

    def measured_ax(self, ax_mps2: float) -> float:
        """What the body-fixed accelerometer reads for f_x (inverse of :meth:`correct_ax`)."""
        return ax_mps2 / self.pitch_factor

    def roll_angle(self, ay_mps2: float) -> float:
        """Steady-state roll angle [rad] for road-frame ay: phi = K ay."""
        return self.roll_gain_radpmps2 * ay_mps2

    def gap(self) -> None:
        """A step without the accelerations (nothing to do for the steady state)."""

    def measured_ay(self, ay_mps2: float) -> float:
        """What a body-fixed accelerometer reads: ay cos(phi) + g sin(phi), phi = K ay."""
        phi = self.roll_gain_radpmps2 * ay_mps2
        return ay_mps2 * math.cos(phi) + GRAVITY_MPS2 * math.sin(phi)

    def correct_ay(self, ay_meas_mps2: float) -> float:
        """Road-frame ay from the accelerometer's reading (inverse of :meth:`measured_ay`)."""
        k = self.roll_gain_radpmps2
        g = GRAVITY_MPS2
        ay = ay_meas_mps2 / (1.0 + g * k)  # small-angle solution
        # Newton on f(ay) = ay cos(K ay) + g sin(K ay) - ay_meas: 2 steps for roll angles
        # of a car (< 0.1 rad), a few more for very soft suspensions; at most 8.
        i = 0
        while i < 8:
            c = math.cos(k * ay)
            s = math.sin(k * ay)
            step = (ay * c + g * s - ay_meas_mps2) / (c - ay * k * s + g * k * c)  # f / f'
            ay -= step
            i += 1
            if abs(step) <= 1e-12 * (1.0 + abs(ay)):
                break
        return ay

    def update(self, ax_mps2: float, ay_mps2: float) -> None:
        """eq. 1-3 for road-frame accelerations (ay already roll-corrected)."""
        dy_f = self.lat_front_kg * ay_mps2  # eq. 1, front axle
        dy_r = self.lat_rear_kg * ay_mps2  # eq. 1, rear axle
        dx = self.long_kg * ax_mps2  # eq. 2
        self.fz1 = self.static_front_n - dy_f - dx  # eq. 3, front left
        self.fz2 = self.static_front_n + dy_f - dx  # eq. 3, front right
        self.fz3 = self.static_rear_n - dy_r + dx  # eq. 3, rear left
        self.fz4 = self.static_rear_n + dy_r + dx  # eq. 3, rear right
