"""``elle bench manipulation [--json]``: issue 11's benchmark of the arm behaviours, seeded.

A private stack (sim at speed max, perception, manipulation) on a loopback router (the touch
trials on a second one, sim and manipulation, the sim at ``--touch-speed``, 2 by default). Each trial
loads a generated scenario: one object of 001 Table 3 on the floor or on rect_table_1 (0.715 m),
the robot where Fine Navigation leaves it (the manipulator 17 cm from the table's front edge, the
object 5-15 cm behind it; on the floor, its nearest point 17-20 cm from the manipulator as Fine Navigation leaves it, ``--far``: its centre 20-30 cm), at a seeded position and
yaw. Perception's grasp scan (the laser 20 cm above the surface) and grasp feature give the grasp
(001 sec 4.4.2); the overhead grasp runs (001 sec 4.4.1), or with ``--method eye_in_hand_2008`` the
eye-in-hand grasp (002 sec 4.4: lifted 4 cm, so held = 2 cm up). Where the scan segments nothing
near the click on a flat surface the bench does what the executive does
(`services.executive.grasp_choice`, ``--unsegmented eye_in_hand``, the default): the eye-in-hand
grasp at the click; ``--unsegmented refuse``: not attempted (001, the benches before 2026-12-24). The bench referees from the sim's truth,
never the service: a grasp succeeded if the object is 8 cm above where it lay (the 10 cm lift) and
still between the fingers 2 s later; the robot's own verdict is compared (false successes, false
failures). A grasp the robot calls failed lets go of the object at once, so it is refereed at the
robot's check instead (the sim's next truth sample after the grasp's 'check' feedback, the lift
done): held there is a false failure (001 sec 5.4's 'dollar bill grasp not detected'). A held object is then placed 10 cm to the side on the same surface (001 sec 4.5):
success = resting upright (< 15 deg) within 3 cm of the goal. Every collision stop during these
collision-free trials is a false alarm (001 sec 4.6.3). Collision trials put a wall segment in the
arm's sweep to a grasp point: detected = the action ended ``collision``; the peak is the
monitor's reading. Held-collision trials (``--held-collisions N``) grasp an object on the floor and
place it through that wall (the collision with something in the hand; the squeeze on a soft
object must not hide it, nor be taken for one). Touch trials (003 sec IV-A, Fig. 9) put a wall where navigation's align_wall
leaves the robot (the manipulator's mount 45 cm from it, with a seeded alignment error of up to
3 cm and 3 deg) and a Post-it at 0.7-1.1 m, up to 8 cm to the side; the touch gets the Post-it's
centre as the click and the wall's normal with a 1 deg (sd) fit error. Success by truth (003
Fig. 9): a fingertip pressed on the wall within the 7.6 cm Post-it, and nothing touching after the
retract; the contact-point error is the truth contacts' distance from the click.

    elle bench manipulation --json
    elle bench manipulation --objects cellphone,tv_remote --surfaces table --trials 2 --collisions 3
    elle bench manipulation --objects "" --collisions 0 --touches 20 --json     # touch trials only
    elle bench manipulation --objects hand_towel,slipper --collisions 0 --touches 0 --held-collisions 4
    elle bench manipulation --objects straw,plastic_fork --set perception.algorithms.segmentation.noise_filter=none
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from schemas.manipulation import ArmMonitorEvent, GraspGoal, PlaceGoal, StowGoal, TouchGoal  # noqa: E402
from schemas.perception import FeatureRequest, GraspReply, ScanGoal  # noqa: E402
from schemas.sim import ResetRequest, Truth  # noqa: E402
from schemas.specs import MANIP_GRASP, MANIP_PLACE, MANIP_STOW, MANIP_TOUCH, PERCEPTION_SCAN, SIM_RESET  # noqa: E402
from services.common.actions import ActionClient  # noqa: E402
from services.common.bus import Fifo, Latest  # noqa: E402
from services.common.clock import Clock  # noqa: E402
from services.common.local_stack import local_stack  # noqa: E402
from services.common.service import apply_overrides  # noqa: E402
from services.common.robot import RobotDescription  # noqa: E402
from services.executive.grasp_choice import choose_grasp  # noqa: E402
from eval.bench.rest import rest_tilt_deg  # noqa: E402
from services.sim.objects import OBJECTS  # noqa: E402

RD = RobotDescription.default()
WALL_STANDOFF_M = 0.45   # navigation behaviours.wall_standoff_m: the manipulator's mount from the wall after align_wall
POSTIT_HALF_M = 0.038    # the 3 in Post-it (003 Fig. 9: success = touching the square)
TABLE_H = 0.715          # rect_table_1 (001 Table 1)
EDGE_X = 0.43            # the front edge: the manipulator (x 0.26) 17 cm from it (001 sec 4.3.3)
DEFAULT_OBJECTS = ("cellphone", "tv_remote", "cordless_phone", "toothbrush", "pill_bottle", "soap", "medicine_box",
                   "cup", "bowl", "pill", "straw", "plastic_fork", "hand_towel", "toothpaste", "keys", "dollar_bill")


def _scenario(kind: str, surface: str, xy, yaw_deg: float, seed: int, wall: bool = False) -> str:
    carriage = (TABLE_H if surface == "table" else 0.0) + 0.20
    lines = [f'name = "bench_{kind}_{surface}"', f"seed = {seed}", 'floor = "tile"', "",
             "[robot]", "x_m = 0.0", "y_m = 0.0", "yaw_deg = 0.0", f"carriage_height_m = {carriage:.3f}", ""]
    if surface == "table":
        lines += ["[[surfaces]]", 'name = "table"', 'kind = "rect_table_1"', f"x_m = {EDGE_X + 0.38:.3f}", "y_m = 0.0", ""]
    if kind:
        z = TABLE_H if surface == "table" else 0.0
        lines += ["[[objects]]", f'kind = "{kind}"', f"xyz_m = [{xy[0]:.4f}, {xy[1]:.4f}, {z:.4f}]", f"yaw_deg = {yaw_deg:.1f}", ""]
    if wall:
        # a radial wall segment at +20 deg from the manipulator, in the arm's sweep to a point at +40 deg
        ab = RD.arm_base_in_base(0.2)[:3, 3]
        a = math.radians(20.0)
        p0 = (ab[0] + 0.12 * math.cos(a), ab[1] + 0.12 * math.sin(a))
        p1 = (ab[0] + 0.45 * math.cos(a), ab[1] + 0.45 * math.sin(a))
        lines += ["[[walls]]", f"start_m = [{p0[0]:.3f}, {p0[1]:.3f}]", f"end_m = [{p1[0]:.3f}, {p1[1]:.3f}]",
                  "height_m = 1.2", "thickness_m = 0.03", ""]
    return "\n".join(lines)


def _place_xy(rng, surface: str, avoid) -> tuple[float, float]:
    ab = RD.arm_base_in_base(0.5)[:3, 3]
    for _ in range(100):
        if surface == "table":
            xy = (EDGE_X + rng.uniform(0.06, 0.14), rng.uniform(-0.15, 0.15))
        else:
            r, a = rng.uniform(0.20, 0.30), math.radians(rng.uniform(-30, 30))
            xy = (ab[0] + r * math.cos(a), ab[1] + r * math.sin(a))
        if math.hypot(xy[0] - avoid[0], xy[1] - avoid[1]) > 0.10:
            return xy
    return xy


def _footprint_xy(kind: str) -> np.ndarray:
    """Points of the object's footprint in its own frame (x, y), from the sim's catalog."""
    pts = []
    for p in OBJECTS[kind].parts:
        cx, cy = p.pos[0], p.pos[1]
        if p.type == "box":
            pts += [(cx + sx * p.size[0], cy + sy * p.size[1]) for sx in (-1, 1) for sy in (-1, 1)]
        elif p.type == "capsule" and any(p.euler):   # lying along x (_lying_capsule)
            pts += [(cx + sx * (p.size[1] + p.size[0]), cy + sy * p.size[0]) for sx in (-1, 1) for sy in (-1, 1)]
        else:  # cylinders, spheres, ellipsoids, upright capsules: a circle
            rx = p.size[0]
            ry = p.size[1] if p.type == "ellipsoid" else rx
            pts += [(cx + rx * math.cos(a), cy + ry * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 16, endpoint=False)]
    return np.asarray(pts, float)


def _obj_xy(rng, surface: str, near: bool = False, kind: str = "", yaw_deg: float = 0.0) -> tuple[float, float]:
    ab = RD.arm_base_in_base(0.5)[:3, 3]
    if surface == "table":
        return EDGE_X + rng.uniform(0.05, 0.15), rng.uniform(-0.12, 0.12)
    a = math.radians(rng.uniform(-30, 30))
    if not near:
        r = rng.uniform(0.20, 0.30)
        return ab[0] + r * math.cos(a), ab[1] + r * math.sin(a)
    # where Fine Navigation leaves a floor object: the manipulator 17 cm from p_close, the object's
    # nearest point (001 sec 4.3.3), and a few cm of its error; the centre lies behind p_close by the
    # footprint's extent toward the arm at the object's yaw
    d_close = rng.uniform(0.17, 0.20)
    fp = _footprint_xy(kind) if kind in OBJECTS else np.zeros((1, 2))
    y = math.radians(yaw_deg)
    rot = np.array([[math.cos(y), -math.sin(y)], [math.sin(y), math.cos(y)]])
    behind = float(-np.min((fp @ rot.T) @ np.array([math.cos(a), math.sin(a)])))
    r = d_close + max(behind, 0.0)
    return ab[0] + r * math.cos(a), ab[1] + r * math.sin(a)


def _obj(world: Truth, kind: str):
    o = next(o for o in world.objects if o.category == kind)
    return np.asarray(o.pose.position_m, float), np.asarray(o.pose.quat_wxyz, float)


async def _truth_after(bus, truth, dt_s: float) -> Truth:
    t = bus.clock.now()
    return await truth.wait_for(lambda w: w.header.stamp_s > t + dt_s, 30)


async def _reset(bus, path: str, seed: int) -> None:
    await bus.ask(SIM_RESET, ResetRequest(scenario=path, seed=seed), timeout=60)
    await asyncio.sleep(0.5)


def _pads_across_and_up(w: Truth, kind: str) -> tuple[float, float, float] | None:
    """The pads' midpoint from the object's centre along the closing axis (m, signed toward the
    left pad), the pads' height above the object's bottom (m) and the left pad's height above the
    right's (m), from one truth sample."""
    if len(w.finger_pads_world_m) != 2:
        return None
    left, right = (np.asarray(p, float) for p in w.finger_pads_world_m)
    p, _ = _obj(w, kind)
    axis = (left - right)[:2] / max(float(np.linalg.norm((left - right)[:2])), 1e-9)
    mid = (left + right) / 2.0
    return float((mid[:2] - p[:2]) @ axis), float(mid[2] - p[2]), float(left[2] - right[2])


