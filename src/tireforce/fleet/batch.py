"""The client side of ``tireforce batch``: plan the work (:func:`plan`: every configuration
validated, each log's resume decision), open the output (:func:`open_output`: a marker, a
lock), then run the logs as Dask tasks (:func:`run_plan`) on a ``LocalCluster`` or an
existing scheduler (:func:`open_client`), writing the summary as results come in.

The client reads the manifest, the configurations and the logs' sizes; the workers read the
logs and the configurations again and write the steps files, so on a cluster every path
(logs, configurations, the output directory) must be the same on every machine (a shared
file system).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tireforce import __version__
from tireforce.config import ConfigError, ConfigProblem, check_frame_ids, load_config
from tireforce.fleet.fingerprint import code_hash, config_files, config_hash
from tireforce.fleet.manifest import Job
from tireforce.fleet.schema import SCHEMA_VERSION, STEP_SCHEMA
from tireforce.fleet.summary import SUMMARY_FILE, Decision, decide, read_summary, write_summary
from tireforce.fleet.task import ESTIMATES_DIR, TaskSpec, data_file, run_job
from tireforce.replay import load_estimates_db, load_replay_profile

__all__ = ["MARKER", "BatchResult", "Plan", "input_files", "open_client", "open_output",
           "output_files", "plan", "run_plan"]

log = logging.getLogger(__name__)

MARKER = "_tireforce_fleet.json"
"""In the output directory: says it is a tireforce dataset (a non-empty directory without
it is refused, so that a batch never writes into a directory of something else)."""
LOCK = ".tireforce-batch.lock"
SUMMARY_EVERY = 100
"""Results between two writes of the summary (and at least every
:data:`SUMMARY_EVERY_S`): a batch that is killed loses at most those rows, whose logs run
again on the next batch."""
SUMMARY_EVERY_S = 30.0
CONNECT_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class PlannedJob:
    job: Job
    config_hash: str
    decision: Decision


@dataclass
class Plan:
    items: list[PlannedJob]
    previous: dict[tuple[str, str], dict[str, Any]]
    """The last summary's rows (kept for the logs not in this batch)."""
    config_files: dict[Path, list[tuple[str, Path]]] = field(default_factory=dict)
    """Every file of each configuration, by role (:func:`input_files`)."""

    @property
    def to_run(self) -> list[PlannedJob]:
        return [p for p in self.items if p.decision.run]


@dataclass
class BatchResult:
    planned: int = 0
    up_to_date: int = 0
    unchanged: int = 0
    """Logs run whose content proved the same as before (the row kept, nothing replayed)."""
    by_status: dict[str, int] = field(default_factory=dict)
    frames: int = 0
    steps: int = 0
    seconds: float = 0.0
    failed: list[dict[str, Any]] = field(default_factory=list)
    """The rows of the failed and damaged logs."""
    not_run: int = 0
    """Logs not run because the batch was stopped (they run on the next batch)."""
    stopped_by: str = ""
    summary_path: Path | None = None

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def plan(jobs: list[Job], out_dir: Path, force: bool = False) -> Plan:
    """Validate every configuration (as ``tireforce replay`` does: the files, the profile
    against its DBC, the estimates DBC, the frame IDs) and decide each log.

    :raises ConfigError: every problem of every configuration."""
    hashes: dict[Path, str] = {}
    files: dict[Path, list[tuple[str, Path]]] = {}
    problems: list[ConfigProblem] = []
    for path in dict.fromkeys(job.config for job in jobs):
        try:
            config = load_config(path)
            profile = load_replay_profile(config)
            estimates_db = load_estimates_db(config)
            check_frame_ids(config, profile, estimates_db)
            hashes[path] = config_hash(config, profile)
            files[path] = config_files(config, profile)
        except ConfigError as exc:
            problems.extend(exc.problems)
        except OSError as exc:
            problems.append(ConfigProblem(str(path), "(file)", "unreadable", str(exc)))
    if problems:
        raise ConfigError(problems)
    previous = read_summary(out_dir) if out_dir.is_dir() else {}
    items = [PlannedJob(job, hashes[job.config],
                        decide(job, previous.get(job.key), hashes[job.config], __version__,
                               code_hash(), out_dir, force)) for job in jobs]
    return Plan(items, previous, files)


def input_files(the_plan: Plan) -> dict[str, Path]:
    """Every file a batch reads, by what names it: the logs and each configuration's
    files (an output may be none of them)."""
    inputs: dict[str, Path] = {}
    for path, files in the_plan.config_files.items():
        for role, file in files:
            inputs[f"{role} of {path}" if role != "config" else f"config {path}"] = file
    for p in the_plan.items:
        inputs[f"log {p.job.log}"] = p.job.log
    return inputs


