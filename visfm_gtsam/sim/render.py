"""Ray-cast grayscale images of a textured box room, with exact correspondences.

The world is a z-up axis-aligned room ``x in [-Lx/2, Lx/2], y in [-Ly/2, Ly/2],
z in [0, Lz]`` (metres) seen from inside, plus axis-aligned boxes inside it
(blocks along the walls and an optional floor-to-ceiling pillar in the middle)
for depth variety and occlusion.  Every face carries its own texture image.

Scene construction (:func:`make_room_scene`, deterministic from an rng):

1. Place the room, the wall blocks (inside a band ``wall_band`` m from the
   walls) and the pillar.
2. Per face draw a texture of the chosen kind (value noise, blobs, bricks,
   checker, rectangles, or "mixed": a random kind per face with rectangles on
   top) at ``texel_size`` m per texel, band-limit it (Gaussian, 0.7 texel) and
   build a mip pyramid (``cv2.pyrDown``) so distant surfaces do not alias.
3. Pack every level of every face into one flat float32 atlas.

Rendering (:meth:`Renderer.render`), for camera ``c`` of a rig and a frame that
starts at ``t_frame``:

1. Once per camera: the bearing of every pixel (or sub-pixel sample) from the
   camera's lens model (radtan through :func:`undistort_pixels`; equidistant by
   Newton on the ray angle, so rays beyond 90 deg are kept), checked by
   re-distorting; and each pixel's angular size (for the mip level).
2. Pose per row: ``t_row = t_frame + v * row_time`` (one pose for a global
   shutter); ``R_wc = R_wb R_imu_cam``, ``c_w = p_wb + R_wb p_imu_cam``.
3. Ray casting: exit of the room box (three slabs) and entry of every inner
   box in view (slab method; boxes outside the camera's ray cone are skipped);
   the nearest hit wins.  Rows are traced in blocks of ~65k rays (cache).
4. Texture: hit point -> face texel coordinates -> trilinear lookup (bilinear in
   the two mip levels around the pixel footprint), times a per-face shade.
5. Optional super-sampling (mean of s x s samples), vignetting, gain and
   Gaussian grey-level noise (rng); rounded to uint8.  Depth is the camera z of
   the hit of the pixel-centre ray, float32 m (NaN where no valid ray).

Exact correspondences: :func:`cast_pixels` returns the world point seen at any
(sub-)pixel of a frame (the float64 ray hit, not an interpolated depth map);
:func:`project_visible` projects world points into a frame with the
rolling-shutter fixed point on the row, and reports them visible when in the
image, in the lens model's field of view, and not occluded (the ray from the
camera centre at the observation time hits nothing nearer than the point).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .._checks import describe, finite_scalar, float_array
from ..errors import InputError
from ..types import Camera, Rig, distort_normalized, fisheye_bearings, undistort_pixels
from .trajectory import Trajectory

__all__ = ["TEXTURE_KINDS", "Scene", "RenderConfig", "Frame", "Renderer", "make_room_scene", "make_texture",
           "cast_rays", "cast_pixels", "project_visible", "camera_poses"]

TEXTURE_KINDS = ("noise", "blobs", "bricks", "checker", "rects", "mixed")
_N_LEVELS = 6
_BLOCK_SAMPLES = 1 << 16  # rays traced at once
# texture axes (a, b) of a face whose normal is along axis k
_FACE_AXES = {0: (1, 2), 1: (0, 2), 2: (0, 1)}


# ----------------------------------------------------------------------- textures


def _stretch(img: np.ndarray, lo: float = 15.0, hi: float = 240.0) -> np.ndarray:
    a, b = np.percentile(img, [1.0, 99.0])
    out = (img - a) * ((hi - lo) / max(b - a, 1e-6)) + lo
    return np.clip(out, 0.0, 255.0).astype(np.float32)


def _value_noise(rng, h: int, w: int, scales=(3, 6, 12, 24, 48, 96), decay: float = 0.75) -> np.ndarray:
    import cv2

    out = np.zeros((h, w), np.float32)
    amp = 1.0
    for s in scales:
        gh, gw = h // s + 3, w // s + 3
        grid = rng.random((gh, gw), dtype=np.float32)
        up = cv2.resize(grid, (gw * s, gh * s), interpolation=cv2.INTER_CUBIC)
        oy, ox = int(rng.integers(0, s)), int(rng.integers(0, s))
        out += amp * up[oy:oy + h, ox:ox + w]
        amp *= 1.0 / decay if s < 12 else decay
    return out


def _rects(rng, img: np.ndarray, n: int, size_range, rotated: float = 0.3) -> None:
    import cv2

    h, w = img.shape
    for _ in range(n):
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        rw, rh = rng.uniform(*size_range, 2)
        grey = float(rng.uniform(0, 255))
        if rng.random() < rotated:
            ang = rng.uniform(0, np.pi)
            c, s = np.cos(ang), np.sin(ang)
            pts = np.array([[-rw, -rh], [rw, -rh], [rw, rh], [-rw, rh]]) * 0.5 @ np.array([[c, s], [-s, c]])
            pts = np.round(pts + [cx, cy]).astype(np.int32)
            cv2.fillPoly(img, [pts], grey)
        else:
            cv2.rectangle(img, (int(cx - rw / 2), int(cy - rh / 2)), (int(cx + rw / 2), int(cy + rh / 2)), grey, -1)


def make_texture(kind: str, height: int, width: int, rng: np.random.Generator) -> np.ndarray:
    """Grey texture (height, width) float32 in [0, 255], texels; features are >= ~3 texels.

    kind: one of :data:`TEXTURE_KINDS`: "noise" (multi-octave value noise), "blobs"
    (filled discs and ellipses), "bricks" (running bond with mortar), "checker"
    (cells of random grey), "rects" (overlapping axis-aligned and rotated
    rectangles), "mixed" (a random one of the others with rectangles on top).
    """
    import cv2

    if kind not in TEXTURE_KINDS:
        raise InputError("texture", f"one of {TEXTURE_KINDS}", describe(kind))
    h, w = int(height), int(width)
    if h < 2 or w < 2:
        raise InputError("texture size", "at least 2 x 2 texels", f"{h} x {w}")
    if kind == "mixed":
        base = make_texture(str(rng.choice(TEXTURE_KINDS[:-1])), h, w, rng)
        _rects(rng, base, max(1, h * w // 6000), (6, 60))
        return _finish(base)
    fine = _value_noise(rng, h, w, scales=(3, 8, 24), decay=0.6)
    fine = (fine - fine.mean()) * (40.0 / max(float(fine.std()), 1e-6))
    if kind == "noise":
        img = _stretch(_value_noise(rng, h, w))
    elif kind == "blobs":
        img = np.full((h, w), float(rng.uniform(60, 200)), np.float32)
        for _ in range(max(1, h * w // 250)):
            c = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            ax = (int(rng.uniform(2, 14)), int(rng.uniform(2, 14)))
            cv2.ellipse(img, c, ax, float(rng.uniform(0, 180)), 0, 360, float(rng.uniform(0, 255)), -1)
        img += 0.5 * fine
    elif kind == "bricks":
        bw, bh = int(rng.integers(18, 36)), int(rng.integers(7, 14))
        mortar = float(rng.uniform(1.5, 3.0))
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        row = np.floor(yy / bh)
        xs = xx + (row % 2) * (bw / 2)
        col = np.floor(xs / bw)
        grey = rng.uniform(50, 210, (int(row.max()) + 2, int(col.max()) + 2)).astype(np.float32)
        img = grey[row.astype(int), col.astype(int)]
        edge = np.minimum(np.minimum(yy % bh, bh - yy % bh), np.minimum(xs % bw, bw - xs % bw))
        img = np.where(edge < mortar, float(rng.uniform(200, 245)), img) + 0.6 * fine
    elif kind == "checker":
        cs = int(rng.integers(6, 20))
        yy, xx = np.mgrid[0:h, 0:w]
        grey = rng.uniform(0, 255, (h // cs + 2, w // cs + 2)).astype(np.float32)
        img = grey[yy // cs, xx // cs] + 0.4 * fine
    else:  # rects
        img = np.full((h, w), float(rng.uniform(80, 180)), np.float32)
        _rects(rng, img, max(1, h * w // 120), (3, 40))
        img += 0.4 * fine
    return _finish(img)


def _finish(img: np.ndarray) -> np.ndarray:
    import cv2

    img = np.clip(img, 0, 255).astype(np.float32)
    return cv2.GaussianBlur(img, (0, 0), 0.7)


# -------------------------------------------------------------------------- scene


@dataclass(frozen=True, eq=False)
class Scene:
    """Axis-aligned textured box room (see the module docstring).

    room_lo, room_hi (3,) m: the room's corners (seen from inside).
    box_lo, box_hi (B, 3) m: inner boxes (seen from outside).
    Faces: 6 room faces (x-lo, x-hi, y-lo, y-hi, floor, ceiling), then 6 per box
    in the same order; face_axis (F,) normal axis, face_origin (F, 3) m texel
    origin, face_shade (F,) gain.  texel_size m.  Atlas: level_offset,
    level_width, level_height (F, L) index the flat float32 ``atlas``.
    """

    room_lo: np.ndarray
    room_hi: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    texel_size: float
    face_axis: np.ndarray
    face_origin: np.ndarray
    face_shade: np.ndarray
    level_offset: np.ndarray
    level_width: np.ndarray
    level_height: np.ndarray
    atlas: np.ndarray
    kinds: tuple

    @property
    def size(self) -> np.ndarray:
        """Room extent (3,) m."""
        return self.room_hi - self.room_lo

    @property
    def n_faces(self) -> int:
        return int(self.face_axis.shape[0])


def make_room_scene(rng: np.random.Generator, *, size=(8.0, 6.0, 3.0), n_boxes: int = 4,
                    pillar: bool = True, texture: str | tuple = "mixed", texel_size: float = 0.01,
                    wall_band: float = 0.9) -> Scene:
    """A textured room, deterministic from ``rng``.

    size (3,) m: room extent (x, y, z), centred on x = y = 0, floor at z = 0.
    n_boxes: blocks standing on the floor within ``wall_band`` m of the walls,
    0.4-2 m high.  pillar: a floor-to-ceiling pillar (half width 0.2-0.35 m)
    near the centre.  texture: a kind of :data:`TEXTURE_KINDS`, or a tuple of
    kinds drawn from per face.  texel_size m per texel (0.01: a texel is a pixel
    at ~4.6 m for a 458 px focal length).
    The motions of :mod:`.motions` keep >= 1.5 m from the walls and >= 0.9 m from
    the centre by default, clear of these boxes.
    """
    import cv2

    if not isinstance(rng, np.random.Generator):
        raise InputError("rng", "a numpy Generator", describe(rng))
    size = float_array("size", size, (3,))
    if np.any(size < 2.0):
        raise InputError("size", "room extents >= 2 m", f"{size.tolist()}")
    if isinstance(n_boxes, bool) or not isinstance(n_boxes, (int, np.integer)) or n_boxes < 0:
        raise InputError("n_boxes", "a non-negative integer", describe(n_boxes))
    texel = finite_scalar("texel_size", texel_size, positive=True)
    band = finite_scalar("wall_band", wall_band, positive=True)
    kinds = (texture,) if isinstance(texture, str) else tuple(texture)
    if not kinds or any(k not in TEXTURE_KINDS for k in kinds):
        raise InputError("texture", f"a kind or a tuple of kinds from {TEXTURE_KINDS}", describe(texture))
    n_tex = int(np.ceil(size.max() / texel))
    if n_tex > 8192:
        raise InputError("texel_size", f"<= 8192 texels along the longest wall ({size.max() / 8192:.4g} m or more)",
                         repr(texel))
    lo = np.array([-size[0] / 2, -size[1] / 2, 0.0])
    hi = np.array([size[0] / 2, size[1] / 2, size[2]])
    blo, bhi = [], []
    for _ in range(int(n_boxes)):
        wall = int(rng.integers(0, 4))
        k, side = wall // 2, wall % 2
        other = 1 - k
        depth = rng.uniform(0.3, band)
        length = rng.uniform(0.4, 1.5)
        b0, b1 = lo.copy(), hi.copy()
        if side == 0:
            b0[k], b1[k] = lo[k], lo[k] + depth
        else:
            b0[k], b1[k] = hi[k] - depth, hi[k]
        c = rng.uniform(lo[other] + length / 2, hi[other] - length / 2)
        b0[other], b1[other] = c - length / 2, c + length / 2
        b0[2], b1[2] = 0.0, min(rng.uniform(0.4, 2.0), size[2])
        blo.append(b0)
        bhi.append(b1)
    if pillar:
        hw = rng.uniform(0.2, 0.35)
        c = rng.uniform(-0.15, 0.15, 2)
        blo.append(np.array([c[0] - hw, c[1] - hw, 0.0]))
        bhi.append(np.array([c[0] + hw, c[1] + hw, size[2]]))
    box_lo = np.array(blo).reshape(-1, 3)
    box_hi = np.array(bhi).reshape(-1, 3)
    axis, origin, ext, shade, face_kinds = [], [], [], [], []
    for b_lo, b_hi in [(lo, hi)] + list(zip(box_lo, box_hi)):
        for k in range(3):
            for side in range(2):
                a, b = _FACE_AXES[k]
                o = b_lo.copy()
                o[k] = b_lo[k] if side == 0 else b_hi[k]
                axis.append(k)
                origin.append(o)
                ext.append((b_hi[a] - b_lo[a], b_hi[b] - b_lo[b]))
                shade.append(rng.uniform(0.75, 1.0))
                face_kinds.append(str(rng.choice(kinds)))
    F = len(axis)
    offs = np.zeros((F, _N_LEVELS), np.int64)
    wid = np.zeros((F, _N_LEVELS), np.int64)
    hei = np.zeros((F, _N_LEVELS), np.int64)
    chunks, pos = [], 0
    for f in range(F):
        tw = max(int(np.ceil(ext[f][0] / texel)) + 2, 4)
        th = max(int(np.ceil(ext[f][1] / texel)) + 2, 4)
        img = make_texture(face_kinds[f], th, tw, rng)
        for lev in range(_N_LEVELS):
            offs[f, lev], wid[f, lev], hei[f, lev] = pos, img.shape[1], img.shape[0]
            chunks.append(img.ravel())
            pos += img.size
            if min(img.shape) >= 2:
                img = cv2.pyrDown(img)
    atlas = np.concatenate(chunks).astype(np.float32)
    for arr in (offs, wid, hei, atlas):
        arr.setflags(write=False)
    return Scene(room_lo=lo, room_hi=hi, box_lo=box_lo, box_hi=box_hi, texel_size=texel,
                 face_axis=np.array(axis), face_origin=np.array(origin), face_shade=np.array(shade, np.float32),
                 level_offset=offs, level_width=wid, level_height=hei, atlas=atlas, kinds=tuple(face_kinds))


# ------------------------------------------------------------------- ray casting


def _cast_xyz(scene: Scene, o, d, boxes=None):
    """Core of :func:`cast_rays` on component lists o = (ox, oy, oz), d = (dx, dy, dz) (broadcastable arrays);
    boxes: indices of the inner boxes to test (None: all)."""
    dt = d[0].dtype
    tiny = dt.type(1e-30 if dt == np.float64 else 1e-20)
    inv = [1.0 / np.where(np.abs(dk) < tiny, tiny, dk) for dk in d]
    neg = [dk < 0 for dk in d]
    # room: exit distance, the nearest of the three slabs ahead
    t_best = face = None
    for k in range(3):
        bound = np.where(neg[k], dt.type(scene.room_lo[k]), dt.type(scene.room_hi[k]))
        tk = (bound - o[k]) * inv[k]
        fk = np.where(neg[k], np.int32(2 * k), np.int32(2 * k + 1))
        if t_best is None:
            t_best, face = tk, fk
        else:
            m = tk < t_best
            t_best = np.where(m, tk, t_best)
            face = np.where(m, fk, face)
    bad = ~(t_best >= 0)
    if np.any(bad):
        t_best = np.where(bad, dt.type(np.inf), t_best)
        face = np.where(bad, np.int32(-1), face)
    # inner boxes: entry distance (slab method)
    for b in (range(scene.box_lo.shape[0]) if boxes is None else boxes):
        tmins, tmax = [], None
        for k in range(3):
            t1 = (dt.type(scene.box_lo[b, k]) - o[k]) * inv[k]
            t2 = (dt.type(scene.box_hi[b, k]) - o[k]) * inv[k]
            tmins.append(np.minimum(t1, t2))
            tk = np.maximum(t1, t2)
            tmax = tk if tmax is None else np.minimum(tmax, tk)
        tnear = np.maximum(np.maximum(tmins[0], tmins[1]), tmins[2])
        hit = (tnear <= tmax) & (tnear > 0) & (tnear < t_best)
        if not np.any(hit):
            continue
        base = 6 + 6 * b
        fb = np.where(tnear == tmins[0], np.where(neg[0], base + 1, base),
                      np.where(tnear == tmins[1], np.where(neg[1], base + 3, base + 2),
                               np.where(neg[2], base + 5, base + 4))).astype(np.int32)
        t_best = np.where(hit, tnear, t_best)
        face = np.where(hit, fb, face)
    return t_best, face


def cast_rays(scene: Scene, origins, dirs):
    """Nearest hit of rays with the scene.

    origins: (..., 3) or broadcastable to dirs, m, world; dirs (..., 3) world
    directions (any length; t is in units of |dirs|).  Returns (t (...), face
    (...) int32): ray parameter of the hit and face index (-1 and inf for no
    hit: a ray from outside the room that misses it, or a zero direction).
    Works in the dtype of ``dirs`` (float32 for images, float64 for exact points).
    """
    d = np.asarray(dirs)
    dt = d.dtype if d.dtype in (np.float32, np.float64) else np.dtype(np.float64)
    d = d.astype(dt, copy=False)
    o = np.asarray(origins, dtype=dt)
    shape = np.broadcast_shapes(o.shape, d.shape)[:-1]
    t, face = _cast_xyz(scene, [o[..., k] for k in range(3)], [d[..., k] for k in range(3)])
    return np.broadcast_to(t, shape).copy(), np.broadcast_to(face, shape).copy()


class _FaceTables:
    """Per-face lookup tables for texturing (flat int32 / float32), cached on the scene id."""

    def __init__(self, scene: Scene):
        L = _N_LEVELS
        ax = scene.face_axis
        self.axis = ax.astype(np.int32)
        ka = np.where(ax == 0, 1, 0)
        kb = np.where(ax == 2, 1, 2)
        idx = np.arange(scene.n_faces)
        self.org_a = scene.face_origin[idx, ka].astype(np.float32)
        self.org_b = scene.face_origin[idx, kb].astype(np.float32)
        self.width = scene.level_width.ravel().astype(np.int32)
        self.height = scene.level_height.ravel().astype(np.int32)
        self.offset = scene.level_offset.ravel().astype(np.int32)
        self.scale = np.exp2(-np.arange(L, dtype=np.float32))
        self.L = L


_TABLES: dict = {}


def _tables(scene: Scene) -> _FaceTables:
    key = id(scene)
    entry = _TABLES.get(key)
    if entry is None or entry[0] is not scene:
        if len(_TABLES) > 16:
            _TABLES.clear()
        entry = (scene, _FaceTables(scene))
        _TABLES[key] = entry
    return entry[1]


def _bilinear_level(atlas, tab: _FaceTables, f, lv, sa, sb) -> np.ndarray:
    """Bilinear lookup in mip level lv of faces f at level-0 texel coordinates (sa, sb) (texel centres at integers)."""
    ti = f * np.int32(tab.L) + lv
    sc = tab.scale[lv]
    x = (sa + np.float32(0.5)) * sc - np.float32(0.5)
    y = (sb + np.float32(0.5)) * sc - np.float32(0.5)
    xf = np.floor(x)
    yf = np.floor(y)
    fx = x - xf
    fy = y - yf
    w = tab.width[ti]
    hh = tab.height[ti]
    xi = xf.astype(np.int32)
    yi = yf.astype(np.int32)
    x0 = np.clip(xi, 0, w - 1)
    x1 = np.clip(xi + 1, 0, w - 1)
    base = tab.offset[ti]
    r0 = np.clip(yi, 0, hh - 1) * w + base
    r1 = np.clip(yi + 1, 0, hh - 1) * w + base
    top = atlas[r0 + x0]
    top += (atlas[r0 + x1] - top) * fx
    bot = atlas[r1 + x0]
    bot += (atlas[r1 + x1] - bot) * fx
    return top + (bot - top) * fy


def _shade(scene: Scene, h, d, t, face, pix_angle) -> np.ndarray:
    """Trilinear texture value float32 at hits.

    h = (hx, hy, hz) world hit components m, d = unit world directions, t hit
    distance m, face (-1 allowed: value 0), pix_angle rad per pixel; all the same shape.
    """
    tab = _tables(scene)
    f = np.maximum(face, 0)
    ax = tab.axis[f]
    x_axis, z_axis = ax == 0, ax == 2
    inv_texel = np.float32(1.0 / scene.texel_size)
    sa = (np.where(x_axis, h[1], h[0]) - tab.org_a[f]) * inv_texel - np.float32(0.5)
    sb = (np.where(z_axis, h[1], h[2]) - tab.org_b[f]) * inv_texel - np.float32(0.5)
    cosi = np.abs(np.where(x_axis, d[0], np.where(z_axis, d[2], d[1])))
    foot = t * pix_angle * inv_texel / np.sqrt(np.maximum(cosi, np.float32(0.05)))
    lev = np.clip(np.log2(np.maximum(foot, np.float32(1e-6))), 0.0, _N_LEVELS - 1.001).astype(np.float32)
    l0 = lev.astype(np.int32)
    fl = lev - l0
    out = _bilinear_level(scene.atlas, tab, f, l0, sa, sb)
    up = np.flatnonzero(fl > 0)  # near surfaces sit at level 0 exactly: one lookup is enough there
    if up.size:
        fu = fl.ravel()[up]
        v1 = _bilinear_level(scene.atlas, tab, f.ravel()[up], np.minimum(l0.ravel()[up] + 1, _N_LEVELS - 1),
                             sa.ravel()[up], sb.ravel()[up])
        flat = out.reshape(-1)
        flat[up] += (v1 - flat[up]) * fu
    return out * np.where(face >= 0, scene.face_shade[f], np.float32(0.0))


# ------------------------------------------------------------------------ camera


def _project_camera(cam: Camera, X_c: np.ndarray, limit: float):
    """Pixels (n, 2) and validity (n,) of camera-frame points X_c (n, 3).

    radtan: z > 0 and normalized radius <= ``limit``; equidistant: ray angle
    <= ``limit`` (may exceed 90 deg).  Equals :func:`distort_normalized` for z > 0.
    """
    x, y, z = X_c[:, 0], X_c[:, 1], X_c[:, 2]
    if cam.model == "equidistant":
        d = cam.dist if cam.dist is not None else np.zeros(4)
        rho = np.hypot(x, y)
        th = np.arctan2(rho, z)
        t2 = th * th
        thd = th * (1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3]))))
        s = np.where(rho > 1e-300, thd / np.where(rho > 1e-300, rho, 1.0), 1.0 / np.where(z > 0, z, 1.0))
        xd, yd = x * s, y * s
        K = cam.K
        uv = np.stack([K[0, 0] * xd + K[0, 1] * yd + K[0, 2], K[1, 1] * yd + K[1, 2]], axis=-1)
        return uv, th <= limit
    front = z > 1e-9
    zs = np.where(front, z, 1.0)
    xy = np.stack([x / zs, y / zs], axis=-1)
    ok = front & (np.hypot(xy[:, 0], xy[:, 1]) <= limit)
    return distort_normalized(cam, xy), ok


def _bearings(cam: Camera, uv: np.ndarray):
    """Unit bearings (n, 3) float64 and validity (n,) of pixels uv (n, 2); checked by re-projection."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    if cam.model == "equidistant":
        b, ok = fisheye_bearings(cam, uv)
        limit = np.inf
    else:
        xy = undistort_pixels(cam, uv)
        ok = np.all(np.isfinite(xy), axis=1)
        xy = np.where(ok[:, None], xy, 0.0)
        b = np.column_stack([xy, np.ones(len(xy))])
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        limit = np.inf
    back, ok2 = _project_camera(cam, b, limit)
    ok &= ok2 & (np.abs(back - uv).max(axis=1) < 1e-6)
    return b, ok


