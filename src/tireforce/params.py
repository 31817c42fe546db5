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
    """Combustion-engine torque source: wheel torque = engine torque x ratio x axle share x
    split."""

    gear_ratios: tuple[float, ...]
    """Total ratio engine -> driven wheels (gearbox x final drive) per gear, gear 1 first."""
    split_left: float
    """Share of an axle's torque that goes to its left wheel (0.5 = open differential)."""
    front_share: float = 1.0
    """All-wheel drive: the share of the engine's wheel torque on the front axle (the
    centre differential's split; the rest goes to the rear). 1 front-, 0 rear-wheel drive."""

    @property
    def split_right(self) -> float:
        return 1.0 - self.split_left


DRIVE_LAYOUTS: tuple[str, ...] = ("front_wheel_drive", "rear_wheel_drive", "all_wheel_drive")
"""The drive layouts of a vehicle file's ``drive.layout``."""
TORQUE_SOURCES: tuple[str, ...] = ("measured", "axle", "engine")
"""``measured``: one torque per driven wheel (torque hubs, a motor per wheel); ``axle``: one
torque per driven axle (a motor per axle, or a motor's torque on the bus) split left/right by
``split_left``; ``engine``: the engine's torque x the engaged gear's ratio."""


@dataclass(frozen=True)
class DriveLayout:
    layout: str
    """One of :data:`DRIVE_LAYOUTS`: which axles eq. 4 runs on (the driven wheels' torques
    are known); the other axle's force comes from the longitudinal balance (eq. 5)."""
    torque_source: str
    """One of :data:`TORQUE_SOURCES`, for every driven axle."""
    torque_delay_s: float
    """How much the torque signal leads the other signals; the estimator delays it by this."""
    engine: EngineDrive | None
    """Present exactly when ``torque_source`` is ``engine``."""
    split_left: float = 0.5
    """``axle`` source: the share of each axle torque on its left wheel (0.5: open
    differential, equal halves)."""
    front_share: float = 1.0
    """The share of the drive force on the front axle that the degraded mode (no torque)
    assumes: 1 front-, 0 rear-wheel drive; all-wheel drive: the vehicle file's
    ``drive.front_share`` (the engine's ``front_share``; default 0.5)."""

    @property
    def front_driven(self) -> bool:
        """Eq. 4 on wheels 1, 2."""
        return self.layout != "rear_wheel_drive"

    @property
    def rear_driven(self) -> bool:
        """Eq. 4 on wheels 3, 4."""
        return self.layout != "front_wheel_drive"


@dataclass(frozen=True)
class BrakeGains:
    """Friction brakes: torque per wheel per bar of the brake pressure on the bus."""

    gain_front_nmpbar: float
    """Brake torque of one front wheel per bar [Nm/bar]."""
    gain_rear_nmpbar: float
    """Brake torque of one rear wheel per bar [Nm/bar]."""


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
    pitch_stiffness_nmprad: float | None = None
    """k, the body's pitch stiffness, front and rear springs together (optional key): the
    steady-state pitch angle theta = m h f_x / (k - m g h) puts g theta into the measured ax,
    which the online mass removes (about 3 % of m for 1.5 deg/g); None: not corrected."""
    brakes: BrakeGains | None = None
    """The friction brakes' gains (optional section ``brakes:``); None: braking makes eq. 4
    and the planar balance invalid, as in the paper."""
    roll_inertia_kgm2: float | None = None
    """Ixx of the sprung body about the roll axis [kg m^2] (optional key; sedans 450-650):
    with ``roll_damping_nmsprad`` the dynamic roll model ``Ixx phi'' + d phi' + c phi =
    m h' ay_meas`` of the ``kalman`` method; None: :func:`roll_inertia_estimate_kgm2`."""
    rear_wheel_inertia_kgm2: float | None = None
    """Iw of one rear wheel with its share of the driveline (optional key; required when the
    rear axle is driven: eq. 4 on wheels 3, 4). None: a front-wheel-drive car's rear wheels,
    whose inertia the estimator does not use."""
    roll_damping_nmsprad: float | None = None
    """d, the roll damping of the dampers front and rear together [Nm s/rad] (optional key):
    the dynamic roll model's damping (the ``kalman`` method; the paper's RLS uses the
    steady-state roll angle). None: steady-state roll in every method."""

    @property
    def cog_to_rear_axle_m(self) -> float:
        """lr = L - lf."""
        return self.wheelbase_m - self.cog_to_front_axle_m

    @property
    def roll_stiffness_net_nmprad(self) -> float:
        """c_f + c_r - m g h': what holds the body against roll (eq. 1's denominator)."""
        return (self.roll_stiffness_front_nmprad + self.roll_stiffness_rear_nmprad
                - self.mass_kg * GRAVITY_MPS2 * self.cog_above_roll_axis_m)

    @property
    def roll_inertia_used_kgm2(self) -> float:
        """The vehicle file's ``roll_inertia_kgm2``, else :func:`roll_inertia_estimate_kgm2`."""
        if self.roll_inertia_kgm2 is not None:
            return self.roll_inertia_kgm2
        return roll_inertia_estimate_kgm2(self.mass_kg, self.cog_above_roll_axis_m,
                                          0.5 * (self.track_front_m + self.track_rear_m))


