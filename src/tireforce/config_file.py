"""One configuration file read: its problems, the strict YAML loader, typed access to a
mapping.

What every reader of a tireforce file needs and nothing more (standard library, PyYAML and
:mod:`tireforce.limits`): the configuration's schemas (:mod:`tireforce.config`), the signal
profile (:mod:`tireforce.can.profile`), the estimates DBC, the fleet manifest. The CAN layer
imports this module, never :mod:`tireforce.config` (which imports the CAN layer to check a
top-level file's profile): no import circle.

Every problem found is a :class:`ConfigProblem` naming the file, the key (dotted path), the
value and the rule it breaks; :class:`ConfigError` carries all problems of a load, each
printed as one line.
"""

from __future__ import annotations

import difflib
import math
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

__all__ = ["ConfigError", "ConfigProblem", "Section", "load_yaml_text", "read_yaml_mapping",
           "show"]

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
                None, None, f"duplicate key {show(key)}", key_node.start_mark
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
        self.problems.append(ConfigProblem(self.file, self.key(name), show(value), rule))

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


def show(value: object) -> str:
    """A value as a problem line shows it: its repr, cut to 60 characters."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
