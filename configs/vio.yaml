# visfm vio defaults (VioConfig); edit and pass with: visfm vio --config configs/vio.yaml
policy:
  window_frames: 10
  window_stride: 2
  try_every: 2
  solver: p2o
  estimate_gyro_bias: true
  acc_bias: false
  gates: {min_frames: null, min_points: 5, min_acc_excitation: 0.1, min_rotation_deg: 5.0, min_rotation_axes_deg: 1.0,
    min_parallax_deg: 0.5, max_cond: 5000.0, min_cheirality: 0.95, max_gravity_deviation: 0.1, max_cond_biased: 10000000.0,
    max_acc_bias: 1.0, static_max_rotation_deg: 1.0}
  refine:
    graph:
      imu: {gyro_noise_density: 0.00016968, acc_noise_density: 0.002, gyro_random_walk: 1.9393e-05, acc_random_walk: 0.003,
        integration_sigma: 0.0001}
      pixel_sigma: 1.0
      cauchy_k: 2.0
      estimate_gyro_bias: true
      estimate_acc_bias: true
      gyro_bias_sigma: 0.02
      acc_bias_sigma: 0.2
      hold_sigma: 1.0e-06
      gauge_position_sigma: 0.0001
      gauge_yaw_sigma: 0.0001
      tilt_sigma: 1.0
      min_track_length: 3
      min_parallax_deg: 1.0
      default_focal: 460.0
      include: null
    max_iterations: 50
    relative_tol: 1.0e-06
    absolute_tol: 1.0e-06
    lambda_initial: 1.0e-05
    compute_marginals: true
    state_tol: 0.0001
  static_init: true
  static_window: 0.5
  static_acc_std: 0.08
  static_gyro_std: 0.01
  static_px: 1.0
  static_min_tracks: 10
  static_vibration_acc_std: 0.3
  max_attempts: null
smoother:
  imu: {gyro_noise_density: 0.00016968, acc_noise_density: 0.002, gyro_random_walk: 1.9393e-05, acc_random_walk: 0.003,
    integration_sigma: 0.0001}
  pixel_sigma: 1.0
  cauchy_k: 2.0
  seed: graph
  prior_inflate: 1.0
  kf_min_dt: 0.1
  kf_max_dt: 0.5
  kf_parallax_deg: 1.5
  kf_track_ratio: 0.6
  lm_min_obs: 3
  lm_min_parallax_deg: 1.0
  lm_max_reproj_px: 3.0
  lm_min_depth: 0.2
  lm_max_depth: 60.0
  outlier_px: 15.0
  relinearize_threshold: 0.1
  relinearize_skip: 10
  extra_updates: 1
  zero_velocity_sigma: 0.01
  default_focal: 460.0
  lag: 5.0
  lag_keyframes: null
gravity: 9.81
smoother_tracks: 120
