"""Where memory grows: a scene rebuilt, an object loaded and 100 physics steps, repeated.

Prints the growth of the C heap in use (glibc ``mallinfo2``: bytes allocated and not freed, whatever the
kernel does with the pages) and of resident memory over ``--cycles`` cycles (after 20 warm-up cycles that
fill the mesh caches), with the scene's Dantzig LCP solver (the project's setting) and with Bullet's default
iterative solver, so that a leak can be attributed to the solver or ruled out:

    python scripts/probe_memory.py --cycles 200
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pybullet as pb  # noqa: E402

from multifinger import objects  # noqa: E402
from multifinger.config import SceneConfig  # noqa: E402
from multifinger.scene import GraspScene  # noqa: E402

WARMUP = 20


def rss_mb() -> float:
    """Resident memory of this process (MB)."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


class _MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks",
                                               "uordblks", "fordblks", "keepcost")]


def heap_mb() -> float:
    """Bytes of the C heap in use (glibc ``mallinfo2``: small blocks plus mmap'ed ones), MB."""
    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = _MallInfo2
    m = libc.mallinfo2()
    return (m.uordblks + m.hblkhd) / 2**20


def growth_mb(dantzig: bool, cycles: int) -> tuple[float, float]:
    """Growth of (C heap in use, resident memory) over ``cycles`` rebuild-load-step cycles on 10 test objects."""
    cfg = SceneConfig()
    cfg = dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, dantzig_solver=dantzig))
    scene, entries = GraspScene(cfg), objects.load_split("test")[:10]

    def cycle(i: int) -> None:
        scene._build_world()
        objects.load_object(scene.client, entries[i % 10], [0.4, -0.1, 0.03], [0, 0, 0, 1])
        for _ in range(100):
            pb.stepSimulation(physicsClientId=scene.client)

    for i in range(WARMUP):
        cycle(i)
    heap, rss = heap_mb(), rss_mb()
    for i in range(cycles):
        cycle(i)
    out = heap_mb() - heap, rss_mb() - rss
    scene.close()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cycles", type=int, default=200, help="cycles measured after the warm-up")
    args = p.parse_args(argv)
    if args.cycles < 1:
        p.error(f"--cycles must be >= 1, got {args.cycles}")
    for name, dantzig in (("Dantzig LCP (the scene's setting)", True), ("Bullet's default iterative solver", False)):
        heap, rss = growth_mb(dantzig, args.cycles)
        print(f"{name:36s} heap in use {heap:+7.2f} MB ({1024 * heap / args.cycles:+6.1f} KB per cycle), "
              f"resident {rss:+7.2f} MB over {args.cycles} cycles", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