@lru_cache(maxsize=64)
def _camera_limit(cam: Camera) -> float:
    """Field-of-view limit for projection: max normalized radius (radtan) or ray angle (equidistant)
    over the image border, plus 2 %, so points the lens model folds back into the image are rejected."""
    w, h = cam.width, cam.height
    s = np.arange(0, max(w, h), 0.5)
    border = np.concatenate([np.column_stack([s[s <= w - 1], np.zeros(np.sum(s <= w - 1))]),
                             np.column_stack([s[s <= w - 1], np.full(np.sum(s <= w - 1), h - 1.0)]),
                             np.column_stack([np.zeros(np.sum(s <= h - 1)), s[s <= h - 1]]),
                             np.column_stack([np.full(np.sum(s <= h - 1), w - 1.0), s[s <= h - 1]])])
    b, ok = _bearings(cam, border)
    if not np.any(ok):
        return 0.0
    b = b[ok]
    if cam.model == "equidistant":
        return float(np.arctan2(np.hypot(b[:, 0], b[:, 1]), b[:, 2]).max() * 1.02)
    return float((np.hypot(b[:, 0], b[:, 1]) / b[:, 2]).max() * 1.02)


def _check_camera(cam, field: str = "camera") -> Camera:
    if not isinstance(cam, Camera):
        raise InputError(field, "a Camera", describe(cam))
    if cam.K is None or cam.width is None or cam.height is None:
        raise InputError(field, "a Camera with K, width and height for rendering",
                         f"K={'set' if cam.K is not None else None}, width={cam.width}, height={cam.height}")
    return cam


