"""Stage checks shared by the protocols: each takes (ctx, outcomes) and returns
(ok | None, detail, failure class, values); None = the stage is not in the timeline."""

from __future__ import annotations

import math
from typing import Any

from eval.harness.core import base_to_world, classify_text, is_software, world_to_base
from eval.protocols.base import DROVE_INSTEAD, step_any, step_done


def surface(ctx, outcomes):
    """Surface detection (001 sec 4.3.2): Medium Navigation found the edge (elevated), or the
    floor was taken for the floor (Coarse Navigation reached, the floor cascade)."""
    elevated = (ctx.spec.surface_height_m or 0.0) > 0.3
    name = "Medium Navigation" if elevated else "Coarse Navigation"
    s = step_done(outcomes, name)
    if s is not None:
        chose = outcomes[0].get("behaviour", "") if outcomes else ""
        right = ("Table" in chose) == elevated or not chose
        detail, values = surface_estimate(ctx)
        err = values.get("height_error_m")
        if right and err is not None and abs(err) >= SURFACE_OK_M:
            right = False     # a surface, but not the one the user pointed at
        return right, f"{name}: done; the executive chose {chose or '(none yet)'}{detail}", "perception: surface", values
    s = step_any(outcomes, name)
    return None, f"{name}: {s.get('outcome')} {s.get('detail', '')}" if s else f"{name} not in the timeline", "", {}


SURFACE_OK_M = 0.025   # the estimate within 2.5 cm of the true top is the right surface (as the stages driver)


def surface_estimate(ctx) -> tuple[str, dict[str, Any]]:
    """The height the robot estimated, from navigation's published results (drivers.watch_nav_results):
    Fine Navigation's when it came from its grasp scan (the robot's final estimate, as 001 sec 4.2.1
    refines it after the approach), else Medium Navigation's edge scan. (detail, values)."""
    results = getattr(ctx, "nav_results", [])
    true_h = ctx.spec.surface_height_m if ctx.spec.surface_height_m is not None else 0.0
    medium = [r for n, _, r in results if n == "medium" and r.get("outcome") in ("reached", "obstacle")]
    fine = [r for n, _, r in results if n == "fine" and r.get("surface_height_m") is not None
            and str(r.get("surface_source", "")).startswith("grasp_scan")]
    values: dict[str, Any] = {}
    parts = []
    if medium:
        h = float(medium[0]["surface_height_m"])
        values.update(edge_height_m=h, edge_height_error_m=h - true_h)
        parts.append(f"the edge scan's surface {h:.4f} m ({(h - true_h) * 1000:+.1f} mm)")
    if fine:
        h = float(fine[-1]["surface_height_m"])
        values.update(height_m=h, height_error_m=h - true_h)
        parts.append(f"the grasp scan's {h:.4f} m ({(h - true_h) * 1000:+.1f} mm)")
    elif medium:
        values.update(height_m=values["edge_height_m"], height_error_m=values["edge_height_error_m"])
    if not parts:
        return "", values
    return "; " + ", ".join(parts) + f", truth {true_h:.3f} m", values


def approach(ctx, outcomes):
    """Fine Navigation done and, by truth at its end, the target inside the 001 Fig. 8 workspace."""
    s = step_done(outcomes, "Fine Navigation")
    if s is None:
        s = step_any(outcomes, "Fine Navigation")
        return None, f"Fine Navigation: {s.get('outcome')} {s.get('detail', '')}" if s else "Fine Navigation not in the timeline", "", {}
    tr = ctx.truth.at(s.get("ended_s") or s.get("started_s"))
    inside, r, a = ctx.target_in_workspace(tr)
    return inside, f"truth at its end: the target {r * 100:.1f} cm, {math.degrees(a):.0f} deg from the manipulator", \
        "navigation: off target", {"target_radius_m": r, "target_angle_deg": math.degrees(a)}


