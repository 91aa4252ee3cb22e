"""Tests of the TM5-700 arm (multifinger.arm) against independent truths.

Truths used:
* Bullet's own kinematics of the loaded URDF (teleport with ``resetJointState`` and read
  ``getLinkState``): checks that our numpy ``forward_kinematics`` is the model we simulate.
* Techman's nominal *standard DH table* (docs/sources.md, "TM5-700 arm"; transcribed here, not
  taken from arm.py):
  an independent parameterisation of the same arm; its end frame must be our flange frame.
* "At q = 0 the arm points straight up, flange at about (0, -0.235, 0.892) m" (docs/sources.md,
  "TM5-700 arm", which derives it from the DH table).
* The joint table of docs/sources.md, "TM5-700 arm" for limits, velocities and efforts, and the
  link masses.

Tolerances: the URDF writer prints numbers with 6 significant digits (``urdf._f``), so the
loaded joint origins differ from the exact ones by up to ~4e-6 rad (-pi/2 is written -1.5708);
FK vs Bullet is therefore checked to 2e-5 m / 2e-5 rad, far below anything physical.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest
from scipy.spatial.transform import Rotation

from multifinger.arm import HOME_JOINTS_RAD, arm_description, damped_least_squares_ik, forward_kinematics
from multifinger.config import SceneConfig
from multifinger.scene import GraspScene

D2R = math.pi / 180.0

# docs/sources.md, "TM5-700 arm": (limit deg, max velocity deg/s, effort N m) per joint, J1..J6.
NOTES_JOINTS = [(270, 180, 157), (180, 180, 157), (155, 180, 157), (180, 225, 43), (180, 225, 43), (270, 225, 43)]
NOTES_MASSES_KG = (1.0, 4.032, 8.567, 2.273, 1.576, 1.576, 0.65)  # base -> flange
# docs/sources.md, "TM5-700 arm": standard DH (a, alpha, d, theta offset).
NOTES_DH = [
    (0.0, -math.pi / 2, 0.1452, 0.0),
    (0.329, 0.0, 0.0, -math.pi / 2),
    (0.3115, 0.0, 0.0, 0.0),
    (0.0, math.pi / 2, -0.1223, math.pi / 2),
    (0.0, math.pi / 2, 0.106, 0.0),
    (0.0, 0.0, 0.11315, 0.0),
]
NOTES_FLANGE_AT_ZERO_M = np.array([0.0, -0.235, 0.892])

FK_TOL_M = 2e-5
FK_TOL_RAD = 2e-5


def _dh_fk(q: np.ndarray) -> np.ndarray:
    """Standard-DH forward kinematics: T = prod Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    t = np.eye(4)
    for (a, alpha, d, off), qi in zip(NOTES_DH, q):
        th = qi + off
        ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(alpha), math.sin(alpha)
        t = t @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d],
                          [0, 0, 0, 1.0]])
    return t


