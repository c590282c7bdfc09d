"""One grayscale conversion (``visfm_gtsam.io.images.gray_image``) on every image path.

* The function itself: the significant bits of 16-bit data, each channel order against the BT.601
  luma (0.299 R + 0.587 G + 0.114 B), alpha ignored, caller mistakes as InputError.
* Bags, folders and ``visfm track`` give the same tracks for the same scene whatever its storage: a
  12-bit mono16 bag or folder (values 0..4095, ``uint16_bits=12``), an RGB8 bag and a colour PNG
  folder whose luma is the scene, against the 8-bit mono folder and bag.  Near misses: the 12-bit
  data read as 16-bit, the RGB data read as BGR, give other tracks.

The scene is small and exact: a textured plane (:mod:`visfm_gtsam.sim.planar`) seen by a
160 x 120 camera over a constant twist, with its exact gyroscope.
"""

import shutil

import cv2
import numpy as np
import pytest

from visfm_gtsam.cli.track import run_track_command, write_overlay
from visfm_gtsam.errors import InputError
from visfm_gtsam.frontend import FrontendConfig, to_gray
from visfm_gtsam.io.convert import asl_to_rosbag
from visfm_gtsam.io.eqvio import read_eqvio
from visfm_gtsam.io.euroc import read_euroc
from visfm_gtsam.io.euroc_write import write_euroc
from visfm_gtsam.io.images import EurocImages, gray_image
from visfm_gtsam.io.kalibr import read_kalibr_camchain
from visfm_gtsam.io.rosbag import open_rosbag, write_rosbag
from visfm_gtsam.recording import load_recording
from visfm_gtsam.sim.planar import PlanarScene, constant_twist, constant_twist_imu, random_texture
from visfm_gtsam.types import Camera, Rig

W, H, DT, N_FRAMES = 160, 120, 0.05, 8
K = np.array([[120.0, 0.0, 79.5], [0.0, 120.0, 59.5], [0.0, 0.0, 1.0]])
OMEGA = np.array([0.1, 0.3, 0.05])          # rad/s: ~1 px of image motion per frame
CONFIG_8 = FrontendConfig(max_tracks=60)
CONFIG_12 = FrontendConfig(max_tracks=60, uint16_bits=12)


def _luma(rgb: np.ndarray) -> np.ndarray:
    """BT.601 luma of an (..., 3) RGB array, float."""
    rgb = rgb.astype(np.float64)
    return 0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2]


