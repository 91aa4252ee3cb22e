"""Train GG-CNN on the simulated, analytically labelled data (CPU friendly, seeded, resumable).

``train(out_path, n_images, epochs, seed, ...)`` renders/labels the data if the cache lacks it
(:func:`multifinger.vision.data.generate_dataset`), then trains with Adam and batch 8 on the sum of
the four per-map MSE losses.  Augmentation: random multiples of 90° rotation and horizontal flips,
applied to the input and all four targets, with the angle targets transformed consistently
(rotation by k·90° adds k·π/2 to θ, so cos 2θ and sin 2θ change sign for odd k; a horizontal flip
maps θ → π − θ, which negates sin 2θ).  A checkpoint (model, optimiser, epoch, RNG state) is
written to ``<out_path>.ckpt`` after every epoch and training resumes from it.  The final weights
are a plain state dict at ``out_path``; a JSON summary goes next to it (``.json``).

Command line: ``python -m multifinger.vision.train --out multifinger/vision/weights/ggcnn_sim.pt``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import torch

from .checkpoints import save_state_dict
from .data import default_cache_dir, generate_dataset, load_shards
from .models import build_model
from .processing import WIDTH_SCALE_PX

__all__ = ["train", "augment_batch", "main"]


def augment_batch(x: torch.Tensor, q, c, s, w, gen: torch.Generator):
    """Random rot90 (k ∈ 0..3) and horizontal flip, the same for one whole batch, angle-consistent."""
    k = int(torch.randint(0, 4, (1,), generator=gen))
    flip = bool(torch.randint(0, 2, (1,), generator=gen))
    maps = [torch.rot90(t, k, dims=(-2, -1)) for t in (x, q, c, s, w)]
    if k % 2:
        maps[2], maps[3] = -maps[2], -maps[3]
    if flip:
        maps = [torch.flip(t, dims=(-1,)) for t in maps]
        maps[3] = -maps[3]
    return tuple(maps)


def _targets(quality, angle, width):
    q = quality.astype(np.float32)
    a = angle.astype(np.float32)
    c = np.cos(2 * a) * q
    s = np.sin(2 * a) * q
    w = np.clip(width.astype(np.float32), 0, WIDTH_SCALE_PX) / WIDTH_SCALE_PX
    return q, c.astype(np.float32), s.astype(np.float32), w.astype(np.float32)


def _normalise(depth: np.ndarray) -> np.ndarray:
    d = depth.astype(np.float32)
    return np.clip(d - d.mean(axis=(-2, -1), keepdims=True), -1, 1)


def train(
    out_path: str | os.PathLike,
    n_images: int = 1200,
    epochs: int = 5,
    seed: int = 0,
    batch_size: int = 8,
    lr: float = 1e-3,
    arch: str = "ggcnn",
    cache_dir: str | os.PathLike | None = None,
    val_fraction: float = 0.05,
    threads: int = 1,
    progress: bool = True,
) -> dict:
    """Train and save weights to ``out_path``; returns the summary dict (also written as JSON)."""
    from tqdm import tqdm

    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    cache = Path(cache_dir) if cache_dir else default_cache_dir() / f"train_s{seed}"
    t0 = time.time()
    generate_dataset(cache, n_images, seed, "train", progress=progress)
    data_s = time.time() - t0
    data = load_shards(cache)
    n = min(n_images, len(data["depth"]))
    x_all = _normalise(data["depth"][:n]).astype(np.float16)
    q, c, s, w = _targets(data["quality"][:n], data["angle"][:n], data["width"][:n])
    n_val = max(1, int(round(n * val_fraction)))
    idx_train, idx_val = np.arange(n - n_val), np.arange(n - n_val, n)

    prev_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        torch.manual_seed(seed)
        model = build_model(arch)
        opt = torch.optim.Adam(model.parameters(), lr=lr)
        gen = torch.Generator().manual_seed(seed)
        rng = np.random.default_rng(seed)
        start_epoch, history, train_s = 0, [], 0.0
        ckpt_path = out_path.with_suffix(out_path.suffix + ".ckpt")
        if ckpt_path.exists():
            ck = torch.load(ckpt_path, map_location="cpu", weights_only=False)
            model.load_state_dict(ck["model"])
            opt.load_state_dict(ck["optim"])
            gen.set_state(ck["gen"])
            rng.bit_generator.state = ck["rng"]
            start_epoch, history, train_s = ck["epoch"], ck["history"], ck["train_s"]

        def batch(ids):
            tens = [torch.from_numpy(np.ascontiguousarray(a[ids]))[:, None].float() for a in (x_all, q, c, s, w)]
            return tens

        for epoch in range(start_epoch, epochs):
            te = time.time()
            model.train()
            perm = rng.permutation(idx_train)
            losses = []
            bar = range(0, len(perm), batch_size)
            if progress:
                bar = tqdm(bar, desc=f"epoch {epoch + 1}/{epochs}", leave=False)
            for b0 in bar:
                xb, qb, cb, sb, wb = augment_batch(*batch(perm[b0 : b0 + batch_size]), gen)
                pred = model(xb)
                loss, _ = model.loss(pred, (qb, cb, sb, wb))
                opt.zero_grad()
                loss.backward()
                opt.step()
                losses.append(loss.item())
                if progress:
                    bar.set_postfix(loss=f"{np.mean(losses[-20:]):.4f}")
            model.eval()
            with torch.no_grad():
                vl = []
                for b0 in range(0, len(idx_val), batch_size):
                    xb, qb, cb, sb, wb = batch(idx_val[b0 : b0 + batch_size])
                    vl.append(float(model.loss(model(xb), (qb, cb, sb, wb))[0]))
            train_s += time.time() - te
            history.append({"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "val_loss": float(np.mean(vl)), "seconds": time.time() - te})
            print(json.dumps(history[-1]), flush=True)
            torch.save(
                {"model": model.state_dict(), "optim": opt.state_dict(), "gen": gen.get_state(), "rng": rng.bit_generator.state,
                 "epoch": epoch + 1, "history": history, "train_s": train_s},
                ckpt_path,
            )
        save_state_dict(model, out_path)
    finally:
        torch.set_num_threads(prev_threads)
    summary = {
        "out_path": str(out_path), "arch": arch, "n_images": int(n), "n_train": int(len(idx_train)), "n_val": int(n_val),
        "epochs": epochs, "batch_size": batch_size, "lr": lr, "seed": seed, "threads": threads,
        "train_wall_s": round(train_s, 1), "data_wall_s_this_run": round(data_s, 1), "history": history,
        "cache_dir": str(cache), "dataset_bytes": int(sum(p.stat().st_size for p in cache.glob("shard_*.npz"))),
    }
    out_path.with_suffix(".json").write_text(json.dumps(summary, indent=2))
    return summary


def main_from_args(a: argparse.Namespace) -> dict:
    """Train with the options of :func:`multifinger.vision.cli.add_train_args`."""
    return train(a.out, a.n_images, a.epochs, a.seed, a.batch_size, a.lr, a.arch, a.cache_dir, threads=a.threads)


def main(argv=None) -> dict:
    """``python -m multifinger.vision.train [options]``."""
    from .options import add_train_args, standalone_parser

    ap = standalone_parser("train", "Train GG-CNN on simulated analytic grasp labels (CPU)", add_train_args)
    return main_from_args(ap.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    main()
