"""Issue 11's integration test: the sim, perception and manipulation. The robot stands where Fine
Navigation leaves it (scenario ``manip_table_to_table``); perception's grasp scan and grasp
feature give the grasp (001 sec 4.4.2), the overhead grasp picks the phone off rect_table_1 by
contact physics (001 sec 4.4.1), and the place puts it on rect_table_5 (001 sec 4.5) at a point
whose surface height perception measured. On the same scene, the 2008 eye-in-hand grasp (002 sec
4.4): the goal point is perception's laser grasp point with the fingers at yaw 0 (the camera is to
find the orientation); the hand camera goes 30 cm above it, perception's EM segmentation of the
frame (002 sec 4.4.2) moves the gripper onto the phone with the fingers across it, the descent, one
close and the 4 cm lift hold it by contact physics. The tests referee from the sim's truth."""

from __future__ import annotations

import asyncio
import contextlib
import math

import numpy as np

from schemas.manipulation import GraspGoal, GripperStatus, PlaceGoal
from schemas.perception import FeatureRequest, GraspReply, ScanGoal, SurfaceReply
from schemas.sim import Truth
from schemas.specs import MANIP_GRASP, MANIP_PLACE, PERCEPTION_SCAN
from services.common.actions import ActionClient
from services.common.bus import Latest
from services.common.clock import Clock
from tests.harness import ServiceUnderTest

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)
PLACE_XY = (0.53, -0.15)     # on rect_table_5 (0.57 m), 10 cm behind its edge, 29 deg to the right
TABLE_1, TABLE_5 = 0.715, 0.57


def _phone(world: Truth):
    o = next(o for o in world.objects if o.category == "cellphone")
    return np.asarray(o.pose.position_m, float), np.asarray(o.pose.quat_wxyz, float)


@contextlib.asynccontextmanager
async def _stack(router, namespace, speed: str = "max"):
    """The sim (``manip_table_to_table``, speed max unless said), perception and manipulation; a
    bus with the robot clock; yields (bus, the manipulation service under test)."""
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": speed, "scenario": "manip_table_to_table"}, **SIM), \
            ServiceUnderTest("perception", router, namespace), \
            ServiceUnderTest("manipulation", router, namespace) as manip:
        bus.clock = Clock(bus)
        yield bus, manip