async def _watch_grasp(bus, truth, handle, kind: str, out: dict) -> None:
    """The sim's truth at two moments of the grasp, from its feedback: the next sample after the
    'close' step (where the arm put the fingers: ``pads_*_at_close_m``) and the next after the
    'check' step, the lift done and the robot reading its fingers (``at_check``: the object's
    position and the fingers touching it). A grasp the robot then calls failed opens the gripper,
    so whether it held the object is refereed there (a false failure: 001 sec 5.4's 'dollar bill
    grasp not detected')."""
    while True:
        fb = await handle.feedback.get()
        if fb.step == "close" and "pads_offset_at_close_m" not in out:
            w = await _truth_after(bus, truth, 0.0)
            pads = _pads_across_and_up(w, kind)
            if pads is not None:
                out["pads_offset_at_close_m"], out["pads_height_at_close_m"], out["pads_dz_at_close_m"] = pads
        elif fb.step == "check":
            w = await _truth_after(bus, truth, 0.0)
            p, _ = _obj(w, kind)
            out["at_check"] = {"stamp_s": float(w.header.stamp_s), "pos_m": [float(v) for v in p],
                               "touching": sorted({c.finger for c in w.gripper_contacts if c.body.startswith(kind)})}
            return


async def _trial(bus, clients, truth, events, kind, surface, rng, seed, tmp: Path, method: str = "overhead_2009",
                 near: bool = False, unsegmented: str = "eye_in_hand") -> dict:
    grasp, place, stow, scan = clients
    # the object's pose from the trial's own seed: the same scenes whatever the grasp method and
    # whatever earlier trials drew (the place goals use ``rng``)
    srng = np.random.default_rng([seed, 5])
    if near:  # the yaw first: the centre's distance follows from the footprint at that yaw
        yaw = float(srng.uniform(0, 180))
        xy = _obj_xy(srng, surface, near, kind, yaw)
    else:
        xy = _obj_xy(srng, surface)
        yaw = float(srng.uniform(0, 180))
    path = tmp / f"{kind}_{surface}_{seed}.toml"
    path.write_text(_scenario(kind, surface, xy, yaw, seed))
    await _reset(bus, str(path), seed)
    out: dict = {"object": kind, "surface": surface, "seed": seed}
    world = await _truth_after(bus, truth, 0.5)
    p0, _ = _obj(world, kind)
    s_h = TABLE_H if surface == "table" else 0.0
    click = (float(p0[0]), float(p0[1]), s_h + 0.01)
    # aimed as the executive aims it (the tilt sweep centred on the click)
    tilt = RD.scan_tilt_centre_deg(s_h + 0.20, click)
    sc = await scan.run(ScanGoal(preset="grasp", carriage_height_m=s_h + 0.20, tilt_center_deg=tilt), timeout_s=120)
    if sc.state != "succeeded":
        return {**out, "attempted": False, "reason": f"scan: {sc.reason}"}
    g = await bus.ask(_grasp_spec(), FeatureRequest(click_m=click, scan_id=sc.result.scan_id), timeout=20)
    # the executive's choice (services.executive.grasp_choice): nothing segmented on a flat surface
    # -> the eye-in-hand grasp at the click (unsegmented = eye_in_hand), else the method asked for
    choice = choose_grasp(g, click, method, unsegmented)
    if choice.goal is None:
        return {**out, "attempted": False, "reason": f"grasp feature: {g.reason}"}
    goal = choice.goal
    out["fallback"] = choice.fallback
    out["feature_ok"] = bool(g.ok)
    out["rule"] = goal.rule
    out["feature_error_m"] = float(math.hypot(goal.grasp_m[0] - p0[0], goal.grasp_m[1] - p0[1]))
    out["surface_error_m"] = float(g.surface_height_m - s_h)
    _, q0 = _obj(world, kind)
    obj_yaw = 2 * math.atan2(q0[3], q0[0])
    out["finger_yaw_vs_object_deg"] = float(math.degrees((goal.finger_yaw_rad - obj_yaw) % math.pi))
    method = out["method"] = goal.method
    # the eye-in-hand grasp is given the laser's object height (its top: where the view is projected)
    if method == "eye_in_hand_2008" and g.target is not None:
        goal = goal.model_copy(update={"object_height_m": max(0.0, min(0.2, float(g.target.top_m) - float(g.surface_height_m)))})
    n_events = len(events)
    t0r, t0w = bus.clock.now(), time.monotonic()
    handle = await grasp.send(goal, timeout_s=180)
    watch = asyncio.ensure_future(_watch_grasp(bus, truth, handle, kind, out))
    res = await handle.result()
    t_result = bus.clock.now()
    if watch.done() and not watch.cancelled():
        watch.exception()   # retrieved: a failed truth wait leaves the fields out, never the trial
    watch.cancel()
    out.update(attempted=True, grasp_robot_s=bus.clock.now() - t0r, grasp_wall_s=time.monotonic() - t0w)
    r = res.result
    if r is not None and r.grasped_m is not None:
        out["grasped_error_m"] = float(math.hypot(r.grasped_m[0] - p0[0], r.grasped_m[1] - p0[1]))
        out["grasped_yaw_vs_object_deg"] = float(math.degrees((r.finger_yaw_used_rad - obj_yaw) % math.pi))
    out["verdict"] = bool(r is not None and r.outcome == "succeeded")
    out["outcome"] = r.outcome if r is not None else res.state
    out["step"] = r.step if r is not None else ""
    out["reason"] = res.reason
    start_pose = world.robot
    world = await _truth_after(bus, truth, 2.0)
    p, _ = _obj(world, kind)
    touching = {c.finger for c in world.gripper_contacts if c.body.startswith(kind)}
    # the base is to stay put through the scan and the grasp (only the arm and the carriage move):
    # a base that slid or turned under the arm's motions moves every point the scan measured
    out["base_moved_m"] = float(math.hypot(world.robot.x_m - start_pose.x_m, world.robot.y_m - start_pose.y_m))
    out["base_turned_deg"] = float(math.degrees(math.remainder(world.robot.theta_rad - start_pose.theta_rad, 2 * math.pi)))
    # lifted by the method's lift less 2 cm (001: 10 cm -> 8 cm; 002: 4 cm -> 2 cm) and still held 2 s later;
    # a grasp the robot called failed (it then opened the fingers): held at its check
    rise = 0.02 if method == "eye_in_hand_2008" else 0.08
    out["truth"] = bool(p[2] > p0[2] + rise and touching)
    chk = out.get("at_check")
    if not out["verdict"] and chk is not None and chk["stamp_s"] <= t_result:
        out["held_at_check"] = bool(chk["pos_m"][2] > p0[2] + rise and chk["touching"])
        out["truth"] = out["truth"] or out["held_at_check"]
    if out["truth"] and out["verdict"]:
        goal = _place_xy(rng, surface, p0[:2])
        pres = await place.run(PlaceGoal(place_m=(*goal, g.surface_height_m), surface_height_m=g.surface_height_m),
                               timeout_s=180)
        world = await _truth_after(bus, truth, 1.0)
        p, q = _obj(world, kind)
        touching = {c.finger for c in world.gripper_contacts if c.body.startswith(kind)}
        out["place_outcome"] = pres.result.outcome if pres.result is not None else pres.state
        out["place_dz_m"], out["place_tilt_deg"], out["place_touching"] = float(p[2] - p0[2]), rest_tilt_deg(kind, q), sorted(touching)
        out["place_truth"] = bool(abs(p[2] - p0[2]) < 0.02 and math.hypot(p[0] - goal[0], p[1] - goal[1]) < 0.03
                                  and out["place_tilt_deg"] < 15.0 and not touching)
        out["place_error_m"] = float(math.hypot(p[0] - goal[0], p[1] - goal[1]))
    sres = await stow.run(StowGoal(), timeout_s=120)
    out["stow_outcome"] = sres.result.outcome if sres.result is not None else sres.state
    out["false_alarms"] = [e.reason for e in events[n_events:]]
    return out


