"""The evaluation's simulated user on a loopback bus, against a stand-in for the sim's pointer:
a user who sees their spot land on something else (the robot, after it drove closer) points at
another point of the same table top, as a person would; a spot that lands where they aim is kept.
The user points when the interface says it watches, and turns the laser off and on again when the
robot, watching, takes no click (the detector sees a spot by its appearing)."""

from __future__ import annotations

import asyncio
import math

import numpy as np

from eval.harness.core import Aim
from eval.harness.stack import LASER_OFF_S, REPOINT_AFTER_S, Pointer, TruthLog, User
from schemas.common import Header, Pose2D
from schemas.interface import InterfaceState
from schemas.sim import LaserPointerCmd, Truth
from services.common.bus import Fifo, Latest

AIM = (2.0, 0.0, 0.72)
ALTERNATIVES = ((2.0, 0.25, 0.72), (2.1, -0.25, 0.72))
ROBOT_CHEST = (1.2, 0.0, 0.95)       # where a blocked ray ends


async def _pointer(bus, blocked: set, stop: asyncio.Event) -> list:
    """A pointer at 100 Hz of robot time: the spot is the aim unless the aim is blocked."""
    cmds = bus.subscribe(bus.keys.sim_laser_pointer, LaserPointerCmd, Latest())
    seen, t = [], 0.0
    while not stop.is_set():
        cmd = cmds.latest
        spot = None
        if cmd is not None and cmd.on:
            aim = tuple(round(v, 6) for v in cmd.target_world_m)
            if not seen or seen[-1] != aim:
                seen.append(aim)
            spot = ROBOT_CHEST if aim in blocked else aim
        t += 0.01
        bus.publish(bus.keys.sim_truth("state"), Truth(header=Header(stamp_s=t, frame="world"),
                                                       robot=Pose2D(x_m=0.0, y_m=0.0, theta_rad=0.0),
                                                       laser_spot_world_m=spot))
        await asyncio.sleep(0.005)
    cmds.close()
    return seen


async def _aim_once(router, namespace, blocked: set) -> tuple[np.ndarray, str, list]:
    async with router.bus(namespace) as bus:
        stop = asyncio.Event()
        pointer = asyncio.create_task(_pointer(bus, blocked, stop))
        truth = TruthLog(bus)
        await truth.wait(lambda t: True, 10, "a first truth sample")
        user = User(bus, truth)
        click, aimed, why = await user.click(Aim("point", point_m=AIM, alternatives_m=ALTERNATIVES), None,
                                             ask=False, timeout_s=1.0)
        stop.set()
        seen = await pointer
        truth.sub.close()
        assert click is None     # no interface on this bus: the user gives up after its timeout
        return aimed, why, seen


async def test_a_user_whose_spot_lands_on_the_robot_points_at_another_place_on_the_table(router, namespace):
    aimed, why, seen = await _aim_once(router, namespace, blocked={AIM})
    assert math.dist(aimed, ALTERNATIVES[0]) < 1e-6
    assert seen[:2] == [AIM, ALTERNATIVES[0]]
    assert "0.0 cm from the aimed point" in why


async def test_a_user_whose_spot_lands_where_they_aim_keeps_the_aim(router, namespace):
    aimed, why, seen = await _aim_once(router, namespace, blocked=set())
    assert math.dist(aimed, AIM) < 1e-6 and seen == [AIM]


async def test_a_user_who_sees_every_spot_hidden_keeps_the_first_and_says_why(router, namespace):
    aimed, why, seen = await _aim_once(router, namespace, blocked={AIM, *ALTERNATIVES})
    assert math.dist(aimed, AIM) < 1e-6 and seen[-1] == AIM and len(seen) == 4
    assert "line of sight" in why


async def test_the_next_trial_stops_a_behaviour_the_last_one_left_running(router, namespace, tmp_path):
    """A click that came after the robot stopped waiting for it started a behaviour; the next trial
    stops it (a StopRequest) and starts with the executive waiting, not busy for 60 s."""
    from eval.harness.stack import EvalStack
    from schemas.executive import ExecutiveState, StopRequest

    async with router.bus(namespace) as bus:
        k = bus.keys
        stops = bus.subscribe(k.service("executive", "stop"), StopRequest, Latest())
        mode = {"m": "busy"}
        done = asyncio.Event()

        async def executive():
            while not done.is_set():
                if stops.latest is not None:
                    mode["m"] = "waiting"
                bus.publish(k.service("executive", "state"), ExecutiveState(mode=mode["m"], waiting_for_click=mode["m"] == "busy"))
                await asyncio.sleep(0.02)

        task = asyncio.create_task(executive())
        stack = EvalStack(tmp_path, "x.toml")
        stack.bus = bus
        assert await stack.settle_executive(timeout_s=5)
        assert stops.latest is not None and "next trial" in stops.latest.reason and mode["m"] == "waiting"
        # an executive already waiting is left alone
        stops2 = bus.subscribe(k.service("executive", "stop"), StopRequest, Fifo(4))
        assert await stack.settle_executive(timeout_s=5) and stops2.get_nowait() is None
        done.set()
        await task


async def _interface(bus, listening: bool, stop: asyncio.Event) -> None:
    """An interface's state at 20 Hz: watching (a frame fed to the detectors each time) or idle."""
    frames = 0
    while not stop.is_set():
        frames += listening
        bus.publish(bus.keys.interface_state, InterfaceState(mode="watching" if listening else "idle", listening=listening,
                                                            omni_frames_watched=frames))
        await asyncio.sleep(0.05)


async def test_the_user_waits_for_the_robot_to_watch_before_pointing(router, namespace):
    async with router.bus(namespace) as bus:
        truth = TruthLog(bus)
        stop = asyncio.Event()
        idle = asyncio.create_task(_interface(bus, False, stop))
        assert not await Pointer(bus, truth).ready(timeout_s=1.0)
        stop.set()
        await idle
        stop.clear()
        watching = asyncio.create_task(_interface(bus, True, stop))
        assert await Pointer(bus, truth).ready(timeout_s=5.0)
        stop.set()
        await watching


async def test_a_spot_the_watching_robot_does_not_take_is_turned_off_and_on_again(router, namespace):
    async with router.bus(namespace) as bus:
        stop = asyncio.Event()
        tasks = [asyncio.create_task(_pointer(bus, set(), stop)), asyncio.create_task(_interface(bus, True, stop))]
        truth = TruthLog(bus)
        await truth.wait(lambda t: True, 10, "a first truth sample")
        got = []   # (on, robot time when the command was heard)
        bus.subscribe(bus.keys.sim_laser_pointer, LaserPointerCmd, Fifo(64),
                      callback=lambda c: got.append((c.on, truth.latest.header.stamp_s)))
        user = User(bus, truth)
        # the stand-in sim runs at ~2x: 10 s of robot time are ~5 s of wall
        click, _aimed, why = await user.click(Aim("point", point_m=AIM), None, ask=False, timeout_s=9.0)
        stop.set()
        for t in tasks:
            await t
        assert click is None and user.pointer.repoints >= 1 and "off and on again" in why, why
        ons = [on for on, _ in got]
        assert ons[:3] == [True, False, True] and ons[-1] is False, ons   # on, off, on again; off at the end
        (_, t_on), (_, t_off), (_, t_on2) = got[:3]
        assert REPOINT_AFTER_S - 0.3 <= t_off - t_on <= REPOINT_AFTER_S + 1.0, got
        assert LASER_OFF_S - 0.1 <= t_on2 - t_off <= LASER_OFF_S + 1.0, got
