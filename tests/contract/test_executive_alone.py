"""The executive alone on a loopback bus, against a fake robot (tests/helpers/fake_robot.py)
whose actions record the order they are called in: the Clickable World's sequences, the rule for
clicks while busy, `elle stop`, the safety monitors (a service gone, hung, the estop) and the
recovery after them, bad clicks refused with a reason."""

from __future__ import annotations

import asyncio
import math

from schemas.click import Click, ClickStatus
from schemas.executive import BehaviourOutcome, ExecutiveState, StopRequest
from schemas.manipulation import GripperStatus
from schemas.navigation import BaseStop
from services.common.bus import Fifo, Latest
from tests.harness import ServiceUnderTest
from tests.helpers.fake_robot import FakeRobot


async def eventually(pred, timeout=5.0, what="condition"):
    loop = asyncio.get_running_loop()
    t_end = loop.time() + timeout
    while not pred():
        if loop.time() > t_end:
            raise AssertionError(f"not within {timeout} s: {what}")
        await asyncio.sleep(0.05)


class Watch:
    def __init__(self, bus):
        k = bus.keys
        self.bus = bus
        self.state = bus.subscribe(k.service("executive", "state"), ExecutiveState, Latest())
        self.outcomes = bus.subscribe(k.service("executive", "outcome"), BehaviourOutcome, Fifo(16))
        self.status = bus.subscribe(k.service("executive", "click", "status"), ClickStatus, Fifo(32))
        self.stops = bus.subscribe(k.base_gate_stop("executive"), BaseStop, Fifo(16))

    async def ready(self, timeout=20.0):
        return await self.state.wait_for(lambda s: s.mode == "waiting" and s.robot_state != "unknown", timeout)

    def click(self, point, **kw) -> Click:
        c = Click(point_m=point, source="test", **kw)
        self.bus.publish(self.bus.keys.click, c)
        return c

    async def status_of(self, click_id, timeout=10.0) -> ClickStatus:
        return await self.status.wait_for(lambda s: s.id == click_id, timeout)

    async def outcome(self, timeout=30.0) -> BehaviourOutcome:
        return await self.outcomes.get(timeout=timeout)


async def test_grasp_on_table_sequence_then_deliver_to_table(router, namespace):
    async with router.bus(namespace) as bus, FakeRobot(router, namespace) as robot, \
            ServiceUnderTest("services.executive", router, namespace, name="executive"):
        w = Watch(bus)
        await w.ready()
        c = w.click((0.8, 0.1, 0.72))
        assert (await w.status_of(c.id)).accepted
        out = await w.outcome()
        assert (out.behaviour, out.outcome) == ("Grasp_On_Table", "succeeded"), out
        assert robot.calls == ["navigation/coarse", "perception/scan", "perception/classify", "navigation/medium",
                               "navigation/fine", "perception/scan", "perception/grasp", "manipulation/grasp",
                               "navigation/back_away", "manipulation/carry"], robot.calls
        # after the back-away, the carriage moves to keep the floor and table tops ahead in view
        carry = next(g for t, g in robot.goals if t == "manipulation/carry")
        pts = [tuple(p) for p in carry.keep_in_view_m]
        # the floor and table tops 0.8-3 m ahead at 0 and +-20 deg (0.8-1.0 m: a seated user's feet beside the robot)
        ahead = sorted({round(math.hypot(p[0], p[1]), 6) for p in pts})
        assert len(pts) == 45 and ahead == [0.8, 1.0, 1.5, 2.0, 3.0] and {p[2] for p in pts} == {0.0, 0.5, 1.0}, pts
        assert {round(math.degrees(math.atan2(p[1], p[0]))) for p in pts} == {-20, 0, 20}, pts
        assert [s.name for s in out.steps][:3] == ["table or wall?", "Coarse Navigation", "zenither sweep"]
        assert out.robot_state_after == "Object_In_Gripper"
        st = await w.state.wait_for(lambda s: s.robot_state == "Object_In_Gripper" and s.mode == "waiting", 5)
        assert st.last_outcome == "succeeded"
        # holding: a table click places (after the face check)
        robot.calls.clear()
        c = w.click((0.7, -0.1, 0.72))
        out = await w.outcome()
        assert (out.behaviour, out.outcome) == ("Deliver_To_Table", "succeeded"), out
        assert robot.calls[0] == "interface/face_near" and "manipulation/place" in robot.calls
        assert robot.calls.index("navigation/fine") < robot.calls.index("perception/place") < robot.calls.index("manipulation/place")


