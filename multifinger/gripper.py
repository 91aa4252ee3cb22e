"""The four-finger soft gripper: description generated from :class:`GripperConfig`, and its controller.

Geometry (paper Sec. III-A, Fig. 3): a cubical palm on the flange; one finger at each of its four
lower vertices, symmetric about the tool axis.  Each finger is a chain of ten box segments and a
spherical tip.  With ``alternating_axes`` (SoMo's layout; docs/sources.md, "Soft finger model")
the joints alternate between a *bending* axis (closes the finger towards the tool axis) and a
*side* axis (twists the finger sideways), starting with a bending joint at the root: five of each
per finger.

Palm frame (the tool frame): origin at the centre of the palm's lower face, z along the fingers
(pointing down when the wrist is vertical).  Finger ``i`` sits at azimuth 45° + 90°·i.

Actuation: one scalar command per finger, the bending-joint angle reference in radians, sent to
every bending joint of that finger (paper Sec. III-A); side joints hold 0.  All joints are
torque-limited position servos (see :class:`GripperConfig` for the compliance model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from multifinger.config import GripperConfig
from multifinger.urdf import Joint, Link, Shape

NUM_FINGERS = 4
BEND_AXIS = (0.0, -1.0, 0.0)  # in a finger frame whose x points radially outwards: + closes inwards
SIDE_AXIS = (1.0, 0.0, 0.0)


def finger_azimuths_rad() -> np.ndarray:
    """Azimuth of each finger's root vertex about the tool axis."""
    return math.pi / 4 + math.pi / 2 * np.arange(NUM_FINGERS)


def is_bend_joint(k: int, cfg: GripperConfig) -> bool:
    """Whether joint ``k`` (0 = root) of a finger bends (True) or twists (False)."""
    return (k % 2 == 0) if cfg.alternating_axes else True


def gripper_description(cfg: GripperConfig, parent_link: str, mount_rpy=(0.0, 0.0, 0.0)) -> tuple[list[Link], list[Joint]]:
    """Links and joints of the palm and the four fingers, mounted on ``parent_link``."""
    s = cfg.palm_side_m
    links = [Link("palm", Shape("box", (s, s, s), (0.0, 0.0, -s / 2)), cfg.palm_mass_kg, rgba=(0.2, 0.2, 0.22, 1.0))]
    joints = [Joint("palm_mount", "fixed", parent_link, "palm", (0.0, 0.0, s), mount_rpy)]
    seg = Shape("box", (cfg.segment_thickness_m, cfg.segment_width_m, cfg.segment_length_m),
                (0.0, 0.0, cfg.segment_length_m / 2))
    root_radius = s / math.sqrt(2.0)
    for f, az in enumerate(finger_azimuths_rad()):
        parent = "palm"
        for k in range(cfg.segments_per_finger):
            name = f"finger{f}_seg{k}"
            links.append(Link(name, seg, cfg.segment_mass_kg, rgba=(0.95, 0.55, 0.15, 1.0)))
            if k == 0:
                xyz, rpy = (root_radius * math.cos(az), root_radius * math.sin(az), 0.0), (0.0, 0.0, float(az))
            else:
                xyz, rpy = (0.0, 0.0, cfg.segment_length_m), (0.0, 0.0, 0.0)
            bend = is_bend_joint(k, cfg)
            lim = 1.2 if bend else 0.8
            joints.append(Joint(f"finger{f}_{'bend' if bend else 'side'}{k}", "revolute", parent, name, xyz, rpy,
                                BEND_AXIS if bend else SIDE_AXIS, -lim, lim,
                                cfg.bend_torque_limit_nm if bend else cfg.side_torque_limit_nm,
                                cfg.joint_speed_radps))
            parent = name
        links.append(Link(f"finger{f}_tip", Shape("sphere", (cfg.tip_radius_m,)), cfg.tip_mass_kg,
                          rgba=(0.95, 0.35, 0.1, 1.0)))
        joints.append(Joint(f"finger{f}_tip_mount", "fixed", parent, f"finger{f}_tip", (0.0, 0.0, cfg.segment_length_m)))
    return links, joints


