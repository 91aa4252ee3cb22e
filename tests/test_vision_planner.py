import numpy as np
import pytest
import torch

from multifinger.camera import CameraFrame, CameraIntrinsics, CameraPose
from multifinger.vision.base import GeometricPlanner, Grasp, GraspPlanner, grasps_to_array
from multifinger.vision.planner import GGCNNPlanner


class PeakNet(torch.nn.Module):
    """Outputs known maps: quality bumps at fixed crop pixels, one angle and width everywhere."""

    def __init__(self, peaks, angle, width_frac):
        super().__init__()
        self.peaks, self.angle, self.width = peaks, angle, width_frac

    def forward(self, x):
        rr, cc = torch.meshgrid(torch.arange(300.0), torch.arange(300.0), indexing="ij")
        q = torch.zeros(300, 300)
        for r, c, a in self.peaks:
            q = q + a * torch.exp(-((rr - r) ** 2 + (cc - c) ** 2) / 18.0)
        full = lambda v: torch.full((300, 300), float(v))
        maps = (q, full(np.cos(2 * self.angle)), full(np.sin(2 * self.angle)), full(self.width))
        return tuple(m[None, None] for m in maps)


def _frame(yaw=0.0, depth=None):
    k = CameraIntrinsics()
    pose = CameraPose.looking_down([0.45, -0.15, 0.35], yaw)
    d = np.full((480, 640), 0.35, np.float32) if depth is None else depth
    return CameraFrame(np.zeros((480, 640, 3), np.uint8), d, k, pose)


def test_known_pixel_to_world_and_yaw():
    net = PeakNet([(100, 120, 0.9), (200, 200, 0.6)], angle=np.deg2rad(30), width_frac=0.4)
    planner = GGCNNPlanner(net, crop="centre")
    frame = _frame()
    gs = planner.plan(frame, k=5)
    assert isinstance(planner, GraspPlanner)
    assert len(gs) == 2 and gs[0].quality > gs[1].quality
    g = gs[0]
    u0, v0 = (640 - 300) // 2, (480 - 300) // 2
    assert (g.u, g.v) == (u0 + 120, v0 + 100)
    # independent truth: pinhole back-projection of that pixel onto the table plane z = 0
    k = frame.intrinsics
    x_cam, y_cam = (g.u - k.cx_px) / k.fx_px * 0.35, (g.v - k.cy_px) / k.fy_px * 0.35
    assert np.isclose(g.x_m, 0.45 + x_cam, atol=1e-6) and np.isclose(g.y_m, -0.15 - y_cam, atol=1e-6)
    # camera yaw 0: +u = world +x, -v = world +y, so a 30° image angle is a 30° world yaw
    assert np.isclose(g.yaw_rad, np.deg2rad(30), atol=1e-3) and np.isclose(g.angle_img, np.deg2rad(30), atol=1e-3)
    assert np.isclose(g.width_m, 0.4 * 150 * 0.35 / k.fx_px, rtol=1e-3)
    # a camera yawed by 90° turns the same image angle into world yaw 120°
    g90 = GGCNNPlanner(net, crop="centre").plan(_frame(np.pi / 2), k=1)[0]
    assert np.isclose(g90.yaw_rad, np.deg2rad(120), atol=1e-3)


def test_fewer_grasps_than_k_and_array_padding():
    planner = GGCNNPlanner(PeakNet([(150, 150, 0.8)], angle=-1.0, width_frac=0.2), crop="centre")
    gs = planner.plan(_frame(), k=5)
    assert len(gs) == 1
    assert 0.0 <= gs[0].yaw_rad < np.pi and np.isclose(gs[0].yaw_rad, np.pi - 1.0, atol=1e-3)
    arr, mask = grasps_to_array(gs, k=5)
    assert arr.shape == (5, 4) and mask.tolist() == [True, False, False, False, False]
    assert np.allclose(arr[0], [gs[0].x_m, gs[0].y_m, gs[0].yaw_rad, gs[0].quality]) and not arr[1:].any()
    none = GGCNNPlanner(PeakNet([], 0.0, 0.1), crop="centre").plan(_frame(), k=5)
    assert none == []
    arr, mask = grasps_to_array(none, 5)
    assert not mask.any() and not arr.any()


def test_planner_bad_frames():
    planner = GGCNNPlanner(PeakNet([], 0.0, 0.1))
    with pytest.raises(ValueError, match="smaller than"):
        planner.plan(_frame(depth=np.full((200, 200), 0.35, np.float32)))
    with pytest.raises(ValueError, match="no valid pixels"):
        planner.plan(_frame(depth=np.full((480, 640), np.nan, np.float32)))
    with pytest.raises(TypeError, match="dtype"):
        planner.plan(_frame(depth=np.full((480, 640), 350, np.uint16)))


def test_geometric_planner_on_block():
    d = np.full((480, 640), 0.35, np.float32)
    d[200:280, 280:320] = 0.32  # 80 px tall (v), 40 px wide (u): short side along u = world x
    frame = _frame(depth=d)
    gs = GeometricPlanner().plan(frame, k=5)
    assert len(gs) == 1
    g = gs[0]
    assert min(g.yaw_rad, np.pi - g.yaw_rad) < np.deg2rad(3)  # closing along world x
    p = frame.pixel_to_world(299.5, 239.5, 0.32)
    assert np.isclose(g.x_m, p[0], atol=1e-3) and np.isclose(g.y_m, p[1], atol=1e-3)
    assert 0.5 < g.quality < 1
    assert GeometricPlanner().plan(_frame(), k=5) == []


def test_shipped_weights_load():
    planner = GGCNNPlanner()
    gs = planner.plan(_frame(), k=5)
    assert all(isinstance(g, Grasp) for g in gs)


def test_planner_precision_option():
    import pytest

    from multifinger.vision.planner import GGCNNPlanner, bf16_is_fast, resolve_precision

    assert resolve_precision("fp32") == "fp32" and resolve_precision("bf16") == "bf16"
    assert resolve_precision("auto") == ("bf16" if bf16_is_fast() else "fp32")
    assert GGCNNPlanner(precision="bf16").model.fast_dtype is not None
    assert GGCNNPlanner().model.fast_dtype is None
    with pytest.raises(ValueError, match="precision must be one of"):
        GGCNNPlanner(precision="int8")
