"""Scenario files: a world for the simulator, in TOML, loaded deterministically from a seed.

A scenario places surfaces (from ``surfaces.py``), objects (from ``objects.py``) either at a
world pose or "on surface X, so far behind its front edge", a seated person, empty chairs,
walls with Post-it touch targets (003), the robot's start pose, and the noise of the simulated
user's laser aiming and of the wheel odometry. Anything left random (an object's yaw, a jitter
in its placement) is drawn from ``numpy.random.default_rng(seed)`` in file order, so the same
file and seed always give the same world. The format is documented in services/sim/README.md.

    python -m services.sim.scenario services/sim/scenarios/phone_on_table.toml
"""

from __future__ import annotations

import math
import sys
import tomllib
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from services.sim.objects import OBJECTS
from services.sim.surfaces import SURFACES

SCENARIO_DIR = Path(__file__).parent / "scenarios"


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RobotStart(_M):
    x_m: float = 0.0
    y_m: float = 0.0
    yaw_deg: float = 0.0
    carriage_height_m: float = 0.30
    laser_tilt_deg: float = 0.0


class Noise(_M):
    """Noise of the simulated user and of the wheel odometry."""

    laser_aim_sigma_deg: float = 0.3          # hand jitter of the user's laser pointer (per axis, 1 sigma)
    odom_wheel_scale_sigma: float = 0.003     # per-run calibration error of each wheel (fraction)
    odom_wheel_noise_sigma: float = 0.02      # per-tick encoder noise (fraction of wheel speed)


class SurfacePlacement(_M):
    name: str                                 # instance name, referred to by objects' ``on``
    kind: str                                 # a SURFACES key, e.g. rect_table_1
    x_m: float
    y_m: float
    yaw_deg: float = 0.0                      # local +x points away from the front edge

    @model_validator(mode="after")
    def _known(self):
        if self.kind not in SURFACES:
            raise ValueError(f"unknown surface kind {self.kind!r}")
        return self


class ObjectPlacement(_M):
    kind: str                                 # an OBJECTS key
    name: str = ""                            # instance name (default: kind, numbered)
    on: str = ""                              # surface instance; or empty with ``xyz_m``
    behind_edge_m: float | None = None        # distance behind the surface's front edge
    lateral_m: float = 0.0                    # along the edge (surface local +y)
    at_m: tuple[float, float] | None = None   # or: offset from the surface's centre (local x, y)
    xyz_m: tuple[float, float, float] | None = None  # or: world position of the object's bottom centre
    yaw_deg: float | None = None              # None: uniform random from the seed
    jitter_m: float = 0.0                     # uniform random offset in x and y (seeded)

    @model_validator(mode="after")
    def _where(self):
        if self.kind not in OBJECTS:
            raise ValueError(f"unknown object kind {self.kind!r}")
        if not self.on and self.xyz_m is None:
            raise ValueError(f"object {self.kind!r} needs `on` or `xyz_m`")
        return self


class Person(_M):
    """A person seated on a chair, facing ``yaw_deg``; their hand holds the laser pointer."""

    x_m: float
    y_m: float
    yaw_deg: float = 0.0
    face_seed: int = 0
    # The pointer is held up near the eye to sight along it (a seated adult's eye is ~1.15 m
    # high): from lap height (0.8 m) a table top is seen so grazingly that 0.3 deg of hand jitter
    # moves the spot ~10 cm along the table.
    hand_height_m: float = 1.1


class Chair(_M):
    x_m: float
    y_m: float
    yaw_deg: float = 0.0


class Wall(_M):
    """A wall from ``start_m`` to ``end_m`` (its front is on the left of start->end)."""

    start_m: tuple[float, float]
    end_m: tuple[float, float]
    height_m: float = 2.0
    thickness_m: float = 0.10
    targets_m: list[tuple[float, float]] = Field(default_factory=list)   # (distance along, height) of Post-its


