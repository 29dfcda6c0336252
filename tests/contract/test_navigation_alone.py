"""The navigation service alone, fed odometry by the test: a drive runs while odometry comes and
ends ``stale_input`` when it stops (fail closed); with no odometry at all it is refused with the
reason; the 2008 behaviours refuse bad goals with reasons."""

from __future__ import annotations

from schemas.hw import Odometry
from schemas.navigation import DriveGoal
from schemas.specs import NAV_DRIVE_TO
from services.common.actions import ActionClient
from tests.harness import ServiceUnderTest


async def test_stale_odometry_stops_the_drive(router, namespace):
    """Navigation alone, fed odometry by the test: a drive (contact permitted, so the screen's
    carriage is not needed) runs while odometry comes and ends ``stale_input`` when it stops;
    with no odometry at all a drive is refused with the reason."""
    import asyncio

    from schemas.common import Header, Pose2D
    from schemas.navigation import DriveFeedback

    async with router.bus(namespace) as bus, ServiceUnderTest("navigation", router, namespace):
        client = ActionClient(bus, NAV_DRIVE_TO)
        res = await client.run(DriveGoal(x_m=1.0, y_m=0.0), timeout_s=10)
        assert res.state == "failed" and res.result.outcome == "stale_input", res
        assert "hw/base/odom" in res.reason

        async def publish_odom(seconds: float) -> None:
            import time
            t_end = time.time() + seconds
            while time.time() < t_end:
                bus.publish(bus.keys.base_odom, Odometry(header=Header(stamp_s=time.time(), frame="odom"), pose=Pose2D()))
                await asyncio.sleep(0.02)

        feeder = asyncio.ensure_future(publish_odom(1.5))
        await asyncio.sleep(0.3)
        h = await client.send(DriveGoal(x_m=1.0, y_m=0.0, contact_permitted=True, contact_reason="test: no screen"),
                              timeout_s=20)
        fb: DriveFeedback = await asyncio.wait_for(h.feedback.get(), 5)
        assert fb.screen.startswith("off"), fb
        res = await asyncio.wait_for(h.result(), 15)
        feeder.cancel()
        assert res.state == "failed" and res.result.outcome == "stale_input", res
        assert "stale" in res.reason and "hw/base/odom" in res.reason
        await client.close()


async def test_dock_and_approach_2008_refuse_bad_goals_with_reasons(router, namespace):
    """Navigation alone, fed odometry: goals the 2008 behaviours cannot serve are refused at once
    with a reason a user can read (never a silent timeout, never a drive): NaN, a floor click
    to dock to, a click above the zenither's travel or too far, a surface's second step without
    the dock's h2* and edge."""
    import asyncio
    import time

    from schemas.action import GoalRequest, GoalResponse
    from schemas.common import Header, Pose2D
    from schemas.navigation import Approach2008Goal, DockGoal
    from schemas.specs import NAV_APPROACH_2008, NAV_DOCK
    from services.common.bus import QueryError

    async with router.bus(namespace) as bus, ServiceUnderTest("navigation", router, namespace):
        async def feed() -> None:
            while True:
                bus.publish(bus.keys.base_odom, Odometry(header=Header(stamp_s=time.time(), frame="odom"), pose=Pose2D()))
                await asyncio.sleep(0.02)

        feeder = asyncio.ensure_future(feed())
        try:
            await asyncio.sleep(0.3)
            bad = GoalRequest[DockGoal](goal_id="nan-dock", timeout_s=10.0,
                                        goal=DockGoal.model_construct(click_m=(float("nan"), 0.0, 0.7), frame="base"))
            try:
                await bus.query(NAV_DOCK.key(bus.keys, "goal"), bad, GoalResponse, timeout=5)
                raise AssertionError("a NaN goal was accepted")
            except QueryError as exc:
                assert "finite" in exc.reason, exc.reason
            cases = (
                (NAV_DOCK, DockGoal(click_m=(1.2, 0.0, 0.05)), "not a surface"),
                (NAV_DOCK, DockGoal(click_m=(1.2, 0.0, 1.40)), "sweep tops at"),
                (NAV_DOCK, DockGoal(click_m=(6.0, 0.0, 0.72)), "unreachable"),
                (NAV_APPROACH_2008, Approach2008Goal(click_m=(0.6, 0.0, 0.75), second_click=True), "dock first"),
                (NAV_APPROACH_2008, Approach2008Goal(click_m=(9.0, 0.0, 0.0)), "unreachable"),
                (NAV_APPROACH_2008, Approach2008Goal(click_m=(0.0, 0.0, 0.0)), "own position"),
            )
            for spec, goal, why in cases:
                client = ActionClient(bus, spec)
                res = await client.run(goal, timeout_s=10)
                assert res.state == "failed" and res.result.outcome == "refused", (goal, res)
                assert why in res.reason, res.reason
                await client.close()
        finally:
            feeder.cancel()
