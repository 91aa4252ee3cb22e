"""Physical validity of the scene (multifinger.scene.GraspScene) against independent truths.

Independent truths used here (none is computed by the code under test):

* object rest: the collision-mesh vertices (``objects.mesh_vertices``) placed with the object's
  Bullet pose; the table top is the plane z = 0;
* free finger: the bending polygon derived by hand.  Bend joints sit at every second segment origin
  (k = 0, 2, 4, 6, 8) and each turns by the command f, side joints hold 0, so the bend-joint points
  are the vertices of a regular polygon with sides 2*l (l = segment length) and exterior angle f:
  they lie on a circle of radius R = (2 l) / (2 sin(f/2)); the side-joint points are the chord
  midpoints, on the concentric circle of radius R cos(f/2).  The discrete curvature of Eq. 1
  (np.gradient, central differences) on those ideal points is computed here with our own numpy
  code, and compared both to the simulation and to 1/R;
* depth image: a vertical ray cast by hand through the object's mesh triangles;
* determinism: the same episode run in another scene / alone / after other episodes.

Numerical facts measured while writing these tests (PyBullet 3.2.7) that set tolerances:

* ``getLinkState`` positions are float32-rounded (e.g. 0.1452 reads 0.1451999992), so the segment
  points carry ~3e-8 m of noise; on a planar free finger that gives |tau| ~ 1e-3 1/m at the interior
  points and (see ``test_free_finger_torsion_is_zero_at_every_point``) a blow-up where kappa ~ 0;
* a servo-held free finger reaches its reference to ~1e-15 rad, so kappa matches the ideal polygon
  to ~1e-5 relative.

Run the slow checks with ``pytest -m slow tests/test_scene.py``.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from multifinger import objects
from multifinger.bench import grasp_pose
from multifinger.scene import GraspScene, PhysicsDivergenceError

FREE_COMMANDS = (0.1, 0.2, 0.3, -0.1, -0.2)
CONTACT_OBJECTS = (300, 450, 550, 900)
INTERIOR_KAPPA = slice(2, -2)  # kappa at points >= 2 from either end uses only central differences
INTERIOR_TAU = slice(3, -3)  # tau needs a third derivative: >= 3 from either end
BULLET_SPEED_CLAMP_RADPS = 100.0  # btMultiBody::m_maxCoordinateVelocity default (measured: 500 rad/s reads 100)


@pytest.fixture(scope="module")
def scene():
    s = GraspScene()
    yield s
    s.close()


# ---------------------------------------------------------------------------------------------- helpers
def _world_vertices(scene: GraspScene) -> np.ndarray:
    st = scene.object_state()
    rot = np.array(pb.getMatrixFromQuaternion(st.orientation_xyzw)).reshape(3, 3)
    return objects.mesh_vertices(scene.object_entry) @ rot.T + st.position_m


def _rotation_deg(q1: np.ndarray, q2: np.ndarray) -> float:
    return math.degrees(2.0 * math.acos(min(1.0, abs(float(np.dot(q1, q2))))))


def _settle_report(scene: GraspScene, entry: objects.ObjectEntry) -> tuple[float, float, float]:
    """(lowest vertex z after reset (m), drift over a further 1 s (m), rotation over it (deg))."""
    st = scene.reset(entry, seed=entry.object_id)
    low = float(_world_vertices(scene)[:, 2].min())
    scene.advance(1.0)
    st2 = scene.object_state()
    return low, float(np.linalg.norm(st2.position_m - st.position_m)), _rotation_deg(st.orientation_xyzw,
                                                                                    st2.orientation_xyzw)


def _check_settled(scene: GraspScene, entry: objects.ObjectEntry) -> None:
    low, drift, rot = _settle_report(scene, entry)
    assert -0.002 <= low <= 0.003, f"object {entry.object_id}: lowest mesh vertex at z = {low * 1000:.2f} mm"
    assert drift < 0.002 and rot < 2.0, (
        f"object {entry.object_id} still moving after reset: drifts {drift * 1000:.2f} mm and turns {rot:.2f} deg "
        f"over the next 1 s (settle_time_s = {scene.config.settle_time_s} s)")


def _eq1_kappa(points: np.ndarray) -> np.ndarray:
    """Eq. 1 with np.gradient, written out independently of multifinger.geometry."""
    v = np.gradient(points, axis=0)
    a = np.gradient(v, axis=0)
    return np.linalg.norm(np.cross(v, a), axis=1) / np.linalg.norm(v, axis=1) ** 3


def _ideal_finger(f: float, seg_len: float, n: int) -> np.ndarray:
    """Segment origins of the ideal free finger, in its bending plane (x inwards, y down), shape (n, 3)."""
    pts = [np.zeros(3)]
    theta = 0.0
    for k in range(n - 1):
        if k % 2 == 0:  # bend joint at segment origin k turns the rest of the chain by f
            theta += f
        pts.append(pts[-1] + seg_len * np.array([math.sin(theta), math.cos(theta), 0.0]))
    return np.array(pts)


def _circle_centre(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Centre of the circle through three 3-D points."""
    ab, ac = b - a, c - a
    n = np.cross(ab, ac)
    return a + (np.dot(ac, ac) * np.cross(n, ab) + np.dot(ab, ab) * np.cross(ac, n)) / (2.0 * np.dot(n, n))


