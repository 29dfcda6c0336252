"""The manipulation service alone, its sensors played by the test: bad goals are answered with a
reason a user can read before anything moves — NaN, outside the 001 Fig. 8 workspace, a grasp
while holding, a place while empty, no sensors at all — and the gripper state follows the finger
forces (001 sec 4.4.1) on ``manipulation/gripper``."""

from __future__ import annotations

import asyncio
import math
import time

import numpy as np

from schemas.common import Header, Wrench
from schemas.hw import ArmState, EStopState, FingerWrenches, ForcePlateWrench, GripperState, PalmIR, ZenitherState
from schemas.manipulation import CarryGoal, GraspGoal, GripperStatus, PlaceGoal, StowGoal, TouchGoal
from schemas.specs import MANIP_CARRY, MANIP_GRASP, MANIP_PLACE, MANIP_STOW, MANIP_TOUCH
from services.common.actions import ActionClient
from services.common.bus import Latest
from services.common.robot import RobotDescription
from tests.harness import ServiceUnderTest, bad_payload_sweep

RD = RobotDescription.default()


class Sensors:
    """arm, gripper, carriage, fingers, plate and palm IR at 50 Hz, stamped in wall time (the
    service follows the wall clock without a sim)."""

    def __init__(self, bus):
        self.bus = bus
        self.grip_n, self.aperture_m = 0.0, RD.gripper.max_aperture_m
        self._task = asyncio.ensure_future(self._run())

    async def _run(self):
        k = self.bus.keys
        q = np.asarray(RD.arm.q_home_rad, float)
        while True:
            h = Header(stamp_s=time.time())
            self.bus.publish(k.arm_state, ArmState(header=h, positions_rad=q, velocities_radps=np.zeros(5),
                                                   efforts_nm=np.zeros(5), target_rad=q, at_target=True))
            self.bus.publish(k.gripper_state, GripperState(header=h, aperture_m=self.aperture_m))
            self.bus.publish(k.zenither_state, ZenitherState(header=h, height_m=0.815))
            f = self.grip_n
            self.bus.publish(k.fingers_wrench, FingerWrenches(header=h, left=Wrench(force_n=(0.3, f, 0.0)),
                                                              right=Wrench(force_n=(0.3, -f, 0.0))))
            self.bus.publish(k.forceplate_wrench, ForcePlateWrench(header=h, wrench=Wrench(force_n=(0.0, 0.0, 32.0))))
            self.bus.publish(k.palm_ir, PalmIR(header=h, blocked=False))
            await asyncio.sleep(0.02)

    def stop(self):
        self._task.cancel()


def _ab():
    return RD.arm_base_in_base(0.815)[:3, 3]


