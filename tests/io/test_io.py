"""Dataset readers/writers: the embedded EqVIO file, the EuRoC sample, TUM files, malformed inputs."""

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import EUROC_V102
from visfm_gtsam import DataFormatError, InputError
from visfm_gtsam.io import (GroundTruth, read_eqvio, read_euroc, read_euroc_camera_yaml, read_euroc_imu_yaml,
                            read_tum, write_tum)
from visfm_gtsam.lie import quat_to_rot, rot_to_quat, so3_exp, so3_log

EUROC = EUROC_V102


def fmt_error(exc_info, path, *parts):
    """The error names the file and every given part (column, key, line) in field or message."""
    err = exc_info.value
    assert isinstance(err, DataFormatError)
    assert str(path) in err.field, (err.field, str(err))
    for p in parts:
        assert p in str(err), (p, str(err))
    return err


def yaml_of(path):
    text = Path(path).read_text()
    return yaml.safe_load("\n".join(ln for ln in text.splitlines() if not ln.startswith("%")))


# ------------------------------------------------------------------------- eqvio


@pytest.fixture(scope="module")
def eqvio():
    return read_eqvio()


def test_eqvio_embedded_file_loads(eqvio):
    d = eqvio
    assert len(d.imu) == 6001
    assert d.imu.t[0] == 0.0 and d.imu.t[-1] == pytest.approx(30.0, abs=1e-6)
    assert np.median(np.diff(d.imu.t)) == pytest.approx(0.005, abs=1e-6)  # 200 Hz
    assert d.frame_times.shape == (601,)
    assert np.median(np.diff(d.frame_times)) == pytest.approx(0.05, abs=1e-6)  # 20 Hz
    assert np.unique(d.obs.point_id).size == 307
    assert len(d.obs) == 13316
    assert np.all(d.obs.cam == 0) and np.array_equal(d.obs.t, d.obs.frame_t)
    assert np.array_equal(np.unique(d.obs.t), d.frame_times)
    assert np.array_equal(np.unique(d.frame_index), np.arange(601))
    # the feature coordinates are undistorted: wider than the distorted normalized image
    cam = d.rig[0]
    assert d.obs.xy[:, 0].max() > (cam.width - 1 - cam.K[0, 2]) / cam.K[0, 0]
    # the vehicle is on the ground at the start: |acc| ~ 9.8
    assert np.linalg.norm(d.imu.acc[:200], axis=1).mean() == pytest.approx(9.81, abs=0.1)


def test_eqvio_camera_equals_meta_rows(eqvio):
    d, m = eqvio, eqvio.meta
    cam = d.rig[0]
    assert len(d.rig) == 1 and cam.dist is None and (cam.width, cam.height) == (752, 480)
    K = np.array([[float(m["camera_fx"]), 0, float(m["camera_cx"])],
                  [0, float(m["camera_fy"]), float(m["camera_cy"])], [0, 0, 1]])
    assert np.array_equal(cam.K, K)
    q = np.array([float(m[f"T_ci_q{c}"]) for c in "wxyz"])
    assert np.allclose(cam.R_imu_cam, quat_to_rot(q / np.linalg.norm(q))[0], atol=1e-15)
    assert np.array_equal(cam.p_imu_cam, [float(m[f"T_ci_t{c}"]) for c in "xyz"])
    assert d.t0_abs == float(m["t0_abs"])
    # it is EuRoC's cam0 T_BS (same Vicon-room calibration as the V1_02 sample)
    T_bs = np.array(yaml_of(EUROC / "mav0" / "cam0" / "sensor.yaml")["T_BS"]["data"]).reshape(4, 4)
    assert np.allclose(cam.T_imu_cam, T_bs, atol=1e-9)


def test_eqvio_default_path_is_gtsams_example_file():
    import gtsam

    from visfm_gtsam.io import default_eqvio_path

    assert default_eqvio_path().resolve() == Path(gtsam.findExampleDataFile("eqvio_processed_30s.csv")).resolve()


