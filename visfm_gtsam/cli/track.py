"""``visfm track``: the image front end alone; tracks written as a CSV that ``visfm init`` / ``vio`` read.

Writes ``OUT`` (the EqVIO CSV format of :func:`visfm_gtsam.io.eqvio.write_eqvio`: IMU, rig, tracks
in undistorted normalized coordinates with camera index and exposure time), ``<stem>_overlay.png``
(camera 0 of one frame with the tracks' pixel trails over the previous frames) and prints the front
end's counts.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["run_track_command", "write_overlay"]


def write_overlay(snapshot: dict, path: Path, uint16_bits: int = 16) -> Path:
    """PNG of ``snapshot['image']`` with each track's trail (green) and current position (red).

    The image: grayscale, or BGR / BGRA uint8 (kept in colour); 16-bit data with ``uint16_bits``
    significant bits (``FrontendConfig.uint16_bits``), through :func:`visfm_gtsam.io.images.gray_image`.
    """
    import cv2

    from ..io.images import gray_image

    img = np.asarray(snapshot["image"])
    if img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] in (3, 4):
        vis = np.ascontiguousarray(img[:, :, :3])
    else:
        order = None if img.ndim == 2 else {3: "bgr", 4: "bgra"}.get(img.shape[2])
        vis = cv2.cvtColor(gray_image(img, order, uint16_bits, name="snapshot image"), cv2.COLOR_GRAY2BGR)
    for trail in snapshot["trails"].values():
        pts = np.round(trail).astype(np.int32)
        if pts.shape[0] > 1:
            cv2.polylines(vis, [pts.reshape(-1, 1, 2)], False, (0, 220, 0), 1, cv2.LINE_AA)
        cv2.circle(vis, (int(pts[-1, 0]), int(pts[-1, 1])), 2, (0, 0, 255), -1, cv2.LINE_AA)
    cv2.putText(vis, f"t = {snapshot['t']:.2f} s, {len(snapshot['trails'])} tracks", (8, 20),
                cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 0), 1, cv2.LINE_AA)
    if not cv2.imwrite(str(path), vis):
        raise InputError("--out", "a writable output path", f"{str(path)!r} (the overlay could not be written)")
    return path


def run_track_command(data, *, out: str, calib=None, imu_calib=None, frontend=None, config=None,
                      progress: bool = True, print_fn=print, strict: bool = False, max_imu_gap=None,
                      cameras=None) -> int:
    """Run the front end over ``data`` (an image folder or a bag), write the tracks CSV and an overlay.

    config: the configuration tree (:class:`visfm_gtsam.vio.config.VioConfig`), whose ``frontend``
    section runs the front end and which is written beside the tracks (``<stem>_config.yaml``);
    frontend: a :class:`visfm_gtsam.frontend.FrontendConfig` instead (without ``config``; None: the
    defaults).  Its ``uint16_bits`` reaches the bag decoding, the tracker and the overlay alike.
    strict / max_imu_gap / cameras: as :func:`visfm_gtsam.recording.load_recording`; skipped frames
    and spans without tracks are printed as warnings."""
    import sys

    from ..frontend import FrontendConfig
    from ..io.eqvio import write_eqvio
    from ..recording import load_recording
    from ..vio.config import VioConfig
    from ._paths import output_path, write_resolved_config

    if config is not None:
        if not isinstance(config, VioConfig):
            raise InputError("config", "None or a VioConfig", type(config).__name__)
        frontend = config.frontend
    out = output_path(out)
    bar = None
    if progress:
        from tqdm import tqdm

        def bar(it):
            return tqdm(it, unit="frame", file=sys.stderr, leave=False, desc="track")
    rec = load_recording(data, tracks="frontend", calib=calib, imu_calib=imu_calib, frontend=frontend, progress=bar,
                         strict=strict, max_imu_gap=max_imu_gap, cameras=cameras)
    bits = (frontend if isinstance(frontend, FrontendConfig) else FrontendConfig()).uint16_bits
    write_eqvio(out, imu=rec.imu, rig=rec.rig, frames=rec.frames, t0_abs=rec.t0_abs,
                meta={"source": str(rec.path), "tracks": "visfm frontend"})
    s = rec.frontend_stats
    n_obs = sum(len(f) for f in rec.frames)
    print_fn(f"{rec.name}: {len(rec.frames)} frames, {len(rec.rig)} camera(s), {n_obs} observations "
             f"({n_obs / max(len(rec.frames), 1):.0f} per frame)")
    print_fn(f"front end: {s.detected} tracks started, {s.rejected_ransac} matches rejected by RANSAC, "
             f"{s.lost_fb} by the forward-backward check, stereo {s.stereo_matched} of {s.stereo_attempted} matched")
    from .report import recording_warnings

    for w in recording_warnings(rec.skipped, rec.blackouts):
        print_fn(f"warning: {w}")
    paths = [str(out)]
    if rec.snapshot is not None:
        ov = Path(f"{out.with_suffix('') if out.suffix != '.gz' else out.with_suffix('').with_suffix('')}"
                  "_overlay.png")
        paths.append(str(write_overlay(rec.snapshot, ov, bits)))
    if config is not None:
        stem = out.with_suffix("").with_suffix("") if out.suffix == ".gz" else out.with_suffix("")
        paths.append(str(write_resolved_config(config, stem.with_suffix(".csv"))))
    print_fn("outputs: " + ", ".join(paths))
    return 0
