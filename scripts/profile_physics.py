"""Where Bullet spends a protocol episode's physics time, and what the arm's collision shapes cost at most.

Two measurements on the baseline synergy's protocol episodes (repetition 0 of the first ``--objects`` test
objects, the evaluator's episode seeds):

1. **Bullet's own timings** (``pybullet.STATE_LOGGING_PROFILE_TIMINGS``, one log per episode) over those
   episodes, turned into self time per section (a section's time minus that of the sections it contains)
   and summed into a few groups: contact and joint constraint setup, the Dantzig LCP, collision detection, integration, camera
   rendering, world building.  The logging itself slows the engine, so only the shares are read, beside the
   process's CPU time of the same episodes without logging.
2. **The arm's collisions switched off** (every TM5 link and the base in collision group 0 with mask 0, so
   no pair with them is ever tested) against the shipped scene, the two taking turns ``--repeats`` times over
   the same episodes, in CPU seconds of this process (``time.process_time``: other jobs change it little).
   Cheaper arm shapes or fewer allowed pairs can save at most this; the success of both is printed too.

The last line is one JSON object with the group shares and the arm ratio.

    python scripts/profile_physics.py                    # 10 objects, 3 alternations
    python scripts/profile_physics.py --objects 10 --repeats 5 --out runs/profile/physics.json
"""

from __future__ import annotations

import argparse
import collections
import json
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

import pybullet as pb

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.evaluation import episode_runner, episode_seed, protocol_spec, run_episode  # noqa: E402
from multifinger import scene as scene_module  # noqa: E402
from multifinger.atomic import atomic_write_json  # noqa: E402
from multifinger.objects import load_split  # noqa: E402

# Bullet section name (its per-call counter stripped) -> group; sections not listed go to "other"
GROUPS: dict[str, str] = {
    "solveGroupCacheFriendlySetup": "constraint setup",
    "setupMultiBodyContactConstraint": "constraint setup",
    "setupMultiBodyRollingFrictionConstraint": "constraint setup",
    "addMultiBodyFrictionConstraint": "constraint setup",
    "addMultiBodyRollingFrictionConstraint": "constraint setup",
    "Compute A": "Dantzig LCP",
    "createMLCPFast": "Dantzig LCP",
    "solveMLCP": "Dantzig LCP",
    "process MLCP results": "Dantzig LCP",
    "solveGroupCacheFriendlyIterations": "Dantzig LCP",
    "updateAabbs": "collision detection",
    "calculateOverlappingPairs": "collision detection",
    "sortOverlappingPairs": "collision detection",
    "processAllOverlappingPairs": "collision detection",
    "btHashedOverlappingPairCache::processAllOverlappingPairs": "collision detection",
    "dispatchAllCollisionPairs": "collision detection",
    "performDiscreteCollisionDetection": "collision detection",
    "btMultiBody stepVelocities": "integration",
    "btMultiBody stepPositions": "integration",
    "predictUnconstraintMotion": "integration",
    "btMultiBody addGravity": "integration",
    "CMD_REQUEST_CAMERA_IMAGE_DATA": "camera rendering",
    "renderObject": "camera rendering",
    "face": "camera rendering",
    "CMD_LOAD_URDF": "world building",
    "loadURDF": "world building",
    "ConvertURDF2Bullet": "world building",
    "ConvertURDF2BulletInternal": "world building",
    "convertURDFToVisualShape": "world building",
}
# client-side wrappers around every command: their self time is the Python <-> Bullet round trip
ROUND_TRIP = ("b3SubmitClientCommandAndWaitStatus", "b3SubmitClientCommand", "b3ProcessServerStatus")
# the logger's own work (writing the previous log's file lands in the next log): not the episode's
LOGGING = "CMD_STATE_LOGGING"
MAX_TIMINGS = 2**20  # Bullet keeps at most this many sections per thread and log and drops the rest


def self_times(events: list[dict]) -> dict[str, float]:
    """Self time (µs) per section name of a Chrome trace of begin/end pairs, children inside their parents.

    Bullet writes each section as a ``B`` event followed at once by its ``E`` event, a section's children
    before it; nesting is recovered from the intervals.  A trailing number in a name (Bullet's call
    counter) is dropped.
    """
    if len(events) % 2:
        raise ValueError(f"expected an even number of events (begin/end pairs), got {len(events)}")
    if len(events) // 2 >= MAX_TIMINGS:
        raise ValueError(f"the log holds {len(events) // 2} sections, Bullet's limit: it dropped some and "
                         "would bias the shares; log fewer steps at a time")
    spans = []
    for b, e in zip(events[0::2], events[1::2]):
        if (b["ph"], e["ph"]) != ("B", "E") or b["name"] != e["name"]:
            raise ValueError(f"expected a B/E pair of one section, got {b['ph']} {b['name']!r}, "
                             f"{e['ph']} {e['name']!r}")
        spans.append((float(b["ts"]), float(e["ts"]), re.sub(r"\d+$", "", b["name"])))
    spans.sort(key=lambda s: (s[0], -s[1]))
    out: dict[str, float] = {}
    open_spans: list[tuple[float, float, str]] = []
    for start, end, name in spans:
        while open_spans and open_spans[-1][1] <= start:
            open_spans.pop()
        if open_spans and end <= open_spans[-1][1]:
            parent = open_spans[-1][2]
            out[parent] = out.get(parent, 0.0) - (end - start)
        out[name] = out.get(name, 0.0) + (end - start)
        open_spans.append((start, end, name))
    return out


