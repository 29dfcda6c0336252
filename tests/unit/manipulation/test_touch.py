"""Reach out and touch (003 sec IV-A), the pure part (`services/manipulation/touch.py`), against
the robot description and navigation's wall alignment: from where ``align_wall`` stands the robot
(the manipulator's mount ``wall_standoff_m`` from the wall, facing it), every Post-it height of
003's touch trials is reached with the last link horizontal and the fingertips leading along the
wall's normal, the approach from the folded arm stays off the wall, and the contact and hold
criteria behave. The overhead pose the touch used before cannot reach that far: the first test
says so, which is why the touch went wrong (it was refused from the alignment, and in a scenario
moved closer the folded fingers started inside the wall and the palm met it before the fingers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.common.kinematics import fk_tcp_in_arm_base
from services.common.robot import RobotDescription
from services.manipulation.config import ManipulationConfig
from services.manipulation.kinematics import OutsideWorkspace, fingertips_in_base, solve_overhead
from services.manipulation.touch import TouchContact, TouchHold, joint_path_lead_m, plan_touch
from services.navigation.config import BehavioursConfig, ScreenConfig

RD = RobotDescription.default()
T = ManipulationConfig().touch
STOW = np.asarray(ManipulationConfig().motion.stow_q_rad, float)
# where align_wall leaves the robot: the mount (at the screen's carriage height: x does not change) the standoff off the wall
WALL_X = float(RD.arm_base_in_base(ScreenConfig().carriage_height_m)[0, 3]) + BehavioursConfig().wall_standoff_m
HEIGHTS = (0.7, 0.8, 0.9, 1.0, 1.1)   # 003 Fig. 9's Post-its (the clickable protocol draws 0.7-1.1 m)


def _plan(y=0.0, z=0.9, normal=(-1.0, 0.0), x=WALL_X):
    return plan_touch((x, y, z), normal, RD, offset_m=T.approach_offset_m, past_m=T.max_travel_past_m)


def test_the_overhead_pose_cannot_reach_a_wall_at_the_alignment_standoff():
    with pytest.raises(OutsideWorkspace):
        solve_overhead((WALL_X, 0.0), 0.9, math.pi / 2, 0.8, RD)


@pytest.mark.parametrize("z", HEIGHTS)
@pytest.mark.parametrize("y", (-0.08, 0.0, 0.08))
def test_every_post_it_height_is_reached_with_the_fingertips_leading(y, z):
    plan = _plan(y, z)
    for d in np.linspace(-plan.offset_m, plan.past_m, 7):
        pose = plan.pose_at(float(d), RD)
        tips = fingertips_in_base(pose.q_rad, plan.carriage_m, RD)
        assert np.allclose(tips, plan.at(float(d)), atol=1e-6)
        x_hand = fk_tcp_in_arm_base(pose.q_rad, RD.arm)[:3, 0]   # the last link's direction (toward the fingertips)
        assert abs(x_hand[2]) < 1e-6, "the last link is not horizontal"
        # the fingertips lead: the last link points into the wall (within 20 deg of -normal)
        assert float(x_hand[:2] @ -plan.normal_xy) > math.cos(math.radians(20))
        # the palm (the finger roots, a finger length behind the tips) stays well off the wall
        palm = tips - x_hand * RD.gripper.finger_length_m
        assert plan.depth_of(palm) < float(d) - 0.09


@pytest.mark.parametrize("z", HEIGHTS)
def test_the_folded_arm_unfolds_in_front_of_the_wall(z):
    plan = _plan(0.05, z)
    start = plan.pose_at(-plan.offset_m, RD)
    assert plan.depth_of(fingertips_in_base(STOW, plan.carriage_m, RD)) < -0.10   # folded: 12 cm off
    assert joint_path_lead_m(STOW, start.q_rad, plan.carriage_m, plan, RD) < -0.09


def test_bad_walls_are_refused_with_a_reason():
    with pytest.raises(OutsideWorkspace, match="faces the other way"):
        _plan(normal=(1.0, 0.0))
    with pytest.raises(OutsideWorkspace, match="cannot be touched"):
        _plan(x=WALL_X + 0.25)
    with pytest.raises(OutsideWorkspace, match="zero"):
        _plan(normal=(0.0, 0.0))
    with pytest.raises(OutsideWorkspace, match="not a number"):
        _plan(z=float("nan"))


def test_the_contact_is_a_finger_force_change_over_a_median():
    c = TouchContact((0.3, 0.3), T.contact_force_n)
    f0 = np.array([0.0, 0.0, 0.3])
    assert not c.update(f0, f0) and not c.update(f0, f0)
    assert not c.update(np.array([5.0, 0.0, 0.3]), f0)   # one sample: not yet (median of 3)
    assert c.update(np.array([5.0, 0.0, 0.3]), f0) and c.value_n > 4.0


def test_the_hold_creeps_in_until_the_wall_is_felt_and_backs_off_when_pressed_hard():
    h = TouchHold(0.0, T.contact_force_n, T.hold_max_force_n, T.hold_creep_mps, 0.01, T.hold_gain_mps_per_n)
    target = 0.5 * (T.contact_force_n + T.hold_max_force_n)
    # bounced off: no force, the set-point creeps toward the wall (robot time), bounded; not settled yet
    h.update(0.0, 0.1)
    assert h.depth_m == pytest.approx(0.1 * min(T.hold_gain_mps_per_n * target, T.hold_creep_mps))
    h.update(0.0, 50.0)                # one slow tick creeps as far as many fast ones, up to the bound
    assert h.depth_m == pytest.approx(0.01)
    assert not h.settled and h.time_s == 0.0
    d = h.depth_m
    for _ in range(3):                 # resting on the wall at the target: stays; three ticks in the band settle it
        h.update(target, 0.02)
    assert h.depth_m == pytest.approx(d) and h.settled
    h.update(target, 0.02)
    h.update(12.0, 0.02)               # pressed too hard: backs off
    assert h.depth_m < d
    h.update(0.0, 0.02)                # lost the wall
    assert h.touching_s == pytest.approx(0.04) and h.touching_fraction == pytest.approx(2 / 3)


def test_the_hold_settles_on_a_stiff_wall_at_slow_ticks():
    """A wall 5 N/mm stiff behind the set-point, the impact's 8 N to start: the admittance
    converges into the band at 20 ms and at 200 ms control ticks (a bang-bang creep did not)."""
    for dt in (0.02, 0.2):
        h = TouchHold(0.0, T.contact_force_n, T.hold_max_force_n, T.hold_creep_mps, 0.05, T.hold_gain_mps_per_n)
        f = 8.0
        for _ in range(int(3.0 / dt)):
            f = max(0.0, 5000.0 * h.update(f, dt))   # the wall's face at depth 0
        assert T.contact_force_n <= f <= T.hold_max_force_n, (dt, f)
        assert h.settled and h.touching_fraction > 0.5


def test_the_hold_does_not_back_off_behind_where_the_wall_was_felt():
    h = TouchHold(0.002, T.contact_force_n, T.hold_max_force_n, T.hold_creep_mps, 0.05, T.hold_gain_mps_per_n,
                  min_depth_m=0.002)
    for _ in range(10):
        h.update(20.0, 0.1)            # the impact: pressed hard
    assert h.depth_m == pytest.approx(0.002)
    h.update(4.0, 0.02)                # the bounce's force passing through the band on its way down
    h.update(0.0, 0.02)
    assert not h.settled
