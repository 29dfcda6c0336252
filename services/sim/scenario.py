"""Scenario files: a world for the simulator, in TOML, loaded deterministically from a seed.

A scenario places surfaces (from ``surfaces.py``, at the catalog's size and height or any other),
objects (from ``objects.py``, any material, roll/pitch and scale) either at a world pose or "on
surface X, so far behind its front edge", floor regions of another material (a rug), a seated
person, empty chairs, walls with Post-it touch targets (003), the robot's start pose, the
trial's target object, and the noise of the simulated user's laser aiming (tremor and bias) and
of the wheel odometry. Anything left random (an object's yaw, a jitter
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

from services.sim.materials import Material
from services.sim.objects import OBJECTS, ObjectSpec
from services.sim.surfaces import SURFACE_SHAPES, SURFACES, SurfaceSpec

SCENARIO_DIR = Path(__file__).parent / "scenarios"


FORMAT_VERSION = 1
"""Bumped only with ``elle sim migrate`` for the old files; today's files have no ``format`` key."""

# Names a lab would write for the laser's material classes (services/sim/materials.py).
MATERIAL_ALIASES = {"glass": Material.TRANSPARENT, "clear": Material.TRANSPARENT, "glossy": Material.SPECULAR,
                    "shiny": Material.SPECULAR, "metal": Material.SPECULAR, "matte": Material.DIFFUSE,
                    "black": Material.DARK, "rug": Material.CARPET}


def parse_material(name: str) -> Material:
    """A material class by its name (diffuse, dark, specular, transparent, carpet, tile) or an
    alias (glass, clear, glossy, shiny, metal, matte, black, rug)."""
    key = name.strip().lower()
    if key in MATERIAL_ALIASES:
        return MATERIAL_ALIASES[key]
    try:
        return Material.parse(key)
    except KeyError:
        known = sorted([m.name.lower() for m in Material] + list(MATERIAL_ALIASES))
        raise ValueError(f"unknown material {name!r} (one of {', '.join(known)})") from None


def _material_ok(v: str | None) -> str | None:
    if v is not None:
        parse_material(v)
    return v


Rgba = tuple[float, float, float, float]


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
    # A constant error of the user's aim (degrees to the user's right, and up), on top of the jitter.
    laser_aim_bias_deg: tuple[float, float] = (0.0, 0.0)
    odom_wheel_scale_sigma: float = 0.003     # per-run calibration error of each wheel (fraction)
    odom_wheel_noise_sigma: float = 0.02      # per-tick encoder noise (fraction of wheel speed)


