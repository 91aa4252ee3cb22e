"""Evaluate the GG-CNN planner on TEST-split objects (never used in training).

(a) Cornell-style metric: the top grasp is correct if its rectangle (length = predicted opening,
    width = opening / 2, as GG-CNN draws it) has IoU > 0.25 with some analytic label rectangle of
    the same crop (:func:`multifinger.vision.labels.label_grasps`) whose angle is within 30°.
(b) Execution: the top-1 grasp of each planner is executed by the floating parallel-jaw gripper of
    :mod:`multifinger.vision.jaw` on the same settled scene (rebuilt deterministically from its seed);
    success = object lifted by > 10 cm after a 15 cm lift.  GG-CNN vs :class:`GeometricPlanner`.
(c) CPU inference time of ``GGCNNPlanner.plan`` (pre-processing + network + post-processing),
    median over 100 images with ``torch.set_num_threads(1)``.
(d) Training wall-clock and dataset size, read from the weights' JSON summary when present.

``python -m multifinger.vision.evaluate`` prints a table and, last, one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from multifinger.atomic import atomic_write_json

from .base import GeometricPlanner
from .checkpoints import SHIPPED_WEIGHTS
from .data import make_scene
from .jaw import execute_grasp
from .labels import label_grasps
from .planner import GGCNNPlanner

__all__ = ["rect_polygon", "rect_iou", "grasp_correct", "evaluate", "main"]


def rect_polygon(row: float, col: float, angle: float, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) as (x=col, y=row) of a grasp rectangle; ``length`` along the image angle."""
    d = np.array([np.cos(angle), -np.sin(angle)])
    n = np.array([np.sin(angle), np.cos(angle)])
    c = np.array([col, row])
    return np.array([c + s1 * length / 2 * d + s2 * width / 2 * n for s1, s2 in ((-1, -1), (1, -1), (1, 1), (-1, 1))], np.float32)


