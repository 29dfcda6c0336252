"""The point behaviours of 002 and 003 as actions of the navigation service: each drives to a
3D point (a click, a face) tracked in ``odom``, with the service's turn-drive-turn drive and the
safety screen on; the base goals are pure geometry (`goals.py`).

- ``follow`` (003 sec III, Fig. 8, Follow_Laserpoint): drive so that the front of the robot just
  reaches the floor point; a click higher than 30 cm is no floor button and is refused.
- ``back_away`` (002 sec 4.5): back away 40 cm (blind: the laser looks ahead; at most
  ``motion.max_reverse_m``, at ``motion.reverse_speed_mps``), then turn 180 deg in place. Not in
  the papers: if the screen's memory still has the surface inside the fingertips' turning circle
  after the 40 cm, the base backs on just enough to clear it (within ``motion.max_reverse_m`` in
  all; else the goal fails ``blocked`` with the reason) rather than being stopped mid-turn.
- ``approach_person`` (002 sec 4.5): to 35 cm from the face (horizontally, from the robot's
  nearest part at that height: the folded gripper's fingertips, `screen.front_profile`), facing it;
  stopped short by the safety screen (a seated person's knees stand ~30 cm ahead of the face and
  their top is unknown to the line): outcome ``obstacle``, a success, with the distance reached.
- ``align_wall`` (003 sec IV-A, Reachout_And_Touch): face the click, a scan aimed at it,
  perception's ``wall_line`` (least squares), then stand on the wall's normal through the click
  with the manipulator's mount ``behaviours.wall_standoff_m`` from the wall, facing it
  perpendicular. Contact is not permitted (the screen stays on).

Every result is a `NavBehaviourResult`: the outcome and reason, the target in odom and in base
where it stopped, and how far and at what bearing the target is from the reference point.

    elle nav follow 1.5 0.3 0.0
    elle nav back-away
    elle nav approach-person 2.1 0.0 1.3
    elle nav align-wall 1.5 1.5 0.9
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from schemas.navigation import (
    AlignWallGoal, ApproachPersonGoal, BackAwayGoal, BehaviourFeedback, DriveGoal, DriveResult, FollowGoal,
    NavBehaviourResult,
)
from schemas.perception import FeatureRequest, ScanGoal, WallLineReply
from schemas.specs import PERCEPTION_FEATURES

from services.common.actions import ActionFailed, GoalContext
from services.common.bus import QueryError, StaleInput
from services.common.frames import base_to_odom, heading_to_odom, odom_to_base
from services.navigation.goals import BaseGoal, reference_to_target, standoff_goal, wall_goal
from services.navigation.motion import wrap
from services.navigation.screen import front_profile

if TYPE_CHECKING:
    from services.navigation.behaviours import Behaviours


class _Run:
    """One goal's bookkeeping: the target tracked in odom, the reference point, the result."""

    def __init__(self, pb: "PointBehaviours", target_odom: np.ndarray | None, ref_x_m: float):
        self.pb, self.target, self.ref_x_m = pb, target_odom, ref_x_m
        self.info: dict[str, Any] = {}

    def result(self, outcome: str, reason: str = "") -> NavBehaviourResult:
        svc = self.pb.svc
        kw: dict[str, Any] = dict(self.info)
        if self.target is not None:
            kw["target_odom_m"] = tuple(float(v) for v in self.target)
            try:
                o = svc._odom.fresh().pose  # noqa: SLF001
                kw["target_base_m"] = tuple(float(v) for v in odom_to_base(self.target, o))
                d, b = reference_to_target(self.target, (o.x_m, o.y_m, o.theta_rad), self.ref_x_m)
                kw.update(target_distance_m=d, target_bearing_rad=b)
                if "wall_normal_odom" in kw:
                    n = kw["wall_normal_odom"]
                    c, s = math.cos(o.theta_rad), math.sin(o.theta_rad)
                    kw["wall_normal_base_xy"] = (float(c * n[0] + s * n[1]), float(-s * n[0] + c * n[1]))
            except StaleInput:
                pass
        kw.pop("wall_normal_odom", None)
        return NavBehaviourResult(header=svc.header("odom"), outcome=outcome, reason=reason, **kw)

    def fail(self, reason: str, outcome: str = "refused") -> None:
        raise ActionFailed(f"{outcome}: {reason}", self.result(outcome, reason))

    def check(self, d: DriveResult, what: str) -> None:
        """A drive that did not reach its goal ends the behaviour with the drive's outcome."""
        self.info["drive"] = d
        if d.outcome != "reached":
            self.fail(f"{what}: {d.reason}", d.outcome)


