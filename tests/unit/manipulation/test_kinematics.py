"""The overhead action's kinematics (001 sec 4.4, Fig. 8) against the robot description: every
point of the workspace at every surface height of 001 Table 1 is solved with the last link
vertical, the fingertips where asked and the fingers at the asked yaw (checked by the forward
kinematics of the chain the sim builds); points outside the workspace are refused with the reason."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.common.kinematics import fk_tcp_in_arm_base, finger_yaw_rad
from services.common.robot import RobotDescription
from services.manipulation.config import ManipulationConfig
from services.manipulation.kinematics import (
    OutsideWorkspace, carriage_for_surface, fingertips_in_base, plan_overhead, roll_near, solve_overhead, tip_offset_m,
)

RD = RobotDescription.default()
CFG = ManipulationConfig()
WS, G = CFG.workspace, CFG.grasp
TABLE1_HEIGHTS = (0.0, 0.385, 0.40, 0.57, 0.63, 0.715, 0.73, 0.735, 0.75, 0.86)


def plan(xy, yaw, surface):
    return plan_overhead(xy, yaw, surface, RD, radius_min_m=WS.radius_min_m, radius_max_m=WS.radius_max_m,
                         half_angle_deg=WS.half_angle_deg, laser_above_m=WS.laser_above_surface_m,
                         start_above_m=G.start_above_surface_m, bottom_below_m=G.descend_below_surface_m)


def workspace_points():
    ab = RD.arm_base_in_base(0.5)[:3, 3]
    for r in np.linspace(0.10, 0.35, 6):
        for a in np.radians(np.linspace(-45, 45, 7)):
            yield (ab[0] + r * math.cos(a), ab[1] + r * math.sin(a)), float(r), float(a)


def test_tip_offset_is_the_descriptions():
    # the TCP is 2 cm above the fingertips (robot description: wrist -> TCP 0.18, wrist -> palm 0.10, fingers 0.10)
    assert tip_offset_m(RD) == pytest.approx(0.02)


@pytest.mark.parametrize("surface", TABLE1_HEIGHTS)
def test_the_whole_workspace_and_descent_is_reachable(surface):
    for xy, _r, a in workspace_points():
        yaw = (a + 0.7) % math.pi
        p = plan(xy, yaw, surface)
        assert p.carriage_m == pytest.approx(carriage_for_surface(surface, WS.laser_above_surface_m, RD))
        for pose, z in ((p.start, surface + G.start_above_surface_m), (p.bottom, surface - G.descend_below_surface_m)):
            t = fk_tcp_in_arm_base(pose.q_rad, RD.arm)
            assert t[2, 0] == pytest.approx(-1.0, abs=1e-9)               # the last link points straight down
            tips = fingertips_in_base(pose.q_rad, pose.carriage_m, RD)
            np.testing.assert_allclose(tips, [xy[0], xy[1], z], atol=1e-9)
            assert finger_yaw_rad(pose.q_rad, RD.arm) == pytest.approx(yaw, abs=1e-9)
            assert np.all(pose.q_rad >= np.asarray(RD.arm.q_min_rad)) and np.all(pose.q_rad <= np.asarray(RD.arm.q_max_rad))


@pytest.mark.parametrize("dr,da_deg,words", [(-0.02, 0, "cm from the manipulator"), (0.02, 0, "cm from the manipulator"),
                                             (0.0, 50, "deg from the robot's forward axis")])
def test_outside_the_workspace_is_refused_with_the_reason(dr, da_deg, words):
    ab = RD.arm_base_in_base(carriage_for_surface(0.715, WS.laser_above_surface_m, RD))[:3, 3]
    r = (WS.radius_min_m if dr < 0 else WS.radius_max_m) + dr if dr else 0.25
    a = math.radians(da_deg)
    with pytest.raises(OutsideWorkspace) as ei:
        plan((ab[0] + r * math.cos(a), ab[1] + r * math.sin(a)), 0.0, 0.715)
    assert words in ei.value.reason and "001 Fig. 8" in ei.value.reason


@pytest.mark.parametrize("bad", [(float("nan"), 0.0), (0.5, float("inf"))])
def test_not_a_number_is_refused(bad):
    with pytest.raises(OutsideWorkspace) as ei:
        plan(bad, 0.0, 0.0)
    assert "not a number" in ei.value.reason
    with pytest.raises(OutsideWorkspace):
        plan((0.5, 0.0), float("nan"), 0.0)


def test_a_point_out_of_the_arms_reach_is_refused():
    # carriage at its top (0.925 m) cannot bring the fingertips 1.5 m up
    with pytest.raises(OutsideWorkspace) as ei:
        solve_overhead((0.5, 0.0), 1.5, 0.0, 0.925, RD)
    assert "cannot reach" in ei.value.reason


def test_high_surfaces_clamp_the_carriage():
    assert carriage_for_surface(0.86, 0.10, RD) == pytest.approx(RD.zenither.max_height_m)
    assert carriage_for_surface(-0.5, 0.10, RD) == pytest.approx(RD.zenither.min_height_m)


# -- the eye-in-hand look (002 sec 4.4.1) ---------------------------------------------------------
@pytest.mark.parametrize("xy", [(0.45, 0.05), (0.40, -0.15), (0.60, 0.10), (0.43, 0.0)])
@pytest.mark.parametrize("yaw", [0.0, 0.4, 1.55, 2.0, 3.0])
@pytest.mark.parametrize("surface", [0.0, 0.715])
def test_the_hand_camera_goes_30_cm_above_the_point_looking_down(xy, yaw, surface):
    from services.manipulation.kinematics import hand_camera_in_base, solve_camera_over

    rd = RobotDescription.default()
    carriage = carriage_for_surface(surface, 0.10, rd)
    pose = solve_camera_over(xy, surface + 0.30, yaw, carriage, rd)
    t = hand_camera_in_base(pose.q_rad, carriage, rd)
    assert np.allclose(t[:3, 3], (*xy, surface + 0.30), atol=1e-3)
    assert t[2, 2] < -0.999                          # the optical axis straight down
    assert np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-9)
    lo, hi = np.asarray(rd.arm.q_min_rad), np.asarray(rd.arm.q_max_rad)
    assert np.all(pose.q_rad >= lo - 1e-9) and np.all(pose.q_rad <= hi + 1e-9)
    # the camera rides on the wrist, behind the fingertips: 13 cm above them
    tips = pose.tips_in_base(rd)
    behind = rd.arm.wrist_to_palm_m + rd.gripper.finger_length_m - rd.hand_camera.offset_from_wrist_m[0]
    assert t[2, 3] - tips[2] == pytest.approx(behind, abs=1e-6)


def test_the_hand_camera_refuses_a_point_out_of_reach():
    from services.manipulation.kinematics import solve_camera_over

    rd = RobotDescription.default()
    with pytest.raises(OutsideWorkspace, match="hand camera"):
        solve_camera_over((1.5, 0.0), 0.30, 0.0, 0.10, rd)
    with pytest.raises(OutsideWorkspace, match="not a number"):
        solve_camera_over((float("nan"), 0.0), 0.30, 0.0, 0.10, rd)


def test_a_recentre_near_the_rolls_end_keeps_the_wrist_from_flipping():
    """The closing axis nearly radial puts the overhead roll near +-pi/2, where `solve_overhead`
    wraps it: a 2 cm sideways move of the point (a recentre) would turn the wrist by pi mid-grasp.
    `roll_near` keeps the roll nearest the last one, the same fingertips and closing axis."""
    ab = RD.arm_base_in_base(0.5)[:3, 3]
    xy = np.array([ab[0] + 0.25, ab[1]])
    yaw = 0.0                                  # the closing axis along the arm's radial direction
    a = solve_overhead(xy, 0.75, yaw, 0.5, RD).q_rad
    flipped = None
    for dy in np.linspace(-0.02, 0.02, 9):
        b = solve_overhead(xy + (0.0, dy), 0.75, yaw, 0.5, RD).q_rad
        if abs(b[4] - a[4]) > math.pi / 2:
            flipped = b
            near = roll_near(b, a, RD)
            assert abs(near[4] - a[4]) < 0.3
            assert np.allclose(fingertips_in_base(near, 0.5, RD), fingertips_in_base(b, 0.5, RD), atol=1e-9)
            assert finger_yaw_rad(near) == pytest.approx(finger_yaw_rad(b), abs=1e-9)
    assert flipped is not None, "the raw solution should flip somewhere along the 4 cm"
    assert np.array_equal(roll_near(a, a, RD), a)


def test_the_held_offset_in_the_fingers_frame_puts_the_centre_on_the_goal_whatever_the_hand_yaw():
    from services.manipulation.grasp import gripper_xy_for_place, held_offset_in_fingers

    centre, grasped = np.array([0.50, 0.10]), np.array([0.45, 0.16])   # held by the rim, 7.8 cm off
    for yaw_grasp in (0.3, 2.0, -2.8):
        off = held_offset_in_fingers(centre, grasped, yaw_grasp)
        assert np.hypot(*off) == pytest.approx(np.hypot(*(centre - grasped)))
        # the same hand direction: the grasp point goes where it was relative to the centre
        assert gripper_xy_for_place(centre, off, yaw_grasp) == pytest.approx(grasped)
        # the hand turned by a: the centre is carried around the grasp point by a
        a, goal = 1.1, np.array([0.40, -0.05])
        g = gripper_xy_for_place(goal, off, yaw_grasp + a)
        d0, d1 = centre - grasped, goal - g
        assert np.hypot(*d1) == pytest.approx(np.hypot(*d0))
        turn = math.atan2(d1[1], d1[0]) - math.atan2(d0[1], d0[0])
        assert abs((turn - a + math.pi) % (2 * math.pi) - math.pi) < 1e-9


def test_hand_yaw_tells_a_half_turn_that_finger_yaw_does_not():
    from services.common.kinematics import finger_yaw_rad, hand_yaw_rad

    rd = RobotDescription.default()
    q = np.array(solve_overhead((0.55, 0.05), 0.3, 0.4, 0.5, rd).q_rad)
    q_flipped = q.copy()
    q_flipped[4] += math.pi
    assert finger_yaw_rad(q) == pytest.approx(finger_yaw_rad(q_flipped), abs=1e-9)
    dy = (hand_yaw_rad(q) - hand_yaw_rad(q_flipped)) % (2 * math.pi)
    assert dy == pytest.approx(math.pi, abs=1e-9)
