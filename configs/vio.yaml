# A preset for `visfm init`, `visfm vio` and `visfm track` (--config configs/vio.yaml).
# A preset states only what it changes: every key left out keeps the default of the
# configuration tree (visfm_gtsam/vio/config.py).  Sections: frontend, imu, init, smoother.
# The resolved tree of a run is written beside its outputs (<out stem>_config.yaml), e.g.
#   visfm vio --out runs/t.txt   ->   runs/t_config.yaml holds every value in force.
#
# Examples (uncomment to use):
# frontend:
#   max_tracks: 150
#   ransac_threshold_px: 1.5
# imu:                      # None = the calibration's stated noise, else EuRoC's
#   acc_noise_density: 0.02
# init:
#   time_offset: {estimate: true, search: [-0.05, 0.05]}
# smoother:
#   lag: 10.0
{}