def _robot_contacts(scene: GraspScene) -> int:
    c = scene.client
    return (len(pb.getContactPoints(scene.robot, scene.object_body, physicsClientId=c))
            + len(pb.getContactPoints(scene.robot, scene.table, physicsClientId=c)))


def _close_free(scene: GraspScene, f: float) -> float | None:
    """Reset (wrist at the 0.35 m capture pose, fingers far above the object), close every finger to ``f``
    and simulate 1 s; returns the time (s) at which all bend joints first came within 0.01 rad of ``f``."""
    scene.reset(300, seed=0)
    scene.command_fingers([f] * 4)
    t_reach = None
    for k in range(int(round(1.0 / scene.dt))):
        scene.step(1)
        bend, _ = scene.gripper.joint_angles()
        if t_reach is None and np.all(np.abs(bend - f) < 0.01):
            t_reach = (k + 1) * scene.dt
    return t_reach


# ---------------------------------------------------------------------------------------------- settling
def _fast_settle_entries() -> list[objects.ObjectEntry]:
    return objects.load_split("train")[::20] + objects.load_split("test")[::20]  # 5 + 5, a fixed spread


@pytest.mark.parametrize("entry", _fast_settle_entries(), ids=lambda e: f"obj{e.object_id:03d}")
def test_object_rests_on_table_after_reset(scene, entry) -> None:
    _check_settled(scene, entry)


@pytest.mark.slow
@pytest.mark.parametrize("entry", objects.load_split("train") + objects.load_split("test"),
                         ids=lambda e: f"{e.split}{e.object_id:03d}")
def test_every_object_rests_on_table_after_reset(scene, entry) -> None:
    _check_settled(scene, entry)


# ---------------------------------------------------------------------------------------------- free finger
@pytest.mark.parametrize("f", FREE_COMMANDS)
def test_free_finger_is_the_bending_polygon(scene, f: float) -> None:
    cfg = scene.config.gripper
    ell, n = cfg.segment_length_m, cfg.segments_per_finger
    t_reach = _close_free(scene, f)
    assert _robot_contacts(scene) == 0, "the 'free' finger touches something"
    assert t_reach is not None and t_reach < 1.0, f"bend joints did not reach {f} within 0.01 rad in 1 s"
    bend, side = scene.gripper.joint_angles()
    np.testing.assert_allclose(bend, f, atol=1e-6)
    np.testing.assert_allclose(side, 0.0, atol=1e-6)

    # geometry: bend-joint points on a circle of radius R, side-joint points on radius R cos(f/2)
    big_r = (2 * ell) / (2 * math.sin(abs(f) / 2))
    pts = scene.segment_points()
    for finger in range(4):
        p = pts[finger]
        centre = _circle_centre(p[0], p[4], p[8])
        d = np.linalg.norm(p - centre, axis=1)
        np.testing.assert_allclose(d[0::2], big_r, atol=2e-6, err_msg=f"finger {finger}: bend points off circle R")
        np.testing.assert_allclose(d[1::2], big_r * math.cos(f / 2), atol=2e-6,
                                   err_msg=f"finger {finger}: side points off circle R cos(f/2)")

    # curvature: the sim against the ideal polygon's discrete kappa, and that against 1/R
    ideal = _eq1_kappa(_ideal_finger(f, ell, n))[INTERIOR_KAPPA]
    assert abs(ideal.mean() * big_r - 1.0) < 0.10, "discrete kappa of the ideal polygon is not ~1/R"
    kappa, _ = scene.curvature_torsion()
    for finger in range(4):
        k_in = kappa[finger, INTERIOR_KAPPA]
        np.testing.assert_allclose(k_in, ideal, rtol=1e-3, err_msg=f"finger {finger}: kappa vs ideal polygon")
        assert np.max(np.abs(k_in / k_in.mean() - 1.0)) < 0.05, f"finger {finger}: kappa not near-constant {k_in}"
        assert abs(k_in.mean() * big_r - 1.0) < 0.10, f"finger {finger}: mean kappa {k_in.mean()} vs 1/R {1 / big_r}"
    # the same polygon with our own Eq. 1 on the simulated points (catches a wrong point order / layout)
    np.testing.assert_allclose(_eq1_kappa(pts[0])[INTERIOR_KAPPA], ideal, rtol=1e-3)


