"""The folded arm in the omni camera's view, in the sim's own model and renders: at navigation's
screen height (0.9 m) the folded arm hides a floor point 1.0 m straight ahead (the two-step's
second click); at the height `view.clear_view_carriage_m` picks the camera sees the spot. The
renders show the arm at all because every robot camera's near plane is 1 cm (it was the model's
0.56 m, which made the arm invisible to the head's cameras)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from eval.visibility import _base_to_world, _reaches
from services.manipulation.config import ViewConfig
from services.manipulation.view import clear_view_carriage_m, folded_occluders, view_cameras_m
from services.sim.world import SimWorld

POINT = np.array([1.0, 0.0, 0.0])   # base = world: the robot at the origin facing +x in manip_calibrate


def _pose(world: SimWorld, carriage_m: float) -> None:
    m, d, rd = world.m, world.d, world.rd
    d.qpos[m.jnt_qposadr[m.joint("zenither").id]] = carriage_m
    for n, q in zip(rd.arm.joint_names, rd.arm.q_home_rad):
        d.qpos[m.jnt_qposadr[m.joint(n).id]] = q
    mujoco.mj_forward(m, d)


def _spot_pixels(world: SimWorld) -> int:
    """Green spot pixels around where the point projects into the omni image (no noise)."""
    rd = world.rd
    frame = world.render("omni", noise=False)
    pc = np.linalg.inv(rd.omni_in_base()) @ np.append(POINT, 1.0)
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
