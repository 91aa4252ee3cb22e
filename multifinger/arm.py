"""The Techman TM5-700 arm: description from the official kinematics, and its wrist controller.

Joint origins, limits, speeds, efforts and link masses are those of Techman's nominal URDF
(``tm5-700-nominal.urdf``; docs/sources.md, "TM5-700 arm").  The vendor meshes are not used:
each link is a primitive cylinder spanning the link to the next joint, with the link's official
mass.

Control is the paper's (Sec. IV-B): the wrist stays vertical, and a wrist command is a position
``(x, y, h)`` plus a yaw ``phi`` about the vertical.  Joint angles come from a
damped-least-squares IK on the arm's own forward kinematics (6 joints only), warm-started
from the current joints and seeded by a home pose so the elbow stays up.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import pybullet as pb
from scipy.spatial.transform import Rotation

from multifinger.config import ArmConfig
from multifinger.urdf import Joint, Link, Shape

D2R = math.pi / 180.0

# (name, origin xyz m, origin rpy rad, limit rad, max velocity rad/s, effort N m);
# source: docs/sources.md, "TM5-700 arm".
TM5_JOINTS = [
    ("j1", (0.0, 0.0, 0.1452), (0.0, 0.0, 0.0), 270 * D2R, 180 * D2R, 157.0),
    ("j2", (0.0, 0.0, 0.0), (-math.pi / 2, -math.pi / 2, 0.0), 180 * D2R, 180 * D2R, 157.0),
    ("j3", (0.329, 0.0, 0.0), (0.0, 0.0, 0.0), 155 * D2R, 180 * D2R, 157.0),
    ("j4", (0.3115, 0.0, -0.1223), (0.0, 0.0, math.pi / 2), 180 * D2R, 225 * D2R, 43.0),
    ("j5", (0.0, -0.106, 0.0), (math.pi / 2, 0.0, 0.0), 180 * D2R, 225 * D2R, 43.0),
    ("j6", (0.0, -0.11315, 0.0), (math.pi / 2, 0.0, 0.0), 270 * D2R, 225 * D2R, 43.0),
]
TM5_LINK_MASSES_KG = (1.0, 4.032, 8.567, 2.273, 1.576, 1.576, 0.65)  # base -> flange, same source
TM5_LINK_RADII_M = (0.075, 0.065, 0.06, 0.05, 0.045, 0.045, 0.04)  # ours: visual/collision size only

# A home pose with the elbow up and the tool axis pointing down (found by FK; see tests).
HOME_JOINTS_RAD = (-0.32, 0.25, 1.55, -0.23, 1.57, 0.0)


def _cylinder_between(a: np.ndarray, b: np.ndarray, radius: float) -> Shape:
    """A cylinder whose axis runs from point ``a`` to point ``b`` (link frame)."""
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-6:
        return Shape("cylinder", (radius, 2 * radius))
    rot, _ = Rotation.align_vectors([d / length], [[0.0, 0.0, 1.0]])
    with warnings.catch_warnings():  # a vertical axis has a gimbal-locked but valid rpy
        warnings.simplefilter("ignore", UserWarning)
        rpy = tuple(rot.as_euler("xyz"))
    return Shape("cylinder", (radius, length), tuple((a + b) / 2), rpy)


def arm_description(prefix: str = "tm5") -> tuple[list[Link], list[Joint], str]:
    """Links and joints of the arm; returns them with the name of the flange link."""
    names = [f"{prefix}_base"] + [f"{prefix}_link{i}" for i in range(1, 7)]
    links: list[Link] = []
    for i, name in enumerate(names):
        if i < len(TM5_JOINTS):
            nxt = np.array(TM5_JOINTS[i][1])
            shape = _cylinder_between(np.zeros(3), nxt, TM5_LINK_RADII_M[i])
            if np.linalg.norm(nxt) < 1e-6:  # J1 -> J2 share an origin: a shoulder housing along z
                shape = Shape("cylinder", (TM5_LINK_RADII_M[i], 0.12))
        else:  # flange: a short disc along the tool axis
            shape = Shape("cylinder", (TM5_LINK_RADII_M[i], 0.02), (0.0, 0.0, -0.01))
        links.append(Link(name, shape, TM5_LINK_MASSES_KG[i], rgba=(0.85, 0.85, 0.88, 1.0)))
    joints = [
        Joint(jname, "revolute", names[i], names[i + 1], xyz, rpy, (0.0, 0.0, 1.0), -lim, lim, eff, vel)
        for i, (jname, xyz, rpy, lim, vel, eff) in enumerate(TM5_JOINTS)
    ]
    return links, joints, names[-1]


def _rz(q: float) -> np.ndarray:
    c, s = math.cos(q), math.sin(q)
    return np.array([[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


_JOINT_ORIGINS = []
for _name, _xyz, _rpy, *_ in TM5_JOINTS:
    _t = np.eye(4)
    _t[:3, :3] = Rotation.from_euler("xyz", _rpy).as_matrix()
    _t[:3, 3] = _xyz
    _JOINT_ORIGINS.append(_t)


def forward_kinematics(q: np.ndarray, tool_offset: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Tool pose (4×4, arm base frame) and the joint frames (6, 4, 4) for joint angles ``q`` (rad)."""
    t = np.eye(4)
    frames = np.empty((6, 4, 4))
    for i in range(6):
        t = t @ _JOINT_ORIGINS[i] @ _rz(float(q[i]))
        frames[i] = t
    if tool_offset is not None:
        t = t @ tool_offset
    return t, frames


