"""Where the base must stand for the point behaviours: pure geometry in ``odom`` (no bus).

Each function takes the target (a click, a face, a wall line) and the robot's position and
returns the base goal (x, y) and the heading that faces the target. A *reference* point of the
robot, ``ref_x_m`` ahead of the base origin on its axis, is what must end up ``distance_m`` from
the target: the footprint's front for Follow_Laserpoint (003 Fig. 8), the manipulator's mount
for the delivery approach (002 sec 4.5) and for the wall (003 sec IV-A).

    from services.navigation.goals import standoff_goal
    standoff_goal((2.0, 0.0), (0.0, 0.0), 0.0, 0.2)    # Follow: the front just reaches (2, 0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BaseGoal:
    x_m: float
    y_m: float
    heading_rad: float
    distance_m: float  # the base origin's distance to travel (straight line)


def standoff_goal(target_xy, robot_xy, distance_m: float, ref_x_m: float) -> BaseGoal:
    """The base goal on the line from the robot to the target from which the reference point
    (``ref_x_m`` ahead of the base origin) is ``distance_m`` short of the target, facing it.
    A target already closer than that: the goal is where the robot stands (turn to face only)."""
    t = np.asarray(target_xy, dtype=float)[:2]
    r = np.asarray(robot_xy, dtype=float)[:2]
    v = t - r
    d = float(np.hypot(*v))
    if d < 1e-9:
        raise ValueError("the target is at the robot's own position: no direction to face")
    u = v / d
    back = distance_m + ref_x_m
    heading = math.atan2(u[1], u[0])
    if d <= back:
        return BaseGoal(float(r[0]), float(r[1]), heading, 0.0)
    g = t - back * u
    return BaseGoal(float(g[0]), float(g[1]), heading, d - back)


def wall_goal(click_xy, foot_xy, normal_xy, robot_xy, distance_m: float, ref_x_m: float) -> tuple[BaseGoal, np.ndarray]:
    """Facing a wall perpendicular (003 sec IV-A): the wall line through ``foot_xy`` with unit
    ``normal_xy`` pointing to the robot's side; the target is the click projected onto the line;
    the base stands on the normal through it with the reference point ``distance_m`` from the
    wall, heading along -normal. Returns (goal, target on the wall)."""
    n = np.asarray(normal_xy, dtype=float)[:2]
    nn = float(np.hypot(*n))
    if nn < 1e-9:
        raise ValueError("the wall line has no normal")
    n = n / nn
    c = np.asarray(click_xy, dtype=float)[:2]
    f = np.asarray(foot_xy, dtype=float)[:2]
    target = c - float((c - f) @ n) * n
    g = target + (distance_m + ref_x_m) * n
    r = np.asarray(robot_xy, dtype=float)[:2]
    return BaseGoal(float(g[0]), float(g[1]), math.atan2(-n[1], -n[0]), float(np.hypot(*(g - r)))), target


def reference_to_target(target_xy, pose: tuple[float, float, float], ref_x_m: float) -> tuple[float, float]:
    """(distance, bearing) of the target from the reference point, the bearing from the base's
    heading: how well a behaviour ended, on the robot's own estimate."""
    x, y, th = pose
    rx, ry = x + ref_x_m * math.cos(th), y + ref_x_m * math.sin(th)
    dx, dy = float(target_xy[0]) - rx, float(target_xy[1]) - ry
    b = math.atan2(dy, dx) - th
    return math.hypot(dx, dy), math.atan2(math.sin(b), math.cos(b))