async def test_floor_clicks_wall_clicks_and_the_person(router, namespace):
    async with router.bus(namespace) as bus, FakeRobot(router, namespace) as robot, \
            ServiceUnderTest("services.executive", router, namespace, name="executive"):
        w = Watch(bus)
        await w.ready()
        # an object within t of a floor click (the fake Fine finds it 0 cm away): Grasp_On_Floor
        robot.fine_object_odom = (0.8, 0.05)
        w.click((0.8, 0.0, 0.02))
        out = await w.outcome()
        assert (out.behaviour, out.outcome) == ("Grasp_On_Floor", "succeeded"), out
        assert robot.calls[:2] == ["navigation/coarse", "navigation/fine"] and "manipulation/grasp" in robot.calls
        # holding, a face near the click: Deliver_To_Person
        robot.calls.clear()
        robot.face = True
        w.click((0.9, 0.2, 1.1))
        out = await w.outcome()
        assert (out.behaviour, out.outcome) == ("Deliver_To_Person", "succeeded"), out
        assert robot.calls == ["interface/face_near", "navigation/approach_person", "manipulation/deliver", "manipulation/stow"]
        # empty again; no object near a floor click: Follow_Laserpoint
        await w.state.wait_for(lambda s: s.robot_state == "Free_To_Grasp" and s.mode == "waiting", 5)
        robot.calls.clear()
        robot.fine_object_odom = None
        w.click((0.9, 0.0, 0.0))
        out = await w.outcome()
        assert (out.behaviour, out.outcome) == ("Follow_Laserpoint", "succeeded"), out
        assert robot.calls[-1] == "navigation/follow"
        # a wall: Reachout_And_Touch
        robot.calls.clear()
        robot.surface = "wall"
        w.click((0.9, 0.0, 0.9))
        out = await w.outcome()
        assert (out.behaviour, out.outcome) == ("Reachout_And_Touch", "succeeded"), out
        assert robot.calls[-3:] == ["navigation/align_wall", "manipulation/touch", "manipulation/stow"]


async def test_busy_clicks_are_refused_stop_cancels_and_bad_clicks_get_reasons(router, namespace):
    async with router.bus(namespace) as bus, FakeRobot(router, namespace) as robot, \
            ServiceUnderTest("services.executive", router, namespace, name="executive"):
        w = Watch(bus)
        await w.ready()
        robot.blocked.add("navigation/medium")
        c1 = w.click((0.8, 0.1, 0.72))
        await w.state.wait_for(lambda s: s.step == "Medium Navigation", 10)
        c2 = w.click((0.5, 0.0, 0.72))
        st = await w.status_of(c2.id)
        assert not st.accepted and "busy" in st.reason
        bus.publish(bus.keys.service("executive", "stop"), StopRequest(reason="test"))
        out = await w.outcome()
        assert out.click_id == c1.id and out.outcome == "cancelled" and "test" in out.reason, out
        await w.state.wait_for(lambda s: s.mode == "waiting", 5)
        await eventually(lambda: "navigation/medium" in robot.cancelled, what="the fake's medium goal was cancelled")
        robot.blocked.clear()
        for point, words in [((0.8, 0.0, 2.5), "reach"), ((0.8, 0.0, -0.5), "below the floor")]:
            c = Click(point_m=(0.0, 0.0, 0.0), source="test").model_copy(update={"point_m": point, "id": f"bad-{words}"})
            bus.publish(bus.keys.click, c)
            st = await w.status_of(c.id)
            assert not st.accepted and words in st.reason, st
        # holding and a wall: refused with the reason
        robot.gripper = "holding"
        robot.surface = "wall"
        await w.state.wait_for(lambda s: s.robot_state == "Object_In_Gripper", 5)
        w.click((0.8, 0.0, 0.9))
        out = await w.outcome()
        assert out.outcome == "refused" and "wall" in out.reason, out


