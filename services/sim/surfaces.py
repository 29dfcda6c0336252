"""Catalog of the 12 flat surfaces of 001 Table 1 at the paper's measured heights.

Heights are the paper's (mirrored in /work/shared/eval/paper_results.yaml, checked by a test);
the footprints are ordinary furniture sizes. Each surface is a static body whose frame sits at
the centre of its top face, x pointing *away* from the robot's usual side: the "front edge" is
at local -x, ``front_offset_m`` from the centre, so a scenario can say "an object 10 cm behind
the front edge" (001 sec 5.1: objects 5-15 cm behind the front edge).

    python -m services.sim.surfaces     # prints the catalog
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict

from services.sim.materials import Material
from services.sim.mjcf import Registry, fmt

TABLE_TOP_THICKNESS_M = 0.03
LEG_RADIUS_M = 0.022
FLOOR_PATCH_THICKNESS_M = 0.003   # carpet pile / tile patch lying on the floor plane


class SurfaceSpec(BaseModel):
    model_config = ConfigDict(frozen=True)
    name: str
    kind: str                   # floor | rectangular_table | curved_edge_table | circular_table | counter | drawers_top
    height_m: float             # top of the surface above the floor (001 Table 1)
    depth_m: float = 0.0        # along local x (rectangular part)
    width_m: float = 0.0        # along local y
    radius_m: float = 0.0       # circular tables; the curved edge's radius
    material: Material = Material.DIFFUSE
    rgba: tuple[float, float, float, float] = (0.6, 0.45, 0.3, 1.0)

    @property
    def front_offset_m(self) -> float:
        """Distance from the top's centre to its front edge along local -x."""
        if self.kind == "circular_table":
            return self.radius_m
        if self.kind == "curved_edge_table":
            return self.depth_m / 2 + self.radius_m
        return self.depth_m / 2

    @property
    def top_z_m(self) -> float:
        return FLOOR_PATCH_THICKNESS_M if self.kind == "floor" else self.height_m


_CATALOG: tuple[SurfaceSpec, ...] = (
    SurfaceSpec(name="carpet_floor", kind="floor", height_m=0.000, depth_m=1.6, width_m=1.6, material=Material.CARPET, rgba=(0.45, 0.35, 0.3, 1)),
    SurfaceSpec(name="rect_table_1", kind="rectangular_table", height_m=0.715, depth_m=0.76, width_m=1.52, rgba=(0.62, 0.48, 0.32, 1)),
    SurfaceSpec(name="rect_table_2", kind="rectangular_table", height_m=0.400, depth_m=0.60, width_m=1.00, rgba=(0.7, 0.7, 0.68, 1)),
    SurfaceSpec(name="rect_table_3", kind="rectangular_table", height_m=0.385, depth_m=0.50, width_m=0.90, material=Material.DARK, rgba=(0.12, 0.1, 0.1, 1)),
    SurfaceSpec(name="rect_table_4", kind="rectangular_table", height_m=0.735, depth_m=0.80, width_m=1.60, rgba=(0.85, 0.85, 0.8, 1)),
    SurfaceSpec(name="rect_table_5", kind="rectangular_table", height_m=0.570, depth_m=0.60, width_m=1.20, rgba=(0.55, 0.4, 0.25, 1)),
    SurfaceSpec(name="curved_edge_table", kind="curved_edge_table", height_m=0.730, depth_m=0.50, width_m=1.00, radius_m=0.50, rgba=(0.75, 0.6, 0.4, 1)),
    SurfaceSpec(name="round_table_1", kind="circular_table", height_m=0.750, radius_m=0.45, rgba=(0.6, 0.45, 0.3, 1)),
    SurfaceSpec(name="round_table_2", kind="circular_table", height_m=0.735, radius_m=0.38, rgba=(0.9, 0.9, 0.88, 1)),
    SurfaceSpec(name="drawers_top", kind="drawers_top", height_m=0.630, depth_m=0.45, width_m=0.80, rgba=(0.5, 0.35, 0.2, 1)),
    SurfaceSpec(name="kitchen_counter", kind="counter", height_m=0.860, depth_m=0.62, width_m=1.50, material=Material.TILE, rgba=(0.8, 0.78, 0.72, 1)),
    SurfaceSpec(name="tiled_floor", kind="floor", height_m=0.000, depth_m=1.6, width_m=1.6, material=Material.TILE, rgba=(0.85, 0.85, 0.82, 1)),
)

SURFACES: dict[str, SurfaceSpec] = {s.name: s for s in _CATALOG}
TABLE1_SURFACES: tuple[str, ...] = tuple(s.name for s in _CATALOG)
# A scenario may also name a shape and give its own height and size (issue 13: 0.45, 0.52, 0.80 or
# 0.95 m tables); the template is the shape's first catalog entry.
SURFACE_SHAPES: dict[str, SurfaceSpec] = {}
for _s in _CATALOG:
    SURFACE_SHAPES.setdefault(_s.kind, _s.model_copy(update={"name": _s.kind}))