class Scenario(_M):
    name: str
    description: str = ""
    seed: int = 0
    floor: str = "tile"                       # material of the floor plane: tile | carpet
    robot: RobotStart = RobotStart()
    noise: Noise = Noise()
    surfaces: list[SurfacePlacement] = Field(default_factory=list)
    objects: list[ObjectPlacement] = Field(default_factory=list)
    person: Person | None = None
    chairs: list[Chair] = Field(default_factory=list)
    walls: list[Wall] = Field(default_factory=list)
    # Where the user holds the laser pointer when nobody is seated (a standing user, world frame).
    user_hand_m: tuple[float, float, float] = (-0.8, -0.8, 1.2)

    @model_validator(mode="after")
    def _refs(self):
        names = [s.name for s in self.surfaces]
        if len(set(names)) != len(names):
            raise ValueError("surface names must be unique")
        for o in self.objects:
            if o.on and o.on not in names:
                raise ValueError(f"object {o.kind!r} is on unknown surface {o.on!r}")
        return self


class ResolvedObject(BaseModel):
    """An object instance with its world pose fixed (after the seeded draws)."""

    name: str
    kind: str
    pos_m: tuple[float, float, float]
    yaw_rad: float
    surface: str


def load(path_or_name: str | Path) -> Scenario:
    """Load a scenario from a TOML path, or by name from ``services/sim/scenarios``."""
    p = Path(path_or_name)
    if not p.suffix:
        p = SCENARIO_DIR / f"{p.name}.toml"
    with open(p, "rb") as f:
        return Scenario.model_validate(tomllib.load(f))


def all_scenarios() -> list[Path]:
    return sorted(SCENARIO_DIR.glob("*.toml"))


def resolve_objects(sc: Scenario, seed: int | None = None) -> list[ResolvedObject]:
    """World poses of every object, drawing the random parts in file order from the seed."""
    rng = np.random.default_rng(sc.seed if seed is None else seed)
    surf = {s.name: s for s in sc.surfaces}
    out: list[ResolvedObject] = []
    counts: dict[str, int] = {}
    for o in sc.objects:
        spec_yaw = rng.uniform(-math.pi, math.pi)
        jit = rng.uniform(-1.0, 1.0, size=2) * o.jitter_m
        yaw = math.radians(o.yaw_deg) if o.yaw_deg is not None else spec_yaw
        if o.on:
            sp = surf[o.on]
            ss = SURFACES[sp.kind]
            if o.xyz_m is not None:
                raise ValueError("give either `on` or `xyz_m`")
            if o.at_m is not None:
                lx, ly = o.at_m
            else:
                behind = 0.10 if o.behind_edge_m is None else o.behind_edge_m
                lx, ly = -ss.front_offset_m + behind, o.lateral_m
            lx, ly = lx + jit[0], ly + jit[1]
            c, s = math.cos(math.radians(sp.yaw_deg)), math.sin(math.radians(sp.yaw_deg))
            pos = (sp.x_m + c * lx - s * ly, sp.y_m + s * lx + c * ly, ss.top_z_m + 0.0005)
            yaw += math.radians(sp.yaw_deg)
            surface = o.on
        else:
            x, y, z = o.xyz_m
            pos = (x + jit[0], y + jit[1], z + 0.0005)
            surface = ""
        n = counts.get(o.kind, 0)
        counts[o.kind] = n + 1
        name = o.name or (o.kind if n == 0 else f"{o.kind}_{n}")
        out.append(ResolvedObject(name=name, kind=o.kind, pos_m=pos, yaw_rad=yaw, surface=surface))
    names = [r.name for r in out]
    if len(set(names)) != len(names):
        raise ValueError("object instance names must be unique")
    return out


if __name__ == "__main__":
    sc = load(sys.argv[1] if len(sys.argv) > 1 else "phone_on_table")
    print(sc.model_dump_json(indent=2))
    for r in resolve_objects(sc):
        print(r)
