"""``tireforce batch`` (issue 15): the manifest, the Parquet dataset against a single replay's
CSV, the summary, resuming, broken logs, the dry run, the example queries. The tasks run on
an in-process Dask cluster (threads); ``tests/test_fleet_cluster.py`` runs them on worker
processes."""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("distributed", reason="the fleet extra (make installs it)")
import duckdb
import pyarrow as pa
import pyarrow.parquet as pq
from distributed import Client, LocalCluster

from conftest import CONFIG, REPO
from tireforce import __version__
from tireforce.cli import main
from tireforce.config import ConfigError, load_config
from tireforce.estimator.outputs import MODE_NAMES
from tireforce.fleet import batch
from tireforce.fleet.fingerprint import code_hash, config_hash
from tireforce.fleet.manifest import Job, directory_jobs, load_manifest
from tireforce.fleet.schema import SCHEMA_VERSION, STEP_SCHEMA
from tireforce.fleet.summary import SUMMARY_FILE, decide, read_summary
from tireforce.replay import CSV_COLUMNS, load_replay_profile
from tireforce.sim import simulate, write_log

RAV4_LOG = REPO / "tests" / "data" / "toyota_rav4" / "toyota_rav4_2017_comma2k19_seg40.log"
RAV4_CONFIG = REPO / "config" / "toyota_rav4.yaml"
DECIMALS = {"t": 6, "mass": 2, "std_mass": 2, "lf": 5, "std_lf": 5, "re_front": 6,
            "re_rear": 6, "std_re_front": 6, "std_re_rear": 6}
"""Decimals of the CSV's columns that are not forces (forces: 3; the bit fields: 0)."""

FLEET_DOC = REPO / "docs" / "how-to" / "fleet.md"


def doc_blocks(language: str) -> list[str]:
    """The ``language`` code blocks of docs/how-to/fleet.md, in order (the tests run the docs'
    queries as they are written there)."""
    text = FLEET_DOC.read_text()
    return [block.split("\n```", 1)[0] for block in text.split(f"```{language}\n")[1:]]


FRICTION_SQL, PROBLEMS_SQL = doc_blocks("sql")
(PYARROW_EXAMPLE,) = doc_blocks("python")


