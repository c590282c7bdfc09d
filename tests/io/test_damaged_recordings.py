"""Readers on damaged recordings: image checks without a decoder, skipped frames, time base,
camera selection and the IMU gap option of :func:`visfm_gtsam.recording.load_recording`."""

from __future__ import annotations

import shutil
from types import SimpleNamespace

import numpy as np
import pytest

from visfm_gtsam.errors import DataFormatError, InputError
from visfm_gtsam.io.euroc import check_time_base
from visfm_gtsam.io.images import DamagedImage, EurocImages, check_image_bytes, decode_image_bytes
from visfm_gtsam.recording import load_recording
from visfm_gtsam.sim.rendered import euroc_like_rig, render_sequence


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return render_sequence(tmp_path_factory.mktemp("damaged") / "base", duration=2.0,
                           rig=euroc_like_rig(scale=0.5, stereo=False), tracks=False)


def _png(folder):
    return sorted((folder / "mav0" / "cam0" / "data").glob("*.png"))


def test_image_bytes_kinds(base, capfd):
    good = _png(base)[0].read_bytes()
    assert decode_image_bytes(good, "x").ndim == 2
    cases = {b"": "empty", good[: len(good) // 2]: "corrupt", good[:8] + b"\0" * 40: "corrupt",
             good[:-5] + b"xxxxx": "corrupt", b"\xff\xd8" + b"\0" * 100: "corrupt"}
    for data, kind in cases.items():
        with pytest.raises(DamagedImage) as ei:
            check_image_bytes(data, "f.png")
        assert ei.value.kind == kind and isinstance(ei.value, DataFormatError)
    with pytest.raises(DamagedImage):
        decode_image_bytes(b"not an image at all", "f.png")   # left to the decoder, which refuses it
    assert "libpng" not in capfd.readouterr().err


def test_euroc_images_skip_or_raise(base, tmp_path):
    folder = tmp_path / "d"
    shutil.copytree(base, folder)
    files = _png(folder)
    files[5].unlink()
    files[9].write_bytes(b"")
    src = EurocImages(folder)
    with pytest.raises(DamagedImage) as ei:
        src[5]
    assert ei.value.kind == "missing" and files[5].name in str(ei.value)
    seen = []
    n = sum(1 for _ in src.frames(on_damaged=lambda t, e: seen.append((round(t, 3), e.kind))))
    assert n == len(src) - 2 and seen == [(0.25, "missing"), (0.45, "empty")]
    rec = load_recording(folder, tracks="frontend")
    assert [(round(t, 3), k) for t, k, _ in rec.skipped] == seen
    assert files[5].name in rec.skipped[0][2]
    with pytest.raises(DamagedImage):
        load_recording(folder, tracks="frontend", strict=True)


def test_stream_reports_skipped(base, tmp_path):
    folder = tmp_path / "d"
    shutil.copytree(base, folder)
    _png(folder)[7].write_bytes(b"")
    rec = load_recording(folder, tracks="frontend", stream=True)
    n = sum(1 for _ in rec.frames)
    assert n > 0 and [(round(t, 3), k) for t, k, _ in rec.skipped] == [(0.35, "empty")]


@pytest.mark.parametrize("div, unit", [(1000, "microseconds"), (1_000_000, "milliseconds")])
def test_time_base_unit(base, tmp_path, div, unit):
    folder = tmp_path / "d"
    shutil.copytree(base, folder)
    csv = folder / "mav0" / "cam0" / "data.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join([lines[0]] + [f"{int(r.split(',')[0]) // div},{r.split(',')[1]}"
                                           for r in lines[1:]]) + "\n")
    with pytest.raises(DataFormatError) as ei:
        load_recording(folder, tracks="frontend")
    msg = str(ei.value)
    assert "cam0/data.csv" in msg and "imu0/data.csv" in msg and unit in msg and "\n" not in msg


def test_time_base_no_overlap():
    check_time_base((10, 20), (0, 30), "c", "i")
    with pytest.raises(DataFormatError, match="do not overlap"):
        check_time_base((10**12, 2 * 10**12), (5 * 10**12, 6 * 10**12), "c", "i")


def test_imu_gap_and_cameras_arguments(base, tmp_path):
    folder = tmp_path / "d"
    shutil.copytree(base, folder)
    csv = folder / "mav0" / "imu0" / "data.csv"
    lines = csv.read_text().splitlines()
    t = np.array([int(r.split(",")[0]) for r in lines[1:]])
    drop = (t > t[0] + 500_000_000) & (t < t[0] + 1_000_000_000)
    csv.write_text("\n".join([lines[0]] + [r for r, d in zip(lines[1:], drop) if not d]) + "\n")
    with pytest.raises(DataFormatError, match="max-imu-gap"):
        load_recording(folder, tracks="frontend")
    rec = load_recording(folder, tracks="frontend", max_imu_gap=0.6, cameras=(0,))
    assert len(rec.rig) == 1 and rec.frames
    with pytest.raises(InputError, match="cameras"):
        load_recording(folder, cameras=(1,))
    with pytest.raises(InputError, match="cameras"):
        load_recording(folder, cameras=(0, 0))


def test_bag_message_kinds():
    from visfm_gtsam.io.rosbag import COMPRESSED_IMAGE_TYPE, IMAGE_TYPE, _decode

    empty = SimpleNamespace(encoding="mono8", height=4, width=4, step=4, data=np.zeros(0, np.uint8),
                            is_bigendian=False)
    with pytest.raises(DamagedImage) as ei:
        _decode(empty, IMAGE_TYPE, "b.bag", "topic /cam0")
    assert ei.value.kind == "empty"
    short = SimpleNamespace(**{**vars(empty), "data": np.zeros(10, np.uint8)})
    with pytest.raises(DamagedImage, match="truncated"):
        _decode(short, IMAGE_TYPE, "b.bag", "topic /cam0")
    comp = SimpleNamespace(format="png", data=np.frombuffer(b"\x89PNG\r\n\x1a\n\0\0", np.uint8))
    with pytest.raises(DamagedImage) as ei:
        _decode(comp, COMPRESSED_IMAGE_TYPE, "b.bag", "topic /cam0")
    assert ei.value.kind == "corrupt" and "b.bag" in str(ei.value)
