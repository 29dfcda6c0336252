"""Running one trial: the user clicks, the robot acts, the referee judges each stage from truth.

Two drivers:

- ``executive`` (the default, the paper's experiment): the user's click goes to the executive,
  which chooses and runs the behaviour (003 Fig. 2); the harness answers its requests for a
  second click, gives the next click of the trial when it waits again, and judges the stages
  from the outcome's timeline and the sim's truth.
- ``stages``: the harness itself sequences the 2009 pipeline's stages through the services'
  actions (click -> Coarse -> Medium -> Fine -> grasp scan -> segmentation -> grasp), as 001
  Tables 1 and 3 report them stage by stage; it runs every stage the stack serves and says
  which stage could not run (e.g. manipulation's grasp before it lands).
"""

from __future__ import annotations

import asyncio
import math
import time
from typing import Any

import numpy as np

from eval.harness.core import (
    SOFTWARE_PREFIX, Stage, TrialResult, TrialSpec, base_to_world, classify_outcome, classify_text, finish, in_workspace,
    is_software, world_to_base,
)
from eval.harness.stack import EvalStack, TruthLog, User
from schemas.click import Click, ClickRequest, ClickStatus
from schemas.executive import BehaviourOutcome, ExecutiveState
from schemas.hw import Odometry
from services.common.bus import Fifo, Latest, QueryError
from services.common.robot import RobotDescription
from services.sim.scenario import Scenario, load, resolve_objects

CLICK_OK_M = 0.05            # the click within 5 cm of the true spot at its timestamp (elle demo's check)
SURFACE_OK_M = 0.025         # a surface estimate within 2.5 cm of the true height is the right surface
SEGMENT_MARGIN_M = 0.01      # the segment is the target's when its centroid lies within the target's footprint + 1 cm
LIFT_OK_M = 0.03             # held: the object 3 cm above where it lay and touched by both fingers


class TrialContext:
    """What a driver needs: the stack, truth, the user, the robot description, the scenario."""

    def __init__(self, stack: EvalStack, truth: TruthLog, user: User, spec: TrialSpec, scenario: Scenario) -> None:
        self.stack, self.bus, self.truth, self.user, self.spec, self.scenario = stack, stack.bus, truth, user, spec, scenario
        self.rd = RobotDescription.default()
        self.stages = {name: Stage(name) for name in spec.stages}

    def stage(self, name: str, ok: bool | None, detail: str = "", failure: str = "", **values: Any) -> bool:
        st = self.stages.get(name)
        if st is None:
            return bool(ok)
        if ok is False and is_software(failure):
            ok = None          # our software's fault: the stage was not really tried
        st.ok, st.detail, st.failure = ok, detail, ("" if ok else failure)
        st.values.update(values)
        return bool(ok)

    def object_truth(self, name: str, tr=None):
        tr = tr or self.truth.latest
        return next((o for o in tr.objects if o.name == name), None) if tr else None

    def target_in_workspace(self, tr=None) -> tuple[bool, float, float]:
        tr = tr or self.truth.latest
        o = self.object_truth(self.spec.target, tr)
        tb = world_to_base((tr.robot.x_m, tr.robot.y_m, tr.robot.theta_rad), o.pose.position_m)
        arm = self.rd.arm
        manip_x = float(self.rd.arm_base_in_base(0.3)[0, 3])
        return in_workspace(tb[:2], manip_x, arm.workspace_radius_min_m, arm.workspace_radius_max_m, arm.workspace_half_angle_deg)

    def held(self, start_z: float, at_s: float | None = None, min_lift_m: float = LIFT_OK_M) -> tuple[bool, str]:
        """Is the target held (both fingers on it, more than ``min_lift_m`` above ``start_z``)? At
        robot time ``at_s`` (default: now)."""
        tr = self.truth.latest if at_s is None else (self.truth.at(at_s) or self.truth.latest)
        o = self.object_truth(self.spec.target, tr)
        fingers = {c.finger for c in tr.gripper_contacts if c.body == self.spec.target}
        lifted = o.pose.position_m[2] - start_z
        return (lifted > min_lift_m and fingers == {"left", "right"}), f"lifted {lifted * 100:.1f} cm, fingers {sorted(fingers)}"


