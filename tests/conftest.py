"""Shared fixtures: the shipped configuration and small hand-checkable vehicles."""

from __future__ import annotations

import copy
import dataclasses
import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from tireforce.config import (
    TireforceConfig,
    TuningParams,
    VehicleParams,
    load_config,
    parse_tuning,
    parse_vehicle,
    read_yaml_mapping,
)

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config" / "tireforce.yaml"

# A round-numbered vehicle for hand-worked cases (not a real car).
HAND_VEHICLE: dict[str, Any] = {
    "name": "hand-worked",
    "mass_kg": 1000.0,
    "yaw_inertia_kgm2": 1500.0,
    "wheelbase_m": 2.5,
    "cog_to_front_axle_m": 1.0,
    "track_front_m": 1.5,
    "track_rear_m": 1.5,
    "drag_area_m2": 0.5,
    "air_density_kgpm3": 1.2,
    "wheel_inertia_kgm2": 1.0,
    "rolling_radius_m": 0.3,
    "rolling_resistance_offset_m": 0.003,
    "roll_stiffness_front_nmprad": 30000.0,
    "roll_stiffness_rear_nmprad": 20000.0,
    "roll_centre_height_front_m": 0.1,
    "roll_centre_height_rear_m": 0.1,
    "cog_height_m": 0.5,
    "steering_ratio": 10.0,
    "drive": {"layout": "front_wheel_drive", "torque_source": "measured",
              "torque_delay_s": 0.0},
}


def hand_vehicle(**changes: Any) -> VehicleParams:
    data = copy.deepcopy(HAND_VEHICLE)
    for key, value in changes.items():
        if key == "drive":
            data["drive"].update(value)
        else:
            data[key] = value
    return parse_vehicle(data, "hand_vehicle")


def shipped_tuning_data() -> dict[str, Any]:
    return read_yaml_mapping(REPO / "config" / "tuning" / "default.yaml")


def tuning(method: str = "rls", **changes: Any) -> TuningParams:
    """The shipped tuning with top-level keys or ``section__key`` entries replaced, and the
    paper's ``rls`` method unless ``method`` says otherwise (the hand-worked cases of the
    RLS, its modes and rows use it; the shipped file's default is ``kalman``)."""
    data = shipped_tuning_data()
    data["method"] = method
    for key, value in changes.items():
        if "__" in key:
            section, sub = key.split("__", 1)
            data[section][sub] = value
        else:
            data[key] = value
    return parse_tuning(data, "tuning")


@pytest.fixture(scope="session")
def config() -> TireforceConfig:
    """The shipped configuration (its tuning's method: ``kalman``)."""
    return load_config(CONFIG)


def with_method(config: TireforceConfig, method: str) -> TireforceConfig:
    """``config`` with its tuning's method replaced."""
    return dataclasses.replace(config, tuning=dataclasses.replace(config.tuning, method=method))


@pytest.fixture(scope="session")
def rls_config(config: TireforceConfig) -> TireforceConfig:
    """The shipped configuration with the paper's ``rls`` method (its pinned figures, modes
    and stds)."""
    return with_method(config, "rls")


def pytest_addoption(parser: pytest.Parser) -> None:
    """The long runs of issue 7 (reliability): the same tests with more frames or steps."""
    group = parser.getgroup("tireforce reliability")
    group.addoption("--fuzz-frames", type=int, default=20_000,
                    help="random frames per profile in tests/test_fuzz.py (default 20000; "
                    "the documented long run: 1000000)")
    group.addoption("--zero-excitation-steps", type=int, default=100_000,
                    help="steps of zero excitation in tests/test_zero_excitation.py (default "
                    "100000; the documented long run: 10000000)")


@pytest.fixture(scope="session")
def fuzz_frames(request: pytest.FixtureRequest) -> int:
    return int(request.config.getoption("--fuzz-frames"))


@pytest.fixture(scope="session")
def zero_excitation_steps(request: pytest.FixtureRequest) -> int:
    return int(request.config.getoption("--zero-excitation-steps"))


def without_stuck_checks(profile: Any) -> Any:
    """The profile without its ``stuck_s`` checks: noise-free synthetic inputs repeat their
    values exactly (a real sensor's, and the simulator's, noise never does for long)."""
    return dataclasses.replace(profile, inputs={
        name: dataclasses.replace(m, stuck_s=math.inf) for name, m in profile.inputs.items()})


def load_benchmark(name: str) -> ModuleType:
    """A script of ``benchmarks/`` as a module (the tests run its shortened versions)."""
    spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module
