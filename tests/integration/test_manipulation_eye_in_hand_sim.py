"""The 2008 eye-in-hand grasp (002 sec 4.4) on the sim, perception and manipulation: the robot
where Fine Navigation leaves it (scenario ``manip_table_to_table``); the goal point is
perception's laser grasp point with the fingers at yaw 0 (the camera is to find the orientation);
the hand camera goes 30 cm above it, perception's EM segmentation of the frame (002 sec 4.4.2)
moves the gripper onto the phone with the fingers across it, the descent, one close and the 4 cm
lift hold it by contact physics. The test referees from the sim's truth."""

from __future__ import annotations

import math

import numpy as np

from schemas.manipulation import GraspGoal
from schemas.perception import FeatureRequest, GraspReply, ScanGoal
from schemas.sim import Truth
from schemas.specs import MANIP_GRASP, PERCEPTION_SCAN
from services.common.actions import ActionClient
from services.common.bus import Latest
from services.common.clock import Clock
from tests.harness import ServiceUnderTest

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)
TABLE_1 = 0.715


def _phone(world: Truth):
    o = next(o for o in world.objects if o.category == "cellphone")
    return np.asarray(o.pose.position_m, float), np.asarray(o.pose.quat_wxyz, float)


async def test_the_eye_in_hand_grasp_finds_the_phone_and_holds_it(router, namespace):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": "max", "scenario": "manip_table_to_table"}, **SIM), \
            ServiceUnderTest("perception", router, namespace), \
            ServiceUnderTest("manipulation", router, namespace) as manip:
        bus.clock = Clock(bus)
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
