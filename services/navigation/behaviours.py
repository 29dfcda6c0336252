"""The 001 behaviours (sec 4.3.1-4.3.3) as actions of the navigation service. Each reduces a scan
to the low-dimensional feature the paper names (through perception's scan action, run as a child
goal, and its feature queries), tracks that feature in ``odom`` (001 sec 4.3: "EL-E uses wheel
odometry to update the estimated pose of these static features"; `services.common.frames` with
the scan's `odom_start`) and moves with the service's own turn-drive-turn drive (the safety
screen on): Coarse, Medium and Fine Navigation.

    elle nav coarse 1.6 0.0 0.72          # a click in base
    elle nav medium 1.1 0.0 0.72
    elle nav fine 0.7 0.0 0.72 --surface 0.715
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from schemas.common import Pose2D
from schemas.navigation import (
    BehaviourFeedback, CoarseGoal, CoarseResult, DriveFeedback, DriveGoal, DriveResult, FineGoal, FineResult, MediumGoal,
    MediumResult,
)
from schemas.perception import ApproachReply, CoarseReply, FeatureRequest, FineReply, ScanGoal
from schemas.specs import PERCEPTION_FEATURES, PERCEPTION_SCAN

from services.common.actions import ActionClient, ActionFailed, GoalContext
from services.common.bus import QueryError, StaleInput
from services.common.frames import base_to_odom, heading_to_odom, odom_to_base
from services.navigation.screen import far_front_m

if TYPE_CHECKING:
    from services.navigation.service import NavigationService


def _top(surface_height_m: float) -> float | None:
    """The surface's top for the safety screen (`DriveGoal.known_top_m`); a floor target has none
    above the floor worth naming."""
    return max(0.0, min(2.0, float(surface_height_m))) if math.isfinite(surface_height_m) else None


class _DriveContext:
    """What `NavigationService._drive_to` needs of a goal context, for a drive run inside a
    behaviour: its feedback goes out as the behaviour's (phase ``drive``), its deadline is the
    behaviour's."""

    def __init__(self, parent: GoalContext[BehaviourFeedback], text: str):
        self.parent, self.text = parent, text
        self.goal_id = f"{parent.goal_id}/drive"
        self.deadline_s = parent.deadline_s
        self.partial: Any = None

    def feedback(self, fb: DriveFeedback) -> None:
        self.parent.feedback(BehaviourFeedback(phase="drive", text=self.text, drive=fb))