@pytest.mark.parametrize("f", FREE_COMMANDS)
def test_free_finger_torsion_is_zero_in_the_interior(scene, f: float) -> None:
    """A planar finger has zero torsion; at the points with pure central differences the float32 noise
    of Bullet's link positions leaves |tau| ~ 1e-3 1/m, against kappa ~ 5-16 1/m."""
    _close_free(scene, f)
    _, tau = scene.curvature_torsion()
    assert np.max(np.abs(tau[:, INTERIOR_TAU])) < 0.05, f"interior torsion of a free finger: {tau[:, INTERIOR_TAU]}"


@pytest.mark.parametrize("f", (0.0,) + FREE_COMMANDS)
def test_free_finger_torsion_is_zero_at_every_point(scene, f: float) -> None:
    """What the agent observes: every point of a free (planar) finger should report tau ~ 0.

    Known failure (core bug, reported): the first three segment origins are collinear (p0 -> p1 -> p2
    has only a side joint between), so kappa[0] = 0 exactly in theory; Bullet's float32 link positions
    make |v x a| ~ 1e-6 there, just above geometry.DEGENERACY_RTOL = 1e-9, and Eq. 2 divides noise by
    it: tau[0] ~ -1e6 1/m.  A straight finger (f = 0) reads tau up to ~100 1/m the same way.
    """
    if f == 0.0:
        scene.reset(300, seed=0)
        scene.advance(0.5)
    else:
        _close_free(scene, f)
    _, tau = scene.curvature_torsion()
    assert np.max(np.abs(tau)) < 1.0, f"free finger (F = {f}) torsion per point:\n{np.array2string(tau, precision=3)}"


def test_a_faster_servo_clamp_closes_a_free_finger_sooner_and_to_the_same_pose(scene) -> None:
    """The servo speed setting (docs/results/servo-speed.md) changes how fast a free finger closes, not where it
    ends: at 3 rad/s the bend joints reach F = 0.3 sooner than at the shipped 1 rad/s, and both end on F exactly."""
    t_shipped = _close_free(scene, 0.3)
    bend_shipped, _ = scene.gripper.joint_angles()
    cfg = scene.config
    fast = GraspScene(dataclasses.replace(cfg, gripper=dataclasses.replace(cfg.gripper, joint_speed_radps=3.0)))
    try:
        t_fast = _close_free(fast, 0.3)
        bend, side = fast.gripper.joint_angles()
        assert _robot_contacts(fast) == 0
    finally:
        fast.close()
    assert t_shipped is not None and t_fast is not None and t_fast < 0.6 * t_shipped, (t_fast, t_shipped)
    np.testing.assert_allclose(bend, 0.3, atol=1e-6)
    np.testing.assert_allclose(bend, bend_shipped, atol=1e-6)
    np.testing.assert_allclose(side, 0.0, atol=1e-6)


# ---------------------------------------------------------------------------------------------- compliance
def _tip_load(scene: GraspScene, load_ratio: float, axis: str, hold_s: float = 0.5) -> dict:
    """Straight free finger 0; push its tip with a constant horizontal force for ``hold_s``.

    ``axis`` "bend": radial (outwards), loading the bend joints; "side": tangential, loading the side joints.
    The force is sized so that the static load torque on the most-loaded joint of that kind (statics,
    |r x F| with r from the joint to the tip centre on the straight finger) is ``load_ratio`` times its limit.
    """
    cfg = scene.config.gripper
    scene.reset(300, seed=0)
    scene.advance(0.3)
    c = scene.client
    pts = scene.segment_points()[0]
    tip_link = int(scene.gripper.tip_links[0])
    tip = scene.tip_positions()[0]
    radial = pts[0] - scene.wrist_pose()[0]
    radial[2] = 0.0
    radial /= np.linalg.norm(radial)
    if axis == "bend":
        direction, joints, k0, limit = radial, scene.gripper.bend_joints[0], 0, cfg.bend_torque_limit_nm
    else:
        direction, joints, k0, limit = np.cross([0.0, 0.0, 1.0], radial), scene.gripper.side_joints[0], 1, cfg.side_torque_limit_nm
    lever = float(np.linalg.norm(tip - pts[k0]))
    force = load_ratio * limit / lever
    for _ in range(int(round(hold_s / scene.dt))):
        pb.applyExternalForce(scene.robot, tip_link, (force * direction).tolist(), scene.tip_positions()[0].tolist(),
                              pb.WORLD_FRAME, physicsClientId=c)
        scene.step(1)
    st = pb.getJointStates(scene.robot, [int(j) for j in joints], physicsClientId=c)
    return dict(q=np.array([x[0] for x in st]), torque=np.array([x[3] for x in st]), load=load_ratio * limit,
                limit=limit, force=force)