def damped_least_squares_ik(target: np.ndarray, q0: np.ndarray, tool_offset: np.ndarray, lower: np.ndarray,
                            upper: np.ndarray, iterations: int = 50, tol: float = 1e-6,
                            damping: float = 1e-3) -> tuple[np.ndarray, float]:
    """Solve the 6-DOF pose ``target`` (4×4) by damped least squares from ``q0``; returns (q, residual)."""
    q = np.array(q0, dtype=float)
    err = np.inf
    for _ in range(iterations):
        tool, frames = forward_kinematics(q, tool_offset)
        e_pos = target[:3, 3] - tool[:3, 3]
        r = target[:3, :3] @ tool[:3, :3].T  # orientation error; its skew part ~ the rotation vector
        e_rot = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
        e = np.concatenate([e_pos, 0.2 * e_rot])  # 0.2 m per rad weighs orientation like a 20 cm lever
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        z = frames[:, :3, 2]
        p = frames[:, :3, 3]
        jac = np.vstack([np.cross(z, tool[:3, 3] - p).T, 0.2 * z.T])
        dq = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(6), e)
        q = np.clip(q + dq, lower, upper)
    return q, err


def wrist_down_matrix(yaw_rad: float) -> np.ndarray:
    """Rotation matrix of :func:`wrist_down_quaternion`: Rz(yaw) · Rx(π), in closed form."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


def wrist_down_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    """Orientation (x, y, z, w) of a tool frame whose z points down, turned by ``yaw_rad`` about world z."""
    rot = Rotation.from_euler("z", yaw_rad) * Rotation.from_euler("x", math.pi)
    return tuple(rot.as_quat())


@dataclass
class TM5Arm:
    """Wrist controller of a loaded arm: vertical-wrist IK and motor commands (one client)."""

    client: int
    body: int
    joint_indices: list[int]
    tool_link: int
    config: ArmConfig

    def __post_init__(self) -> None:
        info = [pb.getJointInfo(self.body, j, physicsClientId=self.client) for j in self.joint_indices]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])
        self.effort = np.array([i[10] for i in info])
        self.last_ik_error = 0.0
        # tool (palm) frame relative to the last arm link, read from the loaded model
        last = pb.getLinkState(self.body, self.joint_indices[-1], computeForwardKinematics=1,
                               physicsClientId=self.client)
        tool = pb.getLinkState(self.body, self.tool_link, computeForwardKinematics=1, physicsClientId=self.client)
        inv_p, inv_q = pb.invertTransform(last[4], last[5])
        rel_p, rel_q = pb.multiplyTransforms(inv_p, inv_q, tool[4], tool[5])
        self.tool_offset = np.eye(4)
        self.tool_offset[:3, :3] = np.array(pb.getMatrixFromQuaternion(rel_q)).reshape(3, 3)
        self.tool_offset[:3, 3] = rel_p

    def reset_joints(self, q: np.ndarray) -> None:
        """Teleport the arm to joint angles ``q`` (rad) with zero velocity and hold them."""
        for j, v in zip(self.joint_indices, q):
            pb.resetJointState(self.body, j, float(v), 0.0, physicsClientId=self.client)
        self.command_joints(np.asarray(q))

    def command_joints(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Send joint position targets (rad) and optional feed-forward velocities (rad/s) to the servos."""
        qd = np.zeros(6) if qd is None else qd
        pb.setJointMotorControlArray(
            self.body, self.joint_indices, pb.POSITION_CONTROL,
            targetPositions=[float(v) for v in q], targetVelocities=[float(v) for v in qd],
            forces=self.effort.tolist(),
            positionGains=[self.config.joint_position_gain] * 6,
            velocityGains=[self.config.joint_velocity_gain] * 6,
            physicsClientId=self.client,
        )

    def joint_positions(self) -> np.ndarray:
        """Current arm joint angles (rad)."""
        states = pb.getJointStates(self.body, self.joint_indices, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def solve_ik(self, position_m: np.ndarray, yaw_rad: float, seed: np.ndarray | None = None) -> np.ndarray:
        """Joint angles placing the tool frame at ``position_m`` pointing down with ``yaw_rad``."""
        q0 = np.asarray(HOME_JOINTS_RAD if seed is None else seed, dtype=float)
        target = np.eye(4)
        target[:3, :3] = wrist_down_matrix(yaw_rad)
        target[:3, 3] = np.asarray(position_m, dtype=float) - np.asarray(self.config.base_position_m)
        q, err = damped_least_squares_ik(target, q0, self.tool_offset, self.lower, self.upper)
        self.last_ik_error = err
        return q

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (m) and 3×3 rotation of the tool frame."""
        st = pb.getLinkState(self.body, self.tool_link, computeForwardKinematics=1, physicsClientId=self.client)
        return np.array(st[4]), np.array(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
