"""The simulator's sensor-noise presets (tireforce.sim.noise): their tables, their statistics
measured from a noise-only drive, the per-drive bias, determinism per seed."""

from __future__ import annotations

import math

import cantools
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import CONFIG, REPO
from tireforce.cli import main
from tireforce.config import load_config
from tireforce.params import GRAVITY_MPS2
from tireforce.sim import NOISE_PRESETS, simulate
from tireforce.sim.noise import SIGNALS, SignalNoise
from tireforce.sim.run import RECORD_FIELDS, Record
from tireforce.sim.sensors import sensor_frames

DBC = REPO / "dbc" / "tireforce_inputs.dbc"
RADIUS_M = 0.327
SPEED_MPS = 20.0
TORQUE_NM = 500.0


def test_nominal_is_the_table_the_tuning_was_chosen_on() -> None:
    """(white, bias) 1 sigma per signal: the simulator's NOISE table before the presets."""
    nominal = NOISE_PRESETS["nominal"].signals
    assert {k: (n.white, n.bias, n.relative, n.bias_uniform) for k, n in nominal.items()} == {
        "yaw_rate_degps": (0.1, 0.1, 0.0, False), "ax_mps2": (0.03, 0.02, 0.0, False),
        "ay_mps2": (0.03, 0.02, 0.0, False), "steering_deg": (0.05, 0.0, 0.0, False),
        "wheel_speed_kph": (0.02, 0.0, 0.0, False), "torque_nm": (2.0, 0.0, 0.0, False),
        "engine_torque_nm": (2.0, 0.0, 0.0, False), "brake_bar": (0.1, 0.0, 0.0, False),
        "gnss_speed_mps": (0.05, 0.0, 0.0, False)}
    assert tuple(nominal) == SIGNALS  # the order the biases are drawn in
    assert tuple(NOISE_PRESETS["realistic"].signals) == SIGNALS
    assert not NOISE_PRESETS["none"].enabled


def _still_record(seconds: float) -> Record:
    """A car at 20 m/s straight on, level, with 500 Nm on each front hub, every value held:
    what the sensors send of it is their noise (and the DBC's quantisation)."""
    n = round(seconds / 1e-3) + 1
    data = {f: np.zeros(n) for f in RECORD_FIELDS}
    data["vx"][:] = SPEED_MPS
    data["f_z"][:] = GRAVITY_MPS2
    for w in ("w1", "w2", "w3", "w4"):
        data[w][:] = SPEED_MPS / RADIUS_M
    data["torque_fl"][:] = data["torque_fr"][:] = TORQUE_NM
    data["gear"][:] = 5.0
    return Record(1e-3, np.arange(n) * 1e-3, data)


def _decoded(preset: str, seed: int, seconds: float = 20.0) -> dict[str, np.ndarray]:
    db = cantools.database.load_file(DBC)
    frames = sensor_frames(_still_record(seconds), db, (RADIUS_M,) * 4, seed,
                           NOISE_PRESETS[preset])
    out: dict[str, list[float]] = {}
    for _, frame_id, _, data, _ in frames:
        for name, value in db.get_message_by_frame_id(frame_id).decode(
                data, decode_choices=False).items():
            out.setdefault(name, []).append(float(value))
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def realistic() -> dict[str, np.ndarray]:
    return _decoded("realistic", seed=11)


# white noise 1 sigma and the DBC's resolution (uniform quantisation: q / sqrt(12))
REALISTIC_STD = {
    "YAW_RATE": (0.1, 0.005), "ACCEL_X": (0.05, 0.001), "ACCEL_Y": (0.05, 0.001),
    "STEER_ANGLE": (0.1, 0.1), "WHEEL_SPEED_FL": (0.05, 0.01), "WHEEL_SPEED_RR": (0.05, 0.01),
    "TORQUE_FL": (0.02 * TORQUE_NM + 2.0, 0.25), "TORQUE_FR": (0.02 * TORQUE_NM + 2.0, 0.25),
}


