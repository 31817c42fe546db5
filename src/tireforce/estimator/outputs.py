"""The estimator's outputs: one object, made once, filled in place by every step.

Forces in N, ISO 8855 axes; the front wheels' Fx, Fy in the wheel frame (rotated by the
road-wheel angle). Every group of outputs has a validity bit in ``valid``; every input a
health bit in ``input_health`` (set = that input was missing, invalid or non-finite at this
step). An output whose bit is clear holds its last value: it is not to be used.
"""

from __future__ import annotations

# Modes of the planar estimator (``mode``).
MODE_STRAIGHT = 0
"""Straight driving: only Y1 is used, FyF = FyR = 0 by assumption, FxR estimated alone."""
MODE_COMBINED = 1
"""Combined longitudinal and lateral: all three rows of eq. 12-15."""
MODE_TO_COMBINED = 2
"""Just switched to combined: the combined RLS restarted from the straight output and is
warming up (the axle forces are flagged invalid until it has), or the output is blending
back to it after a reversed switch to straight."""
MODE_TO_STRAIGHT = 3
"""Switching to straight driving: both run, the output blends to FyF = FyR = 0."""
MODE_NAMES = ("straight", "combined", "to_combined", "to_straight")

# Validity bits (``valid``): set = the group is valid at this step.
VALID_FX_FRONT = 1 << 0
"""Fx1, Fx2 and FxF = Fx1 + Fx2: eq. 4 on a driven front axle; on a rear-wheel-drive car
FxF from the planar balance (the RLS's third parameter, or eq. 5) with Fx1 = Fx2 = FxF / 2
(an undriven axle's wheels share its force evenly). Needs the torque, wheel speeds, ax,
ay, no braking (or the brake torque) and regular timing."""
VALID_FY_AXLE = 1 << 1
"""FyF, FyR (eq. 12-15): needs ax, ay, yaw rate, steering, wheel speeds, no braking (or the
brake torque) and regular timing."""
VALID_FX_REAR = 1 << 2
"""FxR = Fx3 + Fx4: from the planar balance (eq. 12-15) on a front-wheel-drive car, the
sum of eq. 4's Fx3, Fx4 where the rear axle is driven."""
VALID_FZ = 1 << 3
"""Fz1..Fz4 (eq. 1-3): needs ax, ay."""
VALID_FY_WHEEL = 1 << 4
"""Fy1, Fy2 from eq. 8: approximate by construction (see FLAG_FY_WHEEL_APPROXIMATE)."""
VALID_FX_REAR_WHEELS = 1 << 5
"""Fx3, Fx4 (eq. 4 on a driven rear axle: rear- and all-wheel drive). A front-wheel-drive
car never sets it: its rear axle's force is FxR, an axle sum from the balance."""
FLAG_DEGRADED_NO_TORQUE = 1 << 6
"""With VALID_FY_AXLE: no healthy torque signal, so FyF, FyR come from the degraded mode (front
drive force from the longitudinal balance, free-rolling rear wheels, even split); Fx1, Fx2
and FxR are then assumed, not estimated, and flagged invalid."""
FLAG_FY_WHEEL_APPROXIMATE = 1 << 7
"""Always set with VALID_FY_WHEEL: eq. 8 overestimates the left/right difference."""
VALID_ALL = VALID_FX_FRONT | VALID_FY_AXLE | VALID_FX_REAR | VALID_FZ | VALID_FY_WHEEL
"""The groups every drive layout has; a car with a driven rear axle adds VALID_FX_REAR_WHEELS."""
FORCES: tuple[tuple[str, str, int], ...] = (
    ("fx_fl", "Fx1", VALID_FX_FRONT),
    ("fx_fr", "Fx2", VALID_FX_FRONT),
    ("fy_front", "FyF", VALID_FY_AXLE),
    ("fy_rear", "FyR", VALID_FY_AXLE),
    ("fx_rear", "FxR", VALID_FX_REAR),
    ("fz_fl", "Fz1", VALID_FZ),
    ("fz_fr", "Fz2", VALID_FZ),
    ("fz_rl", "Fz3", VALID_FZ),
    ("fz_rr", "Fz4", VALID_FZ),
    ("fy_fl", "Fy1", VALID_FY_WHEEL),
    ("fy_fr", "Fy2", VALID_FY_WHEEL),
    ("fx_rl", "Fx3", VALID_FX_REAR_WHEELS),
    ("fx_rr", "Fx4", VALID_FX_REAR_WHEELS),
    ("fx_front", "FxF", VALID_FX_FRONT),
)
"""(column, paper's symbol, validity bit) of every force output."""
FORCE_STDS: dict[str, str] = {
    "fx_fl": "std_fx_fl_n",
    "fx_fr": "std_fx_fr_n",
    "fy_front": "std_fy_front_n",
    "fy_rear": "std_fy_rear_n",
    "fx_rear": "std_fx_rear_n",
    "fx_rl": "std_fx_rl_n",
    "fx_rr": "std_fx_rr_n",
    "fx_front": "std_fx_front_n",
}
"""Force column -> the attribute holding its published standard deviation [N] (the RLS
estimates; the other forces publish none)."""


