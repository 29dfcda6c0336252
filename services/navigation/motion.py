"""Turn, move straight ahead, turn: the motion primitive of every 001 navigation behaviour
(001 sec 4.3: "each of these three navigation behaviors uses a simple turn, move straight ahead,
turn method of navigation").

Pure: `step(state, goal, pose, dt_s, config) -> (command, state)`. The goal and the pose are in
``odom`` (the behaviours convert a feature once with `services.common.frames`); the command is a
base velocity in ``base``. Speeds and accelerations are limited (trapezoidal profiles that
decelerate to reach the goal at rest: v <= sqrt(2 a d), planned at ``decel_fraction`` of the
limits and from the pose the base will have after ``latency_s``), so the command the gate sends is one
the base can follow. Phases:

- ``turn``: turn in place to face the goal position (skipped when already within the heading
  tolerance or when the goal position is within the position tolerance);
- ``drive``: straight ahead, with a proportional heading correction toward the goal point; if
  the heading error grows past ``reacquire_deg`` it turns again; it ends when the goal is
  within the position tolerance or has been passed (the projection along the heading <= 0);
- ``final_turn``: to the goal heading, if the goal has one;
- ``done``.

With ``reverse`` the turn and the drive face the goal with the rear and the base drives backward
(backing away from a table, 002 sec 4.5); the final turn is the same.

    from services.navigation.motion import MotionGoal, MotionState, step
    cmd, st = step(MotionState(), MotionGoal(1.0, 0.0), (0.0, 0.0, 0.0), 0.05, MotionConfig())
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

from services.navigation.config import MotionConfig

Phase = Literal["turn", "drive", "final_turn", "done"]


@dataclass(frozen=True)
class MotionGoal:
    """A goal in ``odom``: position (m) and, optionally, the final heading (rad)."""

    x_m: float
    y_m: float
    theta_rad: float | None = None
    reverse: bool = False  # drive backward to the position (its rear faces it): backing away (002 sec 4.5)


@dataclass(frozen=True)
class MotionState:
    """The controller's memory: its phase and the last command (for the acceleration limits)."""

    phase: Phase = "turn"
    linear_mps: float = 0.0
    angular_radps: float = 0.0


@dataclass(frozen=True)
class MotionCommand:
    linear_mps: float
    angular_radps: float
    phase: Phase
    distance_m: float  # to the goal position
    heading_error_rad: float  # of the current phase's target heading

    @property
    def done(self) -> bool:
        return self.phase == "done"