def _rot_angle(r: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix."""
    return float(Rotation.from_matrix(r).magnitude())


@pytest.fixture(scope="module")
def scene():
    s = GraspScene()
    yield s
    s.close()


def _teleport(scene: GraspScene, q: np.ndarray) -> None:
    for j, v in zip(scene.arm.joint_indices, q):
        pb.resetJointState(scene.robot, j, float(v), 0.0, physicsClientId=scene.client)


def _bullet_frames(scene: GraspScene) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for j in scene.arm.joint_indices:
        st = pb.getLinkState(scene.robot, j, computeForwardKinematics=1, physicsClientId=scene.client)
        out.append((np.array(st[4]), np.array(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)))
    return out


def test_joint_table_of_loaded_urdf_matches_notes(scene) -> None:
    for k, j in enumerate(scene.arm.joint_indices):
        info = pb.getJointInfo(scene.robot, j, physicsClientId=scene.client)
        lim, vel, eff = NOTES_JOINTS[k]
        assert info[2] == pb.JOINT_REVOLUTE, f"J{k + 1} is not revolute"
        assert info[8] == pytest.approx(-lim * D2R, abs=1e-5), f"J{k + 1} lower limit"
        assert info[9] == pytest.approx(lim * D2R, abs=1e-5), f"J{k + 1} upper limit"
        assert info[11] == pytest.approx(vel * D2R, abs=1e-5), f"J{k + 1} max velocity"
        assert info[10] == pytest.approx(eff, abs=1e-6), f"J{k + 1} effort"
        assert np.allclose(info[13], (0.0, 0.0, 1.0)), f"J{k + 1} axis is not local z"
    np.testing.assert_allclose(scene.arm.lower, [-lim * D2R for lim, _, _ in NOTES_JOINTS], atol=1e-5)
    np.testing.assert_allclose(scene.arm.upper, [lim * D2R for lim, _, _ in NOTES_JOINTS], atol=1e-5)


def test_link_masses_match_notes(scene) -> None:
    # Bullet reports mass 0 for a fixed base, so the base mass is read from the description written to the URDF;
    # links 1..6 (the arm joints' child links) from the loaded model.
    links, _, _ = arm_description()
    assert links[0].mass_kg == pytest.approx(NOTES_MASSES_KG[0])
    masses = [pb.getDynamicsInfo(scene.robot, j, physicsClientId=scene.client)[0] for j in scene.arm.joint_indices]
    np.testing.assert_allclose(masses, NOTES_MASSES_KG[1:], atol=1e-6)


def test_flange_at_zero_matches_notes(scene) -> None:
    """At q = 0 the arm points straight up, flange at about (0, -0.235, 0.892) m (2 mm; docs/sources.md)."""
    _teleport(scene, np.zeros(6))
    pos, rot = _bullet_frames(scene)[-1]  # tm5_link6 = flange
    base = np.asarray(scene.config.arm.base_position_m)
    assert np.linalg.norm(pos - base - NOTES_FLANGE_AT_ZERO_M) < 2e-3, f"flange at q=0: {pos - base}"
    # "points straight up": the joint frames climb monotonically (J5 and J6 share a height: the flange
    # offset is horizontal) and no frame leaves the vertical plane x = 0.  Slack: Bullet's link states are
    # float32-rounded (~6e-8 m) and the URDF's 6-digit angles tilt the chain by ~4e-6 rad (3e-6 m here).
    frames = _bullet_frames(scene)
    z = np.array([p[2] for p, _ in frames])
    assert np.all(np.diff(z) > -1e-5) and z[-1] > 0.85, f"joint-frame heights at q=0: {z}"
    assert max(abs(p[0] - base[0]) for p, _ in frames) < 1e-5
    tool, _ = forward_kinematics(np.zeros(6))
    assert np.linalg.norm(tool[:3, 3] - NOTES_FLANGE_AT_ZERO_M) < 2e-3


def test_numpy_fk_matches_bullet_link_states(scene) -> None:
    rng = np.random.default_rng(0)
    base = np.asarray(scene.config.arm.base_position_m)
    for _ in range(25):
        q = rng.uniform(scene.arm.lower, scene.arm.upper)
        _teleport(scene, q)
        tool, frames = forward_kinematics(q)
        for k, (p, r) in enumerate(_bullet_frames(scene)):
            assert np.linalg.norm(frames[k, :3, 3] + base - p) < FK_TOL_M, f"J{k + 1} frame position, q={q}"
            assert _rot_angle(frames[k, :3, :3].T @ r) < FK_TOL_RAD, f"J{k + 1} frame orientation, q={q}"
        # tool (palm-bottom) frame with the arm's tool offset vs Bullet's palm link
        t_tool, _ = forward_kinematics(q, scene.arm.tool_offset)
        p, r = scene.arm.tool_pose()
        assert np.linalg.norm(t_tool[:3, 3] + base - p) < FK_TOL_M
        assert _rot_angle(t_tool[:3, :3].T @ r) < FK_TOL_RAD


def test_numpy_fk_matches_notes_dh_table() -> None:
    """The DH table and the URDF description are two parameterisations of one arm: same flange frame."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 6)
        tool, _ = forward_kinematics(q)
        dh = _dh_fk(q)
        assert np.linalg.norm(tool[:3, 3] - dh[:3, 3]) < 1e-9
        assert _rot_angle(tool[:3, :3].T @ dh[:3, :3]) < 1e-9


def _random_region_targets(cfg: SceneConfig, n: int, seed: int) -> list[tuple[np.ndarray, float]]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        centre, half = ((cfg.pick_centre_m, cfg.pick_half_size_m) if i % 2 == 0
                        else (cfg.target_centre_m, cfg.target_half_size_m))
        xy = np.asarray(centre) + rng.uniform(-half, half, 2)
        out.append((np.array([xy[0], xy[1], rng.uniform(0.11, 0.40)]), float(rng.uniform(-math.pi, math.pi))))
    return out


def test_ik_reaches_pick_and_target_regions_wrist_down(scene) -> None:
    """IK from the home seed: < 1 mm, tool z . (-z_world) > 0.9999, yaw right, within joint limits.

    Checked twice: on our FK and on Bullet's own kinematics after teleporting to the solution.
    """
    for pos, yaw in _random_region_targets(scene.config, 60, seed=2):
        q = scene.arm.solve_ik(pos, yaw, seed=np.array(HOME_JOINTS_RAD))
        assert np.all(q >= scene.arm.lower) and np.all(q <= scene.arm.upper), f"q={q} outside limits"
        t, _ = forward_kinematics(q, scene.arm.tool_offset)
        base = np.asarray(scene.config.arm.base_position_m)
        _teleport(scene, q)
        p_bullet, r_bullet = scene.arm.tool_pose()
        for p, r, name in ((t[:3, 3] + base, t[:3, :3], "numpy FK"), (p_bullet, r_bullet, "Bullet")):
            assert np.linalg.norm(p - pos) < 1e-3, f"{name}: IK error {np.linalg.norm(p - pos):.2e} m at {pos}"
            assert -r[2, 2] > 0.9999, f"{name}: tool z . -z_world = {-r[2, 2]} at {pos}"
            got = math.atan2(r[1, 0], r[0, 0])
            assert abs((got - yaw + math.pi) % (2 * math.pi) - math.pi) < 1e-3, f"{name}: yaw {got} vs {yaw}"


def test_ik_warm_started_chain_follows_a_path(scene) -> None:
    """The scene's usage: each solve warm-started from the previous solution along a straight path."""
    cfg = scene.config
    a = np.array([*cfg.pick_centre_m, 0.35])
    b = np.array([*cfg.target_centre_m, 0.12])
    q = np.array(HOME_JOINTS_RAD)
    for s in np.linspace(0.0, 1.0, 40):
        target = (1 - s) * a + s * b
        q_new = scene.arm.solve_ik(target, 0.5 * s, seed=q)
        assert np.max(np.abs(q_new - q)) < 0.3 or s == 0.0, "IK jumped to another branch along a smooth path"
        t, _ = forward_kinematics(q_new, scene.arm.tool_offset)
        assert np.linalg.norm(t[:3, 3] + np.asarray(cfg.arm.base_position_m) - target) < 1e-3
        q = q_new


def test_dls_ik_respects_limits_when_target_unreachable() -> None:
    """A target 2 m away: the solver stays inside its limits and reports a large residual, never NaN."""
    lower, upper = -np.full(6, 2.0), np.full(6, 2.0)
    target = np.eye(4)
    target[:3, 3] = (2.0, 0.0, 0.5)
    q, err = damped_least_squares_ik(target, np.array(HOME_JOINTS_RAD), np.eye(4), lower, upper)
    assert np.all(np.isfinite(q)) and np.all(q >= lower) and np.all(q <= upper)
    assert err > 0.5


def test_wrist_down_matrix_equals_quaternion():
    from scipy.spatial.transform import Rotation

    from multifinger.arm import wrist_down_matrix, wrist_down_quaternion

    for yaw in (-2.0, 0.0, 0.3, 1.2, 3.1):
        assert np.allclose(wrist_down_matrix(yaw), Rotation.from_quat(wrist_down_quaternion(yaw)).as_matrix(), atol=1e-12)
