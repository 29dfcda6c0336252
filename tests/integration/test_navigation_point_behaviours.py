"""The point behaviours of 002 and 003 on the simulated robot, each checked against the sim's
truth. Without perception (empty_chair: a wall to the left): bad goals answered with a reason
(NaN, a "floor" point 0.8 m up), Follow_Laserpoint puts the front on the floor point (003 Fig.
8), back_away goes 40 cm back and turns 180 deg (002 sec 4.5), a floor point behind the wall
ends ``blocked`` by the safety screen short of the wall. With perception (person_and_wall: a
seated person 2.2 m ahead, the wall with Post-its to the left): align_wall stands perpendicular
to the wall at the standoff (003 sec IV-A, perception's wall line), approach_person stops with
the fingertips 35 cm from the face, facing it (002 sec 4.5)."""

from __future__ import annotations

import math

import pytest

from schemas.action import GoalRequest, GoalResponse
from schemas.navigation import AlignWallGoal, ApproachPersonGoal, BackAwayGoal, BaseGateStatus, FollowGoal
from schemas.sim import Truth
from schemas.specs import NAV_ALIGN_WALL, NAV_APPROACH_PERSON, NAV_BACK_AWAY, NAV_FOLLOW
from services.common.actions import ActionClient
from services.common.bus import Latest, QueryError
from services.common.clock import Clock as RobotClock
from services.common.robot import RobotDescription
from services.navigation.config import BehavioursConfig, ScreenConfig
from services.navigation.screen import front_profile
from tests.harness import ServiceUnderTest

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)
RD = RobotDescription.default()
MANIP_X = float(RD.arm_base_in_base(ScreenConfig().carriage_height_m)[0, 3])
FINGERTIPS_X = front_profile(ScreenConfig(), RD)[-1][1]  # the folded gripper's front
FRONT = RD.base.footprint_length_m / 2
FACE_WORLD = (2.2 - 0.041, 0.0, 1.32)  # the seated person's face (services/sim/model.py, the chair at 2.2 m facing -x)
POSTIT_WORLD = (1.5, 1.5, 0.9)       # the first Post-it on the wall y = 1.5 (scenario person_and_wall)


def _ahead(t: Truth, d: float) -> tuple[float, float]:
    r = t.robot
    return r.x_m + d * math.cos(r.theta_rad), r.y_m + d * math.sin(r.theta_rad)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@pytest.mark.timeout(240)
async def test_follow_and_back_away_and_a_point_behind_the_wall(router, namespace):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "empty_chair"}, **SIM), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        await status.wait_for(lambda s: s.lease_held, 30)
        follow, back = clients = [ActionClient(bus, s) for s in (NAV_FOLLOW, NAV_BACK_AWAY)]

        async def base_point(p_world) -> tuple[float, float, float]:
            t = await truth.get(timeout=5)
            return tuple(float(v) for v in t.world_to_base(p_world))

        # bad goals: NaN fails the goal query's validation, with the reason; a high point is no floor button
        bad = GoalRequest[FollowGoal](goal_id="nan-follow", timeout_s=10.0,
                                      goal=FollowGoal.model_construct(point_m=(float("nan"), 0.0, 0.0), frame="base"))
        try:
            await bus.query(NAV_FOLLOW.key(bus.keys, "goal"), bad, GoalResponse, timeout=5)
            raise AssertionError("a NaN goal was accepted")
        except QueryError as exc:
            assert "finite" in exc.reason, exc.reason
        res = await follow.run(FollowGoal(point_m=(1.0, 0.0, 0.8)), timeout_s=20)
        assert res.state == "failed" and res.result.outcome == "refused" and "not a floor point" in res.reason, res

        # Follow_Laserpoint: the front just reaches the floor point (003 Fig. 8)
        p = (1.2, -0.4, 0.0)
        res = await follow.run(FollowGoal(point_m=await base_point(p)), timeout_s=90)
        assert res.state == "succeeded", res.reason
        t = await truth.get(timeout=5)
        fx, fy = _ahead(t, FRONT)
        print(f"follow: front {math.hypot(fx - p[0], fy - p[1]) * 100:.1f} cm from the floor point (truth), "
              f"robot's estimate {res.result.target_distance_m * 100:.1f} cm")
        assert math.hypot(fx - p[0], fy - p[1]) < 0.04, (fx, fy)
        assert res.result.target_distance_m < 0.03

        # back away 40 cm and turn 180 deg (002 sec 4.5)
        t0 = await truth.get(timeout=5)
        res = await back.run(BackAwayGoal(), timeout_s=90)
        assert res.state == "succeeded", res.reason
        t1 = await truth.get(timeout=5)
        dx, dy = t1.robot.x_m - t0.robot.x_m, t1.robot.y_m - t0.robot.y_m
        along = dx * math.cos(t0.robot.theta_rad) + dy * math.sin(t0.robot.theta_rad)
        assert abs(along + 0.40) < 0.03 and math.hypot(dx, dy) < 0.43, (dx, dy)
        assert abs(_wrap(t1.robot.theta_rad - t0.robot.theta_rad - math.pi)) < math.radians(4), t1.robot

        # a floor point behind the wall (y = 1.5): the screen stops the base short of the wall, with the reason
        res = await follow.run(FollowGoal(point_m=await base_point((1.0, 2.5, 0.0))), timeout_s=90)
        assert res.state == "failed" and res.result.outcome == "blocked", res
        assert "safety_screen" in res.reason, res.reason
        t = await truth.get(timeout=5)
        assert _ahead(t, FINGERTIPS_X)[1] < 1.5 - 0.01, "the folded fingertips reached the wall"
        assert not t.gripper_contacts, t.gripper_contacts
        for c in clients:
            await c.close()