async def test_bad_goals_are_refused_with_a_reason(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest("manipulation", router, namespace) as svc:
        grasp, place, stow = ActionClient(bus, MANIP_GRASP), ActionClient(bus, MANIP_PLACE), ActionClient(bus, MANIP_STOW)
        ok = GraspGoal(grasp_m=(_ab()[0] + 0.25, 0.0, 0.72), surface_height_m=0.715)
        # no sensors at all: refused (stale), nothing moves
        res = await grasp.run(ok, timeout_s=10)
        assert res.state == "failed" and res.result.outcome == "stale_input" and "stale" in res.reason, res
        # NaN: the goal does not even decode; the reason says which field
        nan = GraspGoal.model_construct(grasp_m=(float("nan"), 0.0, 0.7), finger_yaw_rad=0.0, surface_height_m=0.715,
                                        rule="centroid", method="overhead_2009", object_height_m=None, header=Header())
        h = await grasp.send(nan, timeout_s=10)
        res = await h.result()
        assert res.state == "rejected" and "finite" in res.reason.lower(), res
        # the stow's point to keep in view, the same (the view model never sees a NaN)
        h = await stow.send(StowGoal.model_construct(keep_in_view_m=(0.9, float("nan"), 0.0), header=Header()), timeout_s=10)
        res = await h.result()
        assert res.state == "rejected" and "finite" in res.reason.lower(), res
        # the carry's points: none, or a NaN among them, do not decode either
        carry = ActionClient(bus, MANIP_CARRY)
        for pts, words in (([], "at least 1"), ([(2.0, 0.0, 0.0), (2.0, float("nan"), 0.0)], "finite")):
            h = await carry.send(CarryGoal.model_construct(keep_in_view_m=pts, header=Header()), timeout_s=10)
            res = await h.result()
            assert res.state == "rejected" and words in res.reason.lower(), res

        sensors = Sensors(bus)
        status = bus.subscribe(bus.keys.service("manipulation", "gripper"), GripperStatus, Latest())
        try:
            st = await status.wait_for(lambda s: s.state == "empty", 10)
            assert not st.busy and "open" in st.reason
            # outside the workspace (001 Fig. 8): too far, too close, too far to the side
            for xy, words in (((_ab()[0] + 0.40, 0.0), "outside the overhead workspace"),
                              ((_ab()[0] + 0.05, 0.0), "outside the overhead workspace"),
                              ((_ab()[0] + 0.20 * math.cos(1.0), 0.20 * math.sin(1.0)), "deg from the robot's forward axis")):
                res = await grasp.run(GraspGoal(grasp_m=(*xy, 0.72), surface_height_m=0.715), timeout_s=10)
                assert res.state == "failed" and res.result.outcome == "refused" and words in res.reason, res
                assert res.result.step == "check_goal"
            # an object taller than the 20 cm the overhead grasp assumes (001 sec 4.4.1)
            res = await grasp.run(ok.model_copy(update={"object_height_m": 0.3}), timeout_s=10)
            assert res.result.outcome == "refused" and "20 cm" in res.reason
            # a place with nothing in the gripper
            res = await place.run(PlaceGoal(place_m=(_ab()[0] + 0.25, 0.0, 0.57), surface_height_m=0.57), timeout_s=10)
            assert res.result.outcome == "refused" and "holds nothing" in res.reason, res
            # touches (003 sec IV-A): a wall facing away, out of reach, or too near to unfold in front of
            touch = ActionClient(bus, MANIP_TOUCH)
            for point, normal, words in (((0.71, 0.0, 0.9), (1.0, 0.0), "faces the other way"),
                                         ((0.95, 0.0, 0.9), (-1.0, 0.0), "cannot be touched"),
                                         ((0.55, 0.0, 0.9), (-1.0, 0.0), "too close")):
                res = await touch.run(TouchGoal(point_m=point, normal_xy=normal), timeout_s=10)
                assert res.state == "failed" and res.result.outcome == "refused" and words in res.reason, res
                assert res.result.step == "check_goal"
            # ... while a wall where navigation's align_wall stands the robot (the mount 45 cm from it) is
            # reachable: it gets as far as the leases (none without a hardware driver)
            res = await touch.run(TouchGoal(point_m=(0.71, 0.05, 1.0), normal_xy=(-1.0, 0.0)), timeout_s=20)
            assert res.result.outcome == "refused" and "cannot take" in res.reason, res
            # now the fingers feel 10 N at a 5 cm gap: holding (001 sec 4.4.1), and a grasp is refused
            sensors.grip_n, sensors.aperture_m = 10.0, 0.05
            st = await status.wait_for(lambda s: s.state == "holding", 10)
            assert st.left_force_n > 1.5 and abs(st.aperture_m - 0.05) < 1e-6
            res = await grasp.run(ok, timeout_s=10)
            assert res.result.outcome == "refused" and "holding something already" in res.reason, res
            assert res.result.holding
            # with no hardware driver there is no lease: a stow ends refused with the lease's reason
            res = await stow.run(StowGoal(), timeout_s=20)
            assert res.state == "failed" and res.result.outcome == "refused" and "arm" in res.reason, res
            # ... and a carry (it holds the arm as it is and moves the carriage: both leased)
            res = await carry.run(CarryGoal(keep_in_view_m=[(2.0, 0.0, 0.0)]), timeout_s=20)
            assert res.state == "failed" and res.result.outcome == "refused" and "cannot take" in res.reason, res
            assert res.result.holding
            # a latched estop: refused before anything moves, with the estop's own reason (issue 14 item 3)
            bus.publish(bus.keys.estop_state, EStopState(header=Header(stamp_s=time.time()), engaged=True, reason="person in the way"))
            sensors.grip_n, sensors.aperture_m = 0.0, RD.gripper.max_aperture_m
            await status.wait_for(lambda s: s.state == "empty", 10)
            res = await stow.run(StowGoal(), timeout_s=20)
            assert res.state == "failed" and res.result.outcome == "estop" and "person in the way" in res.reason, res
            report = await bad_payload_sweep(bus, svc, [bus.keys.fingers_wrench, bus.keys.arm_state])
            assert report["decode_errors"] >= report["sent"]
        finally:
            sensors.stop()
            for c in (grasp, place, stow, carry):
                await c.close()