def surface_body_xml(reg: Registry, instance: str, spec: SurfaceSpec, x: float, y: float, yaw_rad: float) -> str:
    """Static body with the surface's geoms; frame at the centre of the top face."""
    t = TABLE_TOP_THICKNESS_M
    m = spec.material
    rgba = f'rgba="{fmt(*spec.rgba)}"'
    g: list[str] = []
    top_z = spec.top_z_m

    def legs(pts: list[tuple[float, float]]) -> None:
        h = spec.height_m - t
        for px, py in pts:
            g.append(reg.geom(f"{instance}_leg", Material.DIFFUSE,
                              f'type="cylinder" size="{fmt(LEG_RADIUS_M, h / 2)}" pos="{fmt(px, py, -t - h / 2)}" rgba="0.3 0.3 0.3 1"'))

    if spec.kind == "floor":
        g.append(reg.geom(f"{instance}_top", m, f'type="box" size="{fmt(spec.depth_m / 2, spec.width_m / 2, FLOOR_PATCH_THICKNESS_M / 2)}" pos="0 0 {fmt(-FLOOR_PATCH_THICKNESS_M / 2)}" {rgba}'))
    elif spec.kind == "rectangular_table":
        g.append(reg.geom(f"{instance}_top", m, f'type="box" size="{fmt(spec.depth_m / 2, spec.width_m / 2, t / 2)}" pos="0 0 {fmt(-t / 2)}" {rgba}'))
        dx, dy = spec.depth_m / 2 - 0.05, spec.width_m / 2 - 0.05
        legs([(dx, dy), (dx, -dy), (-dx, dy), (-dx, -dy)])
    elif spec.kind == "curved_edge_table":
        # A rectangle whose front is a half disk: the edge the robot approaches is curved.
        g.append(reg.geom(f"{instance}_top", m, f'type="box" size="{fmt(spec.depth_m / 2, spec.width_m / 2, t / 2)}" pos="0 0 {fmt(-t / 2)}" {rgba}'))
        g.append(reg.geom(f"{instance}_curve", m, f'type="cylinder" size="{fmt(spec.radius_m, t / 2)}" pos="{fmt(-spec.depth_m / 2, 0, -t / 2)}" {rgba}'))
        dx, dy = spec.depth_m / 2 - 0.05, spec.width_m / 2 - 0.05
        legs([(dx, dy), (dx, -dy), (-spec.depth_m / 2 - spec.radius_m * 0.6, 0.0), (-spec.depth_m / 2, dy), (-spec.depth_m / 2, -dy)])
    elif spec.kind == "circular_table":
        g.append(reg.geom(f"{instance}_top", m, f'type="cylinder" size="{fmt(spec.radius_m, t / 2)}" pos="0 0 {fmt(-t / 2)}" {rgba}'))
        h = spec.height_m - t
        g.append(reg.geom(f"{instance}_pedestal", Material.DIFFUSE, f'type="cylinder" size="{fmt(0.04, h / 2)}" pos="0 0 {fmt(-t - h / 2)}" rgba="0.3 0.3 0.3 1"'))
        g.append(reg.geom(f"{instance}_foot", Material.DIFFUSE, f'type="cylinder" size="{fmt(spec.radius_m * 0.6, 0.01)}" pos="0 0 {fmt(-spec.height_m + 0.01)}" rgba="0.3 0.3 0.3 1"'))
    elif spec.kind in ("drawers_top", "counter"):
        # Solid cabinet; the counter's top slab overhangs the cabinet front by 3 cm.
        body_h = spec.height_m - t
        inset = 0.03 if spec.kind == "counter" else 0.0
        g.append(reg.geom(f"{instance}_top", m, f'type="box" size="{fmt(spec.depth_m / 2, spec.width_m / 2, t / 2)}" pos="0 0 {fmt(-t / 2)}" {rgba}'))
        g.append(reg.geom(f"{instance}_cabinet", Material.DIFFUSE,
                          f'type="box" size="{fmt(spec.depth_m / 2 - inset / 2, spec.width_m / 2 - 0.01, body_h / 2)}" pos="{fmt(inset / 2, 0, -t - body_h / 2)}" rgba="0.55 0.4 0.28 1"'))
    else:
        raise ValueError(f"unknown surface kind {spec.kind}")
    quat = f"{math.cos(yaw_rad / 2):.6g} 0 0 {math.sin(yaw_rad / 2):.6g}"
    body = [f'<body name="{instance}" pos="{fmt(x, y, top_z)}" quat="{quat}">'] + ["  " + s for s in g] + ["</body>"]
    return "\n".join(body)


if __name__ == "__main__":
    for s in _CATALOG:
        print(f"{s.name:18s} {s.kind:18s} {s.height_m:.3f} m  front at {s.front_offset_m:.2f} m  {s.material.name.lower()}")
