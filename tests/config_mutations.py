"""Broken vehicle and tuning mappings by the thousand, for comparing two parsers' lines.

Every key path of a few shipped files (and a few variants of them) deleted, set to values of
every kind (text, a number with its unit, negative, zero, small, large, non-finite, a
boolean, null, a mapping, lists), a misspelled twin added beside it; and every drive layout
with every torque source. ``tests/data/config_lines_main.json`` holds the lines the parser
of ``main`` (before the schema) gave for each (tests/test_config_schema.py).
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from tireforce.config_file import read_yaml_mapping

VEHICLES = ("midsize_fwd", "midsize_fwd_engine", "sedan_awd_electric", "hyundai_ioniq5_rwd",
            "toyota_rav4_2017")
VALUES: tuple[object, ...] = ("x", "12 kg", -1.0, 0.0, 0.5, 1.5, 3.0, 7, 1e12, float("inf"),
                              float("nan"), True, None, {}, [], [1.0], [0.1, 0.2, 0.3, 0.4])
DELETE = object()


def _paths(data: dict[str, Any], prefix: tuple[str, ...] = ()) -> Iterator[tuple[str, ...]]:
    for key, value in data.items():
        yield (*prefix, key)
        if isinstance(value, dict):
            yield from _paths(value, (*prefix, key))


def _edit(data: dict[str, Any], path: tuple[str, ...], value: object) -> dict[str, Any]:
    out = copy.deepcopy(data)
    node = out
    for p in path[:-1]:
        node = node[p]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out


def _load(path: Path) -> dict[str, Any]:
    return read_yaml_mapping(path)  # YAML 1.2, as tireforce reads it (1.0e8 a number)


def bases(repo: Path) -> Iterator[tuple[str, str, dict[str, Any]]]:
    """(name, kind, mapping): the shipped files and a few variants."""
    for name in VEHICLES:
        yield name, "vehicle", _load(repo / "config" / "vehicles" / f"{name}.yaml")
    engine = _load(repo / "config" / "vehicles" / "midsize_fwd_engine.yaml")
    awd = _edit(engine, ("drive", "layout"), "all_wheel_drive")
    awd = _edit(awd, ("drive", "engine", "front_share"), 0.4)
    awd["rear_wheel_inertia_kgm2"] = 1.3
    yield "engine_awd", "vehicle", awd
    wheels = _load(repo / "config" / "vehicles" / "midsize_fwd.yaml")
    wheels["rolling_radius_m"] = {"fl": 0.327, "fr": 0.327, "rl": 0.33, "rr": 0.33}
    wheels["cog_above_roll_axis_m"] = 0.45
    yield "wheels", "vehicle", wheels
    tuning = _load(repo / "config" / "tuning" / "default.yaml")
    yield "tuning", "tuning", tuning
    rls = _edit(tuning, ("method",), "rls")
    rls["confidence"]["enabled"] = False
    rls["kalman"]["confidence"]["enabled"] = False
    yield "tuning_off", "tuning", rls


def cases(repo: Path) -> Iterator[tuple[str, str, dict[str, Any]]]:
    """(case name, kind, mapping)."""
    for base, kind, data in bases(repo):
        yield f"{base}", kind, data
        for path in _paths(data):
            dotted = ".".join(path)
            yield f"{base}:{dotted}=DELETE", kind, _edit(data, path, DELETE)
            for value in VALUES:
                yield f"{base}:{dotted}={value!r}", kind, _edit(data, path, value)
            twin = (*path[:-1], path[-1] + "x")
            yield f"{base}:{'.'.join(twin)}+", kind, _edit(data, twin, 1.0)
            if len(path[-1]) > 3:
                typo = (*path[:-1], path[-1][:-1])
                yield f"{base}:{'.'.join(typo)}+", kind, _edit(data, typo, 1.0)
        if kind == "vehicle":
            for layout in ("front_wheel_drive", "rear_wheel_drive", "all_wheel_drive"):
                for source in ("measured", "axle", "engine"):
                    one = _edit(data, ("drive", "layout"), layout)
                    one = _edit(one, ("drive", "torque_source"), source)
                    yield f"{base}:drive={layout},{source}", kind, one
                    for key, value in (("split_left", 0.4), ("front_share", 0.3),
                                       ("engine", {"gear_ratios": [10.0], "split_left": 0.5,
                                                   "front_share": 0.5})):
                        yield (f"{base}:drive={layout},{source},{key}", kind,
                               _edit(one, ("drive", key), value))


BUS: dict[str, Any] = {"interface": "socketcan", "channel": "can0", "bitrate": 500000,
                       "options": {"fd": True, "data_bitrate": 2000000}}
BUSES: dict[str, Any] = {"buses": {"chassis": copy.deepcopy(BUS),
                                   "vehicle": {"interface": "virtual", "channel": "v"}},
                         "estimates": "chassis"}


def bus_cases() -> Iterator[tuple[str, dict[str, Any]]]:
    """(case name, a top-level file's ``bus:`` mapping): one bus and several, every key path
    deleted, of every kind of value, misspelled; options that tireforce sets, that are no
    names, that are no scalars."""
    for base, data in (("bus", BUS), ("buses", BUSES)):
        yield base, data
        for path in _paths(data):
            dotted = ".".join(path)
            yield f"{base}:{dotted}=DELETE", _edit(data, path, DELETE)
            for value in (*VALUES, "", "  ", "nope", 5, 10**9, 250000):
                yield f"{base}:{dotted}={value!r}", _edit(data, path, value)
            twin = (*path[:-1], path[-1] + "x")
            yield f"{base}:{'.'.join(twin)}+", _edit(data, twin, 1.0)
        yield f"{base}:buses.only", _edit(_edit(data, ("estimates",), "x"), ("buses",),
                                          {"one": copy.deepcopy(BUS)})
    for name in ("bitrate", "channel", "1x", "receive_own_messages", "fd"):
        for value in (True, 1.5, float("nan"), {}, [1], "x"):
            options = {**BUS["options"], name: value}
            yield f"bus:options.{name}={value!r}", {**BUS, "options": options}
