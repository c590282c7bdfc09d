# Fig. 4 of the paper: errors per Levenberg-Marquardt iteration from the p2o and the o2o seed (N_f = 3, 0.3 px).
# Preset of `visfm experiment lm_iterations` (identical to the built-in defaults; a test checks it).
# Units: s, m, m/s, px; IMU densities per sqrt(Hz); biases in gtsam sign (measured = true + bias).
seed: 2024
sequence: {seed: 1, speed: 1.0, duration: 13.0, gravity: 9.81}
rig: {stereo: true, baseline: 0.1, focal: 460.0, fps: 30.0, row_time: 2.0833333333333333e-05}
imu:
  rate: 800.0
  gyro_noise_density: 0.00016968
  acc_noise_density: 0.002
  gyro_random_walk: 1.9393e-05
  acc_random_walk: 0.003
  acc_bias: [0.0, 0.0, 0.0]
  gyro_bias: [0.0, 0.0, 0.0]
windows: {n_frames: 5, step: 8, min_speed: 0.01, n_points: 100, realisations: 10, reference: middle, stride: 3}
noise: {sigma_px: 0.3}
lm:
  seeds: [p2o, o2o]
  gyro_bias: [false, true]
  cauchy_k: null
  max_iterations: 20
  tolerance: 1.0e-09
  floor_margin: 0.01
