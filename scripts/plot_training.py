"""Fig. 5-like training curves: episode reward and entropy loss, mean ± std over seeds.

    python scripts/plot_training.py                                   # runs/sac/paper/seed*/train.csv
    python scripts/plot_training.py --runs runs/sac/dt02 --out results/sac-variants/step-0.2s/training_curves.png

"Entropy loss" is the entropy-coefficient loss −log α · (log π(a|s) + H̄) that SB2 logs as
``ent_coef_loss`` (TorchRL's ``loss_alpha``); the policy entropy estimate −log π is drawn beside it.
Curves are smoothed with a moving average over ``--window`` episodes before the seed statistics.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from multifinger import stats  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    """Parse arguments, read the runs, draw the figure."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs/sac/paper", help="folder with seed*/train.csv")
    p.add_argument("--out", default="results/paper-reproduction/training_curves.png")
    p.add_argument("--window", type=int, default=10, help="episodes in the moving average")
    p.add_argument("--title", default=None)
    args = p.parse_args(argv)
    if args.window < 1:
        p.error(f"--window must be >= 1 episode, got {args.window}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = sorted(Path(args.runs).glob("seed*/train.csv"))
    if not files:
        raise SystemExit(f"no seed*/train.csv under {args.runs}")
    runs = [stats.read_columns(f) for f in files]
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
        m, s = stats.curve_mean_std(runs, key, args.window, grid)
        ax.plot(grid, m, color="C0", lw=1.5, label=f"mean of {len(runs)} seeds")
        ax.fill_between(grid, m - s, m + s, color="C0", alpha=0.25, lw=0, label="± std")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(args.title or f"SAC on SoftGrasp-v0 ({args.runs}; {args.window}-episode moving average)", fontsize=10)
    fig.tight_layout()
    from multifinger.atomic import atomic_write

    atomic_write(args.out, lambda fh: fig.savefig(fh, format="png", dpi=120), binary=True)
    print(f"wrote {args.out} ({len(runs)} runs: {[str(f) for f in files]})")


if __name__ == "__main__":
    main()
