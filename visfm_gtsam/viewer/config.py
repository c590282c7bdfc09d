"""What a Rerun recording of a run holds and how often: :class:`ViewerConfig`."""

from __future__ import annotations

from dataclasses import dataclass

from .._checks import check_bool, check_int, finite_scalar

__all__ = ["ViewerConfig"]


@dataclass(frozen=True)
class ViewerConfig:
    """Decimation and sizes of a recording (:class:`visfm_gtsam.viewer.RunLogger`).

    image_every: log the images and their tracks every this many frames (1 = every frame; the
    default, 4, is 5 Hz at EuRoC's 20 Hz).  landmarks_every: log the smoother's landmarks and
    smoothed keyframes every this many keyframes.  images: log the camera images (when the source
    has image files); False keeps the tracks only.  frustum_m: depth of the drawn camera frusta, m.
    arrow_s: velocity arrows drawn as the distance covered in this many seconds, s.
    """

    image_every: int = 4
    landmarks_every: int = 1
    images: bool = True
    frustum_m: float = 0.15
    arrow_s: float = 0.25

    def __post_init__(self):
        check_int("viewer.image_every", self.image_every, minimum=1)
        check_int("viewer.landmarks_every", self.landmarks_every, minimum=1)
        check_bool("viewer.images", self.images)
        finite_scalar("viewer.frustum_m", self.frustum_m, positive=True)
        finite_scalar("viewer.arrow_s", self.arrow_s, positive=True)