EQ_HEADER = ("row_type,t_abs,t_rel,seq,frame_idx,landmark_id,gx,gy,gz,ax,ay,az,bgx,bgy,bgz,bax,bay,baz,"
             "u_norm,v_norm,key,value")
EQ_META = {"measurement_space": "normalized", "t0_abs": "100.5", "camera_fx": "458.6", "camera_fy": "457.3",
           "camera_cx": "367.2", "camera_cy": "248.4", "T_ci_tx": "-0.02", "T_ci_ty": "-0.06", "T_ci_tz": "0.01",
           "T_ci_qw": "0.7071067811865476", "T_ci_qx": "0", "T_ci_qy": "0", "T_ci_qz": "0.7071067811865476"}


def eqvio_rows(n_imu=201, n_frames=5, n_lm=4, acc=(9.8, 0.1, -0.2), meta=None):
    """A small valid processed-EqVIO file as a list of lines (IMU 200 Hz, frames 20 Hz)."""
    lines = [EQ_HEADER]
    for k, v in (EQ_META if meta is None else meta).items():
        lines.append("meta" + "," * 20 + f"{k},{v}")
    rows = []
    for i in range(n_imu):
        t = i * 0.005
        rows.append((t, 0, f"imu,{100.5 + t!r},{t!r},{i},,,0.01,0.02,0.03,{acc[0]},{acc[1]},{acc[2]},0,0,0,0,0,0,,,,"))
    for f in range(n_frames):
        t = f * 0.05
        for j in range(n_lm):
            rows.append((t, -1, f"vision_feature,{100.5 + t!r},{t!r},0,{f},{j + 1},,,,,,,,,,,,,"
                                f"{0.1 * j - 0.1 + 0.001 * f!r},{0.05 * j!r},,"))
    rows.sort(key=lambda r: (r[0], r[1]))
    return lines + [r[2] for r in rows]


def write_lines(path, lines):
    path.write_text("\n".join(lines) + "\n")
    return path


def test_eqvio_small_file_loads(tmp_path):
    p = write_lines(tmp_path / "eq.csv", eqvio_rows())
    d = read_eqvio(p)
    assert len(d.imu) == 201 and len(d.obs) == 20 and d.frame_times.shape == (5,)
    assert d.t0_abs == 100.5 and d.path == p
    assert np.allclose(d.rig[0].R_imu_cam, so3_exp(np.array([0, 0, np.pi / 2])), atol=1e-12)
    # gzip-compressed works as well
    pg = tmp_path / "eq.csv.gz"
    pg.write_bytes(gzip.compress(p.read_bytes()))
    assert np.array_equal(read_eqvio(pg).imu.acc, d.imu.acc)


def _mutate(lines, pred, fn):
    out, done = [], False
    for ln in lines:
        if not done and pred(ln):
            ln = fn(ln)
            done = True
        if ln is not None:
            out.append(ln)
    assert done
    return out


def _set_cell(ln, col, value):
    c = ln.split(",")
    c[EQ_HEADER.split(",").index(col)] = value
    return ",".join(c)


