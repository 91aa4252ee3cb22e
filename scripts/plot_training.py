"""Fig. 5-like training curves: episode reward and entropy loss, mean ± std over seeds.

    python scripts/plot_training.py                                   # runs/sac/paper/seed*/train.csv
    python scripts/plot_training.py --runs runs/sac/dt02 --out results/sac/training_curves_dt02.png

"Entropy loss" is the entropy-coefficient loss −log α · (log π(a|s) + H̄) that SB2 logs as
``ent_coef_loss`` (TorchRL's ``loss_alpha``); the policy entropy estimate −log π is drawn beside it.
Curves are smoothed with a moving average over ``--window`` episodes before the seed statistics.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np


def read_run(path: Path) -> dict[str, np.ndarray]:
    """Columns of one ``train.csv`` as float arrays (blank cells → NaN)."""
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for k in rows[0]:
        try:
            out[k] = np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows])
        except ValueError:
            continue
    return out


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average ignoring NaNs."""
    out = np.full_like(y, np.nan)
    for i in range(len(y)):
        seg = y[max(0, i - window + 1): i + 1]
        seg = seg[np.isfinite(seg)]
        if len(seg):
            out[i] = seg.mean()
    return out


def seed_stats(runs: list[dict[str, np.ndarray]], key: str, window: int, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std over seeds of a smoothed column, interpolated on the step ``grid``."""
    ys = []
    for r in runs:
        y = smooth(r[key], window)
        ok = np.isfinite(y)
        ys.append(np.interp(grid, r["step"][ok], y[ok], left=np.nan, right=np.nan))
    ys = np.array(ys)
    return np.nanmean(ys, 0), np.nanstd(ys, 0)


def main(argv: list[str] | None = None) -> None:
    """Parse arguments, read the runs, draw the figure."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs/sac/paper", help="folder with seed*/train.csv")
    p.add_argument("--out", default="results/sac/training_curves.png")
    p.add_argument("--window", type=int, default=10, help="episodes in the moving average")
    p.add_argument("--title", default=None)
    args = p.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = sorted(Path(args.runs).glob("seed*/train.csv"))
    if not files:
        raise SystemExit(f"no seed*/train.csv under {args.runs}")
    runs = [read_run(f) for f in files]
    top = max(r["step"].max() for r in runs)
    grid = np.linspace(50, top, 200)
    panels = [("episode_reward", "a) Episode reward (Eq. 9, summed over 50 steps)"),
              ("alpha_loss", "b) Entropy loss (SB2 ent_coef_loss)"),
              ("entropy", "c) Policy entropy estimate −log π"),
              ("max_lift_m", "d) Max object lift per episode (m)")]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4))
    for ax, (key, title) in zip(axes, panels):
        if not all(key in r for r in runs):
            ax.set_visible(False)
            continue
        m, s = seed_stats(runs, key, args.window, grid)
        ax.plot(grid, m, color="C0", lw=1.5, label=f"mean of {len(runs)} seeds")
        ax.fill_between(grid, m - s, m + s, color="C0", alpha=0.25, lw=0, label="± std")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(args.title or f"SAC on SoftGrasp-v0 ({args.runs}; {args.window}-episode moving average)", fontsize=10)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out} ({len(runs)} runs: {[str(f) for f in files]})")


if __name__ == "__main__":
    main()
