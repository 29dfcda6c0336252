"""The Clickable World behaviours (003 sec III-IV) as compositions of perception's, navigation's
and manipulation's actions and queries, and the context steps of the selection cascade.

One `ClickRun` handles one click from the first context step to the end of the behaviour: it
tracks the click in ``odom`` (001 sec 4.3: features are updated by wheel odometry while the robot
moves), records a timeline of steps (robot time), and raises `BehaviourFailed` with a reason a
person can read when a step does not reach its post-condition. Every child goal is cancelled
when the run ends in any way (the runtime's composable actions), so a failed, stopped or
cancelled behaviour stops what it started.

Sequences (001 Fig. 5 for grasp and place; 003 sec IV):

| behaviour | steps |
|---|---|
| Grasp_On_Table | (context: Coarse, zenither sweep, classifier) Medium, Fine, grasp scan, grasp feature, grasp, back away, carry view |
| Grasp_On_Floor | (context: Coarse, Fine: the object within t) grasp scan, grasp feature, grasp, back away, carry view |
| Follow_Laserpoint | follow (the front of the robot just reaches the point) |
| Reachout_And_Touch | (context: Coarse, sweep, classifier) align to the wall, touch, stow |
| Deliver_To_Person | (context: face near the click) approach the person, deliver, stow |
| Deliver_To_Table | (context: fold the arm if it is out, Coarse, sweep, classifier) Medium, Fine (place), place scan, place feature, place |

With an empty gripper and the arm left out of its driving pose (an arm action stopped part-way:
the estop, a restarted manipulation, a failed grasp), the run first folds the arm (stow), because
every Free_To_Grasp branch moves the base next.

The two-step rule (002 sec 4.2): a click farther than 1.0 m -> drive toward it to 1.0 m short,
facing it (not in the papers: a floor click 30 deg off the forward axis), fold the arm and move
the carriage if the folded arm hides the click from the head's cameras, ask for a second click,
decide on the second click.
"""

from __future__ import annotations

import asyncio
import math
import time
from typing import TYPE_CHECKING, Any, Awaitable, Callable

import numpy as np

from schemas.click import Click, ClickRequest
from schemas.executive import StepRecord
from schemas.interface import FaceNearRequest
from schemas.manipulation import CarryGoal, DeliverGoal, GraspGoal, PlaceGoal, StowGoal, TouchGoal
from schemas.navigation import (
    AlignWallGoal, Approach2008Goal, ApproachPersonGoal, BackAwayGoal, CoarseGoal, DockGoal, DriveGoal, FineGoal,
    FollowGoal, MediumGoal,
)
from schemas.perception import FeatureRequest, ScanGoal
from schemas.specs import (
    INTERFACE_FACE_NEAR, MANIP_CARRY, MANIP_DELIVER, MANIP_GRASP, MANIP_PLACE, MANIP_STOW, MANIP_TOUCH, NAV_ALIGN_WALL,
    NAV_APPROACH_2008, NAV_APPROACH_PERSON, NAV_BACK_AWAY, NAV_COARSE, NAV_DOCK, NAV_DRIVE_TO, NAV_FINE, NAV_FOLLOW,
    NAV_MEDIUM, PERCEPTION_FEATURES, PERCEPTION_SCAN,
)

from services.common.bus import QueryError, StaleInput
from services.common.frames import base_to_odom, odom_to_base
from services.executive.config import carry_view_points
from services.executive.grasp_choice import choose_grasp
from services.executive.selection import Context, Decision, decide, on_floor

if TYPE_CHECKING:
    from services.executive.service import ExecutiveService


class BehaviourFailed(Exception):
    """A step did not reach its post-condition: ``reason`` is for the user, ``detail`` for logs."""

    def __init__(self, reason: str, detail: str = "", outcome: str = "failed", child_outcome: str = ""):
        super().__init__(reason)
        self.reason, self.detail, self.outcome = reason, detail, outcome
        self.child_outcome = child_outcome  # the failed child action's own outcome ("blocked", "collision", ...)


# the words a user reads for each way a step can end
_WHY = {
    "blocked": "something is in the way",
    "stale_input": "a sensor I need stopped reporting",
    "timeout": "it took too long",
    "perception_failed": "I could not make sense of the scan",
    "refused": "it was not possible",
    "collision": "the arm felt an unexpected collision and stopped",
    "estop": "the emergency stop is engaged",
}


