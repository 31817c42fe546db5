"""The reference vehicle simulator: tire model, vehicle dynamics, sensors, frames, the CLI."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import cantools
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import CONFIG, REPO
from tireforce.cli import main
from tireforce.config import ConfigError, load_config
from tireforce.estimator.vertical import VerticalLoads
from tireforce.logs import iter_candump
from tireforce.params import GRAVITY_MPS2
from tireforce.replay import CSV_COLUMNS, load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import LIBRARY, SCENARIOS, simulate
from tireforce.sim.model import PHI, Forces, Inputs, SimVehicleParams, VehicleModel
from tireforce.sim.powertrain import GEAR_RATIOS, Powertrain, PowertrainParams
from tireforce.sim.run import run_dynamics
from tireforce.sim.scenarios import Knots, Scenario
from tireforce.sim.sensors import CHASSIS_LATENCY_S
from tireforce.sim.tire import TireParams, tire_forces

TIRE = TireParams()
ENGINE_CONFIG = REPO / "config" / "tireforce_engine.yaml"


# --- the tire ---------------------------------------------------------------------------

def test_tire_small_slip_gives_the_stiffnesses() -> None:
    fz0 = TIRE.nominal_load_n
    k_alpha = TIRE.k_alpha * fz0 * math.sin(2.0 * math.atan(1.0 / TIRE.k_alpha_load))
    fx, fy = tire_forces(TIRE, fz0, 0.0, 1e-5, 1.0)
    assert fy == pytest.approx(-k_alpha * 1e-5, rel=1e-6)  # Fy = -K_alpha alpha, opposing
    assert fx == 0.0
    fx, fy = tire_forces(TIRE, fz0, 1e-5, 0.0, 1.0)
    assert fx == pytest.approx(TIRE.k_kappa * fz0 * 1e-5, rel=1e-6)
    assert fy == 0.0
    assert tire_forces(TIRE, 0.0, 0.1, 0.1, 1.0) == (0.0, 0.0)  # lifted wheel
    assert tire_forces(TIRE, -100.0, 0.1, 0.1, 1.0) == (0.0, 0.0)


def test_tire_peak_is_the_load_dependent_friction() -> None:
    for fz in (2000.0, 4000.0, 8000.0):
        mu = 1.0 + TIRE.mu_load_sensitivity * (fz - TIRE.nominal_load_n) / TIRE.nominal_load_n
        peak_y = max(abs(tire_forces(TIRE, fz, 0.0, a, 1.0)[1]) for a in np.linspace(0, 0.5, 501))
        peak_x = max(tire_forces(TIRE, fz, k, 0.0, 1.0)[0] for k in np.linspace(0, 0.5, 501))
        assert peak_y == pytest.approx(mu * fz, rel=1e-3)
        assert peak_x == pytest.approx(mu * fz, rel=1e-3)
    # a loaded tire grips less per newton: load transfer costs grip
    assert TIRE.mu_load_sensitivity < 0
    low_mu = max(abs(tire_forces(TIRE, 4000.0, 0.0, a, 0.35)[1]) for a in np.linspace(0, 0.5, 501))
    assert low_mu == pytest.approx(0.35 * 4000.0, rel=1e-3)


@settings(max_examples=300, deadline=None)
@given(fz=st.floats(200.0, 12000.0), kappa=st.floats(-1.0, 1.0), alpha=st.floats(-0.8, 0.8),
       mu=st.floats(0.1, 1.3))
def test_tire_forces_are_bounded_odd_and_reduced_by_combined_slip(
        fz: float, kappa: float, alpha: float, mu: float) -> None:
    fx, fy = tire_forces(TIRE, fz, kappa, alpha, mu)
    d = mu * (1.0 + TIRE.mu_load_sensitivity * (fz - TIRE.nominal_load_n)
              / TIRE.nominal_load_n) * fz
    assert abs(fx) <= d * (1 + 1e-12) and abs(fy) <= d * (1 + 1e-12)
    assert tire_forces(TIRE, fz, -kappa, -alpha, mu) == pytest.approx((-fx, -fy), abs=1e-9)
    assert math.copysign(1.0, fy) == -math.copysign(1.0, alpha) or fy == 0.0
    fx_pure = tire_forces(TIRE, fz, kappa, 0.0, mu)[0]
    fy_pure = tire_forces(TIRE, fz, 0.0, alpha, mu)[1]
    assert abs(fx) <= abs(fx_pure) + 1e-9 and abs(fy) <= abs(fy_pure) + 1e-9


# --- the vehicle model ------------------------------------------------------------------

@pytest.fixture(scope="module")
def config():  # type: ignore[no-untyped-def]
    return load_config(CONFIG)


def _settle(model: VehicleModel, s: list[float], u: Inputs, seconds: float,
            dt: float = 1e-3) -> tuple[list[float], Forces]:
    out = Forces()
    for _ in range(round(seconds / dt)):
        s = model.step(s, u, dt, out)
    return s, out


def test_steady_cornering_matches_the_papers_steady_state(config) -> None:  # type: ignore[no-untyped-def]
    """In steady state the simulator's roll and load transfer are eq. 1-3's."""
    v = config.vehicle
    model = VehicleModel(v, SimVehicleParams())
    s = model.initial_state(20.0)
    # hold speed with a drive torque that balances drag and rolling resistance, roughly
    u = Inputs(road_wheel_angle_rad=math.radians(1.5), axle_torque_nm=150.0)
    s, out = _settle(model, s, u, 6.0)
    f_x, f_y, f_z = out.specific_force
    assert f_z == pytest.approx(GRAVITY_MPS2)
    assert sum(out.fz) == pytest.approx(v.mass_kg * GRAVITY_MPS2, rel=1e-9)
    c = v.roll_stiffness_front_nmprad + v.roll_stiffness_rear_nmprad
    hp = v.cog_above_roll_axis_m
    # c phi = m h' (f_y cos phi + g sin phi)
    phi = s[PHI]
    assert c * phi == pytest.approx(v.mass_kg * hp * (f_y * math.cos(phi) + GRAVITY_MPS2
                                                      * math.sin(phi)), rel=1e-3)
    loads = VerticalLoads(v)
    loads.update(f_x, f_y)
    for got, want in zip(out.fz, (loads.fz1, loads.fz2, loads.fz3, loads.fz4), strict=True):
        # eq. 1-3 assume FyF / FyR = lr / lf; the simulator's axle forces split by the tires
        assert got == pytest.approx(want, rel=0.02)
    assert f_y > 2.0  # a real corner (0.2 g and more)


def test_gravity_of_bank_and_grade_enters_the_balances(config) -> None:  # type: ignore[no-untyped-def]
    """Rolling straight on a road banked left side up and going uphill, before any side
    force has built up: gravity pulls the car right and back, and the specific force (what
    the accelerometers read) is the tire forces per mass, without the gravity."""
    v = config.vehicle
    model = VehicleModel(v, SimVehicleParams())
    s = model.initial_state(10.0)
    bank, grade = math.radians(5.0), math.radians(3.0)
    u = Inputs(bank_rad=bank, grade_rad=grade)
    out = Forces()
    d = model.derivative(s, u, out)
    f_x, f_y, f_z = out.specific_force
    g = GRAVITY_MPS2
    assert f_z == pytest.approx(g * math.cos(bank) * math.cos(grade))
    assert sum(out.fy_w) == 0.0  # no slip yet
    assert f_y == 0.0
    assert d[1] == pytest.approx(-g * math.sin(bank) * math.cos(grade))  # vy' (r = 0)
    drag = 0.5 * v.air_density_kgpm3 * v.drag_area_m2 * 100.0
    assert f_x == pytest.approx((sum(out.fx_w) - drag) / v.mass_kg)
    assert d[0] == pytest.approx(f_x - g * math.sin(grade))  # vx'


def test_halving_the_step_changes_the_forces_by_under_a_tenth_of_a_percent(config) -> None:  # type: ignore[no-untyped-def]
    """The RK4 step: the damped sine's forces at 1 ms and at 0.5 ms."""
    sc = dataclasses.replace(LIBRARY["damped_sine"], duration_s=6.0)
    a = run_dynamics(sc, config.vehicle, SimVehicleParams(), PowertrainParams(), 1e-3)
    b = run_dynamics(sc, config.vehicle, SimVehicleParams(), PowertrainParams(), 5e-4)
    for key in ("fy_w1", "fy_w2", "fy_w3", "fy_w4", "fx_w1", "fx_w2", "fz1", "fz4"):
        coarse = a.data[key]
        fine = b.data[key][::2]
        scale = np.max(np.abs(fine))
        assert np.max(np.abs(coarse - fine)) < 1e-3 * scale, key