def referee_click(ctx: TrialContext, click: Click, aimed_world: np.ndarray) -> tuple[bool, float, str]:
    """The click against the true laser spot at the click's timestamp (issue 13's note), in world."""
    tr = ctx.truth.at(click.header.stamp_s)
    if tr is None or tr.laser_spot_world_m is None:
        return False, math.nan, "no true laser spot at the click's time"
    click_world = np.array(base_to_world((tr.robot.x_m, tr.robot.y_m, tr.robot.theta_rad), click.point_m))
    err = float(np.linalg.norm(click_world - np.asarray(tr.laser_spot_world_m)))
    gap = abs(tr.header.stamp_s - click.header.stamp_s)
    aim_err = float(np.linalg.norm(click_world - aimed_world))
    return err < CLICK_OK_M, err, (f"{err * 100:.1f} cm from the true spot ({gap * 1000:.0f} ms apart), "
                                   f"{aim_err * 100:.1f} cm from the aimed point")


async def _click(ctx: TrialContext, aim_i: int, ask: bool) -> Click | None:
    aim = ctx.spec.aims[aim_i]
    click, aimed, why = await ctx.user.click(aim, ctx.scenario, ask=ask)
    name = "click" if aim_i == 0 else f"click{aim_i + 1}"
    if click is None:
        if name == "click":
            ctx.stage("click", False, why, "perception: click")
        else:   # the trial's next click (e.g. the face to deliver to): its own stage, the first click stays judged
            st = ctx.stages.setdefault(name, Stage(name))
            st.ok, st.detail, st.failure = False, why, "perception: click"
        return None
    ok, err, detail = referee_click(ctx, click, aimed)
    if name == "click":
        ctx.stage("click", ok, detail, "perception: click", error_m=err, uncertainty_m=click.uncertainty_m)
    else:
        st = ctx.stages.setdefault(name, Stage(name))
        st.ok, st.detail, st.failure = ok, detail, ("" if ok else "perception: click")
        st.values.update(error_m=err)
    return click