async def test_monitors_stop_on_a_dead_or_hung_service_and_the_estop_then_recover(router, namespace):
    async with router.bus(namespace) as bus, FakeRobot(router, namespace) as robot, \
            ServiceUnderTest("services.executive", router, namespace, name="executive"):
        w = Watch(bus)
        await w.ready()
        # navigation dies mid-behaviour
        robot.blocked.add("navigation/coarse")
        w.click((0.8, 0.1, 0.72))
        await w.state.wait_for(lambda s: s.step == "Coarse Navigation", 10)
        await robot.kill("navigation")
        out = await w.outcome(timeout=10)
        assert out.outcome == "failed" and "navigation" in out.reason, out
        st = await w.state.wait_for(lambda s: s.mode == "fault", 5)
        assert any("navigation" in f for f in st.faults)
        c = w.click((0.8, 0.1, 0.72))
        assert "navigation" in (await w.status_of(c.id)).reason
        # it comes back: the executive's stop is sent to the new gate and cleared, ready again
        robot.blocked.clear()
        await robot.revive("navigation")
        await w.ready(10)
        stop = await w.stops.wait_for(lambda s: not s.engaged, 10)
        assert not stop.engaged
        # perception hangs (token alive, no heartbeat) mid-scan: stop and fail with the reason
        robot.blocked.add("perception/scan")
        w.click((0.8, 0.1, 0.72))
        await w.state.wait_for(lambda s: s.step == "zenither sweep", 10)
        robot.hung.add("perception")
        out = await w.outcome(timeout=10)
        assert out.outcome == "failed" and "perception" in out.reason and "responding" in out.reason, out
        await eventually(lambda: "perception/scan" in robot.cancelled, what="the fake's scan was cancelled")
        robot.hung.clear()
        robot.blocked.clear()
        await w.ready(10)
        # the estop: the running behaviour stops, clicks are refused until it is released
        robot.blocked.add("navigation/medium")
        w.click((0.8, 0.1, 0.72))
        await w.state.wait_for(lambda s: s.step == "Medium Navigation", 10)
        robot.estop = True
        out = await w.outcome(timeout=10)
        assert out.outcome == "failed" and "emergency stop" in out.reason, out
        await w.state.wait_for(lambda s: s.mode == "estop", 5)
        engaged = await w.stops.wait_for(lambda s: s.engaged and "emergency" in s.reason, 5)
        assert engaged.engaged
        c = w.click((0.8, 0.1, 0.72))
        assert "emergency stop" in (await w.status_of(c.id)).reason
        robot.estop = False
        robot.blocked.clear()
        await w.ready(10)


async def test_far_click_drives_closer_and_asks_for_a_second_click(router, namespace):
    from schemas.click import ClickRequest

    async with router.bus(namespace) as bus, FakeRobot(router, namespace) as robot, \
            ServiceUnderTest("services.executive", router, namespace, name="executive"):
        w = Watch(bus)
        requests = bus.subscribe(bus.keys.click_request, ClickRequest, Fifo(4))
        await w.ready()
        c1 = w.click((2.5, 0.0, 0.72))
        req = await requests.get(timeout=10)
        # after the drive, the carriage moved so the cameras see the click past the folded arm
        assert robot.calls == ["navigation/drive_to", "manipulation/stow"] and "again" in req.reason, robot.calls
        title, stow = robot.goals[-1]
        assert stow.keep_in_view_m is not None and abs(stow.keep_in_view_m[2] - 0.72) < 1e-6, stow
        # 1.0 m short, facing a table click (a floor click: 30 deg off the forward axis, below)
        drive = robot.goals[0][1]
        assert abs(drive.x_m - 1.5) < 1e-6 and abs(drive.y_m) < 1e-6 and abs(drive.theta_rad) < 1e-6, drive
        st = await w.state.wait_for(lambda s: s.waiting_for_click, 5)
        assert st.step == "wait for a second click"
        c2 = w.click((0.9, 0.0, 0.72), request_id=req.id)
        out = await w.outcome()
        assert (out.behaviour, out.outcome) == ("Grasp_On_Table", "succeeded"), out
        # the outcome belongs to the click that started it (a client waits for that id), and names the second
        assert (out.click_id, out.second_click_id) == (c1.id, c2.id), out
        assert robot.calls[2] == "navigation/coarse"


async def test_a_far_floor_click_stops_with_the_click_off_the_folded_arms_line(router, namespace):
    """A floor point 1.0 m straight ahead is hidden by the folded arm at the screen height, and the
    carriage low enough to clear it puts the arm in the user's laser path: the two-step stops with
    the click 30 deg to the side it lies on (second_click_bearing_deg)."""
    from schemas.click import ClickRequest

    async with router.bus(namespace) as bus, FakeRobot(router, namespace) as robot, \
            ServiceUnderTest("services.executive", router, namespace, name="executive"):
        w = Watch(bus)
        requests = bus.subscribe(bus.keys.click_request, ClickRequest, Fifo(4))
        await w.ready()
        w.click((2.5, -0.3, 0.0))
        await requests.get(timeout=10)
        drive = robot.goals[0][1]
        to_click = math.atan2(-0.3 - drive.y_m, 2.5 - drive.x_m)
        # the click lies to the right: the robot stops turned left of it, so it sees the click 30 deg to its right
        assert abs((drive.theta_rad - to_click) - math.radians(30.0)) < 1e-6, (drive, to_click)


