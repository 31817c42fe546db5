# Estimator tuning, tuned on the simulator's scenarios with its documented sensor noise
# (`tireforce validate`, docs/explanation/validation.md). An RLS with forgetting factor lambda on these
# nearly constant regressors is an exponential smoother of the forces: it lags by
# lambda / (1 - lambda) samples and passes sqrt((1 - lambda) / (1 + lambda)) of the rows'
# noise. Each value below is the one that gave the lowest NRMSE over the scenarios (the
# figures: seed 1, a 0.2 s warm-up; docs/explanation/validation.md has the final ones).
# Row weights are 1 / sigma^2 of each measurement row's noise, so the
# covariance P is in N^2 and the published standard deviations are in N.
sample_rate_hz: 100.0
# An RLS estimate is flagged valid after this long of updates since its start (or a reset).
# 0.1 s = 10 samples: the restarted combined RLS (lambda 0.5) keeps 0.1 % of its prior by
# then. The same accuracy as 0.2 s on the scenarios, with 98 % instead of 96 % of the lane
# change's steps valid (the turn-in is no longer hidden); 0.05 s: 99 %, FyF 5.7 % vs 5.6 %.
warmup_s: 0.1

# The estimation method of the planar and front wheel forces: kalman (the state-space
# filters below, issue 12; docs/explanation/estimator.md) or rls (the paper's recursive least
# squares, the sections wheel_force_rls, straight_rls, combined_rls and modes). kalman is
# the default: on the simulator's realistic sensor noise it has 2-4x lower NRMSE than the
# rls on every transient scenario, both cars and both tyres, and a lag of a few ms instead
# of ~22 (docs/explanation/validation.md).
method: kalman

# The kalman method (estimator/kalman.py). Tuned on the simulator's realistic preset, seeds
# 0-4, both cars (reported on seeds 5-9). Noise levels: 1 sigma of one sample. psd: the
# power spectral density of the white noise that drives a filter's last state (its model
# of how the signal changes): the larger, the faster it follows and the less it smooths.
kalman:
  lateral_accel_noise_mps2: 0.05    # the accelerometer's white noise (data sheets 0.03-0.05)
  lateral_accel_psd_fast: 40.0      # (m/s^4)^2 s: ay follows a lane change without lag...
  lateral_accel_psd_slow: 0.4       # ...and is smoothed 100x more while the steering is still
  yaw_rate_noise_radps: 0.00175     # 0.1 deg/s
  yaw_psd_fast: 40.0                # (rad/s^4)^2 s, the yaw rate alone, while steering moves
  yaw_psd_slow: 0.13                # the yaw rate alone, steering still, the model not ready
  yaw_psd_model: 1.3                # with the tyre model's yaw moment, steering still
  yaw_model_noise_nm: 70.0          # the model's moment: its noise (~35 Nm white) and error
  yaw_model_forgetting_factor: 0.999  # the model's fit: ~10 s of memory at 100 Hz
  yaw_model_min_speed_mps: 5.0      # below, d - L r / v is no slip-angle difference
  yaw_model_min_updates: 200        # 2 s of fit before the model is used
  wheel_speed_noise_radps: 0.0425   # 0.05 km/h at 0.327 m
  wheel_psd: 1000.0                 # (rad/s^4)^2 s
  torque_noise_nm: 2.0              # a torque sample's noise, for the published std...
  torque_noise_fraction: 0.02       # ...plus 2 % of the torque (hub data sheets)
  torque_window_half_width: 2       # the torque averaged over 5 samples centred on its time
  steer_rate_full_radps: 1.0        # steering-wheel rate of full excitation (57 deg/s)
  steer_angle_lowpass_s: 0.03       # the angle low-passed before its rate is taken...
  steer_rate_lowpass_s: 0.05        # ...and |the rate|
  excitation_hold_s: 0.5            # the fast gains fade out over this after the steering stops
  fx_rear_time_constant_s: 0.2      # FxR from eq. 5, smoothed as the rls's straight mode
  predict_to_step: true             # each estimate at the step's time, not its sample's
  # The calibration of this method's published stds, as the rls's confidence: below, fitted
  # on the realistic preset, both cars, the library, seeds 0-4 (checked on 5-9:
  # docs/explanation/validation.md "Confidence") by benchmarks/fit_confidence.py --config config/tireforce.yaml --config
  # config/compact_soft.yaml --method kalman --noise realistic --seeds 0-4 --check-seeds 5-9.
  # The filters' steady-state stds are close (maximum likelihood: scales 0.9-1.2); the
  # errors are heavier-tailed than Gaussian, so the pair is then scaled to put 95 % of them
  # within 2 std (docs/explanation/validation.md "Confidence"). FxR's 2.0 and its 18.5 N floor (m x
  # the preset's ax bias std, 0.02 / sqrt 3) cover what eq. 5 collects.
  confidence:
    enabled: true
    fx_front: {std_scale: 0.816, std_floor_n: 5.31}
    fy_front: {std_scale: 1.11, std_floor_n: 2.77}
    fy_rear: {std_scale: 1.05, std_floor_n: 0}
    fx_rear: {std_scale: 2.03, std_floor_n: 18.5}