EQ_CASES = {
    "missing column": (lambda L: [",".join(x for i, x in enumerate(ln.split(",")) if i != 18) for ln in L],
                       ("header", "u_norm")),
    "missing meta key": (lambda L: [ln for ln in L if ",camera_fx," not in ln], ("camera_fx", "missing")),
    "non-numeric meta": (lambda L: _mutate(L, lambda s: ",T_ci_qw," in s, lambda s: s.replace("0.7071067811865476",
                                                                                              "abc")),
                         ("T_ci_qw", "abc")),
    "non-unit quaternion": (lambda L: _mutate(L, lambda s: ",T_ci_qw," in s, lambda s: s.rsplit(",", 1)[0] + ",2"),
                            ("T_ci_q", "unit quaternion")),
    "non-numeric cell": (lambda L: _mutate(L, lambda s: s.startswith("imu,") and ",7," in s,
                                           lambda s: _set_cell(s, "gy", "x1")), ("gy", "'x1'", "line")),
    "empty cell": (lambda L: _mutate(L, lambda s: s.startswith("imu,") and ",9," in s,
                                     lambda s: _set_cell(s, "az", "")), ("az", "line")),
    "nan cell": (lambda L: _mutate(L, lambda s: s.startswith("vision_feature,"),
                                   lambda s: _set_cell(s, "u_norm", "nan")), ("u_norm", "finite", "line")),
    "duplicate imu time": (lambda L: _mutate(L, lambda s: s.startswith("imu,") and ",12," in s,
                                             lambda s: _set_cell(s, "t_rel", repr(11 * 0.005))),
                           ("t_rel", "duplicate", "line")),
    "imu time going back": (lambda L: _mutate(L, lambda s: s.startswith("imu,") and ",12," in s,
                                              lambda s: _set_cell(s, "t_rel", "0.01")), ("t_rel", "back")),
    "imu gap": (lambda L: [ln for ln in L if not (ln.startswith("imu,") and 0.3 < float(ln.split(",")[2]) < 0.5)],
                ("t_rel", "gap")),
    "acc in g": (None, ("ax", "units of g")),
    "unknown row type": (lambda L: _mutate(L, lambda s: s.startswith("imu,"), lambda s: "imux" + s[3:]),
                         ("row_type", "imux")),
    "landmark twice in a frame": (lambda L: _mutate(L, lambda s: s.startswith("vision_feature,") and ",0,2,2," in s,
                                                    lambda s: _set_cell(s, "landmark_id", "1")),
                                  ("landmark_id", "twice")),
    "frame rows disagree on time": (lambda L: _mutate(L, lambda s: s.startswith("vision_feature,") and ",0,3,2," in s,
                                                      lambda s: _set_cell(s, "t_rel", "0.151")),
                                    ("t_rel", "one time per frame")),
    "pixel measurement space": (lambda L: _mutate(L, lambda s: ",measurement_space," in s,
                                                  lambda s: s.replace("normalized", "pixels")),
                                ("measurement_space", "pixels")),
    "wrong cell count": (lambda L: _mutate(L, lambda s: s.startswith("imu,"), lambda s: s + ",1"),
                         ("line", "cells")),
}


@pytest.mark.parametrize("case", sorted(EQ_CASES))
def test_eqvio_malformed(tmp_path, case):
    mutate, parts = EQ_CASES[case]
    lines = eqvio_rows(acc=(1.0, 0.01, -0.02)) if mutate is None else mutate(eqvio_rows())
    p = write_lines(tmp_path / "eq.csv", lines)
    with pytest.raises(DataFormatError) as ei:
        read_eqvio(p)
    fmt_error(ei, p, *parts)


def test_eqvio_missing_file(tmp_path):
    with pytest.raises(DataFormatError) as ei:
        read_eqvio(tmp_path / "nope.csv")
    fmt_error(ei, tmp_path / "nope.csv", "no such file")


def test_eqvio_imu_gap_can_be_accepted(tmp_path):
    lines = EQ_CASES["imu gap"][0](eqvio_rows())
    d = read_eqvio(write_lines(tmp_path / "eq.csv", lines), max_imu_gap=0.5)
    assert np.diff(d.imu.t).max() == pytest.approx(0.2, abs=1e-9)


# ------------------------------------------------------------------------- EuRoC


@pytest.fixture(scope="module")
def euroc():
    return read_euroc(EUROC)