def group_shares(selfs: dict[str, float]) -> dict[str, float]:
    """Share of the traced time per group (round trips of the client API as their own group; the logger's own
    work left out)."""
    selfs = {name: t for name, t in selfs.items() if name != LOGGING}
    total = sum(selfs.values())
    if total <= 0:
        raise ValueError("no timed sections: Bullet wrote no timings")
    groups: dict[str, float] = {}
    for name, t in selfs.items():
        g = "client round trips" if name in ROUND_TRIP else GROUPS.get(name, "other")
        groups[g] = groups.get(g, 0.0) + t
    return {g: t / total for g, t in sorted(groups.items(), key=lambda kv: -kv[1])}


class ArmCollisions:
    """While entered, every world the scene builds has the arm's collisions off whenever ``off`` is true."""

    def __init__(self) -> None:
        self.off = False

    def __enter__(self) -> "ArmCollisions":
        self._build = scene_module.GraspScene._build_robot
        switch = self

        def build_robot(scene) -> None:
            switch._build(scene)
            if switch.off:
                for link in [-1, *scene.arm.joint_indices]:  # the base and the six TM5 links
                    pb.setCollisionFilterGroupMask(scene.robot, link, 0, 0, physicsClientId=scene.client)

        scene_module.GraspScene._build_robot = build_robot
        return self

    def __exit__(self, *exc) -> None:
        scene_module.GraspScene._build_robot = self._build


def run_episodes(task, policy, entries) -> tuple[float, list[bool]]:
    """CPU seconds and outcomes of repetition 0 of ``entries``."""
    t = time.process_time()
    successes = [bool(run_episode(task, policy, e.object_id, 0, episode_seed(0, 0, e.object_id))["success"])
                 for e in entries]
    return time.process_time() - t, successes


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--objects", type=int, default=10, help="test objects (repetition 0 of each)")
    p.add_argument("--repeats", type=int, default=3, help="alternations of shipped / arm collisions off")
    p.add_argument("--out", type=Path, default=None, help="also write the summary to FILE.json")
    a = p.parse_args(argv)
    if not 1 <= a.objects <= 100:
        p.error(f"--objects must be 1..100 (the test split), got {a.objects}")
    if a.repeats < 1:
        p.error(f"--repeats must be at least 1, got {a.repeats}")
    if a.out is not None and a.out.is_dir():
        p.error(f"--out {str(a.out)!r} is a folder, expected a file name")

    with ArmCollisions() as arm:
        task, policy = episode_runner(protocol_spec("baseline", repeats=1, limit=a.objects))
        entries = load_split("test")[:a.objects]
        run_episodes(task, policy, entries[:1])  # warm-up: planner start-up, first loads

        # one log per episode (Bullet keeps at most 2^20 timings per log, about five episodes' worth), each
        # in its own file: self times are taken per file, then summed
        selfs: collections.Counter[str] = collections.Counter()
        traced_cpu_s = 0.0
        with tempfile.TemporaryDirectory() as tmp:
            for k, entry in enumerate(entries):
                log = pb.startStateLogging(pb.STATE_LOGGING_PROFILE_TIMINGS, f"{tmp}/episode{k}",
                                           physicsClientId=task.scene.client)
                seconds, _ = run_episodes(task, policy, [entry])
                pb.stopStateLogging(log, physicsClientId=task.scene.client)
                traced_cpu_s += seconds
                for f in Path(tmp).glob(f"episode{k}_*"):
                    selfs.update(self_times(json.loads(f.read_text())["traceEvents"]))
        shares = group_shares(selfs)

        cpu = {"shipped": [], "arm collisions off": []}
        success = {}
        for _ in range(a.repeats):
            for mode in cpu:
                arm.off = mode != "shipped"
                seconds, outcome = run_episodes(task, policy, entries)
                cpu[mode].append(seconds)
                success[mode] = sum(outcome)
        task.scene.close()
    median = {m: statistics.median(v) for m, v in cpu.items()}

    print(f"Bullet's timings over {a.objects} episodes ({traced_cpu_s:.1f} CPU s with the logging, "
          f"{median['shipped']:.1f} without)\n")
    print("| group | share of traced time |\n|---|---|")
    for g, s in shares.items():
        print(f"| {g} | {100 * s:.1f} % |")
    print("\n| scene | median CPU s per episode | × shipped | successes |\n|---|---|---|---|")
    for m in cpu:
        print(f"| {m} | {median[m] / a.objects:.3f} | {median['shipped'] / median[m]:.3f}× | "
              f"{success[m]} of {a.objects} |")
    summary = {"objects": a.objects, "repeats": a.repeats, "group_shares": {g: round(s, 4) for g, s in shares.items()},
               "traced_cpu_s": round(traced_cpu_s, 2),
               "cpu_s_per_episode": {m: round(v / a.objects, 4) for m, v in median.items()},
               "arm_collisions_off_speedup": round(median["shipped"] / median["arm collisions off"], 3),
               "successes": success}
    if a.out is not None:
        atomic_write_json(a.out, summary, indent=1)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
