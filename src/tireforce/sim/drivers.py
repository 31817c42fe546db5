"""The simulated driver: a speed controller on the pedal and a yaw-rate follower on the wheel.

Both are PI controllers with feedforward, evaluated once per integration step:

* speed: drive force ``F = m (dv_target/dt + k_p (v_target - v)) + drag + rolling resistance
  + k_i integral(v_target - v)``, turned into an engine torque command through the current
  total ratio and the rolling radius;
* yaw rate: road-wheel angle ``delta = (L + K_us v^2) r_target / v + k_p (r_target - r)
  + k_i integral(r_target - r)`` (kinematic angle plus understeer as feedforward), times the
  steering ratio at the steering wheel.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class SpeedController:
    mass_kg: float
    drag_coef_kgpm: float
    """0.5 rho CdA."""
    rolling_n: float
    """Rolling resistance of the car [N] (sum of Fz e / Re)."""
    k_p_1ps: float = 1.5
    k_i_1ps2: float = 0.3
    integral_mps_s: float = 0.0

    def force_n(self, dt_s: float, v_target_mps: float, dv_target_mps2: float,
                v_mps: float) -> float:
        err = v_target_mps - v_mps
        self.integral_mps_s += err * dt_s
        return (self.mass_kg * (dv_target_mps2 + self.k_p_1ps * err
                                + self.k_i_1ps2 * self.integral_mps_s)
                + self.drag_coef_kgpm * v_mps * abs(v_mps) + self.rolling_n)


@dataclass
class YawRateController:
    wheelbase_m: float
    understeer_spm2: float
    """K_us of the car [rad s^2/m] (road-wheel angle per lateral acceleration, per v^2/R)."""
    k_p_s: float = 0.05
    k_i: float = 0.4
    integral_rad: float = 0.0

    def road_wheel_angle_rad(self, dt_s: float, r_target_radps: float, r_radps: float,
                             v_mps: float) -> float:
        err = r_target_radps - r_radps
        self.integral_rad += err * dt_s
        v = max(v_mps, 1.0)
        feedforward = (self.wheelbase_m + self.understeer_spm2 * v * v) * r_target_radps / v
        return feedforward + self.k_p_s * err + self.k_i * self.integral_rad
