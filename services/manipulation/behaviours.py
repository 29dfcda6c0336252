"""The manipulation behaviours as action handlers: the overhead grasp (001 sec 4.4.1, the pure
machine in `grasp.py`), placing (001 sec 4.5), stowing, delivering to a person (003 sec IV-B,
002 sec 4.5) and reaching out to touch (003 sec IV-A). Each takes the leases it needs for its
duration (`arm.ArmSession`), runs the collision monitor in every motion (001 sec 4.6.3) and ends
with a result that names the step that ended it and the finger readings."""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from schemas.manipulation import (
    CarryGoal, CarryResult, DeliverGoal, DeliverResult, GraspGoal, GraspResult, ManipFeedback, PlaceGoal, PlaceResult, StowGoal, StowResult,
    TouchGoal, TouchResult,
)
from schemas.perception import HandSegmentRequest
from schemas.specs import PERCEPTION_HAND_SEGMENT
from services.common.actions import ActionFailed, GoalContext
from services.common.kinematics import fk_tcp_in_arm_base, hand_yaw_rad
from services.manipulation.arm import (
    Abort, ArmSession, Snapshot, finger_yaw_of, is_overhead, trapezoid,
)
from services.manipulation.grasp import (OverheadGrasp, Readings, finger_window, gripper_xy_for_place,
                                         held_offset_in_fingers, settled_finger_reference, swing_margins,
                                         vertical_excess_n)
from services.manipulation.kinematics import (
    OutsideWorkspace, carriage_for_surface, fingertips_in_base, plan_overhead, roll_near, solve_camera_over, solve_overhead, tips_z_in_base,
    workspace_check,
)
from services.manipulation.touch import TouchContact, TouchHold, joint_path_lead_m, plan_touch
from services.manipulation.view import carry_carriage_m, clear_view_carriage_m, folded_occluders, view_cameras_m

if TYPE_CHECKING:
    from services.manipulation.service import ManipulationService


def _norms(s: Snapshot) -> tuple[float, float]:
    return float(np.linalg.norm(s.left_f)), float(np.linalg.norm(s.right_f))


