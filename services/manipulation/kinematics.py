"""The overhead grasp's low-dimensional action (001 sec 4.4): a planar position (x, y) in ``base``,
the fingers' yaw and a height, solved for the carriage and the 5-DoF arm, within the workspace of
001 Fig. 8 (10-35 cm radially from the manipulator, -45..45 deg). Pure numpy on the robot
description (`services.common.kinematics` holds the closed-form IK of the chain the sim builds).

Heights: ``tcp`` is the grasp point 2 cm above the fingertips (robot description); the functions
here take the *fingertips'* height above the floor, the quantity the papers' behaviours speak of.

    python -m services.manipulation.kinematics      # a few workspace points solved and checked by FK
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.common.kinematics import IKError, fk_tcp_in_arm_base, ik_horizontal, ik_overhead
from services.common.robot import R_BODY_TO_OPTICAL, RobotDescription


class OutsideWorkspace(ValueError):
    """The goal cannot be reached by the overhead action; ``reason`` says why in words."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


def tip_offset_m(rd: RobotDescription) -> float:
    """TCP above the fingertips (the TCP is 2 cm above them)."""
    return rd.gripper.finger_length_m + rd.arm.wrist_to_palm_m - rd.arm.wrist_to_tcp_m


def carriage_for_surface(surface_m: float, laser_above_m: float, rd: RobotDescription) -> float:
    """The carriage height for grasping on a surface: the laser ``laser_above_m`` above it,
    clamped to the zenither's travel."""
    z = rd.zenither
    return float(min(max(surface_m + laser_above_m, z.min_height_m), z.max_height_m))


def workspace_check(xy_base_m, carriage_m: float, rd: RobotDescription, radius_min_m: float, radius_max_m: float,
                    half_angle_deg: float) -> tuple[float, float]:
    """(radius, bearing) of a planar point from the manipulator; raises `OutsideWorkspace`."""
    x, y = (float(v) for v in xy_base_m)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise OutsideWorkspace(f"the point ({x}, {y}) is not a number")
    ab = rd.arm_base_in_base(carriage_m)[:3, 3]
    dx, dy = x - ab[0], y - ab[1]
    r = math.hypot(dx, dy)
    bearing = math.degrees(math.atan2(dy, dx))
    if r < radius_min_m - 1e-9 or r > radius_max_m + 1e-9:
        raise OutsideWorkspace(f"the point is {100 * r:.1f} cm from the manipulator, outside the overhead workspace "
                               f"of {100 * radius_min_m:.0f}-{100 * radius_max_m:.0f} cm (001 Fig. 8)")
    if abs(bearing) > half_angle_deg + 1e-9:
        raise OutsideWorkspace(f"the point is at {bearing:+.1f} deg from the robot's forward axis, outside the overhead "
                               f"workspace of +-{half_angle_deg:.0f} deg (001 Fig. 8)")
    return r, bearing


@dataclass(frozen=True)
class ArmPose:
    """A solution: the carriage height and the five joint angles."""

    carriage_m: float
    q_rad: np.ndarray

    def tips_in_base(self, rd: RobotDescription) -> np.ndarray:
        return fingertips_in_base(self.q_rad, self.carriage_m, rd)


def solve_overhead(xy_base_m, tips_z_m: float, finger_yaw_base_rad: float, carriage_m: float,
                   rd: RobotDescription) -> ArmPose:
    """The arm's joints putting the fingertips' midpoint at (x, y, tips_z) in ``base``, the last
    link vertical and the closing axis at ``finger_yaw_base_rad`` (modulo pi); raises
    `OutsideWorkspace` with the reason (out of reach, joint limits)."""
    vals = [*(float(v) for v in xy_base_m), float(tips_z_m), float(finger_yaw_base_rad), float(carriage_m)]
    if not all(math.isfinite(v) for v in vals):
        raise OutsideWorkspace("a coordinate of the goal is not a number")
    ab = rd.arm_base_in_base(carriage_m)[:3, 3]
    tcp = np.array([vals[0], vals[1], vals[2] + tip_offset_m(rd)]) - ab
    try:
        q = ik_overhead(tcp, finger_yaw_base_rad, rd.arm)
    except IKError as exc:
        raise OutsideWorkspace(f"the fingertips cannot reach ({vals[0]:.3f}, {vals[1]:.3f}, {vals[2]:.3f}) m with the "
                               f"carriage at {carriage_m:.3f} m: {exc}") from None
    return ArmPose(float(carriage_m), q)


