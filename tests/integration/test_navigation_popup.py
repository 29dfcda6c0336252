"""A box appears in front of the moving robot (the sim's pop-up query, as the evaluator plays the
world) and the base stops before touching it (001 sec 4.6.2: the safety screen, checked against
the sim's truth); the sim refuses a malformed box with the reason."""

from __future__ import annotations

import math

from schemas.hw import Odometry
from schemas.navigation import BaseGateStatus, DriveGoal
from schemas.sim import SpawnBoxRequest, Truth
from schemas.specs import NAV_DRIVE_TO, SIM_SPAWN
from services.common.actions import ActionClient
from services.common.bus import Latest, QueryError
from services.common.clock import Clock as RobotClock
from services.common.robot import RobotDescription
from tests.harness import ServiceUnderTest

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)
FRONT = RobotDescription.default().base.footprint_length_m / 2


async def test_a_box_popping_up_ahead_stops_the_base_before_it(router, namespace):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "empty_chair"}, **SIM), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        await status.wait_for(lambda s: s.lease_held, 30)
        try:
            await bus.ask(SIM_SPAWN, SpawnBoxRequest.model_construct(size_m=(0.1, -0.2, 0.1), x_m=1.0, y_m=0.0, yaw_rad=0.0,
                                                                     frame="base"), timeout=5)
            raise AssertionError("a box of negative size was spawned")
        except QueryError as exc:
            assert "0.005" in exc.reason, exc.reason  # the validation's reason: each length 0.005-2.0 m
        client = ActionClient(bus, NAV_DRIVE_TO)
        # away from the chair: 2.5 m along -x of the start (open floor), the screen on
        async with client.goal(DriveGoal(x_m=-2.5, y_m=0.0, frame="base"), timeout_s=60) as h:
            await odom.wait_for(lambda o: o.linear_mps > 0.4, 30)
            size = (0.10, 0.30, 0.06)
            box = await bus.ask(SIM_SPAWN, SpawnBoxRequest(size_m=size, x_m=1.40, y_m=0.0, frame="base"), timeout=5)
            res = await h.result()
        assert res.state == "failed" and res.result.outcome == "blocked", res
        assert "safety_screen" in res.reason, res.reason
        t = await truth.get(timeout=5)
        r, b = t.robot, box.pose_world
        along = (b.x_m - r.x_m) * math.cos(r.theta_rad) + (b.y_m - r.y_m) * math.sin(r.theta_rad)
        margin = along - size[0] / 2 - FRONT
        print(f"pop-up: stopped with the footprint's front {margin * 100:.1f} cm short of the box (truth): {res.reason}")
        assert margin > 0.0, f"the base reached the box ({margin:.3f} m)"
        await client.close()
