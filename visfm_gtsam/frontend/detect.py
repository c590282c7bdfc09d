"""FAST corner detection spread over the image.

1. Grid: ``grid_cols`` x ``grid_rows`` cells; each cell's share of the budget is
   ``ceil(max_tracks / cells)``.  A small top-up (fewer than 10 % of
   ``max_tracks`` new corners wanted) searches only cells below their share,
   emptiest first, each as its own region of interest, in batches until twice
   the wanted number of candidates is found (cheap: a few lost tracks cost a
   few cells, not the whole image); otherwise the whole image is searched.
2. FAST (``cv2.FastFeatureDetector``, non-maximum suppression) outside a mask
   of discs of radius ``min_distance_px`` around live tracks and outside a
   border; retried once at half the threshold if too few corners.
3. Bucketing: corners sorted by (rank within their cell, -response), the rank
   offset by the live tracks already in the cell, so new corners fill the
   emptiest cells first and every cell gets its strongest corner first.
4. Minimum spacing: greedy in that order, each accepted corner masks a disc.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .config import FrontendConfig

__all__ = ["detect_corners", "TOP_UP_FRACTION"]

#: below this share of max_tracks, new corners are searched only in the cells below their share
TOP_UP_FRACTION = 0.1
_FAST_PAD = 3  # FAST's ring radius: pad a region of interest by it


def _fast(image: np.ndarray, threshold: int, mask: np.ndarray, rois) -> tuple[np.ndarray, np.ndarray]:
    det = cv2.FastFeatureDetector_create(threshold=int(threshold), nonmaxSuppression=True)
    uvs, resps = [], []
    for x0, y0, x1, y1 in rois:
        kps = det.detect(image[y0:y1, x0:x1], mask[y0:y1, x0:x1])
        if kps:
            uvs.append(cv2.KeyPoint_convert(kps) + np.array([x0, y0], np.float32))
            resps.append(np.array([k.response for k in kps], dtype=np.float32))
    if not uvs:
        return np.zeros((0, 2), np.float32), np.zeros(0, np.float32)
    return np.concatenate(uvs), np.concatenate(resps)


def detect_corners(image: np.ndarray, live_uv: np.ndarray, n_new: int, config: FrontendConfig) -> np.ndarray:
    """Up to ``n_new`` new corners (m, 2) float32 pixels of a uint8 image.

    live_uv (k, 2): pixels of the live tracks (masked, and counted per cell).
    """
    if n_new <= 0:
        return np.zeros((0, 2), np.float32)
    h, w = image.shape
    b = config.border_px
    r = int(round(config.min_distance_px))
    gc, gr = config.grid_cols, config.grid_rows
    live_uv = np.asarray(live_uv, dtype=np.float64).reshape(-1, 2)

    def cell_of(p):
        return (np.clip((p[:, 1] * gr / h).astype(np.int64), 0, gr - 1) * gc
                + np.clip((p[:, 0] * gc / w).astype(np.int64), 0, gc - 1))

    counts = np.bincount(cell_of(live_uv), minlength=gc * gr) if live_uv.shape[0] else np.zeros(gc * gr, np.int64)
    mask = np.zeros((h, w), np.uint8)
    mask[b:h - b, b:w - b] = 255
    if r > 0:
        for u, v in np.round(live_uv).astype(np.int64):
            cv2.circle(mask, (int(u), int(v)), r, 0, -1)
    if n_new < TOP_UP_FRACTION * config.max_tracks and live_uv.shape[0]:
        share = math.ceil(config.max_tracks / (gc * gr))
        xs = np.linspace(0, w, gc + 1).astype(np.int64)
        ys = np.linspace(0, h, gr + 1).astype(np.int64)
        cells = np.flatnonzero(counts < share)
        cells = cells[np.argsort(counts[cells], kind="stable")]  # emptiest first
        rois = [(max(xs[c % gc] - _FAST_PAD, 0), max(ys[c // gc] - _FAST_PAD, 0),
                 min(xs[c % gc + 1] + _FAST_PAD, w), min(ys[c // gc + 1] + _FAST_PAD, h)) for c in cells]
        batch = max(2, math.ceil(2 * n_new / share))
    else:
        rois = [(0, 0, w, h)]
        batch = 1
    parts, searched = [], 0
    for k in range(0, len(rois), batch):
        parts.append(_fast(image, config.fast_threshold, mask, rois[k:k + batch]))
        searched = k + batch
        if sum(p[0].shape[0] for p in parts) >= 2 * n_new:
            break
    uv = np.concatenate([p[0] for p in parts]) if parts else np.zeros((0, 2), np.float32)
    resp = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0, np.float32)
    if uv.shape[0] < n_new and config.fast_threshold > 2 and rois:
        uv, resp = _fast(image, max(config.fast_threshold // 2, 1), mask, rois[:searched])
    if uv.shape[0] == 0:
        return uv
    cell = cell_of(uv)
    order = np.lexsort((-resp, cell))
    cs = cell[order]
    rank = np.empty_like(cell)
    rank[order] = np.arange(cs.size) - np.searchsorted(cs, cs, side="left")
    rank = rank + counts[cell]
    order = np.lexsort((-resp, rank))
    if r <= 0:
        return uv[order[:n_new]]
    picked = []
    for i in order:
        u, v = int(round(float(uv[i, 0]))), int(round(float(uv[i, 1])))
        if mask[v, u]:
            picked.append(i)
            if len(picked) >= n_new:
                break
            cv2.circle(mask, (u, v), r, 0, -1)
    return uv[np.array(picked, dtype=np.int64)] if picked else np.zeros((0, 2), np.float32)
