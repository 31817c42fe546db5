"""The simulation loop: driver, powertrain and vehicle model at a fixed step, recorded.

Each step (``step_s``, 1 ms by default) the driver reads the state and sets pedal, brake and
steering; the powertrain turns the pedal into wheel torques; the vehicle model advances one
RK4 step. The record holds, per step, the forces at the step's start state and what the
sensors will need (:mod:`tireforce.sim.sensors`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tireforce.params import VehicleParams
from tireforce.sim.drivers import SpeedController, YawRateController
from tireforce.sim.model import (
    PHI,
    PSI,
    THETA,
    VX,
    VY,
    W1,
    W2,
    W3,
    W4,
    Forces,
    Inputs,
    R,
    SimVehicleParams,
    VehicleModel,
)
from tireforce.sim.powertrain import Powertrain, PowertrainParams, is_electric
from tireforce.sim.scenarios import Scenario

FloatArray = npt.NDArray[np.float64]

UNDERSTEER_SPM2 = 0.0025
"""The driver's feedforward understeer gradient [rad s^2/m] (about 1.4 deg/g)."""
BRAKE_DEADBAND_N = 300.0
"""The driver brakes only for a deceleration force this much beyond engine braking."""

RECORD_FIELDS = (
    "vx", "vy", "r", "phi", "theta", "psi", "f_x", "f_y", "f_z",
    "steering_wheel_rad", "road_wheel_rad", "w1", "w2", "w3", "w4",
    "torque_fl", "torque_fr", "engine_delivered", "engine_reported", "gear", "brake_bar",
    "fx_w1", "fx_w2", "fx_w3", "fx_w4", "fy_w1", "fy_w2", "fy_w3", "fy_w4",
    "fz1", "fz2", "fz3", "fz4", "bank_rad", "grade_rad", "torque_rl", "torque_rr",
    "axle_torque_front", "axle_torque_rear",
)
"""Per step: states, specific force in road axes (f = a - g) [m/s^2], steering [rad], wheel
speeds [rad/s], wheel torques [Nm], engine torque delivered and as the engine reports it
[Nm], gear, brake pressure [bar], tire forces in the wheel frames [N], road angles [rad],
the rear wheels' hub torques and each axle's motor torque at the wheels as reported [Nm]."""


@dataclass(frozen=True)
class Record:
    step_s: float
    t_s: FloatArray
    data: dict[str, FloatArray]
    front_share: float = 1.0
    """The drive torque's share on the front axle (1: front-, 0: rear-wheel drive)."""
    electric: bool = False
    """Driven by motors (:func:`tireforce.sim.powertrain.is_electric`)."""


