"""Configuration: YAML files loaded into frozen, typed dataclasses, with validation.

Three kinds of file:

* the top-level file (``config/tireforce.yaml``) names the vehicle file and the tuning file
  by paths relative to itself, and may hold the live daemon's ``bus:`` (interface, channel,
  bitrate, options);
* the vehicle file holds Table 1 of the paper plus the drive layout;
* the tuning file holds the estimator's sample rate, forgetting factors, row weights,
  mode thresholds and covariance bounds.

Every problem found is a :class:`ConfigProblem` naming the file, the key (dotted path), the
value and the rule it breaks; :class:`ConfigError` carries all problems of a load, each
printed as one line. Nothing here has a default for a physical value: a missing key is an
error. The optional keys are ``cog_above_roll_axis_m`` (h'), derived when absent,
``max_steering_wheel_angle_rad`` (the plausibility limit of the steering-wheel angle, 4 pi
rad when absent) and the vehicle's ``brakes:`` section (the brake gains; without it braking
invalidates eq. 4); the tuning file's ``brakes:`` section (``use_pressure``) is optional
too, the brake model on when absent.
"""

from __future__ import annotations

import difflib
import logging
import math
import os
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from tireforce.limits import (
    CONFIG_MAX_BYTES,
    TEXT_MAX,
    YAML_MAX_DEPTH,
    YAML_MAX_INT_DIGITS,
    YAML_MAX_NODES,
    InputTooLargeError,
    cut,
    read_limited,
)
from tireforce.params import (
    CONFIDENCE_GROUPS,
    DEFAULT_MAX_STEERING_WHEEL_ANGLE_RAD,
    DRIVE_LAYOUTS,
    GRAVITY_MPS2,
    METHODS,
    TORQUE_SOURCES,
    BrakeGains,
    BrakeTuning,
    BusOption,
    BusParams,
    ConfidenceTuning,
    DriveLayout,
    EngineDrive,
    KalmanTuning,
    MassTuning,
    ModeTuning,
    RlsTuning,
    RollingRadiusTuning,
    StdCalibration,
    TireforceConfig,
    TuningParams,
    VehicleParams,
    WheelValues,
    roll_inertia_estimate_kgm2,
)

__all__ = [
    "GRAVITY_MPS2",
    "BrakeGains",
    "BrakeTuning",
    "BusParams",
    "ConfidenceTuning",
    "ConfigError",
    "ConfigProblem",
    "DriveLayout",
    "EngineDrive",
    "ModeTuning",
    "RlsTuning",
    "StdCalibration",
    "TireforceConfig",
    "TuningParams",
    "VehicleParams",
    "WheelValues",
    "check_file",
    "check_frame_ids",
    "load_config",
    "load_tuning",
    "load_vehicle",
    "parse_bus",
    "parse_tuning",
    "parse_vehicle",
    "read_yaml_mapping",
]

# --------------------------------------------------------------------------------------
# Problems and errors
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ConfigProblem:
    """One thing wrong with one key of one file."""

    file: str
    key: str
    value: str
    rule: str

    def __str__(self) -> str:
        """One line, at most a few hundred characters: the key and the value cut to
        :data:`~tireforce.limits.TEXT_MAX`, the rule to twice that; an empty value (an
        unknown key, whose value is never shown) is left out."""
        key, rule = cut(self.key), cut(self.rule, 2 * TEXT_MAX)
        if not self.value:
            return f"{self.file}: {key}: {rule}"
        return f"{self.file}: {key}: {cut(self.value)}: {rule}"


class ConfigError(Exception):
    """A configuration could not be loaded; ``problems`` lists every reason, one line each."""

    def __init__(self, problems: list[ConfigProblem]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


# --------------------------------------------------------------------------------------
# YAML reading
# --------------------------------------------------------------------------------------


class _StrictLoader(yaml.SafeLoader):
    """A safe loader with YAML 1.2 numbers and the limits of :mod:`tireforce.limits`, that
    rejects duplicate keys (PyYAML silently keeps the last one) and keys that are not
    scalars (``? [a, b]``).

    Plain scalars follow YAML 1.2's core schema: ``true``/``false``, ``null``/``~``,
    decimal, ``0o`` and ``0x`` integers, decimal floats with an optional exponent, ``.inf``,
    ``.nan``. Unlike PyYAML's YAML 1.1: no base 60 (``26:40`` is a string, not 1600), no
    ``_`` in numbers (``1_600`` is a string), no ``yes``/``no``/``on``/``off``, no
    leading-zero octal, no timestamps.

    The composer's limits: the nesting depth (its recursion) and the nodes, an alias
    counted with every node it stands for (an alias bomb of 9 levels of 9 stands for 9^9
    nodes: refused at the first node past the limit, before anything is expanded)."""

    yaml_implicit_resolvers: dict[Any, Any] = {}  # noqa: RUF012 - PyYAML's class registry

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0
        self._sizes: dict[int, int] = {}  # id(node) -> nodes it stands for, itself included

    def _count(self, n: int, mark: Any) -> None:
        self._nodes += n
        if self._nodes > YAML_MAX_NODES:
            raise yaml.composer.ComposerError(
                None, None, f"more than {YAML_MAX_NODES} nodes (aliases counted with what "
                "they stand for): refused", mark)

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()  # type: ignore[no-untyped-call]
        if isinstance(event, yaml.AliasEvent):
            node = super().compose_node(parent, index)
            self._count(self._sizes.get(id(node), 1), event.start_mark)
            return node
        self._depth += 1
        if self._depth > YAML_MAX_DEPTH:
            raise yaml.composer.ComposerError(
                None, None, f"nested more than {YAML_MAX_DEPTH} deep: refused", event.start_mark)
        before = self._nodes
        self._count(1, event.start_mark)
        node = super().compose_node(parent, index)
        self._depth -= 1
        self._sizes[id(node)] = self._nodes - before
        return node


for _tag, _pattern, _first in (
        ("tag:yaml.org,2002:bool", r"^(?:true|True|TRUE|false|False|FALSE)$", "tTfF"),
        ("tag:yaml.org,2002:null", r"^(?:~|null|Null|NULL|)$", ["~", "n", "N", ""]),
        ("tag:yaml.org,2002:int", r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$",
         "-+0123456789"),
        ("tag:yaml.org,2002:float",
         r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
         r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$", "-+0123456789.")):
    _StrictLoader.add_implicit_resolver(_tag, re.compile(_pattern), list(_first))


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    seen: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        if not isinstance(key_node, yaml.ScalarNode):
            raise yaml.constructor.ConstructorError(
                None, None, "a key must be a plain value, not a list or a mapping",
                key_node.start_mark)
        key = loader.construct_object(key_node, deep=True)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {_show(key)}", key_node.start_mark
            )
        seen[key] = loader.construct_object(value_node, deep=True)
    return seen


def _construct_int(loader: _StrictLoader, node: yaml.ScalarNode) -> int:
    text = str(loader.construct_scalar(node))
    digits = text.lstrip("+-")
    if len(digits) > YAML_MAX_INT_DIGITS:
        raise yaml.constructor.ConstructorError(
            None, None, f"an integer of {len(digits)} digits (at most {YAML_MAX_INT_DIGITS})",
            node.start_mark)
    if digits[:2] in ("0o", "0x"):
        value = int(digits[2:], 8 if digits[1] == "o" else 16)
        return -value if text[0] == "-" else value
    return int(text, 10)


def _construct_float(loader: _StrictLoader, node: yaml.ScalarNode) -> float:
    text = str(loader.construct_scalar(node)).lower()
    if text.lstrip("+-") == ".inf":
        return -math.inf if text[0] == "-" else math.inf
    if text == ".nan":
        return math.nan
    return float(text)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                              _construct_mapping)
_StrictLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)
_StrictLoader.add_constructor("tag:yaml.org,2002:float", _construct_float)