# -- the executive driver ---------------------------------------------------------------------------
async def run_executive(ctx: TrialContext, timeout_s: float) -> dict[str, Any] | None:
    """The trial through the executive; returns the last BehaviourOutcome (as a dict)."""
    bus, k = ctx.bus, ctx.bus.keys
    outcomes = bus.subscribe(k.service("executive", "outcome"), BehaviourOutcome, Fifo(16))
    statuses = bus.subscribe(k.service("executive", "click", "status"), ClickStatus, Fifo(32))
    requests = bus.subscribe(k.click_request, ClickRequest, Fifo(16))
    state = bus.subscribe(k.service("executive", "state"), ExecutiveState, Latest())
    nav = watch_nav_results(ctx)   # the surface heights the robot used (not in the outcome's timeline)
    t_end = time.monotonic() + timeout_s
    last: dict[str, Any] | None = None
    all_outcomes: list[dict[str, Any]] = []
    ctx.outcomes = all_outcomes   # the referee judges every behaviour that ran, whatever ends the trial
    try:
        try:
            st = await state.wait_for(lambda s: s.mode in ("waiting", "fault", "estop"), 60)
        except asyncio.TimeoutError:
            ctx.stage(ctx.spec.stages[0], None, "the executive publishes no state", f"{SOFTWARE_PREFIX}executive not running")
            return None
        ctx.start_z = {o.name: o.pose.position_m[2] for o in ctx.truth.latest.objects}
        ctx.start_xy = {o.name: tuple(o.pose.position_m[:2]) for o in ctx.truth.latest.objects}
        for aim_i in range(len(ctx.spec.aims)):
            if aim_i > 0:  # the next click of the trial when the robot waits for one again
                try:
                    await state.wait_for(lambda s: s.mode == "waiting" and not s.waiting_for_click, 30)
                except asyncio.TimeoutError:
                    break
            click = await _click(ctx, aim_i, ask=True)
            if click is None:
                return last
            # taken or refused?
            try:
                cs = await statuses.wait_for(lambda m: m.id == click.id, 20)
            except asyncio.TimeoutError:
                ctx.stage(ctx.spec.stages[min(1, len(ctx.spec.stages) - 1)], None, "the executive did not answer the click",
                          f"{SOFTWARE_PREFIX}timeout")
                return last
            if not cs.accepted:
                last = {"click_id": click.id, "behaviour": "", "outcome": "refused", "reason": cs.reason, "steps": []}
                all_outcomes.append(last)
                break
            # answer second-click requests until the behaviour ends
            while True:
                remaining = t_end - time.monotonic()
                if remaining <= 0:
                    last = {"click_id": click.id, "behaviour": st.behaviour, "outcome": "failed", "steps": [],
                            "reason": f"the harness's trial timeout ({timeout_s:.0f} s wall) passed", "harness_timeout": True}
                    all_outcomes.append(last)
                    return last
                got_out = asyncio.ensure_future(outcomes.wait_for(lambda o: o.click_id == click.id, remaining))
                got_req = asyncio.ensure_future(requests.get(timeout=remaining))
                done, _ = await asyncio.wait({got_out, got_req}, return_when=asyncio.FIRST_COMPLETED)
                for f in (got_out, got_req):
                    if f not in done:
                        f.cancel()
                if got_out in done and not got_out.exception():
                    last = got_out.result().model_dump()
                    all_outcomes.append(last)
                    break
                if got_req in done and not got_req.exception():
                    req = got_req.result()
                    if req.reason == "the evaluation's user points":
                        continue  # our own request
                    await _second_click(ctx, aim_i, req.timeout_s)
                    continue
                if all(f.done() and f.exception() for f in (got_out, got_req)):
                    continue
            if last and last["outcome"] != "succeeded":
                break
        return last
    finally:
        for sub in (outcomes, statuses, requests, state, *nav):
            sub.close()


def watch_nav_results(ctx: TrialContext) -> list:
    """Listen to Medium and Fine Navigation's published results (any goal id, the executive's too):
    ``ctx.nav_results`` gets (action name, robot time, result dict) for each, so the referee can
    judge the surface height the robot estimated (a harness is a bus client like any); and to
    manipulation's grasp results (``ctx.grasp_results``): where the gripper went down, for the
    grasp point's distance from the object."""
    from schemas.action import Result
    from schemas.specs import MANIP_GRASP, NAV_FINE, NAV_MEDIUM

    ctx.nav_results = []
    ctx.grasp_results = []   # manipulation's grasp results, any outcome: where the gripper went down
    subs = []
    for spec, out in ((NAV_MEDIUM, ctx.nav_results), (NAV_FINE, ctx.nav_results), (MANIP_GRASP, ctx.grasp_results)):
        def on_result(msg, name=spec.name, out=out) -> None:
            if msg.result is not None:
                out.append((name, msg.header.stamp_s, msg.result.model_dump()))
        subs.append(ctx.bus.subscribe(spec.key(ctx.bus.keys, "result", "*"), Result[spec.Result], Fifo(16), on_result))
    return subs


