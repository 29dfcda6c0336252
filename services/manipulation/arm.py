"""The arm, the gripper and the carriage on the bus, for one action at a time: the leases, the
commands, the fresh sensor readings, and the collision monitor at sensor rate (001 sec 4.6.3).

`ArmIO` is the plumbing (subscriptions, publishers) the service and the calibration run share;
`ArmSession` holds the leases of one action and moves the hardware: joint moves, the carriage,
straight vertical lines of the fingertips, the gripper. Every motion checks the inputs it needs
are fresh (stale -> the arm is stopped, `Abort("stale_input")`), the estop, the lease, and the
monitor's collision (the monitor stops the arm itself from the sensor callback, then the motion
ends `Abort("collision")`).
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from schemas.hw import (
    ArmCmd, ArmState, EStopState, FingerWrenches, ForcePlateWrench, GripperCmd, GripperState, PalmIR, ZenitherCmd,
    ZenitherState,
)
from schemas.common import Header
from schemas.manipulation import ArmMonitorEvent
from services.common.aio import within
from services.common.bus import Latest, StaleInput
from services.common.clock import backstop_s
from services.common.lease import Lease, LeaseRefused
from services.common.robot import RobotDescription
from services.manipulation.config import ManipulationConfig
from services.manipulation.kinematics import (OutsideWorkspace, fingertips_in_base, roll_near, slew_origin, solve_overhead,
                                              streamed_joint_speeds)
from services.manipulation.monitor import Collision, CollisionMonitor


class Abort(Exception):
    """An action ends early: ``outcome`` (schemas.manipulation.ManipOutcome), the reason."""

    def __init__(self, outcome: str, reason: str, step: str = ""):
        self.outcome, self.reason, self.step = outcome, reason, step
        super().__init__(f"{outcome}: {reason}")


def _vec(w) -> np.ndarray:
    return np.array([w.force_n[0], w.force_n[1], w.force_n[2]], float)


def _wrench6(w) -> np.ndarray:
    return np.array([*w.force_n, *w.torque_nm], float)


@dataclass
class Snapshot:
    """The readings at one instant (latest samples, checked fresh)."""

    t_s: float
    q_rad: np.ndarray
    carriage_m: float
    aperture_m: float
    aperture_vel_mps: float
    left_f: np.ndarray
    right_f: np.ndarray
    palm_ir: bool
    plate: np.ndarray

    def tips_m(self, rd: RobotDescription) -> np.ndarray:
        return fingertips_in_base(self.q_rad, self.carriage_m, rd)


class ArmIO:
    """Subscriptions and publishers of the arm, gripper, carriage and their sensors."""

    def __init__(self, bus, clock, cfg: ManipulationConfig, rd: RobotDescription, log,
                 on_fingers: Callable | None = None, on_plate: Callable | None = None):
        k = bus.keys
        m = cfg.motion
        age = cfg.monitor.sensor_max_age_s
        self.bus, self.clock, self.cfg, self.rd, self.log = bus, clock, cfg, rd, log
        self.arm = bus.subscribe(k.arm_state, ArmState, Latest(), max_age_s=m.state_max_age_s)
        self.gripper = bus.subscribe(k.gripper_state, GripperState, Latest(), max_age_s=m.state_max_age_s)
        self.zen = bus.subscribe(k.zenither_state, ZenitherState, Latest(), max_age_s=0.5)
        self.fingers = bus.subscribe(k.fingers_wrench, FingerWrenches, Latest(), on_fingers, max_age_s=age)
        self.plate = bus.subscribe(k.forceplate_wrench, ForcePlateWrench, Latest(), on_plate, max_age_s=age)
        self.ir = bus.subscribe(k.palm_ir, PalmIR, Latest(), max_age_s=age)
        self.estop = bus.subscribe(k.estop_state, EStopState, Latest())
        self.pub_arm = bus.publisher(k.arm_cmd, ArmCmd, lane="control")
        self.pub_grip = bus.publisher(k.gripper_cmd, GripperCmd, lane="control")
        self.pub_zen = bus.publisher(k.zenither_cmd, ZenitherCmd, lane="control")
        self.tick_s = 1.0 / m.rate_hz  # the control ticks' period in robot time (EMA), kept across actions
        self.tick_max_s = 0.0
        self.stale_rides = 0  # motions that a stale input stopped and that went on once it was fresh (`stale_grace_s`)

    def snapshot(self, log_stale: bool = True) -> Snapshot:
        """Fresh readings or `Abort("stale_input")` (logged with where the time went, unless
        ``log_stale`` is False)."""
        try:
            a, g, z = self.arm.fresh(), self.gripper.fresh(), self.zen.fresh()
            f, p, ir = self.fingers.fresh(), self.plate.fresh(), self.ir.fresh()
        except StaleInput as exc:
            if log_stale:
                self.log.warning("stale input: %s", exc)  # with its detail: where the time went
            raise Abort("stale_input", exc.reason) from None
        return Snapshot(self.clock.now(), np.asarray(a.positions_rad, float), float(z.height_m), float(g.aperture_m),
                        float(g.velocity_mps), _vec(f.left), _vec(f.right), bool(ir.blocked), _wrench6(p.wrench))

    def estopped(self) -> bool:
        e = self.estop.latest
        return bool(e is not None and e.engaged)

    def estop_reason(self) -> str:
        """Why an action is refused while the estop is latched: the latch's own reason (issue 14
        item 3: every service refuses motion with that reason)."""
        e = self.estop.latest
        return f"the estop is latched: {e.reason or '(no reason given)'}" if e is not None else "the estop is latched"


class ArmSession:
    """The leases of one action and the motions under them. Use as ``async with``."""

    def __init__(self, io: ArmIO, holder: str, actuators: list[str], monitor: CollisionMonitor | None,
                 publish_event: Callable[[ArmMonitorEvent], None] | None = None, header=None):
        self.io, self.holder, self.actuators = io, holder, actuators
        self.monitor = monitor
        self.publish_event = publish_event
        self.header = header or (lambda: Header(stamp_s=io.clock.now()))
        self.lease: Lease | None = None
        self.collision: Collision | None = None
        self.watch = False          # the monitor runs (a motion is under way)
        self.watch_plate = True     # ... and the force plate too (not during carriage moves)
        self.peak_finger_n = 0.0
        self.step = ""                # the step of the last control tick (for the collision's log line)
        self.motion_tick_max_s = 0.0  # the longest control tick (robot time) since the motion started
        self.last_target_rad: np.ndarray | None = None  # the last arm target sent (`arm_to`)

    async def __aenter__(self) -> "ArmSession":
        io = self.io
        if io.estopped():
            raise Abort("estop", io.estop_reason())
        try:
            self.lease = await Lease(io.bus, io.clock, self.holder, self.actuators,
                                     ttl_s=io.cfg.motion.lease_ttl_s).acquire()
        except LeaseRefused as exc:
            raise Abort("refused", f"cannot take the {exc.actuator}: {exc.reason}") from None
        return self

    async def __aexit__(self, *exc) -> None:
        self.watch = False
        if self.lease is not None:
            await asyncio.shield(self.lease.release())

    # -- the monitor, called from the sensor callbacks ------------------------------------------
    def on_fingers(self, msg: FingerWrenches) -> None:
        if not self.watch or self.monitor is None or self.collision is not None:
            return
        c = self.monitor.on_fingers(_vec(msg.left), _vec(msg.right))
        self.peak_finger_n = max(self.peak_finger_n, float(np.linalg.norm(_vec(msg.left))),
                                 float(np.linalg.norm(_vec(msg.right))))
        if c is not None:
            self._stop(c)

    def on_plate(self, msg: ForcePlateWrench) -> None:
        if not self.watch or not self.watch_plate or self.monitor is None or self.collision is not None:
            return
        a = self.io.arm.latest
        if a is None:
            return
        c = self.monitor.on_plate(np.asarray(a.positions_rad, float), _wrench6(msg.wrench), msg.header.stamp_s)
        if c is not None:
            self._stop(c)

    def _stop(self, c: Collision) -> None:
        self.collision = c
        self.hold_arm()
        a = self.io.arm.latest
        plate = self.monitor.plate if self.monitor is not None else None
        self.io.log.warning("collision in %s: %s (q %s, deviation %s, tare %s; longest control tick of the motion %.3f s, "
                            "robot time)", self.step, c.reason,
                            None if a is None else np.round(np.asarray(a.positions_rad), 3).tolist(),
                            None if plate is None else np.round(plate.last, 2).tolist(),
                            None if plate is None or plate.offset is None else np.round(plate.offset, 2).tolist(),
                            self.motion_tick_max_s)
        if plate is not None and plate.trace:
            t_end = plate.trace[-1][0]
            self.io.log.warning("  the plate's raw deviation (N) before it: %s", "; ".join(
                f"{t - t_end:+.2f}s {np.round(d[:3], 1).tolist()}" for t, d in plate.trace))
        if self.publish_event is not None:
            self.publish_event(ArmMonitorEvent(header=self.header(), kind=c.kind, value=c.value, threshold=c.threshold,
                                               reason=c.reason))

    def start_motion(self, expect_contact: bool = False, plate: bool = True) -> None:
        """A motion starts: the monitor's references are re-taken (001 sec 4.6.3)."""
        if self.monitor is not None:
            self.monitor.rebase()
            self.monitor.expect_contact = expect_contact
        self.watch, self.watch_plate = True, plate
        self.motion_tick_max_s = 0.0

    def expect(self, contact: bool) -> None:
        if self.monitor is not None:
            if self.monitor.expect_contact and not contact:
                self.monitor.fingers.rebase()  # the expected contact ended: new reference
            self.monitor.expect_contact = contact

    def check(self, step: str) -> None:
        """Between control ticks: collision, estop, lease."""
        if self.collision is not None:
            raise Abort("collision", self.collision.reason, step)
        if self.io.estopped():
            self.hold_arm()
            raise Abort("estop", self.io.estop_reason(), step)
        if self.lease is not None and self.lease.lost.is_set():
            raise Abort("failed", f"lost the lease: {self.lease.lost_reason}", step)

    # -- commands ---------------------------------------------------------------------------------
    def arm_to(self, q_rad, speed_radps: float | None = None, joint_speeds_radps=None) -> None:
        s = speed_radps or self.io.rd.arm.max_joint_speed_radps
        self.last_target_rad = np.asarray(q_rad, float).copy()
        self.io.pub_arm.put(ArmCmd(header=self.header(), positions_rad=np.asarray(q_rad, float), max_speed_radps=s,
                                   joint_speeds_radps=None if joint_speeds_radps is None else np.asarray(joint_speeds_radps, float),
                                   lease_id=self.lease.id("arm") if self.lease else ""))

    def stream_to(self, q_rad, ahead_s: float | None = None, turn_back: bool = False) -> None:
        """A set-point of a streamed motion, ``ahead_s`` ahead of where the arm is: the servos
        slew to it at the speed that gets there in that time (no staircase of full-speed jumps),
        each joint at its own (`streamed_joint_speeds`), so they arrive together and the
        fingertips stay on the motion's Cartesian path.

        With ``turn_back`` (the grasp machine's set-points): the servos' own set-point slews from
        the last target toward the new one, and lies between where the arm is and the last target,
        so the speed covers the farther of the two (`slew_origin`). From where the arm is alone, a
        set-point that turns back (the descent stopped by a contact: the target is where the
        fingertips met the surface, the servos' set-point still below it) got a speed for the few
        mm between the arm and the target, and the servos went on pressing into the surface for
        0.1-0.3 s after the stop (a scripted probe at 20 and 80 ms control ticks, session 21; with
        the farther origin: one tick). Not for the touch's hold, whose regulator turns its
        set-point back and forth every tick: a precaution, after both touch integration tests
        failed once with it there (in contact 41 % of a hold); they failed again beside a bench
        without it, so the cause is not settled."""
        look = ahead_s or self.lookahead_s()
        a = self.io.arm.latest
        q = np.asarray(q_rad, float)
        cur = q if a is None else np.asarray(a.positions_rad, float)
        if turn_back:
            cur = slew_origin(cur, self.last_target_rad, q)
        speeds = streamed_joint_speeds(cur, q, look, self.io.rd.arm.max_joint_speed_radps)
        # the fastest joint's speed is the one speed for all without coordinated_streaming
        self.arm_to(q, float(np.max(speeds)), speeds if self.io.cfg.motion.coordinated_streaming else None)

    def lookahead_s(self) -> float:
        """How far ahead a streamed set-point runs: ``motion.lookahead_s``, or two control ticks
        when the ticks are slower (a loaded machine, or the sim faster than real time), so the
        servos never reach a set-point and wait (a stop-and-go the force plate feels)."""
        return max(self.io.cfg.motion.lookahead_s, 3.0 * self.io.tick_s)

    def hold_arm(self) -> None:
        a = self.io.arm.latest
        if a is not None and self.lease is not None:
            self.arm_to(a.positions_rad)

    def gripper_to(self, aperture_m: float, effort_n: float) -> None:
        self.io.pub_grip.put(GripperCmd(header=self.header(), aperture_m=float(aperture_m), effort_n=float(effort_n),
                                        lease_id=self.lease.id("gripper") if self.lease else ""))

    # -- motions ----------------------------------------------------------------------------------
    async def tick(self, step: str) -> Snapshot:
        t0 = self.io.clock.now()
        await self.io.clock.sleep(1.0 / self.io.cfg.motion.rate_hz)
        dt = self.io.clock.now() - t0
        self.io.tick_s = 0.8 * self.io.tick_s + 0.2 * min(dt, 1.0)
        self.io.tick_max_s = max(self.io.tick_max_s, dt)
        self.motion_tick_max_s = max(self.motion_tick_max_s, dt)
        self.step = step
        self.check(step)
        return await self.fresh_snapshot(step)

    async def fresh_snapshot(self, step: str) -> Snapshot:
        """`ArmIO.snapshot`, a stale input ridden out as every tick does (`_ride_out_stale`):
        for a step's reading between motions (the eye-in-hand grasp's after its segmentation)."""
        try:
            return self.io.snapshot()
        except Abort as exc:
            self.hold_arm()
            exc.step = step
            if exc.outcome == "stale_input" and self.io.cfg.motion.stale_grace_s > 0:
                return await self._ride_out_stale(step, exc)
            raise

    async def _ride_out_stale(self, step: str, first: Abort) -> Snapshot:
        """A stale input has stopped the arm (`hold_arm`: it holds where its last state put it).
        Wait up to ``motion.stale_grace_s`` (robot time; a wall backstop for a frozen clock) for
        every input to be fresh again, checking collision, estop and lease as every tick does;
        then the motion goes on from where the arm is. Not fresh in time: `first` is raised
        (the action fails with ``stale_input``, as it did at once before session 22)."""
        io = self.io
        grace = io.cfg.motion.stale_grace_s
        t0 = io.clock.now()
        io.log.warning("%s: %s: the arm holds; waiting up to %.2f s (robot time) for fresh input", step, first.reason, grace)

        async def fresh_again() -> Snapshot | None:
            while io.clock.now() - t0 <= grace:
                await io.clock.sleep(1.0 / io.cfg.motion.rate_hz)
                self.check(step)
                try:
                    return io.snapshot(log_stale=False)
                except Abort as exc:
                    if exc.outcome != "stale_input":
                        raise
            return None

        try:
            s = await within(fresh_again(), backstop_s(grace))
        except TimeoutError:
            s = None
        if s is None:
            raise first
        io.stale_rides += 1
        io.log.info("%s: every input fresh again after %.2f s (robot time): the motion goes on (%d such holds so far)",
                    step, io.clock.now() - t0, io.stale_rides)
        return s

    async def move_joints(self, q_rad, step: str, speed_radps: float | None = None, expect_contact: bool = False,
                          record: Callable[[Snapshot], None] | None = None, min_s: float = 0.3) -> Snapshot:
        """A joint-space move along a minimum-jerk profile (peak ``motion.joint_speed_radps``),
        streamed as set-points: the servos' own constant-speed slew starts and stops with a
        velocity step, whose jolt on the force plate the monitor would take for a collision."""
        m = self.io.cfg.motion
        q1 = np.asarray(q_rad, float)
        self.start_motion(expect_contact)
        await self.tare_at_rest(step)
        q0 = self.io.snapshot().q_rad.copy()
        dq = q1 - q0
        T = max(min_s, 1.875 * float(np.max(np.abs(dq))) / (speed_radps or m.joint_speed_radps))

        def at(t: float) -> np.ndarray:
            tau = min(max(t / T, 0.0), 1.0)
            return q0 + dq * (10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5)

        t0 = self.io.clock.now()
        t_end = t0 + T + m.move_timeout_s
        while True:
            t = self.io.clock.now() - t0
            self.stream_to(at(t + self.lookahead_s()))
            s = await self.tick(step)
            if record is not None:
                record(s)
            if t >= T and np.max(np.abs(s.q_rad - q1)) < m.at_target_rad:
                self.io.log.info("move %s: %.2f s, control tick %.3f s (max %.3f s) of robot time", step, T,
                                 self.io.tick_s, self.io.tick_max_s)
                return s
            if self.io.clock.now() > t_end:
                self.hold_arm()
                raise Abort("timeout", f"the arm did not reach its target within {T + m.move_timeout_s:.0f} s", step)

    async def carriage_to(self, height_m: float, step: str) -> None:
        m = self.io.cfg.motion
        z = self.io.rd.zenither
        h = float(min(max(height_m, z.min_height_m), z.max_height_m))
        if abs(self.io.snapshot().carriage_m - h) < m.carriage_tolerance_m:
            return
        self.start_motion(False, plate=False)  # the carriage's acceleration shows on the plate: fingers only
        self.io.pub_zen.put(ZenitherCmd(header=self.header(), height_m=h,
                                        lease_id=self.lease.id("zenither") if self.lease else ""))
        t_end = self.io.clock.now() + m.carriage_timeout_s
        while True:
            s = await self.tick(step)
            zs = self.io.zen.latest
            if abs(s.carriage_m - h) < m.carriage_tolerance_m and zs is not None and not zs.moving:
                # the carriage's stop rings on the force plate: let it settle before the next motion's tare
                await self.wait(m.carriage_settle_s, step)
                return
            if self.io.clock.now() > t_end:
                raise Abort("timeout", f"the carriage did not reach {h:.3f} m within {m.carriage_timeout_s:.0f} s", step)

    async def line(self, xy, z_to_m: float, finger_yaw_rad: float, speed_mps: float, step: str, *,
                   expect_contact: bool = False, until: Callable[[Snapshot], str] | None = None,
                   record: Callable[[Snapshot], None] | None = None) -> tuple[Snapshot, str]:
        """The fingertips along a vertical line above ``xy`` to ``z_to_m`` (base) at ``speed_mps``;
        ``until(snapshot)`` returning a non-empty reason ends it early (the arm held there)."""
        rd = self.io.rd
        m = self.io.cfg.motion
        s = self.io.snapshot()
        z0 = float(s.tips_m(rd)[2])
        try:
            pose0 = solve_overhead(xy, z0, finger_yaw_rad, s.carriage_m, rd)
        except OutsideWorkspace as exc:
            raise Abort("failed", exc.reason, step) from None
        q_prev = roll_near(pose0.q_rad, s.q_rad, rd)
        if np.max(np.abs(q_prev - s.q_rad)) > m.line_start_rad:
            # the arm is not on the line's pose (a hand tilted by a contact, fingertips off ``xy``): a
            # smooth joint move onto it first; the line's first set-point would jump there at once
            s = await self.move_joints(q_prev, step, expect_contact=expect_contact, record=record,
                                       min_s=m.line_start_move_s)
        self.start_motion(expect_contact)
        await self.tare_at_rest(step)
        t0 = self.io.clock.now()
        length = abs(z_to_m - z0)
        T = trapezoid_duration(length, speed_mps, m.line_accel_mps2)
        t_end = t0 + T + 10.0
        while True:
            look = self.lookahead_s()
            # the set-point follows an acceleration-limited profile in robot time
            t = self.io.clock.now() - t0
            sgn = -1.0 if z_to_m < z0 else 1.0
            z = z0 + sgn * trapezoid(t + look, length, speed_mps, m.line_accel_mps2)
            try:
                pose = solve_overhead(xy, z, finger_yaw_rad, s.carriage_m, rd)
            except OutsideWorkspace as exc:
                self.hold_arm()
                raise Abort("failed", exc.reason, step) from None
            q_prev = roll_near(pose.q_rad, q_prev, rd)  # the wrist roll continuous (no pi flip of the hand)
            self.stream_to(q_prev)
            s = await self.tick(step)
            if record is not None:
                record(s)
            if until is not None:
                why = until(s)
                if why:
                    self.hold_arm()
                    return s, why
            if t >= T and abs(float(s.tips_m(rd)[2]) - z_to_m) < 0.003:
                return s, ""
            if self.io.clock.now() > t_end:
                self.hold_arm()
                raise Abort("timeout", f"the fingertips did not reach {z_to_m:.3f} m (at {float(s.tips_m(rd)[2]):.3f} m, "
                                       f"set-point {z:.3f} m)", step)

    async def tare_at_rest(self, step: str) -> None:
        """Before a motion's first set-point: control ticks (the arm held where it is) until the
        force plate's monitor has its tare, so the tare is the deviation of the arm at rest and
        not of the motion's first 0.1 s (a start's jolt rings on the plate at ~10 Hz, up to 12 N
        seen: a tare taken inside it put the ringing's other half over 4 N). At most
        ``monitor.tare_timeout_s`` (robot time), and again while the tare's window spreads over
        more than ``monitor.tare_band_n`` (the previous motion's stop ringing); without a plate
        table or a tare, nothing."""
        plate = self.monitor.plate if self.monitor is not None else None
        if plate is None or not plate.tare or not self.watch_plate:
            return
        mc = self.io.cfg.monitor
        t_end = self.io.clock.now() + mc.tare_timeout_s
        while self.io.clock.now() < t_end:
            if plate.offset is not None:
                if plate.window_spread_n() <= mc.tare_band_n:
                    return
                plate.rebase()  # the previous motion's stop still rings: take the tare again
            await self.tick(step)
        self.io.log.info("%s: the force plate did not settle within %.1f N in %.1f s before the motion (the tare from "
                         "the last samples)", step, mc.tare_band_n, mc.tare_timeout_s)

    async def wait(self, seconds: float, step: str) -> Snapshot:
        t_end = self.io.clock.now() + seconds
        s = self.io.snapshot()
        while self.io.clock.now() < t_end:
            s = await self.tick(step)
        return s


