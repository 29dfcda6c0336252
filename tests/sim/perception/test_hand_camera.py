"""The eye-in-hand view on real renders (002 sec 4.4.1-4.4.2): the arm puts the hand camera 30 cm
above a floor object looking down (manipulation's kinematics), the sim's reported camera pose is
the robot's own forward kinematics, and the EM segmentation of the frame (the gripper masked,
perception's `hand_view`) gives the object's centre and long axis; checked against the sim's truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.manipulation.kinematics import hand_camera_in_base, solve_camera_over
from services.perception.hand_view import Intrinsics, segment_view
from services.sim.scenario import Scenario
from services.sim.world import SimWorld


@pytest.mark.parametrize("kind,xy,yaw_deg,aim", [
    ("tv_remote", (0.48, 0.04), 30.0, (-0.02, -0.01)),
    ("cellphone", (0.44, -0.06), 120.0, (0.015, 0.02)),
])
def test_the_hand_camera_sees_the_object_below_it(kind, xy, yaw_deg, aim):
    sc = Scenario.model_validate({"name": "hand_view", "seed": 2, "floor": "tile", "robot": {"carriage_height_m": 0.10},
                                  "objects": [{"kind": kind, "xyz_m": [xy[0], xy[1], 0.0], "yaw_deg": yaw_deg}]})
    w = SimWorld(sc)
    try:
        rd = w.rd
        carriage = float(w.zenither_state().position[0])
        # the laser's estimate a couple of cm off the object, as the camera is put over it
        pose = solve_camera_over((xy[0] + aim[0], xy[1] + aim[1]), 0.30, 0.3, carriage, rd)
        w.set_gripper(rd.gripper.max_aperture_m, 10.0)
        w.set_arm_targets(pose.q_rad)
        w.step_for(4.0)
        q = np.asarray(w.arm_state().position, float)
        f = w.render("hand")
        t_fk = hand_camera_in_base(q, float(w.zenither_state().position[0]), rd)
        assert np.allclose(f.T_camera_in_base[:3, 3], t_fk[:3, 3], atol=0.003)
        assert np.allclose(f.T_camera_in_base[:3, :3], t_fk[:3, :3], atol=0.01)
        assert f.T_camera_in_base[2, 2] < -0.99 and abs(f.T_camera_in_base[2, 3] - 0.30) < 0.01
        # the object is in view (the near clip plane lets the wrist camera see 30 cm away)
        assert f.rgb.std() > 20
        truth = w.truth()["objects"][kind]["pos_m"]
        v = segment_view(f.rgb, Intrinsics(f.fx, f.fy, f.cx, f.cy), f.T_camera_in_base, 0.0, rd,
                         float(w.gripper_state()["aperture_m"]))
        assert v.found, v.reason
        assert math.hypot(v.ellipse.center_m[0] - truth[0], v.ellipse.center_m[1] - truth[1]) < 0.02
        d = (math.degrees(v.ellipse.major_axis_yaw_rad) - yaw_deg + 90.0) % 180.0 - 90.0
        assert abs(d) < 15.0
    finally:
        w.close()