async def test_grasp_the_phone_and_place_it_on_another_table(router, namespace):
    # at sim speed 4, as the eye-in-hand test below: at speed max beside the whole-stack worker (the
    # fresh-clone make test of session 18) a stall of the manipulation service left its arm state
    # 0.24 s of robot time old (bound 0.2 s) at the place's start and the place failed closed, as it should
    async with _stack(router, namespace, speed="4") as (bus, manip):
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        status = bus.subscribe(bus.keys.service("manipulation", "gripper"), GripperStatus, Latest())
        world = await truth.get(timeout=10)
        phone0, _ = _phone(world)
        click = (float(phone0[0]), float(phone0[1]), TABLE_1 + 0.01)   # the user's click on the phone
        scan = await ActionClient(bus, PERCEPTION_SCAN).run(ScanGoal(preset="grasp", carriage_height_m=0.915), timeout_s=120)
        assert scan.state == "succeeded", scan.reason
        q = bus.keys.query
        g = await bus.query(q("perception", "grasp"), FeatureRequest(click_m=click, scan_id=scan.result.scan_id),
                            GraspReply, timeout=10)
        assert g.grasp_m is not None and g.finger_yaw_rad is not None, g.reason
        assert (await status.wait_for(lambda s: s.state == "empty", 10)).reason

        grasp = ActionClient(bus, MANIP_GRASP)
        res = await grasp.run(GraspGoal(grasp_m=g.grasp_m, finger_yaw_rad=g.finger_yaw_rad, surface_height_m=g.surface_height_m,
                                        rule=g.rule or "centroid"), timeout_s=120)
        assert res.state == "succeeded", (res.reason, manip.read_output()[-3000:])
        r = res.result
        assert r.outcome == "succeeded" and r.holding and r.step == "check"
        assert max(r.left_force_n, r.right_force_n) >= 1.5 and abs(r.lifted_m - 0.10) < 0.01
        # the referee: the phone is up with the gripper, and still held 2 s later (issue 11's success)
        t_lift = bus.clock.now()
        world = await truth.wait_for(lambda w: w.header.stamp_s > t_lift + 2.0, 20)
        p, _ = _phone(world)
        assert p[2] > TABLE_1 + 0.08, f"the phone is at {p[2]:.3f} m, not lifted"
        contacts = {c.finger for c in world.gripper_contacts if c.body == "cellphone"}
        assert contacts == {"left", "right"}, world.gripper_contacts
        st = await status.wait_for(lambda s: s.state == "holding", 10)
        assert st.left_force_n > 1.5 or st.right_force_n > 1.5

        surf = await bus.query(q("perception", "surface"), FeatureRequest(click_m=(*PLACE_XY, TABLE_5),
                                                                            scan_id=scan.result.scan_id),
                               SurfaceReply, timeout=10)
        assert abs(surf.height_m - TABLE_5) < 0.02, surf
        place = ActionClient(bus, MANIP_PLACE)
        res = await place.run(PlaceGoal(place_m=(*PLACE_XY, surf.height_m), surface_height_m=surf.height_m), timeout_s=120)
        assert res.state == "succeeded", (res.reason, manip.read_output()[-3000:])
        assert res.result.contact_height_m is not None and not res.result.holding
        t_placed = bus.clock.now()
        world = await truth.wait_for(lambda w: w.header.stamp_s > t_placed + 1.0, 20)
        p, quat = _phone(world)
        tilt_deg = math.degrees(2 * math.acos(min(1.0, abs(float(quat[0]))))) if abs(quat[1]) + abs(quat[2]) > 0 else 0.0
        assert abs(p[2] - TABLE_5) < 0.03, f"the phone rests at {p[2]:.3f} m, not on the 0.57 m table"
        assert float(np.hypot(p[0] - PLACE_XY[0], p[1] - PLACE_XY[1])) < 0.03, (p, PLACE_XY)
        assert not {c.finger for c in world.gripper_contacts if c.body == "cellphone"}
        st = await status.wait_for(lambda s: s.state == "empty", 10)
        assert not st.busy
        await grasp.close()
        await place.close()
        await asyncio.sleep(0)


async def test_the_eye_in_hand_grasp_finds_the_phone_and_holds_it(router, namespace):
    # at sim speed 4: at speed max on a loaded machine (the fresh-clone make test of session 13) the
    # manipulation service's arm state was 0.24 s of robot time old (bound 0.2 s) and the grasp
    # failed closed, as it should; 4x still outruns the wall
    async with _stack(router, namespace, speed="4") as (bus, manip):
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        world = await truth.get(timeout=10)
        phone0, quat0 = _phone(world)
        click = (float(phone0[0]), float(phone0[1]), TABLE_1 + 0.01)
        scan = await ActionClient(bus, PERCEPTION_SCAN).run(ScanGoal(preset="grasp", carriage_height_m=0.915), timeout_s=120)
        assert scan.state == "succeeded", scan.reason
        g = await bus.query(bus.keys.query("perception", "grasp"), FeatureRequest(click_m=click, scan_id=scan.result.scan_id),
                            GraspReply, timeout=10)
        assert g.grasp_m is not None and g.target is not None, g.reason
        grasp = ActionClient(bus, MANIP_GRASP)
        res = await grasp.run(GraspGoal(grasp_m=g.grasp_m, finger_yaw_rad=0.0, surface_height_m=g.surface_height_m,
                                        method="eye_in_hand_2008", object_height_m=g.target.top_m - g.surface_height_m),
                              timeout_s=120)
        assert res.state == "succeeded", (res.reason, manip.read_output()[-3000:])
        r = res.result
        assert r.outcome == "succeeded" and r.holding and r.step == "check"
        assert abs(r.lifted_m - 0.04) < 0.01                                # 002 sec 4.4.1: 4 cm
        # the camera put the grasp on the phone and turned the fingers across its long axis
        assert math.hypot(r.grasped_m[0] - phone0[0], r.grasped_m[1] - phone0[1]) < 0.015, (r.grasped_m, phone0)
        obj_yaw = 2 * math.atan2(quat0[3], quat0[0])
        across = abs(((r.finger_yaw_used_rad - obj_yaw) % math.pi) - math.pi / 2)
        assert across < math.radians(20), math.degrees(across)
        t_lift = bus.clock.now()
        world = await truth.wait_for(lambda w: w.header.stamp_s > t_lift + 2.0, 20)
        p, _ = _phone(world)
        assert p[2] > TABLE_1 + 0.02, f"the phone is at {p[2]:.3f} m, not lifted"
        assert {c.finger for c in world.gripper_contacts if c.body == "cellphone"} == {"left", "right"}
        await grasp.close()