class Behaviours:
    """The behaviours' handlers; the service owns the bus, the drive and the screen."""

    def __init__(self, svc: "NavigationService"):
        self.svc = svc
        self.scan_client = ActionClient(svc.bus, PERCEPTION_SCAN, clock=svc.clock)

    async def close(self) -> None:
        await self.scan_client.close()

    async def drive(self, ctx: GoalContext[BehaviourFeedback], goal: DriveGoal, text: str, control=None,
                    bound_s: float | None = None, max_backup_m: float | None = None) -> DriveResult:
        """A drive inside a behaviour; a drive that does not reach its goal returns its result
        (outcome and reason) rather than raising. ``control``/``bound_s``/``max_backup_m``:
        `NavigationService._drive_to`."""
        sub = _DriveContext(ctx, text)
        try:
            return await self.svc._drive_to(goal, sub, control, bound_s, max_backup_m)  # noqa: SLF001 - the service's own drive
        except ActionFailed as exc:
            if isinstance(exc.result, DriveResult):
                return exc.result
            raise

    # -- Coarse Navigation (001 sec 4.3.1) ----------------------------------------------------------
    async def coarse(self, goal: CoarseGoal, ctx: GoalContext[BehaviourFeedback]) -> CoarseResult:
        """Turn to face the click, take a 3D scan with the laser 20 cm above the click (001 sec
        4.1.1), remove the ground plane and find how far the robot can go (perception's
        ``coarse`` feature: the robot-wide, robot-tall corridor up to the click), then drive
        straight until 0.5 m from the closest obstacle or from the click."""
        svc = self.svc
        try:
            odom = svc._odom.fresh()  # noqa: SLF001
        except StaleInput as exc:
            raise ActionFailed(f"stale_input: {exc.reason}") from None
        click_odom = base_to_odom(goal.click_m, odom.pose) if goal.frame == "base" else np.asarray(goal.click_m, dtype=float)

        def result(outcome: str, reason: str = "", **kw: Any) -> CoarseResult:
            try:
                now = svc._odom.fresh().pose  # noqa: SLF001
                cb = tuple(float(v) for v in odom_to_base(click_odom, now))
            except StaleInput:
                cb = (0.0, 0.0, 0.0)
            return CoarseResult(header=svc.header("odom"), outcome=outcome, reason=reason,
                                click_odom_m=tuple(float(v) for v in click_odom), click_base_m=cb, **kw)

        # 1. face the click (a turn in place: the goal is where the robot stands)
        bearing = math.atan2(click_odom[1] - odom.pose.y_m, click_odom[0] - odom.pose.x_m)
        ctx.feedback(BehaviourFeedback(phase="face", text=f"turning to face the click ({math.degrees(bearing):.0f} deg in odom)"))
        d = await self.drive(ctx, DriveGoal(x_m=odom.pose.x_m, y_m=odom.pose.y_m, theta_rad=bearing, frame="odom"),
                             "face the click")
        if d.outcome != "reached":
            raise ActionFailed(f"{d.outcome}: facing the click: {d.reason}", result(d.outcome, d.reason, drive=d))
        # 2. the scan, the laser 20 cm above the click (001 sec 4.1.1)
        rd = svc.robot
        carriage = min(max(float(click_odom[2]) + 0.2, rd.zenither.min_height_m), rd.zenither.max_height_m)
        ctx.feedback(BehaviourFeedback(phase="scan", text=f"edge scan with the carriage at {carriage:.2f} m"))
        scan = await ctx.run(self.scan_client, ScanGoal(preset="edge", carriage_height_m=carriage, azimuth_rad=0.0),
                             timeout_s=120)
        if scan.state != "succeeded" or scan.result is None:
            reason = f"the scan {scan.state}: {scan.reason}"
            raise ActionFailed(f"perception_failed: {reason}", result("perception_failed", reason))
        sr = scan.result
        if sr.odom_start is None:
            reason = "the scan has no odometry pose: its features cannot be tracked in odom"
            raise ActionFailed(f"perception_failed: {reason}", result("perception_failed", reason, scan_id=sr.scan_id))
        click_at_scan = odom_to_base(click_odom, sr.odom_start)
        # 3. the feature: the free distance toward the click
        ctx.feedback(BehaviourFeedback(phase="feature", text="free distance toward the click"))
        try:
            cr: CoarseReply = await svc.bus.ask(PERCEPTION_FEATURES["coarse"],
                                                FeatureRequest(click_m=tuple(float(v) for v in click_at_scan),
                                                               scan_id=sr.scan_id), timeout=20)
        except QueryError as exc:
            raise ActionFailed(f"perception_failed: {exc.reason}",
                               result("perception_failed", exc.reason, scan_id=sr.scan_id)) from None
        obstacle = None if cr.obstacle_m is None else tuple(float(v) for v in base_to_odom(cr.obstacle_m, sr.odom_start))
        # 4. straight ahead by the drive distance, the goal tracked in odom from the scan's pose
        drive_m = float(cr.drive_distance_m)
        stop = "0.5 m short of the " + ("obstacle" if cr.obstacle_m is not None else "click")
        bcfg = svc.config.behaviours
        if float(click_odom[2]) > bcfg.floor_click_max_height_m:
            # a click above the floor may be on a wall (003's table-vs-wall classifier comes after
            # Coarse): 001's 0.5 m is from the base, and the folded gripper reaches 0.59 m ahead of
            # it, so stop where align_wall would stand from a wall through the click
            stand = bcfg.wall_standoff_m + float(rd.arm_base_in_base(svc.config.screen.carriage_height_m)[0, 3])
            d_click = float(math.hypot(click_at_scan[0], click_at_scan[1]))
            if d_click - stand < drive_m:
                drive_m = max(0.0, d_click - stand)
                stop = f"{stand:.2f} m short of the click (the wall standoff: the folded gripper off a wall there)"
            # and the folded arm rides the carriage: the classifier's zenither sweep that follows
            # lowers it to 2 cm, so the whole folded arm (its front, the screen's `front_profile`)
            # must stand clear of the surface's edge, not only the base (at 0.5 m arm_link3 met
            # the table top on the way down); a base already nearer backs straight out
            reach = far_front_m(svc.config.screen, rd) + svc.config.screen.stop_margin_m
            if cr.free_distance_m - reach < drive_m:
                drive_m = cr.free_distance_m - reach
                stop = f"the folded arm {svc.config.screen.stop_margin_m:.2f} m short of the surface (the zenither sweep lowers it)"
            if drive_m < -svc.config.motion.max_reverse_m:
                reason = (f"I am {-drive_m:.2f} m too close to the surface to lower my arm past it, more than I back "
                          f"up blind (motion.max_reverse_m = {svc.config.motion.max_reverse_m:.2f} m)")
                raise ActionFailed(f"blocked: {reason}", result("blocked", reason, scan_id=sr.scan_id))
        g = base_to_odom((drive_m * math.cos(cr.heading_rad), drive_m * math.sin(cr.heading_rad)), sr.odom_start)
        text = (f"{drive_m:.2f} m ahead ({cr.free_distance_m:.2f} m free, stop {stop})" if drive_m >= 0 else
                f"{-drive_m:.2f} m back ({cr.free_distance_m:.2f} m free, stop {stop})")
        # the drive approaches the clicked surface (its top at about the click's height; the scan's
        # corridor keeps 0.5 m from anything else): the screen counts obstacles at their own height
        d = await self.drive(ctx, DriveGoal(x_m=float(g[0]), y_m=float(g[1]), frame="odom", reverse=drive_m < 0,
                                            theta_rad=sr.odom_start.theta_rad if drive_m < 0 else None,
                                            known_top_m=_top(float(click_odom[2]))), text)
        res = result(d.outcome, d.reason, scan_id=sr.scan_id, free_distance_m=cr.free_distance_m,
                     drive_distance_m=drive_m, obstacle_odom_m=obstacle, drive=d)
        if d.outcome != "reached":
            raise ActionFailed(f"{d.outcome}: {d.reason}", res)
        return res

    # -- shared steps -------------------------------------------------------------------------------
    def _click_odom(self, click_m, frame: str) -> np.ndarray:
        try:
            odom = self.svc._odom.fresh()  # noqa: SLF001
        except StaleInput as exc:
            raise ActionFailed(f"stale_input: {exc.reason}") from None
        return base_to_odom(click_m, odom.pose) if frame == "base" else np.asarray(click_m, dtype=float)

    def _base_now(self, p_odom) -> np.ndarray:
        return odom_to_base(p_odom, self.svc._odom.fresh().pose)  # noqa: SLF001

    async def _face(self, ctx, target_odom, text: str, known_top_m: float | None = None) -> DriveResult:
        """Turn in place to face a point tracked in odom (``known_top_m``: the surface's top, for
        the safety screen, `DriveGoal.known_top_m`)."""
        o = self.svc._odom.fresh().pose  # noqa: SLF001
        bearing = math.atan2(target_odom[1] - o.y_m, target_odom[0] - o.x_m)
        ctx.feedback(BehaviourFeedback(phase="face", text=text))
        return await self.drive(ctx, DriveGoal(x_m=o.x_m, y_m=o.y_m, theta_rad=bearing, frame="odom",
                                               known_top_m=known_top_m), text)

    async def _scan(self, ctx, preset: str, carriage_m: float, target_odom, fail) -> Any:
        """Perception's scan as a child goal, centred on a point tracked in odom; returns the
        ScanResult (with its odom_start) or fails through ``fail(reason)``."""
        rd = self.svc.robot
        carriage = min(max(carriage_m, rd.zenither.min_height_m), rd.zenither.max_height_m)
        tb = self._base_now(target_odom)
        az = max(-2.3, min(2.3, math.atan2(tb[1], tb[0])))
        ctx.feedback(BehaviourFeedback(phase="scan", text=f"{preset} scan, carriage {carriage:.2f} m"))
        # a grasp scan's tilt sweep centred on the target (the preset's 0-60 deg misses an object
        # steeply below the laser: 57-61 deg where Fine Navigation leaves it)
        tilt = rd.scan_tilt_centre_deg(carriage, tb) if preset == "grasp" else None
        res = await ctx.run(self.scan_client, ScanGoal(preset=preset, carriage_height_m=carriage, azimuth_rad=az,
                                                       tilt_center_deg=tilt), timeout_s=180)
        if res.state != "succeeded" or res.result is None:
            fail(f"the {preset} scan {res.state}: {res.reason}")
        if res.result.odom_start is None:
            fail("the scan has no odometry pose: its features cannot be tracked in odom")
        return res.result

    # -- Medium Navigation (001 sec 4.3.2) ----------------------------------------------------------
    async def medium(self, goal: MediumGoal, ctx: GoalContext[BehaviourFeedback]) -> MediumResult:
        """The edge scan; perception's ``approach`` feature (the front-edge point closest to the
        click, the 5 cm potential-field push, the goal 40 cm from the edge along the approach
        direction, Fig. 8); drive straight to the goal, then turn to face the click (tracked in
        odom). An obstacle in the straight line (the safety screen's stop): stop, face the click;
        the outcome ``obstacle`` says Fine Navigation goes on from there."""
        click = self._click_odom(goal.click_m, goal.frame)
        info: dict[str, Any] = {}

        def result(outcome: str, reason: str = "") -> MediumResult:
            try:
                cb = tuple(float(v) for v in self._base_now(click))
            except StaleInput:
                cb = (0.0, 0.0, 0.0)
            return MediumResult(header=self.svc.header("odom"), outcome=outcome, reason=reason,
                                click_odom_m=tuple(float(v) for v in click), click_base_m=cb, **info)

        def fail(reason: str, outcome: str = "perception_failed") -> None:
            raise ActionFailed(f"{outcome}: {reason}", result(outcome, reason))

        sr = await self._scan(ctx, "edge", float(click[2]) + 0.2, click, fail)  # 001 sec 4.1.1: 20 cm above
        info["scan_id"] = sr.scan_id
        ctx.feedback(BehaviourFeedback(phase="feature", text="front edge and approach direction"))
        try:
            ap: ApproachReply = await self.svc.bus.ask(PERCEPTION_FEATURES["approach"], FeatureRequest(
                click_m=tuple(float(v) for v in odom_to_base(click, sr.odom_start)), scan_id=sr.scan_id), timeout=20)
        except QueryError as exc:
            fail(exc.reason)
        g = base_to_odom(ap.goal_xy_m, sr.odom_start)
        e = base_to_odom(ap.edge_point_xy_m, sr.odom_start)
        info.update(surface_height_m=ap.surface_height_m, edge_point_odom_m=(float(e[0]), float(e[1])), pushed=ap.pushed,
                    goal_odom=Pose2D(x_m=float(g[0]), y_m=float(g[1]),
                                     theta_rad=heading_to_odom(ap.goal_heading_rad, sr.odom_start)))
        top = _top(ap.surface_height_m)
        d = await self.drive(ctx, DriveGoal(x_m=float(g[0]), y_m=float(g[1]), frame="odom", known_top_m=top),
                             "to 40 cm from the front edge along the approach direction")
        info["drive"] = d
        outcome = "reached"
        if d.outcome == "blocked" and "safety_screen" in d.reason:
            outcome = "obstacle"  # 001 sec 4.3.2: stop, face the click, go on to Fine Navigation
        elif d.outcome != "reached":
            fail(d.reason, d.outcome)
        f = await self._face(ctx, click, "facing the click", top)
        if f.outcome != "reached":
            fail(f"facing the click: {f.reason}", f.outcome)
        return result(outcome, "" if outcome == "reached" else d.reason)

    # -- Fine Navigation (001 sec 4.3.3) ------------------------------------------------------------
    async def fine(self, goal: FineGoal, ctx: GoalContext[BehaviourFeedback]) -> FineResult:
        """Closer until 40 cm from the click; the grasp scan with the laser 20 cm above the
        surface; the object closest to the click and its p_close (perception's ``fine``
        feature; no object: the click); drive so that the manipulator is 17 cm from p_close and
        oriented to it. Success: the target inside the Fig. 8 workspace on the robot's own estimate.
        The placement variant approaches the click (no object)."""
        svc, rd = self.svc, self.svc.robot
        fcfg = svc.config.behaviours
        click = self._click_odom(goal.click_m, goal.frame)
        info: dict[str, Any] = {}

        def result(outcome: str, reason: str = "") -> FineResult:
            return FineResult(header=svc.header("odom"), outcome=outcome, reason=reason,
                              click_odom_m=tuple(float(v) for v in click), **info)

        def fail(reason: str, outcome: str = "perception_failed") -> None:
            raise ActionFailed(f"{outcome}: {reason}", result(outcome, reason))

        # 1. until 40 cm from the click (the base origin; along the line to it)
        surface = goal.surface_height_m if goal.surface_height_m is not None else float(click[2])
        # Medium's edge scan can under-read a high counter (the laser at most 6.5 cm above it sees
        # its front face and edge, hardly the top): its height only places the laser for the
        # grasp scan, and never lower than the click (on the object or the surface) allows
        surface = max(surface, float(click[2]) - fcfg.fine_max_click_above_surface_m)
        info["surface_height_m"], info["surface_source"] = surface, "medium" if goal.surface_height_m is not None else "click"
        top = _top(surface)
        cb = self._base_now(click)
        dist = float(math.hypot(cb[0], cb[1]))
        if dist > fcfg.fine_approach_m:
            o = svc._odom.fresh().pose  # noqa: SLF001
            u = (click[:2] - np.array([o.x_m, o.y_m])) / dist
            g = click[:2] - fcfg.fine_approach_m * u
            d = await self.drive(ctx, DriveGoal(x_m=float(g[0]), y_m=float(g[1]), frame="odom", known_top_m=top),
                                 "to 40 cm from the click")
            if d.outcome not in ("reached", "blocked"):
                fail(d.reason, d.outcome)
        f = await self._face(ctx, click, "facing the click", top)
        if f.outcome != "reached":
            fail(f.reason, f.outcome)
        # 2. the grasp scan, the laser 20 cm above the surface (001 sec 4.3.3)
        sr = await self._scan(ctx, "grasp", surface + fcfg.fine_laser_above_surface_m, click, fail)
        info["scan_id"] = sr.scan_id
        carriage = float(np.median(sr.row_carriage_height_m)) if len(sr.row_carriage_height_m) else surface + 0.2
        manip_at_scan = rd.arm_base_in_base(carriage)[:2, 3]
        ctx.feedback(BehaviourFeedback(phase="feature", text="the object closest to the click, p_close"))
        click_scan = odom_to_base(click, sr.odom_start)
        # the grasp scan's surface height is authoritative (001 sec 4.2.1 on the scan taken for it)
        try:
            sf = await svc.bus.ask(PERCEPTION_FEATURES["surface"], FeatureRequest(
                click_m=tuple(float(v) for v in click_scan), scan_id=sr.scan_id), timeout=20)
            info["surface_height_m"], info["surface_source"] = float(sf.height_m), "grasp_scan"
            top = _top(float(sf.height_m))
        except QueryError as exc:
            info["surface_source"] += f" (the grasp scan's surface failed: {exc.reason})"
        if goal.place:
            # 001 sec 4.5: the placement point, moved 10 cm behind the edge when the click is too close to it
            try:
                pr = await svc.bus.ask(PERCEPTION_FEATURES["place"], FeatureRequest(
                    click_m=tuple(float(v) for v in click_scan), scan_id=sr.scan_id,
                    manipulator_xy_m=tuple(float(v) for v in manip_at_scan)), timeout=20)
            except QueryError as exc:
                fail(exc.reason)
            p_close = np.asarray(pr.target_xy_m, float)
            used = False
            info.update(place_moved=bool(pr.moved), place_ok=bool(pr.ok), place_reason=pr.reason)
        else:
            try:
                fr: FineReply = await svc.bus.ask(PERCEPTION_FEATURES["fine"], FeatureRequest(
                    click_m=tuple(float(v) for v in click_scan), scan_id=sr.scan_id,
                    manipulator_xy_m=tuple(float(v) for v in manip_at_scan)), timeout=20)
            except QueryError as exc:
                fail(exc.reason)
            p_close, used = np.asarray(fr.p_close_xy_m, float), fr.used_object
        target = base_to_odom(p_close, sr.odom_start)[:2]
        info.update(target_odom_m=(float(target[0]), float(target[1])), used_object=bool(used))
        # 3. the manipulator 17 cm from p_close, oriented to it: the base goal behind it
        o = svc._odom.fresh().pose  # noqa: SLF001
        manip_off = float(rd.arm_base_in_base(carriage)[0, 3])
        m_now = base_to_odom((manip_off, 0.0), o)[:2]
        v = target - m_now
        heading = math.atan2(v[1], v[0])
        u = np.array([math.cos(heading), math.sin(heading)])
        manip_goal = target - fcfg.manipulator_distance_m * u
        base_goal = manip_goal - manip_off * u
        d = await self.drive(ctx, DriveGoal(x_m=float(base_goal[0]), y_m=float(base_goal[1]), theta_rad=heading,
                                            frame="odom", known_top_m=top), "the manipulator 17 cm from p_close, facing it")
        info["drive"] = d
        # 4. the Fig. 8 workspace on the robot's own estimate
        tb = self._base_now(np.array([target[0], target[1], 0.0]))
        rel = tb[:2] - np.array([manip_off, 0.0])
        r, ang = float(np.hypot(*rel)), float(math.atan2(rel[1], rel[0]))
        arm = rd.arm
        inside = (arm.workspace_radius_min_m <= r <= arm.workspace_radius_max_m
                  and abs(ang) <= math.radians(arm.workspace_half_angle_deg))
        info.update(in_workspace=inside, target_radius_m=r, target_angle_rad=ang)
        if d.outcome != "reached" and not inside:
            fail(d.reason, d.outcome)
        if not inside:
            fail(f"the target is {r * 100:.1f} cm, {math.degrees(ang):.0f} deg from the manipulator: outside the "
                 f"grasp workspace (001 Fig. 8)", "blocked")
        return result("reached", "" if d.outcome == "reached" else f"stopped short ({d.reason}), target in the workspace")
