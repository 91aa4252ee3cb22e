"""Analytic parallel-jaw grasp labels from a top-down depth crop (our stand-in for Cornell labels).

The label rule (documented in docs/vision.md as well)
------------------------------------------------------
Heights above the table are ``h = table_depth − depth`` (z-depth, metres; the table is the plane
z = 0 and the camera looks straight down, so the table has one constant z-depth).  Pixels with
``h > object_height_m`` (4 mm) are *object*.  For each of ``n_angles`` closing directions θ
(image angle, from +u towards −v, in [0, π)) the height map is rotated so θ lies along the rows,
and along every row each run of object pixels ``[L, R]`` is a candidate grasp whose jaws close
along the row.  A candidate is kept when

1. both ends of the run are observed (the run does not touch the crop border or unknown pixels),
   i.e. the depth *drops* to the table on both sides;
2. the jaw opening ``(R − L + 1) + 2·margin`` fits the maximum opening (``max_opening_m``);
3. there is free space for a finger outside both ends: at least ``finger_thickness_m`` of
   non-object pixels before the next object run (or the crop border);
4. the grasp is antipodal over the finger's width: the runs through the same column ``±jaw_half``
   rows away are also valid and their ends moved by at most ``jaw_half·tan(friction_angle)`` px,
   i.e. both contact edges are within ``friction_angle`` of perpendicular to the closing line.

Like a Cornell rectangle, each kept grasp labels only the *centre third* of its opening: a pixel
with ``|x − (L + R)/2| ≤ opening/6`` gets quality 1, angle θ and width = opening (px).  When a
pixel is labelled at several angles the narrowest opening wins (ties: the smaller angle index),
which puts the label across the short side of elongated objects.  Metric lengths are converted to
pixels at the table depth, ``px = m·fx / table_depth``.  The rule is deterministic: the same depth
crop gives the same labels.

:func:`label_grasps` also returns the *label rectangles* used by the Cornell-style metric: every
kept grasp whose row passes through the run's midpoint (one in ``rect_stride`` rows), with centre,
angle, length = opening and width = opening / 2 (the rectangle GG-CNN draws for a prediction).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["LabelParams", "GraspLabels", "label_grasps", "table_depth_estimate", "object_mask"]


@dataclass(frozen=True)
class LabelParams:
    """Geometry of the rule; lengths in metres, angles in radians."""

    n_angles: int = 16
    object_height_m: float = 0.004
    max_opening_m: float = 0.085  # = 150 px at 0.35 m with fx = 616.4, GG-CNN's width scale
    margin_m: float = 0.005  # clearance added on each side of the object for the jaw opening
    finger_thickness_m: float = 0.010
    jaw_half_m: float = 0.005  # half the finger width along the jaw (consistency check, ±rows)
    friction_angle_rad: float = np.deg2rad(30.0)
    min_width_m: float = 0.004
    rect_stride: int = 3


@dataclass(frozen=True)
class GraspLabels:
    """Per-pixel training targets and the label rectangles of one crop."""

    quality: np.ndarray  # (H, W) float32 in {0, 1}
    angle: np.ndarray  # (H, W) float32 image angle in [-π/2, π/2)
    width_px: np.ndarray  # (H, W) float32 opening in pixels (0 where quality is 0)
    rects: np.ndarray  # (N, 5) float32 [row, col, angle, length_px, width_px]

    def targets(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """GG-CNN targets: quality, cos 2θ, sin 2θ, clip(width, 0, 150)/150 (all float32)."""
        q = self.quality.astype(np.float32)
        c = (np.cos(2 * self.angle) * q).astype(np.float32)
        s = (np.sin(2 * self.angle) * q).astype(np.float32)
        w = (np.clip(self.width_px, 0, 150.0) / 150.0).astype(np.float32)
        return q, c, s, w


def table_depth_estimate(depth_m: np.ndarray) -> float:
    """Robust z-depth of the table: the 90th percentile of valid pixels (objects cover < 50 %)."""
    d = np.asarray(depth_m, dtype=np.float64)
    v = d[np.isfinite(d) & (d > 0)]
    if v.size == 0:
        raise ValueError(f"depth image of shape {d.shape} has no valid pixels")
    return float(np.percentile(v, 90))


def object_mask(depth_m: np.ndarray, table_depth_m: float | None = None, height_m: float = 0.004) -> np.ndarray:
    """Boolean mask of pixels more than ``height_m`` above the table."""
    d = np.asarray(depth_m, dtype=np.float64)
    t = table_depth_estimate(d) if table_depth_m is None else float(table_depth_m)
    with np.errstate(invalid="ignore"):
        return np.isfinite(d) & (t - d > height_m)


def _runs(mask: np.ndarray, known: np.ndarray):
    """Row-wise run geometry for every pixel: left/right end of its run and free gaps beyond them."""
    h, w = mask.shape
    idx = np.broadcast_to(np.arange(w), (h, w))
    prev = np.zeros_like(mask)
    prev[:, 1:] = mask[:, :-1]
    nxt = np.zeros_like(mask)
    nxt[:, :-1] = mask[:, 1:]
    left = np.maximum.accumulate(np.where(mask & ~prev, idx, -1), axis=1)
    right = np.minimum.accumulate(np.where(mask & ~nxt, idx, w)[:, ::-1], axis=1)[:, ::-1]
    big = 10 * w
    last_obj = np.maximum.accumulate(np.where(mask, idx, -big), axis=1)  # last object px at or before x
    next_obj = np.minimum.accumulate(np.where(mask, idx, big)[:, ::-1], axis=1)[:, ::-1]
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    lc = np.clip(left - 1, 0, w - 1)
    rc = np.clip(right + 1, 0, w - 1)
    ends_seen = (left >= 1) & (right <= w - 2) & known[rows, lc] & known[rows, rc]
    gap_left = left - 1 - last_obj[rows, lc]
    gap_right = next_obj[rows, rc] - right - 1
    return left, right, ends_seen, gap_left, gap_right


def label_grasps(
    depth_m: np.ndarray,
    fx_px: float = 616.4,
    table_depth_m: float | None = None,
    params: LabelParams = LabelParams(),
) -> GraspLabels:
    """Compute the analytic grasp labels of one depth crop (see the module docstring)."""
    d = np.asarray(depth_m, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"depth crop must be 2-D, got shape {d.shape}")
    t = table_depth_estimate(d) if table_depth_m is None else float(table_depth_m)
    px = fx_px / t  # pixels per metre at the table
    known = np.isfinite(d) & (d > 0)
    height = np.where(known, t - d, 0.0).astype(np.float32)

    hgt, wid = d.shape
    side = int(np.ceil(np.hypot(hgt, wid))) + 4
    oy, ox = (side - hgt) // 2, (side - wid) // 2
    canvas_h = np.zeros((side, side), np.float32)
    canvas_h[oy : oy + hgt, ox : ox + wid] = height
    canvas_k = np.zeros((side, side), np.uint8)
    canvas_k[oy : oy + hgt, ox : ox + wid] = known
    centre = ((side - 1) / 2.0, (side - 1) / 2.0)

    max_open = params.max_opening_m * px
    margin = params.margin_m * px
    finger = params.finger_thickness_m * px
    k = max(1, int(round(params.jaw_half_m * px)))
    tol = k * np.tan(params.friction_angle_rad) + 1.0
    min_w = params.min_width_m * px

    best_w = np.full((hgt, wid), np.inf, np.float32)
    best_a = np.zeros((hgt, wid), np.float32)
    rects: list[np.ndarray] = []
    cols = np.arange(side)[None, :]
    for i in range(params.n_angles):
        theta = np.pi * i / params.n_angles
        # rotate the content by -θ (cv2: positive = counter-clockwise as seen) so θ maps to +x
        m_rot = cv2.getRotationMatrix2D(centre, -np.rad2deg(theta), 1.0)
        hr = cv2.warpAffine(canvas_h, m_rot, (side, side), flags=cv2.INTER_NEAREST, borderValue=0)
        kr = cv2.warpAffine(canvas_k, m_rot, (side, side), flags=cv2.INTER_NEAREST, borderValue=0).astype(bool)
        mask = kr & (hr > params.object_height_m)
        left, right, seen, gl, gr = _runs(mask, kr)
        width_run = (right - left + 1).astype(np.float32)
        opening = width_run + 2 * margin
        valid = mask & seen & (gl >= finger) & (gr >= finger) & (opening <= max_open) & (width_run >= min_w)
        # antipodal over the jaw width: rows ±k valid with nearly the same ends
        ok = valid.copy()
        for sh in (k, -k):
            vs = np.roll(valid, sh, axis=0)
            ls = np.roll(left, sh, axis=0)
            rs = np.roll(right, sh, axis=0)
            ok &= vs & (np.abs(ls - left) <= tol) & (np.abs(rs - right) <= tol)
        ok[:k, :] = False
        ok[-k:, :] = False
        mid = 0.5 * (left + right)
        centre_third = ok & (np.abs(cols - mid) <= opening / 6.0)
        # back to the crop frame (nearest neighbour keeps labels crisp)
        inv = cv2.invertAffineTransform(m_rot)
        q_back = cv2.warpAffine(centre_third.astype(np.uint8), inv, (side, side), flags=cv2.INTER_NEAREST)
        w_back = cv2.warpAffine(np.where(centre_third, opening, 0).astype(np.float32), inv, (side, side), flags=cv2.INTER_NEAREST)
        q_c = q_back[oy : oy + hgt, ox : ox + wid].astype(bool)
        w_c = w_back[oy : oy + hgt, ox : ox + wid]
        better = q_c & (w_c < best_w - 1e-3)
        best_w[better] = w_c[better]
        best_a[better] = theta
        # label rectangles: grasps centred on the run midpoint, every rect_stride-th row
        rr, cc = np.nonzero(ok & (np.abs(cols - mid) <= 0.5) & ((np.arange(side) % params.rect_stride == 0)[:, None]))
        if rr.size:
            pts = np.stack([cc, rr, np.ones_like(rr)], axis=0).astype(np.float64)
            back = inv @ pts  # (2, N): x, y in canvas
            r0, c0 = back[1] - oy, back[0] - ox
            inside = (r0 >= 0) & (r0 <= hgt - 1) & (c0 >= 0) & (c0 <= wid - 1)
            op = opening[rr, cc]
            ang = np.full(rr.shape, theta if theta < np.pi / 2 else theta - np.pi)
            rects.append(np.stack([r0, c0, ang, op, op / 2], axis=1)[inside])

    quality = np.isfinite(best_w).astype(np.float32)
    angle = np.where(best_a >= np.pi / 2, best_a - np.pi, best_a).astype(np.float32) * quality
    width = np.where(quality > 0, best_w, 0).astype(np.float32)
    rect_arr = np.concatenate(rects, 0).astype(np.float32) if rects else np.zeros((0, 5), np.float32)
    return GraspLabels(quality=quality, angle=angle, width_px=width, rects=rect_arr)
