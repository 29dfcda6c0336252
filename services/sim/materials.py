"""Material classes that the laser model reads and the renderer colours (001 sec 5.4).

Every world geom gets one class from the world builder's metadata (docs/architecture.md), never
from its name. The classes reproduce the failure modes of 001 sec 5.4: reflective objects leave
holes, transparent ones give wrong ranges, dark ones are noisy with dropouts.
"""

from __future__ import annotations

from enum import IntEnum


class Material(IntEnum):
    DIFFUSE = 0
    DARK = 1
    SPECULAR = 2
    TRANSPARENT = 3
    CARPET = 4
    TILE = 5

    @classmethod
    def parse(cls, name: str) -> "Material":
        return cls[name.upper()]


# MuJoCo <material> assets used for rendering each class; colours come from the geom's rgba.
RENDER_MATERIAL_XML = {
    Material.DIFFUSE: 'specular="0.1" shininess="0.1"',
    Material.DARK: 'specular="0.05" shininess="0.05"',
    Material.SPECULAR: 'specular="1" shininess="0.9"',
    Material.TRANSPARENT: 'specular="0.6" shininess="0.8"',
    Material.CARPET: 'specular="0" shininess="0"',
    Material.TILE: 'specular="0.4" shininess="0.6"',
}
