"""The 2008 robot's behaviours (002 sec 4.2, 4.2.1, 4.3.1) as actions of the navigation service;
the control laws are pure (`field2008`), this module is the plumbing.

- ``dock``: face the click; perception's two-pass zenither sweep (``perception/sweep2008``:
  h1* over the full travel, h2* over h1* +- 5 cm, Eq. 1-6); turn square to the h2* edge (the
  normal of its least-squares line, Fig. 7); the laser level at h2*, drive forward until the
  edge's closest return in the robot-wide corridor is within 12 cm of the laser (002 sec
  4.3.1); then the laser moves up 2 cm above the surface ("moved up to clear the surface"). The
  docking drive is a contact-permitted drive: the safety screen is off for that goal only, the
  permission is logged, the speed is the contact speed (the screen needs the carriage at 0.9 m
  and the laser tilted down: it cannot run while the laser is level at the edge).
- ``approach_2008``, first step: the potential field (attractive at the click, repulsive from
  the screen's laser obstacles) with the safety screen on, to within 1.0 m of the click, then
  outcome ``second_click`` (002 sec 4.2: "Then the user makes a second selection").
- ``approach_2008``, second step: the laser level (2 cm above the floor, or 2 cm above the
  docked surface), every laser line to perception's ``locate_2d`` (the highest-weight connected
  component, weights N(p, sigma)), the attractive field on its centroid (the other returns
  repel) until 15 cm from the laser; on a docked surface no forward motion that brings the laser
  within 12 cm of the edge. A contact-permitted drive as docking (the level laser is the
  behaviour's own sensor; the screen cannot run with it).

    elle nav dock 0.9 0.0 0.72
    elle nav approach2008 2.5 0.3 0.0
    elle nav approach2008 0.6 0.0 0.0 --second-click
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from typing import TYPE_CHECKING

import numpy as np

from schemas.hw import LaserScan, TiltCmd, ZenitherCmd
from schemas.navigation import Approach2008Goal, BehaviourFeedback, DockGoal, DriveGoal, NavBehaviourResult
from schemas.perception import Locate2DReply, Locate2DRequest, Sweep2008Goal, Sweep2008Result
from schemas.specs import PERCEPTION_LOCATE_2D, PERCEPTION_SWEEP_2008

from services.common.actions import ActionClient, GoalContext
from services.common.bus import Latest, QueryError, StaleInput
from services.common.frames import base_to_odom, odom_to_base
from services.common.lease import Lease, LeaseRefused
from services.navigation.field2008 import (
    dock_speed_mps, edge_heading_rad, edge_range_m, field_step, line_xy,
)
from services.navigation.motion import wrap
from services.navigation.point_behaviours import _Run

if TYPE_CHECKING:
    from services.navigation.point_behaviours import PointBehaviours


class _Cmd:
    """What `NavigationService._drive_loop` reads of a controller's command."""

    def __init__(self, v: float, w: float, done: bool, phase: str, distance_m: float):
        self.linear_mps, self.angular_radps, self.done, self.phase, self.distance_m = v, w, done, phase, distance_m