async def _second_click(ctx: TrialContext, aim_i: int, timeout_s: float | None = None) -> None:
    """002 sec 4.2: the robot stopped 1 m short and asks again; the user points at the same target,
    for as long as the robot's request waits (a click after it would start the next behaviour)."""
    aim = ctx.spec.aims[aim_i]
    kw = {"timeout_s": timeout_s} if timeout_s else {}
    click, aimed, why = await ctx.user.click(aim, ctx.scenario, ask=False, **kw)
    name = "second_click" if aim_i == 0 else f"second_click{aim_i + 1}"    # each aim's own (the place table's, ...)
    st = ctx.stages.setdefault(name, Stage(name))
    if click is None:
        st.ok, st.detail, st.failure = False, why, "perception: click"
        return
    ok, err, detail = referee_click(ctx, click, aimed)
    st.ok, st.detail, st.failure = ok, detail, ("" if ok else "perception: click")   # judged like the first
    st.values.update(error_m=err)


def judge_executive(ctx: TrialContext, protocol) -> None:
    """Stages from the outcome(s) and truth (the protocol says what each stage means)."""
    protocol.judge(ctx, getattr(ctx, "outcomes", []))


# -- the stages driver (001 Tables 1 and 3) -----------------------------------------------------------
async def _action(ctx: TrialContext, spec, goal, timeout_s: float):
    from services.common.actions import ActionClient

    client = ActionClient(ctx.bus, spec)
    try:
        env = await client.run(goal, timeout_s=timeout_s)
    finally:
        await client.close()
    return env


def _env_failure(env, spec) -> str:
    reason = env.reason or ""
    text = f"{reason} {getattr(env.result, 'reason', '') if env.result is not None else ''}".lower()
    if "stopped responding" in text or "no heartbeat" in text:
        return f"{SOFTWARE_PREFIX}service hung (a monitor stopped the robot: {text.split('stop by ')[-1][:80].strip()})"
    if "is stale" in text or "stale_input" in text:
        return f"{SOFTWARE_PREFIX}stale input"
    if env.state == "rejected" and ("no reply within" in reason or "nothing answered" in reason or "unknown action" in reason):
        return f"{SOFTWARE_PREFIX}{spec.title} not available"
    if env.state == "timed_out":
        return "navigation: timeout" if spec.service == "navigation" else f"{SOFTWARE_PREFIX}timeout"
    if env.state in ("failed", "aborted") and "died" in reason:
        return f"{SOFTWARE_PREFIX}service restart"
    out = getattr(env.result, "outcome", "") if env.result is not None else ""
    if out == "timeout":
        return "navigation: timeout"
    if out in ("blocked", "obstacle", "stale_input"):
        return "navigation: blocked" if out != "stale_input" else f"{SOFTWARE_PREFIX}stale input"
    if out == "perception_failed":
        return "perception: surface" if spec.name in ("coarse", "medium") else "perception: segmentation"
    return classify_text(f"{env.state} {reason} {getattr(env.result, 'reason', '')}", spec.name)