def output_files(the_plan: Plan, out_dir: Path) -> dict[str, Path]:
    """Every file a batch writes into ``out_dir`` (each log's steps file, the summary, the
    marker, the lock, the common metadata), by what it is."""
    outputs = {"summary": out_dir / SUMMARY_FILE, "marker": out_dir / MARKER,
               "lock": out_dir / LOCK,
               "common metadata": out_dir / ESTIMATES_DIR / "_common_metadata"}
    for p in the_plan.items:
        outputs[f"steps of {p.job.vehicle}/{p.job.drive}"] = out_dir / data_file(p.job)
    return outputs


@contextlib.contextmanager
def open_output(out_dir: Path) -> Iterator[None]:
    """The output directory made (or checked to be a dataset or empty), marked, and locked
    for this batch: a second batch on it is refused while this one runs.

    :raises ConfigError: a non-empty directory that is no tireforce dataset, or a file.
    :raises OSError: the lock is held by another batch, or the directory cannot be made."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError([ConfigProblem("tireforce batch", "--out", str(out_dir),
                                         "exists and is not a directory")])
    if out_dir.is_dir() and any(out_dir.iterdir()) and not (out_dir / MARKER).is_file():
        raise ConfigError([ConfigProblem("tireforce batch", "--out", str(out_dir),
                                         f"not empty and not a tireforce dataset (no {MARKER})"
                                         ": give a new or an empty directory")])
    out_dir.mkdir(parents=True, exist_ok=True)
    lock = os.open(out_dir / LOCK, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(lock, 64, 0).decode(errors="replace").strip()
            raise OSError(f"{out_dir}: another tireforce batch is writing it "
                          f"(pid {holder or 'unknown'})") from None
        os.ftruncate(lock, 0)
        os.pwrite(lock, f"{os.getpid()}\n".encode(), 0)
        marker = {"schema_version": SCHEMA_VERSION, "written_by": f"tireforce {__version__}",
                  "layout": f"{ESTIMATES_DIR}/vehicle=V/drive=D/part-0.parquet, "
                            "summary.parquet"}
        (out_dir / MARKER).write_text(json.dumps(marker, indent=1) + "\n")
        _write_common_metadata(out_dir)
        yield
    finally:
        os.close(lock)


def _write_common_metadata(out_dir: Path) -> None:
    """``estimates/_common_metadata``: the steps' schema with the dataset's versions (the
    Parquet convention; readers skip files starting with ``_``)."""
    import pyarrow.parquet as pq  # noqa: PLC0415 - with the dataset only

    root = out_dir / ESTIMATES_DIR
    root.mkdir(exist_ok=True)
    schema = STEP_SCHEMA.with_metadata({b"tireforce.schema_version": str(SCHEMA_VERSION).encode(),
                                        b"tireforce.version": __version__.encode(),
                                        b"tireforce.code_hash": code_hash().encode()})
    tmp = root / f"._common_metadata.{os.getpid()}.tmp"
    pq.write_metadata(schema, tmp)
    os.replace(tmp, root / "_common_metadata")


@contextlib.contextmanager
def open_client(scheduler: str | None, workers: int | None,
                memory_limit: str | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: of ``scheduler`` (an address, ``tcp://host:port``), else of
    a new ``LocalCluster`` on 127.0.0.1 with ``workers`` processes (default: the cores) of
    one thread each (a replay is pure Python: threads would share one interpreter lock);
    everything it opens (scheduler, nannies, workers, their HTTP endpoints) listens on
    127.0.0.1 only, on free ports. Closed (and the cluster shut down) at the end."""
    from distributed import Client, LocalCluster  # noqa: PLC0415 - the fleet extra

    # distributed sets its loggers to INFO when imported: ours (--log-level) decides.
    logging.getLogger("distributed").setLevel(max(logging.getLogger().getEffectiveLevel(),
                                                  logging.WARNING))
    if scheduler is not None:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    kwargs: dict[str, Any] = {} if memory_limit is None else {"memory_limit": memory_limit}
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", silence_logs=logging.WARNING,
                      **kwargs) as cluster, Client(cluster) as client:
        yield client


