"""The declarative schema of the configuration files: one table of keys per mapping, read by
one reader and documented by :mod:`tireforce.config_reference` from the same entries.

A :class:`Key` is one key of a mapping: its kind (number, whole number, list of numbers,
true/false, text, one of some choices, a nested mapping), unit, default (or
:data:`REQUIRED`), rule (the test of a number and the text an error line shows as its RULE)
and a description. A :class:`Rule` is a check across keys (lf < L, the roll stiffness that
holds the body, ...): a named function that runs once the keys before it are read, with its
description. A :class:`Schema` is one mapping: its keys and rules in the order they are read
(the order of the error lines), what builds the dataclass from the values read, and the
schemas of its nested mappings.

:func:`read` walks a schema over a :class:`~tireforce.config_file.Section`: each key by its
kind, each rule at its place, then the unknown keys (with "did you mean"). A key whose
reading cannot be said by its kind (a value or a mapping per wheel, a key that only exists
for some other key's values) has a ``read`` function of its own, still taking its rule and
unit from its entry; its conditions are in its ``when`` text for the reference.
No import of its own beyond the standard library and :mod:`tireforce.config_file`: the
tables are data (about 4 ms of import, benchmarks/config_schema_choice.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Final

from tireforce.config_file import Section


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Final = _Required()
"""The default of a key that must be given."""

KINDS: tuple[str, ...] = ("number", "whole", "numbers", "number_or_null", "flag", "text",
                          "choice", "path", "scalar", "section", "mapping")
"""What a key holds (:attr:`Key.kind`)."""


@dataclass(frozen=True)
class Key:
    """One key of a mapping: what the reader checks and the reference documents."""

    name: str
    kind: str
    """One of :data:`KINDS`."""
    doc: str
    """What it is, for the reference."""
    unit: str = ""
    default: object = REQUIRED
    """The value when the key is absent, or :data:`REQUIRED`."""
    default_doc: str = ""
    """The default as the reference shows it where the value itself does not say it (a
    derived value, a default that depends on other keys)."""
    test: Callable[[float], bool] | None = None
    """A number's test (a list's: each entry's)."""
    rule: str = ""
    """The error line's RULE when ``test`` fails (also the reference's rule)."""
    choices: tuple[str, ...] = ()
    """A ``choice`` key's values."""
    length: int | None = None
    """A ``numbers`` key's length (None: any, at least one)."""
    schema: Schema | None = None
    """A ``section``'s keys."""
    maximum: tuple[float, str] | None = None
    """A plausibility bound (limit, unit and hint) beyond which the value is in the wrong
    unit; checked by the schema's rule that names it, after the per-key rules."""
    when: str = ""
    """When the key is read (a conditional key), for the reference."""
    hinted: bool = False
    """Offered as the "did you mean" of a misspelled key even when absent (an optional key
    is otherwise suggested only when the file has it)."""
    read: Callable[[Section, Key, Values], Any] | None = None
    """Reads the key where its kind cannot (a value or a mapping; a conditional key)."""

    @property
    def nested(self) -> Schema:
        """The schema of a section's (or a mapping's, or a value-or-mapping's) keys."""
        if self.schema is None:
            raise TypeError(f"{self.name} has no nested keys")
        return self.schema

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"{self.name}: unknown kind {self.kind!r}")
        if self.kind in ("section", "mapping") and self.schema is None:
            raise ValueError(f"{self.name}: a {self.kind} needs its schema")

    @property
    def required(self) -> bool:
        return self.default is REQUIRED


@dataclass(frozen=True)
class Rule:
    """A check across keys: ``check(section, values)`` records its problems on the section
    (and may set derived values); it runs right after the key ``after`` is read (an empty
    ``after``: once every key is). A rule across files has no ``check`` here: the function
    ``where`` names checks it (it needs the files a top-level file names)."""

    name: str
    doc: str
    check: Callable[[Section, Values], None] | None
    after: str = ""
    where: str = ""


