"""The folded arm in the omni camera's view, in the sim's own model and renders: at navigation's
screen height (0.9 m) the folded arm hides a floor point 1.0 m straight ahead (the two-step's
second click); at the height `view.clear_view_carriage_m` picks the camera sees the spot; the arm
held out as a table grasp leaves it hides a floor point 2 m ahead until `view.carry_carriage_m`
lowers the carriage, where the floor 0.9 m ahead (the seated user's feet) is in view too. The
renders show the arm at all because every robot camera's near plane is 1 cm (it was the model's
0.56 m, which made the arm invisible to the head's cameras)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from eval.visibility import _base_to_world, _reaches
from services.manipulation.config import ViewConfig
from services.manipulation.kinematics import solve_overhead
from services.manipulation.view import carry_carriage_m, clear_view_carriage_m, folded_occluders, view_cameras_m
from services.sim.world import SimWorld

POINT = np.array([1.0, 0.0, 0.0])   # base = world: the robot at the origin facing +x in manip_calibrate


def _pose(world: SimWorld, carriage_m: float, q_rad=None) -> None:
    m, d, rd = world.m, world.d, world.rd
    d.qpos[m.jnt_qposadr[m.joint("zenither").id]] = carriage_m
    for n, q in zip(rd.arm.joint_names, rd.arm.q_home_rad if q_rad is None else q_rad):
        d.qpos[m.jnt_qposadr[m.joint(n).id]] = q
    mujoco.mj_forward(m, d)


def _spot_pixels(world: SimWorld, point=POINT) -> int:
    """Green spot pixels around where the point projects into the omni image (no noise)."""
    rd = world.rd
    frame = world.render("omni", noise=False)
    pc = np.linalg.inv(rd.omni_in_base()) @ np.append(point, 1.0)
    u = frame.fx * pc[0] / pc[2] + frame.cx
    v = frame.fy * pc[1] / pc[2] + frame.cy
    u0, v0 = int(round(u)), int(round(v))
    win = frame.rgb[max(v0 - 8, 0):v0 + 9, max(u0 - 8, 0):u0 + 9].astype(int)
    return int(np.sum((win[..., 1] > win[..., 0] + 60) & (win[..., 1] > win[..., 2] + 60)))


def test_the_folded_arm_hides_a_point_ahead_at_the_screen_height_and_not_at_the_height_picked():
    world = SimWorld("manip_calibrate")
    try:
        x, y, yaw = world.robot_pose_world()
        assert math.hypot(x, y) < 1e-6 and abs(yaw) < 1e-6
        rd, v = world.rd, ViewConfig()
        occ = folded_occluders(rd.arm.q_home_rad, rd, holding=False, held_reach_m=v.held_reach_m,
                               held_radius_m=v.held_radius_m)
        h = clear_view_carriage_m(POINT, 0.90, occ, view_cameras_m(rd), rd, clearance_m=v.clearance_m,
                                  floor_clearance_m=v.floor_clearance_m)
        assert h is not None and h < 0.90
        world.set_laser_pointer(True, tuple(POINT), jitter_m=0.0)
        base = world.m.body("base").id
        omni = _base_to_world(world, rd.omni_in_base())[:3, 3]
        seen = {}
        for c in (0.90, h):
            _pose(world, c)
            seen[c] = (_reaches(world, omni, POINT, base), _spot_pixels(world))
        assert seen[0.90] == (False, 0), seen     # the ray meets the arm, and the render shows the arm there
        assert seen[h][0] and seen[h][1] > 0, seen
    finally:
        world.close()


def test_the_arm_held_out_after_a_table_grasp_hides_the_floor_ahead_until_carry_lowers_the_carriage():
    """The pose a grasp on a 0.72 m table leaves (fingertips 12 cm above the top, 0.45 m ahead),
    raised to the screen's 0.9 m by the back-away: the floor 2 m ahead is behind the arm; at the
    height carry picks for the executive's points the omni camera sees it (the arm's own links;
    no held object in this scene, the model's held object only makes carry go lower)."""
    world = SimWorld("manip_calibrate")
    try:
        rd, v = world.rd, ViewConfig()
        q = solve_overhead((0.45, 0.0), 0.72 + 0.12, 0.0, 0.82, rd).q_rad
        from services.executive.config import carry_view_points
        from services.executive.config import ExecutiveConfig
        c = ExecutiveConfig()
        pts = carry_view_points(c.carry_view_distances_m, c.carry_view_bearings_deg, c.carry_view_heights_m)
        occ = folded_occluders(q, rd, holding=True, held_reach_m=v.held_reach_m, held_radius_m=v.held_radius_m)
        plan = carry_carriage_m(pts, 0.90, occ, view_cameras_m(rd), rd, clearance_m=v.clearance_m,
                                floor_clearance_m=v.floor_clearance_m)
        assert plan.carriage_m is not None and plan.carriage_m < 0.90 and plan.in_view > plan.in_view_before, plan
        assert plan.in_view == plan.total, plan
        spot = np.array([2.0, 0.0, 0.0])
        world.set_laser_pointer(True, tuple(spot), jitter_m=0.0)
        base = world.m.body("base").id
        omni = _base_to_world(world, rd.omni_in_base())[:3, 3]
        seen = {}
        for h in (0.90, plan.carriage_m):
            _pose(world, h, q)
            seen[h] = (_reaches(world, omni, spot, base), _spot_pixels(world, spot))
        assert seen[0.90] == (False, 0), seen
        assert seen[plan.carriage_m][0] and seen[plan.carriage_m][1] > 0, seen
        # the floor 0.9 m ahead (a seated user's button beside the robot, `elle demo`): in view there too
        near = np.array([0.9, 0.05, 0.0])
        world.set_laser_pointer(True, tuple(near), jitter_m=0.0)
        _pose(world, plan.carriage_m, q)
        assert _reaches(world, omni, near, base) and _spot_pixels(world, near) > 0
    finally:
        world.close()