def _check_traj(traj) -> None:
    if not (callable(getattr(traj, "rotation", None)) and callable(getattr(traj, "position", None))):
        raise InputError("traj", "a Trajectory (rotation(t) -> R_wb (n, 3, 3), position(t) -> p_wb (n, 3))",
                         describe(traj))


def camera_poses(traj: Trajectory, cam: Camera, t) -> tuple[np.ndarray, np.ndarray]:
    """(R_wc (n, 3, 3), c_w (n, 3)): camera orientation and centre in the world at times t (n,) s.

    traj: any object with ``rotation(t)`` (R_wb) and ``position(t)`` (p_wb) like :class:`Trajectory`.
    """
    _check_traj(traj)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    R_wb = traj.rotation(t)
    p_wb = traj.position(t)
    return R_wb @ cam.R_imu_cam, p_wb + R_wb @ cam.p_imu_cam


# ------------------------------------------------------------------------ render


@dataclass(frozen=True)
class RenderConfig:
    """Image formation options.

    supersample: s x s samples per pixel (1 = one ray through the pixel centre).
    noise_sigma: Gaussian grey-level noise, std in grey levels (needs an rng).
    vignetting: relative darkening at the image corner (0 = none), quadratic in the radius.
    gain: brightness factor applied before noise.
    """

    supersample: int = 1
    noise_sigma: float = 0.0
    vignetting: float = 0.0
    gain: float = 1.0

    def __post_init__(self):
        s = self.supersample
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 1 <= s <= 4:
            raise InputError("supersample", "an integer in [1, 4]", describe(s))
        finite_scalar("noise_sigma", self.noise_sigma, nonneg=True)
        v = finite_scalar("vignetting", self.vignetting, nonneg=True)
        if v >= 1:
            raise InputError("vignetting", "a fraction in [0, 1)", repr(v))
        finite_scalar("gain", self.gain, positive=True)