def _back_out_goal(b, theta_rad: float) -> DriveGoal:
    """Straight back from a wall, blind (the laser looks ahead) and slow. The screen is off for
    it: its front view sees only the wall the base backs away from, and with the folded gripper
    inside the stopping envelope (where Coarse Navigation's 0.5 m stop from the click leaves a
    base facing a wall) it would stop the reverse at once whenever odometry reads a hair forward."""
    return DriveGoal(x_m=float(b[0]), y_m=float(b[1]), theta_rad=theta_rad, frame="odom", reverse=True,
                     contact_permitted=True,
                     contact_reason="backing straight out from the wall to touch (align_wall): the screen looks ahead "
                                    "at the wall only")


class PointBehaviours:
    """follow, back_away, approach_person, align_wall (the service owns bus, drive and screen)."""

    def __init__(self, behaviours: "Behaviours"):
        self.b = behaviours
        self.svc = behaviours.svc

    def _pose(self):
        try:
            return self.svc._odom.fresh().pose  # noqa: SLF001
        except StaleInput as exc:
            raise ActionFailed(f"stale_input: {exc.reason}", NavBehaviourResult(outcome="stale_input",
                                                                                reason=exc.reason)) from None

    def _point_odom(self, p, frame: str) -> np.ndarray:
        o = self._pose()
        return base_to_odom(p, o) if frame == "base" else np.asarray(p, dtype=float)

    def _manipulator_x_m(self) -> float:
        """The manipulator's mount ahead of the base origin (at the screen's carriage height: the
        carriage moves vertically only)."""
        return float(self.svc.robot.arm_base_in_base(self.svc.config.screen.carriage_height_m)[0, 3])

    async def _go(self, ctx, run: _Run, g: BaseGoal, text: str) -> None:
        """Turn, drive, turn to the base goal (odom) facing the target."""
        o = self._pose()
        if g.distance_m <= self.svc.config.motion.position_tolerance_m:
            ctx.feedback(BehaviourFeedback(phase="face", text=text))
            d = await self.b.drive(ctx, DriveGoal(x_m=o.x_m, y_m=o.y_m, theta_rad=g.heading_rad, frame="odom"), text)
        else:
            ctx.feedback(BehaviourFeedback(phase="drive", text=f"{text}: {g.distance_m:.2f} m"))
            d = await self.b.drive(ctx, DriveGoal(x_m=g.x_m, y_m=g.y_m, theta_rad=g.heading_rad, frame="odom"), text)
        run.check(d, text)

    # -- Follow_Laserpoint (003 sec III, Fig. 8) --------------------------------------------------------
    async def follow(self, goal: FollowGoal, ctx: GoalContext[BehaviourFeedback]) -> NavBehaviourResult:
        """Drive so that the front of the robot just reaches the floor point."""
        cfg = self.svc.config.behaviours
        front = self.svc.robot.base.footprint_length_m / 2
        p = self._point_odom(goal.point_m, goal.frame)
        run = _Run(self, p, front)
        if float(p[2]) > cfg.floor_click_max_height_m:
            run.fail(f"not a floor point: {float(p[2]):.2f} m above the floor, higher than "
                     f"behaviours.floor_click_max_height_m = {cfg.floor_click_max_height_m:.2f} m (003 sec III)")
        o = self._pose()
        try:
            g = standoff_goal(p[:2], (o.x_m, o.y_m), 0.0, front)
        except ValueError as exc:
            run.fail(str(exc))
        await self._go(ctx, run, g, "the front to the floor point")
        return run.result("reached")

    # -- back away and turn (002 sec 4.5) -----------------------------------------------------------------
    async def back_away(self, goal: BackAwayGoal, ctx: GoalContext[BehaviourFeedback]) -> NavBehaviourResult:
        """Straight back by ``distance_m`` (blind, slow), then turn in place by ``turn_rad``."""
        o = self._pose()
        run = _Run(self, None, 0.0)
        if goal.distance_m > 0.0:
            g = base_to_odom((-goal.distance_m, 0.0), o)
            ctx.feedback(BehaviourFeedback(phase="drive", text=f"backing away {goal.distance_m:.2f} m"))
            d = await self.b.drive(ctx, DriveGoal(x_m=float(g[0]), y_m=float(g[1]), theta_rad=o.theta_rad, frame="odom",
                                                  reverse=True), f"back {goal.distance_m:.2f} m")
            run.check(d, "backing away")
        if abs(goal.turn_rad) > 1e-6:
            o = self._pose()
            # the surface just left may still be inside the turning circle of the fingertips (how far
            # Fine Navigation had brought the body varies with where the object lay): back on, within
            # motion.max_reverse_m in all, until the screen's memory says the turn is clear
            need = self.svc.screen.reverse_to_turn_m((o.x_m, o.y_m, o.theta_rad))
            if need > 0.0:
                need += self.svc.config.motion.position_tolerance_m  # the drive ends within its tolerance
                total = goal.distance_m + need
                if not math.isfinite(need) or total > self.svc.config.motion.max_reverse_m:
                    run.fail("I cannot turn here: something is inside my turning circle"
                             + ("" if not math.isfinite(need) else
                                f" and backing {total:.2f} m in all would exceed motion.max_reverse_m = "
                                f"{self.svc.config.motion.max_reverse_m:.2f} m"), "blocked")
                ctx.feedback(BehaviourFeedback(phase="drive", text=f"backing {need:.2f} m more to turn clear"))
                g = base_to_odom((-need, 0.0), o)
                d = await self.b.drive(ctx, DriveGoal(x_m=float(g[0]), y_m=float(g[1]), theta_rad=o.theta_rad,
                                                      frame="odom", reverse=True), f"back {need:.2f} m more")
                run.check(d, "backing away to turn clear")
                run.info["extra_reverse_m"] = need
                o = self._pose()
            turn = goal.turn_rad
            # what is left of the blind budget, should the turn still meet the surface (the drive's backup)
            left_m = max(0.0, self.svc.config.motion.max_reverse_m - goal.distance_m - run.info.get("extra_reverse_m", 0.0))
            ctx.feedback(BehaviourFeedback(phase="face", text=f"turning {math.degrees(turn):.0f} deg"))
            # the motion primitive turns the short way; a turn past 180 deg goes in two halves
            steps = max(1, math.ceil(abs(turn) / (math.pi - 0.05)))
            for k in range(1, steps + 1):
                here = self._pose()  # where the base stands (a half's turn-clear backup moved it)
                half = DriveGoal(x_m=here.x_m, y_m=here.y_m, theta_rad=wrap(o.theta_rad + turn * k / steps), frame="odom")
                d = await self.b.drive(ctx, half, f"turn {math.degrees(turn):.0f} deg", max_backup_m=left_m)
                run.check(d, "turning")
                left_m -= d.turn_clear_backup_m
        return run.result("reached")

    # -- the delivery approach (002 sec 4.5) --------------------------------------------------------------
    async def approach_person(self, goal: ApproachPersonGoal, ctx: GoalContext[BehaviourFeedback]) -> NavBehaviourResult:
        """To ``distance_m`` (35 cm) from the face, the folded fingertips to the face, facing it."""
        cfg = self.svc.config.behaviours
        dist = cfg.person_distance_m if goal.distance_m is None else float(goal.distance_m)
        face = self._point_odom(goal.face_m, goal.frame)
        ref = front_profile(self.svc.config.screen, self.svc.robot)[-1][1]
        run = _Run(self, face, ref)
        o = self._pose()
        try:
            g = standoff_goal(face[:2], (o.x_m, o.y_m), dist, ref)
        except ValueError as exc:
            run.fail(str(exc))
        try:
            await self._go(ctx, run, g, f"to {dist * 100:.0f} cm from the face")
        except ActionFailed:
            d = run.info.get("drive")
            if d is None or d.outcome != "blocked" or "safety_screen" not in d.reason:
                raise
            # the person's knees (or anything of unknown top: it may reach the folded gripper)
            # stopped the base short: as close as the screen allows, facing the face
            return run.result("obstacle", f"stopped short by the safety screen: {d.reason}")
        return run.result("reached")

    # -- wall alignment for Reachout_And_Touch (003 sec IV-A) ---------------------------------------------
    async def align_wall(self, goal: AlignWallGoal, ctx: GoalContext[BehaviourFeedback]) -> NavBehaviourResult:
        """Face the click, scan it, fit the wall line (perception), stand perpendicular to the
        wall with the manipulator's mount at the arm's reach from it."""
        svc, rd = self.svc, self.svc.robot
        cfg = svc.config.behaviours
        standoff = cfg.wall_standoff_m if goal.standoff_m is None else float(goal.standoff_m)
        click = self._point_odom(goal.click_m, goal.frame)
        ref = self._manipulator_x_m()
        run = _Run(self, click, ref)
        o = self._pose()
        if math.hypot(click[0] - o.x_m, click[1] - o.y_m) < 1e-6:
            run.fail("the click is at the robot's own position")
        # the click is on the wall: a base nearer to it than the goal is nearer to the wall too;
        # back straight out before turning to face it (the screen stops turns next to the wall)
        o = self._pose()
        deficit = standoff + ref - math.hypot(click[0] - o.x_m, click[1] - o.y_m)
        if deficit > svc.config.motion.position_tolerance_m:
            back = min(deficit + svc.config.motion.position_tolerance_m, svc.config.motion.max_reverse_m)
            b = base_to_odom((-back, 0.0), o)
            text = f"backing {back:.2f} m straight out: the click is nearer than the standoff"
            ctx.feedback(BehaviourFeedback(phase="drive", text=text))
            d = await self.b.drive(ctx, _back_out_goal(b, o.theta_rad), text)
            run.check(d, "backing out from the wall")
        f = await self.b._face(ctx, click, "facing the click")  # noqa: SLF001
        if f.outcome == "blocked" and "safety_screen" in f.reason:
            # an oblique wall nearer than the click: the screen stops the turn; back straight out once
            # (the reverse's cap) and face the click from there
            o = self._pose()
            back = svc.config.motion.max_reverse_m / 2
            text = f"backing {back:.2f} m straight out: the wall is too near to turn ({f.reason})"
            ctx.feedback(BehaviourFeedback(phase="drive", text=text))
            d = await self.b.drive(ctx, _back_out_goal(base_to_odom((-back, 0.0), o), o.theta_rad), text)
            run.check(d, "backing out from the wall")
            f = await self.b._face(ctx, click, "facing the click")  # noqa: SLF001
        run.check(f, "facing the click")
        # scan, fit, stand on the normal; then again from there (behaviours.wall_refine_scans):
        # the odometry's heading drifts by degrees over the approach's turns
        for k in range(1 + cfg.wall_refine_scans):
            foot, n = await self._wall_fit(ctx, run, click, "the wall" if k == 0 else "the wall again, from the goal")
            o = self._pose()
            g, target = wall_goal(click[:2], foot, n, (o.x_m, o.y_m), standoff, ref)
            run.target = np.array([target[0], target[1], float(click[2])])
            herr = abs(wrap(g.heading_rad - o.theta_rad))
            if k > 0 and g.distance_m <= svc.config.motion.position_tolerance_m and \
                    herr <= math.radians(svc.config.motion.heading_tolerance_deg):
                break
            if k > 0 and g.distance_m <= cfg.wall_refine_turn_only_m:
                g = BaseGoal(o.x_m, o.y_m, g.heading_rad, 0.0)  # close enough: square up by a turn in place
            else:
                g, target = await self._back_out(ctx, run, click, foot, n, standoff, ref, g, target)
            await self._go(ctx, run, g, f"perpendicular to the wall, {standoff * 100:.0f} cm from it")
        return run.result("reached")

    async def _back_out(self, ctx, run: _Run, click, foot, n, standoff: float, ref: float, g: BaseGoal, target):
        """Nearer the wall than the goal (Coarse Navigation stops 0.5 m short of the click, closer
        than the standoff): back straight out first, without turning (the safety screen stops a
        turn with the wall inside its turning circle), then the goal from there."""
        mcfg = self.svc.config.motion
        o = self._pose()
        gap = float((np.array([o.x_m, o.y_m]) - np.asarray(target, float)[:2]) @ n)  # the base origin off the wall
        need = standoff + ref
        if gap >= need - mcfg.position_tolerance_m:
            return g, target
        cos_a = max(0.5, -(math.cos(o.theta_rad) * n[0] + math.sin(o.theta_rad) * n[1]))  # heading vs the wall normal
        back = min((need - gap) / cos_a + mcfg.position_tolerance_m, mcfg.max_reverse_m)
        b = base_to_odom((-back, 0.0), o)
        text = f"backing {back:.2f} m straight out from the wall ({gap:.2f} m off it, the goal {need:.2f} m)"
        ctx.feedback(BehaviourFeedback(phase="drive", text=text))
        d = await self.b.drive(ctx, _back_out_goal(b, o.theta_rad), text)
        run.check(d, "backing out from the wall")
        o = self._pose()
        return wall_goal(click[:2], foot, n, (o.x_m, o.y_m), standoff, ref)

    async def _wall_fit(self, ctx, run: _Run, click: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
        """A scan aimed at the click and perception's least-squares wall line near it, in odom:
        (a point of the line, its unit normal toward the robot)."""
        svc, rd = self.svc, self.svc.robot
        cfg = svc.config.behaviours
        carriage = min(max(float(click[2]), rd.zenither.min_height_m), rd.zenither.max_height_m)
        cb = self.b._base_now(click)  # noqa: SLF001
        laser = rd.laser_in_base(carriage, 0.0)[:3, 3]
        tilt_deg = math.degrees(math.atan2(laser[2] - float(click[2]), max(float(math.hypot(cb[0], cb[1])) - laser[0], 0.1)))
        tilt_deg = max(-20.0, min(60.0, tilt_deg))
        ctx.feedback(BehaviourFeedback(phase="scan", text=f"scan of {what}, carriage {carriage:.2f} m, tilt {tilt_deg:.0f} deg"))
        res = await ctx.run(self.b.scan_client, ScanGoal(preset="edge", carriage_height_m=carriage, tilt_center_deg=tilt_deg,
                                                         azimuth_rad=max(-2.3, min(2.3, math.atan2(cb[1], cb[0])))),
                            timeout_s=180)
        if res.state != "succeeded" or res.result is None or res.result.odom_start is None:
            run.fail(f"the wall scan {res.state}: {res.reason or 'no odometry pose'}", "perception_failed")
        sr = res.result
        run.info["scan_id"] = sr.scan_id
        ctx.feedback(BehaviourFeedback(phase="feature", text="the wall line (least squares)"))
        try:
            wl: WallLineReply = await svc.bus.ask(PERCEPTION_FEATURES["wall_line"], FeatureRequest(
                click_m=tuple(float(v) for v in odom_to_base(click, sr.odom_start)), scan_id=sr.scan_id), timeout=20)
        except QueryError as exc:
            run.fail(f"no wall line near the click: {exc.reason}", "perception_failed")
        run.info["rms_m"] = float(wl.rms_m)
        if wl.n_points < cfg.wall_min_points:
            run.fail(f"only {wl.n_points} returns near the click (behaviours.wall_min_points = {cfg.wall_min_points}): "
                     f"no wall there", "perception_failed")
        if wl.rms_m > cfg.wall_max_rms_m:
            run.fail(f"the returns near the click are no straight wall (residual {wl.rms_m * 100:.1f} cm > "
                     f"behaviours.wall_max_rms_m = {cfg.wall_max_rms_m * 100:.1f} cm)", "perception_failed")
        foot = base_to_odom(wl.point_xy_m, sr.odom_start)[:2]
        th = heading_to_odom(math.atan2(wl.normal_xy[1], wl.normal_xy[0]), sr.odom_start)
        n = np.array([math.cos(th), math.sin(th)])
        run.info["wall_normal_odom"] = (float(n[0]), float(n[1]))
        return foot, n