def roll_near(q_rad, q_ref_rad, rd: RobotDescription) -> np.ndarray:
    """``q_rad`` with its wrist roll turned by pi (the same overhead pose: the fingers are symmetric)
    when that is nearer ``q_ref_rad``'s roll and within the joint's limits. `solve_overhead` keeps
    the roll in [-pi/2, pi/2], so a small move of the point can flip it by pi near the ends."""
    q = np.array(q_rad, dtype=float)
    ref = float(np.asarray(q_ref_rad, dtype=float)[4])
    lo, hi = rd.arm.q_min_rad[4], rd.arm.q_max_rad[4]
    for alt in (q[4] - math.pi, q[4] + math.pi):
        if lo <= alt <= hi and abs(alt - ref) < abs(q[4] - ref):
            q[4] = alt
    return q


def reach_carriage(tips_z_m: float, rd: RobotDescription) -> float:
    """The carriage height for a horizontal reach at ``tips_z_m``: the shoulder at that height
    (the two links then reach farthest), clamped to the zenither's travel."""
    z = rd.zenither
    shoulder = float(rd.arm.mount_in_carriage_m[2]) + rd.arm.base_height_m
    return float(min(max(tips_z_m - shoulder, z.min_height_m), z.max_height_m))


def solve_reach(tips_base_m, carriage_m: float, rd: RobotDescription, roll_rad: float = 0.0) -> ArmPose:
    """The arm's joints putting the fingertips' midpoint at ``tips_base_m`` (base) with the last
    link horizontal and pointing away from the arm's yaw axis (the fingertips lead: the reach-out
    of 003 sec IV-A); raises `OutsideWorkspace` with the reason."""
    vals = [*(float(v) for v in tips_base_m), float(carriage_m), float(roll_rad)]
    if not all(math.isfinite(v) for v in vals):
        raise OutsideWorkspace("a coordinate of the goal is not a number")
    ab = rd.arm_base_in_base(carriage_m)[:3, 3]
    d = np.array(vals[:3]) - ab
    r = float(math.hypot(d[0], d[1]))
    if r <= tip_offset_m(rd) + rd.arm.wrist_to_tcp_m:
        raise OutsideWorkspace(f"the point ({vals[0]:.3f}, {vals[1]:.3f}, {vals[2]:.3f}) m is too close to the arm's axis "
                               "for a horizontal reach")
    tcp = d.copy()
    tcp[:2] *= (r - tip_offset_m(rd)) / r
    try:
        q = ik_horizontal(tcp, roll_rad, rd.arm)
    except IKError as exc:
        raise OutsideWorkspace(f"the fingertips cannot reach ({vals[0]:.3f}, {vals[1]:.3f}, {vals[2]:.3f}) m horizontally "
                               f"with the carriage at {carriage_m:.3f} m: {exc}") from None
    return ArmPose(float(carriage_m), q)


def fingertips_in_base(q_rad, carriage_m: float, rd: RobotDescription) -> np.ndarray:
    """The fingertips' midpoint in ``base`` (for an overhead pose: below the TCP along the last link)."""
    t = fk_tcp_in_arm_base(q_rad, rd.arm)
    ab = rd.arm_base_in_base(carriage_m)[:3, 3]
    return ab + t[:3, 3] + t[:3, 0] * tip_offset_m(rd)