async def run_stages(ctx: TrialContext, timeout_s: float) -> None:
    from schemas.manipulation import GraspGoal
    from schemas.navigation import CoarseGoal, FineGoal, MediumGoal
    from schemas.perception import FeatureRequest, GraspReply, ObjectsReply, SurfaceReply
    from schemas.specs import MANIP_GRASP, NAV_COARSE, NAV_FINE, NAV_MEDIUM

    bus, spec = ctx.bus, ctx.spec
    odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
    try:
        await odom.get(timeout=20)
        ctx.start_z = {o.name: o.pose.position_m[2] for o in ctx.truth.latest.objects}
        ctx.start_xy = {o.name: tuple(o.pose.position_m[:2]) for o in ctx.truth.latest.objects}
        click = await _click(ctx, 0, ask=True)
        if click is None:
            return
        elevated = click.point_m[2] > 0.3                       # 002 sec 4.2 / 003 sec IV-A
        # Coarse Navigation (001 sec 4.3.1)
        env = await _action(ctx, NAV_COARSE, CoarseGoal(click_m=click.point_m, frame="base"), 180)
        if env.state != "succeeded" or env.result is None or env.result.outcome != "reached":
            ctx.stage("approach", False, f"Coarse Navigation: {env.state} {env.reason} "
                      f"{getattr(env.result, 'outcome', '')} {getattr(env.result, 'reason', '')}", _env_failure(env, NAV_COARSE))
            ctx.stage("surface", False if "surface" in ctx.stages and _env_failure(env, NAV_COARSE).startswith("perception") else None,
                      "no surface: Coarse Navigation failed", _env_failure(env, NAV_COARSE))
            return
        click_odom = env.result.click_odom_m
        surface_h = None
        if elevated:
            env = await _action(ctx, NAV_MEDIUM, MediumGoal(click_m=click_odom, frame="odom"), 180)
            if env.state != "succeeded" or env.result is None or env.result.outcome not in ("reached", "obstacle"):
                f = _env_failure(env, NAV_MEDIUM)
                ctx.stage("surface", False if f.startswith("perception") else None, f"Medium Navigation: {env.reason} "
                          f"{getattr(env.result, 'reason', '')}", f)
                ctx.stage("approach", False, "Medium Navigation did not reach the edge", f)
                return
            surface_h = env.result.surface_height_m
            true_h = spec.surface_height_m if spec.surface_height_m is not None else 0.0
            e = float(surface_h - true_h)
            ctx.stage("surface", abs(e) < SURFACE_OK_M, f"Medium Navigation: the edge scan's surface {surface_h:.4f} m, "
                      f"truth {true_h:.3f} m ({e * 1000:+.1f} mm)", "perception: surface", edge_height_m=surface_h,
                      edge_height_error_m=e)
            if abs(e) >= SURFACE_OK_M or "approach" not in ctx.stages:   # failed, or `--stop-after surface`
                return
        env = await _action(ctx, NAV_FINE, FineGoal(click_m=click_odom, frame="odom", surface_height_m=surface_h), 180)
        fine_ok = env.state == "succeeded" and env.result is not None and env.result.outcome == "reached"
        inside, r, a = ctx.target_in_workspace()
        if not fine_ok:
            f = _env_failure(env, NAV_FINE)
            ctx.stage("approach", False, f"Fine Navigation: {env.state} {env.reason} {getattr(env.result, 'reason', '')}", f,
                      target_radius_m=r, target_angle_deg=math.degrees(a))
            return
        scan_id = env.result.scan_id
        ctx.stage("approach", inside, f"truth: the target {r * 100:.1f} cm, {math.degrees(a):.0f} deg from the manipulator "
                  f"({'inside' if inside else 'outside'} the Fig. 8 workspace); the robot's estimate: "
                  f"{'inside' if env.result.in_workspace else 'outside'}", "navigation: off target",
                  target_radius_m=r, target_angle_deg=math.degrees(a), robot_says_inside=env.result.in_workspace)
        # the click in base now (odometry), for the features on the grasp scan
        o = odom.latest.pose
        click_base = world_to_base((o.x_m, o.y_m, o.theta_rad), click_odom)   # (odom as the world here)
        req = FeatureRequest(click_m=click_base, scan_id=scan_id)
        q = bus.keys.query
        try:
            surf = await bus.query(q("perception", "surface"), req, SurfaceReply, timeout=20)
            objs = await bus.query(q("perception", "objects"), req, ObjectsReply, timeout=20)
            grasp = await bus.query(q("perception", "grasp"), req, GraspReply, timeout=20)
        except QueryError as exc:
            ctx.stage("surface", None, f"perception's features: {exc}", f"{SOFTWARE_PREFIX}perception query failed")
            return
        true_h = spec.surface_height_m if spec.surface_height_m is not None else 0.0
        herr = float(surf.height_m - true_h)
        sdet = f"the grasp scan's surface {surf.height_m:.4f} m, truth {true_h:.3f} m ({herr * 1000:+.1f} mm)"
        prev = ctx.stages.get("surface")
        if prev is not None and prev.ok:   # elevated: found by Medium Navigation; the grasp scan's height is the estimate
            prev.detail += f"; {sdet}"
            prev.values.update(height_m=surf.height_m, height_error_m=herr)
        else:
            ctx.stage("surface", abs(herr) < SURFACE_OK_M, sdet, "perception: surface", height_m=surf.height_m,
                      height_error_m=herr)
        tr = ctx.truth.latest
        tgt = ctx.object_truth(spec.target, tr)
        tb = world_to_base((tr.robot.x_m, tr.robot.y_m, tr.robot.theta_rad), tgt.pose.position_m)
        # Table 1 has no segmentation column: a segmentation failure there fails its grasp
        seg = "segmentation" if "segmentation" in ctx.stages else "grasp"
        if objs.target < 0 or not objs.objects:
            ctx.stage(seg, False, f"no object found on the surface near the click ({len(objs.objects)} objects)",
                      "perception: segmentation", n_objects=len(objs.objects))
            return
        cen = objs.objects[objs.target].centroid_m
        d = float(math.hypot(cen[0] - tb[0], cen[1] - tb[1]))
        bound = ctx.footprint_m.get(spec.target, 0.03) + SEGMENT_MARGIN_M
        right = d < bound
        if seg == "segmentation" or not right:
            ctx.stage(seg, right, f"the object closest to the click has its centroid {d * 100:.1f} cm from the target's "
                      f"(its footprint + 1 cm: {bound * 100:.1f} cm; {len(objs.objects)} objects)", "perception: wrong object",
                      centroid_error_m=d, n_objects=len(objs.objects))
        if not right:
            return
        if "grasp" not in ctx.stages:
            return
        if grasp.grasp_m is None:
            ctx.stage("grasp", False, f"no grasp feature: {grasp.reason}", "perception: segmentation")
            return
        start_z = ctx.start_z[spec.target]
        env = await _action(ctx, MANIP_GRASP, GraspGoal(grasp_m=grasp.grasp_m, finger_yaw_rad=grasp.finger_yaw_rad or 0.0,
                                                        surface_height_m=surf.height_m,
                                                        rule=grasp.rule if grasp.rule in ("centroid", "raised_point") else "centroid",
                                                        object_centre_m=grasp.target.centroid_m if grasp.target else None),
                            120)
        if env.state == "rejected" and _env_failure(env, MANIP_GRASP).startswith(SOFTWARE_PREFIX):
            ctx.stage("grasp", None, f"{MANIP_GRASP.title}: {env.reason}", _env_failure(env, MANIP_GRASP))
            return
        held, how = ctx.held(start_z)
        said = env.state == "succeeded" and env.result is not None and getattr(env.result, "outcome", "succeeded") == "succeeded"
        if held == said:
            ctx.stage("grasp", held, f"truth: {how}; the robot says {'held' if said else 'not held'}", "grasp: miss")
        else:
            ctx.stage("grasp", False, f"truth: {how}; the robot says {'held' if said else 'not held'}", "grasp: false verdict")
    finally:
        odom.close()


