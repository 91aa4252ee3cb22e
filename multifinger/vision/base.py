"""Grasp type, the planner protocol, and the naive geometric baseline planner.

Conventions
-----------
* ``Grasp.yaw_rad`` is the world yaw (about +z) of the **closing axis** — the line through both
  jaws — wrapped to ``[0, π)`` because a parallel-jaw grasp is symmetric under a half turn.
* ``Grasp.angle_img`` is the same direction in the image (GG-CNN's angle: from +u towards −v),
  in ``[-π/2, π/2)``; ``u, v`` are full-image pixel coordinates (column, row).
* ``(x_m, y_m)`` is the world position of the grasp centre on the object's surface.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from multifinger.camera import CameraFrame

from .labels import object_mask, table_depth_estimate
from .processing import validate_depth

__all__ = ["Grasp", "GraspPlanner", "GeometricPlanner", "wrap_yaw", "grasps_to_array"]


def wrap_yaw(yaw_rad: float) -> float:
    """Wrap an angle to ``[0, π)`` (period π)."""
    y = float(np.mod(yaw_rad, np.pi))
    return 0.0 if y >= np.pi else y


@dataclass(frozen=True)
class Grasp:
    """A top-down parallel-jaw grasp in world and image coordinates."""

    x_m: float
    y_m: float
    yaw_rad: float  # world yaw of the closing axis, [0, π)
    quality: float
    width_m: float  # jaw opening
    u: float  # image column of the centre
    v: float  # image row of the centre
    angle_img: float  # image angle of the closing axis, [-π/2, π/2)
    z_m: float = 0.0  # world height of the surface at the centre


@runtime_checkable
class GraspPlanner(Protocol):
    """Anything that turns one wrist image into at most ``k`` grasps, best first."""

    def plan(self, frame: CameraFrame, k: int = 5) -> list[Grasp]: ...


def grasps_to_array(grasps: Sequence[Grasp], k: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-size observation block: ``(array (k, 4) of [x, y, yaw, Q], mask (k,) bool)``.

    The first ``min(len(grasps), k)`` rows hold the grasps in the given order (planners return them
    by descending quality); remaining rows are all zeros (so Q = 0) and their mask entry is False.
    Padding rows are *not* grasps: consumers must use the mask (or Q = 0) to ignore them.
    """
    if k < 0:
        raise ValueError(f"k must be non-negative, got {k}")
    arr = np.zeros((k, 4), np.float32)
    mask = np.zeros(k, bool)
    for i, g in enumerate(list(grasps)[:k]):
        arr[i] = (g.x_m, g.y_m, g.yaw_rad, g.quality)
        mask[i] = True
    return arr, mask


class GeometricPlanner:
    """Naive baseline: grasp the object's centroid across its minor principal axis.

    Pixels more than ``height_m`` above the table (table z-depth: the 90th percentile of the image)
    are the object; their world XY (back-projected with their depths) gives a 2×2 covariance with
    eigenvalues λ_major ≥ λ_minor.  One grasp is returned at the XY centroid with the closing axis
    along the minor eigenvector and ``Q = 1 − λ_minor / λ_major`` (0 for a round blob, → 1 for a
    long thin one); the opening is the object's extent along the minor axis plus 1 cm, capped at
    ``max_opening_m``.  No object pixels → no grasp.
    """

    def __init__(self, height_m: float = 0.004, max_opening_m: float = 0.085, min_pixels: int = 30) -> None:
        self.height_m = height_m
        self.max_opening_m = max_opening_m
        self.min_pixels = min_pixels

    def plan(self, frame: CameraFrame, k: int = 5) -> list[Grasp]:
        depth = validate_depth(frame.depth_m)
        if k <= 0:
            return []
        table = table_depth_estimate(depth)
        mask = object_mask(depth, table, self.height_m)
        if mask.sum() < self.min_pixels:
            return []
        vs, us = np.nonzero(mask)
        pts = frame.pixel_to_world(us, vs, depth[vs, us])
        xy = pts[:, :2]
        centre = xy.mean(axis=0)
        cov = np.cov((xy - centre).T)
        evals, evecs = np.linalg.eigh(cov)  # ascending
        minor = evecs[:, 0]
        ratio = float(evals[0] / evals[1]) if evals[1] > 0 else 1.0
        proj = (xy - centre) @ minor
        width = float(min(self.max_opening_m, proj.max() - proj.min() + 0.01))
        yaw = wrap_yaw(np.arctan2(minor[1], minor[0]))
        z = float(np.median(pts[:, 2]))
        u, v, _ = frame.world_to_pixel(np.array([centre[0], centre[1], z]))
        # image angle of the closing axis: project a short world segment along it
        a = frame.world_to_pixel(np.array([centre[0] - 0.01 * minor[0], centre[1] - 0.01 * minor[1], z]))
        b = frame.world_to_pixel(np.array([centre[0] + 0.01 * minor[0], centre[1] + 0.01 * minor[1], z]))
        ang = float(np.arctan2(-(b[1] - a[1]), b[0] - a[0]))
        ang = (ang + np.pi / 2) % np.pi - np.pi / 2
        return [Grasp(float(centre[0]), float(centre[1]), yaw, 1.0 - ratio, width, float(u), float(v), ang, z)]
