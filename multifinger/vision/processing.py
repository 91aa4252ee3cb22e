"""GG-CNN depth pre-processing and map post-processing (Morrison et al. 2018; docs/sources.md, "GG-CNN").

Pre-processing (:func:`preprocess_depth`)
    1. crop a 300×300 window from the 640×480 depth image: centred in the image by default, or
       centred on a given pixel (clamped so the window stays inside the image);
    2. only if the crop has missing pixels (NaN, ±inf, or ≤ 0): add a 1-px reflected border, divide
       by the absolute maximum, inpaint the missing pixels with ``cv2.inpaint(..., INPAINT_NS)``,
       remove the border and undo the scaling;
    3. ``clip(depth − mean(depth), −1, 1)`` in metres.

Post-processing (:func:`postprocess_maps`, :func:`find_grasp_peaks`)
    quality as is, angle ``½·atan2(sin, cos)``, width ``× 150`` px; Gaussian blur σ = 2, 2, 1 (a
    17/17/9-px kernel, replicated border — scikit-image's ``gaussian`` defaults); grasp centres are
    local maxima of the quality map found with a ``(2·20+1)²`` max filter, strictly above 0.2, at
    least 20 px from the crop border, sorted by quality and greedily thinned so no two are closer
    than 20 px (Chebyshev distance), top-k kept.  Nothing here depends on scikit-image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = [
    "CROP_SIZE",
    "WIDTH_SCALE_PX",
    "Crop",
    "crop_window",
    "validate_depth",
    "inpaint_missing",
    "normalise_depth",
    "preprocess_depth",
    "postprocess_maps",
    "find_grasp_peaks",
]

CROP_SIZE = 300  # network input side, px
WIDTH_SCALE_PX = 150.0  # width head output × this = opening in crop pixels


@dataclass(frozen=True)
class Crop:
    """A pre-processed network input and where it came from in the full image."""

    net_input: np.ndarray  # (S, S) float32, clip(depth - mean, -1, 1)
    depth_m: np.ndarray  # (S, S) float32 inpainted z-depth in metres
    u0: int  # column of the crop's top-left pixel in the full image
    v0: int  # row of the crop's top-left pixel in the full image
    inpainted: int  # number of pixels that were filled

    @property
    def size(self) -> int:
        return int(self.net_input.shape[0])


def validate_depth(depth: np.ndarray, *, name: str = "depth image", min_size: int | None = None) -> np.ndarray:
    """Check a 2-D float depth image and return it as float32; raise a clear error otherwise."""
    if not isinstance(depth, np.ndarray):
        raise TypeError(f"{name} must be a numpy array, got {type(depth).__name__}")
    if depth.ndim == 3 and depth.shape[-1] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2:
        raise ValueError(f"{name} must be a 2-D (H, W) array of metres, got shape {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise TypeError(
            f"{name} must be floating point metres (float32/float64), got dtype {depth.dtype}; "
            "convert raw sensor units (e.g. uint16 millimetres) to metres first"
        )
    if min_size is not None and (depth.shape[0] < min_size or depth.shape[1] < min_size):
        raise ValueError(f"{name} of shape {depth.shape} is smaller than the {min_size}×{min_size} crop")
    d = depth.astype(np.float32, copy=False)
    valid = np.isfinite(d) & (d > 0)
    if not valid.any():
        raise ValueError(f"{name} of shape {depth.shape} has no valid pixels (all NaN, inf or ≤ 0)")
    return d


def crop_window(shape: tuple[int, int], size: int = CROP_SIZE, centre_uv: tuple[float, float] | None = None) -> tuple[int, int]:
    """Top-left ``(u0, v0)`` of a ``size``² window centred on ``centre_uv`` (or the image centre)."""
    h, w = int(shape[0]), int(shape[1])
    if size > h or size > w:
        raise ValueError(f"a {size}×{size} crop does not fit an image of shape {(h, w)}")
    if centre_uv is None:
        return (w - size) // 2, (h - size) // 2
    cu, cv = float(centre_uv[0]), float(centre_uv[1])
    if not (np.isfinite(cu) and np.isfinite(cv)):
        raise ValueError(f"crop centre must be finite, got {centre_uv!r}")
    u0 = int(np.clip(round(cu - size / 2), 0, w - size))
    v0 = int(np.clip(round(cv - size / 2), 0, h - size))
    return u0, v0


def inpaint_missing(depth: np.ndarray) -> tuple[np.ndarray, int]:
    """Fill NaN/inf/≤0 pixels by Navier–Stokes inpainting; returns ``(filled, n_filled)``.

    The image is untouched (copied) when nothing is missing.  As in GG-CNN the image gets a
    1-px reflected border and is divided by its absolute maximum before ``cv2.inpaint``.
    """
    d = np.array(depth, dtype=np.float32, copy=True)
    missing = ~np.isfinite(d) | (d <= 0)
    n = int(missing.sum())
    if n == 0:
        return d, 0
    if n == d.size:
        raise ValueError(f"cannot inpaint a depth crop of shape {d.shape} with no valid pixels")
    d[missing] = 0.0
    padded = cv2.copyMakeBorder(d, 1, 1, 1, 1, cv2.BORDER_DEFAULT)
    mask = cv2.copyMakeBorder(missing.astype(np.uint8), 1, 1, 1, 1, cv2.BORDER_DEFAULT)
    scale = float(np.abs(padded).max())
    filled = cv2.inpaint(padded / scale, mask, 1, cv2.INPAINT_NS)[1:-1, 1:-1] * scale
    return filled.astype(np.float32), n


def normalise_depth(depth: np.ndarray) -> np.ndarray:
    """``clip(depth − mean(depth), −1, 1)`` as float32 (GG-CNN's input normalisation)."""
    d = np.asarray(depth, dtype=np.float32)
    return np.clip(d - d.mean(), -1.0, 1.0).astype(np.float32)


def preprocess_depth(
    depth: np.ndarray, size: int = CROP_SIZE, centre_uv: tuple[float, float] | None = None
) -> Crop:
    """Crop, inpaint (only when needed) and normalise a depth image in metres; see module notes."""
    d = validate_depth(depth, min_size=size)
    u0, v0 = crop_window(d.shape, size, centre_uv)
    crop = d[v0 : v0 + size, u0 : u0 + size]
    filled, n = inpaint_missing(crop)
    return Crop(net_input=normalise_depth(filled), depth_m=filled, u0=u0, v0=v0, inpainted=n)


def _blur(img: np.ndarray, sigma: float) -> np.ndarray:
    return cv2.GaussianBlur(img.astype(np.float32), (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REPLICATE)


def postprocess_maps(
    pos: np.ndarray, cos: np.ndarray, sin: np.ndarray, width: np.ndarray, *, blur: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Network outputs → ``(quality, angle_rad, width_px)`` maps, each (H, W) float32.

    ``angle = ½·atan2(sin, cos)`` lies in (−π/2, π/2]; ``width_px = width × 150``.  With ``blur``
    the maps are Gaussian-filtered with σ = 2 (quality), 2 (angle) and 1 (width).
    """
    maps = [np.asarray(m, dtype=np.float32) for m in (pos, cos, sin, width)]
    maps = [m.reshape(m.shape[-2:]) if m.ndim > 2 and all(n == 1 for n in m.shape[:-2]) else m for m in maps]
    shapes = {m.shape for m in maps}
    if len(shapes) != 1 or maps[0].ndim != 2:
        raise ValueError(f"the four network maps must share one 2-D shape, got {[m.shape for m in maps]}")
    q, c, s, w = maps
    ang = 0.5 * np.arctan2(s, c)
    w = w * WIDTH_SCALE_PX
    if blur:
        q, ang, w = _blur(q, 2.0), _blur(ang, 2.0), _blur(w, 1.0)
    return q.astype(np.float32), ang.astype(np.float32), w.astype(np.float32)


def find_grasp_peaks(
    quality: np.ndarray,
    k: int = 5,
    min_distance: int = 20,
    threshold: float = 0.2,
    exclude_border: bool = True,
) -> list[tuple[int, int]]:
    """Top-``k`` local maxima ``(row, col)`` of ``quality``, best first (see module notes).

    Returns fewer than ``k`` peaks (possibly none) when fewer pass the threshold.
    """
    q = np.asarray(quality, dtype=np.float32)
    if q.ndim != 2:
        raise ValueError(f"quality map must be 2-D, got shape {q.shape}")
    if k <= 0:
        return []
    q = np.where(np.isfinite(q), q, -np.inf).astype(np.float32)
    size = 2 * int(min_distance) + 1
    maxf = cv2.dilate(q, np.ones((size, size), np.uint8), borderType=cv2.BORDER_REPLICATE)
    cand = (q >= maxf) & (q > threshold)
    if exclude_border and min_distance > 0:
        b = int(min_distance)
        cand[:b, :] = cand[-b:, :] = False
        cand[:, :b] = cand[:, -b:] = False
    rows, cols = np.nonzero(cand)
    if rows.size == 0:
        return []
    order = np.lexsort((cols, rows, -q[rows, cols]))  # quality desc, then row, col (deterministic)
    kept: list[tuple[int, int]] = []
    for i in order:
        r, c = int(rows[i]), int(cols[i])
        if all(max(abs(r - r2), abs(c - c2)) >= min_distance for r2, c2 in kept):
            kept.append((r, c))
            if len(kept) == k:
                break
    return kept
