"""Base, zenither, tilt servo and estop behave like EL-E's (002 sec 3, DESIGN.md sec 5)."""

import math

import numpy as np
import pytest

from services.sim.scenario import Scenario
from services.sim.world import SimWorld

EMPTY = Scenario.model_validate({"name": "empty", "seed": 3})


@pytest.fixture()
def world():
    w = SimWorld(EMPTY)
    yield w
    w.close()


def _drive(w, v, om, seconds):
    t_end = w.time_s + seconds
    while w.time_s < t_end:
        w.set_base_cmd(v, om)
        w.step(5)


def test_cmd_vel_moves_odom_and_odom_drifts(world):
    w = world
    _drive(w, 0.5, 0.0, 4.0)
    o = w.odom()
    x, y, yaw = w.robot_pose_world()
    assert 1.7 < x < 2.0                     # accel-limited start, then 0.5 m/s
    assert o.x_m == pytest.approx(x, abs=0.1)
    assert o.v_mps == pytest.approx(0.5, abs=0.05)
    _drive(w, 0.3, 0.6, 5.0)
    o = w.odom()
    x, y, yaw = w.robot_pose_world()
    err = math.hypot(o.x_m - x, o.y_m - y)
    assert 1e-4 < err < 0.3                  # wheel odometry drifts, but only a little
    assert abs(o.theta_rad - yaw) > 1e-4


def test_watchdog_stops_a_stale_base_command(world):
    w = world
    _drive(w, 0.5, 0.0, 2.0)
    x0 = w.robot_pose_world()[0]
    w.step_for(1.5)                          # no new command: watchdog (0.25 s) then decelerate
    assert abs(w.odom().v_mps) < 0.02
    assert w.robot_pose_world()[0] - x0 < 0.5 * 0.25 + 0.5 ** 2 / 2 + 0.05


def test_speed_is_capped_at_2mps(world):
    w = world
    _drive(w, 5.0, 0.0, 3.0)
    assert w.odom().v_mps == pytest.approx(2.0, abs=0.1)


@pytest.mark.parametrize("h0,h1,speed", [(0.10, 0.90, 0.20), (0.90, 0.10, 0.46)])
def test_zenither_reaches_heights_at_the_papers_speeds(world, h0, h1, speed):
    w = world
    w.set_zenither_target(h0)
    w.step_for(5.0)
    assert w.zenither_state().position[0] == pytest.approx(h0, abs=2e-3)
    w.set_zenither_target(h1)
    t0 = w.time_s
    w.step_for(0.5)
    moved = abs(w.zenither_state().position[0] - h0)
    assert moved / 0.5 == pytest.approx(speed, rel=0.08)
    while abs(w.zenither_state().position[0] - h1) > 2e-3 and w.time_s - t0 < 10:
        w.step(10)
    assert w.time_s - t0 == pytest.approx(abs(h1 - h0) / speed, rel=0.05)


def test_zenither_range_is_clamped(world):
    w = world
    w.set_zenither_target(5.0)
    w.step_for(6.0)
    assert w.zenither_state().position[0] == pytest.approx(0.925, abs=2e-3)


def test_tilt_encoder_is_quantised_to_0_3_deg(world):
    w = world
    w.set_tilt(0.4321, 2.0)
    w.step_for(1.0)
    a = w.tilt_state().position[0]
    step = math.radians(0.3)
    assert a / step == pytest.approx(round(a / step), abs=1e-9)
    assert a == pytest.approx(0.4321, abs=step)


def test_estop_latches_until_cleared(world):
    w = world
    w.set_zenither_target(0.9)
    _drive(w, 0.5, 0.0, 1.0)
    w.estop()
    h = w.zenither_state().position[0]
    _drive(w, 0.5, 0.0, 2.0)                  # commands keep arriving but are ignored
    assert abs(w.odom().v_mps) < 0.02
    assert w.zenither_state().position[0] == pytest.approx(h, abs=0.01)
    w.clear_estop()
    w.set_zenither_target(0.9)
    _drive(w, 0.5, 0.0, 2.0)
    assert w.odom().v_mps > 0.4 and w.zenither_state().position[0] > h + 0.1


def test_non_finite_commands_are_refused(world):
    with pytest.raises(ValueError):
        world.set_base_cmd(float("nan"), 0.0)
    with pytest.raises(ValueError):
        world.set_arm_targets([0, 0, 0, 0])
    with pytest.raises(ValueError):
        world.set_zenither_target(float("inf"))


def test_forceplate_reads_the_arm_weight_at_its_resolution(world):
    w = world
    w.step_for(1.0)
    fz = np.array([w.forceplate_wrench()[2] for _ in range(50)])
    arm_mass = sum(w.rd.arm.link_mass_kg) + 2 * w.rd.gripper.finger_mass_kg
    plate_top_kg = float(w.m.body_mass[w.m.body("arm_base").id])      # the plate's top is weighed too
    assert fz.mean() == pytest.approx((arm_mass + plate_top_kg) * 9.81, rel=0.02)
    q = fz / w.rd.forceplate.resolution_z_n
    np.testing.assert_allclose(q, np.round(q), atol=1e-6)
    assert fz.std() > 0                          # noisy (001 sec 3.2)


@pytest.mark.parametrize("speed", [None, 0.5])
def test_arm_joints_slew_at_the_commanded_speed(world, speed):
    w = world
    q0 = w.arm_state().position.copy()
    q1 = q0.copy()
    q1[0] += 1.0                                     # base yaw of the arm by 1 rad
    w.set_arm_targets(q1, speed)
    w.step_for(0.4)
    v = (w.arm_state().position[0] - q0[0]) / 0.4
    expected = w.rd.arm.max_joint_speed_radps if speed is None else speed
    assert v == pytest.approx(expected, rel=0.15)
    w.step_for(3.0)
    assert w.arm_state().position[0] == pytest.approx(q1[0], abs=0.01)


def test_per_joint_speeds_make_the_joints_arrive_together(world):
    """`ArmCmd.joint_speeds_radps` (session 19): speeds in proportion to the joints' distances
    slew the set-points along the joint-space chord, so the joints get there together; with one
    speed the joint with less to go arrives first."""
    w = world
    q0 = w.arm_state().position.copy()
    dq = np.array([0.4, 0.0, 0.0, 0.2, 0.1])
    w.set_arm_targets(q0 + dq, 0.5, np.abs(dq) / 1.0)       # all there in 1 s
    w.step_for(0.5)
    goal = w.arm_state().target - q0
    assert np.allclose(w._arm_set - q0, dq * 0.5, atol=0.02), (w._arm_set - q0)
    w.step_for(1.5)
    assert np.allclose(w.arm_state().position, q0 + dq, atol=0.01)
    assert np.allclose(goal, dq)                              # the targets themselves are the goal
    with pytest.raises(ValueError):
        w.set_arm_targets(q0, 0.5, [0.1, 0.1, 0.1])
