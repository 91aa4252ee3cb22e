"""The physics settings frontier: simulation speed against the lift test and the baseline synergy.  Resumable.

Every point of the grid below changes one to three Bullet, arm or finger settings of the shipped scene (time
step, Dantzig solver iterations, how often the arm's IK and servo targets are updated, the finger servos'
speed) and runs, in this process, with those settings only:

* the lift test (``multifinger lift-test``: 20 test objects, descend, close all fingers at F = 0.2, lift
  15 cm, hold 0.5 s) — how many objects are held;
* the baseline synergy on the protocol's episodes of the first ``--objects`` test objects, repetition 0
  (the evaluator's episode seeds, the same episodes as every evaluation's) — its success.

Speed is CPU time of this process (``time.process_time``), not wall-clock, so that other jobs on the machine
change it little: simulated seconds per CPU second over the synergy's episodes (resets, camera and planner
included: "episode real-time factor") and over the lift test, and CPU seconds per protocol episode.  Each
point's result is written to ``OUT/points/<point>.json`` when it is done (a rerun skips finished points); the
table is printed and written to ``OUT/frontier.json``.

    python scripts/physics_frontier.py --out runs/frontier                 # every point, 40 objects
    python scripts/physics_frontier.py --points shipped dt-1/60 --objects 10 --out runs/frontier-small
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.evaluation import episode_runner, episode_seed, protocol_spec, run_episode  # noqa: E402
from multifinger import stats  # noqa: E402
from multifinger.atomic import atomic_write_json  # noqa: E402
from multifinger.lift_test import lift_test  # noqa: E402
from multifinger.objects import load_split  # noqa: E402

# point -> task settings (dotted TaskConfig keys).  The IK/servo period is ik_every_steps physics steps: the
# shipped 4 steps of 1/120 s (30 Hz) is kept at 30 Hz where the time step changes, unless the point is about it.
POINTS: dict[str, dict[str, float | int]] = {
    "shipped": {},
    "dt-1/240": {"scene.physics.time_step_s": 1 / 240, "scene.arm.ik_every_steps": 8},
    "dt-1/90": {"scene.physics.time_step_s": 1 / 90, "scene.arm.ik_every_steps": 3},
    "dt-1/60": {"scene.physics.time_step_s": 1 / 60, "scene.arm.ik_every_steps": 2},
    "iterations-5": {"scene.physics.solver_iterations": 5},
    "iterations-20": {"scene.physics.solver_iterations": 20},
    "ik-15Hz": {"scene.arm.ik_every_steps": 8},
    # the same time steps with 3 rad/s finger servos, which hold grasps better (docs/results/servo-speed.md)
    "servo-3": {"scene.gripper.joint_speed_radps": 3.0},
    "servo-3-dt-1/90": {"scene.gripper.joint_speed_radps": 3.0, "scene.physics.time_step_s": 1 / 90,
                        "scene.arm.ik_every_steps": 3},
    "servo-3-dt-1/60": {"scene.gripper.joint_speed_radps": 3.0, "scene.physics.time_step_s": 1 / 60,
                        "scene.arm.ik_every_steps": 2},
}


def measure(settings: dict, objects: int, lift_objects: int = 20) -> dict:
    """The lift test and the synergy's episodes under ``settings``, with their CPU time."""
    spec = protocol_spec("baseline", overrides=settings, repeats=1, limit=objects)
    task, policy = episode_runner(spec)
    t0 = time.process_time()
    lift = lift_test(lift_objects, config=task.config.scene)
    lift_cpu_s = time.process_time() - t0
    records, cpu = [], []
    for entry in load_split("test")[:objects]:
        t = time.process_time()
        rec = run_episode(task, policy, entry.object_id, 0, episode_seed(0, 0, entry.object_id))
        cpu.append(time.process_time() - t)
        rec.pop("duration_s")
        rec.pop("transition", None)
        records.append(rec)
    task.scene.close()
    sim_s = sum(r["sim_time_s"] for r in records)
    return {"settings": settings, "lift_held": lift["held"], "lift_n": lift["n"],
            "lift_real_time_factor_cpu": round(lift["sim_time_s"] / lift_cpu_s, 2),
            "episodes": len(records), "success": stats.mean_success(records),
            "failure_reasons": stats.failure_counts(records),
            "episode_real_time_factor_cpu": round(sim_s / sum(cpu), 2),
            "cpu_s_per_episode": round(sum(cpu) / len(cpu), 3), "records": records}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--points", nargs="+", default=list(POINTS), help=f"points of the grid: {list(POINTS)}")
    p.add_argument("--objects", type=int, default=40, help="test objects of the synergy's screen (repetition 0)")
    p.add_argument("--lift-objects", type=int, default=20, help="objects of the lift test (its own default: 20)")
    p.add_argument("--out", type=Path, required=True, help="output folder (resumes: finished points are kept)")
    a = p.parse_args(argv)
    unknown = [x for x in a.points if x not in POINTS]
    if unknown:
        p.error(f"--points: {unknown} are not points of the grid; expected some of {list(POINTS)}")
    if not 1 <= a.objects <= 100:
        p.error(f"--objects must be 1..100 (the test split), got {a.objects}")
    if not 1 <= a.lift_objects <= 100:
        p.error(f"--lift-objects must be 1..100 (the test split), got {a.lift_objects}")
    if a.out.exists() and not a.out.is_dir():
        p.error(f"--out {str(a.out)!r} is a file, expected a folder")
    rows = {}
    for name in a.points:
        path = a.out / "points" / f"{name.replace('/', '_')}.json"
        done = json.loads(path.read_text()) if path.exists() else None
        if done is not None and (done["episodes"], done["lift_n"]) == (a.objects, a.lift_objects):
            rows[name] = done
        else:
            print(f"[frontier] {name}: {POINTS[name] or 'the shipped settings'}", flush=True)
            rows[name] = measure(POINTS[name], a.objects, a.lift_objects)
            atomic_write_json(path, rows[name], indent=1)
    ref = rows.get("shipped")
    lines = ["| point | settings | episode real-time factor (CPU) | × shipped | lift real-time factor (CPU) | "
             f"lift test held (of {a.lift_objects}) | synergy, {a.objects} objects | CPU s per episode |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        speed = r["episode_real_time_factor_cpu"]
        ratio = f"{speed / ref['episode_real_time_factor_cpu']:.2f}×" if ref else ""
        settings = ", ".join(f"{k.split('.')[-1]}={v:.5g}" for k, v in r["settings"].items()) or "shipped"
        lines.append(stats.md_row([name, settings, f"{speed:.2f}", ratio, f"{r['lift_real_time_factor_cpu']:.2f}",
                                   r["lift_held"], stats.fmt_pct(r["success"]) + " %", f"{r['cpu_s_per_episode']:.2f}"]))
    print("\n".join(lines))
    atomic_write_json(a.out / "frontier.json", {"objects": a.objects, "points": {
        k: {kk: vv for kk, vv in v.items() if kk != "records"} for k, v in rows.items()}}, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