def test_powertrain_overshoots_in_a_tip_in_and_agrees_in_steady_state() -> None:
    pt = Powertrain(PowertrainParams(), 30.0)
    pt.settle(20.0)
    worst = 0.0
    for k in range(1500):
        pt.update(1e-3, 200.0, 30.0)
        if k < 500:
            worst = max(worst, pt.reported_torque_nm - pt.delivered_nm)
    assert worst > 0.1 * 180.0  # the estimate overshoots the delivered torque
    assert pt.reported_torque_nm == pytest.approx(pt.delivered_nm, rel=2e-3)
    assert pt.delivered_nm == pytest.approx(200.0, rel=1e-3)


def test_gearbox_shifts_up_with_speed_and_cuts_the_torque() -> None:
    pt = Powertrain(PowertrainParams(), 20.0)
    first = pt.gear
    cut = 1.0
    pt.settle(100.0)
    for k in range(5000):
        pt.update(1e-3, 100.0, 20.0 + k * 0.02)  # wheel speed rising
        cut = min(cut, pt.delivered_nm / 100.0)
    assert pt.gear > first
    assert cut < 0.05  # torque cut during the shift


def test_engine_vehicle_file_has_the_simulators_gear_ratios() -> None:
    cfg = load_config(ENGINE_CONFIG)
    assert cfg.vehicle.drive.engine is not None
    assert cfg.vehicle.drive.engine.gear_ratios == GEAR_RATIOS


