"""Which declarative schema validates and documents the configuration files (issue 17):
start-up time and error messages of three parsers of the same files.

* ``main``: the hand-written checks of ``src/tireforce/config.py`` at :data:`MAIN_COMMIT`
  (before the schema), loaded from git;
* ``table``: this tree's ``tireforce.config``, whatever it holds (the schema tables of
  :mod:`tireforce.config_schema` since the schema commit);
* ``pydantic``: pydantic 2 models of the vehicle and tuning files written here (field
  constraints, ``extra="forbid"``, strict types, the cross-field rules as model
  validators; not the dataclasses built from them, which would cost more), on the same
  strict YAML reader. Needs ``pip install 'pydantic>=2,<3'`` (not a dependency of
  tireforce); skipped when absent.

Each import is timed in a fresh interpreter (``--runs`` of them, the median printed): the
time from the first line of the child to the parser ready to use, so the interpreter's own
start is left out. The load of ``config/tireforce.yaml`` (top-level file, vehicle, tuning:
YAML read and validated) is timed in the child too, the median of ``--loads``. Then each
parser's lines for a few broken files.

    .venv/bin/python benchmarks/config_schema_choice.py [--runs 21] [--loads 200]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config" / "tireforce.yaml"
MAIN_COMMIT = "7b2d5b651bc9d08e125e946882024caa8394d69a"
"""main before the schema: the hand-written checks (config.py of 1251 lines)."""


def main_source() -> str | None:
    """config.py of :data:`MAIN_COMMIT`, or None without the git history."""
    proc = subprocess.run(["git", "-C", str(REPO), "show",  # noqa: S603, S607 - git on PATH
                           f"{MAIN_COMMIT}:src/tireforce/config.py"],
                          capture_output=True, text=True, check=False)
    return proc.stdout if proc.returncode == 0 else None


# --------------------------------------------------------------------------------------
# The pydantic models (the child imports this file as a module for them)
# --------------------------------------------------------------------------------------

PYDANTIC_MODELS = '''
from __future__ import annotations
import math
from typing import Annotated, Literal
from pydantic import BaseModel, ConfigDict, Field, model_validator

class S(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

Num = Annotated[float, Field(allow_inf_nan=False)]
Pos = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Unit = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]
Frac = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]

class Wheels(S):
    fl: Pos
    fr: Pos
    rl: Pos
    rr: Pos

class Engine(S):
    gear_ratios: Annotated[list[Pos], Field(min_length=1)]
    split_left: Frac
    front_share: Annotated[float, Field(gt=0, lt=1)] | None = None

class Drive(S):
    layout: Literal["front_wheel_drive", "rear_wheel_drive", "all_wheel_drive"]
    torque_source: Literal["measured", "axle", "engine"]
    torque_delay_s: Annotated[float, Field(ge=0, le=1)]
    engine: Engine | None = None
    split_left: Frac | None = None
    front_share: Annotated[float, Field(gt=0, lt=1)] | None = None

    @model_validator(mode="after")
    def _only_where_meant(self) -> Drive:
        if (self.torque_source == "engine") != (self.engine is not None):
            raise ValueError("engine: only allowed with torque_source: engine")
        if self.split_left is not None and self.torque_source != "axle":
            raise ValueError("split_left: only with torque_source: axle")
        return self

class Brakes(S):
    gain_front_nmpbar: Annotated[float, Field(ge=1, le=5000)]
    gain_rear_nmpbar: Annotated[float, Field(ge=1, le=5000)]

class Vehicle(S):
    name: str
    mass_kg: Annotated[float, Field(gt=0, le=100_000)]
    yaw_inertia_kgm2: Pos
    wheelbase_m: Annotated[float, Field(gt=0, le=10)]
    cog_to_front_axle_m: Pos
    track_front_m: Annotated[float, Field(gt=0, le=5)]
    track_rear_m: Annotated[float, Field(gt=0, le=5)]
    drag_area_m2: NonNeg
    air_density_kgpm3: Pos
    wheel_inertia_kgm2: Pos
    rolling_radius_m: Annotated[float, Field(gt=0, le=2)] | Wheels
    rolling_resistance_offset_m: NonNeg
    roll_stiffness_front_nmprad: Pos
    roll_stiffness_rear_nmprad: Pos
    roll_centre_height_front_m: Num
    roll_centre_height_rear_m: Num
    cog_height_m: Annotated[float, Field(gt=0, le=5)]
    cog_above_roll_axis_m: Pos | None = None
    steering_ratio: Pos
    max_steering_wheel_angle_rad: Pos = 4 * math.pi
    pitch_stiffness_nmprad: Pos | None = None
    roll_inertia_kgm2: Annotated[float, Field(ge=1, le=1e6)] | None = None
    roll_damping_nmsprad: Pos | None = None
    rear_wheel_inertia_kgm2: Pos | None = None
    brakes: Brakes | None = None
    drive: Drive

    @model_validator(mode="after")
    def _cross(self) -> Vehicle:
        if self.cog_to_front_axle_m >= self.wheelbase_m:
            raise ValueError(f"cog_to_front_axle_m must be < wheelbase_m ({self.wheelbase_m:g})")
        r = self.rolling_radius_m
        radius = r if isinstance(r, float) else min(r.fl, r.fr)
        if self.rolling_resistance_offset_m >= radius:
            raise ValueError("rolling_resistance_offset_m must be smaller than the rolling radius")
        h_prime = self.cog_above_roll_axis_m
        if h_prime is None:
            axis = self.roll_centre_height_front_m + (
                self.roll_centre_height_rear_m - self.roll_centre_height_front_m
            ) * self.cog_to_front_axle_m / self.wheelbase_m
            h_prime = self.cog_height_m - axis
        if (self.roll_stiffness_front_nmprad + self.roll_stiffness_rear_nmprad
                <= self.mass_kg * 9.80665 * h_prime):
            raise ValueError("roll_stiffness_front + rear must exceed m*g*h'")
        return self

class Rls1(S):
    forgetting_factor: Unit
    row_weights: Annotated[list[Pos], Field(min_length=1, max_length=1)]
    initial_std: Annotated[list[Pos], Field(min_length=1, max_length=1)]
    covariance_trace_min: Pos
    covariance_trace_max: Pos

    @model_validator(mode="after")
    def _bounds(self) -> Rls1:
        if self.covariance_trace_min >= self.covariance_trace_max:
            raise ValueError("covariance_trace_min must be < covariance_trace_max")
        if sum(v * v for v in self.initial_std) > self.covariance_trace_max:
            raise ValueError("initial_std: sum of squares must be <= covariance_trace_max")
        return self

class Rls3(Rls1):
    row_weights: Annotated[list[Pos], Field(min_length=3, max_length=3)]
    initial_std: Annotated[list[Pos], Field(min_length=3, max_length=3)]

class Modes(S):
    steer_threshold_rad: NonNeg
    ay_threshold_mps2: NonNeg
    straight_hold_s: NonNeg
    combined_hold_s: NonNeg
    overlap_s: NonNeg

class OnlineMass(S):
    enabled: bool
    forgetting_factor: Unit
    row_std_n: Annotated[float, Field(ge=1e-3, le=1e5)]
    initial_std_kg: Annotated[float, Field(ge=1, le=1e5)]
    min_speed_mps: NonNeg
    min_accel_mps2: Pos
    shift_hold_s: NonNeg
    min_updates: Annotated[int, Field(ge=1)]
    use_below_std_frac: Annotated[float, Field(gt=0, lt=1)]
    accel_bias_std_mps2: NonNeg
    load_from_front_axle_m: Annotated[float, Field(ge=-2, le=6)] | None = None

class BrakeTuning(S):
    use_pressure: bool

class RollingRadius(S):
    enabled: bool
    forgetting_factor: Unit
    gnss_speed_std_mps: Annotated[float, Field(ge=1e-6, le=100)]
    wheel_speed_std_radps: Annotated[float, Field(ge=1e-6, le=100)]
    min_speed_mps: Pos
    max_steering_wheel_angle_rad: NonNeg
    max_yaw_rate_radps: NonNeg
    max_ay_mps2: NonNeg
    max_ax_mps2: NonNeg
    max_front_torque_nm: NonNeg
    max_deviation: Annotated[float, Field(gt=0, lt=1)]
    hold_s: NonNeg
    min_samples: Annotated[int, Field(ge=2)]
    use_std_max_m: Annotated[float, Field(gt=0, le=0.05)]
    front_from_rear: bool

class Group(S):
    std_scale: Annotated[float, Field(ge=1e-3, le=1e3)]
    std_floor_n: Annotated[float, Field(ge=0, le=1e5)]
    straight_std_n: Annotated[float, Field(ge=0, le=1e5)] | None = None

class Confidence(S):
    enabled: bool
    fx_front: Group | None = None
    fy_front: Group | None = None
    fy_rear: Group | None = None
    fx_rear: Group | None = None

def _r(lo: float, hi: float) -> object:
    return Annotated[float, Field(ge=lo, le=hi, allow_inf_nan=False)]

class Kalman(S):
    lateral_accel_noise_mps2: _r(1e-5, 10.0) = 0.05
    lateral_accel_psd_fast: _r(1e-6, 1e8) = 40.0
    lateral_accel_psd_slow: _r(1e-6, 1e8) = 0.4
    yaw_rate_noise_radps: _r(1e-6, 1.0) = 0.00175
    yaw_psd_fast: _r(1e-6, 1e8) = 40.0
    yaw_psd_slow: _r(1e-6, 1e8) = 0.13
    yaw_psd_model: _r(1e-6, 1e8) = 1.3
    yaw_model_noise_nm: _r(1e-3, 1e6) = 70.0
    yaw_model_forgetting_factor: Unit = 0.999
    yaw_model_min_speed_mps: _r(0.5, 100.0) = 5.0
    yaw_model_min_updates: Annotated[int, Field(ge=1, le=10**7)] = 200
    wheel_speed_noise_radps: _r(1e-6, 10.0) = 0.0425
    wheel_psd: _r(1e-6, 1e10) = 1000.0
    torque_noise_nm: _r(0.0, 1e4) = 2.0
    torque_noise_fraction: _r(0.0, 1.0) = 0.02
    torque_window_half_width: Annotated[int, Field(ge=0, le=50)] = 2
    steer_rate_full_radps: _r(1e-3, 100.0) = 1.0
    steer_angle_lowpass_s: _r(0.0, 10.0) = 0.03
    steer_rate_lowpass_s: _r(0.0, 10.0) = 0.05
    excitation_hold_s: _r(1e-3, 100.0) = 0.5
    fx_rear_time_constant_s: _r(0.0, 100.0) = 0.2
    predict_to_step: bool = True
    confidence: Confidence | None = None

class Tuning(S):
    sample_rate_hz: Annotated[float, Field(ge=1, le=10000)]
    warmup_s: NonNeg
    wheel_force_rls: Rls1
    straight_rls: Rls1
    combined_rls: Rls3
    modes: Modes
    online_mass: OnlineMass | None = None
    brakes: BrakeTuning | None = None
    rolling_radius: RollingRadius | None = None
    confidence: Confidence | None = None
    method: Literal["rls", "kalman"] = "rls"
    kalman: Kalman | None = None

class Top(S):
    vehicle: str
    tuning: str
    profile: str | None = None
    estimates_dbc: str | None = None
    bus: dict[str, object] | None = None

for _m in list(globals().values()):
    if isinstance(_m, type) and issubclass(_m, BaseModel) and _m is not BaseModel:
        _m.model_rebuild()  # pydantic builds a model's validator when first asked otherwise
'''


def pydantic_lines(exc: Any, file: str) -> list[str]:
    """A pydantic ValidationError as FILE: KEY: VALUE: RULE lines."""
    out = []
    for err in exc.errors():
        key = ".".join(str(p) if isinstance(p, str) else f"[{p}]" for p in err["loc"])
        if err["type"] == "extra_forbidden":
            value = ""
        elif err["type"] == "missing":
            value = "missing: "
        elif not err["loc"]:  # a model validator's: the input is the whole mapping
            value = ""
        else:
            value = f"{err['input']!r}: "
        out.append(f"{file}: {key or '(file)'}: {value}{err['msg']}")
    return out


# --------------------------------------------------------------------------------------
# The children
# --------------------------------------------------------------------------------------

CHILD = '''
import json, statistics, sys, time
t0 = time.perf_counter()
variant, config, models, main_file = sys.argv[1:5]
loads = int(sys.argv[5])
from pathlib import Path
if variant == "main":
    import importlib.util
    spec = importlib.util.spec_from_file_location("config_main", main_file)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["config_main"] = mod  # its dataclasses look it up
    spec.loader.exec_module(mod)
    def load():
        return mod.load_config(Path(config))
elif variant == "table":
    import tireforce.config as mod
    def load():
        return mod.load_config(Path(config))
else:
    try:
        from tireforce.config_file import read_yaml_mapping
    except ImportError:
        from tireforce.config import read_yaml_mapping
    import importlib.util
    spec = importlib.util.spec_from_file_location("models", models)
    m = importlib.util.module_from_spec(spec)
    sys.modules["models"] = m
    spec.loader.exec_module(m)
    def load():
        top = read_yaml_mapping(Path(config))
        m.Top.model_validate(top)
        base = Path(config).parent
        m.Vehicle.model_validate(read_yaml_mapping(base / top["vehicle"]))
        m.Tuning.model_validate(read_yaml_mapping(base / top["tuning"]))
t1 = time.perf_counter()
load()
times = []
for _ in range(loads):
    a = time.perf_counter()
    load()
    times.append(time.perf_counter() - a)
print(json.dumps({"import_ms": 1e3 * (t1 - t0), "load_ms": 1e3 * statistics.median(times)}))
'''


def has_pydantic() -> bool:
    try:
        import pydantic  # noqa: F401, PLC0415
    except ImportError:
        return False
    return True


def measure(variant: str, runs: int, loads: int, models: Path, main_file: Path
            ) -> tuple[float, float]:
    """(median import ms, median load ms) over ``runs`` fresh interpreters."""
    imports, load_times = [], []
    for _ in range(runs):
        proc = subprocess.run([sys.executable, "-c", CHILD, variant,  # noqa: S603
                               str(CONFIG), str(models),
                               str(main_file), str(loads)],
                              capture_output=True, text=True, check=True, cwd=REPO)
        result = json.loads(proc.stdout)
        imports.append(result["import_ms"])
        load_times.append(result["load_ms"])
    return statistics.median(imports), statistics.median(load_times)


BROKEN: list[tuple[str, str, str, object]] = [
    # (case, file kind, dotted key, value; None: deleted)
    ("a number with its unit", "vehicle", "mass_kg", "1600 kg"),
    ("a misspelled key", "vehicle", "masss_kg", 1600.0),
    ("the CoG behind the rear axle", "vehicle", "cog_to_front_axle_m", 3.0),
    ("a length in mm", "vehicle", "wheelbase_m", 2780),
    ("not one of the choices", "vehicle", "drive.layout", "rear_wheel_drve"),
    ("a missing key", "vehicle", "steering_ratio", None),
    ("a forgetting factor > 1", "tuning", "combined_rls.forgetting_factor", 1.5),
    ("a wrong list length", "tuning", "combined_rls.row_weights", [1e-4]),
    ("an unknown method", "tuning", "method", "lms"),
]


def broken_lines(main_mod: Any, models: Any) -> None:
    import copy  # noqa: PLC0415

    import tireforce.config as table  # noqa: PLC0415

    files = {"vehicle": REPO / "config/vehicles/midsize_fwd.yaml",
             "tuning": REPO / "config/tuning/default.yaml"}
    for case, kind, dotted, value in BROKEN:
        data = copy.deepcopy(table.read_yaml_mapping(files[kind]))
        *parents, last = dotted.split(".")
        node = data
        for p in parents:
            node = node[p]
        if value is None:
            del node[last]
        else:
            node[last] = value
        name = f"{kind}.yaml"
        print(f"\n{case} ({dotted}: {value!r}):")
        for label, mod in (("main", main_mod), ("table", table)):
            if mod is None:
                continue
            parse = mod.parse_vehicle if kind == "vehicle" else mod.parse_tuning
            try:
                parse(data, name)
                lines = ["(accepted)"]
            except mod.ConfigError as exc:
                lines = [str(p) for p in exc.problems]
            for line in lines:
                print(f"  {label:8s} {line}")
        if models is not None:
            model = models.Vehicle if kind == "vehicle" else models.Tuning
            try:
                model.model_validate(data)
                lines = ["(accepted)"]
            except Exception as exc:  # pydantic's ValidationError
                lines = pydantic_lines(exc, name)
            for line in lines:
                print(f"  {'pydantic':8s} {line}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=21, help="fresh interpreters per variant")
    parser.add_argument("--loads", type=int, default=200, help="loads timed per interpreter")
    args = parser.parse_args()
    source = main_source()
    with tempfile.TemporaryDirectory() as tmp:
        models_file = Path(tmp) / "models.py"
        models_file.write_text(PYDANTIC_MODELS)
        main_file = Path(tmp) / "config_main.py"
        variants = ["table"]
        if source is not None:
            main_file.write_text(source)
            variants.insert(0, "main")
        if has_pydantic():
            variants.append("pydantic")
        print(f"python {sys.version.split()[0]}; {args.runs} fresh interpreters each, "
              f"medians; load = {CONFIG.relative_to(REPO)} with its vehicle and tuning file "
              f"(median of {args.loads})")
        if "pydantic" in variants:
            import pydantic  # noqa: PLC0415

            print(f"pydantic {pydantic.VERSION}")
        print(f"{'parser':10s} {'import [ms]':>12s} {'load [ms]':>10s}")
        for variant in variants:
            imp, load = measure(variant, args.runs, args.loads, models_file, main_file)
            print(f"{variant:10s} {imp:12.1f} {load:10.3f}")
        import importlib.util  # noqa: PLC0415

        mods: dict[str, Any] = {}
        for name, path in (("main", main_file), ("models", models_file)):
            if (name == "main" and source is None) or (name == "models"
                                                       and not has_pydantic()):
                mods[name] = None
                continue
            spec = importlib.util.spec_from_file_location(f"bench_{name}", path)
            assert spec is not None and spec.loader is not None
            mod = importlib.util.module_from_spec(spec)
            sys.modules[spec.name] = mod
            spec.loader.exec_module(mod)
            mods[name] = mod
        broken_lines(mods["main"], mods["models"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
