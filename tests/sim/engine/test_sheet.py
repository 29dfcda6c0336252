"""The dollar bill is a flexible sheet (`services.sim.objects.Sheet`, a MuJoCo 2D flex), not a
rigid box: its truth pose comes from its vertices like a rigid object's frame (the centre of its
bottom face, x along its length), it rests on the floor where the scenario put it, and a finger
pressing on it is a contact with the bill (the truth's gripper contacts name it)."""

import math

import numpy as np
import pytest

from services.sim.objects import OBJECTS
from services.sim.world import SimWorld

from tests.sim.engine.test_grasp import DETECT_N, EFFORT_N, Grasper, _forces, _scenario


def _yaw_deg(q_wxyz) -> float:
    w, x, y, z = q_wxyz
    return math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, -120.0])
def test_the_bill_is_a_sheet_posed_like_a_rigid_object(yaw_deg):
    xy = (0.52, 0.10)
    w = SimWorld(_scenario("dollar_bill", xy, yaw_deg=yaw_deg))
    assert OBJECTS["dollar_bill"].sheet is not None
    assert w.m.nflex == 1 and w.m.flex_vertnum[0] == 45
    w.step_for(1.0)                                   # it settles on the floor
    p, q = w.object_pose_world("dollar_bill")
    assert np.linalg.norm(p[:2] - xy) < 0.002
    assert abs(p[2]) < 0.001                          # the bottom face on the floor
    assert abs((_yaw_deg(q) - yaw_deg + 180) % 360 - 180) < 1.0
    ez = np.array([2 * (q[1] * q[3] + q[0] * q[2]), 2 * (q[2] * q[3] - q[0] * q[1]), 1 - 2 * (q[1] ** 2 + q[2] ** 2)])
    assert ez[2] > 0.999                              # lying flat, face up
    tr = w.truth()
    assert np.allclose(tr["objects"]["dollar_bill"]["pos_m"], p)
    assert w.warnings() == {}
    w.close()


def test_a_finger_on_the_bill_is_a_contact_with_the_bill():
    xy = (0.52, 0.0)
    w = SimWorld(_scenario("dollar_bill", xy, yaw_deg=90.0))   # its length along the closing axis: both pads on it
    g = Grasper(w, xy, 0.0, math.pi / 2)
    w.set_gripper(w.rd.gripper.max_aperture_m, EFFORT_N)
    g.tcp_to(0.15, 3.0)
    g.tcp_to(0.0195, 1.0, straight=True)                        # the tips pressed 0.5 mm into the floor
    touched = {(c["finger"], c["body"]) for c in w.gripper_contacts()}
    assert ("left", "dollar_bill") in touched and ("right", "dollar_bill") in touched
    assert all(c["geom"] == "dollar_bill" for c in w.gripper_contacts() if c["body"] == "dollar_bill")
    w.close()


@pytest.mark.parametrize("yaw_deg", [0.0, 45.0])
def test_fingers_closing_at_the_floor_pick_the_bill_up_without_feeling_it(yaw_deg):
    """Closing with the fingertips at the sheet's mid-thickness drags it together: it buckles up
    between the fingers and is carried 10 cm up, held by a fold in the 2 mm gap with less than
    001's 1.5 N on either finger: 001 sec 5.4's 'dollar bill grasp not detected'. (With the
    fingertips on the sheet's top, `test_grasp.py::test_small_and_thin_objects`, it stays.)"""
    xy = (0.52, 0.0)
    w = SimWorld(_scenario("dollar_bill", xy, yaw_deg=yaw_deg))
    g = Grasper(w, xy, 0.0, math.pi / 2)
    w.set_gripper(w.rd.gripper.max_aperture_m, EFFORT_N)
    g.tcp_to(0.15, 3.0)
    g.tcp_to(0.0205, 1.0, straight=True)                        # the TCP 2 cm above the tips: tips 0.5 mm up
    w.set_gripper(w.rd.gripper.min_aperture_m, EFFORT_N)
    w.step_for(1.5)
    g.tcp_to(0.12, 1.0, straight=True)
    w.step_for(2.0)
    p, _ = w.object_pose_world("dollar_bill")
    assert p[2] > 0.05                                          # carried up by the fold
    assert {c["finger"] for c in w.gripper_contacts() if c["body"] == "dollar_bill"} == {"left", "right"}
    assert np.all(_forces(w) < DETECT_N)                        # not felt
    assert w.warnings() == {}
    w.close()
