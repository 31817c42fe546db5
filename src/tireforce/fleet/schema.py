"""The fleet dataset's Arrow schemas: the steps (one row per step, every column of the replay
CSV) and the summary (one row per log); :class:`StepBuffer` turns steps into record batches.

Types, by the resolution each value has (the CSV's, and the estimate frames' on CAN):

* ``t``: float64 [s]. Log clocks are often Unix time (1.7e9 s), where float32 resolves
  only 128 s; float64 keeps the microsecond the CSV writes.
* forces and their standard deviations: float32 [N]. The estimate frames carry 1 N and
  0.5 N; float32's spacing is below 4 mN up to 32 kN (the frames' range) and 8 mN to 65 kN,
  the CSV's 1 mN rounding is finer than any estimate's accuracy (tens of N).
* ``mass``, ``std_mass``: float32 [kg], spacing 0.24 g at 2,000 kg (the CSV: 10 g, the frame
  0.1 kg); ``lf``, ``std_lf`` and the rolling radii and their stds: float32 [m], spacing
  0.12 um at 1.2 m and 30 nm at 0.33 m (the CSV: 10 um and 1 um).
* ``mode``: a dictionary column (int8 indices = the CSV's code 0-3, the names of
  :data:`~tireforce.estimator.outputs.MODE_NAMES`); ``valid`` uint8, ``input_health``
  uint16, ``adapt`` uint8: the bit fields as integers (bits 0-7, 0-12 and 0-4 are used).

The schema's metadata holds :data:`SCHEMA_VERSION`, the project version and code hash, and
per file the configuration and input hashes (:func:`step_metadata`).
"""

from __future__ import annotations

import array
import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import pyarrow as pa

from tireforce.can.input_frames import (
    CHECKSUM,
    COUNTER,
    ERROR_FRAME,
    FLAGGED,
    LENGTH,
    OTHER_CHANNEL,
    RANGE,
    REMOTE,
    SATURATED,
    UNKNOWN_ID,
    USED,
    WRONG_TYPE,
)
from tireforce.estimator.outputs import MODE_NAMES, EstimatorOutputs
from tireforce.replay import CSV_COLUMNS, row_values

__all__ = ["CAUSES", "GROUP_COLUMNS", "ROW_GROUP_STEPS", "SCHEMA_VERSION", "STEP_SCHEMA",
           "StepBuffer", "step_metadata", "summary_schema"]

SCHEMA_VERSION = 1
"""Of both tables; a change of a column's name, type or meaning increments it (and re-runs
every log: it is part of the resume key)."""

ROW_GROUP_STEPS = 32_768
"""Steps held in memory before they are written as a Parquet row group: 5.5 min of a
100 Hz drive, 7.6 MB of float64 (the buffer), whatever the log's length."""

_UNITS = {"t": "s", "mass": "kg", "std_mass": "kg", "lf": "m", "std_lf": "m",
          "re_front": "m", "re_rear": "m", "std_re_front": "m", "std_re_rear": "m"}
_INTEGERS = {"valid": pa.uint8(), "input_health": pa.uint16(), "adapt": pa.uint8()}
MODE_TYPE = pa.dictionary(pa.int8(), pa.string())


def _step_field(name: str) -> pa.Field:
    if name == "t":
        kind: pa.DataType = pa.float64()
    elif name == "mode":
        kind = MODE_TYPE
    elif name in _INTEGERS:
        kind = _INTEGERS[name]
    else:
        kind = pa.float32()
    unit = _UNITS.get(name, "N" if name.startswith(("f", "std_f")) else "bits")
    if name == "mode":
        unit = "0 straight, 1 combined, 2 to combined, 3 to straight"
    return pa.field(name, kind, nullable=False, metadata={"unit": unit})


STEP_SCHEMA = pa.schema([_step_field(name) for name in CSV_COLUMNS])
"""One row per step, the replay CSV's columns in its order (vehicle and drive are the
dataset's partition columns, not in the files)."""

_MODE_DICTIONARY = pa.array(MODE_NAMES, pa.string())
_WIDTH = len(CSV_COLUMNS)
_NUMPY = {pa.float64(): np.float64, pa.float32(): np.float32, pa.uint8(): np.uint8,
          pa.uint16(): np.uint16}


class StepBuffer:
    """Steps collected as float64 (in place, no object per value) and handed out as record
    batches of at most :data:`ROW_GROUP_STEPS` rows: ``add`` is the replay's ``on_step``."""

    def __init__(self) -> None:
        self._values: array.array[float] = array.array("d")
        self.rows = 0

    def add(self, out: EstimatorOutputs) -> None:
        self._values.extend(row_values(out))
        self.rows += 1

    @property
    def full(self) -> bool:
        return self.rows >= ROW_GROUP_STEPS

    def take(self) -> pa.RecordBatch:
        """The buffered steps as a batch of :data:`STEP_SCHEMA`; the buffer is emptied."""
        table = np.frombuffer(self._values, dtype=np.float64).reshape(-1, _WIDTH)
        columns: list[pa.Array] = []
        for i, f in enumerate(STEP_SCHEMA):
            values = table[:, i]
            if f.name == "mode":
                columns.append(pa.DictionaryArray.from_arrays(
                    pa.array(values.astype(np.int8)), _MODE_DICTIONARY))
            else:
                columns.append(pa.array(values.astype(_NUMPY[f.type]), f.type))
        batch = pa.RecordBatch.from_arrays(columns, schema=STEP_SCHEMA)
        self._values = array.array("d")
        self.rows = 0
        return batch