class SurfacePlacement(_M):
    name: str                                 # instance name, referred to by objects' ``on``
    kind: str                                 # a SURFACES key (rect_table_1) or a shape (rectangular_table, ...)
    x_m: float
    y_m: float
    yaw_deg: float = 0.0                      # local +x points away from the front edge
    # What a lab varies (None: the catalog's): the top's height, its size, its material class, colour.
    height_m: float | None = Field(None, ge=0.0, le=1.5)
    depth_m: float | None = Field(None, gt=0.0, le=5.0)     # along local x (rectangular part)
    width_m: float | None = Field(None, gt=0.0, le=5.0)     # along local y
    radius_m: float | None = Field(None, gt=0.0, le=2.0)    # circular tables; the curved edge's radius
    material: str | None = None               # the top's class: diffuse | dark | specular | transparent | carpet | tile | glass | glossy ...
    rgba: Rgba | None = None

    @model_validator(mode="after")
    def _known(self):
        if self.kind not in SURFACES and self.kind not in SURFACE_SHAPES:
            raise ValueError(f"unknown surface kind {self.kind!r} (a catalog name: {', '.join(SURFACES)}; "
                             f"or a shape: {', '.join(SURFACE_SHAPES)})")
        _material_ok(self.material)
        if self.height_m is not None and self.spec().kind == "floor" and self.height_m != 0.0:
            raise ValueError(f"surface {self.name!r}: a floor patch has no height (use a table kind)")
        return self

    def spec(self) -> SurfaceSpec:
        """The surface as placed: the catalog's (or the shape's template), with this file's overrides."""
        base = SURFACES.get(self.kind) or SURFACE_SHAPES[self.kind]
        up: dict = {k: v for k, v in (("height_m", self.height_m), ("depth_m", self.depth_m), ("width_m", self.width_m),
                                      ("radius_m", self.radius_m), ("rgba", self.rgba)) if v is not None}
        if self.material is not None:
            up["material"] = parse_material(self.material)
            if self.rgba is None and up["material"] == Material.TRANSPARENT:
                up["rgba"] = (0.8, 0.9, 1.0, 0.3)
        return base.model_copy(update=up) if up else base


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
    roll_deg: float = 0.0                     # about the object's x, then pitch about y, then yaw (a bottle on its side: pitch 90)
    pitch_deg: float = 0.0
    scale: float = Field(1.0, gt=0.05, le=10.0)   # every dimension; the mass scales with the volume
    mass_kg: float | None = Field(None, gt=0.0, le=50.0)   # None: the catalog's (times scale^3)
    material: str | None = None               # the laser's class for every part: a shiny / glass / dark variant
    rgba: Rgba | None = None

    @model_validator(mode="after")
    def _where(self):
        if self.kind not in OBJECTS:
            raise ValueError(f"unknown object kind {self.kind!r}")
        if not self.on and self.xyz_m is None:
            raise ValueError(f"object {self.kind!r} needs `on` or `xyz_m`")
        _material_ok(self.material)
        return self

    @property
    def tilted(self) -> bool:
        return self.roll_deg != 0.0 or self.pitch_deg != 0.0

    def spec(self) -> ObjectSpec:
        """The catalog object with this instance's scale, mass, material and colour."""
        base = OBJECTS[self.kind]
        up: dict = {}
        if self.scale != 1.0:
            k = self.scale
            up["parts"] = tuple(p.model_copy(update={"size": tuple(v * k for v in p.size), "pos": tuple(v * k for v in p.pos)})
                                for p in base.parts)
            up["mass_kg"] = base.mass_kg * k ** 3
        if self.mass_kg is not None:
            up["mass_kg"] = self.mass_kg
        if self.material is not None:
            mat = parse_material(self.material)
            up["material"] = mat
            up["parts"] = tuple(p.model_copy(update={"material": None}) for p in up.get("parts", base.parts))
            if self.rgba is None and mat == Material.TRANSPARENT:
                up["rgba"] = (*base.rgba[:3], 0.3)
        if self.rgba is not None:
            up["rgba"] = self.rgba
        return base.model_copy(update=up) if up else base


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


class FloorRegion(_M):
    """A patch of another floor material lying on the floor (a rug on tile, a tiled hall on carpet)."""

    name: str = ""
    material: str = "carpet"
    x_m: float                                # centre
    y_m: float
    yaw_deg: float = 0.0
    size_m: tuple[float, float] = (2.0, 1.4)  # along local x, y
    thickness_m: float = Field(0.005, gt=0.0, le=0.03)
    rgba: Rgba | None = None

    @model_validator(mode="after")
    def _mat(self):
        parse_material(self.material)
        return self

    def contains(self, x: float, y: float) -> bool:
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        dx, dy = x - self.x_m, y - self.y_m
        return abs(c * dx + s * dy) <= self.size_m[0] / 2 and abs(-s * dx + c * dy) <= self.size_m[1] / 2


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
    floor_regions: list[FloorRegion] = Field(default_factory=list)
    # Where the user holds the laser pointer when nobody is seated (a standing user, world frame).
    user_hand_m: tuple[float, float, float] = (-0.8, -0.8, 1.2)
    # The trial's target: an object instance name (an evaluation protocol aims the laser at it).
    target: str = ""
    # ... or a world point (a floor point to drive to, a spot on a wall), when the trial has no object.
    target_point_m: tuple[float, float, float] | None = None
    format: int = Field(FORMAT_VERSION, ge=1, le=FORMAT_VERSION)

    @model_validator(mode="after")
    def _refs(self):
        names = [s.name for s in self.surfaces]
        if len(set(names)) != len(names):
            raise ValueError("surface names must be unique")
        for o in self.objects:
            if o.on and o.on not in names:
                raise ValueError(f"object {o.kind!r} is on unknown surface {o.on!r}")
        parse_material(self.floor)
        if self.target and self.target not in self.object_names():
            raise ValueError(f"target {self.target!r} is not an object of the scenario ({', '.join(self.object_names())})")
        return self

    def object_names(self) -> list[str]:
        """Instance names in file order (``name``, else the kind, numbered if repeated)."""
        counts: dict[str, int] = {}
        out = []
        for o in self.objects:
            n = counts.get(o.kind, 0)
            counts[o.kind] = n + 1
            out.append(o.name or (o.kind if n == 0 else f"{o.kind}_{n}"))
        return out

    def surface(self, name: str) -> SurfacePlacement:
        return next(s for s in self.surfaces if s.name == name)


