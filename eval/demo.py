"""``elle demo``: the most complete end-to-end scenario that works so far, narrated.

It starts the simulated robot stack under the supervisor (``elle up`` on a free loopback port),
waits for every service to be alive, then plays a short scenario as a bus client — the
evaluation-harness role, so it may read the sim's ground truth to referee — and stops the stack.
It exits 0 when every step succeeded.

The scenario (``phone_on_table``): the robot asks for a click; the simulated user shines the
green laser at the phone on the table; the interface finds the spot in the omni camera, turns the
stereo pair to it and triangulates the click (its error against the true spot is shown); the
click is high, so it is on an elevated surface: perception takes the surface-edge scan and gives
the Coarse and Medium Navigation features (001 sec 4.3.1-4.3.2); the navigation service drives
the Coarse Navigation distance (``drive_to``: turn, move straight ahead, the safety screen on),
perception takes the grasp scan around the click, and the console shows the surface height, the
objects found and the grasp feature, each against the sim's truth. The
papers' figures (001 Fig. 6, 7, 8, 10, 11) and snapshots of the scene are written to ``--out``.

    elle demo [--out runs/demo] [--keep-up]
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from schemas.click import Click, ClickRequest
from schemas.common import Empty
from schemas.hw import Odometry
from schemas.perception import (
    ApproachReply, CoarseReply, FeatureRequest, GraspReply, ObjectsReply, ScanFeedback, ScanGoal, ScanResult, SurfaceReply,
)
from schemas.sim import LaserPointerCmd, SnapshotReply, SnapshotRequest, Truth
from schemas.supervisor import StackStatus
from services.common.bus import Bus, BusOptions, Fifo, Latest, QueryError
from services.common.local_stack import free_port

REPO = Path(__file__).resolve().parents[1]


class Narrator:
    def __init__(self) -> None:
        self.t0 = time.monotonic()
        self.failures: list[str] = []

    def step(self, title: str) -> None:
        print(f"\n[{time.monotonic() - self.t0:6.1f} s] == {title}", flush=True)

    def info(self, text: str) -> None:
        print(f"           {text}", flush=True)

    def check(self, ok: bool, text: str) -> bool:
        print(f"           {'ok  ' if ok else 'FAIL'} {text}", flush=True)
        if not ok:
            self.failures.append(text)
        return ok


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the end-to-end demo (starts and stops its own stack)")
    p.add_argument("--out", default="runs/demo", help="where the pictures go")
    p.add_argument("--stack", default=str(REPO / "compose" / "sim.toml"))
    p.add_argument("--features", action="store_true",
                   help="the earlier demo: a click, the scans and the papers' figures, no behaviour")
    p.add_argument("--scenario", default="fetch_seated_user", help="the fetch's scenario (a table with a phone, a seated person)")
    p.add_argument("--speed", default="2", help="the sim's real-time factor (1: real time; max: as fast as it runs, "
                   "which outruns the services' loops on 2 cores: odometry goes stale and the robot stops, fail-closed)")
    p.set_defaults(fn=main)


async def _wait_stack(bus: Bus, n: Narrator, timeout: float = 90.0) -> StackStatus | None:
    t_end = time.monotonic() + timeout
    last = None
    while time.monotonic() < t_end:
        try:
            last = await bus.query(bus.keys.supervisor("status"), Empty(), StackStatus, timeout=2)
            if all(s.alive for s in last.services):
                return last
        except QueryError:
            pass
        await asyncio.sleep(0.25)
    n.check(False, f"stack up within {timeout:.0f} s (last status: {last})")
    return None


def _odom_delta(o0: Odometry, o1: Odometry, p_base0) -> np.ndarray:
    """A point fixed in the world, given in base at odometry o0, expressed in base at o1."""
    th0, th1 = o0.pose.theta_rad, o1.pose.theta_rad
    wx = o0.pose.x_m + math.cos(th0) * p_base0[0] - math.sin(th0) * p_base0[1]
    wy = o0.pose.y_m + math.sin(th0) * p_base0[0] + math.cos(th0) * p_base0[1]
    dx, dy = wx - o1.pose.x_m, wy - o1.pose.y_m
    return np.array([math.cos(th1) * dx + math.sin(th1) * dy, -math.sin(th1) * dx + math.cos(th1) * dy, p_base0[2]])


async def _drive_with_navigation(bus: Bus, n: "Narrator", heading_rad: float, distance_m: float):
    """Coarse Navigation's motion through the navigation service (001 sec 4.3: turn, move
    straight ahead; the safety screen on): a ``drive_to`` goal in ``base``. Feedback phases are
    narrated; returns the `Result` envelope."""
    from schemas.navigation import DriveGoal
    from schemas.specs import NAV_DRIVE_TO
    from services.common.actions import ActionClient

    client = ActionClient(bus, NAV_DRIVE_TO)
    goal = DriveGoal(x_m=distance_m * math.cos(heading_rad), y_m=distance_m * math.sin(heading_rad), frame="base")
    try:
        async with client.goal(goal, timeout_s=120) as h:
            phases: list[str] = []
            res_task = asyncio.ensure_future(h.result())
            while not res_task.done():
                fb_task = asyncio.ensure_future(h.feedback.get())
                done, _ = await asyncio.wait({res_task, fb_task}, return_when=asyncio.FIRST_COMPLETED)
                if fb_task in done and (not phases or phases[-1] != fb_task.result().phase):
                    phases.append(fb_task.result().phase)
                    n.info(f"  navigation: {phases[-1]} (screen: {fb_task.result().screen})")
                elif fb_task not in done:
                    fb_task.cancel()
            return res_task.result()
    finally:
        await client.close()


async def _scenario(bus: Bus, n: Narrator, out: Path) -> None:
    from schemas.specs import PERCEPTION_SCAN
    from services.common.actions import ActionClient

    k = bus.keys
    odom = bus.subscribe(k.base_odom, Odometry, Latest())
    truth = bus.subscribe(k.sim_truth("state"), Truth, Latest())
    clicks = bus.subscribe(k.click, Click, Fifo(8))
    requests = bus.subscribe(k.click_request, ClickRequest, Fifo(8))
    await odom.get(timeout=20)
    world = await truth.get(timeout=20)
    phone = next((o for o in world.objects if o.category == "cellphone"), None)
    if not n.check(phone is not None, "the scenario has a cell phone on a table"):
        return
    phone_world = np.asarray(phone.pose.position_m)

    n.step("the robot asks for a click; the simulated user shines the green laser at the phone")
    bus.publish(k.click_request, ClickRequest(reason="point at the object you want", timeout_s=120))
    await requests.get(timeout=5)
    bus.publish(k.sim_laser_pointer, LaserPointerCmd(on=True, target_world_m=tuple(phone_world)))
    t0 = time.monotonic()
    try:
        click = await clicks.get(timeout=60)
    finally:
        bus.publish(k.sim_laser_pointer, LaserPointerCmd(on=False))
    spot = await truth.get(timeout=5)
    n.info(f"interface: click {click.id} from the {click.source} at ({click.point_m[0]:.3f}, {click.point_m[1]:.3f}, "
           f"{click.point_m[2]:.3f}) m in base, +-{click.uncertainty_m * 100:.1f} cm, {time.monotonic() - t0:.1f} s after laser-on")
    click_base = np.asarray(click.point_m, float)
    phone_base = spot.world_to_base(phone_world)
    # Referee against what the user aimed at: the interface clicks at the median of the spot
    # over its stereo dwell (the hand wobbles), so the spot of any one instant is the wrong
    # reference (it put a good click 6 cm "off" now and then).
    aim_err = float(np.linalg.norm(click_base - phone_base))
    if spot.laser_spot_world_m is not None:
        err = float(np.linalg.norm(click_base - spot.world_to_base(spot.laser_spot_world_m)))
        n.info(f"truth: the wobbling spot was {err * 100:.1f} cm from the click just after it")
    n.info(f"truth: the click is {aim_err * 100:.1f} cm from the point the user aimed at, the phone's centre "
           "(the papers' interface: ~10 cm)")
    n.check(aim_err < 0.05, "the click is within 5 cm of the point the user aimed at")
    n.check(click.point_m[2] > 0.3, "the click is above 0.3 m: an elevated surface, not the floor (002 sec 4.2)")

    scan_client = ActionClient(bus, PERCEPTION_SCAN)
    q = bus.keys.query

    n.step("Coarse and Medium Navigation (001 sec 4.3.1-4.3.2): the surface-edge scan")
    carriage = min(float(click_base[2]) + 0.2, 0.925)  # the laser 20 cm above the click (001 sec 4.1.1)
    edge = await scan_client.run(ScanGoal(preset="edge", carriage_height_m=carriage,
                                          azimuth_rad=math.atan2(click_base[1], click_base[0])), timeout_s=120)
    if not n.check(edge.state == "succeeded", f"edge scan ({edge.reason or 'ok'})"):
        return
    n.info(f"edge scan: {edge.result.range_image_m.shape[0]} x {edge.result.range_image_m.shape[1]} range image, "
           f"{len(edge.result.cloud.points_m)} points, {edge.result.duration_s:.1f} s of robot time")
    on_edge = FeatureRequest(click_m=tuple(click_base), scan_id=edge.result.scan_id)
    appr = await bus.query(q("perception", "approach"), on_edge, ApproachReply, timeout=20)
    n.info(f"Medium Navigation: surface at {appr.surface_height_m:.3f} m; front edge at ({appr.edge_point_xy_m[0]:.2f}, "
           f"{appr.edge_point_xy_m[1]:.2f}) m; approach goal ({appr.goal_xy_m[0]:.2f}, {appr.goal_xy_m[1]:.2f}) m (Fig. 8)")
    from services.common.robot import RobotDescription
    from services.perception.figures import render_from_cloud

    rd = RobotDescription.default()
    figs = render_from_cloud("approach", np.asarray(edge.result.cloud.points_m), click_base, out,
                             viewpoint_xy=rd.laser_in_base(carriage, 0.0)[:2, 3])
    coarse = await bus.query(q("perception", "coarse"), on_edge, CoarseReply, timeout=20)
    n.info(f"Coarse Navigation: {coarse.free_distance_m:.2f} m free toward the click; drive {coarse.drive_distance_m:.2f} m "
           f"(stop 0.5 m short of the obstacle), heading {math.degrees(coarse.heading_rad):.1f} deg")
    o_before = await odom.get(timeout=5)
    drove = await _drive_with_navigation(bus, n, coarse.heading_rad, coarse.drive_distance_m)
    r = drove.result
    if not n.check(drove.state == "succeeded" and r is not None,
                   f"navigation drove the Coarse Navigation distance ({drove.reason or 'reached'})"):
        return
    await odom.wait_for(lambda o: abs(o.linear_mps) < 0.005 and abs(o.angular_radps) < 0.005, 5)
    o_after = await odom.get(timeout=5)
    click_base = _odom_delta(o_before, o_after, click_base)
    n.info(f"navigation drove {r.travelled_m:.2f} m ({r.distance_to_goal_m * 100:.1f} cm from its goal by odometry); the click "
           f"is now at ({click_base[0]:.3f}, {click_base[1]:.3f}, {click_base[2]:.3f}) m in base")

    n.step("the grasp scan around the click (001 sec 3.2: 80 x 60 deg, averaged lines), laser 20 cm above the surface")
    grasp_carriage = min(appr.surface_height_m + 0.2, 0.925)  # 001 sec 4.1.1
    grasp_scan = await scan_client.run(ScanGoal(preset="grasp", carriage_height_m=grasp_carriage,
                                                azimuth_rad=math.atan2(click_base[1], click_base[0])), timeout_s=180)
    if not n.check(grasp_scan.state == "succeeded", f"grasp scan ({grasp_scan.reason or 'ok'})"):
        return
    gs = grasp_scan.result
    n.info(f"grasp scan: {gs.range_image_m.shape[0]} x {gs.range_image_m.shape[1]} range image, {len(gs.cloud.points_m)} points, "
           f"{gs.duration_s:.1f} s of robot time ({gs.lines} laser lines)")
    req = FeatureRequest(click_m=tuple(click_base), scan_id=gs.scan_id)
    surf = await bus.query(q("perception", "surface"), req, SurfaceReply, timeout=20)
    objs = await bus.query(q("perception", "objects"), req, ObjectsReply, timeout=20)
    grasp = await bus.query(q("perception", "grasp"), req, GraspReply, timeout=20)
    now_truth = await truth.get(timeout=5)
    phone_base = now_truth.world_to_base(next(o for o in now_truth.objects if o.category == "cellphone").pose.position_m)
    n.info(f"surface height {surf.height_m:.4f} m (z histogram, 2.5 mm bins, n_max/5 rule; {surf.voi_points} points in the VOI)")
    n.check(abs(surf.height_m - 0.715) < 0.0142, f"within 2 x the paper's 7.1 mm of the table's 0.715 m ({(surf.height_m - 0.715) * 1000:+.1f} mm)")
    n.info(f"{len(objs.objects)} object(s) on the surface; the one closest to the click:")
    if objs.target >= 0:
        t = objs.objects[objs.target]
        n.info(f"  centroid ({t.centroid_m[0]:.3f}, {t.centroid_m[1]:.3f}, {t.centroid_m[2]:.3f}) m, {t.length_m * 100:.1f} cm long, {t.n_points} points")
    if grasp.grasp_m is not None:
        gerr = float(np.linalg.norm(np.asarray(grasp.grasp_m[:2]) - phone_base[:2]))
        n.info(f"grasp: {grasp.rule} rule at ({grasp.grasp_m[0]:.3f}, {grasp.grasp_m[1]:.3f}, {grasp.grasp_m[2]:.3f}) m, "
               f"finger yaw {math.degrees(grasp.finger_yaw_rad):.0f} deg; flat surface {grasp.flat} "
               f"({grasp.flat_fraction:.0%} occupied), overhead clear {grasp.overhead_clear}")
        on_phone = gerr < 0.03
        n.info(f"truth: the phone's centre is {gerr * 100:.1f} cm from the grasp point "
               f"({'on the phone' if on_phone else 'NOT on the phone: the object closest to the click is laser noise'})")
    n.check(grasp.grasp_m is not None, "a grasp feature was chosen for the object closest to the click")
    n.info(f"grasp pre-conditions (001 sec 4.4.3): {'hold' if grasp.ok else 'do not hold: ' + grasp.reason}"
           " (grasping is the manipulation issue's; this demo stops at the features)")
    manip = rd.arm_base_in_base(grasp_carriage)[:2, 3]
    figs += render_from_cloud("all", np.asarray(gs.cloud.points_m), click_base, out, manipulator_xy=manip,
                              viewpoint_xy=rd.laser_in_base(grasp_carriage, 0.0)[:2, 3])

    n.step(f"pictures -> {out}")
    # the sim writes snapshots only into the stack's run folder (or runs/): ask for them there, copy them here
    st = await bus.query(k.supervisor("status"), Empty(), StackStatus, timeout=5)
    rep = await bus.query(k.sim_snapshot, SnapshotRequest(out_dir=str(Path(st.run_dir) / "snapshots")), SnapshotReply, timeout=60)
    shots = [shutil.copy2(p, out / Path(p).name) for p in rep.paths]
    for p in list(dict.fromkeys(str(f) for f in figs)) + [str(s) for s in shots]:
        n.info(p)
    n.check(any("fig6" in str(f) for f in figs) and any("fig10" in str(f) for f in figs), "001 Fig. 6, 7, 8, 10, 11 written")


def main(args: argparse.Namespace) -> int:
    n = Narrator()
    port = free_port()
    ns = f"demo{os.getpid()}"
    out = Path(args.out)
    if not out.is_absolute():
        out = REPO / out
    out.mkdir(parents=True, exist_ok=True)
    n.step(f"starting the simulated robot stack ({args.stack}) on tcp/127.0.0.1:{port}")
    log_path = out / "stack.log"
    log = open(log_path, "w")
    env = dict(os.environ, PYTHONPATH=str(REPO), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    features = getattr(args, "features", False)
    sets = [] if features else ["--set", f"sim.scenario={args.scenario}", "--set", f"sim.speed={args.speed}"]
    up = subprocess.Popen([sys.executable, "-m", "services.cli", "up", args.stack, "--no-colour",
                           "--listen", f"tcp/127.0.0.1:{port}", "--stack-namespace", ns, *sets], stdout=log,
                          stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, cwd=REPO)

    async def run() -> None:
        t_end = time.monotonic() + 30
        while True:
            try:
                bus = Bus(BusOptions(namespace=ns, connect=[f"tcp/127.0.0.1:{port}"], connect_timeout_s=2), name="demo")
                await bus.open()
                break
            except Exception:
                if time.monotonic() > t_end or up.poll() is not None:
                    n.check(False, f"the supervisor's router came up (see {log_path})")
                    return
                await asyncio.sleep(0.3)
        try:
            st = await _wait_stack(bus, n)
            if st is None:
                return
            n.info("services: " + ", ".join(f"{s.name} (pid {s.pid})" for s in st.services))
            if features:
                await _scenario(bus, n, out)
            else:
                from eval.fetch import run_fetch
                from services.sim.scenario import load as load_scenario

                await run_fetch(bus, n, out, load_scenario(args.scenario))
        except (asyncio.TimeoutError, QueryError) as exc:
            n.check(False, f"scenario step timed out or was refused: {exc!r}")
        finally:
            await bus.close()

    try:
        asyncio.run(run())
    finally:
        n.step("stopping the stack")
        if up.poll() is None:
            up.send_signal(signal.SIGINT)
            try:
                up.wait(20)
            except subprocess.TimeoutExpired:
                up.kill()
        log.close()
        n.info(f"stack log: {log_path}")
    if n.failures:
        print(f"\ndemo FAILED: {len(n.failures)} check(s) failed:", *n.failures, sep="\n  - ")
        return 1
    print(f"\ndemo passed in {time.monotonic() - n.t0:.0f} s; pictures in {out}")
    return 0
