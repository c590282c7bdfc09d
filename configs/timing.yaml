# Table II of the paper: p2o vs o2o time for 5- and 7-frame stereo windows (~200 points, 800 Hz IMU).
# Preset of `visfm experiment timing` (identical to the built-in defaults; a test checks it).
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
windows:
  n_frames: [5, 7]
  stride: 3
  step: 2
  min_speed: 0.01
  n_points: 200
  reference: middle
noise: {sigma_px: 0.3}
timing:
  solvers: [p2o-numba, p2o-numpy, o2o]
  repeats: 5
  gravity_constraint: true
  gravity: 9.81
