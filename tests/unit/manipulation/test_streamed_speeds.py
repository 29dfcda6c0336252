"""A streamed set-point's per-joint speeds (`kinematics.streamed_joint_speeds`): the joints arrive
together, so the fingertips stay on the motion's Cartesian path (session 19: with one speed for
all joints a 5 cm/s vertical descent ran 0.3-1.7 cm beside its line, and a finger stood on the
towel's top)."""

import numpy as np
import pytest

from services.common.robot import RobotDescription
from services.manipulation.kinematics import fingertips_in_base, slew_origin, solve_overhead, streamed_joint_speeds

RD = RobotDescription.default()


def _slew(q, target, speeds, dt):
    return q + np.clip(target - q, -speeds * dt, speeds * dt)


def test_the_joints_arrive_together_in_the_lookahead_and_the_peak_is_capped():
    cur = np.array([0.0, 1.0, -2.0, 0.5, 0.0])
    tgt = np.array([0.01, 1.06, -2.03, 0.5, 0.0])
    v = streamed_joint_speeds(cur, tgt, 0.3, 1.0)
    t = np.abs(tgt - cur)[:3] / v[:3]
    assert np.allclose(t, 0.3)
    assert v[3] == v[4] == 0.02                                     # nothing to go: the floor
    fast = streamed_joint_speeds(cur, cur + [0.0, 0.9, -0.45, 0.0, 0.0], 0.3, 1.0)
    assert abs(fast[1] - 1.0) < 1e-12 and abs(fast[2] - 0.5) < 1e-12  # scaled together


def test_a_streamed_vertical_descent_stays_on_its_line():
    """The grasp machine's descent as the service streams it: each 20 ms the IK at the set-point's
    height, the servos slewing toward it. One speed for all joints strays from the line by cm;
    the per-joint speeds by < 2 mm."""
    carriage, xy, yaw = 0.103, (0.53, -0.09), 0.4
    z = 0.20
    q = solve_overhead(xy, z, yaw, carriage, RD).q_rad.copy()
    worst = {"one": 0.0, "each": 0.0}
    for mode in worst:
        qq, zz = q.copy(), z
        for _ in range(150):          # 3 s at 5 cm/s
            zz -= 0.05 * 0.02
            tgt = solve_overhead(xy, zz, yaw, carriage, RD).q_rad
            if mode == "one":
                speeds = np.full(5, np.clip(np.max(np.abs(tgt - qq)) / 0.3, 0.02, RD.arm.max_joint_speed_radps))
            else:
                speeds = streamed_joint_speeds(qq, tgt, 0.3, RD.arm.max_joint_speed_radps)
            for _ in range(2):        # the sim's 10 ms control ticks
                qq = _slew(qq, tgt, speeds, 0.01)
            tips = fingertips_in_base(qq, carriage, RD)
            worst[mode] = max(worst[mode], float(np.hypot(tips[0] - xy[0], tips[1] - xy[1])))
    assert worst["each"] < 0.002, worst
    assert worst["one"] > 2 * worst["each"], worst


def test_the_fastest_joints_speed_is_the_one_speed_for_all():
    """Without ``motion.coordinated_streaming`` the arm streams at the per-joint speeds' maximum:
    the farthest joint's distance over the look-ahead, within [0.02, max]."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        cur, tgt = rng.uniform(-2, 2, 5), rng.uniform(-2, 2, 5) * rng.choice([1e-3, 0.1, 1.0])
        look = float(rng.uniform(0.05, 0.5))
        one = np.clip(np.max(np.abs(tgt - cur)) / look, 0.02, RD.arm.max_joint_speed_radps)
        assert np.max(streamed_joint_speeds(cur, tgt, look, RD.arm.max_joint_speed_radps)) == pytest.approx(one, rel=1e-12)


def test_a_set_point_that_turns_back_is_slewed_from_the_last_target():
    """The descent stopped by a contact (session 21): the fingertips met the floor, the servos'
    set-point ran on below it (here, the worst case: at the last target, a look-ahead below), and
    the new target is where the fingertips stopped. Counted from the measured position (the
    target itself) every joint got the 0.02 rad/s floor and the set-point took seconds to come
    back up, pressing into the floor all along; counted from `slew_origin` (here the last target)
    it is back within the look-ahead."""
    carriage, xy, yaw, look = 0.103, (0.53, -0.09), 0.4, 0.3
    contact = solve_overhead(xy, 0.02, yaw, carriage, RD).q_rad.copy()
    ahead = solve_overhead(xy, 0.02 - 0.05 * look, yaw, carriage, RD).q_rad.copy()
    assert np.array_equal(slew_origin(contact, None, contact), contact)
    # going on (the target farther than the last one): counted from where the arm is
    on = solve_overhead(xy, 0.0, yaw, carriage, RD).q_rad
    assert np.array_equal(slew_origin(contact, ahead, on), contact)
    back = {}
    for mode in ("measured", "slew_origin"):
        ref, t = ahead.copy(), 0.0      # the servos' set-point, a look-ahead below the contact
        cur = contact if mode == "measured" else slew_origin(contact, ahead, contact)
        speeds = streamed_joint_speeds(cur, contact, look, RD.arm.max_joint_speed_radps)
        while np.max(np.abs(ref - contact)) > 1e-6 and t < 10.0:
            ref, t = _slew(ref, contact, speeds, 0.01), t + 0.01
        back[mode] = t
    assert back["slew_origin"] <= look + 0.02, back
    assert back["measured"] > 3 * look, back