@dataclass(frozen=True, eq=False)
class Frame:
    """A rendered image: image (H, W) uint8; depth (H, W) float32 camera z of the pixel-centre hit, m
    (NaN: no valid ray); t_frame s (first row); cam index into the rig."""

    image: np.ndarray
    depth: np.ndarray
    t_frame: float
    cam: int


class _CamRays:
    """Pre-computed sample bearings of one camera (float32 component planes), validity and pixel angles."""

    def __init__(self, cam: Camera, s: int):
        W, H = cam.width, cam.height
        off = (np.arange(s) + 0.5) / s - 0.5
        us = (np.arange(W)[:, None] + off[None, :]).ravel()
        vs = (np.arange(H)[:, None] + off[None, :]).ravel()
        uu, vv = np.meshgrid(us, vs)
        b, ok = _bearings(cam, np.column_stack([uu.ravel(), vv.ravel()]))
        b = b.reshape(H * s, W * s, 3)
        ok = ok.reshape(H * s, W * s)
        # angular size of one pixel: angle to the horizontal neighbour sample, times s
        ang = np.empty((H * s, W * s))
        dots = np.clip(np.einsum("ijk,ijk->ij", b[:, 1:], b[:, :-1]), -1.0, 1.0)
        ang[:, :-1] = np.arccos(dots) * s
        ang[:, -1] = ang[:, -2]
        self.s = s
        self.rows = vs
        self.b = [np.ascontiguousarray(np.where(ok, b[..., k], 0.0), dtype=np.float32) for k in range(3)]
        self.ok = ok
        self.pix_angle = np.where(ok, ang, 0.0).astype(np.float32)
        if s % 2 == 1:
            self.centre = None
        else:
            uc, vc = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
            bc, okc = _bearings(cam, np.column_stack([uc.ravel(), vc.ravel()]))
            bc = bc.reshape(H, W, 3)
            okc = okc.reshape(H, W)
            self.centre = ([np.ascontiguousarray(np.where(okc, bc[..., k], 0.0), dtype=np.float32)
                            for k in range(3)], okc)
        r2 = ((np.arange(W) - cam.K[0, 2]) ** 2)[None, :] + ((np.arange(H) - cam.K[1, 2]) ** 2)[:, None]
        self.r2_rel = (r2 / max(float(r2.max()), 1e-9)).astype(np.float32)


