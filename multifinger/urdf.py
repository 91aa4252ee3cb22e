"""Small URDF writer: links with primitive shapes and joints, composed into one robot file.

The arm and the gripper describe themselves as lists of :class:`Link` and :class:`Joint`; the
robot is written once per configuration into a cache folder (content-addressed, so concurrent
scenes in one process or several processes share the same file safely).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from multifinger.atomic import atomic_write_text

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Shape:
    """A primitive shape: ``box`` (size = full extents), ``cylinder`` (radius, length) or ``sphere``."""

    kind: str
    size: tuple[float, ...]
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)

    def geometry_xml(self) -> str:
        """The ``<geometry>`` element."""
        if self.kind == "box":
            return f'<geometry><box size="{_f(self.size)}"/></geometry>'
        if self.kind == "cylinder":
            return f'<geometry><cylinder radius="{self.size[0]:.6g}" length="{self.size[1]:.6g}"/></geometry>'
        if self.kind == "sphere":
            return f'<geometry><sphere radius="{self.size[0]:.6g}"/></geometry>'
        raise ValueError(f"unknown shape kind {self.kind!r}; expected 'box', 'cylinder' or 'sphere'")

    def inertia(self, mass: float) -> np.ndarray:
        """Diagonal inertia (kg m^2) of a solid shape of ``mass`` about its own centre and axes."""
        if self.kind == "box":
            x, y, z = self.size
            return mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])
        if self.kind == "cylinder":
            r, h = self.size
            ixx = mass * (3 * r * r + h * h) / 12.0
            return np.array([ixx, ixx, 0.5 * mass * r * r])
        if self.kind == "sphere":
            return np.full(3, 0.4 * mass * self.size[0] ** 2)
        raise ValueError(f"unknown shape kind {self.kind!r}")


@dataclass(frozen=True)
class Link:
    """A rigid link: one shape used for visual, collision (optional) and inertia."""

    name: str
    shape: Shape | None
    mass_kg: float
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    collide: bool = True

    def xml(self) -> str:
        """The ``<link>`` element."""
        if self.shape is None:
            inertia = np.full(3, 1e-6)
            com: Vec3 = (0.0, 0.0, 0.0)
        else:
            inertia = self.shape.inertia(self.mass_kg)
            com = self.shape.xyz
        parts = [f'<link name="{self.name}">',
                 f'<inertial><origin xyz="{_f(com)}" rpy="0 0 0"/><mass value="{self.mass_kg:.6g}"/>'
                 f'<inertia ixx="{inertia[0]:.6g}" ixy="0" ixz="0" iyy="{inertia[1]:.6g}" iyz="0" '
                 f'izz="{inertia[2]:.6g}"/></inertial>']
        if self.shape is not None:
            origin = f'<origin xyz="{_f(self.shape.xyz)}" rpy="{_f(self.shape.rpy)}"/>'
            parts.append(f'<visual>{origin}{self.shape.geometry_xml()}'
                         f'<material name="{self.name}_mat"><color rgba="{_f(self.rgba)}"/></material></visual>')
            if self.collide:
                parts.append(f"<collision>{origin}{self.shape.geometry_xml()}</collision>")
        parts.append("</link>")
        return "".join(parts)


@dataclass(frozen=True)
class Joint:
    """A joint between two links; ``kind`` is ``revolute`` or ``fixed``."""

    name: str
    kind: str
    parent: str
    child: str
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (0.0, 0.0, 1.0)
    lower_rad: float = 0.0
    upper_rad: float = 0.0
    effort_nm: float = 0.0
    velocity_radps: float = 0.0
    extra: dict = field(default_factory=dict)

    def xml(self) -> str:
        """The ``<joint>`` element."""
        s = (f'<joint name="{self.name}" type="{self.kind}"><parent link="{self.parent}"/>'
             f'<child link="{self.child}"/><origin xyz="{_f(self.xyz)}" rpy="{_f(self.rpy)}"/>')
        if self.kind == "revolute":
            s += (f'<axis xyz="{_f(self.axis)}"/><limit lower="{self.lower_rad:.6g}" upper="{self.upper_rad:.6g}" '
                  f'effort="{self.effort_nm:.6g}" velocity="{self.velocity_radps:.6g}"/>')
        return s + "</joint>"


def robot_xml(name: str, links: list[Link], joints: list[Joint]) -> str:
    """The whole ``<robot>`` document."""
    body = "\n".join([link.xml() for link in links] + [joint.xml() for joint in joints])
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n{body}\n</robot>\n'


def write_cached(xml: str, stem: str) -> Path:
    """Write ``xml`` once into the cache folder under a content hash and return its path."""
    digest = hashlib.sha256(xml.encode()).hexdigest()[:16]
    folder = Path(os.environ.get("MULTIFINGER_CACHE", Path(tempfile.gettempdir()) / "multifinger-cache"))
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{stem}-{digest}.urdf"
    if not path.exists():
        atomic_write_text(path, xml)  # a concurrent reader never sees half a file
    return path


def _f(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)