def _grasp_spec():
    from schemas.specs import PERCEPTION_FEATURES

    return PERCEPTION_FEATURES["grasp"]


async def _collision_trial(bus, clients, events, seed, tmp: Path) -> dict:
    grasp, _place, stow, _scan = clients
    path = tmp / f"collision_{seed}.toml"
    path.write_text(_scenario("", "floor", (0, 0), 0, seed, wall=True))
    await _reset(bus, str(path), seed)
    await stow.run(StowGoal(), timeout_s=120)
    n = len(events)
    ab = RD.arm_base_in_base(0.10)[:3, 3]
    a = math.radians(40.0)
    res = await grasp.run(GraspGoal(grasp_m=(ab[0] + 0.28 * math.cos(a), ab[1] + 0.28 * math.sin(a), 0.0),
                                    finger_yaw_rad=0.0, surface_height_m=0.0), timeout_s=180)
    ev = events[n:]
    r = res.result
    return {"seed": seed, "detected": bool(r is not None and r.outcome == "collision"),
            "outcome": r.outcome if r is not None else res.state, "reason": res.reason,
            "peak": max((e.value for e in ev), default=0.0), "kind": ev[0].kind if ev else ""}


async def _held_collision_trial(bus, clients, truth, events, kind: str, seed, tmp: Path) -> dict:
    """A collision while holding: ``kind`` on the floor 28 cm out at -20 deg from the manipulator
    (clear of the open gripper's 20 cm), the collision trials' wall at +20 deg; grasp it
    (perception's feature, as the grasp trials), then place it at +40 deg: the transfer carries it
    into the wall. Detected = the place ended
    ``collision``; which check saw it first is the monitor event's kind."""
    grasp, place, stow, scan = clients
    ab = RD.arm_base_in_base(0.2)[:3, 3]
    a0 = math.radians(-20.0)
    xy = (float(ab[0] + 0.28 * math.cos(a0)), float(ab[1] + 0.28 * math.sin(a0)))
    path = tmp / f"held_collision_{seed}.toml"
    path.write_text(_scenario(kind, "floor", xy, 90.0, seed, wall=True))
    await _reset(bus, str(path), seed)
    out: dict = {"seed": seed, "object": kind, "held": False, "detected": False, "peak": 0.0, "kind": ""}
    world = await _truth_after(bus, truth, 0.5)
    p0, _ = _obj(world, kind)
    click = (float(p0[0]), float(p0[1]), 0.01)
    sc = await scan.run(ScanGoal(preset="grasp", carriage_height_m=0.20, tilt_center_deg=RD.scan_tilt_centre_deg(0.20, click)),
                        timeout_s=120)
    if sc.state != "succeeded":
        return {**out, "reason": f"scan: {sc.reason}"}
    g = await bus.ask(_grasp_spec(), FeatureRequest(click_m=click, scan_id=sc.result.scan_id), timeout=20)
    if g.grasp_m is None or g.finger_yaw_rad is None:
        return {**out, "reason": f"grasp feature: {g.reason}"}
    res = await grasp.run(GraspGoal(grasp_m=g.grasp_m, finger_yaw_rad=g.finger_yaw_rad, surface_height_m=g.surface_height_m,
                                    rule=g.rule or "centroid"), timeout_s=180)
    if res.result is None or res.result.outcome != "succeeded":
        await stow.run(StowGoal(), timeout_s=120)
        return {**out, "reason": f"grasp: {res.reason}"}
    out["held"] = True
    n = len(events)
    a = math.radians(40.0)
    goal = (float(ab[0] + 0.28 * math.cos(a)), float(ab[1] + 0.28 * math.sin(a)))
    pres = await place.run(PlaceGoal(place_m=(*goal, g.surface_height_m), surface_height_m=g.surface_height_m), timeout_s=180)
    ev = events[n:]
    r = pres.result
    out.update(detected=bool(r is not None and r.outcome == "collision"), outcome=r.outcome if r is not None else pres.state,
               reason=pres.reason, peak=max((e.value for e in ev), default=0.0), kind=ev[0].kind if ev else "")
    world = await _truth_after(bus, truth, 0.3)
    out["wall_contact_at_end"] = any(c.body.startswith("wall") for c in world.gripper_contacts)
    await stow.run(StowGoal(), timeout_s=120)
    return out


