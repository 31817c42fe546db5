"""Perturbed vehicles: what the estimator believes when its parameters are wrong.

The simulator always drives the true vehicle (the configuration's); a *case* gives the
estimator a changed copy of it. A perturbed vehicle is validated by the project's own rules
(:func:`tireforce.config.parse_vehicle`, through the vehicle's mapping form), so a
perturbation that makes the car impossible (lf >= L, a roll stiffness that cannot hold the
body, ...) is a :class:`~tireforce.config.ConfigError` naming the key and the rule.

``--perturb KEY=VALUE``: KEY is a numeric field of the vehicle file
(:data:`PERTURBABLE_KEYS`), VALUE absolute (``mass_kg=1400``) or relative (``mass_kg=x0.85``);
``rolling_radius_m`` sets all four wheels (relative: each wheel scaled).

h' (``cog_above_roll_axis_m``) follows the CoG: unless it is perturbed itself, the perturbed
vehicle keeps h' - (h - z_axis), where z_axis is the roll axis height under the CoG
(from the roll centres, lf and L). For a file that derives h' that difference is 0 and h'
is derived again from the perturbed values; so doubling h raises h' by h (the roll axis
stays where the suspension puts it), and moving lf moves the point of the roll axis under
the CoG.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from tireforce.config import ConfigError, ConfigProblem, parse_vehicle
from tireforce.params import TireforceConfig, TuningParams, VehicleParams, WheelValues

PERTURBABLE_KEYS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(VehicleParams)
    if f.name not in ("name", "drive", "brakes", "pitch_stiffness_nmprad", "roll_inertia_kgm2",
                      "roll_damping_nmsprad"))
"""The vehicle fields ``--perturb`` accepts (every numeric field of the vehicle file)."""

PERTURB_RULE = ("KEY=VALUE with KEY a vehicle parameter and VALUE a number (absolute, "
                "mass_kg=1400) or xFACTOR (relative, mass_kg=x0.85)")

NOMINAL = "nominal"
"""The name of the case with the configuration's own vehicle."""

REAR_MASS_KG = 200.0
"""The mass the ``rear_mass_-200kg`` case removes at the rear axle."""


@dataclass(frozen=True)
class Perturbation:
    """One ``KEY=VALUE``: ``value`` is absolute, or a factor when ``relative``."""

    key: str
    value: float
    relative: bool
    text: str
    """As given on the command line."""

    def apply(self, nominal: float) -> float:
        return nominal * self.value if self.relative else self.value


Changes = dict[str, float | WheelValues]
"""Vehicle field -> its new value (``rolling_radius_m``: a WheelValues)."""


@dataclass(frozen=True)
class Case:
    """One estimator configuration to validate: ``changes`` gives, from the nominal
    vehicle, the new value of each field the case changes (besides h', which follows the
    CoG as the module docstring says)."""

    name: str
    """Safe in file names: ``<scenario>.<name>.png``."""
    description: str
    changes: Callable[[VehicleParams], Changes]
    estimator_config: TireforceConfig | None = None
    """When set, the estimator runs with this configuration (its own vehicle file, tuning
    and profile, e.g. the engine's torque estimate as the torque source) before
    ``changes``; the simulator keeps the validated configuration's vehicle."""
    tuning: Callable[[TuningParams, VehicleParams], TuningParams] | None = None
    """When set, the estimator's tuning changed from (its tuning, the nominal vehicle)."""


def _problem(key: str, value: str, rule: str) -> ConfigError:
    return ConfigError([ConfigProblem("--perturb", key, value, rule)])


