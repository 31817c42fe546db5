"""The reference vehicle simulator: true tire forces, and the CAN frames a car would send.

``simulate(name, config, seed, noise=..., tire=...)`` runs a scenario of
:mod:`tireforce.sim.scenarios` with the vehicle of ``config`` (the true one: validation may
configure the estimator with a wrong one; the ABS converts the wheel speeds to km/h with the
profile's conversion radius ``radius_m``, not the true rolling radius, as a real ABS does)
on a tyre set of :mod:`tireforce.sim.tire_sets`, and returns the frames of the DBC of
``config``'s profile (the reference car's ``dbc/tireforce_inputs.dbc``, or any car's
through its profile: :mod:`.profile_frames`) with a sensor-noise
preset of :mod:`tireforce.sim.noise`, and the true forces at 100 Hz on the frames' time base.
Deterministic for a seed: the noise is the only random part. It is :func:`drive` (the
dynamics and the truth, which the noise and the seed do not change) followed by
:func:`drive_frames` (the sensors), which a caller may run several times on one drive.

Modules: :mod:`.tire` (Magic Formula), :mod:`.tire_sets` (the named tyres), :mod:`.model`
(the two-track model with roll and pitch, RK4), :mod:`.powertrain` (engine, gears,
differential, the engine's torque estimate), :mod:`.drivers`, :mod:`.scenarios`, :mod:`.run`
(the loop), :mod:`.noise` (the presets), :mod:`.sensors` (the frames).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tireforce.can.profile import Profile, load_profile
from tireforce.config import ConfigError, ConfigProblem
from tireforce.estimator.outputs import VALID_ALL, VALID_FX_REAR_WHEELS
from tireforce.logs.frames import LogFrame
from tireforce.logs.writer import CandumpWriter
from tireforce.params import TireforceConfig, VehicleParams
from tireforce.replay import CSV_COLUMNS
from tireforce.sim.model import sim_vehicle_params
from tireforce.sim.noise import DEFAULT_NOISE, NOISE_PRESETS, NoisePreset
from tireforce.sim.powertrain import PowertrainParams, electric_params, is_electric
from tireforce.sim.profile_frames import check_profile, profile_frames
from tireforce.sim.run import Record, run_dynamics
from tireforce.sim.scenarios import LIBRARY, SCENARIOS, Scenario
from tireforce.sim.sensors import CHANNEL, CHASSIS_LATENCY_S, sensor_frames
from tireforce.sim.tire import TireParams
from tireforce.sim.tire_sets import DEFAULT_TIRE, TIRES

__all__ = ["DEFAULT_NOISE", "DEFAULT_TIRE", "LIBRARY", "NOISE_PRESETS", "SCENARIOS", "TIRES",
           "Drive", "Scenario", "SimResult", "drive", "drive_frames", "simulate", "write_log",
           "write_truth_csv"]

FloatArray = npt.NDArray[np.float64]

REFERENCE_MESSAGES = frozenset({"IMU_DATA", "WHEEL_SPEEDS", "STEERING", "DRIVE_TORQUE", "ENGINE",
                                "BRAKE", "GNSS_SPEED", "DRIVE_TORQUE_REAR", "MOTOR_TORQUE"})
"""The reference car's messages (dbc/tireforce_inputs.dbc): a DBC with all of them is sent
by :func:`tireforce.sim.sensors.sensor_frames`, every message of it."""
TRUTH_RATE_HZ = 100.0
SIM_STEP_S = 1e-3
"""RK4 step; halving it changes the forces by far less than 0.1 % (tests/test_sim.py)."""


@dataclass(frozen=True)
class Drive:
    """One scenario driven by one car on one tyre: what the sensor noise and the seed do
    not change."""

    scenario: str
    description: str
    tire: TireParams
    truth_t_s: FloatArray
    """Times of the truth rows [s] (100 Hz), on the frames' time base."""
    truth: dict[str, FloatArray]
    """True forces [N] by the replay CSV's force column names."""
    record: Record
    """The simulation at every integration step (physical time, no latency)."""


