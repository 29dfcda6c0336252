"""The navigation service. It owns the base: it holds the base's lease and runs the base-command
gate (`gate.BaseGate`), the only publisher of ``hw/base/cmd_vel``.

Producers send `BaseCmdVel` on ``<ns>/navigation/cmd_vel/<source>`` (a source named in config,
with its priority); monitors engage and clear named stops on ``<ns>/navigation/stop/<monitor>``
(`BaseStop`); the estop state of the hardware stops it too. At ``gate.rate_hz`` (robot time) the
gate sends the winning fresh command, or zero, to the base with its lease id; its state goes out
on ``<ns>/navigation/gate`` (`BaseGateStatus`) on every change and at ``status_hz``, and answers
``<ns>/navigation/query/gate_status``. If the service dies, nothing commands the base: the
driver's cmd_vel watchdog stops it within 0.25 s and the lease lapses.

Behaviours are in-process sources of the gate (`command_base`, source ``navigation``), never
publishers of ``hw/base/cmd_vel``. So far: the motion primitive, action
``navigation/action/drive_to`` (`DriveGoal` -> `DriveResult`): turn, move straight ahead, turn
(001 sec 4.3, the pure controller in `motion.py`) on fresh odometry (stale odometry stops the
base and ends the goal ``stale_input``); a cancel zeroes the source in the handler's ``finally``.

    python -m services.navigation --set gate.sources='{"teleop": 100, "eval": 10}'
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from typing import AsyncIterator

from schemas.common import Pose2D
from schemas.hw import BaseCmdVel, EStopState, LaserScan, Odometry, TiltCmd, TiltState, ZenitherCmd, ZenitherState
from schemas.navigation import BaseGateStatus, BaseStop, DriveFeedback, DriveGoal, DriveResult, GateSource
from schemas.specs import (
    BASE_GATE_STATUS, NAV_ALIGN_WALL, NAV_APPROACH_2008, NAV_APPROACH_PERSON, NAV_BACK_AWAY, NAV_COARSE, NAV_DOCK, NAV_DRIVE_TO,
    NAV_FINE, NAV_FOLLOW, NAV_MEDIUM,
)

from services.common.actions import ActionFailed, ActionServer, GoalContext
from services.common.bus import StaleInput
from services.common.frames import base_to_odom, heading_to_odom

from services.common.bus import Fifo, Latest
from services.common.lease import Lease, LeaseRefused, LeaseLost
from services.common.robot import RobotDescription
from services.common.service import Service
from services.navigation.behaviours import Behaviours
from services.navigation.behaviours2008 import Behaviours2008
from services.navigation.config import NavigationConfig
from services.navigation.gate import BaseGate, GateOutput
from services.navigation.io import IO
from services.navigation.motion import (
    MotionGoal, MotionState, along_heading, final_turn_rad, step, turn_clear_plan, wrap,
)
from services.navigation.point_behaviours import PointBehaviours
from services.navigation.screen import TURNING_CIRCLE, SafetyScreen, Verdict, screened_motion

SOURCE = "navigation"
"""The gate source of this service's own behaviours (its priority is in ``gate.sources``)."""
SCREEN = "safety_screen"
"""The gate stop the safety screen engages (001 sec 4.6.2)."""