def _boxes_in_view(scene: Scene, R_wc: np.ndarray, c_w: np.ndarray, b, ok) -> list:
    """Inner boxes whose bounding sphere meets the cone of the camera's rays (from every pose of the frame).

    R_wc (n, 3, 3), c_w (n, 3): the frame's poses (one per row for a rolling shutter); b, ok: the bearings.
    """
    bz = b[2][ok]
    if bz.size == 0:
        return []
    half = float(np.arccos(np.clip(bz.min(), -1.0, 1.0)))  # widest ray from the optical axis
    centres = 0.5 * (scene.box_lo + scene.box_hi)
    radii = 0.5 * np.linalg.norm(scene.box_hi - scene.box_lo, axis=1)
    idx = np.unique(np.linspace(0, len(R_wc) - 1, min(len(R_wc), 5)).round().astype(int))
    keep = []
    for j in range(len(centres)):
        v = centres[j] - c_w[idx]
        dist = np.linalg.norm(v, axis=1)
        if np.any(dist <= radii[j] * 1.01):
            keep.append(j)
            continue
        cosang = np.einsum("ni,ni->n", v, R_wc[idx][:, :, 2]) / dist
        ang = np.arccos(np.clip(cosang, -1.0, 1.0))
        if np.any(ang <= half + np.arcsin(np.minimum(radii[j] / dist, 1.0)) + 0.05):
            keep.append(j)
    return keep


