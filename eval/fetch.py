"""The Clickable World fetch (003 experiment 3) as the demo plays it: the simulated user, seated,
points the laser at the phone on the table; the robot approaches (asking for a second click when
the first is far), grasps it, backs away and turns; the user points at themself; the robot hands
the phone over. The demo referees every stage from the sim's truth (it is evaluation code, in
eval/): the clicks against the true spot at their time, the phone lifted and held, the phone in
the person's hand zone during the hand-over.

`SimUser` is the simulated user: it aims the sim's laser pointer at a world point until the
interface turns it into a click (for the executive, or in answer to the robot's request for a
second click), and keeps the truth history needed to referee a click at its timestamp.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from schemas.click import Click, ClickRequest
from schemas.executive import BehaviourOutcome, ExecutiveState
from schemas.sim import SnapshotReply, SnapshotRequest, Truth
from eval.harness.stack import Pointer, TruthLog
from services.common.bus import Bus, Fifo, Latest
from eval.finger_plot import plot_finger_forces, record_fingers
from services.executive.cli import format_state


from eval.harness.core import SELF_LOCAL_M, person_frame, person_point_world  # noqa: E402,F401 (the user's geometry)


def in_hand_zone(person: Any, p_world: np.ndarray) -> bool:
    """Can the seated person take an object at ``p_world`` without standing up (003 sec V)?
    In front of them, within a forearm's reach of the torso, between lap and chin height."""
    c, yaw = person_frame(person)
    d = np.asarray(p_world[:2]) - c
    lx = math.cos(yaw) * d[0] + math.sin(yaw) * d[1]
    ly = -math.sin(yaw) * d[0] + math.cos(yaw) * d[1]
    return 0.05 <= lx <= 0.65 and abs(ly) <= 0.40 and 0.50 <= float(p_world[2]) <= 1.30


class SimUser:
    """The seated user with the laser pointer; the truth history (the harness's `TruthLog`) to
    referee clicks at their own time."""

    def __init__(self, bus: Bus):
        k = bus.keys
        self.bus = bus
        self.truth = TruthLog(bus)
        self.pointer = Pointer(bus, self.truth)
        self.clicks = bus.subscribe(k.click, Click, Fifo(16))
        self.requests = bus.subscribe(k.click_request, ClickRequest, Fifo(8))

    async def first_truth(self, timeout_s: float = 30.0) -> Truth:
        return await self.truth.wait(lambda _t: True, timeout_s)

    async def point_at(self, target_world: np.ndarray, *, request_id: str = "", timeout_s: float = 60.0,
                       on_missed=None) -> Click:
        """Shine the laser at ``target_world`` until a click comes (answering ``request_id`` if
        given), as a person does (`eval.harness.stack.Pointer`: when the robot is ready; off and on
        again when nothing happens); the laser goes off after. A click that never came:
        ``on_missed()`` is awaited with the laser still on (pictures of what the robot saw), then
        the timeout is raised."""
        t_end = time.monotonic() + timeout_s
        await self.pointer.ready(timeout_s)
        self.pointer.on(target_world)
        try:
            click = await self.pointer.wait_click(self.clicks, target_world, max(1.0, t_end - time.monotonic()),
                                                  accept=lambda c: not request_id or c.request_id == request_id)
            if click is None:
                if on_missed is not None:
                    await on_missed()
                raise asyncio.TimeoutError(f"no click within {timeout_s:.0f} s of the laser on "
                                           f"({self.pointer.repoints} time(s) off and on again)")
            return click
        finally:
            self.pointer.off()

    def click_error_m(self, click: Click, target_world: np.ndarray) -> tuple[float, float | None]:
        """The click's error against the point aimed at, and against the true spot at the
        click's time (both in base, by truth at the click's time)."""
        t = self.truth.at(click.header.stamp_s)
        aim = float(np.linalg.norm(np.asarray(click.point_m) - t.world_to_base(target_world)))
        spot = None
        if t.laser_spot_world_m is not None:
            spot = float(np.linalg.norm(np.asarray(click.point_m) - t.world_to_base(t.laser_spot_world_m)))
        return aim, spot


