"""One log on a worker: :func:`run_job` replays it with ``replay_log`` (exactly as
``tireforce replay`` does: the same pipeline, step grid and counts), writes its steps as one
Parquet file of the dataset and returns its summary row. It never raises: whatever goes
wrong is the row's ``status`` ``failed`` and its ``error``.

The file is written beside its final name (a hidden temporary, ignored by Parquet readers)
and renamed over it when complete, so a reader never sees half a file and a re-run replaces
the old one; a log that fails leaves no file (an older one is removed: the dataset holds
what the summary says). Memory: the log is streamed (1 MiB blocks) and the steps go out in
row groups of :data:`~tireforce.fleet.schema.ROW_GROUP_STEPS`, so a task's memory does not
grow with its log.
"""

from __future__ import annotations

import contextlib
import datetime
import functools
import logging
import os
import socket
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from tireforce import __version__
from tireforce.can.profile import Profile
from tireforce.config import ConfigError, check_frame_ids, load_config
from tireforce.fleet.fingerprint import code_hash, config_hash, file_sha256
from tireforce.fleet.manifest import Job
from tireforce.fleet.schema import (
    GROUP_COLUMNS,
    ROW_GROUP_STEPS,
    SCHEMA_VERSION,
    STEP_SCHEMA,
    StepBuffer,
    by_message_json,
    cause_totals,
    step_metadata,
)
from tireforce.logs.frames import LogError
from tireforce.params import TireforceConfig
from tireforce.replay import ReplayResult, load_estimates_db, load_replay_profile, replay_log

__all__ = ["DATA_FILE", "TaskSpec", "data_file", "run_job"]

log = logging.getLogger(__name__)

DATA_FILE = "part-0.parquet"
ESTIMATES_DIR = "estimates"


@dataclass(frozen=True)
class TaskSpec:
    """What a worker needs for one log (small: sent with the task)."""

    job: Job
    out_dir: str
    """The dataset's directory, as the workers see it."""
    config_hash: str
    """The configuration's hash as the client computed it (the worker checks its files)."""
    version: str
    code_hash: str
    """The client's tireforce: a worker with another refuses (a dataset of one code)."""
    previous: dict[str, Any] | None = None
    """The log's row of the last run, when its content may be unchanged (its hash decides:
    the row is kept, nothing replayed)."""


def data_file(job: Job) -> str:
    """The steps file of a job, relative to the dataset's directory (hive partitions)."""
    return f"{ESTIMATES_DIR}/vehicle={job.vehicle}/drive={job.drive}/{DATA_FILE}"


@functools.lru_cache(maxsize=32)
def _loaded(path: str, expected_hash: str) -> tuple[TireforceConfig, Profile, Any]:
    """A configuration loaded once per worker process (the DBCs parsed, the codecs
    compiled), checked to be the one the client hashed."""
    config = load_config(Path(path))
    profile = load_replay_profile(config)
    estimates_db = load_estimates_db(config)
    check_frame_ids(config, profile, estimates_db)
    found = config_hash(config, profile)
    if found != expected_hash:
        raise ConfigError([])  # the message is made by the caller
    return config, profile, estimates_db


