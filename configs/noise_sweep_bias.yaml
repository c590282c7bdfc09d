# Fig. 2 with a constant accelerometer bias (gtsam sign) and the 9x9 solvers (acc_bias).
# Preset of `visfm experiment noise_sweep_bias` (identical to the built-in defaults; a test checks it).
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
  acc_bias: [0.1, -0.1, 0.1]
  gyro_bias: [0.0, 0.0, 0.0]
windows: {n_frames: 5, step: 8, min_speed: 0.01, n_points: 100, realisations: 50, reference: middle, stride: 3}
noise:
  sigma_px: [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5]
solvers:
  names: [p2o, o2o]
  gravity_constraint: [true, false]
  acc_bias: true
  gravity: 9.81
  p2o_backend: numba