def roll_inertia_estimate_kgm2(mass_kg: float, cog_above_roll_axis_m: float,
                               track_m: float) -> float:
    """Ixx about the roll axis when the vehicle file gives none: the body's own inertia
    about its CoG with a radius of gyration of a quarter of the track, plus m h'^2 to move it
    to the roll axis (parallel axes): ``m ((s / 4)^2 + h'^2)``. The reference sedan: 578 kg
    m^2 against the 550 it is given (sedans 450-650)."""
    return mass_kg * ((0.25 * track_m) ** 2 + cog_above_roll_axis_m ** 2)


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
class MassTuning:
    """The online mass estimate (``estimator/mass.py``), the tuning file's ``online_mass``."""

    enabled: bool = False
    """Off: the configured m, lf, Iz throughout (an older tuning file without the section)."""
    forgetting_factor: float = 0.9995
    """Per gated update (100 Hz while it updates): a memory of about 20 s of excitation."""
    row_std_n: float = 100.0
    """sigma of the balance's residual [N]: m x accelerometer noise + eq. 4's Fx noise."""
    initial_std_kg: float = 500.0
    min_speed_mps: float = 3.0
    min_accel_mps2: float = 0.3
    """|f_x| below this is not excitation enough (drag and rolling resistance dominate)."""
    shift_hold_s: float = 0.5
    """No update this long after a gear change (engine torque source)."""
    min_updates: int = 200
    """Updates (2 s of excitation) before the estimate may be used."""
    use_below_std_frac: float = 0.04
    """Used once its standard deviation is below this share of it."""
    accel_bias_std_mps2: float = 0.02
    """The accelerometer's bias (its specification, 1 sigma): the std's bias term."""
    load_from_front_axle_m: float | None = None
    """Where the load the configuration does not know sits, from the front axle [m]; None:
    at the configured CoG (lf and Iz unchanged). lf is not observable (estimator/mass.py)."""


@dataclass(frozen=True)
class BrakeTuning:
    """Whether the friction brakes' torque enters eq. 4 (tuning section ``brakes:``)."""

    use_pressure: bool = True
    """On: while braking, with the vehicle's brake gains and a valid brake pressure, the brake
    torque pressure x gain enters eq. 4 and the outputs stay valid. Off (or no gains, no
    pressure): braking invalidates eq. 4 and the planar balance, as in the paper."""


@dataclass(frozen=True)
class RollingRadiusTuning:
    """Effective rolling radius per axle from the GNSS speed (issue 8;
    :mod:`tireforce.estimator.rolling_radius`). The defaults are those of
    ``config/tuning/default.yaml`` but off: a tuning file without the section runs as before."""

    enabled: bool = False
    """Estimate and use Re; off: the configured radii, ADAPT_RADIUS_* clear."""
    forgetting_factor: float = 0.999
    """lambda per accepted GNSS sample; the memory is about 1 / (1 - lambda) samples."""
    gnss_speed_std_mps: float = 0.05
    """sigma_v of the GNSS speed."""
    wheel_speed_std_radps: float = 0.017
    """sigma_w of one wheel's speed (noise and quantisation)."""
    min_speed_mps: float = 5.0
    """GNSS speed below this: no sample."""
    max_steering_wheel_angle_rad: float = 0.035
    max_yaw_rate_radps: float = 0.02
    max_ay_mps2: float = 0.5
    max_ax_mps2: float = 1.0
    max_front_torque_nm: float = 50.0
    """|T| of each front wheel at most this for a front-axle sample."""
    max_deviation: float = 0.1
    """A sample whose v / (Re_configured w) is further than this from 1 is rejected."""
    hold_s: float = 0.2
    """The gates must have held this long before a sample is taken."""
    min_samples: int = 5
    """An axle's estimate is used only after this many samples..."""
    use_std_max_m: float = 0.001
    """... and once its standard deviation is at most this."""
    front_from_rear: bool = True
    """Until the front's own estimate qualifies, use the rear's x the configured front/rear
    ratio."""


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


METHODS: tuple[str, ...] = ("rls", "kalman")
"""The estimation methods of the planar and front wheel forces (the tuning's ``method:``):
``rls``, the paper's recursive least squares; ``kalman``, the state-space filters of
:mod:`tireforce.estimator.kalman` (:class:`KalmanTuning`)."""