def finger_yaw_of(q_rad) -> float:
    """The closing axis' yaw in ``base`` of an overhead pose (arm_base axes are parallel to base)."""
    from services.common.kinematics import finger_yaw_rad

    return finger_yaw_rad(q_rad)


def trapezoid(t: float, length: float, v: float, a: float) -> float:
    """Distance travelled at time ``t`` along ``length`` with speed ``v`` and acceleration ``a``."""
    if length <= 0:
        return 0.0
    ta = v / a
    if length < v * ta:  # a triangle: never at full speed
        ta = math.sqrt(length / a)
        v = a * ta
    T = trapezoid_duration(length, v, a)
    t = min(max(t, 0.0), T)
    if t < ta:
        return 0.5 * a * t * t
    if t > T - ta:
        return length - 0.5 * a * (T - t) ** 2
    return 0.5 * a * ta * ta + v * (t - ta)


def trapezoid_duration(length: float, v: float, a: float) -> float:
    if length <= 0:
        return 0.0
    ta = v / a
    if length < v * ta:
        return 2 * math.sqrt(length / a)
    return length / v + ta


def is_overhead(q_rad, tol_rad: float = 0.05) -> bool:
    """The last link points straight down (the overhead grasp's pose, 001 sec 4.4.1)."""
    from services.common.kinematics import fk_tcp_in_arm_base

    return bool(fk_tcp_in_arm_base(q_rad)[2, 0] < -math.cos(tol_rad))


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
