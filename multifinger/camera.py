"""Pinhole wrist camera: intrinsics, OpenGL matrices for PyBullet, and pixel <-> world maps.

Conventions
-----------
* Pixels follow OpenCV: ``u`` to the right (column), ``v`` down (row); pixel ``(0, 0)`` has its
  centre at ``(0, 0)``.  Depth images are ``(H, W)`` arrays of **z-depth in metres** (distance
  along the optical axis, not Euclidean range).
* A camera pose is the camera-to-world transform of an OpenCV camera frame: x right, y down,
  z forward (the optical axis).
* Image angles (GG-CNN's grasp angle) are measured in the image plane from the +u axis towards
  **−v** (counter-clockwise as the picture is seen), the convention of the GG-CNN code base.

The default intrinsics are those of one calibrated Intel RealSense D435 colour stream at
640×480 (fx 616.4, fy 616.2, cx 310.3, cy 236.6; docs/sources.md, "Wrist camera"), the camera the
paper names (Sec. IV-A).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "CameraIntrinsics",
    "CameraPose",
    "CameraFrame",
    "depth_buffer_to_metres",
    "render",
]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels plus the clipping planes of the renderer (metres)."""

    width_px: int = 640  # D435 colour stream (paper Sec. IV-A: a 640x480 image)
    height_px: int = 480
    fx_px: float = 616.4  # calibrated D435 unit, docs/sources.md, "Wrist camera"
    fy_px: float = 616.2
    cx_px: float = 310.3
    cy_px: float = 236.6
    near_m: float = 0.02  # renderer near plane
    far_m: float = 2.0  # renderer far plane

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v <= 0:
                raise ValueError(f"CameraIntrinsics.{name} must be a positive integer, got {v!r}")
        for name in ("fx_px", "fy_px", "near_m", "far_m"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"CameraIntrinsics.{name} must be positive and finite, got {v!r}")
        if self.far_m <= self.near_m:
            raise ValueError(f"far_m ({self.far_m}) must exceed near_m ({self.near_m})")

    @property
    def K(self) -> np.ndarray:
        """The 3×3 intrinsic matrix."""
        return np.array(
            [[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]]
        )

    def projection_matrix(self) -> list[float]:
        """OpenGL projection matrix (column-major, as PyBullet expects) reproducing these intrinsics."""
        w, h, n, f = self.width_px, self.height_px, self.near_m, self.far_m
        # OpenGL pixel i spans [i, i+1]; OpenCV puts pixel i's centre at i, hence the +0.5.
        p = np.array(
            [
                [2 * self.fx_px / w, 0.0, 1.0 - 2 * (self.cx_px + 0.5) / w, 0.0],
                [0.0, 2 * self.fy_px / h, 2 * (self.cy_px + 0.5) / h - 1.0, 0.0],
                [0.0, 0.0, -(f + n) / (f - n), -2 * f * n / (f - n)],
                [0.0, 0.0, -1.0, 0.0],
            ]
        )
        return p.T.reshape(-1).tolist()


@dataclass(frozen=True)
class CameraPose:
    """Camera-to-world transform of an OpenCV camera frame (x right, y down, z forward)."""

    position_m: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.diag([1.0, -1.0, -1.0]))

    def __post_init__(self) -> None:
        pos = np.asarray(self.position_m, dtype=float).reshape(-1)
        rot = np.asarray(self.rotation, dtype=float)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"CameraPose.position_m must be 3 finite numbers, got {self.position_m!r}")
        if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6):
            raise ValueError(f"CameraPose.rotation must be a 3x3 rotation matrix, got {rot!r}")
        object.__setattr__(self, "position_m", pos)
        object.__setattr__(self, "rotation", rot)

    @staticmethod
    def looking_down(position_m: np.ndarray, yaw_rad: float = 0.0) -> "CameraPose":
        """A camera at ``position_m`` whose optical axis points straight down (−z world)."""
        c, s = np.cos(yaw_rad), np.sin(yaw_rad)
        # columns: camera x, y, z axes in world coordinates
        x_axis = np.array([c, s, 0.0])
        y_axis = np.array([s, -c, 0.0])
        z_axis = np.array([0.0, 0.0, -1.0])
        return CameraPose(np.asarray(position_m, float), np.stack([x_axis, y_axis, z_axis], axis=1))

    def view_matrix(self) -> list[float]:
        """OpenGL view (world-to-eye) matrix, column-major, for ``getCameraImage``."""
        r_gl = self.rotation @ np.diag([1.0, -1.0, -1.0])  # OpenGL eye: y up, looks along -z
        v = np.eye(4)
        v[:3, :3] = r_gl.T
        v[:3, 3] = -r_gl.T @ self.position_m
        return v.T.reshape(-1).tolist()


