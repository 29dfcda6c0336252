"""The executive's safety monitors on the whole stack under the supervisor (issue 12, "Done when":
the fault tests), measured on the sim's own state (truth and hardware states are the referee):

1. SIGSTOP perception during a scan: the executive sees its heartbeat stop, fails the behaviour
   with a reason that names perception; the base is at rest; after SIGCONT the next click is taken.
2. The estop engaged while the arm moves in a grasp: arm and base at rest within 0.5 s of robot
   time, the arm holding where it was; the executive says estop and refuses clicks with that
   reason until the release; then the next click is taken.
3. kill -9 manipulation while the arm moves: the arm at rest within 0.5 s of robot time and held
   there (the sim revokes the dead owner's lease and holds the arm), the behaviour failed naming
   manipulation, manipulation restarted by the supervisor, the next click taken.

One stack (scenario ``phone_near_table``: the phone on a table 0.7 m ahead) serves the three, in
this order: the estop leaves the arm out over the table where it stopped, so the click after the
release starts by stowing it (the executive's rule: an empty gripper's arm is folded before the
base moves), and that stow is the arm motion the kill -9 of manipulation interrupts; run alone,
test 3 kills manipulation during the grasp instead. Each test waits for the stack to be ready,
so one failing does not fail the next. Stop times are printed (``pytest -s``).
"""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from schemas.action import ActionStatus, Feedback
from schemas.click import ClickStatus
from schemas.executive import StopRequest
from schemas.hw import ArmState, EStop, EStopRelease, Odometry, TiltState, ZenitherState
from schemas.manipulation import ManipFeedback
from services.common.bus import Fifo, Latest
from tests.helpers.stack import FullStack, StackProcess

pytestmark = pytest.mark.timeout(300)

ARM_MOVING_RADPS = 0.03   # a joint faster than this: the arm is moving
ARM_STILL_RADPS = 0.01    # every joint slower than this: at rest (as tests/integration/test_owner_death.py)
BASE_STILL_MPS, BASE_STILL_RADPS = 0.01, 0.02
STEADY_S = 0.3           # the fault comes once the arm has moved this long (robot s): under way, not starting
LIMIT_S = 0.5             # issue 12: at zero within 0.5 s of robot time


@pytest.fixture(scope="module")
def stack_proc(tmp_path_factory):
    proc = StackProcess(tmp_path_factory.mktemp("faults"), "phone_near_table").start()
    yield proc
    proc.stop()


def arm_speed(a: ArmState) -> float:
    return float(np.max(np.abs(a.velocities_radps)))


def base_still(o: Odometry) -> bool:
    return abs(o.linear_mps) < BASE_STILL_MPS and abs(o.angular_radps) < BASE_STILL_RADPS


async def phone_click(st: FullStack):
    """A click on the phone, from the sim's truth (the user's perfect pointing)."""
    t = await st.truth.wait_for(lambda t: any(o.category == "cellphone" for o in t.objects), 10)
    phone = next(o for o in t.objects if o.category == "cellphone")
    p = t.world_to_base(phone.pose.position_m)
    return st.click((p[0], p[1], p[2]))


async def next_click_works(st: FullStack, status) -> None:
    """The robot is ready again without a restart of the stack: a click is taken (then stopped)."""
    await st.ready(90)
    c = await phone_click(st)
    taken = await status.wait_for(lambda s: s.id == c.id, 20)
    assert taken.accepted, taken
    await st.state.wait_for(lambda s: s.mode == "busy", 20)
    st.bus.publish(st.bus.keys.service("executive", "stop"), StopRequest(reason="test over"))
    out = await st.outcome(60)
    assert out.click_id == c.id and out.outcome == "cancelled", out
    await st.ready(60)


MOVING_STEPS = ("descend", "stow")
"""Arm-action steps in which the arm itself moves (the grasp's descent, the stow's fold; the
grasp's approach starts with the carriage, whose motion swings the joints a little)."""