@dataclass(frozen=True)
class Schema:
    """One mapping of a file kind: its keys and rules in reading order."""

    name: str
    """The mapping's dotted place in its file ("" for the file itself; ``NAME`` stands for a
    name the file chooses)."""
    doc: str
    keys: tuple[Key, ...]
    rules: tuple[Rule, ...] = ()
    build: Callable[[Values], Any] | None = None
    """The dataclass from the values read (None where they cannot make one); None: the
    values themselves."""
    extra_keys: str = ""
    """A mapping of free names (bus options, a bus per name): what its keys are, for the
    reference; the reader of the key that holds it checks them."""
    by_name: dict[str, Key] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = [k.name for k in self.keys]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.name}: a key twice")
        for rule in self.rules:
            if rule.after and rule.after not in names:
                raise ValueError(f"{self.name}: rule {rule.name} after unknown key {rule.after}")
        object.__setattr__(self, "by_name", {k.name: k for k in self.keys})

    def __getitem__(self, name: str) -> Key:
        return self.by_name[name]

    def key_names(self) -> frozenset[str]:
        return frozenset(self.by_name)


class Values(dict[str, Any]):
    """The values read so far of one mapping (by key), its section, the number of problems
    its file had before it (:meth:`failed`), and the enclosing mapping's (``outer``)."""

    def __init__(self, section: Section, outer: Values | None = None) -> None:
        super().__init__()
        self.section = section
        self.outer = outer
        self.start = len(section.problems)

    def failed(self) -> bool:
        """Whether reading this mapping found a problem."""
        return len(self.section.problems) > self.start


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def read_key(s: Section, key: Key, values: Values) -> Any:
    """One key by its kind: the value, or a failed one (NaN, None, "" or ()) with its
    problem recorded on ``s``; an absent optional key is its default."""
    if key.read is not None:
        return key.read(s, key, values)
    if not key.required and not s.has(key.name):
        if key.hinted:
            s.used.add(key.name)
        return key.default
    if key.kind in ("number", "whole"):
        if key.test is None and not key.rule:
            return s.number(key.name)
        return s.number(key.name, key.test, key.rule, required=key.required)
    if key.kind == "number_or_null":
        if s.get(key.name, required=False) is None:
            return None
        return s.number(key.name, key.test, key.rule)
    if key.kind == "numbers":
        return s.numbers(key.name, key.length, key.test or (lambda _: True), key.rule)
    if key.kind == "flag":
        return s.flag(key.name)
    if key.kind in ("text", "path"):
        return s.text(key.name)
    if key.kind == "choice":
        return s.text(key.name, key.choices)
    if key.kind != "section":  # a mapping of free names, a scalar of one: its own reader
        raise TypeError(f"{key.name}: a {key.kind} key needs its read function")
    sub = s.section(key.name, required=key.required)
    if sub is None:
        return None
    return read(sub, key.nested, values)


def read(s: Section, schema: Schema, outer: Values | None = None) -> Any:
    """Read the mapping ``s`` by ``schema``: every key, every rule at its place, the unknown
    keys; then its build (None where the values cannot make one)."""
    values = Values(s, outer)
    after: dict[str, list[Callable[[Section, Values], None]]] = {}
    for rule in schema.rules:
        if rule.check is not None:  # a rule across files is checked where it says
            after.setdefault(rule.after, []).append(rule.check)
    for key in schema.keys:
        values[key.name] = read_key(s, key, values)
        for check in after.get(key.name, ()):
            check(s, values)
    for check in after.get("", ()):
        check(s, values)
    s.finish(schema.key_names())  # "did you mean" among every key, absent ones too
    return values if schema.build is None else schema.build(values)


def walk(schema: Schema, prefix: str = "") -> list[tuple[str, Schema, Key]]:
    """Every (dotted path of its mapping, mapping, key) of a file kind, each nested mapping
    right after the key that holds it."""
    out: list[tuple[str, Schema, Key]] = []
    for key in schema.keys:
        out.append((prefix, schema, key))
        if key.schema is not None:
            out.extend(walk(key.schema, f"{prefix}{key.name}."))
    return out
