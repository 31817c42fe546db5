"""Zero excitation for a long time (issue 7, faults): the estimator core, driven directly
with synthesised inputs that are exactly consistent with its model (``tireforce.synthetic``).

The long run: half of ``--zero-excitation-steps`` standing still (every input zero, brakes
released: the RLS keep updating on rows that carry no information), 10 s of straight
acceleration from 0 to 25 m/s, the other half straight cruise at 25 m/s (hours of simulated
time in the long run), then a lateral manoeuvre: turn-in into a left circle of R = 150 m
(0.42 g) over 1 s, held for 3 s. The same manoeuvre is also run on a fresh estimator.

Checked: every estimate and standard deviation finite at every sampled step, trace(P) of
every RLS within its configured bounds (sampled every 1000 steps and at every step of the
manoeuvre); and the manoeuvre tracked as quickly as after a fresh start, within 10 %.

"Tracked": the tracking time is the time from the turn-in (the first sample where the true
FyF exceeds 5 % of its peak) to the first step from which, to the end of the manoeuvre,
FyF is flagged valid and within 2 % of the true FyF's peak of the truth. The same for FyR.

Long run (prints the steps, the largest trace(P) per RLS and the tracking times)::

    nice .venv/bin/python -m pytest tests/test_zero_excitation.py \
        --zero-excitation-steps 10000000 -s -q
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pytest

from conftest import with_method
from tireforce.config import TireforceConfig
from tireforce.estimator import Estimator, EstimatorInputs, EstimatorOutputs
from tireforce.estimator.kalman import KalmanPlanar
from tireforce.estimator.outputs import VALID_FY_AXLE
from tireforce.sim.scenarios import smooth
from tireforce.synthetic import Manoeuvre, SyntheticRun, straight_acceleration, synthesize

SPEED_MPS = 25.0
RADIUS_M = 150.0
TRACK_TOLERANCE = 0.02
"""Of the true force's peak."""
CHECKED = ("fx_fl_n", "fx_fr_n", "fy_front_n", "fy_rear_n", "fx_rear_n", "fz_fl_n", "fz_fr_n",
           "fz_rl_n", "fz_rr_n", "fy_fl_n", "fy_fr_n", "std_fx_fl_n", "std_fx_fr_n",
           "std_fy_front_n", "std_fy_rear_n", "std_fx_rear_n")


def manoeuvre() -> Manoeuvre:
    return Manoeuvre(
        name="turn_in", description=f"turn-in into R = {RADIUS_M:g} m at {SPEED_MPS:g} m/s",
        duration_s=5.0, speed_mps=lambda t: SPEED_MPS, accel_mps2=lambda t: 0.0,
        curvature_pm=lambda t: smooth(t, 1.0, 2.0) / RADIUS_M)


@dataclass
class Traces:
    """Largest trace(P) seen per RLS, and the bounds."""

    peak: dict[str, float] = field(default_factory=dict)
    low: dict[str, float] = field(default_factory=dict)
    samples: int = 0


def rls_of(est: Estimator) -> dict[str, tuple[float, float, float]]:
    """trace(P), lower and upper bound of every RLS (the kalman method's filters have
    fixed gains: its one RLS is the tyre model's fit)."""
    if isinstance(est.planar, KalmanPlanar):
        m = est.planar.model
        return {"yaw_model": (m.p00 + m.p11 + m.p22, m.trace_min, m.trace_max)}
    c = est.planar.combined
    out = {"combined": (c.p00 + c.p11 + c.p22, c.trace_min, c.trace_max)}
    for name, r in (("straight", est.planar.straight), ("wheel_fl", est.wheels.rls_fl),
                    ("wheel_fr", est.wheels.rls_fr)):
        out[name] = (r.p, r.trace_min, r.trace_max)
    return out


def sample(est: Estimator, out: EstimatorOutputs, traces: Traces) -> None:
    for name in CHECKED:
        value = getattr(out, name)
        assert math.isfinite(value), f"{name} = {value} at step {est.steps}"
    for name, (tr, lo, hi) in rls_of(est).items():
        assert lo * (1 - 1e-9) <= tr <= hi * (1 + 1e-9), f"{name}: trace {tr} not in [{lo}, {hi}]"
        traces.peak[name] = max(traces.peak.get(name, 0.0), tr)
        traces.low[name] = min(traces.low.get(name, math.inf), tr)
    traces.samples += 1


def run_manoeuvre(est: Estimator, run: SyntheticRun, t0: float, traces: Traces,
                  ) -> dict[str, np.ndarray]:
    inp = EstimatorInputs()
    out = EstimatorOutputs()
    dt = 1.0 / est.tuning.sample_rate_hz
    rows = []
    for k in range(len(run.t_s)):
        run.fill(k, inp)
        est.step(t0 + k * dt, inp, out)
        sample(est, out, traces)
        rows.append((out.fy_front_n, out.fy_rear_n, out.valid))
    a = np.array(rows)
    return {"fy_front": a[:, 0], "fy_rear": a[:, 1], "valid": a[:, 2].astype(int)}


def tracking_time_s(run: SyntheticRun, est: dict[str, np.ndarray], force: str) -> float:
    """The definition of the module docstring; inf if never tracked."""
    truth = run.truth[force]
    peak = float(np.max(np.abs(truth)))
    onset = int(np.argmax(np.abs(truth) > 0.05 * peak))
    ok = (np.abs(est[force] - truth) <= TRACK_TOLERANCE * peak) & (
        est["valid"] & VALID_FY_AXLE > 0)
    bad = np.nonzero(~ok[onset:])[0]
    if len(bad) == 0:
        return 0.0
    first_good = onset + int(bad[-1]) + 1
    if first_good >= len(truth):
        return math.inf
    return float(run.t_s[first_good] - run.t_s[onset])


