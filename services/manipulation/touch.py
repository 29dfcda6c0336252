"""Reach out and touch (003 sec IV-A), the pure part: where the arm goes and when it has touched.

003 sec IV-A: the robot stands perpendicular to the wall facing the clicked point (navigation's
``align_wall`` leaves the manipulator's mount ``wall_standoff_m``, 45 cm, from the wall) and
"reaches out to touch the selected point on the wall" with its manipulator. The reach-out pose is
the last link horizontal, pointing away from the arm's yaw axis (`kinematics.solve_reach`): the
fingertips lead, nothing of the hand is nearer the wall. (The overhead pose of the grasp, the
fingers hanging down and moved sideways, cannot reach a wall 45 cm away, and its palm, 6 cm deep,
meets a wall 1.75 cm before the 2.5 cm wide fingers do: the fingers never feel the touch.)

`plan_touch` gives the carriage and the fingertips' straight line along the wall's normal, from
``approach_offset_m`` off the wall to ``max_travel_past_m`` behind it, every point solved;
`TouchContact` is the touch's own contact criterion during the deliberate approach (a finger's
force changing by more than ``contact_force_n``), which governs there instead of the collision
monitor's 'unexpected contact' check (contact is expected: 001 sec 4.6.3 stops only unexpected
ones), as the grasp's descent does. Pure numpy.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from services.common.robot import RobotDescription
from services.manipulation.kinematics import ArmPose, OutsideWorkspace, fingertips_in_base, reach_carriage, solve_reach


@dataclass(frozen=True)
class TouchPlan:
    """The touch of one wall point: ``point_m`` (base), ``normal_xy`` (unit, toward the robot)."""

    point_m: np.ndarray
    normal_xy: np.ndarray
    carriage_m: float
    offset_m: float
    past_m: float

    @property
    def start_m(self) -> np.ndarray:
        return self.at(-self.offset_m)

    @property
    def end_m(self) -> np.ndarray:
        return self.at(self.past_m)

    @property
    def length_m(self) -> float:
        return self.offset_m + self.past_m

    def at(self, depth_m: float) -> np.ndarray:
        """The fingertips' point ``depth_m`` past the wall point along -normal (negative: in front)."""
        p = self.point_m.copy()
        p[:2] -= self.normal_xy * depth_m
        return p

    def pose_at(self, depth_m: float, rd: RobotDescription) -> ArmPose:
        return solve_reach(self.at(depth_m), self.carriage_m, rd)

    def depth_of(self, tips_m) -> float:
        """How far past the wall point (along -normal) a fingertip position is."""
        return float(-(np.asarray(tips_m, float)[:2] - self.point_m[:2]) @ self.normal_xy)


def plan_touch(point_m, normal_xy, rd: RobotDescription, *, offset_m: float, past_m: float,
               samples: int = 8) -> TouchPlan:
    """Check and solve the touch; raises `OutsideWorkspace` with a reason a user can read."""
    p = np.asarray(point_m, float)
    n = np.asarray(normal_xy, float)[:2]
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(n))):
        raise OutsideWorkspace("the wall point or its normal is not a number")
    nn = float(np.linalg.norm(n))
    if nn < 1e-6:
        raise OutsideWorkspace("the wall normal is zero")
    n = n / nn
    plan = TouchPlan(p, n, reach_carriage(float(p[2]), rd), float(offset_m), float(past_m))
    ab = rd.arm_base_in_base(plan.carriage_m)[:3, 3]
    # the wall must face the robot: the normal points from the wall toward the manipulator
    if float((ab[:2] - p[:2]) @ n) <= 0.0:
        raise OutsideWorkspace("the wall's normal points away from the robot: the wall faces the other way")
    for d in np.linspace(-plan.offset_m, plan.past_m, samples):
        try:
            plan.pose_at(float(d), rd)
        except OutsideWorkspace as exc:
            where = "the wall point" if abs(d) < 1e-9 else f"{100 * abs(d):.0f} cm {'in front of' if d < 0 else 'past'} it"
            raise OutsideWorkspace(f"the wall point cannot be touched ({where}): {exc.reason}") from None
    return plan