async def test_holding_an_object_with_the_arm_out_a_far_click_folds_the_arm_before_the_second_click(router, namespace):
    """Held out where the grasp left it, the arm and the object hide a low table's top from the
    omni camera at the two-step's 1.0 m, and the second click never came (clickable place trials);
    folded before the drive, the held object stood in the safety screen's plane and stopped it."""
    from schemas.click import ClickRequest

    async with router.bus(namespace) as bus, FakeRobot(router, namespace) as robot, \
            ServiceUnderTest("services.executive", router, namespace, name="executive"):
        w = Watch(bus)
        requests = bus.subscribe(bus.keys.click_request, ClickRequest, Fifo(4))
        grip = bus.subscribe(bus.keys.service("manipulation", "gripper"), GripperStatus, Latest())
        robot.gripper, robot.arm_stowed = "holding", False
        await grip.wait_for(lambda g: g.state == "holding" and g.arm_stowed is False, 5)
        await w.state.wait_for(lambda s: s.mode == "waiting" and s.robot_state == "Object_In_Gripper", 20)
        await grip.wait_for(lambda g: g.arm_stowed is False, 5)   # a second one: the executive has seen one too
        w.click((2.5, 0.0, 0.45))
        req = await requests.get(timeout=10)
        assert "again" in req.reason
        assert robot.calls[-2:] == ["navigation/drive_to", "manipulation/stow"], robot.calls   # folded after the drive
        assert robot.goals[-1][1].keep_in_view_m is not None      # ... with the click kept in the cameras' view
        st = await w.state.wait_for(lambda s: s.waiting_for_click, 5)
        assert st.robot_state == "Object_In_Gripper"


async def test_a_lost_click_request_fails_the_behaviour_with_its_reason(router, namespace):
    from schemas.click import ClickRequest

    async with router.bus(namespace) as bus, FakeRobot(router, namespace), \
            ServiceUnderTest("services.executive", router, namespace, name="executive"):
        w = Watch(bus)
        requests = bus.subscribe(bus.keys.click_request, ClickRequest, Fifo(4))
        await w.ready()
        w.click((2.5, 0.0, 0.72))
        req = await requests.get(timeout=10)
        bus.publish(bus.keys.click_status, ClickStatus(id=req.id, accepted=False, reason="lost: the interface restarted"))
        out = await w.outcome()
        assert out.outcome == "failed" and "second click" in out.reason and "restarted" in out.reason, out
        await w.ready(5)


async def test_a_goal_still_ending_keeps_the_executive_stopping_and_an_arm_left_out_is_folded_first(router, namespace):
    """Two rules found by the whole-stack fault tests (tests/integration/test_executive_arm_faults.py):
    (1) a child goal whose clean-up outlasts the behaviour's bound (navigation's Coarse waiting
    on the cancel of a scan a SIGSTOPped perception cannot hear) keeps the executive ``stopping``
    and refusing clicks until it has ended — before, the executive was ready at once and the next
    click failed with "coarse is busy"; (2) with an empty gripper and the arm out of its driving
    pose (an arm action stopped part-way), a click first folds the arm, before the base moves."""
    async with router.bus(namespace) as bus, FakeRobot(router, namespace) as robot, \
            ServiceUnderTest("services.executive", router, namespace, name="executive"):
        w = Watch(bus)
        await w.ready()
        robot.blocked.add("navigation/coarse")
        robot.linger["navigation/coarse"] = 7.0  # > the executive's 5 s clean-up bound
        c1 = w.click((0.8, 0.1, 0.72))
        await eventually(lambda: "navigation/coarse" in robot.calls, what="the coarse goal runs")
        bus.publish(bus.keys.service("executive", "stop"), StopRequest(reason="test"))
        out = await w.outcome(20)
        assert out.click_id == c1.id and out.outcome == "cancelled", out
        assert "navigation/coarse" in robot.cancelled
        st = await w.state.wait_for(lambda s: s.behaviours_run >= 1, 5)
        assert st.mode == "stopping" and "navigation/coarse" in st.text, st
        c2 = w.click((0.8, 0.1, 0.72))
        refused = await w.status_of(c2.id)
        assert not refused.accepted and "still stopping" in refused.reason, refused
        await w.state.wait_for(lambda s: s.mode == "waiting", 15)  # the coarse goal has ended
        robot.blocked.clear()
        robot.linger.clear()
        # the arm left out: folded first, then the cascade as usual
        grip = bus.subscribe(bus.keys.service("manipulation", "gripper"), GripperStatus, Latest())
        robot.arm_stowed = False
        await grip.wait_for(lambda g: g.arm_stowed is False, 5)
        await grip.wait_for(lambda g: g.arm_stowed is False, 5)  # a second one: the executive has seen one too
        robot.calls.clear()
        c3 = w.click((0.8, 0.1, 0.72))
        assert (await w.status_of(c3.id)).accepted
        out = await w.outcome()
        assert out.outcome == "succeeded", out
        assert robot.calls[:2] == ["manipulation/stow", "navigation/coarse"], robot.calls
        assert out.steps[0].name == "fold the arm first", out.steps
        # stowed (the fake's stow folded it): no fold before the next one
        robot.calls.clear()
        robot.gripper = "empty"
        await w.state.wait_for(lambda s: s.robot_state == "Free_To_Grasp" and s.mode == "waiting", 5)
        w.click((0.8, 0.1, 0.72))
        await w.outcome()
        assert robot.calls[0] == "navigation/coarse", robot.calls


