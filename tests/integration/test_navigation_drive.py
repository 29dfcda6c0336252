"""The navigation service's motion primitive with the sim (two services: the integration tier):
``drive_to`` turns, drives straight and turns to a goal in odom or base (001 sec 4.3) and says
where it stopped and why; a cancel stops the base at once; bad goals (NaN, unreachable) are
answered with a reason; the safety screen stops the base before the chair in its path."""

from __future__ import annotations

import math

from schemas.action import GoalRequest, GoalResponse
from schemas.hw import Odometry
from schemas.navigation import BaseGateStatus, DriveGoal
from schemas.specs import NAV_DRIVE_TO
from services.common.actions import ActionClient
from services.common.bus import Latest, QueryError
from services.common.clock import Clock as RobotClock
from tests.harness import ServiceUnderTest

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)


async def test_drive_to_reaches_a_goal_and_a_cancel_stops_the_base(router, namespace):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "empty_chair"}, **SIM), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        await status.wait_for(lambda s: s.lease_held, 20)
        client = ActionClient(bus, NAV_DRIVE_TO)
        o0 = (await odom.get(timeout=5)).pose
        # 0.6 m ahead and 0.3 m to the left in the current base frame, facing +x of odom at the end
        res = await client.run(DriveGoal(x_m=0.6, y_m=0.3, theta_rad=0.0, frame="base"), timeout_s=40)
        assert res.state == "succeeded", res.reason
        r = res.result
        assert r.outcome == "reached"
        c, s = math.cos(o0.theta_rad), math.sin(o0.theta_rad)
        gx, gy = o0.x_m + c * 0.6 - s * 0.3, o0.y_m + s * 0.6 + c * 0.3
        assert abs(r.goal.x_m - gx) < 1e-6 and abs(r.goal.y_m - gy) < 1e-6, "base goal converted once with the start pose"
        o1 = (await odom.get(timeout=2)).pose
        assert math.hypot(o1.x_m - gx, o1.y_m - gy) < 0.04, (o1, gx, gy)
        assert r.distance_to_goal_m < 0.04 and r.travelled_m > 0.6
        # a long drive, cancelled while it cruises: the base stops at once and the result says where
        async with client.goal(DriveGoal(x_m=3.0, y_m=0.0, frame="base"), timeout_s=60) as h:
            await odom.wait_for(lambda o: o.linear_mps > 0.3, 20)
            t_cancel = bus.clock.now()
            res = await h.cancel(wait_s=5)
        assert res is not None and res.state == "canceled", res
        assert res.result is not None and res.result.outcome == "cancelled"
        stopped = await odom.wait_for(lambda o: abs(o.linear_mps) < 0.01, 5)
        # 0.5 m/s at 1 m/s^2 is 0.5 s of braking, plus the gate's period and the bus
        assert stopped.header.stamp_s - t_cancel < 1.0, f"stood {stopped.header.stamp_s - t_cancel:.2f} s after the cancel"
        assert 0.0 < res.result.travelled_m < 3.0
        await client.close()


async def test_bad_goals_are_answered_with_a_reason(router, namespace):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "empty_chair"}, **SIM), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
        await odom.get(timeout=20)
        client = ActionClient(bus, NAV_DRIVE_TO)
        # unreachable: far beyond the short odometry-tracked drives
        res = await client.run(DriveGoal(x_m=40.0, y_m=0.0), timeout_s=20)
        assert res.state == "failed" and "unreachable" in res.reason, res
        assert res.result.outcome == "refused"
        # NaN: refused at the goal query with the validation's reason (a goal built past the
        # model's validation, as a foreign client could send it)
        bad = GoalRequest[DriveGoal](goal_id="nan-goal", timeout_s=10.0,
                                     goal=DriveGoal.model_construct(x_m=float("nan"), y_m=0.0, theta_rad=None, frame="odom",
                                                                    speed_mps=None, contact_permitted=False,
                                                                    contact_reason=""))
        try:
            await bus.query(NAV_DRIVE_TO.key(bus.keys, "goal"), bad, GoalResponse, timeout=5)
            raise AssertionError("a NaN goal was accepted")
        except QueryError as exc:
            assert "finite" in exc.reason, exc.reason
        await client.close()