def run_dynamics(sc: Scenario, vehicle: VehicleParams, sim: SimVehicleParams,
                 powertrain: PowertrainParams, step_s: float = 1e-3) -> Record:
    """Simulate ``sc`` from its initial speed; the record has one row per step."""
    model = VehicleModel(vehicle, sim)
    n = round(sc.duration_s / step_s) + 1
    s = model.initial_state(sc.initial_speed_mps)
    re_front = 0.5 * (vehicle.rolling_radius_m.fl + vehicle.rolling_radius_m.fr)
    pt = Powertrain(powertrain, sc.initial_speed_mps / re_front)
    rolling_n = vehicle.mass_kg * 9.80665 * vehicle.rolling_resistance_offset_m / re_front
    speed_ctl = SpeedController(vehicle.mass_kg,
                                0.5 * vehicle.air_density_kgpm3 * vehicle.drag_area_m2,
                                rolling_n)
    yaw_ctl = YawRateController(vehicle.wheelbase_m, UNDERSTEER_SPM2)
    brake_gain = 2.0 * (sim.brake_gain_front_nmpbar + sim.brake_gain_rear_nmpbar)
    drive = vehicle.drive
    q = drive.front_share  # the drive torque's share on the front axle
    u = Inputs(mu=sc.mu, locked=sc.differential == "locked", front_share=q,
               split_left_rear=drive.split_left if drive.torque_source == "axle" else 0.5)
    out = Forces()
    rows = np.zeros((n, len(RECORD_FIELDS)))
    ratio_sw = vehicle.steering_ratio
    # Start with the engine already giving what the first targets need (no launch transient).
    if sc.speed_mps is not None:
        start_nm = speed_ctl.force_n(0.0, sc.initial_speed_mps, 0.0,
                                     sc.initial_speed_mps) * re_front / pt.ratio()
    elif sc.engine_torque_nm is not None:
        start_nm = sc.engine_torque_nm(0.0)
    else:
        raise ValueError(f"scenario {sc.name}: neither a speed target nor an engine torque")
    pt.settle(start_nm)
    for k in range(n):
        t = k * step_s
        v = s[VX]
        brake_bar = 0.0
        if sc.speed_mps is not None:
            force = speed_ctl.force_n(step_s, sc.speed_mps(t), sc.speed_mps.rate(t), v)
            command = force * re_front / pt.ratio()
            engine_min_n = powertrain.min_torque_nm * pt.ratio() / re_front
            if force < engine_min_n - BRAKE_DEADBAND_N:
                brake_bar = (engine_min_n - BRAKE_DEADBAND_N - force) * re_front / brake_gain
        else:
            command = sc.engine_torque_nm(t)  # type: ignore[misc]  # checked above
        if sc.neutral_from_s is not None and t >= sc.neutral_from_s:
            pt.neutral = True  # free rolling: the clutch open, no torque, no engine inertia
            command = 0.0
        pt.update(step_s, command, 0.5 * (s[W1] + s[W2]))
        u.axle_torque_nm = pt.axle_torque_nm
        # An axle torque (a motor per axle) goes through the car's own differential: the
        # scenario's torque vectoring is the paper's hubs' (measured per wheel, or the engine's
        # even split, wrong by design), which one axle torque cannot describe.
        u.split_left = drive.split_left if drive.torque_source == "axle" else (
            sc.split_left if sc.differential == "split" else 0.5)
        u.driveline_inertia_kgm2 = pt.driveline_inertia_kgm2()
        if sc.steering_wheel_deg is not None:
            # open loop: linear over the step, so that the step size does not delay it
            u.road_wheel_angle_rad = math.radians(sc.steering_wheel_deg(t)) / ratio_sw
            u.road_wheel_rate_radps = (math.radians(sc.steering_wheel_deg(t + step_s))
                                       / ratio_sw - u.road_wheel_angle_rad) / step_s
        elif sc.curvature_pm is not None:
            u.road_wheel_angle_rad = yaw_ctl.road_wheel_angle_rad(
                step_s, v * sc.curvature_pm(t), s[R], v)
        u.brake_pressure_bar = brake_bar
        u.bank_rad = math.radians(sc.bank_deg(t))
        u.grade_rad = math.radians(sc.grade_deg(t))
        reported_axle_nm = 0.0 if pt.neutral else pt.reported_torque_nm * pt.ratio()
        state = s
        s = model.step(s, u, step_s, out)
        f = out.specific_force
        rows[k] = (
            state[VX], state[VY], state[R], state[PHI], state[THETA], state[PSI],
            f[0], f[1], f[2], u.road_wheel_angle_rad * ratio_sw, out.road_wheel_angle_rad,
            state[W1], state[W2], state[W3], state[W4],
            out.torque_nm[0], out.torque_nm[1], pt.delivered_nm, pt.reported_torque_nm,
            pt.gear_signal(), brake_bar, *out.fx_w, *out.fy_w, *out.fz, u.bank_rad, u.grade_rad,
            out.torque_nm[2], out.torque_nm[3],
            q * reported_axle_nm, (1.0 - q) * reported_axle_nm,
        )
    t_s: FloatArray = np.arange(n, dtype=np.float64) * step_s
    return Record(step_s, t_s, {name: rows[:, i].copy() for i, name in enumerate(RECORD_FIELDS)},
                  front_share=q, electric=is_electric(drive.torque_source, drive.layout))
