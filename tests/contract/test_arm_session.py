"""The manipulation service's motion layer alone (contract tier: `arm.py` imports the bus, though
these tests use none). `ArmSession`'s motions against a fake arm (no bus): the set-points a straight line streams
and where the force plate's tare comes from. The fake arm follows its set-point like the sim's
servo slew (`services/sim/world.py`: each joint toward the target at the command's speed); its
force plate reads the static weight at rest and a speed-dependent extra force while the arm
moves, as the sim's plate does (the motion config's note: ~1.3 N at 0.3 rad/s)."""

from __future__ import annotations

import asyncio
import logging
import math
from types import SimpleNamespace

import numpy as np
import pytest

from schemas.common import Header, Wrench
from schemas.hw import ForcePlateWrench
from services.common.robot import RobotDescription
from services.manipulation.arm import Abort, ArmSession, Snapshot, finger_yaw_of
from services.manipulation.config import ManipulationConfig
from services.manipulation.kinematics import fingertips_in_base, solve_overhead
from services.manipulation.monitor import CollisionMonitor, FingerJumpMonitor, ForcePlateMonitor, ForcePlateTable

RD = RobotDescription.default()
CFG = ManipulationConfig()
CARRIAGE_M = 0.30
WEIGHT = np.array([0.0, 0.0, 32.0, 0.0, 0.0, 0.0])
MOVING_EXTRA_X_N = 3.0  # the plate's extra horizontal force while the arm moves (below 4 N: no collision)


class FakeClock:
    def __init__(self, arm: "FakeArm"):
        self.t, self.arm = 0.0, arm

    def now(self) -> float:
        return self.t

    async def sleep(self, dt: float) -> None:
        n = max(1, int(round(dt / 0.01)))
        for _ in range(n):  # the 100 Hz plate, the servo's slew
            self.t += dt / n
            self.arm.step(dt / n)
        await asyncio.sleep(0)


class FakeArm:
    """q follows the set-point, which slews toward the commanded target at the command's speed."""

    def __init__(self, q0):
        self.q = np.asarray(q0, float).copy()
        self.target = self.q.copy()
        self.speed = 0.1
        self.commands: list[tuple[np.ndarray, float]] = []
        self.session: ArmSession | None = None
        self.t = 0.0
        self.moving = False
        self.ring = lambda t: 0.0  # an extra x force (N) over time: a previous motion's stop ringing

    def put(self, cmd) -> None:
        self.target = np.asarray(cmd.positions_rad, float)
        self.speed = float(cmd.max_speed_radps)
        self.commands.append((self.target.copy(), self.speed))

    def step(self, dt: float) -> None:
        self.t += dt
        before = self.q.copy()
        self.q = self.q + np.clip(self.target - self.q, -self.speed * dt, self.speed * dt)
        self.moving = bool(np.max(np.abs(self.q - before)) > 1e-9)
        if self.session is not None:
            w = WEIGHT + (np.array([MOVING_EXTRA_X_N, 0, 0, 0, 0, 0]) if self.moving else 0.0)
            w = w + np.array([self.ring(self.t), 0, 0, 0, 0, 0])
            self.session.on_plate(ForcePlateWrench(header=Header(stamp_s=self.t),
                                                   wrench=Wrench(force_n=tuple(w[:3]), torque_nm=tuple(w[3:]))))


class FakeIO:
    def __init__(self, q0):
        self.arm_sim = FakeArm(q0)
        self.clock = FakeClock(self.arm_sim)
        self.cfg, self.rd = CFG, RD
        self.log = logging.getLogger("test_arm_session")
        self.tick_s = 1.0 / CFG.motion.rate_hz
        self.tick_max_s = 0.0
        self.pub_arm = self.arm_sim

    @property
    def arm(self):
        """The arm state subscription's latest sample (ArmIO.arm.latest)."""
        return SimpleNamespace(latest=SimpleNamespace(positions_rad=self.arm_sim.q.copy()))

    stale_between: tuple[float, float] = (math.inf, math.inf)  # robot seconds during which an input is stale
    stale_rides = 0

    def snapshot(self, log_stale: bool = True) -> Snapshot:
        if self.stale_between[0] <= self.clock.now() < self.stale_between[1]:
            raise Abort("stale_input", "test/hw/fingers/wrench is stale")
        return Snapshot(self.clock.now(), self.arm_sim.q.copy(), CARRIAGE_M, RD.gripper.max_aperture_m, 0.0,
                        np.zeros(6), np.zeros(6), False, WEIGHT.copy())

    def estopped(self) -> bool:
        return False


