"""Vehicle and tuning parameters: frozen, typed dataclasses, SI units, ISO 8855 axes.

Standard library only, so that the estimator core can take them without pulling in the
YAML loader; :mod:`tireforce.config` reads and validates them from files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

GRAVITY_MPS2 = 9.80665
"""Standard gravity [m/s^2] (ISO 80000-3)."""
DEFAULT_MAX_STEERING_WHEEL_ANGLE_RAD = 4.0 * math.pi
"""|steering-wheel angle| limit when the vehicle file gives none: two turns, beyond the
lock of passenger cars (about 1.5 turns)."""


@dataclass(frozen=True)
class WheelValues:
    """One value per wheel: fl = 1 (front left), fr = 2, rl = 3, rr = 4."""

    fl: float
    fr: float
    rl: float
    rr: float


@dataclass(frozen=True)
class EngineDrive:
    """Combustion-engine torque source: wheel torque = engine torque x ratio x split."""

    gear_ratios: tuple[float, ...]
    """Total ratio engine -> front wheels (gearbox x final drive) per gear, gear 1 first."""
    split_left: float
    """Share of the axle torque that goes to the front left wheel (0.5 = open differential)."""

    @property
    def split_right(self) -> float:
        return 1.0 - self.split_left


@dataclass(frozen=True)
class DriveLayout:
    layout: str
    """Only ``front_wheel_drive`` (the paper's case): wheels 1 and 2 driven."""
    torque_source: str
    """``measured``: a torque per front wheel (torque hub or e-motor); ``engine``: engine torque."""
    torque_delay_s: float
    """How much the torque signal leads the other signals; the estimator delays it by this."""
    engine: EngineDrive | None
    """Present exactly when ``torque_source`` is ``engine``."""


@dataclass(frozen=True)
class VehicleParams:
    """Table 1 of the paper, SI units, ISO 8855 axes."""

    name: str
    mass_kg: float
    yaw_inertia_kgm2: float
    cog_to_front_axle_m: float
    """lf: CoG to front axle."""
    wheelbase_m: float
    """L."""
    track_front_m: float
    """s_f."""
    track_rear_m: float
    """s_r."""
    drag_area_m2: float
    """CdA: drag coefficient times frontal area."""
    air_density_kgpm3: float
    wheel_inertia_kgm2: float
    """Iw, of one front wheel with its share of the driveline."""
    rolling_radius_m: WheelValues
    """Re per wheel (effective rolling radius)."""
    rolling_resistance_offset_m: float
    """e: offset of the normal force ahead of the wheel centre (rolling resistance arm)."""
    roll_stiffness_front_nmprad: float
    roll_stiffness_rear_nmprad: float
    roll_centre_height_front_m: float
    roll_centre_height_rear_m: float
    cog_height_m: float
    """h."""
    cog_above_roll_axis_m: float
    """h': given, or derived as h minus the roll axis height under the CoG."""
    steering_ratio: float
    """n_st: steering-wheel angle / road-wheel angle."""
    drive: DriveLayout
    max_steering_wheel_angle_rad: float = DEFAULT_MAX_STEERING_WHEEL_ANGLE_RAD
    """Plausibility limit of |steering-wheel angle| (optional key): a larger reading is no
    steering angle this car can have and counts as a missing steering input. Full lock
    plus a margin for the sensor's offset."""

    @property
    def cog_to_rear_axle_m(self) -> float:
        """lr = L - lf."""
        return self.wheelbase_m - self.cog_to_front_axle_m


@dataclass(frozen=True)
class RlsTuning:
    """Tuning of one recursive-least-squares estimator."""

    forgetting_factor: float
    """lambda in (0, 1]; the effective memory is about 1 / (1 - lambda) samples."""
    row_weights: tuple[float, ...]
    """Weight of each measurement row, 1 / sigma^2 of that row's noise."""
    initial_std: tuple[float, ...]
    """Initial standard deviation of each parameter: P0 = diag(initial_std^2)."""
    covariance_trace_min: float
    """Lower bound of trace(P): P is scaled up to it (keeps the estimator alert)."""
    covariance_trace_max: float
    """Upper bound of trace(P): P is scaled down to it (no wind-up without excitation)."""


@dataclass(frozen=True)
class ModeTuning:
    """Switching between the straight-driving and the combined estimator."""

    steer_threshold_rad: float
    """|steering-wheel angle| above this counts as steering."""
    ay_threshold_mps2: float
    """|roll-corrected ay| above this counts as lateral excitation (banked roads)."""
    straight_hold_s: float
    """Excitation absent this long -> switch to straight driving."""
    combined_hold_s: float
    """Excitation present this long -> switch to combined."""
    overlap_s: float
    """Both estimators run this long after a switch; the output blends linearly."""


@dataclass(frozen=True)
class StdCalibration:
    """The published standard deviation of one output group from the raw one:
    ``std_pub = sqrt((std_scale * std_raw)^2 + std_floor_n^2)`` (see :class:`ConfidenceTuning`)."""

    std_scale: float = 1.0
    """a > 0: multiplies the RLS std (the measurement noise the row weights describe, with
    the residual variance s2 shared by the rows)."""
    std_floor_n: float = 0.0
    """b >= 0 [N], added in quadrature: the error the RLS covariance does not see (model
    error, bias, lag), taken as independent of the noise and of constant size."""
    straight_std_n: float | None = None
    """FyF, FyR only [N]: the std of straight driving's assumed FyF = FyR = 0 (the size of
    the true axle force there), published as it is in straight mode (no scale, no floor: no
    RLS has weight there), in place of the bound derived from ``modes.ay_threshold_mps2``.
    None: that bound (the other groups have no such term)."""


@dataclass(frozen=True)
class ConfidenceTuning:
    """Calibration of the published standard deviations (issue 8), per output group: Fx1
    and Fx2 share ``fx_front``. ``enabled`` False: the raw RLS stds, as without this
    section."""

    enabled: bool = False
    fx_front: StdCalibration = StdCalibration()
    fy_front: StdCalibration = StdCalibration()
    fy_rear: StdCalibration = StdCalibration()
    fx_rear: StdCalibration = StdCalibration()


CONFIDENCE_GROUPS: tuple[str, ...] = ("fx_front", "fy_front", "fy_rear", "fx_rear")
"""The output groups of :class:`ConfidenceTuning`, in the order of the outputs."""

CONFIDENCE_GROUP_COLUMNS: dict[str, tuple[str, ...]] = {
    "fx_front": ("fx_fl", "fx_fr"),
    "fy_front": ("fy_front",),
    "fy_rear": ("fy_rear",),
    "fx_rear": ("fx_rear",),
}
"""Output group -> the force columns (replay CSV names) whose std it calibrates."""


@dataclass(frozen=True)
class TuningParams:
    sample_rate_hz: float
    warmup_s: float
    """An RLS estimate is flagged valid only after this long of updates since its start."""
    wheel_force_rls: RlsTuning
    straight_rls: RlsTuning
    combined_rls: RlsTuning
    modes: ModeTuning
    confidence: ConfidenceTuning = ConfidenceTuning()
    """Calibration of the published stds; a tuning file without ``confidence:`` publishes
    the raw RLS stds."""

    @property
    def sample_time_s(self) -> float:
        return 1.0 / self.sample_rate_hz


@dataclass(frozen=True)
class TireforceConfig:
    """The top-level configuration: what the CLI's ``--config`` names."""

    path: Path
    vehicle_path: Path
    tuning_path: Path
    vehicle: VehicleParams
    tuning: TuningParams
    profile_path: Path | None = None
    """The signal profile (CAN layer), when the file names one."""
    estimates_dbc_path: Path | None = None
    """The DBC of the estimate frames tireforce sends, when the file names one."""
    bus: BusParams | None = None
    """The bus of ``tireforce run``, when the file has a ``bus:`` section."""


BusOption = str | int | float | bool
"""An interface-specific option's value (a YAML scalar)."""


@dataclass(frozen=True)
class BusParams:
    """The python-can bus of the live daemon, given explicitly (never from ``can.conf``)."""

    interface: str
    """A python-can interface name: ``socketcan`` in a car, ``virtual`` or
    ``udp_multicast`` in tests and on a bench."""
    channel: str
    """The interface's channel: ``can0``, ``vcan0``, a multicast group, a virtual name."""
    bitrate_bps: int | None = None
    """Passed only when given (SocketCAN takes the bitrate set on the link, not this)."""
    options: tuple[tuple[str, BusOption], ...] = ()
    """Further keyword arguments of the interface, as (name, value) pairs, passed unchanged."""
