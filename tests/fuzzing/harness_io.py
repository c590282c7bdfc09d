"""Random malformed dataset files and command lines (tests/test_fuzz_io_cli.py, scripts/fuzz_pipeline.py).

* :func:`random_malformed_file`: writes a small *valid* processed-EqVIO CSV,
  TUM trajectory or EuRoC ASL folder into a folder, damages it (a dropped
  column, a NaN or non-numeric cell, times going back or repeated, an
  accelerometer in g or timestamps in seconds, a short row, an IMU gap, a
  missing key, malformed YAML, a non-rigid extrinsic, garbage bytes, a
  truncated or corrupted gzip stream, an empty file ...) and returns a thunk
  that reads it with ``read_eqvio`` / ``read_tum`` / ``read_euroc`` /
  ``load_recording``.  ``must_fail`` cases must raise
  :class:`DataFormatError` (or :class:`InputError`); the byte-level ones
  (random truncation, flipped bytes, deleted or repeated lines) may also
  load, but never raise anything else.
* :func:`random_bad_argv`: a ``visfm`` argument vector with at least one
  mistake (unknown command or option, missing or malformed values, bad
  DATA, --out under a file, bad --config / --set ...); ``visfm_gtsam.cli.main``
  must exit 2 with one stderr line (0 for ``--help``), never a traceback.
"""

from __future__ import annotations

import gzip
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["FileCase", "random_malformed_file", "random_bad_argv", "write_valid_files", "FILE_KINDS"]

EQ_HEADER = ("row_type,t_abs,t_rel,seq,frame_idx,landmark_id,gx,gy,gz,ax,ay,az,bgx,bgy,bgz,bax,bay,baz,"
             "u_norm,v_norm,key,value")
EQ_META = {"measurement_space": "normalized", "t0_abs": "100.5", "camera_fx": "458.6", "camera_fy": "457.3",
           "camera_cx": "367.2", "camera_cy": "248.4", "T_ci_tx": "-0.02", "T_ci_ty": "-0.06", "T_ci_tz": "0.01",
           "T_ci_qw": "0.7071067811865476", "T_ci_qx": "0", "T_ci_qy": "0", "T_ci_qz": "0.7071067811865476"}
IMU_YAML = """%YAML:1.0
sensor_type: imu
T_BS:
  cols: 4
  rows: 4
  data: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
rate_hz: 200
gyroscope_noise_density: 1.6968e-04
gyroscope_random_walk: 1.9393e-05
accelerometer_noise_density: 2.0000e-3
accelerometer_random_walk: 3.0000e-3
"""
CAM_YAML = """%YAML:1.0
sensor_type: camera
T_BS:
  cols: 4
  rows: 4
  data: [0.0, -1.0, 0.0, -0.02, 1.0, 0.0, 0.0, -0.06, 0.0, 0.0, 1.0, 0.01, 0.0, 0.0, 0.0, 1.0]
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375]
distortion_model: radial-tangential
distortion_coefficients: [-0.28, 0.07, 0.0002, 1.8e-05]
"""
IMU_CSV_HEADER = "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1]," \
                 "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
GT_CSV_HEADER = "#timestamp,p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []," \
                "v_RS_R_x [m s^-1],v_RS_R_y [m s^-1],v_RS_R_z [m s^-1],b_w_RS_S_x [rad s^-1],b_w_RS_S_y [rad s^-1]," \
                "b_w_RS_S_z [rad s^-1],b_a_RS_S_x [m s^-2],b_a_RS_S_y [m s^-2],b_a_RS_S_z [m s^-2]"
NS0 = 1403715523912143104