@pytest.mark.parametrize("signal", list(REALISTIC_STD))
def test_realistic_white_noise_has_the_issues_std(realistic: dict[str, np.ndarray],
                                                  signal: str) -> None:
    """Measured over 20 s (2000 frames of the 100 Hz messages): within 6 % (4 standard
    errors) of sqrt(sigma^2 + q^2 / 12); the torque's sigma is 2 % of 500 Nm + 2 Nm = 12 Nm."""
    sigma, q = REALISTIC_STD[signal]
    x = realistic[signal]
    assert x.size >= 1990
    assert float(np.std(x)) == pytest.approx(math.sqrt(sigma**2 + q**2 / 12.0), rel=0.06)


def test_realistic_biases_are_within_the_issues_bound(realistic: dict[str, np.ndarray]) -> None:
    """ax, ay: the mean over the drive is the bias (standard error 0.05 / sqrt(2000) =
    0.0011), within 0.02 m/s^2; the wheel speeds and torques have none."""
    for signal in ("ACCEL_X", "ACCEL_Y"):
        assert abs(float(np.mean(realistic[signal]))) <= 0.02 + 0.005
    assert float(np.mean(realistic["TORQUE_FL"])) == pytest.approx(TORQUE_NM, abs=1.5)
    assert float(np.mean(realistic["WHEEL_SPEED_FL"])) == pytest.approx(
        SPEED_MPS * 3.6, abs=0.01)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_a_uniform_bias_never_exceeds_its_half_width(seed: int) -> None:
    noise = NOISE_PRESETS["realistic"].signals["ay_mps2"]
    assert noise.bias_uniform and noise.bias == 0.02
    assert abs(noise.draw_bias(np.random.default_rng(seed))) <= 0.02


def test_the_uniform_bias_spreads_over_its_interval() -> None:
    """Uniform in [-0.02, 0.02]: std 0.02 / sqrt(3) = 0.01155, over 4000 drives."""
    rng = np.random.default_rng(0)
    draws = np.array([SignalNoise(0.05, 0.02, bias_uniform=True).draw_bias(rng)
                      for _ in range(4000)])
    assert float(np.std(draws)) == pytest.approx(0.02 / math.sqrt(3.0), rel=0.05)
    assert float(np.min(draws)) < -0.019 and float(np.max(draws)) > 0.019
    assert SignalNoise(0.05).draw_bias(rng) == 0.0  # no bias, no draw


def test_the_relative_noise_grows_with_the_value() -> None:
    noise = SignalNoise(2.0, relative=0.02)
    assert noise.std(0.0) == 2.0
    assert noise.std(-500.0) == pytest.approx(12.0)


def test_nominal_is_quieter_than_realistic() -> None:
    nominal = _decoded("nominal", seed=11, seconds=5.0)
    assert float(np.std(nominal["ACCEL_Y"])) == pytest.approx(0.03, rel=0.12)
    assert float(np.std(nominal["TORQUE_FL"])) == pytest.approx(
        math.sqrt(4.0 + 0.25**2 / 12), rel=0.12)
    none = _decoded("none", seed=11, seconds=1.0)
    assert set(none["ACCEL_Y"]) == {0.0} and set(none["TORQUE_FL"]) == {TORQUE_NM}


def test_each_preset_is_deterministic_for_a_seed() -> None:
    db = cantools.database.load_file(DBC)
    record = _still_record(2.0)
    for preset in NOISE_PRESETS.values():
        a, b, c = (sensor_frames(record, db, (RADIUS_M,) * 4, s, preset) for s in (5, 5, 6))
        assert a == b, preset.name
        assert a != c, preset.name  # the timing jitter differs even without noise
    with pytest.raises(KeyError, match="unknown noise preset 'loud'"):
        simulate("lane_change_20", load_config(CONFIG), noise="loud")


def test_cli_simulate_takes_the_preset_and_the_tyre(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["simulate", "lane_change_20", "--config", str(CONFIG), "--out", str(tmp_path),
                 "--noise", "realistic", "--tire", "compact_205_60r15", "--seed", "4"]) == 0
    out = capsys.readouterr().out
    assert "noise realistic, tyre compact_205_60r15, seed 4" in out
    assert (tmp_path / "lane_change_20.log").is_file()
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "lane_change_20", "--config", str(CONFIG), "--out", str(tmp_path),
              "--noise", "loud"])
    assert exc.value.code == 2
    assert "--noise: invalid choice: 'loud'" in capsys.readouterr().err
