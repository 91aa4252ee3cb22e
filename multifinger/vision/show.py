"""Figure like the paper's Fig. 4: depth crop, quality, angle and width maps with the top-5 grasps.

``python -m multifinger.vision.show --object 10 --out /tmp/fig4.png`` (also ``multifinger vision show``).
"""

from __future__ import annotations

import argparse

import numpy as np

from .evaluate import rect_polygon

__all__ = ["main", "show"]


def show(object_id: int, out_png: str, weights=None, seed: int = 1000, k: int = 5) -> str:
    """Drop ``object_id``, plan with GG-CNN and save the four-panel figure to ``out_png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from multifinger.objects import get_entry

    from .data import make_scene
    from .planner import GGCNNPlanner

    planner = GGCNNPlanner(weights)
    scene = make_scene(get_entry(object_id), seed + object_id, augment_camera=False)
    try:
        maps = planner.predict_maps(scene.frame, k)
        grasps = planner.grasps_from_maps(scene.frame, maps)
    finally:
        scene.close()
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.4))
    panels = [
        (maps.crop.depth_m, "depth crop (m)", "viridis_r", None),
        (maps.quality, "quality Q", "jet", (0, 1)),
        (np.rad2deg(maps.angle), "angle (deg)", "hsv", (-90, 90)),
        (maps.width_px, "width (px)", "jet", (0, 150)),
    ]
    for ax, (img, title, cmap, lim) in zip(axes, panels):
        im = ax.imshow(img, cmap=cmap, vmin=None if lim is None else lim[0], vmax=None if lim is None else lim[1])
        ax.set_title(title)
        ax.axis("off")
        fig.colorbar(im, ax=ax, fraction=0.046)
    for i, ((r, c), g) in enumerate(zip(maps.peaks, grasps)):
        ln = max(float(maps.width_px[r, c]), 10.0)
        poly = rect_polygon(r, c, float(maps.angle[r, c]), ln, ln / 2)
        for ax in axes[:2]:
            ax.fill(poly[:, 0], poly[:, 1], fill=False, ec="r" if i == 0 else "w", lw=2 if i == 0 else 1)
            ax.text(c, r, str(i + 1), color="yellow", fontsize=8)
    fig.suptitle(f"object {object_id:03d}: top-{len(grasps)} GG-CNN grasps" + (f", best Q = {grasps[0].quality:.2f}" if grasps else " (none above 0.2)"))
    fig.tight_layout()
    fig.savefig(out_png, dpi=80)
    plt.close(fig)
    return out_png


def main_from_args(a: argparse.Namespace) -> str:
    """Draw the figure with the options of :func:`multifinger.vision.cli.add_show_args`."""
    out = show(a.object, a.out, a.weights)
    print(f"wrote {out}")
    return out


def main(argv=None) -> str:
    """``python -m multifinger.vision.show --object ID --out PNG [--weights W]``."""
    from .options import add_show_args, standalone_parser

    ap = standalone_parser("show", "Fig.-4-style GG-CNN figure for one object", add_show_args)
    return main_from_args(ap.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    main()
