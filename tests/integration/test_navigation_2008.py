"""The 2008 behaviours on the simulated robot, checked against the sim's truth.

Docking to a table (002 sec 4.2.1, 4.3.1): sim + perception + navigation on a loopback bus at sim speed 2 (dock_table: rect_table_1,
0.715 m, its front edge at world x = 1.0 m, in a walled room; a phone and a cup near the edge).
A click on the table off the robot's axis: the robot faces it, perception's two-pass zenither
sweep gives h1* and h2* (the top's height), the robot squares to the edge and drives with the
laser at h2* until the edge is 12 cm from the laser. By truth: the laser ~12 cm from the front
edge, square to it, and neither object moved (nothing knocked over).

The two-step approach to a floor object (002 sec 4.2; floor_objects: Table 3 objects on carpet):
the first step's potential field stops 1.0 m from the click (outcome second_click); the second
step, the laser 2 cm above the floor, servoes on perception's locate_2d to 15 cm from the pill
bottle's located centroid. By truth: the laser 15-22 cm from the bottle's centre (its visible arc
lies ~3 cm in front of the centre), the bottle not moved."""

from __future__ import annotations

import math
import time

import pytest

from schemas.navigation import Approach2008Goal, BaseGateStatus, DockGoal
from schemas.sim import Truth
from schemas.specs import NAV_APPROACH_2008, NAV_DOCK
from services.common.actions import ActionClient
from services.common.bus import Latest
from services.common.clock import Clock as RobotClock
from services.common.robot import RobotDescription
from tests.harness import ServiceUnderTest

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)
EDGE_X_WORLD = 1.38 - 0.38       # dock_table: rect_table_1 at x 1.38, its front edge 0.38 m ahead of its centre
TABLE_TOP_M = 0.715              # rect_table_1 (services/sim/surfaces.py)
LASER_X = float(RobotDescription.default().laser_in_base(TABLE_TOP_M, 0.0)[0, 3])


@pytest.mark.timeout(150)
async def test_dock_to_a_table_edge(router, namespace):
    t_wall = time.monotonic()
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 2.0, "scenario": "dock_table"}, **SIM), \
            ServiceUnderTest("perception", router, namespace), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        await status.wait_for(lambda s: s.lease_held, 30)
        t0 = await truth.get(timeout=5)
        before = {o.name: o.pose for o in t0.objects}
        dock = ActionClient(bus, NAV_DOCK)
        click = t0.world_to_base((1.15, 0.25, TABLE_TOP_M + 0.005))  # on the top, 15 cm behind the edge, to the left
        res = await dock.run(DockGoal(click_m=tuple(float(v) for v in click)), timeout_s=240)
        await dock.close()
        assert res.state == "succeeded", res.reason
        r = res.result
        t = await truth.get(timeout=5)
        lx = t.robot.x_m + LASER_X * math.cos(t.robot.theta_rad)
        gap = EDGE_X_WORLD - lx
        moved = {n: math.dist(p.position_m, before[n].position_m)
                 for n, p in ((o.name, o.pose) for o in t.objects)}
        print(f"dock: h1* {r.h1_m:.3f} m, h2* {r.h2_m:.3f} m (top {TABLE_TOP_M}); laser {gap * 100:.1f} cm from the edge "
              f"(truth; robot's estimate {r.edge_range_m * 100:.1f} cm), heading {math.degrees(t.robot.theta_rad):+.1f} deg; "
              f"objects moved {', '.join(f'{n} {d * 1000:.1f} mm' for n, d in moved.items())}; "
              f"{time.monotonic() - t_wall:.0f} s wall")
        assert abs(r.h2_m - TABLE_TOP_M) < 0.02 and abs(r.h1_m - TABLE_TOP_M) < 0.05, r
        # the robot's own range at the stop: "within ... 12 cm" (002 sec 4.3.1), short of it by no more
        # than the truth's tolerance below (the 0.10 m/s approach stops a line or two past 12 cm: 11.0 cm
        # read as 0.10999999 failed a 1 cm bound by float rounding)
        assert 0.12 - 0.025 < r.edge_range_m <= 0.12 + 1e-6, r
        assert abs(gap - 0.12) < 0.025, gap                        # 002 sec 4.3.1: 12 cm from the laser
        assert abs(math.degrees(t.robot.theta_rad)) < 4.0, t.robot  # squared to the edge (Fig. 7)
        assert moved and max(moved.values()) < 0.005, moved        # nothing knocked over
        assert not t.gripper_contacts, t.gripper_contacts


@pytest.mark.timeout(150)
async def test_two_step_approach_to_a_floor_object(router, namespace):
    t_wall = time.monotonic()
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 2.0, "scenario": "floor_objects"}, **SIM), \
            ServiceUnderTest("perception", router, namespace), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        await status.wait_for(lambda s: s.lease_held, 30)
        t0 = await truth.get(timeout=5)
        bottle0 = next(o.pose.position_m for o in t0.objects if o.name == "pill_bottle")
        approach = ActionClient(bus, NAV_APPROACH_2008)
        click = tuple(float(v) for v in t0.world_to_base((bottle0[0], bottle0[1], 0.0)))
        # the first step: the potential field to within 1.0 m, then the request for a second click
        res = await approach.run(Approach2008Goal(click_m=click), timeout_s=60)
        assert res.state == "succeeded" and res.result.outcome == "second_click", res
        t = await truth.get(timeout=5)
        d1 = math.hypot(bottle0[0] - t.robot.x_m, bottle0[1] - t.robot.y_m)
        # the second click (the truth's bottle, as the user would point at it)
        click = tuple(float(v) for v in t.world_to_base((bottle0[0], bottle0[1], 0.0)))
        res = await approach.run(Approach2008Goal(click_m=click, second_click=True), timeout_s=90)
        await approach.close()
        assert res.state == "succeeded", res.reason
        t = await truth.get(timeout=5)
        lx = t.robot.x_m + LASER_X * math.cos(t.robot.theta_rad)
        ly = t.robot.y_m + LASER_X * math.sin(t.robot.theta_rad)
        bottle = next(o.pose.position_m for o in t.objects if o.name == "pill_bottle")
        gap = math.hypot(bottle[0] - lx, bottle[1] - ly)
        bearing = math.degrees(math.atan2(bottle[1] - ly, bottle[0] - lx) - t.robot.theta_rad)
        print(f"approach_2008: first step ended {d1:.2f} m from the bottle (truth); second step: the laser {gap * 100:.1f} cm "
              f"from the bottle's centre at {bearing:+.0f} deg (truth; the robot's estimate {res.result.target_distance_m * 100:.1f} "
              f"cm to the located centroid); the bottle moved {math.dist(bottle, bottle0) * 1000:.1f} mm; "
              f"{time.monotonic() - t_wall:.0f} s wall")
        assert abs(d1 - 1.0) < 0.05, d1
        assert 0.14 <= gap <= 0.22, gap
        assert abs(bearing) < 75, bearing  # in front of the laser (the field pulls the laser, other objects push)
        assert math.dist(bottle, bottle0) < 0.005
