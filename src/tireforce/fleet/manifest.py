"""The work of a batch: which logs, with which configuration, under which vehicle and drive.

Three ways to say it (paths relative to the manifest's directory, or to the working
directory for ``--map``):

* a CSV manifest with a header: ``log`` (a path or a glob, ``**`` for any depth), ``config``
  (the car's top-level configuration), optional ``vehicle`` and ``drive``; every other column
  is drive metadata (kept in the summary as ``meta_<column>``). A row whose ``log`` starts
  with ``#`` is a comment.
* a YAML manifest ``logs:`` with a list of mappings of the same keys (``metadata:`` a mapping
  of its own), or ``directory: DIR`` with ``vehicles:``, a mapping of sub-directory names (or
  ``fnmatch`` patterns of them, the first match wins) to configurations;
* a directory and ``--map PATTERN=CONFIG`` options, as the YAML ``directory:`` form.

A directory's logs are the files below each mapped sub-directory, at any depth, that end in
:data:`LOG_SUFFIXES`; the vehicle is the sub-directory's name. Defaults elsewhere: the
vehicle is the configuration file's stem (``toyota_rav4``), the drive the log's path below
the glob's fixed part (below the sub-directory for a directory), without its log suffix,
with ``/`` as ``__``. Vehicles and drives are partition values of the dataset: letters,
digits, ``.``, ``_`` and ``-`` (other characters of a derived name become ``_``), at most
:data:`KEY_MAX` characters, and (vehicle, drive) unique in the batch.

Every problem is a :class:`~tireforce.config.ConfigProblem` line, all at once.
"""

from __future__ import annotations

import csv
import fnmatch
import glob
import io
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from tireforce.config import ConfigError, ConfigProblem, load_yaml_text
from tireforce.limits import MANIFEST_MAX_BYTES, InputTooLargeError, read_limited

__all__ = ["KEY_MAX", "LOG_SUFFIXES", "Job", "directory_jobs", "load_manifest", "metadata_keys",
           "parse_map_option"]

LOG_SUFFIXES = (".log", ".log.gz", ".asc", ".asc.gz", ".blf", ".blf.gz")
"""The file names a directory scan takes for logs (case-insensitive)."""
KEY_MAX = 128
"""Characters of a vehicle or drive name (a directory name of the dataset)."""
_KEY = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*\Z")
_META_KEY = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_COLUMNS = ("log", "config", "vehicle", "drive")
_WILDCARDS = re.compile(r"[*?\[]")


@dataclass(frozen=True)
class Job:
    """One log to replay."""

    log: Path
    config: Path
    vehicle: str
    drive: str
    metadata: tuple[tuple[str, str], ...] = field(default=())
    """Drive metadata from the manifest, (key, value) pairs, keys sorted."""

    @property
    def key(self) -> tuple[str, str]:
        return (self.vehicle, self.drive)


class _Problems:
    def __init__(self) -> None:
        self.items: list[ConfigProblem] = []

    def add(self, where: str, key: str, value: str, rule: str) -> None:
        self.items.append(ConfigProblem(where, key, value, rule))

    def raise_any(self) -> None:
        if self.items:
            raise ConfigError(self.items)


def load_manifest(path: Path) -> list[Job]:
    """The jobs of a CSV (``.csv``) or YAML (``.yaml``, ``.yml``) manifest.

    :raises ConfigError: every problem of the manifest, one line each."""
    name = str(path)
    try:
        text = read_limited(path, MANIFEST_MAX_BYTES, "a manifest").decode("utf-8")
    except FileNotFoundError:
        raise ConfigError([ConfigProblem(name, "(file)", "missing", "file not found")]) from None
    except (OSError, UnicodeDecodeError, InputTooLargeError) as exc:
        raise ConfigError([ConfigProblem(name, "(file)", "unreadable", str(exc))]) from None
    base = path.parent
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _csv_jobs(name, text, base)
    if suffix in (".yaml", ".yml"):
        return _yaml_jobs(name, text, base)
    raise ConfigError([ConfigProblem(name, "(file)", path.suffix or "(no suffix)",
                                     "a manifest is .csv or .yaml/.yml")])


