"""The estimator's inputs: one object, made once, filled in place before every step.

SI units, ISO 8855 axes (x forward, y left, z up, yaw positive counter-clockwise). Whoever
fills it (the CAN decoder, a replay, a test) also sets the ``*_valid`` flags: False when the
signal is missing, timed out or reported faulty by its sender. The estimator checks every
value for finiteness on its own.
"""

from __future__ import annotations

import math


class EstimatorInputs:
    __slots__ = (
        "ax_mps2",
        "ax_valid",
        "axle_torque_front_nm",
        "axle_torque_rear_nm",
        "ay_mps2",
        "ay_t_s",
        "ay_valid",
        "brake_active",
        "brake_pressure_bar",
        "brake_pressure_valid",
        "brake_torque_fl_nm",
        "brake_torque_fr_nm",
        "brake_torque_rl_nm",
        "brake_torque_rr_nm",
        "brake_torque_valid",
        "brake_valid",
        "engine_torque_nm",
        "gear",
        "gnss_speed_mps",
        "gnss_speed_valid",
        "steering_valid",
        "steering_wheel_angle_rad",
        "torque_fl_nm",
        "torque_fr_nm",
        "torque_rl_nm",
        "torque_rr_nm",
        "torque_t_s",
        "torque_valid",
        "wheel_speed_fl_radps",
        "wheel_speed_fr_radps",
        "wheel_speed_rl_radps",
        "wheel_speed_rr_radps",
        "wheel_speed_t_s",
        "wheel_speed_valid",
        "yaw_rate_radps",
        "yaw_rate_t_s",
        "yaw_rate_valid",
    )

    def __init__(self) -> None:
        self.yaw_rate_radps = 0.0
        """Yaw rate r [rad/s], positive counter-clockwise seen from above."""
        self.ax_mps2 = 0.0
        """Longitudinal acceleration from the body-fixed accelerometer [m/s^2]."""
        self.ay_mps2 = 0.0
        """Lateral acceleration from the body-fixed accelerometer [m/s^2], positive left;
        it includes the gravity component of body roll, which the estimator removes."""
        self.steering_wheel_angle_rad = 0.0
        """Steering-wheel angle [rad], positive left (counter-clockwise)."""
        self.wheel_speed_fl_radps = 0.0
        """Wheel angular speeds [rad/s], positive rolling forward."""
        self.wheel_speed_fr_radps = 0.0
        self.wheel_speed_rl_radps = 0.0
        self.wheel_speed_rr_radps = 0.0
        self.torque_fl_nm = 0.0
        """Drive torque at the front left wheel [Nm] (torque source ``measured``)."""
        self.torque_fr_nm = 0.0
        self.torque_rl_nm = 0.0
        """Drive torque at the rear left wheel [Nm] (source ``measured``, rear axle driven)."""
        self.torque_rr_nm = 0.0
        self.axle_torque_front_nm = 0.0
        """Drive torque of the front axle [Nm] (source ``axle``: a motor's torque at the
        wheels, split left/right by the vehicle's ``split_left``)."""
        self.axle_torque_rear_nm = 0.0
        """Drive torque of the rear axle [Nm] (source ``axle``)."""
        self.engine_torque_nm = 0.0
        """Engine torque [Nm] (torque source ``engine``)."""
        self.gear = 1
        """Engaged gear, 1-based index into the vehicle's ``gear_ratios``; 0 = neutral."""
        self.brake_active = False
        """Friction brakes applied: eq. 4 and the planar balance hold then only with the brake
        torque (``brake_pressure_bar`` x the vehicle's gains)."""
        self.brake_pressure_bar = 0.0
        """Brake pressure [bar] (master cylinder or per-circuit, as the vehicle file's brake
        gains assume); optional: without it, braking invalidates eq. 4."""
        self.brake_torque_fl_nm = 0.0
        """Friction brake torque at each wheel [Nm], >= 0 (its magnitude: it opposes the
        wheel's rotation), from a profile's ``brake_torque_*_nm``. Decoded and carried, not
        yet used: eq. 4 takes the brake torque from ``brake_pressure_bar`` x the gains."""
        self.brake_torque_fr_nm = 0.0
        self.brake_torque_rl_nm = 0.0
        self.brake_torque_rr_nm = 0.0
        self.gnss_speed_mps = 0.0
        """Ground speed over the ground from GNSS [m/s] (optional: the rolling radius)."""
        self.yaw_rate_valid = True
        self.ax_valid = True
        self.ay_valid = True
        self.steering_valid = True
        self.wheel_speed_valid = True
        self.torque_valid = True
        """The torque signals of the configured source on every driven axle (per wheel, per
        axle, or engine torque and gear)."""
        self.brake_valid = True
        self.brake_pressure_valid = False
        """The brake pressure is there and fresh (False when the profile has none)."""
        self.brake_torque_valid = False
        """The four brake torques are there and fresh (False when the profile has none)."""
        self.gnss_speed_valid = False
        """The GNSS speed is there, fresh and with a valid fix."""
        # The samples' own times [s] on the step clock (the CAN layer fills them from the
        # frames' time stamps; NaN: unknown, taken as the step's time). The ``kalman``
        # method extrapolates to the step's time by their age, aligns the torque with the
        # chassis signals by them, and updates a filter only on a sample whose time moved.
        self.yaw_rate_t_s = math.nan
        self.ay_t_s = math.nan
        self.wheel_speed_t_s = math.nan
        """Of the front left wheel's speed (the wheel speeds come in one message)."""
        self.torque_t_s = math.nan
        """Of the first torque input of the source: the front left wheel's (the rear left's on
        a rear-wheel-drive car), the front axle's (the rear's), or the engine torque."""
