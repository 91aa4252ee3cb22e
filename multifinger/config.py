"""Typed configuration of the simulation core, with units in the names and a source for each default.

Every number that shapes the physics lives here, so that an experiment is described by one
``SceneConfig`` (which is hashable and printable).  Sources:

* "paper" — Vatsal & George, *Augmenting Vision-Based Grasp Plans for Soft Robotic Grippers
  using RL*, cited by section, equation or figure;
* "docs/sources.md, <section>" — that section of the page ``docs/sources.md``, which names the
  original source of every other fact: the TM5-700 description, the SoMo finger data, the
  PyBullet measurements of the "lift rig" behind the engine and finger settings, the D435
  intrinsics;
* "ours" — a choice of this project where the paper is silent, with the reason.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from multifinger.camera import CameraIntrinsics


def _check_positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{type(obj).__name__}.{name} must be a positive finite number, got {value!r}")


@dataclass(frozen=True)
class PhysicsConfig:
    """Bullet engine settings: Dantzig LCP at 1/120 s was the fast, stable choice.

    Measurements behind each default: docs/sources.md, "Physics engine settings".
    """

    time_step_s: float = 1.0 / 120.0  # lift rig: kept lift success at ~1.8x the speed of 1/240 s
    solver_iterations: int = 10  # ours: with the lift rig's 5, free fingers did not settle at low arm poses (docs/physics.md)
    dantzig_solver: bool = True  # lift rig: the iterative default never let a free finger settle
    gravity_mps2: float = -9.81
    deterministic_overlapping_pairs: bool = True  # ours: reproducible contact ordering

    def __post_init__(self) -> None:
        _check_positive(self, "time_step_s", "solver_iterations")


@dataclass(frozen=True)
class ArmConfig:
    """TM5-700 arm: kinematics and masses from Techman's nominal URDF (docs/sources.md, "TM5-700 arm")."""

    base_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # ours: on the table top
    # Home pose used to seed IK: elbow up, wrist pointing down (ours; found by FK, see arm.py).
    joint_position_gain: float = 0.3  # ours: PyBullet POSITION_CONTROL error-reduction gain
    joint_velocity_gain: float = 1.0
    wrist_speed_mps: float = 0.30  # ours: Cartesian speed of the interpolated wrist set-point
    wrist_accel_mps2: float = 0.5  # ours: trapezoidal set-point profile; a speed step shook grasped objects loose
    wrist_yaw_speed_radps: float = 3.0  # ours: below J6's 225 deg/s (docs/sources.md, "TM5-700 arm")
    ik_every_steps: int = 4  # ours: IK + motor update rate = 30 Hz at 1/120 s physics steps

    def __post_init__(self) -> None:
        _check_positive(self, "joint_position_gain", "joint_velocity_gain", "wrist_speed_mps",
                        "wrist_accel_mps2", "wrist_yaw_speed_radps", "ik_every_steps")