def test_euroc_sample_loads(euroc):
    d = euroc
    assert d.path.name == "mav0"
    assert len(d.imu) == 7999 and d.imu.t[0] == 0.0
    assert np.all(np.diff(d.imu.t) == pytest.approx(0.005, abs=1e-12))
    assert d.t0_ns == 1403715523912140000 and d.t0_abs == pytest.approx(1403715523.91214, abs=1e-6)
    gt = d.ground_truth
    assert len(gt) == 1560
    assert gt.t[0] == pytest.approx(1.01, abs=1e-12) and gt.t[-1] == pytest.approx(39.985, abs=1e-12)
    assert np.allclose(np.linalg.norm(gt.q_w, axis=1), 1.0, atol=1e-15)
    assert np.allclose(gt.R_w, quat_to_rot(gt.q_w))
    # biases: gyro z ~0.076 rad/s (README: ~0.08)
    assert gt.gyro_bias[:, 2].mean() == pytest.approx(0.0758, abs=5e-4)
    assert np.median(np.linalg.norm(d.imu.acc, axis=1)) == pytest.approx(9.81, abs=0.1)


def test_euroc_noise_params_equal_yaml(euroc):
    y = yaml_of(EUROC / "mav0" / "imu0" / "sensor.yaml")
    n = euroc.imu_noise
    assert n.gyro_noise_density == y["gyroscope_noise_density"] == 1.6968e-04
    assert n.gyro_random_walk == y["gyroscope_random_walk"]
    assert n.acc_noise_density == y["accelerometer_noise_density"]
    assert n.acc_random_walk == y["accelerometer_random_walk"]
    assert n.rate_hz == 200.0
    assert np.array_equal(euroc.T_body_imu, np.eye(4))


@pytest.mark.parametrize("i", [0, 1])
def test_euroc_camera_calibration_equals_yaml(euroc, i):
    y = yaml_of(EUROC / "mav0" / f"cam{i}" / "sensor.yaml")
    cam = euroc.rig[i]
    fu, fv, cu, cv = y["intrinsics"]
    assert np.array_equal(cam.K, [[fu, 0, cu], [0, fv, cv], [0, 0, 1]])
    assert np.array_equal(cam.dist, y["distortion_coefficients"])
    assert (cam.width, cam.height) == tuple(y["resolution"]) == (752, 480)
    assert np.array_equal(cam.T_imu_cam, np.array(y["T_BS"]["data"]).reshape(4, 4))
    assert euroc.camera_names[i] == f"cam{i}" and euroc.camera_rates[i] == y["rate_hz"] == 20
    assert euroc.camera_times[i] is None  # no images in the sample


def test_euroc_accepts_mav0_and_plain_csv(tmp_path, euroc):
    d2 = read_euroc(EUROC / "mav0")
    assert np.array_equal(d2.imu.acc, euroc.imu.acc)
    root = tmp_path / "seq"
    shutil.copytree(EUROC, root)
    for sub in ("imu0", "state_groundtruth_estimate0"):
        gz = root / "mav0" / sub / "data.csv.gz"
        (gz.parent / "data.csv").write_bytes(gzip.decompress(gz.read_bytes()))
        gz.unlink()
    d3 = read_euroc(root)
    assert np.array_equal(d3.imu.gyro, euroc.imu.gyro) and np.array_equal(d3.ground_truth.v_w, euroc.ground_truth.v_w)


def test_euroc_gt_sign_convention(euroc):
    """corrected = measured - bias: gyro minus the GT bias matches the GT angular rate."""
    gt, imu = euroc.ground_truth, euroc.imu
    dt = np.diff(gt.t)
    w_gt = so3_log(np.einsum("nji,njk->nik", gt.R_w[:-1], gt.R_w[1:])) / dt[:, None]
    tm = 0.5 * (gt.t[1:] + gt.t[:-1])
    w_meas = np.column_stack([np.interp(tm, imu.t, imu.gyro[:, k]) for k in range(3)])
    minus = np.sqrt(np.mean((w_meas - gt.gyro_bias[:-1] - w_gt) ** 2))
    plus = np.sqrt(np.mean((w_meas + gt.gyro_bias[:-1] - w_gt) ** 2))
    assert minus < 0.015 < 0.05 < plus


