"""What decides whether a log is replayed again: hashes of its content, its configuration and
the code that computes the estimates (standard library only).

* the input: SHA-256 of the log's bytes as stored (a ``.gz`` compressed), read in 1 MiB
  blocks;
* the configuration: SHA-256 over the SHA-256 of each file a top-level configuration
  brings in, by role: the top-level file, vehicle, tuning, signal profile, the profile's
  DBC and the estimates DBC (their contents, not their paths: a moved copy is the same
  configuration);
* the code: the project version and SHA-256 over the source of the modules that compute a
  step's values or read logs (:data:`CODE_MODULES`), so that a changed estimator re-runs
  its logs even while the version number has not moved.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path
from typing import Any

from tireforce.params import TireforceConfig

__all__ = ["CODE_MODULES", "code_hash", "config_files", "config_hash", "file_sha256"]

BLOCK = 1 << 20
PACKAGE = Path(__file__).resolve().parent.parent
CODE_MODULES = ("estimator", "can", "logs", "config.py", "params.py", "limits.py",
                "pipeline.py", "replay.py", "fleet/schema.py", "fleet/task.py")
"""Paths below the ``tireforce`` package whose ``.py`` files make :func:`code_hash`."""


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes, hex. :raises OSError: as ``open`` and ``read`` do."""
    digest = hashlib.sha256()
    with open(path, "rb", buffering=0) as f:
        while block := f.read(BLOCK):
            digest.update(block)
    return digest.hexdigest()


def config_files(config: TireforceConfig, profile: Any) -> list[tuple[str, Path]]:
    """Every file of a loaded configuration, by role."""
    files = [("config", config.path), ("vehicle", config.vehicle_path),
             ("tuning", config.tuning_path)]
    if config.profile_path is not None:
        files.append(("profile", config.profile_path))
    dbc = getattr(profile, "dbc_path", None)
    if dbc is not None:
        files.append(("profile_dbc", Path(dbc)))
    if config.estimates_dbc_path is not None:
        files.append(("estimates_dbc", config.estimates_dbc_path))
    return files


def config_hash(config: TireforceConfig, profile: Any) -> str:
    """SHA-256 (hex) of a configuration's files' contents, by role."""
    digest = hashlib.sha256()
    for role, path in config_files(config, profile):
        digest.update(f"{role}\0{file_sha256(path)}\n".encode())
    return digest.hexdigest()


@functools.cache
def code_hash() -> str:
    """SHA-256 (hex, the first 16 digits) of :data:`CODE_MODULES`' sources (once a process)."""
    digest = hashlib.sha256()
    for name in CODE_MODULES:
        path = PACKAGE / name
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        for file in files:
            digest.update(f"{file.relative_to(PACKAGE).as_posix()}\0".encode())
            digest.update(file.read_bytes())
    return digest.hexdigest()[:16]
