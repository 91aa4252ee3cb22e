#!/usr/bin/env python
"""Regenerate multifinger/data/object_splits.json (the train/test object sets) from pybullet_data.

Usage: python scripts/compute_splits.py [--out PATH]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from multifinger import objects  # noqa: E402


def _range(values: list[float], fmt: str = "{:.4f}") -> str:
    v = sorted(values)
    med = v[len(v) // 2]
    return f"min {fmt.format(v[0])}  median {fmt.format(med)}  max {fmt.format(v[-1])}"


def main(argv: list[str] | None = None) -> int:
    """Compute the object splits, write them atomically and print a summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=objects.DATA_FILE, help="output JSON (default: %(default)s)")
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    data = objects.write_splits(args.out)
    dt = time.perf_counter() - t0

    print(f"wrote {args.out} ({os.path.getsize(args.out) / 1024:.1f} KiB) in {dt:.1f} s, "
          f"pybullet {data['pybullet_version']}")
    margin = data["aabb_margin_m"]
    print(f"getAABB margin (constant, not scaled): {margin['min'] * 1e3:.3f}-{margin['max'] * 1e3:.3f} mm total per axis")
    for name in objects.SPLIT_NAMES:
        entries = [e for e in data["entries"] if e["split"] == name]
        ids = [e["object_id"] for e in entries]
        print(f"{name}: {len(entries)} objects, ids {ids[0]:03d}..{ids[-1]:03d}")
        print(f"  scale            {_range([e['scale'] for e in entries], '{:.3f}')}")
        print(f"  largest extent   {_range([e['extents_m'][0] for e in entries])} m")
        print(f"  smallest extent  {_range([e['extents_m'][2] for e in entries])} m")
        n_clip = sum(abs(e["scale"] - data["rule"]["nominal_scale"]) > 1e-12 for e in entries)
        print(f"  scale clipped away from {data['rule']['nominal_scale']}: {n_clip}")
    print(f"pruned (non-test ids failing the train rule): {len(data['pruned'])}")
    for p in data["pruned"]:
        tag = "skipped for train" if p["skipped_for_train"] else "beyond the train range"
        print(f"  {p['object_id']:03d} [{tag}]: {p['reason']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