def _colour_with_luma(gray: np.ndarray, chroma: np.ndarray) -> np.ndarray:
    """An RGB uint8 image whose BT.601 luma rounds to ``gray`` at every pixel (within 0.45 of it), with
    red-blue contrast ``chroma`` where the range allows (else the pixel stays gray)."""
    g = gray.astype(np.float64)
    r = np.clip(np.round(g + chroma), 0, 255)
    b = np.clip(np.round(g - chroma * 0.299 / 0.114), 0, 255)
    gg = np.clip(np.round((g - 0.299 * r - 0.114 * b) / 0.587), 0, 255)
    rgb = np.stack([r, gg, b], axis=-1)
    off = np.abs(_luma(rgb) - g) > 0.45
    rgb[off] = g[off, None]
    return rgb.astype(np.uint8)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """The same 8 frames stored seven ways (mono8 folder and bag, 12-bit mono16 folder and bag, RGB8
    and BGR8 bags of one colour image, colour PNG folder), the 8-bit frames, the camchain."""
    root = tmp_path_factory.mktemp("conversion")
    rig = Rig((Camera(np.eye(4), K, None, W, H),))
    planar = PlanarScene(rig, random_texture(np.random.default_rng(0), size=512), depth_m=3.0, texel_m=0.025)
    pose = constant_twist(OMEGA, [0.2, 0.0, 0.0])
    imu = constant_twist_imu(OMEGA, 0.0, N_FRAMES * DT)
    gray = [(k * DT, planar.render(k * DT, pose)[0]) for k in range(N_FRAMES)]
    rng = np.random.default_rng(1)
    chroma = cv2.resize(rng.uniform(-30.0, 30.0, (H // 8, W // 8)), (W, H), interpolation=cv2.INTER_NEAREST)
    low = [rng.integers(0, 16, (H, W), dtype=np.uint16) for _ in gray]                 # the 4 bits below
    g12 = [(t, (g.astype(np.uint16) << 4) | lo) for (t, g), lo in zip(gray, low)]     # 0..4095
    rgb = [(t, _colour_with_luma(g, chroma)) for t, g in gray]

    out = {"gray": gray, "rgb": rgb, "g12": g12}
    out["folder8"] = write_euroc(root / "mono8", imu=imu, rig=rig, frames=[(t, [g]) for t, g in gray],
                                 camera_rate_hz=1.0 / DT)
    paths = asl_to_rosbag(out["folder8"], root / "mono8.bag")
    out["bag8"], out["camchain"] = paths["bag"], paths["camchain"]
    d = read_euroc(out["folder8"])
    times = EurocImages(out["folder8"]).times                    # the folder's frame times, as the converter
    for name, frames, enc in (("bag12", g12, None), ("bag_rgb", rgb, "rgb8"), ("bag_rgb_as_bgr", rgb, "bgr8")):
        out[name] = write_rosbag(root / f"{name}.bag", imu=d.imu, t0_abs=d.t0_abs, encoding=enc,
                                 frames=[(t, [img]) for t, (_, img) in zip(times, frames)])
    for name, frames in (("folder12", g12), ("folder_colour", [(t, c[:, :, ::-1]) for t, c in rgb])):
        folder = root / name
        shutil.copytree(out["folder8"], folder)
        pngs = sorted((folder / "mav0" / "cam0" / "data").glob("*.png"))
        assert len(pngs) == N_FRAMES
        for png, (_, img) in zip(pngs, frames):
            assert cv2.imwrite(str(png), np.ascontiguousarray(img))      # 16-bit grey, or 8-bit BGR colour
        out[name] = folder
    return out


def _assert_same_tracks(a, b, what: str) -> None:
    assert len(a.frames) == len(b.frames) == N_FRAMES, what
    for fa, fb in zip(a.frames, b.frames):
        assert abs(fa.t - fb.t) <= 1e-9, what
        np.testing.assert_array_equal(fa.point_id, fb.point_id, err_msg=what)
        np.testing.assert_array_equal(fa.cam, fb.cam, err_msg=what)
        np.testing.assert_allclose(fa.xy, fb.xy, rtol=0, atol=1e-9, err_msg=what)   # measured 0 (identical)


def _differ(a, b) -> bool:
    if len(a.frames) != len(b.frames):
        return True
    for fa, fb in zip(a.frames, b.frames):
        if fa.point_id.shape != fb.point_id.shape or np.any(fa.point_id != fb.point_id) \
                or np.abs(fa.xy - fb.xy).max() > 1e-6:
            return True
    return False


# ----------------------------------------------------------------------- the function


@pytest.mark.parametrize("bits", [8, 10, 12, 14, 16])
def test_significant_bits(bits):
    rng = np.random.default_rng(bits)
    g = rng.integers(0, 256, (H, W), dtype=np.uint8)
    low = rng.integers(0, 1 << (bits - 8), (H, W), dtype=np.uint16)
    img = (g.astype(np.uint16) << (bits - 8)) | low                   # a `bits`-bit camera: 0 .. 2^bits - 1
    out = gray_image(img, None, bits)
    assert out.dtype == np.uint8 and out.shape == (H, W) and out.flags.c_contiguous
    np.testing.assert_array_equal(out, g)
    np.testing.assert_array_equal(gray_image(img[:, :, None], None, bits), g)  # (h, w, 1) is mono
    if bits < 16:                                                     # values beyond the stated bits saturate
        over = np.full((2, 3), (1 << bits) + 5, np.uint16)
        np.testing.assert_array_equal(gray_image(over, None, bits), np.full((2, 3), 255, np.uint8))
    kept = gray_image(img, None, None)                                # None keeps the native depth
    assert kept.dtype == np.uint16
    np.testing.assert_array_equal(kept, img)
    np.testing.assert_array_equal(gray_image(g, None, bits), g)       # 8-bit data ignores the bit count


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_channel_orders_against_the_luma(dtype):
    rng = np.random.default_rng(2)
    hi = 256 if dtype == np.uint8 else 65536
    rgb = rng.integers(0, hi, (H, W, 3), dtype=dtype)
    alpha = rng.integers(0, hi, (H, W, 1), dtype=dtype)
    bits = None if dtype == np.uint8 else 16
    # the luma rounded (8-bit), or its top 8 bits (16-bit data, 16 significant bits)
    want = np.round(_luma(rgb)) if dtype == np.uint8 else np.floor(_luma(rgb) / 256.0)
    got = {"rgb": gray_image(rgb, "rgb", 16), "bgr": gray_image(rgb[..., ::-1].copy(), "bgr", 16),
           "rgba": gray_image(np.concatenate([rgb, alpha], axis=2), "rgba", 16),
           "bgra": gray_image(np.concatenate([rgb[..., ::-1], alpha], axis=2), "bgra", 16)}
    for order, g in got.items():
        assert g.dtype == np.uint8 and g.shape == (H, W), order
        err = np.abs(g - want)
        # the fixed-point weights round differently on a few pixels: measured 0.15 % (8-bit), 0.25 % (16-bit)
        assert err.max() <= 1.0 and np.mean(err != 0) < 0.01, order
        np.testing.assert_array_equal(g, got["rgb"], err_msg=order)   # same pixels in any order, alpha ignored
    swapped = gray_image(rgb, "bgr", 16)                              # the same array read in the other order
    assert np.mean(np.abs(swapped.astype(int) - got["rgb"]) > 2) > 0.5
    if bits is None:
        assert gray_image(rgb, "rgb", None).dtype == np.uint8
    else:
        wide = gray_image(rgb, "rgb", None)                           # colour at the native depth
        assert wide.dtype == np.uint16 and np.abs(wide - _luma(rgb)).max() <= 4.0   # measured 1.51 of 65535


def test_colour_built_for_a_luma_converts_to_it():
    rng = np.random.default_rng(3)
    g = rng.integers(0, 256, (H, W), dtype=np.uint8)
    chroma = rng.uniform(-30.0, 30.0, (H, W))
    rgb = _colour_with_luma(g, chroma)
    assert np.mean(rgb[..., 0] != rgb[..., 2]) > 0.5                 # really coloured
    np.testing.assert_array_equal(gray_image(rgb, "rgb"), g)
    np.testing.assert_array_equal(gray_image(np.ascontiguousarray(rgb[..., ::-1]), "bgr"), g)
    # the front end's own entry point takes colour arrays as BGR(A)
    np.testing.assert_array_equal(to_gray(np.ascontiguousarray(rgb[..., ::-1]), "x"), g)
    bgra = np.concatenate([rgb[..., ::-1], np.full((H, W, 1), 7, np.uint8)], axis=2)
    np.testing.assert_array_equal(to_gray(bgra, "x"), g)
    np.testing.assert_array_equal(to_gray((g.astype(np.uint16) << 4) | 9, "x", uint16_bits=12), g)


@pytest.mark.parametrize("args, kwargs, field", [
    ((np.zeros((4, 4), np.float32),), {}, "img"),                     # bad dtype
    ((np.zeros((4, 4), np.int16),), {}, "img"),
    ((np.zeros((4, 4), bool),), {}, "img"),
    (([[0, 1], [2, 3]],), {}, "img"),                                 # not an array
    ((np.zeros((4, 4, 3), np.uint8),), {}, "img"),                    # colour without an order
    ((np.zeros((4, 4), np.uint8), "rgb"), {}, "img"),                 # mono with a colour order
    ((np.zeros((4, 4, 3), np.uint8), "rgba"), {}, "img"),             # 3 channels for a 4-channel order
    ((np.zeros((4, 4, 2), np.uint8),), {}, "img"),
    ((np.zeros((0, 4), np.uint8),), {}, "img"),                       # empty
    ((np.zeros((4,), np.uint8),), {}, "img"),
    ((np.zeros((4, 4, 3), np.uint8), "yuv"), {}, "channel order"),
    ((np.zeros((4, 4, 3), np.uint8), ["rgb"]), {}, "channel order"),
    ((np.zeros((4, 4), np.uint16), None, 7), {}, "uint16_bits"),
    ((np.zeros((4, 4), np.uint16), None, 17), {}, "uint16_bits"),
    ((np.zeros((4, 4), np.uint16), None, True), {}, "uint16_bits"),
    ((np.zeros((4, 4), np.uint16), None, 12.0), {}, "uint16_bits"),
])
def test_caller_mistakes(args, kwargs, field):
    with pytest.raises(InputError) as info:
        gray_image(*args, name="img", **kwargs)
    assert info.value.field == field


def test_overlay_of_16_bit_data_uses_the_bit_count(tmp_path):
    rng = np.random.default_rng(4)
    g = rng.integers(0, 256, (H, W), dtype=np.uint8)
    trails = {7: np.array([[10.0, 10.0], [12.0, 11.0]])}
    a = write_overlay({"t": 0.5, "image": (g.astype(np.uint16) << 4) | 3, "trails": trails}, tmp_path / "a.png", 12)
    b = write_overlay({"t": 0.5, "image": g, "trails": trails}, tmp_path / "b.png")
    np.testing.assert_array_equal(cv2.imread(str(a)), cv2.imread(str(b)))


# ----------------------------------------------------------------------- every path, the same tracks


def test_folder_images_decode_through_the_one_conversion(scene):
    for name in ("folder8", "folder_colour"):
        for (_, imgs), (_, g) in zip(EurocImages(scene[name]), scene["gray"], strict=True):
            assert imgs[0].dtype == np.uint8
            np.testing.assert_array_equal(imgs[0], g, err_msg=name)
    for (_, imgs), (_, g12) in zip(EurocImages(scene["folder12"]), scene["g12"], strict=True):
        np.testing.assert_array_equal(imgs[0], g12)                   # 16-bit files stay 16-bit


def test_bags_decode_through_the_one_conversion(scene):
    kc = read_kalibr_camchain(scene["camchain"])
    for name, bits in (("bag8", 16), ("bag12", 12), ("bag_rgb", 16)):
        rec = open_rosbag(scene[name], kc)
        for (_, imgs), (_, g) in zip(rec.iter_frames(uint16_bits=bits), scene["gray"], strict=True):
            np.testing.assert_array_equal(imgs[0], g, err_msg=name)
    with pytest.raises(InputError) as info:
        open_rosbag(scene["bag12"], kc).iter_frames(uint16_bits=20)
    assert info.value.field == "uint16_bits"


@pytest.mark.parametrize("name", ["bag12", "bag_rgb", "folder12", "folder_colour"])
def test_same_tracks_on_every_storage(scene, name):
    ref = load_recording(scene["bag8"], calib=scene["camchain"], frontend=CONFIG_8)
    _assert_same_tracks(load_recording(scene["folder8"], frontend=CONFIG_8), ref, "folder8")
    cfg = CONFIG_12 if name.endswith("12") else CONFIG_8
    calib = scene["camchain"] if name.startswith("bag") else None
    rec = load_recording(scene[name], calib=calib, frontend=cfg)
    _assert_same_tracks(rec, ref, name)
    assert rec.snapshot["image"].dtype == np.uint8
    k = int(round(rec.snapshot["t"] / DT))
    np.testing.assert_array_equal(rec.snapshot["image"], scene["gray"][k][1])   # the overlay's picture too


def test_near_misses_give_other_tracks(scene):
    """The scene tells the conversions apart: 12-bit data taken as 16-bit, RGB taken as BGR."""
    ref = load_recording(scene["bag8"], calib=scene["camchain"], frontend=CONFIG_8)
    as16 = load_recording(scene["bag12"], calib=scene["camchain"], frontend=CONFIG_8)
    as_bgr = load_recording(scene["bag_rgb_as_bgr"], calib=scene["camchain"], frontend=CONFIG_8)
    assert _differ(as16, ref) and _differ(as_bgr, ref)


def test_streamed_12_bit_bag(scene):
    """The front end in its own process (``stream=True``) gets the bit count too."""
    ref = load_recording(scene["bag8"], calib=scene["camchain"], frontend=CONFIG_8)
    rec = load_recording(scene["bag12"], calib=scene["camchain"], frontend=CONFIG_12, stream=True)
    frames = list(rec.frames)
    assert len(frames) == len(ref.frames)
    for fa, fb in zip(frames, ref.frames):
        np.testing.assert_array_equal(fa.point_id, fb.point_id)
        np.testing.assert_allclose(fa.xy, fb.xy, rtol=0, atol=1e-9)


def test_visfm_track_on_a_12_bit_folder(scene, tmp_path):
    quiet = {"progress": False, "print_fn": lambda *a: None}
    assert run_track_command(scene["folder8"], out=str(tmp_path / "a.csv"), frontend=CONFIG_8, **quiet) == 0
    assert run_track_command(scene["folder12"], out=str(tmp_path / "b.csv"), frontend=CONFIG_12, **quiet) == 0
    a, b = read_eqvio(tmp_path / "a.csv"), read_eqvio(tmp_path / "b.csv")
    assert a.obs.point_id.size > 300                                  # measured 378 observations
    np.testing.assert_array_equal(a.obs.point_id, b.obs.point_id)
    np.testing.assert_array_equal(a.obs.t, b.obs.t)
    np.testing.assert_array_equal(a.obs.xy, b.obs.xy)
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "a_overlay.png")),
                                  cv2.imread(str(tmp_path / "b_overlay.png")))
