"""Broken configurations, one per validation rule: exactly one line naming the file, the key
and the rule, exit code 2, no traceback -- through ``tireforce check-config`` and
``tireforce replay`` alike (in-process; a few as the real process).

Each case copies the shipped configuration (``config/`` with ``dbc/`` beside it) into
tmp_path and breaks one thing in one file of it: the top-level file, the vehicle, tuning or
profile file it names, or one of the DBCs.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from tireforce.cli import main
from tireforce.params import GRAVITY_MPS2

REPO = Path(__file__).resolve().parent.parent
TOP = "config/tireforce.yaml"
VEHICLE = "config/vehicles/midsize_fwd.yaml"
TUNING = "config/tuning/default.yaml"
PROFILE = "config/profiles/reference.yaml"
INPUTS_DBC = "dbc/tireforce_inputs.dbc"
ESTIMATES_DBC = "dbc/tireforce_estimates.dbc"
LOG = "(1.000000) can0 130#0000000000000000\n"  # replay needs a log: it never gets read


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """A copy of the shipped configuration and DBCs (the relative paths kept)."""
    root = (tmp_path / "copy").resolve()
    shutil.copytree(REPO / "config", root / "config")
    shutil.copytree(REPO / "dbc", root / "dbc", ignore=shutil.ignore_patterns("*.md"))
    (root / "drive.log").write_text(LOG)
    return root


def load(root: Path, rel: str) -> dict[str, Any]:
    data = yaml.safe_load((root / rel).read_text())
    assert isinstance(data, dict)
    return data


def dump(root: Path, rel: str, data: dict[str, Any]) -> None:
    (root / rel).write_text(yaml.safe_dump(data, sort_keys=False))


def set_key(rel: str, dotted: str, value: object) -> Callable[[Path], None]:
    """A mutation: the YAML key at ``dotted`` of file ``rel`` set (None: deleted)."""
    def mutate(root: Path) -> None:
        data = load(root, rel)
        *parents, last = dotted.split(".")
        node = data
        for p in parents:
            node = node.setdefault(p, {})
        if value is None:
            del node[last]
        else:
            node[last] = value
        dump(root, rel, data)
    mutate.__name__ = f"{rel}:{dotted}"
    return mutate


def replace_text(rel: str, old: str, new: str) -> Callable[[Path], None]:
    """A mutation of the file's text (comments and layout kept)."""
    def mutate(root: Path) -> None:
        text = (root / rel).read_text()
        assert old in text, (rel, old)
        (root / rel).write_text(text.replace(old, new, 1))
    return mutate


def both(*mutations: Callable[[Path], None]) -> Callable[[Path], None]:
    def mutate(root: Path) -> None:
        for m in mutations:
            m(root)
    return mutate


def _h_prime() -> float:
    """h' of the shipped vehicle, derived as parse_vehicle does (for the roll rule)."""
    v = yaml.safe_load((REPO / VEHICLE).read_text())
    axis = v["roll_centre_height_front_m"] + (
        v["roll_centre_height_rear_m"] - v["roll_centre_height_front_m"]
    ) * v["cog_to_front_axle_m"] / v["wheelbase_m"]
    return float(v["cog_height_m"] - axis)


def _vehicle_lines() -> int:
    return len((REPO / VEHICLE).read_text().splitlines())


def _line_after(rel: str, start: str) -> int:
    """The 1-based number of the first key line after the one starting with ``start`` (where
    PyYAML notices an unclosed flow sequence: comments are skipped)."""
    lines = (REPO / rel).read_text().splitlines()
    i = next(i for i, line in enumerate(lines) if line.startswith(start))
    return next(j for j in range(i + 1, len(lines)) if lines[j] and lines[j][0] != "#") + 1


UNITS_OF_YAW_RATE = "rad/s, deg/s, rpm"

