"""Mutation check: plant known bugs, one at a time, and require the test suite to catch each.

Every entry of ``MUTATIONS`` is a small edit (an exact snippet and its replacement) in one package
file, plus the tests that must fail when it is applied.  For each mutation the script

1. copies the package, the tests and the configs into a temporary folder (the test data is linked),
2. checks that the snippet occurs exactly once (otherwise the mutation is *stale*: the code it targets
   was refactored, so the entry must be updated -- reported as not caught),
3. applies the edit and runs ``python -m pytest -x -q -p no:cacheprovider <tests>`` inside the copy with
   ``PYTHONPATH=<copy>`` (verified: ``visfm_gtsam.__file__`` in the copy), ``VISFM_BACKEND`` set to the
   backend whose code the mutation touches, and a timeout;
4. records *caught* (the tests failed), *MISSED* (they passed) or *timeout* (counted as caught: the bug
   hangs the tests).

A baseline (the same test selections on an unmodified copy) must pass first.  Output: a table, then, as
the last line, one JSON object ``{"total": N, "caught": K, "missed": [names]}``.

    python scripts/mutation_check.py              # all mutations, 2 workers
    python scripts/mutation_check.py --json       # table on stderr, only the JSON object on stdout
    python scripts/mutation_check.py --only gravity_scale_free_unbiased --keep
    python scripts/mutation_check.py --list       # names, stages and whether each snippet still applies

Adding a mutation: see docs/testing.md ("Mutation check").
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COPIED = ("visfm_gtsam", "tests", "configs", "pyproject.toml")
LINKED = ("tests/data",)          # large, read-only: linked instead of copied
IGNORE_NAMES = ("__pycache__", "*.pyc", ".hypothesis", "*.egg-info")


@dataclass(frozen=True)
class Mutation:
    """name: unique id; stage: pipeline stage; path: file relative to the repository root; old/new: the exact
    snippet and its replacement; tests: pytest arguments (paths, node ids, -k ...); backend: the
    VISFM_BACKEND the tests run with (the backend whose code path the edit touches)."""

    name: str
    stage: str
    path: str
    old: str
    new: str
    tests: tuple
    backend: str = "numpy"
    why: str = ""


M = Mutation
MUTATIONS = [
    # ------------------------------------------------------------------ kinematics
    M("kinematics_first_order_rotation", "kinematics", "visfm_gtsam/kinematics.py",
      "q[:, 1:] = _quat_exp(0.5 * (w[:, :-1] + w[:, 1:]) * h)",
      "q[:, 1:] = _quat_exp(w[:, :-1] * h)",
      ("tests/closed_form/test_closed_form.py", "-k", "noise_free_200hz and numpy"),
      why="midpoint rotation -> left-endpoint (first order), numpy reference"),
    M("kinematics_first_order_rotation_kernel", "kinematics", "visfm_gtsam/_kernels.py",
      "_rodrigues(0.5 * (w[k, 0] + w[k + 1, 0]) * h, 0.5 * (w[k, 1] + w[k + 1, 1]) * h,\n"
      "                   0.5 * (w[k, 2] + w[k + 1, 2]) * h, E)",
      "_rodrigues(w[k, 0] * h, w[k, 1] * h, w[k, 2] * h, E)",
      ("tests/closed_form/test_closed_form.py", "-k", "noise_free_200hz and numba"), backend="numba",
      why="the same in the compiled kernels: caught by the accuracy tests, not only by backend agreement"),
    M("kinematics_interval_search_strict", "kinematics", "visfm_gtsam/_kernels.py",
      "        if tg[mid] <= t:\n            lo = mid", "        if tg[mid] < t:\n            lo = mid",
      ("tests/closed_form/test_backends.py", "-k", "interval_search"), backend="numba",
      why="compiled interval search: a time exactly on an IMU node lands in the interval before it"),
    M("kinematics_position_rectangle", "kinematics", "visfm_gtsam/kinematics.py",
      "            Ys += Y[:, :-1]                                                      # 2 y_k + y_k+1",
      "            Ys = 3.0 * Y[:, :-1]",
      ("tests/test_kinematics.py",), why="double integrals of R f and R with the left sample only"),
    M("kinematics_partial_step_rotation", "kinematics", "visfm_gtsam/kinematics.py",
      "_quat_exp(0.5 * (wf_k[0:3] + wf_t[0:3]) * d)",
      "_quat_exp(wf_k[0:3] * d)",
      ("tests/test_kinematics.py",), why="first-order rotation between IMU samples (rolling-shutter rows)"),
    # ------------------------------------------------------------------ p2o / o2o
    M("p2o_depth_projection", "p2o", "visfm_gtsam/closed_form/p2o.py",
      "    A -= wT @ wT.T\n", "    A -= 0.5 * (wT @ wT.T)\n",
      ("tests/closed_form/test_closed_form.py", "-k", "exact and p2o"),
      why="sum V^T P V with half the rank-one depth term"),
    M("p2o_scratch_shared_between_threads", "p2o", "visfm_gtsam/closed_form/p2o.py",
      "_scratch = threading.local()", "_scratch = type(\"Shared\", (), {})()",
      ("tests/closed_form/test_closed_form.py", "-k", "repeatable"),
      why="one row buffer for every thread: parallel solves overwrite each other's rows"),
    M("p2o_scratch_not_grown", "p2o", "visfm_gtsam/closed_form/p2o.py",
      "    if buf is None or buf.shape[0] < size:\n", "    if buf is None:\n",
      ("tests/closed_form/test_closed_form.py", "-k", "repeatable"),
      why="the row buffer kept at the size of the first window"),
    M("p2o_kernel_point_term", "p2o", "visfm_gtsam/_kernels.py",
      "            s = -k[j, i]\n", "            s = k[j, i]\n",
      ("tests/closed_form/test_closed_form.py", "-k", "noise_free_200hz and numba"), backend="numba",
      why="eq. (8) back-substitution sign on the compiled path"),
    M("p2o_kernel_depth_projection", "p2o", "visfm_gtsam/_kernels.py",
      "                A[i, j] -= dt * dt * S[i, j]\n", "                A[i, j] -= 0.5 * dt * dt * S[i, j]\n",
      ("tests/closed_form/test_closed_form.py", "-k", "noise_free_200hz and numba"), backend="numba",
      why="the per-run depth term of the compiled build, v0 block halved"),
    M("p2o_kernel_bias_block", "p2o", "visfm_gtsam/_kernels.py",
      "A[6 + i, 6 + j] += cnt * sBB - sBSB", "A[6 + i, 6 + j] += cnt * sBB",
      ("tests/closed_form/test_closed_form.py", "-k", "accelerometer_bias and numba"), backend="numba",
      why="the depth term of the bias block dropped in the compiled 9x9 build"),
    M("o2o_gravity_column", "o2o", "visfm_gtsam/closed_form/o2o.py",
      "D[:, idx, idx + 3] = (0.5 * (dtr * dtr - dto * dto))[:, None]",
      "D[:, idx, idx + 3] = (dtr * dtr - dto * dto)[:, None]",
      ("tests/closed_form/test_closed_form.py", "-k", "exact and o2o"), why="dt^2 instead of dt^2/2"),
    # ------------------------------------------------------------------ gravity
    M("gravity_scale_free_unbiased", "gravity", "visfm_gtsam/closed_form/gravity.py",
      "g, mu = sphere_constrained_min(M, M @ g_f, gamma, hint)",
      "g, mu = (g_f * (gamma / np.linalg.norm(g_f)), 0.0) if not biased else "
      "sphere_constrained_min(M, M @ g_f, gamma, hint)",
      ("tests/closed_form/test_gravity.py",), why="exact minimiser -> free solution scaled to 9.81, 6x6 model"),
    M("gravity_scale_free_biased", "gravity", "visfm_gtsam/closed_form/gravity.py",
      "g, mu = sphere_constrained_min(M, M @ g_f, gamma, hint)",
      "g, mu = (g_f * (gamma / np.linalg.norm(g_f)), 0.0) if biased else "
      "sphere_constrained_min(M, M @ g_f, gamma, hint)",
      ("tests/closed_form/test_gravity.py",), why="the same in the 9x9 biased model"),
    M("gravity_hard_case_dropped", "gravity", "visfm_gtsam/closed_form/gravity.py",
      "    if abs(beta[0]) <= tiny * gamma:\n        # hard case", "    if False:\n        # hard case",
      ("tests/closed_form/test_gravity.py", "-k", "numpy"), why="trust-region hard case handled as the ordinary one"),
    M("gravity_kernel_hard_case_dropped", "gravity", "visfm_gtsam/_kernels.py",
      "    if abs(beta[0]) <= tiny * gamma:\n        rest", "    if False:\n        rest",
      ("tests/closed_form/test_gravity.py", "-k", "numba"), backend="numba",
      why="the same in the compiled gravity solve"),
    M("gravity_kernel_scale_free", "gravity", "visfm_gtsam/_kernels.py",
      "    g, mu = _sphere_min(Minv, m, gamma, hint)\n",
      "    g, mu = g_f * (gamma / np.sqrt(g_f @ g_f)), 0.0\n",
      ("tests/closed_form/test_gravity.py", "-k", "numba"), backend="numba",
      why="compiled solve: the free gravity scaled to gamma instead of the exact minimiser"),
    # ------------------------------------------------------------------ gates
    M("gate_cheirality_off", "gates", "visfm_gtsam/closed_form/gates.py",
      "if _finite(cheirality) and cheirality < gates.min_cheirality:", "if False:",
      ("tests/closed_form/test_gates.py",)),
    M("gate_gravity_mismatch_off", "gates", "visfm_gtsam/closed_form/gates.py",
      "if dev > gates.max_gravity_deviation:", "if False:",
      ("tests/closed_form/test_gates.py",)),
    M("gate_parallax_flipped", "gates", "visfm_gtsam/closed_form/gates.py",
      "    if parallax_deg < gates.min_parallax_deg:\n", "    if parallax_deg > gates.min_parallax_deg:\n",
      ("tests/closed_form/test_gates.py",)),
    M("gate_scale_on_stereo", "gates", "visfm_gtsam/closed_form/gates.py",
      "    if not multi and low_exc:\n", "    if low_exc:\n",
      ("tests/closed_form/test_gates.py",), why="the single-camera scale gate applied to a baseline rig"),
    M("gate_acc_bias_off", "gates", "visfm_gtsam/closed_form/gates.py",
      "if acc_bias_norm > gates.max_acc_bias:", "if False:", ("tests/closed_form/test_gates.py",)),
    # ------------------------------------------------------------------ outlier stage
    M("outliers_track_fraction_ignored", "outliers", "visfm_gtsam/closed_form/outliers.py",
      "inl = self.track_rule(r <= thr, cfg.min_track_inlier_fraction)",
      "inl = self.track_rule(r <= thr, 0.0)",
      ("tests/closed_form/test_outliers.py", "-k", "fraction"), why="min_track_inlier_fraction ignored"),
    # ------------------------------------------------------------------ gyroscope bias
    M("gyro_bias_jacobian_sign", "gyro_bias", "visfm_gtsam/closed_form/gyro_bias.py",
      "J[:, i] = (evaluate(db)[1] - r) / step", "J[:, i] = (r - evaluate(db)[1]) / step",
      ("tests/closed_form/test_gyro_bias.py", "-k", "numpy")),
    # ------------------------------------------------------------------ data model
    M("types_camera_K_structure", "types", "visfm_gtsam/types.py",
      "if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1) > 1e-9 or np.any(K[[1, 2, 2], [0, 0, 1]] != 0):",
      "if K[0, 0] <= 0 or K[1, 1] <= 0:",
      ("tests/test_types.py",), why="Camera.K upper-triangular / K[2,2] = 1 check removed"),
    M("types_window_imu_coverage", "types", "visfm_gtsam/types.py",
      "if imu.t[0] > t0 + 1e-12 or imu.t[-1] < t_last - 1e-12:", "if imu.t[0] > t0 + 1e-12:",
      ("tests/test_types.py",)),
    # ------------------------------------------------------------------ graph / refine
    M("graph_cauchy_dropped", "graph", "visfm_gtsam/graph/build.py",
      "noises = projection_noises(window.rig, config.pixel_sigma, config.cauchy_k, config.default_focal)",
      "noises = projection_noises(window.rig, config.pixel_sigma, None, config.default_focal)",
      ("tests/graph/test_refine.py",), why="Cauchy loss dropped in the window graph"),
    M("refine_seed_t0_unchecked", "refine", "visfm_gtsam/graph/build.py",
      "if abs(t0 - window.t0) > 1e-9:", "if False:", ("tests/graph/test_refine.py",),
      why="another window's seed accepted"),
    M("refine_held_gyro_bias_free", "refine", "visfm_gtsam/graph/build.py",
      "s_gyr = config.gyro_bias_sigma if config.estimate_gyro_bias else config.hold_sigma",
      "s_gyr = config.gyro_bias_sigma", ("tests/graph/test_refine.py",),
      why="estimate_gyro_bias=False ignored"),
    M("refine_pixel_sigma_estimate_unused", "refine", "visfm_gtsam/graph/refine.py",
      "gcfg = replace(gcfg, pixel_sigma=noise.pixel_sigma, imu_noise_scale=noise.imu_scale)",
      "gcfg = replace(gcfg, imu_noise_scale=noise.imu_scale)",
      ("tests/graph/test_consistency.py", "-k", "pixel"), why="the window's pixel sigma estimate not applied"),
    M("refine_imu_scale_estimate_unused", "refine", "visfm_gtsam/graph/refine.py",
      "gcfg = replace(gcfg, pixel_sigma=noise.pixel_sigma, imu_noise_scale=noise.imu_scale)",
      "gcfg = replace(gcfg, pixel_sigma=noise.pixel_sigma)",
      ("tests/graph/test_consistency.py", "-k", "imu"), why="the window's IMU noise scale estimate not applied"),
    M("noise_imu_reml_gradient_dropped", "refine", "visfm_gtsam/graph/noise.py",
      "a = W.T @ solve_triangular(L, g_rest, lower=True)", "a = 0.0 * W.T @ solve_triangular(L, g_rest, lower=True)",
      ("tests/graph/test_consistency.py", "-k", "imu"), why="the REML likelihood without the other factors' gradient"),
    # ------------------------------------------------------------------ smoother / policy
    M("smoother_cauchy_dropped", "smoother", "visfm_gtsam/vio/smoother.py",
      "self._noise = projection_noises(rig, config.pixel_sigma, config.cauchy_k, config.default_focal)",
      "self._noise = projection_noises(rig, config.pixel_sigma, None, config.default_focal)",
      ("tests/vio/test_vio.py", "-k", "cauchy")),
    M("policy_zero_velocity_never_released", "policy", "visfm_gtsam/vio/pipeline.py",
      'zv = self.init.policy == "static" and self._static(frame.t)', 'zv = self.init.policy == "static"',
      ("tests/vio/test_vio.py", "-k", "static_start_then_motion")),
    M("policy_zero_velocity_never_applied", "policy", "visfm_gtsam/vio/pipeline.py",
      'zv = self.init.policy == "static" and self._static(frame.t)', "zv = False",
      ("tests/vio/test_vio.py", "-k", "static_start_then_motion")),
    M("policy_static_ignores_tracks", "policy", "visfm_gtsam/vio/pipeline.py",
      "        if not np.median(d) < c.static_px:\n", "        if False:\n",
      ("tests/vio/test_vio.py", "-k", "static or constant_velocity")),
    # ------------------------------------------------------------------ readers
    M("readers_acc_unit_check_off", "readers", "visfm_gtsam/io/_common.py",
      "    if not lo <= med_acc <= hi:\n", "    if False:\n", ("tests/io/test_io.py",)),
    M("readers_time_order_check_off", "readers", "visfm_gtsam/io/_common.py",
      "    bad = dt <= 0\n", "    bad = dt < -1e300\n", ("tests/io/test_io.py",)),
    # ------------------------------------------------------------------ CLI
    M("cli_caller_error_exit_1", "cli", "visfm_gtsam/cli/main.py",
      'print(f"visfm: error: {msg}", file=sys.stderr)\n    return 2',
      'print(f"visfm: error: {msg}", file=sys.stderr)\n    return 1',
      ("tests/cli/test_cli.py", "tests/fuzzing/test_fuzz_io_cli.py")),
    M("cli_argparse_error_exit_1", "cli", "visfm_gtsam/cli/main.py",
      "self.exit(2, f\"visfm: error:", "self.exit(1, f\"visfm: error:",
      ("tests/cli/test_cli.py", "-k", "exit_codes")),
    # ------------------------------------------------------------------ front end
    M("frontend_ransac_threshold", "frontend", "visfm_gtsam/frontend/ransac.py",
      "    thr = threshold_px / focal_px\n", "    thr = 100.0 * threshold_px / focal_px\n",
      ("tests/frontend/test_frontend_ransac.py",), why="RANSAC accepts every match"),
    M("frontend_stereo_epipolar_loose", "frontend", "visfm_gtsam/frontend/stereo.py",
      "acc = fin & (epi <= config.stereo_epipolar_px)",
      "acc = fin & (epi <= 100 * config.stereo_epipolar_px)",
      ("tests/frontend/test_frontend_gates.py", "-k", "epipolar"),
      why="stereo epipolar gate 100x looser: off-line matches on a repeated texture pass"),
    M("frontend_fb_check_weakened", "frontend", "visfm_gtsam/frontend/track.py",
      "bad = ~st_b.reshape(-1).astype(bool) | ~(err <= config.fb_threshold_px)",
      "bad = ~st_b.reshape(-1).astype(bool) & ~(err <= config.fb_threshold_px)",
      ("tests/frontend/test_frontend_gates.py", "-k", "fb"),
      why="forward-backward check rejects only when the backward pass also failed"),
    M("types_fisheye_k4_dropped", "types", "visfm_gtsam/types.py",
      "thd = th * (1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3]))))",
      "thd = th * (1 + t2 * (d[0] + t2 * (d[1] + t2 * d[2])))",
      ("tests/test_lens.py",), why="equidistant k4 dropped from distort_normalized: 2.0 px at 89 deg"),
    M("types_radtan_p2_dropped", "types", "visfm_gtsam/types.py",
      "        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)",
      "        xd = x * radial + 2 * p1 * x * y",
      ("tests/test_lens.py",), why="radtan p2 dropped from the x term of distort_normalized"),
    M("frontend_keeps_ransac_rejects", "frontend", "visfm_gtsam/frontend/tracker.py",
      "            ok[idx[~inl]] = False\n", "            pass\n",
      ("tests/frontend/test_frontend_synthetic.py", "-k", "ransac_rejects"),
      why="the tracker keeps the matches its RANSAC rejected"),
    # ------------------------------------------------------------------ loader conventions, image conversion
    M("readers_timeshift_sign_asl_folder", "readers", "visfm_gtsam/recording.py",
      "shift = 0.0 if kal is None else float(kal.timeshift[0])",
      "shift = 0.0 if kal is None else -float(kal.timeshift[0])",
      ("tests/io/test_loader_conventions.py", "-k", "timeshift"),
      why="Kalibr timeshift with the wrong sign on the ASL-folder path only (t_imu = t_cam - shift)"),
    M("readers_T_BS_imu_not_inverted", "readers", "visfm_gtsam/io/euroc.py",
      "T = T_imu_b @ cam.T_imu_cam",
      "T = T_b_imu @ cam.T_imu_cam",
      ("tests/io/test_loader_conventions.py", "-k", "T_BS"),
      why="T_imu_cam built with T_BS_imu instead of its inverse"),
    M("readers_T_BS_imu_rotation_only_inverted", "readers", "visfm_gtsam/io/euroc.py",
      "T_imu_b[:3, 3] = -T_b_imu[:3, :3].T @ T_b_imu[:3, 3]",
      "T_imu_b[:3, 3] = -T_b_imu[:3, 3]",
      ("tests/io/test_loader_conventions.py", "-k", "T_BS"),
      why="IMU T_BS inverted by transposing the rotation only (translation not rotated)"),
    M("readers_rosbag_big_endian_as_little", "readers", "visfm_gtsam/io/rosbag.py",
      '.view(">u2" if msg.is_bigendian else "<u2")',
      '.view("<u2")',
      ("tests/io/test_loader_conventions.py", "-k", "endian"),
      why="16-bit big-endian Image messages read as little-endian"),
    M("readers_rosbag_uint16_bits_ignored", "readers", "visfm_gtsam/io/rosbag.py",
      "img = gray_image(native, order, uint16_bits, name=where)",
      "img = gray_image(native, order, 16, name=where)",
      ("tests/io/test_image_conversion.py", "-k", "bags_decode or same_tracks"),
      why="bag frames ignore uint16_bits: a 12-bit mono16 bag reaches the tracker as 0..15"),
    M("readers_rosbag_rgb8_as_bgr", "readers", "visfm_gtsam/io/rosbag.py",
      '"rgb8": (3, 1, "rgb")',
      '"rgb8": (3, 1, "bgr")',
      ("tests/io/test_image_conversion.py", "-k", "bags_decode or same_tracks"),
      why="rgb8 messages converted in BGR order"),
    M("readers_recording_bag_bits_default", "readers", "visfm_gtsam/recording.py",
      "return (frontend if isinstance(frontend, FrontendConfig) else FrontendConfig()).uint16_bits",
      "return 16",
      ("tests/io/test_image_conversion.py", "-k", "same_tracks or streamed"),
      why="load_recording does not pass FrontendConfig.uint16_bits to the bag"),
    M("readers_recording_stream_bag_bits_dropped", "readers", "visfm_gtsam/recording.py",
      "frames = bag.iter_frames(uint16_bits=_uint16_bits(frontend), on_damaged=skips.callback)",
      "frames = bag.iter_frames(on_damaged=skips.callback)",
      ("tests/io/test_image_conversion.py", "-k", "streamed"),
      why="the streamed front end (stream=True) decodes bags at the default 16 bits"),
    M("readers_recording_snapshot_not_converted", "readers", "visfm_gtsam/recording.py",
      'img = to_gray(images[0], "images[0]", tracker.config.uint16_bits)',
      "img = np.asarray(images[0])",
      ("tests/io/test_image_conversion.py", "-k", "same_tracks"),
      why="the overlay snapshot keeps raw 16-bit pixels instead of the documented uint8"),
    M("readers_gray_image_fixed_shift", "readers", "visfm_gtsam/io/images.py",
      "gray = np.minimum(gray >> (uint16_bits - 8), 255).astype(np.uint8)",
      "gray = (gray >> 8).astype(np.uint8)",
      ("tests/io/test_image_conversion.py", "-k", "significant_bits"),
      why="the one conversion ignores the significant bits of 16-bit data"),
    M("readers_gray_image_rgb_as_bgr", "readers", "visfm_gtsam/io/images.py",
      '"rgb": cv2.COLOR_RGB2GRAY',
      '"rgb": cv2.COLOR_BGR2GRAY',
      ("tests/io/test_image_conversion.py", "-k", "channel_orders"), why="RGB order converted with BGR weights"),
    M("readers_euroc_images_colour_as_rgb", "readers", "visfm_gtsam/io/images.py",
      '{3: "bgr", 4: "bgra"}.get(img.shape[2])   # cv2 decodes BGR(A)',
      '{3: "rgb", 4: "rgba"}.get(img.shape[2])   # cv2 decodes BGR(A)',
      ("tests/io/test_image_conversion.py", "-k", "folder_images or same_tracks"),
      why="colour PNGs of an ASL folder converted in RGB order (cv2 decodes BGR)"),
    M("frontend_to_gray_colour_as_rgb", "frontend", "visfm_gtsam/frontend/tracker.py",
      'order = "bgr" if image.shape[2] == 3 else "bgra"',
      'order = "rgb" if image.shape[2] == 3 else "rgba"',
      ("tests/io/test_image_conversion.py", "-k", "colour_built"),
      why="the tracker's to_gray takes colour arrays as RGB instead of BGR"),
    M("frontend_tracker_bits_dropped", "frontend", "visfm_gtsam/frontend/tracker.py",
      'g = to_gray(images[c], f"images[{c}]", self.config.uint16_bits)',
      'g = to_gray(images[c], f"images[{c}]")',
      ("tests/io/test_image_conversion.py", "-k", "same_tracks or visfm_track"),
      why="the tracker ignores FrontendConfig.uint16_bits (16-bit folder images)"),
    M("cli_overlay_uint16_bits_ignored", "cli", "visfm_gtsam/cli/track.py",
      'gray_image(img, order, uint16_bits, name="snapshot image")',
      'gray_image(img, order, 16, name="snapshot image")',
      ("tests/io/test_image_conversion.py", "-k", "overlay"),
      why="visfm track overlay shifts 16-bit data by 8 whatever uint16_bits"),
    # ------------------------------------------------------------ window contract, keyframes, gyro prediction, noise
    M("recording_window_short_by_one", "recording", "visfm_gtsam/recording.py",
      "self.frames[i0:i0 + span + 1]",
      "self.frames[i0:i0 + span]",
      ("tests/test_recording_window.py",),
      why="Recording.window one frame short at the end: 14 frames from 12.1 s instead of 15 from 12.0 s"),
    M("smoother_keyframe_parallax_inverted", "smoother", "visfm_gtsam/vio/keyframes.py",
      "return bool(np.median(ang) >= c.parallax_deg)",
      "return bool(np.median(ang) < c.parallax_deg)",
      ("tests/vio/test_keyframes.py",),
      why="keyframe parallax test inverted: a keyframe every keyframes.min_dt without parallax, none with it"),
    M("smoother_keyframe_uncompensated", "smoother", "visfm_gtsam/vio/keyframes.py",
      "ckf_R_c = self._b_R_c.T @ kf_R_b @ self._b_R_c",
      "ckf_R_c = np.eye(3)",
      ("tests/vio/test_keyframes.py",),
      why="keyframe parallax without rotation compensation: pure rotation makes keyframes"),
    M("smoother_keyframe_track_ratio_off", "smoother", "visfm_gtsam/vio/keyframes.py",
      "if len(common) < c.track_ratio * len(prev):",
      "if False:",
      ("tests/vio/test_keyframes.py",), why="keyframes.track_ratio ignored"),
    M("frontend_camera_rotation_transposed", "frontend", "visfm_gtsam/frontend/geometry.py",
      "return b_R_c.T @ b0_R_b1.T @ b_R_c",
      "return b_R_c.T @ b0_R_b1 @ b_R_c",
      ("tests/frontend/test_gyro_prediction.py",), why="gyro prediction of KLT with the body rotation transposed"),
    M("frontend_camera_rotation_extrinsic_swapped", "frontend", "visfm_gtsam/frontend/geometry.py",
      "return b_R_c.T @ b0_R_b1.T @ b_R_c",
      "return b_R_c @ b0_R_b1.T @ b_R_c.T",
      ("tests/frontend/test_gyro_prediction.py",),
      why="camera-IMU rotation applied the wrong way round (invisible with an identity extrinsic)"),
    M("frontend_rotate_pixels_transposed", "frontend", "visfm_gtsam/frontend/geometry.py",
      "rays = homogeneous(undistort_pixels(camera, uv) if xy is None else xy) @ c1_R_c0.T",
      "rays = homogeneous(undistort_pixels(camera, uv) if xy is None else xy) @ c1_R_c0",
      ("tests/frontend/test_gyro_prediction.py",), why="infinite homography with the camera rotation transposed"),
    M("frontend_tracker_guess_transposed", "frontend", "visfm_gtsam/frontend/tracker.py",
      "c1_R_c0 = camera_rotation(cam0, b0_R_b1)\n",
      "c1_R_c0 = camera_rotation(cam0, b0_R_b1.T)\n",
      ("tests/frontend/test_gyro_prediction.py",),
      why="the tracker's KLT guess from the transposed gyroscope rotation"),
    M("preintegration_acc_walk_unsquared", "graph", "visfm_gtsam/graph/build.py",
      "p.setBiasAccCovariance(noise.acc_random_walk ** 2 * I3)",
      "p.setBiasAccCovariance(noise.acc_random_walk * I3)",
      ("tests/graph/test_preintegration_noise.py",),
      why="accelerometer bias random walk given to gtsam as a sigma, not a covariance"),
    M("preintegration_gyro_walk_unsquared", "graph", "visfm_gtsam/graph/build.py",
      "p.setBiasOmegaCovariance(noise.gyro_random_walk ** 2 * I3)",
      "p.setBiasOmegaCovariance(noise.gyro_random_walk * I3)",
      ("tests/graph/test_preintegration_noise.py",), why="gyroscope bias walk not squared"),
    M("init_growth_accept_inverted", "policy", "visfm_gtsam/vio/init_policy.py",
      "if out.ok and (not do_refine or out.tilt_std_deg <= config.max_tilt_std_deg):",
      "if out.ok and (not do_refine or out.tilt_std_deg > config.max_tilt_std_deg):",
      ("tests/cli/test_init_growth.py", "-k", "stops or limit"),
      why="window growth accept rule inverted: stops at the first window above the tilt limit"),
    M("init_growth_best_is_largest_tilt", "policy", "visfm_gtsam/vio/init_policy.py",
      "if out.ok and (best is None or out.tilt_std_deg < best[0].tilt_std_deg):",
      "if out.ok and (best is None or out.tilt_std_deg > best[0].tilt_std_deg):",
      ("tests/cli/test_init_growth.py", "-k", "stops or limit"),
      why="with no window under the limit, the least confident one is returned"),
    # ------------------------------------------------------------ sensor truth: time offset, stated IMU noise
    M("time_offset_window_shift_sign", "time_offset", "visfm_gtsam/closed_form/time_offset.py",
      "    obs = Observations(o.t + shift, o.cam, o.point_id, o.xy, o.frame_t + shift)\n",
      "    obs = Observations(o.t - shift, o.cam, o.point_id, o.xy, o.frame_t - shift)\n",
      ("tests/closed_form/test_time_offset.py",), why="observations shifted the wrong way: Kalibr's sign flipped"),
    M("time_offset_std_unscaled", "time_offset", "visfm_gtsam/closed_form/time_offset.py",
      "            std = float(np.sqrt(cov[0, 0] * cost / dof))",
      "            std = float(np.sqrt(cov[0, 0]))",
      ("tests/closed_form/test_time_offset.py",), why="offset std not scaled by the residual variance"),
    M("init_policy_offset_sign", "policy", "visfm_gtsam/vio/init_policy.py",
      "                shift = delta\n",
      "                shift = -delta\n",
      ("tests/vio/test_init_policy.py", "-k", "time_offset"), why="the estimated offset applied with the wrong sign"),
    M("pipeline_later_frames_unshifted", "policy", "visfm_gtsam/vio/pipeline.py",
      "                f = Frame(f.t + self._shift, f.cam, f.point_id, f.xy, f.t_obs + self._shift)",
      "                f = Frame(f.t, f.cam, f.point_id, f.xy, f.t_obs)",
      ("tests/vio/test_init_policy.py", "-k", "time_offset"),
      why="frames after initialisation reach the smoother on the camera clock"),
    M("config_stated_noise_ignored", "config", "visfm_gtsam/vio/config.py",
      "        use_stated = stated is not None and stated.usable\n",
      "        use_stated = False\n",
      ("tests/vio/test_init_policy.py", "-k", "noise"), why="the calibration's stated IMU noise dropped"),
    M("config_noise_not_in_smoother", "config", "visfm_gtsam/vio/config.py",
      "                                   smoother=dataclasses.replace(self.smoother, imu=noise))",
      "                                   smoother=self.smoother)",
      ("tests/vio/test_init_policy.py", "-k", "noise"), why="the resolved IMU noise does not reach the smoother"),
    # ------------------------------------------------------------------ IMU noise at rest
    M("rest_noise_allan_no_sqrt_tau", "imu_noise", "visfm_gtsam/imu_noise.py",
      "return np.sqrt(0.5 * np.mean(d * d, axis=0) * tau)",
      "return np.sqrt(0.5 * np.mean(d * d, axis=0))",
      ("tests/test_imu_noise.py",), why="Allan deviation taken for the density (tau dropped)"),
    M("rest_noise_not_applied", "imu_noise", "visfm_gtsam/vio/config.py",
      "            noise = floor_at_rest(noise, rest, max_scale=self.init.refine.imu_scale_bounds[1])\n",
      "            pass\n",
      ("tests/test_imu_noise.py",), why="the measured rest noise never reaches the stages"),
    M("rest_noise_span_untrimmed_motion", "imu_noise", "visfm_gtsam/imu_noise.py",
      "if (np.abs(mg[i:j + 1] - cg).max() > gyro_tol) or (np.abs(ma[i:j + 1] - ca).max() > acc_tol):",
      "if False:",
      ("tests/test_imu_noise.py",), why="motion accepted as rest: the span runs into the motion"),
    M("time_offset_imu_share_dropped", "time_offset", "visfm_gtsam/closed_form/time_offset.py",
      "std = float(np.hypot(std_pixels, std_imu))",
      "std = float(std_pixels)",
      ("tests/closed_form/test_time_offset.py", "-k", "imu_noise"), why="the offset's std without the IMU's share"),
    M("fisheye_newton_one_step", "types", "visfm_gtsam/types.py",
      "active = active[np.abs(new - th) > 1e-15 * np.maximum(1.0, np.abs(new))]",
      "active = active[:0]",
      ("tests/test_lens.py",), why="the equidistant inversion stopped after one Newton step"),
    M("frontend_kept_xy_stale", "frontend", "visfm_gtsam/frontend/tracker.py",
      "self._xy[0] = np.where(ok[:, None], xy1_all, np.nan)",
      "self._xy[0] = self._xy[0]",
      ("tests/frontend/test_frontend_rendered.py", "-k", "kept"),
      why="the kept undistorted coordinates not moved with the tracked pixels"),
    M("landmark_gate_no_reprojection", "smoother", "visfm_gtsam/vio/landmarks.py",
      "return (pc[:, 2] > 0) & (err <= tol)",
      "return pc[:, 2] > 0",
      ("tests/vio/test_landmarks.py",), why="the outlier gate only checks the depth"),
    M("landmark_gate_new_point_skipped", "smoother", "visfm_gtsam/vio/landmarks.py",
      "ok = passed[n] if gated[n] else reprojects_within(",
      "ok = passed[n] if gated[n] else True or reprojects_within(",
      ("tests/vio/test_landmarks.py",), why="a landmark admitted at a keyframe is not gated in its other cameras"),
    M("stream_child_left_running", "recording", "visfm_gtsam/cli/vio.py",
      "            rec.frames.close()\n",
      "            pass\n",
      ("tests/cli/test_cli.py", "-k", "stops_the_front_end"), why="a failed vio leaves its front-end process running"),
]


@dataclass
class Outcome:
    mutation: Mutation | None
    result: str           # caught, MISSED, stale, timeout, passed, FAILED (baseline)
    seconds: float
    detail: str = ""
    copy: str = ""
    extra: dict = field(default_factory=dict)


def _ignore(folder, names):
    """copytree filter: caches, and the linked folders (exactly those paths)."""
    skip = set(shutil.ignore_patterns(*IGNORE_NAMES)(folder, names))
    for rel in LINKED:
        target = ROOT / rel
        if Path(folder).resolve() == target.parent.resolve() and target.name in names:
            skip.add(target.name)
    return skip


def make_copy(base: Path) -> Path:
    dst = Path(tempfile.mkdtemp(prefix="visfm_mut_", dir=base))
    for name in COPIED:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dst / name, ignore=_ignore)
        elif src.exists():
            shutil.copy2(src, dst / name)
    for rel in LINKED:
        if (ROOT / rel).exists():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            os.symlink(ROOT / rel, dst / rel)
    share_numba_cache(dst)
    return dst


def share_numba_cache(dst: Path) -> None:
    """Copy numba's compiled kernels into the copy, so that it does not compile them again.

    numba keys its cache on the source file's modification time and size: copytree keeps both
    (copy2), so an untouched ``_kernels.py`` loads the shared entries, and a mutated one (other
    size or time) recompiles as it must.  Warm the cache first (any numba run on the tree).
    """
    src = ROOT / "visfm_gtsam" / "__pycache__"
    if not src.is_dir():
        return
    out = dst / "visfm_gtsam" / "__pycache__"
    out.mkdir(exist_ok=True)
    for f in src.iterdir():
        if f.suffix in (".nbi", ".nbc"):
            shutil.copy2(f, out / f.name)


def env_for(copy: Path, backend: str) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(copy) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["VISFM_BACKEND"] = backend
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env.pop("PYTEST_ADDOPTS", None)
    return env


def check_import(copy: Path, backend: str) -> str | None:
    """None if the copy is what gets imported, else the path that was imported."""
    r = subprocess.run([sys.executable, "-c", "import visfm_gtsam; print(visfm_gtsam.__file__)"], cwd=copy,
                       env=env_for(copy, backend), capture_output=True, text=True, timeout=120)
    path = r.stdout.strip()
    return None if path.startswith(str(copy)) else (path or r.stderr.strip()[-300:])


def run_tests(copy: Path, tests: tuple, backend: str, timeout: float) -> tuple[str, str]:
    args = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    try:
        r = subprocess.run(args, cwd=copy, env=env_for(copy, backend), capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", f"no result after {timeout:.0f} s"
    tail = [ln for ln in r.stdout.splitlines() if ln.strip()]
    failed = [ln.split(" - ")[0].replace("FAILED ", "").replace("ERROR ", "") for ln in tail
              if ln.startswith(("FAILED", "ERROR"))]
    summary = tail[-1] if tail else r.stderr.strip()[-200:]
    if r.returncode == 0:
        return "passed", summary
    if r.returncode == 5:
        return "no_tests", summary
    return "failed", (failed[0] if failed else summary)


def apply(copy: Path, m: Mutation) -> str | None:
    """Apply m in the copy; None on success, else why it is stale."""
    f = copy / m.path
    if not f.exists():
        return f"{m.path} does not exist"
    text = f.read_text()
    n = text.count(m.old)
    if n != 1:
        return f"snippet found {n} times in {m.path} (expected exactly once)"
    f.write_text(text.replace(m.old, m.new))
    return None


def run_mutation(base: Path, m: Mutation, timeout: float, keep: bool) -> Outcome:
    t0 = time.perf_counter()
    copy = make_copy(base)
    try:
        stale = apply(copy, m)
        if stale:
            return Outcome(m, "stale", time.perf_counter() - t0, stale)
        wrong = check_import(copy, m.backend)
        if wrong:
            return Outcome(m, "FAILED", time.perf_counter() - t0, f"imported {wrong}, not the copy")
        res, detail = run_tests(copy, m.tests, m.backend, timeout)
        result = {"failed": "caught", "timeout": "caught (timeout)", "passed": "MISSED",
                  "no_tests": "no tests"}[res]
        return Outcome(m, result, time.perf_counter() - t0, detail, str(copy) if keep else "")
    finally:
        if not keep:
            shutil.rmtree(copy, ignore_errors=True)


def run_baseline(base: Path, selected: list, timeout: float, jobs: int) -> list:
    """The distinct (tests, backend) selections of the mutations, on one unmodified copy: all must pass."""
    copy = make_copy(base)
    try:
        groups = sorted({(m.tests, m.backend) for m in selected})
        wrong = check_import(copy, "numpy")
        if wrong:
            return [Outcome(None, "FAILED", 0.0, f"imported {wrong}, not the copy")]

        def one(g):
            t0 = time.perf_counter()
            res, detail = run_tests(copy, g[0], g[1], timeout)
            return Outcome(None, res, time.perf_counter() - t0, detail, extra={"tests": g[0], "backend": g[1]})

        with ThreadPoolExecutor(max_workers=jobs) as ex:
            return list(ex.map(one, groups))
    finally:
        shutil.rmtree(copy, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="table on stderr; stdout is only the JSON object")
    ap.add_argument("--only", action="append", default=[], metavar="NAME", help="run only these (repeatable)")
    ap.add_argument("--jobs", type=int, default=2, help="parallel workers (default 2)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per test run (default 600)")
    ap.add_argument("--keep", action="store_true", help="keep the mutated copies (paths in the table)")
    ap.add_argument("--list", action="store_true", help="list the mutations and whether their snippets apply")
    ap.add_argument("--skip-baseline", action="store_true", help="do not run the unmodified baseline first")
    args = ap.parse_args(argv)
    table = sys.stderr if args.json else sys.stdout

    def say(*a):
        print(*a, file=table, flush=True)

    names = [m.name for m in MUTATIONS]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise SystemExit(f"duplicate mutation names: {sorted(dup)}")
    unknown = set(args.only) - set(names)
    if unknown:
        raise SystemExit(f"unknown mutation(s) {sorted(unknown)}; known: {', '.join(names)}")
    selected = [m for m in MUTATIONS if not args.only or m.name in args.only]
    # the front end is optional (added later): skip its mutations only when it is absent altogether
    selected = [m for m in selected if (ROOT / m.path).exists() or m.stage != "frontend"]
    if args.list:
        for m in selected:
            text = (ROOT / m.path).read_text() if (ROOT / m.path).exists() else ""
            n = text.count(m.old)
            say(f"{m.name:40s} {m.stage:10s} {m.path:40s} {'ok' if n == 1 else f'STALE ({n}x)'}")
        return 0
    base = Path(tempfile.mkdtemp(prefix="visfm_mutation_check_"))
    try:
        if not args.skip_baseline:
            say(f"baseline: {len({(m.tests, m.backend) for m in selected})} test selection(s) on an unmodified copy")
            base_out = run_baseline(base, selected, args.timeout, args.jobs)
            bad = [o for o in base_out if o.result != "passed"]
            for o in base_out:
                say(f"  {o.result:8s} {o.seconds:6.1f} s  {o.extra.get('backend', '')}  "
                    f"{' '.join(o.extra.get('tests', ()))}  {o.detail if o.result != 'passed' else ''}")
            if bad:
                # a failing baseline says nothing about the mutations: report it as what it is
                say("baseline FAILED: the unmodified tests fail here, so no mutation can be judged; fix the "
                    "tests (or the package) first")
                print(json.dumps({"baseline": "failed", "total": len(selected),
                                  "failing": [f"{o.extra.get('backend', '')}: {o.detail}" for o in bad]}))
                return 2
        with ThreadPoolExecutor(max_workers=args.jobs) as ex:
            outcomes = list(ex.map(lambda m: run_mutation(base, m, args.timeout, args.keep), selected))
    finally:
        if not args.keep:
            shutil.rmtree(base, ignore_errors=True)
    say("")
    say(f"| {'mutation':40s} | {'stage':10s} | {'result':16s} | {'s':>6s} | first failing test / detail")
    say(f"|{'-' * 42}|{'-' * 12}|{'-' * 18}|{'-' * 8}|{'-' * 40}")
    for o in outcomes:
        say(f"| {o.mutation.name:40s} | {o.mutation.stage:10s} | {o.result:16s} | {o.seconds:6.1f} | "
            f"{o.detail[:110]}{'  ' + o.copy if o.copy else ''}")
    caught = [o for o in outcomes if o.result.startswith("caught")]
    missed = [o.mutation.name for o in outcomes if not o.result.startswith("caught")]
    stages = sorted({o.mutation.stage for o in outcomes})
    say(f"\n{len(caught)} of {len(outcomes)} mutations caught over {len(stages)} stages ({', '.join(stages)})")
    print(json.dumps({"total": len(outcomes), "caught": len(caught), "missed": missed}))
    return 0 if not missed else 1


if __name__ == "__main__":
    raise SystemExit(main())
