"""``tireforce validate``: metrics on hand-worked cases, perturbed vehicles, the run, the
report and the CLI. Accuracy on the real simulator is tested elsewhere (tests/test_sim*)."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import CONFIG, HAND_VEHICLE, REPO, hand_vehicle
from tireforce.cli import main
from tireforce.config import ConfigError, TireforceConfig, load_config, parse_vehicle
from tireforce.estimator.outputs import VALID_FX_FRONT, VALID_FY_AXLE, VALID_FZ
from tireforce.params import METHODS, WheelValues
from tireforce.sim import DEFAULT_TIRE, SCENARIOS
from tireforce.synthetic import LAYOUT_TRUTH_COLUMNS, TRUTH_COLUMNS
from tireforce.validation.metrics import FORCE_BITS, compare, estimate_lag_s
from tireforce.validation.perturb import (
    NOMINAL_CASE,
    PERTURBABLE_KEYS,
    SENSITIVITY_CASES,
    apply_changes,
    case_config,
    changed_fields,
    parse_perturbation,
    perturbation_case,
    sensitivity_cases,
)
from tireforce.validation.plots import PlotsUnavailableError, plot_forces
from tireforce.validation.report import SCHEMA_VERSION
from tireforce.validation.results import Condition, RunKey
from tireforce.validation.run import ValidationError, validate

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
DT_S = 0.01
SCENARIO = "lane_change"  # a short scenario of the simulator (10 s)
METRIC_KEYS = {"rmse_n", "nrmse", "max_error_n", "lag_s", "valid_share"}


def _t(duration_s: float = 10.0) -> np.ndarray:
    return np.arange(round(duration_s / DT_S)) * DT_S


def _one(column: str, est: np.ndarray, truth: np.ndarray, valid: np.ndarray | int,
         t_s: np.ndarray, truth_t_s: np.ndarray | None = None) -> Any:
    bits = np.broadcast_to(np.asarray(valid, dtype=np.int64), t_s.shape)
    tt = t_s if truth_t_s is None else truth_t_s
    return compare(t_s, {column: est}, bits, tt, {column: truth})[column]


# --------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------


def test_a_constant_offset_gives_that_rmse_and_no_lag() -> None:
    t = _t()
    truth = 1000.0 * np.sin(2 * np.pi * 0.5 * t)
    m = _one("fy_front", truth + 25.0, truth, VALID_FY_AXLE, t)
    assert m.rmse_n == pytest.approx(25.0)
    assert m.max_error_n == pytest.approx(25.0)
    assert m.nrmse == pytest.approx(25.0 / np.sqrt(np.mean(truth**2)))
    assert m.lag_s == pytest.approx(0.0, abs=1e-9)  # means are removed: the offset is no lag
    assert m.valid_share == 1.0
    assert m.column == "fy_front"


@pytest.mark.parametrize("delay_s", [0.15, 0.073, -0.04, 0.0])
def test_a_delayed_sine_gives_its_delay_within_one_sample(delay_s: float) -> None:
    t = _t()
    truth = 2000.0 * np.sin(2 * np.pi * 0.7 * t) + 300.0
    est = 2000.0 * np.sin(2 * np.pi * 0.7 * (t - delay_s)) + 300.0
    m = _one("fz_fl", est, truth, VALID_FZ, t)
    assert abs(m.lag_s - delay_s) < DT_S


def test_the_nrmse_is_the_rmse_over_the_rms_of_the_truth_on_the_same_steps() -> None:
    t = _t(2.0)
    truth = np.full(t.size, 2.0)
    err = np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)
    m = _one("fx_fl", truth + err, truth, VALID_FX_FRONT, t)
    assert m.rmse_n == pytest.approx(1.0)
    assert m.nrmse == pytest.approx(0.5)
    assert math.isnan(m.lag_s)  # a constant truth has no variance
    zero = _one("fx_fl", err, np.zeros(t.size), VALID_FX_FRONT, t)
    assert zero.rmse_n == pytest.approx(1.0) and math.isnan(zero.nrmse)


def test_invalid_steps_are_excluded_and_counted_in_the_valid_share() -> None:
    t = _t()
    truth = 500.0 * np.cos(2 * np.pi * 0.3 * t)
    est = truth + 10.0
    valid = np.full(t.size, VALID_FZ | VALID_FX_FRONT, dtype=np.int64)
    valid[:250] = VALID_FX_FRONT  # Fz invalid for 2.5 s, with huge errors there
    est[:250] = 1e6
    m = _one("fz_fl", est, truth, valid, t)
    assert m.rmse_n == pytest.approx(10.0)
    assert m.max_error_n == pytest.approx(10.0)
    assert m.valid_share == pytest.approx(0.75)
    # the other group's bit does not count for Fz, and a force without valid steps is NaN
    none = _one("fz_fl", est, truth, VALID_FX_FRONT | VALID_FY_AXLE, t)
    assert none.valid_share == 0.0
    assert all(math.isnan(v) for v in (none.rmse_n, none.nrmse, none.max_error_n, none.lag_s))


def test_the_lag_needs_a_second_of_valid_data() -> None:
    t = _t()
    truth = np.sin(2 * np.pi * 0.5 * t)
    valid = np.zeros(t.size, dtype=np.int64)
    valid[:90] = VALID_FZ  # 0.9 s
    assert math.isnan(_one("fz_rr", truth, truth, valid, t).lag_s)
    valid[:100] = VALID_FZ  # 1 s
    assert _one("fz_rr", truth, truth, valid, t).lag_s == pytest.approx(0.0, abs=1e-9)


def test_the_lag_is_searched_within_half_a_second() -> None:
    t = _t()
    truth = np.sin(2 * np.pi * 0.2 * t)
    est = np.sin(2 * np.pi * 0.2 * (t - 0.8))
    lag = _one("fz_fl", est, truth, VALID_FZ, t).lag_s
    assert math.isnan(lag)  # the best shift at the window's edge: no lag within it
    assert math.isnan(estimate_lag_s(truth, truth, np.ones(t.size, bool), 0.0))


def test_the_truth_is_interpolated_at_the_estimate_times() -> None:
    t = _t(3.0) + 0.004  # steps between the truth's samples
    truth_t = np.arange(0.0, 3.2, 0.02)  # 50 Hz
    truth = 100.0 * truth_t + 5.0
    m = _one("fx_fr", 100.0 * t + 5.0, truth, VALID_FX_FRONT, t, truth_t)
    assert m.rmse_n == pytest.approx(0.0, abs=1e-9)


def test_compare_covers_every_force_present_with_its_bit() -> None:
    t = _t(2.0)
    truth = {c: np.full(t.size, 100.0 + i) for i, c in enumerate(TRUTH_COLUMNS)}
    est = {c: v + 1.0 for c, v in truth.items()}
    metrics = compare(t, est, np.full(t.size, VALID_FZ), t, truth)
    assert tuple(metrics) == TRUTH_COLUMNS
    for column, m in metrics.items():
        assert (m.valid_share == 1.0) == (FORCE_BITS[column] == VALID_FZ)
    del est["fx_fl"]
    assert "fx_fl" not in compare(t, est, np.full(t.size, VALID_FZ), t, truth)


# --------------------------------------------------------------------------------------
# Perturbations and sensitivity cases
# --------------------------------------------------------------------------------------


def _one_line(exc: ConfigError) -> str:
    assert len(exc.problems) == 1
    text = str(exc)
    assert "\n" not in text
    return text


def test_perturbations_parse_absolute_and_relative() -> None:
    p = parse_perturbation("mass_kg=1400")
    assert (p.key, p.value, p.relative, p.apply(1600.0)) == ("mass_kg", 1400.0, False, 1400.0)
    p = parse_perturbation("mass_kg=x0.85")
    assert (p.value, p.relative) == (0.85, True)
    assert p.apply(1600.0) == pytest.approx(1360.0)


def test_a_perturbation_changes_that_field_only() -> None:
    v = hand_vehicle()
    changed = apply_changes(v, perturbation_case(["yaw_inertia_kgm2=x1.1"]).changes(v), "t")
    assert changed_fields(v, changed) == {"yaw_inertia_kgm2": (1500.0, pytest.approx(1650.0))}
    both = perturbation_case(["mass_kg=900", "steering_ratio=x2"])
    assert both.name == "mass_kg_900,steering_ratio_x2"
    changed = apply_changes(v, both.changes(v), "t")
    assert changed.mass_kg == 900.0 and changed.steering_ratio == 20.0


def test_the_rolling_radius_applies_to_all_four_wheels() -> None:
    v = hand_vehicle(rolling_radius_m={"fl": 0.30, "fr": 0.31, "rl": 0.32, "rr": 0.33})
    rel = apply_changes(v, perturbation_case(["rolling_radius_m=x1.1"]).changes(v), "t")
    assert dataclasses.astuple(rel.rolling_radius_m) == pytest.approx((0.33, 0.341, 0.352, 0.363))
    absolute = apply_changes(v, perturbation_case(["rolling_radius_m=0.35"]).changes(v), "t")
    assert absolute.rolling_radius_m == WheelValues(0.35, 0.35, 0.35, 0.35)


@pytest.mark.parametrize(("text", "key", "rule"), [
    ("mass_kgg=1400", "mass_kgg", "unknown vehicle parameter (did you mean 'mass_kg'?"),
    ("name=x2", "name", "unknown vehicle parameter"),
    ("drive=1", "drive", "unknown vehicle parameter"),
    ("mass_kg=heavy", "mass_kg", "must be KEY=VALUE"),
    ("mass_kg=xabc", "mass_kg", "xFACTOR"),
    ("mass_kg=nan", "mass_kg", "must be KEY=VALUE"),
    ("mass_kg=", "mass_kg", "must be KEY=VALUE"),
    ("mass_kg", "mass_kg", "must be KEY=VALUE"),
])
def test_a_bad_perturbation_is_one_line_naming_the_key(text: str, key: str, rule: str) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_perturbation(text)
    line = _one_line(exc.value)
    assert line.startswith(f"--perturb: {key}: ")
    assert rule in line


def test_a_key_given_twice_is_an_error() -> None:
    with pytest.raises(ConfigError) as exc:
        perturbation_case(["mass_kg=1400", "mass_kg=x0.9"])
    assert "given twice" in _one_line(exc.value)


@pytest.mark.parametrize(("text", "key", "rule"), [
    ("cog_to_front_axle_m=3.0", "cog_to_front_axle_m", "must be < wheelbase_m"),
    ("mass_kg=x20", "roll_stiffness_front_nmprad", "must exceed m*g*h'"),
    ("mass_kg=-5", "mass_kg", "must be > 0"),
    ("rolling_resistance_offset_m=0.5", "rolling_resistance_offset_m",
     "smaller than the rolling radius"),
    ("cog_height_m=0.05", "roll_centre_height_front_m", "must be below cog_height_m"),
])
def test_a_perturbation_that_breaks_a_physical_rule_is_an_error(
        config: TireforceConfig, text: str, key: str, rule: str) -> None:
    with pytest.raises(ConfigError) as exc:
        case_config(config, perturbation_case([text]))
    lines = str(exc.value).splitlines()
    assert any(f": {key}: " in line and rule in line for line in lines), lines
    assert all(line.startswith(f"{config.vehicle_path} (case ") for line in lines)


def test_every_field_can_be_perturbed_and_round_trips(config: TireforceConfig) -> None:
    # the sections (drive, the brakes' gains) are not numeric fields, nor is the optional
    # pitch stiffness and roll dynamics (None in files without them)
    assert set(PERTURBABLE_KEYS) == {f.name for f in dataclasses.fields(config.vehicle)} - {
        "name", "drive", "brakes", "pitch_stiffness_nmprad", "roll_inertia_kgm2",
        "roll_damping_nmsprad"}
    assert config.vehicle.brakes is not None  # the section survives a case, too
    assert case_config(config, NOMINAL_CASE).vehicle == config.vehicle
    engine = hand_vehicle(drive={"torque_source": "engine", "engine": {
        "gear_ratios": [13.0, 8.0], "split_left": 0.5}})
    assert apply_changes(engine, {}, "t") == engine


EXPECTED_FIELDS = {
    "rear_mass_-200kg": {"mass_kg", "cog_to_front_axle_m", "yaw_inertia_kgm2",
                         "cog_above_roll_axis_m"},
    "rear_mass_-200kg_load_at_rear": {"mass_kg", "cog_to_front_axle_m", "yaw_inertia_kgm2",
                                      "cog_above_roll_axis_m"},
    "cog_height_x2": {"cog_height_m"},  # h' stays (the paper's Fig. 7)
    "roll_stiffness_x2": {"roll_stiffness_front_nmprad", "roll_stiffness_rear_nmprad"},
    "yaw_inertia_+20pct": {"yaw_inertia_kgm2"},
    "yaw_inertia_-20pct": {"yaw_inertia_kgm2"},
    "rolling_radius_+2pct": {"rolling_radius_m"},
    "rolling_radius_-2pct": {"rolling_radius_m"},
    "mass_+15pct": {"mass_kg"},
    "mass_-15pct": {"mass_kg"},
}


@pytest.mark.parametrize("name", list(EXPECTED_FIELDS))
def test_each_sensitivity_case_changes_exactly_its_fields(config: TireforceConfig,
                                                          name: str) -> None:
    v = config.vehicle
    changed = changed_fields(v, case_config(config, SENSITIVITY_CASES[name]).vehicle)
    assert set(changed) == EXPECTED_FIELDS[name]
    factors = {"cog_height_x2": 2.0, "roll_stiffness_x2": 2.0, "yaw_inertia_+20pct": 1.2,
               "yaw_inertia_-20pct": 0.8, "mass_+15pct": 1.15, "mass_-15pct": 0.85,
               "rolling_radius_+2pct": 1.02, "rolling_radius_-2pct": 0.98}
    for key, (before, after) in changed.items():
        if key == "rolling_radius_m":
            assert dataclasses.astuple(after) == pytest.approx(
                tuple(factors[name] * r for r in dataclasses.astuple(before)))
        elif key != "cog_above_roll_axis_m" and name in factors:
            assert after == pytest.approx(factors[name] * before)


def test_the_sensitivity_cases_are_the_papers() -> None:
    assert set(SENSITIVITY_CASES) == set(EXPECTED_FIELDS)
    assert [c.name for c in sensitivity_cases(["all"])] == list(SENSITIVITY_CASES)
    picked = sensitivity_cases(["mass_-15pct", "cog_height_x2", "mass_-15pct"])
    assert [c.name for c in picked] == ["cog_height_x2", "mass_-15pct"]  # the paper's order
    with pytest.raises(ConfigError) as exc:
        sensitivity_cases(["mass_x3"])
    assert _one_line(exc.value).startswith("--sensitivity: mass_x3: ")


def test_h_prime_follows_the_cog_height() -> None:
    """A --perturb of h: derived h' is derived again (h' = h - roll axis height); a given
    h' keeps its offset from h - roll axis height. The paper's cog_height_x2 case keeps h'
    (its Fig. 7 doubles h in the load transfer only)."""
    derived = hand_vehicle()  # roll centres 0.1 m, h 0.5 m -> h' 0.4 m
    doubled = apply_changes(derived, perturbation_case(["cog_height_m=x2"]).changes(derived),
                            "t")
    assert doubled.cog_above_roll_axis_m == pytest.approx(0.9)
    given = hand_vehicle(cog_above_roll_axis_m=0.35)
    doubled = apply_changes(given, perturbation_case(["cog_height_m=x2"]).changes(given), "t")
    assert doubled.cog_above_roll_axis_m == pytest.approx(0.85)
    paper = apply_changes(given, SENSITIVITY_CASES["cog_height_x2"].changes(given), "t")
    assert paper.cog_height_m == pytest.approx(1.0)
    assert paper.cog_above_roll_axis_m == pytest.approx(0.35)
    own = apply_changes(given, perturbation_case(["cog_height_m=x2",
                                                  "cog_above_roll_axis_m=0.5"]).changes(given),
                        "t")
    assert own.cog_above_roll_axis_m == 0.5


def test_the_rear_mass_case_by_hand() -> None:
    """m = 1000 kg, lf = 1.0 m, L = 2.5 m, Iz = 1500 kg m^2; 200 kg off the rear axle:
    m' = 800, lr' = 1000 * 1.5 / 800 = 1.875, lf' = 0.625, Iz' = 1500 - 200 * 1.5 * 1.875."""
    v = hand_vehicle()
    r = apply_changes(v, SENSITIVITY_CASES["rear_mass_-200kg"].changes(v), "t")
    assert r.mass_kg == pytest.approx(800.0)
    assert r.cog_to_front_axle_m == pytest.approx(0.625)
    assert r.yaw_inertia_kgm2 == pytest.approx(937.5)
    # parallel axes: the rest about the true CoG plus the point mass give the true Iz
    shift = v.cog_to_front_axle_m - r.cog_to_front_axle_m
    assert r.yaw_inertia_kgm2 + r.mass_kg * shift**2 + 200.0 * 1.5**2 == pytest.approx(1500.0)
    assert parse_vehicle(HAND_VEHICLE, "x") == v  # the fixture is untouched


# --------------------------------------------------------------------------------------
# Plots
# --------------------------------------------------------------------------------------


def test_plot_forces_writes_a_png(tmp_path: Path) -> None:
    t = _t(3.0)
    truth = {c: 100.0 * np.sin(t + i) for i, c in enumerate(TRUTH_COLUMNS)}
    valid = np.full(t.size, VALID_FZ | VALID_FX_FRONT, dtype=np.int64)
    valid[50:80] = VALID_FZ
    est = {c: v + 5.0 for c, v in truth.items() if c != "fy_fl"}  # a column missing is left out
    out = plot_forces(tmp_path / "p.png", t, est, valid, t, truth, "title")
    assert out == tmp_path / "p.png"
    assert out.read_bytes().startswith(PNG_SIGNATURE)


def test_without_matplotlib_the_plot_is_a_one_line_error(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    for name in list(sys.modules):
        if name == "matplotlib" or name.startswith("matplotlib."):
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    t = _t(1.0)
    with pytest.raises(PlotsUnavailableError, match=r"report' extra"):
        plot_forces(tmp_path / "p.png", t, {}, np.zeros(t.size), t, {}, "x")


# --------------------------------------------------------------------------------------
# The matrix: the run, the report and the CLI, end to end
# --------------------------------------------------------------------------------------

SOFT = REPO / "config" / "compact_soft.yaml"
MATRIX_SCENARIO = "lane_change_20"  # the shortest lateral scenario (8 s)
CARS = ("tireforce", "compact_soft")
NOISES = ("nominal", "realistic")
SEEDS = (3, 4)
MATRIX_CASES = ("nominal", "mass_+15pct", "mass_kg_x0_9")


@pytest.fixture(scope="module")
def validated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """Two cars, two noise presets, two seeds, three cases of one short scenario, in two
    processes."""
    out = tmp_path_factory.mktemp("validate") / "report"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["validate", "--config", str(CONFIG), "--config", str(SOFT), "--out",
                     str(out), "--scenario", MATRIX_SCENARIO, "--sensitivity", "mass_+15pct",
                     "--perturb", "mass_kg=x0.9", "--noise", "nominal", "--noise", "realistic",
                     "--seed", "3-4", "--jobs", "2"])
    assert code == 0
    return out, buf.getvalue()


def _doc(out: Path) -> Any:
    def no_nan(text: str) -> float:
        raise AssertionError(f"{text} in metrics.json")

    return json.loads((out / "metrics.json").read_text(), parse_constant=no_nan)


def _stem(car: str, noise: str) -> str:
    return f"{MATRIX_SCENARIO}.{car}.{DEFAULT_TIRE}.{noise}"


def test_validate_writes_a_png_per_scenario_car_tyre_noise_and_case(
        validated: tuple[Path, str]) -> None:
    out, stdout = validated
    names = {f"{_stem(car, noise)}{'' if case == 'nominal' else '.' + case}.png"
             for car in CARS for noise in NOISES for case in MATRIX_CASES}
    assert {p.name for p in out.glob("*.png")} == names
    for name in names:
        assert (out / name).read_bytes().startswith(PNG_SIGNATURE)
        assert f"wrote {out / name}" in stdout


def test_validate_writes_metrics_json_in_its_schema(validated: tuple[Path, str]) -> None:
    out, stdout = validated
    doc = _doc(out)
    assert f"wrote {out / 'metrics.json'}" in stdout
    assert doc["schema_version"] == SCHEMA_VERSION == 3
    assert doc["scenarios"] == {MATRIX_SCENARIO: SCENARIOS[MATRIX_SCENARIO]}
    assert list(doc["cars"]) == list(CARS)
    assert doc["cars"]["tireforce"]["config"] == str(CONFIG)
    assert doc["cars"]["compact_soft"]["vehicle"] == "compact-fwd-soft"
    assert doc["cars"]["tireforce"]["true_parameters"] == pytest.approx({
        "mass_kg": 1600.0, "cog_to_front_axle_m": 1.08, "rolling_radius_front_m": 0.327,
        "rolling_radius_rear_m": 0.327})
    assert doc["cars"]["compact_soft"]["true_parameters"]["mass_kg"] == 1230.0
    assert (doc["tires"], doc["noise"], doc["seeds"]) == ([DEFAULT_TIRE], list(NOISES), [3, 4])
    assert doc["methods"] == list(METHODS) and doc["reference_method"] == METHODS[0]
    assert list(doc["cases"]) == list(MATRIX_CASES)
    assert doc["cases"]["nominal"]["changes"] == {"tireforce": {}, "compact_soft": {}}
    changes = doc["cases"]["mass_kg_x0_9"]["changes"]
    assert changes["tireforce"]["mass_kg"] == [pytest.approx(1600.0), pytest.approx(1440.0)]
    assert changes["compact_soft"]["mass_kg"] == [pytest.approx(1230.0), pytest.approx(1107.0)]
    # one entry per replay, in the axes' order
    runs = doc["runs"]
    assert [(r["car"], r["tire"], r["noise"], r["seed"], r["method"], r["case"]) for r in runs] \
        == [(c, DEFAULT_TIRE, n, s, m, k) for c in CARS for n in NOISES for s in SEEDS
            for m in METHODS for k in MATRIX_CASES]
    by = {(r["car"], r["noise"], r["seed"], r["method"], r["case"]): r for r in runs}
    for r in runs:
        assert r["scenario"] == MATRIX_SCENARIO
        assert tuple(r["forces"]) == TRUTH_COLUMNS + LAYOUT_TRUTH_COLUMNS  # every FORCES column
        for metrics in r["forces"].values():
            assert set(metrics) == METRIC_KEYS
            assert all(v is None or isinstance(v, float) for v in metrics.values())
            assert 0.0 <= metrics["valid_share"] <= 1.0
        assert list(r["confidence"]) == ["fx_fl", "fx_fr", "fy_front", "fy_rear", "fx_rear",
                                             "fx_front"]  # (no Fx3, Fx4: front drive)
        nominal = by[r["car"], r["noise"], r["seed"], r["method"], "nominal"]
        assert nominal["forces"]["fz_fl"]["nrmse"] < 0.05  # the true car's load transfer
        if r["case"] == "mass_+15pct":
            assert r["forces"]["fz_fl"]["nrmse"] > 0.10  # 15 % off
    rls = METHODS[0]
    for car in CARS:
        for seed in SEEDS:
            # the realistic wheel-speed (0.05 km/h) and torque (2 % + 2 Nm) noise costs Fx
            # (issue 12: 2.4 % and 2.2 % of Fx1 from each), the lateral forces barely change
            fx = [by[car, n, seed, rls, "nominal"]["forces"]["fx_fl"]["nrmse"] for n in NOISES]
            assert fx[1] > 1.5 * fx[0]
            fy = [by[car, n, seed, rls, "nominal"]["forces"]["fy_front"]["nrmse"] for n in NOISES]
            assert fy[1] == pytest.approx(fy[0], rel=0.1)
        params = by[car, "nominal", 3, rls, "mass_kg_x0_9"]["parameters"]
        true_mass = doc["cars"][car]["true_parameters"]["mass_kg"]
        assert params["mass_kg_end"] == pytest.approx(0.9 * true_mass)  # no straight excitation
        assert params["mass_kg_at_60s"] is None  # an 8 s scenario


def test_worst_over_seeds_is_the_worst_of_each_seed(validated: tuple[Path, str]) -> None:
    doc = _doc(validated[0])
    by = {(r["car"], r["noise"], r["seed"], r["method"], r["case"]): r["forces"]
          for r in doc["runs"]}
    worst = doc["worst_over_seeds"]
    assert len(worst) == len(CARS) * len(NOISES) * len(METHODS) * len(MATRIX_CASES)
    for w in worst:
        seeds = [by[w["car"], w["noise"], s, w["method"], w["case"]] for s in SEEDS]
        for column, m in w["forces"].items():
            each = [s[column] for s in seeds]
            if each[0]["nrmse"] is not None:
                assert m["nrmse"] == max(e["nrmse"] for e in each)
                assert m["max_error_n"] == max(e["max_error_n"] for e in each)
            assert m["valid_share"] == min(e["valid_share"] for e in each)
            lags = [e["lag_s"] for e in each if e["lag_s"] is not None]
            assert m["lag_s"] == (max(lags, key=abs) if lags else None)
            if w["method"] == doc["reference_method"] and m["nrmse"]:
                assert w["nrmse_ratio"][column] == 1.0
    pooled = doc["confidence_pooled"]
    assert len(pooled) == len(CARS) * len(NOISES) * len(SEEDS) * len(METHODS) * len(
        MATRIX_CASES)
    runs = {(r["car"], r["noise"], r["seed"], r["method"], r["case"]): r for r in doc["runs"]}
    for entry in pooled:  # one scenario: the pooled figures are the scenario's
        run = runs[entry["car"], entry["noise"], entry["seed"], entry["method"], entry["case"]]
        for column, m in entry["forces"].items():
            assert m["n"] > 100 and m == pytest.approx(run["confidence"][column])
            assert m["z_mean_square"] == pytest.approx(m["z_var"] + m["z_mean"] ** 2)


def test_validate_writes_the_report_with_the_methods_side_by_side(
        validated: tuple[Path, str]) -> None:
    out, stdout = validated
    text = (out / "report.md").read_text()
    doc = _doc(out)
    assert f"wrote {out / 'report.md'}" in stdout
    assert "## Matrix" in text and "| seeds | 3, 4 (every table: the worst over them" in text
    rls = METHODS[0]
    summary = text.split("## Summary")[1].split("\n## ")[0]
    head = f"| scenario | car | tyre | noise | FyF {rls} | FyR {rls} | Fx1 {rls} | Fz1 {rls} |"
    assert head in summary
    rows = [line for line in summary.splitlines() if line.startswith(f"| {MATRIX_SCENARIO} ")]
    assert [r.split(" | ")[1:4] for r in rows] == [
        [car, DEFAULT_TIRE, noise] for car in CARS for noise in NOISES]
    worst = next(w for w in doc["worst_over_seeds"] if w["car"] == "compact_soft"
                 and w["noise"] == "realistic" and w["method"] == rls and w["case"] == "nominal")
    fyf = worst["forces"]["fy_front"]
    assert f"| {100 * fyf['nrmse']:.1f} % ({1000 * fyf['lag_s']:.0f} ms) |" in rows[3]
    for car in CARS:
        for noise in NOISES:
            assert f"### {MATRIX_SCENARIO}: {car} / {DEFAULT_TIRE} / {noise}" in text
            assert f"![{MATRIX_SCENARIO}, {car} / {DEFAULT_TIRE} / {noise}]" \
                   f"({_stem(car, noise)}.png)" in text
            for case in MATRIX_CASES:
                assert f"#### {MATRIX_SCENARIO}: {car} / {DEFAULT_TIRE} / {noise}: {case}" in text
    table = f"| force | {rls} NRMSE [%] | {rls} lag [ms] | {rls} max error [N] | {rls} valid [%] |"
    assert text.count(table) == len(CARS) * len(NOISES) * len(MATRIX_CASES)
    assert text.count(f"| force | {rls} NRMSE [%], seeds 3 / 4 |") == text.count(table)
    assert f"Sensitivity, {rls}: NRMSE [%] of each case" in text
    assert "| case | FyF | FyR | Fx1 | Fx2 | Fz | plot |" in text
    sensitivity = text.split(f"Sensitivity, {rls}")[1].split("####")[0]
    row = next(line for line in sensitivity.splitlines() if line.startswith("| mass_+15pct"))
    assert "(+" in row  # the difference to the nominal case
    assert f"| {rls} | mass_kg_x0_9 | - | 1440 (-10.00 %)" in text
    assert f"| {rls} | mass_kg_x0_9 | - | 1107 (-10.00 %)" in text
    confidence = text.split("## Confidence")[1]
    rows = [line for line in confidence.splitlines() if line.startswith("| ")][1:]
    assert len(rows) == len(CARS) * len(NOISES) * len(METHODS) * len(SEEDS) * 6  # with FxF
    assert rows[0].startswith(f"| tireforce | {DEFAULT_TIRE} | nominal | {rls} | 3 | Fx1 |")
    # the short summary on stdout
    assert "FyF NRMSE" in stdout and "mass_+15pct" in stdout
    assert f"compact_soft / {DEFAULT_TIRE} / realistic, {rls}:" in stdout
    assert "2 job(s), wall time" in stdout


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_method_added_to_methods_runs_beside_the_others_and_jobs_change_nothing(
        validated: tuple[Path, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A second name in METHODS is all it takes for a side-by-side report (here "twin", which
    the estimator does not tell from rls: its ratios to rls are 1); and this run, in one process
    with one car, preset, seed and case of the matrix above, gives that matrix's figures."""
    monkeypatch.setattr("tireforce.validation.run.METHODS", (*METHODS, "twin"))
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    result = validate([load_config(CONFIG)], [MATRIX_SCENARIO],
                      [SENSITIVITY_CASES["mass_+15pct"]], tmp_path / "api", seeds=[4],
                      noises=["realistic"], methods=[*METHODS, "twin"], jobs=1, progress=True)
    assert "validate" in terminal.getvalue()  # tqdm drew its bar
    assert result.case_names == ("nominal", "mass_+15pct")
    assert result.methods == (*METHODS, "twin")
    stem = _stem("tireforce", "realistic")
    assert [p.name for p in result.files] == [f"{stem}.png", f"{stem}.mass_+15pct.png",
                                              "report.md", "metrics.json"]
    condition = Condition("tireforce", DEFAULT_TIRE, "realistic")
    matrix = {(r["method"], r["case"]): r["forces"] for r in _doc(validated[0])["runs"]
              if r["car"] == "tireforce" and r["noise"] == "realistic" and r["seed"] == 4}
    for case in ("nominal", "mass_+15pct"):
        for method in (*METHODS, "twin"):
            run = result.runs[RunKey(MATRIX_SCENARIO, condition, 4, method, case)]
            got = {c: {k: v for k, v in dataclasses.asdict(m).items() if k != "column"}
                   for c, m in run.metrics.items()}
            want = matrix["rls" if method == "twin" else method, case]
            for column, metrics in got.items():
                for key, value in metrics.items():
                    assert (value if math.isfinite(value) else None) == want[column][key]
    trace = result.traces[RunKey(MATRIX_SCENARIO, condition, 4, "twin", "nominal")]
    assert trace.t_s.shape == trace.valid.shape
    assert set(trace.estimates) == set(TRUTH_COLUMNS + LAYOUT_TRUTH_COLUMNS)
    text = (tmp_path / "api" / "report.md").read_text()
    assert f"| twin / {METHODS[0]} NRMSE |" in text
    assert f"| FyF twin / {METHODS[0]} |" in text.split("## Summary")[1]
    doc = _doc(tmp_path / "api")
    twin = next(w for w in doc["worst_over_seeds"] if w["method"] == "twin")
    assert twin["nrmse_ratio"]["fy_front"] == 1.0  # to METHODS[0], rls