def _touch_scenario(rng, seed: int) -> tuple[str, np.ndarray, np.ndarray]:
    """A wall where align_wall leaves the robot (seeded alignment error) and a Post-it on it:
    (the scenario, the Post-it's centre in world = base, the wall's true unit normal)."""
    mount_x = float(RD.arm_base_in_base(0.9)[0, 3])
    dist = WALL_STANDOFF_M + float(rng.uniform(-0.03, 0.03))
    yaw = math.radians(float(rng.uniform(-3.0, 3.0)))   # the wall's turn from square
    y_t, z_t = float(rng.uniform(-0.08, 0.08)), float(rng.uniform(0.7, 1.1))
    u = np.array([-math.sin(yaw), math.cos(yaw)])         # along the wall (start -> end): its front faces -x
    n = np.array([-u[1], u[0]])                           # the front normal, toward the robot
    foot = np.array([mount_x + dist, 0.0])
    post = foot + u * (y_t / u[1])                        # on the wall line, at y = y_t
    a, b = post - 1.0 * u, post + 1.0 * u
    lines = [f'name = "bench_touch_{seed}"', f"seed = {seed}", 'floor = "tile"', "",
             "[robot]", "x_m = 0.0", "y_m = 0.0", "yaw_deg = 0.0", "carriage_height_m = 0.50", "",
             "[[walls]]", f"start_m = [{a[0]:.4f}, {a[1]:.4f}]", f"end_m = [{b[0]:.4f}, {b[1]:.4f}]", "height_m = 2.0",
             "thickness_m = 0.10", f"targets_m = [[1.0, {z_t:.3f}]]", ""]
    return "\n".join(lines), np.array([post[0], post[1], z_t]), n