def _session(q0):
    io = FakeIO(q0)
    # a table of the static weight over a cloud of configurations around the motion
    rng = np.random.default_rng(0)
    qs = np.asarray(q0, float)[None, :] + rng.normal(0, 0.3, (2000, 5))
    table = ForcePlateTable(qs, np.repeat(WEIGHT[None, :], len(qs), axis=0))
    m = CFG.monitor
    mon = CollisionMonitor(FingerJumpMonitor(m.finger_jump_n),
                           ForcePlateMonitor(table, m.forceplate_force_n, m.forceplate_torque_nm, tare=True, window=m.smoothing))
    sess = ArmSession(io, "test", ["arm"], mon)
    io.arm_sim.session = sess
    sess.watch = True
    return io, sess


def _overhead_q(x_off_m=0.25, tips_z_m=0.25, yaw=0.3):
    ab = RD.arm_base_in_base(CARRIAGE_M)[:3, 3]
    return solve_overhead((ab[0] + x_off_m, ab[1]), tips_z_m, yaw, CARRIAGE_M, RD).q_rad


def test_a_motions_tare_is_the_plate_of_the_arm_at_rest_not_of_its_start():
    q0 = _overhead_q()
    io, sess = _session(q0)
    q1 = q0 + np.array([0.3, 0.0, 0.0, 0.0, 0.0])
    asyncio.run(sess.move_joints(q1, "test"))
    plate = sess.monitor.plate
    assert plate.offset is not None
    # at rest the plate reads the table's weight: the tare is ~0, not the moving arm's extra 3 N
    assert abs(plate.offset[0]) < 0.5, plate.offset
    assert sess.collision is None


def test_the_tare_waits_for_the_previous_stop_to_stop_ringing():
    q0 = _overhead_q()
    io, sess = _session(q0)
    # the plate rings at 7 Hz, 3 N decaying over 0.3 s, as after a line's stop (session 18's trace)
    io.arm_sim.ring = lambda t: 3.0 * math.exp(-t / 0.3) * math.sin(2 * math.pi * 7.0 * t)
    asyncio.run(sess.move_joints(q0 + np.array([0.2, 0.0, 0.0, 0.0, 0.0]), "test"))
    plate = sess.monitor.plate
    assert abs(plate.offset[0]) < 0.3, plate.offset  # taken once it had rung out (the first 0.1 s: ~2 N)
    assert sess.collision is None


def test_a_line_from_a_wrist_roll_pi_away_does_not_spin_the_hand():
    q_ik = _overhead_q(yaw=0.2)
    q0 = q_ik.copy()
    q0[4] = q0[4] + math.pi if q0[4] + math.pi <= RD.arm.q_max_rad[4] else q0[4] - math.pi  # the same pose, hand turned
    io, sess = _session(q0)
    tips = fingertips_in_base(q0, CARRIAGE_M, RD)
    asyncio.run(sess.line(tips[:2], float(tips[2]) + 0.05, finger_yaw_of(q0), 0.10, "test"))
    rolls = [c[0][4] for c in io.arm_sim.commands]
    assert max(abs(r - q0[4]) for r in rolls) < 0.1, (q0[4], rolls[:3])
    assert float(fingertips_in_base(io.arm_sim.q, CARRIAGE_M, RD)[2]) == pytest.approx(float(tips[2]) + 0.05, abs=0.004)