@dataclass(frozen=True)
class SimResult:
    scenario: str
    description: str
    frames: list[LogFrame]
    """Every frame of the profile's DBC as the car sends them, in time order."""
    truth_t_s: FloatArray
    """Times of the truth rows [s] (100 Hz), on the frames' time base."""
    truth: dict[str, FloatArray]
    """True forces [N] by TRUTH_COLUMNS (the replay CSV's force column names)."""
    record: Record
    """The simulation at every integration step (physical time, no latency)."""


def noise_preset(noise: NoisePreset | str) -> NoisePreset:
    """A preset or its name in :data:`NOISE_PRESETS` (KeyError naming them all)."""
    if isinstance(noise, NoisePreset):
        return noise
    if noise not in NOISE_PRESETS:
        raise KeyError(f"unknown noise preset {noise!r} (one of {', '.join(NOISE_PRESETS)})")
    return NOISE_PRESETS[noise]


def tire_params(tire: TireParams | str) -> TireParams:
    """A tyre set or its name in :data:`TIRES` (KeyError naming them all)."""
    if isinstance(tire, TireParams):
        return tire
    if tire not in TIRES:
        raise KeyError(f"unknown tyre {tire!r} (one of {', '.join(TIRES)})")
    return TIRES[tire]


def simulate(name: str, config: TireforceConfig, seed: int = 0,
             step_s: float = SIM_STEP_S, noise: NoisePreset | str = DEFAULT_NOISE,
             tire: TireParams | str = DEFAULT_TIRE) -> SimResult:
    """Simulate scenario ``name`` for ``config``'s vehicle (the true one) on ``tire`` with
    the sensor noise of ``noise`` (``"none"``: the exact values, quantised by the DBC only).

    :raises KeyError: an unknown scenario, noise preset or tyre name.
    :raises ConfigError: ``config`` has no profile, or its profile maps an input the
        simulator has no truth for (:mod:`tireforce.sim.profile_frames`).
    """
    preset = noise_preset(noise)
    d = drive(name, config, tire, step_s)
    return SimResult(scenario=d.scenario, description=d.description,
                     frames=drive_frames(d, config, seed, preset), truth_t_s=d.truth_t_s,
                     truth=d.truth, record=d.record)


def drive(name: str, config: TireforceConfig, tire: TireParams | str = DEFAULT_TIRE,
          step_s: float = SIM_STEP_S) -> Drive:
    """The dynamics of scenario ``name`` for ``config``'s vehicle on ``tire``, and the truth.

    :raises KeyError: an unknown scenario or tyre name.
    :raises ConfigError: as :func:`simulate` (checked first: no minutes of simulation for
        frames that cannot be sent).
    """
    sc = LIBRARY[name]
    params = tire_params(tire)
    _sensor_setup(config)
    vehicle = config.vehicle
    drive_ = vehicle.drive
    powertrain = (electric_params() if is_electric(drive_.torque_source, drive_.layout)
                  else PowertrainParams())
    rec = run_dynamics(sc, vehicle, sim_vehicle_params(vehicle, params), powertrain, step_s)
    every = round(1.0 / (TRUTH_RATE_HZ * step_s))
    idx = np.arange(0, len(rec.t_s), every)
    d = rec.data
    truth = {
        "fx_fl": d["fx_w1"], "fx_fr": d["fx_w2"], "fy_front": d["fy_w1"] + d["fy_w2"],
        "fy_rear": d["fy_w3"] + d["fy_w4"], "fx_rear": d["fx_w3"] + d["fx_w4"],
        "fz_fl": d["fz1"], "fz_fr": d["fz2"], "fz_rl": d["fz3"], "fz_rr": d["fz4"],
        "fy_fl": d["fy_w1"], "fy_fr": d["fy_w2"], "fx_rl": d["fx_w3"], "fx_rr": d["fx_w4"],
        "fx_front": d["fx_w1"] + d["fx_w2"],
    }
    return Drive(scenario=name, description=sc.description, tire=params,
                 truth_t_s=rec.t_s[idx] + CHASSIS_LATENCY_S,
                 truth={c: x[idx].copy() for c, x in truth.items()}, record=rec)