def _eqvio_lines(rng) -> list:
    lines = [EQ_HEADER] + ["meta" + "," * 20 + f"{k},{v}" for k, v in EQ_META.items()]
    rows = []
    for i in range(201):
        t = i * 0.005
        a = np.array([9.8, 0.1, -0.2]) + rng.normal(0, 0.05, 3)
        acc = f"{float(a[0])!r},{float(a[1])!r},{float(a[2])!r}"
        rows.append((t, 0, f"imu,{100.5 + t!r},{t!r},{i},,,0.01,0.02,0.03,{acc},0,0,0,0,0,0,,,,"))
    for f in range(5):
        t = f * 0.05
        for j in range(4):
            rows.append((t, -1, f"vision_feature,{100.5 + t!r},{t!r},0,{f},{j + 1},,,,,,,,,,,,,"
                                f"{0.1 * j - 0.1 + 0.001 * f!r},{0.05 * j!r},,"))
    rows.sort(key=lambda r: (r[0], r[1]))
    return lines + [r[2] for r in rows]


def _tum_lines(rng) -> list:
    out = ["# t tx ty tz qx qy qz qw"]
    for i in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        p = rng.normal(size=3)
        out.append(" ".join(repr(float(x)) for x in (1.5 + 0.05 * i, *p, *q[1:], q[0])))
    return out


def _imu_csv_lines(rng, n=201) -> list:
    out = [IMU_CSV_HEADER]
    for i in range(n):
        w = rng.normal(0, 0.05, 3)
        a = np.array([9.8, 0.1, -0.2]) + rng.normal(0, 0.05, 3)
        out.append(",".join([str(NS0 + 5_000_000 * i)] + [repr(float(x)) for x in (*w, *a)]))
    return out


def _gt_csv_lines(rng, n=41) -> list:
    out = [GT_CSV_HEADER]
    for i in range(n):
        q = np.array([1.0, 0.01 * i, 0.0, 0.0])
        q /= np.linalg.norm(q)
        vals = [0.1 * i, 0.0, 1.0, *q, 0.5, 0.0, 0.0, 0.0, 0.02, 0.07, -0.01, 0.1, 0.09]
        out.append(",".join([str(NS0 + 25_000_000 * i)] + [repr(float(x)) for x in vals]))
    return out


