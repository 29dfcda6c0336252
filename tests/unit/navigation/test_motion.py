"""The turn-drive-turn controller (001 sec 4.3) against an ideal unicycle: it reaches goals in
every direction within tolerance, turns first and drives straight, respects the speed and
acceleration limits, and ends at rest."""

from __future__ import annotations

import math

import pytest

from services.navigation.config import MotionConfig
from services.navigation.motion import MotionGoal, MotionState, step, stopping_distance_m, wrap

CFG = MotionConfig()
DT = 1.0 / CFG.rate_hz


def run(goal: MotionGoal, pose=(0.0, 0.0, 0.0), cfg: MotionConfig = CFG, max_steps: int = 4000):
    """A unicycle that applies each command ``cfg.latency_s`` late (the base the controller
    plans for); runs until the controller says done and the base stands."""
    x, y, th = pose
    st = MotionState()
    trace = []
    lag = [(0.0, 0.0)] * int(round(cfg.latency_s / DT))
    for _ in range(max_steps):
        cmd, st = step(st, goal, (x, y, th), DT, cfg)
        trace.append((cmd, (x, y, th)))
        lag.append((cmd.linear_mps, cmd.angular_radps))
        v, w = lag.pop(0)
        if cmd.done and v == 0.0 and w == 0.0 and all(c == (0.0, 0.0) for c in lag):
            break
        th += w * DT
        x += v * math.cos(th) * DT
        y += v * math.sin(th) * DT
    return (x, y, th), trace


@pytest.mark.parametrize("gx,gy,gth", [(1.5, 0.0, None), (1.0, 1.0, 0.0), (-1.0, 0.5, math.pi), (0.3, -1.2, -1.0),
                                       (0.0, 0.0, 1.5)])
def test_reaches_goals_in_every_direction(gx, gy, gth):
    (x, y, th), trace = run(MotionGoal(gx, gy, gth))
    assert trace[-1][0].done, f"not done after {len(trace)} steps: {trace[-1][0]}"
    assert math.hypot(gx - x, gy - y) <= CFG.position_tolerance_m + 1e-9
    if gth is not None:
        assert abs(wrap(gth - th)) <= math.radians(CFG.heading_tolerance_deg) + 1e-9


def test_turns_in_place_before_driving_and_never_reverses():
    _, trace = run(MotionGoal(0.0, 1.0))
    first_drive = next(i for i, (c, _) in enumerate(trace) if c.phase == "drive")
    assert all(abs(c.linear_mps) < 1e-9 for c, _ in trace[:first_drive]), "moved before facing the goal"
    assert all(c.linear_mps >= -1e-12 for c, _ in trace), "drove backwards"
    # facing the goal before the drive: the bearing error is within the tolerance
    assert abs(trace[first_drive][0].heading_error_rad) <= math.radians(CFG.heading_tolerance_deg)


def test_speed_and_acceleration_limits():
    _, trace = run(MotionGoal(3.0, 0.0, None))
    v = [c.linear_mps for c, _ in trace]
    w = [c.angular_radps for c, _ in trace]
    assert max(v) <= CFG.speed_mps + 1e-9 and max(v) > 0.95 * CFG.speed_mps, "cruises at the paper's 0.5 m/s"
    assert max(abs(a - b) for a, b in zip(v[1:], v)) <= CFG.max_accel_mps2 * DT + 1e-9
    assert max(abs(a - b) for a, b in zip(w[1:], w)) <= CFG.max_yaw_accel_radps2 * DT + 1e-9
    assert trace[-1][0].linear_mps == 0.0 and trace[-1][0].angular_radps == 0.0


def test_a_goal_behind_is_turned_to_not_backed_into():
    (x, y, _), trace = run(MotionGoal(-1.0, 0.0))
    turn = [c for c, _ in trace if c.phase == "turn"]
    assert turn and max(abs(c.angular_radps) for c in turn) > 0.5
    assert math.hypot(-1.0 - x, y) <= CFG.position_tolerance_m


def test_a_goal_at_the_pose_is_done_at_once():
    _, trace = run(MotionGoal(0.005, 0.0))
    assert trace[0][0].done


def test_stopping_distance():
    assert stopping_distance_m(0.5, 1.0, 0.0) == pytest.approx(0.125)
    assert stopping_distance_m(0.5, 1.0, 0.1) == pytest.approx(0.175)


def test_reverse_backs_straight_to_a_goal_behind_without_turning():
    """Backing away (002 sec 4.5): the goal 0.4 m behind is reached backward, no turn in place."""
    (x, y, th), trace = run(MotionGoal(-0.4, 0.0, 0.0, reverse=True))
    assert trace[-1][0].done
    assert math.hypot(-0.4 - x, y) <= CFG.position_tolerance_m + 1e-9
    assert abs(wrap(th)) <= math.radians(CFG.heading_tolerance_deg)
    assert all(c.linear_mps <= 1e-12 for c, _ in trace), "drove forward"
    assert min(c.linear_mps for c, _ in trace) < -0.1
    assert max(abs(c.angular_radps) for c, _ in trace) < 0.05, "turned while backing straight"


def test_reverse_to_a_goal_ahead_turns_its_rear_to_it():
    (x, y, th), trace = run(MotionGoal(0.5, 0.0, None, reverse=True))
    assert math.hypot(0.5 - x, y) <= CFG.position_tolerance_m + 1e-9
    drive = [c for c, _ in trace if c.phase == "drive"]
    assert drive and all(c.linear_mps <= 1e-12 for c in drive)
    assert abs(wrap(th - math.pi)) < math.radians(5), "the rear faced the goal"