def depth_buffer_to_metres(buffer: np.ndarray, near_m: float, far_m: float) -> np.ndarray:
    """Convert a PyBullet/OpenGL depth buffer in [0, 1] to z-depth in metres."""
    d = np.asarray(buffer, dtype=np.float64)
    return (far_m * near_m / (far_m - (far_m - near_m) * d)).astype(np.float32)


@dataclass(frozen=True)
class CameraFrame:
    """One captured image with the camera model that produced it."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32 z-depth in metres
    intrinsics: CameraIntrinsics
    pose: CameraPose

    def pixel_to_world(self, u: np.ndarray, v: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """Back-project pixels with z-depths (metres) to world points, shape (..., 3)."""
        u, v, z = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float), np.asarray(depth_m, float))
        k = self.intrinsics
        cam = np.stack([(u - k.cx_px) / k.fx_px * z, (v - k.cy_px) / k.fy_px * z, z], axis=-1)
        return cam @ self.pose.rotation.T + self.pose.position_m

    def world_to_pixel(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project world points (..., 3) to pixel coordinates ``(u, v, z_depth_m)``."""
        p = np.asarray(points_m, dtype=float)
        if p.shape[-1] != 3:
            raise ValueError(f"points_m must have a last axis of length 3, got shape {p.shape}")
        cam = (p - self.pose.position_m) @ self.pose.rotation
        z = cam[..., 2]
        k = self.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            u = k.fx_px * cam[..., 0] / z + k.cx_px
            v = k.fy_px * cam[..., 1] / z + k.cy_px
        return u, v, z

    def image_angle_to_world_yaw(self, u: float, v: float, depth_m: float, angle_rad: float) -> float:
        """World yaw (rad, about +z) of an image-plane direction ``angle_rad`` at pixel (u, v)."""
        step = 5.0
        du, dv = step * np.cos(angle_rad), -step * np.sin(angle_rad)  # image angle is CCW as seen
        a = self.pixel_to_world(u - du, v - dv, depth_m)
        b = self.pixel_to_world(u + du, v + dv, depth_m)
        return float(np.arctan2(b[1] - a[1], b[0] - a[0]))


def render(client_id: int, intrinsics: CameraIntrinsics, pose: CameraPose) -> CameraFrame:
    """Render RGB and metric depth from a PyBullet client with the TinyRenderer (no GPU needed)."""
    import pybullet as pb

    w, h = intrinsics.width_px, intrinsics.height_px
    _, _, rgba, depth_buf, _ = pb.getCameraImage(
        w,
        h,
        viewMatrix=pose.view_matrix(),
        projectionMatrix=intrinsics.projection_matrix(),
        renderer=pb.ER_TINY_RENDERER,
        flags=pb.ER_NO_SEGMENTATION_MASK,
        physicsClientId=client_id,
    )
    rgba = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)
    depth = depth_buffer_to_metres(np.asarray(depth_buf).reshape(h, w), intrinsics.near_m, intrinsics.far_m)
    return CameraFrame(rgb=rgba[..., :3].copy(), depth_m=depth, intrinsics=intrinsics, pose=pose)