def test_ground_truth_interpolation(euroc):
    gt = euroc.ground_truth
    s = gt.at(gt.t)  # exact at the samples
    for name in ("p_w", "q_w", "R_w", "v_w", "gyro_bias", "acc_bias"):
        assert np.array_equal(getattr(s, name), getattr(gt, name)), name
    # continuous: just before / after a sample
    k = np.arange(10, 1500, 37)
    for eps in (-1e-7, 1e-7):
        s = gt.at(gt.t[k] + eps)
        assert np.abs(s.p_w - gt.p_w[k]).max() < 1e-5
        assert np.abs(s.v_w - gt.v_w[k]).max() < 1e-4
        assert np.abs(np.abs(np.einsum("ni,ni->n", s.q_w, gt.q_w[k])) - 1).max() < 1e-10
    # midpoint: linear position, rotation half-way along the geodesic
    tm = 0.5 * (gt.t[k] + gt.t[k + 1])
    s = gt.at(tm)
    assert np.allclose(s.p_w, 0.5 * (gt.p_w[k] + gt.p_w[k + 1]), atol=1e-12)
    a = np.linalg.norm(so3_log(np.einsum("nji,njk->nik", gt.R_w[k], s.R_w)), axis=1)
    b = np.linalg.norm(so3_log(np.einsum("nji,njk->nik", s.R_w, gt.R_w[k + 1])), axis=1)
    assert np.allclose(a, b, atol=1e-9) and np.all(a > 0)
    assert np.allclose(np.linalg.norm(s.q_w, axis=1), 1.0, atol=1e-12)
    with pytest.raises(InputError, match="inside the ground truth"):
        gt.at(0.5)


def test_ground_truth_slerp_takes_short_way():
    q = np.array([[1.0, 0, 0, 0], [-np.cos(0.1), 0, 0, -np.sin(0.1)]])  # same as +0.2 rad about z, sign flipped
    gt = GroundTruth(t=[0.0, 1.0], p_w=np.zeros((2, 3)), q_w=q, v_w=np.zeros((2, 3)), gyro_bias=np.zeros((2, 3)),
                     acc_bias=np.zeros((2, 3)))
    s = gt.at([0.5, 1.0])
    assert np.allclose(so3_log(s.R_w[0]), [0, 0, 0.1], atol=1e-12)
    assert np.array_equal(s.q_w[1], q[1])


# ---------------------------------------------------------- malformed EuRoC files


@pytest.fixture
def small_euroc(tmp_path):
    """A 2 s copy of the sample (plain CSVs) to break in every test."""
    root = tmp_path / "V1"
    shutil.copytree(EUROC, root)
    for sub, n in (("imu0", 401), ("state_groundtruth_estimate0", 81)):
        gz = root / "mav0" / sub / "data.csv.gz"
        text = gzip.decompress(gz.read_bytes()).decode()
        (gz.parent / "data.csv").write_text("\n".join(text.splitlines()[:n]) + "\n")
        gz.unlink()
    read_euroc(root)  # valid as made
    return root / "mav0"


def _edit_csv(path, fn):
    lines = path.read_text().splitlines()
    path.write_text("\n".join(fn(lines)) + "\n")
    return path


def _edit_cell(lines, row, col, value):
    c = lines[row].split(",")
    c[col] = value
    lines[row] = ",".join(c)
    return lines