@pytest.mark.parametrize("axis", ["bend", "side"])
def test_servo_holds_rigidly_below_its_torque_limit(scene, axis: str) -> None:
    """Load at 0.7x the limit: no deflection, and the servo's torque equals the static load torque."""
    r = _tip_load(scene, 0.7, axis)
    assert np.max(np.abs(r["q"])) < 1e-6, f"{axis} joints moved under a sub-limit load: {r['q']}"
    assert abs(abs(r["torque"][0]) - r["load"]) < 0.02 * r["limit"], (
        f"{axis} servo torque {r['torque'][0]:.4f} N m vs static load {r['load']:.4f} N m")


@pytest.mark.parametrize("axis", ["bend", "side"])
def test_servo_yields_above_its_torque_limit(scene, axis: str) -> None:
    """Load at 1.5x the limit: the most-loaded joint must yield (the compliance model of docs/physics.md).

    Known failure for the bend joints (reported): at the 0.15 N m limit a 1.5x static tip load (2.4 N; up to
    10 N tried) leaves every bend joint at 0 while Bullet reports a servo torque *below* the limit (~0.095 N m),
    i.e. something other than the servo carries the excess; with bend limits <= 0.08 N m the same load ratio
    yields as designed, and the 0.04 N m side joints yield here.
    """
    r = _tip_load(scene, 1.5, axis)
    assert abs(r["q"][0]) > 0.05, (
        f"{axis} joint held {r['q'][0]:.2e} rad under {r['force']:.2f} N at the tip (load {r['load']:.3f} N m = 1.5x "
        f"the {r['limit']} N m limit); servo torque read {r['torque'][0]:.4f} N m")


# ---------------------------------------------------------------------------------------------- contact
@pytest.fixture(scope="module")
def grasps(scene):
    """bench.grasp_pose (descend, close F = 0.2, 1 s), then hold 0.5 s, sampling every step: a finger in
    contact keeps chattering (joint speeds ~0.5 rad/s RMS), so instantaneous values are noisy."""
    out = {}
    for oid in CONTACT_OBJECTS:
        grasp_pose(scene, oid, seed=oid)
        side, bend, tau, kappa, contacts = [], [], [], [], []
        for _ in range(int(round(0.5 / scene.dt))):
            scene.step(1)
            b, sd = scene.gripper.joint_angles()
            k, t = scene.curvature_torsion()
            side.append(sd), bend.append(b), kappa.append(k), tau.append(t)
            contacts.append(len(pb.getContactPoints(scene.robot, scene.object_body, physicsClientId=scene.client)))
        out[oid] = dict(side=np.array(side), bend=np.array(bend), kappa=np.array(kappa), tau=np.array(tau),
                        contacts=np.array(contacts), command=scene.gripper.commands.copy())
    return out


@pytest.mark.parametrize("oid", CONTACT_OBJECTS)
def test_closing_on_object_deflects_side_joints_and_blocks_bending(grasps, oid: int) -> None:
    g = grasps[oid]
    # contact may flicker for single steps (servo chatter in contact, docs/physics.md), but the grip holds
    assert np.mean(g["contacts"] > 0) >= 0.9, f"object {oid}: the closed gripper does not keep touching it"
    max_side = np.max(np.abs(g["side"]), axis=(0, 2))  # per finger, over the hold
    # a free finger keeps its side joints at 0 within 1e-6 rad (test above); in contact they must move by
    # four orders more. (0.01 rad: object 300 measured 0.0198 after a last-bit change of the IK target.)
    assert np.max(max_side) > 0.01, f"object {oid}: side joints did not yield, max |side| per finger {max_side}"
    # torsion appears only under load: compare with the free finger's interior noise (~1e-3 1/m)
    assert np.max(np.abs(g["tau"][:, :, INTERIOR_TAU])) > 0.5, f"object {oid}: no torsion in contact"
    shortfall = g["command"][:, None] - g["bend"].mean(axis=0)  # > 0: held below its command by the object
    assert np.max(shortfall) > 0.05, f"object {oid}: no bend joint blocked; command - mean angle = {shortfall}"