async def wait_arm_moving(st: FullStack, arm, steps: dict[str, str], timeout_s: float, runs0: int) -> tuple[str, ArmState]:
    """Until an arm action is in a step that moves the arm and the arm moves; (action, arm state).
    `NotMoving` if the behaviour ends first (``behaviours_run`` past ``runs0``)."""
    t_end = st.bus.clock.now() + timeout_s
    since: float | None = None  # the start of the current stretch of motion
    while st.bus.clock.now() < t_end:
        a = await arm.wait_for(lambda a: True, 5)
        live = [k for k, v in steps.items() if v in MOVING_STEPS]
        moving = bool(live) and arm_speed(a) > ARM_MOVING_RADPS
        since = (since if since is not None else a.header.stamp_s) if moving else None
        if moving and a.header.stamp_s - since >= STEADY_S:
            return live[0], a
        if st.state.latest is not None and st.state.latest.behaviours_run > runs0:
            raise NotMoving(f"the behaviour ended before the arm moved: {st.state.latest.last_outcome}: "
                            f"{st.state.latest.last_reason}")
    raise AssertionError(f"the arm never moved in an arm action within {timeout_s} s (robot); steps {steps}; "
                         f"executive {st.state.latest}\n{st.output()[-3000:]}")


class NotMoving(Exception):
    pass


async def click_until(st: FullStack, status, reached, what: str):
    """A click on the phone, then ``await reached()`` (it raises `NotMoving` if the behaviour ends
    first); (click, what it returned). The faults here are these tests' subject, not the pipeline
    before them: if the behaviour ends before the moment to fault it (seen under load 10-13 on 2
    cores: perception's zenither lease lapsed in Fine's grasp scan; the sim's loop stalled 3.9 s
    and navigation's lease request timed out), that is printed and the click is made once more."""
    for attempt in (1, 2):
        await st.ready(90)
        runs0 = st.state.latest.behaviours_run
        c = await phone_click(st)
        assert (await status.wait_for(lambda s: s.id == c.id, 20)).accepted
        try:
            return c, await reached(runs0)
        except NotMoving as exc:
            await st.outcome(30)
            print(f"\n{what}, attempt {attempt}: {exc}")
            if attempt == 2:
                raise AssertionError(f"{what}: {exc}\n{st.output()[-3000:]}") from None


async def click_until_the_arm_moves(st: FullStack, arm, steps: dict[str, str], status, timeout_s: float = 200):
    """(click, action, arm state) once the arm moves in an arm action."""
    c, (action, moving) = await click_until(st, status, lambda runs0: wait_arm_moving(st, arm, steps, timeout_s, runs0),
                                            "waiting for the arm to move")
    return c, action, moving


def state_logs(st: FullStack):
    """Every arm and base state in order (a `Latest` subscription skips the samples a busy test
    loop did not take in time, which once read as a 0.46 s stop on a loaded machine)."""
    bus, k = st.bus, st.bus.keys
    return bus.subscribe(k.arm_state, ArmState, Fifo(8192)), bus.subscribe(k.base_odom, Odometry, Fifo(8192))


async def wait_at_rest(st: FullStack, arm, odom, t0: float, what: str) -> tuple[float, float, ArmState]:
    """The robot times (after ``t0``) of the sim's first arm and base states at rest (``arm`` and
    ``odom`` from `state_logs`, so that no sample is skipped)."""
    still_arm = await arm.wait_for(lambda a: arm_speed(a) < ARM_STILL_RADPS and a.header.stamp_s >= t0, 10)
    still_base = await odom.wait_for(lambda o: base_still(o) and o.header.stamp_s >= t0, 10)
    arm_s, base_s = still_arm.header.stamp_s - t0, still_base.header.stamp_s - t0
    print(f"\n{what}: arm at rest {arm_s:.3f} s, base at rest {base_s:.3f} s (robot time)")
    return arm_s, base_s, still_arm


