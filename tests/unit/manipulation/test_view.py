"""`view.clear_view_carriage_m`: the carriage height at which the folded arm (and a held object)
is out of the cameras' line of sight to a point -- against the folded fingertips' own geometry."""

from __future__ import annotations

import numpy as np

from services.common.robot import RobotDescription
from services.manipulation.config import ViewConfig
from services.manipulation.kinematics import fingertips_in_base
from services.manipulation.view import clear_view_carriage_m, folded_occluders, view_cameras_m

RD = RobotDescription.default()
Q = RD.arm.q_home_rad
V = ViewConfig()


def _carriage(point, carriage_m, holding):
    occ = folded_occluders(Q, RD, holding=holding, held_reach_m=V.held_reach_m, held_radius_m=V.held_radius_m)
    return clear_view_carriage_m(point, carriage_m, occ, view_cameras_m(RD), RD, clearance_m=V.clearance_m,
                                 floor_clearance_m=V.floor_clearance_m)


def _ray_z(cam, point, x):
    cam, point = np.asarray(cam, float), np.asarray(point, float)
    s = (x - cam[0]) / (point[0] - cam[0])
    return cam[2] + s * (point[2] - cam[2])


def test_a_held_object_at_the_screen_height_hides_a_low_table_ahead_and_the_carriage_goes_below_the_line():
    point = (1.0, 0.0, 0.45)    # the two-step's 1.0 m, a 0.45 m table
    h = _carriage(point, 0.90, holding=True)
    assert h is not None and RD.zenither.min_height_m <= h < 0.90
    # at that height the fingertips and the object reaching past them lie below the omni line
    omni = RD.omni_in_base()[:3, 3]
    tips = fingertips_in_base(Q, h, RD)
    for x in (tips[0], tips[0] + V.held_reach_m):
        assert tips[2] + V.held_radius_m <= _ray_z(omni, point, x) + 1e-6
    # ... and the view is clear there: nothing more to do
    assert _carriage(point, h, holding=True) is None


def test_the_empty_folded_arm_hides_a_tall_table_only_at_the_screen_height():
    point = (1.0, 0.0, 0.90)
    h = _carriage(point, 0.90, holding=False)
    assert h is not None and h < 0.90
    assert _carriage(point, 0.30, holding=False) is None   # the start pose's carriage: clear


def test_a_held_object_needs_a_lower_carriage_than_the_empty_arm():
    point = (1.0, 0.0, 0.57)
    assert _carriage(point, 0.90, holding=True) < _carriage(point, 0.90, holding=False)


def test_a_point_off_to_the_side_or_above_the_arm_needs_no_move():
    assert _carriage((1.0, 0.8, 0.45), 0.90, holding=True) is None    # 39 deg to the left: not past the arm
    assert _carriage((1.0, 0.0, 1.60), 0.30, holding=True) is None    # a wall point above the folded arm
    assert _carriage((-1.0, 0.0, 0.45), 0.90, holding=True) is None   # behind the cameras


def test_never_so_low_that_the_held_object_meets_the_floor():
    h = _carriage((0.6, 0.0, 0.0), 0.90, holding=True)   # a floor point 0.6 m ahead: down to the lowest allowed
    occ = folded_occluders(Q, RD, holding=True, held_reach_m=V.held_reach_m, held_radius_m=V.held_radius_m)
    assert h is not None
    assert min(o.centre_m[2] + h - o.radius_m for o in occ) >= V.floor_clearance_m - 1e-9