async def test_carry_view_as_is_leaves_the_carriage_after_the_back_away(router, namespace):
    async with router.bus(namespace) as bus, FakeRobot(router, namespace) as robot, \
            ServiceUnderTest("services.executive", router, namespace, name="executive",
                             config={"carry_view": "as_is"}):
        w = Watch(bus)
        await w.ready()
        w.click((0.8, 0.1, 0.72))
        out = await w.outcome()
        assert (out.behaviour, out.outcome) == ("Grasp_On_Table", "succeeded"), out
        assert robot.calls[-2:] == ["manipulation/grasp", "navigation/back_away"], robot.calls


async def test_a_back_away_stopped_by_the_screen_leaves_the_grasp_done_and_the_object_held(router, namespace):
    """The back-away after a grasp blocked by the safety screen (Table 3 trial 16: "obstacle within
    the turning circle"): the object is in the gripper, so the grasp behaviour succeeds, holding it
    where the robot stopped; the step is recorded as failed and the carry view is skipped."""
    from schemas.navigation import NavBehaviourResult

    async with router.bus(namespace) as bus, FakeRobot(router, namespace) as robot, \
            ServiceUnderTest("services.executive", router, namespace, name="executive"):
        robot.results["navigation/back_away"] = lambda goal: NavBehaviourResult(
            outcome="blocked", reason="turning: stop by safety_screen: obstacle within the turning circle (0.67 m)")
        w = Watch(bus)
        await w.ready()
        w.click((0.8, 0.1, 0.72))
        out = await w.outcome()
        assert (out.behaviour, out.outcome) == ("Grasp_On_Table", "succeeded"), out
        assert robot.calls[-2:] == ["manipulation/grasp", "navigation/back_away"], robot.calls
        back = next(s for s in out.steps if s.name == "back away and turn")
        assert back.outcome == "failed" and "turning circle" in back.detail, back
        assert out.robot_state_after == "Object_In_Gripper"
        assert "manipulation/carry" not in robot.calls


async def _click_a_table_where_nothing_is_segmented(router, namespace, config=None):
    """One table click on a fake robot whose grasp feature segments nothing: the outcome, and the
    (title, goal) of every action the executive started."""
    async with router.bus(namespace) as bus, FakeRobot(router, namespace) as robot, \
            ServiceUnderTest("services.executive", router, namespace, name="executive", config=config):
        robot.nothing_segmented = True
        w = Watch(bus)
        await w.ready()
        w.click((0.8, 0.1, 0.72))
        return await w.outcome(), list(robot.goals)


async def test_nothing_segmented_on_a_flat_table_grasps_at_the_click_with_the_hand_camera(router, namespace):
    """The grasp scan segments nothing near the click (a pill, a fork: flatter than the laser's
    noise): the executive sends 002's eye-in-hand grasp to the click on the scan's surface
    (executive.unsegmented_grasp, default eye_in_hand); ``refuse`` fails as 001 did (next test)."""
    out, goals = await _click_a_table_where_nothing_is_segmented(router, namespace)
    assert (out.behaviour, out.outcome) == ("Grasp_On_Table", "succeeded"), out
    goal = next(g for t, g in goals if t == "manipulation/grasp")
    assert goal.method == "eye_in_hand_2008" and goal.object_height_m == 0.0
    assert goal.surface_height_m == 0.72 and goal.grasp_m[2] == 0.72


async def test_nothing_segmented_with_unsegmented_grasp_refuse_fails_as_001_did(router, namespace):
    out, goals = await _click_a_table_where_nothing_is_segmented(router, namespace, {"unsegmented_grasp": "refuse"})
    assert (out.behaviour, out.outcome) == ("Grasp_On_Table", "failed"), out
    assert "no object segmented near the click" in out.reason and "manipulation/grasp" not in [t for t, _ in goals]
