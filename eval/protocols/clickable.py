"""003 Fig. 10/11 (sec V): 5 subjects x 3 trials of each behaviour: ``drive`` (Follow_Laserpoint to a
floor point), ``place`` (grasp an object, then Deliver_To_Table on a clicked second table, the
generator's ``place_table`` where the robot faces after the grasp), ``deliver``
(grasp, then Deliver_To_Person on a click on the face), ``touch`` (Reachout_And_Touch on a Post-it).
A task's trial succeeds when its last stage does; a place or deliver trial also needs the grasp."""

from __future__ import annotations

import math

from eval.harness.core import Aim, paper
from eval.protocols import checks
from eval.protocols.base import Protocol, judge_sequence

PLACE_SURFACE = "place_table"      # the generator's table to place on (eval.harness.generate._add_place_table)
PAPER_KEY = {"drive": "driving", "place": "placing", "deliver": "delivery", "touch": "touching"}


def surface_point(surf, behind_edge_m: float, lateral_m: float) -> tuple[float, float, float]:
    """A point on a surface's top, ``behind_edge_m`` behind its front edge and ``lateral_m`` along
    it (the surface frame's +y), in the world."""
    c, s = math.cos(math.radians(surf.yaw_deg)), math.sin(math.radians(surf.yaw_deg))
    lx = -surf.spec().front_offset_m + behind_edge_m
    return (surf.x_m + c * lx - s * lateral_m, surf.y_m + s * lx + c * lateral_m, surf.spec().top_z_m)


def place_alternatives(surf) -> tuple[tuple[float, float, float], ...]:
    """Other points of the place table's top the user may click when the robot hides the first
    (15 and 25 cm behind the front edge, at the middle and up to 25 cm to either side, 10 cm
    inside the top's side edges and its back edge)."""
    spec = surf.spec()
    half = max(0.0, min(0.25, (spec.width_m or 2 * spec.radius_m) / 2 - 0.1))
    deep = [d for d in (0.15, 0.25) if d <= max(0.15, (spec.depth_m or 2 * spec.radius_m) - 0.1)]
    pts = [surface_point(surf, d, lat) for d in deep for lat in (0.0, half, -half)]
    return tuple(dict.fromkeys(pts))[1:]


def _task(sc) -> str:
    for t in ("drive", "place", "deliver", "touch"):
        if f"_{t}" in sc.name:
            return t
    if sc.walls and any(w.targets_m for w in sc.walls):
        return "touch"
    if sc.target_point_m is not None:
        return "drive"
    return "deliver" if sc.person is not None else "place"


class Clickable(Protocol):
    name = "clickable"
    title = "003 Fig. 10/11: drive to, place, deliver, touch"
    stages = ("click", "grasp", "drive", "place", "deliver", "touch")
    groups = ("drive", "place", "deliver", "touch")

    def group_of(self, sc) -> str:
        return _task(sc)

    def stages_for(self, sc):
        t = _task(sc)
        return {"drive": ("click", "drive"), "touch": ("click", "touch"), "place": ("click", "grasp", "place"),
                "deliver": ("click", "grasp", "deliver")}[t]

    def default_target(self, sc) -> str:
        return "" if _task(sc) in ("drive", "touch") else super().default_target(sc)

    def aims(self, sc):
        t = _task(sc)
        if t == "drive":
            return [Aim("point", point_m=tuple(sc.target_point_m))]
        if t == "touch":
            return [Aim("postit", wall=0, index=0)]
        if t == "deliver":
            return [Aim("object", sc.target), Aim("face")]
        place = next((x for x in sc.surfaces if x.name == PLACE_SURFACE), None)
        if place is not None:
            # the table the generator put where the robot faces after its grasp: the user clicks its
            # top 15 cm behind the middle of its front edge (the edge that faces the robot)
            return [Aim("object", sc.target), Aim("point", point_m=surface_point(place, 0.15, 0.0),
                                                  alternatives_m=place_alternatives(place))]
        # a scene with no place table (scenario files written before it): back on the object's own table,
        # 25 cm to the side of where it was; after Grasp_On_Table's turn that table is behind the robot,
        # out of the omni camera's view, and the click seldom comes (session 6: 0 of 10)
        surf = sc.surface(next(o.on for o in sc.objects if (o.name or o.kind) == sc.target))
        return [Aim("object", sc.target), Aim("point", point_m=surface_point(surf, 0.12, -0.25))]

    def judge(self, ctx, outcomes) -> None:
        judge_sequence(ctx, outcomes, [("drive", checks.drove), ("touch", checks.touched), ("grasp", checks.grasp),
                                       ("place", checks.placed), ("deliver", checks.delivered)])

    def paper_table(self) -> dict:
        t = paper()["clickable_world"]
        return {g: {"success": t[PAPER_KEY[g]], "stages": {g: t[PAPER_KEY[g]]}} for g in self.groups}


PROTOCOL = Clickable()