async def _touch_trial(bus, clients, truth, events, rng, seed, tmp: Path, rec: list) -> dict:
    stow, touch = clients[2], clients[4]
    text, post, n = _touch_scenario(rng, seed)
    path = tmp / f"touch_{seed}.toml"
    path.write_text(text)
    await _reset(bus, str(path), seed)
    await _truth_after(bus, truth, 0.5)
    err = math.radians(float(rng.normal(0.0, 1.0)))      # the wall fit's error in the normal
    c, s_ = math.cos(err), math.sin(err)
    normal = (float(c * n[0] - s_ * n[1]), float(s_ * n[0] + c * n[1]))
    rec.clear()                                         # the truth samples of this touch (recorded from here)
    n_events = len(events)
    t0r, t0w = bus.clock.now(), time.monotonic()
    try:
        res = await touch.run(TouchGoal(point_m=tuple(float(v) for v in post), normal_xy=normal), timeout_s=120)
    finally:
        out: dict = {"seed": seed, "point_m": [round(float(v), 4) for v in post], "robot_s": bus.clock.now() - t0r,
                     "wall_s": time.monotonic() - t0w}
    after = await _truth_after(bus, truth, 0.3)
    samples = list(rec)
    r = res.result
    out["outcome"] = r.outcome if r is not None else res.state
    out["step"] = r.step if r is not None else ""
    out["reason"] = res.reason
    out["verdict"] = bool(r is not None and r.outcome == "succeeded")
    u = np.array([-n[1], n[0]])
    pressed = np.array([c.position_m for t in samples for c in t.gripper_contacts
                        if c.body.startswith("wall") and c.normal_force_n > 0.5 and c.position_m is not None])
    out["truth_contacts"] = len(pressed)
    if len(pressed):
        d = pressed.mean(axis=0) - post               # the fingertips' contacts' centroid (both fingers)
        along, up = float(d[:2] @ u), float(d[2])
        out["contact_error_m"] = float(math.hypot(along, up))
        out["contact_along_up_m"] = [round(along, 4), round(up, 4)]
        inside = bool(abs(along) < POSTIT_HALF_M and abs(up) < POSTIT_HALF_M)
    else:
        inside = False
    left = any(c.body.startswith("wall") for c in after.gripper_contacts)
    out["truth"] = bool(inside and not left)
    out["left_on_wall"] = left
    if r is not None and r.contact_m is not None:
        out["reported_error_m"] = float(np.linalg.norm(np.subtract(r.contact_m, post)))
        out["contact_force_n"] = float(r.contact_force_n)
    out["collision_stops"] = [e.reason for e in events[n_events:]]
    sres = await stow.run(StowGoal(), timeout_s=60)
    out["stow_outcome"] = sres.result.outcome if sres.result is not None else sres.state
    return out