class Behaviours:
    def __init__(self, svc: "ManipulationService"):
        self.svc = svc
        self.cfg = svc.config
        self.rd = svc.robot

    # -- common -------------------------------------------------------------------------------------
    def _fb(self, ctx: GoalContext, step: str, text: str, s: Snapshot | None = None) -> None:
        s = s or self._try_snapshot()
        lf, rf = _norms(s) if s is not None else (0.0, 0.0)
        ctx.feedback(ManipFeedback(header=self.svc.header("base"), step=step, text=text, left_force_n=lf,
                                   right_force_n=rf, aperture_m=s.aperture_m if s else 0.0,
                                   carriage_m=s.carriage_m if s else 0.0))
        self.svc.log.info("%s: %s", step, text)

    def _try_snapshot(self) -> Snapshot | None:
        try:
            return self.svc.io.snapshot()
        except Abort:
            return None

    def _fail(self, result_cls, outcome: str, reason: str, step: str, **extra):
        s = self._try_snapshot()
        lf, rf = _norms(s) if s is not None else (0.0, 0.0)
        held = self.svc.holding()
        res = result_cls(header=self.svc.header("base"), outcome=outcome, reason=reason, step=step, left_force_n=lf,
                         right_force_n=rf, aperture_m=s.aperture_m if s else 0.0, holding=held, **extra)
        raise ActionFailed(f"{outcome}: {reason}", res)

    def _refuse(self, result_cls, reason: str, **extra):
        self._fail(result_cls, "refused", reason, "check_goal", **extra)

    def _preflight(self, result_cls, action: str) -> None:
        """Refusals that need no motion: estop, a stale sensor, another action running."""
        if self.svc.io.estopped():
            self._fail(result_cls, "estop", self.svc.io.estop_reason(), "check_goal")
        try:
            self.svc.io.snapshot()
        except Abort as exc:
            self._fail(result_cls, "stale_input", f"refused: {exc.reason}", "check_goal")
        if self.svc.busy:
            self._refuse(result_cls, f"the arm is busy with {self.svc.busy}")

    async def _session(self, action: str, actuators: list[str]) -> ArmSession:
        return ArmSession(self.svc.io, self.svc.name, actuators, self.svc.make_monitor(), self.svc.publish_monitor_event,
                          lambda: self.svc.header())

    # -- grasp (001 sec 4.4.1) ---------------------------------------------------------------------
    async def grasp(self, goal: GraspGoal, ctx: GoalContext[ManipFeedback]) -> GraspResult:
        cfg, rd = self.cfg, self.rd
        self._preflight(GraspResult, "grasp")
        if self.svc.holding():
            self._refuse(GraspResult, "the gripper is holding something already (finger forces "
                                      f"{self.svc.gripper_verdict().reason}); place or deliver it first")
        ws, g = cfg.workspace, cfg.grasp
        try:
            plan = plan_overhead(goal.grasp_m[:2], goal.finger_yaw_rad, goal.surface_height_m, rd,
                                 radius_min_m=ws.radius_min_m, radius_max_m=ws.radius_max_m,
                                 half_angle_deg=ws.half_angle_deg, laser_above_m=ws.laser_above_surface_m,
                                 start_above_m=g.start_above_surface_m, bottom_below_m=g.descend_below_surface_m)
        except OutsideWorkspace as exc:
            self._refuse(GraspResult, exc.reason)
        if goal.object_height_m is not None and goal.object_height_m > ws.max_object_height_m:
            self._refuse(GraspResult, f"the object is {100 * goal.object_height_m:.0f} cm tall; the overhead grasp assumes "
                                      f"objects lower than {100 * ws.max_object_height_m:.0f} cm (001 sec 4.4.1)")
        eye = goal.method == "eye_in_hand_2008"
        look = None
        if eye:
            e = cfg.eye_in_hand
            try:
                look = solve_camera_over(plan.xy_m, plan.surface_m + e.camera_above_surface_m, plan.finger_yaw_rad,
                                         plan.carriage_m, rd)
            except OutsideWorkspace as exc:
                self._refuse(GraspResult, f"the eye-in-hand view (002 sec 4.4.1): {exc.reason}")
        t0 = self.svc.now()
        self.svc.held_offset_fingers_m = None
        with self.svc.running("grasp"):
            sess = await self._session("grasp", ["zenither", "arm", "gripper"])
            step = "approach"
            try:
                async with sess:
                    self.svc.session = sess
                    sess.gripper_to(rd.gripper.max_aperture_m, g.close_effort_n)
                    await self._clear_above(sess, "approach")
                    if eye:
                        xy, yaw, gcfg = await self._eye_in_hand_view(goal, ctx, sess, plan, look)
                    else:
                        xy, yaw, gcfg = plan.xy_m, plan.finger_yaw_rad, g
                        self._fb(ctx, "approach", f"carriage to {plan.carriage_m:.3f} m, gripper above "
                                                  f"({plan.xy_m[0]:.3f}, {plan.xy_m[1]:.3f}) at {100 * plan.radius_m:.0f} "
                                                  f"cm, {plan.bearing_deg:+.0f} deg")
                        await sess.carriage_to(plan.carriage_m, "approach")
                        start = solve_overhead(xy, plan.surface_m + g.start_above_surface_m, yaw,
                                               self.svc.io.snapshot().carriage_m, rd)
                        await sess.move_joints(start.q_rad, "approach")
                    step = "descend"
                    machine, xy = await self._run_grasp_machine(sess, ctx, xy, yaw, plan.surface_m, gcfg)
                    o = machine.outcome
                    sess.watch = False
                    res = GraspResult(header=self.svc.header("base"), outcome=o.outcome, reason=o.reason, step=o.step,
                                      left_force_n=o.left_n, right_force_n=o.right_n, aperture_m=o.aperture_m,
                                      holding=o.outcome == "succeeded", lifted_m=o.lifted_m,
                                      grasped_m=(float(xy[0]), float(xy[1]), float(plan.surface_m)),
                                      finger_yaw_used_rad=float(yaw))
                    self.svc.log.info("grasp (%s) %s in %.1f s (robot): %s, descent ended by %s", goal.method, o.outcome,
                                      self.svc.now() - t0, o.reason, machine.contact)
                    if o.outcome != "succeeded":
                        sess.gripper_to(rd.gripper.max_aperture_m, g.close_effort_n)  # nothing held: open
                        raise ActionFailed(f"failed: {o.reason}", res)
                    # a raised-point grasp holds the object off its centre on purpose; a centroid grasp's point
                    # is perception's best estimate of the centre itself (shifting by the segmented points'
                    # mean moved the full bench's centroid-grasped objects 0.8 -> 1.4 cm p50 from their goals)
                    if goal.object_centre_m is not None and goal.rule == "raised_point":   # in the hand's frame as it closed
                        hand = hand_yaw_rad(self.svc.io.snapshot().q_rad)
                        self.svc.held_offset_fingers_m = held_offset_in_fingers(goal.object_centre_m, xy, hand)
                        self.svc.log.info("held: the object's centre %s from the grasp point %s (base), the hand at %.0f deg: "
                                          "%s in the hand", np.round(goal.object_centre_m[:2], 3).tolist(),
                                          np.round(np.asarray(xy)[:2], 3).tolist(), math.degrees(hand),
                                          np.round(self.svc.held_offset_fingers_m, 3).tolist())
                    return res
            except Abort as exc:
                self._fail(GraspResult, exc.outcome, exc.reason, exc.step or step)
            finally:
                self.svc.session = None

    async def _run_grasp_machine(self, sess: ArmSession, ctx: GoalContext, xy, yaw: float, surface_m: float,
                                 gcfg) -> tuple[OverheadGrasp, np.ndarray]:
        """The grasp machine (`grasp.py`) from where the gripper is, at rest above ``xy``: descend,
        (recentre,) close (and raise), lift, check; readings in at the control rate, set-points out.
        Returns the machine and where the fingertips went down (``xy`` moved by its recentres)."""
        rd = self.rd
        s = await sess.wait(0.3, "approach")  # at rest: the machine's tare
        machine = OverheadGrasp(gcfg, surface_m, rd.gripper.max_aperture_m, self.cfg.motion.rate_hz)
        # the left finger's side (the TCP's +y, the closing axis) in base, for the machine's sideways
        # set-point (a recentre); the wrist roll kept continuous when the shifted point turns the arm
        xy = np.asarray(xy, dtype=float)
        left = fk_tcp_in_arm_base(s.q_rad, rd.arm)[:3, 1][:2]
        left = left / max(float(np.linalg.norm(left)), 1e-9)
        q_prev = np.asarray(s.q_rad, dtype=float)
        sess.start_motion(True)
        seen = 0
        while machine.outcome is None:
            r = Readings(s.t_s, float(s.tips_m(rd)[2]), s.aperture_m, s.aperture_vel_mps, s.left_f, s.right_f,
                         s.palm_ir, self._plate_fz(sess, s))
            sp = machine.step(r)
            if self.svc.trace is not None:  # ELLE_MANIP_TRACE=file: t, phase, tips z, aperture, plate fz, |left|, |right|,
                # left x, right x, palm IR, the encoders' tips x y, the set-point's x y (base), the 5 joints
                self.svc.trace.append((r.t_s, machine.phase, r.tips_z_m, r.aperture_m, r.plate_fz_n,
                                       float(np.linalg.norm(r.left_f)), float(np.linalg.norm(r.right_f)),
                                       float(r.left_f[0]), float(r.right_f[0]), r.palm_ir,
                                       *(float(v) for v in s.tips_m(rd)[:2]), *(float(v) for v in xy + sp.shift_m * left),
                                       *(float(v) for v in s.q_rad)))
            for e in machine.events[seen:]:
                self._fb(ctx, e.step, e.text, s)
            seen = len(machine.events)
            step = machine.phase
            sess.expect(sp.expect_contact)
            try:
                pose = solve_overhead(xy + sp.shift_m * left, sp.tips_z_m, yaw, s.carriage_m, rd)
            except OutsideWorkspace as exc:
                raise Abort("failed", exc.reason, step) from None
            q = roll_near(pose.q_rad, q_prev, rd)
            q_prev = q
            sess.stream_to(q, turn_back=True)  # the descent's contact stop turns the set-point back
            sess.gripper_to(sp.aperture_m, sp.effort_n)
            if machine.outcome is not None:
                break
            s = await sess.tick(step)
        return machine, xy + machine.outcome.shift_m * left

    # -- the 2008 eye-in-hand grasp (002 sec 4.4) ----------------------------------------------------
    async def _eye_in_hand_view(self, goal: GraspGoal, ctx: GoalContext, sess: ArmSession, plan, look):
        """002 sec 4.4.1-4.4.2: the eye-in-hand camera 30 cm above the surface over the laser's point,
        the last link vertical; perception segments the frame (EM, two Gaussians) and gives the
        ellipse on the plane; the gripper then goes above the ellipse's centre with the fingers
        across its major axis (spanning the minimum cross-section). Returns (xy, finger yaw, the
        grasp machine's config with 002's values)."""
        cfg, rd, e = self.cfg, self.rd, self.cfg.eye_in_hand
        self._fb(ctx, "approach", f"carriage to {plan.carriage_m:.3f} m, the hand camera "
                                  f"{100 * e.camera_above_surface_m:.0f} cm above ({plan.xy_m[0]:.3f}, {plan.xy_m[1]:.3f}) "
                                  "(002 sec 4.4.1)")
        await sess.carriage_to(plan.carriage_m, "approach")
        await sess.move_joints(look.q_rad, "approach")
        s = await sess.wait(e.settle_s, "segment")
        top = plan.surface_m + ((goal.object_height_m or 0.0) if e.project_on_top else 0.0)
        # the gripper's opening goes with the request: perception masks the fingers out of the view
        req = HandSegmentRequest(plane_height_m=top, after_s=self.svc.now(), aperture_m=float(s.aperture_m))
        self._fb(ctx, "segment", "segmenting the eye-in-hand image (EM, two Gaussians, 002 sec 4.4.2)")
        try:
            rep = await self.svc.bus.ask(PERCEPTION_HAND_SEGMENT, req, timeout=e.segment_timeout_s)
        except Exception as exc:  # no perception, a timeout, a refusal: the grasp cannot see
            raise Abort("failed", f"perception's hand_segment did not answer: {exc}", "segment") from None
        if not rep.found or rep.center_m is None:
            raise Abort("failed", f"the visual segmentation found no object: {rep.reason} (002 sec 4.4.2)", "segment")
        xy = (float(rep.center_m[0]), float(rep.center_m[1]))
        shift = math.hypot(xy[0] - plan.xy_m[0], xy[1] - plan.xy_m[1])
        if shift > e.max_shift_m:
            raise Abort("failed", f"the segmented object is {100 * shift:.1f} cm from the laser's point (> "
                                  f"{100 * e.max_shift_m:.0f} cm, eye_in_hand.max_shift_m)", "segment")
        yaw = float((rep.major_axis_yaw_rad + math.pi / 2) % math.pi)  # the fingers close across the major axis
        ws, g = cfg.workspace, cfg.grasp
        s = await sess.fresh_snapshot("segment")  # a stale input here failed a pill's grasp (session 22's bench)
        tips_z = float(s.tips_m(rd)[2])
        try:
            workspace_check(xy, plan.carriage_m, rd, ws.radius_min_m, ws.radius_max_m, ws.half_angle_deg)
            above = solve_overhead(xy, tips_z, yaw, s.carriage_m, rd)
            solve_overhead(xy, plan.surface_m - g.descend_below_surface_m, yaw, s.carriage_m, rd)
        except OutsideWorkspace as exc:
            raise Abort("failed", f"the segmented object cannot be grasped: {exc.reason}", "segment") from None
        self._fb(ctx, "align", f"object at ({xy[0]:.3f}, {xy[1]:.3f}), {100 * shift:.1f} cm from the laser's point, "
                               f"major axis {math.degrees(rep.major_axis_yaw_rad):+.0f} deg ({rep.area_px} px): fingers at "
                               f"{math.degrees(yaw):.0f} deg (002 sec 4.4.2)")
        await sess.move_joints(above.q_rad, "align")
        gcfg = g.model_copy(update={"lift_m": e.lift_m, "max_raises": e.max_raises, "stop_force_n": e.stop_force_n,
                                    "detect_force_n": e.detect_force_n, "finger_contact_n": e.finger_contact_n})
        return xy, yaw, gcfg

    @staticmethod
    def _plate_fz(sess: ArmSession, s: Snapshot) -> float:
        """The force plate's vertical force for the descent's contact check: its deviation from
        the collision-free table when there is one (the motion's own forces are in the table),
        else the raw reading."""
        plate = sess.monitor.plate if sess.monitor is not None else None
        if plate is None:
            return float(s.plate[2])
        return float(plate.deviation(s.q_rad, s.plate)[2])

    async def _clear_above(self, sess: ArmSession, step: str) -> None:
        """Before a carriage move: an overhead arm is raised straight up to the top of its range
        above where it is (the fingertips 10 cm above the carriage), so moving sideways next does
        not sweep through what is below."""
        s = self.svc.io.snapshot()
        rd = self.rd
        tips = s.tips_m(rd)
        top = s.carriage_m + self.cfg.grasp.start_above_surface_m - self.cfg.workspace.laser_above_surface_m
        if tips[2] >= top - 0.01:
            return
        if not is_overhead(s.q_rad):
            return  # not an overhead pose (e.g. stowed): nothing below the gripper to clear
        try:
            yaw = finger_yaw_of(s.q_rad)
            solve_overhead(tips[:2], top, yaw, s.carriage_m, rd)
        except OutsideWorkspace:
            return
        await sess.line(tips[:2], top, yaw, self.cfg.grasp.lift_speed_mps * 2, step)

    # -- place (001 sec 4.5) -------------------------------------------------------------------------
    async def place(self, goal: PlaceGoal, ctx: GoalContext[ManipFeedback]) -> PlaceResult:
        cfg, rd, p = self.cfg, self.rd, self.cfg.place
        self._preflight(PlaceResult, "place")
        if not self.svc.holding():
            self._refuse(PlaceResult, f"the gripper holds nothing to place ({self.svc.gripper_verdict().reason})")
        ws = cfg.workspace
        s0 = self.svc.io.snapshot()
        yaw = finger_yaw_of(s0.q_rad)
        xy, centred = self._place_xy(goal, yaw)
        try:
            plan = plan_overhead(xy, yaw, goal.surface_height_m, rd,
                                 radius_min_m=ws.radius_min_m, radius_max_m=ws.radius_max_m,
                                 half_angle_deg=ws.half_angle_deg, laser_above_m=ws.laser_above_surface_m,
                                 start_above_m=cfg.grasp.start_above_surface_m, bottom_below_m=p.below_surface_m)
        except OutsideWorkspace as exc:
            self._refuse(PlaceResult, exc.reason)
        with self.svc.running("place"):
            sess = await self._session("place", ["zenither", "arm", "gripper"])
            step = "approach"
            try:
                async with sess:
                    self.svc.session = sess
                    self._fb(ctx, "approach", f"to ({plan.xy_m[0]:.3f}, {plan.xy_m[1]:.3f}) on the surface at "
                                              f"{goal.surface_height_m:.3f} m{centred}")
                    await self._clear_above(sess, "approach")
                    s = self.svc.io.snapshot()
                    top = s.carriage_m + cfg.grasp.start_above_surface_m - ws.laser_above_surface_m
                    above = solve_overhead(plan.xy_m, top, yaw, s.carriage_m, rd)
                    await sess.move_joints(above.q_rad, "approach")
                    await sess.carriage_to(plan.carriage_m, "approach")
                    s, f0, margins = await self._settled_fingers(sess, "approach")
                    z_fail = goal.surface_height_m - p.below_surface_m
                    beyond = "" if max(margins) == 0.0 else f" beyond the held object's swing ({margins[0]:.2f} / {margins[1]:.2f} N)"

                    def surface_felt(sn: Snapshot) -> str:
                        v = vertical_excess_n(sn.left_f, sn.right_f, f0, margins)
                        return f"a vertical finger force of {v:.2f} N{beyond} (> {p.vertical_force_n:.1f} N)" \
                            if v > p.vertical_force_n else ""

                    step = "lower"
                    self._fb(ctx, "lower", "lowering until a vertical finger force > "
                                           f"{p.vertical_force_n:.0f} N (001 sec 4.5)", s)
                    s, why = await sess.line(plan.xy_m, z_fail, yaw, p.lower_speed_mps, "lower", expect_contact=True,
                                             until=surface_felt)
                    if not why:
                        # below the surface estimate and no force: placement failure, keep the object
                        self._fb(ctx, "lower", "below the estimated surface with no force: placement failure", s)
                        await sess.line(plan.xy_m, top, yaw, p.lower_speed_mps * 2, "retreat")
                        self._fail(PlaceResult, "failed", f"the fingertips went {100 * p.below_surface_m:.0f} cm below the "
                                                          "estimated surface without a vertical force: placement failure, "
                                                          "the object stays in the gripper (001 sec 4.5)", "lower")
                    contact_z = float(s.tips_m(rd)[2])
                    step = "release"
                    self._fb(ctx, "release", f"surface felt ({why}) at {contact_z:.3f} m; releasing", s)
                    sess.expect(True)
                    sess.gripper_to(p.release_aperture_m, cfg.grasp.close_effort_n)
                    await sess.wait(p.release_s, "release")
                    step = "retreat"
                    s, _ = await sess.line(plan.xy_m, contact_z + p.retreat_m, yaw, p.lower_speed_mps * 2, "retreat",
                                           expect_contact=True)
                    lf, rf = _norms(s)
                    self.svc.held_offset_fingers_m = None
                    self._fb(ctx, "done", "placed", s)
                    return PlaceResult(header=self.svc.header("base"), outcome="succeeded", reason="placed", step="retreat",
                                       left_force_n=lf, right_force_n=rf, aperture_m=s.aperture_m, holding=False,
                                       contact_height_m=contact_z)
            except Abort as exc:
                self._fail(PlaceResult, exc.outcome, exc.reason, exc.step or step)
            finally:
                self.svc.session = None

    async def _settled_fingers(self, sess: ArmSession, step: str) -> tuple[Snapshot, tuple[np.ndarray, np.ndarray],
                                                                             tuple[float, float]]:
        """The arm at rest above the place: control ticks until the held object's finger forces
        settle (`grasp.settled_finger_reference`, `place.settle_*`); the reference of the lowering's
        2 N test (001 sec 4.5) and the swing margins (0, 0). When they do not settle within
        ``place.settle_timeout_s``: the window's medians, and each finger's swing about them
        (`grasp.swing_margins`), which the 2 N test then has to exceed (not in the paper: a rim-held
        bowl still swinging 6 N after a loaded machine's 1.9 s control ticks was released 18 cm
        above a table by 001's test on the swing, and fell off it)."""
        p = self.cfg.place
        n = max(3, int(round(p.settle_window_s * self.cfg.motion.rate_hz)))
        hist: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=n)
        t0 = self.svc.now()
        while True:
            s = await sess.tick(step)
            hist.append((s.left_f.copy(), s.right_f.copy()))
            ref = settled_finger_reference(hist, p.settle_band_n) if len(hist) == n else None
            waited = self.svc.now() - t0
            if ref is not None:
                if waited > p.settle_window_s + 0.5:
                    self.svc.log.info("place: the held object's finger forces settled after %.1f s (robot time)", waited)
                return s, ref, (0.0, 0.0)
            if waited > p.settle_timeout_s and len(hist) == n:
                left, right, ranges = finger_window(hist)
                margins = swing_margins(hist, left, right)
                self.svc.log.warning("place: the finger forces did not settle within %.1f N in %.1f s (vertical ranges "
                                     "%.2f / %.2f N): lowering with their median as the reference and %.1f N beyond "
                                     "their swing (%.2f / %.2f N) as the surface", p.settle_band_n, waited, *ranges,
                                     p.vertical_force_n, *margins)
                return s, (left, right), margins

    def _place_xy(self, goal: PlaceGoal, yaw: float) -> tuple[np.ndarray, str]:
        """Where the grasp point goes: above the goal (001 sec 4.5), or, with
        ``place.centre_held_object`` and the held offset known from the grasp, where the held
        object's centre lands on the goal; and a few words saying which."""
        goal_xy = np.asarray(goal.place_m[:2], float)
        off = self.svc.held_offset_fingers_m
        p = self.cfg.place
        d = float(np.hypot(*off)) if off is not None else 0.0
        if not p.centre_held_object or d < 1e-3:
            return goal_xy, ""
        if d > p.max_held_offset_m:
            return goal_xy, f" (the held offset {100 * d:.0f} cm is not trusted)"
        # the hand's direction at the place (the IK keeps the wrist roll within +-90 deg, so the hand
        # may turn half a turn from where it closed): solved at the point, twice
        carriage = carriage_for_surface(goal.surface_height_m, self.cfg.workspace.laser_above_surface_m, self.rd)
        top = goal.surface_height_m + self.cfg.grasp.start_above_surface_m
        xy = goal_xy
        for _ in range(2):
            try:
                q = solve_overhead(xy, top, yaw, carriage, self.rd).q_rad
            except OutsideWorkspace:
                return goal_xy, " (the centred point is out of reach: the grasp point on the goal)"
            xy = gripper_xy_for_place(goal_xy, off, hand_yaw_rad(q))
        ws = self.cfg.workspace
        try:   # the point the gripper goes to must be in the workspace (001 Fig. 8) itself
            workspace_check(xy, carriage, self.rd, ws.radius_min_m, ws.radius_max_m, ws.half_angle_deg)
        except OutsideWorkspace as exc:
            return goal_xy, f" (centring the held object would put the gripper outside the workspace, {exc.reason}: the grasp point on the goal)"
        self.svc.log.info("place: the hand at %.0f deg, the grasp point to %s for the centre on %s", math.degrees(hand_yaw_rad(q)),
                          np.round(xy, 3).tolist(), np.round(goal_xy, 3).tolist())
        return xy, f" (the grasp point {100 * d:.1f} cm from the held object's centre, which goes on the goal)"

    # -- stow ------------------------------------------------------------------------------------------
    async def stow(self, goal: StowGoal, ctx: GoalContext[ManipFeedback]) -> StowResult:
        self._preflight(StowResult, "stow")
        keep = goal.keep_in_view_m
        with self.svc.running("stow"):
            sess = await self._session("stow", ["arm", "zenither"] if keep is not None else ["arm"])
            try:
                async with sess:
                    self.svc.session = sess
                    self._fb(ctx, "stow", "raising, then folding into the driving pose")
                    await self._clear_above(sess, "stow")
                    s = await sess.move_joints(self.cfg.motion.stow_q_rad, "stow")
                    reason, moved_to = "stowed", None
                    if keep is not None:
                        v = self.cfg.view
                        occ = folded_occluders(self.cfg.motion.stow_q_rad, self.rd, holding=self.svc.holding(),
                                               held_reach_m=v.held_reach_m, held_radius_m=v.held_radius_m)
                        moved_to = clear_view_carriage_m(keep, s.carriage_m, occ, view_cameras_m(self.rd), self.rd,
                                                         clearance_m=v.clearance_m, floor_clearance_m=v.floor_clearance_m)
                        if moved_to is not None:
                            self._fb(ctx, "view", f"carriage {s.carriage_m:.2f} -> {moved_to:.2f} m: the folded arm out "
                                                  "of the cameras' view of the point")
                            await sess.carriage_to(moved_to, "view")
                            s = sess.io.snapshot()
                            reason = f"stowed, the carriage at {moved_to:.2f} m to keep the point in the cameras' view"
                        else:
                            reason = "stowed (the point in the cameras' view already)"
                    lf, rf = _norms(s)
                    return StowResult(header=self.svc.header("base"), outcome="succeeded", reason=reason, step="stow",
                                      left_force_n=lf, right_force_n=rf, aperture_m=s.aperture_m,
                                      holding=self.svc.holding(), carriage_height_m=moved_to)
            except Abort as exc:
                self._fail(StowResult, exc.outcome, exc.reason, exc.step or "stow")
            finally:
                self.svc.session = None

    # -- carry (not in the papers) ------------------------------------------------------------------
    async def carry(self, goal: CarryGoal, ctx: GoalContext[ManipFeedback]) -> CarryResult:
        """The arm stays as it is (a grasp leaves it out in front, the object lifted); only the
        carriage moves, to the height at which the arm and what it holds hide the fewest of the
        goal's points from the omni and stereo cameras (`view.carry_carriage_m`). The carriage
        moves with nothing expected to touch: the collision monitor on the fingers stops it."""
        self._preflight(CarryResult, "carry")
        v = self.cfg.view
        s = self.svc.io.snapshot()
        occ = folded_occluders(s.q_rad, self.rd, holding=self.svc.holding(), held_reach_m=v.held_reach_m,
                               held_radius_m=v.held_radius_m)
        plan = carry_carriage_m(goal.keep_in_view_m, s.carriage_m, occ, view_cameras_m(self.rd), self.rd,
                                clearance_m=v.clearance_m, floor_clearance_m=v.floor_clearance_m)
        with self.svc.running("carry"):
            sess = await self._session("carry", ["arm", "zenither"])
            try:
                async with sess:
                    self.svc.session = sess
                    if plan.carriage_m is None:
                        reason = f"the carriage stays at {s.carriage_m:.2f} m ({plan.in_view} of {plan.total} points in view)"
                    else:
                        self._fb(ctx, "carry", f"carriage {s.carriage_m:.2f} -> {plan.carriage_m:.2f} m: {plan.in_view} of "
                                               f"{plan.total} points in the cameras' view (was {plan.in_view_before})", s)
                        await sess.carriage_to(plan.carriage_m, "carry")
                        s = sess.io.snapshot()
                        reason = (f"the carriage at {plan.carriage_m:.2f} m: {plan.in_view} of {plan.total} points in the "
                                  f"cameras' view (was {plan.in_view_before})")
                    lf, rf = _norms(s)
                    return CarryResult(header=self.svc.header("base"), outcome="succeeded", reason=reason, step="carry",
                                       left_force_n=lf, right_force_n=rf, aperture_m=s.aperture_m,
                                       holding=self.svc.holding(), carriage_height_m=plan.carriage_m,
                                       in_view=plan.in_view, in_view_before=plan.in_view_before)
            except Abort as exc:
                self._fail(CarryResult, exc.outcome, exc.reason, exc.step or "carry")
            finally:
                self.svc.session = None

    # -- deliver (003 sec IV-B, 002 sec 4.5) ------------------------------------------------------------
    async def deliver(self, goal: DeliverGoal, ctx: GoalContext[ManipFeedback]) -> DeliverResult:
        cfg, rd, d = self.cfg, self.rd, self.cfg.deliver
        self._preflight(DeliverResult, "deliver")
        if not self.svc.holding():
            self._refuse(DeliverResult, f"the gripper holds nothing to deliver ({self.svc.gripper_verdict().reason})")
        carriage = float(min(d.carriage_height_m, rd.zenither.max_height_m))
        ab = rd.arm_base_in_base(carriage)[:3, 3]
        bearing = math.atan2(goal.target_m[1] - ab[1], goal.target_m[0] - ab[0])
        if abs(math.degrees(bearing)) > 90.0:
            self._refuse(DeliverResult, f"the person is at {math.degrees(bearing):+.0f} deg, behind the arm's reach "
                                        "(+-90 deg): turn the robot toward them first")
        xy = (ab[0] + d.reach_radius_m * math.cos(bearing), ab[1] + d.reach_radius_m * math.sin(bearing))
        s0 = self.svc.io.snapshot()
        yaw = finger_yaw_of(s0.q_rad)
        tips_z = carriage + cfg.grasp.start_above_surface_m - cfg.workspace.laser_above_surface_m
        try:
            out = solve_overhead(xy, tips_z, yaw, carriage, rd)
        except OutsideWorkspace as exc:
            self._refuse(DeliverResult, exc.reason)
        after = goal.release_after_s or d.release_after_s
        with self.svc.running("deliver"):
            sess = await self._session("deliver", ["zenither", "arm", "gripper"])
            step = "extend"
            try:
                async with sess:
                    self.svc.session = sess
                    self._fb(ctx, "extend", f"holding the object out toward ({goal.target_m[0]:.2f}, "
                                            f"{goal.target_m[1]:.2f}) at {tips_z:.2f} m")
                    await self._clear_above(sess, "extend")
                    await sess.carriage_to(carriage, "extend")
                    await sess.move_joints(out.q_rad, "extend")
                    s = await sess.wait(0.3, "extend")
                    ref = np.array(_norms(s))
                    step = "offer"
                    sess.start_motion(True)  # a person takes it: contacts are expected
                    self._fb(ctx, "offer", f"release {goal.release}: after {after:.0f} s or on a pull of "
                                           f"{d.pull_force_n:.1f} N", s)
                    t0 = self.svc.now()
                    by = ""
                    limit = after if goal.release in ("timer", "either") else d.max_wait_s
                    while not by:
                        s = await sess.tick("offer")
                        pull = float(np.max(np.abs(np.array(_norms(s)) - ref)))
                        if goal.release in ("pull", "either") and pull > d.pull_force_n:
                            by = "pull"
                        elif self.svc.now() - t0 >= limit:
                            if goal.release == "pull":
                                self._fail(DeliverResult, "timeout", f"no pull felt within {limit:.0f} s; still holding",
                                           "offer")
                            by = "timer"
                    step = "release"
                    self._fb(ctx, "release", f"released by {by}", s)
                    self.svc.held_offset_fingers_m = None
                    sess.gripper_to(cfg.place.release_aperture_m, cfg.grasp.close_effort_n)
                    await sess.wait(cfg.place.release_s, "release")
                    step = "retract"
                    s = await sess.move_joints(cfg.motion.stow_q_rad, "retract", expect_contact=True)
                    lf, rf = _norms(s)
                    return DeliverResult(header=self.svc.header("base"), outcome="succeeded", reason=f"released by {by}",
                                         step="retract", left_force_n=lf, right_force_n=rf, aperture_m=s.aperture_m,
                                         holding=False, released_by=by)
            except Abort as exc:
                self._fail(DeliverResult, exc.outcome, exc.reason, exc.step or step)
            finally:
                self.svc.session = None

    # -- reach out and touch (003 sec IV-A) --------------------------------------------------------------
    async def touch(self, goal: TouchGoal, ctx: GoalContext[ManipFeedback]) -> TouchResult:
        """The fingertips to the wall point along the wall's normal, the last link horizontal (the
        fingertips lead, `touch.py`), until a finger feels the contact; hold; back to the start.
        The stowed arm (fingertips 12 cm off a wall at navigation's standoff) rides the carriage to
        the point's height first, so no motion sweeps the hand along the wall."""
        cfg, rd, t = self.cfg, self.rd, self.cfg.touch
        self._preflight(TouchResult, "touch")
        try:
            plan = plan_touch(goal.point_m, goal.normal_xy, rd, offset_m=t.approach_offset_m, past_m=t.max_travel_past_m)
        except OutsideWorkspace as exc:
            self._refuse(TouchResult, exc.reason)
        start = plan.pose_at(-plan.offset_m, rd)
        stow_q = np.asarray(cfg.motion.stow_q_rad, float)
        stow_depth = plan.depth_of(fingertips_in_base(stow_q, plan.carriage_m, rd))
        if stow_depth > -0.02 or joint_path_lead_m(stow_q, start.q_rad, plan.carriage_m, plan, rd) > -0.02:
            self._refuse(TouchResult, f"the wall point is too close: the folded fingertips are {100 * -stow_depth:.0f} cm "
                                      "off the wall, the arm cannot unfold in front of it (back up a little)")
        p = plan.point_m
        with self.svc.running("touch"):
            sess = await self._session("touch", ["zenither", "arm", "gripper"])
            step = "approach"
            try:
                async with sess:
                    self.svc.session = sess
                    self._fb(ctx, "approach", f"fold, carriage to {plan.carriage_m:.2f} m, then {100 * t.approach_offset_m:.0f} "
                                              f"cm off the wall point ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f})")
                    await self._gripper_settle(sess, t.aperture_m, "approach")
                    s = self.svc.io.snapshot()
                    if np.max(np.abs(s.q_rad - stow_q)) > cfg.motion.at_target_rad:
                        await self._clear_above(sess, "approach")
                        await sess.move_joints(stow_q, "approach")
                    await sess.carriage_to(plan.carriage_m, "approach")
                    await sess.move_joints(start.q_rad, "approach")
                    s = await sess.wait(0.3, "approach")  # at rest: the contact's reference
                    contact = TouchContact(_norms(s), t.contact_force_n)
                    step = "reach"
                    self._fb(ctx, "reach", "along the wall's normal until a finger feels the wall "
                                           f"(> {t.contact_force_n:.1f} N)", s)
                    s, touched = await self._along(sess, plan, -plan.offset_m, plan.past_m, "reach", contact)
                    if not touched:
                        await self._along(sess, plan, plan.depth_of(s.tips_m(rd)), -plan.offset_m, "retract", None)
                        self._fail(TouchResult, "failed", f"no contact {100 * t.max_travel_past_m:.0f} cm past the point: "
                                                          "the wall is not where it was seen", "reach")
                    step = "hold"
                    depth = plan.depth_of(s.tips_m(rd))
                    self._fb(ctx, "hold", f"contact {depth * 100:+.1f} cm from the point along the normal, "
                                          f"{contact.value_n:.2f} N; holding", s)
                    hold = TouchHold(depth, t.contact_force_n, t.hold_max_force_n, t.hold_creep_mps,
                                     depth + t.max_travel_past_m, t.hold_gain_mps_per_n, min_depth_m=depth)
                    tips_seen = []
                    felt: list[float] = []
                    t_settle = self.svc.now() + t.settle_timeout_s   # the bounce settles by then, or it failed
                    t_hold = None
                    t_last = self.svc.now()
                    while t_hold is None or self.svc.now() < t_hold:
                        if t_hold is None and self.svc.now() > t_settle:
                            break
                        f = float(np.max(np.abs(np.array(_norms(s)) - contact.ref)))
                        felt.append(f)
                        now = self.svc.now()
                        sess.stream_to(plan.pose_at(hold.update(f, now - t_last), rd).q_rad, ahead_s=t.lookahead_s)
                        self.svc.log.debug("hold: dt %.3f f %.2f depth %.4f tips %.4f", now - t_last, f, hold.depth_m,
                                           plan.depth_of(s.tips_m(rd)))
                        t_last = now
                        if hold.settled:
                            if t_hold is None:
                                t_hold = now + t.hold_s
                            if f >= hold.touching_n:
                                tips_seen.append(s.tips_m(rd))
                        s = await sess.tick("hold")
                    force = hold.median_force_n
                    if not hold.settled or hold.touching_fraction < t.hold_min_contact_fraction or not tips_seen:
                        await self._along(sess, plan, plan.depth_of(s.tips_m(rd)), -plan.offset_m, "retract", None)
                        why = (f"in contact {100 * hold.touching_fraction:.0f} % of the hold" if hold.settled else
                               f"their force never settled between {hold.touching_n:.2f} and {t.hold_max_force_n:.1f} N "
                               f"within {t.settle_timeout_s:.1f} s: {len(felt)} readings, "
                               f"{' '.join(f'{v:.1f}' for v in felt[:25])} N")
                        self._fail(TouchResult, "failed", f"the fingertips did not stay on the wall while holding ({why})",
                                   "hold")
                    tips = np.mean(np.array(tips_seen), axis=0)
                    self._fb(ctx, "hold", f"touched at ({tips[0]:.3f}, {tips[1]:.3f}, {tips[2]:.3f}), "
                                          f"{force:.2f} N (median), in contact {100 * hold.touching_fraction:.0f} % of "
                                          f"{t.hold_s:.1f} s", s)
                    step = "retract"
                    s, _ = await self._along(sess, plan, plan.depth_of(s.tips_m(rd)), -plan.offset_m, "retract", None)
                    lf, rf = _norms(s)
                    self._fb(ctx, "done", "touched and retracted", s)
                    return TouchResult(header=self.svc.header("base"), outcome="succeeded", reason="touched", step="retract",
                                       left_force_n=lf, right_force_n=rf, aperture_m=s.aperture_m,
                                       holding=self.svc.holding(), contact_m=tuple(float(v) for v in tips),
                                       contact_force_n=force)
            except Abort as exc:
                self._fail(TouchResult, exc.outcome, exc.reason, exc.step or step)
            finally:
                self.svc.session = None

    async def _gripper_settle(self, sess: ArmSession, aperture_m: float, step: str, timeout_s: float = 3.0) -> None:
        """The gripper to ``aperture_m`` and at rest before the next motion takes its references."""
        sess.gripper_to(aperture_m, self.cfg.grasp.close_effort_n)
        t_end = self.svc.now() + timeout_s
        s = self.svc.io.snapshot()
        while self.svc.now() < t_end:
            if abs(s.aperture_m - aperture_m) < 0.005 and abs(s.aperture_vel_mps) < 0.002:
                break
            s = await sess.tick(step)

    async def _along(self, sess: ArmSession, plan, d0_m: float, d1_m: float, step: str,
                     contact: TouchContact | None) -> tuple[Snapshot, bool]:
        """The fingertips along the wall's normal from depth ``d0_m`` to ``d1_m`` (an acceleration
        -limited profile at ``touch.speed_mps``), contact expected: the touch's own criterion
        (``contact``) governs, not the collision monitor's unexpected-contact checks. The set-point
        runs ``touch.lookahead_s`` ahead and never more than ``touch.max_lead_m`` beyond where the
        fingertips are: a control tick that spans long robot time (a loaded machine, the sim at
        speed max) cannot drive them deep into the wall before the next reading. Returns (the
        last snapshot, whether the contact ended it; the arm is then held there)."""
        rd, t, m = self.rd, self.cfg.touch, self.cfg.motion
        sess.start_motion(True)
        length = abs(d1_m - d0_m)
        sgn = 1.0 if d1_m >= d0_m else -1.0
        t0 = self.svc.now()
        s = self.svc.io.snapshot()
        best, t_best = 0.0, t0
        while True:
            el = self.svc.now() - t0
            done = sgn * (plan.depth_of(s.tips_m(rd)) - d0_m)   # progress along the line, measured
            look = max(t.lookahead_s, 2.0 * self.svc.io.tick_s)
            ahead = min(trapezoid(el + look, length, t.speed_mps, m.line_accel_mps2), done + t.max_lead_m, length)
            try:
                sess.stream_to(plan.pose_at(d0_m + sgn * ahead, rd).q_rad, ahead_s=look)
            except OutsideWorkspace as exc:
                sess.hold_arm()
                raise Abort("failed", exc.reason, step) from None
            s = await sess.tick(step)
            if contact is not None and contact.update(s.left_f, s.right_f):
                sess.hold_arm()
                return s, True
            done = sgn * (plan.depth_of(s.tips_m(rd)) - d0_m)
            if done >= length - 0.003:
                return s, False
            if done > best + 0.001:
                best, t_best = done, self.svc.now()
            elif self.svc.now() - t_best > m.move_timeout_s:
                sess.hold_arm()
                if contact is not None:
                    return s, False  # held back by something the fingers did not feel
                raise Abort("timeout", f"the fingertips did not get back to {100 * -d1_m:.0f} cm off the wall", step)


__all__ = ["Behaviours", "tips_z_in_base"]
