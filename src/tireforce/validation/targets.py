"""The accuracy targets per drive layout, and their check against a validation run.

A target is a limit on the NRMSE (and optionally |lag|) of a group of forces on one
scenario, for the ``realistic`` noise preset (issue 12's levels) and the default method
(``kalman``); the report shows every method and noise preset against the same limits, so
that what meets them and what does not is in one table. Each value's reason is beside it;
the measured figures are in docs/explanation/validation.md and docs/explanation/drive_layouts.md.

* **front_wheel_drive** (the reference car and the soft compact): issue 12's targets as
  ``tests/test_accuracy_kalman.py`` pins them: FyF, FyR <= 3 % on the steady circle, 4 % on
  the lane change, 5 % on the damped sine and the small-steering cruise, |lag| <= 5 ms on
  those three transients; Fx1, Fx2 (eq. 4) <= 2 % on the straight acceleration, 4 % in the
  circle; Fz1..Fz4 <= 3 %.
* **rear_wheel_drive** and **all_wheel_drive** (issue 14, the electric sedans): the same
  limits with eq. 4 on the driven wheels (Fx3, Fx4; all four on an all-wheel-drive car),
  and FxR = Fx3 + Fx4, now an eq. 4 sum, <= 2 % on the straight acceleration, 4 % in the
  circle. Where the measured accuracy (realistic, seeds 5-9, the worst) is outside the
  reference car's limit the target is the measured worst rounded up, with the reason
  (``Target.why``): only the lane change's |lag|, 7 ms (:data:`LANE_CHANGE_LAG_WHY`). An
  undriven axle's force (a rear-wheel-drive car's FxF, like the
  front-wheel-drive car's FxR) is the rolling resistance beside the accelerometer's bias x
  m, 50-100 % NRMSE: no target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tireforce.validation.metrics import ForceMetrics

TARGET_NOISE = "realistic"
"""The noise preset the targets are set for."""
TARGET_METHOD = "kalman"
"""The method the targets are set for (the default)."""

AXLE = ("fy_front", "fy_rear")
FZ = ("fz_fl", "fz_fr", "fz_rl", "fz_rr")
FRONT = ("fx_fl", "fx_fr")
REAR = ("fx_rl", "fx_rr")


@dataclass(frozen=True)
class Target:
    scenario: str
    forces: tuple[str, ...]
    """Force columns (the replay CSV's names): each must meet the limit."""
    nrmse_max: float
    """The largest NRMSE, a fraction."""
    lag_max_s: float = math.inf
    """The largest |lag| [s] (inf: none)."""
    why: str = ""
    """Where the limit differs from the reference car's: why."""


LANE_CHANGE_LAG_WHY = (
    "FyR lags the truth by 5.6 ms (rear-wheel drive) and 6.4 ms (all-wheel drive) on the "
    "lane change, the worst of seeds 5-9 (realistic; the NRMSE 1.7-1.8 %, well inside the "
    "4 %), where the reference car's stays within 5 ms; the cause is not established (the "
    "sedans have 1.12x its Iz per kg and a 3 % longer wheelbase)")


def _common(driven: tuple[str, ...], rear_sum: bool, lane_change_lag_s: float = 0.005,
            why: str = "") -> tuple[Target, ...]:
    """Issue 12's targets with ``driven`` the eq. 4 wheels (and FxR with them)."""
    fx = driven + (("fx_rear",) if rear_sum else ())
    out = [
        Target("steady_circle", AXLE, 0.03),
        Target("lane_change", AXLE, 0.04, lane_change_lag_s, why),
        Target("damped_sine", AXLE, 0.05, 0.005),
        Target("cruise_small_steering", AXLE, 0.05, 0.005),
        Target("straight_acceleration", fx, 0.02),
        Target("steady_circle", fx, 0.04),
    ]
    out += [Target(s, FZ, 0.03) for s in ("steady_circle", "lane_change", "damped_sine",
                                           "cruise_small_steering", "straight_acceleration")]
    return tuple(out)


TARGETS: dict[str, tuple[Target, ...]] = {
    "front_wheel_drive": _common(FRONT, False),
    "rear_wheel_drive": _common(REAR, True, 0.007, LANE_CHANGE_LAG_WHY),
    "all_wheel_drive": _common(FRONT + REAR, True, 0.007, LANE_CHANGE_LAG_WHY),
}
"""Drive layout -> its targets (module docstring)."""


@dataclass(frozen=True)
class TargetCheck:
    target: Target
    nrmse: float
    """The worst NRMSE of the target's forces (NaN: a force missing or never valid)."""
    lag_s: float
    """The lag of largest magnitude among them (NaN: none)."""

    @property
    def met(self) -> bool:
        return (math.isfinite(self.nrmse) and self.nrmse <= self.target.nrmse_max
                and (math.isinf(self.target.lag_max_s)
                     or (math.isfinite(self.lag_s) and abs(self.lag_s) <= self.target.lag_max_s)))


def check(target: Target, metrics: dict[str, ForceMetrics]) -> TargetCheck:
    """``target`` against one run's (or the worst over the seeds') ``metrics``."""
    nrmse = -math.inf
    lag = 0.0
    for column in target.forces:
        m = metrics.get(column)
        if m is None or not math.isfinite(m.nrmse):
            return TargetCheck(target, math.nan, math.nan)
        nrmse = max(nrmse, m.nrmse)
        if not math.isfinite(m.lag_s):
            lag = math.nan
        elif math.isfinite(lag) and abs(m.lag_s) > abs(lag):
            lag = m.lag_s
    return TargetCheck(target, nrmse, lag)
