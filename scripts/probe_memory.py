"""Where memory grows: a scene rebuilt, an object loaded and 100 physics steps, repeated.

Prints the growth of the C heap in use (glibc ``mallinfo2``: bytes allocated and not freed, whatever the
kernel does with the pages) and of resident memory over ``--cycles`` cycles (after 20 warm-up cycles that
fill the mesh caches), with the scene's Dantzig LCP solver (the project's setting), with projected
Gauss-Seidel on the same LCP and with Bullet's default iterative solver, so that a leak can be attributed to
the solver or ruled out.  For each solver it also prints what the finger model needs of it (docs/physics.md):
the largest error of a free finger's bend joints 1 s after a 0.2 rad command (Dantzig: < 0.01 rad).

The last lines take the Dantzig cycle apart: the same rebuild with no physics step (a solver that never
solved); the rebuild with the solver replaced once more halfway through the steps (Bullet's default solver,
then Dantzig again: a second solver that has solved per cycle); and a world built once in which the object is
loaded, stepped and removed again (no rebuild: the solver is never replaced).

    python scripts/probe_memory.py --cycles 200
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import os
import sys
from pathlib import Path
from typing import Callable

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pybullet as pb  # noqa: E402

from multifinger import objects  # noqa: E402
from multifinger.config import SceneConfig  # noqa: E402
from multifinger.scene import GraspScene, _quiet_native_stdout  # noqa: E402

WARMUP = 20
# solver -> Bullet's constraintSolverType (None: Bullet's default, which the scene gets with dantzig_solver=false)
SOLVERS = {"Dantzig LCP (the scene's setting)": pb.CONSTRAINT_SOLVER_LCP_DANTZIG,
           "projected Gauss-Seidel LCP": pb.CONSTRAINT_SOLVER_LCP_PGS,
           "Bullet's default iterative solver": None}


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


def _scene(solver: int | None) -> tuple[GraspScene, Callable[[], None]]:
    """A scene and the call that gives its world ``solver`` after each rebuild."""
    cfg = SceneConfig()
    cfg = dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, dantzig_solver=solver is not None))
    scene = GraspScene(cfg)

    def set_solver() -> None:
        if solver not in (None, pb.CONSTRAINT_SOLVER_LCP_DANTZIG):  # the scene set Dantzig; replace it
            with _quiet_native_stdout():
                pb.setPhysicsEngineParameter(constraintSolverType=solver, physicsClientId=scene.client)

    return scene, set_solver


def growth_mb(solver: int | None, cycles: int, steps: int = 100, rebuild: bool = True,
              replace_halfway: bool = False) -> tuple[float, float]:
    """Growth of (C heap in use, resident memory) over ``cycles`` cycles on 10 test objects: rebuild the world,
    load an object, make ``steps`` physics steps; with ``rebuild=False`` the world is built once and each cycle
    loads, steps and removes the object; with ``replace_halfway`` the Dantzig solver is replaced by a new one
    (through Bullet's default solver) after half of the steps."""
    scene, set_solver = _scene(solver)
    entries = objects.load_split("test")[:10]
    if not rebuild:
        scene._build_world()
        set_solver()

    def cycle(i: int) -> None:
        if rebuild:
            scene._build_world()
            set_solver()
        body = objects.load_object(scene.client, entries[i % 10], [0.4, -0.1, 0.03], [0, 0, 0, 1])
        for k in range(steps):
            if replace_halfway and k == steps // 2:
                with _quiet_native_stdout():
                    for kind in (pb.CONSTRAINT_SOLVER_LCP_SI, pb.CONSTRAINT_SOLVER_LCP_DANTZIG):
                        pb.setPhysicsEngineParameter(constraintSolverType=kind, physicsClientId=scene.client)
            pb.stepSimulation(physicsClientId=scene.client)
        if not rebuild:
            pb.removeBody(body, physicsClientId=scene.client)

    for i in range(WARMUP):
        cycle(i)
    heap, rss = heap_mb(), rss_mb()
    for i in range(cycles):
        cycle(i)
    out = heap_mb() - heap, rss_mb() - rss
    scene.close()
    return out


def free_finger_error_rad(solver: int | None, command_rad: float = 0.2) -> float:
    """The largest |bend − command| of the four fingers' bend joints 1 s after ``command_rad``, the wrist at the
    capture pose (no contact)."""
    scene, set_solver = _scene(solver)
    scene.reset(300, seed=0)
    set_solver()
    scene.command_fingers([command_rad] * 4)
    scene.step(int(round(1.0 / scene.dt)))
    bend, _ = scene.gripper.joint_angles()
    scene.close()
    return float(abs(bend - command_rad).max())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cycles", type=int, default=200, help="cycles measured after the warm-up")
    p.add_argument("--only-dantzig", action="store_true",
                   help="only the lines that take the Dantzig cycle apart (and its own first line)")
    args = p.parse_args(argv)
    if args.cycles < 1:
        p.error(f"--cycles must be >= 1, got {args.cycles}")

    def growth_line(name: str, solver: int | None, **cycle) -> str:
        heap, rss = growth_mb(solver, args.cycles, **cycle)
        return (f"{name:36s} heap in use {heap:+7.2f} MB ({1024 * heap / args.cycles:+6.1f} KB per cycle), "
                f"resident {rss:+7.2f} MB over {args.cycles} cycles")

    dantzig = pb.CONSTRAINT_SOLVER_LCP_DANTZIG
    for name, solver in SOLVERS.items():
        if args.only_dantzig and solver != dantzig:
            continue
        print(f"{growth_line(name, solver)}; free finger off its 0.2 rad command by "
              f"{free_finger_error_rad(solver):.3f} rad after 1 s", flush=True)
    print(growth_line("Dantzig, rebuilt, no physics step", dantzig, steps=0), flush=True)
    print(growth_line("Dantzig, rebuilt, replaced halfway", dantzig, replace_halfway=True), flush=True)
    print(growth_line("Dantzig, world kept, object removed", dantzig, rebuild=False), flush=True)
    print(growth_line("default, world kept, object removed", None, rebuild=False), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