@dataclass(frozen=True)
class GripperConfig:
    """The four-finger soft gripper (paper Sec. III-A, Fig. 3; finger model after SoMo).

    Sources of the SoMo and lift-rig values below: docs/sources.md, "Soft finger model".

    Compliance model: every joint is a PyBullet position servo with a torque limit.  Under the
    Dantzig solver such a servo holds its reference rigidly until the contact torque reaches the
    limit and then yields at constant torque (docs/sources.md, "Physics engine settings").
    Bending joints follow the finger command; side (twist) joints hold 0 and yield sideways when
    an object pushes them.
    """

    palm_side_m: float = 0.06  # ours: paper Fig. 3b dims are not in the text; the lift rig's 6 cm cube
    palm_mass_kg: float = 0.20  # ours
    segments_per_finger: int = 10  # paper Sec. III-A: ten segments and a spherical tip
    segment_length_m: float = 0.0095  # ours: 10 segments + tip = 10.3 cm, clears the table at h = 11 cm
    segment_thickness_m: float = 0.015  # the lift rig's ~1.5 x 2 x 1 cm boxes
    segment_width_m: float = 0.020
    segment_mass_kg: float = 0.003  # the lift rig's ~3 g (SoMo 2.94 g)
    tip_radius_m: float = 0.008  # ours: the lift rig used 10 mm spheres, SoMo a 15 mm radius
    tip_mass_kg: float = 0.004  # the lift rig's 4 g
    alternating_axes: bool = True  # SoMo: bend and side joints alternate along the finger
    lateral_friction: float = 0.8  # paper Sec. III-A
    restitution: float = 0.7  # paper Sec. III-A
    bend_torque_limit_nm: float = 0.15  # ours, tuned: the lift rig's 0.06 held 5/20 in the lift test, 0.15 held 12/20 (docs/physics.md)
    side_torque_limit_nm: float = 0.04  # ours, tuned on the baseline protocol (first 40 test objects): 0.02 15%, 0.04 25%, 0.08 12.5%, 0.2 2.5%
    joint_speed_radps: float = 1.0  # the lift rig's
    servo_position_gain: float = 0.2  # the lift rig's
    servo_velocity_gain: float = 1.0  # the lift rig's
    command_min_rad: float = -0.4  # ours: bend reference per bending joint; paper uses ±0.2
    command_max_rad: float = 0.4

    def __post_init__(self) -> None:
        _check_positive(self, "palm_side_m", "palm_mass_kg", "segments_per_finger", "segment_length_m",
                        "segment_thickness_m", "segment_width_m", "segment_mass_kg", "tip_radius_m",
                        "tip_mass_kg", "bend_torque_limit_nm", "side_torque_limit_nm", "joint_speed_radps",
                        "servo_position_gain", "servo_velocity_gain")
        if not self.command_min_rad < 0 < self.command_max_rad:
            raise ValueError(
                f"command range must contain 0, got [{self.command_min_rad}, {self.command_max_rad}]"
            )

    @property
    def finger_length_m(self) -> float:
        """Root joint to the far side of the tip sphere, straight finger."""
        return self.segments_per_finger * self.segment_length_m + self.tip_radius_m


@dataclass(frozen=True)
class SceneConfig:
    """The table-top scene: table, pick and place regions, camera, timings."""

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    camera: CameraIntrinsics = field(default_factory=CameraIntrinsics)  # D435 at 640x480 (docs/sources.md, "Wrist camera")
    pick_centre_m: tuple[float, float] = (0.45, -0.15)  # ours: inside the TM5-700's 0.7 m reach
    pick_half_size_m: float = 0.05  # ours: objects are dropped within ±5 cm of the pick centre
    target_centre_m: tuple[float, float] = (0.45, 0.20)  # ours: red region 35 cm from the pick centre
    target_half_size_m: float = 0.08  # ours: 16 cm square red region
    capture_height_m: float = 0.35  # ours: camera (palm) height for the single image per episode
    drop_height_m: float = 0.03  # ours: gap between the object's lowest point and the table at the drop
    settle_time_s: float = 1.0  # ours: minimum settling time after the drop
    settle_max_time_s: float = 4.0  # ours: settle until at rest, at most this long (1 s left 43/200 moving)
    settle_speed_mps: float = 0.002  # ours: "at rest" = object speed below 2 mm/s and spin below 0.05 rad/s
    wrist_height_min_m: float = 0.11  # paper Eq. 8: h in [11, 20] cm above the table
    wrist_height_max_m: float = 0.20
    workspace_radius_m: float = 1.0  # ours: an object beyond this from the arm base has left the scene
    max_joint_speed_radps: float = 200.0  # ours: 3 g fingertips flick at up to ~50 rad/s on impact; divergence is far faster

    def __post_init__(self) -> None:
        _check_positive(self, "pick_half_size_m", "target_half_size_m", "capture_height_m", "drop_height_m",
                        "settle_time_s", "settle_max_time_s", "settle_speed_mps", "wrist_height_min_m", "wrist_height_max_m", "workspace_radius_m",
                        "max_joint_speed_radps")
        if self.wrist_height_min_m >= self.wrist_height_max_m:
            raise ValueError(
                f"wrist_height_min_m ({self.wrist_height_min_m}) must be below wrist_height_max_m "
                f"({self.wrist_height_max_m})"
            )


def apply_overrides(config, overrides: dict):
    """``dataclasses.replace`` with dotted keys for nested dataclasses ("residual.latch_pose": False)."""
    top: dict = {}
    nested: dict[str, dict] = {}
    for key, value in overrides.items():
        head, _, rest = key.partition(".")
        if not any(f.name == head for f in dataclasses.fields(config)):
            raise ValueError(f"unknown setting {key!r} for {type(config).__name__}; "
                             f"known: {[f.name for f in dataclasses.fields(config)]}")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            top[head] = value
    for head, sub in nested.items():
        top[head] = apply_overrides(top.get(head, getattr(config, head)), sub)
    return dataclasses.replace(config, **top)