def step_metadata(values: Mapping[str, str]) -> dict[bytes, bytes]:
    """The schema metadata of a steps file: ``tireforce.<key>`` for each value."""
    return {f"tireforce.{k}".encode(): v.encode() for k, v in values.items()}


GROUP_COLUMNS = {"Fx1 Fx2": "fx_front", "FyF FyR": "fy_axle", "FxR": "fx_rear",
                 "Fz1-4": "fz", "Fy1 Fy2": "fy_wheel", "degraded": "degraded"}
"""The summary's ``valid_share_<column>`` per output group of the pipeline."""
CAUSES = (USED, WRONG_TYPE, LENGTH, CHECKSUM, COUNTER, RANGE, FLAGGED, SATURATED,
          "counter_jumps", OTHER_CHANNEL, ERROR_FRAME, REMOTE, UNKNOWN_ID)
"""The summary's ``frames_<cause>``: frames of the profile's messages used, rejected by
cause (wrong type, length, checksum, repeated counter, out of range), used but flagged
invalid or saturated, counter jumps (lost frames, the frame used), frames of another
channel, error and remote frames, frames of IDs the profile does not use."""

_SUMMARY_FIELDS: list[tuple[str, pa.DataType]] = [
    ("vehicle", pa.string()), ("drive", pa.string()), ("log", pa.string()),
    ("config", pa.string()), ("status", pa.string()), ("error", pa.string()),
    ("frames", pa.int64()), ("steps", pa.int64()), ("bad_lines", pa.int64()),
    ("valid_share_all", pa.float64()),
    *((f"valid_share_{c}", pa.float64()) for c in GROUP_COLUMNS.values()),
    *((f"frames_{c}", pa.int64()) for c in CAUSES),
    ("frames_by_message", pa.string()),
    ("out_of_order", pa.int64()), ("time_jumps", pa.int64()), ("skipped_steps", pa.int64()),
    ("bad_time_frames", pa.int64()),
    ("t_first", pa.float64()), ("t_last", pa.float64()), ("log_span_s", pa.float64()),
    ("wall_s", pa.float64()), ("replay_s", pa.float64()), ("frames_per_s", pa.float64()),
    ("input_bytes", pa.int64()), ("input_mtime_ns", pa.int64()), ("input_hash", pa.string()),
    ("config_hash", pa.string()), ("version", pa.string()), ("code_hash", pa.string()),
    ("schema_version", pa.int32()), ("worker", pa.string()),
    ("finished_at", pa.timestamp("us", tz="UTC")), ("data_file", pa.string()),
]
SUMMARY_COLUMNS = tuple(name for name, _ in _SUMMARY_FIELDS)


def summary_schema(meta_keys: list[str]) -> pa.Schema:
    """The summary's schema: the fixed columns, then ``meta_<key>`` per metadata name."""
    return pa.schema([*(pa.field(n, t) for n, t in _SUMMARY_FIELDS),
                      *(pa.field(f"meta_{k}", pa.string()) for k in meta_keys)],
                     metadata={b"tireforce.schema_version": str(SCHEMA_VERSION).encode()})


def summary_table(rows: list[dict[str, Any]], meta_keys: list[str],
                  version: str) -> pa.Table:
    schema = summary_schema(meta_keys).with_metadata(
        {b"tireforce.schema_version": str(SCHEMA_VERSION).encode(),
         b"tireforce.version": version.encode()})
    return pa.Table.from_pylist([{n: r.get(n) for n in schema.names} for r in rows],
                                schema=schema)


def by_message_json(by_message: Mapping[str, Mapping[str, int]]) -> str:
    """The replay's per-message counts as JSON; the unused IDs as their total and count."""
    out: dict[str, Any] = {}
    for name, counts in by_message.items():
        if name == "(not in the profile)":
            out[name] = {"frames": sum(counts.values()), "ids": len(counts)}
        else:
            out[name] = dict(counts)
    return json.dumps(out, sort_keys=True)


def cause_totals(by_message: Mapping[str, Mapping[str, int]]) -> dict[str, int]:
    """Frames per cause over every message (:data:`CAUSES`)."""
    totals = dict.fromkeys(CAUSES, 0)
    for name, counts in by_message.items():
        if name == "(not in the profile)":
            totals[UNKNOWN_ID] += sum(counts.values())
            continue
        for cause, n in counts.items():
            if cause in totals:
                totals[cause] += n
    return totals