@dataclass(frozen=True)
class KalmanTuning:
    """The ``kalman`` method (tuning section ``kalman:``; absent: these defaults, the shipped
    tuning's). Noise levels are 1 sigma of one sample; each ``*_psd`` is the power spectral
    density of the white noise that drives the last state of a chain of integrators (the
    filters' model of how the signal changes: the larger, the faster it follows and the
    less it smooths). ``*_fast`` applies while the steering moves (the excitation below),
    ``*_slow`` while it does not; the gains blend between the two."""

    lateral_accel_noise_mps2: float = 0.05
    """White noise of the lateral accelerometer."""
    lateral_accel_psd_fast: float = 40.0
    """[(m/s^4)^2 s]: ay as an integrated random walk (its second derivative white)."""
    lateral_accel_psd_slow: float = 0.4
    yaw_rate_noise_radps: float = 0.00175
    """White noise of the yaw-rate sensor (0.1 deg/s)."""
    yaw_psd_fast: float = 40.0
    """[(rad/s^4)^2 s]: the yaw rate as the triple integral of white noise."""
    yaw_psd_slow: float = 0.13
    """While the tyre model (below) is not ready yet."""
    yaw_psd_model: float = 1.3
    """With the tyre model's yaw moment as a second measurement."""
    yaw_model_noise_nm: float = 70.0
    """The tyre model's yaw moment [Nm]: its noise and error, 1 sigma."""
    yaw_model_forgetting_factor: float = 0.999
    """The model's regression (Rls3), per step: a memory of about 10 s."""
    yaw_model_min_speed_mps: float = 5.0
    """Below this the slip-angle difference delta - L r / v is no measurement."""
    yaw_model_min_updates: int = 200
    """Regression steps before the model's moment is used (2 s)."""
    wheel_speed_noise_radps: float = 0.0425
    """White noise of one ABS wheel speed (0.05 km/h at 0.327 m)."""
    wheel_psd: float = 1000.0
    """[(rad/s^4)^2 s]: the wheel speed as the triple integral of white noise."""
    torque_noise_nm: float = 2.0
    """A wheel torque sample's white noise [Nm], for the published std..."""
    torque_noise_fraction: float = 0.02
    """... plus this share of the torque."""
    torque_window_half_width: int = 2
    """The drive torque is averaged over 2 n + 1 samples centred on the time it acts (the
    torque delay leaves that many newer samples in the buffer; fewer where it does not)."""
    steer_rate_full_radps: float = 1.0
    """Steering-wheel rate [rad/s] at which the excitation is 1 (the fast gains)."""
    steer_angle_lowpass_s: float = 0.03
    """The steering-wheel angle is low-passed with this time constant before its rate is
    taken (the sensor's 0.1 deg of noise alone is 10 deg/s of rate a sample)..."""
    steer_rate_lowpass_s: float = 0.05
    """... and |the rate| with this one."""
    excitation_hold_s: float = 0.5
    """The excitation falls back with this time constant after the steering stops."""
    fx_rear_time_constant_s: float = 0.2
    """FxR from the longitudinal balance (eq. 5), smoothed with this time constant."""
    predict_to_step: bool = True
    """Extrapolate each estimate from its measurement's time to the step's (the data's age)."""
    confidence: ConfidenceTuning = ConfidenceTuning()
    """The calibration of this method's published stds (the ``confidence:`` section's form)."""


@dataclass(frozen=True)
class TuningParams:
    sample_rate_hz: float
    warmup_s: float
    """An RLS estimate is flagged valid only after this long of updates since its start."""
    wheel_force_rls: RlsTuning
    straight_rls: RlsTuning
    combined_rls: RlsTuning
    modes: ModeTuning
    online_mass: MassTuning = MassTuning()
    """Online mass (optional section ``online_mass``; absent: off)."""
    brakes: BrakeTuning = BrakeTuning()
    """Optional section: without it, the brake model is on (:class:`BrakeTuning`)."""
    rolling_radius: RollingRadiusTuning = RollingRadiusTuning()
    """Optional section ``rolling_radius``: off when absent."""
    confidence: ConfidenceTuning = ConfidenceTuning()
    """Calibration of the published stds; a tuning file without ``confidence:`` publishes
    the raw RLS stds."""
    method: str = "rls"
    """The estimation method (optional key ``method:``, one of :data:`METHODS`; absent:
    ``rls``, the paper's)."""
    kalman: KalmanTuning = KalmanTuning()
    """The ``kalman`` method's tuning (optional section ``kalman:``)."""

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
    """The bus of ``tireforce run``, when the file has a ``bus:`` section (of one bus)."""
    buses: tuple[tuple[str, BusParams], ...] = ()
    """The buses of ``tireforce run`` by the profile's bus names (``bus: buses:``), for a
    profile with ``buses:``."""
    estimates_bus: str | None = None
    """The bus of :attr:`buses` the estimate frames are sent on (``bus: estimates:``)."""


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