# Input health bits (``input_health``): set = bad at this step.
HEALTH_YAW_RATE = 1 << 0
"""The yaw rate: flagged invalid by its sender or the CAN layer (missing, timed out, stuck,
faulty), not finite, or implausible (|r| > 5 rad/s, or its rate)."""
HEALTH_AX = 1 << 1
"""ax: as the yaw rate (implausible: |ax| > 30 m/s^2)."""
HEALTH_AY = 1 << 2
"""ay: as the yaw rate (implausible: |ay| > 30 m/s^2)."""
HEALTH_STEERING = 1 << 3
"""The steering-wheel angle: as the yaw rate (implausible: beyond the vehicle's
max_steering_wheel_angle_rad, or its rate)."""
HEALTH_WHEEL_SPEED = 1 << 4
"""The wheel speeds: as the yaw rate (implausible: |omega| > 500 rad/s, or a front wheel's
rate)."""
HEALTH_TORQUE = 1 << 5
"""The drive torque this step uses (delayed by torque_delay_s, so a dropout and its end
show that much later, together with the outputs they affect): as the yaw rate
(implausible: |wheel torque| > 20 kNm, |engine torque| > 3 kNm, a gear the vehicle does not
have)."""
HEALTH_BRAKE = 1 << 6
"""Brake signal missing or invalid (treated as braking: the affected outputs are invalid)."""
HEALTH_BRAKING = 1 << 7
"""Friction brakes applied (the brake switch): not a fault. Without the brake torque
(ADAPT_BRAKE_TORQUE clear) eq. 4 and the planar balance do not hold and their outputs are
invalid; with it they are estimated."""
HEALTH_TIMING = 1 << 8
"""The time since the previous step was not in (0, 2.5] sample times: no derivatives."""
HEALTH_FRAME_REJECTED = 1 << 9
"""Set by the CAN layer: an input frame was rejected (checksum, counter, length, range)
since the previous step."""
# Adaptation bits (``adapt``): set = the estimator uses its own estimate of that vehicle
# parameter at this step (clear: the configured value).
ADAPT_MASS = 1 << 0
"""m (and Iz, scaled with it) from the online mass estimate."""
ADAPT_LOAD_POSITION = 1 << 1
"""lf, lr (and Iz) from the estimated position of the load."""
ADAPT_RADIUS_FRONT = 1 << 2
"""Re of the front wheels from the GNSS speed."""
ADAPT_RADIUS_REAR = 1 << 3
"""Re of the rear wheels from the GNSS speed."""
ADAPT_BRAKE_TORQUE = 1 << 4
"""The friction brakes' torque (brake pressure x gain) entered eq. 4 at this step, and the
rear brake force FxR as its known part."""

HEALTH_BUS_FAULT = 1 << 10
"""Set by the live daemon: the bus had a fault since the previous step (an error frame,
bus-off, the bus down or being reopened, or input frames dropped by a full receive queue);
every output of that step is flagged invalid."""
HEALTH_OTHER_SENDER = 1 << 11
"""Set by the live daemon: frames with the estimate frames' IDs that this daemon did not
send were on the bus since the previous step (another tireforce, or another node, sends
them: a receiver cannot tell whose estimates it has). The outputs themselves are not
affected."""
HEALTH_CROSS_CHECK = 1 << 12
"""A physical cross-check failed at this step (:mod:`tireforce.estimator.plausibility`): a
wheel torque no tyre can take, wheel speeds that disagree with each other, the yaw rate, ay
or the GNSS speed (with their own bits set too), or an output beyond what the tyres can give
(mu_max Fz with a margin) or a negative vertical load (that output's VALID bit cleared)."""