@pytest.fixture(scope="module")
def client() -> Iterator[Client]:
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small fleet: two cars (the RAV4's real log cut to 20 s, the reference car's
    simulated lane change), a damaged log, a file that is no log."""
    root = tmp_path_factory.mktemp("fleet")
    (root / "rav4").mkdir()
    (root / "ref").mkdir()
    lines = RAV4_LOG.read_text().splitlines(keepends=True)
    (root / "rav4" / "seg40_a.log").write_text("".join(lines[:30_000]))
    write_log(simulate("lane_change", load_config(CONFIG)), root / "ref" / "lane.log")
    sim = (root / "ref" / "lane.log").read_text().splitlines(keepends=True)
    (root / "ref" / "damaged.log").write_text("".join([*sim[:3000], "(1.0) can0 XYZ\n",
                                                       *sim[3000:]]))
    (root / "ref" / "notalog.log").write_text("not a log at all\n")
    return root


def manifest(root: Path, rows: list[str]) -> Path:
    path = root / "manifest.csv"
    path.write_text("log,config,vehicle,drive,driver\n" + "".join(r + "\n" for r in rows))
    return path


def fleet_manifest(fleet: Path) -> Path:
    return manifest(fleet, [f"rav4/*.log,{RAV4_CONFIG},rav4,,alice",
                            f"ref/*.log,{CONFIG},,,bob"])


def run(jobs: list[Job], out: Path, client: Client, force: bool = False
        ) -> batch.BatchResult:
    the_plan = batch.plan(jobs, out, force=force)
    with batch.open_output(out):
        return batch.run_plan(the_plan, client, out)


@pytest.fixture(scope="module")
def dataset(fleet: Path, client: Client, tmp_path_factory: pytest.TempPathFactory
            ) -> tuple[Path, batch.BatchResult]:
    out = tmp_path_factory.mktemp("out") / "fleet"
    return out, run(load_manifest(fleet_manifest(fleet)), out, client)


def replay_csv(log: Path, config: Path, tmp: Path, status: int = 0) -> list[dict[str, str]]:
    out = tmp / f"{log.stem}.csv"
    assert main(["replay", str(log), "--config", str(config), "--csv", str(out)]) == status
    with out.open(newline="") as f:
        return list(csv.DictReader(f))


def steps_of(out: Path, vehicle: str, drive: str) -> pa.Table:
    return pq.read_table(out / "estimates" / f"vehicle={vehicle}" / f"drive={drive}"
                         / "part-0.parquet")


@pytest.mark.parametrize(("vehicle", "drive", "log", "config"), [
    ("rav4", "seg40_a", "rav4/seg40_a.log", RAV4_CONFIG),
    ("tireforce", "lane", "ref/lane.log", CONFIG)])
def test_every_step_equals_the_single_replays_csv(
        dataset: tuple[Path, batch.BatchResult], fleet: Path, tmp_path: Path, vehicle: str,
        drive: str, log: str, config: Path) -> None:
    out, _ = dataset
    table = steps_of(out, vehicle, drive)
    rows = replay_csv(fleet / log, config, tmp_path)
    assert table.num_rows == len(rows) >= 1000
    assert table.schema.names == list(CSV_COLUMNS)
    for name in CSV_COLUMNS:
        column = table.column(name)
        if name == "mode":
            got = np.asarray(column.combine_chunks().indices)
            names = [MODE_NAMES[i] for i in got]
            assert names == column.to_pylist()
        else:
            got = column.to_numpy()
        want = np.array([float(r[name]) for r in rows])
        if name == "t":  # float64: the same times, written as the CSV writes them
            assert [f"{t:.6f}" for t in got] == [r["t"] for r in rows]
        elif name in ("mode", "valid", "input_health", "adapt"):
            assert np.array_equal(got.astype(np.int64), want.astype(np.int64)), name
        else:  # float32: within the CSV's rounding and float32's spacing
            half = 0.5 * 10.0 ** -DECIMALS.get(name, 3)
            spacing = np.spacing(np.abs(want).astype(np.float32)).astype(np.float64)
            assert np.all(np.abs(got.astype(np.float64) - want) <= half + spacing), name


def test_the_steps_are_typed_and_carry_their_versions(
        dataset: tuple[Path, batch.BatchResult]) -> None:
    out, _ = dataset
    table = steps_of(out, "rav4", "seg40_a")
    types = {f.name: f.type for f in table.schema}
    assert types["t"] == pa.float64()
    assert types["fy_front"] == types["std_fy_front"] == types["mass"] == pa.float32()
    assert types["mode"] == pa.dictionary(pa.int8(), pa.string())
    assert (types["valid"], types["input_health"], types["adapt"]) == (
        pa.uint8(), pa.uint16(), pa.uint8())
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    config = load_config(RAV4_CONFIG)
    assert meta["tireforce.schema_version"] == str(SCHEMA_VERSION)
    assert meta["tireforce.version"] == __version__
    assert meta["tireforce.code_hash"] == code_hash()
    assert meta["tireforce.config_hash"] == config_hash(config, load_replay_profile(config))
    assert meta["tireforce.meta.driver"] == "alice"
    common = pq.read_schema(out / "estimates" / "_common_metadata")
    assert common.remove_metadata().equals(STEP_SCHEMA.remove_metadata())


def test_the_summary_has_a_row_per_log_and_broken_logs_do_not_stop_the_batch(
        dataset: tuple[Path, batch.BatchResult]) -> None:
    out, result = dataset
    rows = {(r["vehicle"], r["drive"]): r for r in pq.read_table(out / SUMMARY_FILE).to_pylist()}
    assert set(rows) == {("rav4", "seg40_a"), ("tireforce", "lane"), ("tireforce", "damaged"),
                         ("tireforce", "notalog")}
    assert result.by_status == {"ok": 2, "damaged": 1, "failed": 1}
    assert {(r["vehicle"], r["drive"]) for r in result.failed} == {
        ("tireforce", "damaged"), ("tireforce", "notalog")}
    rav4 = rows[("rav4", "seg40_a")]
    assert rav4["status"] == "ok" and rav4["error"] is None
    assert rav4["frames"] == 30_000
    assert rav4["frames_used"] + rav4["frames_unknown_id"] + rav4["frames_other_channel"] \
        == 30_000
    assert rav4["steps"] == steps_of(out, "rav4", "seg40_a").num_rows
    assert 0.95 < rav4["valid_share_fy_axle"] == rav4["valid_share_degraded"] <= 1.0
    assert rav4["valid_share_fx_front"] == 0.0  # no torque on the RAV4's bus
    assert rav4["t_last"] - rav4["t_first"] == pytest.approx((rav4["steps"] - 1) * 0.01)
    assert rav4["meta_driver"] == "alice" and rav4["wall_s"] > 0
    damaged = rows[("tireforce", "damaged")]
    assert damaged["status"] == "damaged" and damaged["bad_lines"] == 1
    assert damaged["data_file"] is not None  # the rest of the log was replayed
    bad = rows[("tireforce", "notalog")]
    assert bad["status"] == "failed" and "not a candump log" in bad["error"]
    assert bad["data_file"] is None
    assert not (out / "estimates" / "vehicle=tireforce" / "drive=notalog").exists()


def test_the_example_query_runs_and_agrees_with_the_csv(
        dataset: tuple[Path, batch.BatchResult], fleet: Path, tmp_path: Path) -> None:
    out, _ = dataset
    got = duckdb.sql(FRICTION_SQL.replace("OUT", str(out))).fetchall()
    assert [r[0] for r in got] == ["rav4", "tireforce"]
    # the same from the single replay's CSV of the reference car
    rows = replay_csv(fleet / "ref" / "lane.log", CONFIG, tmp_path)
    rows += replay_csv(fleet / "ref" / "damaged.log", CONFIG, tmp_path, status=2)
    mu = [abs(float(r["fy_front"])) / (float(r["fz_fl"]) + float(r["fz_fr"])) for r in rows
          if int(r["valid"]) & 10 == 10]
    assert got[1][1] == len(mu) > 1000
    assert got[1][2] == pytest.approx(float(np.quantile(mu, 0.5)), rel=1e-4)
    assert got[1][4] == pytest.approx(max(mu), rel=1e-4)
    assert 0.0 < got[0][3] < got[0][4] < 1.0  # the RAV4 on the highway: little friction used
    # pyarrow: the docs' example, run as it is written there
    assert 'OUT = "fleet"' in PYARROW_EXAMPLE
    scope: dict[str, Any] = {}
    exec(PYARROW_EXAMPLE.replace('OUT = "fleet"', f"OUT = {str(out)!r}"), scope)  # noqa: S102
    friction = scope["friction"].to_pylist()
    assert [r["vehicle"] for r in friction] == ["rav4", "tireforce"]
    assert [r["mu_front_count"] for r in friction] == [r[1] for r in got]
    assert friction[1]["mu_front_max"] == pytest.approx(max(mu), rel=1e-4)
    # the summary query: the logs that need a look
    problems = duckdb.sql(PROBLEMS_SQL.replace("OUT", str(out))).fetchall()
    assert sorted((r[0], r[1], r[2]) for r in problems) == [
        ("tireforce", "damaged", "damaged"), ("tireforce", "notalog", "failed")]


def test_a_second_batch_runs_only_what_changed(fleet: Path, client: Client,
                                               tmp_path: Path) -> None:
    out = tmp_path / "out"
    jobs = load_manifest(fleet_manifest(fleet))
    first = run(jobs, out, client)
    assert sum(first.by_status.values()) == 4
    data = out / "estimates" / "vehicle=rav4" / "drive=seg40_a" / "part-0.parquet"
    written = data.stat().st_mtime_ns
    again = batch.plan(jobs, out)
    reasons = {p.job.drive: p.decision.reason for p in again.items}
    assert reasons == {"seg40_a": "up to date", "lane": "up to date", "damaged": "up to date",
                       "notalog": "failed before"}
    second = run(jobs, out, client)
    assert second.up_to_date == 3 and second.by_status == {"failed": 1}
    assert data.stat().st_mtime_ns == written
    # touched: the content decides on the worker (same: the row kept, nothing replayed)
    os.utime(fleet / "rav4" / "seg40_a.log")
    third = run(jobs, out, client)
    assert third.unchanged == 1 and data.stat().st_mtime_ns == written
    assert read_summary(out)[("rav4", "seg40_a")]["input_mtime_ns"] == (
        fleet / "rav4" / "seg40_a.log").stat().st_mtime_ns
    # another configuration (the same files named by another top-level file) re-runs that car
    conf = tmp_path / "toyota_rav4.yaml"
    conf.write_text("".join(f"{k}: {REPO / 'config' / v}\n" for k, v in (
        ("vehicle", "vehicles/toyota_rav4_2017.yaml"), ("tuning", "tuning/default.yaml"),
        ("profile", "profiles/toyota_rav4.yaml"), ("estimates_dbc",
                                                    "../dbc/tireforce_estimates.dbc"))))
    changed = load_manifest(manifest(tmp_path, [
        f"{fleet}/rav4/*.log,{conf},rav4,,alice",
        f"{fleet}/ref/*.log,{CONFIG},,,bob"]))
    reasons = {p.job.drive: p.decision.reason for p in batch.plan(changed, out).items}
    assert reasons["seg40_a"] == "configuration changed" and reasons["lane"] == "up to date"
    # another tireforce (version or code) re-runs everything; --force too
    job = jobs[0]
    previous = read_summary(out)[job.key]
    h = previous["config_hash"]
    assert decide(job, previous, h, __version__, code_hash(), out).reason == "up to date"
    assert decide(job, previous, h, "9.9", code_hash(), out).reason == "tireforce changed"
    assert decide(job, previous, h, __version__, "0" * 16, out).reason == "tireforce changed"
    assert decide(job, previous, h, __version__, code_hash(), out, force=True).run


def test_row_groups_bound_the_memory_of_a_task(fleet: Path, client: Client, tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("tireforce.fleet.task.ROW_GROUP_STEPS", 500)
    out = tmp_path / "out"
    jobs = [j for j in load_manifest(fleet_manifest(fleet)) if j.drive == "seg40_a"]
    run(jobs, out, client)
    file = pq.ParquetFile(out / "estimates" / "vehicle=rav4" / "drive=seg40_a"
                          / "part-0.parquet")
    steps = file.metadata.num_rows
    assert file.metadata.num_row_groups == math.ceil(steps / 500) > 1


def test_manifest_forms_give_the_same_jobs(fleet: Path, tmp_path: Path) -> None:
    from_csv = load_manifest(fleet_manifest(fleet))
    yaml_path = tmp_path / "fleet.yaml"
    yaml_path.write_text(f"logs:\n  - log: {fleet}/rav4/*.log\n    config: {RAV4_CONFIG}\n"
                         "    vehicle: rav4\n    metadata: {driver: alice}\n"
                         f"  - {{log: '{fleet}/ref/*.log', config: '{CONFIG}', "
                         "metadata: {driver: bob}}\n")
    assert load_manifest(yaml_path) == from_csv
    mapped = [(j.log, j.config, j.vehicle, j.drive) for j in directory_jobs(
        fleet, [("rav*", RAV4_CONFIG), ("ref", CONFIG)], "test")]
    assert mapped == [(j.log, j.config, "rav4" if j.vehicle == "rav4" else "ref", j.drive)
                      for j in from_csv]
    dir_yaml = fleet / "dir.yaml"
    dir_yaml.write_text(f"directory: .\nvehicles:\n  'rav*': {RAV4_CONFIG}\n  ref: {CONFIG}\n")
    assert [(j.log, j.vehicle) for j in load_manifest(dir_yaml)] == [
        (log, v) for log, _, v, _ in mapped]
    dir_yaml.unlink()


def test_manifest_problems_are_one_line_each_and_all_at_once(tmp_path: Path) -> None:
    (tmp_path / "a.log").write_text("")
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "a.log").write_text("")
    path = manifest(tmp_path, ["nothing*.log,c.yaml,,,x", "a.log,c.yaml,bad name,,x",
                               "*.log,c.yaml,v,fixed,x", "a.log,,,,", "a.log,c.yaml,v,d,x",
                               "b/a.log,c.yaml,v,d,x"])
    with pytest.raises(ConfigError) as exc:
        load_manifest(path)
    text = "\n".join(map(str, exc.value.problems))
    assert "the glob matches no file" in text
    assert "config: missing" in text
    assert len(exc.value.problems) == 2  # those first: the rows' names come next
    path = manifest(tmp_path, ["a.log,c.yaml,bad name,,x", "a.log,c.yaml,v,d,x",
                               "b/a.log,c.yaml,v,d,x"])
    with pytest.raises(ConfigError) as exc:
        load_manifest(path)
    text = "\n".join(map(str, exc.value.problems))
    assert "vehicle: bad name: letters, digits" in text
    assert "two logs have this vehicle and drive" in text
    bad_header = tmp_path / "h.csv"
    bad_header.write_text("path,cfg\nx,y\n")
    with pytest.raises(ConfigError, match="needs a column 'log'"):
        load_manifest(bad_header)
    with pytest.raises(ConfigError, match=r"a manifest is \.csv or \.yaml"):
        load_manifest(tmp_path / "a.log")


def test_dry_run_validates_every_configuration_and_lists_the_work(
        fleet: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["batch", str(fleet_manifest(fleet)), "--out", str(out), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("run  rav4/seg40_a ") and lines[0].endswith("(new)")
    assert lines[-1] == ("4 logs of 2 vehicles, 2 configurations (all valid): 4 to run, "
                         "0 up to date")
    assert not out.exists()  # nothing written
    broken = tmp_path / "broken.yaml"
    broken.write_text((REPO / "config" / "tireforce.yaml").read_text().replace(
        "vehicles/midsize_fwd.yaml", str(REPO / "config" / "vehicles" / "nope.yaml")).replace(
        "tuning/", f"{REPO}/config/tuning/").replace("profiles/", f"{REPO}/config/profiles/")
        .replace("../dbc/", f"{REPO}/dbc/"))
    bad = manifest(tmp_path, [f"{fleet}/ref/lane.log,{broken},,,x"])
    assert main(["batch", str(bad), "--out", str(out), "--dry-run"]) == 2
    assert "nope.yaml" in capsys.readouterr().err


def test_the_output_must_be_a_dataset_or_empty_and_one_batch_at_a_time(
        fleet: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "other"
    other.mkdir()
    (other / "precious.txt").write_text("keep me")
    source = str(fleet_manifest(fleet))
    assert main(["batch", source, "--out", str(other)]) == 2
    assert "not a tireforce dataset" in capsys.readouterr().err
    assert (other / "precious.txt").read_text() == "keep me"
    out = tmp_path / "out"
    with batch.open_output(out), pytest.raises(OSError, match="another tireforce batch"), \
            batch.open_output(out):
        pass
    assert main(["batch", str(fleet), "--out", str(out)]) == 2  # a directory needs --map
    assert "--map" in capsys.readouterr().err


def test_a_stopped_batch_keeps_what_finished_and_runs_the_rest_next_time(
        fleet: Path, client: Client, tmp_path: Path) -> None:
    out = tmp_path / "out"
    jobs = load_manifest(fleet_manifest(fleet))

    def stop_after_one(row: dict[str, object], result: batch.BatchResult) -> None:
        raise KeyboardInterrupt("SIGTERM")

    the_plan = batch.plan(jobs, out)
    with batch.open_output(out), pytest.raises(KeyboardInterrupt):
        batch.run_plan(the_plan, client, out, on_result=stop_after_one)
    done = read_summary(out)
    assert len(done) == 1
    again = batch.plan(jobs, out)
    assert sum(1 for p in again.items if p.decision.reason == "new") == 3


def test_an_output_may_not_be_an_input(fleet: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """As `tireforce replay` (issue 13): a log that is a steps file of the batch (here by a
    symbolic link: the dataset's own file named as a log) is refused, nothing written."""
    out = tmp_path / "out"
    with batch.open_output(out):
        pass
    steps = out / "estimates" / "vehicle=rav4" / "drive=x" / "part-0.parquet"
    steps.parent.mkdir(parents=True)
    steps.symlink_to(fleet / "rav4" / "seg40_a.log")
    source = manifest(tmp_path, [f"{fleet}/rav4/seg40_a.log,{RAV4_CONFIG},rav4,x,a"])
    before = (fleet / "rav4" / "seg40_a.log").read_bytes()
    assert main(["batch", str(source), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "steps of rav4/x" in err and "the same file as the input log" in err
    assert (fleet / "rav4" / "seg40_a.log").read_bytes() == before
    assert not (out / SUMMARY_FILE).exists()
    # the manifest as the dataset's marker (a hard link): the batch would write over it
    steps.unlink()
    (out / batch.MARKER).unlink()
    os.link(source, out / batch.MARKER)
    assert main(["batch", str(source), "--out", str(out)]) == 2
    assert "marker" in capsys.readouterr().err
    assert source.read_text().startswith("log,config")


def test_a_broken_summary_is_one_line_and_nothing_runs(
        fleet: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    with batch.open_output(out):
        pass
    (out / SUMMARY_FILE).write_text("not parquet")
    source = manifest(tmp_path, [f"{fleet}/rav4/seg40_a.log,{RAV4_CONFIG},rav4,x,a"])
    assert main(["batch", str(source), "--out", str(out), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "summary.parquet" in err and "unreadable" in err
    assert (out / SUMMARY_FILE).read_text() == "not parquet"


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_progress_bar_shows_logs_done_failed_and_frames_per_second(
        monkeypatch: pytest.MonkeyPatch) -> None:
    assert batch.progress_bar(3) is None  # not a terminal (the tests' stderr): no bar
    terminal = _Terminal()
    monkeypatch.setattr("sys.stderr", terminal)
    update = batch.progress_bar(3, mininterval_s=0.0)
    assert update is not None
    result = batch.BatchResult(planned=3, by_status={"ok": 1}, frames=50_000, seconds=0.5)
    update({"status": "ok"}, result)
    result.by_status["failed"] = 1
    update({"status": "failed"}, result)
    text = terminal.getvalue().replace("\r", "\n")
    assert "2/3" in text and "failed 1" in text and "100,000 frames/s" in text