def _user_reason(what: str, envelope: Any) -> str:
    res = getattr(envelope, "result", None)
    outcome = getattr(res, "outcome", "") if res is not None else ""
    base = _WHY.get(outcome, "")
    detail = (getattr(res, "reason", "") if res is not None else "") or getattr(envelope, "reason", "") or envelope.state
    if base:
        return f"I could not {what}: {base} ({detail})"
    return f"I could not {what} ({detail})"


class ClickRun:
    """One click, from its first context step to the end of its behaviour."""

    def __init__(self, svc: "ExecutiveService", click: Click, robot_state: str):
        self.svc = svc
        self.click = click
        self.first_click = click  # the run's identity (its outcome's click_id), whatever clicks follow
        self.robot_state = robot_state
        self.behaviour = ""
        self.steps: list[StepRecord] = []
        self.t0 = svc.now()
        self.face_m: tuple[float, float, float] | None = None
        self.surface_height_m: float | None = None
        self.second_click = False
        pose = svc.odom_pose()
        self.click_odom = base_to_odom(click.point_m, pose)

    # -- bookkeeping -------------------------------------------------------------------------------
    def click_base(self) -> tuple[float, float, float]:
        """The click in ``base`` now (tracked by odometry)."""
        return tuple(float(v) for v in odom_to_base(self.click_odom, self.svc.odom_pose()))

    def click_odom_t(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in self.click_odom)

    async def step(self, name: str, progress: float, aw: Awaitable[Any], detail: str = "") -> Any:
        rec = StepRecord(name=name, started_s=self.svc.now(), detail=detail)
        self.steps.append(rec)
        self.svc.set_step(name, progress, detail)
        try:
            out = await aw
        except BehaviourFailed as exc:
            rec.ended_s, rec.outcome, rec.detail = self.svc.now(), "failed", exc.reason
            raise
        except asyncio.CancelledError:
            rec.ended_s, rec.outcome = self.svc.now(), "cancelled"
            raise
        except Exception as exc:  # noqa: BLE001 - a software fault is reported as such
            rec.ended_s, rec.outcome, rec.detail = self.svc.now(), "error", f"{type(exc).__name__}: {exc}"
            raise BehaviourFailed(f"something went wrong in my software during '{name}' ({type(exc).__name__})",
                                  repr(exc)) from exc
        rec.ended_s, rec.outcome = self.svc.now(), rec.outcome or "done"
        return out

    async def action(self, spec: Any, goal: Any, timeout_s: float, what: str) -> Any:
        """Run one child action; its result if it succeeded, else `BehaviourFailed`."""
        client = self.svc.client(spec)
        if not client.server_alive:
            raise BehaviourFailed(f"I could not {what}: the {spec.service} service is not running")
        handle = await client.send(goal, timeout_s)
        self.svc.adopt(handle)
        env = await handle.result()
        if env.state == "rejected" and "unknown action" in (env.reason or ""):
            raise BehaviourFailed(f"I could not {what}: {spec.title} is not available", env.reason)
        if env.state != "succeeded" or env.result is None:
            raise BehaviourFailed(_user_reason(what, env), f"{spec.title}: {env.state}: {env.reason}",
                                  outcome="cancelled" if env.state == "cancelled" else "failed",
                                  child_outcome=str(getattr(env.result, "outcome", "") or ""))
        outcome = getattr(env.result, "outcome", "reached")
        if outcome not in ("reached", "succeeded", "obstacle", "second_click"):
            raise BehaviourFailed(_user_reason(what, env), f"{spec.title}: {outcome}: {getattr(env.result, 'reason', '')}",
                                  child_outcome=str(outcome))
        return env.result

    async def ask(self, spec: Any, req: Any, what: str) -> Any:
        try:
            return await self.svc.bus.ask(spec, req, timeout=self.svc.config.timeouts.query_s)
        except QueryError as exc:
            raise BehaviourFailed(f"I could not {what} ({exc.reason})", str(exc)) from None

    async def stow(self, step: str, progress: float, what: str, goal: StowGoal | None = None) -> Any:
        """Manipulation's stow (the arm into its driving pose) as a step of this run."""
        return await self.step(step, progress, self.action(MANIP_STOW, goal or StowGoal(), self.svc.config.timeouts.stow_s,
                                                           what))

    async def scan(self, preset: str, carriage_m: float, what: str) -> Any:
        rd = self.svc.robot
        carriage = min(max(carriage_m, rd.zenither.min_height_m), rd.zenither.max_height_m)
        cb = self.click_base()
        # the grasp scan's tilt sweep centred on the click: from where Fine Navigation stops, the
        # object lies 57-61 deg below the laser, past the preset's 0-60 deg (its near half unseen)
        tilt = rd.scan_tilt_centre_deg(carriage, cb) if preset == "grasp" else None
        goal = ScanGoal(preset=preset, carriage_height_m=carriage if preset != "zenither_sweep" else None,
                        azimuth_rad=float(np.clip(math.atan2(cb[1], cb[0]), -2.3, 2.3)), tilt_center_deg=tilt)
        return await self.action(PERCEPTION_SCAN, goal, self.svc.config.timeouts.scan_s, what)

    # -- the cascade ---------------------------------------------------------------------------------
    async def choose(self) -> str:
        """Gather context until the cascade names a behaviour (or refuses: `BehaviourFailed`)."""
        cfg = self.svc.selection
        if self.robot_state == "Free_To_Grasp" and self.svc.arm_out():
            # every Free_To_Grasp branch moves the base next (Coarse, the two-step drive, follow):
            # never with the arm left out where a stopped action left it (the estop, a restart)
            await self.stow("fold the arm first", 0.02, "fold the arm before I move")
        ctx = Context(robot_state=self.robot_state, click_base_m=self.click_base(), second_click=self.second_click)
        for _ in range(8):  # each need is asked at most once per click (two clicks at most)
            ctx = ctx.with_(click_base_m=self.click_base(), second_click=self.second_click)
            d: Decision = decide(ctx, cfg)
            self.svc.log.info("click %s: %s %s (%s)", self.click.id, d.kind, d.behaviour or d.need, d.reason)
            if d.kind == "refuse":
                raise BehaviourFailed(d.reason, outcome="refused")
            if d.kind == "behaviour":
                return d.behaviour
            if d.need == "two_step":
                await self.two_step()
                ctx = Context(robot_state=self.robot_state, click_base_m=self.click_base(), second_click=True,
                              face_near=ctx.face_near)
            elif d.need == "face":
                ctx = ctx.with_(face_near=await self.step("look for a face near the click", 0.05, self.face_near()))
            elif d.need == "objects":
                ctx = ctx.with_(object_distance_m=await self.step("look for an object near the click", 0.1,
                                                                  self.object_near()))
            elif d.need == "classify":
                ctx = ctx.with_(surface=await self.step("table or wall?", 0.1, self.classify()))
            else:  # pragma: no cover - decide() names only these
                raise BehaviourFailed(f"internal: unknown need {d.need}")
        raise BehaviourFailed("I could not decide what to do with the point you selected")

    async def stow_keeping(self, step: str, progress: float, what: str, goal: StowGoal | None = None) -> None:
        """`stow`; holding an object before it, the object must still be held after."""
        holding = self.robot_state == "Object_In_Gripper"
        await self.stow(step, progress, what, goal)
        if holding and not await self.svc.confirm_robot_state("Object_In_Gripper"):
            raise BehaviourFailed("I dropped the object while folding my arm")

    async def fold_with_object(self, progress: float) -> None:
        """Holding an object with the arm out (where the grasp left it: lifted over the table, then
        backed away), fold the arm with the object; the object must still be held after."""
        if self.robot_state == "Object_In_Gripper" and self.svc.arm_out():
            await self.stow_keeping("fold the arm", progress, "fold the arm with the object")

    async def view_pose(self, progress: float) -> None:
        """Before the second click's request (not in the papers): fold the arm and move the carriage
        so the folded arm, and what it holds, is out of the omni and stereo cameras' line of sight
        to the click (manipulation's stow with ``keep_in_view_m``). Navigation drives with the
        carriage at its screen height (0.9 m), where the folded arm stands in the line from the
        omni camera to a point 1.0 m ahead; held out where the grasp left it, the arm and the object
        hide a low table's top. ``second_click_view = "as_is"``: only fold a held object's arm
        (session 7's behaviour, for comparison)."""
        if self.svc.config.second_click_view == "as_is":
            await self.fold_with_object(progress)
            return
        await self.stow_keeping("keep the point in view", progress, "move my arm out of my cameras' view",
                                StowGoal(keep_in_view_m=self.click_base()))

    async def two_step(self) -> None:
        """002 sec 4.2: drive toward the click until 1.0 m from it, ask for a second click. After
        the drive, before the request, the arm is folded and the carriage moved if the folded arm
        hides the click from the head's cameras (`view_pose`). A floor click (below
        ``floor_height_m``) is the exception: the robot stops with it `second_click_bearing_deg`
        off its forward axis (the paper does not say where it faces), because the carriage would
        have to go so low (0.27 m) that the folded arm stands in the seated user's laser path
        (clickable drive trials 5 and 12 at c71c366: the spot on the arm, 83-85 cm from the aim);
        turned for every click (46799c9), the wall points suffered (touch 10/15: the spot
        blocked, a click outside the sweep). Not before the drive: folded, a held object stands in
        the safety screen's laser plane in front of the base, and the screen stops the drive
        ("obstacle 0.00 m ahead")."""
        stop_m = self.svc.selection.two_step_distance_m
        cb = self.click_base()
        d = math.hypot(cb[0], cb[1])
        if self.svc.config.pipeline == "2008":
            res = await self.step("approach (potential field)", 0.05,
                                  self.action(NAV_APPROACH_2008, Approach2008Goal(click_m=self.click_odom_t(), frame="odom"),
                                              self.svc.config.timeouts.navigation_s, "drive toward the point"))
            del res
        else:
            frac = max(0.0, (d - stop_m) / d)
            goal_b = (cb[0] * frac, cb[1] * frac)
            pose = self.svc.odom_pose()
            g = base_to_odom((goal_b[0], goal_b[1], 0.0), pose)
            # a floor click: stop with it off the forward axis, on the side it lies now (the shorter turn)
            side = 1.0 if cb[1] >= 0.0 else -1.0
            off = math.radians(self.svc.config.second_click_bearing_deg) * side if on_floor(cb, self.svc.selection) else 0.0
            heading = math.atan2(self.click_odom[1] - g[1], self.click_odom[0] - g[0]) - off
            await self.step("drive toward the point", 0.05,
                            self.action(NAV_DRIVE_TO, DriveGoal(x_m=float(g[0]), y_m=float(g[1]), theta_rad=heading, frame="odom"),
                                        self.svc.config.timeouts.navigation_s, "drive toward the point"))
        await self.view_pose(0.08)
        second = await self.step("wait for a second click", 0.1, self.second_click_wait())
        self.click = second
        self.click_odom = base_to_odom(second.point_m, self.svc.odom_pose())
        self.second_click = True

    async def second_click_wait(self) -> Click:
        req = ClickRequest(reason="I am closer now: please point at it again", previous_click_id=self.click.id,
                           timeout_s=self.svc.config.timeouts.second_click_s)
        return await self.svc.request_click(req)

    async def face_near(self) -> bool:
        radius = self.svc.config.selection.face_radius_t_f_m
        rep = await self.ask(INTERFACE_FACE_NEAR, FaceNearRequest(point_m=self.click_base(), radius_m=radius),
                             "look for a face near the click")
        if rep.found and rep.face_m is not None:
            self.face_m = tuple(float(v) for v in base_to_odom(rep.face_m, self.svc.odom_pose()))
        return bool(rep.found)

    async def coarse(self, progress: float) -> Any:
        return await self.step("Coarse Navigation", progress,
                               self.action(NAV_COARSE, CoarseGoal(click_m=self.click_odom_t(), frame="odom"),
                                           self.svc.config.timeouts.navigation_s, "get closer to the point"))

    async def object_near(self) -> float:
        """Floor clicks (003 sec IV-A: "If there is an object in close vicinity of the click"):
        Coarse Navigation, then Fine Navigation's grasp scan finds the object closest to the
        click; its distance from the click decides (radius t)."""
        await self.coarse(0.1)
        fine = await self.step("Fine Navigation", 0.2,
                               self.action(NAV_FINE, FineGoal(click_m=self.click_odom_t(), frame="odom", surface_height_m=0.0),
                                           self.svc.config.timeouts.navigation_s, "get close to the object"))
        self.surface_height_m = 0.0
        if not fine.used_object:
            return math.inf
        t = np.asarray(fine.target_odom_m, float)
        return float(np.hypot(*(t - self.click_odom[:2])))

    async def classify(self) -> str:
        """003 sec IV-A: go closer, then the table-vs-wall classifier on a zenither sweep. Holding
        an object, the arm is folded first: the sweep moves the laser with the carriage, and an arm
        held out puts the object in the laser's plane at every height (the classifier then saw a
        'wall' in front of a table)."""
        await self.fold_with_object(0.05)
        await self.coarse(0.1)
        sweep = await self.step("zenither sweep", 0.15, self.scan("zenither_sweep", 0.0, "scan the surface"))
        rep = await self.ask(PERCEPTION_FEATURES["classify"], FeatureRequest(click_m=self.click_base(), scan_id=sweep.scan_id),
                             "tell whether you pointed at a table or a wall")
        return rep.surface

    # -- the behaviours ------------------------------------------------------------------------------
    async def run_behaviour(self, name: str) -> None:
        self.behaviour = name
        self.svc.set_behaviour(name)
        await getattr(self, name.lower())()

    async def _medium_fine(self, place: bool) -> None:
        if self.svc.config.pipeline == "2008" and not place:
            # 002 sec 4.5: dock to the table edge (zenither sweep h1*, h2*; drive until 12 cm)
            await self.step("dock to the edge", 0.4,
                            self.action(NAV_DOCK, DockGoal(click_m=self.click_odom_t(), frame="odom"),
                                        self.svc.config.timeouts.navigation_s, "dock to the table"))
            return
        med = await self.step("Medium Navigation", 0.3,
                              self.action(NAV_MEDIUM, MediumGoal(click_m=self.click_odom_t(), frame="odom"),
                                          self.svc.config.timeouts.navigation_s, "approach the edge of the surface"))
        self.surface_height_m = float(med.surface_height_m) if med.surface_height_m else float(self.click_odom[2])
        fine = await self.step("Fine Navigation", 0.45,
                        self.action(NAV_FINE, FineGoal(click_m=self.click_odom_t(), frame="odom",
                                                       surface_height_m=self.surface_height_m, place=place),
                                    self.svc.config.timeouts.navigation_s, "get close to the object" if not place
                                    else "get close to where you pointed"))
        if getattr(fine, "surface_height_m", None):  # Fine's grasp scan is authoritative (navigation README)
            self.surface_height_m = float(fine.surface_height_m)

    async def _grasp_here(self) -> None:
        """001 sec 4.4: the grasp scan from where Fine Navigation stopped (the base does not move
        from here until the grasp ends), the grasp feature, the grasp."""
        surface = self.surface_height_m if self.surface_height_m is not None else float(self.click_odom[2])
        scan = await self.step("grasp scan", 0.6, self.scan("grasp", surface + 0.2, "scan the object"))
        click = self.click_base()
        req = FeatureRequest(click_m=click, scan_id=scan.scan_id)
        g = await self.ask(PERCEPTION_FEATURES["grasp"], req, "find a way to grasp the object")
        method = "eye_in_hand_2008" if self.svc.config.pipeline == "2008" else "overhead_2009"
        choice = choose_grasp(g, click, method, self.svc.config.unsegmented_grasp)
        if choice.goal is None:
            raise BehaviourFailed(f"I could not find an object near the point you selected that I can grasp ({choice.reason})")
        if choice.fallback:
            self.svc.log.info("click %s: %s", self.click.id, choice.reason)
        res = await self.step("grasp", 0.75,
                              self.action(MANIP_GRASP, choice.goal, self.svc.config.timeouts.grasp_s, "grasp the object"))
        if not res.holding or not await self.svc.confirm_robot_state("Object_In_Gripper"):
            raise BehaviourFailed("I tried to grasp the object but I am not holding it", res.reason)
        if self.svc.config.back_away_after_grasp:
            try:
                await self.step("back away and turn", 0.9,
                                self.action(NAV_BACK_AWAY, BackAwayGoal(), self.svc.config.timeouts.navigation_s,
                                            "back away from the surface"))
            except BehaviourFailed as exc:
                # the safety screen stopped the back-away (something inside the turning circle): the
                # robot stands, stopped, holding the object — the grasp is done, and the user's next
                # click (a place, a delivery) drives from here. The step stays in the record as
                # failed; the carry view is skipped (the floor ahead of the arm is not known free).
                if exc.child_outcome != "blocked" or not await self.svc.confirm_robot_state("Object_In_Gripper"):
                    raise
                self.svc.log.warning("click %s: the grasp is done but %s; holding the object here",
                                     self.click.id, exc.reason)
                return
            if self.svc.config.carry_view == "clear":
                await self.carry_view(0.95)

    async def carry_view(self, progress: float) -> None:
        """After the grasp and the back-away (not in the papers): the robot holds the object out in
        front, lifted above the surface it came from, and raised with the carriage to navigation's
        screen height by the back-away; there it hides the floor and table tops straight ahead from
        the head's cameras, where the seated user points next (clickable deliver at 7b2848f: 3 of
        15 delivery clicks never seen, the button at the user's feet behind the arm). Manipulation's
        carry moves the carriage, the arm as it is, to where the fewest of the carry_view points are
        hidden; after the back-away there is free floor in front of the arm (it turned away from
        the surface). Only after a back-away: over the table, lowering would press the object into
        it."""
        c = self.svc.config
        pts = carry_view_points(c.carry_view_distances_m, c.carry_view_bearings_deg, c.carry_view_heights_m)
        await self.step("keep the floor ahead in view", progress,
                        self.action(MANIP_CARRY, CarryGoal(keep_in_view_m=pts), c.timeouts.stow_s,
                                    "move the object out of my cameras' view"))

    async def grasp_on_table(self) -> None:
        await self._medium_fine(place=False)
        await self._grasp_here()

    async def grasp_on_floor(self) -> None:
        # object_near() ran Coarse and Fine Navigation: the object is in the workspace now
        self.surface_height_m = 0.0
        await self._grasp_here()

    async def follow_laserpoint(self) -> None:
        await self.step("drive to the point", 0.5,
                        self.action(NAV_FOLLOW, FollowGoal(point_m=self.click_odom_t(), frame="odom"),
                                    self.svc.config.timeouts.navigation_s, "drive to the point"))

    async def reachout_and_touch(self) -> None:
        aligned = await self.step("face the wall", 0.4,
                                  self.action(NAV_ALIGN_WALL, AlignWallGoal(click_m=self.click_odom_t(), frame="odom"),
                                              self.svc.config.timeouts.navigation_s, "line up with the wall"))
        normal = tuple(getattr(aligned, "wall_normal_base_xy", None) or (-1.0, 0.0))
        await self.step("touch", 0.7,
                        self.action(MANIP_TOUCH, TouchGoal(point_m=self.click_base(), normal_xy=normal),
                                    self.svc.config.timeouts.touch_s, "touch the point"))
        await self.stow("stow the arm", 0.95, "fold the arm")

    async def deliver_to_person(self) -> None:
        if self.face_m is None:
            raise BehaviourFailed("I lost track of the person's face")
        face_b = odom_to_base(self.face_m, self.svc.odom_pose())
        await self.step("approach the person", 0.4,
                        self.action(NAV_APPROACH_PERSON, ApproachPersonGoal(face_m=self.face_m, frame="odom"),
                                    self.svc.config.timeouts.navigation_s, "drive to the person"))
        face_b = odom_to_base(self.face_m, self.svc.odom_pose())
        target = (float(face_b[0]), float(face_b[1]), float(face_b[2]) - self.svc.config.deliver_below_face_m)
        await self.step("hand over", 0.7,
                        self.action(MANIP_DELIVER, DeliverGoal(target_m=target,
                                                               release_after_s=self.svc.config.deliver_release_after_s),
                                    self.svc.config.timeouts.deliver_s, "hand the object over"))
        if not await self.svc.confirm_robot_state("Free_To_Grasp"):
            raise BehaviourFailed("I held the object out but it was not taken: I am still holding it")
        await self.stow("stow the arm", 0.95, "fold the arm")

    async def deliver_to_table(self) -> None:
        await self._medium_fine(place=True)
        surface = self.surface_height_m if self.surface_height_m is not None else float(self.click_odom[2])
        scan = await self.step("place scan", 0.6, self.scan("grasp", surface + 0.2, "scan the table"))
        p = await self.ask(PERCEPTION_FEATURES["place"], FeatureRequest(click_m=self.click_base(), scan_id=scan.scan_id),
                           "find a place on the table")
        if not p.ok:
            raise BehaviourFailed(f"I cannot put it there: {p.reason or 'the spot is not a clear flat surface'}")
        res = await self.step("place", 0.8,
                              self.action(MANIP_PLACE, PlaceGoal(place_m=(p.target_xy_m[0], p.target_xy_m[1], p.surface_height_m),
                                                                 surface_height_m=p.surface_height_m),
                                          self.svc.config.timeouts.place_s, "put the object down"))
        if res.holding or not await self.svc.confirm_robot_state("Free_To_Grasp"):
            raise BehaviourFailed("I could not put the object down: I am still holding it", res.reason)

