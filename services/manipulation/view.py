"""Keep a point in the cameras' view: the carriage height at which the folded arm (and what the
gripper holds) stays out of the lines of sight from the omni and stereo cameras to the point.

Not in the papers. EL-E's two-step approach (002 sec 4.2) drives to 1.0 m short of a click and
asks for a second click, which the interface finds in the omni camera's view and triangulates
with the stereo pair. The stowed arm rides the carriage: navigation drives with the carriage at
its screen height (0.9 m), where the folded elbow stands ~1.35 m high and the folded fingertips
(and a held object, pointing forward along the fingers) ~1.17 m high, 0.27-0.74 m ahead of the
base -- right in the line from the omni camera (1.45 m) down to a table top 1.0 m ahead. The
place trials' second click went unseen, or was found on the held object, so (issue 13, session 7).

Pure numpy. Geometry in ``base`` (x forward, y left, z up, metres); a carriage height is the
laser tilt axis above the floor (robot description).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.common.kinematics import fk_chain_in_arm_base
from services.common.robot import RobotDescription
from services.manipulation.kinematics import fingertips_in_base

_FINGER_MARGIN_M = 0.005  # the hand's sphere: the palm's half height and the fingers' pads beside it


@dataclass(frozen=True)
class Occluder:
    """A sphere of the folded arm (or the held object) at carriage height 0, in ``base``."""

    centre_m: np.ndarray
    radius_m: float


def folded_occluders(q_rad, rd: RobotDescription, *, holding: bool, held_reach_m: float, held_radius_m: float,
                     step_m: float = 0.02) -> list[Occluder]:
    """Spheres along the arm's links in the pose ``q_rad`` with the carriage at 0 (add the carriage
    height to z): the arm's column, upper arm, forearm, the hand to the fingertips, and when
    ``holding`` the held object, reaching ``held_reach_m`` past the fingertips along the fingers
    with radius ``held_radius_m``."""
    ab = rd.arm_base_in_base(0.0)[:3, 3]
    shoulder_t, elbow_t, wrist_t, _ = fk_chain_in_arm_base(q_rad, rd.arm)
    shoulder, elbow, wrist = (ab + t[:3, 3] for t in (shoulder_t, elbow_t, wrist_t))
    approach = wrist_t[:3, 0]
    tips = fingertips_in_base(q_rad, 0.0, rd)
    radii = rd.arm.link_radii_m  # the robot description's collision capsules, the sim model's too
    segs = [(ab, shoulder, radii[0]), (shoulder, elbow, radii[1]), (elbow, wrist, radii[2]),
            (wrist, tips, rd.gripper.palm_half_height_m + _FINGER_MARGIN_M)]
    if holding:
        segs.append((tips - approach * 0.03, tips + approach * held_reach_m, held_radius_m))
    out: list[Occluder] = []
    for p0, p1, r in segs:
        n = max(1, int(np.ceil(np.linalg.norm(p1 - p0) / step_m)))
        out += [Occluder(p0 + (p1 - p0) * k / n, r) for k in range(n + 1)]
    return out


def view_cameras_m(rd: RobotDescription) -> list[np.ndarray]:
    """The cameras a second click needs, in ``base``: the omni camera (detection, 002 sec 4.1) and
    the stereo pair's two cameras (triangulation) at the head's neutral pose."""
    left, right = rd.stereo_in_base(0.0, 0.0)
    return [rd.omni_in_base()[:3, 3], left[:3, 3], right[:3, 3]]


def blocked_carriage_intervals(point_base_m, occluders: list[Occluder], cameras_m: list[np.ndarray], *,
                               clearance_m: float) -> list[tuple[float, float]]:
    """The carriage heights ``(lo, hi)`` at which an occluder (lifted by the carriage) comes within
    ``clearance_m`` of a camera's line of sight to the point (one interval per occluder and camera
    whose sphere the line passes)."""
    p = np.asarray(point_base_m, float)
    blocked: list[tuple[float, float]] = []
    for cam in cameras_m:
        d = p - cam
        dxy2 = float(d[0] ** 2 + d[1] ** 2)
        if dxy2 < 1e-6:
            continue
        for o in occluders:
            c = o.centre_m
            s = float(((c[0] - cam[0]) * d[0] + (c[1] - cam[1]) * d[1]) / dxy2)
            if not 0.0 < s < 1.0:
                continue  # behind the camera or past the point
            lateral = float(np.hypot(cam[0] + s * d[0] - c[0], cam[1] + s * d[1] - c[1]))
            r = o.radius_m + clearance_m
            if lateral >= r:
                continue
            half = float(np.sqrt(r * r - lateral * lateral))
            z_ray = float(cam[2] + s * d[2])
            blocked.append((z_ray - c[2] - half, z_ray - c[2] + half))
    return blocked


def _lowest_carriage_m(occluders: list[Occluder], rd: RobotDescription, floor_clearance_m: float) -> float:
    return max(rd.zenither.min_height_m, max(floor_clearance_m + o.radius_m - o.centre_m[2] for o in occluders))


def clear_view_carriage_m(point_base_m, carriage_m: float, occluders: list[Occluder], cameras_m: list[np.ndarray],
                          rd: RobotDescription, *, clearance_m: float, floor_clearance_m: float) -> float | None:
    """The carriage height nearest ``carriage_m`` at which no occluder (lifted by the carriage)
    comes within ``clearance_m`` of any camera's line of sight to the point (it passes below or
    above every such line); None when the view is clear at ``carriage_m`` already. Heights within
    the zenither's range only, and none so low that an occluder comes within ``floor_clearance_m``
    of the floor; when no height clears the view, the lowest one (the held object farthest below
    a table top's line of sight)."""
    blocked = blocked_carriage_intervals(point_base_m, occluders, cameras_m, clearance_m=clearance_m)
    lowest = _lowest_carriage_m(occluders, rd, floor_clearance_m)
    highest = rd.zenither.max_height_m

    def free(h: float) -> bool:
        return lowest - 1e-9 <= h <= highest + 1e-9 and not any(lo < h < hi for lo, hi in blocked)

    if free(carriage_m):
        return None
    candidates = [lowest, highest] + [e for lo, hi in blocked for e in (lo - 1e-3, hi + 1e-3)]
    ok = [h for h in candidates if free(h)]
    if not ok:
        return float(lowest)
    return float(min(ok, key=lambda h: (abs(h - carriage_m), h)))


@dataclass(frozen=True)
class CarryView:
    """`carry_carriage_m`'s answer: the height to move to (None: stay), and how many of the points
    are in view there and at the current height."""

    carriage_m: float | None
    in_view: int
    in_view_before: int
    total: int


def carry_carriage_m(points_base_m, carriage_m: float, occluders: list[Occluder], cameras_m: list[np.ndarray],
                     rd: RobotDescription, *, clearance_m: float, floor_clearance_m: float) -> CarryView:
    """Carrying an object with the arm as it is (not folded): the carriage height, within the
    zenither's range and the floor clearance, at which the arm and the held object are out of the
    cameras' lines of sight to the most of ``points_base_m`` (the nearest such height to
    ``carriage_m``). Stays (``carriage_m`` None) when the current height sees as many. The current
    height is judged by the lines of sight only: a pose the grasp left near the floor is not moved
    for the floor clearance."""
    pts = [np.asarray(p, float) for p in points_base_m]
    per_point = [blocked_carriage_intervals(p, occluders, cameras_m, clearance_m=clearance_m) for p in pts]
    lowest = _lowest_carriage_m(occluders, rd, floor_clearance_m)
    highest = rd.zenither.max_height_m

    def seen(h: float) -> int:
        return sum(not any(lo < h < hi for lo, hi in b) for b in per_point)

    now = seen(carriage_m)
    candidates = [h for h in [lowest, highest] + [e for b in per_point for lo, hi in b for e in (lo - 1e-3, hi + 1e-3)]
                  if lowest - 1e-9 <= h <= highest + 1e-9]
    best = max(candidates, key=lambda h: (seen(h), -abs(h - carriage_m)), default=None)
    if best is None or seen(best) <= now:
        return CarryView(None, now, now, len(pts))
    return CarryView(float(best), seen(best), now, len(pts))
