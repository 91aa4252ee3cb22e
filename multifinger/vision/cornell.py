"""Reader for the Cornell Grasping Dataset file formats (no data ships with this repo).

* ``pcdNNNNcpos.txt`` — positive grasp rectangles, 4 lines of ``"x y"`` (x = column, y = row) per
  rectangle; the first edge (points 0→1) runs along the gripper's closing direction.  Rectangles
  with a NaN coordinate are skipped (a few files contain them).
* ``pcdNNNNd.tiff`` — a float depth image (as written by GG-CNN's ``generate_cornell_depth``).
* ``pcdNNNN.txt`` — the PCD v0.7 ASCII point cloud with fields ``x y z rgb index``; the pixel is
  ``index = row·640 + col``.  The depth image is the Euclidean range ``√(x²+y²+z²)`` (as GG-CNN's
  Cornell loader used; ``mode="z"`` gives the z coordinate instead); pixels without a point are 0,
  to be inpainted by :func:`multifinger.vision.processing.preprocess_depth`.

Rectangles come back as :class:`CornellRect` ``(centre_xy, angle, length, width)`` with the angle
in GG-CNN's convention (image angle from +x towards −y, wrapped to [−π/2, π/2)).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

__all__ = ["CornellRect", "read_grasp_rectangles", "read_depth_tiff", "read_pcd_depth", "read_depth"]


@dataclass(frozen=True)
class CornellRect:
    centre_xy: tuple[float, float]  # (x = column, y = row), pixels
    angle: float  # rad, [-π/2, π/2)
    length: float  # along the closing direction (edge 0→1), pixels
    width: float  # along the jaws (edge 1→2), pixels
    points_xy: np.ndarray  # (4, 2) original corners


def read_grasp_rectangles(path: str | os.PathLike) -> list[CornellRect]:
    """Parse a ``cpos.txt`` / ``cneg.txt`` file."""
    path = Path(path)
    rows = []
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            parts = line.split()
            if len(parts) != 2:
                raise ValueError(f"{path}:{n}: expected 'x y', got {line!r}")
            try:
                rows.append((float(parts[0]), float(parts[1])))
            except ValueError:
                raise ValueError(f"{path}:{n}: non-numeric coordinates {line!r}") from None
    if len(rows) % 4:
        raise ValueError(f"{path}: {len(rows)} points is not a multiple of 4 (4 corners per rectangle)")
    out = []
    for i in range(0, len(rows), 4):
        p = np.asarray(rows[i : i + 4], dtype=np.float64)
        if not np.all(np.isfinite(p)):
            continue
        dx, dy = p[1] - p[0]
        angle = (np.arctan2(-dy, dx) + np.pi / 2) % np.pi - np.pi / 2
        out.append(
            CornellRect(
                centre_xy=(float(p[:, 0].mean()), float(p[:, 1].mean())),
                angle=float(angle),
                length=float(np.hypot(dx, dy)),
                width=float(np.hypot(*(p[2] - p[1]))),
                points_xy=p,
            )
        )
    return out


def read_depth_tiff(path: str | os.PathLike) -> np.ndarray:
    """Read a single-channel float depth tiff as float32 (H, W)."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path}: not a readable image file")
    if img.ndim != 2:
        raise ValueError(f"{path}: expected a single-channel depth image, got shape {img.shape}")
    return img.astype(np.float32)


def read_pcd_depth(path: str | os.PathLike, shape: tuple[int, int] = (480, 640), mode: str = "range") -> np.ndarray:
    """Depth image (H, W) float32 from a Cornell ASCII PCD file (see module notes)."""
    if mode not in ("range", "z"):
        raise ValueError(f"mode must be 'range' or 'z', got {mode!r}")
    path = Path(path)
    fields, data_start = None, None
    with open(path, encoding="utf-8") as f:
        lines = f.readlines()
    for i, line in enumerate(lines):
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            continue
        if tok[0] == "FIELDS":
            fields = tok[1:]
        if tok[0] == "DATA":
            if tok[1:] != ["ascii"]:
                raise ValueError(f"{path}: only ASCII PCD files are supported, got DATA {' '.join(tok[1:])}")
            data_start = i + 1
            break
    if fields is None or data_start is None:
        raise ValueError(f"{path}: missing FIELDS or DATA header line (not a PCD file?)")
    try:
        ix, iy, iz, ii = (fields.index(k) for k in ("x", "y", "z", "index"))
    except ValueError:
        raise ValueError(f"{path}: PCD fields {fields} lack one of x, y, z, index") from None
    pts = np.array([[float(v) for v in l.split()] for l in lines[data_start:] if l.strip()], dtype=np.float64)
    h, w = shape
    depth = np.zeros(h * w, np.float32)
    if pts.size:
        idx = pts[:, ii].astype(np.int64)
        if idx.min() < 0 or idx.max() >= h * w:
            raise ValueError(f"{path}: point index out of range for an image of shape {shape}")
        val = np.sqrt(pts[:, ix] ** 2 + pts[:, iy] ** 2 + pts[:, iz] ** 2) if mode == "range" else pts[:, iz]
        depth[idx] = val
    return depth.reshape(h, w)


def read_depth(path: str | os.PathLike, **kwargs) -> np.ndarray:
    """Dispatch on the extension: ``.tiff``/``.tif`` → :func:`read_depth_tiff`, ``.txt``/``.pcd`` → PCD."""
    suffix = Path(path).suffix.lower()
    if suffix in (".tif", ".tiff"):
        return read_depth_tiff(path)
    if suffix in (".txt", ".pcd"):
        return read_pcd_depth(path, **kwargs)
    raise ValueError(f"{path}: unknown depth file type {suffix!r}")