def hand_camera_in_base(q_rad, carriage_m: float, rd: RobotDescription) -> np.ndarray:
    """4x4 pose of the eye-in-hand camera in ``base`` (OpenCV optical frame: x right, y down, z along
    the view) from the joints: the wrist-roll frame (x along the last link, y the closing axis) moved
    by ``hand_camera.offset_from_wrist_m``, looking along the last link (002 sec 3: at the wrist just
    behind the gripper). The same chain the sim builds its ``hand`` camera on."""
    t = fk_tcp_in_arm_base(q_rad, rd.arm)
    wrist = t.copy()
    wrist[:3, 3] = t[:3, 3] - t[:3, 0] * rd.arm.wrist_to_tcp_m
    off = np.asarray(rd.hand_camera.offset_from_wrist_m, dtype=float)
    out = np.eye(4)
    out[:3, :3] = wrist[:3, :3] @ R_BODY_TO_OPTICAL
    out[:3, 3] = rd.arm_base_in_base(carriage_m)[:3, 3] + wrist[:3, 3] + wrist[:3, :3] @ off
    return out


def solve_camera_over(xy_base_m, camera_z_m: float, finger_yaw_base_rad: float, carriage_m: float,
                      rd: RobotDescription, iterations: int = 8, tolerance_m: float = 5e-4) -> ArmPose:
    """The overhead pose (last link vertical, closing axis at ``finger_yaw_base_rad``) putting the
    eye-in-hand camera at (x, y, ``camera_z_m``) in ``base``, looking straight down (002 sec 4.4.1).

    The camera sits beside the last link, so the fingertips' target is moved by the camera's offset
    from them. That offset's side flips with the wrist roll (the fingers are symmetric, so the IK
    may roll either way), so each side is held fixed (the roll turned by pi when the IK picks the
    other) and iterated until the camera is within ``tolerance_m``; of the sides that converge
    within the joint limits the one with the smaller roll is returned. Raises `OutsideWorkspace`."""
    vals = [*(float(v) for v in xy_base_m), float(camera_z_m), float(finger_yaw_base_rad), float(carriage_m)]
    if not all(math.isfinite(v) for v in vals):
        raise OutsideWorkspace("a coordinate of the goal is not a number")
    target = np.array(vals[:3])
    yaw, carriage = vals[3], vals[4]
    side_n = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    lo4, hi4 = rd.arm.q_min_rad[4], rd.arm.q_max_rad[4]
    found: list[ArmPose] = []
    last = ""
    for side in (1.0, -1.0):
        tips = target.copy()
        for _ in range(iterations):
            try:
                pose = solve_overhead(tips[:2], tips[2], yaw, carriage, rd)
            except OutsideWorkspace as exc:
                last = exc.reason
                break
            q = pose.q_rad.copy()
            cam_t = hand_camera_in_base(q, carriage, rd)
            if float(np.dot(cam_t[:3, 1], side_n)) * side > 0:  # optical y = -hand z: the camera's side
                q[4] = q[4] - math.pi if q[4] > 0 else q[4] + math.pi
                if not lo4 <= q[4] <= hi4:
                    last = "the wrist roll for that side of the camera is out of its range"
                    break
                cam_t = hand_camera_in_base(q, carriage, rd)
            miss = target - cam_t[:3, 3]
            if float(np.linalg.norm(miss)) < tolerance_m:
                found.append(ArmPose(carriage, q))
                break
            tips = tips + miss
        else:
            last = f"no convergence within {iterations} tries"
    if not found:
        raise OutsideWorkspace(f"the hand camera cannot be put at ({vals[0]:.3f}, {vals[1]:.3f}, {vals[2]:.3f}) m looking "
                               f"down with the carriage at {carriage:.3f} m: {last}")
    return min(found, key=lambda p: abs(float(p.q_rad[4])))


@dataclass(frozen=True)
class OverheadPlan:
    """The overhead action for a goal: the carriage, the start pose (fingertips ``start`` above
    the surface) and the lowest pose of the descent, both solved."""

    xy_m: tuple[float, float]
    finger_yaw_rad: float
    surface_m: float
    carriage_m: float
    radius_m: float
    bearing_deg: float
    start: ArmPose
    bottom: ArmPose

    def pose_at(self, tips_z_m: float, rd: RobotDescription) -> ArmPose:
        return solve_overhead(self.xy_m, tips_z_m, self.finger_yaw_rad, self.carriage_m, rd)