# (id, mutation, the one expected line: {V} {T} {P} {C} {I} {E} {root} are the files)
CASES: list[tuple[str, Callable[[Path], None], str]] = [
    # --- vehicle file
    ("missing key", set_key(VEHICLE, "mass_kg", None),
     "{V}: mass_kg: missing: required key"),
    ("wrong type", set_key(VEHICLE, "mass_kg", "heavy"),
     "{V}: mass_kg: 'heavy': must be a number"),
    ("pitch stiffness in Nm/deg", set_key(VEHICLE, "pitch_stiffness_nmprad", 5585.0),
     "{V}: pitch_stiffness_nmprad: 5585.0: must be >= 96629.9 Nm/rad (a pitch gradient of at "
     "most 5.6 deg/g; passenger cars 1-3 deg/g): a value in Nm/deg?"),
    ("roll damping in Nm s/deg", set_key(VEHICLE, "roll_damping_nmsprad", 78.1),
     "{V}: roll_damping_nmsprad: 78.1: gives a roll damping ratio of 0.00611 (must be in "
     "[0.05, 2]; passenger cars 0.2-0.6): the sum of front and rear, in Nm s/rad?"),
    ("roll inertia in g m^2", set_key(VEHICLE, "roll_inertia_kgm2", 5.5e6),
     "{V}: roll_inertia_kgm2: 5500000.0: must be in [1, 1e6] kg m^2 (sedans 450-650)"),
    ("boolean for a number", set_key(VEHICLE, "steering_ratio", True),
     "{V}: steering_ratio: True: must be a number"),
    ("number with its unit", set_key(VEHICLE, "mass_kg", "1600 kg"),
     "{V}: mass_kg: '1600 kg': must be a number, without quotes or a unit (the key's suffix "
     "gives the unit)"),
    ("wrong unit: mm for m", set_key(VEHICLE, "wheelbase_m", 2780),
     "{V}: wheelbase_m: 2780.0: must be <= 10 m (a length in mm or cm?)"),
    ("wrong unit: a diameter in mm", set_key(VEHICLE, "rolling_radius_m", 654),
     "{V}: rolling_radius_m: 654.0: must be <= 2 m (a radius in mm or cm, or the diameter?)"),
    ("non-finite", set_key(VEHICLE, "yaw_inertia_kgm2", float("inf")),
     "{V}: yaw_inertia_kgm2: inf: must be finite"),
    ("negative mass", set_key(VEHICLE, "mass_kg", -1600.0),
     "{V}: mass_kg: -1600.0: must be > 0"),
    ("wheelbase <= 0", set_key(VEHICLE, "wheelbase_m", 0.0),
     "{V}: wheelbase_m: 0.0: must be > 0"),
    ("CoG outside the wheelbase", set_key(VEHICLE, "cog_to_front_axle_m", 3.0),
     "{V}: cog_to_front_axle_m: 3.0: must be < wheelbase_m (2.78)"),
    ("unknown key", set_key(VEHICLE, "masss_kg", 1600.0),
     "{V}: masss_kg: unknown key (did you mean 'mass_kg'?)"),
    ("out of range", set_key(VEHICLE, "drive.torque_delay_s", 2.0),
     "{V}: drive.torque_delay_s: 2.0: must be in [0, 1] s"),
    ("not one of the choices", set_key(VEHICLE, "drive.torque_source", "hub"),
     "{V}: drive.torque_source: 'hub': must be one of measured, axle, engine"),
    ("rolling-resistance arm >= radius", set_key(VEHICLE, "rolling_resistance_offset_m", 0.5),
     "{V}: rolling_resistance_offset_m: 0.5: must be smaller than the rolling radius"),
    ("CoG below the roll axis", set_key(VEHICLE, "cog_above_roll_axis_m", -0.1),
     "{V}: cog_above_roll_axis_m: -0.1: must be > 0 (the CoG must be above the roll axis)"),
    ("roll stiffness cannot hold the body",
     both(set_key(VEHICLE, "roll_stiffness_front_nmprad", 1000.0),
          set_key(VEHICLE, "roll_stiffness_rear_nmprad", 1000.0)),
     "{V}: roll_stiffness_front_nmprad: 1000.0: roll_stiffness_front + rear must exceed "
     f"m*g*h' ({1600.0 * GRAVITY_MPS2 * _h_prime():.6g} Nm/rad), else the body has no static "
     "roll equilibrium"),
    ("brake gain in Nm/kPa", set_key(VEHICLE, "brakes.gain_front_nmpbar", 0.3),
     "{V}: brakes.gain_front_nmpbar: 0.3: must be in [1, 5000] Nm/bar per wheel (a gain per "
     "kPa or MPa, or of the whole axle?)"),
    ("brake gain negative", set_key(VEHICLE, "brakes.gain_rear_nmpbar", -20.0),
     "{V}: brakes.gain_rear_nmpbar: -20.0: must be in [1, 5000] Nm/bar per wheel (a gain per "
     "kPa or MPa, or of the whole axle?)"),
    ("brake gain not finite", set_key(VEHICLE, "brakes.gain_rear_nmpbar", float("nan")),
     "{V}: brakes.gain_rear_nmpbar: nan: must be finite"),
    ("brake gain missing", set_key(VEHICLE, "brakes.gain_rear_nmpbar", None),
     "{V}: brakes.gain_rear_nmpbar: missing: required key"),
    ("brakes not a mapping", set_key(VEHICLE, "brakes", 30.0),
     "{V}: brakes: 30.0: must be a mapping"),
    # --- tuning file
    ("forgetting factor > 1", set_key(TUNING, "combined_rls.forgetting_factor", 1.5),
     "{T}: combined_rls.forgetting_factor: 1.5: must be in (0, 1]"),
    ("forgetting factor 0", set_key(TUNING, "wheel_force_rls.forgetting_factor", 0.0),
     "{T}: wheel_force_rls.forgetting_factor: 0.0: must be in (0, 1]"),
    ("unknown method", set_key(TUNING, "method", "lms"),
     "{T}: method: 'lms': must be one of rls, kalman (did you mean 'rls'?)"),
    ("sample rate out of range", set_key(TUNING, "sample_rate_hz", 0.5),
     "{T}: sample_rate_hz: 0.5: must be in [1, 10000] Hz"),
    ("step not dividing the torque delay", set_key(TUNING, "sample_rate_hz", 30.0),
     "{V}: drive.torque_delay_s: 0.07: must be a whole number of sample times (0.0333333 s "
     "at sample_rate_hz 30 in {T})"),
    ("wrong list length", set_key(TUNING, "combined_rls.row_weights", [1.0e-4]),
     "{T}: combined_rls.row_weights: [0.0001]: must have exactly 3 entries"),
    ("initial covariance beyond its bound", set_key(TUNING, "straight_rls.initial_std",
                                                    [20000.0]),
     "{T}: straight_rls.initial_std: [20000.0]: sum of squares (4e+08) must be <= "
     "covariance_trace_max (1e+08)"),
    ("negative hold time", set_key(TUNING, "modes.overlap_s", -0.3),
     "{T}: modes.overlap_s: -0.3: must be >= 0"),
    ("brake switch not a boolean", set_key(TUNING, "brakes.use_pressure", "yes"),
     "{T}: brakes.use_pressure: 'yes': must be true or false"),
    ("brake switch missing", set_key(TUNING, "brakes.use_pressure", None),
     "{T}: brakes.use_pressure: missing: required key"),
    ("unknown key in brakes", set_key(TUNING, "brakes.use_presure", True),
     "{T}: brakes.use_presure: unknown key (did you mean 'use_pressure'?)"),
    ("rolling radius: forgetting factor 0", set_key(TUNING, "rolling_radius.forgetting_factor",
                                                    0.0),
     "{T}: rolling_radius.forgetting_factor: 0.0: must be in (0, 1]"),
    ("rolling radius: switch not a boolean", set_key(TUNING, "rolling_radius.enabled", "yes"),
     "{T}: rolling_radius.enabled: 'yes': must be true or false"),
    ("rolling radius: a missing key", set_key(TUNING, "rolling_radius.use_std_max_m", None),
     "{T}: rolling_radius.use_std_max_m: missing: required key"),
    ("rolling radius: one sample", set_key(TUNING, "rolling_radius.min_samples", 1),
     "{T}: rolling_radius.min_samples: 1: must be a whole number >= 2 (the residuals need one)"),
    ("wheel speed conversion radius in mm", set_key(PROFILE,
                                                    "inputs.wheel_speed_rl_radps.radius_m", 327),
     "{P}: inputs.wheel_speed_rl_radps.radius_m: 327: must be in [0.1, 1] m (the sender's "
     "conversion radius)"),
    ("confidence switch not a boolean", set_key(TUNING, "confidence.enabled", "yes"),
     "{T}: confidence.enabled: 'yes': must be true or false"),
    ("confidence scale <= 0", set_key(TUNING, "confidence.fx_front.std_scale", 0.0),
     "{T}: confidence.fx_front.std_scale: 0.0: must be in [0.001, 1000]"),
    ("confidence scale that overflows", set_key(TUNING, "confidence.fx_front.std_scale", 1e200),
     "{T}: confidence.fx_front.std_scale: 1e+200: must be in [0.001, 1000]"),
    ("confidence floor < 0", set_key(TUNING, "confidence.fx_rear.std_floor_n", -5.0),
     "{T}: confidence.fx_rear.std_floor_n: -5.0: must be in [0, 1e5] N"),
    ("rolling radius: a wheel speed noise of 1e-300", set_key(
        TUNING, "rolling_radius.wheel_speed_std_radps", 1e-300),
     "{T}: rolling_radius.wheel_speed_std_radps: 1e-300: must be in [1e-6, 100] rad/s"),
    ("online mass: the load's position in mm", set_key(
        TUNING, "online_mass.load_from_front_axle_m", 2780.0),
     "{T}: online_mass.load_from_front_axle_m: 2780.0: must be in [-2, 6] m from the front "
     "axle, rearwards positive (a length in mm or cm?), or null (at the CoG)"),
    ("confidence straight std missing", set_key(TUNING, "confidence.fy_rear.straight_std_n",
                                                None),
     "{T}: confidence.fy_rear.straight_std_n: missing: required key"),
    ("confidence straight std for Fx", set_key(TUNING, "confidence.fx_front.straight_std_n",
                                               3.0),
     "{T}: confidence.fx_front.straight_std_n: unknown key"),
    ("confidence group missing", set_key(TUNING, "confidence.fy_front", None),
     "{T}: confidence.fy_front: missing: required key"),
    ("not a mapping", lambda root: (root / TUNING).write_text("- sample_rate_hz: 100.0\n"),
     "{T}: (file): list: must be a mapping of keys to values"),
    # --- YAML
    ("bad YAML syntax", replace_text(VEHICLE, "mass_kg: 1600.0", "mass_kg: [1600.0"),
     "{V}: line " + str(_line_after(VEHICLE, "mass_kg:")) + ", column 1: not YAML: expected "
     "',' or ']', but got '?'"),
    ("duplicate key", lambda root: (root / VEHICLE).write_text(
        (root / VEHICLE).read_text() + "mass_kg: 1500.0\n"),
     "{V}: line " + str(_vehicle_lines() + 1) + ", column 1: not YAML: duplicate key "
     "'mass_kg'"),
    ("empty file", lambda root: (root / TUNING).write_text("# nothing\n"),
     "{T}: (file): empty file: must be a mapping of keys to values"),
    # --- top-level file
    ("missing referenced file", set_key(TOP, "vehicle", "vehicles/nope.yaml"),
     "{C}: vehicle: 'vehicles/nope.yaml': file not found (looked for "
     "{root}/config/vehicles/nope.yaml)"),
    ("a file of the wrong kind", set_key(TOP, "tuning", "vehicles/midsize_fwd.yaml"),
     "{C}: tuning: 'vehicles/midsize_fwd.yaml': names a vehicle file, not a tuning file ({V})"),
    ("unknown top-level key", set_key(TOP, "profiles", "profiles/reference.yaml"),
     "{C}: profiles: unknown key (did you mean 'profile'?)"),
    ("bus bit rate out of range", set_key(TOP, "bus", {"interface": "socketcan",
                                                      "channel": "can0", "bitrate": 5}),
     "{C}: bus.bitrate: 5: must be in [5000, 1000000] bit/s"),
    # --- signal profile and DBCs
    # (inputs without a fault: key: with one, can/profile.py reports it as unknown too)
    ("a signal the DBC lacks", set_key(PROFILE, "inputs.wheel_speed_fl_radps.signal",
                                       "WHEEL_SPEEDS.WHEEL_SPEED_FLL"),
     "{P}: inputs.wheel_speed_fl_radps.signal: 'WHEEL_SPEEDS.WHEEL_SPEED_FLL': no signal "
     "'WHEEL_SPEED_FLL' in message WHEEL_SPEEDS (did you mean 'WHEEL_SPEED_FL'?)"),
    ("a message the DBC lacks", set_key(PROFILE, "inputs.wheel_speed_rr_radps.signal",
                                        "WHEELS.WHEEL_SPEED_RR"),
     "{P}: inputs.wheel_speed_rr_radps.signal: 'WHEELS.WHEEL_SPEED_RR': no message 'WHEELS' in "
     "the DBC (did you mean 'WHEEL_SPEEDS'?)"),
    ("wrong unit of a signal", set_key(PROFILE, "inputs.yaw_rate_radps.unit", "km/h"),
     "{P}: inputs.yaw_rate_radps.unit: 'km/h': must be one of " + UNITS_OF_YAW_RATE),
    ("sign not +-1", set_key(PROFILE, "inputs.ax_mps2.sign", 2),
     "{P}: inputs.ax_mps2.sign: 2: must be 1 or -1"),
    ("timeout out of range", set_key(PROFILE, "inputs.ax_mps2.timeout_s", 0.0),
     "{P}: inputs.ax_mps2.timeout_s: 0.0: must be in (0, 10] s"),
    ("a DBC that does not parse", replace_text(INPUTS_DBC, "BO_ 304 IMU_DATA: 8 IMU",
                                               "BO_ 304 IMU_DATA 8 IMU"),
     "{P}: dbc: '../../dbc/tireforce_inputs.dbc': cantools cannot load it (strict=True): "
     "DBC: \"Invalid syntax at line 11, column 18: \"BO_ 304 IMU_DATA >>!<<8 IMU\"\""),
    ("message ID clash in the input DBC", replace_text(INPUTS_DBC, "BO_ 928 GNSS_SPEED",
                                                       "BO_ 304 GNSS_SPEED"),
     "{P}: inputs.yaw_rate_radps.signal: 'IMU_DATA.YAW_RATE': message IMU_DATA has the frame "
     "ID 0x130 of message GNSS_SPEED in {I}: their frames cannot be told apart"),
    ("estimate ID clashing with the car's", replace_text(ESTIMATES_DBC, "BO_ 1536 TF_FX_FRONT",
                                                         "BO_ 320 TF_FX_FRONT"),
     "{C}: estimates_dbc: '../dbc/tireforce_estimates.dbc': estimate message TF_FX_FRONT has "
     "the frame ID 0x140 of the car's message WHEEL_SPEEDS in {I}: they would collide on the bus"),
    ("an estimates DBC that does not parse", replace_text(ESTIMATES_DBC, "BO_ 1536 TF_FX_FRONT:",
                                                          "BO_ 1536 TF_FX_FRONT"),
     "{E}: (file): estimates DBC: cantools cannot load it: DBC: \"Invalid syntax at line 11, "
     "column 22: \"BO_ 1536 TF_FX_FRONT >>!<<8 TIREFORCE\"\""),
]


