"""scripts/profile_physics.py: self times from a hand-made trace, the arm's collisions really off, bad input refused."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pybullet as pb
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import profile_physics  # noqa: E402
from multifinger.config import SceneConfig  # noqa: E402
from multifinger.scene import GraspScene  # noqa: E402


def _pair(name: str, start: float, end: float) -> list[dict]:
    return [{"ph": "B", "ts": start, "name": name}, {"ph": "E", "ts": end, "name": name}]


def test_self_times_of_a_nested_trace_written_children_first():
    # A [0, 10] holds B [1, 2], B [2, 4] and C [5, 10] (ending with A); C holds D [6, 7]; E [10, 12] follows A.
    # Bullet writes a section when it ends, with its call counter in the name.
    events = (_pair("B1", 1, 2) + _pair("B2", 2, 4) + _pair("D4", 6, 7) + _pair("C3", 5, 10) + _pair("A0", 0, 10)
              + _pair("E5", 10, 12))
    assert profile_physics.self_times(events) == {"A": 2.0, "B": 3.0, "C": 4.0, "D": 1.0, "E": 2.0}


def test_self_times_of_a_real_bullet_log_add_up_to_its_top_level_sections(tmp_path):
    scene = GraspScene(SceneConfig())
    log = pb.startStateLogging(pb.STATE_LOGGING_PROFILE_TIMINGS, str(tmp_path / "steps"), physicsClientId=scene.client)
    for _ in range(30):
        pb.stepSimulation(physicsClientId=scene.client)
    pb.stopStateLogging(log, physicsClientId=scene.client)
    scene.close()
    (trace,) = tmp_path.glob("steps*")
    events = json.loads(trace.read_text())["traceEvents"]
    selfs = profile_physics.self_times(events)
    assert min(selfs.values()) > -1e-3  # µs: no child counted outside its parent
    assert selfs["internalSingleStepSimulation"] >= 0 and "solveGroupCacheFriendlySetup" in selfs
    # independently: the sections that no other section contains, by a sweep over start times
    spans = sorted(((b["ts"], e["ts"]) for b, e in zip(events[0::2], events[1::2])), key=lambda x: (x[0], -x[1]))
    top, reach = 0.0, float("-inf")
    for start, end in spans:
        if end > reach:
            top, reach = top + (end - start), end
    assert sum(selfs.values()) == pytest.approx(top, rel=1e-9)


def test_an_overfull_or_empty_log_is_refused():
    with pytest.raises(ValueError, match="Bullet's limit"):
        profile_physics.self_times(_pair("A", 0, 1) * profile_physics.MAX_TIMINGS)
    with pytest.raises(ValueError, match="no timed sections"):
        profile_physics.group_shares({"CMD_STATE_LOGGING": 5.0})


def test_group_shares_sum_the_named_sections():
    shares = profile_physics.group_shares({"updateAabbs": 2.0, "solveMLCP": 1.0, "Compute A": 1.0,
                                           "b3SubmitClientCommand": 3.0, "somethingElse": 3.0,
                                           "CMD_STATE_LOGGING": 50.0})  # the logger writing a file: left out
    assert shares == {"client round trips": 0.3, "other": 0.3, "collision detection": 0.2, "Dantzig LCP": 0.2}


def test_a_trace_that_is_not_begin_end_pairs_is_refused():
    with pytest.raises(ValueError, match=r"expected an even number of events \(begin/end pairs\), got 3"):
        profile_physics.self_times(_pair("A", 0, 1) + [{"ph": "B", "ts": 2, "name": "B"}])
    with pytest.raises(ValueError, match="expected a B/E pair"):
        profile_physics.self_times([{"ph": "B", "ts": 0, "name": "A"}, {"ph": "E", "ts": 1, "name": "B"}])


def _arm_table_contacts(scene: GraspScene) -> int:
    """Tilt the shoulder until the forearm lies in the table top; count the arm links' contacts with the table."""
    q = scene.arm.joint_positions()
    q[1] = 1.5  # rad; from home (0.14) the forearm swings down into the table
    scene.arm.reset_joints(q)
    pb.stepSimulation(physicsClientId=scene.client)
    contacts = pb.getContactPoints(scene.robot, scene.table, physicsClientId=scene.client)
    return sum(c[3] in scene.arm.joint_indices for c in contacts)


def test_arm_collisions_off_removes_the_arms_contacts_and_only_while_off():
    shipped_build = GraspScene._build_robot
    with profile_physics.ArmCollisions() as switch:
        scene = GraspScene(SceneConfig())
        assert _arm_table_contacts(scene) > 0  # shipped: the arm collides with the table
        switch.off = True
        scene._build_world()
        assert _arm_table_contacts(scene) == 0
        switch.off = False
        scene._build_world()
        assert _arm_table_contacts(scene) > 0
        scene.close()
    assert GraspScene._build_robot is shipped_build  # leaving it restores the scene


def test_the_script_prints_shares_and_the_arm_ratio(tmp_path, capsys):
    out = tmp_path / "physics.json"
    shipped_build = GraspScene._build_robot
    assert profile_physics.main(["--objects", "1", "--repeats", "1", "--out", str(out)]) == 0
    assert GraspScene._build_robot is shipped_build
    summary = json.loads(out.read_text())
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == summary
    # Bullet's section names were recognised: each main group holds a real share of the time
    assert all(summary["group_shares"][g] > 0.02 for g in ("constraint setup", "Dantzig LCP", "collision detection"))
    assert set(summary["successes"]) == set(summary["cpu_s_per_episode"]) == {"shipped", "arm collisions off"}


@pytest.mark.parametrize("argv, message", [
    (["--objects", "0"], "--objects must be 1..100 (the test split), got 0"),
    (["--repeats", "0"], "--repeats must be at least 1, got 0"),
])
def test_bad_arguments_are_one_line_and_exit_2(argv, message, capsys):
    with pytest.raises(SystemExit) as stop:
        profile_physics.main(argv)
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
