"""Configuration: YAML files loaded into frozen, typed dataclasses, with validation.

Three kinds of file:

* the top-level file (``config/tireforce.yaml``) names the vehicle file and the tuning file
  by paths relative to itself, and may hold the live daemon's ``bus:`` (interface, channel,
  bitrate, options);
* the vehicle file holds Table 1 of the paper plus the drive layout;
* the tuning file holds the estimator's sample rate, forgetting factors, row weights,
  mode thresholds and covariance bounds.

Each kind's keys are a schema (:data:`TOP`, :data:`VEHICLE`, :data:`TUNING` and the
mappings they nest: tables of :mod:`tireforce.config_schema`), which the reader walks and
:mod:`tireforce.config_reference` documents: each key's unit, default, rule and meaning, the
rules across keys by name, written once.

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

import logging
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from tireforce.config_file import (
    ConfigError,
    ConfigProblem,
    Section,
    load_yaml_text,
    read_yaml_mapping,
    show,
)
from tireforce.config_schema import Key, Rule, Schema, Values, finite, read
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
    "TOP",
    "TUNING",
    "VEHICLE",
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
    "load_yaml_text",
    "parse_bus",
    "parse_tuning",
    "parse_vehicle",
    "read_yaml_mapping",
]


def _positive(v: float) -> bool:
    return v > 0.0


def _non_negative(v: float) -> bool:
    return v >= 0.0


def _in(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False
        ) -> Callable[[float], bool]:
    """The test of a number in [lo, hi] (an open end where said)."""
    def test(v: float) -> bool:
        return (lo < v if lo_open else lo <= v) and (v < hi if hi_open else v <= hi)
    return test


def _whole(lo: float, hi: float = math.inf) -> Callable[[float], bool]:
    def test(v: float) -> bool:
        return v == int(v) and lo <= v <= hi
    return test


POS, NONNEG = "must be > 0", "must be >= 0"
UNIT_INTERVAL = "must be in (0, 1]"


def _pos(name: str, unit: str, doc: str, **kw: Any) -> Key:
    return Key(name, "number", doc, unit=unit, test=_positive, rule=kw.pop("rule", POS), **kw)


def _nonneg(name: str, unit: str, doc: str, **kw: Any) -> Key:
    return Key(name, "number", doc, unit=unit, test=_non_negative, rule=NONNEG, **kw)


# --------------------------------------------------------------------------------------
# Vehicle file
# --------------------------------------------------------------------------------------

MAX_PITCH_GRADIENT_RADPMPS2 = 0.01
"""The largest steady-state pitch angle per m/s^2 a vehicle file may give (5.6 deg/g)."""
ROLL_DAMPING_RATIO_RANGE = (0.05, 2.0)
"""The roll mode's damping ratio d / (2 sqrt((c_f + c_r - m g h') Ixx)) a vehicle file may
give (passenger cars 0.2-0.6): outside, a value in the wrong unit (Nm s/deg) or not the
sum of front and rear."""
PLAUSIBLE_MAXIMA: dict[str, tuple[float, str]] = {
    "mass_kg": (100_000.0, "kg (a mass in g or lb?)"),
    "wheelbase_m": (10.0, "m (a length in mm or cm?)"),
    "track_front_m": (5.0, "m (a length in mm or cm?)"),
    "track_rear_m": (5.0, "m (a length in mm or cm?)"),
    "cog_height_m": (5.0, "m (a length in mm or cm?)"),
    "rolling_radius_m": (2.0, "m (a radius in mm or cm, or the diameter?)"),
}
"""Upper bounds of road vehicles, far beyond any car: a value above is in the wrong unit
(checked in this order, by the vehicle's rule ``plausible_magnitudes``)."""
BRAKE_GAIN_MIN_NMPBAR = 1.0
"""Below this a brake gain is in the wrong unit (Nm/kPa: 100x too small); a small car's rear
drum brake has about 10 Nm/bar."""
BRAKE_GAIN_MAX_NMPBAR = 5000.0
"""Above this a brake gain is in the wrong unit or not per wheel and bar: a heavy truck's air
disc brake has about 2000 Nm/bar, a passenger car's 15-60."""
WHEELS = ("fl", "fr", "rl", "rr")


def _read_wheel_values(s: Section, key: Key, values: Values) -> WheelValues | None:
    """A positive value for all wheels, or a mapping with one per wheel (fl, fr, rl, rr)."""
    name = key.name
    if isinstance(s.data.get(name), dict):
        sub = s.section(name)
        if sub is None:
            return None
        per_wheel = [sub.number(k.name, k.test, k.rule) for k in key.nested.keys]
        sub.finish()
        if not finite(*per_wheel):
            return None
        return WheelValues(*per_wheel)
    value = s.number(name, key.test, key.rule)
    if not math.isfinite(value):
        return None
    return WheelValues(value, value, value, value)


def _cog_within_wheelbase(s: Section, v: Values) -> None:
    lf, wheelbase = v["cog_to_front_axle_m"], v["wheelbase_m"]
    if finite(lf, wheelbase) and lf >= wheelbase:
        s.problem("cog_to_front_axle_m", lf, f"must be < wheelbase_m ({wheelbase:g})")


def _offset_within_radius(s: Section, v: Values) -> None:
    e, radius = v["rolling_resistance_offset_m"], v["rolling_radius_m"]
    if math.isfinite(e) and radius is not None and e >= min(radius.fl, radius.fr):
        s.problem("rolling_resistance_offset_m", e, "must be smaller than the rolling radius")


def _pitch_gradient(s: Section, v: Values) -> None:
    k_pitch, m, h = v["pitch_stiffness_nmprad"], v["mass_kg"], v["cog_height_m"]
    if k_pitch is None or not finite(k_pitch, m, h):
        return
    # a pitch gradient m h / (k - m g h) of at most 0.01 rad per m/s^2 (5.6 deg/g;
    # passenger cars 1-3): k >= m h (100 + g)
    k_min = m * h * (1.0 / MAX_PITCH_GRADIENT_RADPMPS2 + GRAVITY_MPS2)
    if k_pitch < k_min:
        s.problem("pitch_stiffness_nmprad", k_pitch,
                  f"must be >= {k_min:.6g} Nm/rad (a pitch gradient of at most 5.6 "
                  "deg/g; passenger cars 1-3 deg/g): a value in Nm/deg?")


def _cog_above_roll_axis(s: Section, v: Values) -> None:
    """h' given, or derived: the CoG's height above the roll axis (which joins the two roll
    centres) under the CoG."""
    if v["cog_above_roll_axis_m"] is not None:
        return
    lf, wheelbase = v["cog_to_front_axle_m"], v["wheelbase_m"]
    h_f, h_r, h = v["roll_centre_height_front_m"], v["roll_centre_height_rear_m"], v["cog_height_m"]
    axis_at_cog = math.nan
    if finite(lf, wheelbase, h_f, h_r):
        axis_at_cog = h_f + (h_r - h_f) * lf / wheelbase  # roll axis height under the CoG [m]
    h_prime = h - axis_at_cog
    if math.isfinite(h_prime) and h_prime <= 0.0:
        s.problem("cog_height_m", h,
                  f"must be above the roll axis (roll axis at the CoG: {axis_at_cog:.4g} m)")
        h_prime = math.nan
    v["cog_above_roll_axis_m"] = h_prime


def _roll_centres_below_cog(s: Section, v: Values) -> None:
    h = v["cog_height_m"]
    for key in ("roll_centre_height_front_m", "roll_centre_height_rear_m"):
        hc = v[key]
        if finite(hc, h) and hc >= h:
            s.problem(key, hc, f"must be below cog_height_m ({h:g})")


def _roll_stiffness_holds_body(s: Section, v: Values) -> None:
    c_f, c_r = v["roll_stiffness_front_nmprad"], v["roll_stiffness_rear_nmprad"]
    m, h_prime = v["mass_kg"], v["cog_above_roll_axis_m"]
    if finite(c_f, c_r, m, h_prime):
        gravity_moment = m * GRAVITY_MPS2 * h_prime  # m g h' [Nm/rad]
        if c_f + c_r <= gravity_moment:
            s.problem("roll_stiffness_front_nmprad", c_f,
                      f"roll_stiffness_front + rear must exceed m*g*h' ({gravity_moment:.6g} "
                      "Nm/rad), else the body has no static roll equilibrium")


def _roll_damping_ratio(s: Section, v: Values) -> None:
    damping, inertia = v["roll_damping_nmsprad"], v["roll_inertia_kgm2"]
    if damping is None or not math.isfinite(damping):
        return
    c_f, c_r = v["roll_stiffness_front_nmprad"], v["roll_stiffness_rear_nmprad"]
    m, h_prime = v["mass_kg"], v["cog_above_roll_axis_m"]
    s_f, s_r = v["track_front_m"], v["track_rear_m"]
    if not finite(c_f, c_r, m, h_prime, s_f, s_r):
        return
    c_net = c_f + c_r - m * GRAVITY_MPS2 * h_prime
    if c_net <= 0.0:
        return
    ixx = inertia if inertia is not None and math.isfinite(inertia) else (
        roll_inertia_estimate_kgm2(m, h_prime, 0.5 * (s_f + s_r)))
    ratio = damping / (2.0 * math.sqrt(c_net * ixx))
    lo, hi = ROLL_DAMPING_RATIO_RANGE
    if not lo <= ratio <= hi:
        s.problem("roll_damping_nmsprad", damping,
                  f"gives a roll damping ratio of {ratio:.3g} (must be in [{lo:g}, {hi:g}]; "
                  f"passenger cars 0.2-0.6): the sum of front and rear, in Nm s/rad?")


def _plausible_magnitudes(s: Section, v: Values) -> None:
    """Values in the wrong unit (mm for m, g for kg): beyond :data:`PLAUSIBLE_MAXIMA`."""
    radius: WheelValues | None = v["rolling_radius_m"]
    for name, (limit, unit) in PLAUSIBLE_MAXIMA.items():
        raw = s.data.get(name)
        if name == "rolling_radius_m":
            if radius is None:
                continue
            values = ([(f"{name}.{w}", getattr(radius, w)) for w in WHEELS]
                      if isinstance(raw, dict) else [(name, radius.fl)])
        elif isinstance(raw, int | float) and not isinstance(raw, bool):
            values = [(name, float(raw))]
        else:
            continue
        for key, value in values:
            if math.isfinite(value) and value > limit:
                s.problems.append(ConfigProblem(s.file, key, show(value),
                                                f"must be <= {limit:g} {unit}"))
                break


_SHARE_RULE = "must be in [0, 1] (the front axle's share of the drive torque)"
_FIXED_SHARE = {"front_wheel_drive": 1.0, "rear_wheel_drive": 0.0}

ENGINE = Schema("engine", "The engine torque source: wheel torque = engine torque x the "
                "engaged gear's ratio x the axle's share x the split.", (
    Key("gear_ratios", "numbers", "total ratio engine -> driven wheels (gearbox x final "
        "drive) per gear, gear 1 first", test=_positive, rule=POS),
    Key("split_left", "number", "the share of an axle's torque on its left wheel (0.5: open "
        "differential)", test=_in(0.0, 1.0), rule="must be in [0, 1]"),
    Key("front_share", "number", "the centre differential's share of the engine's torque on "
        "the front axle", default=None, default_doc="1 front-, 0 rear-wheel drive",
        when="only for all_wheel_drive, and required then", test=_in(0.0, 1.0, True, True),
        rule="must be in (0, 1): the centre differential's share of the engine's torque on "
             "the front axle"),
))

DRIVE = Schema("drive", "The drive: which axles are driven, where their torque comes from "
               "and how much it leads the other signals.", (
    Key("layout", "choice", "the driven axles (eq. 4 runs on their wheels; the other axle's "
        "force comes from the longitudinal balance, eq. 5)", choices=DRIVE_LAYOUTS),
    Key("torque_source", "choice", "measured: one torque per driven wheel; axle: one per "
        "driven axle (split by split_left); engine: the engine's torque x the engaged gear's "
        "ratio", choices=TORQUE_SOURCES),
    Key("torque_delay_s", "number", "how much the torque signal leads the other signals (the "
        "estimator delays it by this); a whole number of sample times", unit="s",
        test=_in(0.0, 1.0), rule="must be in [0, 1] s"),
    Key("engine", "section", "the engine's gear ratios and split", schema=ENGINE,
        when="only with torque_source: engine, and required then", default=None),
    Key("split_left", "number", "the left wheel's share of an axle torque (0.5: open "
        "differential)", default=0.5, when="only with torque_source: axle (an engine's split "
        "is engine.split_left)", test=_in(0.0, 1.0),
        rule="must be in [0, 1] (the left wheel's share of an axle torque; 0.5: open "
             "differential)"),
    Key("front_share", "number", "the front axle's share of the drive torque the degraded "
        "mode (no torque signal) assumes", default=0.5,
        default_doc="1 front-, 0 rear-wheel drive, 0.5 all-wheel drive",
        when="only for all_wheel_drive without an engine (an engine's is "
             "engine.front_share)", test=_in(0.0, 1.0, True, True),
        rule=_SHARE_RULE[:-1] + " the degraded mode assumes without a torque signal)"),
))


def _read_drive(s: Section, key: Key, values: Values) -> DriveLayout | None:
    """The ``drive:`` section: the layout, one torque source for the driven axles, the
    delay, and the source's own keys (``engine:``; ``split_left`` of an axle torque;
    ``front_share`` of an all-wheel-drive car). Each key only where it means something
    (the keys' ``when``)."""
    d = s.section(key.name)
    if d is None:
        return None
    k = DRIVE.by_name
    layout = d.text("layout", k["layout"].choices)
    source = d.text("torque_source", k["torque_source"].choices)
    dk = k["torque_delay_s"]
    delay = d.number(dk.name, dk.test, dk.rule)
    engine: EngineDrive | None = None
    if source == "engine":
        e = d.section("engine")
        if e is not None:
            ek = ENGINE.by_name
            ratios = e.numbers("gear_ratios", None, _positive, ek["gear_ratios"].rule)
            sk = ek["split_left"]
            split = e.number(sk.name, sk.test, sk.rule)
            share = _FIXED_SHARE.get(layout, math.nan)
            fk = ek["front_share"]
            if layout == "all_wheel_drive":
                share = e.number(fk.name, fk.test, fk.rule)
            elif e.has(fk.name):
                e.used.add(fk.name)  # one line: not also an "unknown key"
                e.problem(fk.name, e.data[fk.name], "only for all_wheel_drive")
            e.finish()
            if ratios and finite(*ratios, split, share):
                engine = EngineDrive(gear_ratios=ratios, split_left=split, front_share=share)
    elif d.has("engine"):
        d.section("engine", required=False)
        d.problem("engine", d.data["engine"], "only allowed with torque_source: engine")
    sk = k["split_left"]
    split_left = float(sk.default)  # type: ignore[arg-type]
    if d.has(sk.name):
        if source == "axle":
            split_left = d.number(sk.name, sk.test, sk.rule)
        else:
            d.used.add(sk.name)
            d.problem(sk.name, d.data[sk.name], "only with torque_source: axle "
                      "(an engine's split is engine.split_left)")
    fk = k["front_share"]
    front_share = _FIXED_SHARE.get(layout, float(fk.default))  # type: ignore[arg-type]
    if engine is not None:
        front_share = engine.front_share
    if d.has(fk.name):
        if layout == "all_wheel_drive" and source != "engine":
            front_share = d.number(fk.name, fk.test, fk.rule)
        else:
            d.used.add(fk.name)
            d.problem(fk.name, d.data[fk.name], "only for all_wheel_drive "
                      "without an engine (an engine's is engine.front_share)")
    d.finish()
    if not layout or not source or not math.isfinite(delay):
        return None
    if source == "engine" and engine is None:
        return None
    if not finite(split_left, front_share):
        return None
    return DriveLayout(layout=layout, torque_source=source, torque_delay_s=delay, engine=engine,
                       split_left=split_left, front_share=front_share)


def _read_rear_wheel_inertia(s: Section, key: Key, values: Values) -> float | None:
    """Eq. 4 on the rear wheels needs their inertia: required for a driven rear axle."""
    drive: DriveLayout | None = values["drive"]
    if s.has(key.name) or (drive is not None and drive.rear_driven):
        return s.number(key.name, key.test, key.rule)
    return None


def _build_brake_gains(v: Values) -> BrakeGains | None:
    gains = (v["gain_front_nmpbar"], v["gain_rear_nmpbar"])
    if not finite(*gains):
        return None
    return BrakeGains(gain_front_nmpbar=gains[0], gain_rear_nmpbar=gains[1])


_BRAKE_GAIN_RULE = (f"must be in [{BRAKE_GAIN_MIN_NMPBAR:g}, {BRAKE_GAIN_MAX_NMPBAR:g}] Nm/bar "
                    "per wheel (a gain per kPa or MPa, or of the whole axle?)")
BRAKE_GAINS = Schema("brakes", "The friction brakes: brake torque per wheel per bar of the "
                     "brake pressure on the bus. Without it braking makes Fx1, Fx2 and the "
                     "planar estimates invalid, as in the paper.", (
    Key("gain_front_nmpbar", "number", "brake torque of one front wheel per bar",
        unit="Nm/bar", test=_in(BRAKE_GAIN_MIN_NMPBAR, BRAKE_GAIN_MAX_NMPBAR),
        rule=_BRAKE_GAIN_RULE),
    Key("gain_rear_nmpbar", "number", "brake torque of one rear wheel per bar",
        unit="Nm/bar", test=_in(BRAKE_GAIN_MIN_NMPBAR, BRAKE_GAIN_MAX_NMPBAR),
        rule=_BRAKE_GAIN_RULE),
), build=_build_brake_gains)


def _build_vehicle(v: Values) -> VehicleParams | None:
    if v["rolling_radius_m"] is None or v["drive"] is None:
        return None
    return VehicleParams(
        name=v["name"], mass_kg=v["mass_kg"], yaw_inertia_kgm2=v["yaw_inertia_kgm2"],
        cog_to_front_axle_m=v["cog_to_front_axle_m"], wheelbase_m=v["wheelbase_m"],
        track_front_m=v["track_front_m"], track_rear_m=v["track_rear_m"],
        drag_area_m2=v["drag_area_m2"], air_density_kgpm3=v["air_density_kgpm3"],
        wheel_inertia_kgm2=v["wheel_inertia_kgm2"], rolling_radius_m=v["rolling_radius_m"],
        rolling_resistance_offset_m=v["rolling_resistance_offset_m"],
        roll_stiffness_front_nmprad=v["roll_stiffness_front_nmprad"],
        roll_stiffness_rear_nmprad=v["roll_stiffness_rear_nmprad"],
        roll_centre_height_front_m=v["roll_centre_height_front_m"],
        roll_centre_height_rear_m=v["roll_centre_height_rear_m"],
        cog_height_m=v["cog_height_m"], cog_above_roll_axis_m=v["cog_above_roll_axis_m"],
        steering_ratio=v["steering_ratio"], drive=v["drive"],
        max_steering_wheel_angle_rad=v["max_steering_wheel_angle_rad"],
        pitch_stiffness_nmprad=v["pitch_stiffness_nmprad"], brakes=v["brakes"],
        roll_inertia_kgm2=v["roll_inertia_kgm2"],
        roll_damping_nmsprad=v["roll_damping_nmsprad"],
        rear_wheel_inertia_kgm2=v["rear_wheel_inertia_kgm2"],
    )


_PER_WHEEL = Schema("rolling_radius_m", "One rolling radius per wheel.", tuple(
    Key(w, "number", f"Re of the {name} wheel", unit="m", test=_positive, rule=POS)
    for w, name in zip(WHEELS, ("front left", "front right", "rear left", "rear right"),
                       strict=True)))

VEHICLE = Schema("", "The vehicle file: Table 1 of the paper plus the drive. SI units, "
                 "ISO 8855 axes; no default for a physical value.", (
    Key("name", "text", "the vehicle's name (in logs and summaries)"),
    _pos("mass_kg", "kg", "m, the vehicle's mass with its usual load",
         maximum=PLAUSIBLE_MAXIMA["mass_kg"]),
    _pos("yaw_inertia_kgm2", "kg m^2", "Iz, the yaw moment of inertia"),
    _pos("wheelbase_m", "m", "L", maximum=PLAUSIBLE_MAXIMA["wheelbase_m"]),
    _pos("cog_to_front_axle_m", "m", "lf, CoG to front axle"),
    _pos("track_front_m", "m", "s_f", maximum=PLAUSIBLE_MAXIMA["track_front_m"]),
    _pos("track_rear_m", "m", "s_r", maximum=PLAUSIBLE_MAXIMA["track_rear_m"]),
    _nonneg("drag_area_m2", "m^2", "CdA: drag coefficient x frontal area"),
    _pos("air_density_kgpm3", "kg/m^3", "the air's density (1.225 at ISA sea level)"),
    _pos("wheel_inertia_kgm2", "kg m^2", "Iw of one front wheel with its share of the "
         "driveline"),
    Key("rolling_radius_m", "number", "Re, the effective rolling radius: one value for every "
        "wheel, or a mapping fl/fr/rl/rr", unit="m", test=_positive,
        rule="must be > 0 (or a mapping fl/fr/rl/rr)", schema=_PER_WHEEL,
        maximum=PLAUSIBLE_MAXIMA["rolling_radius_m"], read=_read_wheel_values),
    _nonneg("rolling_resistance_offset_m", "m", "e, the normal force's offset ahead of the "
            "wheel centre (the rolling resistance's arm)"),
    _pos("roll_stiffness_front_nmprad", "Nm/rad", "c_f, front roll stiffness"),
    _pos("roll_stiffness_rear_nmprad", "Nm/rad", "c_r, rear roll stiffness"),
    Key("roll_centre_height_front_m", "number", "front roll centre height", unit="m"),
    Key("roll_centre_height_rear_m", "number", "rear roll centre height", unit="m"),
    _pos("cog_height_m", "m", "h, the CoG's height", maximum=PLAUSIBLE_MAXIMA["cog_height_m"]),
    _pos("steering_ratio", "", "n_st: steering-wheel angle / road-wheel angle"),
    _pos("max_steering_wheel_angle_rad", "rad", "the plausibility limit of |steering-wheel "
         "angle| (full lock plus the sensor's offset): beyond it the steering input counts as "
         "missing", default=DEFAULT_MAX_STEERING_WHEEL_ANGLE_RAD, default_doc="4 pi"),
    _pos("pitch_stiffness_nmprad", "Nm/rad", "k, the body's pitch stiffness front and rear "
         "together: the online mass removes the pitch's gravity from ax with it", default=None,
         default_doc="none: not corrected"),
    Key("cog_above_roll_axis_m", "number", "h', the CoG's height above the roll axis",
        unit="m", default=None, default_doc="derived: h minus the roll axis (joining the roll "
        "centres) under the CoG", test=_positive,
        rule="must be > 0 (the CoG must be above the roll axis)"),
    Key("roll_inertia_kgm2", "number", "Ixx of the sprung body about the roll axis (the "
        "kalman method's dynamic roll)", unit="kg m^2", default=None,
        default_doc="none: m ((s / 4)^2 + h'^2)", test=_in(1.0, 1e6),
        rule="must be in [1, 1e6] kg m^2 (sedans 450-650)"),
    _pos("roll_damping_nmsprad", "Nm s/rad", "d, the roll damping of the dampers front and "
         "rear together (the dynamic roll model)", default=None,
         default_doc="none: steady-state roll"),
    Key("drive", "section", "the drive layout, torque source and delay", schema=DRIVE,
        read=_read_drive),
    _pos("rear_wheel_inertia_kgm2", "kg m^2", "Iw of one rear wheel with its share of the "
         "driveline", default=None, when="required for a driven rear axle (rear_wheel_drive, "
         "all_wheel_drive)",
         rule=POS + " (Iw of one rear wheel with its share of the driveline; required for a "
                    "driven rear axle: eq. 4 on wheels 3, 4)", read=_read_rear_wheel_inertia),
    Key("brakes", "section", "the friction brakes' gains", schema=BRAKE_GAINS, default=None,
        default_doc="none: braking invalidates eq. 4"),
), rules=(
    Rule("cog_within_wheelbase", "lf < L (cog_to_front_axle_m < wheelbase_m)",
         _cog_within_wheelbase, after="cog_to_front_axle_m"),
    Rule("offset_within_radius", "e < Re of the front wheels", _offset_within_radius,
         after="rolling_resistance_offset_m"),
    Rule("pitch_gradient", "a pitch gradient m h / (k - m g h) of at most "
         f"{MAX_PITCH_GRADIENT_RADPMPS2:g} rad per m/s^2 (5.6 deg/g): k >= m h (100 + g); "
         "less is a value in Nm/deg", _pitch_gradient, after="pitch_stiffness_nmprad"),
    Rule("cog_above_roll_axis", "h' derived when not given: h minus the roll axis height "
         "under the CoG, which must be > 0", _cog_above_roll_axis, after="cog_above_roll_axis_m"),
    Rule("roll_centres_below_cog", "each roll centre below the CoG (< cog_height_m)",
         _roll_centres_below_cog, after="cog_above_roll_axis_m"),
    Rule("roll_stiffness_holds_body", "c_f + c_r > m g h' (else no static roll equilibrium)",
         _roll_stiffness_holds_body, after="cog_above_roll_axis_m"),
    Rule("roll_damping_ratio", "the roll mode's damping ratio d / (2 sqrt((c_f + c_r - m g "
         f"h') Ixx)) in [{ROLL_DAMPING_RATIO_RANGE[0]:g}, {ROLL_DAMPING_RATIO_RANGE[1]:g}] "
         "(passenger cars 0.2-0.6)", _roll_damping_ratio, after="roll_damping_nmsprad"),
    Rule("plausible_magnitudes", "no value beyond a road vehicle's (a unit mistake): "
         + "; ".join(f"{k} <= {lim:g} {unit}" for k, (lim, unit) in PLAUSIBLE_MAXIMA.items()),
         _plausible_magnitudes, after="roll_damping_nmsprad"),
), build=_build_vehicle)
"""The vehicle file's schema."""


_T = TypeVar("_T")


def _parse_file(data: Mapping[str, Any], file: str, schema: Schema, kind: type[_T]) -> _T:
    """A whole file's mapping read by its schema into ``kind``; raises :class:`ConfigError`
    listing every problem."""
    problems: list[ConfigProblem] = []
    value = read(Section(file, data, "", problems), schema)
    if problems or not isinstance(value, kind):
        raise ConfigError(problems)
    return value


def parse_vehicle(data: Mapping[str, Any], file: str) -> VehicleParams:
    """Validate a vehicle mapping; raises :class:`ConfigError` listing every problem."""
    return _parse_file(data, file, VEHICLE, VehicleParams)


# --------------------------------------------------------------------------------------
# Tuning file
# --------------------------------------------------------------------------------------


def _trace_bounds_ordered(s: Section, v: Values) -> None:
    tmin, tmax = v["covariance_trace_min"], v["covariance_trace_max"]
    if finite(tmin, tmax) and tmin >= tmax:
        s.problem("covariance_trace_min", tmin, f"must be < covariance_trace_max ({tmax:g})")


def _initial_covariance_within_bounds(s: Section, v: Values) -> None:
    std0, tmin, tmax = v["initial_std"], v["covariance_trace_min"], v["covariance_trace_max"]
    if std0 and finite(*std0, tmax):
        trace0 = sum(x * x for x in std0)
        if trace0 > tmax:
            s.problem("initial_std", list(std0),
                      f"sum of squares ({trace0:g}) must be <= covariance_trace_max ({tmax:g})")
        elif math.isfinite(tmin) and trace0 < tmin:
            s.problem("initial_std", list(std0),
                      f"sum of squares ({trace0:g}) must be >= covariance_trace_min ({tmin:g})")


def _rls_schema(name: str, rows: int, doc: str) -> Schema:
    def build(v: Values) -> RlsTuning | None:
        weights, std0 = v["row_weights"], v["initial_std"]
        lam, tmin, tmax = v["forgetting_factor"], v["covariance_trace_min"], \
            v["covariance_trace_max"]
        if len(weights) != rows or len(std0) != rows or not finite(lam, tmin, tmax, *weights,
                                                                     *std0):
            return None
        return RlsTuning(forgetting_factor=lam, row_weights=weights, initial_std=std0,
                         covariance_trace_min=tmin, covariance_trace_max=tmax)

    return Schema(name, doc, (
        Key("forgetting_factor", "number", "lambda: the memory is about 1 / (1 - lambda) "
            "samples", test=_in(0.0, 1.0, lo_open=True), rule=UNIT_INTERVAL),
        Key("row_weights", "numbers", f"the weight of each of the {rows} measurement rows, "
            "1 / sigma^2 of its noise", test=_positive, rule=POS, length=rows),
        Key("initial_std", "numbers", f"the initial standard deviation of each of the {rows} "
            "parameters: P0 = diag(initial_std^2)", test=_positive, rule=POS, length=rows),
        _pos("covariance_trace_min", "", "lower bound of trace(P): P is scaled up to it"),
        _pos("covariance_trace_max", "", "upper bound of trace(P): P is scaled down to it (no "
             "wind-up without excitation)"),
    ), rules=(
        Rule("trace_bounds_ordered", "covariance_trace_min < covariance_trace_max",
             _trace_bounds_ordered, after="covariance_trace_max"),
        Rule("initial_covariance_within_bounds", "covariance_trace_min <= sum of initial_std^2 "
             "<= covariance_trace_max", _initial_covariance_within_bounds,
             after="covariance_trace_max"),
    ), build=build)


def _build_modes(v: Values) -> ModeTuning | None:
    values = tuple(v[k.name] for k in MODES.keys)
    return ModeTuning(*values) if finite(*values) else None


MODES = Schema("modes", "Switching between the straight-driving and the combined "
               "estimator.", (
    _nonneg("steer_threshold_rad", "rad", "|steering-wheel angle| above this counts as "
            "steering"),
    _nonneg("ay_threshold_mps2", "m/s^2", "|roll-corrected ay| above this counts as lateral "
            "excitation (banked roads)"),
    _nonneg("straight_hold_s", "s", "excitation absent this long: straight driving"),
    _nonneg("combined_hold_s", "s", "excitation present this long: combined"),
    _nonneg("overlap_s", "s", "both estimators run this long after a switch; the output "
            "blends linearly"),
), build=_build_modes)


def _build_online_mass(v: Values) -> MassTuning | None:
    load_x = v["load_from_front_axle_m"]
    numbers = [v[k.name] for k in ONLINE_MASS.keys[1:-1]]
    if v["enabled"] is None or not finite(*numbers, 0.0 if load_x is None else load_x):
        return None
    return MassTuning(enabled=v["enabled"], forgetting_factor=v["forgetting_factor"],
                      row_std_n=v["row_std_n"], initial_std_kg=v["initial_std_kg"],
                      min_speed_mps=v["min_speed_mps"], min_accel_mps2=v["min_accel_mps2"],
                      shift_hold_s=v["shift_hold_s"], min_updates=int(v["min_updates"]),
                      use_below_std_frac=v["use_below_std_frac"],
                      accel_bias_std_mps2=v["accel_bias_std_mps2"], load_from_front_axle_m=load_x)


ONLINE_MASS = Schema("online_mass", "The online mass (estimator/mass.py): a scalar RLS on "
                     "the longitudinal balance. Every key is required when the section is "
                     "there; without it the configured m, lf, Iz throughout.", (
    Key("enabled", "flag", "estimate and use the mass"),
    Key("forgetting_factor", "number", "per gated update (100 Hz while it updates)",
        test=_in(0.0, 1.0, lo_open=True), rule=UNIT_INTERVAL),
    Key("row_std_n", "number", "sigma of the balance's residual", unit="N",
        test=_in(1e-3, 1e5), rule="must be in [0.001, 1e5] N"),
    Key("initial_std_kg", "number", "the initial standard deviation of the mass", unit="kg",
        test=_in(1.0, 1e5), rule="must be in [1, 1e5] kg"),
    _nonneg("min_speed_mps", "m/s", "no update below this speed"),
    _pos("min_accel_mps2", "m/s^2", "|f_x| below this is not excitation enough"),
    _nonneg("shift_hold_s", "s", "no update this long after a gear change (engine torque "
            "source)"),
    Key("min_updates", "whole", "updates before the estimate may be used", test=_whole(1),
        rule="must be a whole number >= 1"),
    Key("use_below_std_frac", "number", "used once its standard deviation is below this "
        "share of it", test=_in(0.0, 1.0, True, True), rule="must be in (0, 1)"),
    _nonneg("accel_bias_std_mps2", "m/s^2", "the accelerometer's bias, 1 sigma (its data "
            "sheet): the std's bias term"),
    Key("load_from_front_axle_m", "number_or_null", "where a load the configuration does not "
        "know sits, from the front axle, rearwards positive; null: at the configured CoG",
        unit="m", default=None, default_doc="null", hinted=True, test=_in(-2.0, 6.0),
        rule="must be in [-2, 6] m from the front axle, rearwards positive (a length in mm "
             "or cm?), or null (at the CoG)"),
), build=_build_online_mass)

BRAKE_TUNING = Schema("brakes", "The switch of the brake model.", (
    Key("use_pressure", "flag", "while braking, with the vehicle's brake gains and a valid "
        "brake pressure, the brake torque enters eq. 4 and the outputs stay valid; false: "
        "braking invalidates eq. 4, as in the paper"),
), build=lambda v: None if v["use_pressure"] is None else BrakeTuning(v["use_pressure"]))


def _build_rolling_radius(v: Values) -> RollingRadiusTuning | None:
    names = [k.name for k in ROLLING_RADIUS.keys if k.kind in ("number", "whole")]
    if v["enabled"] is None or v["front_from_rear"] is None or not finite(
            *(v[n] for n in names)):
        return None
    numbers = {n: v[n] for n in names}
    numbers["min_samples"] = int(numbers["min_samples"])
    return RollingRadiusTuning(enabled=v["enabled"], front_from_rear=v["front_from_rear"],
                               **numbers)


ROLLING_RADIUS = Schema("rolling_radius", "The effective rolling radius per axle from the "
                        "GNSS speed (estimator/rolling_radius.py). Every key is required when "
                        "the section is there; without it the configured radii.", (
    Key("enabled", "flag", "estimate and use Re"),
    Key("front_from_rear", "flag", "until the front's own estimate qualifies, use the rear's "
        "x the configured front/rear ratio"),
    Key("forgetting_factor", "number", "lambda per accepted GNSS sample",
        test=_in(0.0, 1.0, lo_open=True), rule=UNIT_INTERVAL),
    Key("gnss_speed_std_mps", "number", "sigma of the GNSS speed", unit="m/s",
        test=_in(1e-6, 100.0), rule="must be in [1e-6, 100] m/s"),
    Key("wheel_speed_std_radps", "number", "sigma of one wheel's speed", unit="rad/s",
        test=_in(1e-6, 100.0), rule="must be in [1e-6, 100] rad/s"),
    _pos("min_speed_mps", "m/s", "GNSS speed below this: no sample",
         rule=POS + " (no radius from a standing car)"),
    _nonneg("max_steering_wheel_angle_rad", "rad", "straight: |steering-wheel angle| at most"),
    _nonneg("max_yaw_rate_radps", "rad/s", "straight: |yaw rate| at most"),
    _nonneg("max_ay_mps2", "m/s^2", "straight: |ay| at most"),
    _nonneg("max_ax_mps2", "m/s^2", "|ax| at most (GNSS latency)"),
    _nonneg("max_front_torque_nm", "Nm", "|T| of each front wheel at most this for a "
            "front-axle sample (slip)"),
    Key("max_deviation", "number", "a sample whose v / (Re_configured w) is further than this "
        "from 1 is rejected", test=_in(0.0, 1.0, True, True), rule="must be in (0, 1)"),
    _nonneg("hold_s", "s", "the gates must have held this long before a sample is taken"),
    Key("min_samples", "whole", "an axle's estimate is used only after this many samples...",
        test=_whole(2), rule="must be a whole number >= 2 (the residuals need one)"),
    Key("use_std_max_m", "number", "... and once its standard deviation is at most this",
        unit="m", test=_in(0.0, 0.05, lo_open=True), rule="must be in (0, 0.05] m"),
), build=_build_rolling_radius)

STRAIGHT_STD_GROUPS = ("fy_front", "fy_rear")
"""The confidence groups with a ``straight_std_n`` (the assumed FyF = FyR = 0)."""
_SCALE = Key("std_scale", "number", "a > 0: multiplies the raw std", test=_in(1e-3, 1e3),
             rule="must be in [0.001, 1000]")
_FLOOR = Key("std_floor_n", "number", "b >= 0, added in quadrature: the error the raw std "
             "does not see", unit="N", test=_in(0.0, 1e5), rule="must be in [0, 1e5] N")
_STRAIGHT = Key("straight_std_n", "number", "the std of straight driving's assumed FyF = FyR "
                "= 0, published as it is in straight mode", unit="N", test=_in(0.0, 1e5),
                rule="must be in [0, 1e5] N")


def _build_group(v: Values) -> StdCalibration:
    return StdCalibration(v["std_scale"], v["std_floor_n"], v.get("straight_std_n"))


GROUP = Schema("GROUP", "One output group's calibration: std_pub = sqrt((std_scale x "
               "std_raw)^2 + std_floor_n^2).", (_SCALE, _FLOOR), build=_build_group)
GROUP_STRAIGHT = Schema("GROUP", GROUP.doc + " FyF and FyR of the rls method also: "
                        "straight_std_n.", (_SCALE, _FLOOR, _STRAIGHT), build=_build_group)


def _read_confidence(s: Section, key: Key, values: Values) -> ConfidenceTuning | None:
    """The optional ``confidence:`` section: ``enabled`` (a boolean) and, required when it
    is true, one mapping per output group (its schema's keys)."""
    if not s.has(key.name):
        return ConfidenceTuning()
    c = s.section(key.name, required=False)
    if c is None:
        return None
    before = len(c.problems)
    enabled = c.get("enabled")
    if (enabled is not None or c.has("enabled")) and not isinstance(enabled, bool):
        c.problem("enabled", enabled, "must be true or false")  # null too: never silent
    groups: dict[str, StdCalibration] = {}
    for name in CONFIDENCE_GROUPS:
        if enabled is not True and not c.has(name):
            c.used.add(name)
            continue
        g = c.section(name)
        if g is None:
            continue
        groups[name] = read(g, key.nested[name].nested)
    c.finish()
    if len(c.problems) > before or not isinstance(enabled, bool):
        return None
    if not enabled:
        return ConfidenceTuning()
    return ConfidenceTuning(enabled=True, **groups)


def _confidence_schema(straight: bool) -> Schema:
    groups = tuple(
        Key(name, "section", f"the calibration of {what}",
            schema=GROUP_STRAIGHT if straight and name in STRAIGHT_STD_GROUPS else GROUP,
            default=None, when="required when enabled is true", default_doc="raw std",
            hinted=True)
        for name, what in zip(CONFIDENCE_GROUPS, ("Fx1 and Fx2", "FyF", "FyR", "FxR"),
                              strict=True))
    return Schema("confidence", "The calibration of the published standard deviations, per "
                  "output group (docs/validation.md \"Confidence\"); absent: the raw stds.", (
        Key("enabled", "flag", "false: publish the raw stds (the groups may then be left out)"),
        *groups))


CONFIDENCE = _confidence_schema(straight=True)
CONFIDENCE_KALMAN = _confidence_schema(straight=False)

_KALMAN_DEFAULTS = KalmanTuning()


def _kalman_key(name: str, unit: str, lo: float, hi: float, rule: str, doc: str,
                lo_open: bool = False, whole: bool = False) -> Key:
    return Key(name, "whole" if whole else "number", doc, unit=unit,
               default=getattr(_KALMAN_DEFAULTS, name),
               test=_whole(lo, hi) if whole else _in(lo, hi, lo_open=lo_open), rule=rule)


def _build_kalman(v: Values) -> KalmanTuning | None:
    if v.failed():
        return None
    out = dict(v)
    for name in ("yaw_model_min_updates", "torque_window_half_width"):
        out[name] = int(out[name])
    return KalmanTuning(**out)


_PSD = "must be in [1e-6, 1e8]"
KALMAN = Schema("kalman", "The kalman method's filters (estimator/kalman.py); every key "
                "optional (absent: the default shown, the shipped tuning's). Noise levels are "
                "1 sigma of one sample; each *_psd is the power spectral density of the white "
                "noise driving the last state of a chain of integrators; *_fast applies while "
                "the steering moves, *_slow while it does not.", (
    _kalman_key("lateral_accel_noise_mps2", "m/s^2", 1e-5, 10.0, "must be in [1e-5, 10] m/s^2",
                "white noise of the lateral accelerometer"),
    _kalman_key("lateral_accel_psd_fast", "(m/s^4)^2 s", 1e-6, 1e8, _PSD,
                "ay as an integrated random walk, steering"),
    _kalman_key("lateral_accel_psd_slow", "(m/s^4)^2 s", 1e-6, 1e8, _PSD,
                "the same, not steering"),
    _kalman_key("yaw_rate_noise_radps", "rad/s", 1e-6, 1.0, "must be in [1e-6, 1] rad/s",
                "white noise of the yaw-rate sensor"),
    _kalman_key("yaw_psd_fast", "(rad/s^4)^2 s", 1e-6, 1e8, _PSD,
                "the yaw rate as the triple integral of white noise, steering"),
    _kalman_key("yaw_psd_slow", "(rad/s^4)^2 s", 1e-6, 1e8, _PSD,
                "the same, before the tyre model is ready"),
    _kalman_key("yaw_psd_model", "(rad/s^4)^2 s", 1e-6, 1e8, _PSD,
                "the same, with the tyre model's yaw moment as a second measurement"),
    _kalman_key("yaw_model_noise_nm", "Nm", 1e-3, 1e6, "must be in [0.001, 1e6] Nm",
                "the tyre model's yaw moment: its noise and error, 1 sigma"),
    _kalman_key("yaw_model_forgetting_factor", "", 0.0, 1.0, UNIT_INTERVAL,
                "the model's regression, per step", lo_open=True),
    _kalman_key("yaw_model_min_speed_mps", "m/s", 0.5, 100.0, "must be in [0.5, 100] m/s",
                "below this the slip-angle difference is no measurement"),
    _kalman_key("yaw_model_min_updates", "", 1, 1e7, "must be a whole number in [1, 1e7]",
                "regression steps before the model's moment is used", whole=True),
    _kalman_key("wheel_speed_noise_radps", "rad/s", 1e-6, 10.0, "must be in [1e-6, 10] rad/s",
                "white noise of one ABS wheel speed"),
    _kalman_key("wheel_psd", "(rad/s^4)^2 s", 1e-6, 1e10, "must be in [1e-6, 1e10]",
                "the wheel speed as the triple integral of white noise"),
    _kalman_key("torque_noise_nm", "Nm", 0.0, 1e4, "must be in [0, 1e4] Nm",
                "a wheel torque sample's white noise, for the published std..."),
    _kalman_key("torque_noise_fraction", "", 0.0, 1.0, "must be in [0, 1]",
                "... plus this share of the torque"),
    _kalman_key("torque_window_half_width", "samples", 0, 50,
                "must be a whole number in [0, 50] samples", "the drive torque is averaged "
                "over 2 n + 1 samples centred on the time it acts", whole=True),
    _kalman_key("steer_rate_full_radps", "rad/s", 1e-3, 100.0,
                "must be in [0.001, 100] rad/s", "steering-wheel rate at which the excitation "
                "is 1 (the fast gains)"),
    _kalman_key("steer_angle_lowpass_s", "s", 0.0, 10.0, "must be in [0, 10] s",
                "the steering-wheel angle's low-pass time constant before its rate is taken"),
    _kalman_key("steer_rate_lowpass_s", "s", 0.0, 10.0, "must be in [0, 10] s",
                "... and |the rate|'s"),
    _kalman_key("excitation_hold_s", "s", 1e-3, 100.0, "must be in [0.001, 100] s",
                "the excitation falls back with this time constant after the steering stops"),
    _kalman_key("fx_rear_time_constant_s", "s", 0.0, 100.0, "must be in [0, 100] s",
                "FxR from the longitudinal balance, smoothed with this time constant"),
    Key("predict_to_step", "flag", "extrapolate each estimate from its measurement's time to "
        "the step's", default=_KALMAN_DEFAULTS.predict_to_step),
    Key("confidence", "section", "this method's calibration of the published stds (as the "
        "top-level confidence:, without straight_std_n)", schema=CONFIDENCE_KALMAN,
        default=_KALMAN_DEFAULTS.confidence, default_doc="raw stds", read=_read_confidence),
), build=_build_kalman)


def _build_tuning(v: Values) -> TuningParams | None:
    sections = ("wheel_force_rls", "straight_rls", "combined_rls", "modes", "online_mass",
                "brakes", "rolling_radius", "confidence", "kalman")
    if v.failed() or any(v[name] is None for name in sections):
        return None
    return TuningParams(**v)


TUNING = Schema("", "The tuning file: the estimator's sample rate, its RLS estimators, the "
                "modes and the optional sections.", (
    Key("sample_rate_hz", "number", "the estimator's rate", unit="Hz", test=_in(1.0, 1e4),
        rule="must be in [1, 10000] Hz"),
    _nonneg("warmup_s", "s", "an RLS estimate is flagged valid only after this long of updates "
            "since its start"),
    Key("wheel_force_rls", "section", "eq. 4, one per front wheel: y = T - Iw dw/dt - Fz e, "
        "phi = Re", schema=_rls_schema("wheel_force_rls", 1, "One wheel's RLS (eq. 4).")),
    Key("straight_rls", "section", "straight driving: Y1 = FxR",
        schema=_rls_schema("straight_rls", 1, "The straight-driving RLS.")),
    Key("combined_rls", "section", "combined: rows Y1, Y2, Y3; theta = [FyF, FyR, FxR]",
        schema=_rls_schema("combined_rls", 3, "The combined RLS.")),
    Key("modes", "section", "the switch between the two estimators", schema=MODES),
    Key("online_mass", "section", "the online mass", schema=ONLINE_MASS,
        default=MassTuning(), default_doc="off"),
    Key("brakes", "section", "the brake model's switch", schema=BRAKE_TUNING,
        default=BrakeTuning(), default_doc="use_pressure: true"),
    Key("rolling_radius", "section", "the rolling radius from GNSS", schema=ROLLING_RADIUS,
        default=RollingRadiusTuning(), default_doc="off"),
    Key("confidence", "section", "the calibration of the published stds", schema=CONFIDENCE,
        default=ConfidenceTuning(), default_doc="raw stds", read=_read_confidence),
    Key("method", "choice", "the estimation method of the planar and front wheel forces: rls, "
        "the paper's; kalman, the state-space filters", choices=METHODS, default="rls"),
    Key("kalman", "section", "the kalman method's tuning", schema=KALMAN,
        default=KalmanTuning(), default_doc="the defaults below"),
), build=_build_tuning)
"""The tuning file's schema."""


def parse_tuning(data: Mapping[str, Any], file: str) -> TuningParams:
    """Validate a tuning mapping; raises :class:`ConfigError` listing every problem."""
    return _parse_file(data, file, TUNING, TuningParams)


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


def _read_interface(s: Section, key: Key, values: Values) -> str:
    from can.interfaces import VALID_INTERFACES  # noqa: PLC0415 -- only with a bus section

    interface = s.text(key.name)
    if interface and interface not in VALID_INTERFACES:
        s.problem(key.name, interface, "not a python-can interface (one of: "
                  + ", ".join(sorted(VALID_INTERFACES)) + ")")
    return interface


def _read_channel(s: Section, key: Key, values: Values) -> str:
    channel = s.text(key.name)
    if s.has(key.name) and isinstance(s.data[key.name], str) and not channel.strip():
        s.problem(key.name, channel, key.rule)
    return channel


def _read_bitrate(s: Section, key: Key, values: Values) -> int | None:
    if not s.has(key.name):
        return None
    raw = s.get(key.name)
    if isinstance(raw, bool) or not isinstance(raw, int):
        s.problem(key.name, raw, "must be a whole number of bit/s")
    elif key.test is not None and not key.test(raw):
        s.problem(key.name, raw, key.rule)
    else:
        return raw
    return None


def _read_options(s: Section, key: Key, values: Values) -> tuple[tuple[str, BusOption], ...]:
    """Interface keyword arguments: names, not one tireforce sets, scalar values."""
    options: list[tuple[str, BusOption]] = []
    if not s.has(key.name):
        return ()
    sub = s.section(key.name, required=False)
    if sub is None:
        return ()
    for name, value in sub.data.items():
        sub.used.add(name)
        if not isinstance(name, str) or not name.isidentifier():
            sub.problem(str(name), value, "must be a keyword argument name")
        elif name in RESERVED_BUS_OPTIONS:
            sub.problem(name, value, "set by tireforce (bus.interface, bus.channel, "
                                     "bus.bitrate), not an option")
        elif not isinstance(value, str | int | float | bool):
            sub.problem(name, value, "must be a string, number or boolean")
        elif isinstance(value, float) and not math.isfinite(value):
            sub.problem(name, value, "must be finite")
        else:
            options.append((name, value))
    return tuple(options)


def _build_bus(v: Values) -> BusParams | None:
    if v.failed():
        return None
    return BusParams(interface=v["interface"], channel=v["channel"], bitrate_bps=v["bitrate"],
                     options=v["options"])


_OPTIONS = Schema("options", "Further keyword arguments of the python-can interface, passed "
                  "unchanged.", (
    Key("NAME", "scalar", "an interface keyword argument (e.g. fd: true, data_bitrate: "
        "2000000); not one tireforce sets: " + ", ".join(sorted(RESERVED_BUS_OPTIONS)),
        rule="must be a keyword argument name; must be a string, number or boolean; must be "
             "finite"),
), extra_keys="the interface's keyword arguments")
BUS = Schema("NAME", "One bus, as bus: of one bus.", (
    Key("interface", "text", "a python-can interface: socketcan in a car, virtual or "
        "udp_multicast on a bench", rule="not a python-can interface (one of: ...)",
        read=_read_interface),
    Key("channel", "text", "the interface's channel: can0, vcan0, a multicast group",
        rule="must not be empty", read=_read_channel),
    Key("bitrate", "whole", "the nominal bit rate, passed only when given (SocketCAN takes "
        "the link's)", unit="bit/s", default=None, default_doc="none: the interface's",
        test=_whole(BITRATE_MIN_BPS, BITRATE_MAX_BPS),
        rule=f"must be in [{BITRATE_MIN_BPS}, {BITRATE_MAX_BPS}] bit/s", read=_read_bitrate),
    Key("options", "mapping", "further keyword arguments of the interface", default=(),
        default_doc="none", schema=_OPTIONS, read=_read_options),
), build=_build_bus)
"""One bus (the top-level file's ``bus:`` of one bus, each of ``bus.buses``)."""
_BUSES = Schema("buses", "The buses by the profile's bus names (its buses:).", (
    Key("NAME", "section", "one bus: interface, channel, bitrate, options as for one bus",
        schema=BUS),
), extra_keys="the profile's bus names")
_ONE = "one bus; not with buses:"
BUS_SECTION = Schema("bus", "The live daemon's bus (tireforce run): one bus, or several by "
                     "the profile's bus names.", (
    Key("interface", "text", BUS["interface"].doc, rule=BUS["interface"].rule, when=_ONE),
    Key("channel", "text", BUS["channel"].doc, rule=BUS["channel"].rule, when=_ONE),
    Key("bitrate", "whole", BUS["bitrate"].doc, unit="bit/s", default=None,
        default_doc="none: the interface's", test=BUS["bitrate"].test,
        rule=BUS["bitrate"].rule, when=_ONE),
    Key("options", "mapping", BUS["options"].doc, default=(), default_doc="none",
        schema=_OPTIONS, when=_ONE),
    Key("buses", "mapping", "several buses, by the profile's bus names", default=None,
        default_doc="none: one bus", schema=_BUSES,
        when="several buses: instead of interface, channel, bitrate, options"),
    Key("estimates", "text", "the bus the estimate frames are sent on, one of buses:",
        default=None, default_doc="the only bus", when="with buses:; required with more "
        "than one", rule="must be one of bus.buses"),
))
TOP = Schema("", "The top-level file: what --config names. Paths are relative to it.", (
    Key("vehicle", "path", "the vehicle file", rule="file not found"),
    Key("tuning", "path", "the tuning file", rule="file not found"),
    Key("profile", "path", "the signal profile (docs/profile.md)", default=None,
        default_doc="none: no CAN input", hinted=True, rule="file not found"),
    Key("estimates_dbc", "path", "the DBC of the estimate frames tireforce sends",
        default=None, default_doc="none: no estimate frames", hinted=True,
        rule="file not found"),
    Key("bus", "section", "the live daemon's bus", schema=BUS_SECTION, default=None,
        default_doc="none: --bus on the command line"),
), rules=(
    Rule("file_of_its_kind", "vehicle and tuning each name a file of that kind (told by its "
         "keys)", None, where="load_config"),
    Rule("torque_delay_in_whole_samples", "the vehicle's drive.torque_delay_s is a whole "
         "number of the tuning's sample times (1 / sample_rate_hz)", None,
         where="check_combination"),
    Rule("input_frame_ids_distinct", "no two messages of the profile's DBC with one frame ID "
         "where an input comes from one of them", None, where="check_frame_ids"),
    Rule("estimate_frame_ids_free", "no estimate message of estimates_dbc with the frame ID "
         "of a message of the profile's DBC", None, where="check_frame_ids"),
))
"""The top-level file's schema (read by :func:`load_config`, :func:`parse_bus`)."""


def parse_bus(s: Section) -> BusParams | None:
    """The ``bus:`` mapping (``s``) by :data:`BUS`: interface, channel, optional bitrate
    [bit/s] and options (interface keyword arguments, scalars). Problems go to
    ``s.problems``; None when there are any."""
    bus = read(s, BUS)
    return bus if isinstance(bus, BusParams) else None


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
    for key in (k.name for k in TOP.keys if k.kind == "path"):
        if not TOP[key].required and not s.has(key):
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
            str(config.vehicle_path), "drive.torque_delay_s", show(delay),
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
                show(f"{mine.name}.{profile.inputs[used[mine.name]].layout.name}"),
                f"message {mine.name} has the frame ID {key[0]:#x} of message {other.name} "
                f"in {profile.dbc_path}: their frames cannot be told apart"))
    if config.estimates_dbc_path is not None:
        for msg in estimates_db.messages:
            clash = by_id.get((int(msg.frame_id), bool(msg.is_extended_frame)))
            if clash is not None:
                problems.append(ConfigProblem(
                    str(config.path), "estimates_dbc",
                    show(os.path.relpath(config.estimates_dbc_path, config.path.parent)),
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


_TOP_KEYS = TOP.key_names()
_VEHICLE_KEYS = VEHICLE.key_names()
_TUNING_KEYS = TUNING.key_names()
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