def test_contact_changes_curvature_from_the_free_value(grasps, scene) -> None:
    ell = scene.config.gripper.segment_length_m
    ideal = _eq1_kappa(_ideal_finger(0.2, ell, scene.config.gripper.segments_per_finger))
    dev = [np.max(np.abs(g["kappa"].mean(axis=0)[:, INTERIOR_KAPPA] - ideal[INTERIOR_KAPPA])) for g in grasps.values()]
    assert max(dev) > 1.0, f"kappa in contact never departs from the free finger's: {dev}"


# ---------------------------------------------------------------------------------------------- robustness
def _joint_ids(scene: GraspScene) -> list[int]:
    return list(range(pb.getNumJoints(scene.robot, physicsClientId=scene.client)))


def _explicit_state_check(scene: GraspScene, ids: list[int], where: str) -> np.ndarray:
    """Finite state, bounded arm and object speeds; returns the joint speeds (rad/s)."""
    c = scene.client
    st = pb.getJointStates(scene.robot, ids, physicsClientId=c)
    q = np.array([s[0] for s in st])
    qd = np.array([s[1] for s in st])
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd)), f"non-finite joint state {where}"
    arm_qd = qd[scene.arm.joint_indices]
    assert np.max(np.abs(arm_qd)) < 10.0, f"runaway arm joint speed {arm_qd} {where}"
    p, o = pb.getBasePositionAndOrientation(scene.object_body, physicsClientId=c)
    v, w = pb.getBaseVelocity(scene.object_body, physicsClientId=c)
    assert np.all(np.isfinite(p + o + v + w)), f"non-finite object state {where}"
    assert np.linalg.norm(v) < 5.0 and np.linalg.norm(w) < 200.0, f"runaway object velocity {v}, {w} {where}"
    pts = scene.segment_points()
    kappa, tau = scene.curvature_torsion()
    assert np.all(np.isfinite(pts)) and np.all(np.isfinite(kappa)) and np.all(np.isfinite(tau)), where
    return np.abs(qd)


