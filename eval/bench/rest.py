"""How a placed object rests, for the manipulation bench's referee (pure; truth quaternions, w x y z)."""

from __future__ import annotations

import math

from services.sim.objects import OBJECTS


def tilt_deg(q) -> float:
    """The object's z axis against the vertical (deg)."""
    w, x, y, z = q
    zz = 1 - 2 * (x * x + y * y)
    return math.degrees(math.acos(max(-1.0, min(1.0, zz))))


def rest_tilt_deg(kind: str, q) -> float:
    """How far the object rests from how it lies: a lying capsule (pill, straw, pencil: its axis
    along the body's x, symmetric about it) by its axis' angle from the horizontal, so a roll about
    its own axis is no tilt; anything else by its z axis against the vertical (`tilt_deg`)."""
    if OBJECTS[kind].parts[0].type == "capsule":
        w, x, y, z = q
        return math.degrees(math.asin(min(1.0, abs(2 * (x * z - w * y)))))
    return tilt_deg(q)