def directory_jobs(directory: Path, mapping: list[tuple[str, Path]], where: str) -> list[Job]:
    """The jobs of a directory: each sub-directory whose name matches a pattern of
    ``mapping`` (the first that matches) with that configuration.

    :raises ConfigError: no such directory, a pattern that matches no sub-directory, no log
        at all, or bad names."""
    problems = _Problems()
    directory = _absolute(directory)
    mapping = [(pattern, _absolute(config)) for pattern, config in mapping]
    if not directory.is_dir():
        problems.add(where, "directory", str(directory), "not a directory")
        problems.raise_any()
    subdirs = sorted(p for p in directory.iterdir() if p.is_dir() and not p.name.startswith("."))
    jobs: list[Job] = []
    used = [False] * len(mapping)
    for sub in subdirs:
        for i, (pattern, config) in enumerate(mapping):
            if fnmatch.fnmatchcase(sub.name, pattern):
                used[i] = True
                vehicle = _derived_key(sub.name)
                jobs.extend(Job(log, config, vehicle, _drive_name(log, sub))
                            for log in _logs_below(sub))
                break
    for (pattern, _config), hit in zip(mapping, used, strict=True):
        if not hit:
            problems.add(where, f"vehicles: {pattern}", str(directory),
                         "matches no sub-directory")
    if not jobs and not problems.items:
        problems.add(where, "directory", str(directory), "no logs in the mapped sub-directories "
                     "(" + ", ".join(LOG_SUFFIXES) + ")")
    problems.raise_any()
    return _checked(jobs, where)


def parse_map_option(text: str) -> tuple[str, Path]:
    """``PATTERN=CONFIG`` of ``--map``; ValueError when there is no ``=``."""
    pattern, eq, config = text.partition("=")
    if not eq or not pattern or not config:
        raise ValueError(f"{text!r}: must be SUBDIR=CONFIG (SUBDIR a name or pattern)")
    return pattern, Path(config)


def _csv_jobs(name: str, text: str, base: Path) -> list[Job]:
    problems = _Problems()
    reader = csv.DictReader(io.StringIO(text, newline=""))
    header = reader.fieldnames or []
    for column in ("log", "config"):
        if column not in header:
            problems.add(name, "(header)", ",".join(header)[:100] or "(empty)",
                         f"needs a column {column!r} (columns: log, config, optional vehicle, "
                         "drive, and metadata)")
    for column in header:
        if column not in _COLUMNS and not _META_KEY.match(column or ""):
            problems.add(name, "(header)", column or "(empty)",
                         "a metadata column is a name of letters, digits and _")
    if len(set(header)) != len(header):
        problems.add(name, "(header)", ",".join(header)[:100], "a column appears twice")
    problems.raise_any()
    entries: list[tuple[str, dict[str, Any]]] = []
    for number, row in enumerate(reader, start=2):
        if None in row:
            problems.add(f"{name}:{number}", "(row)", "", "more fields than the header")
            continue
        if (row.get("log") or "").startswith("#") or not any((v or "").strip()
                                                           for v in row.values()):
            continue
        entry: dict[str, Any] = {k: (row[k] or "").strip() for k in _COLUMNS if k in row}
        entry["metadata"] = {k: v.strip() for k, v in row.items()
                             if k not in _COLUMNS and v is not None and v.strip()}
        entries.append((f"{name}:{number}", entry))
    problems.raise_any()
    return _entry_jobs(entries, base, name)