async def _main(args) -> dict:
    rng = np.random.default_rng(args.seed)
    objects = [o for o in args.objects.split(",") if o]
    surfaces = [s for s in args.surfaces.split(",") if s]
    trials, collisions, touches, held_collisions = [], [], [], []
    t_wall = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench-manip-") as tmpd:
        tmp = Path(tmpd)
        first = tmp / "start.toml"
        first.write_text(_scenario("", "floor", (0, 0), 0, args.seed))
        # the trials' scenario files are written here: the sim loads them from this folder only (scenario_dirs)
        async with local_stack(apply_overrides({"sim": {"speed": "max", "scenario": str(first), "scenario_dirs": [str(tmp)]},
                                                "perception": {}, "manipulation": {}}, args.set),
                               namespace=f"benchmanip{os.getpid()}") as bus:
            bus.clock = Clock(bus)
            truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
            events: list[ArmMonitorEvent] = []
            bus.subscribe(bus.keys.service("manipulation", "monitor"), ArmMonitorEvent, Fifo(256), events.append)
            clients = (ActionClient(bus, MANIP_GRASP), ActionClient(bus, MANIP_PLACE), ActionClient(bus, MANIP_STOW),
                       ActionClient(bus, PERCEPTION_SCAN))
            seed = args.seed
            for kind in objects:
                for surface in surfaces:
                    for _ in range(args.trials):
                        seed += 1
                        try:
                            trials.append(await _trial(bus, clients, truth, events, kind, surface, rng, seed, tmp,
                                                       args.method, not args.far, args.unsegmented))
                        except Exception as exc:  # a trial that broke is reported, not hidden
                            trials.append({"object": kind, "surface": surface, "seed": seed, "attempted": False,
                                           "reason": f"bench error: {exc!r}"})
                        if not args.quiet:
                            print(_line(trials[-1]), flush=True)
            for i in range(args.collisions):
                seed += 1
                collisions.append(await _collision_trial(bus, clients, events, seed, tmp))
                if not args.quiet:
                    print(f"  collision trial {i + 1}: {collisions[-1]}", flush=True)
            held_kinds = [o for o in args.held_collision_objects.split(",") if o]
            for i in range(args.held_collisions):
                seed += 1
                kind = held_kinds[i % len(held_kinds)]
                try:
                    held_collisions.append(await _held_collision_trial(bus, clients, truth, events, kind, seed, tmp))
                except Exception as exc:  # a trial that broke is reported, not hidden
                    held_collisions.append({"seed": seed, "object": kind, "held": False, "detected": False, "peak": 0.0,
                                            "kind": "", "reason": f"bench error: {exc!r}"})
                if not args.quiet:
                    print(f"  held collision trial {i + 1}: {held_collisions[-1]}", flush=True)
            for c in clients:
                await c.close()
        if args.touches:
            # the touch trials on a stack of their own at a bounded sim speed: a guarded approach
            # needs its sensors more often than the sim at speed max on two loaded cores gives them
            async with local_stack({"sim": {"speed": args.touch_speed, "scenario": str(first),
                                            "scenario_dirs": [str(tmp)]}, "manipulation": {}},
                                   namespace=f"benchtouch{os.getpid()}") as bus:
                bus.clock = Clock(bus)
                truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
                events = []
                bus.subscribe(bus.keys.service("manipulation", "monitor"), ArmMonitorEvent, Fifo(256), events.append)
                touch_rec: list[Truth] = []
                bus.subscribe(bus.keys.sim_truth("state"), Truth, Fifo(512), touch_rec.append)
                clients = (None, None, ActionClient(bus, MANIP_STOW), None, ActionClient(bus, MANIP_TOUCH))
                touch_rng = np.random.default_rng([args.seed, 3])   # the same walls whatever grasp trials ran
                for i in range(args.touches):
                    seed += 1
                    try:
                        touches.append(await _touch_trial(bus, clients, truth, events, touch_rng, seed, tmp, touch_rec))
                    except Exception as exc:  # a trial that broke is reported, not hidden
                        touches.append({"seed": seed, "truth": False, "verdict": False, "outcome": "bench_error",
                                        "reason": f"bench error: {exc!r}"})
                    if not args.quiet:
                        t = touches[-1]
                        print(f"  touch {i + 1}: truth {'TOUCHED' if t['truth'] else 'missed'}, robot says {t['outcome']} "
                              f"({t.get('step', '')}); contact {100 * t.get('contact_error_m', float('nan')):.1f} cm from the "
                              f"click (robot's own {100 * t.get('reported_error_m', float('nan')):.1f} cm), "
                              f"{t.get('robot_s', 0):.1f} s robot; {t.get('reason', '')}", flush=True)
                for c in clients:
                    if c is not None:
                        await c.close()
    out = _summary(trials, collisions, time.monotonic() - t_wall, args, touches)
    held = [c for c in held_collisions if c["held"]]
    out.update(held_collision_trials=len(held), held_collision_detected=sum(c["detected"] for c in held),
               held_collision_kinds=[c["kind"] for c in held], held_collision_peak=[round(c["peak"], 2) for c in held],
               held_collision_log=held_collisions)
    return out


