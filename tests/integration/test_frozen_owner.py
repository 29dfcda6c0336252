"""A frozen owner leaves nothing moving either (issue 14 item 3): the arm's owner is SIGSTOPped while
the arm moves. Its liveliness token stays (the process exists) and its lease has not lapsed (2 s
TTL), but its `LeaseAlive` beats stop: the driver pauses the arm where it is within 0.5 s of robot
time (before this, the arm ran on to its target). SIGCONT: the beats come back and the arm goes on
to the target it was given (a paused motion, not a lost lease)."""

from __future__ import annotations

import os
import signal

import numpy as np

from schemas.hw import ArmState
from services.common.bus import Latest
from services.common.clock import Clock as RobotClock
from tests.harness import ServiceUnderTest

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)


def _speed(a: ArmState) -> float:
    return float(np.max(np.abs(a.velocities_radps)))


async def test_a_frozen_owners_arm_is_paused_and_goes_on_when_it_wakes(router, namespace):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "empty_chair"}, **SIM), \
            ServiceUnderTest("tests.helpers.arm_mover", router, namespace, name="mover", config={"speed_radps": 0.4},
                             expect_clean_exit=False) as mover:
        bus.clock = RobotClock(bus)
        arm = bus.subscribe(bus.keys.arm_state, ArmState, Latest())
        moving = await arm.wait_for(lambda a: _speed(a) > 0.2, 20)
        target = moving.target_rad.copy()
        assert float(np.max(np.abs(target - moving.positions_rad))) > 0.5, "far from its target"
        t_stop = bus.clock.now()
        os.kill(mover.proc.pid, signal.SIGSTOP)
        try:
            still = await arm.wait_for(lambda a: _speed(a) < 0.01, 5)
            waited = still.header.stamp_s - t_stop
            print(f"arm still {waited:.3f} s (robot time) after SIGSTOP of its owner")
            assert waited < 0.5, f"the arm ran on {waited:.2f} s after its owner froze"
            assert float(np.max(np.abs(still.target_rad - still.positions_rad))) > 0.3, "it stopped short of its target"
            # paused, not taken away: the commanded target is kept, no new owner was needed
            np.testing.assert_allclose(still.target_rad, target, atol=1e-6)
            held = await arm.wait_for(lambda a: a.header.stamp_s >= still.header.stamp_s + 0.3, 5)
            assert float(np.max(np.abs(held.positions_rad - still.positions_rad))) < 0.01, "drifted while paused"
        finally:
            os.kill(mover.proc.pid, signal.SIGCONT)
        # awake again (well within its lease TTL): the arm goes on to the target it was given
        await arm.wait_for(lambda a: _speed(a) > 0.1, 10)
        done = await arm.wait_for(lambda a: a.at_target, 20)
        np.testing.assert_allclose(done.target_rad, target, atol=1e-6)