# --- scenarios, sensors and frames ------------------------------------------------------

@pytest.fixture(scope="module")
def lane_change(config):  # type: ignore[no-untyped-def]
    return simulate("lane_change", config, seed=3)


def test_every_scenario_is_documented_and_runs(config) -> None:  # type: ignore[no-untyped-def]
    assert set(SCENARIOS) >= {"steady_circle", "lane_change", "straight_acceleration",
                              "damped_sine", "banked_corner", "cruise_free_rolling",
                              "low_mu_lane_change", "mixed_drive"}
    for name, sc in LIBRARY.items():
        assert sc.description and SCENARIOS[name] == sc.description
        short = dataclasses.replace(sc, duration_s=min(sc.duration_s, 3.0))
        rec = run_dynamics(short, config.vehicle, SimVehicleParams(), PowertrainParams())
        assert all(np.all(np.isfinite(x)) for x in rec.data.values()), name
    assert LIBRARY["mixed_drive"].duration_s >= 120.0  # several minutes
    assert LIBRARY["low_mu_lane_change"].mu < 0.5


def test_frames_decode_to_the_simulated_values(config, lane_change) -> None:  # type: ignore[no-untyped-def]
    """Without noise, each frame decodes (cantools) to the record's value at its
    measurement time, within the DBC's resolution; each message at its own rate."""
    r = simulate("lane_change", config, seed=3, noise="none")
    db = cantools.database.load_file(REPO / "dbc" / "tireforce_inputs.dbc")
    d = r.record.data
    periods: dict[str, list[float]] = {}
    for t, fid, flags, data, channel in r.frames:
        assert flags == 0 and channel == "can0"
        msg = db.get_message_by_frame_id(fid)
        periods.setdefault(msg.name, []).append(t)
        values = msg.decode(data, decode_choices=False)

        def near(got: float, series: np.ndarray, i: int, tol: float) -> bool:
            """Within ``tol`` of the record at i or a neighbour (a timestamp rounded to
            1 us can land in the next 1 ms sample)."""
            return any(abs(got - series[j]) <= tol for j in (i - 1, i, i + 1))

        if msg.name == "IMU_DATA":
            i = int((t - CHASSIS_LATENCY_S) / 1e-3)
            assert near(values["YAW_RATE"], np.degrees(d["r"]), i, 0.0026)
        elif msg.name == "DRIVE_TORQUE":  # leads: measured at its own bus time
            i = int(t / 1e-3)
            assert near(values["TORQUE_FL"], d["torque_fl"], i, 0.126)
        elif msg.name == "WHEEL_SPEEDS":
            i = int((t - CHASSIS_LATENCY_S) / 1e-3)
            want = d["w3"] * config.vehicle.rolling_radius_m.rl * 3.6
            assert near(values["WHEEL_SPEED_RL"], want, i, 0.0051)
        elif msg.name == "STEERING":
            i = int((t - CHASSIS_LATENCY_S) / 1e-3)
            assert near(values["STEER_ANGLE"], np.degrees(d["steering_wheel_rad"]), i, 0.051)
    for name, times in periods.items():
        cycle = db.get_message_by_name(name).cycle_time / 1000.0
        assert np.median(np.diff(times)) == pytest.approx(cycle, abs=1e-4), name
    assert [f[0] for f in r.frames] == sorted(f[0] for f in r.frames)


