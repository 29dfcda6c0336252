"""The perception service with the sim service on a loopback bus: the scan action drives the
zenither and tilt servo and assembles a cloud; feature queries answer on it. Perception alone
(bad requests, bad payloads) is tests/contract/test_perception_service.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.perception import (
    FeatureRequest, GraspReply, ObjectsReply, ScanGoal, SurfaceReply,
)
from services.common.actions import ActionClient
from schemas.sim import Truth
from schemas.specs import PERCEPTION_SCAN
from services.common.bus import Latest, QueryError
from tests.harness import ServiceUnderTest

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)
PHONE_CLICK = (0.70, 0.05, 0.72)  # near the phone on rect_table_1 in phone_near_table (robot at x = 0.9 m)


async def test_grasp_scan_and_features(router, namespace):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": "max", "scenario": "phone_near_table"}, **SIM), \
            ServiceUnderTest("perception", router, namespace):
        q = bus.keys.query
        with pytest.raises(QueryError, match="no scan yet"):
            await bus.query(q("perception", "surface"), FeatureRequest(click_m=PHONE_CLICK), SurfaceReply, timeout=5)
        client = ActionClient(bus, PERCEPTION_SCAN)
        goal = ScanGoal(preset="grasp", carriage_height_m=0.915, azimuth_rad=math.atan2(PHONE_CLICK[1], PHONE_CLICK[0]))
        handle = await client.send(goal, timeout_s=120)
        res = await handle.result()
        assert res.state == "succeeded", res.reason
        scan = res.result
        assert scan.range_image_m.shape == (200, 320), "the grasp scan is 320 x 200 (001 sec 3.2)"
        assert len(scan.cloud.points_m) > 10_000
        # the duration follows the hardware: 200 rows x 2.4 lines / 20 Hz = 24 s of robot time
        # (001 sec 3.2), plus positioning
        assert 24.0 <= scan.duration_s < 32.0, scan.duration_s
        assert np.all(np.diff(scan.row_tilt_rad) > 0) and np.allclose(np.diff(scan.row_tilt_rad), np.radians(0.3), atol=1e-6)
        assert not handle.feedback.empty()
        surf = await bus.query(q("perception", "surface"), FeatureRequest(click_m=PHONE_CLICK, scan_id=scan.scan_id), SurfaceReply, timeout=10)
        # one surface, one scan: within twice the paper's 7.1 mm *mean* error (the 12-surface mean
        # itself is checked in tests/sim/perception/test_sim_accuracy.py)
        assert abs(surf.height_m - 0.715) < 2 * 0.0071, f"table 0.715 m, measured {surf.height_m:.4f} m"
        objs = await bus.query(q("perception", "objects"), FeatureRequest(click_m=PHONE_CLICK), ObjectsReply, timeout=10)
        assert objs.target >= 0 and objs.objects
        grasp = await bus.query(q("perception", "grasp"), FeatureRequest(click_m=PHONE_CLICK), GraspReply, timeout=10)
        assert grasp.flat and grasp.grasp_m is not None
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        world = await truth.get(timeout=5)
        phone = next(o for o in world.objects if o.category == "cellphone").pose.position_m
        phone_base = (phone[0] - world.robot.x_m, phone[1] - world.robot.y_m)  # the robot faces +x, unmoved
        err = float(np.hypot(grasp.grasp_m[0] - phone_base[0], grasp.grasp_m[1] - phone_base[1]))
        assert err < 0.03, f"grasp at {grasp.grasp_m}, phone centre at {phone_base}: {err * 100:.1f} cm"
        # the overhead pre-condition ran; whether it passes depends on the noise of this scan (laser
        # returns > 2 cm above the surface in the swept cuboid) -- see the issue notes
        assert grasp.overhead_clear is not None
        # a click on the wall-less floor far from the scan is refused with a reason
        with pytest.raises(QueryError):
            await bus.query(q("perception", "surface"), FeatureRequest(click_m=(0.5, 3.0, 0.0)), SurfaceReply, timeout=10)


async def test_zenither_sweep_table_vs_wall_and_wall_line(router, namespace):
    """003 IV-A on a 2008 zenither sweep of person_and_wall: a click on the wall is a wall, one
    on the low table a table; the wall line lies 1.5 m away with its normal toward the robot."""
    from schemas.perception import ClassifyReply, WallLineReply

    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": "max", "scenario": "person_and_wall"}, **SIM), \
            ServiceUnderTest("perception", router, namespace):
        client = ActionClient(bus, PERCEPTION_SCAN)
        res = await client.run(ScanGoal(preset="zenither_sweep"), timeout_s=120)
        assert res.state == "succeeded", res.reason
        sweep = res.result
        assert sweep.row_carriage_height_m[0] < 0.05 and sweep.row_carriage_height_m[-1] > 0.85
        q = bus.keys.query("perception", "classify")
        wall = await bus.query(q, FeatureRequest(click_m=(1.5, 1.5, 0.9)), ClassifyReply, timeout=10)
        table = await bus.query(q, FeatureRequest(click_m=(1.2, -1.3, 0.40)), ClassifyReply, timeout=10)
        assert wall.surface == "wall", wall
        assert table.surface == "table", table
        line = await bus.query(bus.keys.query("perception", "wall_line"), FeatureRequest(click_m=(1.5, 1.5, 0.9)),
                               WallLineReply, timeout=10)
        assert abs(line.distance_m - 1.5) < 0.05 and line.normal_xy[1] < -0.95, line


async def test_scan_fails_at_once_on_estop_and_when_the_sim_dies(router, namespace):
    """issue 14: a scan started under the estop failed after 30 s with "is the sim running?"; a
    kill -9 of the sim mid-scan hung the client to its 60 s timeout. Now: refused at once with the
    estop's reason, stopped the moment it engages, and failed within seconds (wall) when the
    hardware driver dies, naming it."""
    import asyncio
    import time

    from schemas.hw import EStop, EStopRelease, EStopState

    async with router.bus(namespace) as bus, \
            ServiceUnderTest("perception", router, namespace):
        sim = ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "phone_near_table"},
                               expect_clean_exit=False, **SIM)
        async with sim:
            client = ActionClient(bus, PERCEPTION_SCAN)
            estop = bus.subscribe(bus.keys.estop_state, EStopState, Latest())
            bus.publish(bus.keys.estop, EStop(engaged=True, reason="a person in the way"))
            await estop.wait_for(lambda s: s.engaged, 5)
            await asyncio.sleep(0.3)  # wall: perception's own view of the state (1 Hz and on change)
            t0 = time.monotonic()
            res = await (await client.send(ScanGoal(preset="edge"), timeout_s=60)).result()
            assert res.state == "failed" and "estop engaged: a person in the way" in res.reason, res
            assert time.monotonic() - t0 < 3.0
            bus.publish(bus.keys.estop_release, EStopRelease(operator="test"))
            await estop.wait_for(lambda s: not s.engaged, 5)
            # engaged mid-scan: the scan stops with the reason
            handle = await client.send(ScanGoal(preset="edge"), timeout_s=60)
            await handle.feedback.get()
            bus.publish(bus.keys.estop, EStop(engaged=True, reason="stop now"))
            t0 = time.monotonic()
            res = await handle.result()
            assert res.state == "failed" and "stop now" in res.reason, res
            assert time.monotonic() - t0 < 3.0
            bus.publish(bus.keys.estop_release, EStopRelease(operator="test"))
            await estop.wait_for(lambda s: not s.engaged, 5)
            # the driver dies mid-scan
            handle = await client.send(ScanGoal(preset="edge"), timeout_s=60)
            fb = await handle.feedback.get()
            while fb.phase == "positioning":
                fb = await handle.feedback.get()
            sim.proc.kill()
            t0 = time.monotonic()
            res = await handle.result()
            # its token vanishing ("... is gone"), or a renewal in flight then that it never answers
            assert res.state == "failed" and "hardware driver sim" in res.reason, res
            assert time.monotonic() - t0 < 5.0, f"the scan took {time.monotonic() - t0:.1f} s to fail"
            await client.close()
