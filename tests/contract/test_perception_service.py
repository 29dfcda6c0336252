"""The perception service alone on a loopback bus: bad requests get reasons, a cloud given
inline is answered, bad payloads on its inputs are counted and survived, stale inputs fail a
scan closed. With the sim (the scan
action) it is tests/integration/test_perception_sim.py."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from schemas.common import Header
from schemas.perception import FeatureRequest, PointCloud, ScanGoal, SurfaceReply
from schemas.specs import PERCEPTION_SCAN
from services.common.actions import ActionClient
from services.common.bus import QueryError
from tests.harness import ServiceUnderTest, bad_payload_sweep


async def test_bad_requests_and_payloads(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest("perception", router, namespace) as svc:
        q = bus.keys.query("perception", "surface")
        empty = PointCloud(points_m=np.zeros((0, 3), np.float32))
        with pytest.raises(QueryError):
            await bus.query(q, FeatureRequest(click_m=(1, 0, 0.7), cloud=empty), SurfaceReply, timeout=5)
        nan = PointCloud.model_construct(header=Header(frame="base"), points_m=np.full((100, 3), np.nan, np.float32), intensities=None)
        with pytest.raises(QueryError):
            await bus.query(q, FeatureRequest(click_m=(1, 0, 0.7), cloud=nan), SurfaceReply, timeout=5)
        with pytest.raises(QueryError, match="no cached scan"):
            await bus.query(q, FeatureRequest(click_m=(1, 0, 0.7), scan_id="nope"), SurfaceReply, timeout=5)
        rng = np.random.default_rng(0)
        table = np.column_stack([rng.uniform(0.8, 1.2, 5000), rng.uniform(-0.2, 0.2, 5000), rng.normal(0.735, 0.003, 5000)])
        ok = await bus.query(q, FeatureRequest(click_m=(1.0, 0.0, 0.74), cloud=PointCloud(points_m=table.astype(np.float32))), SurfaceReply, timeout=5)
        assert 0.0 <= ok.height_m - 0.735 < 0.01  # the n_max/5 rule reads ~2 sigma above the mean (001 sec 4.2.1)
        # issue 14: 48 MB inline clouds at 4/s took perception from 295 to 1,909 MB (no admission
        # control); beyond max_request_mb (16) a request is refused at once, before decoding, with the reason
        huge = PointCloud(points_m=np.zeros((4_000_000, 3), np.float32))  # 48 MB
        with pytest.raises(QueryError, match=r"refused: the request is 48\.\d MB, .* at most 16\.0 MB"):
            await bus.query(q, FeatureRequest(click_m=(1, 0, 0.7), cloud=huge), SurfaceReply, timeout=30)
        del huge
        k = bus.keys
        report = await bad_payload_sweep(bus, svc, [k.zenither_state, k.tilt_state])
        assert report["decode_errors"] >= report["sent"]


async def test_stale_inputs_fail_closed(router, namespace):
    """Without current carriage/tilt states (robot time) a scan fails at once with the reason and
    the heartbeat says which inputs are stale; with states that stop coming, the same."""
    from schemas.common import Heartbeat
    from schemas.hw import Odometry, TiltState, ZenitherState
    from schemas.sim import Clock
    from services.common.bus import Fifo

    async with router.bus(namespace) as bus, ServiceUnderTest("perception", router, namespace):
        clock = bus.publisher(bus.keys.sim_clock, Clock)
        zen = bus.publisher(bus.keys.zenither_state, ZenitherState)
        tilt = bus.publisher(bus.keys.tilt_state, TiltState)
        odom = bus.publisher(bus.keys.base_odom, Odometry)
        hbs = bus.subscribe(bus.keys.heartbeat("perception"), Heartbeat, Fifo(64))
        t = 50.0

        async def tick(n: int, with_states: bool) -> None:
            nonlocal t
            for _ in range(n):
                t += 0.02
                clock.put(Clock(sim_time_s=t))
                if with_states:
                    zen.put(ZenitherState(header=Header(stamp_s=t), height_m=0.5, target_m=0.5))
                    tilt.put(TiltState(header=Header(stamp_s=t), angle_rad=0.0))
                    odom.put(Odometry(header=Header(stamp_s=t, frame="odom")))
                await asyncio.sleep(0.01)

        await tick(20, with_states=False)
        hb = await hbs.wait_for(lambda h: h.header.stamp_s > 50.0, 10)
        assert hb.state == "degraded" and bus.keys.zenither_state in hb.stale_inputs, hb
        client = ActionClient(bus, PERCEPTION_SCAN)
        ticker = asyncio.ensure_future(tick(10_000, with_states=False))
        t0 = asyncio.get_running_loop().time()
        res = await client.run(ScanGoal(preset="edge"), timeout_s=120)
        assert res.state == "failed" and "no current carriage state" in res.reason, res
        assert asyncio.get_running_loop().time() - t0 < 30, "fails on the staleness bound, not the goal timeout"
        ticker.cancel()
        # states flowing: healthy; states stopping while the clock goes on: stale again
        await tick(30, with_states=True)
        hb = await hbs.wait_for(lambda h: h.state == "running", 10)
        assert hb.stale_inputs == [] and hb.reasons == []
        await tick(60, with_states=False)  # 1.2 robot s without states (bound 0.5 s)
        hb = await hbs.wait_for(lambda h: bus.keys.tilt_state in h.stale_inputs, 10)
        assert hb.state == "degraded"
        await client.close()


def _level_line(objects, carriage_m: float = 0.02, n_beams: int | None = None):
    """A level line of this robot's laser: returns at (range, bearing-from, bearing-to) arcs, each
    drawn over the ones before."""
    import math

    from schemas.hw import LaserScan
    from services.common.robot import RobotDescription

    las = RobotDescription.default().laser
    n = las.n_beams if n_beams is None else n_beams
    inc = math.radians(las.resolution_deg)
    a0 = -math.radians(las.fov_deg) / 2
    ang = a0 + inc * np.arange(n)
    r = np.full(n, np.nan, np.float32)
    for rng, lo, hi in objects:
        sel = (ang >= lo) & (ang <= hi)
        r[sel] = rng
    return LaserScan(angle_min_rad=a0, angle_increment_rad=inc, ranges_m=r, carriage_height_m=carriage_m)


async def test_sweep2008_and_locate_2d_answer_bad_requests_with_reasons(router, namespace):
    """002 sec 4.2, 4.2.1 served by perception alone: the two-pass sweep refuses an empty travel, a
    click beyond the URG's range and (no carriage state: no sim) fails closed with the reason;
    the 2D locator finds the heaviest component near the click on a line, and answers a line of
    another laser or a line without an object-sized component with the reason."""
    import math

    from schemas.perception import Locate2DRequest, Sweep2008Goal
    from schemas.specs import PERCEPTION_LOCATE_2D, PERCEPTION_SWEEP_2008
    from services.common.robot import RobotDescription

    laser_x = float(RobotDescription.default().laser_in_base(0.02, 0.0)[0, 3])
    async with router.bus(namespace) as bus, ServiceUnderTest("perception", router, namespace):
        sweep = ActionClient(bus, PERCEPTION_SWEEP_2008)
        for goal, why in ((Sweep2008Goal(click_m=(1.0, 0.0, 0.7), start_m=0.6, end_m=0.5), "start below end"),
                          (Sweep2008Goal(click_m=(7.0, 0.0, 0.7)), "beyond the 2008 laser"),
                          (Sweep2008Goal(click_m=(1.0, 0.0, 0.7)), "no current carriage state")):
            res = await sweep.run(goal, timeout_s=10)
            assert res.state == "failed" and why in res.reason, (goal, res.reason)
        await sweep.close()

        # two objects 0.6 m from the laser, one near the click: its centroid; a wall far behind is too large
        w = math.atan2(0.03, 0.6)
        line = _level_line([(3.0, math.radians(-40), math.radians(40)), (0.6, -w, w),
                            (0.6, math.radians(30) - w, math.radians(30) + w)])
        rep = await bus.ask(PERCEPTION_LOCATE_2D, Locate2DRequest(click_m=(laser_x + 0.65, 0.05, 0.0), line=line), timeout=5)
        assert rep.found and rep.n_components >= 3, rep
        assert abs(rep.centroid_xy_m[0] - (laser_x + 0.6)) < 0.02 and abs(rep.centroid_xy_m[1]) < 0.01, rep
        assert abs(rep.range_m - 0.6) < 0.02 and abs(rep.bearing_rad) < 0.02
        rep = await bus.ask(PERCEPTION_LOCATE_2D, Locate2DRequest(click_m=(laser_x + 0.5, 0.32, 0.0), line=line), timeout=5)
        assert rep.found and rep.centroid_xy_m[1] > 0.25, rep  # the other object, near that click
        # only the wall: no object-sized component
        rep = await bus.ask(PERCEPTION_LOCATE_2D, Locate2DRequest(
            click_m=(1.0, 0.0, 0.0), line=_level_line([(3.0, math.radians(-40), math.radians(40))])), timeout=5)
        assert not rep.found and "object's size" in rep.reason, rep
        # another laser's line: refused with the reason
        with pytest.raises(QueryError, match="beams"):
            await bus.ask(PERCEPTION_LOCATE_2D, Locate2DRequest(click_m=(1.0, 0.0, 0.0), line=_level_line([], n_beams=500)),
                          timeout=5)


async def test_a_stalled_servo_fails_the_scan_and_foreign_lines_are_rejected(router, namespace):
    """issue 14 item 1: "scans reject lines out of range and bound their duration". Played by a
    fake driver (clock, states, leases, laser lines): the carriage and the servo obey the
    positioning, then the servo stalls mid-sweep. The scan fails with the reason after its bound
    in lines, not at the goal's timeout; every third line is another laser's (500 beams) or out of
    the servo's range, and each is rejected and counted in the heartbeat's errors."""
    import math
    import time

    from schemas.common import Heartbeat
    from schemas.hw import LaserScan, Odometry, TiltCmd, TiltState, ZenitherCmd, ZenitherState
    from schemas.sim import Clock
    from schemas.specs import HW_LEASE
    from services.common.bus import Fifo, Latest
    from services.common.lease import LeaseTable
    from services.common.robot import RobotDescription

    las = RobotDescription.default().laser
    async with router.bus(namespace) as hw, router.bus(namespace) as bus, ServiceUnderTest("perception", router, namespace):
        k = hw.keys
        hw.declare_token(k.live("sim"))  # the hardware driver a Lease watches
        leases = LeaseTable()
        t = 100.0
        hw.answer(HW_LEASE, lambda req: leases.request(req, t, time.monotonic()))
        state = {"z": 0.5, "tilt": 0.0, "tilt_cmds": 0}

        def on_zen(c: ZenitherCmd) -> None:
            state["z"] = c.height_m

        def on_tilt(c: TiltCmd) -> None:
            state["tilt_cmds"] += 1
            if state["tilt_cmds"] == 1:  # the positioning: obeyed; the sweep's command: the servo stalls
                state["tilt"] = c.angle_rad

        hw.subscribe(k.zenither_cmd, ZenitherCmd, Fifo(64), on_zen)
        hw.subscribe(k.tilt_cmd, TiltCmd, Fifo(64), on_tilt)
        pubs = {name: hw.publisher(key, model) for name, key, model in (
            ("clock", k.sim_clock, Clock), ("zen", k.zenither_state, ZenitherState), ("tilt", k.tilt_state, TiltState),
            ("odom", k.base_odom, Odometry), ("laser", k.laser_scan, LaserScan))}
        inc = math.radians(las.resolution_deg)
        lines = {"good": 0, "bad": 0}

        async def drive() -> None:
            nonlocal t
            i = 0
            while True:
                t += 0.05  # one laser line per 0.05 s of robot time (20 Hz), 10 ms wall
                h = Header(stamp_s=t)
                pubs["clock"].put(Clock(sim_time_s=t))
                pubs["zen"].put(ZenitherState(header=h, height_m=state["z"], target_m=state["z"]))
                stalled = state["tilt_cmds"] > 1
                pubs["tilt"].put(TiltState(header=h, angle_rad=state["tilt"], target_rad=state["tilt"], moving=stalled))
                pubs["odom"].put(Odometry(header=Header(stamp_s=t, frame="odom")))
                i += 1
                n, tilt = las.n_beams, state["tilt"]
                if i % 3 == 0:  # another laser's line, or one beyond the servo's range
                    n, tilt = (500, tilt) if i % 2 else (n, las.tilt_max_rad + 0.5)
                    lines["bad"] += 1
                else:
                    lines["good"] += 1
                pubs["laser"].put(LaserScan(header=Header(stamp_s=t, frame="laser"), angle_min_rad=-inc * (n // 2),
                                            angle_increment_rad=inc, ranges_m=np.full(n, 2.0, np.float32), tilt_rad=tilt,
                                            carriage_height_m=state["z"]))
                await asyncio.sleep(0.01)

        driver = asyncio.ensure_future(drive())
        hbs = bus.subscribe(bus.keys.heartbeat("perception"), Heartbeat, Latest())
        try:
            await asyncio.sleep(0.5)
            hb0 = await hbs.get(timeout=5)
            client = ActionClient(bus, PERCEPTION_SCAN)
            t0 = t
            res = await client.run(ScanGoal(preset="edge"), timeout_s=120)
            took_robot = t - t0
            await client.close()
            print(f"scan failed after {took_robot:.1f} robot s: {res.reason}")
            assert res.state == "failed" and "did not finish the sweep within" in res.reason, res
            assert took_robot < 60, f"failed after {took_robot:.0f} robot s: the line bound, not the 120 s goal timeout"
            assert state["tilt_cmds"] >= 2, "the sweep was commanded"
            hb = await hbs.wait_for(lambda h: h.errors - hb0.errors >= 20 and "laser line rejected" in h.last_error, 10)
            print(f"errors +{hb.errors - hb0.errors} of {lines['bad']} bad lines sent; last: {hb.last_error}")
            assert "beams" in hb.last_error or "servo's range" in hb.last_error, hb.last_error
        finally:
            driver.cancel()
