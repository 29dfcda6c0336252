"""Overhead grasps from contact physics only (001 sec 4.4.1): closing on the phone and lifting
10 cm keeps it in the fingers with both finger forces > 1.5 N; closing on nothing reads < 1.5 N."""

import math

import numpy as np
import pytest

from services.common.kinematics import ik_overhead
from services.sim.scenario import Scenario
from services.sim.world import SimWorld

DETECT_N = 1.5           # 001 sec 4.4.1
EFFORT_N = 10.0


def _scenario(kind, xy, surface=None, yaw_deg=0.0):
    d = {"name": "grasp", "seed": 2}
    if surface is None:
        d["objects"] = [{"kind": kind, "xyz_m": [xy[0], xy[1], 0.0], "yaw_deg": yaw_deg}]
        d["robot"] = {"carriage_height_m": 0.10}
    else:
        kind_s, x_s, h = surface
        d["surfaces"] = [{"name": "s", "kind": kind_s, "x_m": x_s, "y_m": 0.0}]
        d["objects"] = [{"kind": kind, "on": "s", "at_m": [xy[0] - x_s, xy[1]], "yaw_deg": yaw_deg}]
        d["robot"] = {"carriage_height_m": h + 0.10}    # the grasp's canonical height (robot.py)
    return Scenario.model_validate(d)


class Grasper:
    """The overhead-grasp motions of 001 sec 4.4.1, open-loop (the behaviour lives in manipulation)."""

    def __init__(self, w: SimWorld, target_xy, surface_z, finger_yaw):
        self.w, self.xy, self.z0, self.yaw = w, np.asarray(target_xy, float), surface_z, finger_yaw
        self.arm_base = w.rd.arm_base_in_base(w.zenither_state().position[0])[:3, 3]

    def tcp_to(self, height_above_surface, seconds, straight=False):
        """Move the TCP above the target; ``straight``: a vertical line of 1 cm IK waypoints
        (joint-space moves curve, which sweeps the fingers sideways through a bowl's wall)."""
        w = self.w
        z1 = self.z0 + height_above_surface
        zs = [z1]
        if straight:
            z0 = w.d.site_xpos[w.m.site("tcp").id][2]
            n = max(1, int(abs(z1 - z0) / 0.01))
            zs = list(np.linspace(z0, z1, n + 1)[1:])
        for z in zs:
            p = np.array([*self.xy, z]) - self.arm_base
            w.set_arm_targets(ik_overhead(p, self.yaw, w.rd.arm))
            w.step_for(0.05 if straight else seconds)
        if straight:
            w.step_for(seconds)

    def grasp_and_lift(self):
        w = self.w
        w.set_gripper(w.rd.gripper.max_aperture_m, EFFORT_N)
        self.tcp_to(0.20, 3.0)                  # 20 cm above the surface (001 sec 4.4.1)
        self.tcp_to(0.025, 2.0)                 # fingertips ~5 mm above the surface
        w.set_gripper(w.rd.gripper.min_aperture_m, EFFORT_N)
        w.step_for(1.5)
        self.tcp_to(0.125, 2.0)                 # lift by 10 cm


def _forces(w):
    f = np.mean([np.linalg.norm(w.finger_wrenches()[:, :3], axis=1) for _ in range(10)], axis=0)
    return f


@pytest.mark.parametrize("yaw_deg", [0.0, 35.0])
def test_phone_on_the_floor_is_grasped_and_held(yaw_deg):
    xy = (0.51, 0.05)
    w = SimWorld(_scenario("cellphone", xy, yaw_deg=yaw_deg))
    g = Grasper(w, xy, 0.0, math.radians(yaw_deg) + math.pi / 2)   # fingers across the phone's width
    g.grasp_and_lift()
    p, _ = w.object_pose_world("cellphone")
    assert p[2] > 0.09                                        # lifted ~10 cm with the gripper
    f = _forces(w)
    assert np.all(f > DETECT_N), f
    ap = w.gripper_state()["aperture_m"]
    assert 0.045 < ap < 0.052                                 # stopped by the 5 cm phone, not welded
    contacts = {c["finger"] for c in w.truth()["gripper_contacts"] if c["body"] == "cellphone"}
    assert contacts == {"left", "right"}
    assert w.warnings() == {}
    # Open: the phone falls back to the floor (nothing holds it but friction).
    w.set_gripper(w.rd.gripper.max_aperture_m, EFFORT_N)
    w.step_for(1.0)
    assert w.object_pose_world("cellphone")[0][2] < 0.01
    w.close()


def test_closing_on_nothing_reads_below_the_threshold():
    xy = (0.51, 0.05)
    w = SimWorld(_scenario("cellphone", (0.9, 0.5)))          # phone far away: the gripper is empty
    g = Grasper(w, xy, 0.0, math.pi / 2)
    g.grasp_and_lift()
    f = _forces(w)
    assert np.all(f < DETECT_N), f
    assert w.gripper_state()["aperture_m"] < w.rd.gripper.min_aperture_m + 1e-3
    w.close()


