# Estimator tuning, tuned on the simulator's scenarios with its documented sensor noise
# (`tireforce validate`, README "Validation"). An RLS with forgetting factor lambda on these
# nearly constant regressors is an exponential smoother of the forces: it lags by
# lambda / (1 - lambda) samples and passes sqrt((1 - lambda) / (1 + lambda)) of the rows'
# noise. Each value below is the one that gave the lowest NRMSE over the scenarios (the
# figures: seed 1, a 0.2 s warm-up; README "Validation" has the final ones).
# Row weights are 1 / sigma^2 of each measurement row's noise, so the
# covariance P is in N^2 and the published standard deviations are in N.
sample_rate_hz: 100.0
# An RLS estimate is flagged valid after this long of updates since its start (or a reset).
# 0.1 s = 10 samples: the restarted combined RLS (lambda 0.5) keeps 0.1 % of its prior by
# then. The same accuracy as 0.2 s on the scenarios, with 98 % instead of 96 % of the lane
# change's steps valid (the turn-in is no longer hidden); 0.05 s: 99 %, FyF 5.7 % vs 5.6 %.
warmup_s: 0.1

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

# Calibration of the published standard deviations (issue 8): per output group
# std_pub = sqrt((std_scale * std_rls)^2 + std_floor_n^2). The RLS covariance describes
# only the rows' measurement noise; the floor [N] is the error it does not see (lag, model
# error, bias), the scale corrects the noise level the row weights assume. Fitted by
# maximum likelihood on the scenario library, seed 0, from the raw stds, and checked on
# seed 1 (README "Validation", "Confidence"); re-fit after a change to the estimator with
#   .venv/bin/python benchmarks/fit_confidence.py --config config/tireforce.yaml --seed 0
# and paste its output here. `enabled: false` publishes the raw RLS stds.
confidence:
  enabled: true
  # Fx1, Fx2: raw var(z) 1.8 (the tip-ins' lag); the fit trades scale for a 5 N floor.
  fx_front: {std_scale: 0.779, std_floor_n: 5.13}
  # FyF, FyR: the combined RLS's std is nearly right (raw var(z) 1.1); the floor covers
  # the lag at turn-in. straight_std_n: the RMS of the true axle force in straight mode
  # (20 / 12 N), in place of the bound from ay_threshold (147 / 93 N, var(z) 0.02).
  fy_front: {std_scale: 0.961, std_floor_n: 39.2, straight_std_n: 20.5}
  fy_rear: {std_scale: 0.951, std_floor_n: 37.2, straight_std_n: 12}
  # FxR: biased (accelerometer bias x m, pitch; raw var(z) 9-12, 46-77 % within 2 std);
  # the floor includes m x the ax bias's 0.02 m/s^2 data-sheet std (32 N) in quadrature,
  # as one seed shows one draw of that bias, not its spread.
  fx_rear: {std_scale: 0.558, std_floor_n: 47.5}