def test_frames_pass_every_check_of_the_reference_profile(config, lane_change) -> None:  # type: ignore[no-untyped-def]
    """Counters, CRC-8 checksums, lengths and ranges: the decoder rejects nothing."""
    result = replay_log(config, load_replay_profile(config), load_estimates_db(config),
                        Path("lane_change.log"), None, frames=iter(lane_change.frames))
    for name, counts in result.by_message.items():
        if name != "(not in the profile)":
            assert set(counts) == {"used"}, (name, counts)
    assert result.steps >= 990


def test_deterministic_for_a_seed(config) -> None:  # type: ignore[no-untyped-def]
    sc = "banked_corner"
    a, b, c = (simulate(sc, config, seed=s) for s in (5, 5, 6))
    assert a.frames == b.frames
    assert a.frames != c.frames
    assert np.array_equal(a.truth["fy_front"], c.truth["fy_front"])  # noise only


def test_accelerometers_see_gravity_through_roll_and_bank(config) -> None:  # type: ignore[no-untyped-def]
    """On the banked bend the tires push left while the car turns right (Fig. 9): the
    body-fixed ay reads the tire force per mass, roll-lean included."""
    r = simulate("banked_corner", config, seed=1, noise="none")
    d = r.record.data
    mid = slice(8000, 10000)  # bend and bank held
    assert np.all(d["r"][mid] < 0.0)  # turning right
    assert np.all(d["steering_wheel_rad"][mid] > 0.0)  # steering left
    fy_tires = (d["fy_w1"] + d["fy_w2"] + d["fy_w3"] + d["fy_w4"])[mid] / config.vehicle.mass_kg
    assert np.allclose(d["f_y"][mid], fy_tires, atol=0.02)
    assert np.all(fy_tires > 1.0)


def test_truth_is_on_the_chassis_time_base(config, lane_change) -> None:  # type: ignore[no-untyped-def]
    r = lane_change
    assert r.truth_t_s[0] == pytest.approx(CHASSIS_LATENCY_S)
    assert np.allclose(np.diff(r.truth_t_s), 0.01)
    assert r.truth["fy_front"] == pytest.approx(
        r.record.data["fy_w1"][::10] + r.record.data["fy_w2"][::10])


def test_simulator_drives_another_car_through_its_profile() -> None:
    """The RAV4's profile (its own DBC, Toyota's checksum in a byte the DBC does not
    declare): every frame of the drive is taken by its replay (the real cars of
    tests/test_real_cars.py have the rest)."""
    config = load_config(REPO / "config" / "toyota_rav4.yaml")
    sim = simulate("lane_change", config, 0)
    profile = load_replay_profile(config)
    result = replay_log(config, profile, load_estimates_db(config), Path("rav4.log"),
                        frames=iter(sim.frames))
    assert result.error is None and result.steps > 900
    assert {f[4] for f in sim.frames} == {"can0"}
    for message, counts in result.by_message.items():
        assert {k: v for k, v in counts.items() if v and k != "used"} == {}, message