def expected(line: str, root: Path) -> str:
    files = {"V": VEHICLE, "T": TUNING, "P": PROFILE, "C": TOP, "I": INPUTS_DBC,
             "E": ESTIMATES_DBC}
    out = line.replace("{root}", str(root))
    for key, rel in files.items():
        out = out.replace("{" + key + "}", str(root / rel))
    return out


COMMANDS = {
    "check-config": lambda root: ["check-config", str(root / TOP)],
    "replay": lambda root: ["replay", str(root / "drive.log"), "--config", str(root / TOP),
                            "--csv", str(root / "out.csv")],
}


@pytest.mark.parametrize(("name", "mutate", "line"), CASES, ids=[c[0] for c in CASES])
def test_broken_config(tree: Path, name: str, mutate: Callable[[Path], None], line: str,
                       capsys: pytest.CaptureFixture[str]) -> None:
    mutate(tree)
    for command, argv in COMMANDS.items():
        code = main(argv(tree))
        captured = capsys.readouterr()
        assert (command, captured.err.splitlines()) == (command, [expected(line, tree)])
        assert code == 2, command
        assert captured.out == "", command
    assert not (tree / "out.csv").exists()  # a bad configuration: nothing written


def test_the_copied_configuration_is_good(tree: Path, capsys: pytest.CaptureFixture[str]
                                          ) -> None:
    """The baseline the cases break: check-config ok, the replay runs (exit 3, not 2: its
    one frame of zeros fails IMU_DATA's checksum, so nothing is estimated, and it says so)."""
    assert main(COMMANDS["check-config"](tree)) == 0
    assert main(COMMANDS["replay"](tree)) == 3
    err = capsys.readouterr().err.splitlines()
    assert err[0] == (f"tireforce replay: {tree / 'drive.log'}: nothing estimated: all 1 "
                      "frames of the profile's messages were rejected")
    assert err[1].startswith("  top reason bad_checksum: 1 frames (most in IMU_DATA, 1)")


def test_at_least_20_rules(tree: Path) -> None:
    assert len(CASES) >= 20
    assert len({line.split(": ", 2)[1] for _, _, line in CASES}) >= 20  # distinct keys


BY_NAME = {name: (mutate, line) for name, mutate, line in CASES}


@pytest.mark.parametrize("name", ["CoG outside the wheelbase", "bad YAML syntax",
                                  "estimate ID clashing with the car's"])
def test_broken_config_through_the_console_script(tree: Path, name: str) -> None:
    """The real processes: exactly the one line on stderr, exit 2, no traceback."""
    mutate, line = BY_NAME[name]
    mutate(tree)
    for command, argv in COMMANDS.items():
        proc = subprocess.run([sys.executable, "-m", "tireforce.cli", *argv(tree)],
                              capture_output=True, text=True, check=False, timeout=120)
        assert "Traceback" not in proc.stderr
        assert (command, proc.returncode, proc.stderr) == (command, 2,
                                                           expected(line, tree) + "\n")