# Eq. 4, one per front wheel: y = T - Iw dw/dt - Fz e [Nm], phi = Re.
wheel_force_rls:
  # 0.2: lag 0.25 samples. The rows' noise is small (hub torque 2 Nm, Iw x the
  # differentiated wheel speed ~3 Nm: ~15 N of Fx), so lag is what costs: straight
  # acceleration NRMSE 13 % at 0.9, 3.3 % at 0.3, 2.9 % at 0.2, 2.6 % at 0.1 (seed 0, with
  # the driveline's inertia), where the lateral manoeuvres' small Fx get noisier (lane
  # change 3.7 % at 0.3, 4.2 % at 0.2, 4.8 % at 0.1).
  forgetting_factor: 0.2
  row_weights: [1.0e-2]          # sigma 10 Nm: torque signal noise + Iw x differentiated speed
  initial_std: [5000.0]          # N
  covariance_trace_min: 1.0      # N^2
  covariance_trace_max: 1.0e8    # N^2, (10 kN)^2

# Straight driving: Y1 = FxR [N].
straight_rls:
  forgetting_factor: 0.95        # memory ~ 20 samples = 0.2 s: FxR (drag, rolling resistance) changes slowly
  row_weights: [1.0e-4]          # sigma 100 N: m x accelerometer noise (~0.05 m/s^2) + drag
  initial_std: [5000.0]
  covariance_trace_min: 1.0
  covariance_trace_max: 1.0e8

# Combined: rows Y1 [N], Y2 [N], Y3 [Nm]; theta = [FyF, FyR, FxR].
combined_rls:
  # 0.5: lag 1 sample (10 ms). Lane change FyF / FyR NRMSE: 34 / 35 % at 0.95, 7.1 / 7.2 %
  # at 0.7, 5.9 / 6.2 % at 0.6, 5.5 / 6.1 % at 0.5, 5.5 / 6.3 % at 0.45: below 0.5 the
  # noise of Iz x the differentiated yaw rate in Y3 (~700 Nm a sample) costs more than the
  # lag saves. The steady circle prefers more memory (1.9 / 2.7 % at 0.6, 2.4 / 3.5 % at 0.5).
  forgetting_factor: 0.5
  row_weights: [1.0e-4, 1.0e-4, 4.0e-6]   # sigma 100 N, 100 N, 500 Nm (Iz x differentiated yaw rate)
  initial_std: [10000.0, 10000.0, 5000.0]
  covariance_trace_min: 1.0
  covariance_trace_max: 3.0e8

modes:
  steer_threshold_rad: 0.035     # 2 deg at the steering wheel
  ay_threshold_mps2: 0.3         # keeps combined mode on banked roads
  straight_hold_s: 2.0           # "close to zero for a few seconds" (paper, section 2.1)
  combined_hold_s: 0.05          # debounce of the switch to combined
  overlap_s: 0.3                 # both estimators run, the output blends over this time

# Online mass (estimator/mass.py; docs/explanation/validation.md "Online mass, load position, yaw inertia"): a scalar RLS on the
# longitudinal balance m f_x = Fx1 + Fx2 + FxR_rr - F_drag on straight steps with Fx1, Fx2
# valid and enough acceleration. false: the configured m, lf, Iz throughout.
online_mass:
  enabled: true
  forgetting_factor: 0.9995      # per update (100 Hz while it updates): ~20 s of excitation
  row_std_n: 100.0               # N: m x accelerometer noise (0.03-0.05 m/s^2) + Fx noise
  initial_std_kg: 500.0
  min_speed_mps: 3.0
  min_accel_mps2: 0.3            # |f_x| below: drag and rolling resistance dominate
  shift_hold_s: 0.5              # after a gear change (engine torque source)
  min_updates: 200               # 2 s of excitation before the estimate may be used
  use_below_std_frac: 0.04       # used once its std is below 4 % of it (half the +-15 %
                                 # a load changes m by, with the bias term below ~1-3 %)
  accel_bias_std_mps2: 0.02      # the accelerometer's bias, 1 sigma (its data sheet): the
                                 # std's term m sigma_b / phi_rms
  # Where a load the configuration does not know sits, from the front axle [m]; null: at
  # the configured CoG (lf, Iz unchanged). lf is not observable from these signals.
  load_from_front_axle_m: null

# Friction brakes (optional section; absent: use_pressure true). true: while the brake is
# applied, with the vehicle file's brakes: gains and a valid brake pressure on the bus, the
# brake torque pressure x gain enters eq. 4 and the estimates stay valid (TF_STATUS.ADAPT
# bit 4). false, or no gains or no pressure: braking flags Fx1, Fx2, FyF, FyR, FxR invalid,
# as in the paper.
brakes:
  use_pressure: true