class EstimatorOutputs:
    __slots__ = (
        "adapt",
        "ay_corrected_mps2",
        "cog_to_front_axle_m",
        "fx_fl_n",
        "fx_fr_n",
        "fx_front_n",
        "fx_rear_n",
        "fx_rl_n",
        "fx_rr_n",
        "fy_fl_n",
        "fy_fr_n",
        "fy_front_n",
        "fy_rear_n",
        "fz_fl_n",
        "fz_fr_n",
        "fz_rl_n",
        "fz_rr_n",
        "input_health",
        "mass_kg",
        "mode",
        "road_wheel_angle_rad",
        "roll_angle_rad",
        "rolling_radius_front_m",
        "rolling_radius_rear_m",
        "speed_mps",
        "std_cog_to_front_axle_m",
        "std_fx_fl_n",
        "std_fx_fr_n",
        "std_fx_front_n",
        "std_fx_rear_n",
        "std_fx_rl_n",
        "std_fx_rr_n",
        "std_fy_front_n",
        "std_fy_rear_n",
        "std_mass_kg",
        "std_rolling_radius_front_m",
        "std_rolling_radius_rear_m",
        "steps",
        "t_s",
        "timing_faults",
        "valid",
        "yaw_inertia_kgm2",
    )

    def __init__(self) -> None:
        self.t_s = 0.0
        """Time of the step that filled these outputs [s]."""
        self.fx_fl_n = 0.0
        """Fx1, front left longitudinal force (eq. 4)."""
        self.fx_fr_n = 0.0
        """Fx2, front right longitudinal force (eq. 4)."""
        self.fx_rl_n = 0.0
        """Fx3, rear left longitudinal force (eq. 4 on a driven rear axle)."""
        self.fx_rr_n = 0.0
        """Fx4, rear right longitudinal force (eq. 4 on a driven rear axle)."""
        self.fx_front_n = 0.0
        """FxF = Fx1 + Fx2, front axle longitudinal force (in the wheel frame)."""
        self.fy_front_n = 0.0
        """FyF = Fy1 + Fy2, front axle lateral force."""
        self.fy_rear_n = 0.0
        """FyR = Fy3 + Fy4, rear axle lateral force."""
        self.fx_rear_n = 0.0
        """FxR = Fx3 + Fx4, rear axle longitudinal force (collects the model's errors)."""
        self.fz_fl_n = 0.0
        """Fz1..Fz4, vertical forces (eq. 1-3, steady-state load transfer)."""
        self.fz_fr_n = 0.0
        self.fz_rl_n = 0.0
        self.fz_rr_n = 0.0
        self.fy_fl_n = 0.0
        """Fy1, Fy2 from eq. 8 (approximate)."""
        self.fy_fr_n = 0.0
        self.std_fx_fl_n = 0.0
        """Standard deviations of the RLS estimates [N]."""
        self.std_fx_fr_n = 0.0
        self.std_fy_front_n = 0.0
        self.std_fy_rear_n = 0.0
        self.std_fx_rear_n = 0.0
        self.std_fx_rl_n = 0.0
        self.std_fx_rr_n = 0.0
        self.std_fx_front_n = 0.0
        self.mode = MODE_STRAIGHT
        self.valid = 0
        """Validity bits VALID_*, plus FLAG_FY_WHEEL_APPROXIMATE."""
        self.input_health = 0
        """Input health bits HEALTH_* (set = bad)."""
        self.ay_corrected_mps2 = 0.0
        """Lateral acceleration with the steady-state roll angle's gravity removed."""
        self.roll_angle_rad = 0.0
        """Steady-state roll angle, positive = right side down (ISO 8855, about +x)."""
        self.road_wheel_angle_rad = 0.0
        """delta = steering-wheel angle / steering ratio."""
        self.speed_mps = 0.0
        """vx from the non-driven (rear) wheel speeds, used for drag (eq. 16)."""
        self.steps = 0.0
        """Steps run since the estimator was made (a float: counting with an int past 256
        would allocate a new one every step)."""
        self.timing_faults = 0
        """Steps whose time since the previous step was out of range."""
        self.mass_kg = 0.0
        """m the estimator used at this step [kg]: the online estimate when ADAPT_MASS is
        set in ``adapt``, else the configured one."""
        self.std_mass_kg = 0.0
        """Standard deviation of the online mass estimate [kg] (0: configured value used)."""
        self.cog_to_front_axle_m = 0.0
        """lf the estimator used [m] (ADAPT_LOAD_POSITION: estimated)."""
        self.std_cog_to_front_axle_m = 0.0
        """Standard deviation of the estimated lf [m]."""
        self.yaw_inertia_kgm2 = 0.0
        """Iz the estimator used [kg m^2] (scaled with the estimated m and lf when adapted)."""
        self.rolling_radius_front_m = 0.0
        """Effective rolling radius of the front wheels the estimator used [m]
        (ADAPT_RADIUS_FRONT: from the GNSS speed)."""
        self.rolling_radius_rear_m = 0.0
        """The same of the rear wheels [m] (ADAPT_RADIUS_REAR)."""
        self.std_rolling_radius_front_m = 0.0
        """Standard deviations of the estimated rolling radii [m]."""
        self.std_rolling_radius_rear_m = 0.0
        self.adapt = 0
        """Adaptation bits ADAPT_*: which estimated vehicle parameters are in use."""