async def snapshot(bus: Bus, out: Path, name: str, cameras: tuple[str, ...] = ("chase",)) -> list[str]:
    """A chase-camera picture of the scene now (or of ``cameras``), as ``out/<name>_<camera>.png``. The sim writes
    snapshots only into the stack's run folder (the secure stack's confinement): asked for there,
    copied here."""
    import shutil

    from schemas.common import Empty
    from schemas.supervisor import StackStatus

    st = await bus.query(bus.keys.supervisor("status"), Empty(), StackStatus, timeout=5)
    rep = await bus.query(bus.keys.sim_snapshot, SnapshotRequest(out_dir=str(Path(st.run_dir) / "snapshots" / name),
                                                                 cameras=list(cameras)), SnapshotReply, timeout=60)
    return [str(shutil.copy2(p, out / f"{name}_{Path(p).name}")) for p in rep.paths]


async def run_fetch(bus: Bus, n: Any, out: Path, scenario: Any) -> None:
    """The fetch; ``n`` is the demo's narrator (step / info / check)."""
    k = bus.keys
    user = SimUser(bus)
    states = bus.subscribe(k.service("executive", "state"), ExecutiveState, Latest())
    outcomes = bus.subscribe(k.service("executive", "outcome"), BehaviourOutcome, Fifo(8))
    forces: list = []
    record_fingers(bus, forces)  # (t, left xyz, right xyz) from hw/fingers/wrench
    world = await user.first_truth()
    phone = next((o for o in world.objects if o.category == "cellphone"), None)
    if not n.check(phone is not None and scenario.person is not None, "the scenario has a phone and a seated person"):
        return
    st = await states.wait_for(lambda s: s.mode == "waiting" and s.robot_state == "Free_To_Grasp", 60)
    n.info(f"executive: {format_state(st)}")
    timelines: list[dict] = []

    async def follow(behaviour_done: asyncio.Future, aim: np.ndarray, stage: str) -> BehaviourOutcome:
        """Print the executive's state as it changes; answer requests for a second click."""
        last = ""
        req_task = asyncio.ensure_future(user.requests.get())
        out_task = asyncio.ensure_future(outcomes.get())
        try:
            while True:
                st_task = asyncio.ensure_future(states.get())
                done, _ = await asyncio.wait({req_task, out_task, st_task}, timeout=240, return_when=asyncio.FIRST_COMPLETED)
                if not done:
                    raise asyncio.TimeoutError(f"{stage}: no news from the executive in 240 s")
                if st_task in done:
                    line = format_state(st_task.result())
                    if line != last:
                        n.info(f"  {line}")
                        last = line
                else:
                    st_task.cancel()
                if req_task in done:
                    req = req_task.result()
                    n.info(f"  the robot asks: \"{req.reason}\"; the user points again")
                    c2 = await user.point_at(aim, request_id=req.id)
                    e, s = user.click_error_m(c2, aim)
                    n.info(f"  second click {c2.id}: {e * 100:.1f} cm from the aim point"
                           + (f", {s * 100:.1f} cm from the true spot at its time" if s is not None else ""))
                    req_task = asyncio.ensure_future(user.requests.get())
                if out_task in done:
                    return out_task.result()
        finally:
            req_task.cancel()
            out_task.cancel()

    # -- 1. the phone -------------------------------------------------------------------------------
    phone_world = np.asarray(phone.pose.position_m)
    n.step("the user points the green laser at the phone on the table")
    c1 = await user.point_at(phone_world)
    e, s = user.click_error_m(c1, phone_world)
    n.info(f"click {c1.id} from the {c1.source}: ({c1.point_m[0]:.2f}, {c1.point_m[1]:.2f}, {c1.point_m[2]:.2f}) m in base; "
           f"{e * 100:.1f} cm from the phone's centre" + (f", {s * 100:.1f} cm from the true spot at its time" if s else ""))
    n.check(e < 0.10, "the click is within 10 cm of the phone (the interface's accuracy)")
    await snapshot(bus, out, "1_click")
    t_grasp0 = time.monotonic()
    res = await follow(asyncio.get_running_loop().create_future(), phone_world, "grasp")
    timelines.append(json.loads(res.model_dump_json()))
    n.info(f"outcome: {res.behaviour} {res.outcome}: {res.reason} ({res.duration_s:.0f} s robot, "
           f"{time.monotonic() - t_grasp0:.0f} s wall)")
    for stp in res.steps:
        n.info(f"    {stp.started_s - res.steps[0].started_s:6.1f} s  {stp.name:28s} {stp.outcome} {stp.detail}")
    await snapshot(bus, out, "2_grasped")
    # lifted when the grasp step ended (the carry that follows the back-away lowers the held phone
    # below the table top, away from the table), between both fingers now
    t = user.truth.latest
    grasp_end = next((st.ended_s for st in res.steps if st.name == "grasp" and st.ended_s is not None), None)
    t_lift = user.truth.at(grasp_end) if grasp_end is not None else t
    ph_lift = next(o for o in t_lift.objects if o.name == phone.name)
    lifted = ph_lift.pose.position_m[2] - phone.pose.position_m[2]
    held = {c.finger for c in t.gripper_contacts if c.body == phone.name} >= {"left", "right"}
    n.check(res.behaviour == "Grasp_On_Table" and res.outcome == "succeeded", "the robot chose Grasp_On_Table and succeeded")
    n.check(lifted > 0.05 and held, f"truth: the phone was lifted off the table ({lifted * 100:.0f} cm up when the grasp "
                                    "ended) and is between the fingers")
    if res.outcome != "succeeded":
        _write(out, timelines, forces)
        return
    # -- 2. the person -------------------------------------------------------------------------------
    chest = person_point_world(scenario.person, SELF_LOCAL_M)
    n.step("the user points the laser at the floor at their feet (the human button, radius t_f around their face)")
    await states.wait_for(lambda s: s.mode == "waiting", 30)

    async def missed() -> None:
        # what the robot's omni views and the chase camera saw with the laser on (the demo fails)
        try:
            paths = await snapshot(bus, out, "missed_click", ("chase", "omni", "omni_left", "omni_right"))
            n.info(f"no click: pictures of the laser on {', '.join(Path(p).name for p in paths)}")
            tt = user.truth.latest
            if tt is not None and tt.laser_spot_world_m is not None:
                sb = tt.world_to_base(np.asarray(tt.laser_spot_world_m))
                n.info(f"the true spot: ({sb[0]:.2f}, {sb[1]:.2f}, {sb[2]:.2f}) m in base, {math.hypot(sb[0], sb[1]):.2f} m "
                       f"away at {math.degrees(math.atan2(sb[1], sb[0])):.0f} deg")
        except Exception as e:  # noqa: BLE001 - a picture is not a verdict
            n.info(f"no click, and no pictures: {e}")

    c3 = await user.point_at(chest, on_missed=missed)
    e, s3 = user.click_error_m(c3, chest)
    n.info(f"click {c3.id}: ({c3.point_m[0]:.2f}, {c3.point_m[1]:.2f}, {c3.point_m[2]:.2f}) m in base, {e * 100:.1f} cm from "
           "the floor point at the user's feet they aimed at" + (f", {s3 * 100:.1f} cm from the true spot at its time" if s3 is not None else ""))
    zone_hits = 0
    watch_zone = True

    async def referee_zone() -> None:
        nonlocal zone_hits
        while watch_zone:
            tt = user.truth.latest
            p = next(o for o in tt.objects if o.name == phone.name)
            fingers = {c.finger for c in tt.gripper_contacts if c.body == phone.name}
            if in_hand_zone(scenario.person, np.asarray(p.pose.position_m)) and fingers >= {"left", "right"}:
                zone_hits += 1
            await asyncio.sleep(0.1)

    ref = asyncio.ensure_future(referee_zone())
    t_del0 = time.monotonic()
    try:
        res2 = await follow(asyncio.get_running_loop().create_future(), chest, "delivery")
    finally:
        watch_zone = False
        await asyncio.sleep(0)
        ref.cancel()
    timelines.append(json.loads(res2.model_dump_json()))
    n.info(f"outcome: {res2.behaviour} {res2.outcome}: {res2.reason} ({res2.duration_s:.0f} s robot, "
           f"{time.monotonic() - t_del0:.0f} s wall)")
    await snapshot(bus, out, "3_delivered")
    n.check(res2.behaviour == "Deliver_To_Person" and res2.outcome == "succeeded", "the robot chose Deliver_To_Person and succeeded")
    n.check(zone_hits > 0, "truth: the phone was held out in the person's hand zone (reachable seated)")
    _write(out, timelines, forces)


def _write(out: Path, timelines: list[dict], forces: list) -> None:
    (out / "timeline.json").write_text(json.dumps(timelines, indent=1))
    events = [(st["started_s"], st["name"]) for tl in timelines for st in tl["steps"]
              if st["name"] in ("grasp", "hand over", "back away and turn")]
    if forces:
        plot_finger_forces(forces, out / "finger_forces.png", events=events)