def _run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(["validate", "--config", str(CONFIG), *args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize(("args", "where"), [
    (["--scenario", "nowhere"], "--scenario: 'nowhere': unknown scenario"),
    (["--perturb", "mass_kgg=1"], "--perturb: mass_kgg: "),
    (["--perturb", "mass_kg=heavy"], "--perturb: mass_kg: "),
    (["--perturb", "roll_stiffness_front_nmprad=100", "--perturb",
      "roll_stiffness_rear_nmprad=100"], "roll_stiffness_front_nmprad: "),
    (["--sensitivity", "mass_x3"], "--sensitivity: mass_x3: "),
    (["--case-config", str(REPO / "config" / "toyota_rav4.yaml")],
     "the simulated car"),
    (["--case-config", str(REPO / "config" / "tireforce_engine.yaml"),
      "--case-config", str(REPO / "config" / "tireforce_engine.yaml")],
     "case: tireforce_engine: given twice"),
    (["--config", str(SOFT), "--case-config", str(REPO / "config" / "tireforce_engine.yaml")],
     "--case-config: tireforce_engine: needs one car"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path: Path, args: list[str], where: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run_cli(["--out", str(tmp_path / "r"), *args], capsys)
    assert code == 2
    assert where in err
    assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "r").exists()  # nothing ran


def test_two_cars_of_one_name_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "tireforce.yaml"
    other.write_text("\n".join(f"{k}: {REPO / 'config' / v}" for k, v in (
        ("vehicle", "vehicles/midsize_fwd.yaml"), ("tuning", "tuning/default.yaml"),
        ("profile", "profiles/reference.yaml"),
        ("estimates_dbc", "../dbc/tireforce_estimates.dbc"))) + "\n")
    code, _, err = _run_cli(["--config", str(other), "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and "two cars named 'tireforce'" in err
    assert len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize(("args", "message"), [
    (["--seed", "9-5"], "--seed: '9-5': must be a whole number >= 0 or a range A-B"),
    (["--seed", "x"], "--seed: 'x': must be a whole number"),
    (["--jobs", "0"], "--jobs: '0': must be a whole number >= 1"),
    (["--noise", "loud"], "--noise: invalid choice: 'loud'"),
    (["--tire", "slick"], "--tire: invalid choice: 'slick'"),
    (["--method", "lms"], "--method: invalid choice: 'lms'"),
])
def test_bad_matrix_arguments_are_usage_errors(tmp_path: Path, args: list[str], message: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["validate", "--config", str(CONFIG), "--out", str(tmp_path / "r"), *args])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_a_bad_configuration_exits_2(tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["validate", "--config", str(tmp_path / "none.yaml"), "--out",
                 str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and "file not found" in err and len(err.strip().splitlines()) == 1


def test_an_unwritable_output_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = _run_cli(["--out", str(blocker), "--scenario", SCENARIO], capsys)
    assert code == 1
    assert err.startswith("tireforce validate: ") and len(err.strip().splitlines()) == 1


def test_the_defaults_of_the_matrix(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """Every scenario, the nominal case, seed 0, nominal noise, the default tyre, every
    method, one process; seeds and ranges in the order given, each once."""
    seen: dict[str, Any] = {}

    def fake_validate(cars: list[TireforceConfig], scenarios: list[str], cases: list[Any],
                      out_dir: Path, **axes: Any) -> Any:
        seen.update(cars=[c.path for c in cars], scenarios=scenarios, cases=cases, **axes)
        raise ValidationError("stopped by the test")

    # the cli imports it when the command runs
    monkeypatch.setattr("tireforce.validation.run.validate", fake_validate)
    code, _, err = _run_cli(["--out", str(tmp_path / "r")], capsys)
    assert code == 1 and "stopped by the test" in err
    assert seen == {"cars": [CONFIG], "scenarios": list(SCENARIOS), "cases": [], "seeds": [0],
                    "noises": ["nominal"], "tires": [DEFAULT_TIRE], "methods": list(METHODS),
                    "jobs": 1, "progress": True}
    _run_cli(["--out", str(tmp_path / "r"), "--sensitivity", "all", "--seed", "5-7",
              "--seed", "2", "--config", str(SOFT)], capsys)
    assert [c.name for c in seen["cases"]] == list(SENSITIVITY_CASES)
    assert seen["seeds"] == [5, 6, 7, 2] and seen["cars"] == [CONFIG, SOFT]


@pytest.mark.parametrize(("axis", "value", "message"), [
    ("noises", ["loud"], "unknown noise preset 'loud'"),
    ("tires", ["slick"], "unknown tyre 'slick'"),
    ("methods", ["kalman_x"], "unknown method 'kalman_x'"),
    ("seeds", [], "nothing to validate"),
])
def test_the_api_refuses_an_unknown_axis_value_before_anything_runs(
        config: TireforceConfig, tmp_path: Path, axis: str, value: list[Any],
        message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        validate([config], [SCENARIO], [], tmp_path / "x", **{axis: value})
    assert not (tmp_path / "x").exists()


def test_an_unknown_scenario_fails_before_anything_runs(config: TireforceConfig,
                                                        tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="unknown scenario 'nowhere'"):
        validate([config], ["nowhere"], [], tmp_path / "x")
    assert not (tmp_path / "x").exists()


def test_lag_at_the_window_edge_is_nan() -> None:
    """A delay beyond the window puts the best match at its edge: no lag, not 0.5 s; a lag
    inside the window is still found."""
    t = np.arange(0.0, 20.0, 0.01)
    used = np.ones(t.size, dtype=bool)
    truth = np.sin(2 * np.pi * 0.2 * t)
    assert math.isnan(estimate_lag_s(np.sin(2 * np.pi * 0.2 * (t - 0.7)), truth, used, 0.01))
    assert estimate_lag_s(np.sin(2 * np.pi * 0.2 * (t - 0.3)), truth, used, 0.01) == (
        pytest.approx(0.3, abs=0.005))


@pytest.mark.parametrize("command", ["demo", "simulate", "validate"])
def test_a_negative_seed_is_a_bad_argument(command: str, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    args = [command, *(["lane_change"] if command == "simulate" else []), "--config",
            str(CONFIG), "--seed", "-1",
            *(["--out", str(tmp_path / "o")] if command != "demo" else [])]
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert "--seed: '-1': must be a whole number >= 0" in capsys.readouterr().err