def zero_excitation(config: TireforceConfig, steps: int, traces: Traces) -> tuple[Estimator,
                                                                                   float]:
    """Standing still, accelerating, cruising: ``steps`` steps of zero excitation in all
    (plus the 10 s acceleration); returns the estimator and the time of its last step."""
    est = Estimator(config.vehicle, config.tuning)
    dt = config.tuning.sample_time_s
    inp = EstimatorInputs()
    out = EstimatorOutputs()
    stand = steps // 2
    inp.yaw_rate_radps = inp.ax_mps2 = inp.ay_mps2 = inp.steering_wheel_angle_rad = 0.0
    inp.wheel_speed_fl_radps = inp.wheel_speed_fr_radps = 0.0
    inp.wheel_speed_rl_radps = inp.wheel_speed_rr_radps = 0.0
    inp.torque_fl_nm = inp.torque_fr_nm = inp.engine_torque_nm = 0.0
    inp.brake_active = False
    step = est.step
    k = 0
    for k in range(stand):  # standing still
        step(k * dt, inp, out)
        if not k % 1000:
            sample(est, out, traces)
    accel = synthesize(config.vehicle, config.tuning.sample_rate_hz,
                       straight_acceleration(0.0, SPEED_MPS / 10.0, 10.0))
    base = stand
    for j in range(len(accel.t_s)):
        accel.fill(j, inp)
        step((base + j) * dt, inp, out)
        sample(est, out, traces)
    base += len(accel.t_s)
    cruise = synthesize(config.vehicle, config.tuning.sample_rate_hz, manoeuvre())
    cruise.fill(0, inp)  # the manoeuvre's first sample: straight at 25 m/s, drag balanced
    for k in range(steps - stand):
        step((base + k) * dt, inp, out)
        if not k % 1000:
            sample(est, out, traces)
    base += steps - stand
    return est, base * dt


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_zero_excitation_then_a_manoeuvre(config: TireforceConfig,
                                          zero_excitation_steps: int, method: str) -> None:
    config = with_method(config, method)
    run = synthesize(config.vehicle, config.tuning.sample_rate_hz, manoeuvre())
    fresh_traces = Traces()
    fresh = run_manoeuvre(Estimator(config.vehicle, config.tuning), run, 0.0, fresh_traces)
    traces = Traces()
    started = time.perf_counter()
    est, t_end = zero_excitation(config, zero_excitation_steps, traces)
    zero_seconds = time.perf_counter() - started
    zero_peak = dict(traces.peak)
    zero_low = dict(traces.low)
    after = run_manoeuvre(est, run, t_end, traces)
    assert est.rls_resets == 0 and est.rls_nonfinite_inputs == 0
    times = {}
    for force in ("fy_front", "fy_rear"):
        t_fresh = tracking_time_s(run, fresh, force)
        t_after = tracking_time_s(run, after, force)
        times[force] = (t_fresh, t_after)
        # (kalman: 0, within 2 % of the peak from the turn-in on)
        assert 0.0 <= t_fresh < 1.0, (force, t_fresh)
        assert abs(t_after - t_fresh) <= max(0.1 * t_fresh, 0.02), (force, t_fresh, t_after)
    if zero_excitation_steps > 1_000_000:  # the documented long run's own output
        print(f"\nzero excitation: {zero_excitation_steps} steps ({t_end / 3600:.2f} h "
              f"simulated; {zero_seconds:.1f} s, {1e6 * zero_seconds / zero_excitation_steps:.2f}"
              f" us/step), {traces.samples} samples of trace(P)")
        for name, peak in zero_peak.items():
            print(f"  {name}: trace(P) in [{zero_low[name]:.6g}, {peak:.6g}] "
                  f"during, bounds [{rls_of(est)[name][1]:.6g}, {rls_of(est)[name][2]:.6g}]")
        for force, (a, b) in times.items():
            print(f"  {force}: tracked {a:.3f} s after the turn-in on a fresh estimator, "
                  f"{b:.3f} s after the zero excitation")
    # Every step ran: the zero-excitation phases, the acceleration and the manoeuvre.
    assert est.steps == zero_excitation_steps + 1001 + len(run.t_s)
    assert traces.samples >= zero_excitation_steps // 1000


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_mode_holds_do_not_depend_on_the_absolute_time(config: TireforceConfig,
                                                       method: str) -> None:
    """The same manoeuvre at t = 0 and after 34 hours and 11.6 days of running: the same
    valid bits and forces at every step (the hold timers once took a step longer when
    the rounding of t - t_since fell just short of the hold)."""
    config = with_method(config, method)
    run = synthesize(config.vehicle, config.tuning.sample_rate_hz, manoeuvre())
    a = run_manoeuvre(Estimator(config.vehicle, config.tuning), run, 0.0, Traces())
    for t0 in (123456.789, 1.0e6 + 0.005, 20010.0):  # the last two failed before
        b = run_manoeuvre(Estimator(config.vehicle, config.tuning), run, t0, Traces())
        assert np.array_equal(a["valid"], b["valid"])
        assert np.allclose(a["fy_front"], b["fy_front"], rtol=0.0, atol=1e-3)
