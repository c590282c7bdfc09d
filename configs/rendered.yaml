# Table I / Fig. 5 of the paper (Sec. VI-D): p2o / o2o, refined (Gaussian, Cauchy) and VIO on front-end tracks
# of rendered stereo rolling-shutter sequences (walking, running, head-moving), 5 frames, N_f = 3.
# Preset of `visfm experiment rendered` (identical to the built-in defaults; a test checks it).
# Units: s, m, px, Hz; IMU densities per sqrt(Hz); biases in gtsam sign (measured = true + bias).
# imu.known_bias: none | initial (the biases at the sequence start are subtracted) | exact.
seed: 2024
sequence:
  motions: [walking, running, head]
  duration: 10.0
  room_size: [8.0, 6.0, 3.0]
  texture: mixed
  n_boxes: 4
  texel_size: 0.01
  supersample: 1
  pixel_noise: 2.0
  vignetting: 0.15
rig: {stereo: true, width: 640, height: 480, focal: 460.0, baseline: 0.1, fps: 30.0, row_time: 2.0833333333333333e-05}
imu:
  rate: 800.0
  gyro_noise_density: 0.00016968
  acc_noise_density: 0.002
  gyro_random_walk: 1.9393e-05
  acc_random_walk: 0.003
  gyro_bias: [-0.002, 0.02, 0.08]
  acc_bias: [-0.02, 0.12, 0.08]
  known_bias: initial
frontend: {tracker: {max_tracks: 200, ransac_threshold_px: 1.0}, outlier_px: 2.0, without_ransac: true}
windows: {n_frames: 5, stride: 3, step: 1, min_speed: 0.01}
solvers:
  names: [p2o, o2o]
  gravity: 9.81
  backend: numba
lm:
  losses: [gaussian, cauchy]
  cauchy_k: 2.0
  pixel_sigma: 1.0
  max_iterations: 15
  estimate_gyro_bias: false
  estimate_acc_bias: false
vio: {enabled: true, pixel_sigma: 1.0, cauchy_k: 2.0}