def parse_perturbation(text: str) -> Perturbation:
    """Parse one ``KEY=VALUE``; a :class:`ConfigError` (one line) when it is not one."""
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key or not raw:
        raise _problem(key or "(no key)", repr(text), f"must be {PERTURB_RULE}")
    if key not in PERTURBABLE_KEYS:
        close = difflib.get_close_matches(key, PERTURBABLE_KEYS, n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise _problem(key, repr(text), f"unknown vehicle parameter ({hint}one of "
                                        + ", ".join(PERTURBABLE_KEYS) + ")")
    relative = raw[:1] in ("x", "X")
    try:
        value = float(raw[1:] if relative else raw)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise _problem(key, repr(text), f"must be {PERTURB_RULE}")
    return Perturbation(key, value, relative, text)


def _scaled_wheels(w: WheelValues, factor: float) -> WheelValues:
    return WheelValues(w.fl * factor, w.fr * factor, w.rl * factor, w.rr * factor)


def perturbation_case(texts: Sequence[str]) -> Case:
    """The one case of all ``--perturb`` flags together, named from them
    (``mass_kg=x0.85 cog_height_m=0.6`` -> ``mass_kg_x0_85,cog_height_m_0_6``)."""
    perturbations = [parse_perturbation(t) for t in texts]
    if not perturbations:
        raise _problem("(no key)", "''", f"must be {PERTURB_RULE}")
    seen: set[str] = set()
    for p in perturbations:
        if p.key in seen:
            raise _problem(p.key, repr(p.text), "given twice")
        seen.add(p.key)
    label = " ".join(f"{p.key}={'x' if p.relative else ''}{p.value:g}" for p in perturbations)
    name = re.sub(r"[^A-Za-z0-9_+,\-]", "_", label.replace(" ", ","))

    def changes(v: VehicleParams) -> Changes:
        out: Changes = {}
        for p in perturbations:
            if p.key == "rolling_radius_m":
                out[p.key] = (_scaled_wheels(v.rolling_radius_m, p.value) if p.relative
                              else WheelValues(p.value, p.value, p.value, p.value))
            else:
                out[p.key] = p.apply(float(getattr(v, p.key)))
        return out

    return Case(name, f"--perturb {label}", changes)


# --------------------------------------------------------------------------------------
# The paper's sensitivity cases (Albinsson et al. 2014, Fig. 6 and the text around it)
# --------------------------------------------------------------------------------------


def _rear_mass_removed(v: VehicleParams) -> Changes:
    """The estimator believes the car without ``REAR_MASS_KG`` at the rear axle: the rest
    has m' = m - dm, its CoG at lf' = (m lf - dm L) / m' from the front axle (lr' = m lr /
    m'), and its own yaw inertia by the parallel-axis theorem for two bodies, Iz' = Iz -
    dm lr lr' (= Iz - mu d^2 with mu = dm m' / m and d = lr' the distance of the point mass
    from the rest's CoG). The point mass is taken at the CoG height: h is unchanged."""
    dm = REAR_MASS_KG
    m, lf, wheelbase = v.mass_kg, v.cog_to_front_axle_m, v.wheelbase_m
    lr = wheelbase - lf
    m_rest = m - dm
    lr_rest = m * lr / m_rest
    return {"mass_kg": m_rest, "cog_to_front_axle_m": wheelbase - lr_rest,
            "yaw_inertia_kgm2": v.yaw_inertia_kgm2 - dm * lr * lr_rest}


def _scaled(*keys: str, factor: float) -> Callable[[VehicleParams], Changes]:
    def changes(v: VehicleParams) -> Changes:
        out: Changes = {}
        for key in keys:
            if key == "rolling_radius_m":
                out[key] = _scaled_wheels(v.rolling_radius_m, factor)
            else:
                out[key] = float(getattr(v, key)) * factor
        return out
    return changes


SENSITIVITY_CASES: dict[str, Case] = {c.name: c for c in (
    Case("rear_mass_-200kg", "200 kg less at the rear axle: m - 200 kg, lf of the car "
         "without it, Iz less the point mass's parallel-axis share (h' follows lf)",
         _rear_mass_removed),
    Case("rear_mass_-200kg_load_at_rear", "as rear_mass_-200kg, the estimator told that a "
         "load the configuration does not know sits on the rear axle (online_mass."
         "load_from_front_axle_m = L): its online mass moves lf and Iz",
         _rear_mass_removed, tuning=lambda t, v: dataclasses.replace(
             t, online_mass=dataclasses.replace(t.online_mass,
                                                load_from_front_axle_m=v.wheelbase_m))),
    Case("cog_height_x2", "CoG height h x2 in the load transfer, h' (the roll) as "
         "configured: the paper's Fig. 7, whose model has h and h' as separate parameters",
         lambda v: {"cog_height_m": 2.0 * v.cog_height_m,
                    "cog_above_roll_axis_m": v.cog_above_roll_axis_m}),
    Case("roll_stiffness_x2", "roll stiffness x2, front and rear",
         _scaled("roll_stiffness_front_nmprad", "roll_stiffness_rear_nmprad", factor=2.0)),
    Case("yaw_inertia_+20pct", "yaw inertia Iz +20 %", _scaled("yaw_inertia_kgm2", factor=1.2)),
    Case("yaw_inertia_-20pct", "yaw inertia Iz -20 %", _scaled("yaw_inertia_kgm2", factor=0.8)),
    Case("rolling_radius_+2pct", "rolling radius +2 %, all four wheels",
         _scaled("rolling_radius_m", factor=1.02)),
    Case("rolling_radius_-2pct", "rolling radius -2 %, all four wheels",
         _scaled("rolling_radius_m", factor=0.98)),
    Case("mass_+15pct", "mass m +15 % (lf and Iz unchanged)", _scaled("mass_kg", factor=1.15)),
    Case("mass_-15pct", "mass m -15 % (lf and Iz unchanged)", _scaled("mass_kg", factor=0.85)),
)}
"""The paper's sensitivity cases by name, in the paper's order."""

NOMINAL_CASE = Case(NOMINAL, "the configuration's own vehicle (the true one)", lambda v: {})

ALL_SENSITIVITY = "all"


def sensitivity_cases(names: Sequence[str]) -> list[Case]:
    """The named cases (``all``: every one), each once, in :data:`SENSITIVITY_CASES` order;
    an unknown name is a :class:`ConfigError`."""
    wanted: set[str] = set()
    for name in names:
        if name == ALL_SENSITIVITY:
            wanted.update(SENSITIVITY_CASES)
        elif name in SENSITIVITY_CASES:
            wanted.add(name)
        else:
            raise ConfigError([ConfigProblem(
                "--sensitivity", name, repr(name),
                "unknown case (one of " + ", ".join(SENSITIVITY_CASES) + ", all)")])
    return [case for name, case in SENSITIVITY_CASES.items() if name in wanted]


# --------------------------------------------------------------------------------------
# Applying a case
# --------------------------------------------------------------------------------------


def _roll_axis_at_cog_m(v: Mapping[str, Any]) -> float:
    """Height of the roll axis under the CoG [m], as config.parse_vehicle derives it."""
    h_f, h_r = v["roll_centre_height_front_m"], v["roll_centre_height_rear_m"]
    return float(h_f + (h_r - h_f) * v["cog_to_front_axle_m"] / v["wheelbase_m"])


def vehicle_mapping(v: VehicleParams) -> dict[str, Any]:
    """``v`` in the form of a vehicle file (what :func:`config.parse_vehicle` reads)."""
    data: dict[str, Any] = {}
    for f in dataclasses.fields(v):
        value = getattr(v, f.name)
        if isinstance(value, WheelValues):
            value = dataclasses.asdict(value)
        elif f.name == "drive":
            drive = dataclasses.asdict(value)
            engine = drive.pop("engine")
            awd = value.layout == "all_wheel_drive"
            if engine is not None:
                drive["engine"] = {"gear_ratios": list(engine["gear_ratios"]),
                                   "split_left": engine["split_left"]}
                if awd:
                    drive["engine"]["front_share"] = engine["front_share"]
            # each key only where the file may have it (config.DRIVE's keys' when)
            if value.torque_source != "axle":
                del drive["split_left"]
            if not awd or engine is not None:
                del drive["front_share"]
            value = drive
        elif value is None:  # an optional key or section absent
            continue
        elif f.name == "brakes":
            value = dataclasses.asdict(value)
        data[f.name] = value
    return data


def apply_changes(v: VehicleParams, changes: Changes, source: str) -> VehicleParams:
    """The vehicle ``v`` with ``changes``, validated by :func:`config.parse_vehicle`
    (problems name ``source`` as their file); h' follows as the module docstring says."""
    for key in changes:
        if key not in PERTURBABLE_KEYS:
            raise ValueError(f"{key!r} is not a perturbable vehicle field")
    nominal = vehicle_mapping(v)
    data = dict(nominal)
    for key, value in changes.items():
        data[key] = dataclasses.asdict(value) if isinstance(value, WheelValues) else value
    if "cog_above_roll_axis_m" not in changes:
        # keep h' - (h - z_axis): 0 for a file that derives h', which is then derived anew
        offset = v.cog_above_roll_axis_m - (v.cog_height_m - _roll_axis_at_cog_m(nominal))
        del data["cog_above_roll_axis_m"]
        if abs(offset) > 1e-9:
            data["cog_above_roll_axis_m"] = (data["cog_height_m"] - _roll_axis_at_cog_m(data)
                                             + offset)
    return parse_vehicle(data, source)


def case_config(config: TireforceConfig, case: Case) -> TireforceConfig:
    """``config`` (or the case's own estimator configuration) with the estimator's vehicle
    of ``case``."""
    base = case.estimator_config or config
    source = f"{base.vehicle_path} (case {case.name})"
    vehicle = apply_changes(base.vehicle, case.changes(base.vehicle), source)
    tuning = base.tuning if case.tuning is None else case.tuning(base.tuning, base.vehicle)
    return dataclasses.replace(base, vehicle=vehicle, tuning=tuning)


def config_case(config: TireforceConfig) -> Case:
    """A case whose estimator runs with another top-level configuration (``--case-config``),
    named after its file: e.g. ``tireforce_engine`` (the engine's torque estimate)."""
    name = re.sub(r"[^A-Za-z0-9_+,\-]", "_", config.path.stem)
    return Case(name, f"the estimator configured by {config.path}", lambda _v: {}, config)


def changed_fields(nominal: VehicleParams, perturbed: VehicleParams) -> dict[str, tuple[Any, Any]]:
    """Field -> (nominal, perturbed) of every field that differs (exactly)."""
    return {f.name: (getattr(nominal, f.name), getattr(perturbed, f.name))
            for f in dataclasses.fields(nominal)
            if getattr(nominal, f.name) != getattr(perturbed, f.name)}
