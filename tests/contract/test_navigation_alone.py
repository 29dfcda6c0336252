"""The navigation service alone, fed odometry by the test: a drive runs while odometry comes and
ends ``stale_input`` when it stops (fail closed); with no odometry at all it is refused with the
reason."""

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


async def test_dock_and_approach_2008_are_refused_with_what_they_need(router, namespace):
    """Declared for the executive but not built yet: answered at once, the reason names what is
    missing (never a silent timeout)."""
    from schemas.navigation import Approach2008Goal, DockGoal
    from schemas.specs import NAV_APPROACH_2008, NAV_DOCK

    async with router.bus(namespace) as bus, ServiceUnderTest("navigation", router, namespace):
        for spec, goal, needs in ((NAV_DOCK, DockGoal(click_m=(1.2, 0.0, 0.72)), "zenither sweep"),
                                  (NAV_APPROACH_2008, Approach2008Goal(click_m=(1.5, 0.0, 0.0), second_click=True),
                                   "potential-field")):
            client = ActionClient(bus, spec)
            res = await client.run(goal, timeout_s=10)
            assert res.state == "failed" and res.result.outcome == "refused", res
            assert "not built yet" in res.reason and needs in res.reason, res.reason
            await client.close()