def joint_path_lead_m(q_from, q_to, carriage_m: float, plan: TouchPlan, rd: RobotDescription, samples: int = 40) -> float:
    """The deepest the fingertips get (along -normal, from the wall point) on a joint-space move
    from ``q_from`` to ``q_to`` (the approach from the stowed pose to the start pose): the approach
    must keep them off the wall."""
    q0, q1 = np.asarray(q_from, float), np.asarray(q_to, float)
    worst = -math.inf
    for tau in np.linspace(0.0, 1.0, samples):
        s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5  # the minimum-jerk profile of ArmSession.move_joints
        worst = max(worst, plan.depth_of(fingertips_in_base(q0 + (q1 - q0) * s, carriage_m, rd)))
    return worst


class TouchContact:
    """The touch's contact criterion: the median (over ``window`` samples) of a finger's force
    magnitude changing by more than ``force_n`` from the reference taken at rest before the
    approach (the grasp's 'finger feels more than 1 N' in 001 sec 4.4.1; a median, so one noisy
    sample is not a touch)."""

    def __init__(self, reference_n, force_n: float, window: int = 3):
        self.ref = np.asarray(reference_n, float)
        self.force_n = float(force_n)
        self._hist: deque[np.ndarray] = deque(maxlen=window)
        self.value_n = 0.0

    def update(self, left_f, right_f) -> bool:
        mags = np.array([float(np.linalg.norm(np.asarray(left_f, float)[:3])),
                         float(np.linalg.norm(np.asarray(right_f, float)[:3]))])
        self._hist.append(mags)
        self.value_n = float(np.max(np.abs(np.median(np.array(self._hist), axis=0) - self.ref)))
        return self.value_n > self.force_n


class TouchHold:
    """'Hold briefly' (003 sec IV-A) with the fingertips resting on the wall: an admittance law on
    the set-point's depth, ``v = gain * (target - f)`` (``target`` midway between ``force_n`` and
    ``max_force_n``), at most ``creep_mps`` either way, in robot time. The first contact of a
    position-controlled arm with a stiff wall is an impact that bounces the fingertips off, and
    holding where the contact was felt leaves them a hair off the wall or pressed hard; a bang-bang
    creep overshot the band on the stiff wall at every slow control tick (in contact 45-50 % of
    the hold). The set-point never backs off behind ``min_depth_m`` (where the contact was felt:
    the wall is no nearer). The hold's clock starts once it has ``settled`` (a finger's force
    within ``touching_n`` .. ``max_force_n`` for ``settle_ticks`` ticks in a row: the impact's
    bounce, passing through the band on its way down, is not the hold); ``touching_fraction`` is
    the share of the hold's time since then a finger felt at least ``touching_n``."""

    def __init__(self, depth_m: float, force_n: float, max_force_n: float, creep_mps: float, max_depth_m: float,
                 gain_mps_per_n: float = 0.002, touching_n: float | None = None, min_depth_m: float | None = None,
                 settle_ticks: int = 3):
        self.depth_m = float(depth_m)
        self.min_depth_m = -math.inf if min_depth_m is None else float(min_depth_m)
        self.settle_ticks = settle_ticks
        self._in_band = 0
        self.force_n, self.max_force_n, self.creep_mps, self.max_depth_m = force_n, max_force_n, creep_mps, max_depth_m
        self.target_n = 0.5 * (force_n + max_force_n)
        self.gain = float(gain_mps_per_n)
        self.touching_n = 0.5 * force_n if touching_n is None else touching_n
        self.time_s = 0.0
        self.touching_s = 0.0
        self.settled = False
        self.forces: list[float] = []

    def update(self, force_change_n: float, dt_s: float) -> float:
        dt = max(0.0, float(dt_s))
        f = float(force_change_n)
        if not self.settled:
            self._in_band = self._in_band + 1 if self.touching_n <= f <= self.max_force_n else 0
            self.settled = self._in_band >= self.settle_ticks
        else:
            self.time_s += dt
            self.forces.append(f)
            if f >= self.touching_n:
                self.touching_s += dt
        v = min(max(self.gain * (self.target_n - f), -self.creep_mps), self.creep_mps)
        self.depth_m = min(max(self.depth_m + v * dt, self.min_depth_m), self.max_depth_m)
        return self.depth_m

    @property
    def touching_fraction(self) -> float:
        return self.touching_s / self.time_s if self.time_s > 0 else 0.0

    @property
    def median_force_n(self) -> float:
        return float(np.median(self.forces)) if self.forces else 0.0