async def test_the_safety_screen_stops_the_base_before_a_chair_in_its_path(router, namespace):
    """The empty chair stands 2.2 m ahead (its front legs and seat edge at x = 1.98 m in world);
    a drive 3 m straight ahead ends ``blocked`` by the safety screen with the robot's front short
    of the chair (the sim's truth referees), and the base at rest."""
    from schemas.sim import Truth

    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "empty_chair"}, **SIM), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        await status.wait_for(lambda s: s.lease_held, 20)
        client = ActionClient(bus, NAV_DRIVE_TO)
        res = await client.run(DriveGoal(x_m=3.0, y_m=0.0, frame="base"), timeout_s=60)
        assert res.state == "failed" and res.result is not None, res
        assert res.result.outcome == "blocked" and "safety_screen" in res.reason, res.reason
        await odom.wait_for(lambda o: abs(o.linear_mps) < 0.01, 5)
        t = await truth.get(timeout=5)
        front_x = t.robot.x_m + 0.2  # the footprint's front (robot description: 0.40 m long)
        print(f"stopped with the front at x = {front_x:.3f} m, {1.98 - front_x:.3f} m short of the chair: {res.reason}")
        assert front_x < 1.98, f"the robot's front reached x = {front_x:.3f} m (the chair starts at 1.98 m)"
        assert res.result.travelled_m > 1.0, "it drove toward the chair before it stopped"
        await client.close()


async def _sideways_by_the_table(router, namespace, start_x_m: float, what: str):
    """dock_table (rect_table_1's edge at x = 1.0 m, top 0.715 m): drive to (``start_x_m``, 0)
    facing the table, then to (0.70, 0.30) facing it, 30 cm from the edge; the truth referees the
    end (on the goal, square to the table, the phone and cup unmoved). Returns the two results."""
    from schemas.sim import Truth

    top = 0.715
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "dock_table"}, **SIM), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        await status.wait_for(lambda s: s.lease_held, 20)
        client = ActionClient(bus, NAV_DRIVE_TO)
        t0 = await truth.get(timeout=5)
        # odom starts at the world origin with the robot (dock_table: the robot at (0, 0, 0))
        first = await client.run(DriveGoal(x_m=start_x_m, y_m=0.0, theta_rad=0.0, known_top_m=top), timeout_s=60)
        assert first.state == "succeeded", first.reason
        res = await client.run(DriveGoal(x_m=0.70, y_m=0.30, theta_rad=0.0, known_top_m=top), timeout_s=90)
        print(f"{what}: {res.state} {res.reason!r}, backed {res.result.turn_clear_backup_m:.3f} m, "
              f"{res.result.distance_to_goal_m * 100:.1f} cm from the goal, heading error "
              f"{math.degrees(res.result.heading_error_rad):.1f} deg, travelled {res.result.travelled_m:.2f} m")
        assert res.state == "succeeded", res.reason
        t = await truth.get(timeout=5)
        assert math.hypot(t.robot.x_m - 0.70, t.robot.y_m - 0.30) < 0.05, t.robot
        assert abs(t.robot.theta_rad) < math.radians(5.0), t.robot
        before = {o.name: o for o in t0.objects}
        for o in t.objects:
            moved = math.dist(o.pose.position_m[:2], before[o.name].pose.position_m[:2])
            assert moved < 0.01, f"{o.name} moved {moved * 100:.1f} cm: the base touched the table"
        await client.close()
        return first, res


async def test_a_turn_with_the_table_edge_inside_the_turning_circle_backs_up_and_drives_on(router, namespace):
    """Not in the papers (`motion.turn_clear_backups`): the base stands 30 cm from rect_table_1's
    edge (dock_table; at the top's height the body's turning circle is 0.33 m), and a drive 30 cm
    to the left must turn 90 deg there. The screen stops that turn; the drive backs straight up
    until the turn clears the edge, goes to a point short of the goal on the goal's heading and
    drives the rest straight: the base ends on the goal (truth), the table's phone and cup
    untouched. Without the backup (the papers' robot) the drive ends blocked at the first turn."""
    first, res = await _sideways_by_the_table(router, namespace, 0.70, "sideways by the edge")
    assert first.result.turn_clear_backup_m == 0.0
    assert 0.0 < res.result.turn_clear_backup_m <= 0.15, res.result


async def test_a_sideways_goal_beside_the_table_is_approached_along_its_heading(router, namespace):
    """Not in the papers (with `motion.turn_clear_backups`): from 40 cm off rect_table_1's edge
    (the turning circle clear), a goal facing the table 30 cm from its edge and 30 cm to the left
    (clickable trial 22's Fine correction at the kitchen counter). Driven turn-drive-turn the base
    arrives on a 72 deg bearing and its final turn is stopped with the edge beside it, where no
    backup clears it. Seeing the edge inside the goal's own turning circle (the screen's memory),
    the drive goes first to a point on the goal's heading line where that turn is clear and drives
    the rest straight: on the goal (truth), the table's phone and cup untouched."""
    await _sideways_by_the_table(router, namespace, 0.60, "sideways and turned")
