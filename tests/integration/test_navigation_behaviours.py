"""Navigation on the simulated robot with perception beside it (the behaviours; the gate's own
tests are in test_navigation_sim.py): ``elle nav drive`` drives the
base to a goal through the navigation service, printing feedback as it goes, and it stops
there; a Ctrl-C (SIGINT) of the command mid-drive cancels the goal and the base stops; while
perception scans (it holds the carriage and the tilt), a drive is refused with the reason, since
the safety screen needs them."""

from __future__ import annotations

import asyncio
import math
import os
import signal
import sys

from schemas.action import ActionStatus
from schemas.hw import Odometry
from schemas.navigation import BaseGateStatus, DriveGoal
from schemas.perception import ScanGoal
from schemas.specs import NAV_DRIVE_TO, PERCEPTION_SCAN
from services.common.actions import ActionClient
from services.common.bus import Fifo, Latest
from services.common.clock import Clock as RobotClock
from tests.harness import ServiceUnderTest

SIM = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)


async def _elle(router, namespace, *argv: str) -> asyncio.subprocess.Process:
    return await asyncio.create_subprocess_exec(
        sys.executable, "-u", "-m", "services.cli", "--connect", router.endpoint, "--namespace", namespace, *argv,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT, env={**os.environ, "ELLE_STRICT_IO": "1"})


async def test_elle_nav_drive_drives_and_a_ctrl_c_stops_the_base(router, namespace):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "empty_chair"}, **SIM), \
            ServiceUnderTest("perception", router, namespace), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        await status.wait_for(lambda s: s.lease_held, 30)
        o0 = (await odom.get(timeout=5)).pose
        proc = await _elle(router, namespace, "nav", "drive", "0.8", "0.0", "--frame", "base")
        out, _ = await asyncio.wait_for(proc.communicate(), 120)
        text = out.decode()
        assert proc.returncode == 0, text
        assert "succeeded: reached" in text and " drive " in text, text  # feedback lines (phase "drive") and the result
        o1 = (await odom.get(timeout=5)).pose
        assert abs(math.hypot(o1.x_m - o0.x_m, o1.y_m - o0.y_m) - 0.8) < 0.04, (o0, o1)
        # Ctrl-C while it cruises: the command cancels its goal on the way out, the base stops
        proc = await _elle(router, namespace, "nav", "drive", "-1.2", "0.0", "--frame", "base")
        await odom.wait_for(lambda o: abs(o.linear_mps) > 0.3, 60)
        t_int = bus.clock.now()
        proc.send_signal(signal.SIGINT)
        out, _ = await asyncio.wait_for(proc.communicate(), 30)
        stopped = await odom.wait_for(lambda o: abs(o.linear_mps) < 0.01 and abs(o.angular_radps) < 0.02, 10)
        assert stopped.header.stamp_s - t_int < 2.0, \
            f"stood {stopped.header.stamp_s - t_int:.2f} s after the Ctrl-C; the command said (exit {proc.returncode}):\n{out.decode()}"
        later = await odom.wait_for(lambda o: o.header.stamp_s > stopped.header.stamp_s + 1.0, 5)
        assert math.hypot(later.pose.x_m - stopped.pose.x_m, later.pose.y_m - stopped.pose.y_m) < 0.01, "and stays"


async def test_a_drive_is_refused_while_perception_holds_the_carriage(router, namespace):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 1.0, "scenario": "empty_chair"}, **SIM), \
            ServiceUnderTest("perception", router, namespace), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        scans = bus.subscribe(PERCEPTION_SCAN.key(bus.keys, "status"), ActionStatus, Fifo(64))
        await status.wait_for(lambda s: s.lease_held, 30)
        scan = ActionClient(bus, PERCEPTION_SCAN)
        drive = ActionClient(bus, NAV_DRIVE_TO)
        async with scan.goal(ScanGoal(preset="edge"), timeout_s=120) as h:
            await scans.wait_for(lambda s: s.state == "executing", 20)
            # its first feedback comes once it holds the carriage and tilt leases ("executing"
            # comes before: the drive could slip in between)
            await h.client.clock.wait_for(h.feedback.get(), 20)
            res = await drive.run(DriveGoal(x_m=0.5, y_m=0.0, frame="base"), timeout_s=30)
        assert res.state == "failed" and res.result.outcome == "refused", res
        assert "perception" in res.reason, res.reason  # the lease refusal names the holder
        await scan.close()
        await drive.close()