def wrap(a: float) -> float:
    """An angle wrapped to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def _toward(cur: float, target: float, max_delta: float) -> float:
    return cur + max(-max_delta, min(max_delta, target - cur))


def _profile(remaining: float, v_max: float, a_max: float) -> float:
    """The largest speed (>= 0) from which ``remaining`` is enough to stop at ``a_max``."""
    return min(v_max, math.sqrt(2.0 * a_max * max(0.0, remaining)))


def _turn_rate(err: float, cfg: MotionConfig) -> float:
    w = _profile(abs(err), cfg.max_yaw_rate_radps, cfg.max_yaw_accel_radps2 * cfg.decel_fraction)
    return math.copysign(max(w, cfg.min_yaw_rate_radps) if abs(err) > 1e-9 else 0.0, err)


def step(state: MotionState, goal: MotionGoal, pose: tuple[float, float, float], dt_s: float,
         cfg: MotionConfig) -> tuple[MotionCommand, MotionState]:
    """One control step: the base velocity to command now and the controller's next state.

    ``pose`` = (x_m, y_m, theta_rad) of the base in ``odom``; ``dt_s`` the control period.
    """
    x, y, th = pose
    # plan from where the base will be when this command reaches the wheels
    th += state.angular_radps * cfg.latency_s
    x += state.linear_mps * cfg.latency_s * math.cos(th)
    y += state.linear_mps * cfg.latency_s * math.sin(th)
    dx, dy = goal.x_m - x, goal.y_m - y
    dist = math.hypot(dx, dy)
    sgn = -1.0 if goal.reverse else 1.0
    th_drive = wrap(th + math.pi) if goal.reverse else th  # the direction the base drives in
    bearing_err = wrap(math.atan2(dy, dx) - th_drive) if dist > 1e-9 else 0.0
    pos_tol = cfg.position_tolerance_m
    head_tol = math.radians(cfg.heading_tolerance_deg)
    phase = state.phase
    v_t, w_t = 0.0, 0.0
    err = 0.0

    # phase transitions (several may happen in one step)
    for _ in range(4):
        if phase == "turn":
            if dist <= pos_tol:
                phase = "final_turn"
                continue
            if abs(bearing_err) <= head_tol and abs(state.angular_radps) <= cfg.settled_yaw_rate_radps:
                phase = "drive"
                continue
        elif phase == "drive":
            along = dx * math.cos(th_drive) + dy * math.sin(th_drive)
            if dist <= pos_tol or along <= 0.0:
                phase = "final_turn"
                continue
            if abs(bearing_err) > math.radians(cfg.reacquire_deg):
                phase = "turn"
                continue
        elif phase == "final_turn":
            if goal.theta_rad is None or abs(wrap(goal.theta_rad - th)) <= head_tol:
                if abs(state.linear_mps) <= cfg.settled_speed_mps and abs(state.angular_radps) <= cfg.settled_yaw_rate_radps:
                    phase = "done"
                    continue
        break

    if phase == "turn":
        err = bearing_err
        w_t = _turn_rate(err, cfg)
    elif phase == "drive":
        err = bearing_err
        along = dx * math.cos(th_drive) + dy * math.sin(th_drive)
        v_t = sgn * _profile(along, cfg.speed_mps, cfg.max_accel_mps2 * cfg.decel_fraction)
        w_t = max(-cfg.max_yaw_rate_radps, min(cfg.max_yaw_rate_radps, cfg.heading_gain_per_s * err))
    elif phase == "final_turn":
        if goal.theta_rad is not None:
            err = wrap(goal.theta_rad - th)
            w_t = _turn_rate(err, cfg) if abs(err) > head_tol else 0.0
    # acceleration limits against the last command
    v = _toward(state.linear_mps, v_t, cfg.max_accel_mps2 * dt_s)
    w = _toward(state.angular_radps, w_t, cfg.max_yaw_accel_radps2 * dt_s)
    if phase == "done":
        v, w = 0.0, 0.0
    cmd = MotionCommand(v, w, phase, dist, err)
    return cmd, replace(state, phase=phase, linear_mps=v, angular_radps=w)


def stopping_distance_m(speed_mps: float, accel_mps2: float, latency_s: float) -> float:
    """How far the base goes from ``speed_mps`` before it stands: the latency at speed, then a
    constant deceleration."""
    v = abs(speed_mps)
    return v * latency_s + v * v / (2.0 * accel_mps2)


@dataclass(frozen=True)
class TurnClearPlan:
    """Back straight up ``distance_m`` (``backup``, in ``odom``), drive to ``retry``, then (when
    ``straight_m`` > 0) straight ahead that far along the heading the base has there."""

    backup: MotionGoal
    retry: MotionGoal
    distance_m: float
    straight_m: float = 0.0


def turn_clear_plan(pose: tuple[float, float, float], goal: MotionGoal, need_m: float, need_at_goal_m: float,
                    backed_m: float, backups: int, cfg: MotionConfig, max_backup_m: float | None = None) -> TurnClearPlan | str:
    """Not in the papers: the recovery of a drive the safety screen stopped turning in place
    (an obstacle inside the turning circle: a table edge, a counter). ``need_m`` is how much
    farther straight back the base must be for a turn in place to clear every remembered
    obstacle (the screen's `reverse_to_turn_m`: inf when some of it is not ahead);
    ``need_at_goal_m`` the same at the goal pose (the goal's heading; 0 without one);
    ``backed_m`` and ``backups`` what this drive has backed already. Returns the plan, or why
    there is none (the drive stays blocked).

    The backup is blind (the laser looks ahead): at most ``cfg.max_reverse_m`` in all (or
    ``max_backup_m``, what a behaviour that backed up already has left), with twice the drive's
    position tolerance added: the backup drive ends anywhere within the tolerance of its goal, so
    it moves at least ``need_m`` plus one tolerance (Table 3 trial 46: a 1 cm need backed 0.3 cm
    with one tolerance added, and the turn was stopped again). Then:

    - a goal that only turned in place (its position within the tolerance of where the base
      stood: Medium's "face the click") turns at the backed position;
    - a goal whose own pose has the obstacle inside its turning circle (Fine Navigation's, the
      manipulator 17 cm from the object) is approached along its heading: the base turns to it
      ``need_at_goal_m`` (plus the tolerance) short of the goal, where the turn is clear, and
      drives the rest straight (no turn at the goal; the heading within the drive's tolerance);
    - any other goal is driven to as it was."""
    if backups >= cfg.turn_clear_backups:
        return (f"motion.turn_clear_backups = {cfg.turn_clear_backups}" if cfg.turn_clear_backups == 0 else
                f"backed up {backups} time(s) already (motion.turn_clear_backups = {cfg.turn_clear_backups})")
    if goal.reverse:
        return "a reverse drive does not back up to turn"
    if not math.isfinite(need_m):
        return "part of what is inside the turning circle is not ahead: backing up would not clear it"
    if need_m <= 0.0:
        return "the turning circle is clear now"
    tol = cfg.position_tolerance_m
    d = need_m + 2.0 * tol
    limit = cfg.max_reverse_m if max_backup_m is None else min(cfg.max_reverse_m, max_backup_m)
    if backed_m + d > limit:
        return (f"backing {backed_m + d:.2f} m would exceed the {limit:.2f} m left of motion.max_reverse_m = "
                f"{cfg.max_reverse_m:.2f} m (blind)")
    x, y, th = pose
    bx, by = x - d * math.cos(th), y - d * math.sin(th)
    backup = MotionGoal(bx, by, th, reverse=True)
    if math.hypot(goal.x_m - x, goal.y_m - y) <= tol:
        return TurnClearPlan(backup, replace(goal, x_m=bx, y_m=by), d)
    if goal.theta_rad is not None and need_at_goal_m > 0.0:
        if not math.isfinite(need_at_goal_m):
            return "at the goal, part of what would be inside the turning circle is not ahead: no turn there clears it"
        pre, s = along_heading(goal, need_at_goal_m, cfg)
        return TurnClearPlan(backup, pre, d, s)
    return TurnClearPlan(backup, goal, d)


def along_heading(goal: MotionGoal, need_at_goal_m: float, cfg: MotionConfig) -> tuple[MotionGoal, float]:
    """The approach to a goal whose own pose has an obstacle inside its turning circle
    (``need_at_goal_m`` > 0, finite): the point on the goal's heading line that far (plus the
    tolerance) short of it, with the goal's heading, and the straight distance left from there."""
    s = need_at_goal_m + cfg.position_tolerance_m
    th = float(goal.theta_rad)
    return MotionGoal(goal.x_m - s * math.cos(th), goal.y_m - s * math.sin(th), th), s


def final_turn_rad(pose: tuple[float, float, float], goal: MotionGoal) -> float:
    """The turn the turn-drive-turn controller makes at the goal from ``pose``: from the bearing
    it arrives on to the goal's heading (0 without one, or for a goal at the pose)."""
    dx, dy = goal.x_m - pose[0], goal.y_m - pose[1]
    if goal.theta_rad is None or math.hypot(dx, dy) < 1e-9:
        return 0.0
    arrive = math.atan2(dy, dx) + (math.pi if goal.reverse else 0.0)
    return wrap(goal.theta_rad - arrive)