def drive_frames(d: Drive, config: TireforceConfig, seed: int,
                 noise: NoisePreset | str = DEFAULT_NOISE) -> list[LogFrame]:
    """The frames the car of ``config`` sends over the drive ``d`` (made with the same
    ``config``), with the sensor noise of ``noise`` drawn from ``seed``: the reference
    car's DBC by its own sender, any other car's through its profile
    (:mod:`tireforce.sim.profile_frames`)."""
    profile, reference, radii = _sensor_setup(config)
    if reference:
        return sensor_frames(d.record, profile.database, radii, seed, noise_preset(noise))
    return profile_frames(d.record, profile, radii, seed, noise_preset(noise))


def _sensor_setup(config: TireforceConfig) -> tuple[Profile, bool, tuple[float, ...]]:
    """The profile of ``config``, whether its DBC is the reference car's (every message of
    dbc/tireforce_inputs.dbc: sent by :func:`sensor_frames`), and the ABS's conversion
    radii; a ConfigError without a profile or with inputs the simulator cannot produce."""
    vehicle = config.vehicle
    if config.profile_path is None:
        raise ConfigError([ConfigProblem(str(config.path), "profile", "missing",
                                         "the simulator sends the frames of the profile's DBC")])
    profile = load_profile(config.profile_path, vehicle)
    names = {m.name for m in profile.database.messages}
    reference = names >= REFERENCE_MESSAGES
    if not reference:
        check_profile(profile)
    return profile, reference, abs_conversion_radii_m(profile, vehicle)


def abs_conversion_radii_m(profile: Profile, vehicle: VehicleParams) -> tuple[float, ...]:
    """The radius the simulated ABS converts each wheel's omega to km/h with (fl, fr, rl,
    rr): the profile's ``radius_m`` of that wheel speed, the one its receiver divides by, so
    that the omega reaching the estimator is the true wheel speed whatever rolling radius
    the estimator believes; the vehicle's (the true car's) where the profile has none."""
    radii: list[float] = []
    for wheel in ("fl", "fr", "rl", "rr"):
        mapping = profile.inputs.get(f"wheel_speed_{wheel}_radps")
        radius = mapping.radius_m if mapping is not None else None
        radii.append(radius if radius is not None else getattr(vehicle.rolling_radius_m, wheel))
    return tuple(radii)


def write_log(result: SimResult, path: Path) -> None:
    """The frames as a candump ``-L`` log (python-can's writer), each on its channel (a
    profile's buses), a frame over 8 bytes as CAN FD."""
    writer = CandumpWriter(path, CHANNEL)
    try:
        writer.write_frames(result.frames)
    finally:
        writer.close()


def write_truth_csv(result: SimResult, path: Path) -> None:
    """The truth with the replay CSV's columns: forces true, ``valid`` all set,
    ``input_health`` 0; ``mode`` and the ``std_*`` columns, which have no true value, empty."""
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(CSV_COLUMNS)
        for k, t in enumerate(result.truth_t_s):
            row: list[str] = []
            for c in CSV_COLUMNS:
                if c == "t":
                    row.append(f"{t:.6f}")
                elif c in result.truth:
                    row.append(f"{result.truth[c][k]:.3f}")
                elif c == "valid":
                    row.append(str(VALID_ALL | VALID_FX_REAR_WHEELS))
                elif c == "input_health":
                    row.append("0")
                else:
                    row.append("")
            w.writerow(row)
