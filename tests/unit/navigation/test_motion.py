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


def test_a_turn_blocked_by_a_table_edge_ahead_backs_up_just_enough_and_drives_on():
    """Not in the papers (`motion.turn_clear_plan`): the screen stopped a turn in place with a
    table edge inside the turning circle. The plan backs straight up by what the screen says the
    turn needs (plus the drive's tolerance), along the base's heading, then drives to the goal as
    it was; a goal that only turned in place turns at the backed position instead; a goal whose
    own pose has the edge inside its turning circle is approached along its heading, turning
    where that is clear and driving the rest straight."""
    from services.navigation.motion import TurnClearPlan, turn_clear_plan

    pose = (1.0, 2.0, math.pi / 2)  # facing +y
    goal = MotionGoal(1.3, 2.1, 0.0)
    plan = turn_clear_plan(pose, goal, 0.12, 0.0, 0.0, 0, CFG)
    assert isinstance(plan, TurnClearPlan)
    d = 0.12 + 2 * CFG.position_tolerance_m  # the backup ends within its tolerance: it still moves need + 1 tolerance
    assert plan.distance_m == pytest.approx(d)
    assert (plan.backup.x_m, plan.backup.y_m) == pytest.approx((1.0, 2.0 - d)), "straight back along the heading"
    assert plan.backup.reverse and plan.backup.theta_rad == pytest.approx(math.pi / 2), "backing, heading kept"
    assert plan.retry == goal and plan.straight_m == 0.0, "a goal clear of the edge is driven to as it was"
    # a turn in place (Medium's 'face the click'): the turn happens where the backup ended
    face = MotionGoal(1.0 + 0.005, 2.0, 0.3)
    plan = turn_clear_plan(pose, face, 0.12, 0.05, 0.0, 0, CFG)
    assert (plan.retry.x_m, plan.retry.y_m, plan.retry.theta_rad) == pytest.approx((1.0, 2.0 - d, 0.3))
    assert plan.straight_m == 0.0
    # Fine Navigation's goal: the edge inside the goal's own turning circle (7 cm too close): the
    # base turns to the goal's heading 9 cm short of it and drives the 9 cm straight
    plan = turn_clear_plan(pose, goal, 0.12, 0.07, 0.0, 0, CFG)
    s = 0.07 + CFG.position_tolerance_m
    assert plan.straight_m == pytest.approx(s)
    assert (plan.retry.x_m, plan.retry.y_m, plan.retry.theta_rad) == pytest.approx((1.3 - s, 2.1, 0.0))
    why = turn_clear_plan(pose, goal, 0.12, math.inf, 0.0, 0, CFG)
    assert isinstance(why, str) and "at the goal" in why, why


@pytest.mark.parametrize("need, backed, backups, cfg, max_backup, words", [
    (math.inf, 0.0, 0, CFG, None, "not ahead"),                       # something inside the circle beside/behind
    (0.0, 0.0, 0, CFG, None, "clear now"),
    (0.47, 0.0, 0, CFG, None, "exceed"),                              # 0.47 + 2 x 2 cm > max_reverse_m 0.5 (blind)
    (0.10, 0.0, 0, CFG, 0.08, "exceed"),                              # what a back-away has left of the budget
    (0.10, 0.10, 1, CFG, None, "time(s) already"),                    # one backup per drive (the default)
    (0.10, 0.0, 0, MotionConfig(turn_clear_backups=0), None, "turn_clear_backups = 0"),  # the papers' stop
])
def test_no_backup_when_it_cannot_clear_the_turn_or_the_blind_budget_is_spent(need, backed, backups, cfg, max_backup,
                                                                               words):
    from services.navigation.motion import turn_clear_plan

    why = turn_clear_plan((0.0, 0.0, 0.0), MotionGoal(0.0, 0.5, None), need, 0.0, backed, backups, cfg, max_backup)
    assert isinstance(why, str) and words in why, why
    reverse = MotionGoal(0.0, 0.5, None, reverse=True)
    assert isinstance(turn_clear_plan((0.0, 0.0, 0.0), reverse, 0.1, 0.0, 0.0, 0, CFG), str)


def test_the_approach_along_a_goals_heading_and_the_final_turn():
    from services.navigation.motion import along_heading, final_turn_rad

    goal = MotionGoal(0.7, 0.3, -0.6)
    pre, s = along_heading(goal, 0.05, CFG)
    assert s == pytest.approx(0.05 + CFG.position_tolerance_m)
    assert (pre.x_m, pre.y_m) == pytest.approx((0.7 - s * math.cos(-0.6), 0.3 - s * math.sin(-0.6)))
    assert pre.theta_rad == -0.6
    # from (0.6, 0): the base arrives on a 71.6 deg bearing and turns to -34 deg
    assert final_turn_rad((0.6, 0.0, 0.0), goal) == pytest.approx(-0.6 - math.atan2(0.3, 0.1))
    assert final_turn_rad((0.6, 0.0, 0.0), MotionGoal(0.7, 0.3, None)) == 0.0
    assert final_turn_rad((0.0, 0.0, 0.0), MotionGoal(-1.0, 0.0, 0.0, reverse=True)) == pytest.approx(0.0)