IMU = "imu0/data.csv"
GT = "state_groundtruth_estimate0/data.csv"
CSV_CASES = {
    "imu missing column": (IMU, lambda L: [",".join(ln.split(",")[:6]) for ln in L], ("header", "a_RS_S_z")),
    "imu non-numeric": (IMU, lambda L: _edit_cell(L, 10, 2, "1.2.3"), ("w_RS_S_y", "'1.2.3'", "line 11")),
    "imu nan": (IMU, lambda L: _edit_cell(L, 20, 4, "NaN"), ("a_RS_S_x", "finite", "line 21")),
    "imu non-integer timestamp": (IMU, lambda L: _edit_cell(L, 5, 0, "1403715523.9"), ("timestamp", "line 6")),
    "imu duplicate timestamp": (IMU, lambda L: _edit_cell(L, 30, 0, L[29].split(",")[0]),
                                ("timestamp", "duplicate", "line 31")),
    "imu decreasing timestamp": (IMU, lambda L: L[:30] + [L[31], L[30]] + L[32:], ("timestamp", "back", "line 32")),
    "imu gap": (IMU, lambda L: L[:50] + L[70:], ("timestamp", "gap", "lines 50 and 51")),
    "imu acc in g": (IMU, lambda L: L[:1] + [",".join(c.split(",")[:4] + [repr(float(x) / 9.81) for x in
                                                                        c.split(",")[4:]]) for c in L[1:]],
                     ("a_RS_S_x", "units of g")),
    "imu short row": (IMU, lambda L: L[:40] + [",".join(L[40].split(",")[:5])] + L[41:], ("line 41", "cells")),
    "imu empty": (IMU, lambda L: L[:1], ("rows",)),
    "gt missing column": (GT, lambda L: [",".join(ln.split(",")[:11]) for ln in L], ("header", "b_w_RS_S_x")),
    "gt non-numeric": (GT, lambda L: _edit_cell(L, 7, 9, "fast"), ("v_RS_R_y", "'fast'", "line 8")),
    "gt duplicate timestamp": (GT, lambda L: L[:12] + [L[11]] + L[12:], ("timestamp", "duplicate", "line 13")),
    "gt non-unit quaternion": (GT, lambda L: _edit_cell(L, 3, 4, "0.9"), ("q_RS_w", "unit", "line 4")),
}


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_euroc_malformed_csv(small_euroc, case):
    rel, fn, parts = CSV_CASES[case]
    path = _edit_csv(small_euroc / rel, fn)
    with pytest.raises(DataFormatError) as ei:
        read_euroc(small_euroc)
    fmt_error(ei, path, *parts)


CAM = "cam1/sensor.yaml"
IMUY = "imu0/sensor.yaml"
YAML_CASES = {
    "malformed yaml": (CAM, lambda s: s.replace("rate_hz: 20", "rate_hz: [20"), ("yaml", "line")),
    "not a mapping": (CAM, lambda s: "%YAML:1.0\n- 1\n- 2\n", ("yaml", "mapping")),
    "missing intrinsics": (CAM, lambda s: s.replace("intrinsics:", "intrinsix:"), ("intrinsics", "missing")),
    "intrinsics size": (CAM, lambda s: s.replace("[457.587, 456.134, 379.999, 255.238]", "[457.587, 456.134, 379.999]"),
                        ("intrinsics", "4 numbers", "3 values")),
    "intrinsics non-numeric": (CAM, lambda s: s.replace("456.134", "abc"), ("intrinsics[1]", "abc")),
    "resolution size": (CAM, lambda s: s.replace("[752, 480]", "[752, 480, 3]"), ("resolution",)),
    "T_BS rows": (CAM, lambda s: s.replace("rows: 4", "rows: 3"), ("T_BS", "4x4", "rows: 3")),
    "T_BS data size": (CAM, lambda s: s.replace("0.0, 0.0, 0.0, 1.0]", "0.0, 0.0, 1.0]"), ("T_BS.data", "16")),
    "T_BS not rigid": (CAM, lambda s: s.replace("0.999598781151", "0.9"), ("T_BS", "rigid")),
    "T_BS missing": (CAM, lambda s: s.replace("T_BS:", "T_XX:"), ("T_BS", "missing")),
    "distortion model": (CAM, lambda s: s.replace("radial-tangential", "fov"),
                         ("distortion_model", "'fov'")),
    "distortion size": (CAM, lambda s: s.replace("[-0.28368365,", "[-0.28368365, 0.1, 0.2,"),
                        ("distortion_coefficients", "6 values")),
    "camera model": (CAM, lambda s: s.replace("pinhole", "omni"), ("camera_model", "omni")),
    "imu missing noise key": (IMUY, lambda s: s.replace("gyroscope_random_walk", "gyro_rw"),
                              ("gyroscope_random_walk", "missing")),
    "imu non-numeric noise": (IMUY, lambda s: s.replace("2.0000e-3", "lots"), ("accelerometer_noise_density",
                                                                               "lots")),
    "imu negative noise": (IMUY, lambda s: s.replace("3.0000e-3", "-3.0e-3"), ("accelerometer_random_walk",
                                                                               "non-negative")),
    "imu T_BS size": (IMUY, lambda s: s.replace("cols: 4", "cols: 3"), ("T_BS", "cols: 3")),
    "imu T_BS not identity with gt": (IMUY, lambda s: s.replace("data: [1.0, 0.0, 0.0, 0.0,",
                                                                "data: [1.0, 0.0, 0.0, 0.1,"), ("T_BS", "identity")),
}