def footprint_radius_m(spec) -> float:
    """Half the diagonal of the object's footprint (its parts' horizontal extent about its origin)."""
    r = 0.0
    for p in spec.parts:
        ext = math.hypot(p.size[0], p.size[1]) if p.type in ("box", "ellipsoid") else (
            p.size[0] + p.size[1] if p.type == "capsule" else p.size[0])
        r = max(r, math.hypot(p.pos[0], p.pos[1]) + ext)
    return r


# -- one trial ---------------------------------------------------------------------------------------
async def run_trial(stack: EvalStack, truth: TruthLog, protocol, spec: TrialSpec, via: str, timeout_s: float,
                    snapshot_dir=None) -> TrialResult:
    t0 = time.monotonic()
    scenario = load(spec.scenario).model_copy(update={"seed": spec.seed})
    resolved = resolve_objects(scenario)
    heights = {o.name: o.object_spec().height_m for o in resolved}
    user = User(stack.bus, truth, heights, snapshot_dir)
    ctx = TrialContext(stack, truth, user, spec, scenario)
    ctx.footprint_m = {o.name: footprint_radius_m(o.object_spec()) for o in resolved}
    result = TrialResult(spec=spec, stages=list(ctx.stages.values()))
    try:
        file_seed = load(spec.scenario).seed
        if stack.fresh and stack.scenario == spec.scenario and file_seed == spec.seed:
            # the stack was just started on this very world: no reset (a reset compiles the world on the
            # sim's loop, which under heavy load outlasts the supervisor's 10 s hang bound)
            await truth.wait(lambda s: s.scenario == scenario.name, 60)
        else:
            # a reset keeps the sim's clock (time never goes back): the new world is known by the first
            # sample that follows the reset's reply, not by a time near zero
            if via != "stages":
                await stack.settle_executive()
            await stack.reset(spec.scenario, spec.seed)
            truth.clear()
            await truth.wait(lambda s: s.scenario == scenario.name, 60, what=f"the reset world {scenario.name}")
        stack.fresh = False
        sim0 = truth.latest.header.stamp_s
        if via == "stages":
            await asyncio.wait_for(run_stages(ctx, timeout_s), timeout_s + 30)
        else:
            out = await run_executive(ctx, timeout_s)
            result.outcome = out
            judge_executive(ctx, protocol)
        after = await stack.health()
        if after:
            result.failure = f"{SOFTWARE_PREFIX}service restart"
            result.failure_detail = after
        result.sim_s = (truth.latest.header.stamp_s - sim0) if truth.latest else 0.0
    except asyncio.TimeoutError as exc:
        result.failure, result.failure_detail = f"{SOFTWARE_PREFIX}timeout", str(exc) or f"the trial passed the harness's {timeout_s:.0f} s"
    except Exception as exc:  # noqa: BLE001 - a harness or stack fault is a software failure of the trial
        result.failure, result.failure_detail = f"{SOFTWARE_PREFIX}exception", f"{type(exc).__name__}: {exc}"
    finally:
        user.clicks.close()
    result.stages = list(ctx.stages.values())
    result.wall_s = time.monotonic() - t0
    result.snapshot = list(user.pictures)
    if snapshot_dir is not None:
        try:
            from schemas.sim import SnapshotReply, SnapshotRequest

            rep = await stack.bus.query(stack.bus.keys.sim_snapshot, SnapshotRequest(out_dir=str(snapshot_dir), cameras=["chase"]),
                                        SnapshotReply, timeout=60)
            result.snapshot = rep.paths + result.snapshot
        except Exception:  # noqa: BLE001 - a picture is not a verdict
            pass
    return finish(result)


def stage_from_outcome(outcome: dict[str, Any] | None, step_names: tuple[str, ...]) -> tuple[bool | None, str, str]:
    """Did the outcome's timeline pass the steps (any of ``step_names``)? (ok, detail, failure)."""
    if outcome is None:
        return None, "no outcome", f"{SOFTWARE_PREFIX}no outcome"
    steps = outcome.get("steps", [])
    hit = [s for s in steps if s.get("name") in step_names]
    if hit and all(s.get("outcome") == "done" for s in hit):
        return True, ", ".join(f"{s['name']}: done" for s in hit), ""
    if hit:
        bad = next(s for s in hit if s.get("outcome") != "done")
        return False, f"{bad['name']}: {bad.get('outcome')} {bad.get('detail', '')}", classify_outcome(outcome)
    if outcome.get("outcome") in ("failed", "refused", "cancelled"):
        return None, f"not reached: {outcome.get('outcome')}: {outcome.get('reason', '')}", classify_outcome(outcome)
    return None, "not in the timeline", f"{SOFTWARE_PREFIX}step missing"