def plan_overhead(xy_base_m, finger_yaw_base_rad: float, surface_m: float, rd: RobotDescription, *,
                  radius_min_m: float, radius_max_m: float, half_angle_deg: float, laser_above_m: float,
                  start_above_m: float, bottom_below_m: float) -> OverheadPlan:
    """Check the workspace (001 Fig. 8) and solve both ends of the vertical descent; raises
    `OutsideWorkspace` with a reason a user can read."""
    if not math.isfinite(float(surface_m)) or not math.isfinite(float(finger_yaw_base_rad)):
        raise OutsideWorkspace("the surface height or the finger yaw is not a number")
    carriage = carriage_for_surface(surface_m, laser_above_m, rd)
    r, bearing = workspace_check(xy_base_m, carriage, rd, radius_min_m, radius_max_m, half_angle_deg)
    xy = (float(xy_base_m[0]), float(xy_base_m[1]))
    start = solve_overhead(xy, surface_m + start_above_m, finger_yaw_base_rad, carriage, rd)
    bottom = solve_overhead(xy, surface_m - bottom_below_m, finger_yaw_base_rad, carriage, rd)
    return OverheadPlan(xy, float(finger_yaw_base_rad), float(surface_m), carriage, r, bearing, start, bottom)


def tips_z_in_base(q_rad, carriage_m: float, rd: RobotDescription) -> float:
    return float(fingertips_in_base(q_rad, carriage_m, rd)[2])


def streamed_joint_speeds(cur_rad, target_rad, lookahead_s: float, max_speed_radps: float,
                          min_speed_radps: float = 0.02) -> np.ndarray:
    """Per-joint slew speeds (rad/s) that take every joint from ``cur_rad`` to ``target_rad`` in
    ``lookahead_s`` (a coordinated move), scaled down together when the fastest would exceed
    ``max_speed_radps`` and none below ``min_speed_radps`` (a joint nearly there just holds).

    One speed for all joints (the streaming before session 19) let the joints with less to go
    arrive first and wait: in a vertical descent at 5 cm/s with the 0.3 s look-ahead the joints
    that moved most lagged 0.3 s and the others none, which put the fingertips 0.3-1.7 cm beside
    the line by the encoders' own FK (the towel's grasps that stood a finger on its top)."""
    d = np.abs(np.asarray(target_rad, float) - np.asarray(cur_rad, float))
    v = d / max(float(lookahead_s), 1e-6)
    peak = float(np.max(v)) if v.size else 0.0
    if peak > max_speed_radps:
        v = v * (max_speed_radps / peak)
    return np.maximum(v, min_speed_radps)


def slew_origin(measured_rad, last_target_rad, target_rad) -> np.ndarray:
    """Per joint, of the arm's measured position and the last target sent, the one farther from
    the new ``target_rad``: where a streamed move's distance is counted from (the servos' own
    set-point lies between the two). None for ``last_target_rad``: the measured position."""
    m = np.asarray(measured_rad, float)
    if last_target_rad is None:
        return m
    last, t = np.asarray(last_target_rad, float), np.asarray(target_rad, float)
    return np.where(np.abs(t - last) > np.abs(t - m), last, m)


if __name__ == "__main__":
    rd = RobotDescription.default()
    for xy, s in [((0.45, 0.0), 0.0), ((0.55, 0.2), 0.715), ((0.40, -0.1), 0.40), ((0.8, 0.0), 0.0)]:
        try:
            p = plan_overhead(xy, 0.3, s, rd, radius_min_m=0.1, radius_max_m=0.35, half_angle_deg=45, laser_above_m=0.1,
                              start_above_m=0.2, bottom_below_m=0.01)
            print(xy, s, "carriage", p.carriage_m, np.round(p.start.q_rad, 3), np.round(p.start.tips_in_base(rd), 4))
        except OutsideWorkspace as exc:
            print(xy, s, "refused:", exc.reason)