def test_a_line_from_a_tilted_hand_moves_onto_the_line_smoothly_first():
    q_ik = _overhead_q()
    q0 = q_ik + np.array([0.0, 0.0, 0.0, 0.05, 0.0])  # the hand tilted 0.05 rad (pressed by a contact)
    io, sess = _session(q0)
    tips = fingertips_in_base(q0, CARRIAGE_M, RD)
    asyncio.run(sess.line(tips[:2], float(tips[2]) + 0.05, finger_yaw_of(q0), 0.10, "test"))
    first, _speed = io.arm_sim.commands[0]
    # the first set-point is a small step of a smooth move, not the line's pose at once
    assert float(np.max(np.abs(first - q0))) < 0.02, first - q0
    # and the line ends on its pose: the last link vertical again
    assert float(np.max(np.abs(io.arm_sim.q[3] - solve_overhead(
        tips[:2], float(tips[2]) + 0.05, finger_yaw_of(q0), CARRIAGE_M, RD).q_rad[3]))) < 0.02


def _move_with_a_stale_input(stale_s: float, grace_s: float):
    """A 0.3 rad joint move with an input stale for ``stale_s`` from 0.5 s into it."""
    q0 = _overhead_q()
    io, sess = _session(q0)
    io.cfg = CFG.model_copy(update={"motion": CFG.motion.model_copy(update={"stale_grace_s": grace_s})})
    q1 = q0 + np.array([0.3, 0.0, 0.0, 0.0, 0.0])
    started = []

    async def run():
        await sess.tare_at_rest("test")  # the move's own tare first, so the window is inside the motion
        io.stale_between = (io.clock.now() + 0.5, io.clock.now() + 0.5 + stale_s)
        started.append(io.clock.now())
        return await sess.move_joints(q1, "test")

    return io, sess, q1, run, started


def test_an_input_stale_for_less_than_the_grace_holds_the_arm_then_the_motion_goes_on():
    io, sess, q1, run, _ = _move_with_a_stale_input(0.3, 0.5)
    sess.lease = SimpleNamespace(id=lambda actuator: "lease-1", lost=asyncio.Event())
    track: list[tuple[float, np.ndarray]] = []
    step = io.arm_sim.step

    def tracked(dt):
        step(dt)
        track.append((io.arm_sim.t, io.arm_sim.q.copy()))

    io.arm_sim.step = tracked
    s = asyncio.run(run())
    assert np.max(np.abs(s.q_rad - q1)) < CFG.motion.at_target_rad
    assert io.stale_rides == 1
    # the stop: a hold where the arm was, and it stood still while the input was stale
    t0, t1 = io.stale_between
    during = np.array([q for t, q in track if t0 + 0.05 <= t < t1])
    assert len(during) > 10 and np.max(np.ptp(during, axis=0)) < 1e-6, np.ptp(during, axis=0)
    before = np.array([q for t, q in track if t0 - 0.2 <= t < t0])
    assert np.max(np.ptp(before, axis=0)) > 1e-3  # ... while it was moving before


def test_an_input_stale_past_the_grace_fails_the_motion_with_stale_input():
    io, sess, q1, run, _ = _move_with_a_stale_input(2.0, 0.5)
    with pytest.raises(Abort) as err:
        asyncio.run(run())
    assert err.value.outcome == "stale_input" and err.value.step == "test"
    assert io.stale_between[0] + 0.5 <= io.clock.now() < io.stale_between[0] + 0.7  # it waited the grace, no more
    assert io.stale_rides == 0


def test_without_a_grace_a_stale_input_fails_at_once():
    io, sess, q1, run, _ = _move_with_a_stale_input(0.3, 0.0)
    with pytest.raises(Abort) as err:
        asyncio.run(run())
    assert err.value.outcome == "stale_input"
    assert io.clock.now() < io.stale_between[0] + 0.05


def test_a_steps_reading_between_motions_rides_out_a_stale_input_too():
    q0 = _overhead_q()
    io, sess = _session(q0)
    io.stale_between = (0.0, 0.2)  # stale from the start, for 0.2 s of robot time (the grace is 0.5 s)
    s = asyncio.run(sess.fresh_snapshot("segment"))
    assert io.clock.now() >= 0.2 and io.stale_rides == 1
    assert np.max(np.abs(s.q_rad - q0)) < 1e-9
    io.stale_between = (io.clock.now(), io.clock.now() + 2.0)  # past the grace: stale_input, at that step
    with pytest.raises(Abort) as err:
        asyncio.run(sess.fresh_snapshot("segment"))
    assert err.value.outcome == "stale_input" and err.value.step == "segment"
