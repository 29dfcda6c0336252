"""A dead owner leaves nothing moving: the arm's owner is killed (-9) while the arm moves; the
driver revokes its lease when its liveliness token vanishes and holds the arm where it is —
within 0.5 s of robot time, measured on the sim's arm state."""

from __future__ import annotations

import os
import signal

import numpy as np

from schemas.hw import ArmState, ZenitherState
from services.common.bus import Latest
from services.common.clock import Clock as RobotClock
from services.common.lease import Lease
from services.common.robot import RobotDescription
from tests.harness import ServiceUnderTest

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)


async def test_killing_the_arms_owner_stops_the_arm(router, namespace):
    """... and the zenither's (issue 14 item 3: arm and zenither commands get a watchdog like the
    base, or a hold-position rule, when their owner vanishes): the carriage is held too."""
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "empty_chair"}, **SIM):
        bus.clock = RobotClock(bus)
        arm = bus.subscribe(bus.keys.arm_state, ArmState, Latest())
        zen = bus.subscribe(bus.keys.zenither_state, ZenitherState, Latest())
        z0 = (await zen.get(timeout=10)).height_m
        zd = RobotDescription.default().zenither
        far = zd.min_height_m if z0 - zd.min_height_m > zd.max_height_m - z0 else zd.max_height_m  # the far end
        async with ServiceUnderTest("tests.helpers.arm_mover", router, namespace, name="mover", expect_clean_exit=False,
                                    config={"zenither_m": far}) as mover:
            moving = await arm.wait_for(lambda a: float(np.max(np.abs(a.velocities_radps))) > 0.2, 20)
            assert float(np.max(np.abs(moving.target_rad - moving.positions_rad))) > 0.3, "far from its target"
            z = await zen.wait_for(lambda z: abs(z.velocity_mps) > 0.1, 10)
            assert abs(z.target_m - z.height_m) > 0.1, f"the carriage is near its target ({z.height_m:.3f} -> {z.target_m:.3f})"
            t_kill = bus.clock.now()
            os.kill(mover.proc.pid, signal.SIGKILL)
            zs = await zen.wait_for(lambda z: z.header.stamp_s > t_kill and abs(z.velocity_mps) < 0.005, 5)
            print(f"carriage still {zs.header.stamp_s - t_kill:.3f} s (robot time) after kill -9 of its owner")
            assert zs.header.stamp_s - t_kill < 0.5, f"the carriage stopped {zs.header.stamp_s - t_kill:.2f} s after its owner died"
            assert abs(zs.target_m - zs.height_m) < 0.02 and abs(zs.height_m - far) > 0.05, \
                f"the carriage was sent on to its last target ({zs.height_m:.3f} m, target {zs.target_m:.3f}, commanded {far:.3f})"
            still = await arm.wait_for(lambda a: float(np.max(np.abs(a.velocities_radps))) < 0.01, 5)
            print(f"arm still {still.header.stamp_s - t_kill:.3f} s (robot time) after kill -9 of its owner")
            assert still.header.stamp_s - t_kill < 0.5, f"the arm stopped {still.header.stamp_s - t_kill:.2f} s after its owner died"
            assert float(np.max(np.abs(still.target_rad - still.positions_rad))) < 0.02, "held where it was, not sent on"
            # and the arm and zenither are free for the next owner
            lease = await Lease(bus, bus.clock, "manipulation", ["arm", "zenither"]).acquire()
            await lease.release()