async def assert_arm_holds(arm, still: ArmState, for_s: float) -> None:
    """Holding its position (not falling, not going on to its old target) for ``for_s`` robot s."""
    t_end = still.header.stamp_s + for_s
    worst = 0.0
    while True:
        a = await arm.wait_for(lambda a: True, 5)
        worst = max(worst, float(np.max(np.abs(np.asarray(a.positions_rad) - np.asarray(still.positions_rad)))))
        if a.header.stamp_s >= t_end:
            break
    print(f"arm drift over {for_s:.1f} s after it stopped: {worst:.4f} rad")
    assert worst < 0.02, f"the arm did not hold its position: {worst:.3f} rad off in {for_s} s"


def subscriptions(st: FullStack):
    """The arm and base states, the executive's click statuses, and the state of every arm action
    of manipulation (action name -> its goal's last state)."""
    bus, k = st.bus, st.bus.keys
    arm = bus.subscribe(k.arm_state, ArmState, Latest())
    odom = bus.subscribe(k.base_odom, Odometry, Latest())
    status = bus.subscribe(k.service("executive", "click", "status"), ClickStatus, Fifo(32))
    steps: dict[str, str] = {}  # arm action -> its running goal's last feedback step ("" when none runs)
    for a in ("grasp", "stow", "place", "deliver", "touch"):
        bus.subscribe(k.action("manipulation", a, "status"), ActionStatus, Fifo(32),
                      lambda s, a=a: steps.__setitem__(a, "") if s.state != "executing" else None)
        bus.subscribe(k.action("manipulation", a, "feedback") + "/*", Feedback[ManipFeedback], Fifo(64),
                      lambda f, a=a: steps.__setitem__(a, f.feedback.step))
    return arm, odom, status, steps


async def test_sigstop_perception_during_a_scan_fails_the_behaviour_and_recovers(stack_proc):
    async with FullStack(None, process=stack_proc) as st:
        await st.ready()
        bus, k = st.bus, st.bus.keys
        _arm, odom, status, _ = subscriptions(st)
        scanning: dict[str, str] = {}
        bus.subscribe(k.action("perception", "scan", "status"), ActionStatus, Fifo(32),
                      lambda m: scanning.__setitem__("state", m.state))
        tilt = bus.subscribe(k.tilt_state, TiltState, Latest())
        last_moving: dict[str, float] = {}  # robot time each actuator was last seen moving after the SIGSTOP
        t_stop: float | None = None

        def seen(name: str, stamp_s: float, speed: float) -> None:
            if t_stop is not None and stamp_s >= t_stop:
                last_moving.setdefault(name, t_stop)
                if speed >= 1e-3:
                    last_moving[name] = stamp_s

        bus.subscribe(k.tilt_state, TiltState, Fifo(256), lambda m: seen("tilt servo", m.header.stamp_s, abs(m.velocity_radps)))
        bus.subscribe(k.zenither_state, ZenitherState, Fifo(256), lambda m: seen("carriage", m.header.stamp_s, abs(m.velocity_mps)))
        bus.subscribe(k.base_odom, Odometry, Fifo(256), lambda m: seen("base", m.header.stamp_s, abs(m.linear_mps) + abs(m.angular_radps)))

        async def sweep_under_way(runs0: int) -> None:
            while True:
                t = await tilt.wait_for(lambda t: True, 60)
                if scanning.get("state") == "executing" and abs(t.velocity_radps) > 0.05:
                    return
                if st.state.latest.behaviours_run > runs0:
                    raise NotMoving(f"the behaviour ended before a scan swept: {st.state.latest.last_reason}")

        c, _ = await click_until(st, status, sweep_under_way, "waiting for a scan's sweep")
        pid = await st.pid("perception")
        t_stop, wall0 = bus.clock.now(), time.monotonic()
        os.kill(pid, signal.SIGSTOP)
        try:
            out = await st.outcome(60)
            wall_s, robot_s = time.monotonic() - wall0, out.header.stamp_s - t_stop
            print(f"\nSIGSTOP perception mid-scan: behaviour failed {robot_s:.2f} s robot / {wall_s:.2f} s wall later: "
                  f"{out.reason!r}")
            assert out.click_id == c.id and out.outcome == "failed" and "perception" in out.reason, out
            o = await odom.wait_for(lambda o: True, 5)
            assert base_still(o), f"the base moves after the behaviour failed: {o}"
            # quiet for 1 s: each one's last motion is then its stop time
            await tilt.wait_for(lambda t: len(last_moving) == 3 and all(t.header.stamp_s - v >= 1.0 for v in last_moving.values()), 30)
            print("at rest (last motion) after the SIGSTOP, robot s: "
                  + ", ".join(f"{n} {v - t_stop:.2f}" for n, v in sorted(last_moving.items()))
                  + " (the base does not move during a scan; the frozen scan's carriage and servo are paused when its "
                    "LeaseAlive beats stop, and held there when its lease lapses)")
            assert last_moving["base"] - t_stop < LIMIT_S, "the base moved after the SIGSTOP"
        finally:
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass  # the supervisor killed the hung process already (its 10 s wall bound)
        await next_click_works(st, status)