@pytest.mark.timeout(300)
async def test_align_wall_and_approach_person(router, namespace):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 2.0, "scenario": "person_and_wall"}, **SIM), \
            ServiceUnderTest("perception", router, namespace), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        await status.wait_for(lambda s: s.lease_held, 30)
        person, wall = clients = [ActionClient(bus, s) for s in (NAV_APPROACH_PERSON, NAV_ALIGN_WALL)]

        async def base_point(p_world) -> tuple[float, float, float]:
            t = await truth.get(timeout=5)
            return tuple(float(v) for v in t.world_to_base(p_world))

        # wall alignment: perpendicular, the manipulator at the standoff from the wall (003 sec IV-A)
        res = await wall.run(AlignWallGoal(click_m=await base_point(POSTIT_WORLD)), timeout_s=240)
        assert res.state == "succeeded", res.reason
        r = res.result
        t = await truth.get(timeout=5)
        mx, my = _ahead(t, MANIP_X)
        print(f"align_wall: heading {math.degrees(t.robot.theta_rad):+.1f} deg (wall normal -90), manipulator "
              f"{(POSTIT_WORLD[1] - my) * 100:.1f} cm from the wall, {(mx - POSTIT_WORLD[0]) * 100:+.1f} cm along it "
              f"(truth); wall line rms {r.rms_m * 1000:.1f} mm")
        assert abs(_wrap(t.robot.theta_rad - math.pi / 2)) < math.radians(3), t.robot
        assert abs((POSTIT_WORLD[1] - my) - BehavioursConfig().wall_standoff_m) < 0.04 and abs(mx - POSTIT_WORLD[0]) < 0.05, (mx, my)
        assert r.wall_normal_base_xy is not None and r.wall_normal_base_xy[0] < -0.99, r.wall_normal_base_xy

        # the delivery approach: the folded fingertips 35 cm from the face, facing it (002 sec 4.5)
        res = await person.run(ApproachPersonGoal(face_m=await base_point(FACE_WORLD)), timeout_s=120)
        assert res.state == "succeeded", res.reason
        t = await truth.get(timeout=5)
        mx, my = _ahead(t, FINGERTIPS_X)
        d = math.hypot(FACE_WORLD[0] - mx, FACE_WORLD[1] - my)
        bearing = _wrap(math.atan2(FACE_WORLD[1] - t.robot.y_m, FACE_WORLD[0] - t.robot.x_m) - t.robot.theta_rad)
        print(f"approach_person: {res.result.outcome}, fingertips {d * 100:.1f} cm from the face, bearing "
              f"{math.degrees(bearing):+.1f} deg (truth); {res.result.reason}")
        # 35 cm, or a little short where the screen stopped for the knees (their top unknown to the line)
        assert res.result.outcome in ("reached", "obstacle"), res.result
        assert 0.31 < d < 0.45 and abs(bearing) < math.radians(4), (d, bearing)
        assert abs(res.result.target_distance_m - d) < 0.03, (res.result.target_distance_m, d)

        for c in clients:
            await c.close()
