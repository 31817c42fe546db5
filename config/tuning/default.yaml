# Estimator tuning. First values, to be tuned on the simulator's scenarios with realistic
# noise (issue 4); the memory 1 / (1 - lambda) samples trades noise against lag.
# Row weights are 1 / sigma^2 of each measurement row's noise, so the
# covariance P is in N^2 and the published standard deviations are in N.
sample_rate_hz: 100.0
# An RLS estimate is flagged valid after this long of updates since its start (or a reset).
warmup_s: 0.2

# Eq. 4, one per front wheel: y = T - Iw dw/dt - Fz e [Nm], phi = Re.
wheel_force_rls:
  forgetting_factor: 0.9         # memory ~ 10 samples = 0.1 s: Fx follows the torque closely
  row_weights: [1.0e-2]          # sigma 10 Nm: torque signal noise + Iw x differentiated speed
  initial_std: [5000.0]          # N
  covariance_trace_min: 1.0      # N^2
  covariance_trace_max: 1.0e8    # N^2, (10 kN)^2

# Straight driving: Y1 = FxR [N].
straight_rls:
  forgetting_factor: 0.95        # memory ~ 20 samples = 0.2 s
  row_weights: [1.0e-4]          # sigma 100 N: m x accelerometer noise (~0.05 m/s^2) + drag
  initial_std: [5000.0]
  covariance_trace_min: 1.0
  covariance_trace_max: 1.0e8

# Combined: rows Y1 [N], Y2 [N], Y3 [Nm]; theta = [FyF, FyR, FxR].
combined_rls:
  forgetting_factor: 0.95        # memory ~ 0.2 s; estimate noise ~ sigma sqrt((1-l)/(1+l)) = 0.16 sigma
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