def test_simulator_refuses_an_input_it_has_no_truth_for(tmp_path: Path) -> None:
    profile = (REPO / "config" / "profiles" / "tesla_model3_rwd.yaml").read_text().replace(
        "../../dbc/", f"{REPO}/dbc/").replace("  ID118DriveSystemStatus:", (
            "  ESP_brakeTorque: {bus: chassis}\n  ID118DriveSystemStatus:")) + (
        "  brake_torque_fl_nm: {signal: ESP_brakeTorque.ESP_brakeTorqueFrL, unit: Nm, "
        "sign: 1, timeout_s: 0.05}\n")
    (tmp_path / "p.yaml").write_text(profile)
    top = (REPO / "config" / "tesla_model3_rwd.yaml").read_text().replace(
        "vehicles/", f"{REPO}/config/vehicles/").replace("tuning/", f"{REPO}/config/tuning/")
    top = top.replace("profiles/tesla_model3_rwd.yaml", str(tmp_path / "p.yaml")).replace(
        "../dbc/", f"{REPO}/dbc/")
    (tmp_path / "t.yaml").write_text(top)
    with pytest.raises(ConfigError, match=r"brake_torque_fl_nm.*no truth"):
        simulate("lane_change", load_config(tmp_path / "t.yaml"))


def test_an_open_loop_scenario_needs_a_pedal(config) -> None:  # type: ignore[no-untyped-def]
    bad = Scenario(name="x", description="x", paper="", duration_s=1.0, initial_speed_mps=10.0)
    with pytest.raises(ValueError, match="neither"):
        run_dynamics(bad, config.vehicle, SimVehicleParams(), PowertrainParams())
    ok = Scenario(name="y", description="y", paper="", duration_s=1.0, initial_speed_mps=10.0,
                  speed_mps=Knots(((0.0, 10.0),)))
    rec = run_dynamics(ok, config.vehicle, SimVehicleParams(), PowertrainParams())
    assert rec.data["vx"][-1] == pytest.approx(10.0, abs=0.05)  # the speed controller holds it


def test_cli_simulate_writes_a_log_that_replays_and_the_truth(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "lane_change", "--config", str(CONFIG), "--out",
                 str(tmp_path / "out"), "--seed", "2"]) == 0
    log = tmp_path / "out" / "lane_change.log"
    truth = tmp_path / "out" / "lane_change.truth.csv"
    assert str(log) in capsys.readouterr().out
    frames = list(iter_candump(log, lambda b: pytest.fail(str(b))))
    again = simulate("lane_change", load_config(CONFIG), seed=2)
    assert [(round(f[0], 6), f[1], f[3]) for f in frames] == [
        (f[0], f[1], f[3]) for f in again.frames]
    rows = list(csv.reader(truth.open()))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) - 1 == len(again.truth_t_s)
    assert float(rows[50][CSV_COLUMNS.index("fy_front")]) == pytest.approx(
        again.truth["fy_front"][49], abs=1e-3)
    # the replay reads it like any log
    assert main(["replay", str(log), "--config", str(CONFIG)]) == 0
    assert main(["simulate", "no_such", "--config", str(CONFIG), "--out", str(tmp_path)]) == 2


def test_hub_torques_see_the_driveline_inertia_the_engine_estimate_does_not(config) -> None:  # type: ignore[no-untyped-def]
    """Accelerating, the hubs get engine torque x ratio less I_e ratio^2 dw/dt: what the
    engine reports (its own torque) overstates the wheel torque by that much."""
    r = simulate("straight_acceleration", config, seed=0, noise="none")
    d = r.record.data
    pt = PowertrainParams()
    i = int(4.0 / 1e-3)  # mid tip-in, steady acceleration
    ratio = pt.gear_ratios[int(d["gear"][i]) - 1]
    dw = (d["w1"][i + 1] - d["w1"][i - 1]) / 2e-3
    hubs = d["torque_fl"][i] + d["torque_fr"][i]
    expected = d["engine_delivered"][i] * ratio - pt.engine_inertia_kgm2 * ratio**2 * dw
    assert hubs == pytest.approx(expected, rel=2e-3)
    assert d["engine_delivered"][i] * ratio - hubs > 25.0  # 3 % of it in 3rd gear


def test_free_rolling_in_neutral_and_cruising_in_top_gear(config) -> None:  # type: ignore[no-untyped-def]
    r = simulate("cruise_free_rolling", config, seed=0, noise="none")
    d = r.record.data
    assert set(d["gear"][:7000]) == {len(GEAR_RATIOS)}  # light load: top gear
    assert set(d["gear"][9000:]) == {0}  # neutral reads 0
    assert np.all(d["torque_fl"][9000:] == 0.0)
    assert np.all(np.diff(d["vx"][9000:]) < 0.0)  # rolling out