def _random_sequences(scene: GraspScene, n_sequences: int, object_ids, seed: int, per_reset: int = 10,
                      commands_per_sequence: int = 5, hold_s: float = 0.1) -> dict:
    """Random wrist/finger command sequences; every physics step checked by the scene and explicitly.

    Joint speeds: Bullet clamps every multibody joint speed to 100 rad/s (btMultiBody maxCoordinateVelocity),
    so a runaway shows up as a joint *at* the clamp.  A joint at the clamp on two consecutive steps is a
    runaway (fail); isolated one-step hits (an impulsive contact flick, clipped by Bullet) are counted and
    must stay below 1 per 10,000 steps.
    """
    rng = np.random.default_rng(seed)
    ids = _joint_ids(scene)
    names = [pb.getJointInfo(scene.robot, j, physicsClientId=scene.client)[1].decode() for j in ids]
    cfg = scene.config.gripper
    hold = int(round(hold_s / scene.dt))
    stats = {"steps": 0, "vmax": 0.0, "clamp_hits": []}
    centre = None
    for i in range(n_sequences):
        if i % per_reset == 0:
            oid = int(object_ids[(i // per_reset) % len(object_ids)])
            centre = scene.reset(oid, seed=int(rng.integers(1 << 31))).centre_m
        clamped_before = np.zeros(len(ids), dtype=bool)
        for k in range(commands_per_sequence):
            x, y = centre[:2] + rng.uniform(-0.05, 0.05, 2)
            h, yaw = rng.uniform(0.05, 0.35), rng.uniform(-math.pi, math.pi)
            f = rng.uniform(cfg.command_min_rad, cfg.command_max_rad, 4)
            scene.command_wrist(x, y, h, yaw)
            scene.command_fingers(f)
            where = (f"(object {oid}, sequence {i}, command {k}: wrist {x:.3f}, {y:.3f}, {h:.3f}, {yaw:.2f}; "
                     f"F {np.round(f, 3)})")
            for _ in range(hold):
                try:
                    scene.advance(scene.dt)  # one step + the scene's own divergence check
                except PhysicsDivergenceError as exc:
                    raise AssertionError(f"{exc} {where}") from exc
                speed = _explicit_state_check(scene, ids, where)
                stats["steps"] += 1
                stats["vmax"] = max(stats["vmax"], float(speed.max()))
                clamped = speed >= BULLET_SPEED_CLAMP_RADPS - 0.5
                both = clamped & clamped_before
                assert not np.any(both), (f"runaway: {[names[j] for j in np.where(both)[0]]} at Bullet's "
                                          f"{BULLET_SPEED_CLAMP_RADPS} rad/s clamp on consecutive steps {where}")
                stats["clamp_hits"] += [f"{names[j]} {where}" for j in np.where(clamped)[0]]
                clamped_before = clamped
    assert len(stats["clamp_hits"]) <= stats["steps"] / 10_000, (
        f"{len(stats['clamp_hits'])} one-step joint-speed clamp hits in {stats['steps']} steps: {stats['clamp_hits']}")
    return stats


def test_divergence_check_catches_a_runaway_joint(scene) -> None:
    """A finger joint kicked to 500 rad/s must be seen by the scene's divergence check.  Bullet clamps
    joint speeds to 100 rad/s by default, below our 200 rad/s bound; the scene lifts that clamp."""
    scene.reset(300, seed=0)
    j = int(scene.gripper.segment_links[0, -1])
    c = scene.client
    pb.setJointMotorControl2(scene.robot, j, pb.VELOCITY_CONTROL, force=0.0, physicsClientId=c)
    pb.resetJointState(scene.robot, j, 0.0, 500.0, physicsClientId=c)
    pb.stepSimulation(physicsClientId=c)
    speed = pb.getJointState(scene.robot, j, physicsClientId=c)[1]
    try:
        assert speed > scene.config.max_joint_speed_radps, f"the joint was clamped to {speed} rad/s"
        with pytest.raises(PhysicsDivergenceError):
            scene.advance(0.0)  # check only
    finally:
        scene.reset(300, seed=0)  # re-sends every servo command


def test_random_command_sequences_stay_finite_fast(scene) -> None:
    _random_sequences(scene, 50, CONTACT_OBJECTS, seed=123)


@pytest.mark.slow
def test_random_command_sequences_stay_finite_1000(scene) -> None:
    ids = [e.object_id for e in objects.load_split("test")[::10]] + [e.object_id for e in objects.load_split("train")[::10]]
    stats = _random_sequences(scene, 1000, ids, seed=2024)
    print(f"\n1000 random sequences: {stats['steps']} steps, max joint speed {stats['vmax']:.1f} rad/s, "
          f"{len(stats['clamp_hits'])} one-step clamp hit(s): {stats['clamp_hits']}")


# ---------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("bad, needle", [
    ([float("nan"), 0.0, 0.0, 0.0], "nan"),
    ([0.0, float("inf"), 0.0, 0.0], "inf"),
    ([0.0, 0.0, -float("inf"), 0.0], "-inf"),
    ([0.0, 0.0, 0.0, 0.45], "0.45"),
    ([-0.41, 0.0, 0.0, 0.0], "-0.41"),
    ([0.1, 0.1, 0.1], "(3,)"),
    ([[0.1] * 4], "(1, 4)"),
    (0.1, "()"),
])
def test_bad_finger_commands_raise_naming_the_value(scene, bad, needle: str) -> None:
    before = scene.gripper.commands.copy()
    with pytest.raises(ValueError) as exc:
        scene.command_fingers(bad)
    assert needle in str(exc.value), f"message does not name {needle!r}: {exc.value}"
    np.testing.assert_array_equal(scene.gripper.commands, before)


def test_non_numeric_finger_command_raises_value_error(scene) -> None:
    with pytest.raises(ValueError, match="abc"):
        scene.command_fingers(["abc", 0.0, 0.0, 0.0])


@pytest.mark.parametrize("cmd, needle", [
    ((float("nan"), -0.15, 0.2, 0.0), "nan"),
    ((0.45, -0.15, float("inf"), 0.0), "inf"),
    ((0.45, -0.15, 0.2, float("nan")), "nan"),
    ((0.9, 0.0, 0.2, 0.0), "0.9"),  # 0.9 m from the base: out of reach
    ((0.05, 0.05, 0.2, 0.0), "0.05"),  # inside the base column
    ((0.45, -0.15, 0.7, 0.0), "0.7"),  # too high
    ((0.45, -0.15, -0.01, 0.0), "-0.01"),  # below the table
])
def test_bad_wrist_commands_raise_naming_the_value(scene, cmd, needle: str) -> None:
    before = scene._wrist_target.copy()
    with pytest.raises(ValueError) as exc:
        scene.command_wrist(*cmd)
    assert needle in str(exc.value), f"message does not name {needle!r}: {exc.value}"
    np.testing.assert_array_equal(scene._wrist_target, before)


@pytest.mark.parametrize("oid", [999, 1000, -1, 123456])
def test_unknown_object_id_raises_naming_it(scene, oid: int) -> None:
    with pytest.raises(ValueError, match=re.escape(str(oid))):
        scene.reset(oid, seed=0)


@pytest.mark.parametrize("duration", [float("nan"), float("inf"), -0.1])
def test_bad_advance_duration_raises(scene, duration: float) -> None:
    with pytest.raises(ValueError, match="duration_s"):
        scene.advance(duration)


# ---------------------------------------------------------------------------------------------- isolation
def _episode_commands(seed: int, n: int = 5) -> list:
    r = np.random.default_rng(seed)
    return [(r.uniform(-0.03, 0.03, 2), r.uniform(0.10, 0.25), r.uniform(-1.0, 1.0), r.uniform(-0.4, 0.4, 4))
            for _ in range(n)]


def _snapshot(scene: GraspScene) -> np.ndarray:
    st = pb.getJointStates(scene.robot, _joint_ids(scene), physicsClientId=scene.client)
    o = scene.object_state()
    v, w = pb.getBaseVelocity(scene.object_body, physicsClientId=scene.client)
    return np.concatenate([[s[0] for s in st], [s[1] for s in st], o.position_m, o.orientation_xyzw, v, w,
                           scene.segment_points().ravel()])


def _episode(scene: GraspScene, oid: int, seed: int, cmds, between=None) -> np.ndarray:
    """Reset, play ``cmds`` (each held 0.3 s); snapshot every 0.1 s; call ``between()`` after each 0.1 s."""
    c = scene.reset(oid, seed=seed).centre_m
    traj = [_snapshot(scene)]
    for dxy, h, yaw, f in cmds:
        scene.command_wrist(c[0] + dxy[0], c[1] + dxy[1], h, yaw)
        scene.command_fingers(f)
        for _ in range(3):
            scene.advance(0.1)
            if between is not None:
                between()
            traj.append(_snapshot(scene))
    return np.array(traj)


@pytest.fixture(scope="module")
def two_scenes():
    a, b = GraspScene(), GraspScene()
    yield a, b
    a.close()
    b.close()


def test_stepping_one_scene_leaves_the_other_unchanged(two_scenes) -> None:
    a, b = two_scenes
    a.reset(450, seed=3)
    b.reset(300, seed=4)
    before = _snapshot(b)
    before_time = b.sim_time_s
    c = a.object_state().centre_m
    a.command_wrist(c[0], c[1], 0.15, 0.5)
    a.command_fingers([0.3, -0.2, 0.1, 0.4])
    a.advance(1.0)
    np.testing.assert_array_equal(_snapshot(b), before)
    assert b.sim_time_s == before_time  # b's clock: its own settle only
    assert a.gripper.commands.tolist() != b.gripper.commands.tolist()


def test_interleaved_scenes_are_bit_identical_to_running_alone(two_scenes) -> None:
    a, b = two_scenes
    cmds_1, cmds_2 = _episode_commands(1), _episode_commands(2)
    alone = _episode(a, 300, 1, cmds_1)

    # b plays episode 1 while a plays a different episode, one 0.1 s period of a after each period of b
    a_state = {"k": 0}
    a_centre = a.reset(450, seed=2).centre_m

    def step_a() -> None:
        k = a_state["k"]
        if k % 3 == 0 and k // 3 < len(cmds_2):
            dxy, h, yaw, f = cmds_2[k // 3]
            a.command_wrist(a_centre[0] + dxy[0], a_centre[1] + dxy[1], h, yaw)
            a.command_fingers(f)
        a.advance(0.1)
        a_state["k"] = k + 1

    interleaved = _episode(b, 300, 1, cmds_1, between=step_a)
    assert a_state["k"] == 3 * len(cmds_1)
    np.testing.assert_array_equal(interleaved, alone)


def test_reset_reproduces_an_episode_after_other_episodes(two_scenes) -> None:
    a, _ = two_scenes
    cmds_1, cmds_2 = _episode_commands(5), _episode_commands(6)
    first = _episode(a, 550, 11, cmds_1)
    other = _episode(a, 900, 12, cmds_2)
    again = _episode(a, 550, 11, cmds_1)
    np.testing.assert_array_equal(again, first)
    assert not np.array_equal(other[:, :6], first[:, :6])
    # a different seed gives a different drop pose
    s1 = a.reset(550, seed=11).position_m
    s2 = a.reset(550, seed=13).position_m
    assert np.linalg.norm(s1 - s2) > 1e-3


# ---------------------------------------------------------------------------------------------- camera
def _mesh_triangles_world(scene: GraspScene) -> np.ndarray:
    """Triangles (T, 3, 3) of the object's mesh in world coordinates, parsed here from the .obj file."""
    entry = scene.object_entry
    text = Path(entry.urdf_path).read_text()
    files = sorted(set(re.findall(r'filename="([^"]+)"', text)))
    assert len(files) == 1, f"object {entry.object_id}: expected one mesh file, got {files}"
    faces = []
    for line in (Path(entry.urdf_path).parent / files[0]).read_text().splitlines():
        if line.startswith("f "):
            idx = [int(tok.split("/")[0]) - 1 for tok in line.split()[1:]]
            faces += [(idx[0], idx[i], idx[i + 1]) for i in range(1, len(idx) - 1)]  # fan-triangulate
    return _world_vertices(scene)[np.array(faces)]


def _surface_height_below(tris: np.ndarray, x: float, y: float) -> float:
    """Highest intersection of the vertical line through (x, y) with the triangles; 0 (table) if none."""
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    v0, v1 = (b - a)[:, :2], (c - a)[:, :2]
    v2 = np.array([x, y]) - a[:, :2]
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    ok = np.abs(det) > 1e-14
    det = np.where(ok, det, 1.0)
    s = (v2[:, 0] * v1[:, 1] - v2[:, 1] * v1[:, 0]) / det
    t = (v0[:, 0] * v2[:, 1] - v0[:, 1] * v2[:, 0]) / det
    inside = ok & (s >= 0) & (t >= 0) & (s + t <= 1)
    z = a[:, 2] + s * (b - a)[:, 2] + t * (c - a)[:, 2]
    return float(max(0.0, z[inside].max())) if np.any(inside) else 0.0


@pytest.mark.parametrize("oid", (300, 900))
def test_capture_centre_depth_is_camera_height_minus_surface(scene, oid: int) -> None:
    st = scene.reset(oid, seed=oid)
    k = scene.config.camera
    u, v = int(round(k.cx_px)), int(round(k.cy_px))
    c = st.centre_m
    for x, y in ((c[0], c[1]), (c[0], c[1] + 0.15 if c[1] < -0.15 else c[1] - 0.15)):  # over the object; table
        assert scene.move_wrist(x, y, scene.config.capture_height_m, 0.0)
        frame = scene.capture()
        cam, _ = scene.wrist_pose()
        surface = _surface_height_below(_mesh_triangles_world(scene), cam[0], cam[1])
        depth = float(frame.depth_m[v, u])
        assert depth == pytest.approx(cam[2] - surface, abs=1.5e-3), (
            f"object {oid}: centre depth {depth:.4f} m, camera at z = {cam[2]:.4f}, surface below at {surface:.4f}")
    assert surface == 0.0  # the second view sees the bare table


def test_palm_frame_segment_points_match_bullet_link_frames(scene) -> None:
    """The double-precision finger kinematics used for κ/τ agree with Bullet's own link frames."""
    scene.reset(450, seed=1)
    scene.command_fingers([0.25, -0.1, 0.3, 0.05])
    scene.advance(0.6)
    local = scene.gripper.segment_points_palm()
    pos, rot = scene.arm.tool_pose()
    bullet_local = (scene.segment_points() - pos) @ rot
    np.testing.assert_allclose(local, bullet_local, atol=5e-7)


def test_contact_settings_reach_every_finger_link(scene) -> None:
    """The gripper's contact settings are what Bullet reports for every segment, tip and the palm: by default point
    contacts (spinning friction 0) that are rigid (Bullet's -1 for no contact spring); set, the given values."""
    def dynamics(s: GraspScene) -> np.ndarray:
        g = s.gripper
        links = [int(i) for i in g.segment_links.reshape(-1)] + [int(i) for i in g.tip_links] + [g.palm_link]
        info = [pb.getDynamicsInfo(s.robot, link, physicsClientId=s.client) for link in links]
        return np.array([(d[1], d[7], d[8], d[9]) for d in info])  # lateral, spinning friction, damping, stiffness

    shipped = dynamics(scene)
    assert len(shipped) == 4 * (scene.config.gripper.segments_per_finger + 1) + 1
    np.testing.assert_array_equal(shipped, [[0.8, 0.0, -1.0, -1.0]] * len(shipped))
    cfg = scene.config
    soft = GraspScene(dataclasses.replace(cfg, gripper=dataclasses.replace(
        cfg.gripper, spinning_friction_m=0.004, contact_stiffness_npm=2000.0, contact_damping_nspm=30.0)))
    try:
        np.testing.assert_allclose(dynamics(soft), [[0.8, 0.004, 30.0, 2000.0]] * len(shipped))
    finally:
        soft.close()
