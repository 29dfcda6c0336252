"""The eye-in-hand grasp's goal checks (002 sec 4.4), manipulation alone with its sensors played by
the test: ``method="eye_in_hand_2008"`` is no longer refused as unbuilt; a point the hand camera
cannot be put 30 cm above is refused with the reason before anything moves; a reachable one gets as
far as the leases (none without a hardware driver). The grasp itself on the sim is measured by
``elle bench manipulation --method eye_in_hand_2008``."""

from __future__ import annotations

from schemas.manipulation import GraspGoal, GripperStatus
from schemas.specs import MANIP_GRASP
from services.common.actions import ActionClient
from services.common.bus import Latest
from tests.contract.test_manipulation_alone import Sensors, _ab
from tests.harness import ServiceUnderTest


async def test_eye_in_hand_goals(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest("manipulation", router, namespace):
        grasp = ActionClient(bus, MANIP_GRASP)
        sensors = Sensors(bus)
        status = bus.subscribe(bus.keys.service("manipulation", "gripper"), GripperStatus, Latest())
        try:
            await status.wait_for(lambda s: s.state == "empty", 10)
            ok = GraspGoal(grasp_m=(_ab()[0] + 0.25, 0.0, 0.72), surface_height_m=0.715, method="eye_in_hand_2008")
            # the same workspace as the overhead grasp (001 Fig. 8)
            far = ok.model_copy(update={"grasp_m": (_ab()[0] + 0.40, 0.0, 0.72)})
            res = await grasp.run(far, timeout_s=10)
            assert res.result.outcome == "refused" and "outside the overhead workspace" in res.reason, res
            # inside the workspace (10 cm out, the overhead grasp reaches it) but the camera cannot be put
            # 30 cm above it: it rides beside the last link, so the fingertips would be nearer the axis
            near = ok.model_copy(update={"grasp_m": (_ab()[0] + 0.10, 0.0, 0.72)})
            res = await grasp.run(near, timeout_s=10)
            assert res.result.outcome == "refused" and "eye-in-hand view" in res.reason, res
            assert res.result.step == "check_goal"
            # a reachable point: past the goal checks, refused only for want of the leases
            res = await grasp.run(ok, timeout_s=20)
            assert res.result.outcome == "refused" and "cannot take" in res.reason, res
            assert "not built" not in res.reason
        finally:
            sensors.stop()
            await grasp.close()
