"""Kinematics of EL-E's Katana 6M-like arm for the overhead grasp (001 sec 4.4.1).

The overhead grasp is parameterised by the gripper's planar position and the orientation of
the fingers about the vertical; the last link points straight down (001 sec 4.4.1). This is the
closed-form inverse kinematics for that pose and the forward kinematics of the same chain the
simulator builds (``services/sim/model.py``), both in the ``arm_base`` frame (on the yaw axis at
the top of the force plate, axes parallel to ``base``). Pure numpy; reused by manipulation.

    python -m services.common.kinematics     # IK of a few workspace points, checked by FK
"""

from __future__ import annotations

import math

import numpy as np

from services.common.robot import ArmSpec


class IKError(ValueError):
    """The requested pose is outside the arm's reach or joint limits."""


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _pitch(a: float) -> np.ndarray:
    """Rotation about -y by ``a`` (positive raises the x axis)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, -s, 0], [0, 1, 0, 0], [s, 0, c, 0], [0, 0, 0, 1.0]])


def _tr(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def fk_tcp_in_arm_base(q_rad, arm: ArmSpec = ArmSpec()) -> np.ndarray:
    """4x4 pose of the grasp point (TCP) in ``arm_base``; TCP x axis = approach direction,
    TCP y axis = the direction along which the fingers close."""
    return fk_chain_in_arm_base(q_rad, arm)[3]


def fk_chain_in_arm_base(q_rad, arm: ArmSpec = ArmSpec()) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """4x4 poses in ``arm_base`` of the shoulder, the elbow, the wrist (after the roll: x along the
    last link) and the TCP (`fk_tcp_in_arm_base`)."""
    q = np.asarray(q_rad, dtype=float)
    shoulder = _rz(q[0]) @ _tr(0, 0, arm.base_height_m)
    elbow = shoulder @ _pitch(q[1]) @ _tr(arm.upper_arm_m, 0, 0)
    wrist = elbow @ _pitch(q[2]) @ _tr(arm.forearm_m, 0, 0) @ _pitch(q[3]) @ _rx(q[4])
    return shoulder, elbow, wrist, wrist @ _tr(arm.wrist_to_tcp_m, 0, 0)


def finger_yaw_rad(q_rad, arm: ArmSpec = ArmSpec()) -> float:
    """Yaw (about +z of ``arm_base``) of the finger closing axis, modulo pi."""
    y = fk_tcp_in_arm_base(q_rad, arm)[:3, 1]
    return math.atan2(y[1], y[0]) % math.pi


def hand_yaw_rad(q_rad, arm: ArmSpec = ArmSpec()) -> float:
    """Yaw of the hand's closing axis as a direction (the TCP's +y in ``arm_base``), in (-pi, pi]:
    unlike `finger_yaw_rad` it tells the hand from the hand turned half a turn, which carries a
    held object's off-centre part to the other side."""
    y = fk_tcp_in_arm_base(q_rad, arm)[:3, 1]
    return math.atan2(y[1], y[0])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def ik_overhead(tcp_in_arm_base_m, finger_yaw: float, arm: ArmSpec = ArmSpec(), elbow_up: bool = True) -> np.ndarray:
    """Joint angles putting the TCP at a point with the last link vertical (001 sec 4.4.1).

    ``finger_yaw`` is the yaw of the line joining the two fingers (the closing axis) in
    ``arm_base``; fingers are symmetric so it is taken modulo pi. Raises :class:`IKError`.
    """
    x, y, z = (float(v) for v in tcp_in_arm_base_m)
    r = math.hypot(x, y)
    q0 = math.atan2(y, x) if r > 1e-9 else 0.0
    # Wrist pitch axis straight above the TCP.
    wx, wz = r, z + arm.wrist_to_tcp_m - arm.base_height_m
    l1, l2 = arm.upper_arm_m, arm.forearm_m
    d2 = wx * wx + wz * wz
    c2 = (d2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if not -1.0 <= c2 <= 1.0:
        raise IKError(f"wrist point ({wx:.3f}, {wz:.3f}) m out of reach")
    q2 = -math.acos(c2) if elbow_up else math.acos(c2)
    q1 = math.atan2(wz, wx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    q3 = -math.pi / 2 - q1 - q2
    # With the last link pointing down, the closing axis yaw is q0 + pi/2 - q4 (checked by FK).
    q4 = _wrap(q0 + math.pi / 2 - finger_yaw)
    if q4 > math.pi / 2:
        q4 -= math.pi
    elif q4 < -math.pi / 2:
        q4 += math.pi
    q = np.array([q0, q1, q2, _wrap(q3), q4])
    lo, hi = np.asarray(arm.q_min_rad), np.asarray(arm.q_max_rad)
    if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
        raise IKError(f"joint limits violated: q={np.round(q, 3).tolist()}")
    return q


def ik_horizontal(tcp_in_arm_base_m, roll_rad: float = 0.0, arm: ArmSpec = ArmSpec(), elbow_up: bool = True) -> np.ndarray:
    """Joint angles putting the TCP at a point with the last link horizontal, pointing away from
    the yaw axis (the reach-out pose of Reachout_And_Touch, 003 sec IV-A: the fingertips lead).
    ``roll_rad`` turns the closing axis about the approach direction (0: the closing axis
    horizontal). Raises :class:`IKError`."""
    x, y, z = (float(v) for v in tcp_in_arm_base_m)
    r = math.hypot(x, y)
    q0 = math.atan2(y, x) if r > 1e-9 else 0.0
    # Wrist pitch axis behind the TCP along the (horizontal, radial) last link.
    wx, wz = r - arm.wrist_to_tcp_m, z - arm.base_height_m
    l1, l2 = arm.upper_arm_m, arm.forearm_m
    d2 = wx * wx + wz * wz
    c2 = (d2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if wx <= 0.0 or not -1.0 <= c2 <= 1.0:
        raise IKError(f"wrist point ({wx:.3f}, {wz:.3f}) m out of reach")
    q2 = -math.acos(c2) if elbow_up else math.acos(c2)
    q1 = math.atan2(wz, wx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    q3 = -q1 - q2
    q = np.array([q0, q1, q2, _wrap(q3), _wrap(roll_rad)])
    lo, hi = np.asarray(arm.q_min_rad), np.asarray(arm.q_max_rad)
    if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
        raise IKError(f"joint limits violated: q={np.round(q, 3).tolist()}")
    return q


if __name__ == "__main__":
    arm = ArmSpec()
    for p in [(0.25, 0.0, -0.15), (0.33, 0.1, -0.16), (0.15, -0.1, 0.04)]:
        q = ik_overhead(p, 0.3, arm)
        t = fk_tcp_in_arm_base(q, arm)
        print(p, np.round(q, 3), np.round(t[:3, 3], 4), round(finger_yaw_rad(q, arm), 3))
