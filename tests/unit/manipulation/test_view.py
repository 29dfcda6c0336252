"""`view.clear_view_carriage_m`: the carriage height at which the folded arm (and a held object)
is out of the cameras' line of sight to a point -- against the folded fingertips' own geometry."""

from __future__ import annotations

import numpy as np

from services.common.robot import RobotDescription
from services.manipulation.config import ViewConfig
from services.manipulation.kinematics import fingertips_in_base
from services.manipulation.kinematics import solve_overhead
from services.manipulation.view import (blocked_carriage_intervals, carry_carriage_m, clear_view_carriage_m, folded_occluders,
                                        view_cameras_m)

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


def _carry(points, carriage_m, q):
    occ = folded_occluders(q, RD, holding=True, held_reach_m=V.held_reach_m, held_radius_m=V.held_radius_m)
    return carry_carriage_m(points, carriage_m, occ, view_cameras_m(RD), RD, clearance_m=V.clearance_m,
                            floor_clearance_m=V.floor_clearance_m)


FLOOR_AHEAD = [(d, 0.0, 0.0) for d in (1.5, 2.0, 3.0)]
HELD_OUT = solve_overhead((0.45, 0.0), 0.84, 0.0, 0.82, RD).q_rad   # a 0.72 m table's grasp, lifted


def test_carry_lowers_an_arm_held_out_until_the_floor_ahead_is_in_view():
    plan = _carry(FLOOR_AHEAD, 0.90, HELD_OUT)
    assert plan.in_view_before < plan.total and plan.in_view == plan.total, plan
    assert plan.carriage_m is not None and plan.carriage_m < 0.90
    # there, nothing left to do
    again = _carry(FLOOR_AHEAD, plan.carriage_m, HELD_OUT)
    assert again.carriage_m is None and again.in_view == again.total


def test_carry_stays_when_the_view_is_clear_or_no_height_sees_more():
    low = solve_overhead((0.45, 0.0), 0.12, 0.0, 0.10, RD).q_rad   # a floor grasp, before the back-away
    assert _carry(FLOOR_AHEAD, 0.10, low).carriage_m is None         # not moved for the floor clearance
    behind = [(-2.0, 0.0, 0.0)]
    plan = _carry(behind, 0.90, HELD_OUT)
    assert plan.carriage_m is None and plan.in_view == plan.in_view_before == 1


def test_carry_sees_the_most_points_when_not_all_can_be():
    # a floor point 0.6 m ahead is under the arm at every height; the far ones decide
    plan = _carry([(0.6, 0.0, 0.0)] + FLOOR_AHEAD, 0.90, HELD_OUT)
    assert plan.in_view == plan.total - 1 and plan.carriage_m is not None, plan
    occ = folded_occluders(HELD_OUT, RD, holding=True, held_reach_m=V.held_reach_m, held_radius_m=V.held_radius_m)
    assert min(o.centre_m[2] + plan.carriage_m - o.radius_m for o in occ) >= V.floor_clearance_m - 1e-9


def _hidden(point, carriage_m, q) -> bool:
    occ = folded_occluders(q, RD, holding=True, held_reach_m=V.held_reach_m, held_radius_m=V.held_radius_m)
    return any(lo < carriage_m < hi for lo, hi in
               blocked_carriage_intervals(point, occ, view_cameras_m(RD), clearance_m=V.clearance_m))


def test_the_executives_carry_points_keep_a_seated_users_button_beside_the_robot_in_view():
    """`elle demo`'s delivery click (session 17: CI failed once, 1 of 2 runs here): after the
    back-away the user's button (the floor at their feet) was 0.84-0.92 m from the robot at
    19-34 deg in the runs that saw it, and hidden behind the held object in the one that did not.
    With the points 1.5-3 m ahead only, carry stopped at ~0.63 m, where the floor 0.9 m ahead
    is behind the arm and the object; the executive's points now include the floor 0.8 and 1.0 m
    ahead, and carry goes on down until it is in view, the table tops still in view."""
    from services.executive.config import carry_view_points
    from services.executive.config import ExecutiveConfig

    c = ExecutiveConfig()
    pts = carry_view_points(c.carry_view_distances_m, c.carry_view_bearings_deg, c.carry_view_heights_m)
    plan = _carry(pts, 0.90, HELD_OUT)
    assert plan.carriage_m is not None and plan.in_view == plan.total, plan
    far_only = _carry(carry_view_points((1.5, 2.0, 3.0), c.carry_view_bearings_deg, c.carry_view_heights_m), 0.90, HELD_OUT)
    for d, bearing_deg in ((0.9, 0.0), (0.9, 10.0), (0.85, -10.0)):
        b = np.radians(bearing_deg)
        p = (d * np.cos(b), d * np.sin(b), 0.0)
        assert _hidden(p, far_only.carriage_m, HELD_OUT), (p, far_only)
        assert not _hidden(p, plan.carriage_m, HELD_OUT), (p, plan)