CUP_SCENE = """
name = "cup_in_reach"
description = "a cup 10 cm behind rect_table_1's edge, straight ahead; the robot at the fine-navigation pose"
seed = 3
floor = "tile"

[robot]
x_m = 0.0
y_m = 0.0
yaw_deg = 0.0
carriage_height_m = 0.815

[[surfaces]]
name = "table"
kind = "rect_table_1"
x_m = 0.81
y_m = 0.0

[[objects]]
kind = "cup"
on = "table"
behind_edge_m = 0.10
lateral_m = 0.0
yaw_deg = 0.0
"""


async def test_a_finger_on_the_cups_rim_recentres_and_the_cup_is_grasped(router, namespace, tmp_path):
    """The grasp point 2.5 cm off the cup's centre along the closing axis (the clickable trial 43's
    miss): one finger comes down on the rim with the palm IR dark; the grasp rises, moves 2 cm toward
    that finger and descends again (``grasp.finger_on_top = recentre``) and holds the cup by contact
    physics. With 001's close there (``close``) the same goal lifted nothing (trial 43, the unit
    plant). Refereed from the sim's truth. At sim speed 2, as the stacks run: at speed max beside
    another test worker a late control tick let the descent press on the rim until the force plate's
    4 N ended it first, a contact that names no finger (a fresh-clone make test)."""
    scene = tmp_path / "cup_in_reach.toml"
    scene.write_text(CUP_SCENE)
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": "2", "scenario": str(scene)}, **SIM), \
            ServiceUnderTest("manipulation", router, namespace) as manip:
        bus.clock = Clock(bus)
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        world = await truth.get(timeout=10)
        cup = next(o for o in world.objects if o.category == "cup")
        c = np.asarray(world.world_to_base(cup.pose.position_m), float)
        yaw = math.pi / 2                                      # the fingers close along base y
        goal_xy = (float(c[0]), float(c[1]) + 0.025)           # 2.5 cm toward one finger
        grasp = ActionClient(bus, MANIP_GRASP)
        res = await grasp.run(GraspGoal(grasp_m=(*goal_xy, TABLE_1), finger_yaw_rad=yaw, surface_height_m=TABLE_1),
                              timeout_s=120)
        log = manip.read_output()
        assert res.state == "succeeded", (res.reason, log[-3000:])
        assert "recentre: contact" in log, log[-3000:]
        r = res.result
        # it went down 2 cm nearer the cup's centre than the goal
        moved = math.hypot(r.grasped_m[0] - goal_xy[0], r.grasped_m[1] - goal_xy[1])
        assert abs(moved - 0.02) < 0.002 and abs(r.grasped_m[1] - c[1]) < 0.01, (r.grasped_m, c)
        t_lift = bus.clock.now()
        world = await truth.wait_for(lambda w: w.header.stamp_s > t_lift + 2.0, 20)
        z = next(o for o in world.objects if o.category == "cup").pose.position_m[2]
        assert z > cup.pose.position_m[2] + 0.08, f"the cup is at {z:.3f} m, not lifted"
        assert {f.finger for f in world.gripper_contacts if f.body == "cup"} == {"left", "right"}, world.gripper_contacts
        await grasp.close()
