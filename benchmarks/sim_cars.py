"""What the simulator's cars and tyres do: the figures of docs/explanation/simulator.md.

Run on demand (about a minute); prints per car (top-level configuration) its steady-state
roll gradient from the simulator (6 s settled in a corner at 20 m/s) beside the vehicle
file's K = m h' / (c_f + c_r - m g h'), and per car, tyre and lateral scenario: the peak
|ay| and its RMS, the roll angle's lag behind ay (cross-correlation,
``validation/metrics.py``), its peak over the steady-state roll K ay's peak, and the RMS of
phi - K ay relative to the RMS of phi (how far the paper's steady-state roll is off). Not a
test.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from tireforce.config import load_config
from tireforce.params import GRAVITY_MPS2, VehicleParams
from tireforce.sim import LIBRARY, TIRES
from tireforce.sim.model import PHI, Forces, Inputs, VehicleModel, sim_vehicle_params
from tireforce.sim.powertrain import PowertrainParams
from tireforce.sim.run import run_dynamics
from tireforce.validation.metrics import estimate_lag_s

REPO = Path(__file__).resolve().parent.parent
CARS = (REPO / "config" / "tireforce.yaml", REPO / "config" / "compact_soft.yaml")
SCENARIOS = ("lane_change", "lane_change_20", "damped_sine", "fast_damped_sine",
             "cruise_small_steering", "steady_circle")


def steady_roll_gradient_degpg(vehicle: VehicleParams) -> float:
    model = VehicleModel(vehicle, sim_vehicle_params(vehicle))
    s = model.initial_state(20.0)
    u = Inputs(road_wheel_angle_rad=math.radians(1.5), axle_torque_nm=150.0)
    out = Forces()
    for _ in range(6000):
        s = model.step(s, u, 1e-3, out)
    return math.degrees(s[PHI]) / out.specific_force[1] * GRAVITY_MPS2


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, action="append",
                        help="a car's top-level configuration (repeatable; default: the "
                             "reference car and the soft compact)")
    parser.add_argument("--scenario", action="append", choices=list(LIBRARY),
                        help="a scenario (repeatable; default: " + ", ".join(SCENARIOS) + ")")
    args = parser.parse_args()
    for path in args.config or CARS:
        config = load_config(path)
        v = config.vehicle
        k = v.mass_kg * v.cog_above_roll_axis_m / v.roll_stiffness_net_nmprad
        print(f"{path.name}: {v.name}, roll gradient K {math.degrees(k * GRAVITY_MPS2):.2f} "
              f"deg/g (file), {steady_roll_gradient_degpg(v):.2f} deg/g (simulated)")
        print(f"  {'tyre':<20}{'scenario':<24}{'max|ay| [m/s^2]':>16}{'RMS ay':>8}"
              f"{'roll lag [ms]':>15}{'peak phi / K ay':>17}{'RMS(phi - K ay)':>17}")
        for tire in TIRES:
            sim = sim_vehicle_params(v, TIRES[tire])
            for name in args.scenario or SCENARIOS:
                rec = run_dynamics(LIBRARY[name], v, sim, PowertrainParams())
                phi, ay = rec.data["phi"][::10], rec.data["f_y"][::10]
                lag = estimate_lag_s(phi, ay, np.ones(phi.size, dtype=bool), 0.01)
                peak = float(np.max(np.abs(phi))) / float(np.max(np.abs(k * ay)))
                off = float(np.sqrt(np.mean((phi - k * ay) ** 2) / np.mean(phi**2)))
                rms_ay = float(np.sqrt(np.mean(ay**2)))
                print(f"  {tire:<20}{name:<24}{float(np.max(np.abs(ay))):>16.2f}{rms_ay:>8.2f}"
                      f"{1000 * lag:>15.0f}{peak:>17.3f}{100 * off:>15.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
