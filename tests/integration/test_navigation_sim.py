"""The navigation service with the sim: it owns the base (its lease), and the base-command gate
is the only way a velocity reaches it — named sources with priorities, zero on a stale source,
latched stops on top, the estop too; bad payloads counted. Two services: the integration tier."""

from __future__ import annotations

import asyncio
import time

from schemas.common import Empty, Heartbeat
from schemas.hw import BaseCmdVel, EStop, EStopRelease, Odometry
from schemas.navigation import BaseGateStatus, BaseStop
from schemas.specs import BASE_GATE_STATUS
from services.common.bus import Latest
from services.common.clock import Clock as RobotClock
from services.common.lease import Lease, LeaseRefused
from tests.harness import ServiceUnderTest, bad_payload_sweep

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)


async def send_for(bus, source: str, v: float, robot_s: float) -> None:
    """Command ``v`` from ``source`` at 20 Hz for ``robot_s`` of robot time."""
    t_end = bus.clock.now() + robot_s
    while bus.clock.now() < t_end:
        bus.publish(bus.keys.base_gate_cmd(source), BaseCmdVel(linear_mps=v))
        await asyncio.sleep(0.05)


async def test_the_gate_owns_the_base(router, namespace):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "empty_chair"}, **SIM), \
            ServiceUnderTest("navigation", router, namespace) as nav:
        bus.clock = RobotClock(bus)
        odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        await status.wait_for(lambda s: s.lease_held, 20)
        # the gate holds the base: nobody else gets its lease
        try:
            await Lease(bus, bus.clock, "intruder", ["base"]).acquire()
            raise AssertionError("the base's lease must be the gate's")
        except LeaseRefused as exc:
            assert "in use by navigation" in exc.reason
        x0 = (await odom.get(timeout=5)).pose.x_m
        sender = asyncio.ensure_future(send_for(bus, "eval", 0.3, 1.0))
        # while it sends (a status read after it stopped may find the source already stale under load)
        await status.wait_for(lambda s: s.active_source == "eval" and not s.stopped, 5)
        await sender
        assert (await odom.get(timeout=2)).pose.x_m - x0 > 0.1, "a fresh source drives the base"
        # the source goes quiet: zero within the source timeout (0.25 s) + the base's deceleration
        t_quiet = bus.clock.now()
        stopped = await odom.wait_for(lambda o: abs(o.linear_mps) < 0.01, 5)
        assert stopped.header.stamp_s - t_quiet < 1.0
        st = await status.wait_for(lambda s: s.active_source == "", 5)
        assert "no fresh command source" in st.reasons[0]
        # a stop sits on top of every source, and only its monitor clears it
        bus.publish(bus.keys.base_gate_stop("safety_screen"), BaseStop(engaged=True, reason="obstacle ahead"))
        await status.wait_for(lambda s: any("safety_screen" in r for r in s.reasons), 5)
        x1 = (await odom.get(timeout=2)).pose.x_m
        await send_for(bus, "teleop", 0.3, 1.0)
        # first prove the gate took the commands in (a fresh teleop source at 0.3 m/s), then that it held
        st = await bus.ask(BASE_GATE_STATUS, Empty())
        teleop = next(s for s in st.sources if s.name == "teleop")
        assert teleop.fresh and abs(teleop.linear_mps - 0.3) < 1e-6 and st.stopped, st
        t_cmds = bus.clock.now()
        after = await odom.wait_for(lambda o: o.header.stamp_s >= t_cmds, 2)
        assert abs(after.pose.x_m - x1) < 0.01, "the stopped gate let the base move"
        bus.publish(bus.keys.base_gate_stop("safety_screen"), BaseStop(engaged=False))
        await status.wait_for(lambda s: not any("safety_screen" in r for r in s.reasons), 5)
        await send_for(bus, "teleop", 0.3, 1.0)
        assert (await odom.get(timeout=2)).pose.x_m - x1 > 0.1
        # the estop stops it too
        bus.publish(bus.keys.estop, EStop(engaged=True, reason="test"))
        await status.wait_for(lambda s: any("estop" in r for r in s.reasons), 5)
        bus.publish(bus.keys.estop_release, EStopRelease(operator="test"))
        await status.wait_for(lambda s: not any("estop" in r for r in s.reasons), 5)
        # an unknown source is refused and counted
        before = (await bus.ask(BASE_GATE_STATUS, Empty())).refused
        bus.publish(bus.keys.base_gate_cmd("rogue"), BaseCmdVel(linear_mps=1.0))
        await status.wait_for(lambda s: s.refused > before, 5)
        report = await bad_payload_sweep(bus, nav, [bus.keys.base_gate_cmd("eval"), bus.keys.base_gate_stop("x")])
        assert report["decode_errors"] >= report["sent"]


async def test_killing_the_gate_stops_the_base(router, namespace):
    """kill -9 of navigation while the base drives: nothing commands the base any more, so the
    driver's watchdog stops it within its 0.25 s (robot time) and the lease is revoked."""
    import os
    import signal

    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "empty_chair"}, **SIM), \
            ServiceUnderTest("navigation", router, namespace, expect_clean_exit=False) as nav:
        bus.clock = RobotClock(bus)
        odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        await status.wait_for(lambda s: s.lease_held, 20)
        driver = asyncio.ensure_future(send_for(bus, "eval", 0.4, 30.0))
        await odom.wait_for(lambda o: o.linear_mps > 0.3, 10)
        t_kill = bus.clock.now()
        os.kill(nav.proc.pid, signal.SIGKILL)
        stopped = await odom.wait_for(lambda o: abs(o.linear_mps) < 0.01, 5)
        driver.cancel()
        print(f"base at zero {stopped.header.stamp_s - t_kill:.3f} s (robot time) after kill -9 of the gate")
        assert stopped.header.stamp_s - t_kill < 0.5 + 0.25, f"stopped {stopped.header.stamp_s - t_kill:.2f} s after the kill"
        lease = await Lease(bus, bus.clock, "eval", ["base"]).acquire()  # the dead gate's lease is gone
        await lease.release()
