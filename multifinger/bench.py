"""Speed benchmarks: the scene (bare Bullet stepping vs the scene's own stepping, gripper closed on an object) and
whole protocol episodes (reset broken down by phase, agent steps, scripted place)."""

from __future__ import annotations

import json
import os
import platform
import time

import numpy as np
import pybullet as pb

from multifinger import scene as scene_module
from multifinger.config import SceneConfig
from multifinger.scene import GraspScene


def _machine() -> str:
    return f"{platform.machine()} {os.cpu_count()} cpu, {platform.processor() or platform.system()}, python {platform.python_version()}"


class _TimedBullet:
    """Stands in for the ``pybullet`` module inside :mod:`multifinger.scene`, timing ``stepSimulation``."""

    def __init__(self) -> None:
        self.physics_s = 0.0

    def __getattr__(self, name: str):
        return getattr(pb, name)

    def stepSimulation(self, *args, **kwargs):  # noqa: N802 - pybullet's name
        t = time.perf_counter()
        out = pb.stepSimulation(*args, **kwargs)
        self.physics_s += time.perf_counter() - t
        return out


def grasp_pose(scene: GraspScene, object_id: int, seed: int) -> None:
    """Reset on ``object_id`` and close the gripper on it (the benchmark's steady state)."""
    st = scene.reset(object_id, seed=seed)
    c = st.centre_m
    h = float(np.clip(c[2] + 0.08, scene.config.wrist_height_min_m, scene.config.wrist_height_max_m))
    scene.move_wrist(c[0], c[1], 0.22, 0.0)
    scene.move_wrist(c[0], c[1], h, 0.0)
    scene.command_fingers([0.2] * 4)
    scene.advance(1.0)


def bench_scene(object_ids=(300, 450, 550, 900), seconds_per_object: float = 5.0, repeats: int = 3,
                config: SceneConfig | None = None) -> dict:
    """Measure raw and scene steps per second with the gripper closed on each object; medians over repeats."""
    scene = GraspScene(config)
    dt = scene.dt
    n = int(round(seconds_per_object / dt))
    raw, ours, active, hold_own, active_own = [], [], [], [], []
    for _ in range(repeats):
        for oid in object_ids:
            grasp_pose(scene, oid, seed=oid)
            state = pb.saveState(physicsClientId=scene.client)
            t = time.perf_counter()
            for _ in range(n):
                pb.stepSimulation(physicsClientId=scene.client)
            raw.append(n / (time.perf_counter() - t))
            pb.restoreState(state, physicsClientId=scene.client)
            pb.removeState(state, physicsClientId=scene.client)
            # the scene's stepping in 0.1 s control periods with full read-outs each period:
            # "hold" re-sends unchanged commands (the servos' targets stay put, as raw stepping does);
            # "active" changes the wrist height and finger commands every period (IK + servo updates).
            periods = int(round(seconds_per_object / 0.1))
            x0, y0, h0, yaw0 = scene.wrist_target
            for mode, store, own in (("hold", ours, hold_own), ("active", active, active_own)):
                timer = _TimedBullet()
                scene_module.pb = timer  # the scene's own Python time = loop time − time inside stepSimulation
                try:
                    t = time.perf_counter()
                    for k in range(periods):
                        wiggle = 0.0005 * (k % 2) if mode == "active" else 0.0
                        scene.command_wrist(x0, y0, h0 + wiggle, yaw0)
                        scene.command_fingers([0.2 + 2 * wiggle] * 4)
                        scene.advance(0.1)
                        scene.curvature_torsion()
                        scene.tip_positions()
                        scene.object_state()
                    wall = time.perf_counter() - t
                finally:
                    scene_module.pb = pb
                store.append(periods * int(round(0.1 / dt)) / wall)
                own.append(100.0 * (wall - timer.physics_s) / timer.physics_s)
    scene.close()
    raw_sps, scene_sps, active_sps = float(np.median(raw)), float(np.median(ours)), float(np.median(active))
    return {
        "raw_steps_per_s": round(raw_sps, 1),
        "scene_steps_per_s": round(scene_sps, 1),
        "real_time_factor": round(scene_sps * dt, 2),
        "raw_real_time_factor": round(raw_sps * dt, 2),
        "overhead_pct": round(100.0 * (raw_sps / scene_sps - 1.0), 1),
        "active_steps_per_s": round(active_sps, 1),
        "active_real_time_factor": round(active_sps * dt, 2),
        "active_overhead_pct": round(100.0 * (raw_sps / active_sps - 1.0), 1),
        "own_time_pct": round(float(np.median(hold_own)), 1),
        "active_own_time_pct": round(float(np.median(active_own)), 1),
        "time_step_s": dt,
        "objects": list(object_ids),
        "repeats": repeats,
        "machine": _machine(),
    }


