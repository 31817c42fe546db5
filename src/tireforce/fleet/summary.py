"""The summary table (``summary.parquet``, one row per log and drive, the latest run of each)
and what it decides on the next batch: :func:`decide`.

A log is not replayed again when its last run finished (``ok``, or ``damaged``: a broken
log gives the same result again) with the same configuration hash, project version, code
hash and schema version, its steps file is there, and its input is the same: the same size
and modification time, or, when those changed (a copy, a ``touch``), the same SHA-256 --
that check runs on the worker, which then keeps the old row. A ``failed`` log is always
tried again (a lost worker, a file that was missing). Rows of logs that are not in this
batch are kept, as are their files.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from tireforce.config import ConfigError, ConfigProblem
from tireforce.fleet.manifest import Job
from tireforce.fleet.schema import SCHEMA_VERSION, summary_table

__all__ = ["SUMMARY_FILE", "Decision", "decide", "read_summary", "write_summary"]

SUMMARY_FILE = "summary.parquet"
FINISHED = ("ok", "damaged")


@dataclass(frozen=True)
class Decision:
    run: bool
    reason: str
    previous: dict[str, Any] | None = None
    """The last row, for the worker's content check (``run`` with a touched input)."""


def read_summary(out_dir: Path) -> dict[tuple[str, str], dict[str, Any]]:
    """The last summary's rows by (vehicle, drive); none if there is no summary yet.

    :raises ConfigError: a summary that cannot be read (it is left as it is)."""
    path = out_dir / SUMMARY_FILE
    if not path.exists():
        return {}
    try:
        rows = pq.read_table(path).to_pylist()
        return {(r["vehicle"], r["drive"]): r for r in rows}
    except (OSError, pa.ArrowException, KeyError) as exc:  # ArrowInvalid: not Parquet
        raise ConfigError([ConfigProblem(str(path), "(file)", "unreadable",
                                         f"{type(exc).__name__}: {exc}; move it away to "
                                         "replay every log again")]) from None


def write_summary(out_dir: Path, rows: dict[tuple[str, str], dict[str, Any]],
                  version: str) -> Path:
    """``summary.parquet``, rows sorted by vehicle and drive, replaced whole (a temporary
    renamed over it: a reader sees the old one or the new one)."""
    ordered = [rows[k] for k in sorted(rows)]
    meta_keys = sorted({k[5:] for r in ordered for k in r if k.startswith("meta_")})
    table = summary_table(ordered, meta_keys, version)
    path = out_dir / SUMMARY_FILE
    tmp = out_dir / f".{SUMMARY_FILE}.{os.getpid()}.tmp"
    pq.write_table(table, tmp, compression="zstd")
    os.replace(tmp, path)
    return path


def decide(job: Job, previous: dict[str, Any] | None, config_hash: str, version: str,
           code_hash: str, out_dir: Path, force: bool = False) -> Decision:
    """Whether ``job`` runs, and why."""
    if force:
        return Decision(True, "--force")
    if previous is None:
        return Decision(True, "new")
    if previous.get("status") not in FINISHED:
        return Decision(True, "failed before")
    if previous.get("config_hash") != config_hash:
        return Decision(True, "configuration changed")
    if (previous.get("version"), previous.get("code_hash"),
            previous.get("schema_version")) != (version, code_hash, SCHEMA_VERSION):
        return Decision(True, "tireforce changed")
    data = previous.get("data_file")
    if not data or not (out_dir / data).exists():
        return Decision(True, "steps file missing")
    try:
        st = os.stat(job.log)
    except OSError:
        return Decision(True, "log missing")
    if (str(job.log), st.st_size, st.st_mtime_ns) == (
            previous.get("log"), previous.get("input_bytes"), previous.get("input_mtime_ns")):
        return Decision(False, "up to date")
    return Decision(True, "log touched or moved: its content decides", previous)