@lru_cache(maxsize=8)
def _cam_rays(cam: Camera, s: int) -> _CamRays:
    """Rays of a camera (Camera hashes by identity), shared by every Renderer of that camera."""
    return _CamRays(cam, s)


class Renderer:
    """Renders frames of a :class:`Scene` for every camera of a :class:`Rig` (rays cached per camera).

    Example::

        scene = make_room_scene(np.random.default_rng(0))
        frame = Renderer(scene, rig).render(traj, t_frame=0.5, cam=0)
    """

    def __init__(self, scene: Scene, rig: Rig, config: RenderConfig = RenderConfig()):
        if not isinstance(scene, Scene):
            raise InputError("scene", "a Scene", describe(scene))
        if isinstance(rig, Camera):
            rig = Rig((rig,))
        if not isinstance(rig, Rig):
            raise InputError("rig", "a Rig", describe(rig))
        for i, c in enumerate(rig.cameras):
            _check_camera(c, f"rig.cameras[{i}]")
        if not isinstance(config, RenderConfig):
            raise InputError("config", "a RenderConfig", describe(config))
        self.scene = scene
        self.rig = rig
        self.config = config

    def _cam_rays(self, ci: int) -> _CamRays:
        return _cam_rays(self.rig[ci], self.config.supersample)

    def _trace(self, traj, cam, t_frame, b, rows, ok):
        """Hit distance, face, world hit and world direction components of sample bearings b (3 planes (R, C))
        whose rows are at ``rows`` px (one pose per row for a rolling shutter)."""
        if cam.row_time > 0:
            R_wc, c_w = camera_poses(traj, cam, t_frame + rows * cam.row_time)
            Rc = R_wc.astype(np.float32)[:, None, :, :]  # (R, 1, 3, 3)
            o = [c_w[:, None, k].astype(np.float32) for k in range(3)]
        else:
            R_wc, c_w = camera_poses(traj, cam, t_frame)
            Rc = R_wc[0].astype(np.float32)[None, None]
            o = [np.float32(c_w[0, k]) for k in range(3)]
        d = [Rc[..., i, 0] * b[0] + Rc[..., i, 1] * b[1] + Rc[..., i, 2] * b[2] for i in range(3)]
        t, face = _cast_xyz(self.scene, o, d, _boxes_in_view(self.scene, R_wc, c_w, b, ok))
        miss = ~ok | ~np.isfinite(t)
        if np.any(miss):
            t = np.where(miss, np.float32(np.inf), t)
            face = np.where(miss, np.int32(-1), face)
        tz = np.where(miss, np.float32(0.0), t)
        h = [o[k] + tz * d[k] for k in range(3)]
        return t, face, h, d

    def render(self, traj: Trajectory, t_frame: float, cam: int = 0, *,
               rng: np.random.Generator | None = None) -> Frame:
        """Image and depth of camera ``cam`` for the frame whose first row is exposed at ``t_frame`` s."""
        _check_traj(traj)
        t_frame = finite_scalar("t_frame", t_frame)
        if isinstance(cam, bool) or not isinstance(cam, (int, np.integer)) or not 0 <= cam < len(self.rig):
            raise InputError("cam", f"a camera index in [0, {len(self.rig) - 1}]", describe(cam))
        cfg = self.config
        if cfg.noise_sigma > 0 and not isinstance(rng, np.random.Generator):
            raise InputError("rng", "a numpy Generator for pixel noise", describe(rng))
        camera = self.rig[cam]
        cr = self._cam_rays(int(cam))
        n_rows = cr.rows.shape[0]
        t = np.empty(cr.ok.shape, np.float32)
        img = np.empty(cr.ok.shape, np.float32)
        step = max(1, _BLOCK_SAMPLES // cr.ok.shape[1])  # blocks of rows that stay in cache
        for r0 in range(0, n_rows, step):
            sl = slice(r0, min(r0 + step, n_rows))
            tb, fb, hb, db = self._trace(traj, camera, t_frame, [b[sl] for b in cr.b], cr.rows[sl], cr.ok[sl])
            t[sl] = tb
            img[sl] = _shade(self.scene, hb, db, np.where(fb >= 0, tb, np.float32(0.0)), fb, cr.pix_angle[sl])
        s = cr.s
        H, W = camera.height, camera.width
        if s > 1:
            img = img.reshape(H, s, W, s).mean(axis=(1, 3), dtype=np.float32)
        if cfg.gain != 1:
            img *= np.float32(cfg.gain)
        if cfg.vignetting > 0:
            img *= 1.0 - np.float32(cfg.vignetting) * cr.r2_rel
        if cfg.noise_sigma > 0:
            img += rng.standard_normal(img.shape, dtype=np.float32) * np.float32(cfg.noise_sigma)
        image = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        # depth of the pixel-centre ray
        if s % 2 == 1:
            c = s // 2
            tc = t.reshape(H, s, W, s)[:, c, :, c]
            zc = cr.b[2].reshape(H, s, W, s)[:, c, :, c]
        else:
            bc, okc = cr.centre
            tc, _, _, _ = self._trace(traj, camera, t_frame, bc, np.arange(H, dtype=float), okc)
            zc = bc[2]
        fin = np.isfinite(tc)
        depth = np.full((H, W), np.nan, np.float32)
        depth[fin] = tc[fin] * zc[fin]
        image.setflags(write=False)
        depth.setflags(write=False)
        return Frame(image=image, depth=depth, t_frame=t_frame, cam=int(cam))


# ----------------------------------------------------------- exact correspondences


def cast_pixels(scene: Scene, traj: Trajectory, cam: Camera, t_frame: float, uv):
    """World points seen at (sub-)pixels uv (n, 2) of the frame starting at t_frame (s).

    Each pixel's ray (float64, the camera's lens model) leaves the camera centre
    at the pose of its row time ``t_frame + v * row_time``.  Returns
    (P_w (n, 3) m, depth (n,) camera z m, face (n,) int, valid (n,) bool);
    invalid (outside the lens model, or no hit) rows are NaN.
    """
    cam = _check_camera(cam)
    uv = float_array("uv", uv, (None, 2))
    t_frame = finite_scalar("t_frame", t_frame)
    b, ok = _bearings(cam, uv)
    R_wc, c_w = camera_poses(traj, cam, t_frame + uv[:, 1] * cam.row_time)
    d = np.einsum("nij,nj->ni", R_wc, b)
    t, face = cast_rays(scene, c_w, d)
    valid = ok & np.isfinite(t) & (face >= 0)
    P = np.where(valid[:, None], c_w + t[:, None] * d, np.nan)
    depth = np.where(valid, t * b[:, 2], np.nan)
    return P, depth, np.where(valid, face, -1), valid


def project_visible(scene: Scene, traj: Trajectory, cam: Camera, t_frame: float, P_w, *,
                    margin_px: float = 0.0, near: float = 0.05, occlusion_tol: float = 1e-6,
                    iterations: int = 10):
    """Project world points P_w (n, 3) m into the frame starting at t_frame (s).

    Rolling shutter: fixed point ``t = t_frame + v * row_time`` on the projected
    (distorted) row, ``iterations`` times (global shutter: one projection).
    Returns (uv (n, 2) px, visible (n,), t_obs (n,) s).  Visible: inside the image
    by ``margin_px``, within the lens model's field of view, in front by ``near`` m,
    and not occluded: the ray from the camera centre at t_obs towards the point
    hits the scene no nearer than ``|P - c| (1 - occlusion_tol) - occlusion_tol``.
    """
    cam = _check_camera(cam)
    P = float_array("P_w", P_w, (None, 3))
    t_frame = finite_scalar("t_frame", t_frame)
    margin = finite_scalar("margin_px", margin_px, nonneg=True)
    tol = finite_scalar("occlusion_tol", occlusion_tol, nonneg=True)
    limit = _camera_limit(cam)
    t = np.full(P.shape[0], t_frame)
    for _ in range(int(iterations) if cam.row_time > 0 else 1):
        R_wc, c_w = camera_poses(traj, cam, t)
        X = np.einsum("nji,nj->ni", R_wc, P - c_w)
        uv, ok = _project_camera(cam, X, limit)
        if cam.row_time > 0:
            t = t_frame + np.clip(np.where(ok, uv[:, 1], 0.0), 0, cam.height - 1) * cam.row_time
    if cam.row_time > 0:  # pose at the final time
        R_wc, c_w = camera_poses(traj, cam, t)
        X = np.einsum("nji,nj->ni", R_wc, P - c_w)
        uv, ok = _project_camera(cam, X, limit)
    dist = np.linalg.norm(X, axis=1)
    lo, eps = margin - 1e-9, 1e-9  # a pixel on the border is inside despite rounding
    vis = ok & (dist > near) & (uv[:, 0] >= lo) & (uv[:, 1] >= lo) \
        & (uv[:, 0] <= cam.width - 1 - margin + eps) & (uv[:, 1] <= cam.height - 1 - margin + eps)
    if cam.model != "equidistant":
        vis &= X[:, 2] > near
    if np.any(vis):
        tt, _ = cast_rays(scene, c_w[vis], (P - c_w)[vis] / dist[vis, None])
        vis[np.flatnonzero(vis)] = tt >= dist[vis] * (1 - tol) - tol
    return uv, vis, t
