"""Can the simulated user see what a generated trial asks them to point at? (eval only: MuJoCo truth)

A lab subject stands or sits where they can see the object they are about to click: 003 sec V's
subjects pointed at objects in plain view. A generated scene can put the robot itself (its arm,
its mast) or a piece of furniture on the line from the user's hand to the target; the laser then
lands on the blocker, the click is 1-2 m from where the user aimed, and the trial measures the
generator, not the robot (session 6: fetch trial 2, the robot's arm between the seated user and
the phone on the floor, "table or wall?"). The generator (``eval.harness.generate``) asks
``user_sees`` of each drawn scene, at the robot's start pose, and redraws the user's place when
the answer is no.

What is checked is the trial's *first* click only (the target object, a floor point, or a
Post-it), from the hand the sim's pointer uses (``SimWorld.user_hand_world``: the seated
person's hand, else ``user_hand_m``), along the sim's own pointer ray (the person's body left
out, as the sim's pointer does). A later click (the delivery's button, the place table) happens
with the robot elsewhere and is not checked here.
"""

from __future__ import annotations

import tomllib
from typing import Any

import mujoco
import numpy as np

from eval.harness.generate import to_toml
from services.sim.scenario import Scenario, resolve_objects
from services.sim.world import SimWorld

_POINTER_GROUPS = np.array([1, 0, 1, 0, 0, 0], np.uint8)   # what the sim's pointer ray hits
_REACH_TOL_M = 0.03                                        # a ray ending this close to a point reaches it


def first_aim_world(world: SimWorld) -> tuple[np.ndarray, str]:
    """The first click's aimed point (as the harness's user aims: an object's centre) and the body
    whose hit counts as reaching it ('' for a point)."""
    sc = world.scenario
    if sc.target:
        pos = np.asarray(world.truth()["objects"][sc.target]["pos_m"], float)
        height = next(o.object_spec().height_m for o in resolve_objects(sc) if o.name == sc.target)
        return pos + (0.0, 0.0, height / 2), sc.target
    if sc.target_point_m is not None:
        return np.asarray(sc.target_point_m, float), ""
    if sc.walls and sc.walls[0].targets_m:
        w = sc.walls[0]
        s, zt = w.targets_m[0]
        d = np.subtract(w.end_m, w.start_m)
        u = d / float(np.hypot(*d))
        xy = np.asarray(w.start_m) + u * s + np.array([-u[1], u[0]]) * (w.thickness_m / 2 + 0.001)
        return np.array([xy[0], xy[1], zt]), ""
    raise ValueError(f"scenario {sc.name!r} names no target")


def pointer_hit(world: SimWorld, target_world: np.ndarray) -> tuple[float, str]:
    """The sim's jitter-free pointer ray from the user's hand toward ``target_world``: the distance
    to the first thing it hits (inf for none) and that thing's body name."""
    hand = world.user_hand_world()
    d = np.asarray(target_world, float) - hand
    u = d / float(np.linalg.norm(d))
    person = world.m.body("person").id if world.scenario.person is not None else -1
    gid = np.zeros(1, np.int32)
    dist = mujoco.mj_ray(world.m, world.d, hand, u, _POINTER_GROUPS, 1, person, gid)
    if dist < 0 or gid[0] < 0:
        return float("inf"), ""
    return float(dist), world.m.body(int(world.m.geom_bodyid[gid[0]])).name


def _scenario(d: dict[str, Any]) -> Scenario:
    """A generated dict as the sim loads it (through its TOML, as the files are written)."""
    return Scenario.model_validate(tomllib.loads(to_toml(d)))


def user_sees(d: dict[str, Any]) -> bool:
    """Whether the user's laser, aimed at the generated trial's first target from where the scene
    puts them, lands on it (the object itself, or within 3 cm of a point) with the robot at its start."""
    world = SimWorld(_scenario(d))
    try:
        mujoco.mj_forward(world.m, world.d)
        target, body = first_aim_world(world)
        dist, hit = pointer_hit(world, target)
        if body:
            return hit == body
        return dist >= float(np.linalg.norm(target - world.user_hand_world())) - _REACH_TOL_M
    finally:
        world.close()