@pytest.mark.parametrize("case", sorted(YAML_CASES))
def test_euroc_malformed_yaml(small_euroc, case):
    rel, fn, parts = YAML_CASES[case]
    path = small_euroc / rel
    path.write_text(fn(path.read_text()))
    with pytest.raises(DataFormatError) as ei:
        read_euroc(small_euroc)
    fmt_error(ei, path, *parts)


def test_euroc_missing_files(small_euroc, tmp_path):
    (small_euroc / "cam1" / "sensor.yaml").unlink()
    with pytest.raises(DataFormatError) as ei:
        read_euroc(small_euroc)
    fmt_error(ei, small_euroc / "cam1" / "sensor.yaml", "no such file")
    (small_euroc / IMU).unlink()
    with pytest.raises(DataFormatError) as ei:
        read_euroc(small_euroc)
    fmt_error(ei, small_euroc / IMU, "no such file")
    with pytest.raises(DataFormatError) as ei:
        read_euroc(tmp_path / "nowhere")
    fmt_error(ei, tmp_path / "nowhere", "no such")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataFormatError) as ei:
        read_euroc(tmp_path / "empty")
    fmt_error(ei, tmp_path / "empty", "mav0")


def test_euroc_corrupt_gzip(small_euroc):
    (small_euroc / IMU).unlink()
    gz = small_euroc / (IMU + ".gz")
    gz.write_bytes(b"\x1f\x8b\x08\x00not really gzip")
    with pytest.raises(DataFormatError) as ei:
        read_euroc(small_euroc)
    fmt_error(ei, gz, "readable")


def test_euroc_optional_parts(small_euroc):
    shutil.rmtree(small_euroc / "state_groundtruth_estimate0")
    shutil.rmtree(small_euroc / "cam1")
    (small_euroc / "cam0" / "data.csv").write_text(
        "#timestamp [ns],filename\n1403715523962140000,a.png\n1403715524012140000,b.png\n")
    d = read_euroc(small_euroc)
    assert d.ground_truth is None and len(d.rig) == 1
    assert np.allclose(d.camera_times[0], [0.05, 0.1], atol=1e-12)
    shutil.rmtree(small_euroc / "cam0")
    assert read_euroc(small_euroc).rig is None


def test_euroc_yaml_helpers():
    noise, T = read_euroc_imu_yaml(EUROC / "mav0" / "imu0" / "sensor.yaml")
    assert noise.acc_random_walk == 3.0e-3 and np.array_equal(T, np.eye(4))
    cam, rate = read_euroc_camera_yaml(EUROC / "mav0" / "cam0" / "sensor.yaml")
    assert rate == 20 and cam.K[0, 0] == 458.654


