"""The declarative configuration schema (tireforce.config_schema, the tables of
tireforce.config): the same dataclasses and the same error lines as the hand-written checks
of main before it, a reference that documents exactly the keys the parser accepts, and no
import circle between the configuration and the CAN layer."""

from __future__ import annotations

import ast
import copy
import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
import yaml

from config_mutations import bus_cases, cases
from conftest import REPO
from tireforce.cli import main
from tireforce.config import (
    TOP,
    TUNING,
    VEHICLE,
    ConfigError,
    file_kind,
    load_config,
    parse_tuning,
    parse_vehicle,
    read_yaml_mapping,
)
from tireforce.config_reference import FILE_KINDS, config_reference_markdown, key_rows
from tireforce.config_schema import Schema

MAIN_COMMIT = "7b2d5b651bc9d08e125e946882024caa8394d69a"
"""main before the schema: its config.py is the oracle of the error lines."""
PARSED_MAIN = REPO / "tests" / "data" / "config_parsed_main.json"
"""repr() of main's parse of every shipped vehicle, tuning and top-level file (paths made
relative to the repository), written at MAIN_COMMIT."""


def _rel(path: Path | None) -> str | None:
    return None if path is None else path.relative_to(REPO).as_posix()


def test_the_shipped_files_load_to_the_dataclasses_of_main() -> None:
    """Every file of config/vehicles, config/tuning and every top-level file: the very
    dataclasses main's parser made (their repr, every float to the last digit)."""
    expected = json.loads(PARSED_MAIN.read_text())
    got: dict[str, str] = {}
    for kind, parse in (("vehicles", parse_vehicle), ("tuning", parse_tuning)):
        for path in sorted((REPO / "config" / kind).glob("*.yaml")):
            got[_rel(path) or ""] = repr(parse(read_yaml_mapping(path), "F"))
    for path in sorted((REPO / "config").glob("*.yaml")):
        c = load_config(path)
        got[_rel(path) or ""] = repr((
            _rel(c.vehicle_path), _rel(c.tuning_path), _rel(c.profile_path),
            _rel(c.estimates_dbc_path), c.vehicle, c.tuning, c.bus, c.buses, c.estimates_bus))
    assert sorted(got) == sorted(expected)
    for name, text in expected.items():
        assert got[name] == text, name


