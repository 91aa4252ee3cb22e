"""Simulated training data: rendered wrist depth images of dropped objects with analytic labels.

One sample = one PyBullet scene in its **own DIRECT client**: the plane z = 0, one object of the
requested split loaded with :func:`multifinger.objects.load_object` and dropped from a random
orientation at a random XY within ±5 cm of the pick centre (0.45, −0.15), simulated until it settles;
then one 640×480 z-depth image from a straight-down camera 0.35 m above the table, offset by up to
±1 cm in XY and (for augmentation) rotated by a random yaw.  The 300×300 crop is centred on the
object's pixel centroid (plus up to ±12 px jitter), exactly as :class:`~multifinger.vision.planner.GGCNNPlanner`
crops at run time, and labelled with :func:`multifinger.vision.labels.label_grasps`.

Every sample is a deterministic function of ``(split, seed, index)``.  Samples are stored as
compressed ``.npz`` shards in a cache directory (default ``~/.cache/multifinger/vision``; not in git).
Only TRAIN-split objects are used for training; evaluation draws TEST-split objects.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from multifinger.camera import CameraFrame, CameraIntrinsics, CameraPose, render

from .labels import LabelParams, label_grasps, object_mask
from .processing import CROP_SIZE, crop_window

__all__ = [
    "PICK_CENTRE_XY",
    "CAMERA_HEIGHT_M",
    "SceneSample",
    "default_cache_dir",
    "new_client",
    "drop_object",
    "capture_wrist",
    "object_centre_uv",
    "make_scene",
    "generate_sample",
    "generate_dataset",
    "load_shards",
]

PICK_CENTRE_XY = (0.45, -0.15)
CAMERA_HEIGHT_M = 0.35
DROP_XY_RANGE_M = 0.05
CAMERA_XY_JITTER_M = 0.01
CROP_JITTER_PX = 12


def default_cache_dir() -> Path:
    """``$MULTIFINGER_CACHE/vision`` or ``~/.cache/multifinger/vision``."""
    root = os.environ.get("MULTIFINGER_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "multifinger")
    return Path(root) / "vision"


def new_client() -> int:
    """A fresh DIRECT PyBullet client with gravity and the z = 0 plane."""
    import pybullet as pb
    import pybullet_data

    cid = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -9.81, physicsClientId=cid)
    pb.loadURDF(os.path.join(pybullet_data.getDataPath(), "plane.urdf"), physicsClientId=cid)
    return cid


def _random_quaternion(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def drop_object(client_id: int, entry, rng: np.random.Generator, xy_range_m: float = DROP_XY_RANGE_M, max_steps: int = 720) -> int:
    """Drop ``entry`` at a random pose near the pick centre and step until it rests; return its id."""
    import pybullet as pb

    from multifinger.objects import load_object

    xy = np.asarray(PICK_CENTRE_XY) + rng.uniform(-xy_range_m, xy_range_m, size=2)
    z = 0.02 + float(max(entry.extents_m))
    body = load_object(client_id, entry, (xy[0], xy[1], z), _random_quaternion(rng))
    for step in range(max_steps):
        pb.stepSimulation(physicsClientId=client_id)
        if step > 60 and step % 20 == 0:
            lin, ang = pb.getBaseVelocity(body, physicsClientId=client_id)
            if np.linalg.norm(lin) < 2e-3 and np.linalg.norm(ang) < 2e-2:
                break
    return body


def capture_wrist(
    client_id: int,
    xy_m: tuple[float, float] = PICK_CENTRE_XY,
    yaw_rad: float = 0.0,
    height_m: float = CAMERA_HEIGHT_M,
    intrinsics: CameraIntrinsics | None = None,
) -> CameraFrame:
    """Render the straight-down wrist camera at ``height_m`` above the table."""
    pose = CameraPose.looking_down([xy_m[0], xy_m[1], height_m], yaw_rad)
    return render(client_id, intrinsics or CameraIntrinsics(), pose)


def object_centre_uv(depth_m: np.ndarray, table_depth_m: float | None = None, height_m: float = 0.004):
    """Pixel centroid ``(u, v)`` of the pixels above the table, or ``None`` when there are none."""
    mask = object_mask(depth_m, table_depth_m, height_m)
    if not mask.any():
        return None
    vs, us = np.nonzero(mask)
    return float(us.mean()), float(vs.mean())


@dataclass
class SceneSample:
    """A settled scene and its wrist image (the client stays open until :meth:`close`)."""

    client_id: int
    body_id: int
    entry: object
    frame: CameraFrame

    def close(self) -> None:
        import pybullet as pb

        if self.client_id >= 0:
            pb.disconnect(physicsClientId=self.client_id)
            self.client_id = -1


def make_scene(entry, seed: int, augment_camera: bool = True) -> SceneSample:
    """Drop ``entry`` with ``seed`` and take the wrist image (camera jitter/yaw if ``augment_camera``)."""
    rng = np.random.default_rng(seed)
    cid = new_client()
    try:
        body = drop_object(cid, entry, rng)
        if augment_camera:
            xy = np.asarray(PICK_CENTRE_XY) + rng.uniform(-CAMERA_XY_JITTER_M, CAMERA_XY_JITTER_M, 2)
            yaw = float(rng.uniform(-np.pi, np.pi))
        else:
            xy, yaw = np.asarray(PICK_CENTRE_XY), 0.0
        frame = capture_wrist(cid, (float(xy[0]), float(xy[1])), yaw)
    except Exception:
        import pybullet as pb

        pb.disconnect(physicsClientId=cid)
        raise
    return SceneSample(cid, body, entry, frame)


def _sample_seed(split: str, seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, index, 0 if split == "train" else 1]).generate_state(1)[0])


def generate_sample(split: str, seed: int, index: int, params: LabelParams = LabelParams()) -> dict:
    """One labelled crop: dict of depth crop (m), labels, rectangles and provenance."""
    from multifinger.objects import load_split

    entries = load_split(split)
    s = _sample_seed(split, seed, index)
    rng = np.random.default_rng(s)
    entry = entries[int(rng.integers(len(entries)))]
    scene = make_scene(entry, int(rng.integers(2**31)), augment_camera=True)
    try:
        frame = scene.frame
    finally:
        scene.close()
    table = float(frame.pose.position_m[2])  # straight-down camera: the table's z-depth
    centre = object_centre_uv(frame.depth_m, table)
    if centre is not None:
        centre = (centre[0] + rng.uniform(-CROP_JITTER_PX, CROP_JITTER_PX), centre[1] + rng.uniform(-CROP_JITTER_PX, CROP_JITTER_PX))
    u0, v0 = crop_window(frame.depth_m.shape, CROP_SIZE, centre)
    crop = frame.depth_m[v0 : v0 + CROP_SIZE, u0 : u0 + CROP_SIZE].copy()
    lab = label_grasps(crop, frame.intrinsics.fx_px, table, params)
    return {
        "depth": crop.astype(np.float32),
        "quality": lab.quality.astype(np.uint8),
        "angle": lab.angle.astype(np.float16),
        "width": lab.width_px.astype(np.float16),
        "rects": lab.rects.astype(np.float32),
        "object_id": entry.object_id,
        "crop_uv0": (u0, v0),
    }


def _write_shard(path: Path, samples: list[dict]) -> None:
    tmp = path.with_suffix(".tmp.npz")
    counts = np.array([len(s["rects"]) for s in samples], np.int32)
    np.savez_compressed(
        tmp,
        depth=np.stack([s["depth"] for s in samples]),
        quality=np.stack([s["quality"] for s in samples]),
        angle=np.stack([s["angle"] for s in samples]),
        width=np.stack([s["width"] for s in samples]),
        rects=np.concatenate([s["rects"] for s in samples], 0) if counts.sum() else np.zeros((0, 5), np.float32),
        rect_counts=counts,
        object_id=np.array([s["object_id"] for s in samples], np.int32),
        crop_uv0=np.array([s["crop_uv0"] for s in samples], np.int32),
    )
    os.replace(tmp, path)


def generate_dataset(
    cache_dir: str | os.PathLike | None = None,
    n_images: int = 800,
    seed: int = 0,
    split: str = "train",
    shard_size: int = 50,
    shards: list[int] | None = None,
    progress: bool = True,
) -> list[Path]:
    """Render and label ``n_images`` samples into ``shard_XXXX.npz`` files; existing shards are kept.

    ``shards`` selects a subset of shard indices (to split the work over processes).
    """
    from tqdm import tqdm

    out = Path(cache_dir) if cache_dir else default_cache_dir() / f"{split}_s{seed}"
    out.mkdir(parents=True, exist_ok=True)
    n_shards = (n_images + shard_size - 1) // shard_size
    todo = list(range(n_shards)) if shards is None else list(shards)
    paths = []
    for sh in todo:
        path = out / f"shard_{sh:04d}.npz"
        paths.append(path)
        if path.exists():
            continue
        lo, hi = sh * shard_size, min(n_images, (sh + 1) * shard_size)
        it = range(lo, hi)
        if progress:
            it = tqdm(it, desc=f"{split} shard {sh}", leave=False)
        _write_shard(path, [generate_sample(split, seed, i) for i in it])
    return paths


def load_shards(cache_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """Concatenate all shards of a cache directory (rects stay flat with ``rect_counts``)."""
    paths = sorted(Path(cache_dir).glob("shard_*.npz"))
    paths = [p for p in paths if not p.name.endswith(".tmp.npz")]
    if not paths:
        raise FileNotFoundError(f"no shard_*.npz files in {cache_dir}")
    parts: dict[str, list] = {}
    for p in paths:
        with np.load(p) as z:
            for k in z.files:
                parts.setdefault(k, []).append(z[k])
    return {k: np.concatenate(v, 0) for k, v in parts.items()}


if __name__ == "__main__":  # pragma: no cover - CLI
    import argparse

    ap = argparse.ArgumentParser(description="Render and label simulated GG-CNN training data")
    ap.add_argument("--out", default=None)
    ap.add_argument("--n-images", type=int, default=800)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--split", default="train", choices=["train", "test"])
    ap.add_argument("--shard-size", type=int, default=50)
    ap.add_argument("--worker", type=int, default=0, help="this worker's index")
    ap.add_argument("--workers", type=int, default=1, help="number of workers sharing the shards")
    a = ap.parse_args()
    n_sh = (a.n_images + a.shard_size - 1) // a.shard_size
    mine = [i for i in range(n_sh) if i % a.workers == a.worker]
    generate_dataset(a.out, a.n_images, a.seed, a.split, a.shard_size, mine)
