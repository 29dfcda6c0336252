"""The executive's safety monitors on the whole stack under the supervisor (issue 12 item 4):
kill -9 navigation while the base drives for a behaviour — the base is at zero within 0.5 s of
robot time (measured on the sim's odometry), the behaviour fails with a reason that names
navigation, the supervisor restarts it, and the next click is taken."""

from __future__ import annotations

import os
import signal

from schemas.click import ClickStatus
from schemas.executive import StopRequest
from schemas.hw import Odometry
from services.common.bus import Fifo, Latest
from tests.helpers.stack import FullStack


async def test_kill_navigation_while_driving_stops_the_base_fails_the_behaviour_and_recovers(tmp_path):
    async with FullStack(tmp_path, "phone_on_table") as st:
        await st.ready()
        bus = st.bus
        odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
        status = bus.subscribe(bus.keys.service("executive", "click", "status"), ClickStatus, Fifo(16))
        c = st.click((1.6, 0.0, 0.72))  # far: the two-step approach drives toward it first
        await status.wait_for(lambda s: s.id == c.id and s.accepted, 20)
        await odom.wait_for(lambda o: o.linear_mps > 0.2, 60)
        nav_pid = await st.pid("navigation")
        t_kill = bus.clock.now()
        os.kill(nav_pid, signal.SIGKILL)
        still = await odom.wait_for(lambda o: abs(o.linear_mps) < 0.01 and abs(o.angular_radps) < 0.02, 10)
        stop_s = still.header.stamp_s - t_kill
        print(f"base at zero {stop_s:.3f} s (robot time) after kill -9 of navigation")
        assert stop_s < 0.5, f"the base stopped {stop_s:.2f} s after its owner died"
        out = await st.outcome(60)
        assert out.outcome == "failed" and "navigation" in out.reason, out
        await st.wait_status(lambda s: s["navigation"].restarts >= 1 and s["navigation"].alive, 60, "navigation restarted")
        await st.ready(60)
        c2 = st.click((1.6, 0.0, 0.72))
        taken = await status.wait_for(lambda s: s.id == c2.id, 20)
        assert taken.accepted, taken
        await st.state.wait_for(lambda s: s.mode == "busy", 20)
        bus.publish(bus.keys.service("executive", "stop"), StopRequest(reason="test over"))
        out2 = await st.outcome(60)
        assert out2.click_id == c2.id and out2.outcome == "cancelled", out2