# Effective rolling radius Re per axle from the GNSS speed (issue 8, estimator/rolling_radius.py):
# Deming regression through the origin of v_gnss = Re x omega_axle on exponentially forgotten
# sums, one sample per new GNSS value (10 Hz) while every gate below has held for hold_s.
# docs/explanation/validation.md "Rolling radius from GNSS" has the measured figures.
rolling_radius:
  enabled: true
  # Per accepted sample: memory ~1000 samples = 100 s of gated driving. Re drifts with tyre
  # temperature and pressure over minutes, with load and wear over journeys; at 20 m/s one
  # sample's std is 0.8 mm, so the steady-state std is 0.8 / sqrt(2000) = 0.02 mm.
  forgetting_factor: 0.999
  # The noise model (the variance ratio of the Deming fit, the std's floor): the GNSS
  # receiver's speed noise 0.05 m/s (simulator and data sheets of automotive GNSS, Doppler
  # speed); one wheel: ABS noise 0.02 km/h and its 0.01 km/h resolution (0.01 / sqrt 12),
  # sqrt(0.02^2 + 0.0029^2) / 3.6 / 0.327 m = 0.017 rad/s.
  gnss_speed_std_mps: 0.05
  wheel_speed_std_radps: 0.017
  # Below 5 m/s one sample's relative noise (0.05 / v) exceeds 1 %, and a crawling car's
  # wheel-speed sensors lose pulses.
  min_speed_mps: 5.0
  # Straight: the GNSS speed is the CoG's, the wheel speeds the axle's. 2 deg of steering
  # wheel (modes' steer threshold), 0.02 rad/s of yaw (a 1 km radius at 20 m/s: the axle
  # speeds differ from the CoG's by < 0.01 %), 0.5 m/s^2 of ay (the accelerometer's noise is
  # 0.03).
  max_steering_wheel_angle_rad: 0.035
  max_yaw_rate_radps: 0.02
  max_ay_mps2: 0.5
  # GNSS latency against the wheel speeds turns ax into speed error ax x tau: a 20 ms
  # mismatch at 1 m/s^2 and 10 m/s is 0.2 %, below the 0.5 % target. (The simulator's GNSS
  # and wheel speeds share the chassis latency; measured: docs/explanation/validation.md.)
  max_ax_mps2: 1.0
  # Slip under drive torque biases the front's Re by Fx / K_slip: at 51 Nm a wheel the
  # simulated front wheels slip 0.11 % (cruise lift-off at 23 m/s), at 155 Nm 0.45 %.
  max_front_torque_nm: 50.0
  # |v / (Re_configured omega) - 1| above 10 %: wheel spin or lock, or a GNSS outlier; no
  # tyre's Re is 10 % off its nominal.
  max_deviation: 0.1
  # Slip relaxation (a relaxation length of ~0.3 m: 15-60 ms) and the GNSS's sample-and-hold
  # (0.1 s) after a gate opens.
  hold_s: 0.2
  # Used once 5 samples (0.5 s of GNSS) give the residuals 4 degrees of freedom to show model
  # errors, and the std is <= 1 mm (0.3 % of 0.327 m, a sixth of the 2 % it corrects): 5
  # samples at 8 m/s give 0.9 mm.
  min_samples: 5
  use_std_max_m: 0.001
  # The front wheels of a FWD car are rarely at <= 50 Nm (coasting, neutral): until the
  # front's own estimate qualifies, the rear's x the configured front/rear ratio (1 here).
  front_from_rear: true
# Calibration of the published standard deviations (issue 8): per output group
# std_pub = sqrt((std_scale * std_rls)^2 + std_floor_n^2). The RLS covariance describes
# only the rows' measurement noise; the floor [N] is the error it does not see (lag, model
# error, bias), the scale corrects the noise level the row weights assume. Fitted by
# maximum likelihood on the scenario library, seed 0, from the raw stds, and checked on
# seed 1 (docs/explanation/validation.md "Confidence"); re-fit after a change to the estimator with
#   .venv/bin/python benchmarks/fit_confidence.py --config config/tireforce.yaml --seed 0
# and paste its output here. `enabled: false` publishes the raw RLS stds.
confidence:
  enabled: true
  # Fx1, Fx2: raw var(z) 1.8 (the tip-ins' lag); the fit trades scale for a 5 N floor.
  fx_front: {std_scale: 0.787, std_floor_n: 5.31}
  # FyF, FyR: the combined RLS's std is nearly right (raw var(z) 1.1); the floor covers
  # the lag at turn-in. straight_std_n: the RMS of the true axle force in straight mode
  # (20 / 11 N), in place of the bound from ay_threshold (147 / 93 N, var(z) 0.02).
  fy_front: {std_scale: 0.957, std_floor_n: 39.5, straight_std_n: 19.6}
  fy_rear: {std_scale: 0.954, std_floor_n: 37.4, straight_std_n: 11.2}
  # FxR: since the pitch correction raw var(z) 1.6-3.2; the floor includes m x the ax
  # bias's 0.02 m/s^2 data-sheet std (32 N) in quadrature, as one seed shows one draw of
  # that bias, not its spread (so var(z) 0.3 on these seeds: conservative).
  fx_rear: {std_scale: 0.853, std_floor_n: 33.6}
