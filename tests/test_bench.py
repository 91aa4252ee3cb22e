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