class NavigationService(Service):
    """Owns the base: the base-command gate (so far)."""

    name = "navigation"
    IO = IO
    Config = NavigationConfig

    async def setup(self) -> None:
        cfg: NavigationConfig = self.config
        rd = RobotDescription.default()
        self.gate = BaseGate(dict(cfg.gate.sources), cfg.gate.source_timeout_s,
                             rd.base.max_speed_mps, rd.base.max_yaw_rate_radps)
        k, bus = self.keys, self.bus
        self.pub_cmd = bus.publisher(k.base_cmd_vel, BaseCmdVel, lane="control")
        self.pub_status = bus.publisher(k.base_gate_status, BaseGateStatus)
        self.lease: Lease | None = None
        self.last: GateOutput | None = None
        # a sync callback runs right after its sample was decoded: `latest_key` is that sample's key
        self._cmds = bus.subscribe(k.base_gate_cmd("*"), BaseCmdVel, Fifo(256), self._on_cmd)
        self._stops = bus.subscribe(k.base_gate_stop("*"), BaseStop, Fifo(64), self._on_stop)
        bus.subscribe(k.estop_state, EStopState, Latest(), self._on_estop)
        bus.answer(BASE_GATE_STATUS, lambda _req: self._status())
        self._odom = bus.subscribe(k.base_odom, Odometry, Latest(), max_age_s=cfg.motion.odom_max_age_s)
        self._zen = bus.subscribe(k.zenither_state, ZenitherState, Latest(), max_age_s=0.5)
        self._tilt = bus.subscribe(k.tilt_state, TiltState, Latest(), max_age_s=0.5)
        self.pub_zen = bus.publisher(k.zenither_cmd, ZenitherCmd, lane="control")
        self.pub_tilt = bus.publisher(k.tilt_cmd, TiltCmd, lane="control")
        self.screen = SafetyScreen(cfg.screen, rd)
        self.screen_errors = 0  # laser lines the screen failed on (each one a stop)
        self.robot = rd
        self._laser = None  # subscribed while a drive runs with the screen on
        self._screen_on = False
        self._known_top: float | None = None  # the running drive's DriveGoal.known_top_m
        self.verdict = Verdict("clear", "")
        self.drive_server = ActionServer(bus, NAV_DRIVE_TO, self._drive_to, clock=self.clock, preempt=True)
        self.behaviours = Behaviours(self)
        self.coarse_server = ActionServer(bus, NAV_COARSE, self.behaviours.coarse, clock=self.clock)
        self.medium_server = ActionServer(bus, NAV_MEDIUM, self.behaviours.medium, clock=self.clock)
        self.fine_server = ActionServer(bus, NAV_FINE, self.behaviours.fine, clock=self.clock)
        self.points = PointBehaviours(self.behaviours)
        self.b2008 = Behaviours2008(self.points)
        self.point_servers = [ActionServer(bus, spec, fn, clock=self.clock) for spec, fn in (
            (NAV_FOLLOW, self.points.follow), (NAV_BACK_AWAY, self.points.back_away),
            (NAV_APPROACH_PERSON, self.points.approach_person), (NAV_ALIGN_WALL, self.points.align_wall),
            (NAV_DOCK, self.b2008.dock), (NAV_APPROACH_2008, self.b2008.approach_2008))]
        self.spawn(self._keep_lease(), name="lease")
        self.spawn(self._run(), name="gate")

    # -- inputs -----------------------------------------------------------------------------------
    @staticmethod
    def _last_segment(key: str | None) -> str:
        return (key or "").rsplit("/", 1)[-1]

    def _on_cmd(self, msg: BaseCmdVel) -> None:
        # the source is the key's last segment (the subscription records the sample's key)
        source = self._last_segment(self._cmds.latest_key)
        reason = self.gate.command(source, msg.linear_mps, msg.angular_radps, self.now())
        if reason is not None:
            self.log.warning("%s", reason)

    def _on_stop(self, msg: BaseStop) -> None:
        monitor = self._last_segment(self._stops.latest_key)
        self.gate.set_stop(monitor, msg.engaged, msg.reason, msg.slow_factor)
        self.log.info("stop %s: %s %s", monitor, "engaged" if msg.engaged else "cleared", msg.reason)
        self._publish_status()

    def _on_estop(self, msg: EStopState) -> None:
        self.estop_reason = msg.reason
        if msg.engaged != self.gate.estop_engaged:
            self.gate.estop_engaged = msg.engaged
            self._publish_status()

    # -- the in-process API of the gate -----------------------------------------------------------
    def command_base(self, linear_mps: float, angular_radps: float) -> None:
        """This service's behaviours command the base here (gate source ``navigation``)."""
        reason = self.gate.command(SOURCE, linear_mps, angular_radps, self.now())
        if reason is not None:
            raise RuntimeError(reason)

    def gate_stops(self) -> list[str]:
        """The stops (and the estop) on the gate now, as reasons."""
        out = [f"estop engaged: {getattr(self, 'estop_reason', '') or 'no reason given'}"] if self.gate.estop_engaged else []
        return out + [f"stop by {n}: {s.reason}" for n, s in self.gate.stops.items() if s.engaged]

    # -- the motion primitive (001 sec 4.3) -------------------------------------------------------
    def _pose(self) -> tuple[float, float, float]:
        p = self._odom.fresh().pose
        return p.x_m, p.y_m, p.theta_rad

    async def _drive_to(self, goal: DriveGoal, ctx: GoalContext[DriveFeedback], control=None,
                        bound_s: float | None = None, max_backup_m: float | None = None) -> DriveResult:
        """The drive action (and every behaviour's drive). In-process callers may replace the
        turn-drive-turn controller by ``control(pose_odom, dt) -> cmd`` (``linear_mps``,
        ``angular_radps``, ``phase``, ``distance_m``, ``done``: the 2008 potential field, the
        docking servo) with its own bound ``bound_s``; the gate, the screen (or the logged
        contact permission), the stale-input rules and the result stay the same. ``max_backup_m``:
        what is left of ``motion.max_reverse_m`` for the turn-clear backup (`_drive_turning_clear`)
        to a behaviour that backed up already."""
        mcfg = self.config.motion
        try:
            odom = self._odom.fresh()
        except StaleInput as exc:
            raise ActionFailed(f"refused: {exc.reason}", DriveResult(outcome="stale_input", reason=exc.reason)) from None
        if goal.frame == "base":
            gx, gy = base_to_odom((goal.x_m, goal.y_m), odom.pose)[:2]
            gth = None if goal.theta_rad is None else heading_to_odom(goal.theta_rad, odom.pose)
        else:
            gx, gy, gth = goal.x_m, goal.y_m, goal.theta_rad
        start = (odom.pose.x_m, odom.pose.y_m, odom.pose.theta_rad)
        target = Pose2D(x_m=float(gx), y_m=float(gy), theta_rad=float(gth if gth is not None else start[2]))
        dist0 = math.hypot(gx - start[0], gy - start[1])
        if dist0 > mcfg.max_goal_distance_m:
            reason = (f"unreachable: the goal is {dist0:.2f} m away, beyond motion.max_goal_distance_m = "
                      f"{mcfg.max_goal_distance_m:.2f} m (odometry-tracked drives are short, 001 sec 4.3)")
            raise ActionFailed(reason, DriveResult(outcome="refused", reason=reason, pose=odom.pose, goal=target,
                                                   distance_to_goal_m=dist0))
        if goal.reverse and dist0 > mcfg.max_reverse_m:
            reason = (f"unreachable: {dist0:.2f} m backward is beyond motion.max_reverse_m = {mcfg.max_reverse_m:.2f} m "
                      f"(the laser looks ahead: backing up is blind)")
            raise ActionFailed(reason, DriveResult(outcome="refused", reason=reason, pose=odom.pose, goal=target,
                                                   distance_to_goal_m=dist0))
        speed = mcfg.speed_mps if goal.speed_mps is None else min(goal.speed_mps, mcfg.speed_mps)
        if goal.reverse:
            speed = min(speed, mcfg.reverse_speed_mps)
        if goal.contact_permitted:
            if not goal.contact_reason.strip():
                reason = "refused: contact_permitted needs a contact_reason (it turns the safety screen off for this goal)"
                raise ActionFailed(reason, DriveResult(outcome="refused", reason=reason, pose=odom.pose, goal=target))
            speed = min(speed, self.config.screen.contact_speed_mps)
        cfg = mcfg.model_copy(update={"speed_mps": speed})
        lease = self.lease
        async with self._screen_session(goal, ctx.goal_id):
            if control is None and not goal.contact_permitted:
                drive = self._drive_turning_clear(goal, ctx, cfg, odom, target, (gx, gy, gth), start, max_backup_m)
            else:
                drive = self._drive_loop(goal, ctx, cfg, odom, target, (gx, gy, gth), start, control, bound_s)
            if lease is None or not lease.held:  # the gate reports the missing lease; the drive ends stale or blocked
                return await drive
            try:  # the base's driver gone (a dead or restarting sim): the drive fails at once, with why
                return await lease.guard(drive)
            except LeaseLost as exc:
                reason = f"the base was lost mid-drive: {exc.reason}"
                raise ActionFailed(reason, DriveResult(outcome="blocked", reason=reason, pose=odom.pose, goal=target)) from None

    async def _drive_turning_clear(self, goal: DriveGoal, ctx: GoalContext[DriveFeedback], cfg, odom: Odometry,
                                   target: Pose2D, g: tuple, start: tuple, max_backup_m: float | None = None) -> DriveResult:
        """The turn-drive-turn drive with its recovery (not in the papers, `motion.turn_clear_plan`):
        stopped by the screen turning in place with an obstacle inside the turning circle, all of
        it ahead, the base backs straight up until the turn clears it (the screen's memory), then
        drives on to the goal (along the goal's heading, the last of it straight, when the goal
        itself has the obstacle inside its turning circle), within ``motion.turn_clear_backups``
        and ``motion.max_reverse_m``. A goal with a large final turn and an obstacle inside its
        own turning circle is approached along its heading from the start. Every other ending is
        the drive's own."""
        mcfg = self.config.motion
        backed, backups, straight_m = 0.0, 0, 0.0
        heading = g[2] is not None
        legs_m, legs = 0.0, 0  # travelled on the legs before this one, and how many
        if heading and not goal.reverse and mcfg.turn_clear_backups > 0:
            # a goal whose final turn is large and whose own pose has an obstacle inside its turning
            # circle (a sideways correction beside a counter): that turn would be stopped there, and
            # beside the obstacle no backup clears it; approach along the goal's heading instead
            mg = MotionGoal(g[0], g[1], g[2])
            if math.hypot(g[0] - start[0], g[1] - start[1]) > mcfg.position_tolerance_m and \
                    abs(final_turn_rad(start, mg)) > math.radians(mcfg.reacquire_deg):
                need_goal = self.screen.reverse_to_turn_m((g[0], g[1], g[2]), goal.known_top_m)
                if 0.0 < need_goal < math.inf:
                    pre, straight_m = along_heading(mg, need_goal, mcfg)
                    self.log.info("drive_to %s: the goal's turning circle holds an obstacle: to (%.3f, %.3f) on its "
                                  "heading first, then %.2f m straight on", ctx.goal_id, pre.x_m, pre.y_m, straight_m)
                    g = (pre.x_m, pre.y_m, pre.theta_rad)
        while True:
            try:
                res = await self._drive_loop(goal, ctx, cfg, odom, target, g, start)
            except ActionFailed as exc:
                leg = exc.result
                if not isinstance(leg, DriveResult):
                    raise
                res = self._as_asked(leg, target, heading, backed, legs_m, legs)
                stop_words = f"stop by {SCREEN}: "
                if res.outcome != "blocked" or not res.reason.startswith(stop_words) or "; " in res.reason \
                        or TURNING_CIRCLE not in res.reason:
                    raise ActionFailed(str(exc), res) from None
                pose = (res.pose.x_m, res.pose.y_m, res.pose.theta_rad)
                need = self.screen.reverse_to_turn_m(pose, goal.known_top_m)
                gx, gy, gth = target.x_m, target.y_m, (target.theta_rad if heading else None)
                need_goal = 0.0 if gth is None else self.screen.reverse_to_turn_m((gx, gy, gth), goal.known_top_m)
                plan = turn_clear_plan(pose, MotionGoal(gx, gy, gth, reverse=goal.reverse), need, need_goal, backed,
                                       backups, mcfg, max_backup_m)
                if isinstance(plan, str):
                    self.log.info("drive_to %s: blocked turning, no backup: %s", ctx.goal_id, plan)
                    raise ActionFailed(str(exc), res) from None
                self.log.info("drive_to %s: %s; backing %.2f m to turn clear, then to (%.3f, %.3f)%s", ctx.goal_id,
                              res.reason, plan.distance_m, plan.retry.x_m, plan.retry.y_m,
                              f" and {plan.straight_m:.2f} m straight on" if plan.straight_m else "")
                back_goal = goal.model_copy(update={"x_m": plan.backup.x_m, "y_m": plan.backup.y_m,
                                                    "theta_rad": plan.backup.theta_rad, "frame": "odom", "reverse": True})
                back_cfg = cfg.model_copy(update={"speed_mps": min(cfg.speed_mps, mcfg.reverse_speed_mps)})
                try:
                    back = await self._drive_loop(back_goal, ctx, back_cfg, odom, target,
                                                  (plan.backup.x_m, plan.backup.y_m, plan.backup.theta_rad), pose)
                except ActionFailed as back_exc:
                    why = f"{res.reason}; backing {plan.distance_m:.2f} m to turn clear failed: {back_exc.result.reason}"
                    raise ActionFailed(f"blocked: {why}", res.model_copy(update={"reason": why})) from None
                backed += plan.distance_m
                backups += 1
                legs_m += leg.travelled_m + back.travelled_m
                legs += 2
                if plan.retry.x_m != gx or plan.retry.y_m != gy:
                    if not plan.straight_m:  # a turn in place: it happens where the backup ended
                        target = target.model_copy(update={"x_m": plan.retry.x_m, "y_m": plan.retry.y_m})
                g, straight_m = (plan.retry.x_m, plan.retry.y_m, plan.retry.theta_rad), plan.straight_m
                start = (back.pose.x_m, back.pose.y_m, back.pose.theta_rad)
                continue
            if straight_m > 0.0:  # the last of the approach along the goal's heading, no turn at the goal
                p = res.pose
                g = (p.x_m + straight_m * math.cos(p.theta_rad), p.y_m + straight_m * math.sin(p.theta_rad), None)
                start, straight_m = (p.x_m, p.y_m, p.theta_rad), 0.0
                legs_m += res.travelled_m
                legs += 1
                continue
            return self._as_asked(res, target, heading, backed, legs_m, legs)

    @staticmethod
    def _as_asked(res: DriveResult, target: Pose2D, heading: bool, backed_m: float, legs_m: float,
                  legs: int) -> DriveResult:
        """The last leg's result, said of the drive's own goal (``target``), after a turn-clear
        backup or an approach along the goal's heading (``legs`` before it)."""
        if not legs:
            return res
        herr = wrap(target.theta_rad - res.pose.theta_rad) if heading else 0.0
        return res.model_copy(update={"goal": target, "turn_clear_backup_m": backed_m, "heading_error_rad": herr,
                                      "travelled_m": legs_m + res.travelled_m,
                                      "distance_to_goal_m": math.hypot(target.x_m - res.pose.x_m,
                                                                       target.y_m - res.pose.y_m)})

    async def _drive_loop(self, goal: DriveGoal, ctx: GoalContext[DriveFeedback], cfg, odom: Odometry, target: Pose2D,
                          g: tuple, start: tuple, control=None, bound_s: float | None = None) -> DriveResult:
        mcfg = self.config.motion
        gx, gy, gth = g
        dist0 = math.hypot(gx - start[0], gy - start[1])
        mgoal = MotionGoal(float(gx), float(gy), None if gth is None else float(gth), reverse=goal.reverse)
        # the drive's own bound: its profile at cruise speed plus a margin (a stuck base ends it)
        if bound_s is None:
            bound_s = dist0 / cfg.speed_mps + 2 * math.pi / cfg.max_yaw_rate_radps + mcfg.timeout_margin_s
        t0 = self.now()
        state = MotionState()
        pose = start
        travelled = 0.0
        period = 1.0 / mcfg.rate_hz
        last_t = t0
        outcome, reason = "cancelled", "cancelled"
        self.log.info("drive_to %s: (%.3f, %.3f%s) in odom from (%.3f, %.3f, %.3f)", ctx.goal_id, gx, gy,
                      "" if gth is None else f", {gth:.3f} rad", *start)

        def result(outc: str, why: str) -> DriveResult:
            d = math.hypot(gx - pose[0], gy - pose[1])
            herr = 0.0 if gth is None else wrap(gth - pose[2])
            return DriveResult(header=self.header("odom"), outcome=outc, reason=why, goal=target,
                               pose=Pose2D(x_m=pose[0], y_m=pose[1], theta_rad=pose[2]),
                               distance_to_goal_m=d, heading_error_rad=herr, travelled_m=travelled)
        try:
            n = 0
            stale_since: float | None = None

            def still_stale(why: str) -> bool:
                """Stopped on a stale input: hold still; True while within the grace."""
                nonlocal stale_since
                if stale_since is None:
                    stale_since = self.now()
                    self.log.info("drive_to %s: paused, %s", ctx.goal_id, why)
                self.command_base(0.0, 0.0)
                return self.now() - stale_since <= mcfg.stale_grace_s

            while True:
                try:
                    new = self._pose()
                except StaleInput as exc:
                    if still_stale(exc.reason):
                        await self.clock.sleep(period)
                        continue
                    outcome, reason = "stale_input", exc.reason
                    break
                travelled += math.hypot(new[0] - pose[0], new[1] - pose[1])
                pose = new
                if self._screen_on:
                    self._check_laser_fresh()
                stops = self.gate_stops()
                if stops:
                    if all("stale" in r for r in stops) and still_stale("; ".join(stops)):
                        await self.clock.sleep(period)
                        continue
                    outcome, reason = "blocked", "; ".join(stops)
                    if any("stale" in r for r in stops):
                        outcome = "stale_input"
                    break
                if stale_since is not None:
                    self.log.info("drive_to %s: inputs fresh again after %.2f s, going on", ctx.goal_id, self.now() - stale_since)
                    stale_since = None
                now = self.now()
                if now - t0 > bound_s:
                    outcome, reason = "timeout", f"not at the goal within {bound_s:.1f} s of robot time (the base is stuck?)"
                    break
                dt = min(max(now - last_t, 1e-3), 5 * period)
                last_t = now
                if control is None:
                    cmd, state = step(state, mgoal, pose, dt, cfg)
                else:
                    cmd = control(pose, dt)
                self.command_base(cmd.linear_mps, cmd.angular_radps)
                if n % max(1, int(mcfg.rate_hz / 5)) == 0 or cmd.done:
                    ctx.feedback(DriveFeedback(header=self.header("odom"), phase=cmd.phase, distance_m=cmd.distance_m,
                                               pose=Pose2D(x_m=pose[0], y_m=pose[1], theta_rad=pose[2]),
                                               linear_mps=cmd.linear_mps, angular_radps=cmd.angular_radps,
                                               screen=str(self.verdict) if self._screen_on else "off (contact permitted)"))
                n += 1
                if cmd.done:
                    outcome, reason = "reached", ""
                    break
                await self.clock.sleep(period)
        finally:
            # the base stops at once, whatever ended the drive (a cancel included)
            self.command_base(0.0, 0.0)
            if outcome == "cancelled" and ctx.deadline_s is not None and self.now() >= ctx.deadline_s:
                outcome, reason = "timeout", "the goal's own timeout passed (robot time)"
            ctx.partial = result(outcome, reason)
        # wait (bounded) for the base to stand before saying where it stopped
        await self._wait_standing(2.0)
        try:
            pose = self._pose()
        except StaleInput:
            pass
        res = result(outcome, reason)
        ctx.partial = res
        self.log.info("drive_to %s: %s %s at (%.3f, %.3f, %.3f), %.3f m from the goal", ctx.goal_id, outcome, reason,
                      *pose, res.distance_to_goal_m)
        if outcome != "reached":
            raise ActionFailed(f"{outcome}: {reason}", res)
        return res

    # -- the safety screen (001 sec 4.6.2) -------------------------------------------------------
    @contextlib.asynccontextmanager
    async def _screen_session(self, goal: DriveGoal, goal_id: str) -> AsyncIterator[None]:
        """The screen for one drive: the zenither and tilt leases, the carriage at 0.9 m and the
        laser tilted down, every laser line screened; on the way out the screen's stop is cleared
        and the leases go back (the actuators held where they are). With ``contact_permitted``
        the screen is off for this goal only, and that is logged."""
        scfg = self.config.screen
        if goal.contact_permitted:
            self.log.warning("safety screen OFF for drive %s (contact permitted: %s), speed capped at %.2f m/s",
                             goal_id, goal.contact_reason, scfg.contact_speed_mps)
            yield
            return
        try:
            lease = await Lease(self.bus, self.clock, "navigation", ["zenither", "tilt"], ttl_s=scfg.lease_ttl_s).acquire()
        except LeaseRefused as exc:
            reason = f"refused: the safety screen needs the carriage and the laser tilt: {exc.reason}"
            raise ActionFailed(reason, DriveResult(outcome="refused", reason=reason)) from None
        try:
            tilt = math.radians(scfg.tilt_deg)
            self.pub_zen.put(ZenitherCmd(header=self.header(), height_m=scfg.carriage_height_m, lease_id=lease.id("zenither")))
            self.pub_tilt.put(TiltCmd(header=self.header(), angle_rad=tilt, speed_radps=scfg.tilt_speed_radps,
                                      lease_id=lease.id("tilt")))
            res = math.radians(scfg.tilt_resolution_deg)
            try:
                await self._zen.wait_for(lambda z: abs(z.height_m - scfg.carriage_height_m) < 0.01 and not z.moving,
                                         scfg.ready_timeout_s)
                await self._tilt.wait_for(lambda t: abs(t.angle_rad - tilt) <= res and not t.moving, scfg.ready_timeout_s)
            except asyncio.TimeoutError:
                reason = (f"stale input: the carriage and tilt did not report the screen's pose ({scfg.carriage_height_m} m, "
                          f"{scfg.tilt_deg} deg) within {scfg.ready_timeout_s:.0f} s")
                raise ActionFailed(reason, DriveResult(outcome="stale_input", reason=reason)) from None
            self._laser = self.bus.subscribe(self.keys.laser_scan, LaserScan, Latest(), self._on_line,
                                             max_age_s=scfg.line_max_age_s)
            self._known_top = goal.known_top_m
            self._screen_on = True
            self.gate.set_stop(SCREEN, False)
            t_end = self.now() + scfg.ready_timeout_s  # the first lines screened before the base moves
            while self._laser.received < 2 or not self._laser.is_fresh():
                if self.now() > t_end:
                    reason = f"stale input: no laser line within {scfg.ready_timeout_s:.0f} s for the safety screen"
                    raise ActionFailed(reason, DriveResult(outcome="stale_input", reason=reason))
                await self.clock.sleep(0.025)
            self.log.info("safety screen on (carriage %.2f m, tilt %.0f deg, run of %d beams)", scfg.carriage_height_m,
                          scfg.tilt_deg, self.screen.run)
            yield
        finally:
            self._screen_on = False
            if self._laser is not None:
                self._laser.close()
                self._laser = None
            self.gate.set_stop(SCREEN, False)
            self._publish_status()
            with contextlib.suppress(StaleInput):
                self.pub_zen.put(ZenitherCmd(header=self.header(), height_m=self._zen.fresh().height_m,
                                             lease_id=lease.id("zenither")))
            with contextlib.suppress(StaleInput):
                self.pub_tilt.put(TiltCmd(header=self.header(), angle_rad=self._tilt.fresh().angle_rad,
                                          speed_radps=scfg.tilt_speed_radps, lease_id=lease.id("tilt")))
            await asyncio.shield(lease.release())

    def _on_line(self, line: LaserScan) -> None:
        """Every laser line while the screen is on: into the odom memory, then the verdict on
        the gate (stop, slow or clear). Stale odometry is a stop."""
        if not self._screen_on:
            return
        try:
            o = self._odom.fresh()
        except StaleInput as exc:
            self._engage(Verdict("stop", f"stale odometry: {exc.reason}"))
            return
        pose = (o.pose.x_m, o.pose.y_m, o.pose.theta_rad)
        try:
            self.screen.add_line(line.ranges_m, line.angle_min_rad, line.angle_increment_rad, line.carriage_height_m,
                                 line.tilt_rad, pose, line.header.stamp_s or self.now())
            src = self.gate.sources[SOURCE]
            v, w = screened_motion(src.linear_mps, src.angular_radps, o.linear_mps, o.angular_radps, self.config.screen)
            verdict = self.screen.assess(pose, v, w, self._known_top)
        except Exception as exc:  # a line the screen could not judge is a stop, never a pass (fail closed)
            self.screen_errors += 1
            if self.screen_errors == 1 or self.screen_errors % 100 == 0:
                self.log.exception("safety screen failed on a laser line (%d so far): stopping", self.screen_errors)
            verdict = Verdict("stop", f"the safety screen failed on a laser line: {exc!r}")
        self._engage(verdict)

    def _check_laser_fresh(self) -> None:
        if self._laser is None:
            return
        try:
            self._laser.fresh()
        except StaleInput as exc:
            self._engage(Verdict("stop", f"stale laser: {exc.reason}"))

    def _engage(self, verdict: Verdict) -> None:
        prev = self.verdict
        self.verdict = verdict
        scfg = self.config.screen
        if verdict.kind == "stop":
            self.gate.set_stop(SCREEN, True, verdict.reason)
        elif verdict.kind == "slow":
            self.gate.set_stop(SCREEN, False, verdict.reason, scfg.slow_factor)
        else:
            self.gate.set_stop(SCREEN, False)
        if prev.kind != verdict.kind:
            self.log.info("safety screen: %s", verdict)
            self._publish_status()

    async def _wait_standing(self, timeout_s: float) -> None:
        t_end = self.now() + timeout_s
        while self.now() < t_end:
            self.command_base(0.0, 0.0)
            o = self._odom.latest
            if o is not None and abs(o.linear_mps) < 0.01 and abs(o.angular_radps) < 0.02:
                return
            await self.clock.sleep(0.05)

    # -- the base lease ---------------------------------------------------------------------------
    async def _keep_lease(self) -> None:
        cfg = self.config.gate
        while True:
            # a lapse (this process starved past the TTL under load: the base already stopped) is
            # taken back if the base is still free, so a drive goes on instead of failing
            self.lease = await self.keep_lease(self.lease, ["base"], ttl_s=cfg.lease_ttl_s, retake_lapsed=True)
            await self.clock.sleep(cfg.lease_retry_s)

    # -- output -----------------------------------------------------------------------------------
    async def _run(self) -> None:
        cfg = self.config.gate
        period = 1.0 / cfg.rate_hz
        status_every = max(1, int(round(cfg.rate_hz / cfg.status_hz)))
        n = 0
        while True:
            out = self.gate.step(self.now())
            if self.lease is not None and self.lease.held:
                self.pub_cmd.put(BaseCmdVel(header=self.header("base"), linear_mps=out.linear_mps,
                                            angular_radps=out.angular_radps, lease_id=self.lease.id("base")))
            changed = self.last is None or (out.active_source, out.stopped, out.reasons) != (
                self.last.active_source, self.last.stopped, self.last.reasons)
            self.last = out
            n += 1
            if changed or n % status_every == 0:
                self._publish_status()
            await self.clock.sleep(period)

    def _status(self) -> BaseGateStatus:
        now = self.now()
        out = self.last or self.gate.step(now)
        srcs = [GateSource(name=name, priority=st.priority, age_s=self.gate.age_s(name, now), fresh=self.gate.fresh(name, now),
                           linear_mps=st.linear_mps, angular_radps=st.angular_radps)
                for name, st in sorted(self.gate.sources.items(), key=lambda kv: -kv[1].priority)]
        return BaseGateStatus(header=self.header("base"), active_source=out.active_source, linear_mps=out.linear_mps,
                              angular_radps=out.angular_radps, stopped=out.stopped, reasons=list(out.reasons), sources=srcs,
                              lease_held=self.lease is not None and self.lease.held, refused=self.gate.refused)

    def _publish_status(self) -> None:
        self.pub_status.put(self._status())

    async def teardown(self) -> None:
        for server in self.point_servers:
            await server.close()
        await self.fine_server.close()
        await self.medium_server.close()
        await self.coarse_server.close()
        await self.drive_server.close()
        await self.behaviours.close()
        await self.b2008.close()
        # zero first, then let the lease go (the driver holds the base still on release)
        if self.lease is not None:
            self.pub_cmd.put(BaseCmdVel(header=self.header("base"), lease_id=self.lease.id("base")))
            await self.lease.release()