def load_yaml_text(text: str) -> Any:
    """YAML text through the strict loader (:class:`yaml.YAMLError` on any problem)."""
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader's parts
    except RecursionError:  # not reached within the depth limit; never a traceback
        raise yaml.YAMLError("nested too deep") from None


def read_yaml_mapping(path: Path) -> dict[str, Any]:
    """Read a YAML file that must hold a mapping; any failure is a :class:`ConfigError`.

    The file is read once, at most :data:`~tireforce.limits.CONFIG_MAX_BYTES` (a FIFO or
    ``/dev/zero`` as well as a regular file)."""
    name = str(path)
    try:
        text = read_limited(path, CONFIG_MAX_BYTES, "a configuration file").decode("utf-8")
    except FileNotFoundError:
        raise ConfigError([ConfigProblem(name, "(file)", "missing", "file not found")]) from None
    except InputTooLargeError as exc:
        raise ConfigError([ConfigProblem(name, "(file)", "too large", str(exc))]) from None
    except IsADirectoryError:
        raise ConfigError([ConfigProblem(name, "(file)", "unreadable",
                                         "is a directory")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError([ConfigProblem(name, "(file)", "unreadable", str(exc))]) from None
    try:
        data = load_yaml_text(text)
    except yaml.YAMLError as exc:
        where = "(file)"
        mark = getattr(exc, "problem_mark", None)
        if mark is not None:
            where = f"line {mark.line + 1}, column {mark.column + 1}"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError([ConfigProblem(name, where, "not YAML", str(problem))]) from None
    if not isinstance(data, dict):
        shown = "empty file" if data is None else type(data).__name__
        raise ConfigError(
            [ConfigProblem(name, "(file)", shown, "must be a mapping of keys to values")]
        )
    return data


class Section:
    """Typed access to one mapping of a file; records problems instead of raising."""

    def __init__(self, file: str, data: Mapping[str, Any], prefix: str,
                 problems: list[ConfigProblem]) -> None:
        self.file = file
        self.data = data
        self.prefix = prefix
        self.problems = problems
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.prefix}{name}"

    def problem(self, name: str, value: object, rule: str) -> None:
        self.problems.append(ConfigProblem(self.file, self.key(name), _show(value), rule))

    def get(self, name: str, required: bool = True) -> Any:
        self.used.add(name)
        if name not in self.data:
            if required:
                self.problems.append(
                    ConfigProblem(self.file, self.key(name), "missing", "required key")
                )
            return None
        return self.data[name]

    def has(self, name: str) -> bool:
        return name in self.data

    def number(self, name: str, rule: Callable[[float], bool] | None = None,
               rule_text: str = "", required: bool = True) -> float:
        """A finite real number; NaN is returned (and a problem recorded) when it is not."""
        raw = self.get(name, required)
        if raw is None:
            if self.has(name):
                self.problem(name, raw, "must be a number")
            return math.nan
        return self._check_number(name, raw, rule, rule_text)

    def _check_number(self, name: str, raw: Any, rule: Callable[[float], bool] | None,
                      rule_text: str) -> float:
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            if isinstance(raw, str) and _NUMBER_IN_TEXT.match(raw):
                self.problem(name, raw, "must be a number, without quotes or a unit (the "
                                        "key's suffix gives the unit)")
            else:
                self.problem(name, raw, "must be a number")
            return math.nan
        value = float(raw)
        if not math.isfinite(value):
            self.problem(name, raw, "must be finite")
            return math.nan
        if rule is not None and not rule(value):
            self.problem(name, raw, rule_text)
            return math.nan
        return value

    def numbers(self, name: str, length: int | None, rule: Callable[[float], bool],
                rule_text: str) -> tuple[float, ...]:
        raw = self.get(name)
        if raw is None:
            if self.has(name):
                self.problem(name, raw, "must be a list of numbers")
            return ()
        if not isinstance(raw, list) or not raw:
            self.problem(name, raw, "must be a non-empty list of numbers")
            return ()
        if length is not None and len(raw) != length:
            self.problem(name, raw, f"must have exactly {length} entries")
            return ()
        values = []
        for i, item in enumerate(raw):
            values.append(self._check_number(f"{name}[{i}]", item, rule, rule_text))
        return tuple(values)

    def flag(self, name: str) -> bool | None:
        """A YAML boolean (true/false); None (and a problem recorded) when it is not one."""
        raw = self.get(name)
        if raw is None and not self.has(name):
            return None
        if not isinstance(raw, bool):
            self.problem(name, raw, "must be true or false")
            return None
        return raw

    def text(self, name: str, choices: tuple[str, ...] | None = None) -> str:
        raw = self.get(name)
        if raw is None:
            if self.has(name):
                self.problem(name, raw, "must be a string")
            return ""
        if not isinstance(raw, str):
            self.problem(name, raw, "must be a string")
            return ""
        if choices is not None and raw not in choices:
            close = difflib.get_close_matches(raw, choices, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            self.problem(name, raw, "must be one of " + ", ".join(choices) + hint)
            return ""
        return raw

    def section(self, name: str, required: bool = True) -> Section | None:
        raw = self.get(name, required)
        if raw is None:
            if self.has(name):
                self.problem(name, raw, "must be a mapping")
            return None
        if not isinstance(raw, dict):
            self.problem(name, raw, "must be a mapping")
            return None
        return Section(self.file, raw, f"{self.key(name)}.", self.problems)

    def finish(self, known_keys: Iterable[str] = ()) -> None:
        """Record every key that was never asked for, with a suggestion for misspellings
        among the keys asked for and ``known_keys`` (every key the section can have, so
        that a misspelled optional key gets its suggestion too)."""
        known = sorted(self.used | set(known_keys))
        for name in self.data:
            if name in self.used:
                continue
            close = difflib.get_close_matches(str(name), known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            # the value is never shown: a file of secrets named by mistake stays secret
            self.problems.append(
                ConfigProblem(self.file, self.key(str(name)), "", f"unknown key{hint}")
            )


_NUMBER_IN_TEXT = re.compile(r"\s*[-+]?(\d|\.\d)")  # "1600", "1600 kg", "2.78m"


def _show(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _positive(v: float) -> bool:
    return v > 0.0


def _non_negative(v: float) -> bool:
    return v >= 0.0


# --------------------------------------------------------------------------------------
# Vehicle file
# --------------------------------------------------------------------------------------

MAX_PITCH_GRADIENT_RADPMPS2 = 0.01
"""The largest steady-state pitch angle per m/s^2 a vehicle file may give (5.6 deg/g)."""


def parse_vehicle(data: Mapping[str, Any], file: str) -> VehicleParams:
    """Validate a vehicle mapping; raises :class:`ConfigError` listing every problem."""
    problems: list[ConfigProblem] = []
    s = Section(file, data, "", problems)
    pos, nonneg = "must be > 0", "must be >= 0"

    name = s.text("name")
    m = s.number("mass_kg", _positive, pos)
    iz = s.number("yaw_inertia_kgm2", _positive, pos)
    wheelbase = s.number("wheelbase_m", _positive, pos)
    lf = s.number("cog_to_front_axle_m", _positive, pos)
    if math.isfinite(lf) and math.isfinite(wheelbase) and lf >= wheelbase:
        s.problem("cog_to_front_axle_m", lf, f"must be < wheelbase_m ({wheelbase:g})")
    s_f = s.number("track_front_m", _positive, pos)
    s_r = s.number("track_rear_m", _positive, pos)
    cda = s.number("drag_area_m2", _non_negative, nonneg)
    rho = s.number("air_density_kgpm3", _positive, pos)
    iw = s.number("wheel_inertia_kgm2", _positive, pos)
    radius = _wheel_values(s, "rolling_radius_m")
    e = s.number("rolling_resistance_offset_m", _non_negative, nonneg)
    if math.isfinite(e) and radius is not None and e >= min(radius.fl, radius.fr):
        s.problem("rolling_resistance_offset_m", e, "must be smaller than the rolling radius")
    c_f = s.number("roll_stiffness_front_nmprad", _positive, pos)
    c_r = s.number("roll_stiffness_rear_nmprad", _positive, pos)
    h_f = s.number("roll_centre_height_front_m")
    h_r = s.number("roll_centre_height_rear_m")
    h = s.number("cog_height_m", _positive, pos)
    n_st = s.number("steering_ratio", _positive, pos)
    max_steer = DEFAULT_MAX_STEERING_WHEEL_ANGLE_RAD  # optional: the plausibility limit
    if s.has("max_steering_wheel_angle_rad"):
        max_steer = s.number("max_steering_wheel_angle_rad", _positive, pos, required=False)
    k_pitch: float | None = None  # optional: the online mass's pitch correction
    if s.has("pitch_stiffness_nmprad"):
        k_pitch = s.number("pitch_stiffness_nmprad", _positive, pos, required=False)
        if all(math.isfinite(v) for v in (k_pitch, m, h)):
            # a pitch gradient m h / (k - m g h) of at most 0.01 rad per m/s^2 (5.6 deg/g;
            # passenger cars 1-3): k >= m h (100 + g)
            k_min = m * h * (1.0 / MAX_PITCH_GRADIENT_RADPMPS2 + GRAVITY_MPS2)
            if k_pitch < k_min:
                s.problem("pitch_stiffness_nmprad", k_pitch,
                          f"must be >= {k_min:.6g} Nm/rad (a pitch gradient of at most 5.6 "
                          "deg/g; passenger cars 1-3 deg/g): a value in Nm/deg?")

    # h': height of the CoG above the roll axis, which joins the two roll centres.
    axis_at_cog = math.nan
    if math.isfinite(lf) and math.isfinite(wheelbase) and math.isfinite(h_f) and math.isfinite(h_r):
        axis_at_cog = h_f + (h_r - h_f) * lf / wheelbase  # roll axis height under the CoG [m]
    if s.has("cog_above_roll_axis_m"):
        h_prime = s.number("cog_above_roll_axis_m", _positive,
                           "must be > 0 (the CoG must be above the roll axis)", required=False)
    else:
        h_prime = h - axis_at_cog
        if math.isfinite(h_prime) and h_prime <= 0.0:
            s.problem("cog_height_m", h,
                      f"must be above the roll axis (roll axis at the CoG: {axis_at_cog:.4g} m)")
            h_prime = math.nan
    for key, hc in (("roll_centre_height_front_m", h_f), ("roll_centre_height_rear_m", h_r)):
        if math.isfinite(hc) and math.isfinite(h) and hc >= h:
            s.problem(key, hc, f"must be below cog_height_m ({h:g})")
    if all(math.isfinite(v) for v in (c_f, c_r, m, h_prime)):
        gravity_moment = m * GRAVITY_MPS2 * h_prime  # m g h' [Nm/rad]
        if c_f + c_r <= gravity_moment:
            s.problem("roll_stiffness_front_nmprad", c_f,
                      f"roll_stiffness_front + rear must exceed m*g*h' ({gravity_moment:.6g} "
                      "Nm/rad), else the body has no static roll equilibrium")

    roll_inertia, roll_damping = _roll_dynamics(s, c_f, c_r, m, h_prime, s_f, s_r)
    _check_magnitudes(s, radius)
    drive = _drive(s)
    rear_iw: float | None = None  # eq. 4 on the rear wheels needs their inertia
    if s.has("rear_wheel_inertia_kgm2") or (drive is not None and drive.rear_driven):
        rear_iw = s.number("rear_wheel_inertia_kgm2", _positive,
                           pos + " (Iw of one rear wheel with its share of the driveline; "
                           "required for a driven rear axle: eq. 4 on wheels 3, 4)")
    brakes = _brake_gains(s) if s.has("brakes") else None
    s.finish()
    if problems or radius is None or drive is None:
        raise ConfigError(problems)
    return VehicleParams(
        name=name, mass_kg=m, yaw_inertia_kgm2=iz, cog_to_front_axle_m=lf,
        wheelbase_m=wheelbase, track_front_m=s_f, track_rear_m=s_r, drag_area_m2=cda,
        air_density_kgpm3=rho, wheel_inertia_kgm2=iw, rolling_radius_m=radius,
        rolling_resistance_offset_m=e, roll_stiffness_front_nmprad=c_f,
        roll_stiffness_rear_nmprad=c_r, roll_centre_height_front_m=h_f,
        roll_centre_height_rear_m=h_r, cog_height_m=h, cog_above_roll_axis_m=h_prime,
        steering_ratio=n_st, drive=drive, max_steering_wheel_angle_rad=max_steer,
        pitch_stiffness_nmprad=k_pitch,
        brakes=brakes, roll_inertia_kgm2=roll_inertia, roll_damping_nmsprad=roll_damping,
        rear_wheel_inertia_kgm2=rear_iw,
    )


ROLL_DAMPING_RATIO_RANGE = (0.05, 2.0)
"""The roll mode's damping ratio d / (2 sqrt((c_f + c_r - m g h') Ixx)) a vehicle file may
give (passenger cars 0.2-0.6): outside, a value in the wrong unit (Nm s/deg) or not the
sum of front and rear."""


def _roll_dynamics(s: Section, c_f: float, c_r: float, m: float, h_prime: float,
                   s_f: float, s_r: float) -> tuple[float | None, float | None]:
    """The optional ``roll_inertia_kgm2`` and ``roll_damping_nmsprad`` (the dynamic roll
    model of the ``kalman`` method and of the simulator)."""
    inertia: float | None = None
    damping: float | None = None
    if s.has("roll_inertia_kgm2"):
        inertia = s.number("roll_inertia_kgm2", lambda v: 1.0 <= v <= 1e6,
                           "must be in [1, 1e6] kg m^2 (sedans 450-650)", required=False)
    if s.has("roll_damping_nmsprad"):
        damping = s.number("roll_damping_nmsprad", _positive, "must be > 0", required=False)
    if damping is None or not math.isfinite(damping):
        return inertia, damping
    if not all(math.isfinite(v) for v in (c_f, c_r, m, h_prime, s_f, s_r)):
        return inertia, damping
    c_net = c_f + c_r - m * GRAVITY_MPS2 * h_prime
    if c_net <= 0.0:
        return inertia, damping
    ixx = inertia if inertia is not None and math.isfinite(inertia) else (
        roll_inertia_estimate_kgm2(m, h_prime, 0.5 * (s_f + s_r)))
    ratio = damping / (2.0 * math.sqrt(c_net * ixx))
    lo, hi = ROLL_DAMPING_RATIO_RANGE
    if not lo <= ratio <= hi:
        s.problem("roll_damping_nmsprad", damping,
                  f"gives a roll damping ratio of {ratio:.3g} (must be in [{lo:g}, {hi:g}]; "
                  f"passenger cars 0.2-0.6): the sum of front and rear, in Nm s/rad?")
    return inertia, damping


PLAUSIBLE_MAXIMA: dict[str, tuple[float, str]] = {
    "mass_kg": (100_000.0, "kg (a mass in g or lb?)"),
    "wheelbase_m": (10.0, "m (a length in mm or cm?)"),
    "track_front_m": (5.0, "m (a length in mm or cm?)"),
    "track_rear_m": (5.0, "m (a length in mm or cm?)"),
    "cog_height_m": (5.0, "m (a length in mm or cm?)"),
    "rolling_radius_m": (2.0, "m (a radius in mm or cm, or the diameter?)"),
}
"""Upper bounds of road vehicles, far beyond any car: a value above is in the wrong unit."""


def _check_magnitudes(s: Section, radius: WheelValues | None) -> None:
    """Values in the wrong unit (mm for m, g for kg): beyond :data:`PLAUSIBLE_MAXIMA`."""
    for name, (limit, unit) in PLAUSIBLE_MAXIMA.items():
        raw = s.data.get(name)
        if name == "rolling_radius_m":
            if radius is None:
                continue
            values = ([(f"{name}.{w}", getattr(radius, w)) for w in ("fl", "fr", "rl", "rr")]
                      if isinstance(raw, dict) else [(name, radius.fl)])
        elif isinstance(raw, int | float) and not isinstance(raw, bool):
            values = [(name, float(raw))]
        else:
            continue
        for key, value in values:
            if math.isfinite(value) and value > limit:
                s.problems.append(ConfigProblem(s.file, key, _show(value),
                                                f"must be <= {limit:g} {unit}"))
                break


def _wheel_values(s: Section, name: str) -> WheelValues | None:
    """A positive value for all wheels, or a mapping with one per wheel (fl, fr, rl, rr)."""
    if isinstance(s.data.get(name), dict):
        sub = s.section(name)
        if sub is None:
            return None
        values = [sub.number(w, _positive, "must be > 0") for w in ("fl", "fr", "rl", "rr")]
        sub.finish()
        if not all(math.isfinite(v) for v in values):
            return None
        return WheelValues(*values)
    value = s.number(name, _positive, "must be > 0 (or a mapping fl/fr/rl/rr)")
    if not math.isfinite(value):
        return None
    return WheelValues(value, value, value, value)


BRAKE_GAIN_MIN_NMPBAR = 1.0
"""Below this a brake gain is in the wrong unit (Nm/kPa: 100x too small); a small car's rear
drum brake has about 10 Nm/bar."""
BRAKE_GAIN_MAX_NMPBAR = 5000.0
"""Above this a brake gain is in the wrong unit or not per wheel and bar: a heavy truck's air
disc brake has about 2000 Nm/bar, a passenger car's 15-60."""


def _brake_gains(s: Section) -> BrakeGains | None:
    """The optional ``brakes:`` section: brake torque per wheel per bar, front and rear."""
    b = s.section("brakes", required=False)
    if b is None:
        return None
    lo, hi = BRAKE_GAIN_MIN_NMPBAR, BRAKE_GAIN_MAX_NMPBAR
    rule = (f"must be in [{lo:g}, {hi:g}] Nm/bar per wheel (a gain per kPa or MPa, or of "
            "the whole axle?)")
    gains = [b.number(key, lambda v: lo <= v <= hi, rule)
             for key in ("gain_front_nmpbar", "gain_rear_nmpbar")]
    b.finish()
    if not all(math.isfinite(g) for g in gains):
        return None
    return BrakeGains(gain_front_nmpbar=gains[0], gain_rear_nmpbar=gains[1])


def _drive(s: Section) -> DriveLayout | None:
    """The ``drive:`` section: the layout, one torque source for the driven axles, the
    delay, and the source's own keys (``engine:``; ``split_left`` of an axle torque;
    ``front_share`` of an all-wheel-drive car). Each key only where it means something."""
    d = s.section("drive")
    if d is None:
        return None
    layout = d.text("layout", DRIVE_LAYOUTS)
    source = d.text("torque_source", TORQUE_SOURCES)
    delay = d.number("torque_delay_s", lambda v: 0.0 <= v <= 1.0, "must be in [0, 1] s")
    share_rule = "must be in [0, 1] (the front axle's share of the drive torque)"
    engine: EngineDrive | None = None
    if source == "engine":
        e = d.section("engine")
        if e is not None:
            ratios = e.numbers("gear_ratios", None, _positive, "must be > 0")
            split = e.number("split_left", lambda v: 0.0 <= v <= 1.0, "must be in [0, 1]")
            share = {"front_wheel_drive": 1.0, "rear_wheel_drive": 0.0}.get(layout, math.nan)
            if layout == "all_wheel_drive":
                share = e.number("front_share", lambda v: 0.0 < v < 1.0,
                                 "must be in (0, 1): the centre differential's share of the "
                                 "engine's torque on the front axle")
            elif e.has("front_share"):
                e.problem("front_share", e.data["front_share"], "only for all_wheel_drive")
            e.finish()
            if ratios and all(math.isfinite(r) for r in ratios) and math.isfinite(split) \
                    and math.isfinite(share):
                engine = EngineDrive(gear_ratios=ratios, split_left=split, front_share=share)
    elif d.has("engine"):
        d.section("engine", required=False)
        d.problem("engine", d.data["engine"], "only allowed with torque_source: engine")
    split_left = 0.5
    if d.has("split_left"):
        if source == "axle":
            split_left = d.number("split_left", lambda v: 0.0 <= v <= 1.0,
                                  "must be in [0, 1] (the left wheel's share of an axle "
                                  "torque; 0.5: open differential)")
        else:
            d.used.add("split_left")
            d.problem("split_left", d.data["split_left"], "only with torque_source: axle "
                      "(an engine's split is engine.split_left)")
    front_share = {"front_wheel_drive": 1.0, "rear_wheel_drive": 0.0}.get(layout, 0.5)
    if engine is not None:
        front_share = engine.front_share
    if d.has("front_share"):
        if layout == "all_wheel_drive" and source != "engine":
            front_share = d.number("front_share", lambda v: 0.0 < v < 1.0,
                                   share_rule[:-1] + " the degraded mode assumes without a "
                                   "torque signal)")
        else:
            d.used.add("front_share")
            d.problem("front_share", d.data["front_share"], "only for all_wheel_drive "
                      "without an engine (an engine's is engine.front_share)")
    d.finish()
    if not layout or not source or not math.isfinite(delay):
        return None
    if source == "engine" and engine is None:
        return None
    if not (math.isfinite(split_left) and math.isfinite(front_share)):
        return None
    return DriveLayout(layout=layout, torque_source=source, torque_delay_s=delay, engine=engine,
                       split_left=split_left, front_share=front_share)


# --------------------------------------------------------------------------------------
# Tuning file
# --------------------------------------------------------------------------------------


def parse_tuning(data: Mapping[str, Any], file: str) -> TuningParams:
    """Validate a tuning mapping; raises :class:`ConfigError` listing every problem."""
    problems: list[ConfigProblem] = []
    s = Section(file, data, "", problems)
    rate = s.number("sample_rate_hz", lambda v: 1.0 <= v <= 10000.0, "must be in [1, 10000] Hz")
    warmup = s.number("warmup_s", _non_negative, "must be >= 0")
    wheel = _rls(s, "wheel_force_rls", 1, 1)
    straight = _rls(s, "straight_rls", 1, 1)
    combined = _rls(s, "combined_rls", 3, 3)
    modes = _modes(s)
    mass = _online_mass(s) if s.has("online_mass") else MassTuning()
    brakes = _brake_tuning(s) if s.has("brakes") else BrakeTuning()
    radius = _rolling_radius(s) if s.has("rolling_radius") else RollingRadiusTuning()
    confidence = _confidence(s) if s.has("confidence") else ConfidenceTuning()
    method = s.text("method", METHODS) if s.has("method") else "rls"
    kalman = _kalman(s) if s.has("kalman") else KalmanTuning()
    s.finish()
    if (problems or wheel is None or straight is None or combined is None or modes is None
            or mass is None or brakes is None or radius is None or confidence is None
            or kalman is None):
        raise ConfigError(problems)
    return TuningParams(sample_rate_hz=rate, warmup_s=warmup, wheel_force_rls=wheel,
                        straight_rls=straight, combined_rls=combined, modes=modes,
                        online_mass=mass, brakes=brakes, rolling_radius=radius,
                        confidence=confidence, method=method, kalman=kalman)


def _online_mass(s: Section) -> MassTuning | None:
    """The optional ``online_mass`` section (estimator/mass.py)."""
    m = s.section("online_mass")
    if m is None:
        return None
    enabled = m.flag("enabled")
    pos, nonneg = "must be > 0", "must be >= 0"
    lam = m.number("forgetting_factor", lambda v: 0.0 < v <= 1.0, "must be in (0, 1]")
    row_std = m.number("row_std_n", lambda v: 1e-3 <= v <= 1e5, "must be in [0.001, 1e5] N")
    std0 = m.number("initial_std_kg", lambda v: 1.0 <= v <= 1e5, "must be in [1, 1e5] kg")
    v_min = m.number("min_speed_mps", _non_negative, nonneg)
    a_min = m.number("min_accel_mps2", _positive, pos)
    hold = m.number("shift_hold_s", _non_negative, nonneg)
    n_min = m.number("min_updates", lambda v: v >= 1 and v == int(v), "must be a whole number >= 1")
    frac = m.number("use_below_std_frac", lambda v: 0.0 < v < 1.0, "must be in (0, 1)")
    bias = m.number("accel_bias_std_mps2", _non_negative, nonneg)
    load_x: float | None = None
    raw = m.get("load_from_front_axle_m", required=False)
    if raw is not None:
        load_x = m.number("load_from_front_axle_m", lambda v: -2.0 <= v <= 6.0,
                          "must be in [-2, 6] m from the front axle, rearwards positive (a "
                          "length in mm or cm?), or null (at the CoG)")
    m.finish()
    values = (lam, row_std, std0, v_min, a_min, hold, n_min, frac, bias,
              0.0 if load_x is None else load_x)
    if enabled is None or not all(math.isfinite(v) for v in values):
        return None
    return MassTuning(enabled=enabled, forgetting_factor=lam, row_std_n=row_std,
                      initial_std_kg=std0, min_speed_mps=v_min, min_accel_mps2=a_min,
                      shift_hold_s=hold, min_updates=int(n_min), use_below_std_frac=frac,
                      accel_bias_std_mps2=bias, load_from_front_axle_m=load_x)


def _brake_tuning(s: Section) -> BrakeTuning | None:
    """The optional ``brakes:`` section: ``use_pressure``, the switch of the brake model."""
    b = s.section("brakes", required=False)
    if b is None:
        return None
    use = b.flag("use_pressure")
    b.finish()
    return None if use is None else BrakeTuning(use_pressure=use)


STRAIGHT_STD_GROUPS = ("fy_front", "fy_rear")
"""The confidence groups with a ``straight_std_n`` (the assumed FyF = FyR = 0)."""


def _confidence(s: Section, straight_mode: bool = True) -> ConfidenceTuning | None:
    """The optional ``confidence:`` section: ``enabled`` (a boolean) and, required when it
    is true, one mapping per output group with ``std_scale`` > 0, ``std_floor_n`` >= 0 and,
    for fy_front and fy_rear of a method with a straight mode, ``straight_std_n`` >= 0."""
    c = s.section("confidence", required=False)
    if c is None:
        return None
    before = len(c.problems)
    enabled = c.get("enabled")
    if enabled is not None and not isinstance(enabled, bool):
        c.problem("enabled", enabled, "must be true or false")
    groups: dict[str, StdCalibration] = {}
    for name in CONFIDENCE_GROUPS:
        if enabled is not True and not c.has(name):
            c.used.add(name)
            continue
        g = c.section(name)
        if g is None:
            continue
        scale = g.number("std_scale", lambda v: 1e-3 <= v <= 1e3, "must be in [0.001, 1000]")
        floor = g.number("std_floor_n", lambda v: 0.0 <= v <= 1e5, "must be in [0, 1e5] N")
        straight: float | None = None
        if name in STRAIGHT_STD_GROUPS and straight_mode:
            straight = g.number("straight_std_n", lambda v: 0.0 <= v <= 1e5,
                                "must be in [0, 1e5] N")
        g.finish()
        groups[name] = StdCalibration(scale, floor, straight)
    c.finish()
    if len(c.problems) > before or not isinstance(enabled, bool):
        return None
    if not enabled:
        return ConfidenceTuning()
    return ConfidenceTuning(enabled=True, **groups)


KALMAN_RULES: dict[str, tuple[Callable[[float], bool], str]] = {
    "lateral_accel_noise_mps2": (lambda v: 1e-5 <= v <= 10.0, "must be in [1e-5, 10] m/s^2"),
    "lateral_accel_psd_fast": (lambda v: 1e-6 <= v <= 1e8, "must be in [1e-6, 1e8]"),
    "lateral_accel_psd_slow": (lambda v: 1e-6 <= v <= 1e8, "must be in [1e-6, 1e8]"),
    "yaw_rate_noise_radps": (lambda v: 1e-6 <= v <= 1.0, "must be in [1e-6, 1] rad/s"),
    "yaw_psd_fast": (lambda v: 1e-6 <= v <= 1e8, "must be in [1e-6, 1e8]"),
    "yaw_psd_slow": (lambda v: 1e-6 <= v <= 1e8, "must be in [1e-6, 1e8]"),
    "yaw_psd_model": (lambda v: 1e-6 <= v <= 1e8, "must be in [1e-6, 1e8]"),
    "yaw_model_noise_nm": (lambda v: 1e-3 <= v <= 1e6, "must be in [0.001, 1e6] Nm"),
    "yaw_model_forgetting_factor": (lambda v: 0.0 < v <= 1.0, "must be in (0, 1]"),
    "yaw_model_min_speed_mps": (lambda v: 0.5 <= v <= 100.0, "must be in [0.5, 100] m/s"),
    "yaw_model_min_updates": (lambda v: 1 <= v <= 1e7 and v == int(v),
                              "must be a whole number in [1, 1e7]"),
    "wheel_speed_noise_radps": (lambda v: 1e-6 <= v <= 10.0, "must be in [1e-6, 10] rad/s"),
    "wheel_psd": (lambda v: 1e-6 <= v <= 1e10, "must be in [1e-6, 1e10]"),
    "torque_noise_nm": (lambda v: 0.0 <= v <= 1e4, "must be in [0, 1e4] Nm"),
    "torque_noise_fraction": (lambda v: 0.0 <= v <= 1.0, "must be in [0, 1]"),
    "torque_window_half_width": (lambda v: 0 <= v <= 50 and v == int(v),
                                 "must be a whole number in [0, 50] samples"),
    "steer_rate_full_radps": (lambda v: 1e-3 <= v <= 100.0, "must be in [0.001, 100] rad/s"),
    "steer_angle_lowpass_s": (lambda v: 0.0 <= v <= 10.0, "must be in [0, 10] s"),
    "steer_rate_lowpass_s": (lambda v: 0.0 <= v <= 10.0, "must be in [0, 10] s"),
    "excitation_hold_s": (lambda v: 1e-3 <= v <= 100.0, "must be in [0.001, 100] s"),
    "fx_rear_time_constant_s": (lambda v: 0.0 <= v <= 100.0, "must be in [0, 100] s"),
}
"""The rule of every number of the tuning's ``kalman:`` section (params.KalmanTuning)."""


def _kalman(s: Section) -> KalmanTuning | None:
    """The optional ``kalman:`` section: every key of :class:`KalmanTuning` (each optional,
    its default where absent), ``predict_to_step`` a boolean, ``confidence`` as the
    top-level section without the straight mode's ``straight_std_n``."""
    k = s.section("kalman", required=False)
    if k is None:
        return None
    before = len(k.problems)
    values: dict[str, Any] = {}
    for name, (rule, text) in KALMAN_RULES.items():
        if k.has(name):
            x = k.number(name, rule, text, required=False)
            if math.isfinite(x):
                values[name] = int(x) if name in ("yaw_model_min_updates",
                                                  "torque_window_half_width") else x
    if k.has("predict_to_step"):
        flag = k.flag("predict_to_step")
        if flag is not None:
            values["predict_to_step"] = flag
    if k.has("confidence"):
        conf = _confidence(k, straight_mode=False)
        if conf is not None:
            values["confidence"] = conf
    k.finish()
    if len(k.problems) > before:
        return None
    return KalmanTuning(**values)


def _rls(s: Section, name: str, rows: int, params: int) -> RlsTuning | None:
    r = s.section(name)
    if r is None:
        return None
    lam = r.number("forgetting_factor", lambda v: 0.0 < v <= 1.0, "must be in (0, 1]")
    weights = r.numbers("row_weights", rows, _positive, "must be > 0")
    std0 = r.numbers("initial_std", params, _positive, "must be > 0")
    tmin = r.number("covariance_trace_min", _positive, "must be > 0")
    tmax = r.number("covariance_trace_max", _positive, "must be > 0")
    if math.isfinite(tmin) and math.isfinite(tmax) and tmin >= tmax:
        r.problem("covariance_trace_min", tmin, f"must be < covariance_trace_max ({tmax:g})")
    if std0 and all(math.isfinite(v) for v in std0) and math.isfinite(tmax):
        trace0 = sum(v * v for v in std0)
        if trace0 > tmax:
            r.problem("initial_std", list(std0),
                      f"sum of squares ({trace0:g}) must be <= covariance_trace_max ({tmax:g})")
        elif math.isfinite(tmin) and trace0 < tmin:
            r.problem("initial_std", list(std0),
                      f"sum of squares ({trace0:g}) must be >= covariance_trace_min ({tmin:g})")
    r.finish()
    values: list[float] = [lam, tmin, tmax, *weights, *std0]
    if len(weights) != rows or len(std0) != params or not all(math.isfinite(v) for v in values):
        return None
    return RlsTuning(forgetting_factor=lam, row_weights=weights, initial_std=std0,
                     covariance_trace_min=tmin, covariance_trace_max=tmax)


def _modes(s: Section) -> ModeTuning | None:
    m = s.section("modes")
    if m is None:
        return None
    nonneg = "must be >= 0"
    values = (
        m.number("steer_threshold_rad", _non_negative, nonneg),
        m.number("ay_threshold_mps2", _non_negative, nonneg),
        m.number("straight_hold_s", _non_negative, nonneg),
        m.number("combined_hold_s", _non_negative, nonneg),
        m.number("overlap_s", _non_negative, nonneg),
    )
    m.finish()
    if not all(math.isfinite(v) for v in values):
        return None
    return ModeTuning(*values)


def _flag(sec: Section, name: str) -> bool | None:
    raw = sec.get(name)
    if not isinstance(raw, bool):
        if name in sec.data:
            sec.problem(name, raw, "must be true or false")
        return None
    return raw


def _rolling_radius(s: Section) -> RollingRadiusTuning | None:
    """The optional ``rolling_radius`` section: every key required when it is there."""
    r = s.section("rolling_radius")
    if r is None:
        return None
    pos = "must be > 0"
    nonneg = "must be >= 0"
    enabled = _flag(r, "enabled")
    front_from_rear = _flag(r, "front_from_rear")
    lam = r.number("forgetting_factor", lambda v: 0.0 < v <= 1.0, "must be in (0, 1]")
    values = (
        r.number("gnss_speed_std_mps", lambda v: 1e-6 <= v <= 100.0, "must be in [1e-6, 100] m/s"),
        r.number("wheel_speed_std_radps", lambda v: 1e-6 <= v <= 100.0,
                 "must be in [1e-6, 100] rad/s"),
        r.number("min_speed_mps", _positive, pos + " (no radius from a standing car)"),
        r.number("max_steering_wheel_angle_rad", _non_negative, nonneg),
        r.number("max_yaw_rate_radps", _non_negative, nonneg),
        r.number("max_ay_mps2", _non_negative, nonneg),
        r.number("max_ax_mps2", _non_negative, nonneg),
        r.number("max_front_torque_nm", _non_negative, nonneg),
        r.number("max_deviation", lambda v: 0.0 < v < 1.0, "must be in (0, 1)"),
        r.number("hold_s", _non_negative, nonneg),
    )
    min_samples = r.number("min_samples", lambda v: v == int(v) and v >= 2,
                           "must be a whole number >= 2 (the residuals need one)")
    use_std = r.number("use_std_max_m", lambda v: 0.0 < v <= 0.05, "must be in (0, 0.05] m")
    r.finish()
    if enabled is None or front_from_rear is None or not all(
            math.isfinite(v) for v in (lam, *values, min_samples, use_std)):
        return None
    return RollingRadiusTuning(enabled, lam, *values, min_samples=int(min_samples),
                               use_std_max_m=use_std, front_from_rear=front_from_rear)


# --------------------------------------------------------------------------------------
# The bus section of the top-level file
# --------------------------------------------------------------------------------------

BITRATE_MIN_BPS = 5_000
BITRATE_MAX_BPS = 1_000_000
"""Classic CAN's nominal bit rates (a CAN FD data phase is an interface option)."""
RESERVED_BUS_OPTIONS = frozenset({
    "interface", "bustype", "channel", "bitrate", "receive_own_messages", "can_filters",
    "ignore_config", "config_context", "context"})
"""Keyword arguments tireforce sets itself: not allowed among ``bus.options``."""


def parse_bus(s: Section) -> BusParams | None:
    """The ``bus:`` mapping (``s``): interface, channel, optional bitrate [bit/s] and
    options (interface keyword arguments, scalars). Problems go to ``s.problems``; None
    when there are any."""
    from can.interfaces import VALID_INTERFACES  # noqa: PLC0415 -- only with a bus section

    before = len(s.problems)
    interface = s.text("interface")
    if interface and interface not in VALID_INTERFACES:
        s.problem("interface", interface, "not a python-can interface (one of: "
                  + ", ".join(sorted(VALID_INTERFACES)) + ")")
    channel = s.text("channel")
    if s.has("channel") and isinstance(s.data["channel"], str) and not channel.strip():
        s.problem("channel", channel, "must not be empty")
    bitrate: int | None = None
    if s.has("bitrate"):
        raw = s.get("bitrate")
        if isinstance(raw, bool) or not isinstance(raw, int):
            s.problem("bitrate", raw, "must be a whole number of bit/s")
        elif not BITRATE_MIN_BPS <= raw <= BITRATE_MAX_BPS:
            s.problem("bitrate", raw, f"must be in [{BITRATE_MIN_BPS}, {BITRATE_MAX_BPS}] bit/s")
        else:
            bitrate = raw
    options: list[tuple[str, BusOption]] = []
    if s.has("options"):
        sub = s.section("options", required=False)
        if sub is not None:
            for key, value in sub.data.items():
                sub.used.add(key)
                if not isinstance(key, str) or not key.isidentifier():
                    sub.problem(str(key), value, "must be a keyword argument name")
                elif key in RESERVED_BUS_OPTIONS:
                    sub.problem(key, value, "set by tireforce (bus.interface, bus.channel, "
                                            "bus.bitrate), not an option")
                elif not isinstance(value, str | int | float | bool):
                    sub.problem(key, value, "must be a string, number or boolean")
                elif isinstance(value, float) and not math.isfinite(value):
                    sub.problem(key, value, "must be finite")
                else:
                    options.append((key, value))
    s.finish()
    if len(s.problems) > before:
        return None
    return BusParams(interface=interface, channel=channel, bitrate_bps=bitrate,
                     options=tuple(options))


def parse_buses(s: Section) -> tuple[list[tuple[str, BusParams]], str | None]:
    """The ``bus:`` mapping of several buses (``s``): ``buses:`` {NAME: a bus as
    :func:`parse_bus` reads it}, by the profile's bus names, and ``estimates:`` the name of
    the bus the estimate frames go out on."""
    out: list[tuple[str, BusParams]] = []
    sub = s.section("buses")
    if sub is not None:
        for name in list(sub.data):
            one = sub.section(str(name))
            if one is not None:
                params = parse_bus(one)
                if params is not None:
                    out.append((str(name), params))
        sub.finish()
    estimates = s.text("estimates") if s.has("estimates") else None
    if s.has("estimates") and sub is not None and estimates not in sub.data:
        s.problem("estimates", estimates, "must be one of bus.buses: "
                  + ", ".join(map(str, sub.data)) + " (the bus the estimates are sent on)")
    elif not s.has("estimates") and sub is not None and len(sub.data) > 1:
        s.problem("estimates", "missing", "give the bus the estimate frames are sent on, "
                  "one of bus.buses: " + ", ".join(map(str, sub.data)))
    elif not s.has("estimates") and len(out) == 1:
        estimates = out[0][0]
    s.finish()
    return out, estimates


# --------------------------------------------------------------------------------------
# Top-level file and entry points
# --------------------------------------------------------------------------------------


def load_vehicle(path: Path) -> VehicleParams:
    return parse_vehicle(read_yaml_mapping(path), str(path))


def load_tuning(path: Path) -> TuningParams:
    return parse_tuning(read_yaml_mapping(path), str(path))


def load_config(path: Path) -> TireforceConfig:
    """Load the top-level file and the files it names (paths relative to it)."""
    path = Path(path)
    data = read_yaml_mapping(path)
    problems: list[ConfigProblem] = []
    s = Section(str(path), data, "", problems)
    paths: dict[str, Path] = {}
    for key in ("vehicle", "tuning", "profile", "estimates_dbc"):
        if key in ("profile", "estimates_dbc") and not s.has(key):
            s.used.add(key)
            continue
        name = s.text(key)
        if not name:
            continue
        target = (path.parent / name).resolve()
        if not target.is_file():
            s.problem(key, name, f"file not found (looked for {target})")
            continue
        paths[key] = target
    bus: BusParams | None = None
    buses: list[tuple[str, BusParams]] = []
    estimates_bus: str | None = None
    if s.has("bus"):
        bus_section = s.section("bus", required=False)
        if bus_section is not None and bus_section.has("buses"):
            buses, estimates_bus = parse_buses(bus_section)
        elif bus_section is not None:
            bus = parse_bus(bus_section)
    s.finish()
    loaded: dict[str, Any] = {}
    for key, parse in (("vehicle", parse_vehicle), ("tuning", parse_tuning)):
        if key not in paths:
            continue
        try:
            content = read_yaml_mapping(paths[key])
            kind = file_kind(content)
            if kind not in (key, None):  # one line, not one per key of the wrong kind
                s.problem(key, data[key], f"names a {kind} file, not a {key} file "
                                          f"({paths[key]})")
                continue
            loaded[key] = parse(content, str(paths[key]))
        except ConfigError as exc:
            problems.extend(exc.problems)
    if problems:
        raise ConfigError(problems)
    config = TireforceConfig(path=path, vehicle_path=paths["vehicle"],
                             tuning_path=paths["tuning"], vehicle=loaded["vehicle"],
                             tuning=loaded["tuning"], profile_path=paths.get("profile"),
                             estimates_dbc_path=paths.get("estimates_dbc"), bus=bus,
                             buses=tuple(buses), estimates_bus=estimates_bus)
    check_combination(config)
    return config


def check_combination(config: TireforceConfig) -> None:
    """Rules that need both the vehicle and the tuning file."""
    dt = config.tuning.sample_time_s
    delay = config.vehicle.drive.torque_delay_s
    steps = delay / dt
    if abs(steps - round(steps)) > 1e-6:
        raise ConfigError([ConfigProblem(
            str(config.vehicle_path), "drive.torque_delay_s", _show(delay),
            f"must be a whole number of sample times ({dt:g} s at sample_rate_hz "
            f"{config.tuning.sample_rate_hz:g} in {config.tuning_path})")])


def check_frame_ids(config: TireforceConfig, profile: Any, estimates_db: Any) -> None:
    """Frame ID clashes, which the DBC loader lets through (the last message of an ID
    wins, so another message's frames would be decoded with its layout): two messages of
    the input DBC with one ID where the profile uses one of them, and an estimate message
    with the ID of a message of the input DBC (tireforce's frames would collide with the
    car's on the bus). Raises :class:`ConfigError`.

    :param profile: the loaded :class:`~tireforce.can.profile.Profile`.
    :param estimates_db: the estimates DBC (a cantools database).
    """
    problems: list[ConfigProblem] = []
    inputs = profile.database.messages
    used: dict[str, str] = {}  # message -> the first input that uses it
    for name, mapping in profile.inputs.items():
        used.setdefault(mapping.layout.message, name)
    by_id: dict[tuple[int, bool], Any] = {}
    for msg in inputs:
        key = (int(msg.frame_id), bool(msg.is_extended_frame))
        first = by_id.setdefault(key, msg)
        if first is msg:
            continue
        mine = first if first.name in used else msg if msg.name in used else None
        if mine is not None:
            other = msg if mine is first else first
            problems.append(ConfigProblem(
                str(profile.path), f"inputs.{used[mine.name]}.signal",
                _show(f"{mine.name}.{profile.inputs[used[mine.name]].layout.name}"),
                f"message {mine.name} has the frame ID {key[0]:#x} of message {other.name} "
                f"in {profile.dbc_path}: their frames cannot be told apart"))
    if config.estimates_dbc_path is not None:
        for msg in estimates_db.messages:
            clash = by_id.get((int(msg.frame_id), bool(msg.is_extended_frame)))
            if clash is not None:
                problems.append(ConfigProblem(
                    str(config.path), "estimates_dbc",
                    _show(os.path.relpath(config.estimates_dbc_path, config.path.parent)),
                    f"estimate message {msg.name} has the frame ID {msg.frame_id:#x} of the "
                    f"car's message {clash.name} in {profile.dbc_path}: they would collide "
                    "on the bus"))
    if problems:
        raise ConfigError(problems)


class FrameIdClashFilter(logging.Filter):
    """Drops cantools' warning about two messages of one frame ID ("Overwriting message
    ... in the frame id to message dictionary"): :func:`check_frame_ids` reports the clashes
    that matter as a configuration error, one line each."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "in the frame id to message dictionary" not in str(record.msg)


CANTOOLS_DATABASE_LOGGER = "cantools.database.can.database"


_TOP_KEYS = frozenset({"vehicle", "tuning", "profile", "estimates_dbc", "bus"})
_VEHICLE_KEYS = frozenset({
    "name", "mass_kg", "yaw_inertia_kgm2", "wheelbase_m", "cog_to_front_axle_m",
    "track_front_m", "track_rear_m", "drag_area_m2", "air_density_kgpm3", "wheel_inertia_kgm2",
    "rolling_radius_m", "rolling_resistance_offset_m", "roll_stiffness_front_nmprad",
    "roll_stiffness_rear_nmprad", "roll_centre_height_front_m", "roll_centre_height_rear_m",
    "cog_height_m", "cog_above_roll_axis_m", "steering_ratio", "drive",
    "max_steering_wheel_angle_rad", "pitch_stiffness_nmprad", "brakes", "roll_inertia_kgm2",
    "roll_damping_nmsprad"})
_TUNING_KEYS = frozenset({"sample_rate_hz", "warmup_s", "wheel_force_rls", "straight_rls",
                          "combined_rls", "modes", "online_mass", "brakes", "rolling_radius",
                          "confidence", "method", "kalman"})
_PROFILE_KEYS = frozenset({"dbc", "dbc_strict", "log_channel", "messages", "inputs"})


def file_kind(data: Mapping[str, Any]) -> str | None:
    """Which kind of file ``data`` is, by the most keys it shares with a kind (so that a
    misspelled key does not hide the file's other problems); None if it shares none."""
    keys = set(map(str, data))
    scores = {kind: len(keys & known) for kind, known in (
        ("top-level configuration", _TOP_KEYS), ("vehicle", _VEHICLE_KEYS),
        ("tuning", _TUNING_KEYS), ("signal profile", _PROFILE_KEYS))}
    best = max(scores, key=lambda k: scores[k])
    return best if scores[best] > 0 else None


def check_file(path: Path) -> str:
    """Validate one file of any kind, telling the kind by its keys; returns the kind.

    A vehicle or tuning file alone is checked for its own rules; the rules that need both
    (the torque delay in whole sample times) and the signal profile (which needs the
    vehicle's rolling radii and the DBC) are checked through the top-level file."""
    data = read_yaml_mapping(path)
    kind = file_kind(data)
    if kind == "top-level configuration":
        config = load_config(path)
        # the CAN layer imports this module: import it here, when a file names it
        from tireforce.can.estimate_frames import load_estimates_database  # noqa: PLC0415
        from tireforce.can.profile import load_profile  # noqa: PLC0415

        problems: list[ConfigProblem] = []
        profile: Any = None
        if config.profile_path is not None:
            try:
                profile = load_profile(config.profile_path, config.vehicle)
            except ConfigError as exc:
                problems.extend(exc.problems)
        estimates: Any = None
        if config.estimates_dbc_path is not None:
            try:
                estimates = load_estimates_database(config.estimates_dbc_path)
            except ConfigError as exc:
                problems.extend(exc.problems)
        if problems:
            raise ConfigError(problems)
        if profile is not None:
            check_frame_ids(config, profile, estimates)
        return kind
    if kind == "signal profile":
        raise ConfigError([ConfigProblem(
            str(path), "(file)", "signal profile",
            "a profile is checked through the top-level file that names it (it needs the "
            "vehicle's rolling radii)")])
    if kind == "vehicle":
        parse_vehicle(data, str(path))
        return kind
    if kind == "tuning":
        parse_tuning(data, str(path))
        return kind
    raise ConfigError([ConfigProblem(
        str(path), "(file)", ", ".join(sorted(map(str, data))) or "no keys",
        "not a tireforce file: a top-level file has 'vehicle' and 'tuning', a vehicle file "
        "'mass_kg', a tuning file 'sample_rate_hz'")])
