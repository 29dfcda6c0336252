"""Small MJCF-writing helpers shared by the robot, surface and object builders.

A :class:`Registry` hands out unique geom names and records each world geom's material class
(the metadata the laser model reads, docs/architecture.md) while the XML text is assembled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from services.sim.materials import Material


def fmt(*values: float) -> str:
    """MJCF number list with 6 significant digits."""
    return " ".join(f"{float(v):.6g}" for v in values)


def yaw_quat(yaw_rad: float) -> str:
    return fmt(math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))


def xyaxes_looking_along(rot: np.ndarray) -> str:
    """MJCF ``xyaxes`` for a camera whose optical axis is ``rot``'s x column and image-up its z.

    MuJoCo cameras look along their -z with y up, so x_cam = -y_body, y_cam = z_body.
    """
    x_cam = -rot[:, 1]
    y_cam = rot[:, 2]
    return fmt(*x_cam, *y_cam)


@dataclass
class Registry:
    """Collects geom names -> material class while XML is generated."""

    material_of: dict[str, Material] = field(default_factory=dict)
    _count: dict[str, int] = field(default_factory=dict)

    def name(self, stem: str) -> str:
        n = self._count.get(stem, 0)
        self._count[stem] = n + 1
        return stem if n == 0 else f"{stem}_{n}"

    def geom(self, stem: str, material: Material, attrs: str, cls: str = "world") -> str:
        """One world ``<geom>`` line (collision + seen by laser and cameras unless attrs override)."""
        name = self.name(stem)
        self.material_of[name] = material
        return f'<geom name="{name}" class="{cls}" material="mat_{material.name.lower()}" {attrs}/>'


def volume(gtype: str, size: tuple[float, ...]) -> float:
    """Volume (m^3) of a primitive geom from its MJCF half-size convention."""
    if gtype == "box":
        return 8.0 * size[0] * size[1] * size[2]
    if gtype == "cylinder":
        return math.pi * size[0] ** 2 * 2.0 * size[1]
    if gtype == "capsule":
        return math.pi * size[0] ** 2 * 2.0 * size[1] + 4.0 / 3.0 * math.pi * size[0] ** 3
    if gtype == "sphere":
        return 4.0 / 3.0 * math.pi * size[0] ** 3
    if gtype == "ellipsoid":
        return 4.0 / 3.0 * math.pi * size[0] * size[1] * size[2]
    raise ValueError(gtype)