def rect_iou(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two convex polygons (4, 2)."""
    inter, _ = cv2.intersectConvexConvex(a.astype(np.float32), b.astype(np.float32))
    ua = cv2.contourArea(a.astype(np.float32)) + cv2.contourArea(b.astype(np.float32)) - inter
    return float(inter / ua) if ua > 0 else 0.0


def grasp_correct(pred: tuple[float, float, float, float], rects: np.ndarray, iou_thr: float = 0.25, ang_thr: float = np.deg2rad(30)) -> bool:
    """``pred = (row, col, angle, length)``; ``rects`` (N, 5) [row, col, angle, length, width]."""
    r, c, a, ln = pred
    if len(rects) == 0:
        return False
    da = np.abs((rects[:, 2] - a + np.pi / 2) % np.pi - np.pi / 2)
    near = np.hypot(rects[:, 0] - r, rects[:, 1] - c) < (ln + rects[:, 3]) / 2
    p = rect_polygon(r, c, a, ln, ln / 2)
    for row in rects[(da < ang_thr) & near]:
        if rect_iou(p, rect_polygon(*row)) > iou_thr:
            return True
    return False


def _timing(planner: GGCNNPlanner, frames, n: int = 100) -> dict:
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for f in frames[:3]:
            planner.plan(f, 5)
        ts = []
        for i in range(n):
            f = frames[i % len(frames)]
            t = time.perf_counter()
            planner.plan(f, 5)
            ts.append(time.perf_counter() - t)
    finally:
        torch.set_num_threads(prev)
    return {"median_ms": 1000 * float(np.median(ts)), "p90_ms": 1000 * float(np.percentile(ts, 90)), "n": n}


def evaluate(weights=None, n_objects: int | None = None, seed: int = 1000, execute: bool = True, progress: bool = True,
             precision: str = "fp32") -> dict:
    from tqdm import tqdm

    from multifinger.objects import load_split

    entries = load_split("test")[: n_objects or None]
    ggcnn = GGCNNPlanner(weights, precision=precision)
    geo = GeometricPlanner()
    rows, frames = [], []
    it = tqdm(entries, desc="test objects") if progress else entries
    for e in it:
        s_seed = seed + e.object_id
        scene = make_scene(e, s_seed, augment_camera=False)
        frame = scene.frame
        frames.append(frame)
        maps = ggcnn.predict_maps(frame, 5)
        grasps = ggcnn.grasps_from_maps(frame, maps)
        labels = label_grasps(maps.crop.depth_m, frame.intrinsics.fx_px, float(frame.pose.position_m[2]))
        if maps.peaks:
            r, c = maps.peaks[0]
            correct = grasp_correct((r, c, float(maps.angle[r, c]), float(maps.width_px[r, c])), labels.rects)
        else:
            correct = False
        geo_g = geo.plan(frame, 1)
        res = {"object_id": e.object_id, "n_grasps": len(grasps), "n_label_rects": int(len(labels.rects)), "cornell_correct": bool(correct)}
        if execute:
            g = grasps[0] if grasps else None
            res["ggcnn_held"] = bool(g and execute_grasp(scene.client_id, scene.body_id, g.x_m, g.y_m, g.yaw_rad, g.z_m))
            scene.close()
            scene = make_scene(e, s_seed, augment_camera=False)  # identical settled scene
            g = geo_g[0] if geo_g else None
            res["geometric_held"] = bool(g and execute_grasp(scene.client_id, scene.body_id, g.x_m, g.y_m, g.yaw_rad, g.z_m))
        scene.close()
        rows.append(res)
    n = len(rows)
    out = {
        "weights": str(weights or SHIPPED_WEIGHTS),
        "n_test_objects": n,
        "cornell_accuracy": sum(r["cornell_correct"] for r in rows) / n,
        "objects_without_labels": sum(r["n_label_rects"] == 0 for r in rows),
        "objects_without_grasp": sum(r["n_grasps"] == 0 for r in rows),
    }
    if execute:
        out["ggcnn_held_rate"] = sum(r["ggcnn_held"] for r in rows) / n
        out["geometric_held_rate"] = sum(r["geometric_held"] for r in rows) / n
    out["precision"] = ggcnn.precision
    out["inference"] = _timing(ggcnn, frames, 100)
    # both precisions timed in this one run, interleaved in blocks, so their ratio is not skewed by load drift
    others = {p: GGCNNPlanner(weights, precision=p) for p in ("fp32", "bf16")}
    blocks = {p: [] for p in others}
    for _ in range(5):
        for p, pl in others.items():
            blocks[p].append(_timing(pl, frames, 20)["median_ms"])
    out["inference_by_precision"] = {p: {"median_of_block_medians_ms": float(np.median(v)), "block_medians_ms": v}
                                     for p, v in blocks.items()}
    summary_path = Path(weights or SHIPPED_WEIGHTS).with_suffix(".json")
    if summary_path.exists():
        s = json.loads(summary_path.read_text())
        out["train_wall_s"] = s.get("train_wall_s")
        out["train_images"] = s.get("n_images")
        out["epochs"] = s.get("epochs")
        out["dataset_bytes"] = s.get("dataset_bytes")
    out["per_object"] = rows
    return out


def main(argv=None) -> dict:
    """``python -m multifinger.vision.evaluate [options]``."""
    from .options import add_evaluate_args, standalone_parser

    ap = standalone_parser("evaluate", "Evaluate GG-CNN grasps on TEST objects", add_evaluate_args)
    return main_from_args(ap.parse_args(argv))


def main_from_args(a: argparse.Namespace) -> dict:
    """Evaluate with the options of :func:`multifinger.vision.cli.add_evaluate_args`; print a table and one JSON line."""
    res = evaluate(a.weights, a.n_objects, a.seed, not a.no_execute, precision=a.precision)
    print(f"{'metric':40s} {'value':>12s}  target")
    print(f"{'(a) Cornell-style top-1 accuracy':40s} {res['cornell_accuracy']:12.3f}  >= 0.80")
    if "ggcnn_held_rate" in res:
        print(f"{'(b) GG-CNN top-1 held rate':40s} {res['ggcnn_held_rate']:12.3f}  >= 0.70")
        print(f"{'(b) GeometricPlanner held rate':40s} {res['geometric_held_rate']:12.3f}  (baseline)")
    print(f"{'(c) plan() median ms, 1 thread':40s} {res['inference']['median_ms']:12.2f}  < 15  ({res['precision']})")
    for p, v in res["inference_by_precision"].items():
        print(f"{'(c) plan() ms, ' + p + ' (5 blocks x 20)':40s} {v['median_of_block_medians_ms']:12.2f}  < 15")
    if res.get("train_wall_s") is not None:
        print(f"{'(d) training wall-clock s':40s} {res['train_wall_s']:12.1f}")
        print(f"{'(d) training images / dataset MB':40s} {res['train_images']:6d} / {res['dataset_bytes'] / 1e6:5.1f}")
    if a.out:
        atomic_write_json(a.out, res)
    print(json.dumps({k: v for k, v in res.items() if k != "per_object"}))
    return res


if __name__ == "__main__":  # pragma: no cover
    main()