def grasp(ctx, outcomes):
    """The grasp step done and the object held by truth (both fingers on it, 3 cm above where it lay)."""
    s = step_any(outcomes, "grasp")
    if s is None:
        chose = outcomes[0].get("behaviour", "") if outcomes else ""
        if chose == "Follow_Laserpoint" and ctx.spec.target:
            # 003 Fig. 2: a floor click with no object found near it is a point to drive to
            return False, DROVE_INSTEAD, "perception: segmentation", {}
        return None, "grasp not in the timeline", "", {}
    # lifted: judged when the grasp step ended; still held (both fingers on it): when the behaviour
    # that grasped ended (after the back-away and the carry, which may lower the object below where
    # it lay), not later: a later behaviour (the delivery) lets go of it
    ended = next((o for o in outcomes if any(st is s for st in o.get("steps", []))), {})
    at = (ended.get("header") or {}).get("stamp_s") or None
    step_end = s.get("ended_s") or at
    held, how = ctx.held(ctx.start_z[ctx.spec.target], step_end)
    if held and at is not None and step_end is not None and at > step_end:
        kept, how_kept = ctx.held(ctx.start_z[ctx.spec.target], at, min_lift_m=-math.inf)
        held, how = kept, f"{how} at the grasp's end; {how_kept} at the behaviour's end"
    if s.get("outcome") == "cancelled":    # the executive stopped it (a monitor's fault, a stop): not the grasp's verdict
        return None, f"the grasp step was cancelled (truth: {how})", "", {}
    said = s.get("outcome") == "done"
    where, values = grasp_point(ctx, s)
    if held and said:
        return True, f"truth: {how}{where}", "", values
    if held != said:
        return False, f"truth: {how}; the grasp step {s.get('outcome')}{where}", "grasp: false verdict", values
    if s.get("outcome") in ("failed",) and is_software(classify_text(s.get("detail", ""), "grasp")):
        return None, s.get("detail", ""), "", values     # not tried: the stack could not (not available / running / built)
    tr = ctx.truth.latest
    o = ctx.object_truth(ctx.spec.target, tr)
    moved = math.dist(o.pose.position_m[:2], _start_xy(ctx))
    return False, f"truth: {how}{where}", "grasp: slip" if moved > 0.03 else "grasp: miss", values


def grasp_point(ctx, step: dict) -> tuple[str, dict[str, Any]]:
    """Where the gripper went down (manipulation's published grasp result during the grasp step,
    ``grasped_m`` in base; drivers.watch_nav_results) against the target's true centre where it lay,
    by truth at the result's time: ("; went down N cm from the object's centre", values)."""
    t0, t1 = step.get("started_s"), step.get("ended_s")
    res = [(t, r) for _, t, r in getattr(ctx, "grasp_results", [])
           if r.get("grasped_m") is not None and (t0 is None or t >= t0 - 1.0) and (t1 is None or t <= t1 + 1.0)]
    if not res or not hasattr(ctx, "start_xy"):
        return "", {}
    t, r = res[-1]
    tr = ctx.truth.at(t) or ctx.truth.latest
    gw = base_to_world((tr.robot.x_m, tr.robot.y_m, tr.robot.theta_rad), r["grasped_m"])
    err = math.dist(gw[:2], _start_xy(ctx))
    return f"; went down {err * 100:.1f} cm from the object's centre", {"grasp_point_error_m": err}


def _start_xy(ctx) -> tuple[float, float]:
    return ctx.start_xy[ctx.spec.target] if hasattr(ctx, "start_xy") else (0.0, 0.0)


