"""The point behaviours' base goals (services/navigation/goals.py): pure geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.navigation.goals import reference_to_target, standoff_goal, wall_goal


def test_follow_puts_the_front_on_the_floor_point():
    """003 Fig. 8: the front (0.2 m ahead of the base origin) just reaches the point."""
    g = standoff_goal((2.0, 1.0), (0.0, 1.0), 0.0, 0.2)
    assert (g.x_m, g.y_m) == pytest.approx((1.8, 1.0))
    assert g.heading_rad == pytest.approx(0.0) and g.distance_m == pytest.approx(1.8)
    d, b = reference_to_target((2.0, 1.0), (g.x_m, g.y_m, g.heading_rad), 0.2)
    assert d == pytest.approx(0.0, abs=1e-12)


def test_standoff_on_a_diagonal_and_a_target_already_close():
    g = standoff_goal((1.0, 1.0), (0.0, 0.0), 0.35, 0.26)
    back = 0.35 + 0.26
    assert math.hypot(1.0 - g.x_m, 1.0 - g.y_m) == pytest.approx(back)
    assert g.heading_rad == pytest.approx(math.pi / 4)
    d, b = reference_to_target((1.0, 1.0), (g.x_m, g.y_m, g.heading_rad), 0.26)
    assert d == pytest.approx(0.35) and b == pytest.approx(0.0, abs=1e-9)
    near = standoff_goal((0.0, 0.3), (0.0, 0.0), 0.35, 0.26)  # closer than 0.61: only turn to face it
    assert (near.x_m, near.y_m, near.distance_m) == (0.0, 0.0, 0.0) and near.heading_rad == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError):
        standoff_goal((0.0, 0.0), (0.0, 0.0), 0.35, 0.26)


@pytest.mark.parametrize("wall_yaw", [0.0, 0.4, -1.1])
def test_wall_goal_stands_on_the_normal_through_the_click(wall_yaw):
    """003 sec IV-A: perpendicular to the wall, facing the click's foot on the wall line, the
    reference point at the standoff."""
    d = np.array([math.cos(wall_yaw), math.sin(wall_yaw)])      # along the wall
    n = np.array([-d[1], d[0]])                                  # toward the robot
    foot = np.array([0.5, 2.0])
    click = foot + 0.7 * d + 0.03 * n                            # a click a little off the wall
    robot = foot + 1.5 * n - 0.2 * d
    g, target = wall_goal(click, foot, n, robot, 0.40, 0.26)
    assert float((target - foot) @ n) == pytest.approx(0.0, abs=1e-12), "the target is on the wall line"
    assert float((target - foot) @ d) == pytest.approx(0.7)
    assert math.cos(g.heading_rad) * n[0] + math.sin(g.heading_rad) * n[1] == pytest.approx(-1.0), "faces the wall"
    dist, bearing = reference_to_target(target, (g.x_m, g.y_m, g.heading_rad), 0.26)
    assert dist == pytest.approx(0.40) and bearing == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError):
        wall_goal(click, foot, (0.0, 0.0), robot, 0.4, 0.26)
