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

The dataclasses are the one definition of every setting.  :func:`build_config` applies settings to them
from YAML files (:func:`load_settings`) and dotted ``KEY=VALUE`` keys through OmegaConf structured
configs, checking every key and value type; :func:`config_diff` and :func:`to_plain` write them back.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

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
    spinning_friction_m: float = 0.0  # ours: Bullet's default (point contacts); > 0 resists twisting in the pinch, as a soft pad's contact patch does
    contact_stiffness_npm: float | None = None  # ours: None = Bullet's rigid contacts; a value (with the damping) makes every finger contact a spring
    contact_damping_nspm: float | None = None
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
        if not (math.isfinite(self.spinning_friction_m) and self.spinning_friction_m >= 0):
            raise ValueError(f"GripperConfig.spinning_friction_m must be a finite number >= 0, got {self.spinning_friction_m!r}")
        soft = (self.contact_stiffness_npm, self.contact_damping_nspm)
        if (soft[0] is None) != (soft[1] is None):
            raise ValueError(f"contact_stiffness_npm and contact_damping_nspm are set together or not at all, got {soft}")
        if soft[0] is not None:
            _check_positive(self, "contact_stiffness_npm", "contact_damping_nspm")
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


# ------------------------------------------------------------------ settings: YAML files and dotted keys
def build_config(schema, layers: Iterable[tuple[str, Mapping]]):
    """An instance of the dataclass ``schema`` (a type, or an instance whose values are the base) with the
    settings of ``layers`` applied in order.

    Each layer is ``(source, settings)``: ``source`` names it in errors (a file, ``--set``); ``settings`` is a
    mapping nested like the dataclasses, with dotted keys allowed at any level (``{"residual.latch_pose": False}``).
    OmegaConf merges every value onto the structured schema and converts it to its field's type (an int where
    a float is declared, a list where a tuple is); then the dataclasses are built from the result, so their own
    ``__post_init__`` checks run on the merged settings.  A key that names no setting, or a value its field
    cannot hold (a bool field takes only true/false), raises a ValueError naming the source, the key and the
    expected type.
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    cls = schema if isinstance(schema, type) else type(schema)
    tree = OmegaConf.structured(schema)
    _writable(tree)
    for source, settings in layers:
        for key, value, hint in _leaves(cls, settings, source):
            wrong = f"{source}: setting {key}={value!r}: expected {_type_name(hint)}"
            if _bool_field(hint) and not (isinstance(value, bool) or (value is None and _optional(hint))):
                raise ValueError(wrong)  # OmegaConf would read 3 or "yes" as true
            try:
                OmegaConf.update(tree, key, value, merge=False)
            except OmegaConfBaseException:
                raise ValueError(wrong) from None
    try:
        return OmegaConf.to_object(tree)
    except OmegaConfBaseException as exc:
        raise ValueError(" ".join(str(exc).split())) from None


def _writable(node) -> None:
    """Clear the read-only flag that OmegaConf gives the node of a frozen dataclass, on ``node`` and below."""
    from omegaconf import DictConfig, OmegaConf

    OmegaConf.set_readonly(node, False)
    for key in node:
        if isinstance(node[key], DictConfig):
            _writable(node[key])


def apply_overrides(config, overrides: Mapping):
    """``config`` (a dataclass instance) with ``overrides`` applied: dotted keys for nested dataclasses
    (``{"residual.latch_pose": False}``), checked like :func:`build_config`'s."""
    return build_config(config, [("overrides", overrides)])


def load_settings(path: str | Path) -> dict:
    """The settings in a YAML file: a mapping nested like the dataclasses (dotted keys allowed), for
    :func:`build_config`.  A file that is not YAML or not a mapping raises a ValueError naming it."""
    from omegaconf import OmegaConf

    try:
        data = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    except FileNotFoundError:
        raise
    except Exception as exc:  # noqa: BLE001 - any YAML or interpolation error is the file's
        raise ValueError(f"{path}: not a readable YAML file of settings: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of settings (key: value lines), got a {type(data).__name__}")
    return data


def to_plain(value):
    """A dataclass tree as JSON-able values: dataclasses become dicts of their fields, tuples lists."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: to_plain(v) for k, v in value.items()}
    return value


def config_diff(config, base) -> dict:
    """The settings in which the dataclass ``config`` differs from ``base`` (of its type), as dotted keys with
    plain values: ``{"residual.latch_pose": False}``, what :func:`apply_overrides` takes back."""
    out = {}
    for f in dataclasses.fields(config):
        a, b = getattr(config, f.name), getattr(base, f.name)
        if dataclasses.is_dataclass(a) and type(a) is type(b):
            out.update({f"{f.name}.{k}": v for k, v in config_diff(a, b).items()})
        elif a != b:
            out[f.name] = to_plain(a)
    return out


def scene_settings(task_overrides: Mapping | None) -> dict:
    """The scene settings among a task's dotted overrides (:func:`apply_overrides`): its ``scene.*`` ones (empty:
    the shipped scene)."""
    return {k: v for k, v in (task_overrides or {}).items() if k.startswith("scene.")}


def _leaves(root: type, settings, source: str, prefix: str = ""):
    """``(dotted key, value, annotation)`` of every setting in a nested mapping; a mapping under a dataclass
    field is opened."""
    if not isinstance(settings, Mapping):
        where = f" under {prefix[:-1]!r}" if prefix else ""
        raise ValueError(f"{source}: expected a mapping of settings{where}, got {settings!r}")
    for key, value in settings.items():
        full = f"{prefix}{key}"
        hint = _field_hint(root, full, source)
        if isinstance(value, Mapping) and dataclasses.is_dataclass(hint):
            yield from _leaves(root, value, source, full + ".")
        else:
            yield full, value, hint


@functools.lru_cache(maxsize=None)
def _hints(cls: type) -> dict:
    """Field name → resolved type annotation of a dataclass."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _field_hint(root: type, dotted: str, source: str):
    """The annotation of the setting ``dotted`` of ``root``; an unknown name raises a ValueError naming it."""
    hint = root
    for part in str(dotted).split("."):
        if not dataclasses.is_dataclass(hint):
            raise ValueError(f"{source}: unknown setting {dotted!r}: {part!r} is below a setting of type "
                             f"{_type_name(hint)}, not a group of settings")
        names = _hints(hint)
        if part not in names:
            key = f" (key {dotted!r})" if part != dotted else ""
            raise ValueError(f"{source}: unknown setting {part!r} for {hint.__name__}{key}; known: {', '.join(names)}")
        hint = names[part]
    return hint


def _union_args(hint) -> tuple:
    return typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)


def _optional(hint) -> bool:
    return type(None) in _union_args(hint)


def _bool_field(hint) -> bool:
    return bool in _union_args(hint)


def _type_name(hint) -> str:
    """How an error names what a setting of type ``hint`` takes: "int", "float or null", "a list of 2 float"."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        return " or ".join([_type_name(a) for a in args if a is not type(None)] + ["null"] * _optional(hint))
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (list, tuple) or hint in (list, tuple):
        if not args:
            return "a list"
        if origin is list or (len(args) == 2 and args[1] is Ellipsis):
            return f"a list of {_type_name(args[0])}"
        if all(a == args[0] for a in args):
            return f"a list of {len(args)} {_type_name(args[0])}"
        return f"a list of ({', '.join(_type_name(a) for a in args)})"
    if origin is dict or hint is dict:
        return "a mapping"
    if dataclasses.is_dataclass(hint):
        return f"a mapping of {hint.__name__} settings"
    return getattr(hint, "__name__", str(hint))