async def test_coarse_medium_fine_put_the_phone_in_the_grasp_workspace(router, namespace):
    """001 sec 4.3 on phone_on_table, from a click on the phone (from the sim's truth, as a perfect
    user), each stage checked against the truth where it ends:

    - Coarse (001 sec 4.3.1) faces the click, runs perception's edge scan as a child goal, asks for
      the free distance and drives; it stops short of the table's edge (the closest obstacle in
      the corridor), or, the click being above the floor, no nearer the click than the wall
      standoff (navigation README), facing the phone; the click it tracked in odom is where the
      phone is;
    - Medium (edge scan, 40 cm from the front edge, facing the click) finds the table's height;
    - Fine (40 cm from the click, grasp scan 20 cm above the surface, manipulator 17 cm from
      p_close) reports the phone inside the Fig. 8 workspace on its own estimate, and the sim's
      truth agrees (10-35 cm from the manipulator, +-45 deg).

    Sim speed 2 like the whole-stack tests (robot time throughout)."""
    import numpy as np

    from schemas.navigation import CoarseGoal, FineGoal, MediumGoal
    from schemas.sim import Truth
    from schemas.specs import NAV_COARSE, NAV_FINE, NAV_MEDIUM
    from services.common.robot import RobotDescription

    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": 2.0, "scenario": "phone_on_table"}, **SIM), \
            ServiceUnderTest("perception", router, namespace), \
            ServiceUnderTest("navigation", router, namespace):
        bus.clock = RobotClock(bus)
        status = bus.subscribe(bus.keys.base_gate_status, BaseGateStatus, Latest())
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        await status.wait_for(lambda s: s.lease_held, 30)
        t0 = await truth.get(timeout=10)
        phone = next(o for o in t0.objects if o.category == "cellphone")
        click = tuple(float(v) for v in t0.world_to_base(phone.pose.position_m))
        clients = [ActionClient(bus, s) for s in (NAV_COARSE, NAV_MEDIUM, NAV_FINE)]
        coarse, medium, fine = clients
        c = await coarse.run(CoarseGoal(click_m=click), timeout_s=180)
        assert c.state == "succeeded", c.reason
        r = c.result
        assert r.outcome == "reached" and r.drive is not None and r.drive.outcome == "reached"
        assert r.free_distance_m < math.hypot(click[0], click[1]), "the table's edge is the closest obstacle"
        tc = await truth.get(timeout=5)
        now = tc.world_to_base(phone.pose.position_m)
        # where Coarse stopped: facing the phone, having driven what it says
        assert abs(math.atan2(now[1], now[0])) < math.radians(5), now
        moved = math.hypot(tc.robot.x_m - t0.robot.x_m, tc.robot.y_m - t0.robot.y_m)
        assert abs(moved - r.drive_distance_m) < 0.05, (moved, r.drive_distance_m)
        # the click tracked in odom is still on the phone (wheel odometry over ~1 m)
        assert np.linalg.norm(np.asarray(r.click_base_m[:2]) - now[:2]) < 0.03, (r.click_base_m, now)
        m = await medium.run(MediumGoal(click_m=c.result.click_odom_m, frame="odom"), timeout_s=180)
        assert m.state == "succeeded", m.reason
        assert m.result.outcome in ("reached", "obstacle")
        assert abs(m.result.surface_height_m - 0.715) < 0.03, m.result.surface_height_m
        f = await fine.run(FineGoal(click_m=c.result.click_odom_m, frame="odom",
                                    surface_height_m=m.result.surface_height_m), timeout_s=240)
        assert f.state == "succeeded", f.reason
        assert f.result.in_workspace and f.result.used_object, f.result
        t1 = await truth.get(timeout=5)
        p = t1.world_to_base(phone.pose.position_m)
        rd = RobotDescription.default()
        ax = rd.zenither.carriage_x_m + rd.arm.mount_in_carriage_m[0]
        r = math.hypot(p[0] - ax, p[1])
        ang = math.degrees(math.atan2(p[1], p[0] - ax))
        print(f"fine: phone {r * 100:.1f} cm, {ang:+.1f} deg from the manipulator (truth); robot's estimate of p_close "
              f"{f.result.target_radius_m * 100:.1f} cm, {math.degrees(f.result.target_angle_rad):+.1f} deg")
        assert rd.arm.workspace_radius_min_m <= r <= rd.arm.workspace_radius_max_m and abs(ang) <= 45, (r, ang)
        for cl in clients:
            await cl.close()