EPISODE_PHASES = ("build", "settle", "capture", "plan", "approach")  # the reset's phases (PickPlaceTask.reset)


def bench_episode(episodes: int = 20, split: str = "test", warmup: int = 1, seed: int = 0) -> dict:
    """Time ``episodes`` protocol episodes of uniform random actions (paper's action map, 50 steps unless the
    freeze rule fires) over the split's objects in turn, after ``warmup`` untimed ones; medians per episode.

    ``env_steps_per_s`` is what a training env reaches including its resets: agent steps over reset plus step
    time (a training episode ends after its last step, without the scripted place).
    """
    from multifinger.objects import load_split
    from multifinger.task import PickPlaceTask, TaskConfig

    if episodes < 1 or warmup < 0:
        raise ValueError(f"need episodes >= 1 and warmup >= 0, got {episodes} and {warmup}")
    task, entries = PickPlaceTask(TaskConfig()), load_split(split)
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(warmup + episodes):
        step_s: list[float] = []

        def grasp_phase(t: PickPlaceTask) -> None:
            while not t.should_freeze():
                a = rng.uniform(-1.0, 1.0, t.action_map.dim)
                s = time.perf_counter()
                t.step(a)
                step_s.append(time.perf_counter() - s)

        t0 = time.perf_counter()
        task.run_protocol(entries[i % len(entries)].object_id, seed + i, grasp_phase)
        total = time.perf_counter() - t0
        reset = sum(task.reset_phase_s.values())
        if i >= warmup:
            rows.append({**task.reset_phase_s, "reset": reset, "steps": len(step_s), "step_total": sum(step_s),
                         "place": total - reset - sum(step_s), "total": total})
    task.scene.close()
    med = {k: float(np.median([r[k] for r in rows])) for k in rows[0]}
    steps = sum(r["steps"] for r in rows)
    return {
        "reset_s": round(med["reset"], 4),
        **{f"{p}_s": round(med[p], 4) for p in EPISODE_PHASES},
        "step_ms": round(1000.0 * sum(r["step_total"] for r in rows) / max(steps, 1), 2),
        "steps_per_episode": round(steps / len(rows), 1),
        "place_s": round(med["place"], 4),
        "episode_s": round(med["total"], 4),
        "episodes_per_min": round(60.0 / med["total"], 1),
        "env_steps_per_s": round(steps / sum(r["reset"] + r["step_total"] for r in rows), 1),
        "episodes": episodes,
        "split": split,
        "machine": _machine(),
    }


def main_episode(episodes: int = 20) -> dict:
    """``multifinger bench episode``: print a table of the episode's phases, then one JSON line."""
    res = bench_episode(episodes)
    print(f"{'phase (median per episode)':<30}{'seconds':>10}")
    for p in EPISODE_PHASES:
        print(f"{'  reset: ' + p:<30}{res[p + '_s']:>10.4f}")
    print(f"{'reset, total':<30}{res['reset_s']:>10.4f}")
    print(f"{'agent step (mean, ms)':<30}{res['step_ms']:>10.2f}   x {res['steps_per_episode']} steps")
    print(f"{'scripted place':<30}{res['place_s']:>10.4f}")
    print(f"{'episode':<30}{res['episode_s']:>10.4f}   {res['episodes_per_min']} episodes/min, "
          f"{res['env_steps_per_s']} env steps/s including resets")
    print(json.dumps(res))
    return res


def main(argv: list[str] | None = None) -> dict:
    """Print a table, then one JSON line."""
    res = bench_scene()
    print(f"{'metric':<24}{'value':>12}")
    for k in ("raw_steps_per_s", "scene_steps_per_s", "real_time_factor", "raw_real_time_factor", "overhead_pct",
              "active_steps_per_s", "active_real_time_factor", "active_overhead_pct", "own_time_pct",
              "active_own_time_pct"):
        print(f"{k:<24}{res[k]:>12}")
    print(json.dumps(res))
    return res
