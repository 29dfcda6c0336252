"""Behaviour selection of the Clickable World (003 sec IV, Fig. 2) as a pure cascade.

The paper's decision process is "a manually constructed cascade of classifiers ... Each module
in this cascade results in a difficult to reverse change in the robot and world state as the
robot attempts to collect more information" (003 sec III). So `decide` is called repeatedly: it
returns either a behaviour, a refusal with a reason for the user, or the next piece of context it
needs (a `Need`); the executive gathers that context (which may move the robot: going closer
before the table/wall classifier) and calls `decide` again with it filled in.

    Free_To_Grasp:
        farther than the two-step distance (and not yet a second click) -> need two_step
        click below 0.3 m (floor)  -> need objects -> object within t: Grasp_On_Floor
                                                      else:             Follow_Laserpoint
        above 0.3 m                -> need classify (go closer, zenither sweep)
                                      -> table: Grasp_On_Table; wall: Reachout_And_Touch
    Object_In_Gripper:
        need face (a face within the cylinder of radius t_f) -> Deliver_To_Person
        farther than the two-step distance -> need two_step
        below 0.3 m -> Follow_Laserpoint
        above       -> need classify -> table: Deliver_To_Table; wall: refused (nothing to do)

Pure: no bus, no clock. Units: metres, the click in ``base`` at the time of the decision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

NeedName = Literal["two_step", "objects", "classify", "face"]


@dataclass(frozen=True)
class SelectionConfig:
    """The cascade's thresholds (the executive's config carries them with their sources)."""

    floor_height_m: float = 0.30        # 003 sec IV-A: "less than a threshold height (currently 30 cm)"
    two_step_distance_m: float = 1.0    # 002 sec 4.2, 003 sec IV: "further than a threshold distance"
    object_radius_t_m: float = 0.15     # 003 sec IV-D: t, "specified by the interface designer"
    max_height_m: float = 1.25          # the highest click the fingertips can reach (robot description)
    max_distance_m: float = 8.0         # the interface's bound on a click's distance


@dataclass(frozen=True)
class Context:
    """What is known so far about a click. ``None`` = not yet known."""

    robot_state: str                               # Free_To_Grasp / Object_In_Gripper / unknown
    click_base_m: tuple[float, float, float]
    second_click: bool = False                     # this click is (or follows) the two-step's second
    face_near: bool | None = None
    object_distance_m: float | None = None         # horizontal distance click -> nearest object (inf: none)
    surface: Literal["table", "wall"] | None = None

    def with_(self, **kw: object) -> "Context":
        return replace(self, **kw)


@dataclass(frozen=True)
class Decision:
    kind: Literal["behaviour", "need", "refuse"]
    behaviour: str = ""
    need: NeedName | str = ""
    reason: str = ""

    @staticmethod
    def run(name: str, why: str) -> "Decision":
        return Decision("behaviour", behaviour=name, reason=why)

    @staticmethod
    def ask(need: NeedName, why: str) -> "Decision":
        return Decision("need", need=need, reason=why)

    @staticmethod
    def refuse(reason: str) -> "Decision":
        return Decision("refuse", reason=reason)


def horizontal_distance_m(p: tuple[float, float, float]) -> float:
    return math.hypot(p[0], p[1])


def on_floor(p: tuple[float, float, float], cfg: SelectionConfig) -> bool:
    """003 sec IV-A: a click lower than ``floor_height_m`` is on the floor."""
    return p[2] < cfg.floor_height_m


def validate(ctx: Context, cfg: SelectionConfig) -> str | None:
    """A reason (for a person) why the click cannot be acted on at all, or None."""
    p = ctx.click_base_m
    if len(p) != 3 or not all(math.isfinite(v) for v in p):
        return "the point you selected is not a valid 3D point"
    if ctx.robot_state not in ("Free_To_Grasp", "Object_In_Gripper"):
        return "I do not know whether I am holding something (no gripper state from manipulation)"
    if p[2] > cfg.max_height_m:
        return f"the point you selected is {p[2]:.2f} m high; I can reach only {cfg.max_height_m:.2f} m"
    if p[2] < -0.10:
        return "the point you selected is below the floor"
    d = horizontal_distance_m(p)
    if d > cfg.max_distance_m:
        return f"the point you selected is {d:.1f} m away; I act on points within {cfg.max_distance_m:.0f} m"
    return None


def decide(ctx: Context, cfg: SelectionConfig = SelectionConfig()) -> Decision:
    """The next step of the 003 Fig. 2 cascade for this click (see the module docstring)."""
    bad = validate(ctx, cfg)
    if bad is not None:
        return Decision.refuse(bad)
    p = ctx.click_base_m
    far = horizontal_distance_m(p) > cfg.two_step_distance_m and not ctx.second_click
    floor = on_floor(p, cfg)
    if ctx.robot_state == "Object_In_Gripper":
        if ctx.face_near is None:
            return Decision.ask("face", "holding an object: is the click at a person?")
        if ctx.face_near:
            return Decision.run("Deliver_To_Person", "a face is near the click")
        if far:
            return Decision.ask("two_step", f"the click is more than {cfg.two_step_distance_m:.1f} m away")
        if floor:
            return Decision.run("Follow_Laserpoint", f"no face near the click and it is below {cfg.floor_height_m:.2f} m")
        if ctx.surface is None:
            return Decision.ask("classify", "above the floor: table or wall?")
        if ctx.surface == "table":
            return Decision.run("Deliver_To_Table", "the click is on a table")
        return Decision.refuse("I am holding something and you pointed at a wall: I can only put it on a table, "
                               "give it to a person, or drive to a point on the floor")
    # Free_To_Grasp
    if far:
        return Decision.ask("two_step", f"the click is more than {cfg.two_step_distance_m:.1f} m away")
    if floor:
        if ctx.object_distance_m is None:
            return Decision.ask("objects", "a floor click: is there an object near it?")
        if ctx.object_distance_m <= cfg.object_radius_t_m:
            return Decision.run("Grasp_On_Floor", f"an object {ctx.object_distance_m * 100:.0f} cm from the click")
        return Decision.run("Follow_Laserpoint", "no object near the click on the floor")
    if ctx.surface is None:
        return Decision.ask("classify", "above the floor: table or wall?")
    if ctx.surface == "table":
        return Decision.run("Grasp_On_Table", "the click is on a table")
    return Decision.run("Reachout_And_Touch", "the click is on a wall")