async def test_estop_mid_grasp_stops_arm_and_base_and_refuses_clicks_until_released(stack_proc):
    async with FullStack(None, process=stack_proc) as st:
        await st.ready()
        bus, k = st.bus, st.bus.keys
        arm, odom, status, manip = subscriptions(st)
        logs = state_logs(st)
        c, action, moving = await click_until_the_arm_moves(st, arm, manip, status)
        assert action == "grasp", action
        t_e = bus.clock.now()
        bus.publish(k.estop, EStop(engaged=True, reason="test: estop mid-grasp"))
        try:
            arm_s, base_s, still = await wait_at_rest(st, *logs, t_e, f"estop mid-grasp (arm at {arm_speed(moving):.2f} rad/s)")
            assert arm_s < LIMIT_S and base_s < LIMIT_S, (arm_s, base_s)
            await assert_arm_holds(arm, still, 1.0)
            out = await st.outcome(60)
            print(f"behaviour failed {out.header.stamp_s - t_e:.2f} s (robot) after the estop: {out.reason!r}")
            assert out.click_id == c.id and out.outcome == "failed" and "emergency stop" in out.reason, out
            s = await st.state.wait_for(lambda s: s.mode == "estop", 10)
            assert any("emergency stop" in f for f in s.faults), s
            c2 = await phone_click(st)
            refused = await status.wait_for(lambda s: s.id == c2.id, 20)
            assert not refused.accepted and "emergency stop" in refused.reason, refused
        finally:
            bus.publish(k.estop_release, EStopRelease(operator="test", reason="estop test over"))
        await st.state.wait_for(lambda s: s.mode == "waiting", 30)
        await next_click_works(st, status)


async def test_kill_manipulation_while_the_arm_moves_holds_the_arm_fails_the_behaviour_and_recovers(stack_proc):
    async with FullStack(None, process=stack_proc) as st:
        await st.ready()
        bus = st.bus
        arm, odom, status, manip = subscriptions(st)
        logs = state_logs(st)
        restarts0 = (await st.status())
        restarts0 = next(s.restarts for s in restarts0.services if s.name == "manipulation")
        c, action, moving = await click_until_the_arm_moves(st, arm, manip, status)
        pid = await st.pid("manipulation")
        t_kill = bus.clock.now()
        os.kill(pid, signal.SIGKILL)
        arm_s, base_s, still = await wait_at_rest(st, *logs, t_kill,
                                                  f"kill -9 manipulation during {action} (arm at {arm_speed(moving):.2f} rad/s)")
        assert arm_s < LIMIT_S and base_s < LIMIT_S, (arm_s, base_s)
        assert float(np.max(np.abs(np.asarray(still.target_rad) - np.asarray(still.positions_rad)))) < 0.02, \
            "held where it was, not sent on to its last target"
        await assert_arm_holds(arm, still, 1.0)
        out = await st.outcome(60)
        print(f"behaviour failed {out.header.stamp_s - t_kill:.2f} s (robot) after the kill: {out.reason!r}")
        assert out.click_id == c.id and out.outcome == "failed" and "manipulation" in out.reason, out
        await st.wait_status(lambda s: s["manipulation"].restarts > restarts0 and s["manipulation"].alive, 60,
                             "manipulation restarted")
        await next_click_works(st, status)