def run_plan(the_plan: Plan, client: Any, out_dir: Path,
             on_result: Callable[[dict[str, Any], BatchResult], None] | None = None,
             ) -> BatchResult:
    """Run every log of the plan that is to run as one task each; the summary is written
    as results come in and at the end (also when a ``KeyboardInterrupt`` or another
    exception stops the batch: then the tasks not finished are cancelled and the
    exception raised again). ``on_result`` is called after each log (the progress bar)."""
    from distributed import as_completed  # noqa: PLC0415 - the fleet extra

    result = BatchResult(planned=len(the_plan.items))
    rows = dict(the_plan.previous)
    result.up_to_date = sum(1 for p in the_plan.items if not p.decision.run)
    todo = the_plan.to_run
    token = uuid.uuid4().hex[:8]
    futures: dict[Any, PlannedJob] = {}
    started = time.perf_counter()
    for p in todo:
        spec = TaskSpec(job=p.job, out_dir=str(out_dir), config_hash=p.config_hash,
                        version=__version__, code_hash=code_hash(),
                        previous=p.decision.previous)
        future = client.submit(run_job, spec, pure=False,
                               key=f"tireforce-{p.job.vehicle}-{p.job.drive}-{token}")
        futures[future] = p
    done = 0
    last_write = time.monotonic()
    try:
        for future in as_completed(list(futures)):
            p = futures.pop(future)
            row = _row_of(future, p)
            if row.pop("_unchanged", False):
                result.unchanged += 1
            else:
                status = row.get("status", "failed")
                result.by_status[status] = result.by_status.get(status, 0) + 1
                result.frames += int(row.get("frames") or 0)
                result.steps += int(row.get("steps") or 0)
                if status != "ok":
                    result.failed.append(row)
            rows[p.job.key] = row
            done += 1
            result.seconds = time.perf_counter() - started
            if on_result is not None:
                on_result(row, result)
            if done % SUMMARY_EVERY == 0 or time.monotonic() - last_write > SUMMARY_EVERY_S:
                write_summary(out_dir, rows, __version__)
                last_write = time.monotonic()
    except BaseException as exc:
        result.not_run = len(futures)
        result.stopped_by = type(exc).__name__
        client.cancel(list(futures))
        raise
    finally:
        result.seconds = time.perf_counter() - started
        result.summary_path = write_summary(out_dir, rows, __version__)
    return result


def _row_of(future: Any, p: PlannedJob) -> dict[str, Any]:
    """The task's row, or a failed row when the task itself failed (its worker died
    running it: ``KilledWorker``; cancelled; lost)."""
    try:
        row: dict[str, Any] = future.result()
        return row
    except Exception as exc:
        job = p.job
        error = f"{type(exc).__name__}: {exc}"
        if type(exc).__name__ == "KilledWorker":
            error += " (the worker died running this log: memory, or a crash)"
        return {"vehicle": job.vehicle, "drive": job.drive, "log": str(job.log),
                "config": str(job.config), "config_hash": p.config_hash,
                "version": __version__, "code_hash": code_hash(),
                "schema_version": SCHEMA_VERSION, "status": "failed", "error": error,
                **{f"meta_{k}": v for k, v in job.metadata}}


def progress_bar(total: int, mininterval_s: float = 0.5
                 ) -> Callable[[dict[str, Any], BatchResult], None] | None:
    """A tqdm bar of logs done, with failed logs and frames per second, on a terminal only
    (stderr), redrawn at most every ``mininterval_s``."""
    if not sys.stderr.isatty() or total == 0:
        return None
    from tqdm import tqdm  # noqa: PLC0415

    bar = tqdm(total=total, unit=" logs", file=sys.stderr, leave=False,
               mininterval=mininterval_s)

    def update(row: dict[str, Any], r: BatchResult) -> None:
        failed = sum(n for s, n in r.by_status.items() if s != "ok")
        bar.set_postfix_str(f"failed {failed}, {r.frames_per_s:,.0f} frames/s", refresh=False)
        bar.update(1)
        if bar.n >= total:
            bar.close()

    return update


def plan_lines(the_plan: Plan) -> list[str]:
    """The work, one line a log (``run`` or ``skip``, vehicle/drive, log, why), then the
    totals: ``--dry-run``'s listing."""
    lines = [f"{'run' if p.decision.run else 'skip':<5}{p.job.vehicle}/{p.job.drive}  "
             f"{p.job.log}  ({p.decision.reason})" for p in the_plan.items]
    configs = len({p.job.config for p in the_plan.items})
    vehicles = len({p.job.vehicle for p in the_plan.items})
    lines.append(f"{len(the_plan.items)} logs of {vehicles} vehicles, {configs} configurations "
                 f"(all valid): {len(the_plan.to_run)} to run, "
                 f"{len(the_plan.items) - len(the_plan.to_run)} up to date")
    return lines


FAILED_SHOWN = 20


def result_lines(r: BatchResult, out_dir: Path) -> list[str]:
    """The end of a batch: counts, throughput, where things are, the failed logs."""
    ran = sum(r.by_status.values())
    statuses = ", ".join(f"{s} {n}" for s, n in sorted(r.by_status.items())) or "none"
    lines = [f"{r.planned} logs: {ran} replayed ({statuses}), {r.up_to_date} up to date, "
             f"{r.unchanged} unchanged (content checked)"
             + (f", {r.not_run} not run (stopped: {r.stopped_by})" if r.not_run else ""),
             f"  {r.frames:,} frames, {r.steps:,} steps in {r.seconds:.1f} s "
             f"({r.frames_per_s:,.0f} frames/s)",
             f"  dataset: {out_dir / ESTIMATES_DIR} (partitions vehicle=, drive=); summary: "
             f"{r.summary_path}"]
    for row in r.failed[:FAILED_SHOWN]:
        lines.append(f"  {row.get('status')}: {row.get('vehicle')}/{row.get('drive')} "
                     f"{row.get('log')}: {row.get('error')}")
    if len(r.failed) > FAILED_SHOWN:
        lines.append(f"  ... and {len(r.failed) - FAILED_SHOWN} more (the summary has each)")
    return lines
