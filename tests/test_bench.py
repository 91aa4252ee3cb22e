"""The speed benchmark's bookkeeping (not its speed: benchmarks are scripts, not timed tests)."""

import pybullet as pb

from multifinger import scene as scene_module
from multifinger.bench import _TimedBullet, bench_scene


def test_timed_bullet_forwards_and_counts():
    t = _TimedBullet()
    assert t.POSITION_CONTROL == pb.POSITION_CONTROL  # everything else is forwarded untouched
    cid = pb.connect(pb.DIRECT)
    try:
        for _ in range(3):
            t.stepSimulation(physicsClientId=cid)
    finally:
        pb.disconnect(cid)
    assert t.physics_s > 0.0


def test_bench_scene_short_run_reports_consistent_figures():
    r = bench_scene(object_ids=(300,), seconds_per_object=0.3, repeats=1)
    assert scene_module.pb is pb  # the timing proxy is removed again
    for k in ("raw_steps_per_s", "scene_steps_per_s", "real_time_factor", "machine", "own_time_pct", "active_own_time_pct"):
        assert k in r
    # simulated seconds per wall second = steps per second × step (both rounded in the report)
    assert abs(r["real_time_factor"] - r["scene_steps_per_s"] * r["time_step_s"]) <= 0.006
    # the scene's own work (IK, servo updates, read-outs) is a fraction of the physics it drives, never more
    assert 0.0 < r["own_time_pct"] < 100.0 and 0.0 < r["active_own_time_pct"] < 100.0


def test_bench_episode_phases_add_up():
    """One timed episode: the reset is the sum of its phases, the episode at least reset + steps + place, and the
    rates follow from the times (hand-computed from the same figures)."""
    from multifinger.bench import EPISODE_PHASES, bench_episode

    r = bench_episode(episodes=1, warmup=0)
    assert abs(r["reset_s"] - sum(r[f"{p}_s"] for p in EPISODE_PHASES)) < 5e-4
    assert all(r[f"{p}_s"] > 0 for p in EPISODE_PHASES)
    assert 1 <= r["steps_per_episode"] <= 50  # the paper's budget, or fewer when the freeze rule fires
    steps_s = r["step_ms"] * r["steps_per_episode"] / 1000
    assert abs(r["episode_s"] - (r["reset_s"] + steps_s + r["place_s"])) < 2e-3
    assert abs(r["episodes_per_min"] - 60 / r["episode_s"]) < 0.1
    assert abs(r["env_steps_per_s"] - r["steps_per_episode"] / (r["reset_s"] + steps_s)) < 0.5