def _yaml_jobs(name: str, text: str, base: Path) -> list[Job]:
    try:
        data = load_yaml_text(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "(file)"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError([ConfigProblem(name, where, "not YAML", str(problem))]) from None
    if not isinstance(data, dict):
        raise ConfigError([ConfigProblem(name, "(file)", type(data).__name__,
                                         "must be a mapping: logs: or directory: and "
                                         "vehicles:")])
    problems = _Problems()
    unknown = set(data) - {"logs", "directory", "vehicles"}
    for key in sorted(map(str, unknown)):
        problems.add(name, key, "", "unknown key (logs, directory, vehicles)")
    if ("logs" in data) == ("directory" in data):
        problems.add(name, "(file)", "", "needs logs: or directory: (one of them)")
    problems.raise_any()
    if "directory" in data:
        vehicles = data.get("vehicles")
        if not isinstance(data["directory"], str) or not isinstance(vehicles, dict) \
                or not vehicles or not all(isinstance(k, str) and isinstance(v, str)
                                           for k, v in vehicles.items()):
            raise ConfigError([ConfigProblem(name, "directory", "", "a path, with vehicles: a "
                                             "mapping of sub-directories to configuration "
                                             "paths")])
        mapping = [(k, base / v) for k, v in vehicles.items()]
        return directory_jobs(base / data["directory"], mapping, name)
    logs = data["logs"]
    if not isinstance(logs, list) or not logs:
        raise ConfigError([ConfigProblem(name, "logs", "", "a list of mappings (log:, config:, "
                                         "optional vehicle:, drive:, metadata:)")])
    entries: list[tuple[str, dict[str, Any]]] = []
    for i, item in enumerate(logs):
        where = f"{name}: logs[{i}]"
        if not isinstance(item, dict):
            problems.add(where, "(entry)", type(item).__name__, "must be a mapping")
            continue
        for key in sorted(map(str, set(item) - {*_COLUMNS, "metadata"})):
            problems.add(where, key, "", "unknown key (log, config, vehicle, drive, metadata)")
        entry: dict[str, Any] = {}
        for key in _COLUMNS:
            value = item.get(key, "")
            if not isinstance(value, str):
                problems.add(where, key, str(value), "must be a string")
                value = ""
            entry[key] = value.strip()
        meta = item.get("metadata", {})
        if not isinstance(meta, dict) or not all(isinstance(v, str | int | float | bool)
                                                 for v in meta.values()):
            problems.add(where, "metadata", "", "a mapping of names to scalars")
            meta = {}
        entry["metadata"] = {str(k): str(v) for k, v in meta.items()}
        for key in entry["metadata"]:
            if not _META_KEY.match(key):
                problems.add(where, f"metadata: {key}", "",
                             "a metadata name is letters, digits and _")
        entries.append((where, entry))
    problems.raise_any()
    return _entry_jobs(entries, base, name)


def _entry_jobs(entries: list[tuple[str, dict[str, Any]]], base: Path, name: str) -> list[Job]:
    problems = _Problems()
    jobs: list[Job] = []
    for where, entry in entries:
        if not entry.get("log"):
            problems.add(where, "log", "", "missing (a path or a glob)")
            continue
        if not entry.get("config"):
            problems.add(where, "config", "", "missing (the car's top-level configuration)")
            continue
        pattern = entry["log"]
        config = _absolute(base / entry["config"])
        full = str(_absolute(base / pattern))
        if _WILDCARDS.search(pattern):
            logs = sorted(Path(p) for p in glob.glob(full, recursive=True) if os.path.isfile(p))
            if not logs:
                problems.add(where, "log", pattern, "the glob matches no file")
                continue
            wildcard = _WILDCARDS.search(full)
            fixed = Path(os.path.dirname(full[: wildcard.start() if wildcard else None]))
        else:
            logs = [Path(full)]
            fixed = Path(full).parent
        if entry.get("drive") and len(logs) > 1:
            problems.add(where, "drive", entry["drive"],
                         f"one drive name for {len(logs)} logs (leave it out: each log's own)")
            continue
        vehicle = entry.get("vehicle") or _derived_key(config.name.split(".")[0])
        meta = tuple(sorted(entry.get("metadata", {}).items()))
        for log in logs:
            drive = entry.get("drive") or _drive_name(log, fixed)
            jobs.append(Job(log, config, vehicle, drive, meta))
    problems.raise_any()
    return _checked(jobs, name)


def _checked(jobs: list[Job], where: str) -> list[Job]:
    """Names valid, (vehicle, drive) unique."""
    problems = _Problems()
    seen: dict[tuple[str, str], Job] = {}
    for job in jobs:
        for what, value in (("vehicle", job.vehicle), ("drive", job.drive)):
            if not _KEY.match(value) or len(value) > KEY_MAX:
                problems.add(where, what, value, f"letters, digits, '.', '_' and '-', starting "
                             f"with a letter or digit, at most {KEY_MAX} characters")
        other = seen.get(job.key)
        if other is not None:
            problems.add(where, "drive", f"{job.vehicle}/{job.drive}",
                         f"two logs have this vehicle and drive: {other.log} and {job.log} "
                         "(give each a drive name)")
        seen.setdefault(job.key, job)
    problems.raise_any()
    return jobs


def _absolute(path: Path) -> Path:
    """An absolute path (symbolic links kept): workers may run in another directory."""
    return Path(os.path.abspath(path))


def _logs_below(directory: Path) -> list[Path]:
    found: list[Path] = []
    for root, dirs, files in os.walk(directory):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        found.extend(Path(root) / f for f in files
                     if f.lower().endswith(LOG_SUFFIXES) and not f.startswith("."))
    return sorted(found)


def _drive_name(log: Path, base: Path) -> str:
    try:
        rel = log.relative_to(base).as_posix()
    except ValueError:
        rel = log.name
    lower = rel.lower()
    for suffix in sorted(LOG_SUFFIXES, key=len, reverse=True):
        if lower.endswith(suffix):
            rel = rel[: -len(suffix)]
            break
    return _derived_key(rel.replace("/", "__"))


def _derived_key(text: str) -> str:
    key = re.sub(r"[^A-Za-z0-9._-]", "_", text)[:KEY_MAX]
    return key if key[:1].isalnum() else ("x" + key)[:KEY_MAX]


def metadata_keys(jobs: list[Job]) -> list[str]:
    """The metadata names of the jobs, sorted."""
    return sorted({k for job in jobs for k, _ in job.metadata})