def run_job(spec: TaskSpec) -> dict[str, Any]:
    """Replay one log into its Parquet file; its summary row (never raises)."""
    started = time.perf_counter()
    job = spec.job
    row: dict[str, Any] = {
        "vehicle": job.vehicle, "drive": job.drive, "log": str(job.log),
        "config": str(job.config), "config_hash": spec.config_hash, "version": __version__,
        "code_hash": code_hash(), "schema_version": SCHEMA_VERSION,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        **{f"meta_{k}": v for k, v in job.metadata}}
    out_dir = Path(spec.out_dir)
    final = out_dir / data_file(job)
    try:
        if (__version__, code_hash()) != (spec.version, spec.code_hash):
            raise _LogFailedError(f"this worker runs tireforce {__version__} (code {code_hash()}), "
                          f"the client {spec.version} (code {spec.code_hash}): install the "
                          "same on every worker")
        try:
            config, profile, estimates_db = _loaded(str(job.config), spec.config_hash)
        except ConfigError as exc:
            raise _LogFailedError("; ".join(str(p) for p in exc.problems)
                          or f"{job.config}: the configuration's files differ from the "
                          "client's (changed since the batch started, or another file on "
                          "this worker)") from None
        try:
            st = os.stat(job.log)
            row["input_bytes"], row["input_mtime_ns"] = st.st_size, st.st_mtime_ns
            row["input_hash"] = file_sha256(job.log)
        except OSError as exc:
            raise _LogFailedError(f"{job.log}: {exc.strerror or exc}") from None
        previous = spec.previous
        if previous is not None and previous.get("input_hash") == row["input_hash"] \
                and final.exists():
            kept = dict(previous, log=str(job.log), input_mtime_ns=row["input_mtime_ns"],
                        worker=row["worker"])
            kept["_unchanged"] = True
            return kept
        result = _replay(config, profile, estimates_db, job, final, row)
    except (_LogFailedError, LogError) as exc:  # LogError: missing, not a log, empty
        _remove(final)
        row.update(status="failed", error=str(exc))
    except Exception as exc:  # one log never stops the batch: the row says what happened
        log.exception("%s: failed", job.log)
        _remove(final)
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    else:
        _result_columns(row, result)
        if result.error or result.bad_lines:
            row["status"] = "damaged"
            row["error"] = result.error or f"{result.bad_lines} bad lines skipped"
        else:
            row["status"] = "ok"
        row["data_file"] = data_file(job)
    row["wall_s"] = time.perf_counter() - started
    row["finished_at"] = datetime.datetime.now(datetime.UTC)
    return row


class _LogFailedError(Exception):
    """A log that cannot be replayed; the message is the summary's ``error``."""


def _replay(config: TireforceConfig, profile: Profile, estimates_db: Any, job: Job,
            final: Path, row: dict[str, Any]) -> ReplayResult:
    """The replay into a temporary file beside ``final``, renamed over it when complete."""
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".{final.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
    meta = {"schema_version": str(SCHEMA_VERSION), "version": __version__,
            "code_hash": code_hash(), "config_hash": row["config_hash"],
            "input_hash": row["input_hash"], "log": str(job.log), "config": str(job.config),
            "vehicle": job.vehicle, "drive": job.drive, "vehicle_name": config.vehicle.name,
            "method": config.tuning.method}
    meta.update({f"meta.{k}": v for k, v in job.metadata})
    schema = STEP_SCHEMA.with_metadata(step_metadata(meta))
    try:
        with pq.ParquetWriter(tmp, schema, compression="zstd") as writer:
            buffer = StepBuffer()
            write_batch: Callable[[pa.RecordBatch], None] = writer.write_batch

            def flush() -> None:
                batch = buffer.take()
                times = batch.column(0)
                if row.get("t_first") is None:
                    row["t_first"] = times[0].as_py()
                row["t_last"] = times[-1].as_py()
                write_batch(batch)

            def on_step(out: Any) -> None:
                buffer.add(out)
                if buffer.rows >= ROW_GROUP_STEPS:
                    flush()

            result = replay_log(config, profile, estimates_db, job.log, on_step=on_step)
            if buffer.rows:
                flush()
        if not result.frames and not result.error:
            raise _LogFailedError(f"{job.log}: no CAN frames in the log")
        os.replace(tmp, final)
    finally:
        _remove(tmp)
    return result


def _remove(path: Path) -> None:
    """Remove a steps file (or its temporary), and its drive's directory once empty."""
    with contextlib.suppress(FileNotFoundError):
        path.unlink()
    with contextlib.suppress(OSError):  # not empty: another file is there
        path.parent.rmdir()


def _result_columns(row: dict[str, Any], r: ReplayResult) -> None:
    steps = r.steps
    row.update(frames=r.frames, steps=steps, bad_lines=r.bad_lines,
               replay_s=r.seconds, frames_per_s=r.frames_per_s, log_span_s=r.log_span_s,
               out_of_order=r.clock.out_of_order, time_jumps=r.clock.time_jumps,
               skipped_steps=r.clock.skipped_steps, bad_time_frames=r.clock.non_finite,
               frames_by_message=by_message_json(r.by_message))
    row["valid_share_all"] = (steps - r.invalid_steps) / steps if steps else None
    for group, column in GROUP_COLUMNS.items():
        row[f"valid_share_{column}"] = r.valid_steps.get(group, 0) / steps if steps else None
    for cause, n in cause_totals(r.by_message).items():
        row[f"frames_{cause}"] = n
