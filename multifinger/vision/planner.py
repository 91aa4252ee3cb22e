"""GG-CNN grasp planner: one wrist :class:`~multifinger.camera.CameraFrame` → top-k world grasps.

Pipeline: validate the depth image → 300×300 crop centred on the object's pixel centroid
(``crop="object"``; pixels > 4 mm above the table, falling back to the image centre when there
are none) or on the image centre (``crop="centre"``) → inpaint missing pixels (only if any) →
``clip(d − mean, −1, 1)`` → GG-CNN → quality/angle/width maps with Gaussian smoothing → local
maxima (min distance 20 px, Q > 0.2) → top-k by quality → world coordinates through the frame's
camera model.  Fewer than ``k`` grasps are returned when fewer maxima pass the threshold; use
:func:`grasps_to_array` for a fixed-size, masked observation.

Precision: ``precision="fp32"`` (default; the numbers recorded for the envs and the protocol used it)
or ``"bf16"``: GG-CNN's last decoder layer and its heads' GEMM run in bfloat16 (oneDNN, float32
accumulation), everything else in float32 — on CPUs with AMX/AVX512-BF16 the network is ~2× faster;
``"auto"`` picks bf16 exactly there.  Measured effect on the grasps: docs/vision.md.

Threads: the planner never changes torch's global thread count on import; pass ``num_threads``
to pin it *during* each ``plan`` call (restored afterwards).
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass

import numpy as np
import torch

from multifinger.camera import CameraFrame

from .base import GeometricPlanner, Grasp, GraspPlanner, grasps_to_array, wrap_yaw
from .checkpoints import SHIPPED_WEIGHTS, load_model
from .data import object_centre_uv
from .labels import table_depth_estimate
from .processing import CROP_SIZE, Crop, find_grasp_peaks, postprocess_maps, preprocess_depth, validate_depth

__all__ = ["GGCNNPlanner", "Grasp", "GraspPlanner", "GeometricPlanner", "grasps_to_array", "PlanMaps", "torch_threads",
           "PRECISIONS", "bf16_is_fast", "resolve_precision"]


@contextlib.contextmanager
def torch_threads(n: int | None):
    """Temporarily set ``torch.set_num_threads(n)`` (no-op for ``None``)."""
    if n is None:
        yield
        return
    prev = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(prev)


PRECISIONS = ("fp32", "bf16", "auto")


def bf16_is_fast() -> bool:
    """Whether this CPU has native bfloat16 matrix instructions (AMX or AVX512-BF16)."""
    try:
        return bool(torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported())
    except AttributeError:  # an older torch without the probes
        return False


def resolve_precision(precision: str, device: torch.device | str = "cpu") -> str:
    """``"auto"`` → ``"bf16"`` on CPUs with native bfloat16 support, else ``"fp32"``; others unchanged."""
    if precision == "auto":
        return "bf16" if torch.device(device).type == "cpu" and bf16_is_fast() else "fp32"
    return precision


@dataclass(frozen=True)
class PlanMaps:
    """Intermediate results of one plan, for figures and debugging."""

    crop: Crop
    quality: np.ndarray
    angle: np.ndarray
    width_px: np.ndarray
    peaks: list[tuple[int, int]]


class GGCNNPlanner:
    """GG-CNN planner.  ``weights=None`` loads the shipped sim-trained ``weights/ggcnn_sim.pt``."""

    def __init__(
        self,
        weights: str | os.PathLike | torch.nn.Module | None = None,
        device: str = "cpu",
        crop: str = "object",
        min_distance: int = 20,
        threshold: float = 0.2,
        num_threads: int | None = None,
        precision: str = "fp32",
    ) -> None:
        if crop not in ("object", "centre"):
            raise ValueError(f"crop must be 'object' or 'centre', got {crop!r}")
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {list(PRECISIONS)}, got {precision!r}")
        if isinstance(weights, torch.nn.Module):
            self.model = weights.to(device).eval()
            self.weights_path = None
        else:
            self.weights_path = SHIPPED_WEIGHTS if weights is None else weights
            self.model = load_model(self.weights_path, map_location=device)
        self.device = torch.device(device)
        self.crop = crop
        self.min_distance = min_distance
        self.threshold = threshold
        self.num_threads = num_threads
        self.precision = resolve_precision(precision, self.device)
        if hasattr(self.model, "fast_dtype"):  # GG-CNN's fused last layer; GG-CNN2 always runs float32
            self.model.fast_dtype = torch.bfloat16 if self.precision == "bf16" else None

    def crop_centre(self, depth: np.ndarray):
        if self.crop == "centre":
            return None
        # a 4×-subsampled image is plenty to find the object's centroid and keeps this < 1 ms
        sub = depth[::4, ::4]
        c = object_centre_uv(sub, table_depth_estimate(sub))
        return None if c is None else (4.0 * c[0], 4.0 * c[1])

    def predict_maps(self, frame: CameraFrame, k: int = 5) -> PlanMaps:
        depth = validate_depth(frame.depth_m, name="CameraFrame.depth_m", min_size=CROP_SIZE)
        crop = preprocess_depth(depth, CROP_SIZE, self.crop_centre(depth))
        with torch_threads(self.num_threads), torch.inference_mode():
            x = torch.from_numpy(crop.net_input)[None, None].to(self.device)
            pos, cos, sin, width = (t[0, 0].cpu().numpy() for t in self.model(x))
        q, ang, w = postprocess_maps(pos, cos, sin, width)
        peaks = find_grasp_peaks(q, k, self.min_distance, self.threshold)
        return PlanMaps(crop, q, ang, w, peaks)

    def plan(self, frame: CameraFrame, k: int = 5) -> list[Grasp]:
        """Top-``k`` grasps sorted by quality (descending); possibly fewer, never padded."""
        return self.grasps_from_maps(frame, self.predict_maps(frame, k))

    @staticmethod
    def grasps_from_maps(frame: CameraFrame, maps: PlanMaps) -> list[Grasp]:
        out = []
        fx = frame.intrinsics.fx_px
        for r, c in maps.peaks:
            u, v = maps.crop.u0 + c, maps.crop.v0 + r
            d = float(maps.crop.depth_m[r, c])
            p = frame.pixel_to_world(u, v, d)
            ang = float(maps.angle[r, c])
            yaw = wrap_yaw(frame.image_angle_to_world_yaw(u, v, d, ang))
            ang_img = (ang + np.pi / 2) % np.pi - np.pi / 2
            out.append(
                Grasp(
                    x_m=float(p[0]), y_m=float(p[1]), yaw_rad=yaw, quality=float(maps.quality[r, c]),
                    width_m=float(maps.width_px[r, c]) * d / fx, u=float(u), v=float(v), angle_img=float(ang_img),
                    z_m=float(p[2]),
                )
            )
        return out