@dataclass
class SoftGripper:
    """Controller and read-outs of a loaded gripper (one client, one body)."""

    client: int
    body: int
    config: GripperConfig
    palm_link: int
    segment_links: np.ndarray  # (4, N) link indices, base -> tip (the joint of link k is joint k)
    tip_links: np.ndarray  # (4,)

    def __post_init__(self) -> None:
        n = self.config.segments_per_finger
        bend = [is_bend_joint(k, self.config) for k in range(n)]
        self.bend_joints = self.segment_links[:, bend]  # (4, n_bend)
        self.side_joints = self.segment_links[:, [not b for b in bend]]
        self._all_links = [int(i) for i in self.segment_links.reshape(-1)] + [int(i) for i in self.tip_links]
        self.commands = np.zeros(NUM_FINGERS)

    def configure_contacts(self) -> None:
        """Friction 0.8 and restitution 0.7 on every segment and tip (paper Sec. III-A); the spinning friction and,
        if set, the soft-contact spring of :class:`GripperConfig` (ours, off by default)."""
        cfg = self.config
        soft = {} if cfg.contact_stiffness_npm is None else {"contactStiffness": cfg.contact_stiffness_npm,
                                                            "contactDamping": cfg.contact_damping_nspm}
        for link in self._all_links + [self.palm_link]:
            pb.changeDynamics(self.body, link, lateralFriction=cfg.lateral_friction, restitution=cfg.restitution,
                              spinningFriction=cfg.spinning_friction_m, physicsClientId=self.client, **soft)

    def validate_commands(self, commands) -> np.ndarray:
        """Check a 4-vector of finger commands (rad) against the documented range."""
        c = np.asarray(commands, dtype=float)
        if c.shape != (NUM_FINGERS,):
            raise ValueError(f"finger commands must have shape (4,), got shape {c.shape}")
        if not np.all(np.isfinite(c)):
            raise ValueError(f"finger commands must be finite, got {c.tolist()}")
        lo, hi = self.config.command_min_rad, self.config.command_max_rad
        if np.any(c < lo - 1e-9) or np.any(c > hi + 1e-9):
            raise ValueError(f"finger commands must lie in [{lo}, {hi}] rad, got {c.tolist()}")
        return c

    def command(self, commands, force: bool = False) -> None:
        """Set each finger's bending reference (rad); servo commands go out only when they change."""
        c = self.validate_commands(commands)
        cfg = self.config
        for f in range(NUM_FINGERS):
            if not force and c[f] == self.commands[f]:
                continue
            for j in self.bend_joints[f]:
                pb.setJointMotorControl2(self.body, int(j), pb.POSITION_CONTROL, targetPosition=float(c[f]),
                                         force=cfg.bend_torque_limit_nm, maxVelocity=cfg.joint_speed_radps,
                                         positionGain=cfg.servo_position_gain, velocityGain=cfg.servo_velocity_gain,
                                         physicsClientId=self.client)
            if force:
                for j in self.side_joints[f]:
                    pb.setJointMotorControl2(self.body, int(j), pb.POSITION_CONTROL, targetPosition=0.0,
                                             force=cfg.side_torque_limit_nm, maxVelocity=cfg.joint_speed_radps,
                                             positionGain=cfg.servo_position_gain,
                                             velocityGain=cfg.servo_velocity_gain, physicsClientId=self.client)
        self.commands = c.copy()

    def reset(self) -> None:
        """Straighten every joint (teleport) and re-send all servo commands with zero references."""
        for j in self.segment_links.reshape(-1):
            pb.resetJointState(self.body, int(j), 0.0, 0.0, physicsClientId=self.client)
        self.command(np.zeros(NUM_FINGERS), force=True)

    def segment_points(self) -> np.ndarray:
        """World positions (4, N, 3) of every segment's joint frame, base -> tip."""
        states = pb.getLinkStates(self.body, [int(i) for i in self.segment_links.reshape(-1)],
                                  computeForwardKinematics=1, physicsClientId=self.client)
        return np.array([s[4] for s in states]).reshape(NUM_FINGERS, -1, 3)

    def _palm_fk_constants(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Finger root rotations (4, 3, 3) and positions (4, 3) in the palm frame, and the bend mask (N,)."""
        const = self.__dict__.get("_fk_const")
        if const is None:
            cfg = self.config
            az = finger_azimuths_rad()
            c, s_ = np.cos(az), np.sin(az)
            zero, one = np.zeros(NUM_FINGERS), np.ones(NUM_FINGERS)
            rot = np.stack([np.stack([c, -s_, zero], -1), np.stack([s_, c, zero], -1),
                            np.stack([zero, zero, one], -1)], -2)
            root_r = cfg.palm_side_m / math.sqrt(2.0)
            pos = np.stack([root_r * c, root_r * s_, zero], -1)
            bend = np.array([is_bend_joint(k, cfg) for k in range(cfg.segments_per_finger)])
            const = self.__dict__["_fk_const"] = (rot, pos, bend)
        return const

    def segment_points_palm(self) -> np.ndarray:
        """Segment joint-frame positions (4, N, 3) in the palm frame, by double-precision kinematics."""
        cfg = self.config
        n = cfg.segments_per_finger
        ids = [int(j) for j in self.segment_links.reshape(-1)]
        q = np.array([s[0] for s in pb.getJointStates(self.body, ids, physicsClientId=self.client)]).reshape(NUM_FINGERS, n)
        rot, pos0, bend = self._palm_fk_constants()
        ca, sa = np.cos(q), np.sin(q)
        side = ~bend
        r = np.zeros((NUM_FINGERS, n, 3, 3))
        # bending joints rotate about -y of the joint frame, side joints about +x
        r[:, bend, 0, 0], r[:, bend, 0, 2], r[:, bend, 1, 1] = ca[:, bend], -sa[:, bend], 1.0
        r[:, bend, 2, 0], r[:, bend, 2, 2] = sa[:, bend], ca[:, bend]
        r[:, side, 0, 0], r[:, side, 1, 1], r[:, side, 1, 2] = 1.0, ca[:, side], -sa[:, side]
        r[:, side, 2, 1], r[:, side, 2, 2] = sa[:, side], ca[:, side]
        out = np.empty((NUM_FINGERS, n, 3))
        out[:, 0] = pos0
        step = cfg.segment_length_m
        for k in range(1, n):  # vectorised over the four fingers; joint k sits one segment along joint k-1's z
            rot = rot @ r[:, k - 1]
            out[:, k] = out[:, k - 1] + rot[:, :, 2] * step
        return out

    def tip_positions(self) -> np.ndarray:
        """World positions (4, 3) of the tip sphere centres."""
        states = pb.getLinkStates(self.body, [int(i) for i in self.tip_links], computeForwardKinematics=1,
                                  physicsClientId=self.client)
        return np.array([s[4] for s in states])

    def joint_angles(self) -> tuple[np.ndarray, np.ndarray]:
        """Bending (4, n_bend) and side (4, n_side) joint angles (rad)."""
        ids = [int(j) for j in self.segment_links.reshape(-1)]
        q = np.array([s[0] for s in pb.getJointStates(self.body, ids, physicsClientId=self.client)])
        q = q.reshape(NUM_FINGERS, -1)
        n = self.config.segments_per_finger
        bend = np.array([is_bend_joint(k, self.config) for k in range(n)])
        return q[:, bend], q[:, ~bend]