def _main_config(monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    proc = subprocess.run(["git", "-C", str(REPO), "show",  # noqa: S607 - git on PATH
                           f"{MAIN_COMMIT}:src/tireforce/config.py"],
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        pytest.skip(f"no git history with {MAIN_COMMIT[:7]} (main before the schema)")
    spec = importlib.util.spec_from_loader("tireforce_config_main", loader=None)
    assert spec is not None
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)  # its dataclasses look it up
    exec(compile(proc.stdout, "config_main.py", "exec"), module.__dict__)  # noqa: S102
    return module


def _lines(parse: Any, error: type[Exception], data: dict[str, Any]) -> list[str]:
    try:
        parse(data, "F")
    except error as exc:
        return [str(p) for p in exc.problems]  # type: ignore[attr-defined]
    return []


def _outcome(parse: Any, error: type[Exception], data: dict[str, Any]) -> object:
    """The lines of a broken mapping, the repr of what a good one made."""
    try:
        return repr(parse(data, "F"))
    except error as exc:
        return [str(p) for p in exc.problems]  # type: ignore[attr-defined]


FIXED_SINCE_MAIN = {
    # main failed such a tuning file with no line at all (confidence) or took the default
    # (kalman.confidence): a null flag is a problem like any other non-boolean
    "confidence.enabled=None": ["F: confidence.enabled: None: must be true or false"],
    "kalman.confidence.enabled=None": [
        "F: kalman.confidence.enabled: None: must be true or false"],
}
"""Mutations whose outcome was wrong in main: (the end of) the case's name -> its lines now."""


_HINT = re.compile(r" \(did you mean '[^']+'\?\)$")


def _fixed(name: str, new: object, was: object) -> bool:
    """An outcome main had wrong: a case of FIXED_SINCE_MAIN, or an unknown key's "did you
    mean" that main drew only from the keys present (a misspelled optional key absent from
    the file went without one, or got a far one) and now from every key of the mapping, or
    a line main doubled."""
    if any(name.endswith(":" + case) and new == lines for case, lines in FIXED_SINCE_MAIN.items()):
        return True
    if not (isinstance(new, list) and isinstance(was, list)):
        return False
    if new == [line for line in was if line != "F: drive.engine.front_share: unknown key"]:
        return True  # main said it twice: "only for all_wheel_drive", then "unknown key"
    if len(new) != len(was):
        return False
    hinted = [a for a, b in zip(new, was, strict=True) if a != b]
    return bool(hinted) and all(_HINT.search(a) for a in hinted) and (
        [_HINT.sub("", a) for a in new] == [_HINT.sub("", b) for b in was])


def test_the_error_lines_are_those_of_main(monkeypatch: pytest.MonkeyPatch) -> None:
    """Thousands of broken vehicle and tuning mappings (tests/config_mutations.py: every key
    deleted, of every wrong type and size, misspelled; every drive with every torque
    source): the very lines, in the very order, of main's hand-written checks, except
    where main was wrong (FIXED_SINCE_MAIN, each with its lines now; a better "did you
    mean", drawn from every key of the mapping)."""
    old = _main_config(monkeypatch)
    n = differ = 0
    first: list[str] = []
    for name, kind, data in cases(REPO):
        new_parse = parse_vehicle if kind == "vehicle" else parse_tuning
        old_parse = old.parse_vehicle if kind == "vehicle" else old.parse_tuning
        new = _outcome(new_parse, ConfigError, copy.deepcopy(data))
        was = _outcome(old_parse, old.ConfigError, copy.deepcopy(data))
        n += 1
        if new != was and not _fixed(name, new, was):
            differ += 1
            if len(first) < 5:
                first.append(f"{name}:\n  main: {was}\n  now:  {new}")
    assert n > 5000
    assert differ == 0, "\n".join(first)


def _bus(module: Any, data: dict[str, Any]) -> object:
    problems: list[Any] = []
    section = module.Section("F", copy.deepcopy(data), "bus.", problems)
    made = (module.parse_buses(section) if "buses" in data else module.parse_bus(section))
    return [str(p) for p in problems], repr(made)


def test_the_bus_sections_lines_are_those_of_main(monkeypatch: pytest.MonkeyPatch) -> None:
    """The top-level file's bus: of one bus and of several, broken every way
    (tests/config_mutations.py): the very lines and values of main's checks."""
    from tireforce import config as new

    old = _main_config(monkeypatch)
    n = 0
    for name, data in bus_cases():
        assert _bus(new, data) == _bus(old, data), name
        n += 1
    assert n > 300


# --------------------------------------------------------------------------------------
# The reference: every key the parser accepts, and only those
# --------------------------------------------------------------------------------------

ROW = re.compile(r"^\| `([^`]+)` \|", re.MULTILINE)


def documented() -> dict[str, set[str]]:
    """File kind -> the dotted keys the reference has a row for."""
    text = config_reference_markdown()
    out: dict[str, set[str]] = {}
    parts = re.split(r"^## ", text, flags=re.MULTILINE)[1:]
    for (kind, title, _schema), part in zip(FILE_KINDS, parts, strict=True):
        assert part.startswith(title), (title, part[:40])
        out[kind] = set(ROW.findall(part))
    return out


def test_the_reference_has_a_row_for_every_key_of_every_schema_and_no_other() -> None:
    docs = documented()
    for kind, _title, schema in FILE_KINDS:
        keys = [dotted for dotted, _m, _k in key_rows(schema)]
        assert len(keys) == len(set(keys)), kind
        assert docs[kind] == set(keys), kind


def test_every_row_says_unit_default_rule_and_meaning() -> None:
    for line in config_reference_markdown().splitlines():
        if ROW.match(line):
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            assert len(cells) == 5 and all(cells), line


def _keys_of(data: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for key, value in data.items():
        out.append(prefix + str(key))
        if isinstance(value, dict):
            out += _keys_of(value, f"{prefix}{key}.")
    return out


def _as_documented(dotted: str) -> str:
    """A file's key as the reference names it (a name the file chooses as NAME)."""
    dotted = re.sub(r"^bus\.buses\.[^.]+", "bus.buses.NAME", dotted)
    return re.sub(r"\.options\.[^.]+$", ".options.NAME", dotted)


@pytest.mark.parametrize("kind", ["top-level", "vehicle", "tuning"])
def test_every_key_of_the_shipped_files_is_documented(kind: str) -> None:
    docs = documented()[kind]
    files = {"top-level": sorted((REPO / "config").glob("*.yaml")),
             "vehicle": sorted((REPO / "config" / "vehicles").glob("*.yaml")),
             "tuning": sorted((REPO / "config" / "tuning").glob("*.yaml"))}[kind]
    assert files
    for path in files:
        for key in _keys_of(read_yaml_mapping(path)):
            assert _as_documented(key) in docs, (path, key)


def _edit(data: dict[str, Any], dotted: str, value: object) -> dict[str, Any]:
    out = copy.deepcopy(data)
    *parents, last = dotted.split(".")
    node = out
    for p in parents:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            return out
    node[last] = value
    return out


def _bases(kind: str) -> list[dict[str, Any]]:
    """Files in which each documented key means something (an engine on an all-wheel-drive
    car, an axle torque's split, the confidence's groups on)."""
    if kind == "tuning":
        return [read_yaml_mapping(REPO / "config" / "tuning" / "default.yaml")]
    vehicles = REPO / "config" / "vehicles"
    engine = read_yaml_mapping(vehicles / "midsize_fwd_engine.yaml")
    awd = _edit(engine, "drive.layout", "all_wheel_drive")
    awd = _edit(awd, "drive.engine.front_share", 0.4)
    awd["rear_wheel_inertia_kgm2"] = 1.3
    return [read_yaml_mapping(vehicles / "midsize_fwd.yaml"),
            read_yaml_mapping(vehicles / "sedan_awd_electric.yaml"), awd]


def _unknown(lines: list[str], dotted: str) -> bool:
    return any(line.startswith(f"F: {dotted}: unknown key") for line in lines)


@pytest.mark.parametrize("kind", ["vehicle", "tuning"])
def test_every_documented_key_is_one_the_parser_accepts(kind: str) -> None:
    """Each documented key put into a file (a number, whatever its rule) is never an
    "unknown key" there; a key beside it that no schema has is one, in every mapping."""
    parse = parse_vehicle if kind == "vehicle" else parse_tuning
    bases = _bases(kind)
    for dotted in sorted(documented()[kind]):
        accepted = [not _unknown(_lines(parse, ConfigError, _edit(base, dotted, 0.5)), dotted)
                    for base in bases]
        assert any(accepted), dotted
        parent = dotted.rpartition(".")[0]
        stranger = f"{parent}.not_a_key" if parent else "not_a_key"
        for base in bases:
            node: Any = base
            for p in parent.split(".") if parent else ():
                node = node.get(p) if isinstance(node, dict) else None
            if isinstance(node, dict):
                lines = _lines(parse, ConfigError, _edit(base, stranger, 0.5))
                assert _unknown(lines, stranger), (stranger, lines)


def test_every_documented_top_level_key_is_one_the_parser_accepts(tmp_path: Path) -> None:
    for name in ("vehicles/midsize_fwd.yaml", "tuning/default.yaml"):
        target = tmp_path / name
        target.parent.mkdir(exist_ok=True)
        target.write_text((REPO / "config" / name).read_text())
    one = {"vehicle": "vehicles/midsize_fwd.yaml", "tuning": "tuning/default.yaml",
           "bus": {"interface": "virtual", "channel": "a", "bitrate": 500000,
                   "options": {"fd": True}}}
    several = {**one, "bus": {"buses": {"chassis": {"interface": "virtual", "channel": "a",
                                                    "bitrate": 500000,
                                                    "options": {"fd": True}}},
                              "estimates": "chassis"}}
    for data in (one, several):
        top = tmp_path / "top.yaml"
        top.write_text(yaml.safe_dump(data))
        config = load_config(top)  # every key of both forms accepted
        assert config.bus is not None or config.buses
        for key in _keys_of(data):
            assert _as_documented(key) in documented()["top-level"], key
    top = tmp_path / "top.yaml"
    top.write_text(yaml.safe_dump({**one, "profiles": "p.yaml"}))
    with pytest.raises(ConfigError) as err:
        load_config(top)
    assert [str(p) for p in err.value.problems] == [
        f"{top}: profiles: unknown key (did you mean 'profile'?)"]


def test_a_key_added_to_a_schema_is_read_and_shows_up_in_the_reference() -> None:
    """The reference and the reader take the same table: a key added to it is both."""
    from tireforce import config as config_module
    from tireforce.config_file import Section
    from tireforce.config_schema import Key, read

    extra = Key("new_key_s", "number", "a key added for the test", unit="s", default=1.0,
                test=lambda v: v >= 0.0, rule="must be >= 0")
    modes = config_module.MODES
    grown = Schema(modes.name, modes.doc, (*modes.keys, extra))
    tuning = Schema("", TUNING.doc, tuple(
        Key(k.name, k.kind, k.doc, schema=grown) if k.name == "modes" else k
        for k in TUNING.keys))
    text = config_reference_markdown((("tuning", "Tuning file", tuning),))
    assert "| `modes.new_key_s` | s | 1 | number; must be >= 0 | a key added for the test |" \
        in text
    data = read_yaml_mapping(REPO / "config" / "tuning" / "default.yaml")["modes"]
    problems: list[Any] = []
    values = read(Section("F", {**data, "new_key_s": -1.0}, "modes.", problems), grown)
    assert [str(p) for p in problems] == ["F: modes.new_key_s: -1.0: must be >= 0"]
    assert values["new_key_s"] != values["new_key_s"]  # NaN: failed
    problems.clear()
    assert read(Section("F", data, "modes.", problems), grown)["new_key_s"] == 1.0
    assert problems == []


def test_the_file_kinds_are_told_apart_by_the_schemas_keys() -> None:
    from tireforce import config as config_module

    assert TOP.key_names() == config_module._TOP_KEYS
    assert VEHICLE.key_names() == config_module._VEHICLE_KEYS
    assert TUNING.key_names() == config_module._TUNING_KEYS
    for kind, path in (("vehicle", "vehicles/hyundai_ioniq5_rwd.yaml"),
                       ("tuning", "tuning/default.yaml"),
                       ("top-level configuration", "tireforce.yaml")):
        assert file_kind(read_yaml_mapping(REPO / "config" / path)) == kind


def test_every_rule_is_named_and_described_in_the_reference() -> None:
    text = config_reference_markdown()
    for _kind, _title, schema in FILE_KINDS:
        for _dotted, mapping, _key in key_rows(schema):
            for rule in mapping.rules:
                assert f"- `{rule.name}`: " in text, rule.name
                assert rule.doc


def test_the_reference_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reference", "config"]) == 0
    assert capsys.readouterr().out == config_reference_markdown()
    proc = subprocess.run([sys.executable, "-m", "tireforce.config_reference"],
                          capture_output=True, text=True, check=True, timeout=120)
    assert proc.stdout == config_reference_markdown()


# --------------------------------------------------------------------------------------
# No import circle
# --------------------------------------------------------------------------------------


def test_the_can_layer_does_not_import_the_configuration() -> None:
    """tireforce.can reads files through tireforce.config_file; only tireforce.config
    imports the CAN layer (to check a top-level file's profile), so no circle."""
    for path in sorted((REPO / "src" / "tireforce" / "can").glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = ([node.module or ""] if isinstance(node, ast.ImportFrom)
                     else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            for name in names:
                assert name != "tireforce.config", path.name
    code = ("import sys, tireforce.can.profile, tireforce.can.estimate_frames, "
            "tireforce.can.input_frames; print('tireforce.config' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, timeout=120)
    assert proc.stdout.strip() == "False"


def test_a_misspelled_optional_key_absent_from_the_file_gets_its_did_you_mean() -> None:
    """main drew "did you mean" from the keys present only: an optional key left out and
    misspelled got no suggestion, or a far one."""
    data = read_yaml_mapping(REPO / "config" / "tuning" / "default.yaml")
    del data["kalman"]["yaw_psd_model"]
    data["kalman"]["yaw_psd_modle"] = 1.3
    with pytest.raises(ConfigError) as info:
        parse_tuning(data, "F")
    assert [str(p) for p in info.value.problems] == [
        "F: kalman.yaw_psd_modle: unknown key (did you mean 'yaw_psd_model'?)"]