class ResolvedObject(BaseModel):
    """An object instance with its world pose fixed (after the seeded draws)."""

    name: str
    kind: str
    pos_m: tuple[float, float, float]
    yaw_rad: float
    surface: str
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    spec: ObjectSpec | None = None             # the instance's object (scaled, material); None: OBJECTS[kind]

    @property
    def quat_wxyz(self) -> tuple[float, float, float, float]:
        """Orientation: roll about x, then pitch about y, then yaw about the world's z."""
        if self.roll_rad == 0.0 and self.pitch_rad == 0.0:
            return (math.cos(self.yaw_rad / 2), 0.0, 0.0, math.sin(self.yaw_rad / 2))
        cr, sr = math.cos(self.roll_rad / 2), math.sin(self.roll_rad / 2)
        cp, sp = math.cos(self.pitch_rad / 2), math.sin(self.pitch_rad / 2)
        cy, sy = math.cos(self.yaw_rad / 2), math.sin(self.yaw_rad / 2)
        return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)

    def object_spec(self) -> ObjectSpec:
        return self.spec if self.spec is not None else OBJECTS[self.kind]


def _rot_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _euler_xyz(e) -> np.ndarray:
    """MJCF ``euler`` with the default xyz sequence (rotating axes)."""
    a, b, c = e
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    rx = np.array([[1.0, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1.0, 0], [-sb, 0, cb]])
    rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1.0]])
    return rx @ ry @ rz


def lowest_z_m(spec: ObjectSpec, rot: np.ndarray) -> float:
    """The lowest point of the object's parts, rotated by ``rot`` about its origin (exact support
    of each primitive along -z)."""
    low = math.inf
    for p in spec.parts:
        r = rot @ _euler_xyz(p.euler)
        cz = float((rot @ np.asarray(p.pos))[2])
        zr = r[2]                                   # how each local axis projects on world z
        if p.type == "box":
            h = sum(abs(zr[i]) * p.size[i] for i in range(3))
        elif p.type == "cylinder":
            h = abs(zr[2]) * p.size[1] + p.size[0] * math.sqrt(max(0.0, 1 - zr[2] ** 2))
        elif p.type == "capsule":
            h = abs(zr[2]) * p.size[1] + p.size[0]
        elif p.type == "sphere":
            h = p.size[0]
        elif p.type == "ellipsoid":
            h = math.sqrt(sum((zr[i] * p.size[i]) ** 2 for i in range(3)))
        else:
            raise ValueError(f"no support function for {p.type}")
        low = min(low, cz - h)
    return low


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
            ss = sp.spec()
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
            x, y = x + jit[0], y + jit[1]
            # on a rug: on its top (a file without floor regions is placed as it always was)
            z += max((r.thickness_m for r in sc.floor_regions if r.contains(x, y)), default=0.0)
            pos = (x, y, z + 0.0005)
            surface = ""
        n = counts.get(o.kind, 0)
        counts[o.kind] = n + 1
        name = o.name or (o.kind if n == 0 else f"{o.kind}_{n}")
        spec = o.spec()
        roll, pitch = math.radians(o.roll_deg), math.radians(o.pitch_deg)
        if o.tilted:  # rest its lowest point on the surface
            pos = (pos[0], pos[1], pos[2] - lowest_z_m(spec, _rot_rpy(roll, pitch, yaw)))
        out.append(ResolvedObject(name=name, kind=o.kind, pos_m=pos, yaw_rad=yaw, surface=surface, roll_rad=roll,
                                  pitch_rad=pitch, spec=None if spec is OBJECTS[o.kind] else spec))
    names = [r.name for r in out]
    if len(set(names)) != len(names):
        raise ValueError("object instance names must be unique")
    return out


if __name__ == "__main__":
    sc = load(sys.argv[1] if len(sys.argv) > 1 else "phone_on_table")
    print(sc.model_dump_json(indent=2))
    for r in resolve_objects(sc):
        print(r)