class Behaviours2008:
    """dock and approach_2008 (the service owns bus, drive, gate and screen)."""

    def __init__(self, points: "PointBehaviours"):
        self.p = points
        self.b = points.b
        self.svc = points.svc
        self.sweep_client = ActionClient(self.svc.bus, PERCEPTION_SWEEP_2008, clock=self.svc.clock)

    async def close(self) -> None:
        await self.sweep_client.close()

    @property
    def cfg(self):
        return self.svc.config.field2008

    def _laser_x(self, carriage_m: float) -> float:
        return float(self.svc.robot.laser_in_base(carriage_m, 0.0)[0, 3])

    # -- the level laser, under the carriage's and the servo's lease ----------------------------------
    @contextlib.asynccontextmanager
    async def _level_laser(self, run: _Run, height_m: float, why: str):
        """The carriage at ``height_m``, the laser level, the laser's lines subscribed (latest)."""
        svc = self.svc
        scfg = svc.config.screen
        zs = svc.robot.zenither
        h = min(max(height_m, zs.min_height_m), zs.max_height_m)
        try:
            lease = await Lease(svc.bus, svc.clock, "navigation", ["zenither", "tilt"], ttl_s=scfg.lease_ttl_s).acquire()
        except LeaseRefused as exc:
            run.fail(f"{why} needs the carriage and the laser tilt: {exc.reason}")
        lines = None
        try:
            svc.pub_zen.put(ZenitherCmd(header=svc.header(), height_m=h, lease_id=lease.id("zenither")))
            svc.pub_tilt.put(TiltCmd(header=svc.header(), angle_rad=0.0, speed_radps=scfg.tilt_speed_radps,
                                     lease_id=lease.id("tilt")))
            try:
                await svc._zen.wait_for(lambda z: abs(z.height_m - h) < 0.005 and not z.moving, scfg.ready_timeout_s)  # noqa: SLF001
                await svc._tilt.wait_for(lambda t: abs(t.angle_rad) <= math.radians(scfg.tilt_resolution_deg)  # noqa: SLF001
                                         and not t.moving, scfg.ready_timeout_s)
            except asyncio.TimeoutError:
                run.fail(f"the carriage and tilt did not reach {h:.3f} m, level, within {scfg.ready_timeout_s:.0f} s",
                         "stale_input")
            lines = svc.bus.subscribe(svc.keys.laser_scan, LaserScan, Latest(), max_age_s=scfg.line_max_age_s)
            t_end = svc.now() + scfg.ready_timeout_s
            while lines.received < 2 or not lines.is_fresh():
                if svc.now() > t_end:
                    run.fail(f"no laser line within {scfg.ready_timeout_s:.0f} s", "stale_input")
                await svc.clock.sleep(0.025)
            yield lease, lines
        finally:
            if lines is not None:
                lines.close()
            with contextlib.suppress(StaleInput):
                svc.pub_zen.put(ZenitherCmd(header=svc.header(), height_m=svc._zen.fresh().height_m,  # noqa: SLF001
                                            lease_id=lease.id("zenither")))
            await asyncio.shield(lease.release())

    def _line_points(self, line: LaserScan) -> np.ndarray:
        rd = self.svc.robot
        return line_xy(line.ranges_m, line.angle_min_rad, line.angle_increment_rad,
                       rd.laser_in_base(line.carriage_height_m, line.tilt_rad), rd.laser.range_min_m, rd.laser.range_max_m)

    def _check_click(self, run: _Run, click: np.ndarray) -> None:
        o = self.p._pose()  # noqa: SLF001
        d = math.hypot(click[0] - o.x_m, click[1] - o.y_m)
        if d > self.cfg.max_click_range_m:
            run.fail(f"unreachable: the click is {d:.2f} m away, beyond field2008.max_click_range_m = "
                     f"{self.cfg.max_click_range_m:.1f} m")
        if d < 1e-3:
            run.fail("the click is at the robot's own position")

    # -- docking (002 sec 4.2.1, 4.3.1) ------------------------------------------------------------------
    async def dock(self, goal: DockGoal, ctx: GoalContext[BehaviourFeedback]) -> NavBehaviourResult:
        svc, rd, cfg = self.svc, self.svc.robot, self.cfg
        click = self.p._point_odom(goal.click_m, goal.frame)  # noqa: SLF001
        run = _Run(self.p, click, self._laser_x(float(click[2])))
        zs = rd.zenither
        if float(click[2]) < cfg.floor_click_max_height_m:
            run.fail(f"not a surface: the click is {float(click[2]):.2f} m high, below field2008.floor_click_max_height_m = "
                     f"{cfg.floor_click_max_height_m:.2f} m (002 sec 4.2: a floor object; there is no edge to dock to)")
        if float(click[2]) > zs.max_height_m + 0.05:
            run.fail(f"the click is {float(click[2]):.2f} m high: the laser's sweep tops at {zs.max_height_m:.3f} m "
                     f"(002 sec 4.2.1), no edge of that surface can be seen")
        self._check_click(run, click)
        # 1. face the click, the surface's top about the click's height (for the screen)
        f = await self.b._face(ctx, click, "facing the click", known_top_m=float(click[2]))  # noqa: SLF001
        run.check(f, "facing the click")
        # 2. the two-pass zenither sweep (perception)
        cb = self.b._base_now(click)  # noqa: SLF001
        ctx.feedback(BehaviourFeedback(phase="scan", text="the zenither sweep: h1* (fast, full travel), then h2* (slow)"))
        res = await ctx.run(self.sweep_client, Sweep2008Goal(click_m=tuple(float(v) for v in cb)), timeout_s=240)
        if res.state != "succeeded" or res.result is None or res.result.odom_start is None:
            run.fail(f"the zenither sweep {res.state}: {res.reason or 'no odometry pose'}", "perception_failed")
        sw: Sweep2008Result = res.result
        run.info.update(h1_m=float(sw.h1_m), h2_m=float(sw.h2_m))
        h2 = float(sw.h2_m)
        edge_odom = _points_to_odom(np.asarray(sw.edge_points_m, float), sw.odom_start)
        ctx.feedback(BehaviourFeedback(phase="feature", text=f"h1* {sw.h1_m:.3f} m, h2* {h2:.3f} m, edge "
                                                             f"{sw.edge_range_m:.2f} m from the laser"))
        # 3. square to the edge (its least-squares line's normal), else face the edge's closest point
        o = self.p._pose()  # noqa: SLF001
        eb = _points_to_base(edge_odom, o)
        try:
            th_b, rms = edge_heading_rad(eb[:, :2], (self._laser_x(h2), 0.0))
        except ValueError:
            th_b, rms = 0.0, math.inf
        if rms > cfg.align_max_rms_m:
            k = int(np.argmin(np.hypot(eb[:, 0], eb[:, 1])))
            th_b = math.atan2(eb[k, 1], eb[k, 0])
        heading = wrap(o.theta_rad + th_b)
        d = await self.b.drive(ctx, DriveGoal(x_m=o.x_m, y_m=o.y_m, theta_rad=heading, frame="odom", known_top_m=h2),
                               "square to the edge")
        run.check(d, "squaring to the edge")
        # 4. the laser level at h2*, forward until the edge is 12 cm from the laser
        h_dock = h2 - cfg.dock_laser_below_h2_m
        async with self._level_laser(run, h_dock, "docking") as (lease, lines):
            laser_x = self._laser_x(h_dock)
            o = self.p._pose()  # noqa: SLF001
            start = (o.x_m, o.y_m)
            try:
                r0 = edge_range_m(self._line_points(lines.fresh()), (laser_x, 0.0), cfg.dock_corridor_half_width_m)
            except StaleInput as exc:
                run.fail(f"stale laser: {exc.reason}", "stale_input")
            if not math.isfinite(r0):
                run.fail("the laser at h2* sees no edge in the corridor ahead", "perception_failed")
            limit = max(0.0, r0 - cfg.edge_stop_m) + cfg.dock_max_overshoot_m
            state = {"range": r0, "why": "", "stale_since": None}

            def control(pose, dt):
                try:
                    line = lines.fresh()
                except StaleInput as exc:
                    state["why"] = f"stale laser: {exc.reason}"
                    return _Cmd(0.0, 0.0, True, "done", state["range"] - cfg.edge_stop_m)
                r = edge_range_m(self._line_points(line), (laser_x, 0.0), cfg.dock_corridor_half_width_m)
                travelled = math.hypot(pose[0] - start[0], pose[1] - start[1])
                if math.isfinite(r):
                    state["range"] = r
                elif travelled > 0.05:
                    state["why"] = "lost the edge: no return in the corridor ahead of the laser at h2*"
                    return _Cmd(0.0, 0.0, True, "done", 0.0)
                if travelled > limit:
                    state["why"] = (f"the edge did not come within {cfg.edge_stop_m * 100:.0f} cm after {travelled:.2f} m "
                                    f"(the sweep saw it {r0:.2f} m from the laser)")
                    return _Cmd(0.0, 0.0, True, "done", 0.0)
                v = dock_speed_mps(r, cfg.edge_stop_m, cfg)
                w = max(-0.3, min(0.3, 1.5 * wrap(heading - pose[2])))
                done = math.isfinite(r) and r <= cfg.edge_stop_m
                return _Cmd(0.0 if done else v, 0.0 if done else w, done, "done" if done else "drive",
                            max(0.0, r - cfg.edge_stop_m))

            g = base_to_odom((max(0.0, r0 - cfg.edge_stop_m), 0.0), o)
            ctx.feedback(BehaviourFeedback(phase="drive", text=f"docking: the laser at {h_dock:.3f} m (h2* {h2:.3f} m), "
                                                              f"edge {r0:.2f} m"))
            d = await self.b.drive(ctx, DriveGoal(x_m=float(g[0]), y_m=float(g[1]), frame="odom", contact_permitted=True,
                                                  contact_reason="docking to the surface's edge (002 sec 4.3.1): the laser "
                                                                 "level at h2*, the screen cannot run"),
                                   "docking to the edge", control, bound_s=limit / cfg.min_speed_mps + 10.0)
            run.info["edge_range_m"] = float(state["range"])
            k_line = None
            with contextlib.suppress(StaleInput):
                k_line = self._line_points(lines.fresh())
            if k_line is not None:
                o = self.p._pose()  # noqa: SLF001
                pts = k_line[np.isfinite(k_line).all(axis=1)]
                ahead = pts[(pts[:, 0] > laser_x) & (np.abs(pts[:, 1]) <= cfg.dock_corridor_half_width_m)]
                if len(ahead):
                    e = ahead[int(np.argmin(np.hypot(ahead[:, 0] - laser_x, ahead[:, 1])))]
                    run.target = np.array([*base_to_odom((float(e[0]), float(e[1])), o)[:2], h2])
            run.check(d, "docking")
            if state["why"]:
                run.fail(state["why"], "stale_input" if state["why"].startswith("stale") else "blocked")
            # 5. the laser up to clear the surface (002 sec 4.3.1)
            up = min(h2 + cfg.clear_above_surface_m, rd.zenither.max_height_m)
            ctx.feedback(BehaviourFeedback(phase="done", text=f"docked: edge {state['range'] * 100:.1f} cm from the laser; "
                                                              f"the laser up to {up:.3f} m"))
            svc.pub_zen.put(ZenitherCmd(header=svc.header(), height_m=up, lease_id=lease.id("zenither")))
            with contextlib.suppress(asyncio.TimeoutError):
                await svc._zen.wait_for(lambda z: abs(z.height_m - up) < 0.005 and not z.moving, 10.0)  # noqa: SLF001
        return run.result("reached")

    # -- the two-step approach (002 sec 4.2) -------------------------------------------------------------
    async def approach_2008(self, goal: Approach2008Goal, ctx: GoalContext[BehaviourFeedback]) -> NavBehaviourResult:
        click = self.p._point_odom(goal.click_m, goal.frame)  # noqa: SLF001
        if not goal.second_click:
            return await self._first_step(click, ctx)
        return await self._second_step(goal, click, ctx)

    async def _first_step(self, click: np.ndarray, ctx) -> NavBehaviourResult:
        svc, cfg = self.svc, self.cfg
        run = _Run(self.p, click, 0.0)
        self._check_click(run, click)
        o = self.p._pose()  # noqa: SLF001
        if math.hypot(click[0] - o.x_m, click[1] - o.y_m) <= cfg.first_step_stop_m:
            return run.result("second_click", f"within {cfg.first_step_stop_m:.1f} m of the click: select the object again "
                                              f"(002 sec 4.2)")
        surface = float(click[2]) >= cfg.floor_click_max_height_m
        prev = {"v": 0.0}
        amax = svc.config.motion.max_accel_mps2

        def control(pose, dt):
            g = odom_to_base(click, _pose2d(pose))[:2]
            obst = _stack_base(svc.screen, pose)
            if len(obst):
                obst = obst[np.hypot(obst[:, 0] - g[0], obst[:, 1] - g[1]) > cfg.goal_clear_radius_m]
            c = field_step(g, obst, cfg.first_step_stop_m, cfg, ref_x_m=0.0)
            v = min(c.linear_mps, prev["v"] + amax * dt)
            prev["v"] = v
            return _Cmd(v, c.angular_radps, c.done, c.phase, c.distance_m)

        dist = math.hypot(click[0] - o.x_m, click[1] - o.y_m)
        ctx.feedback(BehaviourFeedback(phase="drive", text=f"the potential field toward the click, {dist:.2f} m, "
                                                           f"to within {cfg.first_step_stop_m:.1f} m"))
        d = await self.b.drive(ctx, DriveGoal(x_m=float(click[0]), y_m=float(click[1]), frame="odom",
                                              known_top_m=float(click[2]) if surface else None),
                               "the potential field (002 sec 4.2)", control,
                               bound_s=2.0 * dist / cfg.speed_mps + 2 * math.pi / cfg.max_yaw_rate_radps + 20.0)
        run.check(d, "the potential field")
        return run.result("second_click", f"within {cfg.first_step_stop_m:.1f} m of the click: select the object again "
                                          f"(002 sec 4.2)")

    async def _second_step(self, goal: Approach2008Goal, click: np.ndarray, ctx) -> NavBehaviourResult:
        svc, cfg = self.svc, self.cfg
        floor = float(click[2]) < cfg.floor_click_max_height_m
        edge_odom = None
        if floor:
            height = cfg.floor_laser_height_m
        else:
            if goal.surface_height_m is None or goal.edge_m is None:
                run = _Run(self.p, click, 0.0)
                run.fail(f"the click is {float(click[2]):.2f} m high (a surface, 002 sec 4.2): dock first and give the "
                         f"dock's h2* as surface_height_m and its edge point as edge_m (002 sec 4.3.1)")
            height = float(goal.surface_height_m) + cfg.clear_above_surface_m
            edge_odom = self.p._point_odom(goal.edge_m, goal.frame)  # noqa: SLF001
        laser_x = self._laser_x(height)
        run = _Run(self.p, click, laser_x)
        self._check_click(run, click)
        async with self._level_laser(run, height, "the second step") as (_lease, lines):
            state: dict = {"target": None, "misses": 0, "why": "", "seq": -1, "reply": None}

            async def locate_loop():
                seen = -1
                while True:
                    if lines.received == seen:
                        await svc.clock.sleep(0.02)
                        continue
                    seen = lines.received
                    try:
                        line = lines.fresh()
                        o = svc._odom.fresh().pose  # noqa: SLF001
                    except StaleInput:
                        await svc.clock.sleep(0.02)
                        continue
                    ref = state["target"] if state["target"] is not None else click
                    try:
                        rep: Locate2DReply = await svc.bus.ask(PERCEPTION_LOCATE_2D, Locate2DRequest(
                            click_m=tuple(float(v) for v in odom_to_base(ref, o)), line=line), timeout=2.0)
                    except QueryError as exc:
                        state["misses"] += 1
                        state["reply"] = exc.reason
                        continue
                    if not rep.found:
                        state["misses"] += 1
                        state["reply"] = rep.reason
                        continue
                    c = base_to_odom((rep.centroid_xy_m[0], rep.centroid_xy_m[1]), o)
                    c = np.array([c[0], c[1], float(click[2])])
                    if state["target"] is not None and math.hypot(*(c[:2] - state["target"][:2])) > cfg.locate_max_jump_m:
                        state["misses"] += 1
                        state["reply"] = f"the located centroid jumped {math.hypot(*(c[:2] - state['target'][:2])):.2f} m"
                        continue
                    state["target"], state["misses"], state["points"] = c, 0, None

            task = asyncio.ensure_future(locate_loop())
            try:
                t_end = svc.now() + 5.0
                while state["target"] is None:
                    if svc.now() > t_end or state["misses"] > cfg.locate_max_misses:
                        run.fail(f"no object near the click in the laser line: {state['reply'] or 'no reply'}",
                                 "perception_failed")
                    await svc.clock.sleep(0.05)
                prev = {"v": 0.0}
                amax = svc.config.motion.max_accel_mps2
                vmax = svc.config.screen.contact_speed_mps
                wmax = vmax / max(laser_x, 0.1)

                def control(pose, dt):
                    if state["misses"] > cfg.locate_max_misses:
                        state["why"] = f"lost the object: {state['misses']} lines without it ({state['reply']})"
                        return _Cmd(0.0, 0.0, True, "done", 0.0)
                    p2 = _pose2d(pose)
                    g = odom_to_base(state["target"], p2)[:2]
                    try:
                        pts = self._line_points(lines.fresh())[:, :2]
                    except StaleInput as exc:
                        state["why"] = f"stale laser: {exc.reason}"
                        return _Cmd(0.0, 0.0, True, "done", 0.0)
                    pts = pts[np.isfinite(pts).all(axis=1)]
                    pts = pts[np.hypot(pts[:, 0] - g[0], pts[:, 1] - g[1]) > cfg.goal_clear_radius_m]
                    cap = None
                    if edge_odom is not None:
                        e = odom_to_base(edge_odom, p2)
                        cap = float(e[0]) - laser_x - cfg.edge_stop_m
                    c = field_step(g, pts, cfg.object_stop_m, cfg, ref_x_m=laser_x, max_forward_m=cap)
                    if cap is not None and cap <= cfg.edge_hold_m and not c.done and \
                            abs(math.atan2(g[1], g[0] - laser_x)) <= math.radians(svc.config.motion.heading_tolerance_deg):
                        # docked: no closer to the edge (002 sec 4.3.1), facing the object: as close as it gets
                        state["at_edge"] = True
                        return _Cmd(0.0, 0.0, True, "done", c.distance_m)
                    v = min(c.linear_mps, prev["v"] + amax * dt, vmax)
                    prev["v"] = v
                    # the laser (the robot's part nearest the object) sweeps at most at the contact speed
                    w = max(-wmax, min(wmax, c.angular_radps))
                    prev["n"] = prev.get("n", 0) + 1
                    if prev["n"] % 20 == 1:
                        svc.log.info("second step: object (%.3f, %.3f) in base, %.3f m to go, force (%.2f, %.2f), "
                                     "%d returns repel, cap %s, v %.3f w %.3f", g[0], g[1], c.distance_m, *c.force_xy,
                                     len(pts), "-" if cap is None else f"{cap:.3f}", v, w)
                    return _Cmd(v, w, c.done, c.phase, c.distance_m)

                ctx.feedback(BehaviourFeedback(phase="drive", text=f"the second step: the laser level at {height:.2f} m, "
                                                                   f"to {cfg.object_stop_m * 100:.0f} cm from the object"))
                tgt = state["target"]
                d = await self.b.drive(ctx, DriveGoal(x_m=float(tgt[0]), y_m=float(tgt[1]), frame="odom",
                                                      contact_permitted=True,
                                                      contact_reason="the 2008 second step (002 sec 4.2): the level laser "
                                                                     "servoes to the object, the screen cannot run"),
                                       "the laser-guided second step", control, bound_s=60.0)
            finally:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task
            run.target = state["target"]
            run.check(d, "the second step")
            if state.get("at_edge"):
                return run.result("reached", f"at the docked edge's limit ({cfg.edge_stop_m * 100:.0f} cm from the laser, "
                                             f"002 sec 4.3.1), facing the object")
            if state["why"]:
                run.fail(state["why"], "stale_input" if state["why"].startswith("stale") else "perception_failed")
        return run.result("reached")


def _pose2d(pose):
    from schemas.common import Pose2D
    return Pose2D(x_m=float(pose[0]), y_m=float(pose[1]), theta_rad=float(pose[2]))


def _points_to_odom(p: np.ndarray, pose) -> np.ndarray:
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    out = p.copy()
    out[:, 0] = pose.x_m + c * p[:, 0] - s * p[:, 1]
    out[:, 1] = pose.y_m + s * p[:, 0] + c * p[:, 1]
    return out


def _points_to_base(p: np.ndarray, pose) -> np.ndarray:
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    dx, dy = p[:, 0] - pose.x_m, p[:, 1] - pose.y_m
    out = p.copy()
    out[:, 0] = c * dx + s * dy
    out[:, 1] = -s * dx + c * dy
    return out


def _stack_base(screen, pose) -> np.ndarray:
    """The safety screen's obstacle memory (odom) in base at ``pose``, x/y only."""
    items = [a for _t, a in screen.obstacles]
    if not items:
        return np.zeros((0, 2))
    p = np.concatenate(items)
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = p[:, 0] - x, p[:, 1] - y
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)