def _line(t: dict) -> str:
    if not t.get("attempted"):
        return f"  {t['object']:15s} {t['surface']:5s} not attempted: {t.get('reason', '')}"
    return (f"  {t['object']:15s} {t['surface']:5s} [{'click (nothing segmented)' if t.get('fallback') else 'feature'} "
            f"{100 * t['feature_error_m']:.1f} cm off, surface "
            f"{1000 * t['surface_error_m']:+.0f} mm, fingers {t['finger_yaw_vs_object_deg']:.0f} deg to the object's x] "
            f"truth {'held' if t['truth'] else 'MISSED':6s} robot says "
            f"{t['outcome']:9s} ({t['step']}) {t['grasp_robot_s']:5.1f} s robot / {t['grasp_wall_s']:4.1f} s wall"
            + (f"  place {t.get('place_outcome')} truth {t.get('place_truth')} ({100 * t.get('place_error_m', 0):.1f} cm, "
               f"tilt {t.get('place_tilt_deg', 0):.0f} deg, {100 * t.get('place_dz_m', 0):+.1f} cm up"
               + (f", touching {t['place_touching']}" if t.get("place_touching") else "") + ")"
               if "place_outcome" in t else "")
            + (f"  pads {100 * t['pads_offset_at_close_m']:+.1f} cm across, {100 * t['pads_height_at_close_m']:.1f} cm up "
               f"(left {1000 * t.get('pads_dz_at_close_m', float('nan')):+.1f} mm above right) at the close"
               if "pads_offset_at_close_m" in t else "")
            + ("  HELD AT THE CHECK (then let go)" if t.get("held_at_check") else "")
            + (f"  BASE MOVED {100 * t['base_moved_m']:.1f} cm, {t['base_turned_deg']:+.2f} deg"
               if t.get("base_moved_m", 0.0) > 0.002 or abs(t.get("base_turned_deg", 0.0)) > 0.1 else "")
            + (f"  FALSE ALARMS {t['false_alarms']}" if t.get("false_alarms") else ""))


def _touch_summary(touches: list[dict]) -> dict:
    errs = [t["contact_error_m"] for t in touches if "contact_error_m" in t]
    reported = [t["reported_error_m"] for t in touches if "reported_error_m" in t]
    times = [t["robot_s"] for t in touches if t.get("verdict")]
    return {
        "touch_trials": len(touches),
        "touch_success_rate": (sum(t["truth"] for t in touches) / len(touches)) if touches else 0.0,
        "touch_robot_success_rate": (sum(t["verdict"] for t in touches) / len(touches)) if touches else 0.0,
        "touch_verdict_agreement": (sum(t["truth"] == t["verdict"] for t in touches) / len(touches)) if touches else 0.0,
        "touch_contact_error_p50_m": float(np.median(errs)) if errs else None,
        "touch_contact_error_max_m": float(np.max(errs)) if errs else None,
        "touch_reported_error_p50_m": float(np.median(reported)) if reported else None,
        "touch_time_p50_s": float(np.median(times)) if times else None,
        "touch_collision_stops": sum(len(t.get("collision_stops", [])) for t in touches),
        "touch_log": touches,
    }