def delivered(ctx, outcomes):
    """Deliver_To_Person ended succeeded, and by truth the object is out of the gripper within
    0.8 m (horizontal) of the seated person."""
    o = next((x for x in outcomes if x.get("behaviour") == "Deliver_To_Person"), None)
    if o is None:
        return None, "no delivery behaviour ran", "", {}
    tr = ctx.truth.latest
    obj = ctx.object_truth(ctx.spec.target, tr)
    p = ctx.scenario.person
    d = math.hypot(obj.pose.position_m[0] - p.x_m, obj.pose.position_m[1] - p.y_m)
    free = not any(c.body == ctx.spec.target for c in tr.gripper_contacts)
    ok = o.get("outcome") == "succeeded" and free and d < 0.8
    if o.get("outcome") != "succeeded":
        return None, f"Deliver_To_Person {o.get('outcome')}: {o.get('reason', '')}", "", {}
    return ok, f"truth: the object {d:.2f} m from the person, {'released' if free else 'still held'}", "manipulation: delivery", \
        {"distance_to_person_m": d}


def placed(ctx, outcomes):
    """Deliver_To_Table succeeded and by truth the object rests on a surface top, released."""
    o = next((x for x in outcomes if x.get("behaviour") == "Deliver_To_Table"), None)
    if o is None:
        return None, "no placing behaviour ran", "", {}
    if o.get("outcome") != "succeeded":
        return None, f"Deliver_To_Table {o.get('outcome')}: {o.get('reason', '')}", "", {}
    tr = ctx.truth.latest
    obj = ctx.object_truth(ctx.spec.target, tr)
    x, y, z = obj.pose.position_m
    spec = object_spec_of(ctx, ctx.spec.target)
    # the object's lowest point, not its frame's origin (its bottom centre): a remote put down on its
    # end rests on the table with its origin 7-9 cm above the top
    low, tilt = (z, 0.0) if spec is None else (lowest_point_z(spec, obj.pose), tilt_deg(obj.pose))
    # the selected table (003 sec V: "placed the object stably on the selected surface"): the scene's
    # place table when it has one, else any table top
    chosen = [s for s in ctx.scenario.surfaces if s.name == "place_table"] or \
        [s for s in ctx.scenario.surfaces if s.spec().kind != "floor"]
    on = any(abs(low - s.spec().top_z_m) < 0.03 and _over_top(s, x, y) for s in chosen)
    free = not any(c.body == ctx.spec.target for c in tr.gripper_contacts)
    # stably: at rest, not tipping over or sliding (the same object half a second of robot time before)
    before = ctx.object_truth(ctx.spec.target, ctx.truth.at(tr.header.stamp_s - REST_WINDOW_S))
    moved = 0.0 if before is None else math.dist(before.pose.position_m, obj.pose.position_m)
    still = moved <= REST_MOVE_M
    where = "on the selected table" if on else "not on the selected table"
    return on and free and still, f"truth: the object at ({x:.2f}, {y:.2f}, {z:.3f}) m, its lowest point at {low:.3f} m, " \
        f"tilted {tilt:.0f} deg ({where}), {'released' if free else 'still held'}" \
        f"{'' if still else f', still moving ({moved * 100:.1f} cm in {REST_WINDOW_S:.1f} s)'}", "manipulation: place", \
        {"lowest_z_m": low, "tilt_deg": tilt, "moved_m": moved}


REST_WINDOW_S = 0.5     # robot s: an object placed stably has not moved over this
REST_MOVE_M = 0.01


def object_spec_of(ctx, name: str):
    """The scene's object instance's spec (its parts, scaled), or None when the scene has no such one."""
    from services.sim.scenario import resolve_objects

    return next((o.object_spec() for o in resolve_objects(ctx.scenario) if o.name == name), None)


def _rot(quat_wxyz) -> "np.ndarray":
    from scipy.spatial.transform import Rotation

    w, x, y, z = quat_wxyz
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def tilt_deg(pose) -> float:
    """The angle (deg) between the object's up axis and the world's."""
    return math.degrees(math.acos(max(-1.0, min(1.0, float(_rot(pose.quat_wxyz)[2, 2])))))


