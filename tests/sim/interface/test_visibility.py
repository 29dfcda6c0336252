"""`eval.visibility`: which points of person_and_wall the robot's cameras can see (the interface
bench scores detection over those only, issue 9)."""

from __future__ import annotations

import numpy as np
import pytest

from eval.visibility import aim_point, visibility
from services.sim.world import SimWorld


@pytest.fixture(scope="module")
def world():
    w = SimWorld("person_and_wall")
    yield w
    w.close()


def test_open_floor_table_and_wall_in_front_are_visible(world):
    for p in [(1.5, -0.42, 0.0), (1.35, 1.5, 0.89), (1.08, -1.32, 0.40)]:
        v = visibility(world, p)
        assert v.visible, (p, v)


def test_floor_behind_the_seated_person_is_not(world):
    v = visibility(world, (3.1, 0.12, 0.0))
    assert v.in_omni_view and not v.omni_line_of_sight and not v.visible


def test_wall_above_the_front_omni_view_is_seen_by_the_side_view(world):
    v = visibility(world, (0.96, 1.5, 1.45), omni_cameras=("omni",))
    assert not v.in_omni_view and not v.visible
    assert visibility(world, (0.96, 1.5, 1.45), omni_cameras=("omni_left",)).in_omni_view


def test_the_floor_beside_the_robot_is_in_a_side_view_only(world):
    p = (0.0, -1.0, 0.0)  # 90 deg to the right: outside the 115 deg front view
    assert not visibility(world, p, omni_cameras=("omni",)).in_omni_view
    assert visibility(world, p, omni_cameras=("omni_right",)).in_omni_view and visibility(world, p).in_omni_view


def test_the_aimed_point_is_where_the_laser_lands(world):
    p, reached = aim_point(world, (1.5, -0.42, 0.0))
    assert reached and np.allclose(p, (1.5, -0.42, 0.0))
    # a table point hidden from the user's hand behind the medicine box: the spot lands on the box
    p, reached = aim_point(world, (1.21, -1.17, 0.40))
    assert not reached and p[2] > 0.41