def _summary(trials, collisions, wall_s, args, touches=()) -> dict:
    att = [t for t in trials if t.get("attempted")]
    by: dict[str, dict] = {}
    for t in trials:
        key = f"{t['object']}/{t['surface']}"
        d = by.setdefault(key, {"trials": 0, "attempted": 0, "held": 0, "robot_said_held": 0})
        d["trials"] += 1
        if t.get("attempted"):
            d["attempted"] += 1
            d["held"] += int(t["truth"])
            d["robot_said_held"] += int(t["verdict"])
    places = [t for t in att if "place_outcome" in t]
    fa = sum(len(t.get("false_alarms", [])) for t in att)
    times = [t["grasp_robot_s"] for t in att]
    walls = [t["grasp_wall_s"] for t in att]
    return {
        "seed": args.seed,
        "method": args.method,
        "unsegmented": args.unsegmented,
        "fallback_grasps": sum(bool(t.get("fallback")) for t in trials),
        "fallback_held": sum(bool(t.get("fallback") and t.get("truth")) for t in trials),
        "near": not args.far,
        "overrides": list(args.set),
        "trials": len(trials),
        "attempted": len(att),
        "grasp_success_rate": (sum(t["truth"] for t in att) / len(att)) if att else 0.0,
        "grasp_success_rate_of_all_trials": (sum(t.get("truth", False) for t in trials) / len(trials)) if trials else 0.0,
        "grasp_success_by_object": {k: (v["held"] / v["attempted"] if v["attempted"] else None) for k, v in by.items()},
        "by_object": by,
        "verdict_agreement": (sum(t["truth"] == t["verdict"] for t in att) / len(att)) if att else 0.0,
        "false_successes": sum(t["verdict"] and not t["truth"] for t in att),
        "false_failures": sum(t["truth"] and not t["verdict"] for t in att),
        "place_trials": len(places),
        "place_success_rate": (sum(t["place_truth"] for t in places) / len(places)) if places else 0.0,
        "collision_trials": len(collisions),
        "collision_detected": sum(c["detected"] for c in collisions),
        "collision_peak_deviation": [round(c["peak"], 2) for c in collisions],
        "false_alarms": fa,
        "false_alarm_motions": len(att) * 3,
        "grasp_time_p50_s": float(np.median(times)) if times else None,
        "steps_ended": {k: sum(1 for t in att if t.get("step") == k) for k in sorted({t.get("step", "") for t in att})},
        "grasp_wall_p50_s": float(np.median(walls)) if walls else None,
        "wall_s": round(wall_s, 1),
        "trial_log": trials,
        "collision_log": collisions,
        **_touch_summary(list(touches)),
    }


def _cm(v) -> str:
    return "-" if v is None else f"{100 * v:.1f} cm"


def report(r: dict) -> str:
    lines = [f"manipulation bench (seed {r['seed']}): {r['attempted']}/{r['trials']} grasps attempted, "
             f"success {100 * r['grasp_success_rate']:.0f} % (truth), verdict agreement {100 * r['verdict_agreement']:.0f} % "
             f"({r['false_successes']} false successes, {r['false_failures']} false failures)",
             f"place {100 * r['place_success_rate']:.0f} % of {r['place_trials']}; collisions detected "
             f"{r['collision_detected']}/{r['collision_trials']} (peaks {r['collision_peak_deviation']})"
             + (f", while holding {r['held_collision_detected']}/{r['held_collision_trials']} (first check "
                f"{r['held_collision_kinds']}, peaks {r['held_collision_peak']})" if r.get("held_collision_trials") else "")
             + "; false alarms "
             f"{r['false_alarms']} over {r['false_alarm_motions']} motions; grasp p50 {r['grasp_time_p50_s']} s robot, "
             f"{r['grasp_wall_p50_s']} s wall; {r['wall_s']} s in all",
             f"touch {100 * r['touch_success_rate']:.0f} % of {r['touch_trials']} (truth: pressed within the Post-it; "
             f"003 Fig. 10: 80 %), robot said {100 * r['touch_robot_success_rate']:.0f} %, contact "
             f"{_cm(r['touch_contact_error_p50_m'])} from the click (p50, max {_cm(r['touch_contact_error_max_m'])}), "
             f"{r['touch_collision_stops']} collision stops", "",
             "| object / surface | trials | attempted | held (truth) | robot said held |", "|---|---|---|---|---|"]
    for k, v in r["by_object"].items():
        lines.append(f"| {k} | {v['trials']} | {v['attempted']} | {v['held']} | {v['robot_said_held']} |")
    return "\n".join(lines)


def run(argv: list[str]) -> dict:
    ap = argparse.ArgumentParser(prog="elle bench manipulation", description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default=",".join(DEFAULT_OBJECTS))
    ap.add_argument("--surfaces", default="floor,table")
    ap.add_argument("--trials", type=int, default=1, help="per object and surface")
    ap.add_argument("--collisions", type=int, default=3)
    ap.add_argument("--held-collisions", type=int, default=0,
                    help="collision trials while holding: grasp an object, then place it through a wall")
    ap.add_argument("--held-collision-objects", default="hand_towel,tv_remote",
                    help="what the held-collision trials hold (in turn)")
    ap.add_argument("--touches", type=int, default=10, help="touch trials (003 sec IV-A)")
    ap.add_argument("--touch-speed", type=float, default=2.0, help="the sim's speed for the touch trials")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--method", default="overhead_2009", choices=("overhead_2009", "eye_in_hand_2008"),
                    help="the grasp: 001 sec 4.4.1's overhead grasp or 002 sec 4.4's eye-in-hand grasp")
    ap.add_argument("--unsegmented", default="eye_in_hand", choices=("eye_in_hand", "refuse"),
                    help="nothing segmented near the click on a flat surface: the eye-in-hand grasp at the click (the "
                         "executive's default, executive.unsegmented_grasp) or not attempted (001; the benches before "
                         "2026-12-24)")
    ap.add_argument("--far", action="store_true", help="floor objects 20-30 cm from the manipulator (the bench before "
                    "2026-12-15) instead of 17-20 cm, where Fine Navigation leaves them (001 sec 4.3.3)")
    ap.add_argument("--set", action="append", default=[], metavar="SERVICE.KEY=VALUE",
                    help="a config override of the grasp trials' stack, e.g. perception.algorithms.segmentation.noise_filter=none")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--json", action="store_true", help="(handled by the cli; accepted here too)")
    args = ap.parse_args(argv)
    args.quiet = args.quiet or "--json" in argv
    return asyncio.run(_main(args))


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(run(sys.argv[1:]), indent=2))