def write_valid_files(folder: Path, rng: np.random.Generator) -> dict:
    """Write a valid EqVIO CSV, TUM file and EuRoC folder (with ground truth) under ``folder``; their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    eq = folder / "eq.csv"
    eq.write_text("\n".join(_eqvio_lines(rng)) + "\n")
    tum = folder / "traj.txt"
    tum.write_text("\n".join(_tum_lines(rng)) + "\n")
    mav0 = folder / "euroc" / "mav0"
    for sub in ("imu0", "cam0", "state_groundtruth_estimate0"):
        (mav0 / sub).mkdir(parents=True, exist_ok=True)
    (mav0 / "imu0" / "data.csv").write_text("\n".join(_imu_csv_lines(rng)) + "\n")
    (mav0 / "imu0" / "sensor.yaml").write_text(IMU_YAML)
    (mav0 / "cam0" / "sensor.yaml").write_text(CAM_YAML)
    (mav0 / "state_groundtruth_estimate0" / "data.csv").write_text("\n".join(_gt_csv_lines(rng)) + "\n")
    return {"eqvio": eq, "tum": tum, "euroc": folder / "euroc"}


@dataclass(frozen=True, eq=False)
class FileCase:
    read: Callable[[], object]
    label: str
    must_fail: bool


def _split(line: str, sep: str) -> list:
    return line.split(sep) if sep else line.split()


def _join(cells: list, sep: str) -> str:
    return (sep or " ").join(cells)


def _data_rows(lines: list, prefix: str | None = None) -> list:
    return [i for i, ln in enumerate(lines) if ln and not ln.startswith("#") and not ln.startswith("row_type")
            and not ln.startswith("meta") and (prefix is None or ln.startswith(prefix))]


def _text_damage(rng, lines: list, sep: str, kind: str, numeric_cols: list, time_col: int, acc_cols: list,
                 data_prefix: str | None):
    """(new lines, label, must_fail) for one table-level damage."""
    rows = _data_rows(lines, data_prefix)
    i = int(rng.choice(rows))
    cells = _split(lines[i], sep)
    out = list(lines)
    if kind == "drop_column":
        j = int(rng.choice(numeric_cols))
        hdr = 0 if lines[0].startswith(("#", "row_type")) else None
        if hdr is None:  # TUM without a header: every row loses a cell
            out = [_join([c for k, c in enumerate(_split(ln, sep)) if k != j], sep) if ln and not ln.startswith("#")
                   else ln for ln in lines]
        else:
            out = [_join([c for k, c in enumerate(_split(ln, sep)) if k != j], sep) if ln else ln for ln in lines]
        return out, f"drop column {j}", True
    if kind == "nan_cell":
        cells[int(rng.choice(numeric_cols))] = str(rng.choice(["nan", "NaN", "inf", "-inf"]))
    elif kind == "text_cell":
        cells[int(rng.choice(numeric_cols))] = str(rng.choice(["x1", "1.2.3", "", "--", "0x1g", "1e"]))
    elif kind == "time_back":
        k = rows.index(i)
        if k == 0:
            i, k = rows[1], 1
            cells = _split(lines[i], sep)
        prev = _split(lines[rows[k - 1]], sep)[time_col]
        cells[time_col] = prev if rng.random() < 0.5 else _dec(prev)
    elif kind == "short_row":
        cells = cells[: int(rng.integers(1, len(cells) - 1))]
    elif kind == "long_row":
        cells = cells + ["1"] * int(rng.integers(1, 3))
    elif kind == "acc_in_g":
        for r in rows:
            c = _split(out[r], sep)
            for j in acc_cols:
                c[j] = repr(float(c[j]) / 9.80665)
            out[r] = _join(c, sep)
        return out, "acc in g", True
    else:  # pragma: no cover
        raise ValueError(kind)
    out[i] = _join(cells, sep)
    return out, kind, True


def _dec(cell: str) -> str:
    v = float(cell)
    return str(int(v) - 1_000_000) if cell.strip().lstrip("-").isdigit() else repr(v - 0.001)


TABLE_DAMAGE = ("drop_column", "nan_cell", "text_cell", "time_back", "short_row", "long_row")


def _bytes_damage(rng, raw: bytes, kind: str) -> tuple[bytes, bool]:
    if kind == "garbage":
        return b"\xff\xfe" + rng.integers(0, 256, int(rng.integers(0, 400)), dtype=np.uint8).tobytes(), True
    if kind == "empty":
        return b"", True
    if kind == "truncate":
        return raw[: int(rng.integers(0, len(raw)))], False
    if kind == "flip":
        b = bytearray(raw)
        for _ in range(int(rng.integers(1, 6))):
            b[int(rng.integers(len(b)))] = int(rng.integers(0, 256))
        return bytes(b), False
    if kind == "lines":
        lines = raw.split(b"\n")
        for _ in range(int(rng.integers(1, 4))):
            j = int(rng.integers(len(lines)))
            if rng.random() < 0.5:
                del lines[j]
            else:
                lines.insert(j, lines[j])
        return b"\n".join(lines), False
    raise ValueError(kind)  # pragma: no cover


BYTE_DAMAGE = ("garbage", "empty", "truncate", "flip", "lines")


def _gzip_damage(rng, raw: bytes) -> tuple[bytes, str]:
    gz = gzip.compress(raw)
    if rng.random() < 0.5:
        return gz[: int(rng.integers(0, len(gz) - 1))], "gzip truncated"
    b = bytearray(gz)
    j = int(rng.integers(10, len(b) - 8))
    b[j] ^= int(rng.integers(1, 256))
    return bytes(b), "gzip corrupted"


def random_malformed_file(rng: np.random.Generator, folder: Path) -> FileCase:
    """A damaged dataset file under ``folder`` (a fresh subfolder per call) and the thunk that reads it."""
    from visfm_gtsam.io import read_eqvio, read_euroc, read_tum
    from visfm_gtsam.recording import load_recording

    folder = Path(folder) / f"case{int(rng.integers(1 << 62))}"
    paths = write_valid_files(folder, rng)
    kind = str(rng.choice(["eqvio", "eqvio", "tum", "euroc_imu", "euroc_gt", "euroc_yaml"]))
    if kind == "eqvio":
        path, sep, prefix = paths["eqvio"], ",", "imu"
        cols, tcol, acc = [6, 7, 8, 9, 10, 11], 2, [9, 10, 11]
        read = (lambda: read_eqvio(target)) if rng.random() < 0.7 else (lambda: load_recording(target))
    elif kind == "tum":
        path, sep, prefix = paths["tum"], None, None
        cols, tcol, acc = [1, 2, 3, 4, 5, 6, 7], 0, []
        read = lambda: read_tum(target)  # noqa: E731
    else:
        mav0 = paths["euroc"] / "mav0"
        sep, prefix, tcol = ",", None, 0
        if kind == "euroc_imu":
            path, cols, acc = mav0 / "imu0" / "data.csv", [1, 2, 3, 4, 5, 6], [4, 5, 6]
        elif kind == "euroc_gt":
            path, cols, acc = mav0 / "state_groundtruth_estimate0" / "data.csv", list(range(1, 17)), []
        else:
            path = mav0 / str(rng.choice(["imu0", "cam0"])) / "sensor.yaml"
        read = (lambda: read_euroc(paths["euroc"])) if rng.random() < 0.8 else \
            (lambda: load_recording(paths["euroc"]))
    target = path
    if kind == "euroc_yaml":
        text = path.read_text()
        j = int(rng.integers(6))
        cam = path.parent.name == "cam0"
        if j == 0:
            text, what = text.replace("rate_hz: 20", "rate_hz: [20").replace("rate_hz: 200", "rate_hz: [200"), \
                "malformed yaml"
        elif j == 1:
            key = "intrinsics:" if cam else "gyroscope_noise_density:"
            text, what = text.replace(key, "renamed_" + key), "missing key"
        elif j == 2:
            text, what = text.replace("rows: 4", "rows: 3"), "matrix size"
        elif j == 3:
            text, what = (text.replace("[0.0, -1.0,", "[0.5, -1.0,") if cam else
                          text.replace("data: [1.0,", "data: [1.5,")), "non-rigid T_BS"
        elif j == 4:
            text, what = "%YAML:1.0\n- 1\n- 2\n", "not a mapping"
        else:
            text, what = (text.replace("458.654", "fast") if cam else text.replace("2.0000e-3", "-2.0e-3")), \
                "bad number"
        path.write_text(text)
        return FileCase(read, f"{kind}:{path.parent.name}:{what}", True)
    raw = path.read_bytes()
    r = rng.random()
    if r < 0.55:
        lines = raw.decode().splitlines()
        dmg = str(rng.choice(TABLE_DAMAGE + (("acc_in_g",) if acc else ())))
        lines, what, must = _text_damage(rng, lines, sep, dmg, cols, tcol, acc, prefix)
        if kind.startswith("euroc") and rng.random() < 0.15:
            lines = [lines[0]] + [_seconds(ln) for ln in lines[1:]]
            what = "timestamps in seconds"
        data = ("\n".join(lines) + "\n").encode()
        label = f"{kind}:{what}"
    elif r < 0.65 and kind == "euroc_imu":
        lines = raw.decode().splitlines()
        a = int(rng.integers(20, 120))
        data = ("\n".join(lines[:a] + lines[a + int(rng.integers(15, 60)):]) + "\n").encode()
        label, must = f"{kind}:imu gap", True
    elif r < 0.85:
        dmg = str(rng.choice(BYTE_DAMAGE))
        data, must = _bytes_damage(rng, raw, dmg)
        label = f"{kind}:{dmg}"
    else:
        data, what = _gzip_damage(rng, raw)
        path.unlink()
        path = path.with_name(path.name + ".gz")
        if kind in ("eqvio", "tum"):
            target = path
        label, must = f"{kind}:{what}", True
    path.write_bytes(data)
    return FileCase(read, label, must)


def _seconds(line: str) -> str:
    c = line.split(",")
    c[0] = repr(int(c[0]) / 1e9) if c[0].strip().isdigit() else c[0]
    return ",".join(c)


# ---------------------------------------------------------------- command lines


def random_bad_argv(rng: np.random.Generator, folder: Path) -> list:
    """A ``visfm`` argument vector with at least one mistake (see the module doc); files go under ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    a_file = folder / "a_file"
    a_file.write_text("x")
    garbage = folder / "garbage.csv"
    garbage.write_bytes(b"\xff\xfe\x00garbage")
    bad_yaml = folder / "bad.yaml"
    bad_yaml.write_text("policy: [1\n")
    unknown_yaml = folder / "unknown.yaml"
    unknown_yaml.write_text("no_such_section: 1\n")
    bad_data = [str(folder / "missing.csv"), str(garbage), str(folder), str(a_file), ""]
    cmd = str(rng.choice(["init", "init", "init", "vio", "vio", "demo", "experiment", "other"]))
    if cmd == "other":
        return _pick(rng, [[], ["--version"], ["bogus"], ["--t0", "1"], ["INIT"], ["-h"], ["help"], ["vio2"]])
    if cmd == "init":
        good = {"--t0": "12", "--frames": "15", "--stride": "3", "--solver": "p2o", "--acc-bias": "0,0,0"}
        bad = {"--t0": ["abc", "nan", "inf", "-1", "1e308", "", "0x10", "31"],
               "--frames": ["0", "2", "-3", "1.5", "x", "100000"], "--stride": ["0", "-1", "2.0", "many", "1000"],
               "--solver": ["P2O", "p3o", ""], "--acc-bias": ["1,2", "a,b,c", "nan,0,0", "1;2;3", "", "1,2,3,4"]}
        args = ["init"]
        if rng.random() < 0.3:
            args.append(_pick(rng, bad_data))
        opts = {k: good[k] for k in good if rng.random() < 0.4}
        opts.setdefault("--t0", good["--t0"])
        n_bad = 0 if len(args) > 1 else 1
        for k in rng.permutation(list(bad))[: max(n_bad, int(rng.integers(0, 3)))]:
            opts[str(k)] = _pick(rng, bad[str(k)])
        if rng.random() < 0.1:
            del opts["--t0"]  # required
        for k, v in opts.items():
            args += [k, v]
        if rng.random() < 0.2:
            args.append(_pick(rng, ["--jsn", "--no-refine=1", "--frames", "extra", "--t0"]))
        if rng.random() < 0.5:
            args.append("--json")
        if rng.random() < 0.7:
            args.append("--no-refine")
        return args
    if cmd == "vio":
        out = str(folder / "run" / "traj.txt")
        mistakes = [["--out", str(a_file / "traj.txt")], ["--out", str(folder)], [_pick(rng, bad_data)],
                    ["--config", str(folder / "missing.yaml")], ["--config", str(bad_yaml)],
                    ["--config", str(unknown_yaml)], ["--set", _pick(rng, ["x", "=1", "a.b", "smoother.pixel_sigma=abc",
                                                                           "no_such.key=1", "gravity=-1"])],
                    ["--bogus"], ["--out"], ["--config"]]
        args = ["vio"] + _pick(rng, mistakes)
        if "--out" not in args:
            args += ["--out", out]
        return args + ["--quiet", "--no-plots"]
    if cmd == "demo":
        return ["demo"] + _pick(rng, [["--out", str(a_file)], ["--bogus"], ["--out"], ["extra"], ["--quiet=yes"]])
    return ["experiment"] + _pick(rng, [["--no-such-option"], ["no_such_experiment_xyz", "--no-such-option"],
                                        ["--jobs", "many", "--no-such-option"]])


def _pick(rng, options):
    return options[int(rng.integers(len(options)))]


FILE_KINDS = ("eqvio", "tum", "euroc_imu", "euroc_gt", "euroc_yaml")