def lowest_point_z(spec, pose) -> float:
    """The world z (m) of an object's lowest point at ``pose`` (its frame: the bottom centre), from
    its parts: boxes by their corners, cylinders by their rims, capsules and spheres by their
    radius below their lowest axis point (an ellipsoid by its bounding box)."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    R, t = _rot(pose.quat_wxyz), np.asarray(pose.position_m, float)
    low = math.inf
    for p in spec.parts:
        Rp = Rotation.from_euler("XYZ", p.euler).as_matrix()     # MJCF's default eulerseq: intrinsic x, y, z
        c = np.asarray(p.pos, float)
        if p.type in ("box", "ellipsoid"):
            hx, hy, hz = p.size[:3]
            local = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            r = 0.0
        elif p.type == "cylinder":
            a = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)
            rim = np.stack([p.size[0] * np.cos(a), p.size[0] * np.sin(a)], axis=1)
            local = np.vstack([np.column_stack([rim, np.full(len(a), sz * p.size[1])]) for sz in (-1, 1)])
            r = 0.0
        elif p.type == "capsule":
            local, r = np.array([[0.0, 0.0, -p.size[1]], [0.0, 0.0, p.size[1]]]), p.size[0]
        else:   # sphere
            local, r = np.zeros((1, 3)), p.size[0]
        world = (R @ (c + local @ Rp.T).T).T + t
        low = min(low, float(world[:, 2].min()) - r)
    return low


def _over_top(surf, x: float, y: float) -> bool:
    """Whether a world point lies over a surface's top (its bounding box in its own frame, 2 cm margin)."""
    spec = surf.spec()
    c, s = math.cos(math.radians(surf.yaw_deg)), math.sin(math.radians(surf.yaw_deg))
    lx, ly = c * (x - surf.x_m) + s * (y - surf.y_m), -s * (x - surf.x_m) + c * (y - surf.y_m)
    if spec.kind == "circular_table":
        return math.hypot(lx, ly) <= spec.radius_m + 0.02
    back = spec.depth_m / 2
    half_w = spec.width_m / 2
    return -spec.front_offset_m - 0.02 <= lx <= back + 0.02 and abs(ly) <= half_w + 0.02


def drove(ctx, outcomes):
    """Follow_Laserpoint succeeded and by truth the robot's front is within 0.3 m of the point."""
    o = next((x for x in outcomes if x.get("behaviour") == "Follow_Laserpoint"), None)
    if o is None:
        return None, "no Follow_Laserpoint ran", "", {}
    if o.get("outcome") != "succeeded":
        return None, f"Follow_Laserpoint {o.get('outcome')}: {o.get('reason', '')}", "", {}
    tr = ctx.truth.latest
    front = ctx.rd.base.footprint_length_m / 2
    pb = world_to_base((tr.robot.x_m, tr.robot.y_m, tr.robot.theta_rad), ctx.scenario.target_point_m)
    d = math.hypot(pb[0] - front, pb[1])
    return d < 0.3, f"truth: the robot's front {d * 100:.0f} cm from the point", "navigation: off target", {"error_m": d}


def touched(ctx, outcomes):
    """Reachout_And_Touch succeeded and by truth a finger touched the wall during the behaviour."""
    o = next((x for x in outcomes if x.get("behaviour") == "Reachout_And_Touch"), None)
    if o is None:
        return None, "no Reachout_And_Touch ran", "", {}
    if o.get("outcome") != "succeeded":
        return None, f"Reachout_And_Touch {o.get('outcome')}: {o.get('reason', '')}", "", {}
    hit = any(c.body.startswith("wall") for t in ctx.truth.samples for c in t.gripper_contacts)
    return hit, "truth: a finger touched the wall" if hit else "truth: no finger touched the wall", "manipulation: touch", {}


def behaviour_chosen(expected: str):
    def check(ctx, outcomes: list[dict[str, Any]]):
        if not outcomes:
            return None, "no behaviour ran", "", {}
        b = outcomes[0].get("behaviour", "")
        if not b:
            return None, "no behaviour chosen", "", {}
        return b == expected, f"the executive chose {b}", "perception: surface", {}
    return check