def test_cordless_phone_on_a_low_table_and_palm_ir():
    table = ("rect_table_2", 0.80, 0.40)                      # front edge at 0.5 m, top at 0.40 m
    xy = (0.58, -0.05)
    w = SimWorld(_scenario("cordless_phone", xy, surface=table, yaw_deg=10.0))
    g = Grasper(w, xy, 0.40, math.radians(10.0) + math.pi / 2)
    w.set_gripper(w.rd.gripper.max_aperture_m, EFFORT_N)
    g.tcp_to(0.20, 3.0)
    assert not w.palm_ir()
    g.tcp_to(0.025, 2.0)
    assert w.palm_ir()                                        # the phone is between the fingers
    w.set_gripper(w.rd.gripper.min_aperture_m, EFFORT_N)
    w.step_for(1.5)
    g.tcp_to(0.125, 2.0)
    assert w.object_pose_world("cordless_phone")[0][2] > 0.40 + 0.09
    assert np.all(_forces(w) > DETECT_N)
    w.close()


def test_soft_towel_is_squeezed():
    xy = (0.50, 0.0)
    w = SimWorld(_scenario("hand_towel", xy, yaw_deg=0.0))
    g = Grasper(w, xy, 0.0, math.pi / 2)                      # across its 10 cm width
    g.grasp_and_lift()
    ap = w.gripper_state()["aperture_m"]
    assert 0.03 < ap < 0.10 - 0.02                            # fingers sank ~2 cm into the 10 cm towel
    assert w.object_pose_world("hand_towel")[0][2] > 0.05
    w.close()


def test_phone_on_the_demo_table_from_medium_navigation_distance():
    """phone_on_table with the robot 40 cm from the edge (001 sec 4.3.2) and the laser at the
    grasp height: the phone is in the workspace and the arm clears the table edge."""
    from services.sim.scenario import load

    sc = load("phone_on_table")
    edge_x = sc.surfaces[0].x_m - 0.38
    sc = sc.model_copy(update={"robot": sc.robot.model_copy(update={"x_m": edge_x - 0.40, "carriage_height_m": 0.715 + 0.10})})
    w = SimWorld(sc)
    w.step_for(0.3)
    p, q = w.object_pose_world("cellphone")
    yaw = 2 * math.atan2(q[3], q[0])
    xy_base = p[:2] - np.array(w.robot_pose_world()[:2])                 # robot faces +x
    r = np.linalg.norm(xy_base - w.rd.arm_base_in_base(0.815)[:2, 3])
    assert 0.10 <= r <= 0.35
    g = Grasper(w, xy_base, 0.715, yaw + math.pi / 2)
    g.grasp_and_lift()
    assert w.object_pose_world("cellphone")[0][2] > 0.715 + 0.09
    assert np.all(_forces(w) > DETECT_N)
    assert w.robot_pose_world()[0] == pytest.approx(edge_x - 0.40, abs=1e-3)   # nothing pushed the base
    w.close()


@pytest.mark.parametrize("kind,rim_r,height", [("bowl", 0.077, 0.06), ("clear_cup", 0.038, 0.095)])
def test_concave_objects_are_grasped_by_the_rim(kind, rim_r, height):
    """001 Fig. 10: the bowl is grasped at the rim point nearest the arm, the fingers closing
    along the line to the centroid; the composed wall lets the pads pinch the rim."""
    centre = np.array([0.56, 0.0])
    rim = centre - (rim_r, 0.0)
    w = SimWorld(_scenario(kind, tuple(centre)))
    g = Grasper(w, rim, 0.0, 0.0)                              # closing axis along x, towards the centre
    w.set_gripper(w.rd.gripper.max_aperture_m, EFFORT_N)
    g.tcp_to(height + 0.15, 3.0)
    g.tcp_to(0.028, 1.0, straight=True)                        # straight down past the rim
    w.set_gripper(w.rd.gripper.min_aperture_m, EFFORT_N)
    w.step_for(1.5)
    g.tcp_to(0.128, 1.0, straight=True)
    p, q = w.object_pose_world(kind)
    assert p[2] > 0.08
    tilt_deg = math.degrees(2 * math.acos(min(1.0, abs(q[0]))))
    assert tilt_deg < 15.0
    assert np.all(_forces(w) > DETECT_N)
    assert w.gripper_state()["aperture_m"] < 0.02               # pinching the thin wall, not the whole vessel
    w.close()


@pytest.mark.parametrize("kind,detected", [("pill", True), ("straw", True), ("plastic_fork", True), ("dollar_bill", False)])
def test_small_and_thin_objects(kind, detected):
    """The gripper descends until the fingertips reach the surface (001 sec 4.4.1). Pills, straws
    and forks are held and felt; the dollar bill (a 1 mm flexible sheet, `test_sheet.py`) is not
    pinched by fingertips closing on its top (001 sec 4.4.1, 5.4)."""
    xy = (0.52, 0.0)
    w = SimWorld(_scenario(kind, xy, yaw_deg=0.0))
    g = Grasper(w, xy, 0.0, math.pi / 2)                       # across the object's width
    w.set_gripper(w.rd.gripper.max_aperture_m, EFFORT_N)
    g.tcp_to(0.15, 3.0)
    g.tcp_to(0.021, 1.0, straight=True)                        # TCP 2 cm above the tips: tips 1 mm up
    w.set_gripper(w.rd.gripper.min_aperture_m, EFFORT_N)
    w.step_for(1.5)
    g.tcp_to(0.12, 1.0, straight=True)
    lifted = w.object_pose_world(kind)[0][2] > 0.08
    felt = bool(np.all(_forces(w) > DETECT_N))
    assert lifted == detected and felt == detected
    assert w.warnings() == {}
    w.close()