# --------------------------------------------------------------------------- TUM


def test_tum_round_trip(tmp_path, euroc):
    gt = euroc.ground_truth
    t = gt.t + euroc.t0_abs
    p = write_tum(tmp_path / "traj.txt", t, gt.p_w, gt.R_w)
    tr = read_tum(p)
    assert np.array_equal(tr.t, t) and np.array_equal(tr.p_w, gt.p_w)
    assert np.allclose(tr.R_w, gt.R_w, atol=1e-15)
    assert np.array_equal(tr.q_w, rot_to_quat(gt.R_w))
    # quaternion input: bit-exact
    write_tum(tmp_path / "q.txt", t, gt.p_w, gt.q_w)
    tq = read_tum(tmp_path / "q.txt")
    assert np.array_equal(tq.q_w, gt.q_w) and np.array_equal(tq.t, t)
    # gzip
    write_tum(tmp_path / "q.txt.gz", t, gt.p_w, gt.q_w)
    assert np.array_equal(read_tum(tmp_path / "q.txt.gz").p_w, gt.p_w)


def test_tum_line_format(tmp_path):
    R = so3_exp(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi / 2]]))
    p = write_tum(tmp_path / "t.txt", [1.5, 2.0], [[1, 2, 3], [0.1, 0.2, 0.3]], R)
    lines = p.read_text().splitlines()
    assert lines[0].split() == ["1.5", "1.0", "2.0", "3.0", "0.0", "0.0", "0.0", "1.0"]  # qx qy qz qw
    qz = [float(x) for x in lines[1].split()[4:]]
    assert np.allclose(qz, [0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    # comments, blank lines and commas are accepted when reading
    (tmp_path / "c.txt").write_text("# t tx ty tz qx qy qz qw\n\n1,0,0,0,0,0,0,1\n2,1,0,0,0,0,0,1\n")
    assert np.array_equal(read_tum(tmp_path / "c.txt").p_w[1], [1, 0, 0])


TUM_CASES = {
    "cells": ("1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n", ("line 2", "8")),
    "non-numeric": ("1 0 0 0 0 0 0 1\n2 0 x 0 0 0 0 1\n", ("ty", "'x'", "line 2")),
    "nan": ("1 0 0 0 0 0 0 1\n2 0 0 nan 0 0 0 1\n", ("tz", "finite", "line 2")),
    "duplicate time": ("# c\n1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", ("'t'", "duplicate", "line 3")),
    "not unit": ("1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 2\n", ("qx qy qz qw", "unit", "line 2")),
    "empty": ("# nothing\n", ("rows",)),
}


@pytest.mark.parametrize("case", sorted(TUM_CASES))
def test_tum_malformed(tmp_path, case):
    text, parts = TUM_CASES[case]
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(DataFormatError) as ei:
        read_tum(p)
    fmt_error(ei, p, *parts)


def test_tum_missing_file_and_bad_input(tmp_path):
    with pytest.raises(DataFormatError) as ei:
        read_tum(tmp_path / "none.txt")
    fmt_error(ei, tmp_path / "none.txt", "no such file")
    with pytest.raises(InputError, match="R_or_q"):
        write_tum(tmp_path / "x.txt", [0.0], [[0, 0, 0]], np.ones((1, 3, 3)))
    with pytest.raises(InputError, match="R_or_q"):
        write_tum(tmp_path / "x.txt", [0.0], [[0, 0, 0]], [[2.0, 0, 0, 0]])
    with pytest.raises(InputError, match="p: expected shape"):
        write_tum(tmp_path / "x.txt", [0.0, 1.0], [[0, 0, 0]], np.eye(3)[None].repeat(2, 0))
    with pytest.raises(InputError, match="strictly increasing"):
        write_tum(tmp_path / "x.txt", [1.0, 1.0], np.zeros((2, 3)), np.eye(3)[None].repeat(2, 0))
